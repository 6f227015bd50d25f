"""rl-baselines3-zoo (``rl_zoo3``) on QuadFLC-v0: the project's hyperparameters in the zoo's
format, and a zoo run's model in the project's format, so ``quadflc compare`` scores it.

Train with the zoo (the ``zoo`` extra: ``pip install -e ".[zoo]"``)::

    python -m rl_zoo3.train --algo ppo --env QuadFLC-v0 --gym-packages quad_env \\
        --conf-file train/hyperparams/zoo/ppo.yml --tensorboard-log runs/zoo-tb

then import its run folder and score the model::

    python -m train.zoo import logs/ppo/QuadFLC-v0_1 --out runs/zoo-gains
    quadflc compare --model gains=runs/zoo-gains/model.zip --budget tiny

``train/hyperparams/zoo/ppo.yml`` is generated from the ``gains`` section of
``train/hyperparams/ppo.yml`` by ``python -m train.zoo hyperparams --out
train/hyperparams/zoo/ppo.yml`` (``tests/test_zoo.py`` checks that it is up to date).  The zoo
builds each env with ``gym.make("QuadFLC-v0", **env_kwargs)`` from plain YAML values, and the
env takes its task distribution and vehicle randomisation as objects; :class:`ProjectTask`
(the file's ``env_wrapper``) draws them from their YAML form at every reset and hands them to
the env as reset options, from the env's own generator.  The zoo steps the envs through SB3's
``DummyVecEnv`` (one Python env each), not the native vector env, so it trains several times
slower than ``quadflc train``.

**The zoo's VecNormalize statistics** (``vecnormalize.pkl``) are a pickle.  :func:`read_vecnormalize`
reads them without running the file's code: a restricted unpickler resolves only NumPy's array
constructors to NumPy and every other name in the file to an inert record, so no class or
function the file names is imported or called.  Convert only your own training output all the same.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from quad_env.core import OBS_SIZE
from quad_env.scenarios import ParamRandomization
from train.config import MODES, check_env_kwargs, check_hyperparams, load_hyperparams, policy_kwargs, task_distribution

ENV_ID = "QuadFLC-v0"
ZOO_HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "zoo" / "ppo.yml"
PROJECT_HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"
#: the mode the zoo file trains (the zoo keys hyperparameters by env id: one mode per file)
ZOO_MODE = "gains"
#: env kwargs that ProjectTask draws at each reset (the zoo passes plain values only)
DRAWN_KWARGS = ("scenario", "param_randomization")
#: the training wrappers of train/hyperparams/ppo.yml that ProjectTask carries over
ZOO_WRAPPERS = ("motor_tau",)


# 1. the env wrapper -------------------------------------------------------------------------------
class ProjectTask(gym.Wrapper):
    """Each episode's task and vehicle drawn as the env draws them from its ``scenario`` (a
    TaskDistribution) and ``param_randomization`` kwargs, given here in their YAML form (the
    ``scenario`` and ``param_randomization`` sections of ``train/hyperparams/ppo.yml``) and
    passed to the env as the reset options ``"scenario"`` and ``"params"``; ``motor_tau``
    (``[low, high]`` s) draws each episode's rotor time constant too (``wrappers.motor_tau``).
    The draws come from the env's generator: ``reset(seed=s)`` seeds it first."""

    def __init__(self, env: gym.Env, scenario: dict | None = None, param_randomization: dict | None = None,
                 motor_tau: list[float] | None = None) -> None:
        super().__init__(env)
        self.task = None if scenario is None else task_distribution(scenario)
        self.randomization = None if param_randomization is None else ParamRandomization(
            **{k: tuple(v) for k, v in param_randomization.items()})
        if motor_tau is not None and not (isinstance(motor_tau, (list, tuple)) and len(motor_tau) == 2
                                          and 0.0 <= motor_tau[0] <= motor_tau[1] <= 10.0):
            raise ValueError(f"motor_tau must be [low, high] with 0 <= low <= high <= 10 (s), got {motor_tau!r}")
        self.motor_tau = None if motor_tau is None else (float(motor_tau[0]), float(motor_tau[1]))
        self.base = env.unwrapped.config.params

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            gym.Env.reset(self.env.unwrapped, seed=seed)  # seeds the env's generator, nothing else
        rng = self.env.unwrapped.np_random
        drawn: dict[str, Any] = {}
        if self.task is not None:
            drawn["scenario"] = self.task.sample(rng)
        vehicle = self.base if self.randomization is None else self.randomization.sample(self.base, rng)
        if self.motor_tau is not None:
            vehicle = replace(vehicle, motor_tau=float(rng.uniform(*self.motor_tau)))
        if vehicle is not self.base:
            drawn["params"] = vehicle
        return self.env.reset(options={**drawn, **(options or {})})


