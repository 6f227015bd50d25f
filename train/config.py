"""The training configuration (what a run is asked to do) and the hyperparameter file (how PPO and
the env are set up for each control mode).

``TrainConfig`` holds only choices; sizes that follow from them (the rollout size
``num_envs * n_steps``, the number of PPO iterations) are computed where they are used.
Hyperparameters live in ``train/hyperparams/ppo.yml`` keyed by mode; a run saves the merged
hyperparameters beside itself (``hyperparams.yml``), with the config, seed, versions and command.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quad_env.scenarios import ParamRandomization

MODES = ("gains", "residual", "direct")
HYPERPARAMS_FILE = Path(__file__).with_name("hyperparams") / "ppo.yml"
#: activation functions a hyperparameter file may name (looked up, never eval()'d)
ACTIVATIONS = ("tanh", "relu", "elu")


@dataclass
class TrainConfig:
    """One training run of SB3 PPO on QuadFLC-v0."""

    mode: str = "gains"
    """Control mode of the env: ``"gains"`` (PPO schedules the FLC's output gains), ``"residual"``
    (PPO adds corrections to the FLC's outputs) or ``"direct"`` (PPO outputs U1..U4)."""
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
    """Write a checkpoint every this many env steps (checked at the start of each rollout; 0: never)."""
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
        """The mode's section of the hyperparameter file with this config's overrides applied."""
        hp = load_hyperparams(self.mode, self.hyperparams_file)
        if self.total_timesteps is not None:
            hp["total_timesteps"] = self.total_timesteps
        if self.num_envs is not None:
            hp["num_envs"] = self.num_envs
        hp["env"].update(self.env_kwargs)
        hp["ppo"].update(self.ppo_kwargs)
        return hp


def load_hyperparams(mode: str, path: Path = HYPERPARAMS_FILE) -> dict[str, Any]:
    """The section of ``mode`` in the YAML file (a deep copy; keys checked)."""
    data = yaml.safe_load(Path(path).read_text())
    if mode not in data:
        raise ValueError(f"{path} has no hyperparameters for mode {mode!r} (it has {sorted(data)})")
    hp = copy.deepcopy(data[mode])
    allowed = {"total_timesteps", "num_envs", "env", "ppo", "normalize"}
    unknown = set(hp) - allowed
    if unknown:
        raise ValueError(f"{path} [{mode}] has unknown keys {sorted(unknown)}; valid: {sorted(allowed)}")
    hp.setdefault("env", {})
    hp.setdefault("ppo", {})
    hp.setdefault("normalize", None)
    return hp


def env_kwargs(mode: str, env_section: dict[str, Any]) -> dict[str, Any]:
    """QuadFLC-v0 kwargs from a JSON-able ``env`` section: ``control=mode``, and
    ``param_randomization`` (a dict of ranges) becomes a :class:`ParamRandomization`."""
    kw = dict(env_section)
    kw["control"] = mode
    pr = kw.get("param_randomization")
    if isinstance(pr, dict):
        kw["param_randomization"] = ParamRandomization(**{k: tuple(v) for k, v in pr.items()})
    return kw


def policy_kwargs(section: dict[str, Any] | None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` with ``activation_fn`` given by name."""
    import torch.nn as nn

    kw = dict(section or {})
    name = kw.get("activation_fn")
    if name is not None:
        table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
        if name not in table:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {ACTIVATIONS}, got {name!r}")
        kw["activation_fn"] = table[name]
    return kw
