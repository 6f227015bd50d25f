"""FLCPolicy and PIDPolicy: the baselines as SB3-style policies reproduce simulate()'s flights
of the same controllers through the env, so one evaluation function scores FLC, PID and PPO.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.fuzzy import FLCCascade
from baselines.pid import PIDCascade
from baselines.policies import FLCPolicy, PIDPolicy
from quad_env import PAPER_SCENARIOS, TaskDistribution, simulate
from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from quad_env.envs.vector import QuadFLCVectorEnv

SCENARIOS = sorted(PAPER_SCENARIOS)
assert len(SCENARIOS) == 4


def fly(env: QuadFLCEnv, policy, recurrent: bool = False) -> tuple[np.ndarray, bool, bool]:
    """One episode of ``policy`` on ``env``; states after reset and after each step (T+1, 12).
    A recurrent policy gets its state back and episode_start, as SB3's evaluation passes them."""
    obs, _ = env.reset(seed=0)
    states = [env.unwrapped.state]
    state, start = None, np.array([True])
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        if not recurrent:
            assert state is None
        start = np.array([False])
        obs, _, terminated, truncated, _ = env.step(action)
        states.append(env.unwrapped.state)
        if terminated or truncated:
            return np.array(states), terminated, truncated


def assert_flies_like(log, env: QuadFLCEnv, policy, recurrent: bool = False) -> None:
    """One episode of ``policy`` on ``env`` runs to the time limit on ``log``'s states, to 1e-9."""
    states, terminated, truncated = fly(env, policy, recurrent=recurrent)
    assert not terminated and truncated
    assert states.shape == log.state.shape
    np.testing.assert_allclose(states, log.state, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_flc_policy_in_direct_mode_reproduces_simulate(scenario):
    log = simulate(scenario, FLCCascade())
    assert not log.diverged
    env = QuadFLCEnv(scenario=scenario, control="direct")
    policy = FLCPolicy(env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert action.shape == (4,) and action.dtype == np.float64  # float64 on purpose: no rounding to float32
    assert_flies_like(log, env, policy)


@pytest.mark.parametrize("control", ["gains", "residual"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_flc_policy_is_the_zero_action_where_the_env_runs_the_flc(scenario, control):
    log = simulate(scenario, FLCCascade())
    env = QuadFLCEnv(scenario=scenario, control=control)
    policy = FLCPolicy(env)
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs)
    assert state is None
    assert action.shape == (6,) and action.dtype == np.float32
    np.testing.assert_array_equal(action, np.zeros(6))
    assert_flies_like(log, env, policy)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pid_policy_in_direct_mode_reproduces_simulate(scenario):
    log = simulate(scenario, PIDCascade())
    assert not log.diverged
    env = QuadFLCEnv(scenario=scenario, control="direct")
    policy = PIDPolicy(env)
    assert_flies_like(log, env, policy, recurrent=True)


def test_pid_policy_needs_its_state():
    # without passing the state back the integrals restart each step: a different flight
    env = QuadFLCEnv(scenario="paper-step", control="direct")
    policy = PIDPolicy(env)
    obs, _ = env.reset(seed=0)
    a0, state = policy.predict(obs)
    assert state.shape == (8,)
    for _ in range(20):
        obs, *_ = env.step(a0)
    with_state, _ = policy.predict(obs, state=state, episode_start=np.array([False]))
    stateless, _ = policy.predict(obs)
    assert not np.allclose(with_state, stateless)
    # episode_start true clears the memory: the same as no state at all
    fresh, _ = policy.predict(obs, state=state, episode_start=np.array([True]))
    np.testing.assert_array_equal(fresh, stateless)


def test_pid_policy_rejects_a_non_direct_env():
    with pytest.raises(ValueError, match="control"):
        PIDPolicy(QuadFLCEnv(control="gains"))


def test_policies_accept_vector_and_sb3_envs():
    for env in (QuadFLCVectorEnv(num_envs=2, control="direct"), QuadFLCSB3VecEnv(num_envs=2, control="direct")):
        assert FLCPolicy(env).config.control == "direct"
        assert PIDPolicy(env).config.control == "direct"
    with pytest.raises(TypeError, match="env"):
        FLCPolicy(object())


# --- vectorised predict ---------------------------------------------------------------------------
def observation_batch(control: str, n: int = 16) -> np.ndarray:
    """Observations from a vector env on the random task after a few steps (varied rows)."""
    venv = QuadFLCVectorEnv(num_envs=n, control=control, scenario=TaskDistribution())
    obs, _ = venv.reset(seed=0)
    for _ in range(25):
        obs, *_ = venv.step(np.zeros(venv.action_space.shape))
    return obs


@pytest.mark.parametrize("control", ["direct", "gains"])
def test_flc_predict_on_a_batch_equals_per_row_predict(control):
    obs = observation_batch(control)
    policy = FLCPolicy(QuadFLCEnv(control=control))
    batch, _ = policy.predict(obs)
    assert batch.shape == (len(obs), 4 if control == "direct" else 6)
    rows = np.array([policy.predict(row)[0] for row in obs])
    np.testing.assert_array_equal(batch, rows)
    if control == "direct":
        assert len({r.tobytes() for r in rows}) == len(rows)  # the rows are genuinely different


def test_pid_predict_on_a_batch_equals_per_row_predict():
    obs = observation_batch("direct")
    n = len(obs)
    policy = PIDPolicy(QuadFLCEnv(control="direct"))
    rng = np.random.default_rng(0)
    state = rng.normal(0.0, 0.1, (n, 8))  # some memory: previous desired angles and integrals
    starts = np.arange(n) % 3 == 0
    batch, new_state = policy.predict(obs, state=state, episode_start=starts)
    assert batch.shape == (n, 4) and new_state.shape == (n, 8)
    for i in range(n):
        a, s = policy.predict(obs[i], state=state[i], episode_start=np.array([starts[i]]))
        np.testing.assert_array_equal(batch[i], a)
        np.testing.assert_array_equal(new_state[i], s)
    assert len({r.tobytes() for r in batch}) == n


def test_predict_rejects_a_wrong_observation_shape():
    policy = FLCPolicy(QuadFLCEnv(control="direct"))
    with pytest.raises(ValueError, match="obs"):
        policy.predict(np.zeros(10))
