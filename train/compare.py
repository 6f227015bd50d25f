"""The comparison: every controller scored by :func:`train.evaluate.evaluate` on the same episodes,
by the failure-charged ISE (docs/scoring.md).

Contenders: the FLC with the paper's gains and with every shipped gain set
(``baselines/gain_sets/*.json``: ``tuned`` from the PPO gains policy, ``cmaes`` from CMA-ES), the
cascade PID with its pole placement and every shipped PID gain set
(``baselines/gain_sets/pid/*.json``), and PPO in each mode (the models of ``baselines/models``
unless others are given).  Episode sets:

* the four paper scenarios (nominal vehicle; deterministic, one episode each);
* ``random``: held-out random tasks (trajectory, initial state, gusts and pulses in half of
  them), with mass/inertia/drag randomised (ParamRandomization defaults), seeds 1000000..;
* ``random-disturbed``: the same with a disturbance in every episode, seeds 2000000..;
* the robustness suite (``train/suite.py``): fixed seeded groups just outside the training
  distribution, seeds 4000000.., and their pooled row.

Training uses other seeds (training envs ``seed + i``; held-out evaluation during training
500000..; CMA-ES tuning 3000000..), so none of these episodes was seen.  Every contender runs at
the models' ``dt``, each at its own decimation (see :func:`contenders`).

    quadflc compare --out results/ [--budget tiny|small|full] [--publish]
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.fuzzy import gain_sets
from baselines.pid import DEFAULT_PID_GAINS, pid_gain_sets
from baselines.policies import PIDPolicy
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization
from train.config import env_kwargs
from train.evaluate import (
    Contender,
    Episode,
    EpisodeResult,
    episode_set,
    evaluate,
    paired_change,
    paper_episodes,
    record_flight,
    summarize,
)
from train.models import MODELS_DIR, load_model
from train.ppo import ZeroPolicy
from train.suite import GROUPS, robustness_episodes

#: episodes per random set and per robustness group, by budget
BUDGETS = {"tiny": (4, 2), "small": (32, 8), "full": (200, 50)}
RANDOM_SETS = (("random", 1_000_000), ("random-disturbed", 2_000_000))
MODES = ("gains", "residual", "direct", "rates")
BASELINE = "flc-paper"
#: the pooled row of the robustness suite
POOLED = "suite (pooled)"


#: env kwargs of a model's metadata that the evaluation sets itself (the episode sets the task and vehicle)
EPISODE_KEYS = ("control", "scenario", "params", "param_randomization")


def contenders(models: dict[str, Path] | None = None) -> tuple[list[Contender], dict[str, Any]]:
    """The contenders and the env kwargs they share (``dt``).

    Each controller is evaluated at its own decimation: the FLCs and the PID at decimation 1 (they
    act every dt), each PPO model at the decimation (and with the env kwargs) it was trained with.
    The env integrates rewards and metrics every dt inside an env step, so the metrics have the
    same definition (errors sampled every dt) for all of them.  The models must share one dt."""
    models = {m: MODELS_DIR / f"ppo_{m}.zip" for m in MODES} if models is None else models
    loaded = {m: load_model(p, mode=m) for m, p in models.items() if Path(p).is_file()}
    model_kw = {m: {k: v for k, v in pol.env_kwargs.items() if k not in EPISODE_KEYS} for m, pol in loaded.items()}
    dts = {float(kw.get("dt", 0.01)) for kw in model_kw.values()} or {0.01}
    if len(dts) > 1:
        raise ValueError(f"the PPO models were trained at different dt {sorted(dts)}; the comparison needs one dt")
    shared: dict[str, Any] = {"dt": dts.pop()}
    out = [Contender(BASELINE, {"control": "gains", "decimation": 1}, lambda env: ZeroPolicy(), "FLC, paper gains")]
    for name, g in gain_sets().items():  # every shipped FLC gain set (baselines/gain_sets/*.json)
        if name != "paper":
            out.append(Contender(f"flc-{name}", {"control": "gains", "decimation": 1, "base_gains": g.as_array()},
                                 lambda env: ZeroPolicy(), f"FLC, {name} gains"))
    for name, g in pid_gain_sets().items():  # the pole placement and every shipped PID gain set
        label = "pid" if name == DEFAULT_PID_GAINS else f"pid-{name}"
        out.append(Contender(label, {"control": "direct", "decimation": 1}, lambda env, g=g: PIDPolicy(env, g),
                             f"cascade PID, {name} gains"))
    for m, pol in loaded.items():
        kw = {k: v for k, v in env_kwargs(m, model_kw[m]).items() if k != "dt"}
        kw.setdefault("decimation", 1)
        out.append(Contender(f"ppo-{m}", kw, lambda env, pol=pol: pol.for_env(env), f"PPO, {m} mode ({models[m].name})"))
    return out, shared


def decimations(cons: Sequence[Contender]) -> dict[str, int]:
    return {c.name: int(c.env_kwargs.get("decimation", 1)) for c in cons}


def episode_sets(n_random: int, n_suite: int = 0, paper: bool = True) -> dict[str, list[Episode]]:
    """The comparison's sets: the paper scenarios, the two held-out random sets of ``n_random``
    episodes and (``n_suite`` > 0) the robustness groups of ``n_suite`` episodes each."""
    sets: dict[str, list[Episode]] = {}
    if paper:
        for ep in paper_episodes():
            sets[ep.task_name] = [ep]
    for task, first_seed in RANDOM_SETS:
        sets[task] = episode_set(task, n_random, first_seed, param_randomization=ParamRandomization())
    if n_suite:
        sets.update(robustness_episodes(n_suite))
    return sets


def run_comparison(out_dir: Path, n_random: int = 200, n_suite: int = 50, models: dict[str, Path] | None = None,
                   figures: bool = True, paper: bool = True) -> tuple[str, list[dict[str, Any]]]:
    """Score every contender on every set; write ``comparison.md`` (the tables), ``comparison.csv``
    (one row per set and contender), ``episodes.csv`` (every episode) and figures to ``out_dir``.
    Returns (the Markdown tables, the rows)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cons, shared = contenders(models)
    sets = episode_sets(n_random, n_suite, paper)
    per_set: dict[str, dict[str, list[EpisodeResult]]] = {}
    episodes_rows: list[dict[str, Any]] = []
    for set_name, episodes in sets.items():
        per_set[set_name] = {c.name: evaluate(c, episodes, shared) for c in cons}
        for results in per_set[set_name].values():
            episodes_rows += [r.row() | {"set": set_name} for r in results]
    rows = summary_rows(per_set, [name for name in sets if name in SUITE_GROUPS])
    info = {"dt": shared["dt"], "n_random": n_random, "n_suite": n_suite, "decimations": decimations(cons),
            "descriptions": {c.name: c.description for c in cons}, "failed_by_all": failed_by_all(per_set),
            "wall_time_s": round(time.perf_counter() - t0, 1)}
    _write_csv(out_dir / "comparison.csv", rows)
    _write_csv(out_dir / "episodes.csv", episodes_rows)
    (out_dir / "comparison.json").write_text(json.dumps(info, indent=2) + "\n")
    table = markdown_tables(rows, info)
    (out_dir / "comparison.md").write_text(table)
    if figures and paper:
        write_figures(out_dir, cons, shared)
    return table, rows


