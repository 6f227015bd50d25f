"""The training configuration (what a run is asked to do) and the hyperparameter file (how PPO and
the env are set up for each control mode).

``TrainConfig`` holds only choices; sizes that follow from them (the rollout size
``num_envs * n_steps``, the number of PPO iterations) are computed where they are used.
Hyperparameters live in ``train/hyperparams/ppo.yml`` keyed by mode; a run saves the merged
hyperparameters beside itself (``hyperparams.yml``), with the config, seed, versions and command.
"""

from __future__ import annotations

import copy
import inspect
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quad_env.scenarios import ParamRandomization, TaskDistribution
from quad_env.trajectory import Mixture, RandomEllipses, RandomFigureEights, RandomHelices, RandomSetpoints

MODES = ("gains", "residual", "direct", "rates")
HYPERPARAMS_FILE = Path(__file__).with_name("hyperparams") / "ppo.yml"
#: activation functions a hyperparameter file (or a model's metadata) may name: the torch.nn class
#: of each name is looked up, never eval()'d
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU"}
#: the SB3 policy_kwargs a hyperparameter file (or a model's metadata) may set, all JSON-able
POLICY_KWARGS = ("net_arch", "activation_fn", "log_std_init", "ortho_init", "anchored_entries", "anchored_actions")
#: the policy class of policy_kwargs with anchored_entries (train.policies.AnchoredMlpPolicy)
ANCHORED_POLICY = "AnchoredMlpPolicy"
#: the keys of a mode's section of the hyperparameter file
HYPERPARAM_KEYS = ("protocol", "total_timesteps", "num_envs", "env", "ppo", "normalize", "wrappers")
#: the trajectory families a ``scenario`` section may set ranges of, by key
TRAJECTORY_FAMILIES = {"setpoints": RandomSetpoints, "helices": RandomHelices, "ellipses": RandomEllipses,
                       "figure_eights": RandomFigureEights}
