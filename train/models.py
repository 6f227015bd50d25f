"""Saved PPO models: the SB3 zip plus a metadata JSON beside it, and the policy object that
evaluation, comparison and the CLI fly.

A model ``ppo_gains.zip`` has ``ppo_gains.json`` beside it with the control mode, the observation
and action sizes, the policy (``MlpPolicy`` and its ``policy_kwargs`` in JSON form, the
activation function by name), the env kwargs it was trained with, the quadflc and library
versions it was trained on and (with VecNormalize) the observation statistics.  The zip is SB3's
own format, with one entry added (:mod:`train.sb3_guard`): ``PPO.load``, which reads no metadata
and would fly the policy on raw observations, stops with a one-line ValueError pointing here.

:func:`load_model` reads the metadata first (at most 1 MB) and refuses, with a one-line ValueError,
a model for another mode or observation layout, a policy or env kwargs this version would not
build, a network beyond the bounds of :mod:`train.limits` (checked before it is built, and
against the size of the zip's weights), malformed observation statistics, or weights that are not
finite real numbers of the policy's shapes.  It then builds the policy from the metadata and reads from the
zip only two members: ``data`` parsed as JSON, with every ``:serialized:`` (cloudpickle) entry
ignored and replaced by what the metadata says, and ``policy.pth`` read with
``torch.load(..., weights_only=True)`` (tensors only).

**Security**: :func:`load_model`, and everything that flies a model through it (``quadflc fly
--controller PATH``, ``train/compare.py``, :mod:`quadflc.model_controller`), unpickles nothing
of the file: a zip whose ``data`` holds planted pickled code loads without running it
(``tests/test_safe_loading.py``).  SB3's own ``PPO.load`` stops at the guard entry of
:mod:`train.sb3_guard`, before any other pickle of the file; with ``custom_objects=LOAD_ANYWAY``
it unpickles ``data``: use that only on files you trust.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import platform
import zipfile
import zlib
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from quad_env._files import atomic_write_bytes, read_json_object
from quad_env.core import OBS_SIZE
from train.config import ANCHORED_POLICY, MODES, check_env_kwargs, policy_class_name, policy_kwargs, policy_kwargs_section
from train.config import env_kwargs as env_kwargs_of
from train.limits import check_network, network_size
from train.sb3_guard import guard_zip, parse_data

#: version 2 adds ``policy`` and ``policy_kwargs``, which loading without unpickling needs
METADATA_FORMAT = 2
MODELS_DIR = Path(__file__).resolve().parent.parent / "baselines" / "models"
#: the SB3 policy class a model may use (SB3's name for ActorCriticPolicy)
POLICY_CLASS = "MlpPolicy"
#: the policy classes of a model's metadata, by name: SB3's, and the anchored one (train.policies)
POLICY_CLASSES = {POLICY_CLASS: "ActorCriticPolicy", ANCHORED_POLICY: "AnchoredMlpPolicy"}
#: the zip members read, and the largest size (bytes, uncompressed) accepted for each
ZIP_MEMBERS = {"data": 16 << 20, "policy.pth": 256 << 20}
#: plain (JSON) values of SB3's ``data`` set on the loaded PPO object, with their allowed types
SB3_DATA_FIELDS = {"gamma": float, "gae_lambda": float, "ent_coef": float, "vf_coef": float, "max_grad_norm": float,
                   "n_steps": int, "batch_size": int, "n_epochs": int, "normalize_advantage": bool, "_n_updates": int}
#: the libraries whose versions a run and a model record (:func:`library_versions`)
VERSIONED_PACKAGES = ("numpy", "numba", "gymnasium", "stable_baselines3", "torch")
#: env kwargs that choose the episode or the vehicle, not what the policy sees or what its actions do
EPISODE_ENV_KWARGS = ("scenario", "params", "param_randomization", "disturbance", "motor_tau", "reward_weights",
                      "max_tilt_deg", "max_position_error", "nonfinite_action", "render_mode")


def package_version(name: str) -> str | None:
    try:
        return importlib_metadata.version(name)
    except importlib_metadata.PackageNotFoundError:
        return None


def quadflc_version() -> str:
    v = package_version("quadflc")
    if v is not None:
        return v
    import tomllib

    pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
    try:
        return tomllib.loads(pyproject.read_text())["project"]["version"]
    except (OSError, KeyError):  # pragma: no cover - neither installed nor in a checkout
        return "unknown"


def library_versions() -> dict[str, str | None]:
    """The versions of Python and of the libraries a training's numbers depend on.  A run's
    ``run.json`` and a model's metadata record them: the same command on the same versions
    (``constraints-lock.txt``) gives the same model, bit for bit; other versions give another."""
    v: dict[str, str | None] = {name: package_version(name) for name in VERSIONED_PACKAGES}
    v["quadflc"] = quadflc_version()
    v["python"] = platform.python_version()
    return v


def metadata_path(model_path: Path) -> Path:
    return Path(model_path).with_suffix(".json")



def obs_stats(vec_normalize) -> dict[str, Any] | None:
    """The observation normalisation of a VecNormalize (None if it does not normalise them)."""
    if vec_normalize is None or not vec_normalize.norm_obs:
        return None
    rms = vec_normalize.obs_rms
    return {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "count": float(rms.count),
            "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}


def save_model(model, path: Path, *, mode: str, env_kwargs: dict[str, Any], vec_normalize=None, **extra) -> Path:
    """Save ``model`` to ``path`` (.zip) and its metadata JSON beside it, both atomically.

    ``vec_normalize`` must be the model's VecNormalize when it has one (its observation
    statistics go into the metadata; without them the saved model would fly on raw observations)."""
    path = Path(path).with_suffix(".zip")
    if model.get_vec_normalize_env() is not None and vec_normalize is None:
        raise ValueError(f"save_model({path}): the model trains behind a VecNormalize; pass it as vec_normalize, "
                         "or the saved model has no observation normalisation")
    if type(model.policy).__name__ not in POLICY_CLASSES.values():
        raise ValueError(f"save_model({path}): the policy must be SB3's {POLICY_CLASS} (ActorCriticPolicy) or "
                         f"{ANCHORED_POLICY} (train.policies), got {type(model.policy).__name__}")
    from train.policies import sync_anchor

    stats = obs_stats(vec_normalize)
    sync_anchor(model.policy, stats)  # (the anchor of the statistics saved with it)
    buf = io.BytesIO()
    # the saved model must not carry this machine's paths (the TensorBoard directory)
    model.save(buf, exclude=["tensorboard_log"])
    meta = {
        "format": METADATA_FORMAT,
        "algorithm": "PPO",
        "mode": mode,
        "observation_size": int(model.observation_space.shape[0]),
        "action_size": int(model.action_space.shape[0]),
        "policy": policy_class_name(model.policy_kwargs),
        "policy_kwargs": policy_kwargs_section(model.policy_kwargs),
        "env_kwargs": env_kwargs,
        "obs_normalization": stats,
        "num_timesteps": int(model.num_timesteps),
        "quadflc_version": quadflc_version(),
        "stable_baselines3_version": package_version("stable_baselines3"),
        "versions": library_versions(),
        **extra,
    }
    atomic_write_bytes(path, guard_zip(buf.getvalue(), str(path)))  # PPO.load refuses it (train/sb3_guard.py)
    atomic_write_bytes(metadata_path(path), (json.dumps(meta, indent=2) + "\n").encode())
    return path


#: the largest metadata file read (bytes; a model's is a few kB)
MAX_METADATA_BYTES = 1 << 20
#: the largest weight magnitude a loaded policy may hold: a trained policy's are of order 1; far
#: larger ones overflow float32 in a forward pass (NaN actions, "Expected parameter loc ...")
MAX_WEIGHT = 1e6
#: the metadata fields :func:`check_metadata` reads, and the JSON types each must have
METADATA_TYPES = {"format": int, "algorithm": str, "mode": str, "observation_size": int, "action_size": int, "policy": str,
                  "policy_kwargs": (dict, type(None)), "env_kwargs": dict, "num_timesteps": int}


def read_metadata(path: Path) -> dict[str, Any]:
    mpath = metadata_path(path)
    if not mpath.is_file():
        raise FileNotFoundError(f"{path}: no metadata file {mpath.name} beside the model; a QuadFLC model is saved "
                                "with its metadata JSON (train/models.py save_model)")
    try:
        return read_json_object(mpath, "model metadata", MAX_METADATA_BYTES)
    except ValueError as exc:
        raise ValueError(f"{path}: {str(exc).removeprefix(f'{mpath}: ')} ({mpath.name})") from None


def check_metadata(meta: dict[str, Any], path: Path, mode: str | None):
    """Raise a one-line ValueError saying what does not fit: the metadata format, the control mode,
    the observation layout, the policy, the env kwargs (checked by the env's own validation) or
    the observation statistics.  Every message names the model file.  Returns the EnvConfig of
    the model's env kwargs (:func:`model_env_config`).  Also a ValueError (never a TypeError or an
    OverflowError) for a field of the wrong JSON type, and for a network larger than
    :func:`train.limits.check_network` allows, before anything is built."""
    for key, kind in METADATA_TYPES.items():
        value = meta.get(key)
        if key in meta and (not isinstance(value, kind) or isinstance(value, bool)):
            names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
            raise ValueError(f"{path}: metadata {key} must be {names.replace('NoneType', 'null')}, got {str(value)[:100]}")
    if not 0 <= meta.get("num_timesteps", 0) < 2**63:
        raise ValueError(f"{path}: metadata num_timesteps must be in [0, 2**63), got {str(meta['num_timesteps'])[:50]}")
    fmt = meta.get("format")
    if fmt != METADATA_FORMAT:
        raise ValueError(f"{path}: metadata format {fmt!r}; this version reads format {METADATA_FORMAT} (it adds "
                         f"'policy': {POLICY_CLASS!r} and 'policy_kwargs', e.g. {{'net_arch': [64, 64], "
                         "'activation_fn': 'tanh', 'log_std_init': -1.5}, which loading without unpickling needs)")
    if meta.get("algorithm") != "PPO":
        raise ValueError(f"{path}: metadata algorithm {meta.get('algorithm')!r}; only 'PPO' models are loaded")
    if meta.get("mode") not in MODES:
        raise ValueError(f"{path}: metadata mode {meta.get('mode')!r}; allowed: {', '.join(MODES)}")
    if mode is not None and meta.get("mode") != mode:
        raise ValueError(f"{path} is a {meta.get('mode')!r}-mode model; it cannot drive a {mode!r}-mode env "
                         f"(its actions mean {meta.get('mode')} commands). Load it with mode={meta.get('mode')!r}.")
    expected_actions = 4 if meta.get("mode") in ("direct", "rates") else 6
    if meta.get("action_size") != expected_actions:
        raise ValueError(f"{path}: a {meta.get('mode')!r}-mode model must have {expected_actions} actions, "
                         f"its metadata says {meta.get('action_size')}")
    if meta.get("policy") not in POLICY_CLASSES:
        raise ValueError(f"{path}: metadata policy {meta.get('policy')!r}; allowed: {', '.join(map(repr, POLICY_CLASSES))}")
    try:
        policy_kwargs(meta.get("policy_kwargs"))
    except ValueError as exc:
        raise ValueError(f"{path}: metadata {exc}") from None
    if policy_class_name(meta.get("policy_kwargs")) != meta["policy"]:
        raise ValueError(f"{path}: metadata policy {meta['policy']!r} with policy_kwargs {meta.get('policy_kwargs')}: "
                         f"{ANCHORED_POLICY!r} takes anchored_entries, {POLICY_CLASS!r} does not")
    check_env_kwargs(meta["mode"], meta.get("env_kwargs", {}), f"{path} metadata")
    try:
        config = model_env_config(meta)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: metadata env_kwargs: {exc}") from None
    size = config.observation_size
    if meta.get("observation_size") != size:
        raise ValueError(f"{path} was trained on observations of size {meta.get('observation_size')}, but QuadFLC-v0 "
                         f"observations with its env kwargs have size {size} in this version (quadflc {quadflc_version()}; "
                         f"the model is from quadflc {meta.get('quadflc_version')}); retrain it.")
    if "obs_normalization" not in meta:
        raise ValueError(f"{path}: metadata has no 'obs_normalization' (the VecNormalize observation statistics, "
                         "or null for a model trained on raw observations)")
    check_obs_stats(meta["obs_normalization"], path, size)
    check_network(size, meta["action_size"], meta.get("policy_kwargs"), f"{path}: metadata")
    return config


def check_obs_stats(stats: Any, path: Path, size: int = OBS_SIZE) -> None:
    """``obs_normalization`` is null or {mean, var (``size`` finite numbers, var >= 0), count,
    clip_obs > 0, epsilon > 0}."""
    if stats is None:
        return
    keys = ("mean", "var", "count", "clip_obs", "epsilon")
    if not isinstance(stats, dict) or set(stats) != set(keys):
        raise ValueError(f"{path}: metadata obs_normalization must be null or have exactly the keys {list(keys)}, "
                         f"got {sorted(stats) if isinstance(stats, dict) else stats!r}")
    for key in ("mean", "var"):
        v = stats[key]
        if not (isinstance(v, list) and len(v) == size and all(_is_finite_number(x) for x in v)):
            raise ValueError(f"{path}: metadata obs_normalization.{key} must be {size} finite numbers, got {v!r}")
    if min(stats["var"]) < 0:
        raise ValueError(f"{path}: metadata obs_normalization.var must be >= 0, got {min(stats['var'])!r}")
    for key in ("count", "clip_obs", "epsilon"):
        if not (_is_finite_number(stats[key]) and stats[key] > 0):
            raise ValueError(f"{path}: metadata obs_normalization.{key} must be a finite number > 0, got {stats[key]!r}")


def _is_finite_number(x: Any) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # (an int too large for a float)
        return False


@contextlib.contextmanager
def one_torch_thread():
    """Torch on one thread inside (restored after), as in training (``train/ppo.py``): a policy's
    actions then do not depend on the machine's thread count.  (On two threads the actions of a
    batch of 5 or 7 observations differ from one thread's in their last bits.)"""
    import torch

    threads = torch.get_num_threads()
    if threads == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


