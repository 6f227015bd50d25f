"""QuadFLC-v0, the single env: what its docstring promises (spaces, reset options, rewards,
episode end, determinism, rendering), checked by gymnasium's and stable-baselines3's env
checkers on every control mode.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import quad_env
from baselines.fuzzy import FLCCascade
from quad_env import ParamRandomization, QuadParams, simulate
from quad_env.envs.batch import EPISODE_METRICS, REWARD_TERMS
from quad_env.envs.env import OBS_LABELS, QuadFLCEnv
from quad_env.envs.vector import QuadFLCVectorEnv

CONTROL_MODES = ("gains", "residual", "direct", "rates")
TASKS = ("random", "paper-ellipse-disturbed")
#: the documented values of info["termination_reason"]
TERMINATION_REASONS = {"tilt_limit", "position_error_limit", "non_finite_state", "non_finite_action"}
#: the documented keys of info["episode_metrics"]
METRIC_KEYS = {"ise_x", "ise_y", "ise_z", "ise_psi", "ise_position", "ise_position_flown", "iae_position", "rmse_position",
               "effort", "max_tilt_deg", "duration", "time_charged", "failed"}  # fmt: skip


def action_size(control: str) -> int:
    return 4 if control in ("direct", "rates") else 6


def all_finite(info: dict) -> bool:
    """Every number in an info dict (nested dicts included) is finite."""
    for value in info.values():
        if isinstance(value, dict):
            if not all_finite(value):
                return False
        elif isinstance(value, (int, float, np.number)) and not math.isfinite(value):
            return False
    return True


# --- the env checkers, every control mode x {random task, a paper scenario} ---------------------
@pytest.mark.parametrize("scenario", TASKS)
@pytest.mark.parametrize("control", CONTROL_MODES)
def test_gymnasium_env_checker_passes_without_warnings(control, scenario):
    # through gym.make so the env has a spec: the checker then also builds and renders every
    # declared render mode
    env = gym.make("QuadFLC-v0", control=control, scenario=scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # (the one warning expected where the tests run without a display: human mode shows nothing there)
        warnings.filterwarnings("ignore", message="render_mode='human' shows the frames", category=UserWarning)
        gym_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("scenario", TASKS)
@pytest.mark.parametrize("control", CONTROL_MODES)
def test_sb3_env_checker_passes_without_warnings(control, scenario):
    env = gym.make("QuadFLC-v0", control=control, scenario=scenario).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


# --- registration and spaces ------------------------------------------------------------------
@pytest.mark.parametrize("control", CONTROL_MODES)
def test_gym_make_gives_the_documented_spaces(control):
    env = gym.make("QuadFLC-v0", control=control)
    assert isinstance(env.unwrapped, QuadFLCEnv)
    assert env.spec.max_episode_steps is None  # (each episode ends itself at its scenario's duration)
    obs_space, act_space = env.observation_space, env.action_space
    assert obs_space.shape == (23,) and obs_space.dtype == np.float64
    assert len(OBS_LABELS) == 23
    assert act_space.shape == (action_size(control),) and act_space.dtype == np.float32
    assert np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (23,) and obs.dtype == np.float64 and obs in obs_space
    obs, reward, terminated, truncated, _ = env.step(act_space.sample())
    assert obs.dtype == np.float64 and obs in obs_space
    assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
    env.close()


@pytest.mark.parametrize("duration", [100.0, 61.234])
def test_an_episode_through_gym_make_lasts_its_scenarios_duration(duration):
    # longer than the longest paper scenario (60 s): no registered step limit cuts it short
    from quad_env import Scenario
    from quad_env.trajectory import Setpoint

    point = np.zeros(12)
    point[10] = 1.0
    scenario = Scenario("long hover", Setpoint(0.0, 0.0, 1.0, 0.0), point, duration=duration)
    steps = round(duration / 0.01)
    env = gym.make("QuadFLC-v0", scenario=scenario)
    env.reset(seed=0)
    for k in range(1, steps + 1):
        _, _, terminated, truncated, info = env.step(np.zeros(6))
        assert not terminated and truncated == (k == steps)
    assert info["episode_metrics"]["duration"] == pytest.approx(steps * 0.01)
    venv = gym.make_vec("QuadFLC-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=scenario)
    venv.reset(seed=0)
    for k in range(1, steps + 1):
        _, _, terminated, truncated, info = venv.step(np.zeros((2, 6)))
        assert not terminated.any() and truncated.all() == (k == steps)
    np.testing.assert_allclose(info["duration"], steps * 0.01)


@pytest.mark.parametrize("control", CONTROL_MODES)
def test_gym_make_vec_gives_the_native_vector_env(control):
    venv = gym.make_vec("QuadFLC-v0", num_envs=4, vectorization_mode="vector_entry_point", control=control)
    assert isinstance(venv, QuadFLCVectorEnv)
    assert venv.num_envs == 4
    assert venv.config.control == control
    assert venv.single_observation_space.shape == (23,) and venv.single_observation_space.dtype == np.float64
    assert venv.single_action_space.shape == (action_size(control),)
    assert venv.single_action_space.dtype == np.float32
    assert venv.observation_space.shape == (4, 23)
    assert venv.action_space.shape == (4, action_size(control))
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (4, 23) and obs.dtype == np.float64
    obs, reward, terminated, truncated, _ = venv.step(venv.action_space.sample())
    assert obs.shape == (4, 23) and reward.shape == (4,) and terminated.shape == (4,) and truncated.shape == (4,)
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    venv.close()


def test_observation_follows_the_documented_table():
    # paper-step starts at rest at the origin; the set-point is (0.5, 0.5, 3) m, psi_d = 160 deg
    env = QuadFLCEnv(scenario="paper-step", control="direct")
    obs, info = env.reset(seed=0)
    assert info["scenario"] == "paper-step"
    psi_d = math.radians(160.0)
    np.testing.assert_allclose(obs[0:3], [0.5, 0.5, 3.0], rtol=0, atol=1e-15)  # x_d - x
    np.testing.assert_allclose(obs[3:6], 0.0, atol=1e-15)  # velocity errors
    assert obs[6] == pytest.approx(psi_d, abs=1e-12)  # wrapped yaw error
    np.testing.assert_allclose(obs[8:12], 0.0, atol=1e-15)  # attitude and its rates
    np.testing.assert_allclose(obs[12:14], [math.sin(psi_d), math.cos(psi_d)], atol=1e-12)
    np.testing.assert_allclose(obs[16:20], 0.0, atol=1e-12)  # the rotors start at hover
    np.testing.assert_allclose(obs[20:23], 0.0, atol=1e-15)  # a set-point does not move
    # full thrust (direct a_1 = +1: U1 = m g + 12 N) makes the vehicle climb and the lag spin up
    for _ in range(20):
        obs, *_ = env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    state = env.state
    assert state[10] > 0.0 and state[11] > 0.0  # z, dz
    assert obs[2] == pytest.approx(3.0 - state[10], abs=1e-12)
    assert obs[5] == pytest.approx(-state[11], abs=1e-12)
    assert 0.0 < obs[16] < 1.0  # applied U1, approaching the command through the rotor lag


# --- determinism --------------------------------------------------------------------------------
def run_episodes(env: QuadFLCEnv, seed: int, action_seed: int, n_steps: int) -> list:
    """Random actions from a seeded generator; reset (without a seed) whenever an episode ends."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [("reset", obs.tobytes(), info, env.vehicle)]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(("step", obs.tobytes(), reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            out.append(("reset", obs.tobytes(), info, env.vehicle))
    return out


