"""PPO on RLlib's current API stack (RLModule + Learner, EnvRunners) on QuadFLC-v0, each EnvRunner
stepping the env's native vector env: N vehicles in one compiled call per step.

    from train.rllib import RLlibConfig, train
    algo, history = train(RLlibConfig(mode="gains", num_env_runners=2, iterations=20))
    policy = RLlibPolicy.from_algorithm(algo)          # SB3's predict(obs, state, episode_start, deterministic)
    print(summarize(score(policy, algo_config.mode, ...)))

or ``python -m train.rllib --mode gains --env-runners 2 --iterations 20 --out runs/rllib-gains``
(``--address ray://...`` or ``--address auto`` for a cluster; the default starts a local Ray).

**The env behind each EnvRunner.**  ``config.environment(RLLIB_ENV, env_config=...)`` with
``config.env_runners(num_envs_per_env_runner=N, gym_env_vectorize_mode="vector_entry_point")``:
RLlib registers :func:`make_env` as the gymnasium entry point and, with ``num_envs`` added to its
config, as the vector entry point, and ``gym.make_vec(..., vectorization_mode="vector_entry_point")``
then builds one :class:`QuadFLCVectorEnv` of N envs per runner (``"sync"`` builds gymnasium's
``SyncVectorEnv`` of N single envs instead: ``benchmarks/ray_speed.py`` compares both).  The
autoreset mode is gymnasium's next-step reset, which RLlib's ``SingleAgentEnvRunner`` expects.

**Threads.**  Each EnvRunner sets numba's threads to :func:`quad_env.threads.threads_for` of the
CPUs Ray granted it (``num_cpus_per_env_runner``), in :func:`make_env`, which runs in the actor's
thread that steps the env.

**Hyperparameters** come from the mode's section of ``train/hyperparams/ppo.yml`` (the same file
as SB3's training), translated by :func:`rllib_training_kwargs`: ``n_steps`` is the rollout
fragment length, ``batch_size`` the minibatch, ``net_arch`` / ``activation_fn`` the MLP.  Not
carried over: ``log_std_init`` (RLlib learns the log-std as an output of the network) and
``normalize`` (RLlib's ``MeanStdFilter`` connector would do it; the policy is trained and scored
on raw observations here).

**Scoring.**  :class:`RLlibPolicy` wraps the trained RLModule with SB3's ``predict`` signature, so
``train.evaluate.evaluate`` scores it on the same held-out episodes as every other controller.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.threads import apply_cpu_grant
from train.config import HYPERPARAMS_FILE, MODES, env_kwargs, learning_rate, load_hyperparams
from train.evaluate import Contender, EpisodeResult, episode_set, evaluate, summarize

VECTORIZE_MODES = ("vector_entry_point", "sync")
#: the name :func:`make_env` is registered under in Ray's env registry
RLLIB_ENV = "quadflc-rllib"
#: seconds a train batch may take to sample: a runner's first sample compiles the core (about a
#: minute) where numba's cache is cold; RLlib's default (60 s) would return an empty batch then
SAMPLE_TIMEOUT_S = 600.0
#: SB3 PPO kwarg (train/hyperparams/ppo.yml) -> RLlib PPOConfig.training kwarg
PPO_KWARGS = {"learning_rate": "lr", "gamma": "gamma", "gae_lambda": "lambda_", "clip_range": "clip_param",
              "ent_coef": "entropy_coeff", "vf_coef": "vf_loss_coeff", "max_grad_norm": "grad_clip",
              "n_epochs": "num_epochs", "batch_size": "minibatch_size"}


def granted_cpus(default: float = 1.0) -> float:
    """The CPUs Ray granted the calling worker (``default`` outside a Ray worker or without a CPU grant)."""
    import ray

    if not ray.is_initialized():
        return default
    cpus = ray.get_runtime_context().get_assigned_resources().get("CPU")
    return float(cpus) if cpus else default


def make_env(config: dict[str, Any]):
    """RLlib's env creator: ``config`` holds QuadFLC-v0 kwargs; with ``num_envs`` (the vector
    entry point) a :class:`QuadFLCVectorEnv` whose ``numba_threads`` fit the CPUs Ray granted this
    worker, without it one :class:`QuadFLCEnv`.  Also sets the calling thread's numba threads so."""
    from quad_env.envs.env import QuadFLCEnv
    from quad_env.envs.vector import QuadFLCVectorEnv

    kw = dict(config)  # (an EnvContext: a dict with worker_index etc. as attributes)
    num_envs = kw.pop("num_envs", None)
    mode = kw.pop("control", "gains")
    kw = env_kwargs(mode, kw)
    threads = apply_cpu_grant(granted_cpus())
    if num_envs is None:
        return QuadFLCEnv(**kw)
    kw.setdefault("numba_threads", threads)
    return QuadFLCVectorEnv(num_envs=int(num_envs), **kw)


