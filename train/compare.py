"""The comparison: every controller scored by :func:`train.evaluate.evaluate` on the same episodes,
by the failure-charged ISE (docs/scoring.md), in three tiers reported apart.

Contenders: the FLC with the paper's gains and with every shipped gain set
(``baselines/gain_sets/*.json``: ``tuned`` from the PPO gains policy, ``cmaes`` and
``cmaes-ppo-budget`` from CMA-ES), the cascade PID with its pole placement and every shipped PID
gain set (``baselines/gain_sets/pid/*.json``), and PPO in each mode (the models of
``baselines/models`` unless others are given).  Each is trained or tuned on protocol v1
(``train.protocol.TRAINING``) or is a design (the paper FLC, the pole placement); anything else is
marked ``†`` in every table.  The tiers:

* **in-distribution**: the training distribution on fresh seeds (1000000..);
* **out-of-distribution**: the suite (``train/suite.py``), every group of which lies beyond the
  training distribution on a named axis, seeds 4000000..; reported per group, pooled (the mean,
  which the group with the largest errors dominates) and as the geometric mean of the per-group
  ratios against the paper FLC (each group counts the same);
* **paper**: the four paper scenarios (nominal vehicle; deterministic, one episode each).

Training uses other seeds (training envs ``seed + i``; held-out evaluation during training
500000..; CMA-ES tuning 3000000..; model selection's validation set 5000000..), so none of these
episodes was seen.  Every contender runs at the models' ``dt``, each at its own decimation (see
:func:`contenders`).  Failure rates carry a 95 % Wilson interval.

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

from baselines.fuzzy import GAIN_SET_DIR, gain_sets
from baselines.pid import DEFAULT_PID_GAINS, PID_GAIN_SET_DIR, pid_gain_sets
from baselines.policies import PIDPolicy
from quad_env.scenarios import PAPER_SCENARIOS
from train.config import env_kwargs
from train.evaluate import (
    Contender,
    Episode,
    EpisodeResult,
    evaluate,
    geometric_mean,
    paired_change,
    paper_episodes,
    record_flight,
    summarize,
)
from train.models import MODELS_DIR, load_model
from train.ppo import ZeroPolicy
from train.protocol import PROTOCOL, TRAINING, beyond, describe, protocol_of, training_support
from train.suite import GROUP_NAMES, GROUPS, suite_episodes

#: episodes of the in-distribution test set and per out-of-distribution group, by budget
BUDGETS = {"tiny": (8, 2), "small": (64, 8), "full": (500, 64)}
IN_DISTRIBUTION = "in-distribution"
IN_DISTRIBUTION_SEED = 1_000_000
MODES = ("gains", "residual", "direct", "rates")
BASELINE = "flc-paper"
#: the pooled row of the out-of-distribution suite
POOLED = "out-of-distribution (pooled)"
TIERS = ("out-of-distribution", "in-distribution", "paper")
#: a contender that is neither trained on the protocol nor a design is marked with this in every table
OFF_PROTOCOL = "†"
#: env kwargs of a model's metadata that the evaluation sets itself (the episode sets the task and vehicle)
EPISODE_KEYS = ("control", "scenario", "params", "param_randomization")


def tier_of(set_name: str) -> str:
    if set_name == IN_DISTRIBUTION:
        return "in-distribution"
    if set_name in PAPER_SCENARIOS:
        return "paper"
    if set_name in GROUP_NAMES or set_name == POOLED:
        return "out-of-distribution"
    raise ValueError(f"set {set_name!r} is in no tier")


# --- the contenders ------------------------------------------------------------------------------
def _gain_set_record(path: Path) -> dict[str, Any]:
    """Protocol and compute of a shipped gain set, from its JSON's provenance."""
    data = json.loads(path.read_text())
    wall, cpu = data.get("wall_time_s"), data.get("cpu_time_s")
    return {"protocol": protocol_of(data.get("training_distribution")),
            "wall_s": wall.get("search") if isinstance(wall, dict) else wall,
            "cpu_s": cpu.get("search") if isinstance(cpu, dict) else cpu,
            "env_steps": data.get("env_steps"), "how": data.get("how", "CMA-ES" if "cma_version" in data else "")}