# 2. the project's hyperparameters in the zoo's format ---------------------------------------------
def zoo_hyperparams(mode: str = ZOO_MODE, path: Path = PROJECT_HYPERPARAMS) -> tuple[dict[str, Any], list[str]]:
    """rl-zoo3's ``ppo.yml`` entry for ``QuadFLC-v0`` from the project's ``mode`` section, and the
    training wrappers of that section the zoo run leaves out (:data:`ZOO_WRAPPERS` are carried
    over by :class:`ProjectTask`).  The entry holds the budget, the envs, VecNormalize, the PPO
    kwargs (a linear learning rate to 0 as the zoo's ``lin_<start>``), ``policy_kwargs`` as a
    mapping (SB3's default activation, tanh, left out: the zoo would need Python code for a
    class), the plain env kwargs, and :class:`ProjectTask` with the drawn ones."""
    hp = load_hyperparams(mode, Path(path))
    check_hyperparams(mode, hp, f"{Path(path).name} [{mode}]")
    pk = dict(hp["ppo"].get("policy_kwargs") or {})
    activation = pk.pop("activation_fn", "tanh")
    if activation != "tanh":
        raise ValueError(f"{Path(path).name} [{mode}]: policy_kwargs.activation_fn {activation!r}; the zoo file takes SB3's "
                         "default (tanh) only, as a class would have to be written as Python code")
    env = dict(hp["env"])
    wrapper = {k: env.pop(k) for k in DRAWN_KWARGS if k in env}
    wrappers = dict(hp.get("wrappers") or {})
    wrapper.update({k: wrappers.pop(k) for k in ZOO_WRAPPERS if k in wrappers})
    entry: dict[str, Any] = {
        "n_timesteps": int(hp["total_timesteps"]),
        "n_envs": int(hp["num_envs"]),
        "policy": "MlpPolicy",
        "env_kwargs": {"control": mode, **env},
    }
    if wrapper:
        entry["env_wrapper"] = [{"train.zoo.ProjectTask": wrapper}]
    if hp.get("normalize"):
        entry["normalize"] = dict(hp["normalize"])
    entry.update({k: v for k, v in hp["ppo"].items() if k != "policy_kwargs"})
    lr = entry.get("learning_rate")
    if isinstance(lr, dict):  # {linear: [start, 0]} is the zoo's "lin_<start>"
        start, end = lr["linear"]
        if end != 0:
            raise ValueError(f"{Path(path).name} [{mode}]: learning_rate {lr!r}; the zoo's linear schedule ('lin_<start>') "
                             "ends at 0 only")
        entry["learning_rate"] = f"lin_{start:g}"
    if pk:
        entry["policy_kwargs"] = pk
    return {ENV_ID: entry}, sorted(wrappers)


def zoo_hyperparams_text(mode: str = ZOO_MODE, path: Path = PROJECT_HYPERPARAMS) -> str:
    """The zoo file's text: a header saying where it comes from, then :func:`zoo_hyperparams`."""
    entry, left_out = zoo_hyperparams(mode, path)
    header = (f"# rl-zoo3 hyperparameters of {ENV_ID} ({mode} mode), generated from train/hyperparams/ppo.yml by\n"
              "#   python -m train.zoo hyperparams --out train/hyperparams/zoo/ppo.yml\n"
              "# Train: python -m rl_zoo3.train --algo ppo --env QuadFLC-v0 --gym-packages quad_env "
              "--conf-file train/hyperparams/zoo/ppo.yml\n")
    if left_out:
        header += f"# Training wrappers of ppo.yml this file leaves out (quadflc train only): {', '.join(left_out)}\n"
    return header + yaml.safe_dump(entry, sort_keys=False, default_flow_style=None, width=160)