@dataclass
class RLlibConfig:
    """One RLlib PPO run on QuadFLC-v0."""

    mode: str = "gains"
    """Control mode of the env (``gains``, ``residual`` or ``direct``)."""
    iterations: int = 10
    """``Algorithm.train()`` calls; each samples one train batch and updates the policy on it."""
    num_env_runners: int = 2
    """Remote EnvRunner actors sampling in parallel (0: sample in the driver)."""
    num_envs_per_env_runner: int | None = None
    """Envs in each runner's vector env (None: the mode's ``num_envs`` in the hyperparameter file)."""
    num_cpus_per_env_runner: float = 1.0
    """CPUs Ray grants each EnvRunner; its numba threads follow (``quad_env.threads.threads_for``)."""
    vectorize: str = "vector_entry_point"
    """``"vector_entry_point"``: the native vector env; ``"sync"``: gymnasium's SyncVectorEnv of single envs."""
    rollout_fragment_length: int | None = None
    """Env steps each env contributes to a train batch (None: the mode's ``n_steps``)."""
    seed: int = 0
    """RLlib's seed (each EnvRunner's envs and module are seeded from it and the runner's index)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """QuadFLC-v0 kwargs overriding the hyperparameter file's ``env`` section (JSON-able)."""
    ppo_kwargs: dict[str, Any] = field(default_factory=dict)
    """RLlib ``PPOConfig.training`` kwargs overriding those translated from the hyperparameter file."""
    hyperparams_file: Path = HYPERPARAMS_FILE
    """The YAML file of hyperparameters keyed by mode."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.vectorize not in VECTORIZE_MODES:
            raise ValueError(f"vectorize must be one of {VECTORIZE_MODES}, got {self.vectorize!r}")
        for name, low in (("iterations", 1), ("num_env_runners", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        for name in ("num_envs_per_env_runner", "rollout_fragment_length"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{name} must be a positive integer or None, got {value!r}")
        if not isinstance(self.num_cpus_per_env_runner, (int, float)) or self.num_cpus_per_env_runner <= 0:
            raise ValueError(f"num_cpus_per_env_runner must be a number > 0, got {self.num_cpus_per_env_runner!r}")
        self.hyperparams_file = Path(self.hyperparams_file)

    def hyperparams(self) -> dict[str, Any]:
        """The mode's section of the hyperparameter file with this config's env overrides."""
        hp = load_hyperparams(self.mode, self.hyperparams_file)
        hp["env"].update(self.env_kwargs)
        return hp

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hyperparams_file"] = str(self.hyperparams_file)
        return d


def rllib_training_kwargs(ppo_section: dict[str, Any], total_timesteps: int) -> dict[str, Any]:
    """RLlib ``PPOConfig.training`` kwargs from an SB3 ``ppo`` section of the hyperparameter file.
    A ``{linear: [start, end]}`` learning rate becomes RLlib's schedule ``[[0, start],
    [total_timesteps, end]]`` (interpolated linearly between its points; ``total_timesteps``: the
    env steps of the planned iterations)."""
    out = {PPO_KWARGS[k]: v for k, v in ppo_section.items() if k in PPO_KWARGS}
    lr = out.get("lr")
    if isinstance(lr, dict):
        learning_rate(lr)  # (checked)
        start, end = lr["linear"]
        out["lr"] = [[0, float(start)], [int(total_timesteps), float(end)]]
    return out


def build_config(cfg: RLlibConfig):
    """The RLlib ``PPOConfig`` of ``cfg`` (new API stack, torch, one local Learner)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(RLLIB_ENV, make_env)  # (in Ray's registry: every worker of the cluster finds it)
    hp = cfg.hyperparams()
    num_envs = cfg.num_envs_per_env_runner or hp["num_envs"]
    fragment = cfg.rollout_fragment_length or hp["ppo"].get("n_steps", 64)
    policy = hp["ppo"].get("policy_kwargs", {})
    # one train batch: every env of every runner contributes one fragment
    batch = max(cfg.num_env_runners, 1) * num_envs * fragment
    training = rllib_training_kwargs(hp["ppo"], cfg.iterations * batch)
    training["train_batch_size_per_learner"] = batch
    training["minibatch_size"] = min(training.get("minibatch_size", 128), training["train_batch_size_per_learner"])
    training.update(cfg.ppo_kwargs)
    return (
        PPOConfig()
        .environment(RLLIB_ENV, env_config={**hp["env"], "control": cfg.mode})
        .env_runners(num_env_runners=cfg.num_env_runners, num_envs_per_env_runner=num_envs,
                     num_cpus_per_env_runner=cfg.num_cpus_per_env_runner, rollout_fragment_length=fragment,
                     gym_env_vectorize_mode=cfg.vectorize,
                     sample_timeout_s=SAMPLE_TIMEOUT_S)
        .learners(num_learners=0)
        .training(**training)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(policy.get("net_arch", [64, 64])),
                                                   fcnet_activation=policy.get("activation_fn", "tanh")))
        .debugging(seed=cfg.seed)
    )


