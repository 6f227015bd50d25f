"""Train SB3 PPO on QuadFLC-v0: PPO tunes the FLC's gains, corrects its outputs, or replaces it.

    from train.config import TrainConfig
    from train.ppo import train, resume
    model_path = train(TrainConfig(mode="gains", seed=0, run_dir="runs/gains"))
    model_path = resume("runs/gains")            # after an interruption: same total budget

or ``quadflc train gains --seed 0 --run-dir runs/gains``.  The run directory is locked first (one
writer per run: :mod:`train.rundir`); the config, the hyperparameters and their resource bounds
(:mod:`train.limits`) are checked, and the envs and the model built, before anything is written
in it; it then holds::

    config.json        the TrainConfig            hyperparams.yml  PPO and env settings used
    run.json           seed, package versions, command line and wall time (s, as measured) of each session
    checkpoints/       ckpt_<env steps>/ folders, each written whole (temp folder + os.replace)
    evaluations.csv    the held-out evaluation during training      tb/  TensorBoard logs
    model.zip + model.json            the final model (or the one saved on Ctrl-C)
    best_model.zip + best_model.json  the model with the best held-out evaluation

A checkpoint is taken at the start of a rollout and holds everything the rest of the run depends
on, so a resumed run reproduces the uninterrupted run exactly.  It contains no pickle:

    state.json      counters, the callback's state, SB3's episode buffers, VecNormalize's counts,
                    the generator states (each env's, numpy's legacy global one, random's,
                    the action space's) and the held-out score of the evaluation at that step
    arrays.npz      numpy arrays, read with allow_pickle=False: the last observations, the env
                    batch's arrays (physics, FLC memories, references, accumulators, scratch),
                    VecNormalize's running statistics and returns, the torch generator state
    policy.pth, optimizer.pth    the state dicts, read with torch.load(weights_only=True)

Resuming builds the envs and the model again from ``config.json`` and ``hyperparams.yml`` (JSON
and YAML read with ``yaml.safe_load``, size-bounded), checks every file, array and number of the
checkpoint against them (:mod:`train.resume_checks`: a refused one is ``cannot resume: FILE: what
is wrong``) and puts that state back by assignment.  Checkpoints are
taken every ``checkpoint_freq`` env steps and whenever a held-out evaluation beats every earlier
one; after each, all but the newest ``keep_checkpoints`` and the best-scored one are deleted.
"""

from __future__ import annotations

import csv
import io
import json
import os
import random
import shlex
import shutil
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from quad_env._files import atomic_write_bytes, read_bounded, read_json_object
from quad_env._validation import check_seed
from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from quad_env.scenarios import TaskDistribution
from train.config import (
    ANCHORED_POLICY,
    TrainConfig,
    check_hyperparams,
    env_kwargs,
    learning_rate,
    policy_class_name,
    policy_kwargs,
    training_distribution,
)
from train.evaluate import Contender, Episode, episode_set, evaluate, summarize
from train.features import raw_adapter, wrap_train_env
from train.limits import check_run_resources
from train.models import PPOPolicy, library_versions, obs_stats, save_model
from train.policies import AnchoredMlpPolicy, sync_anchor
from train.progress import progress
from train.resume_checks import DERIVED_BATCH_ARRAYS, SCRATCH_BATCH_ARRAYS, CheckpointError, read_checkpoint
from train.rundir import RunLock

CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_FORMAT = 1
CHECKPOINT_FILES = ("state.json", "arrays.npz", "policy.pth", "optimizer.pth")


# 1. the environments -----------------------------------------------------------------------------
def make_train_env(mode: str, hp: dict[str, Any], seed: int):
    """QuadFLCSB3VecEnv of ``hp["num_envs"]`` envs (env i seeded ``seed + i``), in the training
    wrappers of ``hp["wrappers"]`` (train/features.py) and in VecNormalize if the
    hyperparameters ask for it."""
    venv = QuadFLCSB3VecEnv(num_envs=hp["num_envs"], **env_kwargs(mode, hp["env"]))
    venv.seed(seed)
    venv = wrap_train_env(venv, hp.get("wrappers"))
    if hp.get("normalize"):
        return VecNormalize(venv, **hp["normalize"])
    return venv