# 3. a zoo run's model in the project's format ------------------------------------------------------
class _Record:
    """What the restricted unpickler makes of any object the file names: its arguments and state,
    kept as data; nothing of the named class runs."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs, self.state = args, kwargs, None

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _SafeUnpickler(pickle.Unpickler):
    """NumPy's array constructors resolve to NumPy; every other global to :class:`_Record`."""

    NUMPY = {("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
             ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
             ("numpy._core.multiarray", "scalar"), ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer")}

    def find_class(self, module: str, name: str):
        if (module, name) in self.NUMPY:
            return getattr(np, name) if module == "numpy" else _numpy_function(module, name)
        return _Record

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("persistent ids are not allowed")


def _numpy_function(module: str, name: str):
    import importlib

    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):  # numpy 1.x has numpy.core, numpy 2.x numpy._core
        other = module.replace("numpy._core", "numpy.core") if "_core" in module else module.replace("numpy.core", "numpy._core")
        return getattr(importlib.import_module(other), name)


def read_vecnormalize(path: Path) -> dict[str, Any]:
    """The observation statistics of an SB3 ``vecnormalize.pkl`` in the project's metadata form
    (:func:`train.models.obs_stats`), or None if it does not normalise observations; read by
    :class:`_SafeUnpickler` (see the module docstring).  ValueError if the file does not hold them."""
    with open(path, "rb") as fh:
        try:
            top = _SafeUnpickler(fh).load()
        except Exception as exc:  # noqa: BLE001 - any malformed pickle: one line naming the file
            raise ValueError(f"{path}: not a readable VecNormalize file ({type(exc).__name__}: {exc})") from None
    state = top.state if isinstance(top, _Record) else None
    if not isinstance(state, dict) or "obs_rms" not in state:
        raise ValueError(f"{path}: not an SB3 VecNormalize file (no obs_rms in its state)")
    if not state.get("norm_obs", False):
        return None
    rms = state["obs_rms"].state if isinstance(state["obs_rms"], _Record) else None
    if not isinstance(rms, dict) or not {"mean", "var", "count"} <= set(rms):
        raise ValueError(f"{path}: its obs_rms has no mean, var and count")
    mean, var = np.asarray(rms["mean"], dtype=np.float64), np.asarray(rms["var"], dtype=np.float64)
    if mean.ndim != 1 or var.shape != mean.shape:
        # (their size against the env's observation is checked with the model's metadata)
        raise ValueError(f"{path}: observation statistics of shapes {mean.shape} and {var.shape}; QuadFLC-v0 observations are vectors")
    return {"mean": mean.tolist(), "var": var.tolist(), "count": float(rms["count"]),
            "clip_obs": float(state["clip_obs"]), "epsilon": float(state["epsilon"])}


class _ZooConfigLoader(yaml.SafeLoader):
    """yaml's safe loader, plus the one tag rl-zoo3 writes into ``config.yml``: an OrderedDict
    (as a list of [key, value] pairs), read as a dict."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {k: v for k, v in pairs}


_ZooConfigLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def read_zoo_config(path: Path) -> dict[str, Any]:
    """A zoo run's ``config.yml`` (its hyperparameters) as a dict; a list of [key, value] pairs
    is read as a mapping."""
    data = yaml.load(Path(path).read_text(), Loader=_ZooConfigLoader)  # noqa: S506 - a SafeLoader subclass
    if isinstance(data, list):
        data = {k: v for k, v in data}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected the zoo's hyperparameters (a mapping), got {type(data).__name__}")
    return data


def _run_files(run_dir: Path, which: str) -> tuple[Path, Path]:
    """(the model zip, the folder of config.yml and vecnormalize.pkl) of a zoo run folder."""
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such zoo run folder (rl-zoo3 writes logs/<algo>/<env id>_<n>/)")
    params = run_dir / ENV_ID
    model = run_dir / ("best_model.zip" if which == "best" else f"{ENV_ID}.zip")
    if not model.is_file():
        found = sorted(p.name for p in run_dir.glob("*.zip"))
        raise ValueError(f"{run_dir}: no {model.name} (a {which!r} model); the folder holds {found or 'no .zip'}")
    if not (params / "config.yml").is_file():
        raise ValueError(f"{run_dir}: no {ENV_ID}/config.yml (the zoo's saved hyperparameters)")
    return model, params


def import_run(run_dir: Path | str, out_dir: Path | str, which: str = "final") -> Path:
    """Write a zoo run's model (``which``: ``"final"``, the zoo's ``QuadFLC-v0.zip``, or
    ``"best"``, its ``best_model.zip``) to ``out_dir/model.zip`` with its metadata JSON (format 2,
    :func:`train.models.save_model`'s fields) beside it; return the zip's path.  The mode, env
    kwargs and policy come from the run's ``config.yml``; the observation statistics from its
    ``vecnormalize.pkl`` (:func:`read_vecnormalize`).  The zip is copied with the entry that makes
    ``PPO.load`` refuse it (:mod:`train.sb3_guard`: it would fly without the statistics), every
    member as it was otherwise; :func:`train.models.load_model` reads it without unpickling."""
    from train.models import (
        METADATA_FORMAT,
        POLICY_CLASS,
        atomic_write_bytes,
        check_metadata,
        metadata_path,
        package_version,
        quadflc_version,
        read_zip_members,
        sb3_data,
    )
    from train.sb3_guard import guard_zip

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    if which not in ("final", "best"):
        raise ValueError(f"which must be 'final' or 'best', got {which!r}")
    model_zip, params = _run_files(run_dir, which)
    config = read_zoo_config(params / "config.yml")
    if config.get("policy", POLICY_CLASS) != POLICY_CLASS:
        raise ValueError(f"{run_dir}: policy {config.get('policy')!r}; only {POLICY_CLASS!r} models are imported")
    env = dict(config.get("env_kwargs") or {})
    mode = env.pop("control", "gains")
    if mode not in MODES:
        raise ValueError(f"{run_dir}: env_kwargs control {mode!r}; allowed: {', '.join(MODES)}")
    for wrapper in config.get("env_wrapper") or []:
        name, kwargs = next(iter(wrapper.items())) if isinstance(wrapper, dict) else (wrapper, {})
        if name != "train.zoo.ProjectTask":
            raise ValueError(f"{run_dir}: env_wrapper {name!r}; the project's env kwargs cannot say what it did")
        env.update({k: v for k, v in (kwargs or {}).items() if k in DRAWN_KWARGS})
    pk = config.get("policy_kwargs") or {}
    if isinstance(pk, str):
        raise ValueError(f"{run_dir}: policy_kwargs is Python code ({pk!r}); the importer reads a mapping only")
    policy_kwargs(pk)
    normalize = config.get("normalize")
    stats = None
    if normalize:
        pkl = params / "vecnormalize.pkl"
        if not pkl.is_file():
            raise ValueError(f"{run_dir}: the run normalises observations but has no {ENV_ID}/vecnormalize.pkl")
        stats = read_vecnormalize(pkl)
    raw = model_zip.read_bytes()
    data = sb3_data(read_zip_members(model_zip)["data"], model_zip)
    obs_size = _space_size(data.get("observation_space"))
    act_size = _space_size(data.get("action_space"))
    meta = {
        "format": METADATA_FORMAT,
        "algorithm": "PPO",
        "mode": mode,
        "observation_size": obs_size if obs_size is not None else OBS_SIZE,
        "action_size": act_size if act_size is not None else (4 if mode == "direct" else 6),
        "policy": POLICY_CLASS,
        "policy_kwargs": pk,
        "env_kwargs": env,
        "obs_normalization": stats,
        "num_timesteps": int(data.get("num_timesteps", 0)),
        "quadflc_version": quadflc_version(),
        "stable_baselines3_version": package_version("stable_baselines3"),
        "source": {"rl_zoo3_run": run_dir.name, "model": model_zip.name},
    }
    out = out_dir / "model.zip"
    check_env_kwargs(mode, env, f"{run_dir} env_kwargs")
    check_metadata(meta, out, mode)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, guard_zip(raw, str(model_zip)))
    atomic_write_bytes(metadata_path(out), (json.dumps(meta, indent=2) + "\n").encode())
    return out


def _space_size(space: Any) -> int | None:
    """The size of a Box in SB3's JSON ``data`` (its ``_shape``), when it is there."""
    shape = space.get("_shape") if isinstance(space, dict) else None
    return int(shape[0]) if isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int) else None


