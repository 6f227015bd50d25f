"""Env throughput benchmarks (issue 3), each figure a ratio against a reference measured in the
same run so machine noise cancels.  Used by ``benchmarks/env_speed.py`` and ``quadflc bench``.

* single env through ``gym.make("QuadFLC-v0")`` vs ``gym.make("CartPole-v1")``, random actions;
* the native vector env at N = 4096 (random actions, and the zero action) vs a
  ``SyncVectorEnv`` of 16 single envs;
* SB3 PPO training throughput with the native adapter vs ``DummyVecEnv`` over the same envs.

Every figure is the median of several rounds; in each round the runs a ratio compares follow
one another, and the ratio is the median of the rounds' ratios.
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
    #: the pass cell when ``passed`` is None: "-" for a figure only reported, or why it is not judged
    unjudged: str = "-"


def _rate(fn, steps: int) -> tuple[float, float]:
    """(calls per second of wall time, seconds of CPU per call over all of the process's threads)."""
    c0, t0 = time.process_time(), time.perf_counter()
    fn(steps)
    return steps / (time.perf_counter() - t0), (time.process_time() - c0) / steps


def _median_rate(fn, steps: int, repeats: int) -> float:
    return float(np.median([_rate(fn, steps)[0] for _ in range(repeats)]))


def single_env_runner(env_id: str, **kwargs):
    """A function stepping ``gym.make(env_id)`` n times with random actions (resetting at episode
    ends), warmed up (and compiled)."""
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

    run(200)
    return run


def native_vector_runner(num_envs: int, random_actions: bool = True, **env_kwargs):
    """A function stepping a QuadFLCVectorEnv of num_envs n times (uniform random actions in
    [-1, 1], or zeros), warmed up; its rate times num_envs is env-steps/s."""
    from quad_env.envs.vector import QuadFLCVectorEnv

    venv = QuadFLCVectorEnv(num_envs=num_envs, **env_kwargs)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, num_envs, venv.single_action_space.shape[0])) * (1.0 if random_actions else 0.0)

    def run(n: int) -> None:
        for k in range(n):
            venv.step(actions[k % 8])

    run(5)
    return run


def sync_vector_runner(num_envs: int):
    """The same for ``gym.make_vec("QuadFLC-v0", num_envs, vectorization_mode="sync")``."""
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
    return run