@pytest.mark.parametrize("randomization", [None, ParamRandomization()], ids=["nominal", "randomized"])
def test_same_seed_gives_bit_identical_episodes(randomization):
    kwargs = dict(control="gains", param_randomization=randomization)
    a = run_episodes(QuadFLCEnv(**kwargs), seed=7, action_seed=1, n_steps=800)
    b = run_episodes(QuadFLCEnv(**kwargs), seed=7, action_seed=1, n_steps=800)
    assert sum(1 for r in a if r[0] == "reset") >= 3  # several episodes, so the reset stream is covered
    assert a == b  # obs bytes, rewards, flags, every info value and the vehicle, exactly


@pytest.mark.parametrize("randomization", [None, ParamRandomization()], ids=["nominal", "randomized"])
def test_different_seeds_give_different_episodes(randomization):
    kwargs = dict(control="gains", param_randomization=randomization)
    a = run_episodes(QuadFLCEnv(**kwargs), seed=7, action_seed=1, n_steps=50)
    b = run_episodes(QuadFLCEnv(**kwargs), seed=8, action_seed=1, n_steps=50)
    assert a[0][1] != b[0][1]  # the first observations already differ
    if randomization is not None:
        assert a[0][3] != b[0][3]  # and so do the randomised vehicles


def test_reset_with_the_same_seed_restarts_the_same_episode():
    env = QuadFLCEnv(param_randomization=ParamRandomization())
    first = run_episodes(env, seed=3, action_seed=0, n_steps=150)
    again = run_episodes(env, seed=3, action_seed=0, n_steps=150)
    assert first == again


