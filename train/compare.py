"""The comparison: every controller scored by :func:`train.evaluate.evaluate` on the same episodes.

Contenders: the FLC with the paper's gains, the FLC with the tuned gains
(``baselines/gain_sets/tuned.json``), the PID, and PPO in each mode (the models of
``baselines/models`` unless others are given).  Episode sets:

* the four paper scenarios (nominal vehicle; deterministic, one episode each);
* ``random``: held-out random tasks (trajectory, initial state, gusts and pulses in half of
  them), with mass/inertia/drag randomised (ParamRandomization defaults), seeds 1000000..;
* ``random-disturbed``: the same with a disturbance in every episode, seeds 2000000...

Training and gain tuning use other seeds (training envs ``seed + i``; held-out evaluation during
training and tuning 500000..), so none of these episodes was seen.  Every contender runs at the
models' ``dt``, each at its own decimation (see :func:`contenders`).

    quadflc compare --out results/           # or: python -m train.compare --out results/
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from baselines.fuzzy import gain_sets
from baselines.policies import PIDPolicy
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization
from train.config import env_kwargs
from train.evaluate import Contender, Episode, EpisodeResult, episode_set, evaluate, paper_episodes, record_flight, summarize
from train.models import MODELS_DIR, load_model
from train.ppo import ZeroPolicy

BUDGETS = {"tiny": 4, "small": 32, "full": 200}
RANDOM_SETS = (("random", 1_000_000), ("random-disturbed", 2_000_000))
MODES = ("gains", "residual", "direct")


#: env kwargs of a model's metadata that the evaluation sets itself (the episode sets the task and vehicle)
EPISODE_KEYS = ("control", "scenario", "params", "param_randomization")


def contenders(models: dict[str, Path] | None = None, tuned: str | None = "tuned") -> tuple[list[Contender], dict[str, Any]]:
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
    out = [Contender("flc-paper", {"control": "gains", "decimation": 1}, lambda env: ZeroPolicy(), "FLC, paper gains")]
    if tuned is not None and tuned in gain_sets():
        g = gain_sets()[tuned]
        out.append(Contender(f"flc-{tuned}", {"control": "gains", "decimation": 1, "base_gains": g.as_array()},
                             lambda env: ZeroPolicy(), f"FLC, {tuned} gains"))
    out.append(Contender("pid", {"control": "direct", "decimation": 1}, lambda env: PIDPolicy(env), "cascade PID"))
    for m, pol in loaded.items():
        kw = {k: v for k, v in env_kwargs(m, model_kw[m]).items() if k != "dt"}
        kw.setdefault("decimation", 1)
        out.append(Contender(f"ppo-{m}", kw, lambda env, pol=pol: pol, f"PPO, {m} mode ({models[m].name})"))
    return out, shared


def decimations(cons: Sequence[Contender]) -> dict[str, int]:
    return {c.name: int(c.env_kwargs.get("decimation", 1)) for c in cons}


def episode_sets(n_random: int, paper: bool = True) -> dict[str, list[Episode]]:
    sets: dict[str, list[Episode]] = {}
    if paper:
        for ep in paper_episodes():
            sets[ep.task_name] = [ep]
    for task, first_seed in RANDOM_SETS:
        sets[task] = episode_set(task, n_random, first_seed, param_randomization=ParamRandomization())
    return sets


def run_comparison(out_dir: Path, n_random: int = 200, models: dict[str, Path] | None = None, figures: bool = True,
                   paper: bool = True) -> tuple[str, list[dict[str, Any]]]:
    """Score every contender on every set; write ``comparison.md``, ``comparison.csv`` (summary),
    ``episodes.csv`` (every episode) and figures to ``out_dir``.  Returns (Markdown table, rows)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cons, shared = contenders(models)
    sets = episode_sets(n_random, paper)
    rows: list[dict[str, Any]] = []
    episodes_rows: list[dict[str, Any]] = []
    for set_name, episodes in sets.items():
        per: dict[str, list[EpisodeResult]] = {c.name: evaluate(c, episodes, shared) for c in cons}
        base = summarize(per["flc-paper"])
        for name, results in per.items():
            s = summarize(results)
            ise_change = 100.0 * (s["ise_position_mean"] / base["ise_position_mean"] - 1.0) if base["ise_position_mean"] > 0 else math.nan
            rows.append({"set": set_name, "contender": name, **s, "ise_vs_flc_paper_pct": ise_change})
            episodes_rows += [r.row() | {"set": set_name} for r in results]
    _write_csv(out_dir / "comparison.csv", rows)
    _write_csv(out_dir / "episodes.csv", episodes_rows)
    table = markdown_table(rows, shared, n_random, decimations(cons))
    (out_dir / "comparison.md").write_text(table)
    if figures and paper:
        write_figures(out_dir, cons, shared)
    return table, rows


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def _pm(mean: float, std: float, digits: int = 3) -> str:
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_table(rows: Sequence[dict[str, Any]], shared: dict[str, Any], n_random: int,
                   decimation: dict[str, int] | None = None) -> str:
    rates = ", ".join(f"{name} {d}" for name, d in (decimation or {}).items())
    lines = [f"Evaluation at dt = {shared.get('dt', 0.01)} s, each controller at its own decimation ({rates}); "
             f"errors and effort integrated every dt whatever the decimation; random sets: "
             f"{n_random} held-out episodes each; mean ± standard deviation over episodes.", "",
             "| set | controller | episodes | RMSE pos (m) | ISE pos (m² s) | ISE vs FLC paper | failure rate | effort | max tilt (deg) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        change = r["ise_vs_flc_paper_pct"]
        lines.append(f"| {r['set']} | {r['contender']} | {r['episodes']} | {_pm(r['rmse_position_mean'], r['rmse_position_std'])} | "
                     f"{_pm(r['ise_position_mean'], r['ise_position_std'])} | {change:+.1f} % | {r['failure_rate']:.3f} | "
                     f"{_pm(r['effort_mean'], r['effort_std'])} | {_pm(r['max_tilt_deg_mean'], r['max_tilt_deg_std'], 1)} |")
    return "\n".join(lines) + "\n"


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
    table, _ = run_comparison(args.out, BUDGETS[args.budget], figures=not args.no_figures)
    print(table)


if __name__ == "__main__":
    main()
