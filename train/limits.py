"""Resource bounds of a run, checked before anything is allocated.

A hyperparameter file, a model's metadata and the command line give sizes that the run then
allocates: a 40-byte edit of ``net_arch`` asks for gigabytes, as do ``--num-envs`` and
``--eval-episodes``.  Each is bounded here, before the envs, the model or the episodes exist:

* **the network** (:func:`check_network`): at most :data:`MAX_POLICY_PARAMETERS` weights (64 MB
  of float32; the shipped models have about 10,000) in at most :data:`MAX_POLICY_LAYERS` hidden
  layers per net;
* **the held-out evaluation**: at most :data:`MAX_EVAL_EPISODES` episodes;
* **the envs**: at most ``quad_env.envs.config.MAX_NUM_ENVS``;
* **PPO's settings** (:func:`check_ppo_ranges`): the sizes and coefficients SB3 takes, in their
  ranges (SB3 itself asserts on some, divides by others, and accepts ``n_steps: 0``);
* **the memory of the run** (:func:`run_memory`): the envs (their arrays, from the run's env
  config, and about :data:`quad_env.envs.batch.OBJECT_BYTES_PER_ENV` of Python objects each), the
  rollout buffer (``n_steps`` x ``num_envs`` observations, actions and six numbers, float32, twice:
  SB3 flattens it for the updates), the network with Adam's moments, and the evaluation's episodes
  and results; refused when it exceeds the memory the machine has available
  (:func:`quad_env._validation.check_memory`).
"""

from __future__ import annotations

from typing import Any

#: the most weights of a policy (actor and critic together)
MAX_POLICY_PARAMETERS = 1 << 24
#: the most hidden layers of the actor's or the critic's net
MAX_POLICY_LAYERS = 32
#: the most held-out episodes of an evaluation during training
MAX_EVAL_EPISODES = 100_000
#: memory of one evaluation episode and its result (bytes; Python objects: measured about 2 kB)
EVAL_EPISODE_BYTES = 4096
#: SB3's default net_arch of an MlpPolicy (pi and vf)
DEFAULT_NET_ARCH = [64, 64]


def network_size(observation_size: int, action_size: int, section: dict[str, Any] | None) -> tuple[int, int]:
    """(weights, deepest hidden layer count) of the actor-critic MLP of ``policy_kwargs``
    ``section`` (JSON form, already checked by :func:`train.config.policy_kwargs`): the actor's and
    the critic's hidden layers, their output layers (``action_size`` means, one value) and the
    log standard deviations.  (The anchored policy's buffers are a few entries more.)"""
    arch = (section or {}).get("net_arch", DEFAULT_NET_ARCH)
    nets = [arch["pi"], arch["vf"]] if isinstance(arch, dict) else [arch, arch]
    total = action_size
    for net, outputs in zip(nets, (action_size, 1)):
        width = observation_size
        for layer in net:
            total += width * layer + layer
            width = layer
        total += width * outputs + outputs
    return total, max(len(net) for net in nets)


def check_network(observation_size: int, action_size: int, section: dict[str, Any] | None, where: str) -> int:
    """The weights of the network (:func:`network_size`), or a ValueError naming ``where`` when
    it exceeds MAX_POLICY_PARAMETERS or MAX_POLICY_LAYERS."""
    weights, layers = network_size(observation_size, action_size, section)
    arch = (section or {}).get("net_arch", DEFAULT_NET_ARCH)
    if layers > MAX_POLICY_LAYERS:
        raise ValueError(f"{where}: policy_kwargs.net_arch has {layers} hidden layers; at most {MAX_POLICY_LAYERS} are allowed")
    if weights > MAX_POLICY_PARAMETERS:
        raise ValueError(f"{where}: policy_kwargs.net_arch {str(arch)[:100]} has {weights:,} weights "
                         f"({observation_size} observations, {action_size} actions); at most {MAX_POLICY_PARAMETERS:,} are allowed")
    return weights


def run_memory(config, hp: dict[str, Any]) -> tuple[int, dict[str, int]]:
    """The estimated memory (bytes) of the run of ``config`` and ``hp``, and its parts (see the
    module docstring).  Builds the env config of the run (one env), nothing more."""
    from quad_env.envs.batch import batch_bytes
    from quad_env.envs.env import QuadFLCEnv
    from train.config import env_kwargs

    kw = {k: v for k, v in env_kwargs(config.mode, hp["env"]).items() if k != "render_mode"}
    env_config = QuadFLCEnv(**kw).config
    n = int(hp["num_envs"])
    obs, act = env_config.observation_size, env_config.action_size
    n_steps = int(hp["ppo"].get("n_steps", 2048))
    weights, _ = network_size(obs, act, hp["ppo"].get("policy_kwargs"))
    parts = {
        "envs": batch_bytes(env_config, n),
        "rollout buffer": 2 * 4 * n_steps * n * (obs + act + 6),
        "network and optimizer": 4 * 4 * weights,
        "evaluation": EVAL_EPISODE_BYTES * int(config.eval_episodes) + batch_bytes(env_config, min(int(config.eval_episodes), 256)),
    }
    return sum(parts.values()), parts


