"""Choose the model to ship among candidates, on a validation set that no table uses.

A training run ends with two models, the final one (``model.zip``) and the one of its best
held-out evaluation (``best_model.zip``); several seeds give several runs.  This module scores
every candidate on the **validation set**, the protocol's training distribution
(``train.protocol.TRAINING``) on seeds 5000000.. (``n`` episodes), and copies the winner to
``baselines/models``.  No out-of-distribution group (``train/suite.py``) takes part: the suite is
a test set, never a selection set.  The comparison's sets (in-distribution 1000000.., the suite
4000000..), the training envs (``seed + i``), the held-out evaluation during training (500000..)
and CMA-ES (3000000..) never draw these seeds.  The ranking, lowest first: failed episodes, then
the mean ISE relative to the paper FLC's on the same episodes.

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

from train.compare import BASELINE, contenders
from train.evaluate import Episode, evaluate
from train.models import load_model, metadata_path, read_metadata
from train.protocol import TRAINING

VALIDATION_SEED = 5_000_000
#: validation episodes by default
DEFAULT_EPISODES = 500
#: the most validation episodes a run may ask for
MAX_EPISODES = 100_000


def validation_sets(n: int) -> dict[str, list[Episode]]:
    """The validation set: ``n`` episodes of the training distribution, seeds from VALIDATION_SEED."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_EPISODES:
        raise ValueError(f"n must be a number of validation episodes in [1, {MAX_EPISODES}], got {n!r}")
    return {"validation": TRAINING.episodes(n, VALIDATION_SEED)}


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
    """Each candidate's validation scores, ranked (best first): ``failures``, ``ratio`` (its mean
    ISE over the paper FLC's) and the yaw ISE beside the paper FLC's (not ranked: the score is the
    position's; a policy that neglects the yaw shows here)."""
    episodes = validation_sets(n)["validation"]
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
            flown = evaluate(flc, episodes, shared)
            baseline = float(np.mean([r.metrics["ise_position"] for r in flown]))
            baseline_yaw = float(np.mean([r.metrics["ise_psi"] for r in flown]))
        con = next(c for c in cons if c.name == f"ppo-{mode}")
        results = evaluate(con, episodes, shared)
        rows.append({"model": str(path), "failures": int(sum(r.failed for r in results)),
                     "failed_seeds": [r.seed for r in results if r.failed],
                     "ratio": float(np.mean([r.metrics["ise_position"] for r in results]) / baseline),
                     "episodes": len(episodes), "yaw_ise": float(np.mean([r.metrics["ise_psi"] for r in results])),
                     "flc_yaw_ise": baseline_yaw, "protocol": TRAINING.name})
    return sorted(rows, key=lambda r: (r["failures"], r["ratio"]))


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
    ap.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                    help=f"validation episodes of the training distribution (default {DEFAULT_EPISODES})")
    ap.add_argument("--out", type=Path, help="copy the best candidate and its metadata here (e.g. baselines/models/ppo_gains.zip)")
    args = ap.parse_args(argv)
    try:
        rows = score_candidates(candidates(args.paths), args.episodes)
    except ValueError as exc:
        ap.error(str(exc))
    print(f"{'model':60s} {'failed':>6s} {'ISE/FLC':>8s} {'yaw ISE':>8s}")
    for r in rows:
        print(f"{r['model']:60s} {r['failures']:6d} {r['ratio']:8.3f} {r['yaw_ise']:8.3f}"
              + (f"  failed seeds {r['failed_seeds']}" if r["failed_seeds"] else ""))
    print(f"({rows[0]['episodes']} validation episodes; the paper FLC's yaw ISE: {rows[0]['flc_yaw_ise']:.3f} rad^2 s)")
    if args.out:
        print(f"shipped {rows[0]['model']} as {ship(rows[0], args.out)}")


if __name__ == "__main__":
    main()