# --- reset options ------------------------------------------------------------------------------
def test_reset_option_scenario_sets_this_episode_only():
    env = QuadFLCEnv()  # the random task
    assert env.scenario is None  # (before the first reset)
    obs, info = env.reset(seed=0, options={"scenario": "paper-step"})
    assert info["scenario"] == env.scenario.name == "paper-step" and env.scenario.duration == 20.0
    np.testing.assert_array_equal(env.state, np.zeros(12))
    np.testing.assert_allclose(obs[0:3], [0.5, 0.5, 3.0], atol=1e-15)
    _, info = env.reset()
    assert info["scenario"] == env.scenario.name == "random" and env.scenario.duration == 10.0
    assert not np.array_equal(env.state, np.zeros(12))


def test_reset_option_scenario_object():
    scenario = quad_env.Scenario("hover-test", quad_env.trajectory.Setpoint(0.0, 0.0, 1.0, 0.0), duration=0.5)
    env = QuadFLCEnv()
    _, info = env.reset(seed=0, options={"scenario": scenario})
    assert info["scenario"] == "hover-test"
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(6, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert (steps, terminated, truncated) == (50, False, True)  # 0.5 s at dt = 0.01


def test_reset_option_initial_state():
    x0 = np.array([0.1, 0.0, -0.05, 0.0, 0.3, 0.0, 1.0, 0.2, -1.0, 0.0, 2.0, -0.1])
    env = QuadFLCEnv(scenario="paper-step")
    obs, _ = env.reset(seed=0, options={"initial_state": x0.tolist()})
    np.testing.assert_array_equal(env.state, x0)
    np.testing.assert_allclose(obs[0:3], [0.5 - 1.0, 0.5 + 1.0, 3.0 - 2.0], atol=1e-15)
    np.testing.assert_allclose(obs[8:10], [0.1, -0.05], atol=1e-15)


def test_reset_option_params():
    env = QuadFLCEnv(scenario="paper-step", control="direct")
    env.reset(seed=0)
    assert env.vehicle == QuadParams.paper()
    hover = np.zeros(4, dtype=np.float32)
    for _ in range(100):
        obs_paper, *_ = env.step(hover)
    env.reset(seed=0, options={"params": "consistent"})
    assert env.vehicle == QuadParams.consistent()
    for _ in range(100):
        obs_consistent, *_ = env.step(hover)
    # "hover" is the controller's m g with the paper's 0.4 kg: the heavier consistent vehicle sinks
    assert obs_paper[2] == pytest.approx(3.0, abs=1e-9)
    assert obs_consistent[2] > 3.0 + 1e-3
    # the next episode without the option flies the env's own vehicle again
    env.reset(seed=0)
    assert env.vehicle == QuadParams.paper()


def test_reset_option_params_object():
    heavy = QuadParams.paper().perturbed(mass_scale=1.5)
    env = QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0, options={"params": heavy})
    assert env.vehicle == heavy


def test_unknown_reset_option_raises_naming_it():
    env = QuadFLCEnv()
    with pytest.raises(ValueError, match="scenrio"):
        env.reset(seed=0, options={"scenrio": "paper-step"})