def interleaved(runners: dict, steps: dict, scale: dict, rounds: int, bar=None) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Rates (per second, times ``scale``) of each runner over ``rounds`` rounds; within a round
    the runners run one after the other, so a ratio of two of them is taken over seconds, not
    minutes (the machine's speed drifts by up to 2x from one minute to the next).  Also the
    median CPU time per unit of ``scale`` (ns, all threads), which the host's stealing of CPU
    time from this VM inflates less than the wall time.  ``bar`` (a :class:`train.progress.Progress`)
    advances by one a round."""
    rates: dict[str, list[float]] = {k: [] for k in runners}
    cpu: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(rounds):
        for k, run in runners.items():
            rate, cpu_per_call = _rate(run, steps[k])
            rates[k].append(rate * scale[k])
            cpu[k].append(cpu_per_call / scale[k] * 1e9)
        if bar is not None:
            bar.advance()
    return {k: np.array(v) for k, v in rates.items()}, {k: float(np.median(v)) for k, v in cpu.items()}


def _spread(v: np.ndarray) -> str:
    return f"(rounds: {v.min():,.0f} to {v.max():,.0f})"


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
    from train.progress import progress

    rounds = 3 if quick else 9
    with progress("quadflc bench: env throughput", total=2 * rounds + 2, unit="measurements") as bar:
        return _env_rows(quick, rounds, bar)


def _env_rows(quick: bool, rounds: int, bar) -> list[Row]:
    rows: list[Row] = []
    bar.describe("single env against CartPole-v1")
    single, _ = interleaved({"quad": single_env_runner("QuadFLC-v0"), "cart": single_env_runner("CartPole-v1")},
                         steps={"quad": 1000 if quick else 3000, "cart": 1000 if quick else 3000},
                         scale={"quad": 1, "cart": 1}, rounds=rounds, bar=bar)
    quad, cart, ratio = np.median(single["quad"]), np.median(single["cart"]), np.median(single["quad"] / single["cart"])
    rows.append(Row(f"single env, gym.make, random actions, median of {rounds} rounds {_spread(single['quad'])}", quad,
                    "steps/s", f"CartPole-v1: {cart:,.0f} steps/s", ratio, ">= 0.5x CartPole", ratio >= 0.5))
    n_big = 1024 if quick else 4096
    bar.describe(f"native vector env (N = {n_big}) against SyncVectorEnv(16)")
    vec, cpu = interleaved({"sync": sync_vector_runner(16), "random": native_vector_runner(n_big, True),
                       "zero": native_vector_runner(n_big, False),
                       "extended": native_vector_runner(n_big, True, observation="extended")},
                      steps={"sync": 100 if quick else 300, "random": 20 if quick else 80, "zero": 20 if quick else 80,
                             "extended": 20 if quick else 80},
                      scale={"sync": 16, "random": n_big, "zero": n_big, "extended": n_big}, rounds=rounds, bar=bar)
    sync = np.median(vec["sync"])
    for key, what in (("random", "random actions (episodes end and reset often)"), ("zero", "zero action (the paper FLC)")):
        native, ratio = np.median(vec[key]), np.median(vec[key] / vec["sync"])
        rows.append(Row(f"native vector env, N = {n_big}, {what}, median of {rounds} rounds {_spread(vec[key])}; "
                        f"{cpu[key]:,.0f} ns of CPU per env-step, both threads", native, "env-steps/s",
                        f"SyncVectorEnv x16 (random actions): {sync:,.0f} env-steps/s, {cpu['sync']:,.0f} ns of CPU per env-step",
                        ratio,
                        ">= 100x SyncVectorEnv(16) and >= 3M env-steps/s",
                        None if quick else bool(ratio >= 100 and native >= 3e6), f"not judged (--quick: N = {n_big})"))
    ext = np.median(vec["extended"])
    rows.append(Row(f"native vector env, N = {n_big}, random actions, observation='extended', median of {rounds} rounds "
                    f"{_spread(vec['extended'])}; {cpu['extended']:,.0f} ns of CPU per env-step", ext, "env-steps/s",
                    f"the paper observation: {cpu['random']:,.0f} ns of CPU per env-step", cpu["extended"] / cpu["random"],
                    "(reported: CPU per env-step against the paper observation)", None))
    n_ppo = 16
    ts = n_ppo * 128 * (1 if quick else 4)
    bar.describe("SB3 PPO with the native adapter")
    fast = ppo_rate(True, n_ppo, ts, 2 if quick else 3)
    bar.advance()
    bar.describe("SB3 PPO with DummyVecEnv")
    slow = ppo_rate(False, n_ppo, ts, 2 if quick else 3)
    bar.advance()
    rows.append(Row(f"SB3 PPO training, {n_ppo} envs, adapter", fast, "env-steps/s", f"DummyVecEnv: {slow:,.0f} env-steps/s",
                    fast / slow, "(reported)", None))
    return rows


def markdown(rows: list[Row]) -> str:
    lines = ["| benchmark | value | reference (same run) | ratio | requirement | pass |", "|---|---|---|---|---|---|"]
    for r in rows:
        ratio = "-" if r.ratio is None else f"{r.ratio:,.2f}x"
        passed = r.unjudged if r.passed is None else ("PASS" if r.passed else "FAIL")
        lines.append(f"| {r.name} | {r.value:,.0f} {r.unit} | {r.reference} | {ratio} | {r.requirement} | {passed} |")
    return "\n".join(lines)