def heldout_episodes(config: TrainConfig, hp: dict[str, Any]) -> list[Episode]:
    """The fixed evaluation episodes of a run: tasks of the training distribution (the env section's
    ``scenario`` when it is a task distribution, else the default random task) with the training
    vehicle randomisation, seeds ``eval_seed ..``; the same for every evaluation of the run."""
    kw = env_kwargs(config.mode, hp["env"])
    task = kw["scenario"] if isinstance(kw.get("scenario"), TaskDistribution) else "random"
    return episode_set(task, config.eval_episodes, config.eval_seed, param_randomization=kw.get("param_randomization"))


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
        # training wall time (s) before this call to learn (a resumed run goes on from its checkpoint's)
        self.elapsed_before = float(state.get("elapsed_s", 0.0))
        self.cpu_before = float(state.get("cpu_s", 0.0))
        self.session_start = time.perf_counter()
        self.session_cpu_start = time.process_time()
        # the paper FLC on the same episodes: the reference line of eval/ise_position_mean
        flc = Contender("flc-paper", {"control": "gains"}, lambda env: ZeroPolicy())
        self.flc_ise = state.get("flc_ise") or (summarize(evaluate(flc, self.episodes, self.eval_env_kwargs))["ise_position_mean"]
                                                if self.episodes else None)

    def state(self) -> dict[str, Any]:
        return {"last_checkpoint": self.last_checkpoint, "last_eval": self.last_eval, "best_ise": self.best_ise,
                "history": list(self.history), "flc_ise": self.flc_ise, "elapsed_s": self.elapsed(), "cpu_s": self.cpu_elapsed()}

    def elapsed(self) -> float:
        """Training wall time so far (s), over all sessions of the run."""
        return self.elapsed_before + time.perf_counter() - self.session_start

    def cpu_elapsed(self) -> float:
        """Training CPU time so far (s, every thread of the process), over all sessions of the run."""
        return self.cpu_before + time.process_time() - self.session_cpu_start

    def record(self) -> dict[str, Any]:
        """What a saved model's metadata records of its run: the seed, the distribution trained on
        (whole, train.protocol), the training wrappers, and the wall and CPU time so far."""
        return {"seed": self.config.seed, "training_distribution": training_distribution(self.config.mode, self.hp),
                "wrappers": self.hp.get("wrappers"), "wall_time_s": self.elapsed(), "cpu_time_s": self.cpu_elapsed()}

    def _on_training_start(self) -> None:
        self.session_start = time.perf_counter()
        self.session_cpu_start = time.process_time()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # here the policy has had every update of the steps so far, and no rollout is half-collected
        sync_anchor(self.model.policy, obs_stats(self.model.get_vec_normalize_env()))
        n = self.model.num_timesteps
        score = None
        best_before = self.best_ise
        if self.config.eval_freq and self.config.eval_episodes and n > 0 and n - self.last_eval >= self.config.eval_freq:
            self.last_eval = n
            score = self.run_evaluation()["score"]
        due = self.config.checkpoint_freq and n > 0 and n - self.last_checkpoint >= self.config.checkpoint_freq
        if due:
            self.last_checkpoint = n
        if self.config.checkpoint_freq and (due or (score is not None and score < best_before)):
            save_checkpoint(self.run_dir, self.model, self.state(), score=score)
            rotate_checkpoints(self.run_dir, self.config.keep_checkpoints)

    def current_policy(self) -> PPOPolicy:
        meta = {"mode": self.config.mode, "obs_normalization": obs_stats(self.model.get_vec_normalize_env())}
        return PPOPolicy(self.model, meta, name=f"ppo-{self.config.mode}")

    def run_evaluation(self) -> dict[str, Any]:
        """Score the current policy on the held-out episodes; the row of evaluations.csv, with
        ``score`` (ISE + 100 x failure rate: lower is better) on which the best model is chosen."""
        policy = self.current_policy()
        contender = Contender(policy.name, {"control": self.config.mode}, lambda env: policy)
        summary = summarize(evaluate(contender, self.episodes, self.eval_env_kwargs))
        score = summary["ise_position_mean"] + 100.0 * summary["failure_rate"]
        row = {"num_timesteps": int(self.model.num_timesteps), **summary, "flc_paper_ise_position_mean": self.flc_ise,
               "score": score}
        self.history.append(row)
        for key in ("ise_position_mean", "rmse_position_mean", "failure_rate", "effort_mean"):
            self.logger.record(f"eval/{key}", summary[key])
        self.logger.record("eval/ise_vs_flc_paper", summary["ise_position_mean"] / self.flc_ise)
        write_history(self.run_dir / "evaluations.csv", self.history)
        if score < self.best_ise:
            self.best_ise = score
            save_model(self.model, self.run_dir / "best_model.zip", mode=self.config.mode, env_kwargs=self.hp["env"],
                       vec_normalize=self.model.get_vec_normalize_env(), evaluation=row, **self.record())
        return row