# --- rewards and episode end --------------------------------------------------------------------
def test_paper_step_truncates_at_its_duration_and_reports_its_metrics():
    env = QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)
    total, n = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(zero)
        n += 1
        total += reward
        assert not terminated
        assert set(REWARD_TERMS) <= set(info)
        assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(reward, rel=1e-12, abs=1e-15)
        assert info["reward_termination"] == 0.0 and info["reward_smoothness"] == 0.0  # a constant action
        if truncated:
            break
        assert "episode_metrics" not in info
        assert n < 2000, "paper-step must end at 20 s"
    assert n == 2000  # 20 s at dt = 0.01
    assert info["t"] == pytest.approx(20.0)
    metrics = info["episode_metrics"]
    assert set(metrics) == METRIC_KEYS == set(EPISODE_METRICS)
    assert all(math.isfinite(v) for v in metrics.values())
    assert metrics["duration"] == pytest.approx(20.0)
    # the env scores a flight as simulate() does (errors at t_1 .. t_T times dt) ...
    log = simulate("paper-step", FLCCascade())
    for key in ("ise_x", "ise_y", "ise_z", "ise_psi", "ise_position", "rmse_position", "effort", "max_tilt_deg"):
        assert metrics[key] == pytest.approx(log.metrics[key], rel=1e-9), key
    # ... and the return is minus the weighted ISE (weights 1, 0.1, 0.01; no smoothness cost here)
    m = log.metrics
    assert total == pytest.approx(-(m["ise_position"] + 0.1 * m["ise_psi"] + 0.01 * m["effort"]), rel=1e-9)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zero)


def test_tilt_limit_clips_the_desired_angles_as_simulate_does():
    # the paper step asks for about 6 deg of desired roll/pitch: a 3 deg limit bites
    free = QuadFLCEnv(scenario="paper-step")
    clipped = QuadFLCEnv(scenario="paper-step", tilt_limit_deg=3.0)
    zero = np.zeros(6, np.float32)
    peaks = []
    for env in (free, clipped):
        env.reset(seed=0)
        peak = 0.0
        for _ in range(300):
            obs, _, terminated, truncated, info = env.step(zero)
            peak = max(peak, float(np.abs(obs[14:16]).max()))
            assert not (terminated or truncated)
        peaks.append(peak)
    assert peaks[0] > math.radians(5.0)
    assert peaks[1] == pytest.approx(math.radians(3.0), rel=1e-12)
    # the env flies the cascade simulate() flies with the same limit
    clipped.reset(seed=0)
    while True:
        *_, terminated, truncated, info = clipped.step(zero)
        if terminated or truncated:
            break
    log = simulate("paper-step", FLCCascade(tilt_limit_deg=3.0))
    assert info["episode_metrics"]["ise_position"] == pytest.approx(log.metrics["ise_position"], rel=1e-9)
    assert log.metrics["ise_position"] != pytest.approx(simulate("paper-step", FLCCascade()).metrics["ise_position"], rel=1e-3)


def check_terminal_step(obs, reward, terminated, truncated, info, env: QuadFLCEnv) -> None:
    assert terminated and not truncated
    assert info["termination_reason"] in TERMINATION_REASONS
    assert np.all(np.isfinite(obs)) and obs in env.observation_space
    assert math.isfinite(reward)
    assert info["reward_termination"] < 0.0
    assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(reward, rel=1e-12)
    assert set(info["episode_metrics"]) == METRIC_KEYS
    assert all_finite(info)


