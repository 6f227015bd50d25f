"""A user's own trajectory (the two-method protocol of quad_env.trajectory) flies like a built-in."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.fuzzy import FLCCascade
from quad_env import Scenario, simulate
from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.trajectory import Helix, SineSum


class UserHelix:
    """The paper's helix written out by hand (not a SineSum)."""

    def reference(self, t):
        t = np.asarray(t, dtype=np.float64)
        return np.stack([0.2 * np.sin((t + np.pi) / 2), 0.2 * np.sin((t + np.pi) / 2 + 1), t, np.full_like(t, np.radians(60))], -1)

    def reference_rate(self, t):
        t = np.asarray(t, dtype=np.float64)
        return np.stack([0.1 * np.cos((t + np.pi) / 2), 0.1 * np.cos((t + np.pi) / 2 + 1), np.ones_like(t), np.zeros_like(t)], -1)


def _scenarios():
    user = Scenario("user-helix", UserHelix(), duration=5.0)
    builtin = Scenario("builtin-helix", Helix(), duration=5.0)
    assert not isinstance(user.trajectory, SineSum)
    return user, builtin


def test_user_trajectory_in_simulate_matches_the_builtin():
    user, builtin = _scenarios()
    a = simulate(user, FLCCascade())
    b = simulate(builtin, FLCCascade())
    assert np.abs(a.reference - b.reference).max() < 1e-12
    assert np.abs(a.state - b.state).max() < 1e-9


@pytest.mark.parametrize("decimation", [1, 2])
def test_user_trajectory_in_the_env_matches_the_builtin(decimation):
    user, builtin = _scenarios()
    envs = [QuadFLCEnv(scenario=s, decimation=decimation) for s in (user, builtin)]
    obs = [e.reset(seed=0)[0] for e in envs]
    assert np.abs(obs[0] - obs[1]).max() < 1e-12
    done = False
    while not done:
        out = [e.step(np.zeros(6)) for e in envs]
        assert np.abs(out[0][0] - out[1][0]).max() < 1e-9
        assert abs(out[0][1] - out[1][1]) < 1e-9
        done = out[0][2] or out[0][3]
        assert done == (out[1][2] or out[1][3])
    assert not out[0][2]  # truncated at the scenario's end, not terminated


def test_vector_env_mixing_user_and_builtin_trajectories():
    user, builtin = _scenarios()
    venv = QuadFLCVectorEnv(num_envs=2, scenario=builtin)
    venv.reset(seed=0, options={"scenario": user})  # every env flies the user's trajectory this episode
    single = QuadFLCEnv(scenario=builtin)
    single.reset(seed=0)
    for _ in range(100):
        obs, reward, *_ = venv.step(np.zeros((2, 6)))
        s_obs, s_reward, *_ = single.step(np.zeros(6))
        assert np.abs(obs - s_obs).max() < 1e-9 and np.abs(reward - s_reward).max() < 1e-9
