"""The ``observation`` kwarg: the paper's 23 entries by default, and the appended features of
:class:`quad_env.envs.config.ObservationFeatures` (heading-frame errors, rotation matrix,
reference lookahead, last action), each checked against its definition from the state."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from quad_env import Scenario
from quad_env.envs.batch import REWARD_TERMS, reward_lower_bound
from quad_env.envs.config import OBSERVATIONS, ObservationFeatures, RewardWeights
from quad_env.envs.env import OBS_LABELS, QuadFLCEnv
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.trajectory import Helix, Setpoint
from tests.test_custom_trajectory import UserHelix

CONTROL_MODES = ("gains", "residual", "direct", "rates")


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body to world, R_z(psi) R_y(theta) R_x(phi), built from the three elementary rotations."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def to_heading(v: np.ndarray, psi: float) -> np.ndarray:
    return rotation(0.0, 0.0, psi).T @ v


@pytest.mark.parametrize("control", CONTROL_MODES)
def test_extended_observation_passes_the_env_checker_with_its_documented_size(control):
    env = gym.make("QuadFLC-v0", control=control, observation="extended").unwrapped
    n_actions = env.action_space.shape[0]
    assert env.observation_space.shape == (23 + 6 + 9 + 9 + n_actions + 3,)
    assert len(OBS_LABELS) + len(OBSERVATIONS["extended"].labels(n_actions)) == env.observation_space.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # (the one warning expected where the tests run without a display: human mode shows nothing there)
        warnings.filterwarnings("ignore", message="render_mode='human' shows the frames", category=UserWarning)
        gym_check_env(env)


def test_paper_observation_is_the_default_and_the_first_23_entries_of_every_other():
    paper = QuadFLCEnv(control="rates", decimation=2)
    ext = QuadFLCEnv(control="rates", decimation=2, observation="extended")
    assert paper.observation_space.shape == (23,)
    rng = np.random.default_rng(0)
    a, b = paper.reset(seed=5)[0], ext.reset(seed=5)[0]
    for _ in range(40):
        np.testing.assert_array_equal(a, b[:23])
        action = rng.uniform(-1, 1, 4).astype(np.float32)
        a, b = paper.step(action)[0], ext.step(action)[0]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_every_appended_entry_follows_its_definition(seed):
    # yaw anywhere (yaw_offset up to pi) so the heading rotation is exercised
    from dataclasses import replace

    from quad_env.scenarios import TaskDistribution

    task = replace(TaskDistribution(), yaw_offset=math.pi)
    features = replace(OBSERVATIONS["extended"], heading_integral=True)
    env = QuadFLCEnv(scenario=task, control="rates", decimation=3, observation=features)
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(obs[47:], 0.0)  # no previous action and no error integral after a reset
    integral = np.zeros(3)
    rng = np.random.default_rng(seed)
    for step in range(1, 30):
        action = rng.uniform(-1.2, 1.2, 4)
        obs, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        x = env.state
        phi, theta, psi = x[0], x[2], x[4]
        np.testing.assert_allclose(obs[23:26], to_heading(obs[0:3], psi), atol=1e-12)
        np.testing.assert_allclose(obs[26:29], to_heading(obs[3:6], psi), atol=1e-12)
        np.testing.assert_allclose(obs[29:38].reshape(3, 3), rotation(phi, theta, psi), atol=1e-12)
        t = step * env.config.dt_env
        traj = env.unwrapped._batch.coefs[0]  # (the episode's SineSum, drawn by the compiled sampler)
        assert traj.any()
        position = x[[6, 8, 10]]
        for k, h in enumerate((0.25, 0.5, 1.0)):
            ref = reference_from_coefficients(traj, t + h)
            np.testing.assert_allclose(obs[38 + 3 * k: 41 + 3 * k], to_heading(ref - position, psi), atol=1e-9)
        np.testing.assert_allclose(obs[47:51], np.clip(action, -1, 1).astype(np.float32), atol=0)
        integral = np.clip(integral + obs[0:3] * env.config.dt_env, -10.0, 10.0)
        np.testing.assert_allclose(obs[51:54], integral, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(obs[54:57], to_heading(integral, psi), rtol=1e-12, atol=1e-12)
        if terminated or truncated:
            break


def reference_from_coefficients(coefs: np.ndarray, t: float) -> np.ndarray:
    """x_d, y_d, z_d of SineSum coefficients (4 axes x (c0, c1, then amplitude, omega, phase per sine))."""
    out = []
    for a in range(3):
        c = coefs[a]
        v = c[0] + c[1] * t
        for m in range(3):
            v += c[2 + 3 * m] * math.sin(c[3 + 3 * m] * t + c[4 + 3 * m])
        out.append(v)
    return np.array(out)


def test_lookahead_of_a_user_trajectory_equals_the_builtin_one():
    # the built-in helix is evaluated in the compiled core, the user's by the Python path
    features = ObservationFeatures(lookahead=(0.1, 0.7, 2.0))
    user = QuadFLCEnv(scenario=Scenario("user", UserHelix(), duration=5.0), control="gains", observation=features)
    builtin = QuadFLCEnv(scenario=Scenario("builtin", Helix(), duration=5.0), control="gains", observation=features)
    a, b = user.reset(seed=0)[0], builtin.reset(seed=0)[0]
    assert a.shape == (32,)
    for _ in range(50):
        np.testing.assert_allclose(a, b, atol=1e-9)
        a, b = user.step(np.zeros(6, np.float32))[0], builtin.step(np.zeros(6, np.float32))[0]


def test_vector_env_matches_single_envs_in_lockstep_across_autoresets():
    n = 4
    kwargs = {"control": "rates", "decimation": 2, "observation": "extended", "max_position_error": 1.0}
    # (the error integrals restart with each autoreset: the single envs' reset gives the same)
    venv = QuadFLCVectorEnv(num_envs=n, **kwargs)
    envs = [QuadFLCEnv(**kwargs) for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    singles = [e.reset(seed=10 + i)[0] for i, e in enumerate(envs)]
    rng = np.random.default_rng(0)
    ended = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(300):
        np.testing.assert_array_equal(obs, np.array(singles))
        actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        obs, _, term, trunc, _ = venv.step(actions)
        for i, e in enumerate(envs):
            if ended[i]:  # (next-step autoreset: the vector env restarts env i now)
                singles[i] = e.reset()[0]
                resets += 1
            else:
                singles[i] = e.step(actions[i])[0]
        ended = term | trunc
    assert resets > 0


@pytest.mark.parametrize(("value", "match"), [
    ("body", "observation"),
    (3, "observation"),
    ({"lookahead": [0.5], "rotation": True}, "unknown keys"),
    ({"lookahead": [-0.5]}, r"observation.lookahead\[0\]"),
    ({"lookahead": [0.5] * 9}, "at most 8"),
    ({"lookahead": 0.5}, "observation.lookahead"),
    ({"heading_frame": "yes"}, "observation.heading_frame"),
    ({"error_integral": 1}, "observation.error_integral"),
    ({"heading_integral": "on"}, "observation.heading_integral"),
])
def test_bad_observation_is_refused_naming_it(value, match):
    with pytest.raises((ValueError, TypeError), match=match):
        QuadFLCEnv(observation=value)


def test_observation_dict_form_equals_the_object_it_records():
    features = OBSERVATIONS["extended"]
    env = QuadFLCEnv(observation=features.to_dict())
    assert env.config.observation == features


# --- the shaping terms of the reward (RewardWeights.tilt, .spin) -----------------------------------
@pytest.mark.parametrize("decimation", [1, 4])
def test_tilt_and_spin_terms_integrate_the_state_after_every_dt(decimation):
    weights = {"tilt": 2.0, "spin": 0.5}
    env = QuadFLCEnv(control="rates", decimation=decimation, reward_weights=weights)
    env.reset(seed=3)
    b = env.unwrapped._batch
    b.record_substeps()
    rng = np.random.default_rng(1)
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(rng.uniform(-0.6, 0.6, 4).astype(np.float32))
        x = b.trace[0]  # the state after each dt of this step
        tilt = (x[:, 0] ** 2 + x[:, 2] ** 2).sum()
        spin = np.minimum(x[:, 1] ** 2 + x[:, 3] ** 2 + x[:, 5] ** 2, 100.0).sum()
        assert info["reward_tilt"] == pytest.approx(-0.01 * 2.0 * tilt, rel=1e-12, abs=1e-300)
        assert info["reward_spin"] == pytest.approx(-0.01 * 0.5 * spin, rel=1e-12, abs=1e-300)
        assert info["reward_tilt"] < 0.0 and info["reward_spin"] < 0.0
        terms = ("reward_position", "reward_yaw", "reward_effort", "reward_smoothness", "reward_termination", "reward_tilt", "reward_spin")
        assert sum(info[k] for k in terms) == pytest.approx(reward, rel=1e-12)
        if terminated or truncated:
            break


@pytest.mark.parametrize("decimation", [1, 5])
def test_position_abs_term_integrates_the_position_error_after_every_dt(decimation):
    target = np.array([1.0, -0.5, 2.0])
    x0 = np.zeros(12)
    x0[10] = 1.5
    scenario = Scenario("point", Setpoint(*target, 0.0), x0, duration=3.0)
    env = QuadFLCEnv(scenario=scenario, decimation=decimation, reward_weights={"position_abs": 3.0})
    env.reset(seed=4)
    b = env.unwrapped._batch
    b.record_substeps()
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        x = b.trace[0]  # the state after each dt of this step
        err = np.linalg.norm(x[:, [6, 8, 10]] - target, axis=1)
        assert info["reward_position_abs"] == pytest.approx(-0.01 * 3.0 * err.sum(), rel=1e-12)
        assert info["reward_position"] == pytest.approx(-0.01 * (err**2).sum(), rel=1e-12)
        assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(reward, rel=1e-12)
        assert not (terminated or truncated)


def test_position_abs_is_charged_on_termination_and_counted_in_the_lower_bound():
    action = np.array([1.0, 1.0, -1.0, 0.0], np.float32)  # full thrust and a roll: leaves the limits

    def crash(weights):
        env = QuadFLCEnv(control="direct", reward_weights=weights)
        env.reset(seed=0)
        for _ in range(1000):
            _, reward, terminated, _, info = env.step(action)
            if terminated:
                return env.unwrapped.config, reward, info
        raise AssertionError("the episode did not end")

    cfg, reward, info = crash(RewardWeights(termination=2.0, position_abs=4.0))
    plain_cfg, _, plain = crash(RewardWeights(termination=2.0))
    lim = cfg.max_position_error
    # the same charged time, charged lim^2 + 4 lim per second instead of lim^2
    assert plain["reward_termination"] < 0.0
    assert info["reward_termination"] == pytest.approx(plain["reward_termination"] * (lim**2 + 4.0 * lim) / lim**2, rel=1e-12)
    duration = 10.0
    extra = reward_lower_bound(plain_cfg, duration) - reward_lower_bound(cfg, duration)
    assert extra == pytest.approx(cfg.dt_env * 4.0 * lim + 2.0 * 4.0 * lim * duration, rel=1e-12)
    assert reward >= reward_lower_bound(cfg, duration)


def test_tilt_and_spin_are_off_by_default_and_change_nothing_else():
    plain = QuadFLCEnv(control="rates")
    shaped = QuadFLCEnv(control="rates", reward_weights={"tilt": 3.0, "spin": 1.0})
    assert plain.config.reward_weights.tilt == 0.0 and plain.config.reward_weights.spin == 0.0
    plain.reset(seed=0)
    shaped.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        o1, r1, *_, i1 = plain.step(a)
        o2, r2, *_, i2 = shaped.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert i1["reward_tilt"] == 0.0 and i1["reward_spin"] == 0.0
        assert r2 == pytest.approx(r1 + i2["reward_tilt"] + i2["reward_spin"], rel=1e-12)


def test_error_integral_is_clipped_and_restarts_at_each_reset():
    # a set-point 2 m away that the zero action (the paper FLC with gains x1) approaches slowly
    # enough for the integral to build up; a small bound is reached in a few steps
    features = ObservationFeatures(error_integral=True)
    env = QuadFLCEnv(scenario="paper-step", control="gains", observation=features, decimation=10)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (26,) and not obs[23:].any()
    integral = np.zeros(3)
    for _ in range(30):
        obs, *_ = env.step(np.zeros(6, np.float32))
        integral = np.clip(integral + obs[0:3] * 0.1, -10, 10)
    np.testing.assert_allclose(obs[23:26], integral, rtol=1e-12)
    assert obs[25] > 0.5  # the climb to 3 m: a positive z-error integral
    obs, _ = env.reset(seed=0)
    assert not obs[23:].any()


def test_heading_integral_alone_advances_the_integral_and_rotates_it():
    # without error_integral the world-frame integral is still advanced, and only its rotation
    # into the heading frame is appended; yaw anywhere so the rotation is exercised
    from dataclasses import replace

    from quad_env.scenarios import TaskDistribution

    task = replace(TaskDistribution(), yaw_offset=math.pi)
    env = QuadFLCEnv(scenario=task, control="rates", observation=ObservationFeatures(heading_integral=True))
    assert env.config.observation.labels(4) == ("int e_x dt heading", "int e_y dt heading", "int e_z dt")
    both = replace(OBSERVATIONS["extended"], heading_integral=True).labels(4)
    assert len(set(OBS_LABELS + both)) == len(OBS_LABELS) + len(both)  # (every entry named once)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (26,) and not obs[23:].any()
    integral = np.zeros(3)
    rng = np.random.default_rng(3)
    for _ in range(40):
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-0.3, 0.3, 4).astype(np.float32))
        integral = np.clip(integral + obs[0:3] * env.config.dt_env, -10.0, 10.0)
        np.testing.assert_allclose(obs[23:26], to_heading(integral, env.state[4]), rtol=1e-12, atol=1e-12)
        assert not (terminated or truncated)
    assert abs(env.state[4]) > 0.1 and np.abs(integral[:2]).max() > 1e-3  # (a rotation that matters)