#: PPO kwargs the run sets itself (not from the hyperparameter file)
_RUN_PPO_KWARGS = ("self", "policy", "env", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model")


@dataclass
class TrainConfig:
    """One training run of SB3 PPO on QuadFLC-v0."""

    mode: str = "gains"
    """Control mode of the env: ``"gains"`` (PPO schedules the FLC's output gains), ``"residual"``
    (PPO adds corrections to the FLC's outputs), ``"direct"`` (PPO outputs U1..U4) or ``"rates"``
    (PPO commands the collective thrust and the attitude rates)."""
    total_timesteps: int | None = None
    """Training budget in env steps summed over all envs (None: the mode's ``total_timesteps`` in
    the hyperparameter file).  A resumed run keeps the budget it was started with."""
    num_envs: int | None = None
    """Envs stepped together by QuadFLCSB3VecEnv (None: the mode's ``num_envs``)."""
    seed: int = 0
    """Seed of PPO (torch, numpy) and of the training envs (env i is seeded ``seed + i``)."""
    eval_episodes: int = 32
    """Held-out episodes of the evaluation during training (random tasks, seeds from ``eval_seed``)."""
    eval_seed: int = 500_000
    """First seed of the evaluation episodes; far from the training seeds, so they are held out."""
    eval_freq: int = 50_000
    """Evaluate every this many env steps (checked at the end of each rollout; 0: never)."""
    checkpoint_freq: int = 100_000
    """Write a checkpoint every this many env steps (checked at the start of each rollout; 0: never).
    A held-out evaluation that beats every earlier one also writes a checkpoint (unless 0)."""
    keep_checkpoints: int = 3
    """Checkpoints kept: the newest ``keep_checkpoints`` and the one of the best held-out evaluation;
    older ones are deleted once a new one is fully written."""
    run_dir: Path = Path("runs/ppo-gains")
    """Directory of the run: config, hyperparameters, checkpoints, TensorBoard logs and the model."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """QuadFLC-v0 kwargs overriding the hyperparameter file's ``env`` section (JSON-able values;
    ``param_randomization`` as a dict of ranges or None)."""
    ppo_kwargs: dict[str, Any] = field(default_factory=dict)
    """PPO kwargs overriding the hyperparameter file's ``ppo`` section."""
    hyperparams_file: Path = HYPERPARAMS_FILE
    """The YAML file of hyperparameters keyed by mode."""
    progress_bar: bool = True
    """Show SB3's progress bar (tqdm + rich)."""
    tensorboard: bool = True
    """Write TensorBoard logs to ``run_dir/tb``."""
    verbose: int = 0
    """SB3 verbosity (0: quiet, 1: a table per iteration)."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        for name in ("total_timesteps", "num_envs"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"{name} must be a positive integer or None, got {value!r}")
        for name in ("eval_episodes", "eval_freq", "checkpoint_freq"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {getattr(self, name)!r}")
        if isinstance(self.keep_checkpoints, bool) or not isinstance(self.keep_checkpoints, int) or self.keep_checkpoints < 1:
            raise ValueError(f"keep_checkpoints must be an integer >= 1, got {self.keep_checkpoints!r}")
        for name in ("env_kwargs", "ppo_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise TypeError(f"{name} must be a dict of keyword arguments, got {type(getattr(self, name)).__name__} "
                                f"{getattr(self, name)!r}")
        self.run_dir = Path(self.run_dir)
        self.hyperparams_file = Path(self.hyperparams_file)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["run_dir"] = str(self.run_dir)
        d["hyperparams_file"] = str(self.hyperparams_file)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return cls(**d)

    def hyperparams(self) -> dict[str, Any]:
        """The mode's section of the hyperparameter file with this config's overrides applied,
        checked by :func:`check_hyperparams` (ValueError naming the key, the value and what is allowed)."""
        hp = load_hyperparams(self.mode, self.hyperparams_file)
        if self.total_timesteps is not None:
            hp["total_timesteps"] = self.total_timesteps
        if self.num_envs is not None:
            hp["num_envs"] = self.num_envs
        hp["env"].update(self.env_kwargs)
        hp["ppo"].update(self.ppo_kwargs)
        check_hyperparams(self.mode, hp, f"hyperparameters of mode {self.mode!r} ({self.hyperparams_file.name} "
                                         "with the config's overrides)")
        return hp


def load_hyperparams(mode: str, path: Path = HYPERPARAMS_FILE) -> dict[str, Any]:
    """The section of ``mode`` in the YAML file (a deep copy; keys checked), with its ``protocol``'s
    training distribution put in (:func:`apply_protocol`)."""
    data = yaml.safe_load(Path(path).read_text())
    if mode not in data:
        raise ValueError(f"{path} has no hyperparameters for mode {mode!r} (it has {sorted(data)})")
    hp = copy.deepcopy(data[mode])
    if not isinstance(hp, dict):
        raise ValueError(f"{path} [{mode}] must be a mapping of {list(HYPERPARAM_KEYS)}, got {hp!r}")
    unknown = set(hp) - set(HYPERPARAM_KEYS)
    if unknown:
        raise ValueError(f"{path} [{mode}] has unknown keys {sorted(unknown)}; valid: {sorted(HYPERPARAM_KEYS)}")
    hp.setdefault("env", {})
    hp.setdefault("ppo", {})
    hp.setdefault("normalize", None)
    hp.setdefault("wrappers", None)
    apply_protocol(hp, f"{Path(path).name} [{mode}]")
    return hp


def apply_protocol(hp: dict[str, Any], where: str) -> None:
    """Put the named protocol's training distribution (``protocol: v1``, train/protocol.py) into the
    hyperparameters: its task, vehicle randomisation and rotor time constant become the ``env``
    section's defaults and its rotor range a ``wrappers`` entry.  Entries the section sets itself
    win (and the run is then trained off the protocol, which its recorded distribution shows)."""
    name = hp.pop("protocol", None)
    if name is None:
        return
    if not isinstance(hp.get("env"), dict):
        raise ValueError(f"{where}: env must be a mapping of QuadFLC-v0 kwargs, got {hp.get('env')!r}")
    from train.protocol import PROTOCOLS

    if name not in PROTOCOLS:
        raise ValueError(f"{where}: protocol must be one of {sorted(PROTOCOLS)} or left out, got {name!r}")
    dist = PROTOCOLS[name]
    hp["env"] = {**dist.env_section(), **hp["env"]}
    wrappers = {**dist.wrappers(), **(hp.get("wrappers") or {})}
    hp["wrappers"] = wrappers or None


def training_distribution(mode: str, hp: dict[str, Any]) -> dict[str, Any] | None:
    """The distribution a run with these hyperparameters trains on, whole and JSON-able
    (train.protocol.TrainingDistribution.to_dict): the env section's task, vehicle and rotor, the
    rotor range of the wrappers.  Its ``protocol`` is the published protocol it equals, else
    ``"custom"``; None when the task is a fixed scenario."""
    from quad_env.params import QuadParams
    from train.protocol import PROTOCOLS, TrainingDistribution

    kw = env_kwargs(mode, hp["env"])
    task = kw.get("scenario", TaskDistribution())
    if task == "random":
        task = TaskDistribution()
    if not isinstance(task, TaskDistribution):
        return None
    tau = (hp.get("wrappers") or {}).get("motor_tau")
    if tau is None:
        fixed = kw.get("motor_tau", QuadParams.paper().motor_tau)
        tau = (fixed, fixed)
    vehicle = kw.get("param_randomization") or ParamRandomization((1.0, 1.0), (1.0, 1.0), (1.0, 1.0))
    params = kw.get("params", "paper")
    if not isinstance(params, str):
        return None
    dist = TrainingDistribution("custom", task, vehicle, tuple(tau), params)
    record = dist.to_dict()
    for name, published in PROTOCOLS.items():
        if {**record, "protocol": name} == published.to_dict():
            record["protocol"] = name
    return record


def task_distribution(section: dict[str, Any]) -> TaskDistribution:
    """A :class:`TaskDistribution` from its JSON-able form: TaskDistribution fields (ranges as
    lists), and ``trajectories`` as a mapping of family keys (:data:`TRAJECTORY_FAMILIES`) to the
    ranges that differ from the family's defaults, with an optional ``weights`` list (in the order
    of the families given).  The families left out are not drawn; no ``trajectories`` key keeps the
    default mixture of all four.  ValueError naming the key, the value and what is allowed."""
    if not isinstance(section, dict):
        raise ValueError(f"scenario must be a paper scenario name or a mapping of TaskDistribution fields, got {section!r}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in section.items() if k != "trajectories"}
    fields = [f for f in inspect.signature(TaskDistribution).parameters if f != "trajectories"]
    unknown = sorted(set(kw) - set(fields))
    if unknown:
        raise ValueError(f"scenario has unknown keys {unknown}; valid: trajectories, {', '.join(fields)}")
    trajectories = section.get("trajectories")
    if trajectories is not None:
        if not isinstance(trajectories, dict) or not trajectories:
            raise ValueError(f"scenario.trajectories must be a non-empty mapping of {sorted(TRAJECTORY_FAMILIES)} (and weights) "
                             f"to ranges, got {trajectories!r}")
        weights = trajectories.get("weights")
        families = []
        for key, ranges in trajectories.items():
            if key == "weights":
                continue
            if key not in TRAJECTORY_FAMILIES:
                raise ValueError(f"scenario.trajectories has the unknown family {key!r}; valid: {sorted(TRAJECTORY_FAMILIES)}, weights")
            if not isinstance(ranges, dict):
                raise ValueError(f"scenario.trajectories.{key} must be a mapping of ranges, got {ranges!r}")
            try:
                families.append(TRAJECTORY_FAMILIES[key](**{k: tuple(v) for k, v in ranges.items()}))
            except TypeError as exc:
                raise ValueError(f"scenario.trajectories.{key} = {ranges!r} is refused: {exc}") from None
        kw["trajectories"] = Mixture(tuple(families), None if weights is None else tuple(weights))
    kw.setdefault("name", "train")
    return TaskDistribution(**kw)


def task_section(task: TaskDistribution) -> dict[str, Any]:
    """The JSON-able form of ``task`` that :func:`task_distribution` reads back (every field and
    every family range written out, so a record holds the distribution whole).  ValueError for a
    task that form cannot hold (a user trajectory family, a TaskDistribution subclass)."""
    if type(task) is not TaskDistribution:
        raise ValueError(f"task must be a quad_env.TaskDistribution to be recorded, got {type(task).__name__}")
    keys = {cls: key for key, cls in TRAJECTORY_FAMILIES.items()}
    traj = task.trajectories
    families = traj.families if isinstance(traj, Mixture) else (traj,)
    section: dict[str, Any] = {}
    for f in families:
        key = keys.get(type(f))
        if key is None or key in section:
            raise ValueError(f"task trajectories must be built-in families, each at most once ({sorted(TRAJECTORY_FAMILIES)}), "
                             f"got {type(f).__name__}")
        section[key] = {name: [float(v[0]), float(v[1])] for name, v in vars(f).items()}
    if isinstance(traj, Mixture) and traj.weights is not None:
        section["weights"] = [float(w) for w in traj.weights]
    out: dict[str, Any] = {}
    for name in inspect.signature(TaskDistribution).parameters:
        if name != "trajectories":
            v = getattr(task, name)
            out[name] = list(v) if isinstance(v, tuple) else v
    out["trajectories"] = section
    return out


def env_kwargs(mode: str, env_section: dict[str, Any]) -> dict[str, Any]:
    """QuadFLC-v0 kwargs from a JSON-able ``env`` section: ``control=mode``,
    ``param_randomization`` (a dict of ranges) becomes a :class:`ParamRandomization`, and
    ``scenario`` given as a dict a :class:`TaskDistribution` (:func:`task_distribution`)."""
    kw = dict(env_section)
    kw["control"] = mode
    if isinstance(kw.get("scenario"), dict):
        kw["scenario"] = task_distribution(kw["scenario"])
    pr = kw.get("param_randomization")
    if isinstance(pr, dict):
        kw["param_randomization"] = ParamRandomization(**{k: tuple(v) for k, v in pr.items()})
    return kw


def learning_rate(value: Any) -> float | Any:
    """SB3's ``learning_rate`` from its hyperparameter-file form: a number (constant), or
    ``{linear: [start, end]}`` (``stable_baselines3.common.utils.LinearSchedule``: ``start`` at the
    first update to ``end`` at the last, over the run's ``total_timesteps``).  ValueError for
    anything else, naming what is allowed."""
    def rate(v: Any) -> bool:
        return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 1

    if rate(value):
        return float(value)
    if isinstance(value, dict) and set(value) == {"linear"}:
        ends = value["linear"]
        if isinstance(ends, (list, tuple)) and len(ends) == 2 and rate(ends[0]) and (ends[1] == 0 or rate(ends[1])):
            from stable_baselines3.common.utils import LinearSchedule

            return LinearSchedule(float(ends[0]), float(ends[1]), 1.0)
    raise ValueError(f"learning_rate must be a number in (0, 1] or {{linear: [start, end]}} (start in (0, 1], "
                     f"end in [0, 1]), got {value!r}")


def policy_kwargs(section: dict[str, Any] | None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` from their JSON-able form (``activation_fn`` by name); only the keys of
    :data:`POLICY_KWARGS` are allowed, each checked."""
    import torch.nn as nn

    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ValueError(f"policy_kwargs must be a mapping of {list(POLICY_KWARGS)}, got {section!r}")
    kw = dict(section)
    unknown = set(kw) - set(POLICY_KWARGS)
    if unknown:
        raise ValueError(f"policy_kwargs has unknown keys {sorted(unknown)}; valid: {list(POLICY_KWARGS)}")
    if "net_arch" in kw:
        arch = kw["net_arch"]
        nets = [arch.get("pi"), arch.get("vf")] if isinstance(arch, dict) and set(arch) == {"pi", "vf"} else [arch]
        if not all(isinstance(net, list) and all(_is_layer_size(v) for v in net) for net in nets):
            raise ValueError(f"policy_kwargs.net_arch must be a list of layer sizes (integers >= 1) or "
                             f"{{'pi': [...], 'vf': [...]}}, got {arch!r}")
    if "log_std_init" in kw:
        v = kw["log_std_init"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) == float("inf"):
            raise ValueError(f"policy_kwargs.log_std_init must be a finite number, got {v!r}")
    if "anchored_entries" in kw:  # (train.policies.AnchoredMlpPolicy; the observation size is checked on building it)
        _check_index_list(kw, "anchored_entries", "observation")
    if "anchored_actions" in kw:
        if "anchored_entries" not in kw:
            raise ValueError("policy_kwargs.anchored_actions needs anchored_entries (the anchored policy's observation entries)")
        _check_index_list(kw, "anchored_actions", "action")
    if "ortho_init" in kw and not isinstance(kw["ortho_init"], bool):
        raise ValueError(f"policy_kwargs.ortho_init must be true or false, got {kw['ortho_init']!r}")
    name = kw.get("activation_fn")
    if name is not None:
        if not isinstance(name, str) or name not in ACTIVATIONS:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {list(ACTIVATIONS)}, got {name!r}")
        kw["activation_fn"] = getattr(nn, ACTIVATIONS[name])
    return kw


def _is_layer_size(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _is_index(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _check_index_list(kw: dict[str, Any], key: str, what: str) -> None:
    """``kw[key]`` as a list of distinct ``what`` indices (ValueError naming ``policy_kwargs.key``)."""
    values = kw[key]
    if (not isinstance(values, (list, tuple)) or not values or not all(_is_index(v) for v in values)
            or len(set(values)) != len(values)):
        raise ValueError(f"policy_kwargs.{key} must be a non-empty list of distinct {what} indices (integers >= 0), "
                         f"got {values!r}")
    kw[key] = list(values)


def policy_class_name(kwargs: dict[str, Any] | None) -> str:
    """The SB3 policy class of these ``policy_kwargs``: ``AnchoredMlpPolicy`` (train.policies) with
    ``anchored_entries``, else ``MlpPolicy``."""
    return ANCHORED_POLICY if "anchored_entries" in (kwargs or {}) else "MlpPolicy"


def policy_kwargs_section(kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """The JSON-able form of SB3 ``policy_kwargs`` (the inverse of :func:`policy_kwargs`): the
    activation class by its name.  ValueError for what that form cannot hold."""
    section = dict(kwargs or {})
    act = section.get("activation_fn")
    if act is not None:
        names = {cls_name: name for name, cls_name in ACTIVATIONS.items()}
        if getattr(act, "__module__", "").split(".")[0] != "torch" or act.__name__ not in names:
            raise ValueError(f"policy_kwargs.activation_fn must be one of torch.nn.{', torch.nn.'.join(ACTIVATIONS.values())}, "
                             f"got {act!r}")
        section["activation_fn"] = names[act.__name__]
    policy_kwargs(section)  # the same checks as on loading
    return section


def env_signature() -> dict[str, inspect.Parameter]:
    """The kwargs of QuadFLC-v0 (``QuadFLCEnv.__init__``) and their defaults."""
    from quad_env.envs.env import QuadFLCEnv

    params = dict(inspect.signature(QuadFLCEnv.__init__).parameters)
    params.pop("self")
    return params


def check_env_kwargs(mode: str, section: dict[str, Any], where: str) -> None:
    """Refuse an ``env`` section (JSON-able QuadFLC-v0 kwargs) the env would refuse, with a
    one-line ValueError naming ``where``, the key, the value and what is allowed.  Keys are checked
    against the env constructor's signature, values by the env's own validation
    (``quad_env.envs.config.make_config``), each alone and then all together."""
    from quad_env.envs.config import make_config

    if not isinstance(section, dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping of QuadFLC-v0 kwargs, got {section!r}")
    params = env_signature()
    allowed = [k for k in params if k != "render_mode"]
    for key, value in section.items():
        if key not in allowed:
            raise ValueError(f"{where}: env_kwargs has the unknown key {key!r} (value {value!r}); "
                             f"valid QuadFLC-v0 kwargs: {', '.join(allowed)}")
        if key == "control" and value != mode:
            raise ValueError(f"{where}: env_kwargs['control'] = {value!r} contradicts the mode {mode!r}; "
                             f"leave it out (the mode sets it)")
    defaults = {k: p.default for k, p in params.items() if k in inspect.signature(make_config).parameters}
    items = list(section.items())
    for key, value in [*items, (None, None)]:
        part = dict(items) if key is None else {key: value}
        try:
            kw = env_kwargs(mode, part)
            make_config(**{**defaults, **{k: v for k, v in kw.items() if k in defaults}})
        except (ValueError, TypeError) as exc:
            what = f"env_kwargs[{key!r}] = {value!r}" if key is not None else f"env_kwargs {section!r}"
            raise ValueError(f"{where}: {what} is refused: {' '.join(str(exc).split())}") from None


def check_hyperparams(mode: str, hp: dict[str, Any], where: str) -> None:
    """Refuse hyperparameters a run could not start with, before anything is created: the env
    section (:func:`check_env_kwargs`), the PPO kwargs and VecNormalize kwargs against their
    constructors' signatures, and ``policy_kwargs`` (:func:`policy_kwargs`)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    for name in ("total_timesteps", "num_envs"):
        v = hp.get(name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{where}: {name} must be a positive integer, got {v!r}")
    check_env_kwargs(mode, hp["env"], where)
    from train.features import check_wrappers

    check_wrappers(hp.get("wrappers"), where)
    ppo = hp["ppo"]
    if not isinstance(ppo, dict):
        raise ValueError(f"{where}: ppo must be a mapping of stable_baselines3.PPO kwargs, got {ppo!r}")
    allowed = [k for k in inspect.signature(PPO.__init__).parameters if k not in _RUN_PPO_KWARGS]
    unknown = sorted(set(ppo) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: ppo has unknown keys {unknown}; valid PPO kwargs: {', '.join(allowed)}")
    try:
        policy_kwargs(ppo.get("policy_kwargs"))
        if "learning_rate" in ppo:
            learning_rate(ppo["learning_rate"])
    except ValueError as exc:
        raise ValueError(f"{where}: ppo.{exc}") from None
    norm = hp.get("normalize")
    if norm is not None:
        allowed = [k for k in inspect.signature(VecNormalize.__init__).parameters if k not in ("self", "venv")]
        if not isinstance(norm, dict) or set(norm) - set(allowed):
            raise ValueError(f"{where}: normalize must be null or a mapping of VecNormalize kwargs ({', '.join(allowed)}), got {norm!r}")