@dataclass
class PPOPolicy:
    """A trained PPO model as a policy: observation normalisation (if any) then ``model.predict``.

    Same ``predict`` signature as SB3 (and as ``baselines.policies``); ``deterministic`` defaults
    to True (the mean action), which is how every model is evaluated."""

    model: Any
    meta: dict[str, Any]
    name: str = "ppo"

    @property
    def mode(self) -> str:
        return self.meta["mode"]

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env kwargs the model was trained with (JSON-able form, without ``control``)."""
        return dict(self.meta.get("env_kwargs", {}))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        stats = self.meta.get("obs_normalization")
        obs = np.asarray(obs, dtype=np.float32)
        size = self.meta.get("observation_size")
        if size is not None and (obs.ndim not in (1, 2) or obs.shape[-1] != size):
            observation = self.meta.get("env_kwargs", {}).get("observation", "paper")
            raise ValueError(f"{self.name} takes observations of {size} entries (env kwarg observation={observation!r}), got an "
                             f"array of shape {obs.shape}: fly it in the env it was trained in (PPOPolicy.for_env checks it)")
        if stats is None:
            return obs
        mean = np.asarray(stats["mean"], dtype=np.float64)
        var = np.asarray(stats["var"], dtype=np.float64)
        out = np.clip((obs - mean) / np.sqrt(var + stats["epsilon"]), -stats["clip_obs"], stats["clip_obs"])
        return out.astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = self.normalize(observation)
        with one_torch_thread():
            action, _ = self.model.predict(obs, state, episode_start, deterministic=deterministic)
        return action, state

    def for_env(self, env, decimation: int | None = None) -> PPOPolicy:
        """This policy, after checking that ``env`` (a QuadFLC-v0 env, vector env or SB3 adapter) is
        the env the model was trained in: the same control mode, dt, decimation (``decimation``:
        the decimation the policy's actions are held for, when the env runs at 1 and the caller
        holds them), gain range, residual scale, base gains, FLC membership reading, thrust floor
        and U scale.  The task, vehicle, disturbance, reward weights and limits are the
        episode's.  ValueError saying which setting differs."""
        config = getattr(env, "config", None) or getattr(getattr(env, "unwrapped", None), "config", None)
        if config is None:
            raise TypeError(f"for_env needs a QuadFLC-v0 env (with .config), got {type(env).__name__}")
        own = model_env_config(self.meta)
        flown = {**env_settings(config), "decimation": int(config.decimation if decimation is None else decimation)}
        for key, value in env_settings(own).items():
            if not np.array_equal(np.asarray(flown[key]), np.asarray(value)):
                raise ValueError(f"{self.name} was trained with {key} = {_short(value)}; the env it is asked to fly "
                                 f"has {key} = {_short(flown[key])}: fly it with its own {key}")
        return self