def train(cfg: RLlibConfig, out_dir: Path | str | None = None, log=print) -> tuple[Any, list[dict[str, Any]]]:
    """Build the algorithm of ``cfg`` and train it for ``cfg.iterations`` iterations on the running
    Ray (a local one is started if none is).  Returns the algorithm and one row per iteration
    (env steps, mean episode return, wall time, env steps/s).  With ``out_dir``, the algorithm is
    saved there (``Algorithm.save_to_path``) with ``config.json`` and ``history.json``."""
    import ray
    import torch

    if not ray.is_initialized():
        ray.init()
    torch.set_num_threads(1)  # a small MLP in the driver's Learner
    algo = build_config(cfg).build_algo()
    history: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for it in range(cfg.iterations):
        result = algo.train()
        history.append(iteration_row(it + 1, result, time.perf_counter() - t0))
        if log is not None:
            row = history[-1]
            log(f"iteration {row['iteration']}: {row['env_steps']} env steps, return {row['episode_return_mean']:.3f}, "
                f"{row['env_steps_per_s']:.0f} env-steps/s")
    if out_dir is not None:
        out = Path(out_dir).resolve()
        out.mkdir(parents=True, exist_ok=True)
        algo.save_to_path(str(out / "algorithm"))
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        (out / "history.json").write_text(json.dumps(history, indent=2) + "\n")
    return algo, history


def iteration_row(iteration: int, result: dict[str, Any], wall_s: float) -> dict[str, Any]:
    """The figures of one ``Algorithm.train()`` result that a run log keeps."""
    runners = result.get("env_runners", {})
    steps = int(result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0)))
    ret = runners.get("episode_return_mean", float("nan"))
    return {"iteration": iteration, "env_steps": steps, "episode_return_mean": float(ret), "wall_s": round(wall_s, 3),
            "env_steps_per_s": steps / wall_s if wall_s > 0 else float("nan")}


