"""What a checkpoint may hold: every file, array and number of a checkpoint checked against the run
before any of it is used.

A checkpoint folder (:func:`train.ppo.save_checkpoint`) is input like any other file: it may be
truncated, corrupt or crafted, and its arrays go to the compiled core, which trusts shapes and
indices.  :func:`read_checkpoint` therefore reads each file with a size bound and checks it
against the envs and the model built for the run from its ``config.json`` and
``hyperparams.yml``, before anything is assigned:

* ``arrays.npz``: exactly the arrays a checkpoint of this run holds, each with its shape and dtype
  (the env batch's as the freshly built batch has them), read with ``allow_pickle=False`` after
  the zip's member sizes are checked; values in their ranges: states, references, memories,
  accumulators and statistics finite, actions in [-1, 1], observations within their bounds, step
  counters within the episode, termination codes known, vehicles accepted by ``QuadParams``,
  disturbance tables by the disturbance checks, trajectories by ``SineSum``.  Arrays the config
  determines (gains, weights, bounds, hover thrust, limits, rate gains, the index of every env)
  must equal the fresh ones; the kernels' scratch is not restored but rebuilt from the state
  (every env is marked for reloading).
* ``state.json``: exactly the keys a checkpoint writes, each of its type and range, and
  consistent with ``num_timesteps`` (a whole number of rollouts within the run's budget; the
  folder's name; the update count; the progress; the callback's counters and best score); the
  generator states accepted by a scratch generator of the same kind.
* ``policy.pth`` and ``optimizer.pth`` (``torch.load(weights_only=True)``): the state dicts of the
  run's policy and optimizer, every tensor of the same shape and dtype, finite, the optimizer's
  settings those of the run.

Every failure is a :class:`CheckpointError` ``"FILE: what is wrong"``, which
:func:`train.ppo.resume` reports as ``"cannot resume: FILE: what is wrong"``.
"""

from __future__ import annotations

import io
import math
import random
import zipfile
import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from quad_env._files import loads_json, read_bounded

#: the largest state.json read: a base plus a generator state per env
STATE_BASE_BYTES = 4 << 20
STATE_BYTES_PER_ENV = 1024
#: room for the header of each array of arrays.npz (bytes)
NPY_HEADER_BYTES = 4096
#: the arrays of the env batch whose values the config determines: they must equal the fresh ones
DERIVED_BATCH_ARRAYS = ("cc", "u_hover", "limits", "obs_low", "obs_high", "_all", "gains", "weights", "rates")
#: scratch the kernels rebuild: shape and dtype checked, values not restored
SCRATCH_BATCH_ARRAYS = ("scratch", "_sample_scratch", "trace")


class CheckpointError(ValueError):
    """A checkpoint file that does not fit the run: ``"FILE: what is wrong"``."""

    def __init__(self, file: Path, message: str) -> None:
        super().__init__(f"{file}: {' '.join(str(message).split())}")
        self.file = file


@dataclass
class Checkpoint:
    """A checkpoint read and checked by :func:`read_checkpoint`."""

    state: dict[str, Any]
    arrays: dict[str, np.ndarray]
    policy: dict[str, Any]
    optimizer: dict[str, Any]


@dataclass(frozen=True)
class _Spec:
    """An array a checkpoint holds: shape (None entries: any length), dtype, and whether it is required."""

    shape: tuple
    dtype: np.dtype
    required: bool = True

    def nbytes(self, fallback: int) -> int:
        return int(np.prod([fallback if s is None else s for s in self.shape], dtype=np.int64)) * self.dtype.itemsize


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    return _is_number(v) and math.isfinite(v)