# 4. command line --------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.zoo", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    imp = sub.add_parser("import", help="write a zoo run's model in the project's format (zip + metadata JSON)",
                         description="Write a zoo run's model to OUT/model.zip with its metadata JSON, for quadflc compare "
                                     "--model MODE=OUT/model.zip.  The run's vecnormalize.pkl is a pickle: it is read by a "
                                     "restricted unpickler that runs none of the file's code (only NumPy's array "
                                     "constructors are resolved); convert only your own training output all the same.")
    imp.add_argument("run_dir", metavar="ZOO_LOG_DIR", help="the zoo's run folder, e.g. logs/ppo/QuadFLC-v0_1")
    imp.add_argument("--out", required=True, metavar="DIR", help="where to write model.zip and model.json")
    imp.add_argument("--which", choices=("final", "best"), default="final",
                     help="the run's final model (QuadFLC-v0.zip) or its best evaluated one (best_model.zip)")
    hp = sub.add_parser("hyperparams", help="print (or write) the zoo's ppo.yml from train/hyperparams/ppo.yml")
    hp.add_argument("--mode", choices=MODES, default=ZOO_MODE)
    hp.add_argument("--out", default=None, metavar="FILE", help="write here instead of printing")
    args = parser.parse_args(argv)
    try:
        if args.command == "import":
            out = import_run(args.run_dir, args.out, args.which)
            print(f"wrote {out} and {out.with_suffix('.json').name}; score it with: quadflc compare --model "
                  f"{json.loads(out.with_suffix('.json').read_text())['mode']}={out}", file=sys.stderr)
        else:
            text = zoo_hyperparams_text(args.mode)
            if args.out:
                Path(args.out).parent.mkdir(parents=True, exist_ok=True)
                Path(args.out).write_text(text)
            else:
                sys.stdout.write(text)
    except (ValueError, FileNotFoundError) as exc:
        parser.exit(2, f"python -m train.zoo: error: {exc}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