def _model_record(meta: dict[str, Any]) -> dict[str, Any]:
    """Protocol and compute of a PPO model, from its metadata (env steps counted in dt steps)."""
    decimation = int(meta.get("env_kwargs", {}).get("decimation", 1))
    steps = meta.get("num_timesteps")
    return {"protocol": protocol_of(meta.get("training_distribution")), "wall_s": meta.get("wall_time_s"),
            "cpu_s": meta.get("cpu_time_s"), "env_steps": None if steps is None else int(steps) * decimation, "how": "PPO"}


def _design() -> dict[str, Any]:
    return {"protocol": "design", "wall_s": 0.0, "cpu_s": 0.0, "env_steps": 0, "how": "designed, not tuned"}


def contenders(models: dict[str, Path] | None = None) -> tuple[list[Contender], dict[str, Any]]:
    """The contenders and the env kwargs they share (``dt``).

    Each controller is evaluated at its own decimation: the FLCs and the PID at decimation 1 (they
    act every dt), each PPO model at the decimation (and with the env kwargs) it was trained with.
    The env integrates rewards and metrics every dt inside an env step, so the metrics have the
    same definition (errors sampled every dt) for all of them.  The models must share one dt.
    Each contender's ``record`` holds its protocol and its training or tuning compute."""
    models = {m: MODELS_DIR / f"ppo_{m}.zip" for m in MODES} if models is None else models
    loaded = {m: load_model(p, mode=m) for m, p in models.items() if Path(p).is_file()}
    model_kw = {m: {k: v for k, v in pol.env_kwargs.items() if k not in EPISODE_KEYS} for m, pol in loaded.items()}
    dts = {float(kw.get("dt", 0.01)) for kw in model_kw.values()} or {0.01}
    if len(dts) > 1:
        raise ValueError(f"the PPO models were trained at different dt {sorted(dts)}; the comparison needs one dt")
    shared: dict[str, Any] = {"dt": dts.pop()}
    out = [Contender(BASELINE, {"control": "gains", "decimation": 1}, lambda env: ZeroPolicy(), "FLC, paper gains", _design())]
    for name, g in gain_sets().items():  # every shipped FLC gain set (baselines/gain_sets/*.json)
        if name != "paper":
            out.append(Contender(f"flc-{name}", {"control": "gains", "decimation": 1, "base_gains": g.as_array()},
                                 lambda env: ZeroPolicy(), f"FLC, {name} gains", _gain_set_record(GAIN_SET_DIR / f"{name}.json")))
    for name, g in pid_gain_sets().items():  # the pole placement and every shipped PID gain set
        label = "pid" if name == DEFAULT_PID_GAINS else f"pid-{name}"
        record = _design() if name == DEFAULT_PID_GAINS else _gain_set_record(PID_GAIN_SET_DIR / f"{name}.json")
        out.append(Contender(label, {"control": "direct", "decimation": 1}, lambda env, g=g: PIDPolicy(env, g),
                             f"cascade PID, {name} gains", record))
    for m, pol in loaded.items():
        kw = {k: v for k, v in env_kwargs(m, model_kw[m]).items() if k != "dt"}
        kw.setdefault("decimation", 1)
        out.append(Contender(f"ppo-{m}", kw, lambda env, pol=pol: pol.for_env(env), f"PPO, {m} mode ({models[m].name})",
                             _model_record(pol.meta)))
    return out, shared


def decimations(cons: Sequence[Contender]) -> dict[str, int]:
    return {c.name: int(c.env_kwargs.get("decimation", 1)) for c in cons}


def episode_sets(n_in: int, n_suite: int = 0, paper: bool = True) -> dict[str, list[Episode]]:
    """The comparison's sets: the paper scenarios, the in-distribution test set of ``n_in``
    episodes (0: none) and (``n_suite`` > 0) the out-of-distribution groups of ``n_suite`` each."""
    sets: dict[str, list[Episode]] = {}
    if paper:
        for ep in paper_episodes():
            sets[ep.task_name] = [ep]
    if n_in:
        sets[IN_DISTRIBUTION] = TRAINING.episodes(n_in, IN_DISTRIBUTION_SEED)
    if n_suite:
        sets.update(suite_episodes(n_suite))
    return sets


