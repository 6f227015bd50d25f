"""Choose the model to ship among candidates, on a validation set that no table uses.

A training run ends with two models, the final one (``model.zip``) and the one of its best
held-out evaluation (``best_model.zip``); several seeds give several runs.  This module scores
every candidate on the **validation set** and copies the winner to ``baselines/models``:

* ``random-disturbed`` tasks, seeds 5000000.. (3 n episodes), and
* every robustness group of ``train/suite.py`` with its task, vehicle and env kwargs, group g on
  seeds ``5000000 + 10000 (g + 1)`` (n episodes each).

These are the suite's kinds of change on seeds of their own: the comparison's sets (random
1000000.., random-disturbed 2000000.., the suite 4000000..), the training envs (``seed + i``),
the held-out evaluation during training (500000..) and CMA-ES (3000000..) never draw them.  The
ranking, lowest first: failed episodes, then the mean over the groups of the ISE relative to the
paper FLC's (each group counts the same), then that of random-disturbed.

    python -m train.select runs/ppo-gains-s0 runs/ppo-gains-s1 --out baselines/models/ppo_gains.zip
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.scenarios import ParamRandomization
from train.compare import BASELINE, contenders
from train.evaluate import Episode, episode_set, evaluate
from train.models import load_model, metadata_path, read_metadata
from train.suite import GROUPS

VALIDATION_SEED = 5_000_000
#: validation episodes per robustness group by default (random-disturbed gets three times as many)
DEFAULT_EPISODES = 24


def validation_sets(n: int) -> dict[str, list[Episode]]:
    """The validation set: random-disturbed (3 n episodes) and n episodes of each robustness group."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive number of episodes per group, got {n!r}")
    sets = {"random-disturbed": episode_set("random-disturbed", 3 * n, VALIDATION_SEED, param_randomization=ParamRandomization())}
    for g, group in enumerate(GROUPS):
        sets[group.name] = group.episodes(n, VALIDATION_SEED + 10_000 * (g + 1))
    return sets


def candidates(paths: Sequence[Path | str]) -> list[Path]:
    """Model zips: a run directory gives its ``model.zip`` and ``best_model.zip`` (those present)."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = [p / name for name in ("model.zip", "best_model.zip") if (p / name).is_file()]
            if not found:
                raise ValueError(f"{p}: a run directory with neither model.zip nor best_model.zip")
            out += found
        elif p.is_file() and p.suffix == ".zip":
            out.append(p)
        else:
            raise ValueError(f"{p}: not a model .zip or a run directory")
    return out


def score_candidates(paths: Sequence[Path], n: int = DEFAULT_EPISODES) -> list[dict[str, Any]]:
    """Each candidate's validation scores, ranked (best first): ``failures`` (and ``failed_in``,
    by set), ``suite_ratio``
    (mean over the groups of its mean ISE over the paper FLC's), ``random_disturbed_ratio``,
    ``worst_group`` and its ratio, and the yaw ISE on random-disturbed beside the paper FLC's
    (not ranked: the score is the position's; a policy that neglects the yaw shows here)."""
    sets = validation_sets(n)
    modes = {read_metadata(p).get("mode") for p in paths}  # (contenders loads and checks each model)
    if len(modes) != 1:
        raise ValueError(f"the candidates must share one control mode, got {sorted(modes)}")
    mode = modes.pop()
    baseline = None
    rows = []
    for path in paths:
        cons, shared = contenders({mode: path})
        if baseline is None:
            flc = next(c for c in cons if c.name == BASELINE)
            flown = {s: evaluate(flc, eps, shared) for s, eps in sets.items()}
            baseline = {s: np.mean([r.metrics["ise_position"] for r in res]) for s, res in flown.items()}
            baseline_yaw = float(np.mean([r.metrics["ise_psi"] for r in flown["random-disturbed"]]))
        con = next(c for c in cons if c.name == f"ppo-{mode}")
        ratios, failed = {}, {}
        for s, eps in sets.items():
            results = evaluate(con, eps, shared)
            if any(r.failed for r in results):
                failed[s] = sum(r.failed for r in results)
            ratios[s] = float(np.mean([r.metrics["ise_position"] for r in results]) / baseline[s])
            if s == "random-disturbed":
                yaw = float(np.mean([r.metrics["ise_psi"] for r in results]))
        groups = {g.name: ratios[g.name] for g in GROUPS}
        worst = max(groups, key=groups.get)
        rows.append({"model": str(path), "failures": sum(failed.values()), "failed_in": failed, "suite_ratio": float(np.mean(list(groups.values()))),
                     "random_disturbed_ratio": ratios["random-disturbed"], "worst_group": worst, "worst_ratio": groups[worst],
                     "episodes": sum(len(e) for e in sets.values()), "ratios": ratios,
                     "yaw_ise_random_disturbed": yaw, "flc_yaw_ise_random_disturbed": baseline_yaw})
    return sorted(rows, key=lambda r: (r["failures"], r["suite_ratio"], r["random_disturbed_ratio"]))


def ship(row: dict[str, Any], out: Path) -> Path:
    """Copy the chosen model and its metadata to ``out`` (a .zip path), the metadata recording
    the validation scores it was chosen on."""
    src = Path(row["model"])
    out = Path(out)
    if out.suffix != ".zip":
        raise ValueError(f"--out must be a .zip path, got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, out)
    meta = read_metadata(src)
    meta["selection"] = {k: v for k, v in row.items() if k != "model"} | {"validation_seed": VALIDATION_SEED}
    metadata_path(out).write_text(json.dumps(meta, indent=2) + "\n")
    load_model(out)  # (the copy loads)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m train.select", description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", help="run directories (their model.zip and best_model.zip) or model zips")
    ap.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="validation episodes per robustness group")
    ap.add_argument("--out", type=Path, help="copy the best candidate and its metadata here (e.g. baselines/models/ppo_gains.zip)")
    args = ap.parse_args(argv)
    try:
        rows = score_candidates(candidates(args.paths), args.episodes)
    except ValueError as exc:
        ap.error(str(exc))
    print(f"{'model':60s} {'failed':>6s} {'suite/FLC':>10s} {'rand-dist/FLC':>14s} {'yaw ISE':>8s}  worst group")
    for r in rows:
        print(f"{r['model']:60s} {r['failures']:6d} {r['suite_ratio']:10.3f} {r['random_disturbed_ratio']:14.3f} "
              f"{r['yaw_ise_random_disturbed']:8.3f}  "
              f"{r['worst_group']} {r['worst_ratio']:.2f}" + (f"; failed in {r['failed_in']}" if r["failed_in"] else ""))
    print(f"(the paper FLC's yaw ISE on random-disturbed: {rows[0]['flc_yaw_ise_random_disturbed']:.3f} rad^2 s)")
    if args.out:
        print(f"shipped {rows[0]['model']} as {ship(rows[0], args.out)}")


if __name__ == "__main__":
    main()