SUITE_GROUPS = tuple(g.name for g in GROUPS)


def failed_by_all(per_set: dict[str, dict[str, list[EpisodeResult]]]) -> dict[str, list[int]]:
    """The seeds of the episodes that every contender fails, by set (sets with none left out; none
    with fewer than two contenders): where no controller of the table reaches the end."""
    out = {}
    for set_name, by_contender in per_set.items():
        results = list(by_contender.values())
        if len(results) < 2:
            continue
        seeds = [eps[0].seed for eps in zip(*results) if all(r.failed for r in eps)]
        if seeds:
            out[set_name] = seeds
    return out


def summary_rows(per_set: dict[str, dict[str, list[EpisodeResult]]], suite: Sequence[str]) -> list[dict[str, Any]]:
    """One row per set and contender: :func:`summarize` and the change of the mean ISE against the
    paper FLC with its 95 % paired bootstrap interval; then the pooled rows of the suite's groups
    (the bootstrap resampling within each group)."""
    rows: list[dict[str, Any]] = []

    def add(set_name: str, results: dict[str, list[EpisodeResult]], strata=None) -> None:
        base = np.array([r.metrics["ise_position"] for r in results[BASELINE]])
        for name, res in results.items():
            ise = np.array([r.metrics["ise_position"] for r in res])
            change, low, high = paired_change(ise, base, strata=strata) if base.sum() > 0 else (math.nan,) * 3
            rows.append({"set": set_name, "contender": name, **summarize(res), "ise_vs_flc_paper_pct": change,
                         "ise_vs_flc_paper_low_pct": low, "ise_vs_flc_paper_high_pct": high})

    for set_name, results in per_set.items():
        add(set_name, results)
    if suite:
        pooled = {name: [r for g in suite for r in per_set[g][name]] for name in per_set[suite[0]]}
        strata = np.concatenate([np.full(len(per_set[g][BASELINE]), k) for k, g in enumerate(suite)])
        add(POOLED, pooled, strata)
    return rows


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a ``comparison.csv``, numbers as numbers (what :func:`markdown_tables` reads)."""
    with Path(path).open(newline="") as fh:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _number(text: str) -> Any:
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def _change(r: dict[str, Any]) -> str:
    if r["contender"] == BASELINE:
        return "0 (baseline)"
    if not math.isfinite(r["ise_vs_flc_paper_pct"]):
        return "-"
    return f"{r['ise_vs_flc_paper_pct']:+.1f} % [{r['ise_vs_flc_paper_low_pct']:+.1f}, {r['ise_vs_flc_paper_high_pct']:+.1f}]"


def _failures(r: dict[str, Any]) -> str:
    return f"{int(r['failures'])}/{int(r['episodes'])}"


def set_table(rows: Sequence[dict[str, Any]], sets: Sequence[str]) -> str:
    """The detailed table of ``sets``: failures, ISE mean and median, the change against the paper
    FLC with its 95 % interval, RMSE, effort, max tilt and the yaw ISE (means; the yaw ISE over
    the time flown, not scored)."""
    lines = ["| set | controller | failed | ISE pos mean (m² s) | ISE median | ISE vs FLC paper [95 % CI] | RMSE pos (m) | effort | max tilt (deg) "
             "| ISE yaw (rad² s) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["set"] in sets:
            lines.append(f"| {r['set']} | {r['contender']} | {_failures(r)} | {r['ise_position_mean']:.3f} | {r['ise_position_median']:.3f} | "
                         f"{_change(r)} | {r['rmse_position_mean']:.3f} | {r['effort_mean']:.3f} | {r['max_tilt_deg_mean']:.1f} | "
                         f"{r['ise_psi_mean']:.3f} |")
    return "\n".join(lines) + "\n"


def matrix_table(rows: Sequence[dict[str, Any]], sets: Sequence[str]) -> str:
    """Contenders by sets: the change of the mean failure-charged ISE against the paper FLC, and
    the failures where there are any."""
    names = list(dict.fromkeys(r["contender"] for r in rows))
    cell = {(r["set"], r["contender"]): r for r in rows}
    lines = ["| controller | " + " | ".join(sets) + " |", "|---|" + "---:|" * len(sets)]
    for name in names:
        cells = []
        for s in sets:
            r = cell.get((s, name))
            if r is None:
                cells.append("")
                continue
            text = "0" if name == BASELINE else (f"{r['ise_vs_flc_paper_pct']:+.0f} %" if math.isfinite(r["ise_vs_flc_paper_pct"]) else "-")
            if r["failures"]:
                text += f" ({int(r['failures'])} failed)"
            cells.append(text)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown_tables(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The comparison's tables: the header, the summary matrix, then each set in detail."""
    present = list(dict.fromkeys(r["set"] for r in rows))
    paper = [s for s in present if s in PAPER_SCENARIOS]
    random_sets = [s for s, _ in RANDOM_SETS if s in present]
    suite = [s for s in present if s in SUITE_GROUPS or s == POOLED]
    rates = ", ".join(f"{name} {d}" for name, d in info["decimations"].items())
    out = [f"Evaluation at dt = {info['dt']} s, each controller at its own decimation ({rates}). Score: the failure-charged "
           "ISE of the position error (limits checked after every dt; a failed episode is charged the position limit "
           "squared for every second it did not fly); changes are of the mean against the paper FLC on the same episodes, "
           f"with a 95 % paired bootstrap interval. Random sets: {info['n_random']} held-out episodes each; robustness "
           f"groups: {info['n_suite']} each.", ""]
    if suite:
        out += ["**Change of the mean ISE against the paper FLC** (negative is better):", "", matrix_table(rows, random_sets + suite)]
    if paper:
        out += ["**Paper scenarios** (one deterministic flight each):", "", matrix_table(rows, paper)]
    for title, sets in (("Held-out random sets", random_sets), ("Robustness suite", suite), ("Paper scenarios", paper)):
        if sets:
            out += [f"**{title}**, in detail:", "", set_table(rows, sets)]
    return "\n".join(out)