class RLlibPolicy:
    """A trained RLlib RLModule as a policy with SB3's ``predict(observation, state, episode_start,
    deterministic)``: the Gaussian's mean when ``deterministic`` (how every policy is scored),
    a sample otherwise.  Actions are the module's raw outputs; the env clips them to [-1, 1]."""

    def __init__(self, module, name: str = "rllib-ppo") -> None:
        self.module = module
        self.name = name

    @classmethod
    def from_algorithm(cls, algo, name: str = "rllib-ppo") -> RLlibPolicy:
        return cls(algo.get_module(), name)

    @classmethod
    def from_checkpoint(cls, path: Path | str, name: str = "rllib-ppo") -> RLlibPolicy:
        """The policy of an algorithm saved by :func:`train` (``out_dir/algorithm``); loads pickled
        objects: trusted files only."""
        from ray.rllib.core.rl_module.rl_module import RLModule

        module_dir = Path(path).resolve() / "learner_group" / "learner" / "rl_module" / "default_policy"
        if not module_dir.is_dir():
            raise FileNotFoundError(f"{path} is not an RLlib algorithm checkpoint (no {module_dir.relative_to(Path(path).resolve())})")
        return cls(RLModule.from_checkpoint(str(module_dir)), name)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import torch

        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = torch.from_numpy(obs[None] if single else obs)
        with torch.no_grad():
            out = self.module.forward_inference({"obs": batch})
            dist = self.module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
            action = (dist.to_deterministic() if deterministic else dist).sample().numpy()
        return (action[0] if single else action), state


def shared_eval_kwargs(mode: str, env_section: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs of evaluation: the training env's, without the task, vehicle and control
    mode (which the episodes and the contender set)."""
    kw = env_kwargs(mode, env_section)
    for key in ("control", "scenario", "param_randomization", "params"):
        kw.pop(key, None)
    return kw


def score(policy, mode: str, env_section: dict[str, Any], episodes) -> list[EpisodeResult]:
    """Score ``policy`` with the project's :func:`train.evaluate.evaluate` on ``episodes``, in a
    ``mode`` env with the training env's settings (decimation, reward weights, ...)."""
    contender = Contender(getattr(policy, "name", "rllib-ppo"), {"control": mode}, lambda env: policy)
    return evaluate(contender, episodes, shared_eval_kwargs(mode, env_section))


def heldout_episodes(mode: str, env_section: dict[str, Any], n: int, first_seed: int = 500_000):
    """``n`` held-out random tasks with the training vehicle randomisation (seeds from ``first_seed``)."""
    pr = env_kwargs(mode, env_section).get("param_randomization")
    return episode_set("random", n, first_seed, param_randomization=pr)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m train.rllib", description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=MODES, default="gains")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--env-runners", type=int, default=2)
    parser.add_argument("--envs-per-runner", type=int, default=None)
    parser.add_argument("--cpus-per-runner", type=float, default=1.0)
    parser.add_argument("--vectorize", choices=VECTORIZE_MODES, default="vector_entry_point")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=32, help="held-out episodes scored after training")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--out", type=Path, default=None, help="save the algorithm, config and history here")
    args = parser.parse_args(argv)
    import ray

    ray.init(address=args.address)
    cfg = RLlibConfig(mode=args.mode, iterations=args.iterations, num_env_runners=args.env_runners,
                      num_envs_per_env_runner=args.envs_per_runner, num_cpus_per_env_runner=args.cpus_per_runner,
                      vectorize=args.vectorize, seed=args.seed)
    algo, _ = train(cfg, args.out)
    if args.eval_episodes:
        hp = cfg.hyperparams()
        policy = RLlibPolicy.from_algorithm(algo, f"rllib-ppo-{cfg.mode}")
        summary = summarize(score(policy, cfg.mode, hp["env"], heldout_episodes(cfg.mode, hp["env"], args.eval_episodes)))
        print(json.dumps({k: summary[k] for k in ("episodes", "ise_position_mean", "rmse_position_mean", "failure_rate")}, indent=2))
    algo.stop()


if __name__ == "__main__":
    main()