def model_env_config(meta: dict[str, Any]):
    """The EnvConfig of the env a model was trained in (its metadata env kwargs)."""
    from quad_env.envs.env import QuadFLCEnv

    kw = {k: v for k, v in env_kwargs_of(meta["mode"], meta.get("env_kwargs", {})).items() if k != "render_mode"}
    return QuadFLCEnv(**kw).config


def env_settings(config) -> dict[str, Any]:
    """The settings of an EnvConfig that decide what a policy sees and what its actions do."""
    return {"control": config.control, "dt": config.dt, "decimation": config.decimation, "gain_range": config.gain_range,
            "residual_scale": config.residual_scale, "base_gains": config.base_gains,
            "membership_reading": config.cascade.membership_scale, "thrust_floor": config.cascade.thrust_floor,
            "tilt_limit": config.cascade.tilt_limit, "u_scale": config.u_scale, "observation": config.observation}


def _short(value: Any) -> str:
    return repr(np.asarray(value).tolist()) if isinstance(value, np.ndarray) else repr(value)


def read_zip_members(path: Path, min_policy_bytes: int = 0) -> dict[str, bytes]:
    """The zip members :func:`load_model` reads (``ZIP_MEMBERS``), each size-capped; nothing else of
    the zip is opened.  ValueError for a file that is not such a zip, and for a ``policy.pth``
    smaller than ``min_policy_bytes`` (the float32 weights the metadata's network has: a file that
    cannot hold them is refused before the network is built)."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            out = {}
            for name, cap in ZIP_MEMBERS.items():
                if name not in names:
                    raise ValueError(f"{path}: not an SB3 model zip (no {name!r} member; it has {sorted(names)[:20]})")
                size = zf.getinfo(name).file_size
                if size > cap:
                    raise ValueError(f"{path}: zip member {name!r} is {size} bytes; at most {cap} are read")
                if name == "policy.pth" and size < min_policy_bytes:
                    raise ValueError(f"{path}: zip member 'policy.pth' is {size:,} bytes; the network of its metadata has "
                                     f"{min_policy_bytes // 4:,} float32 weights ({min_policy_bytes:,} bytes)")
                out[name] = zf.read(name)
            return out
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError, RuntimeError) as exc:
        raise ValueError(f"{path}: not a readable zip ({' '.join(str(exc).split())[:200]})") from None


def sb3_data(raw: bytes, path: Path) -> dict[str, Any]:
    """SB3's ``data`` member parsed as JSON, without its ``:serialized:`` (cloudpickle) entries:
    the loader rebuilds what it needs of them from the metadata and ignores the rest."""
    data = parse_data(raw, str(path))
    return {k: v for k, v in data.items() if not (isinstance(v, dict) and ":serialized:" in v)}


def build_ppo(meta: dict[str, Any], data: dict[str, Any], config, device: str = "cpu"):
    """A PPO object with a fresh policy for ``meta`` (spaces from its sizes and the observation
    bounds of ``config``, the EnvConfig of its env kwargs; policy_kwargs from its JSON), the plain
    hyperparameters of ``data`` (``SB3_DATA_FIELDS``, type-checked) and no env.  Torch's global
    generator is left as it was (building the policy draws initial weights)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    from quad_env.envs.batch import observation_bounds
    from train.policies import AnchoredMlpPolicy

    if data.get("use_sde"):
        raise ValueError("models trained with gSDE (use_sde) are not supported")
    low, high = observation_bounds(config)
    policy = AnchoredMlpPolicy if meta["policy"] == ANCHORED_POLICY else ActorCriticPolicy
    model = PPO(policy, env=None, device=device, _init_setup_model=False)
    for key, kind in SB3_DATA_FIELDS.items():
        value = data.get(key)
        if kind is bool and isinstance(value, bool):
            setattr(model, key, value)
        elif not isinstance(value, bool) and isinstance(value, int if kind is int else (int, float)):
            setattr(model, key, kind(value))
    model.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
    model.action_space = gym.spaces.Box(-1.0, 1.0, (int(meta["action_size"]),), dtype=np.float32)
    model.n_envs = 1
    model.policy_kwargs = policy_kwargs(meta.get("policy_kwargs"))
    with torch.random.fork_rng(devices=[]):
        model._setup_model()
    model.num_timesteps = int(meta.get("num_timesteps", 0))
    return model


