"""A fixed gain set from a trained ``gains`` policy: an FLC a user can take away without PPO.

The policy's action a_i is the log of loop i's output-gain multiplier in units of
log(gain_range) (GU_i = GU_i(paper) * gain_range ** a_i).  The tuned set takes the median of a_i
over the time steps of the tuning episodes (log space, so x2 and x0.5 weigh alike), then a short
robust search over one shrink/stretch factor alpha of those log multipliers (alpha in
``ALPHAS``; alpha = 1 is the median itself) picks the set with the lowest mean ISE on the same
tuning episodes that fails no more often than the paper gains, and a coordinate search from it
(each loop's GU doubled or halved, within the policy's range, kept when the mean ISE drops
without more failures; two passes) refines it.  The provenance in the JSON records how much
came from the policy (``median_multipliers``) and how much from the search (``search_steps``).  The tuning episodes are the
training run's held-out evaluation episodes (seeds from 500000); the comparison scores the result
on other seeds (``train/compare.py``), so the tuned set is judged on episodes it never saw.

    python -m train.tune_gains baselines/models/ppo_gains.zip     # writes baselines/gain_sets/tuned.json
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.fuzzy import GAIN_SET_DIR, FLCGains
from quad_env.cascade import LOOPS
from quad_env.envs.vector import QuadFLCVectorEnv
from train.config import env_kwargs
from train.evaluate import Contender, Episode, episode_set, evaluate, resolve_task, summarize
from train.models import PPOPolicy, load_model, quadflc_version
from train.ppo import ZeroPolicy
from train.protocol import TrainingDistribution

ALPHAS = (0.5, 0.75, 1.0, 1.25, 1.5)
SEARCH_PASSES = 2
TUNING_SEED = 500_000


def policy_actions(policy: PPOPolicy, episodes: list[Episode], shared: dict[str, Any]) -> np.ndarray:
    """The clipped actions of ``policy`` at every step of every episode, shape (steps, 6), the policy
    acting at its own decimation (``shared``); every step holds its action for the same time."""
    ep0 = episodes[0]
    venv = QuadFLCVectorEnv(num_envs=len(episodes), scenario=resolve_task(ep0.task), params=ep0.params,
                            param_randomization=ep0.param_randomization, control="gains", **shared)
    obs, _ = venv.reset(seed=[ep.seed for ep in episodes])
    done = np.zeros(len(episodes), dtype=bool)
    actions = []
    while not done.all():
        a, _ = policy.predict(obs, deterministic=True)
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        actions.append(a[~done])
        obs, _, terminated, truncated, _ = venv.step(a)
        done |= terminated | truncated
    return np.concatenate(actions)


def tune(model_path: Path, n_episodes: int = 64, out: Path | None = None, name: str = "tuned",
         command: str | None = None) -> tuple[FLCGains, dict[str, Any]]:
    """Derive the tuned gain set from the gains model at ``model_path``; write it to ``out``
    (default ``baselines/gain_sets/<name>.json``) and return it with its provenance."""
    t0, c0 = time.perf_counter(), time.process_time()
    policy = load_model(model_path, mode="gains")
    kw = env_kwargs("gains", policy.env_kwargs)
    pr = kw.pop("param_randomization", None)
    for key in ("control", "scenario", "params"):
        kw.pop(key, None)
    gain_range = float(kw.get("gain_range", 4.0))
    recorded = policy.meta.get("training_distribution")
    # the tuning episodes: the source model's training distribution (its recorded one; else its env's task)
    episodes = (TrainingDistribution.from_dict(recorded).episodes(n_episodes, TUNING_SEED) if recorded
                else episode_set("random", n_episodes, TUNING_SEED, param_randomization=pr))
    log_mult = np.median(policy_actions(policy, episodes, kw), axis=0) * math.log(gain_range)
    # the fixed gain sets are scored as the comparison scores the FLC: at decimation 1
    kw = {**kw, "decimation": 1}
    paper = FLCGains.paper()
    paper_summary = summarize(evaluate(Contender("flc-paper", {"control": "gains"}, lambda env: ZeroPolicy()), episodes, kw))
    candidates = []
    for alpha in ALPHAS:
        gains = paper.with_output_scales(np.exp(alpha * log_mult), name)
        c = Contender(f"alpha={alpha}", {"control": "gains", "base_gains": gains.as_array()}, lambda env: ZeroPolicy())
        s = summarize(evaluate(c, episodes, kw))
        candidates.append((alpha, gains, s))
    allowed = [c for c in candidates if c[2]["failure_rate"] <= paper_summary["failure_rate"]] or candidates
    alpha, best, s = min(allowed, key=lambda c: c[2]["ise_position_mean"])
    # then a coordinate search from there: each loop's GU x2 or /2, kept if the mean ISE drops
    # without more failures than the paper gains (SEARCH_PASSES passes over the six loops)
    log_scale = alpha * log_mult
    steps = []
    for _ in range(SEARCH_PASSES):
        for i in range(6):
            for direction in (1.0, -1.0):
                trial = log_scale.copy()
                trial[i] += direction * math.log(2.0)
                if abs(trial[i]) > math.log(gain_range) + 1e-9:
                    continue
                g = paper.with_output_scales(np.exp(trial), name)
                c = Contender("trial", {"control": "gains", "base_gains": g.as_array()}, lambda env: ZeroPolicy())
                st = summarize(evaluate(c, episodes, kw))
                if st["failure_rate"] <= paper_summary["failure_rate"] and st["ise_position_mean"] < s["ise_position_mean"]:
                    log_scale, best, s = trial, g, st
                    steps.append({"loop": LOOPS[i], "factor": 2.0 ** direction, "ise_position_mean": st["ise_position_mean"]})
                    break
    provenance = {
        "description": "FLC output gains GU tuned from a PPO gains-mode policy: median log multiplier over the tuning "
                       "episodes' time steps, scaled by the alpha with the lowest mean ISE (train/tune_gains.py)",
        "command": command,
        "source_model": Path(model_path).name,
        "source_model_timesteps": policy.meta.get("num_timesteps"),
        "source_model_seed": policy.meta.get("seed"),
        "training_distribution": recorded,
        "tuning_episodes": {"n": n_episodes, "first_seed": TUNING_SEED},
        "env_kwargs": {k: v for k, v in kw.items() if isinstance(v, (int, float, str))},
        "policy_decimation": int(policy.env_kwargs.get("decimation", 1)),
        "median_multipliers": dict(zip(LOOPS, np.round(np.exp(log_mult), 4).tolist())),
        "alpha": alpha,
        "alpha_multipliers": dict(zip(LOOPS, np.round(np.exp(alpha * log_mult), 4).tolist())),
        "search_steps": steps,
        "multipliers": dict(zip(LOOPS, np.round(np.exp(log_scale), 4).tolist())),
        "tuning_ise_position_mean": {"paper": paper_summary["ise_position_mean"], name: s["ise_position_mean"]},
        "tuning_failure_rate": {"paper": paper_summary["failure_rate"], name: s["failure_rate"]},
        "search": [{"alpha": a, "ise_position_mean": c["ise_position_mean"], "failure_rate": c["failure_rate"]}
                   for a, _, c in candidates],
        "how": "from PPO gains",
        "quadflc_version": quadflc_version(),
    }
    # the compute: the source model's training and this search (its env steps are not counted: a few
    # hundred short episodes)
    provenance["wall_time_s"] = round(float(policy.meta.get("wall_time_s") or 0.0) + time.perf_counter() - t0, 1)
    provenance["cpu_time_s"] = round(float(policy.meta.get("cpu_time_s") or 0.0) + time.process_time() - c0, 1)
    decimation = int(policy.env_kwargs.get("decimation", 1))
    provenance["env_steps"] = int(policy.meta.get("num_timesteps") or 0) * decimation
    out = Path(out) if out is not None else GAIN_SET_DIR / f"{name}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    best.to_json(out, **provenance)
    return best, provenance


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", type=Path, help="a gains-mode model (.zip with its .json beside it)")
    parser.add_argument("--episodes", type=int, default=64, help="tuning episodes (default 64)")
    parser.add_argument("--out", type=Path, default=None, help="output JSON (default baselines/gain_sets/tuned.json)")
    args = parser.parse_args(argv)
    import shlex
    import sys

    command = "python -m train.tune_gains " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    gains, prov = tune(args.model, args.episodes, args.out, command=command)
    print(f"multipliers {prov['multipliers']} (alpha {prov['alpha']}); tuning ISE {prov['tuning_ise_position_mean']}")


if __name__ == "__main__":
    main()
