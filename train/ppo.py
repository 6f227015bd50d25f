"""Train SB3 PPO on QuadFLC-v0: PPO tunes the FLC's gains, corrects its outputs, or replaces it.

    from train.config import TrainConfig
    from train.ppo import train, resume
    model_path = train(TrainConfig(mode="gains", seed=0, run_dir="runs/gains"))
    model_path = resume("runs/gains")            # after an interruption: same total budget

or ``quadflc train gains --seed 0 --run-dir runs/gains``.  A run directory holds::

    config.json        the TrainConfig            hyperparams.yml  PPO and env settings used
    run.json           seed, package versions, command line and wall time of each session
    checkpoints/       ckpt_<env steps>.pkl, written atomically (temp file + os.replace)
    evaluations.csv    the held-out evaluation during training      tb/  TensorBoard logs
    model.zip + model.json            the final model (or the one saved on Ctrl-C)
    best_model.zip + best_model.json  the model with the best held-out evaluation

A checkpoint is taken at the start of a rollout and holds everything the rest of the run depends
on (the PPO zip with its last observation, the envs' physics and random generators, VecNormalize's
statistics, torch/numpy/random generator states), so a resumed run reproduces the uninterrupted
run exactly.  Checkpoints are pickles: resume only your own runs.
"""

from __future__ import annotations

import csv
import io
import json
import pickle
import platform
import random
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from train.config import TrainConfig, env_kwargs, policy_kwargs
from train.evaluate import Contender, Episode, episode_set, evaluate, summarize
from train.models import PPOPolicy, atomic_write_bytes, obs_stats, package_version, quadflc_version, save_model

CHECKPOINT_DIR = "checkpoints"
VERSIONED_PACKAGES = ("numpy", "numba", "gymnasium", "stable_baselines3", "torch", "quadflc")


# 1. the environments -----------------------------------------------------------------------------
def make_train_env(mode: str, hp: dict[str, Any], seed: int) -> VecNormalize | QuadFLCSB3VecEnv:
    """QuadFLCSB3VecEnv of ``hp["num_envs"]`` envs (env i seeded ``seed + i``), in VecNormalize
    if the hyperparameters ask for it."""
    venv = QuadFLCSB3VecEnv(num_envs=hp["num_envs"], **env_kwargs(mode, hp["env"]))
    venv.seed(seed)
    if hp.get("normalize"):
        return VecNormalize(venv, **hp["normalize"])
    return venv


def heldout_episodes(config: TrainConfig, hp: dict[str, Any]) -> list[Episode]:
    """The fixed evaluation episodes of a run: random tasks with the training vehicle randomisation,
    seeds ``eval_seed ..``; the same for every evaluation of the run."""
    pr = env_kwargs(config.mode, hp["env"]).get("param_randomization")
    return episode_set("random", config.eval_episodes, config.eval_seed, param_randomization=pr)