# --- the run's expectations -------------------------------------------------------------------------
def _array_specs(model, batch_arrays: dict[str, np.ndarray], vecnorm) -> dict[str, _Spec]:
    n = model.n_envs
    o = int(np.prod(model.observation_space.shape))
    specs = {f"batch.{k}": _Spec(v.shape, v.dtype) for k, v in batch_arrays.items()}
    specs["batch.terms"] = _Spec((n, None, batch_arrays["terms"].shape[2]), batch_arrays["terms"].dtype)
    import torch

    specs.update({
        "env.ep_return": _Spec((n,), np.dtype(np.float64)), "env.ep_length": _Spec((n,), np.dtype(np.int64)),
        "env.autoreset": _Spec((n,), np.dtype(np.bool_)),
        "model._last_obs": _Spec((n, o), np.dtype(np.float32)), "model._last_episode_starts": _Spec((n,), np.dtype(np.bool_)),
        "model._last_original_obs": _Spec((n, o), np.dtype(np.float32), required=vecnorm is not None),
        "rng.numpy_keys": _Spec((624,), np.dtype(np.uint32)),
        "rng.torch": _Spec(tuple(torch.get_rng_state().shape), np.dtype(np.uint8)),
    })  # fmt: skip
    if vecnorm is not None:
        specs.update({
            "vecnorm.obs_mean": _Spec((o,), np.dtype(np.float64)), "vecnorm.obs_var": _Spec((o,), np.dtype(np.float64)),
            "vecnorm.ret_mean": _Spec((), np.dtype(np.float64)), "vecnorm.ret_var": _Spec((), np.dtype(np.float64)),
            "vecnorm.returns": _Spec((n,), np.dtype(np.float64)),
            "vecnorm.old_obs": _Spec((n, o), np.dtype(np.float32), required=False),
            "vecnorm.old_reward": _Spec((n,), np.dtype(np.float32), required=False),
        })  # fmt: skip
    return specs


# --- arrays.npz -------------------------------------------------------------------------------------
def read_arrays(file: Path, specs: dict[str, _Spec], max_terms: int) -> dict[str, np.ndarray]:
    """The arrays of ``file``: exactly the names of ``specs`` (the optional ones may be missing),
    each member no larger than its array plus a header, each of its shape and dtype."""
    try:
        zf = zipfile.ZipFile(file)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CheckpointError(file, f"not a readable npz archive ({exc or type(exc).__name__})") from None
    arrays: dict[str, np.ndarray] = {}
    with zf:
        infos = zf.infolist()
        names = [info.filename for info in infos]
        if len(set(names)) != len(names):
            raise CheckpointError(file, "holds an array name twice")
        for info in infos:
            key = info.filename.removesuffix(".npy")
            spec = specs.get(key)
            if spec is None or not info.filename.endswith(".npy"):
                raise CheckpointError(file, f"holds {info.filename!r}, which no checkpoint of this run has; "
                                            f"it has: {', '.join(sorted(specs))}")
            limit = spec.nbytes(max_terms) + NPY_HEADER_BYTES
            if info.file_size > limit:
                raise CheckpointError(file, f"array {key!r} is {info.file_size:,} bytes; one of shape {spec.shape} "
                                            f"{spec.dtype} takes at most {limit:,}")
            try:
                with zf.open(info) as fh:
                    arr = np.lib.format.read_array(fh, allow_pickle=False)
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError) as exc:
                raise CheckpointError(file, f"array {key!r} is unreadable ({' '.join(str(exc).split())[:200]})") from None
            if arr.dtype != spec.dtype:
                raise CheckpointError(file, f"array {key!r} has dtype {arr.dtype}; this run's is {spec.dtype}")
            if arr.ndim != len(spec.shape) or any(s is not None and a != s for a, s in zip(arr.shape, spec.shape)):
                raise CheckpointError(file, f"array {key!r} has shape {arr.shape}; this run's is "
                                            f"{tuple('K' if s is None else s for s in spec.shape)}")
            arrays[key] = arr
    missing = sorted(k for k, s in specs.items() if s.required and k not in arrays)
    if missing:
        raise CheckpointError(file, f"has no array {', '.join(map(repr, missing))}")
    return arrays


def _all_finite(file: Path, key: str, arr: np.ndarray) -> None:
    if not np.isfinite(arr).all():
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise CheckpointError(file, f"array {key!r} must be finite, has {arr[where]!r} at {where}")


def _within(file: Path, key: str, arr: np.ndarray, low, high) -> None:
    if arr.dtype.kind == "f":
        _all_finite(file, key, arr)
    outside = ~((arr >= low) & (arr <= high))
    if outside.any():
        where = tuple(int(i) for i in np.argwhere(outside)[0])
        lo = np.broadcast_to(low, arr.shape)[where]
        hi = np.broadcast_to(high, arr.shape)[where]
        raise CheckpointError(file, f"array {key!r} must be in [{lo:g}, {hi:g}], has {arr[where]!r} at {where}")