def load_model(path: Path | str, mode: str | None = None, device: str = "cpu") -> PPOPolicy:
    """Load a saved model as a :class:`PPOPolicy`, after checking its metadata against ``mode``
    (None: any mode), this version's observation layout, the env's validation of its env kwargs
    and the network bounds (train/limits.py).  Unpickles nothing: the policy is built from the
    metadata and its weights read with ``torch.load(..., weights_only=True)``, then checked
    (:func:`check_weights`: the policy's tensors, finite, real, bounded).  Every refused file is a
    one-line ValueError naming it (FileNotFoundError for a missing model or metadata file)."""
    import torch

    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no model file {path}")
    meta = read_metadata(path)
    config = check_metadata(meta, path, mode)
    weights, _ = network_size(config.observation_size, meta["action_size"], meta.get("policy_kwargs"))
    members = read_zip_members(path, min_policy_bytes=4 * weights)
    data = sb3_data(members["data"], path)
    try:
        model = build_ppo(meta, data, config, device)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    try:
        state = torch.load(io.BytesIO(members["policy.pth"]), map_location=device, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure of the tensor-only loader means the member is refused
        raise ValueError(f"{path}: policy.pth is refused (only tensors are read): {' '.join(str(exc).split())[:300]}") from None
    check_weights(state, model.policy, path)
    try:
        model.policy.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: policy.pth does not fit the policy its metadata describes "
                         f"({meta.get('policy_kwargs')}): {' '.join(str(exc).split())[:300]}") from None
    return PPOPolicy(model, meta, name=f"ppo-{meta['mode']}")