def run_comparison(out_dir: Path, n_in: int = 500, n_suite: int = 64, models: dict[str, Path] | None = None,
                   figures: bool = True, paper: bool = True, show_progress: bool = False) -> tuple[str, list[dict[str, Any]]]:
    """Score every contender on every set; write ``comparison.md`` (the tables), ``comparison.csv``
    (one row per set and contender), ``episodes.csv`` (every episode) and figures to ``out_dir``.
    ``show_progress``: report each (set, contender) pair on stderr (train.progress).  Returns (the
    Markdown tables, the rows)."""
    from train.progress import progress
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cons, shared = contenders(models)
    sets = episode_sets(n_in, n_suite, paper)
    per_set: dict[str, dict[str, list[EpisodeResult]]] = {}
    episodes_rows: list[dict[str, Any]] = []
    total = sum(len(eps) for eps in sets.values()) * len(cons)
    with progress("comparing", total, unit="episodes", enabled=show_progress) as bar:
        for set_name, episodes in sets.items():
            per_set[set_name] = {}
            for c in cons:  # (the paper flights are recorded, for their requirements)
                bar.describe(f"{set_name}: {c.name}")
                per_set[set_name][c.name] = evaluate(c, episodes, shared, record=set_name in PAPER_SCENARIOS)
                bar.advance(len(episodes))
            for results in per_set[set_name].values():
                episodes_rows += [r.row() | {"set": set_name} for r in results]
    rows = summary_rows(per_set, [name for name in sets if name in GROUP_NAMES])
    info = {"dt": shared["dt"], "protocol": PROTOCOL, "training_distribution": TRAINING.to_dict(), "n_in_distribution": n_in,
            "n_suite": n_suite, "decimations": decimations(cons), "descriptions": {c.name: c.description for c in cons},
            "contenders": {c.name: c.record for c in cons}, "groups": group_records(), "failed_by_all": failed_by_all(per_set),
            "wall_time_s": round(time.perf_counter() - t0, 1)}
    _write_csv(out_dir / "comparison.csv", rows)
    _write_csv(out_dir / "episodes.csv", episodes_rows)
    (out_dir / "comparison.json").write_text(json.dumps(info, indent=2) + "\n")
    table = markdown_tables(rows, info)
    (out_dir / "comparison.md").write_text(table)
    if figures and paper:
        write_figures(out_dir, cons, shared)
    return table, rows


def group_records() -> dict[str, dict[str, Any]]:
    """Each out-of-distribution group's description and the axes it lies beyond the training distribution on."""
    train = training_support(TRAINING)
    return {g.name: {"description": g.description, "beyond": beyond(g.support(), train)} for g in GROUPS}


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
    """One row per set and contender: its tier, :func:`summarize`, the ratio of its mean ISE to the
    paper FLC's and the change of the mean against the paper FLC with its 95 % paired bootstrap
    interval; then the pooled rows of the suite's groups (the bootstrap resampling within each
    group), which also hold the geometric mean of the per-group ratios, the worst group and the
    groups where the contender is worse than the paper FLC."""
    rows: list[dict[str, Any]] = []

    def add(set_name: str, results: dict[str, list[EpisodeResult]], strata=None, extra=None) -> None:
        base = np.array([r.metrics["ise_position"] for r in results[BASELINE]])
        for name, res in results.items():
            ise = np.array([r.metrics["ise_position"] for r in res])
            change, low, high = paired_change(ise, base, strata=strata) if base.sum() > 0 else (math.nan,) * 3
            ratio = float(ise.mean() / base.mean()) if base.sum() > 0 else math.nan
            rows.append({"set": set_name, "tier": tier_of(set_name), "contender": name, **summarize(res), "ise_ratio": ratio,
                         "ise_vs_flc_paper_pct": change, "ise_vs_flc_paper_low_pct": low, "ise_vs_flc_paper_high_pct": high,
                         **requirement_counts(res), **((extra or {}).get(name, {}))})

    for set_name, results in per_set.items():
        add(set_name, results)
    if suite:
        names = list(per_set[suite[0]])
        pooled = {name: [r for g in suite for r in per_set[g][name]] for name in names}
        strata = np.concatenate([np.full(len(per_set[g][BASELINE]), k) for k, g in enumerate(suite)])
        ratio_of = {(r["set"], r["contender"]): r["ise_ratio"] for r in rows}
        extra = {}
        for name in names:
            ratios = {g: ratio_of[(g, name)] for g in suite}
            worst = max(ratios, key=ratios.get)
            extra[name] = {"geomean_ratio": geometric_mean(list(ratios.values())), "worst_group": worst,
                           "worst_ratio": ratios[worst], "groups": len(suite),
                           "groups_worse": " ".join(g for g in suite if ratios[g] > 1.0)}
        add(POOLED, pooled, strata, extra)
    return rows


