"""Env throughput benchmarks (issue 3), each figure a ratio against a reference measured in the
same run so machine noise cancels.  Used by ``benchmarks/env_speed.py`` and ``quadflc bench``.

* single env through ``gym.make("QuadFLC-v0")`` vs ``gym.make("CartPole-v1")``, random actions;
* the native vector env at N = 4096 (random actions, and the zero action) vs a
  ``SyncVectorEnv`` of 16 single envs;
* SB3 PPO training throughput with the native adapter vs ``DummyVecEnv`` over the same envs.

Every figure is the median of several repetitions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class Row:
    name: str
    value: float
    unit: str
    reference: str
    ratio: float | None
    requirement: str
    passed: bool | None


def _median_rate(fn, steps: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        rates.append(steps / (time.perf_counter() - t0))
    return float(np.median(rates))


def single_env_rate(env_id: str, steps: int, repeats: int, **kwargs) -> float:
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers QuadFLC-v0)

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(256)]

    def run(n: int) -> None:
        for k in range(n):
            _, _, term, trunc, _ = env.step(actions[k % 256])
            if term or trunc:
                env.reset()

    run(200)  # warm-up (and compilation)
    rate = _median_rate(run, steps, repeats)
    env.close()
    return rate


def native_vector_rate(num_envs: int, steps: int, repeats: int, random_actions: bool = True) -> float:
    from quad_env.envs.vector import QuadFLCVectorEnv

    venv = QuadFLCVectorEnv(num_envs=num_envs)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, num_envs, venv.single_action_space.shape[0])) * (1.0 if random_actions else 0.0)

    def run(n: int) -> None:
        for k in range(n):
            venv.step(actions[k % 8])

    run(5)
    return _median_rate(run, steps, repeats) * num_envs


def sync_vector_rate(num_envs: int, steps: int, repeats: int) -> float:
    import gymnasium as gym

    import quad_env  # noqa: F401

    venv = gym.make_vec("QuadFLC-v0", num_envs=num_envs, vectorization_mode="sync")
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, num_envs, 6)).astype(np.float32)

    def run(n: int) -> None:
        for k in range(n):
            venv.step(actions[k % 8])

    run(20)
    rate = _median_rate(run, steps, repeats) * num_envs
    venv.close()
    return rate


def ppo_rate(adapter: bool, num_envs: int, timesteps: int, repeats: int) -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from quad_env.envs.env import QuadFLCEnv
    from quad_env.envs.sb3 import QuadFLCSB3VecEnv

    venv = QuadFLCSB3VecEnv(num_envs=num_envs) if adapter else DummyVecEnv([QuadFLCEnv for _ in range(num_envs)])
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=512, n_epochs=1, seed=0, device="cpu", verbose=0)
    model.learn(num_envs * 128)  # warm-up

    def run(n: int) -> None:
        model.learn(n, reset_num_timesteps=False)

    return _median_rate(run, timesteps, repeats)


def run_env_benchmarks(quick: bool = False) -> list[Row]:
    reps = 3 if quick else 7
    single_steps = 2000 if quick else 10000
    rows: list[Row] = []
    quad = single_env_rate("QuadFLC-v0", single_steps, reps)
    cart = single_env_rate("CartPole-v1", single_steps, reps)
    rows.append(Row("single env, gym.make, random actions", quad, "steps/s", f"CartPole-v1: {cart:,.0f} steps/s",
                    quad / cart, ">= 0.5x CartPole", quad / cart >= 0.5))
    n_big = 1024 if quick else 4096
    sync = sync_vector_rate(16, 100 if quick else 500, reps)
    for random_actions in (True, False):
        native = native_vector_rate(n_big, 20 if quick else 100, reps, random_actions)
        what = "random actions (episodes end and reset often)" if random_actions else "zero action (the paper FLC)"
        rows.append(Row(f"native vector env, N = {n_big}, {what}", native, "env-steps/s",
                        f"SyncVectorEnv x16 (random actions): {sync:,.0f} env-steps/s", native / sync,
                        ">= 100x SyncVectorEnv(16) and >= 3M env-steps/s",
                        None if quick else bool(native / sync >= 100 and native >= 3e6)))
    n_ppo = 16
    ts = n_ppo * 128 * (1 if quick else 4)
    fast = ppo_rate(True, n_ppo, ts, 2 if quick else 3)
    slow = ppo_rate(False, n_ppo, ts, 2 if quick else 3)
    rows.append(Row(f"SB3 PPO training, {n_ppo} envs, adapter", fast, "env-steps/s", f"DummyVecEnv: {slow:,.0f} env-steps/s",
                    fast / slow, "(reported)", None))
    return rows


def markdown(rows: list[Row]) -> str:
    lines = ["| benchmark | value | reference (same run) | ratio | requirement | pass |", "|---|---|---|---|---|---|"]
    for r in rows:
        ratio = "" if r.ratio is None else f"{r.ratio:,.2f}x"
        passed = "" if r.passed is None else ("PASS" if r.passed else "FAIL")
        lines.append(f"| {r.name} | {r.value:,.0f} {r.unit} | {r.reference} | {ratio} | {r.requirement} | {passed} |")
    return "\n".join(lines)