def check_weights(state: Any, policy, path: Path) -> None:
    """The state dict of ``policy.pth`` holds exactly the tensors of ``policy``, each of its shape
    and dtype (a complex or integer tensor is refused, not cast), finite, at most MAX_WEIGHT in
    magnitude; integer buffers (the anchored policy's indices) equal the metadata's.  ValueError."""
    import torch

    expected = policy.state_dict()
    if not isinstance(state, dict) or set(state) != set(expected):
        got = sorted(map(str, state))[:20] if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{path}: policy.pth must hold the tensors {sorted(expected)[:20]} of the policy its metadata "
                         f"describes, has {got}")
    for key, like in expected.items():
        value = state[key]
        if not isinstance(value, torch.Tensor):
            raise ValueError(f"{path}: policy.pth {key} must be a tensor, has {type(value).__name__}")
        if value.dtype != like.dtype or tuple(value.shape) != tuple(like.shape):
            raise ValueError(f"{path}: policy.pth {key} is a {value.dtype} tensor of shape {tuple(value.shape)}; the policy "
                             f"its metadata describes has {like.dtype} of shape {tuple(like.shape)}")
        if value.is_floating_point():
            if not torch.isfinite(value).all():
                raise ValueError(f"{path}: policy.pth {key} holds non-finite weights (NaN or infinity)")
            if value.numel() and value.abs().max().item() > MAX_WEIGHT:
                raise ValueError(f"{path}: policy.pth {key} holds weights beyond {MAX_WEIGHT:g} in magnitude "
                                 f"(largest {value.abs().max().item():.3g})")
        elif not torch.equal(value, like):
            raise ValueError(f"{path}: policy.pth {key} differs from the metadata's ({like.tolist()})")


def shipped_model(mode: str) -> Path:
    """The pretrained model of ``mode`` in ``baselines/models``."""
    return MODELS_DIR / f"ppo_{mode}.zip"