def requirement_counts(results: Sequence[EpisodeResult]) -> dict[str, int]:
    """The paper's requirements (quad_env.requirements) the recorded flights of ``results`` pass and
    hold (empty when they were not recorded, or are no paper scenario)."""
    from quad_env.requirements import check_requirements

    if not results or any(r.log is None for r in results):
        return {}
    checks = [c for r in results for c in check_requirements(r.log)]
    return {"requirements_passed": sum(c.passed for c in checks), "requirements": len(checks)} if checks else {}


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


# --- tables ---------------------------------------------------------------------------------------
def _change(r: dict[str, Any]) -> str:
    if r["contender"] == BASELINE:
        return "0 (baseline)"
    if not math.isfinite(r["ise_vs_flc_paper_pct"]):
        return "-"
    return f"{r['ise_vs_flc_paper_pct']:+.1f} % [{r['ise_vs_flc_paper_low_pct']:+.1f}, {r['ise_vs_flc_paper_high_pct']:+.1f}]"


def _failures(r: dict[str, Any]) -> str:
    return f"{int(r['failures'])}/{int(r['episodes'])}"


def _failure_rate(r: dict[str, Any]) -> str:
    """The failures and the 95 % Wilson interval of the rate, in percent."""
    return f"{_failures(r)} [{100 * r['failure_rate_low']:.1f}, {100 * r['failure_rate_high']:.1f} %]"


def marked(name: str, info: dict[str, Any]) -> str:
    """The contender's name, with :data:`OFF_PROTOCOL` when it was trained or tuned off the protocol."""
    rec = info.get("contenders", {}).get(name)
    if rec is None or rec.get("protocol") in (info.get("protocol", PROTOCOL), "design"):
        return name
    return f"{name} {OFF_PROTOCOL}"


