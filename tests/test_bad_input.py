"""Issue 6: every bad input fails at construction with a ValueError/TypeError that names the
argument (and suggests the closest valid name for unknown names); bad actions raise or end the
episode as documented; out-of-range finite actions are clipped.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from baselines.fuzzy import FLCCascade, FLCGains, sugeno_pd
from baselines.pid import PIDBandwidths, PIDCascade
from quad_env import ParamRandomization, PhysicalParams, QuadParams, Scenario, TaskDistribution, simulate
from quad_env.disturbance import ConstantWind, Disturbance, DrawnGusts, GaussianPulse, RandomGusts
from quad_env.dynamics import rk4_step
from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.stability import DT_REJECT, DT_STABLE_MAX, UnstableStepWarning
from quad_env.trajectory import Ellipse, FigureEight, Helix, Mixture, RandomSetpoints, Setpoint, SineSum


def raises(exc, *fragments: str):
    """pytest.raises(exc) whose message contains every fragment (literally)."""
    return pytest.raises(exc, match="(?s)" + "".join(f"(?=.*{re.escape(f)})" for f in fragments))


# --- env kwargs -----------------------------------------------------------------------------------
ENV_KWARGS = [
    # (kwargs, error, fragments the message must contain)
    ({"dt": 0.0}, ValueError, ["dt", ">= 1e-06 s"]),
    ({"dt": -0.01}, ValueError, ["dt"]),
    ({"dt": float("nan")}, ValueError, ["dt", "finite"]),
    ({"dt": 1.5 * DT_REJECT}, ValueError, ["dt", str(DT_REJECT)]),
    ({"dt": "0.01"}, TypeError, ["dt"]),
    ({"scenario": "paper-stp"}, ValueError, ["scenario", "did you mean 'paper-step'"]),
    ({"scenario": "elipse"}, ValueError, ["scenario", "paper-ellipse"]),
    ({"scenario": 3}, TypeError, ["scenario"]),
    ({"control": "gain"}, ValueError, ["control", "did you mean 'gains'"]),
    ({"control": "torque"}, ValueError, ["control", "direct", "gains", "residual"]),
    ({"decimation": 0}, ValueError, ["decimation"]),
    ({"decimation": 1.5}, TypeError, ["decimation", "integer"]),
    ({"decimation": True}, TypeError, ["decimation"]),
    ({"gain_range": 1.0}, ValueError, ["gain_range", "> 1"]),
    ({"gain_range": 0.5}, ValueError, ["gain_range"]),
    ({"residual_scale": -0.1}, ValueError, ["residual_scale"]),
    ({"reward_weights": {"positon": 1.0}}, ValueError, ["reward_weights", "positon", "position"]),
    ({"reward_weights": {"effort": -1.0}}, ValueError, ["reward_weights.effort"]),
    ({"reward_weights": [1.0, 0.1]}, TypeError, ["reward_weights"]),
    ({"max_tilt_deg": -5.0}, ValueError, ["max_tilt_deg"]),
    ({"max_tilt_deg": 0.0}, ValueError, ["max_tilt_deg"]),
    ({"max_position_error": 0.0}, ValueError, ["max_position_error"]),
    ({"max_position_error": float("inf")}, ValueError, ["max_position_error"]),
    ({"nonfinite_action": "ignore"}, ValueError, ["nonfinite_action", "raise", "terminate"]),
    ({"nonfinite_action": "terminat"}, ValueError, ["nonfinite_action", "did you mean 'terminate'"]),
    ({"base_gains": np.ones((6, 2))}, ValueError, ["base_gains", "(6, 3)"]),
    ({"base_gains": np.ones(18)}, ValueError, ["base_gains", "(6, 3)"]),
    ({"base_gains": -np.ones((6, 3))}, ValueError, ["base_gains", "> 0"]),
    ({"base_gains": np.zeros((6, 3))}, ValueError, ["base_gains", "> 0"]),
    ({"base_gains": np.full((6, 3), np.nan)}, ValueError, ["base_gains", "finite"]),
    ({"params": "papr"}, ValueError, ["params", "did you mean 'paper'"]),
    ({"params": 5}, TypeError, ["params"]),
    ({"param_randomization": {"mass_scale": (0.9, 1.1)}}, TypeError, ["param_randomization"]),
    ({"disturbance": "gusts"}, TypeError, ["disturbance"]),
    ({"motor_tau": -0.01}, ValueError, ["motor_tau"]),
    ({"membership_reading": "x5"}, ValueError, ["membership_reading", "did you mean 'x4'"]),
    ({"thrust_floor": 2.0}, ValueError, ["thrust_floor"]),
    ({"tilt_limit_deg": 95.0}, ValueError, ["tilt_limit_deg", "90"]),
    ({"tilt_limit_deg": 0.0}, ValueError, ["tilt_limit_deg"]),
    ({"render_mode": "rgb"}, ValueError, ["render_mode", "did you mean 'rgb_array'"]),
    ({"render_mode": "ansi"}, ValueError, ["render_mode", "human", "rgb_array"]),
]


@pytest.mark.parametrize(("kwargs", "error", "fragments"), ENV_KWARGS, ids=[repr(k) for k, _, _ in ENV_KWARGS])
def test_bad_env_kwarg_raises_naming_it(kwargs, error, fragments):
    with raises(error, *fragments):
        QuadFLCEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "error", "fragments"), ENV_KWARGS[::4], ids=[repr(k) for k, _, _ in ENV_KWARGS[::4]])
def test_bad_kwarg_raises_the_same_through_gym_make_and_the_vector_env(kwargs, error, fragments):
    if "render_mode" not in kwargs:  # the vector env does not render at all
        with raises(error, *fragments):
            QuadFLCVectorEnv(num_envs=2, **kwargs)
    with raises(error, *fragments):
        gym.make("QuadFLC-v0", **kwargs)


def test_dt_stability_range():
    with pytest.warns(UnstableStepWarning, match="dt"):
        QuadFLCEnv(dt=(DT_STABLE_MAX + DT_REJECT) / 2)
    with pytest.warns(UnstableStepWarning, match="dt"):
        simulate("paper-step", FLCCascade(), dt=(DT_STABLE_MAX + DT_REJECT) / 2, duration=0.5)
    with raises(ValueError, "dt"):
        simulate("paper-step", FLCCascade(), dt=1.5 * DT_REJECT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        QuadFLCEnv(dt=DT_STABLE_MAX)  # the edge of the stable range is silent
        QuadFLCEnv(dt=0.001)


@pytest.mark.parametrize(("kwargs", "fragments"), [({"num_envs": 0}, ["num_envs"]), ({"num_envs": 2, "render_mode": "rgb_array"}, ["render"])])
def test_bad_vector_env_arguments(kwargs, fragments):
    with raises(ValueError, *fragments):
        QuadFLCVectorEnv(**kwargs)


# --- parameters, presets, randomisation -----------------------------------------------------------
@pytest.mark.parametrize(
    ("build", "fragments"),
    [
        (lambda: replace(QuadParams.paper(), mass=-0.4), ["mass"]),
        (lambda: replace(QuadParams.paper(), mass=0.0), ["mass"]),
        (lambda: replace(QuadParams.paper(), motor_tau=-0.05), ["motor_tau"]),
        (lambda: replace(QuadParams.paper(), a3=float("nan")), ["a3", "finite"]),
        (lambda: replace(QuadParams.paper(), a9=float("inf")), ["a9", "finite"]),
        (lambda: replace(QuadParams.paper(), b2=0.0), ["b2"]),
        (lambda: replace(QuadParams.paper(), gravity=-9.81), ["gravity"]),
        (lambda: QuadParams.preset("papr"), ["params", "did you mean 'paper'"]),
        (lambda: PhysicalParams(mass=-1.0), ["mass"]),
        (lambda: PhysicalParams(inertia=(1e-3, 1e-3)), ["inertia"]),
        (lambda: PhysicalParams(inertia=(1e-3, -1e-3, 1e-3)), ["inertia[1]"]),
        (lambda: PhysicalParams(k_fd=(0.0, -1.0, 0.0)), ["k_fd[1]"]),
        (lambda: QuadParams.paper().perturbed(mass_scale=0.0), ["mass_scale"]),
        (lambda: QuadParams.paper().perturbed(mass_scale=-1.0), ["mass_scale"]),
        (lambda: QuadParams.paper().perturbed(drag_scale=-1.0), ["drag_scale"]),
        (lambda: QuadParams.paper().perturbed(friction_scale=float("nan")), ["friction_scale"]),
        (lambda: QuadParams.paper().perturbed(inertia_scale=(1.0, 1.0)), ["inertia_scale"]),
        (lambda: QuadParams.paper().perturbed(inertia_scale=(1.0, -1.0, 1.0)), ["inertia_scale[1]"]),
        (lambda: ParamRandomization(mass_scale=(-1.0, 1.0)), ["mass_scale"]),
        (lambda: ParamRandomization(drag_scale=(2.0, 1.0)), ["drag_scale", "low <= high"]),
        (lambda: TaskDistribution(duration=0.0), ["duration"]),
        (lambda: TaskDistribution(disturbance_probability=1.5), ["disturbance_probability"]),
        (lambda: TaskDistribution(gust_count=(3, 1)), ["gust_count"]),
    ],
)
def test_bad_parameters_raise_naming_the_field(build, fragments):
    with raises(ValueError, *fragments):
        build()


# --- trajectories, disturbances, scenarios -----------------------------------------------------------
@pytest.mark.parametrize(
    ("build", "error", "fragments"),
    [
        (lambda: Setpoint(0.0, float("nan"), 1.0, 0.0), ValueError, ["Setpoint y", "finite"]),
        (lambda: Setpoint(0.0, 0.0, float("inf"), 0.0), ValueError, ["Setpoint z"]),
        (lambda: Helix(radius=-1.0), ValueError, ["Helix radius"]),
        (lambda: Ellipse(period=0.0), ValueError, ["Ellipse period"]),
        (lambda: FigureEight(period=-2.0), ValueError, ["FigureEight period"]),
        (lambda: SineSum(np.zeros((4, 3))), ValueError, ["coefficients", "(4, 11)"]),
        (lambda: RandomSetpoints(x=(2.0, -2.0)), ValueError, ["RandomSetpoints x"]),
        (lambda: Mixture(weights=(1.0, -1.0, 0.0, 0.0)), ValueError, ["Mixture weights"]),
        (lambda: Mixture(families=()), ValueError, ["Mixture families"]),
        (lambda: GaussianPulse(width=0.0), ValueError, ["GaussianPulse width"]),
        (lambda: GaussianPulse(width=-1.0), ValueError, ["GaussianPulse width"]),
        (lambda: GaussianPulse(rows=("x", "yaw")), ValueError, ["GaussianPulse row", "'yaw'", "did you mean 'y'"]),
        (lambda: GaussianPulse(amplitude=(1.0, 2.0), rows=("x",)), ValueError, ["GaussianPulse", "amplitude"]),
        (lambda: GaussianPulse(amplitude=float("nan")), ValueError, ["GaussianPulse", "amplitude"]),
        (lambda: RandomGusts(t_min=5.0, t_max=1.0), ValueError, ["RandomGusts t_max", "t_min"]),
        (lambda: RandomGusts(count=-1), ValueError, ["RandomGusts count"]),
        (lambda: RandomGusts(width=(0.0, 1.0)), ValueError, ["RandomGusts width"]),
        (lambda: RandomGusts(rows=("q",)), ValueError, ["RandomGusts row", "'q'"]),
        (lambda: ConstantWind(start=2.0, end=1.0), ValueError, ["ConstantWind end"]),
        (lambda: Scenario("s", Setpoint(0, 0, 1, 0), np.zeros(11)), ValueError, ["initial_state", "(12,)"]),
        (lambda: Scenario("s", Setpoint(0, 0, 1, 0), duration=-1.0), ValueError, ["duration"]),
        (lambda: Scenario("s", "helix"), TypeError, ["trajectory"]),
        (lambda: Scenario("s", Setpoint(0, 0, 1, 0), disturbance="pulse"), TypeError, ["disturbance"]),
    ],
)
def test_bad_trajectory_disturbance_scenario_arguments(build, error, fragments):
    with raises(error, *fragments):
        build()


# --- controllers ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("build", "error", "fragments"),
    [
        (lambda: FLCCascade(np.ones((6, 2))), ValueError, ["gains", "(6, 3)"]),
        (lambda: FLCCascade(-np.ones((6, 3))), ValueError, ["gain", "> 0"]),
        (lambda: FLCCascade(np.zeros((6, 3))), ValueError, ["gain", "> 0"]),
        (lambda: FLCCascade(np.full((6, 3), np.inf)), ValueError, ["gains", "finite"]),
        (lambda: FLCCascade("papr"), ValueError, ["gain set", "did you mean 'paper'"]),
        (lambda: FLCCascade(reading="x3"), ValueError, ["reading", "did you mean 'x4'"]),
        (lambda: FLCCascade(thrust_floor=1.5), ValueError, ["thrust_floor"]),
        (lambda: FLCCascade(tilt_limit_deg=0.0), ValueError, ["tilt_limit_deg"]),
        (lambda: FLCCascade(mass=-0.4), ValueError, ["mass"]),
        (lambda: FLCGains.from_array(np.full((6, 3), np.nan)), ValueError, ["gain set", "finite"]),
        (lambda: FLCGains.from_array(np.ones((5, 3))), ValueError, ["gain set", "(6, 3)"]),
        (lambda: FLCGains.paper().with_output_scales(np.ones(5)), ValueError, ["scales", "(6,)"]),
        (lambda: FLCGains.paper().with_output_scales(-np.ones(6)), ValueError, ["gain", "> 0"]),
        (lambda: sugeno_pd(0.0, 0.0, reading="x2"), ValueError, ["reading"]),
        (lambda: PIDBandwidths(position=-1.0), ValueError, ["PIDBandwidths position"]),
        (lambda: PIDCascade(tilt_limit_deg=100.0), ValueError, ["tilt_limit_deg"]),
        (lambda: PIDCascade(integral_limit=0.0), ValueError, ["integral_limit"]),
        (lambda: PIDCascade(mass=float("nan")), ValueError, ["mass"]),
        (lambda: simulate("paper-stp", FLCCascade()), ValueError, ["scenario", "did you mean 'paper-step'"]),
        (lambda: simulate("paper-step", object()), TypeError, ["controller"]),
        (lambda: simulate("paper-step", FLCCascade(), dt=0.0), ValueError, ["dt"]),
        (lambda: simulate("paper-step", FLCCascade(), duration=-1.0), ValueError, ["duration"]),
        (lambda: rk4_step(np.zeros(11), np.zeros(4), 0.01, QuadParams.paper()), ValueError, ["state"]),
        (lambda: rk4_step(np.zeros(12), np.zeros(3), 0.01, QuadParams.paper()), ValueError, ["U"]),
        (lambda: rk4_step(np.zeros(12), np.zeros(4), 0.0, QuadParams.paper()), ValueError, ["dt"]),
    ],
)
def test_bad_controller_and_simulation_arguments(build, error, fragments):
    with raises(error, *fragments):
        build()


# --- actions ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("control", "shape"),
    [("gains", (5,)), ("gains", (4,)), ("gains", (7,)), ("gains", (2, 6)), ("gains", (2, 3)), ("gains", ()),
     ("residual", (4,)), ("direct", (6,)), ("direct", (2, 2)), ("direct", (4, 1))],
)
def test_wrong_action_shape_raises(control, shape):
    env = QuadFLCEnv(control=control)
    env.reset(seed=0)
    with raises(ValueError, "action", "shape", str(shape)):
        env.step(np.zeros(shape, dtype=np.float32))


@pytest.mark.parametrize("shape", [(3, 6), (2, 4), (12,), (4, 3), (1, 6), (6,)])
def test_wrong_batch_action_shape_raises(shape):
    venv = QuadFLCVectorEnv(num_envs=2, control="gains")
    venv.reset(seed=0)
    with raises(ValueError, "actions", "shape", str(shape)):
        venv.step(np.zeros(shape))


def test_non_numeric_action_raises_naming_it():
    env = QuadFLCEnv()
    env.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match="action"):
        env.step("up")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_by_default(bad):
    env = QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0)
    action = np.zeros(6)
    action[4] = bad
    with raises(ValueError, "action", "finite", "nonfinite_action"):
        env.step(action)
    # nothing happened: the episode continues from where it was
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert not terminated and info["t"] == pytest.approx(0.01)


@pytest.mark.parametrize("control", ["gains", "residual", "direct"])
def test_non_finite_action_terminates_under_the_option(control):
    env = QuadFLCEnv(scenario="paper-step", control=control, nonfinite_action="terminate")
    env.reset(seed=0)
    n_act = env.action_space.shape[0]
    for _ in range(10):
        env.step(np.zeros(n_act))
    action = np.zeros(n_act)
    action[0] = np.nan
    obs, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated
    assert info["termination_reason"] == "non_finite_action"
    assert np.all(np.isfinite(obs)) and math.isfinite(reward)
    assert all(math.isfinite(v) for v in info["episode_metrics"].values())
    # the documented termination cost: the position error at its limit for the remaining time,
    # from the start of this step (the env did not move in it)
    assert reward == pytest.approx(-(5.0**2) * (20.0 - info["t"] + 0.01), rel=1e-12)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(n_act))


@pytest.mark.parametrize("control", ["gains", "residual", "direct"])
def test_out_of_range_finite_actions_are_clipped(control):
    n_act = 4 if control == "direct" else 6
    rng = np.random.default_rng(0)
    wild = QuadFLCEnv(scenario="paper-helix", control=control)
    tame = QuadFLCEnv(scenario="paper-helix", control=control)
    wild.reset(seed=0)
    tame.reset(seed=0)
    for k in range(100):
        action = rng.normal(0.0, 0.3, n_act) * (1e6 if k % 10 == 0 else 3.0)
        action[k % n_act] = [1e300, -1e300, 2.0, -1.5][k % 4]
        given = action.copy()
        out_wild = wild.step(action)
        assert action.tobytes() == given.tobytes(), k  # the env reads the caller's array, never writes it
        out_tame = tame.step(np.clip(action, -1.0, 1.0))
        assert out_wild[0].tobytes() == out_tame[0].tobytes(), k
        assert out_wild[1:] == out_tame[1:], k
        if out_wild[2] or out_wild[3]:
            break


@pytest.mark.parametrize("num_envs", [3, 300])  # the serial and the parallel kernel
def test_vector_env_clips_actions_without_writing_the_callers_array(num_envs):
    rng = np.random.default_rng(1)
    wild = QuadFLCVectorEnv(num_envs=num_envs, scenario="paper-helix")
    tame = QuadFLCVectorEnv(num_envs=num_envs, scenario="paper-helix")
    wild.reset(seed=0)
    tame.reset(seed=0)
    for k in range(5):
        actions = rng.normal(0.0, 3.0, (num_envs, 6))
        actions[:, k] = 1e300
        given = actions.copy()
        if k % 2:  # a read-only array is accepted too
            actions.flags.writeable = False
        out_wild = wild.step(actions)
        assert actions.tobytes() == given.tobytes(), k
        out_tame = tame.step(np.clip(given, -1.0, 1.0))
        for a, b in zip(out_wild[:4], out_tame[:4]):
            assert a.tobytes() == b.tobytes(), k


def test_step_before_reset_raises():
    with raises(RuntimeError, "reset"):
        QuadFLCEnv().step(np.zeros(6))
    with raises(RuntimeError, "reset"):
        QuadFLCVectorEnv(num_envs=2).step(np.zeros((2, 6)))


@pytest.mark.parametrize(
    ("options", "error", "fragments"),
    [
        ({"scenrio": "paper-step"}, ValueError, ["scenrio"]),
        ({"initial_state": [0.0] * 11}, ValueError, ["initial_state", "12"]),
        ({"initial_state": [0.0] * 11 + [float("nan")]}, ValueError, ["initial_state", "finite"]),
        ({"scenario": "paper-stp"}, ValueError, ["scenario", "did you mean 'paper-step'"]),
        ({"params": "papr"}, ValueError, ["params", "did you mean 'paper'"]),
    ],
)
def test_bad_reset_options(options, error, fragments):
    with raises(error, *fragments):
        QuadFLCEnv().reset(seed=0, options=options)
    with raises(error, *fragments):
        QuadFLCVectorEnv(num_envs=2).reset(seed=0, options=options)


def test_bad_vector_seeds():
    with raises(ValueError, "seed", "2"):
        QuadFLCVectorEnv(num_envs=2).reset(seed=[1, 2, 3])


# --- regressions of issue 16 (each failed before the validation layer) ------------------------------
def test_nan_decimation_names_the_argument():
    # was: "cannot convert float NaN to integer"
    with raises(TypeError, "decimation", "integer", "nan"):
        QuadFLCEnv(decimation=float("nan"))
    with raises(TypeError, "num_envs", "integer"):
        QuadFLCVectorEnv(num_envs=float("nan"))


@pytest.mark.parametrize(
    ("build", "error", "fragments"),
    [
        # each raised an error that did not name the argument (a comparison, a conversion, a reshape)
        (lambda: ConstantWind(end="later"), TypeError, ["ConstantWind end"]),
        (lambda: Helix(climb_rate="fast"), TypeError, ["Helix climb_rate"]),
        (lambda: Ellipse(psi=None), TypeError, ["Ellipse psi"]),
        (lambda: RandomGusts(width=1.0), TypeError, ["RandomGusts width"]),
        (lambda: RandomSetpoints(x=(0.0, "2")), TypeError, ["RandomSetpoints x"]),
        (lambda: TaskDistribution(gust_count=5), TypeError, ["TaskDistribution gust_count"]),
        (lambda: QuadParams.paper().perturbed(mass_scale="2"), TypeError, ["mass_scale"]),
        (lambda: simulate("paper-step", FLCCascade(), metrics_from="start"), TypeError, ["metrics_from"]),
    ],
)
def test_errors_that_did_not_name_the_argument(build, error, fragments):
    with raises(error, *fragments):
        build()


def test_tiny_dt_is_refused_at_construction():
    # dt=1e-300 used to fail deep inside numba (a TypingError at reset: the step count overflowed)
    with raises(ValueError, "dt", ">= 1e-06 s"):
        QuadFLCEnv(dt=1e-300)
    with raises(ValueError, "dt", ">= 1e-06 s"):
        simulate("paper-step", FLCCascade(), dt=1e-300)


def test_a_dt_duration_pair_asking_absurd_work_is_refused():
    # dt=1e-6 on the 60 s ellipse asked 60 million steps (about 30 GB of flight log)
    with raises(ValueError, "duration", "60 s", "1e-06", "10,000,000 steps"):
        simulate("paper-ellipse", FLCCascade(), dt=1e-6)
    with raises(ValueError, "duration", "60 s", "10,000,000 steps"):
        QuadFLCEnv(scenario="paper-ellipse", dt=1e-6)


@pytest.mark.parametrize(
    ("build", "fragments"),
    [
        # each gave NaN or inf results downstream
        (lambda: replace(QuadParams.paper(), mass=1e308), ["mass", "<= 10000"]),
        (lambda: GaussianPulse(width=5e-324), ["GaussianPulse width", ">= 1e-06"]),
        (lambda: QuadFLCEnv(base_gains=np.full((6, 3), 1e308)), ["base_gains", "<= 1e+06"]),
        (lambda: QuadFLCEnv(reward_weights={"position": 1e308}), ["reward_weights.position", "<= 1e+06"]),
        (lambda: QuadFLCEnv(max_position_error=1e300), ["max_position_error", "<= 100 m"]),
        (lambda: GaussianPulse(amplitude=1e308), ["GaussianPulse amplitude"]),
        (lambda: SineSum(np.full((4, 11), 1e200)), ["coefficients"]),
        (lambda: QuadFLCEnv(scenario=Scenario("s", Setpoint(0, 0, 1, 0), disturbance=DrawnGusts(np.array([[0.0, -np.inf, np.inf, 1.0, 5e-324] + [1.0] * 6])))),
         ["DrawnGusts table", "widths"]),
    ],
)
def test_values_that_overflowed_downstream_are_refused(build, fragments):
    with raises(ValueError, *fragments):
        build()


def test_the_heaviest_allowed_vehicle_flies_finite():
    env = QuadFLCEnv(scenario="paper-step", params=replace(QuadParams.paper(), mass=1e4))
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))
    for _ in range(50):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(6))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)


@pytest.mark.parametrize(
    "action",
    [np.zeros(6, dtype=complex), np.full(6, np.datetime64("2020-01-01")), np.full(6, "0.5"), ["0"] * 6, np.zeros(6, dtype=bool),
     np.full(6, None)],
    ids=["complex", "datetime64", "strings", "string list", "bools", "objects"],
)
def test_actions_that_are_not_real_numbers_are_refused(action):
    # complex, datetime64 and string actions used to be converted and flown
    env = QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0)
    with raises(TypeError, "action", "real numbers"):
        env.step(action)
    venv = QuadFLCVectorEnv(num_envs=2, scenario="paper-step")
    venv.reset(seed=0)
    with raises(TypeError, "actions", "real numbers"):
        venv.step(np.stack([action, action]) if isinstance(action, np.ndarray) else [action, action])


class _ComplexTrajectory:
    def reference(self, t):
        return np.zeros(np.shape(t) + (4,)) + 1j

    def reference_rate(self, t):
        return np.zeros(np.shape(t) + (4,))


@pytest.mark.parametrize(
    ("build", "fragments"),
    [
        # complex initial states and trajectories used to lose their imaginary part silently
        (lambda: Scenario("s", Setpoint(0, 0, 1, 0), np.zeros(12, dtype=complex)), ["initial_state", "complex"]),
        (lambda: QuadFLCEnv().reset(seed=0, options={"initial_state": np.zeros(12, dtype=complex)}), ["initial_state", "complex"]),
        (lambda: SineSum(np.zeros((4, 11), dtype=complex)), ["coefficients", "complex"]),
        (lambda: Scenario("s", _ComplexTrajectory()), ["trajectory", "reference(t)", "complex"]),
        (lambda: QuadFLCEnv(base_gains=np.ones((6, 3), dtype=complex)), ["base_gains", "complex"]),
    ],
)
def test_complex_states_and_trajectories_are_refused(build, fragments):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (not a ComplexWarning: an error)
        with raises(TypeError, *fragments):
            build()


class _TermsOfKind(Disturbance):
    def __init__(self, kind: float) -> None:
        self.kind = kind

    def terms(self):
        return np.array([[self.kind, -np.inf, np.inf, 1.0, 1.0] + [1.0] * 6])


@pytest.mark.parametrize("kind", [2.0, 7.0, -2.0, 0.5])
def test_unknown_disturbance_kind_codes_are_refused(kind):
    # the compiled core silently skipped terms of an unknown kind
    with raises(ValueError, "disturbance", "term kinds", str(kind)):
        QuadFLCEnv(disturbance=_TermsOfKind(kind))
    with raises(ValueError, "disturbance", "term kinds"):
        Scenario("s", Setpoint(0, 0, 1, 0), disturbance=_TermsOfKind(kind))


def test_non_integer_gust_counts_are_refused_by_both_envs():
    # the single env (Python sampler) and the vector env (compiled sampler) disagreed on them
    for count in [(0.5, 2.5), (1, 2.5), (0.5, 2)]:
        with raises(TypeError, "TaskDistribution gust_count", "integer"):
            TaskDistribution(gust_count=count)
    assert TaskDistribution(gust_count=(1.0, 2.0)).gust_count == (1, 2)


def test_sb3_adapter_refuses_to_step_before_reset():
    from quad_env.envs.sb3 import QuadFLCSB3VecEnv

    venv = QuadFLCSB3VecEnv(num_envs=2)
    with raises(RuntimeError, "step_async", "reset"):
        venv.step(np.zeros((2, 6)))
    venv.reset()
    with raises(RuntimeError, "step_async"):
        venv.step_wait()
    with raises(ValueError, "actions", "shape", "(2, 6)"):
        venv.step_async(np.zeros(6))
    with raises(TypeError, "actions", "real numbers"):
        venv.step_async(np.zeros((2, 6), dtype=complex))
    with raises(ValueError, "actions", "finite"):
        venv.step_async(np.full((2, 6), np.nan))


def test_a_reset_that_failed_on_bad_options_does_not_poison_later_resets():
    from quad_env.envs.sb3 import QuadFLCSB3VecEnv

    venv, fresh = QuadFLCSB3VecEnv(num_envs=2), QuadFLCSB3VecEnv(num_envs=2)
    with raises(ValueError, "options['initial_state']"):
        venv.set_options({"initial_state": [0.0] * 11})
    venv.seed(1)
    fresh.seed(1)
    np.testing.assert_array_equal(venv.reset(), fresh.reset())


class FailsAfterTheFirstReference:
    """A user trajectory that is fine at construction (t = 0) and raises at the env's first reset
    (it is asked for the references of the first env step)."""

    def reference(self, t):
        if np.size(t) > 1:
            raise ValueError("trajectory: no references after t = 0")
        return np.zeros(np.shape(t) + (4,))

    def reference_rate(self, t):
        return np.zeros(np.shape(t) + (4,))


def test_a_reset_that_fails_leaves_the_env_as_it_was():
    # nothing of the failing reset is kept (not the trajectory without its references)
    env, fresh = QuadFLCEnv(scenario="paper-step"), QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0)
    env.step(np.full(6, 0.5))
    state, batch = env.state, env._batch
    with raises(ValueError, "trajectory"):
        env.reset(seed=0, options={"scenario": Scenario("late", FailsAfterTheFirstReference())})
    np.testing.assert_array_equal(env.state, state)
    assert batch.custom[0] is None and not batch.is_custom[0] and batch.scenarios[0].name == "paper-step"
    np.testing.assert_array_equal(env.reset(seed=0)[0], fresh.reset(seed=0)[0])
    np.testing.assert_array_equal(env.step(np.full(6, 0.5))[0], fresh.step(np.full(6, 0.5))[0])