def _number(v: Any) -> bool:
    import math

    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


#: PPO kwargs and the values each may take: (test, what is allowed)
PPO_RANGES = {
    "n_steps": (lambda v: _integer(v) and 1 <= v <= 1 << 20, "an integer in [1, 1048576]"),
    "batch_size": (lambda v: _integer(v) and 1 <= v <= 1 << 24, "an integer in [1, 16777216]"),
    "n_epochs": (lambda v: _integer(v) and 1 <= v <= 1000, "an integer in [1, 1000]"),
    "gamma": (lambda v: _number(v) and 0 < v <= 1, "a number in (0, 1]"),
    "gae_lambda": (lambda v: _number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "clip_range": (lambda v: _number(v) and 0 < v <= 10, "a number in (0, 10]"),
    "clip_range_vf": (lambda v: v is None or (_number(v) and 0 < v <= 1e6), "null or a number in (0, 1e6]"),
    "ent_coef": (lambda v: _number(v) and 0 <= v <= 1e3, "a number in [0, 1000]"),
    "vf_coef": (lambda v: _number(v) and 0 <= v <= 1e3, "a number in [0, 1000]"),
    "max_grad_norm": (lambda v: _number(v) and 0 < v <= 1e6, "a number in (0, 1e6]"),
    "target_kl": (lambda v: v is None or (_number(v) and v > 0), "null or a number > 0"),
    "normalize_advantage": (lambda v: isinstance(v, bool), "true or false"),
    "use_sde": (lambda v: v is False, "false (gSDE is not supported)"),
    "stats_window_size": (lambda v: _integer(v) and 1 <= v <= 100_000, "an integer in [1, 100000]"),
}


def check_ppo_ranges(ppo: dict[str, Any], num_envs: int, where: str) -> None:
    """Refuse PPO kwargs outside :data:`PPO_RANGES` (ValueError naming ``where``, the key, the
    value and what is allowed), and a rollout of fewer than 2 env steps (SB3 asserts on it)."""
    for key, (ok, allowed) in PPO_RANGES.items():
        if key in ppo and not ok(ppo[key]):
            raise ValueError(f"{where}: ppo.{key} must be {allowed}, got {ppo[key]!r}")
    if ppo.get("n_steps", 2048) * num_envs < 2:
        raise ValueError(f"{where}: a rollout of n_steps {ppo.get('n_steps', 2048)} x {num_envs} envs must hold at least 2 env steps")


def check_run_resources(config, hp: dict[str, Any], where: str) -> None:
    """Refuse (ValueError naming ``where``) a run whose network, evaluation, envs, PPO settings or
    memory exceed the bounds of the module docstring, before anything of it is built."""
    from quad_env._validation import check_memory
    from quad_env.envs.env import QuadFLCEnv
    from train.config import env_kwargs

    if not 0 <= config.eval_episodes <= MAX_EVAL_EPISODES:
        raise ValueError(f"{where}: eval_episodes is {config.eval_episodes:,}; at most {MAX_EVAL_EPISODES:,} held-out episodes "
                         "are evaluated")
    from quad_env.envs.config import MAX_NUM_ENVS

    if hp["num_envs"] > MAX_NUM_ENVS:
        raise ValueError(f"{where}: num_envs is {hp['num_envs']:,}; at most {MAX_NUM_ENVS:,} envs are stepped together")
    check_ppo_ranges(hp["ppo"], hp["num_envs"], where)
    kw = {k: v for k, v in env_kwargs(config.mode, hp["env"]).items() if k != "render_mode"}
    env_config = QuadFLCEnv(**kw).config
    check_network(env_config.observation_size, env_config.action_size, hp["ppo"].get("policy_kwargs"), where)
    total, parts = run_memory(config, hp)
    largest = max(parts, key=parts.get)
    check_memory(total, f"{where}: the run ({hp['num_envs']:,} envs, n_steps {hp['ppo'].get('n_steps', 2048):,}, "
                        f"{config.eval_episodes:,} evaluation episodes; mostly the {largest})",
                 "use fewer envs (--num-envs), a shorter rollout (n_steps) or fewer evaluation episodes")