def check_batch_arrays(file: Path, saved: dict[str, np.ndarray], batch) -> None:
    """The env batch's arrays of a checkpoint against the run's freshly built ``batch``."""
    from quad_env._validation import check_terms
    from quad_env.core import CODE_NAMES
    from quad_env.envs.batch import observation_bounds
    from quad_env.params import PARAM_ARRAY_FIELDS
    from quad_env.trajectory import SineSum

    cfg = batch.cfg
    fresh = {k: v for k, v in vars(batch).items() if isinstance(v, np.ndarray) and v.dtype.kind in "biuf"}
    for key in DERIVED_BATCH_ARRAYS:
        if key in saved and not np.array_equal(saved[key], fresh[key]):
            raise CheckpointError(file, f"array 'batch.{key}' differs from the one the run's config gives")
    for key in ("x", "mem", "refs", "acc", "err_int", "_ahead", "reward", "reward_terms", "coefs"):
        _all_finite(file, f"batch.{key}", saved[key])
    n_steps = batch._episode_steps(cfg.task.duration)
    if not (saved["n_steps"] == n_steps).all():
        raise CheckpointError(file, f"array 'batch.n_steps' must be {n_steps} for every env (the run's episode length), "
                                    f"has {saved['n_steps'][saved['n_steps'] != n_steps][0]}")
    _within(file, "batch.step_idx", saved["step_idx"], 0, n_steps)
    _within(file, "batch.codes", saved["codes"], 0, max(CODE_NAMES))
    _within(file, "batch.prev_action", saved["prev_action"], -1.0, 1.0)
    _within(file, "batch.t", saved["t"], 0.0, n_steps * cfg.dt_env * (1 + 1e-9))
    low, high = observation_bounds(cfg)
    _within(file, "batch.obs", saved["obs"], low, high)
    if saved["is_custom"].any():
        raise CheckpointError(file, "array 'batch.is_custom' marks envs flying user trajectories, which a checkpoint never holds")
    for i, row in enumerate(saved["p"]):
        try:
            replace(cfg.params, **dict(zip(PARAM_ARRAY_FIELDS, row.tolist())))
        except (TypeError, ValueError) as exc:
            raise CheckpointError(file, f"array 'batch.p' row {i} is not a vehicle: {exc}") from None
    for i in range(batch.n):
        try:
            check_terms(f"array 'batch.terms' env {i}", saved["terms"][i])
            SineSum(saved["coefs"][i])
        except (TypeError, ValueError) as exc:
            raise CheckpointError(file, str(exc)) from None


def check_arrays(file: Path, arrays: dict[str, np.ndarray], model, vecnorm, batch) -> None:
    """The ranges of the arrays of a checkpoint other than the env batch's."""
    n_steps = batch._episode_steps(batch.cfg.task.duration)
    _all_finite(file, "env.ep_return", arrays["env.ep_return"])
    _within(file, "env.ep_length", arrays["env.ep_length"], 0, n_steps)
    space = model.observation_space
    if vecnorm is not None and vecnorm.norm_obs:
        _within(file, "model._last_obs", arrays["model._last_obs"], -vecnorm.clip_obs, vecnorm.clip_obs)
    else:
        _within(file, "model._last_obs", arrays["model._last_obs"], space.low, space.high)
    if "model._last_original_obs" in arrays:
        _within(file, "model._last_original_obs", arrays["model._last_original_obs"], space.low, space.high)
    for key in ("vecnorm.obs_mean", "vecnorm.ret_mean", "vecnorm.returns", "vecnorm.old_obs", "vecnorm.old_reward"):
        if key in arrays:
            _all_finite(file, key, arrays[key])
    for key in ("vecnorm.obs_var", "vecnorm.ret_var"):
        if key in arrays:
            _within(file, key, arrays[key], 0.0, np.inf)
            _all_finite(file, key, arrays[key])


# --- state.json ------------------------------------------------------------------------------------
def _keys(file: Path, where: str, value: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict) or set(value) != set(keys):
        got = sorted(value) if isinstance(value, dict) else type(value).__name__
        raise CheckpointError(file, f"{where} must have exactly the keys {list(keys)}, has {got}")
    return value


