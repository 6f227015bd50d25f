"""Saved PPO models: the SB3 zip plus a metadata JSON beside it, and the policy object that
evaluation, comparison and the CLI fly.

A model ``ppo_gains.zip`` has ``ppo_gains.json`` beside it with the control mode, the observation
and action sizes, the env kwargs it was trained with, the quadflc version and (with VecNormalize)
the observation statistics, so a model is usable without any pickle besides SB3's own zip.
:func:`load_model` reads the metadata first and refuses a model for another mode or
observation layout before SB3 opens the zip.

**Security**: an SB3 zip contains pickled Python objects; loading it can run arbitrary code.
Load only model files you made yourself or trust (the ones shipped in ``baselines/models``).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.core import OBS_SIZE

METADATA_FORMAT = 1
MODELS_DIR = Path(__file__).resolve().parent.parent / "baselines" / "models"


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


def metadata_path(model_path: Path) -> Path:
    return Path(model_path).with_suffix(".json")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file in ``path``'s directory, then ``os.replace`` it, so a
    reader (or a crash) never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; these are ordinary shareable files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def obs_stats(vec_normalize) -> dict[str, Any] | None:
    """The observation normalisation of a VecNormalize (None if it does not normalise them)."""
    if vec_normalize is None or not vec_normalize.norm_obs:
        return None
    rms = vec_normalize.obs_rms
    return {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "count": float(rms.count),
            "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}


def save_model(model, path: Path, *, mode: str, env_kwargs: dict[str, Any], vec_normalize=None, **extra) -> Path:
    """Save ``model`` to ``path`` (.zip) and its metadata JSON beside it, both atomically."""
    import io

    path = Path(path).with_suffix(".zip")
    buf = io.BytesIO()
    # the saved model must not carry this machine's paths (the TensorBoard directory)
    model.save(buf, exclude=["tensorboard_log"])
    meta = {
        "format": METADATA_FORMAT,
        "algorithm": "PPO",
        "mode": mode,
        "observation_size": int(model.observation_space.shape[0]),
        "action_size": int(model.action_space.shape[0]),
        "env_kwargs": env_kwargs,
        "obs_normalization": obs_stats(vec_normalize),
        "num_timesteps": int(model.num_timesteps),
        "quadflc_version": quadflc_version(),
        "stable_baselines3_version": package_version("stable_baselines3"),
        **extra,
    }
    atomic_write_bytes(path, buf.getvalue())
    atomic_write_bytes(metadata_path(path), (json.dumps(meta, indent=2) + "\n").encode())
    return path


def read_metadata(path: Path) -> dict[str, Any]:
    mpath = metadata_path(path)
    if not mpath.is_file():
        raise FileNotFoundError(f"{path}: no metadata file {mpath.name} beside the model; a QuadFLC model is saved "
                                "with its metadata JSON (train/models.py save_model)")
    return json.loads(mpath.read_text())


def check_metadata(meta: dict[str, Any], path: Path, mode: str | None) -> None:
    """Raise ValueError saying what does not match: the control mode, or the observation layout."""
    if mode is not None and meta.get("mode") != mode:
        raise ValueError(f"{path} is a {meta.get('mode')!r}-mode model; it cannot drive a {mode!r}-mode env "
                         f"(its actions mean {meta.get('mode')} commands). Load it with mode={meta.get('mode')!r}.")
    if meta.get("observation_size") != OBS_SIZE:
        raise ValueError(f"{path} was trained on observations of size {meta.get('observation_size')}, but QuadFLC-v0 "
                         f"observations have size {OBS_SIZE} in this version (quadflc {quadflc_version()}; the model "
                         f"is from quadflc {meta.get('quadflc_version')}); retrain it.")
    expected_actions = 4 if meta.get("mode") == "direct" else 6
    if meta.get("action_size") != expected_actions:
        raise ValueError(f"{path}: a {meta.get('mode')!r}-mode model must have {expected_actions} actions, "
                         f"its metadata says {meta.get('action_size')}")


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
        if stats is None:
            return obs
        mean = np.asarray(stats["mean"], dtype=np.float64)
        var = np.asarray(stats["var"], dtype=np.float64)
        out = np.clip((obs - mean) / np.sqrt(var + stats["epsilon"]), -stats["clip_obs"], stats["clip_obs"])
        return out.astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        action, _ = self.model.predict(self.normalize(observation), state, episode_start, deterministic=deterministic)
        return action, state


def load_model(path: Path | str, mode: str | None = None, device: str = "cpu") -> PPOPolicy:
    """Load a saved model as a :class:`PPOPolicy`, after checking its metadata against ``mode``
    (None: any mode) and this version's observation layout.  Runs pickled code: trusted files only."""
    from stable_baselines3 import PPO

    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no model file {path}")
    meta = read_metadata(path)
    check_metadata(meta, path, mode)
    model = PPO.load(path, device=device)
    return PPOPolicy(model, meta, name=f"ppo-{meta['mode']}")


def shipped_model(mode: str) -> Path:
    """The pretrained model of ``mode`` in ``baselines/models``."""
    return MODELS_DIR / f"ppo_{mode}.zip"