# publishing: train/RESULTS.md and the README's results, generated whole from the rows ------------
REPO = Path(__file__).resolve().parent.parent
README_MARKERS = ("<!-- results:start -->", "<!-- results:end -->")
#: where the published figures go (small PNGs the README shows)
FIGURES = Path("docs") / "figures"
FLIGHT_FIGURE = "paper-ellipse-disturbed-flc-paper.png"


def _pooled(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["contender"]: r for r in rows if r["set"] == POOLED}


def reading(rows: Sequence[dict[str, Any]], detail: bool = True) -> list[str]:
    """What the numbers say, as sentences made from the rows alone (no number typed by hand);
    ``detail`` adds the sets where each controller is worse than the paper FLC and the best
    controller of each set."""
    lines = []
    by = {(r["set"], r["contender"]): r for r in rows}
    names = list(dict.fromkeys(r["contender"] for r in rows))
    pooled = _pooled(rows)
    scored = [s for s in dict.fromkeys(r["set"] for r in rows) if s not in PAPER_SCENARIOS and s != POOLED]
    if pooled:
        best = min(pooled.values(), key=lambda r: r["ise_position_mean"])
        lines.append(f"* **Best on the pooled robustness suite**: {best['contender']}, {_change(best)} against the paper FLC, "
                     f"{_failures(best)} episodes failed.")
        for name in names:
            if name != BASELINE and name in pooled:
                worse = [s for s in scored if (s, name) in by and by[(s, name)]["ise_vs_flc_paper_pct"] > 0]
                fails = sum(int(by[(s, name)]["failures"]) for s in scored if (s, name) in by)
                total = sum(int(by[(s, name)]["episodes"]) for s in scored if (s, name) in by)
                where = f" ({', '.join(worse) if worse else 'none'})" if detail else ""
                lines.append(f"* {name}: pooled {_change(pooled[name])}; worse than the paper FLC on {len(worse)} of "
                             f"{len(scored)} scored sets{where}; {fails} of {total} episodes failed.")
    if detail:
        for s in scored:
            best = min((by[(s, n)] for n in names if (s, n) in by), key=lambda r: r["ise_position_mean"])
            lines.append(f"* best on {s}: {best['contender']} ({_change(best)}, {_failures(best)} failed)")
    return lines