class ProgressCallback(BaseCallback):
    """The run's progress in env steps (:mod:`train.progress`: a bar on a terminal, a line every
    10 % and every 30 s elsewhere), from the steps a resumed run had done to its total budget."""

    def __init__(self, description: str, total: int) -> None:
        super().__init__()
        self.bar = progress(description, total, unit="env steps")

    def _on_training_start(self) -> None:
        self.bar.update(completed=self.model.num_timesteps)
        self.bar.start()

    def _on_step(self) -> bool:
        self.bar.update(completed=self.model.num_timesteps)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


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


def _vec_envs(model: PPO) -> tuple[VecNormalize | None, QuadFLCSB3VecEnv]:
    vecnorm = model.get_vec_normalize_env()
    outer = vecnorm.venv if vecnorm is not None else model.get_env()
    try:
        return vecnorm, raw_adapter(outer)
    except TypeError:
        raise TypeError(f"checkpoints cover a QuadFLCSB3VecEnv (optionally wrapped, and in VecNormalize), got {type(outer).__name__}") from None


def _batch_arrays(batch) -> dict[str, np.ndarray]:
    """The env batch's state: every numeric array attribute of ``quad_env.envs.batch.EnvBatch``."""
    return {k: v for k, v in vars(batch).items() if isinstance(v, np.ndarray) and v.dtype.kind in "biuf"}


def _generator_state(space) -> dict[str, Any] | None:
    rng = getattr(space, "_np_random", None)
    return rng.bit_generator.state if rng is not None else None