def _int_in(file: Path, where: str, v: Any, low: int, high: int) -> int:
    if not _is_int(v) or not low <= v <= high:
        raise CheckpointError(file, f"{where} must be an integer in [{low}, {high}], has {v!r}"[:300])
    return v


def _scratch_accepts(file: Path, where: str, setter, value: Any) -> None:
    """``setter(value)`` on a scratch generator of the run's kind: its own validation of a state."""
    try:
        setter(value)
    except (TypeError, ValueError, KeyError, OverflowError, RuntimeError, IndexError) as exc:
        raise CheckpointError(file, f"{where} is not a generator state ({' '.join(str(exc).split())[:200]})") from None


def _same_form(value: Any, like: Any) -> bool:
    """``value`` has the form of ``like`` (a generator state): the same keys, strings, and integers
    in [0, 2**128) where ``like`` has integers (numpy wraps a negative one silently)."""
    if isinstance(like, dict):
        return isinstance(value, dict) and set(value) == set(like) and all(_same_form(value[k], like[k]) for k in like)
    if isinstance(like, str):
        return value == like
    if _is_int(like):
        return _is_int(value) and 0 <= value < 2**128
    return True


def _bit_generator_state(file: Path, where: str, value: Any, like: np.random.Generator) -> None:
    if not _same_form(value, like.bit_generator.state):
        raise CheckpointError(file, f"{where} must be a {type(like.bit_generator).__name__} state (integers in [0, 2**128)), "
                                    f"has {str(value)[:200]}")
    _scratch_accepts(file, where, lambda v: setattr(type(like.bit_generator)(), "state", v), value)