def failed_by_all_lines(info: dict[str, Any]) -> list[str]:
    """The reading's line on the episodes no contender flies to the end (``info["failed_by_all"]``)."""
    unflown = info.get("failed_by_all")
    if unflown is None:
        return []
    if not unflown:
        return ["* Every episode is flown to its end by at least one controller."]
    where = "; ".join(f"{s}: seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}" for s, seeds in unflown.items())
    n = sum(map(len, unflown.values()))
    return [f"* Failed by every controller ({n} episode{'s' if n > 1 else ''}): {where}."]


def results_document(rows: Sequence[dict[str, Any]], info: dict[str, Any], models: dict[str, dict[str, Any]]) -> str:
    """The whole of ``train/RESULTS.md``: how it was made, the contenders, the training records of
    the shipped models (their metadata), the robustness groups, the tables and their reading."""
    out = ["# Training and comparison results", "",
           "Generated whole by `quadflc compare --budget full --publish` (from `train/results/comparison.csv` and "
           "`comparison.json`, which it writes beside this file); no number here is typed by hand. "
           f"Evaluation wall time: {info['wall_time_s']:.0f} s on this project's 2-core machine. The score is defined "
           "in [docs/scoring.md](../docs/scoring.md).", "",
           "## Contenders", "", "| controller | what | decimation |", "|---|---|---:|"]
    out += [f"| {name} | {info['descriptions'].get(name, '')} | {d} |" for name, d in info["decimations"].items()]
    if models:
        out += ["", "## The shipped models", "", "| model | mode | seed | env steps | decimation | observation | training wall time (s) "
                "| validation: failed, ISE vs FLC over the groups |", "|---|---|---:|---:|---:|---|---:|---|"]
        for mode, meta in models.items():
            kw = meta.get("env_kwargs", {})
            wall = meta.get("wall_time_s")
            sel = meta.get("selection")
            chosen = "-" if not sel else f"{sel['failures']}/{sel['episodes']}, {sel['suite_ratio']:.2f}x"
            out.append(f"| `baselines/models/ppo_{mode}.zip` | {mode} | {meta.get('seed', '-')} | {meta.get('num_timesteps', 0):,} | "
                       f"{kw.get('decimation', 1)} | {kw.get('observation', 'paper')} | {'-' if wall is None else wall} | {chosen} |")
        out += ["", "Each is trained by `quadflc train MODE --seed SEED` (the table's seed) with `train/hyperparams/ppo.yml` and "
                "chosen by `python -m train.select` on the validation set (seeds from 5,000,000; see "
                "[docs/training.md](../docs/training.md)); the model's JSON beside it records its env kwargs, evaluation and selection."]
    out += ["", "## The robustness suite", "", "Held-out groups just outside the training distribution (`train/suite.py`); "
            "model mismatch is not told to the controller.", "", "| group | what |", "|---|---|"]
    out += [f"| {g.name} | {g.description} |" for g in GROUPS]
    out += ["", "## Reading", "", *reading(rows), *failed_by_all_lines(info), "", "## Tables", "", markdown_tables(rows, info)]
    return "\n".join(out) + "\n"