def shared_env_kwargs(mode: str, hp: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs of evaluation (those of training without the task and vehicle, which the
    episodes set, and without ``control``, which the contender sets)."""
    kw = env_kwargs(mode, hp["env"])
    for key in ("control", "scenario", "param_randomization", "params"):
        kw.pop(key, None)
    return kw


# 2. evaluation and checkpoints during training ------------------------------------------------------
class TrainingCallback(BaseCallback):
    """Held-out evaluations and checkpoints (both at rollout start) on fixed schedules
    of env steps, so an interrupted and resumed run checkpoints and evaluates where the
    uninterrupted run does."""

    def __init__(self, run_dir: Path, config: TrainConfig, hp: dict[str, Any], state: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.run_dir = run_dir
        self.config = config
        self.hp = hp
        self.episodes = heldout_episodes(config, hp)
        self.eval_env_kwargs = shared_env_kwargs(config.mode, hp)
        state = state or {}
        self.last_checkpoint = state.get("last_checkpoint", 0)
        self.last_eval = state.get("last_eval", 0)
        self.best_ise = state.get("best_ise", float("inf"))
        self.history: list[dict[str, Any]] = state.get("history", [])
        # the paper FLC on the same episodes: the reference line of eval/ise_position_mean
        flc = Contender("flc-paper", {"control": "gains"}, lambda env: ZeroPolicy())
        self.flc_ise = state.get("flc_ise") or (summarize(evaluate(flc, self.episodes, self.eval_env_kwargs))["ise_position_mean"]
                                                if self.episodes else None)

    def state(self) -> dict[str, Any]:
        return {"last_checkpoint": self.last_checkpoint, "last_eval": self.last_eval, "best_ise": self.best_ise,
                "history": list(self.history), "flc_ise": self.flc_ise}

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # here the policy has had every update of the steps so far, and no rollout is half-collected
        n = self.model.num_timesteps
        if self.config.eval_freq and self.config.eval_episodes and n > 0 and n - self.last_eval >= self.config.eval_freq:
            self.last_eval = n
            self.run_evaluation()
        if self.config.checkpoint_freq and n > 0 and n - self.last_checkpoint >= self.config.checkpoint_freq:
            self.last_checkpoint = n
            save_checkpoint(self.run_dir, self.model, self.state())

    def current_policy(self) -> PPOPolicy:
        meta = {"mode": self.config.mode, "obs_normalization": obs_stats(self.model.get_vec_normalize_env())}
        return PPOPolicy(self.model, meta, name=f"ppo-{self.config.mode}")

    def run_evaluation(self) -> dict[str, Any]:
        policy = self.current_policy()
        contender = Contender(policy.name, {"control": self.config.mode}, lambda env: policy)
        summary = summarize(evaluate(contender, self.episodes, self.eval_env_kwargs))
        row = {"num_timesteps": int(self.model.num_timesteps), **summary, "flc_paper_ise_position_mean": self.flc_ise}
        self.history.append(row)
        for key in ("ise_position_mean", "rmse_position_mean", "failure_rate", "effort_mean"):
            self.logger.record(f"eval/{key}", summary[key])
        self.logger.record("eval/ise_vs_flc_paper", summary["ise_position_mean"] / self.flc_ise)
        write_history(self.run_dir / "evaluations.csv", self.history)
        score = summary["ise_position_mean"] + 100.0 * summary["failure_rate"]
        if score < self.best_ise:
            self.best_ise = score
            save_model(self.model, self.run_dir / "best_model.zip", mode=self.config.mode, env_kwargs=self.hp["env"],
                       vec_normalize=self.model.get_vec_normalize_env(), seed=self.config.seed, evaluation=row)
        return row


class ZeroPolicy:
    """The zero action: the FLC with the env's base gains in a ``gains`` or ``residual`` env."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        return np.zeros((*obs.shape[:-1], 6), dtype=np.float32), state


def write_history(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())


def save_checkpoint(run_dir: Path, model: PPO, callback_state: dict[str, Any]) -> Path:
    """One file ``checkpoints/ckpt_<steps>.pkl`` with everything a resume needs, written atomically."""
    buf = io.BytesIO()
    model.save(buf)
    env = model.get_env()
    vecnorm = model.get_vec_normalize_env()
    raw_env = vecnorm.venv if vecnorm is not None else env
    payload = {
        "num_timesteps": int(model.num_timesteps),
        "model_zip": buf.getvalue(),
        "env": pickle.dumps(raw_env),
        # VecNormalize pickles without its venv and without the running returns of the reward scaling
        "vec_normalize": pickle.dumps(vecnorm) if vecnorm is not None else None,
        "vec_normalize_returns": vecnorm.returns.copy() if vecnorm is not None else None,
        # SB3's zip does not keep these; without them learn() would reset the envs
        "last_obs": {k: getattr(model, k, None) for k in ("_last_obs", "_last_episode_starts", "_last_original_obs")},
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate()},  # noqa: NPY002 - SB3 shuffles with the legacy global generator
        "callback": callback_state,
    }
    path = Path(run_dir) / CHECKPOINT_DIR / f"ckpt_{model.num_timesteps:012d}.pkl"
    atomic_write_bytes(path, pickle.dumps(payload))
    return path


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint with the most env steps (temporary files of an interrupted save are ignored)."""
    files = sorted((Path(run_dir) / CHECKPOINT_DIR).glob("ckpt_*.pkl"))
    return files[-1] if files else None


def load_checkpoint(path: Path, device: str = "cpu") -> tuple[PPO, dict[str, Any]]:
    payload = pickle.loads(Path(path).read_bytes())
    raw_env = pickle.loads(payload["env"])
    env = raw_env
    if payload["vec_normalize"] is not None:
        env = pickle.loads(payload["vec_normalize"])
        env.set_venv(raw_env)
        env.returns = payload["vec_normalize_returns"]
    model = PPO.load(io.BytesIO(payload["model_zip"]), env=env, device=device)
    for key, value in payload["last_obs"].items():
        setattr(model, key, value)
    # PPO.load re-seeds the generators with the run's seed; put back the states of the checkpoint
    torch.set_rng_state(payload["rng"]["torch"])
    np.random.set_state(payload["rng"]["numpy"])  # noqa: NPY002
    random.setstate(payload["rng"]["random"])
    return model, payload["callback"]


# 3. the run record ----------------------------------------------------------------------------------
def versions() -> dict[str, str | None]:
    v: dict[str, str | None] = {name: package_version(name) for name in VERSIONED_PACKAGES}
    v["quadflc"] = quadflc_version()
    v["python"] = platform.python_version()
    return v


def record_session(run_dir: Path, config: TrainConfig, event: str, **extra) -> None:
    path = run_dir / "run.json"
    record = json.loads(path.read_text()) if path.exists() else {"seed": config.seed, "mode": config.mode, "sessions": []}
    record["sessions"].append({"event": event, "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
                               "command": shlex.join(sys.argv), "versions": versions(), **extra})
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode())


def update_last_session(run_dir: Path, **extra) -> None:
    path = run_dir / "run.json"
    record = json.loads(path.read_text())
    record["sessions"][-1].update(extra)
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode())


# 4. training ----------------------------------------------------------------------------------------
def build_model(config: TrainConfig, hp: dict[str, Any], env) -> PPO:
    ppo_kw = dict(hp["ppo"])
    pk = policy_kwargs(ppo_kw.pop("policy_kwargs", None))
    tb = str(config.run_dir / "tb") if config.tensorboard else None
    return PPO("MlpPolicy", env, seed=config.seed, policy_kwargs=pk, tensorboard_log=tb, device="cpu",
               verbose=config.verbose, **ppo_kw)


def train(config: TrainConfig) -> Path:
    """Train a new run in ``config.run_dir`` (which must not hold a run yet); returns the model path."""
    run_dir = config.run_dir
    if (run_dir / "config.json").exists():
        raise FileExistsError(f"{run_dir} already holds a run; resume it (quadflc train --resume {run_dir}) "
                              "or pick another --run-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    hp = config.hyperparams()
    (run_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    (run_dir / "hyperparams.yml").write_text(yaml.safe_dump({config.mode: hp}, sort_keys=False))
    record_session(run_dir, config, "start")
    env = make_train_env(config.mode, hp, config.seed)
    model = build_model(config, hp, env)
    return _learn(model, config, hp, TrainingCallback(run_dir, config, hp), hp["total_timesteps"], reset=True)


def resume(run_dir: Path | str, checkpoint: Path | None = None) -> Path:
    """Continue the run in ``run_dir`` from its latest checkpoint up to its total budget."""
    run_dir = Path(run_dir)
    config = TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
    config.run_dir = run_dir
    hp = yaml.safe_load((run_dir / "hyperparams.yml").read_text())[config.mode]
    checkpoint = checkpoint or latest_checkpoint(run_dir)
    if checkpoint is None:
        raise FileNotFoundError(f"{run_dir} has no checkpoint to resume from (none written yet); start it again")
    model, cb_state = load_checkpoint(checkpoint)
    if config.tensorboard:
        model.tensorboard_log = str(run_dir / "tb")
    record_session(run_dir, config, "resume", checkpoint=checkpoint.name, from_timesteps=int(model.num_timesteps))
    remaining = hp["total_timesteps"] - model.num_timesteps
    return _learn(model, config, hp, TrainingCallback(run_dir, config, hp, cb_state), remaining, reset=False)


def _learn(model: PPO, config: TrainConfig, hp: dict[str, Any], callback: TrainingCallback, steps: int, reset: bool) -> Path:
    torch.set_num_threads(1)  # a small MLP: threads only add contention (and non-determinism)
    run_dir = config.run_dir
    t0 = time.perf_counter()
    final = run_dir / "model.zip"
    try:
        if steps > 0:
            model.learn(steps, callback=callback, reset_num_timesteps=reset, progress_bar=config.progress_bar,
                        tb_log_name="ppo")
    except KeyboardInterrupt:
        save_model(model, final, mode=config.mode, env_kwargs=hp["env"], vec_normalize=model.get_vec_normalize_env(),
                   seed=config.seed, interrupted=True)
        update_last_session(run_dir, wall_time_s=round(time.perf_counter() - t0, 1), interrupted_at=int(model.num_timesteps))
        raise
    evaluation = callback.run_evaluation() if config.eval_episodes and steps > 0 else None
    save_model(model, final, mode=config.mode, env_kwargs=hp["env"], vec_normalize=model.get_vec_normalize_env(),
               seed=config.seed, evaluation=evaluation, wall_time_s=round(time.perf_counter() - t0, 1))
    update_last_session(run_dir, wall_time_s=round(time.perf_counter() - t0, 1), finished_at=int(model.num_timesteps))
    return final