def check_state(file: Path, state: Any, *, model, config, hp: dict[str, Any], vecnorm, venv, folder_name: str) -> None:
    """``state.json`` against the run (see the module docstring)."""
    from train.ppo import CHECKPOINT_FORMAT

    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(file, f"checkpoint format {got!r}; this version reads format {CHECKPOINT_FORMAT}")
    _keys(file, "the state", state, ("format", "num_timesteps", "score", "callback", "model", "env", "rng", "vec_normalize"))
    total = int(hp["total_timesteps"])
    rollout = int(model.n_steps) * int(model.n_envs)
    n = _int_in(file, "num_timesteps", state["num_timesteps"], 1, total)
    if n % rollout:
        raise CheckpointError(file, f"num_timesteps {n} is not a whole number of rollouts of {rollout} env steps "
                                    "(checkpoints are taken at the start of a rollout)")
    if folder_name.startswith("ckpt_") and folder_name != f"ckpt_{n:012d}":
        raise CheckpointError(file, f"num_timesteps {n} does not match its folder {folder_name}")
    if state["score"] is not None and not _finite(state["score"]):
        raise CheckpointError(file, f"score must be null or a finite number, has {state['score']!r}")

    cb = state["callback"]
    if isinstance(cb, dict) and "cpu_s" in cb:  # (the training CPU time, not in checkpoints written before it was kept)
        if not (_finite(cb["cpu_s"]) and cb["cpu_s"] >= 0):
            raise CheckpointError(file, f"callback.cpu_s must be a finite number >= 0, has {cb['cpu_s']!r}")
        cb = {k: v for k, v in cb.items() if k != "cpu_s"}
    _keys(file, "callback", cb, ("last_checkpoint", "last_eval", "best_ise", "history", "flc_ise", "elapsed_s"))
    _int_in(file, "callback.last_checkpoint", cb["last_checkpoint"], 0, n)
    _int_in(file, "callback.last_eval", cb["last_eval"], 0, n)
    history = cb["history"]
    evaluations = n // config.eval_freq + 1 if config.eval_freq else 0
    if not isinstance(history, list) or len(history) > evaluations:
        raise CheckpointError(file, f"callback.history must be a list of at most {evaluations} evaluations (one per "
                                    f"{config.eval_freq} env steps), has {str(history)[:100]}")
    steps_before = 0
    for k, row in enumerate(history):
        if (not isinstance(row, dict) or not all(isinstance(key, str) and (v is None or _finite(v)) for key, v in row.items())
                or not _finite(row.get("score")) or not _is_int(row.get("num_timesteps"))):
            raise CheckpointError(file, f"callback.history[{k}] must map names to finite numbers, with num_timesteps and "
                                        f"score, has {str(row)[:200]}")
        if not steps_before < row["num_timesteps"] <= n:
            raise CheckpointError(file, f"callback.history[{k}].num_timesteps {row['num_timesteps']} must be after the "
                                        f"evaluation before it ({steps_before}) and at most num_timesteps {n}")
        steps_before = row["num_timesteps"]
    best = min((row["score"] for row in history), default=math.inf)
    if not _is_number(cb["best_ise"]) or cb["best_ise"] != best:
        raise CheckpointError(file, f"callback.best_ise must be the best score of callback.history ({best!r}), has {cb['best_ise']!r}")
    if cb["flc_ise"] is not None and not (_finite(cb["flc_ise"]) and cb["flc_ise"] >= 0):
        raise CheckpointError(file, f"callback.flc_ise must be null or a finite number >= 0, has {cb['flc_ise']!r}")
    if not (_finite(cb["elapsed_s"]) and cb["elapsed_s"] >= 0):
        raise CheckpointError(file, f"callback.elapsed_s must be a finite number >= 0, has {cb['elapsed_s']!r}")

    m = _keys(file, "model", state["model"], ("_n_updates", "_episode_num", "_current_progress_remaining", "ep_info_buffer",
                                              "ep_success_buffer"))
    updates = (n // rollout) * int(model.n_epochs)
    if m["_n_updates"] != updates or not _is_int(m["_n_updates"]):
        raise CheckpointError(file, f"model._n_updates must be {updates} after {n} env steps ({n // rollout} rollouts of "
                                    f"{model.n_epochs} epochs), has {m['_n_updates']!r}")
    _int_in(file, "model._episode_num", m["_episode_num"], 0, n)
    progress = 1.0 - float(n) / float(total)
    if not _finite(m["_current_progress_remaining"]) or abs(m["_current_progress_remaining"] - progress) > 1e-9:
        raise CheckpointError(file, f"model._current_progress_remaining must be {progress!r} after {n} of {total} env steps, "
                                    f"has {m['_current_progress_remaining']!r}")
    window = int(model._stats_window_size)
    infos = m["ep_info_buffer"]
    if (not isinstance(infos, list) or len(infos) > window
            or not all(isinstance(e, dict) and set(e) <= {"r", "l", "t"} and all(_finite(v) for v in e.values()) for e in infos)):
        raise CheckpointError(file, f"model.ep_info_buffer must be at most {window} episodes of finite r, l, t, "
                                    f"has {str(infos)[:200]}")
    successes = m["ep_success_buffer"]
    if not isinstance(successes, list) or len(successes) > window or not all(isinstance(v, bool) for v in successes):
        raise CheckpointError(file, f"model.ep_success_buffer must be at most {window} booleans, has {str(successes)[:200]}")

    env = _keys(file, "env", state["env"], ("t_start", "has_reset", "generators"))
    if not _finite(env["t_start"]):
        raise CheckpointError(file, f"env.t_start must be a finite number, has {env['t_start']!r}")
    has_reset = _keys(file, "env.has_reset", env["has_reset"], ("adapter", "vector"))
    if not all(isinstance(v, bool) for v in has_reset.values()):
        raise CheckpointError(file, f"env.has_reset entries must be true or false, has {has_reset}")
    generators = env["generators"]
    if not isinstance(generators, list) or len(generators) != len(venv._rngs):
        got = len(generators) if isinstance(generators, list) else type(generators).__name__
        raise CheckpointError(file, f"env.generators must be {len(venv._rngs)} generator states (one per env), has {got}")
    for i, (gen_state, rng) in enumerate(zip(generators, venv._rngs)):
        _bit_generator_state(file, f"env.generators[{i}]", gen_state, rng)

    rng = _keys(file, "rng", state["rng"], ("numpy", "random", "action_space", "observation_space"))
    legacy = rng["numpy"]
    # (numpy's legacy generator takes any pos, and reads its key at that index: checked here)
    if (not isinstance(legacy, list) or len(legacy) != 4 or not _is_int(legacy[1]) or not 0 <= legacy[1] <= 624
            or legacy[2] not in (0, 1) or not _finite(legacy[3])):
        raise CheckpointError(file, "rng.numpy must be ['MT19937', pos in [0, 624], has_gauss 0 or 1, a finite cached_gaussian], "
                                    f"has {str(legacy)[:200]}")
    keys = np.zeros(624, dtype=np.uint32)
    _scratch_accepts(file, "rng.numpy", lambda v: np.random.RandomState().set_state((v[0], keys, *v[1:])), legacy)  # noqa: NPY002
    py = rng["random"]
    if not isinstance(py, list) or len(py) != 3 or not isinstance(py[1], list):
        raise CheckpointError(file, f"rng.random must be [version, internal state, gauss_next], has {str(py)[:200]}")
    _scratch_accepts(file, "rng.random", lambda v: random.Random().setstate((v[0], tuple(v[1]), v[2])), py)
    for key, space in (("action_space", model.action_space), ("observation_space", model.observation_space)):
        if rng[key] is not None and getattr(space, "_np_random", None) is not None:
            _bit_generator_state(file, f"rng.{key}", rng[key], space._np_random)

    vn = state["vec_normalize"]
    if vecnorm is None:
        if vn is not None:
            raise CheckpointError(file, "vec_normalize must be null: the run does not normalise")
    else:
        vn = _keys(file, "vec_normalize", vn, ("obs_count", "ret_count"))
        for key, v in vn.items():
            if not (_finite(v) and v > 0):
                raise CheckpointError(file, f"vec_normalize.{key} must be a finite number > 0, has {v!r}")


# --- policy.pth and optimizer.pth -------------------------------------------------------------------
def _load_tensors(file: Path, limit: int):
    import torch

    try:
        raw = read_bounded(file, limit, "tensor file")
    except ValueError as exc:
        raise CheckpointError(file, str(exc).removeprefix(f"{file}: ")) from None
    try:
        return torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure of the tensor-only loader means the file is refused
        raise CheckpointError(file, f"refused (only tensors are read): {' '.join(str(exc).split())[:300]}") from None


def check_tensor(file: Path, where: str, value: Any, like) -> None:
    """``value`` is a tensor of the shape and dtype of ``like``, finite, at most MAX_WEIGHT in magnitude."""
    import torch

    from train.models import MAX_WEIGHT

    if not isinstance(value, torch.Tensor):
        raise CheckpointError(file, f"{where} must be a tensor, has {type(value).__name__}")
    if value.dtype != like.dtype or tuple(value.shape) != tuple(like.shape):
        raise CheckpointError(file, f"{where} is a {value.dtype} tensor of shape {tuple(value.shape)}; the run's is "
                                    f"{like.dtype} of shape {tuple(like.shape)}")
    if value.is_floating_point():
        if not torch.isfinite(value).all():
            raise CheckpointError(file, f"{where} must be finite")
        if value.numel() and value.abs().max().item() > MAX_WEIGHT:
            raise CheckpointError(file, f"{where} has entries beyond {MAX_WEIGHT:g} in magnitude")
    elif not torch.equal(value, like):
        raise CheckpointError(file, f"{where} differs from the one the run's config gives")


def read_policy(file: Path, policy) -> dict[str, Any]:
    """``policy.pth``: the run policy's state dict, tensor for tensor."""
    expected = policy.state_dict()
    limit = sum(t.numel() * t.element_size() for t in expected.values()) + (1 << 20)
    state = _load_tensors(file, limit)
    if not isinstance(state, dict) or set(state) != set(expected):
        got = sorted(state)[:20] if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(file, f"must hold the run policy's tensors {sorted(expected)[:20]}, has {got}")
    for key, like in expected.items():
        check_tensor(file, key, state[key], like)
    return state


def read_optimizer(file: Path, optimizer, params) -> dict[str, Any]:
    """``optimizer.pth``: the state dict of the run's Adam: its param groups (the run's settings,
    a learning rate in [0, 1]) and per parameter finite moments of its shape."""
    import torch

    expected = optimizer.state_dict()
    limit = 3 * sum(p.numel() * p.element_size() for p in params) + (1 << 20)
    state = _load_tensors(file, limit)
    _keys(file, "the optimizer state", state, ("state", "param_groups"))
    groups = state["param_groups"]
    if not isinstance(groups, list) or len(groups) != len(expected["param_groups"]):
        raise CheckpointError(file, f"param_groups must be {len(expected['param_groups'])} groups, has {str(groups)[:200]}")
    for k, (group, like) in enumerate(zip(groups, expected["param_groups"])):
        _keys(file, f"param_groups[{k}]", group, tuple(like))
        for key, v in like.items():
            if key == "lr":
                if not (_finite(group[key]) and 0 <= group[key] <= 1):
                    raise CheckpointError(file, f"param_groups[{k}].lr must be a number in [0, 1], has {group[key]!r}")
            elif group[key] != v or type(group[key]) is not type(v):
                raise CheckpointError(file, f"param_groups[{k}].{key} must be the run's {v!r}, has {str(group[key])[:100]}")
    moments = ("step", "exp_avg", "exp_avg_sq") + (("max_exp_avg_sq",) if expected["param_groups"][0].get("amsgrad") else ())
    per_param = state["state"]
    if not isinstance(per_param, dict) or not set(per_param) <= set(range(len(params))):
        raise CheckpointError(file, f"state must map parameter indices 0..{len(params) - 1} to their moments")
    for index, entry in per_param.items():
        _keys(file, f"state[{index}]", entry, moments)
        step = entry["step"]
        if not (isinstance(step, torch.Tensor) and step.numel() == 1 and step.is_floating_point()
                and math.isfinite(step.item()) and 0 <= step.item() <= 2**53):
            raise CheckpointError(file, f"state[{index}].step must be one finite step count >= 0")
        for key in moments[1:]:
            check_tensor(file, f"state[{index}].{key}", entry[key], params[index].detach())
            if key != "exp_avg" and (entry[key] < 0).any():
                raise CheckpointError(file, f"state[{index}].{key} must be >= 0")
    return state


# --- the checkpoint ------------------------------------------------------------------------------
def read_checkpoint(path: Path, model, config, hp: dict[str, Any], vecnorm, raw) -> Checkpoint:
    """Read and check the checkpoint folder ``path`` against the run of ``config`` and ``hp`` whose
    freshly built model is ``model`` (VecNormalize ``vecnorm``, adapter ``raw``); see the module
    docstring.  Nothing of ``model`` is changed."""
    from train.ppo import _batch_arrays

    path = Path(path)
    venv = raw.venv
    batch = venv._batch
    n = batch.n
    file = path / "state.json"
    try:
        raw_state = read_bounded(file, STATE_BASE_BYTES + STATE_BYTES_PER_ENV * n, "checkpoint state")
    except OSError as exc:
        raise CheckpointError(file, f"cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise CheckpointError(file, str(exc).removeprefix(f"{file}: ")) from None
    try:
        state = loads_json(raw_state, "it is")
    except ValueError as exc:
        raise CheckpointError(file, str(exc)) from None
    check_state(file, state, model=model, config=config, hp=hp, vecnorm=vecnorm, venv=venv, folder_name=path.name)

    file = path / "arrays.npz"
    from quad_env.scenarios import MAX_GUSTS

    max_terms = max(batch.terms.shape[1], MAX_GUSTS + 2)
    arrays = read_arrays(file, _array_specs(model, _batch_arrays(batch), vecnorm), max_terms)
    saved = {k.removeprefix("batch."): v for k, v in arrays.items() if k.startswith("batch.")}
    if saved["terms"].shape[1] > max_terms:
        raise CheckpointError(file, f"array 'batch.terms' holds {saved['terms'].shape[1]} disturbance terms per env; "
                                    f"at most {max_terms}")
    check_batch_arrays(file, saved, batch)
    check_arrays(file, arrays, model, vecnorm, batch)
    import torch

    _scratch_accepts(file, "array 'rng.torch'", lambda v: torch.Generator().set_state(torch.from_numpy(v.copy())), arrays["rng.torch"])
    steps_per_env = state["num_timesteps"] // n
    if (arrays["env.ep_length"] > steps_per_env).any():
        raise CheckpointError(file, f"array 'env.ep_length' counts more steps than each env has taken ({steps_per_env})")

    policy = read_policy(path / "policy.pth", model.policy)
    optimizer = read_optimizer(path / "optimizer.pth", model.policy.optimizer, list(model.policy.parameters()))
    return Checkpoint(state, arrays, policy, optimizer)