def readme_block(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The README's results section (between README_MARKERS): the summary matrix and the reading."""
    present = list(dict.fromkeys(r["set"] for r in rows))
    sets = [s for s, _ in RANDOM_SETS if s in present] + ([POOLED] if POOLED in present else [])
    paper = [s for s in present if s in PAPER_SCENARIOS]
    out = [f"Every controller scored by `train/evaluate.py` on the same held-out episodes ({info['n_random']} "
           f"per random set, {info['n_suite']} per robustness group, {len(SUITE_GROUPS)} groups), dt = {info['dt']} s, each at "
           "its own rate. Score: the failure-charged ISE of the position error ([docs/scoring.md](docs/scoring.md)); "
           "the table gives the change of its mean against the paper FLC (negative is better) and the failures.", "",
           matrix_table(rows, sets + paper), "![scoreboard](docs/figures/scoreboard.png)", "",
           *reading(rows, detail=False)[:1], "",
           "Per controller and group, with medians and 95 % paired bootstrap intervals: [train/RESULTS.md](train/RESULTS.md). "
           "The paper FLC on the disturbed ellipse (`quadflc fly paper-ellipse-disturbed --plot FILE`):", "",
           f"![the paper FLC on the disturbed ellipse]({FIGURES.as_posix()}/{FLIGHT_FIGURE})"]
    return "\n".join(out) + "\n"


def publish_results(out_dir: Path, repo: Path = REPO) -> None:
    """Publish the comparison in ``out_dir`` (its ``comparison.csv`` and ``comparison.json``): copy them
    to ``train/results/``, and write ``train/RESULTS.md`` and the README's results section from them."""
    out_dir = Path(out_dir)
    results = repo / "train" / "results"
    results.mkdir(parents=True, exist_ok=True)
    for name in ("comparison.csv", "comparison.json"):
        (results / name).write_text((out_dir / name).read_text())
    rows, info = read_results(results)
    (repo / "train" / "RESULTS.md").write_text(results_document(rows, info, shipped_metadata(repo)))
    readme = repo / "README.md"
    readme.write_text(replace_block(readme.read_text(), readme_block(rows, info)))
    write_scoreboard_figure(rows, repo / FIGURES / "scoreboard.png")
    flight = out_dir / "figures" / FLIGHT_FIGURE
    if flight.is_file():  # (the comparison's own figure of the paper FLC, when it drew them)
        _small_png(flight, repo / FIGURES / FLIGHT_FIGURE)


def _small_png(source: Path, target: Path) -> None:
    """``source`` at two thirds of its size in 64 colours (a figure for the README, tens of kB)."""
    from PIL import Image

    with Image.open(source) as im:
        small = im.convert("RGB").resize((im.width * 2 // 3, im.height * 2 // 3), Image.LANCZOS).quantize(colors=64)
    target.parent.mkdir(parents=True, exist_ok=True)
    small.save(target, optimize=True)


def write_scoreboard_figure(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """The README's chart: each controller's change against the paper FLC, with its interval, on
    the held-out disturbed set and the pooled robustness suite."""
    from quad_env.plotting import plot_scoreboard

    sets = [s for s in ("random-disturbed", POOLED) if any(r["set"] == s for r in rows)]
    changes = {s: {r["contender"]: (r["ise_vs_flc_paper_pct"], r["ise_vs_flc_paper_low_pct"], r["ise_vs_flc_paper_high_pct"])
                   for r in rows if r["set"] == s and r["contender"] != BASELINE} for s in sets}
    plot_scoreboard(changes, path, title="Failure-charged ISE against the paper FLC (95 % paired bootstrap)")


def read_results(folder: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """(rows, info) of a comparison's ``comparison.csv`` and ``comparison.json``."""
    return read_rows(Path(folder) / "comparison.csv"), json.loads((Path(folder) / "comparison.json").read_text())


def shipped_metadata(repo: Path = REPO) -> dict[str, dict[str, Any]]:
    """The metadata JSON of each shipped model, by mode."""
    folder = repo / "baselines" / "models"
    return {m: json.loads(p.read_text()) for m in MODES if (p := folder / f"ppo_{m}.json").is_file()}


def replace_block(text: str, block: str) -> str:
    start, end = README_MARKERS
    if text.count(start) != 1 or text.count(end) != 1:
        raise ValueError(f"README.md must hold the markers {start} and {end} once each")
    head, rest = text.split(start)
    _, tail = rest.split(end)
    return f"{head}{start}\n{block}{end}{tail}"


def write_figures(out_dir: Path, cons: Sequence[Contender], shared: dict[str, Any]) -> None:
    """Per paper scenario: the comparison figure (error norms, 3D paths) and each controller's
    paper-style figure (positions and angles vs reference, errors, U, 3D path)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_env.plotting import plot_comparison, plot_flight

    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    for name in PAPER_SCENARIOS:
        ep = Episode(name, 0)
        logs = {c.name: record_flight(c, ep, shared) for c in cons}
        plt.close(plot_comparison(logs, fig_dir / f"{name}-comparison.png", title=f"{name}: all controllers"))
        for label, log in logs.items():
            plt.close(plot_flight(log, fig_dir / f"{name}-{label}.png", title=f"{name}: {label}"))


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description="Score every controller on the same episodes.")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--budget", choices=sorted(BUDGETS), default="full")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    table, _ = run_comparison(args.out, *BUDGETS[args.budget], figures=not args.no_figures)
    print(table)


if __name__ == "__main__":
    main()
