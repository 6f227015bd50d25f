"""Ray Tune sweeps over QuadFLC training: PPO hyperparameters, env kwargs, seeds and control mode, or
FLC gain sets, each trial scored by the project's scoreboard (:func:`train.evaluate.evaluate`).

    python -m train.sweep train/sweeps/ppo-gains-asha.yml              # or: quadflc sweep FILE
    python -m train.sweep train/sweeps/ppo-gains-asha.yml --resume     # after an interruption
    python -m train.sweep FILE --address auto                          # on a running Ray cluster

A sweep file (``train/sweeps/*.yml``) names a **trainable**, a **search space**, a **searcher** and
a **scheduler**:

* ``trainable: ppo`` trains each trial with the project's own training code
  (:func:`train.ppo.train`, in the trial's working directory) and reports the held-out score
  every ``trial.report_every`` env steps (the run's own evaluations, ``evaluations.csv``), with a
  checkpoint (the run directory, so a restored trial continues with :func:`train.ppo.resume`),
  and at the end the score of the final model.  ``trainable: flc-gains`` scores one FLC gain set
  per trial (no training): the paper's output gains GU_i scaled by ``2 ** log2_gu.<loop>``.
* ``space``: dotted keys, each a fixed value or a distribution: ``{uniform: [lo, hi]}``,
  ``{loguniform: [lo, hi]}``, ``{randint: [lo, hi]}`` (hi excluded), ``{choice: [...]}``,
  ``{grid: [...]}`` (every value, with the ``basic`` searcher only).  ``ppo.<kwarg>`` (including
  ``ppo.policy_kwargs.<key>``) and ``env.<kwarg>`` override the mode's section of the
  hyperparameter file; ``seed``, ``mode`` (the control mode) and ``num_envs`` set the run;
  ``log2_gu.<loop>`` (z, roll, pitch, yaw, x, y) the gain set of ``flc-gains``.
* ``searcher``: ``{type: optuna, sampler: tpe | cmaes | random, seed}`` (Optuna's samplers;
  ``cmaes`` is CMA-ES, for continuous spaces such as gain sets) or ``{type: basic, seed}``
  (Tune's random and grid search).  ``repeat: K`` runs each sampled configuration with K seeds
  (``seed + 0 .. K-1``) and gives the searcher their mean score.
* ``scheduler``: ``{type: asha, grace_period, reduction_factor}`` (stops the worst trials at
  each rung of reports) or ``{type: fifo}`` (every trial runs its full budget).

The trial metric is ``ise_position``: the mean over the held-out episodes of
``EpisodeResult.metrics["ise_position"]`` (lower is better).  A sweep writes into
``<storage>/<name>/`` Tune's experiment directory and ``results.md`` / ``results.csv`` (the trials
ranked by their last score) and the best configuration: ``best_hyperparams.yml``, a
hyperparameter file keyed by mode in the format of ``train/hyperparams/ppo.yml`` (for
``TrainConfig(hyperparams_file=...)``), or ``best_gains.json``, a gain set in the format of
``baselines/gain_sets``.

Every trial sets its numba threads to ``quad_env.threads.threads_for`` of the CPUs Ray granted it
(``cpus_per_trial``), in the threads that step envs.

A sweep file is checked whole before Ray starts (:meth:`SweepSpec.from_yaml`): its keys and trial
settings, and every value its space can give a trial, applied to the mode's hyperparameters and
checked by the project's own checks (the env kwargs through the env's validation, PPO's ranges
and the run's resource bounds, :mod:`train.limits`).  The experiment's name is one folder name,
so it stays inside the storage folder.  ``quadflc sweep`` exits non-zero when every trial failed.
``resume`` restores Ray's own pickled state (``tuner.pkl``): trusted input only, and an experiment
folder owned by another user or writable by others is refused (:func:`check_restorable`).
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import json
import math
import shutil
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quad_env._files import atomic_write_text, read_bounded
from quad_env.threads import apply_cpu_grant
from train.config import HYPERPARAMS_FILE, MODES, load_hyperparams
from train.rllib import granted_cpus

METRIC = "ise_position"
TRAINABLES = ("ppo", "flc-gains")
SEARCHERS = ("optuna", "basic")
OPTUNA_SAMPLERS = ("tpe", "cmaes", "random")
SCHEDULERS = ("asha", "fifo")
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice", "grid")
#: the top-level keys of the search space besides the dotted ``ppo.``, ``env.`` and ``log2_gu.`` keys
RUN_KEYS = ("seed", "mode", "num_envs")
SPACE_PREFIXES = ("ppo.", "env.", "log2_gu.")
PPO_TRIAL_DEFAULTS = {"total_timesteps": 200_000, "num_envs": None, "report_every": 50_000, "eval_episodes": 64,
                      "eval_seed": 700_000}
GAINS_TRIAL_DEFAULTS = {"task": "random-disturbed", "eval_episodes": 64, "eval_seed": 700_000, "decimation": 1}
#: seconds between two looks at a running PPO trial's evaluations
POLL_S = 0.5


# 1. the sweep file -----------------------------------------------------------------------------------
@dataclass
class SweepSpec:
    """One sweep, as read from its YAML file (see the module docstring)."""

    name: str
    """Name of the experiment (its directory under the storage path)."""
    trainable: str = "ppo"
    """``ppo`` (train and score PPO) or ``flc-gains`` (score FLC gain sets)."""
    mode: str = "gains"
    """Control mode of the PPO runs (a ``mode`` key of the space overrides it per trial)."""
    num_samples: int = 8
    """Configurations the searcher samples (with ``grid`` values: repeats of the grid)."""
    max_concurrent_trials: int | None = None
    """Trials running at once (None: as many as the cluster's CPUs allow)."""
    cpus_per_trial: float = 1.0
    """CPUs Ray grants each trial; its numba threads follow (``threads_for``)."""
    repeat: int = 1
    """Seeds each sampled configuration is run with (``seed + 0 .. repeat - 1``); the searcher gets their mean."""
    searcher: dict[str, Any] = field(default_factory=lambda: {"type": "optuna", "sampler": "tpe", "seed": 0})
    """``{type: optuna, sampler: tpe | cmaes | random, seed}`` or ``{type: basic, seed}``."""
    scheduler: dict[str, Any] = field(default_factory=lambda: {"type": "fifo"})
    """``{type: asha, grace_period: 1, reduction_factor: 2}`` or ``{type: fifo}``."""
    trial: dict[str, Any] = field(default_factory=dict)
    """Fixed settings of every trial (``ppo``: total_timesteps, num_envs, report_every,
    eval_episodes, eval_seed; ``flc-gains``: task, eval_episodes, eval_seed, decimation)."""
    space: dict[str, Any] = field(default_factory=dict)
    """The search space: dotted keys, fixed values or distributions."""
    hyperparams_file: Path = HYPERPARAMS_FILE
    """The hyperparameter file the ``ppo`` trials start from (relative paths: from the sweep file's directory)."""
    max_failures: int = 1
    """Retries of a trial that raised (from its latest checkpoint)."""

    def __post_init__(self) -> None:
        _check_choice("trainable", self.trainable, TRAINABLES)
        _check_choice("mode", self.mode, MODES)
        for name, low in (("num_samples", 1), ("repeat", 1), ("max_failures", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.max_concurrent_trials is not None and (not isinstance(self.max_concurrent_trials, int) or self.max_concurrent_trials < 1):
            raise ValueError(f"max_concurrent_trials must be a positive integer or None, got {self.max_concurrent_trials!r}")
        if isinstance(self.cpus_per_trial, bool) or not isinstance(self.cpus_per_trial, (int, float)) or not self.cpus_per_trial > 0:
            raise ValueError(f"cpus_per_trial must be a number > 0, got {self.cpus_per_trial!r}")
        _check_choice("searcher.type", self.searcher.get("type"), SEARCHERS)
        if self.searcher["type"] == "optuna":
            _check_choice("searcher.sampler", self.searcher.get("sampler", "tpe"), OPTUNA_SAMPLERS)
        _check_choice("scheduler.type", self.scheduler.get("type"), SCHEDULERS)
        defaults = PPO_TRIAL_DEFAULTS if self.trainable == "ppo" else GAINS_TRIAL_DEFAULTS
        unknown = set(self.trial) - set(defaults)
        if unknown:
            raise ValueError(f"trial has unknown keys {sorted(unknown)} for trainable {self.trainable!r}; valid: {sorted(defaults)}")
        self.trial = {**defaults, **self.trial}
        if not isinstance(self.space, dict):
            raise TypeError(f"space must be a mapping of dotted keys to values or distributions, got {type(self.space).__name__}")
        for key, value in self.space.items():
            if not isinstance(key, str) or (key not in RUN_KEYS and not key.startswith(SPACE_PREFIXES)):
                raise ValueError(f"space key {key!r} is not one of {RUN_KEYS} nor starts with one of {SPACE_PREFIXES}")
            if key.startswith("log2_gu."):
                from quad_env.cascade import LOOPS

                _check_choice(f"the loop of space key {key!r}", key.split(".", 1)[1], LOOPS)
            candidates(key, value)  # (checks its form)
        if any(_is_grid(v) for v in self.space.values()) and self.searcher["type"] != "basic":
            raise ValueError(f"grid values need searcher type 'basic' (Tune's grid search), got {self.searcher['type']!r}")
        self.hyperparams_file = Path(self.hyperparams_file)
        check_name(self.name)
        if not self.space:
            raise ValueError("a sweep needs a space: at least one key to search (see train/sweeps/*.yml)")
        check_trial(self.trainable, self.trial)
        check_space_values(self)

    @classmethod
    def from_yaml(cls, path: Path | str) -> SweepSpec:
        """The sweep of the YAML file ``path``, checked whole (the __post_init__ checks, the env
        kwargs through the env's validation, PPO's settings and the run's resource bounds) before
        Ray is started; every failure is a one-line ValueError naming the file."""
        path = Path(path)
        try:
            text = read_bounded(path, MAX_SWEEP_FILE_BYTES, "sweep file").decode("utf-8")
            data = yaml.safe_load(text)
        except OSError as exc:
            raise ValueError(f"{path}: cannot read the sweep file ({exc.strerror or exc})") from None
        except (UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: not a YAML sweep file ({' '.join(str(exc).split())[:300]})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: a sweep file is a mapping (name, trainable, space, searcher, scheduler, ...)")
        allowed = {f for f in cls.__dataclass_fields__}
        unknown = set(data) - allowed
        if unknown:
            raise ValueError(f"{path}: unknown keys {sorted(map(str, unknown))}; valid: {sorted(allowed)}")
        if isinstance(data.get("hyperparams_file"), str) and not Path(data["hyperparams_file"]).is_absolute():
            data["hyperparams_file"] = path.parent / data["hyperparams_file"]
        data.setdefault("name", path.stem)
        for key in ("searcher", "scheduler", "trial", "space"):
            if key in data and not isinstance(data[key], dict):
                raise ValueError(f"{path}: {key} must be a mapping, got {str(data[key])[:100]}")
        try:
            return cls(**data)
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{path}: {' '.join(str(exc).split())}") from None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hyperparams_file"] = str(self.hyperparams_file)
        return d

    def param_space(self) -> dict[str, Any]:
        """Tune's search space of the sweep (keys as in the file)."""
        return {key: _domain(value) for key, value in self.space.items()}


def _check_choice(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")


def _is_grid(value: Any) -> bool:
    return isinstance(value, dict) and set(value) == {"grid"}


def candidates(key: str, value: Any) -> list[Any]:
    """The values a space entry can give a trial, as far as they bound it: a fixed value, every
    ``choice`` or ``grid`` value, the ends and the middle of a ``uniform``/``loguniform`` range (as
    floats, as Tune samples them) and the lowest and highest ``randint`` (hi excluded).  ValueError
    for an entry of another form."""
    if not isinstance(value, dict):
        return [value]
    if len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
        raise ValueError(f"space[{key!r}] must be a value or one of {DISTRIBUTIONS} as {{name: args}}, got {value!r}")
    kind, args = next(iter(value.items()))
    if kind in ("choice", "grid"):
        if not isinstance(args, list) or not args:
            raise ValueError(f"space[{key!r}].{kind} must be a non-empty list of values, got {args!r}")
        return list(args)
    if not (isinstance(args, list) and len(args) == 2 and all(_finite_number(a) for a in args) and args[0] < args[1]):
        raise ValueError(f"space[{key!r}].{kind} must be [low, high] (finite numbers) with low < high, got {args!r}")
    if kind == "loguniform" and args[0] <= 0:
        raise ValueError(f"space[{key!r}].loguniform needs low > 0, got {args!r}")
    if kind == "randint":
        if not all(isinstance(a, int) for a in args):
            raise ValueError(f"space[{key!r}].randint must be [low, high] integers, got {args!r}")
        return [args[0], args[1] - 1]
    return [float(args[0]), float(args[1]), (args[0] + args[1]) / 2]  # (Tune samples floats)


def _finite_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _domain(value: Any):
    """The Tune domain of one (checked) space entry; a plain value stays fixed."""
    from ray import tune

    if not isinstance(value, dict):
        return value
    kind, args = next(iter(value.items()))
    if kind == "choice":
        return tune.choice(args)
    if kind == "grid":
        return tune.grid_search(args)
    return {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint}[kind](*args)


#: the largest sweep file read (bytes)
MAX_SWEEP_FILE_BYTES = 1 << 20
#: the largest |log2_gu| of a gain sweep (a factor of about a million on a gain)
LOG2_GU_MAX = 20.0


def check_name(name: Any) -> None:
    """A sweep's name is one folder name: its experiment stays inside the storage folder."""
    if not isinstance(name, str) or not name or name in (".", "..") or any(c in name for c in "/\\\0") or name.startswith("."):
        raise ValueError(f"name must be a folder name (no '/', '\\', leading '.', '..' or NUL; the experiment goes in "
                         f"STORAGE/NAME), got {name!r}")
    if len(name.encode()) > 200:
        raise ValueError(f"name must be at most 200 bytes (a folder name), got {len(name.encode())}")


def check_trial(trainable: str, trial: dict[str, Any]) -> None:
    """The fixed settings of every trial, each in its range."""
    from quad_env.envs.config import MAX_DECIMATION, MAX_NUM_ENVS
    from train.limits import MAX_EVAL_EPISODES

    def integer(key: str, low: int, high: int, optional: bool = False) -> None:
        v = trial.get(key)
        if optional and v is None:
            return
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
            raise ValueError(f"trial.{key} must be an integer in [{low:,}, {high:,}]{' or null' if optional else ''}, got {v!r}")

    integer("eval_episodes", 1, MAX_EVAL_EPISODES)
    integer("eval_seed", 0, 2**63 - 1)
    if trainable == "ppo":
        integer("total_timesteps", 1, 10**12)
        integer("report_every", 1, 10**12)
        integer("num_envs", 1, MAX_NUM_ENVS, optional=True)
    else:
        from quad_env.scenarios import PAPER_SCENARIOS
        from train.evaluate import TASKS

        _check_choice("trial.task", trial.get("task"), (*PAPER_SCENARIOS, *TASKS))
        integer("decimation", 1, MAX_DECIMATION)


def check_space_values(spec: SweepSpec) -> None:
    """Every value the space can give a trial (:func:`candidates`) checked as the trial would use it,
    before Ray starts: ``seed`` an integer >= 0, ``mode`` a control mode, ``num_envs`` and the
    ``ppo.``/``env.`` keys applied to the mode's hyperparameters and checked by the project's own
    checks (train.config.check_hyperparams: the env kwargs through the env's validation, PPO's and
    VecNormalize's kwargs; train.limits: PPO's ranges and the run's resource bounds), each value
    alone and all first values together; the ``log2_gu.`` keys as the FLC gains of the trial's env."""
    from quad_env._validation import check_seed

    space = {key: candidates(key, value) for key, value in spec.space.items()}
    for value in space.get("seed", []):
        try:
            check_seed("space['seed']", value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{exc} (a trial's seed; use choice or randint)") from None
    if spec.trainable == "flc-gains":
        _check_gain_values(spec, space)
        return
    modes = space.get("mode", [spec.mode])
    for mode in modes:
        _check_choice("space['mode']", mode, MODES)
    first = {key: values[0] for key, values in space.items()}
    for mode in modes:
        trials = [(f"space[{key!r}] = {value!r}", {**first, key: value}) for key, values in space.items() for value in values]
        for where, config in [(f"space (first values) {first}", first), *trials]:
            _check_ppo_trial(spec, {**config, "mode": mode}, where)


def _check_ppo_trial(spec: SweepSpec, config: dict[str, Any], where: str) -> None:
    from train.config import TrainConfig, check_hyperparams
    from train.limits import check_run_resources

    where = f"{where}, mode {config['mode']!r}"
    try:
        mode, _, hp = trial_hyperparams(spec.to_dict(), {k: v for k, v in config.items() if k != "seed"})
    except (TypeError, AttributeError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    if isinstance(hp.get("num_envs"), float) or isinstance(config.get("num_envs"), float):
        raise ValueError(f"{where}: num_envs must be an integer")
    check_hyperparams(mode, hp, where)
    check_run_resources(TrainConfig(mode=mode, eval_episodes=int(spec.trial["eval_episodes"])), hp, where)


def _check_gain_values(spec: SweepSpec, space: dict[str, list[Any]]) -> None:
    from quad_env.envs.env import QuadFLCEnv

    for key, values in space.items():
        if not key.startswith("log2_gu."):
            raise ValueError(f"space key {key!r}: a flc-gains sweep searches log2_gu.<loop> keys only")
        for value in values:
            if not (_finite_number(value) and abs(value) <= LOG2_GU_MAX):
                raise ValueError(f"space[{key!r}] values must be numbers in [-{LOG2_GU_MAX:g}, {LOG2_GU_MAX:g}], got {value!r}")
            gains = trial_gains({key: value})
            QuadFLCEnv(control="gains", decimation=int(spec.trial["decimation"]), base_gains=gains.as_array())


# 2. a trial's settings from its sampled configuration --------------------------------------------------
def _set_dotted(target: dict[str, Any], dotted: str, value: Any) -> None:
    *path, last = dotted.split(".")
    for part in path:
        target = target.setdefault(part, {})
    target[last] = value


def trial_hyperparams(spec: dict[str, Any], config: dict[str, Any]) -> tuple[str, int, dict[str, Any]]:
    """The control mode, seed and hyperparameter section (train/hyperparams/ppo.yml format) of a
    ``ppo`` trial: the mode's section of the sweep's hyperparameter file with the sampled
    ``ppo.``/``env.`` values and the trial's fixed budget applied."""
    mode = config.get("mode", spec["mode"])
    _check_choice("mode", mode, MODES)
    seed = int(config.get("seed", 0)) + int(config.get("__trial_index__", 0))
    hp = load_hyperparams(mode, Path(spec["hyperparams_file"]))
    for key, value in config.items():
        if key.startswith(("ppo.", "env.")):
            _set_dotted(hp, key, value)
    hp["total_timesteps"] = int(spec["trial"]["total_timesteps"])
    num_envs = config.get("num_envs", spec["trial"].get("num_envs"))
    if num_envs is not None:
        hp["num_envs"] = int(num_envs)
    return mode, seed, hp


def trial_gains(config: dict[str, Any]):
    """The FLC gain set of a ``flc-gains`` trial: the paper's, each loop's GU times ``2 ** log2_gu.<loop>``."""
    from baselines.fuzzy import FLCGains
    from quad_env.cascade import LOOPS

    scales = [2.0 ** float(config.get(f"log2_gu.{loop}", 0.0)) for loop in LOOPS]
    return FLCGains.paper().with_output_scales(scales, name="sweep")


def _node() -> dict[str, Any]:
    import ray

    return {"node_id": ray.get_runtime_context().get_node_id()}


def _score(results) -> dict[str, float]:
    """The trial metric (mean ``ise_position`` over the episodes) and its companions."""
    ise = np.array([r.metrics["ise_position"] for r in results])
    rmse = np.array([r.metrics["rmse_position"] for r in results])
    return {METRIC: float(ise.mean()), "rmse_position": float(rmse.mean()),
            "failure_rate": float(np.mean([r.failed for r in results])), "episodes": len(results)}


# 3. the trainables -------------------------------------------------------------------------------------
def gains_trial(config: dict[str, Any], spec: dict[str, Any]) -> None:
    """Tune trainable: score one FLC gain set (paper FLC, gains-mode env, zero action) on the held-out episodes."""
    from ray import tune

    from train.evaluate import Contender, episode_set, evaluate
    from train.ppo import ZeroPolicy

    apply_cpu_grant(granted_cpus())
    t = spec["trial"]
    gains = trial_gains(config)
    contender = Contender("flc-sweep", {"control": "gains", "decimation": int(t["decimation"]), "base_gains": gains.as_array()},
                          lambda env: ZeroPolicy())
    results = evaluate(contender, episode_set(t["task"], int(t["eval_episodes"]), int(t["eval_seed"])))
    tune.report({**_score(results), "gains": [list(r) for r in gains.table], **_node()})


class _TrainingThread(threading.Thread):
    """Runs ``train.ppo.train``/``resume`` with the trial's numba threads; keeps what it raised."""

    def __init__(self, target, num_cpus: float) -> None:
        super().__init__(daemon=True, name="quadflc-ppo")
        self._target = target
        self._num_cpus = num_cpus
        self.error: BaseException | None = None
        self.model_path: Path | None = None

    def run(self) -> None:
        try:
            apply_cpu_grant(self._num_cpus)
            self.model_path = self._target()
        except BaseException as exc:  # (re-raised in the trial's thread)
            self.error = exc


def _read_evaluations(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    return list(csv.DictReader(io.StringIO(path.read_text())))


def _snapshot(run_dir: Path, state: dict[str, Any]) -> Path:
    """A copy of the run directory (without TensorBoard logs) plus the sweep's own state: the checkpoint Tune keeps."""
    snap = Path(tempfile.mkdtemp(prefix="quadflc-ckpt-"))
    for attempt in range(5):  # (the run may rotate a checkpoint away while it is copied: copy again)
        try:
            shutil.copytree(run_dir, snap / "run", ignore=shutil.ignore_patterns("tb", ".*"))
            break
        except (shutil.Error, FileNotFoundError):
            shutil.rmtree(snap / "run", ignore_errors=True)
            if attempt == 4:
                raise
            time.sleep(0.2)
    atomic_write_text(snap / "sweep_state.json", json.dumps(state) + "\n")
    return snap


def ppo_trial(config: dict[str, Any], spec: dict[str, Any]) -> None:
    """Tune trainable: train PPO with :func:`train.ppo.train` (or continue a restored trial with
    :func:`train.ppo.resume`), report the run's held-out evaluations as they are written, and
    finally the final model's score on the held-out episodes."""
    from ray import tune

    from train.config import TrainConfig
    from train.evaluate import Contender, evaluate
    from train.models import load_model
    from train.ppo import heldout_episodes, latest_checkpoint, resume, shared_env_kwargs, train

    num_cpus = granted_cpus()
    apply_cpu_grant(num_cpus)
    t = spec["trial"]
    mode, seed, hp = trial_hyperparams(spec, config)
    work = Path(tempfile.mkdtemp(prefix="ppo-", dir=Path.cwd()))
    hp_file = work / "sweep_hyperparams.yml"
    atomic_write_text(hp_file, yaml.safe_dump({mode: hp}, sort_keys=False))
    run_dir = work / "run"
    every = int(t["report_every"])
    train_config = TrainConfig(mode=mode, seed=seed, run_dir=run_dir, hyperparams_file=hp_file, eval_episodes=int(t["eval_episodes"]),
                               eval_seed=int(t["eval_seed"]), eval_freq=every, checkpoint_freq=every, keep_checkpoints=1, progress_bar=False,
                               tensorboard=False)
    reported = 0  # env steps of the last evaluation reported
    start = lambda: train(train_config)  # noqa: E731
    checkpoint = tune.get_checkpoint()
    resumed_from = 0
    if checkpoint is not None:
        with checkpoint.as_directory() as d:
            state = json.loads((Path(d) / "sweep_state.json").read_text())
            shutil.copytree(Path(d) / "run", run_dir)
        if latest_checkpoint(run_dir) is not None:
            reported = resumed_from = int(state["reported"])
            start = lambda: resume(run_dir)  # noqa: E731
        else:  # (a snapshot taken before the run's first checkpoint: start over)
            shutil.rmtree(run_dir)
    runner = _TrainingThread(start, num_cpus)
    runner.start()
    total = int(hp["total_timesteps"])
    last_ckpt = latest_checkpoint(run_dir) if run_dir.exists() else None
    while runner.is_alive():
        runner.join(POLL_S)
        rows = [r for r in _read_evaluations(run_dir / "evaluations.csv") if reported < int(r["num_timesteps"]) < total]
        for row in rows:
            steps = int(row["num_timesteps"])
            # the run checkpoints right after it evaluates: wait for that checkpoint (or the run's end)
            deadline = time.monotonic() + 60.0
            while runner.is_alive() and latest_checkpoint(run_dir) == last_ckpt and time.monotonic() < deadline:
                time.sleep(0.05)
            last_ckpt = latest_checkpoint(run_dir)
            reported = steps
            snap = _snapshot(run_dir, {"reported": steps})
            metrics = {METRIC: float(row["ise_position_mean"]), "rmse_position": float(row["rmse_position_mean"]),
                       "failure_rate": float(row["failure_rate"]), "env_steps": steps, "final": False,
                       "resumed_from_env_steps": resumed_from, **_node()}
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(snap)))
            shutil.rmtree(snap, ignore_errors=True)
    if runner.error is not None:
        raise runner.error
    policy = load_model(runner.model_path, mode=mode)
    contender = Contender(f"ppo-{mode}", {"control": mode}, lambda env: policy)
    episodes = heldout_episodes(train_config, hp)
    results = evaluate(contender, episodes, shared_env_kwargs(mode, hp))
    snap = _snapshot(run_dir, {"reported": total})
    tune.report({**_score(results), "env_steps": int(policy.meta["num_timesteps"]), "final": True, "mode": mode, "seed": seed,
                 "resumed_from_env_steps": resumed_from, **_node()}, checkpoint=tune.Checkpoint.from_directory(str(snap)))
    shutil.rmtree(snap, ignore_errors=True)


# 4. the sweep ------------------------------------------------------------------------------------------
def _searcher(spec: SweepSpec):
    s = spec.searcher
    if s["type"] == "basic":
        from ray.tune.search.basic_variant import BasicVariantGenerator

        searcher = BasicVariantGenerator(random_state=s.get("seed"), max_concurrent=spec.max_concurrent_trials or 0)
        return searcher if spec.repeat == 1 else _repeat(searcher, spec)
    import optuna
    from ray.tune.search.optuna import OptunaSearch

    seed = s.get("seed")
    sampler = {"tpe": lambda: optuna.samplers.TPESampler(seed=seed),
               "cmaes": lambda: optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False),
               "random": lambda: optuna.samplers.RandomSampler(seed=seed)}[s.get("sampler", "tpe")]()
    searcher = OptunaSearch(sampler=sampler, metric=METRIC, mode="min")
    if spec.repeat > 1:
        searcher = _repeat(searcher, spec)
    if spec.max_concurrent_trials:
        from ray.tune.search import ConcurrencyLimiter

        searcher = ConcurrencyLimiter(searcher, max_concurrent=spec.max_concurrent_trials)
    return searcher


def _repeat(searcher, spec: SweepSpec):
    from ray.tune.search import Repeater

    return Repeater(searcher, repeat=spec.repeat, set_index=True)


def _scheduler(spec: SweepSpec):
    s = spec.scheduler
    if s["type"] == "fifo":
        from ray.tune.schedulers import FIFOScheduler

        return FIFOScheduler()
    from ray.tune.schedulers import ASHAScheduler

    reports = max(1, math.ceil(spec.trial.get("total_timesteps", 1) / spec.trial.get("report_every", 1)))
    return ASHAScheduler(time_attr="training_iteration", max_t=reports + 1, grace_period=int(s.get("grace_period", 1)),
                         reduction_factor=float(s.get("reduction_factor", 2)))


def _trainable(spec: SweepSpec):
    from ray import tune

    fn = ppo_trial if spec.trainable == "ppo" else gains_trial
    return tune.with_resources(tune.with_parameters(fn, spec=spec.to_dict()), {"cpu": spec.cpus_per_trial})


@dataclass
class SweepResult:
    """What a sweep wrote: the experiment directory, the ranked rows, the table and best-config files."""

    experiment_dir: Path
    rows: list[dict[str, Any]]
    files: dict[str, Path]

    @property
    def best(self) -> dict[str, Any]:
        return self.rows[0]

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of the trials that raised."""
        return [r for r in self.rows if r["status"] == "error"]

    @property
    def all_failed(self) -> bool:
        """No trial finished without an error (the sweep produced nothing: its command exits non-zero)."""
        return len(self.failed) == len(self.rows)

    def failure_summary(self) -> str:
        first = next((r.get("_error") for r in self.failed if r.get("_error")), "no error text")
        return f"every trial failed ({len(self.rows)} of {len(self.rows)}); the first error: {first}"


def run_sweep(spec: SweepSpec, storage: Path | str = "runs/sweeps", address: str | None = None, resume: bool = False,
              num_cpus: int | None = None, verbose: int = 1) -> SweepResult:
    """Run (or with ``resume``, continue with ``Tuner.restore``) the sweep ``spec`` on Ray (the running
    one; else ``ray.init(address=address, num_cpus=num_cpus)``: a local Ray by default) and write its
    ranked table and best configuration into the experiment directory.  Its progress in finished
    trials goes to stderr (:mod:`train.sweep_progress`)."""
    import ray
    from ray import tune

    from train.sweep_progress import SweepProgress

    storage = Path(storage).resolve()
    experiment_dir = experiment_folder(spec, storage)
    if resume:
        check_restorable(experiment_dir)
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=num_cpus)
    trainable = _trainable(spec)
    if resume:
        if not tune.Tuner.can_restore(str(experiment_dir)):
            raise FileNotFoundError(f"{experiment_dir} holds no sweep to resume; run it without resume first")
        tuner = tune.Tuner.restore(str(experiment_dir), trainable, resume_unfinished=True, resume_errored=True)
    else:
        if tune.Tuner.can_restore(str(experiment_dir)):
            raise FileExistsError(f"{experiment_dir} already holds a sweep; resume it (--resume) or pick another --storage or name")
        tuner = tune.Tuner(
            trainable, param_space=spec.param_space(),
            tune_config=tune.TuneConfig(metric=METRIC, mode="min", search_alg=_searcher(spec), scheduler=_scheduler(spec),
                                        num_samples=spec.num_samples, reuse_actors=False),
            run_config=tune.RunConfig(name=spec.name, storage_path=str(storage), verbose=verbose,
                                      callbacks=[SweepProgress(spec.name, spec.num_samples)],  # (restored with the sweep)
                                      checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                                      failure_config=tune.FailureConfig(max_failures=spec.max_failures)))
    grid = tuner.fit()
    rows = ranked_rows(grid, spec)
    files = write_outputs(experiment_dir, spec, rows)
    return SweepResult(experiment_dir, rows, files)


def experiment_folder(spec: SweepSpec, storage: Path) -> Path:
    """``storage/name``, which must lie inside ``storage`` (a name with ``..`` or a symlink out is refused)."""
    storage = Path(storage).resolve()
    check_name(spec.name)
    folder = (storage / spec.name).resolve()
    if folder.parent != storage:
        raise ValueError(f"the experiment folder of sweep {spec.name!r} resolves to {folder}, outside the storage folder {storage}")
    return folder


#: Tune's pickled state in an experiment folder, which Tuner.restore unpickles
TUNER_STATE = "tuner.pkl"


def check_restorable(experiment_dir: Path) -> None:
    """``resume`` unpickles Ray's own state (``tuner.pkl``, with the trainable and the searcher):
    anyone who can write it can run code in this process.  Refuse (PermissionError) an experiment
    folder, or a ``tuner.pkl``, owned by another user or writable by others; a missing one is
    left to Tune's own message."""
    from quad_env._files import private_dir_problem, private_file_problem

    if not experiment_dir.exists():
        return
    problem = private_dir_problem(experiment_dir)
    if problem is None and (experiment_dir / TUNER_STATE).exists():
        problem = private_file_problem(experiment_dir / TUNER_STATE)
        where = experiment_dir / TUNER_STATE
    else:
        where = experiment_dir
    if problem is not None:
        raise PermissionError(f"{where} {problem}: --resume unpickles Ray's state from it, which runs code; resume only "
                              "your own sweeps (chmod go-w, or copy the experiment into a folder of your own)")


def ranked_rows(grid, spec: SweepSpec) -> list[dict[str, Any]]:
    """One row per trial with its configuration and last result, best (lowest ``ise_position``) first;
    trials without a result last."""
    rows = []
    for result in grid:
        m = result.metrics or {}
        config = {k: v for k, v in (result.config or {}).items() if k in spec.space or k == "__trial_index__"}
        rows.append({"trial_id": m.get("trial_id", Path(result.path).name if result.path else "?"),
                     "status": "error" if result.error else ("done" if m.get("final", spec.trainable == "flc-gains") else "stopped"),
                     **config, "env_steps": m.get("env_steps"), METRIC: m.get(METRIC), "rmse_position": m.get("rmse_position"),
                     "failure_rate": m.get("failure_rate"), "iterations": m.get("training_iteration"),
                     "resumed_from_env_steps": m.get("resumed_from_env_steps"), "node_id": m.get("node_id"),
                     "_metrics": m, "_error": None if not result.error else " ".join(str(result.error).split())[:500]})
    return sorted(rows, key=lambda r: (r[METRIC] is None, r[METRIC] if r[METRIC] is not None else 0.0))


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def write_outputs(experiment_dir: Path, spec: SweepSpec, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """``results.md`` and ``results.csv`` (ranked trials) and the best configuration file."""
    experiment_dir.mkdir(parents=True, exist_ok=True)
    columns = [k for k in rows[0] if not k.startswith("_")] if rows else ["trial_id"]
    table_cols = [c for c in columns if c != "node_id"]
    lines = [f"# Sweep {spec.name}: trials ranked by {METRIC} (mean over held-out episodes, lower is better)", "",
             "| rank | " + " | ".join(table_cols) + " |", "|---:|" + "---|" * len(table_cols)]
    lines += [f"| {i + 1} | " + " | ".join(_fmt(r.get(c)) for c in table_cols) + " |" for i, r in enumerate(rows)]
    files = {"table_md": experiment_dir / "results.md", "table_csv": experiment_dir / "results.csv"}
    atomic_write_text(files["table_md"], "\n".join(lines) + "\n")
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=["rank", *columns], extrasaction="ignore")
    writer.writeheader()
    writer.writerows({"rank": i + 1, **r} for i, r in enumerate(rows))
    atomic_write_text(files["table_csv"], buf.getvalue())
    best = next((r for r in rows if r[METRIC] is not None), None)
    if best is None:
        return files
    config = {k: best[k] for k in spec.space if k in best}
    if spec.trainable == "ppo":
        mode, seed, hp = trial_hyperparams(spec.to_dict(), {**config, "__trial_index__": best.get("__trial_index__", 0)})
        hp["total_timesteps"] = load_hyperparams(mode, spec.hyperparams_file)["total_timesteps"]  # the file's full budget
        header = (f"# Best configuration of sweep {spec.name!r} (trial {best['trial_id']}, seed {seed}): {METRIC} = {best[METRIC]:.6g}\n"
                  f"# after {best['env_steps']} env steps.  Train with it: TrainConfig(mode={mode!r}, seed={seed}, "
                  "hyperparams_file=<this file>).\n")
        files["best"] = experiment_dir / "best_hyperparams.yml"
        atomic_write_text(files["best"], header + yaml.safe_dump({mode: copy.deepcopy(hp)}, sort_keys=False))
    else:
        from baselines.fuzzy import FLCGains

        gains = FLCGains(trial_gains(config).table, f"{spec.name}-best")
        files["best"] = experiment_dir / "best_gains.json"
        gains.to_json(files["best"], sweep=spec.name, trial=best["trial_id"],
                                                                 **{METRIC: best[METRIC]}, log2_gu=config)
    return files


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m train.sweep", description="Run a Ray Tune sweep of QuadFLC training.")
    parser.add_argument("config", type=Path, help="the sweep file (train/sweeps/*.yml)")
    parser.add_argument("--storage", type=Path, default=Path("runs/sweeps"), help="directory of the experiments")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    parser.add_argument("--resume", action="store_true", help="continue the interrupted sweep (Tuner.restore)")
    args = parser.parse_args(argv)
    result = run_sweep(SweepSpec.from_yaml(args.config), args.storage, args.address, args.resume, args.num_cpus)
    print(result.files["table_md"].read_text())
    for key, path in result.files.items():
        print(f"{key}: {path}")
    if result.all_failed:
        raise SystemExit(f"python -m train.sweep: {result.failure_summary()}")


if __name__ == "__main__":
    main()