@pytest.mark.parametrize(
    ("action", "reason"),
    [
        ([-1.0, 0.0, 0.0, 0.0], "position_error_limit"),  # U1 = m g - 12 N < 0: it falls, level
        ([-1.0, -1.0, -1.0, -1.0], None),  # and with full torques too: any documented reason
        ([1.0, 1.0, -1.0, 1.0], "tilt_limit"),  # full thrust and torques: it flips
    ],
)
def test_extreme_direct_actions_terminate_with_finite_outputs(action, reason):
    env = QuadFLCEnv(scenario="paper-step", control="direct")
    env.reset(seed=0)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.array(action, dtype=np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        if terminated or truncated:
            break
    check_terminal_step(obs, reward, terminated, truncated, info, env)
    if reason is not None:
        assert info["termination_reason"] == reason
    assert info["t"] < 2.0
    # the limits are checked after every dt: the episode ends at the dt that left them, which is
    # charged with every later dt as if the error stayed at its limit (decimation 1: the last step's)
    metrics = info["episode_metrics"]
    assert metrics["failed"] == 1.0
    assert metrics["duration"] == pytest.approx(info["t"] - 0.01)
    remaining = 20.0 - metrics["duration"]
    assert metrics["time_charged"] == pytest.approx(remaining)
    assert info["reward_termination"] == pytest.approx(-1.0 * 1.0 * 5.0**2 * remaining, rel=1e-9)
    assert metrics["ise_position"] == pytest.approx(metrics["ise_position_flown"] + 5.0**2 * remaining, rel=1e-12)
    # (the tilt of the thrust axis, from |phi| and |theta| each within 80 deg while flown)
    assert metrics["max_tilt_deg"] <= math.degrees(math.acos(math.cos(math.radians(80.0)) ** 2))


@pytest.mark.parametrize(
    ("state_index", "value", "reason"),
    [
        (6, 10.0, "position_error_limit"),  # 10 m from the set-point
        (0, math.radians(85.0), "tilt_limit"),  # rolled past 80 deg
        (1, 1e200, "non_finite_state"),  # a roll rate whose square overflows in one step
    ],
)
def test_far_initial_states_terminate_with_the_documented_reason(state_index, value, reason):
    env = QuadFLCEnv(scenario="paper-step")
    x0 = np.zeros(12)
    x0[state_index] = value
    env.reset(seed=0, options={"initial_state": x0})
    out = env.step(np.zeros(6, dtype=np.float32))
    check_terminal_step(*out, env)
    assert out[4]["termination_reason"] == reason


@pytest.mark.parametrize("control", CONTROL_MODES)
def test_small_position_limit_terminates_random_tasks(control):
    env = QuadFLCEnv(control=control, max_position_error=0.05)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(1000):
        out = env.step(rng.uniform(-1, 1, action_size(control)).astype(np.float32))
        if out[2] or out[3]:
            break
    check_terminal_step(*out, env)


def test_tilt_limit_is_the_documented_angle():
    # rolled at 70 deg with the roll still growing: terminates only with max_tilt_deg below 70
    x0 = np.zeros(12)
    x0[0], x0[1] = math.radians(70.0), 0.1
    for limit, expect in ((80.0, False), (60.0, True)):
        env = QuadFLCEnv(scenario="paper-step", max_tilt_deg=limit)
        env.reset(seed=0, options={"initial_state": x0})
        _, _, terminated, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert terminated == expect
        if expect:
            assert info["termination_reason"] == "tilt_limit"


# --- rendering ----------------------------------------------------------------------------------
def test_rgb_array_render_returns_frames():
    env = QuadFLCEnv(scenario="paper-helix", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.ndim == 3 and first.shape[2] == 3 and first.dtype == np.uint8
    assert first.shape[0] > 0 and first.shape[1] > 0
    for _ in range(50):
        env.step(np.zeros(6, dtype=np.float32))
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert later.std() > 0  # a drawing, not a blank canvas
    assert not np.array_equal(later, first)  # the vehicle moved and the clock advanced
    env.close()


def test_return_and_metrics_do_not_depend_on_the_decimation():
    # with the zero action the gains-mode env flies the FLC at dt whatever the decimation, and the
    # rewards integrate the errors at the dt resolution: the same flight scores the same
    results = {}
    for decimation in (1, 4):
        env = QuadFLCEnv(scenario="paper-helix", decimation=decimation)
        env.reset(seed=0)
        total, n = 0.0, 0
        while True:
            _, reward, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
            total, n = total + reward, n + 1
            if terminated or truncated:
                break
        assert truncated and n == 2000 // decimation
        results[decimation] = (total, info["episode_metrics"])
    (r1, m1), (r4, m4) = results[1], results[4]
    assert r4 == pytest.approx(r1, rel=1e-9)
    for key in METRIC_KEYS:
        assert m4[key] == pytest.approx(m1[key], rel=1e-9), key


def test_a_failed_reset_neither_reseeds_nor_changes_the_env():
    env = QuadFLCEnv(scenario="random")
    env.reset(seed=3)
    state = env.np_random.bit_generator.state
    for bad in ({"scenario": "nope"}, {"initial_state": [0.0] * 11}, {"colour": 1}):
        with pytest.raises((ValueError, TypeError)):
            env.reset(seed=99, options=bad)
        assert env.np_random.bit_generator.state == state
    with pytest.raises((ValueError, TypeError), match="seed"):
        env.reset(seed=-1)
    assert env.np_random.bit_generator.state == state


@pytest.mark.parametrize(("decimation", "fps"), [(1, 100.0), (25, 4.0)])
def test_render_fps_is_one_frame_per_env_step(decimation, fps):
    env = QuadFLCEnv(scenario="paper-step", dt=0.01, decimation=decimation, render_mode="rgb_array")
    assert env.metadata["render_fps"] == pytest.approx(fps)
    assert QuadFLCEnv.metadata["render_fps"] != fps or decimation == 1  # (the class's own is left alone)