def set_table(rows: Sequence[dict[str, Any]], sets: Sequence[str], info: dict[str, Any]) -> str:
    """The detailed table of ``sets``: failures with the 95 % Wilson interval of the rate, ISE mean
    and median, the change against the paper FLC with its 95 % interval, RMSE, effort, max tilt and
    the yaw ISE (means; the yaw ISE over the time flown, not scored)."""
    lines = ["| set | controller | failed [95 % CI] | ISE pos mean (m² s) | ISE median | ISE vs FLC paper [95 % CI] | RMSE pos (m) "
             "| effort | max tilt (deg) | ISE yaw (rad² s) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["set"] in sets:
            lines.append(f"| {r['set']} | {marked(r['contender'], info)} | {_failure_rate(r)} | {r['ise_position_mean']:.3f} | "
                         f"{r['ise_position_median']:.3f} | {_change(r)} | {r['rmse_position_mean']:.3f} | {r['effort_mean']:.3f} | "
                         f"{r['max_tilt_deg_mean']:.1f} | {r['ise_psi_mean']:.3f} |")
    return "\n".join(lines) + "\n"


def matrix_table(rows: Sequence[dict[str, Any]], sets: Sequence[str], info: dict[str, Any], ratios: bool = False) -> str:
    """Contenders by sets: the change of the mean failure-charged ISE against the paper FLC (with
    ``ratios``, the ratio of the means instead), and the failures where there are any."""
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
            if ratios:
                text = f"{r['ise_ratio']:.2f}"
            else:
                text = "0" if name == BASELINE else (f"{r['ise_vs_flc_paper_pct']:+.0f} %" if math.isfinite(r["ise_vs_flc_paper_pct"]) else "-")
            if r["failures"]:
                text += f" ({int(r['failures'])} failed)"
            cells.append(text)
        lines.append(f"| {marked(name, info)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compact_tier_table(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The README's form of :func:`tier_table`: the geometric mean and the failures out of
    distribution, the change and the failures in distribution, the paper scenarios' geometric mean
    and requirements."""
    by = {(r["set"], r["contender"]): r for r in rows}
    names = list(dict.fromkeys(r["contender"] for r in rows))
    paper = [s for s in PAPER_SCENARIOS if any(r["set"] == s for r in rows)]
    lines = ["| controller | OOD: geo. mean | OOD: failed [95 % CI] | in-dist. | in-dist.: failed | paper: geo. mean "
             "| paper: requirements met |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name in names:
        pooled, ind = by.get((POOLED, name)), by.get((IN_DISTRIBUTION, name))
        cells = [marked(name, info)]
        cells += [f"{pooled['geomean_ratio']:.2f}x", _failure_rate(pooled)] if pooled else ["", ""]
        change = "0" if name == BASELINE else f"{ind['ise_vs_flc_paper_pct']:+.0f} %" if ind else ""
        cells += [change, _failures(ind)] if ind else ["", ""]
        cells += ([f"{geometric_mean([by[(s, name)]['ise_ratio'] for s in paper]):.2f}x", _requirements(by, paper, name)]
                  if paper else ["", ""])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def tier_table(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """One line per contender, the tiers side by side: out-of-distribution (the geometric mean of
    the group ratios, the pooled change, the worst group, the failures with the upper end of
    their 95 % interval), in-distribution (change, failures) and the paper scenarios (the geometric
    mean of the four ratios, and how many it beats the paper FLC on)."""
    by = {(r["set"], r["contender"]): r for r in rows}
    names = list(dict.fromkeys(r["contender"] for r in rows))
    paper = [s for s in PAPER_SCENARIOS if any(r["set"] == s for r in rows)]
    lines = ["| controller | OOD: geo. mean of group ratios | OOD: pooled change | OOD: worst group | OOD: groups worse than FLC "
             "| OOD: failed [95 % CI] | in-dist.: change | in-dist.: failed | paper: geo. mean ratio | paper: at or below FLC "
             "| paper: requirements met |",
             "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in names:
        pooled, ind = by.get((POOLED, name)), by.get((IN_DISTRIBUTION, name))
        cells = [marked(name, info)]
        if pooled:
            worse = pooled["groups_worse"].split() if isinstance(pooled["groups_worse"], str) else []
            cells += [f"{pooled['geomean_ratio']:.2f}x", _change(pooled), f"{pooled['worst_group']} {pooled['worst_ratio']:.2f}x",
                      f"{len(worse)}/{int(pooled['groups'])}", _failure_rate(pooled)]
        else:
            cells += [""] * 5
        cells += [_change(ind), _failures(ind)] if ind else ["", ""]
        if paper:
            ratios = [by[(s, name)]["ise_ratio"] for s in paper]
            cells += [f"{geometric_mean(ratios):.2f}x", f"{sum(v <= 1.0 for v in ratios)}/{len(ratios)}", _requirements(by, paper, name)]
        else:
            cells += ["", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _requirements(by: dict[tuple[str, str], dict[str, Any]], paper: Sequence[str], name: str) -> str:
    """The paper requirements a contender meets on the paper scenarios, and the scenarios it misses one of."""
    rows = [by[(s, name)] for s in paper if isinstance(by[(s, name)].get("requirements"), int)]
    if not rows:
        return ""
    passed, total = sum(r["requirements_passed"] for r in rows), sum(r["requirements"] for r in rows)
    missed = [r["set"].removeprefix("paper-") for r in rows if r["requirements_passed"] < r["requirements"]]
    return f"{passed}/{total}" + (f" (not {', '.join(missed)})" if missed else "")


def markdown_tables(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The comparison's tables: the header, the tiers side by side, the per-group ratios, then each
    set in detail, out-of-distribution first."""
    present = list(dict.fromkeys(r["set"] for r in rows))
    paper = [s for s in present if s in PAPER_SCENARIOS]
    groups = [s for s in present if s in GROUP_NAMES]
    ind = [s for s in present if s == IN_DISTRIBUTION]
    rates = ", ".join(f"{name} {d}" for name, d in info["decimations"].items())
    out = [f"Evaluation at dt = {info['dt']} s, each controller at its own decimation ({rates}). Score: the failure-charged "
           "ISE of the position error (limits checked after every dt; a failed episode is charged the position limit "
           "squared for every second it did not fly); changes are of the mean against the paper FLC on the same episodes, "
           "with a 95 % paired bootstrap interval; failure rates with a 95 % Wilson interval. Training distribution: "
           f"protocol {info.get('protocol', PROTOCOL)} (`train.protocol.TRAINING`). In-distribution test set: "
           f"{info['n_in_distribution']} episodes of it; out-of-distribution suite: {len(groups)} groups of {info['n_suite']} "
           f"episodes, each beyond it on a named axis. {OFF_PROTOCOL}: trained or tuned on another distribution.", ""]
    if groups or ind:
        out += ["**The tiers** (geometric mean of the per-group ratios of mean ISE to the paper FLC's; below 1 is better):", "",
                tier_table(rows, info)]
    if groups:
        out += ["**Out-of-distribution: ratio of each group's mean ISE to the paper FLC's** (below 1 is better):", "",
                matrix_table(rows, groups, info, ratios=True)]
    if paper:
        out += ["**Paper scenarios** (one deterministic flight each; change against the paper FLC):", "", matrix_table(rows, paper, info)]
    for title, sets in (("Out-of-distribution suite", groups + ([POOLED] if POOLED in present else [])),
                        ("In-distribution test set", ind), ("Paper scenarios", paper)):
        if sets:
            out += [f"**{title}**, in detail:", "", set_table(rows, sets, info)]
    return "\n".join(out)


# publishing: train/RESULTS.md and the README's results, generated whole from the rows ------------
REPO = Path(__file__).resolve().parent.parent
README_MARKERS = ("<!-- results:start -->", "<!-- results:end -->")
#: where the published figures go (small PNGs the README shows)
FIGURES = Path("docs") / "figures"
FLIGHT_FIGURE = "paper-ellipse-disturbed-flc-paper.png"


def _best(rows: Sequence[dict[str, Any]], set_name: str, key: str = "ise_position_mean") -> dict[str, Any] | None:
    candidates = [r for r in rows if r["set"] == set_name]
    return min(candidates, key=lambda r: r[key]) if candidates else None


def reading(rows: Sequence[dict[str, Any]], info: dict[str, Any], detail: bool = True) -> list[str]:
    """What the numbers say, as sentences made from the rows alone (no number typed by hand): the
    best contender of each tier, then (``detail``) each contender's standing and the best of each set."""
    lines = []
    by = {(r["set"], r["contender"]): r for r in rows}
    names = list(dict.fromkeys(r["contender"] for r in rows))
    paper = [s for s in PAPER_SCENARIOS if any(r["set"] == s for r in rows)]
    best = _best(rows, POOLED, "geomean_ratio")
    if best:
        safest, lowest = _best(rows, POOLED, "failures"), _best(rows, POOLED)
        lines.append(f"* **Out-of-distribution** (the suite): best by the geometric mean of the group ratios "
                     f"{marked(best['contender'], info)}, {best['geomean_ratio']:.2f}x the paper FLC's ISE (pooled {_change(best)}, "
                     f"{_failures(best)} failed); fewest failures {marked(safest['contender'], info)}, {_failure_rate(safest)}; "
                     f"lowest pooled ISE {marked(lowest['contender'], info)}, {_change(lowest)}.")
    best = _best(rows, IN_DISTRIBUTION)
    if best:
        lines.append(f"* **In-distribution** (the training distribution, fresh seeds): best {marked(best['contender'], info)}, "
                     f"{_change(best)}, {_failures(best)} failed.")
    if paper:
        geo = {n: geometric_mean([by[(s, n)]["ise_ratio"] for s in paper]) for n in names}
        top = min(geo, key=geo.get)
        lines.append(f"* **Paper scenarios**: best {marked(top, info)}, geometric mean of its four ratios {geo[top]:.2f}x the paper "
                     "FLC's.")
    if detail:
        scored = [s for s in dict.fromkeys(r["set"] for r in rows) if s not in PAPER_SCENARIOS and s != POOLED]
        for name in names:
            pooled = by.get((POOLED, name))
            if name == BASELINE or pooled is None:
                continue
            worse = pooled["groups_worse"].split() if isinstance(pooled["groups_worse"], str) else []
            lines.append(f"* {marked(name, info)}: out-of-distribution {pooled['geomean_ratio']:.2f}x (geometric mean), "
                         f"worse than the paper FLC on {len(worse)} of {int(pooled['groups'])} groups"
                         f"{' (' + ', '.join(worse) + ')' if worse else ''}; {_failure_rate(pooled)} failed there.")
        for s in scored:
            b = _best(rows, s)
            lines.append(f"* best on {s}: {marked(b['contender'], info)} ({_change(b)}, {_failures(b)} failed)")
    return lines


def best_line(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The README's one line on the best contender of each tier (made from the rows)."""
    by = {(r["set"], r["contender"]): r for r in rows}
    names = list(dict.fromkeys(r["contender"] for r in rows))
    parts = []
    best = _best(rows, POOLED, "geomean_ratio")
    if best:
        safest = _best(rows, POOLED, "failures")
        parts.append(f"out of distribution {marked(best['contender'], info)} ({best['geomean_ratio']:.2f}x, {_failures(best)} failed; "
                     f"fewest failures: {marked(safest['contender'], info)}, {_failures(safest)})")
    best = _best(rows, IN_DISTRIBUTION)
    if best:
        parts.append(f"in distribution {marked(best['contender'], info)} ({best['ise_vs_flc_paper_pct']:+.0f} %)")
    paper = [s for s in PAPER_SCENARIOS if any(r["set"] == s for r in rows)]
    if paper:
        geo = {n: geometric_mean([by[(s, n)]["ise_ratio"] for s in paper]) for n in names}
        top = min(geo, key=geo.get)
        parts.append(f"on the paper scenarios {marked(top, info)} ({geo[top]:.2f}x)")
    return "**Best** " + "; ".join(parts) + "." if parts else ""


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


def _compute(rec: dict[str, Any]) -> list[str]:
    def num(v, fmt):
        return "-" if v is None else fmt.format(v)

    return [num(rec.get("wall_s"), "{:.0f}"), num(rec.get("cpu_s"), "{:.0f}"), num(rec.get("env_steps"), "{:,}")]


def training_distribution_lines(info: dict[str, Any]) -> list[str]:
    """The training distribution's ranges, as a table (train.protocol.describe)."""
    from train.protocol import TrainingDistribution

    dist = TrainingDistribution.from_dict(info["training_distribution"])
    return ["| what | range |", "|---|---|", *(f"| {what} | {text} |" for what, text in describe(dist))]


def results_document(rows: Sequence[dict[str, Any]], info: dict[str, Any], models: dict[str, dict[str, Any]]) -> str:
    """The whole of ``train/RESULTS.md``: how it was made, the training distribution, the
    contenders with their protocol and compute, the shipped models, the suite's groups with the
    axes they lie beyond on, the tables and their reading."""
    out = ["# Training and comparison results", "",
           "Generated whole by `quadflc compare --budget full --publish` (from `train/results/comparison.csv` and "
           "`comparison.json`, which it writes beside this file); no number here is typed by hand. "
           f"Evaluation wall time: {info['wall_time_s']:.0f} s on this project's 2-core machine. The score is defined "
           "in [docs/scoring.md](../docs/scoring.md).", "",
           f"## The training distribution (protocol {info['protocol']})", "",
           "Every contender below is trained or tuned on it (`train.protocol.TRAINING`), or is a design that is not tuned; "
           f"one trained on anything else would be marked {OFF_PROTOCOL}.", "", *training_distribution_lines(info), "",
           "## Contenders", "",
           "| controller | what | decimation | trained or tuned on | how | wall time (s) | CPU time (s) | env steps (dt) |",
           "|---|---|---:|---|---|---:|---:|---:|"]
    for name, d in info["decimations"].items():
        rec = info.get("contenders", {}).get(name, {})
        protocol = rec.get("protocol") or f"other {OFF_PROTOCOL}"
        out.append(f"| {name} | {info['descriptions'].get(name, '')} | {d} | {protocol} | {rec.get('how', '')} | "
                   + " | ".join(_compute(rec)) + " |")
    out += ["", "Compute is that of training (PPO) or of the search (CMA-ES; the `tuned` set adds its own short search to its "
            "source model's), on this 2-core machine; env steps are counted in dt steps (an env step at decimation d is d)."]
    if models:
        out += ["", "## The shipped models", "", "| model | mode | seed | env steps | decimation | observation | validation: failed, "
                "ISE vs FLC |", "|---|---|---:|---:|---:|---|---|"]
        for mode, meta in models.items():
            kw = meta.get("env_kwargs", {})
            sel = meta.get("selection")
            chosen = "-" if not sel or "ratio" not in sel else f"{sel['failures']}/{sel['episodes']}, {sel['ratio']:.2f}x"
            obs = kw.get("observation", "paper")
            obs = "extended: " + ", ".join(k for k, v in obs.items() if v) if isinstance(obs, dict) else obs
            out.append(f"| `baselines/models/ppo_{mode}.zip` | {mode} | {meta.get('seed', '-')} | {meta.get('num_timesteps', 0):,} | "
                       f"{kw.get('decimation', 1)} | {obs} | {chosen} |")
        out += ["", "Each is trained by `quadflc train MODE --seed SEED` (the table's seed) with `train/hyperparams/ppo.yml` and "
                "chosen by `python -m train.select` on the validation set (the training distribution on seeds from 5,000,000; "
                "no out-of-distribution group; see [docs/training.md](../docs/training.md)); the model's JSON beside it records "
                "its training distribution, env kwargs, evaluation and selection."]
    out += ["", "## The out-of-distribution suite", "", "Each group lies beyond the training distribution on the axes named (by at "
            "least 10 % of the training bound; `train/suite.py`, checked by `tests/test_protocol.py`); model mismatch is not told "
            "to the controller.", "", "| group | what | beyond the training distribution in |", "|---|---|---|"]
    out += [f"| {name} | {g['description']} | {', '.join(g['beyond'])} |" for name, g in info.get("groups", {}).items()]
    out += ["", "## Reading", "", *reading(rows, info), *failed_by_all_lines(info), "", "## Tables", "", markdown_tables(rows, info)]
    return "\n".join(out) + "\n"


def readme_block(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """The README's results section (between README_MARKERS): the tiers, out-of-distribution first, and the reading."""
    groups = [s for s in dict.fromkeys(r["set"] for r in rows) if s in GROUP_NAMES]
    out = [f"Every controller on the same unseen episodes (dt = {info['dt']} s, each acting at its own decimation), scored by the "
           f"failure-charged ISE ([scoring](docs/scoring.md)), each trained or tuned on protocol {info['protocol']} (the env's "
           f"default task and vehicle randomisation). **OOD**: {len(groups)} groups of {info['n_suite']} episodes beyond it "
           f"({', '.join(groups)}); **in-dist.**: {info['n_in_distribution']} fresh episodes of it; **paper**: the four "
           "scenarios and their [requirements](docs/fidelity.md#what-the-project-measured). Against the paper FLC: the "
           "geometric mean of the per-group ISE ratios, the change of the mean ISE (lower is better).",
           "", compact_tier_table(rows, info), "![scoreboard](docs/figures/scoreboard.png)", "",
           best_line(rows, info), "",
           "Every group, median and interval: [train/RESULTS.md](train/RESULTS.md). The paper FLC on the disturbed ellipse "
           "(`quadflc fly paper-ellipse-disturbed --plot FILE`):", "",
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
    the pooled out-of-distribution suite and the in-distribution test set."""
    from quad_env.plotting import plot_scoreboard

    sets = [s for s in (POOLED, IN_DISTRIBUTION) if any(r["set"] == s for r in rows)]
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