def checkpoint_payload(model: PPO, callback_state: dict[str, Any], score: float | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The JSON state and the arrays of a checkpoint of ``model`` and its envs (see the module docstring)."""
    vecnorm, raw = _vec_envs(model)
    venv = raw.venv
    batch = venv._batch
    if batch.is_custom.any():
        raise ValueError("cannot checkpoint envs flying user trajectory objects (only JSON and arrays are written); "
                         "train on a scenario name or a TaskDistribution")
    arrays = {f"batch.{k}": v for k, v in _batch_arrays(batch).items()}
    arrays.update({"env.ep_return": raw._ep_return, "env.ep_length": raw._ep_length, "env.autoreset": venv._autoreset})
    for key in ("_last_obs", "_last_episode_starts", "_last_original_obs"):
        value = getattr(model, key, None)
        if value is not None:
            arrays[f"model.{key}"] = np.asarray(value)
    legacy = np.random.get_state()  # noqa: NPY002 - SB3 shuffles with the legacy global generator
    arrays["rng.numpy_keys"] = legacy[1]
    arrays["rng.torch"] = torch.get_rng_state().numpy()
    py_state = random.getstate()
    state: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT,
        "num_timesteps": int(model.num_timesteps),
        "score": score,
        "callback": callback_state,
        "model": {"_n_updates": int(model._n_updates), "_episode_num": int(model._episode_num),
                  "_current_progress_remaining": float(model._current_progress_remaining),
                  "ep_info_buffer": list(model.ep_info_buffer or []), "ep_success_buffer": list(model.ep_success_buffer or [])},
        "env": {"t_start": raw._t_start, "has_reset": {"adapter": bool(getattr(raw, "_has_reset", True)), "vector": bool(venv._has_reset)},
                "generators": [rng.bit_generator.state for rng in venv._rngs]},
        "rng": {"numpy": [legacy[0], *legacy[2:]], "random": [py_state[0], list(py_state[1]), py_state[2]],
                "action_space": _generator_state(model.action_space), "observation_space": _generator_state(model.observation_space)},
        "vec_normalize": None,
    }
    if vecnorm is not None:
        arrays.update({"vecnorm.obs_mean": vecnorm.obs_rms.mean, "vecnorm.obs_var": vecnorm.obs_rms.var,
                       "vecnorm.ret_mean": vecnorm.ret_rms.mean, "vecnorm.ret_var": vecnorm.ret_rms.var,
                       "vecnorm.returns": vecnorm.returns})
        for key in ("old_obs", "old_reward"):
            if isinstance(getattr(vecnorm, key, None), np.ndarray):
                arrays[f"vecnorm.{key}"] = getattr(vecnorm, key)
        state["vec_normalize"] = {"obs_count": float(vecnorm.obs_rms.count), "ret_count": float(vecnorm.ret_rms.count)}
    return state, arrays


def save_checkpoint(run_dir: Path, model: PPO, callback_state: dict[str, Any], score: float | None = None) -> Path:
    """The folder ``checkpoints/ckpt_<steps>`` with everything a resume needs (no pickle): written
    in a temporary folder beside it, then renamed, so a checkpoint folder is always complete."""
    state, arrays = checkpoint_payload(model, callback_state, score)
    ckpt_dir = Path(run_dir) / CHECKPOINT_DIR
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    final = ckpt_dir / f"ckpt_{model.num_timesteps:012d}"
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=ckpt_dir))
    try:
        torch.save(model.policy.state_dict(), tmp / "policy.pth")
        torch.save(model.policy.optimizer.state_dict(), tmp / "optimizer.pth")
        np.savez(tmp / "arrays.npz", **arrays)
        (tmp / "state.json").write_text(json.dumps(state, indent=1) + "\n")
        for name in CHECKPOINT_FILES:
            with open(tmp / name, "rb") as fh:
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o755)  # mkdtemp makes it private; a checkpoint is an ordinary folder
        if final.exists():  # (the same step checkpointed again: the new one replaces it whole)
            old = final.with_name(f".{final.name}.old")
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def checkpoints(run_dir: Path) -> list[Path]:
    """The complete checkpoint folders of a run, oldest first (temporary folders of an interrupted
    save start with a dot and are not listed)."""
    d = Path(run_dir) / CHECKPOINT_DIR
    return sorted(p for p in d.glob("ckpt_*") if p.is_dir() and (p / "state.json").is_file())


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint with the most env steps."""
    found = checkpoints(run_dir)
    return found[-1] if found else None


def rotate_checkpoints(run_dir: Path, keep: int) -> list[Path]:
    """Delete every checkpoint but the newest ``keep`` and the one with the best (lowest) held-out
    score, and any temporary folder an interrupted save left; returns the deleted checkpoints."""
    found = checkpoints(run_dir)
    scored = [(json.loads((p / "state.json").read_text()).get("score"), p) for p in found]
    scored = [(s, p) for s, p in scored if s is not None]
    kept = set(found[-keep:]) | ({min(scored, key=lambda sp: sp[0])[1]} if scored else set())
    deleted = [p for p in found if p not in kept]
    for p in deleted:
        shutil.rmtree(p)
    for tmp in (Path(run_dir) / CHECKPOINT_DIR).glob(".ckpt_*"):
        shutil.rmtree(tmp, ignore_errors=True)
    return deleted


def load_checkpoint(path: Path, model: PPO, config: TrainConfig, hp: dict[str, Any]) -> dict[str, Any]:
    """Put the checkpoint at ``path`` back into ``model`` (built by :func:`build_model` for the run
    of ``config`` and ``hp``) and its envs, by assignment; returns the callback state.  Unpickles
    nothing, and assigns nothing before every file, array and number of the checkpoint has been
    checked against the run (:func:`train.resume_checks.read_checkpoint`; CheckpointError)."""
    path = Path(path)
    missing = [name for name in CHECKPOINT_FILES if not (path / name).is_file()]
    if missing:
        raise CheckpointError(path, f"is not a checkpoint folder (missing {missing})")
    vecnorm, raw = _vec_envs(model)
    ckpt = read_checkpoint(path, model, config, hp, vecnorm, raw)
    state, arrays = ckpt.state, ckpt.arrays
    model.policy.load_state_dict(ckpt.policy)
    model.policy.optimizer.load_state_dict(ckpt.optimizer)
    model.num_timesteps = int(state["num_timesteps"])
    m = state["model"]
    model._n_updates, model._episode_num = m["_n_updates"], m["_episode_num"]
    model._current_progress_remaining = m["_current_progress_remaining"]
    model.ep_info_buffer = deque(m["ep_info_buffer"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(m["ep_success_buffer"], maxlen=model._stats_window_size)
    for key in ("_last_obs", "_last_episode_starts", "_last_original_obs"):
        setattr(model, key, arrays.get(f"model.{key}"))

    venv = raw.venv
    batch = venv._batch
    current = _batch_arrays(batch)
    for key, value in arrays.items():
        key = key.removeprefix("batch.")
        if key not in current or key in DERIVED_BATCH_ARRAYS or key in SCRATCH_BATCH_ARRAYS:
            continue  # (the config's own arrays stay; the kernels rebuild their scratch: see reload below)
        restored = np.array(value, dtype=current[key].dtype)  # (a copy: the stored arrays are the npz's)
        restored.flags.writeable = current[key].flags.writeable
        setattr(batch, key, restored)
    batch.reload[:] = True  # (every env's parameters and trajectory go into the kernels' scratch again)
    raw._ep_return, raw._ep_length = arrays["env.ep_return"].copy(), arrays["env.ep_length"].copy()
    venv._autoreset = arrays["env.autoreset"].copy()
    raw._t_start = state["env"]["t_start"]
    venv._has_reset = state["env"]["has_reset"]["vector"]
    if hasattr(raw, "_has_reset"):  # (the adapter refuses to step before a reset)
        raw._has_reset = state["env"]["has_reset"]["adapter"]
    for rng, gen_state in zip(venv._rngs, state["env"]["generators"]):
        rng.bit_generator.state = gen_state
    venv._generator_list = None  # (the typed list of the compiled resets is built again from them)
    if vecnorm is not None:
        vn = state["vec_normalize"]
        vecnorm.obs_rms.mean, vecnorm.obs_rms.var = arrays["vecnorm.obs_mean"].copy(), arrays["vecnorm.obs_var"].copy()
        vecnorm.ret_rms.mean, vecnorm.ret_rms.var = arrays["vecnorm.ret_mean"].copy(), arrays["vecnorm.ret_var"].copy()
        vecnorm.obs_rms.count, vecnorm.ret_rms.count = vn["obs_count"], vn["ret_count"]
        vecnorm.returns = arrays["vecnorm.returns"].copy()
        for key in ("old_obs", "old_reward"):
            if f"vecnorm.{key}" in arrays:
                setattr(vecnorm, key, arrays[f"vecnorm.{key}"].copy())

    # building the model seeded the generators with the run's seed; put back the checkpoint's states
    rng = state["rng"]
    torch.set_rng_state(torch.from_numpy(arrays["rng.torch"].copy()))
    np.random.set_state((rng["numpy"][0], arrays["rng.numpy_keys"], *rng["numpy"][1:]))  # noqa: NPY002
    random.setstate((rng["random"][0], tuple(rng["random"][1]), rng["random"][2]))
    for key, space in (("action_space", model.action_space), ("observation_space", model.observation_space)):
        if rng[key] is not None and getattr(space, "_np_random", None) is not None:
            space._np_random.bit_generator.state = rng[key]
    return state["callback"]


# 3. the run record ----------------------------------------------------------------------------------
def _run_record(path: Path) -> dict[str, Any]:
    record = read_json_object(path, "run record", RUN_FILE_BYTES)
    if not isinstance(record.get("sessions"), list):
        raise ValueError(f"{path}: the run record must hold a list of sessions")
    return record


def record_session(run_dir: Path, config: TrainConfig, event: str, **extra) -> None:
    path = run_dir / "run.json"
    record = _run_record(path) if path.exists() else {"seed": config.seed, "mode": config.mode, "sessions": []}
    record["sessions"].append({"event": event, "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
                               "command": shlex.join(sys.argv), "versions": library_versions(), **extra})
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode())


def update_last_session(run_dir: Path, **extra) -> None:
    path = run_dir / "run.json"
    record = _run_record(path)
    if not record["sessions"] or not isinstance(record["sessions"][-1], dict):
        raise ValueError(f"{path}: the run record has no session to update")
    record["sessions"][-1].update(extra)
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode())


# 4. training ----------------------------------------------------------------------------------------
def build_model(config: TrainConfig, hp: dict[str, Any], env) -> PPO:
    # one torch thread, from the weights' initialisation on: a small MLP gains nothing from more, and
    # the orthogonal initialisation's QR differs in its last bits with the thread count, so a run is
    # reproducible on any machine whatever OMP_NUM_THREADS says
    torch.set_num_threads(1)
    ppo_kw = dict(hp["ppo"])
    pk = policy_kwargs(ppo_kw.pop("policy_kwargs", None))
    if "learning_rate" in ppo_kw:
        ppo_kw["learning_rate"] = learning_rate(ppo_kw["learning_rate"])
    tb = str(config.run_dir / "tb") if config.tensorboard else None
    policy = AnchoredMlpPolicy if policy_class_name(pk) == ANCHORED_POLICY else "MlpPolicy"
    return PPO(policy, env, seed=config.seed, policy_kwargs=pk, tensorboard_log=tb, device="cpu",
               verbose=config.verbose, **ppo_kw)


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``model.learn``, after the model so far was saved as ``model_path``."""

    def __init__(self, model_path: Path) -> None:
        super().__init__(str(model_path))
        self.model_path = model_path


def train(config: TrainConfig) -> Path:
    """Train a new run in ``config.run_dir`` (which must not hold a run yet); returns the model path.

    The run folder is locked first (:class:`train.rundir.RunLock`: one writer per run folder,
    RunDirInUseError for a second one) and stays locked until the run ends.  Everything that can
    refuse the run (the config, the hyperparameters, their resource bounds, the envs, the model
    and the reference evaluation) happens before anything is written in it; a refused run leaves
    no folder behind."""
    with RunLock(config.run_dir):
        return _train(config)


def _train(config: TrainConfig) -> Path:
    run_dir = config.run_dir
    if (run_dir / "config.json").exists():
        raise FileExistsError(f"{run_dir} already holds a run; resume it (quadflc train --resume {run_dir}) "
                              "or pick another --run-dir")
    check_seed("seed", config.seed)  # (the envs' rule: an int or a NumPy integer >= 0)
    hp = config.hyperparams()
    check_run_resources(config, hp, f"hyperparameters of mode {config.mode!r}")
    env = make_train_env(config.mode, hp, config.seed)
    model = build_model(config, hp, env)
    callback = TrainingCallback(run_dir, config, hp)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(run_dir / "config.json", (json.dumps(config.to_dict(), indent=2) + "\n").encode())
    atomic_write_bytes(run_dir / "hyperparams.yml", yaml.safe_dump({config.mode: hp}, sort_keys=False).encode())
    record_session(run_dir, config, "start")
    return _learn(model, config, hp, callback, hp["total_timesteps"], reset=True)


class RunSetupError(ValueError):
    """A run that cannot be resumed as stored (its config, hyperparameters or checkpoint):
    ``"cannot resume: FILE: what is wrong"``."""


#: the largest config.json and hyperparams.yml of a run read on resume (bytes)
RUN_FILE_BYTES = 1 << 20


def read_run_files(run_dir: Path) -> tuple[TrainConfig, dict[str, Any]]:
    """The TrainConfig of ``run_dir/config.json`` and the hyperparameters of
    ``run_dir/hyperparams.yml``, checked as a new run's are; RunSetupError naming the file."""
    file = run_dir / "config.json"
    try:
        data = read_json_object(file, "run config", RUN_FILE_BYTES)
        config = TrainConfig.from_dict(data)
        config.run_dir = run_dir
        check_seed("seed", config.seed)
        file = run_dir / "hyperparams.yml"
        try:
            text = read_bounded(file, RUN_FILE_BYTES, "hyperparameter file").decode("utf-8")
            hp = yaml.safe_load(text)
        except OSError as exc:
            raise ValueError(f"cannot be read ({exc.strerror or exc})") from None
        except (UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ValueError(f"not a hyperparameter file ({' '.join(str(exc).split())[:300]})") from None
        if not isinstance(hp, dict) or not isinstance(hp.get(config.mode), dict):
            raise ValueError(f"must hold a mapping of the run's mode {config.mode!r}")
        hp = hp[config.mode]
        check_hyperparams(config.mode, hp, f"[{config.mode}]")
        check_run_resources(config, hp, f"[{config.mode}]")
    except (ValueError, TypeError, KeyError) as exc:
        message = " ".join(str(exc).split()).removeprefix(f"{file}: ")
        raise RunSetupError(f"cannot resume: {file}: {message}") from exc
    return config, hp


def resume(run_dir: Path | str, checkpoint: Path | None = None) -> Path:
    """Continue the run in ``run_dir`` from its latest checkpoint up to its total budget.

    The run folder is locked first, as by :func:`train`.  The checkpoint is checked whole against
    the run before anything of it is used (:mod:`train.resume_checks`); a refused one is a
    RunSetupError ``"cannot resume: FILE: what is wrong"``."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run folder")
    with RunLock(run_dir, create=False):
        return _resume(run_dir, checkpoint)


def _resume(run_dir: Path, checkpoint: Path | None) -> Path:
    config, hp = read_run_files(run_dir)
    checkpoint = checkpoint or latest_checkpoint(run_dir)
    if checkpoint is None:
        pickles = sorted(p.name for p in (run_dir / CHECKPOINT_DIR).glob("ckpt_*.pkl"))
        if pickles:
            raise FileNotFoundError(f"{run_dir} has only pickle checkpoints ({', '.join(pickles)}); they are never "
                                    "unpickled: start the run again")
        raise FileNotFoundError(f"{run_dir} has no checkpoint to resume from (none written yet); start it again")
    env = make_train_env(config.mode, hp, config.seed)
    model = build_model(config, hp, env)
    try:
        cb_state = load_checkpoint(checkpoint, model, config, hp)
    except CheckpointError as exc:
        raise RunSetupError(f"cannot resume: {exc}") from exc
    callback = TrainingCallback(run_dir, config, hp, cb_state)
    record_session(run_dir, config, "resume", checkpoint=checkpoint.name, from_timesteps=int(model.num_timesteps))
    remaining = hp["total_timesteps"] - model.num_timesteps
    return _learn(model, config, hp, callback, remaining, reset=False)


def _learn(model: PPO, config: TrainConfig, hp: dict[str, Any], callback: TrainingCallback, steps: int, reset: bool) -> Path:
    run_dir = config.run_dir
    t0 = time.perf_counter()
    final = run_dir / "model.zip"
    bar = ProgressCallback(f"training {config.mode} ({run_dir})", int(hp["total_timesteps"])) if config.progress_bar else None
    try:
        if steps > 0:
            model.learn(steps, callback=[callback] + ([bar] if bar is not None else []), reset_num_timesteps=reset,
                        tb_log_name="ppo")
    except KeyboardInterrupt:
        save_model(model, final, mode=config.mode, env_kwargs=hp["env"], vec_normalize=model.get_vec_normalize_env(),
                   interrupted=True, **callback.record())
        update_last_session(run_dir, wall_time_s=time.perf_counter() - t0, interrupted_at=int(model.num_timesteps))
        raise TrainingInterrupted(final) from None
    finally:
        if bar is not None:
            bar.bar.close(ok=False)  # (a run that ended normally closed it already)
    evaluation = callback.run_evaluation() if config.eval_episodes and steps > 0 else None
    save_model(model, final, mode=config.mode, env_kwargs=hp["env"], vec_normalize=model.get_vec_normalize_env(),
               evaluation=evaluation, **callback.record())
    update_last_session(run_dir, wall_time_s=time.perf_counter() - t0, finished_at=int(model.num_timesteps))
    return final
