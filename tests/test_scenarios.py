"""The paper's four scenarios flown through quad_env.simulate, the FlightLog and its metrics.

The paper's claims are qualitative (docs/fidelity.md section 5); the bounds below are the project's
quantitative reading of them with the paper gains and the paper preset.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from baselines.fuzzy import FLCCascade
from baselines.pid import PIDCascade
from quad_env import FlightLog, QuadParams, Scenario, compute_metrics, get_scenario, simulate
from quad_env.core import default_u_scale
from quad_env.trajectory import Setpoint

SCENARIOS = ("paper-step", "paper-helix", "paper-ellipse", "paper-ellipse-disturbed")
_CACHE: dict[tuple, FlightLog] = {}


def flight(scenario: str, controller: str = "flc", params: str = "paper") -> FlightLog:
    """Each (scenario, controller, params) is flown once per session."""
    key = (scenario, controller, params)
    if key not in _CACHE:
        ctrl = FLCCascade() if controller == "flc" else PIDCascade()
        _CACHE[key] = simulate(scenario, ctrl, params=params)
    return _CACHE[key]


def position_error(log: FlightLog) -> np.ndarray:
    return np.linalg.norm(log.errors[:, :3], axis=1)


# --- the four paper scenarios with the paper gains -------------------------------------------
@pytest.mark.parametrize("params", ["paper", "consistent"])
def test_step_reaches_the_setpoint(params):
    log = flight("paper-step", params=params)
    assert not log.diverged
    assert log.t[-1] == pytest.approx(20.0)
    e = log.errors[-1]
    assert np.all(np.abs(e[:3]) < 0.02), e
    assert abs(e[3]) < math.radians(1.0), e
    assert np.all(np.abs(np.degrees(log.state[-1, [0, 2]])) < 0.5)
    assert log.state[-1, 4] == pytest.approx(math.radians(160), abs=math.radians(1))  # psi 160 deg, not -200
    # it is the flight that got there: it started 3.5 m away
    assert position_error(log)[0] > 3.0


@pytest.mark.parametrize("params", ["paper", "consistent"])
def test_helix_tracks_after_5_s(params):
    log = flight("paper-helix", params=params)
    assert not log.diverged
    err = position_error(log)
    assert np.all(err[log.t >= 5.0] < 0.10), err[log.t >= 5.0].max()
    assert log.state[-1, 10] == pytest.approx(20.0, abs=0.1)  # z_d = t


@pytest.mark.parametrize("params", ["paper", "consistent"])
def test_ellipse_rmse(params):
    log = flight("paper-ellipse", params=params)
    assert not log.diverged
    sel = (log.t >= 10.0) & (log.t <= 60.0)
    rmse = np.sqrt(np.mean(position_error(log)[sel] ** 2))
    assert rmse < 0.03, rmse
    # starts from the caption's initial state
    np.testing.assert_allclose(log.state[0], [math.radians(5), 0, math.radians(7), 0, 0, 0, 0.5, 0.2, 1, 0, 2, 0])


@pytest.mark.parametrize("params", ["paper", "consistent"])
def test_disturbed_ellipse_is_pushed_off_and_recovers(params):
    log = flight("paper-ellipse-disturbed", params=params)
    calm = flight("paper-ellipse", params=params)
    assert not log.diverged
    err, calm_err = position_error(log), position_error(calm)
    window = (log.t >= 28.0) & (log.t <= 40.0)
    assert err[window].max() > 0.2
    assert err[window].max() > 5 * calm_err[window].max()
    assert np.all(err[log.t >= 42.0] < 0.04), err[log.t >= 42.0].max()
    # before the pulse the two flights are the same (the pulse is ~1e-90 at t = 10 s)
    before = log.t <= 15.0
    np.testing.assert_allclose(log.state[before], calm.state[before], rtol=0, atol=1e-9)
    assert log.disturbance_window == pytest.approx((27.0, 33.0))
    np.testing.assert_allclose(log.disturbance[3000], np.ones(6))  # t = 30 s


# --- the log and its metrics -----------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_flight_log_shapes_and_metric_keys(name):
    log = flight(name)
    T = int(round(get_scenario(name).duration / 0.01))
    assert log.t.shape == (T + 1,)
    np.testing.assert_allclose(log.t, np.arange(T + 1) * 0.01)
    assert log.state.shape == (T + 1, 12)
    assert log.reference.shape == (T + 1, 4)
    assert log.reference_rate.shape == (T + 1, 4)
    assert log.U.shape == (T, 4)
    assert log.U_applied.shape == (T + 1, 4)
    assert log.desired_angles.shape == (T, 2)
    assert log.disturbance.shape == (T + 1, 6)
    assert np.all(np.isfinite(log.state)) and np.all(np.isfinite(log.U))
    m = log.metrics
    for axis in ("x", "y", "z", "psi"):
        for kind in ("rmse", "ise", "iae", "itae"):
            assert math.isfinite(m[f"{kind}_{axis}"]), (kind, axis)
    for key in ("max_tilt_deg", "effort", "rmse_position", "ise_position"):
        assert math.isfinite(m[key]) and m[key] >= 0, key
    assert m["diverged"] is False
    has_step_metrics = any(k.startswith("settling_time_") for k in m)
    assert has_step_metrics == (name == "paper-step")
    if name == "paper-step":
        for axis in ("x", "y", "z", "psi"):
            assert 0.0 < m[f"settling_time_{axis}"] < 20.0
            assert m[f"overshoot_{axis}"] >= 0.0
    # the metric of the log is the metric recomputed from it
    again = compute_metrics(log, setpoint=name == "paper-step")
    for key in ("ise_x", "rmse_psi", "itae_z", "effort"):
        assert again[key] == m[key]


def test_reference_is_the_paper_trajectory():
    log = flight("paper-helix")
    t = log.t
    np.testing.assert_allclose(log.reference[:, 0], 0.2 * np.sin((t + np.pi) / 2), atol=1e-12)
    np.testing.assert_allclose(log.reference[:, 1], 0.2 * np.sin((t + np.pi) / 2 + 1), atol=1e-12)
    np.testing.assert_allclose(log.reference[:, 2], t, atol=1e-12)
    np.testing.assert_allclose(log.reference[:, 3], math.radians(60), atol=1e-15)
    np.testing.assert_allclose(log.reference_rate[:, 0], 0.1 * np.cos((t + np.pi) / 2), atol=1e-12)
    ell = flight("paper-ellipse")
    w = math.pi / 30
    np.testing.assert_allclose(ell.reference[:, 1], -3 * np.sin(w * ell.t + np.pi), atol=1e-12)
    np.testing.assert_allclose(ell.reference[:, 2], 5 - 3 * np.sin(w * ell.t + np.pi / 2), atol=1e-12)


def _hand_made_log() -> FlightLog:
    """T = 10 samples of dt = 0.1 with known errors on x and psi."""
    dt, T = 0.1, 10
    t = np.arange(T + 1) * dt
    e_x = np.array([1.0, 0.5, 0.2, -0.1, 0.05, 0.01, -0.01, 0.0, 0.0, 0.0, 0.0])
    state = np.zeros((T + 1, 12))
    state[:, 6] = 1.0 - e_x  # x, reference 1
    state[:, 4] = -math.pi + 0.1  # psi, reference pi - 0.1: the error wraps to -0.2
    state[4, 0] = 0.1  # one tilted sample: 0.1 rad of roll
    reference = np.tile([1.0, 0.0, 0.0, math.pi - 0.1], (T + 1, 1))
    U = np.tile([3.924, 0.4, 0.0, 0.0], (T, 1))  # hover thrust, U2 = 0.4 N m
    return FlightLog(scenario="hand-made", controller="none", dt=dt, t=t, state=state, reference=reference,
                     reference_rate=np.zeros((T + 1, 4)), U=U, U_applied=np.vstack([U, U[-1:]]),
                     desired_angles=np.zeros((T, 2)), disturbance=np.zeros((T + 1, 6)), diverged_at=None,
                     disturbance_window=None, hover_thrust=3.924)  # fmt: skip


def test_metrics_on_known_errors():
    log = _hand_made_log()
    e_x = 1.0 - log.state[:, 6]
    np.testing.assert_allclose(log.errors[:, 3], -0.2, atol=1e-12)  # wrapped
    m = compute_metrics(log)
    dt, k = 0.1, slice(1, None)  # samples 1..T (t_0 is not scored)
    assert m["ise_x"] == pytest.approx(np.sum(e_x[k] ** 2) * dt, rel=1e-12)
    assert m["ise_x"] == pytest.approx(0.3027 * dt, rel=1e-12)
    assert m["iae_x"] == pytest.approx(0.87 * dt, rel=1e-12)
    assert m["itae_x"] == pytest.approx(np.sum(log.t[k] * np.abs(e_x[k])) * dt, rel=1e-12)
    assert m["rmse_x"] == pytest.approx(math.sqrt(0.3027 / 10), rel=1e-12)
    assert m["ise_psi"] == pytest.approx(10 * 0.04 * dt, rel=1e-9)
    assert m["rmse_psi"] == pytest.approx(0.2, rel=1e-9)
    assert m["ise_y"] == 0.0 and m["rmse_z"] == 0.0
    assert m["ise_position"] == pytest.approx(m["ise_x"], rel=1e-12)
    assert m["max_position_error"] == pytest.approx(0.5)
    assert m["max_tilt_deg"] == pytest.approx(math.degrees(0.1), rel=1e-12)
    # effort: (U2 / u_scale_2)^2 summed over the T commands, times dt; u_scale = (12, 4, 4, 6)
    np.testing.assert_allclose(default_u_scale(), [12.0, 4.0, 4.0, 6.0])
    assert m["effort"] == pytest.approx(10 * (0.4 / 4.0) ** 2 * dt, rel=1e-12)
    # set-point metrics (the reference is constant): the last sample outside the 2 cm band is
    # index 4 (e = 0.05), so x settles at t_5; the worst overshoot is e = -0.1, 10 % of the 1 m step
    assert m["settling_time_x"] == pytest.approx(0.5)
    assert m["overshoot_x"] == pytest.approx(10.0)
    assert m["settling_time_y"] == 0.0  # never outside its band
    assert m["diverged"] is False


def test_metrics_window():
    log = _hand_made_log()
    m = compute_metrics(log, t_start=0.25)  # samples t > 0.25: indices 3..10
    e_x = 1.0 - log.state[3:, 6]
    assert m["ise_x"] == pytest.approx(np.sum(e_x**2) * 0.1, rel=1e-12)
    assert m["rmse_x"] == pytest.approx(math.sqrt(np.mean(e_x**2)), rel=1e-12)
    windowed = simulate("paper-step", FLCCascade(), duration=5.0, metrics_from=2.0)
    full = simulate("paper-step", FLCCascade(), duration=5.0)
    assert windowed.metrics["ise_z"] < full.metrics["ise_z"]


# --- other controllers -----------------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_pid_baseline_flies_every_scenario(name):
    log = flight(name, controller="pid")
    assert not log.diverged
    assert log.metrics["diverged"] is False
    assert np.all(np.isfinite(log.state))
    assert log.metrics["max_tilt_deg"] < 50.0  # its desired tilt is limited to 45 deg
    assert position_error(log)[-1] < 0.5


class HoverController:
    """U = (m g, 0, 0, 0) whatever happens; records what simulate passes it."""

    def __init__(self, params: QuadParams) -> None:
        self.u = np.array([params.hover_thrust, 0.0, 0.0, 0.0])
        self.calls: list[tuple[float, tuple, tuple]] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def control(self, t, state, reference):
        self.calls.append((t, np.shape(state), np.shape(reference)))
        return self.u


@pytest.mark.parametrize("params", ["paper", "consistent"])
def test_python_controller_holds_hover(params):
    qp = QuadParams.preset(params)
    ctrl = HoverController(qp)
    log = simulate(Scenario("hover", Setpoint(0.0, 0.0, 0.0, 0.0), duration=2.0), ctrl, params=qp)
    assert ctrl.resets == 1
    assert len(ctrl.calls) == 200
    assert [c[0] for c in ctrl.calls] == pytest.approx(list(np.arange(200) * 0.01))
    assert all(c[1] == (12,) and c[2] == (8,) for c in ctrl.calls)
    assert np.max(np.abs(log.state)) < 1e-12
    np.testing.assert_array_equal(log.U, np.tile(ctrl.u, (200, 1)))
    assert log.controller == "HoverController"
    assert log.metrics["effort"] == pytest.approx(0.0, abs=1e-20)


class Replay:
    """Replays a recorded command sequence, open loop."""

    name = "replay"

    def __init__(self, commands: np.ndarray, dt: float) -> None:
        self.commands, self.dt = commands, dt

    def control(self, t, state, reference):
        return self.commands[int(round(t / self.dt))]


def test_python_path_flies_the_same_plant_as_the_compiled_path():
    """The compiled FLC flight's commands, replayed through the Python loop, give the same states:
    both paths integrate the same plant (lag, disturbance, time convention)."""
    qp = QuadParams.consistent()
    compiled = simulate("paper-ellipse-disturbed", FLCCascade(), params=qp, duration=35.0)
    replay = simulate("paper-ellipse-disturbed", Replay(compiled.U, 0.01), params=qp, duration=35.0)
    assert replay.controller == "replay"
    np.testing.assert_array_equal(replay.U, compiled.U)
    np.testing.assert_allclose(replay.U_applied, compiled.U_applied, rtol=0, atol=1e-12)
    np.testing.assert_allclose(replay.state, compiled.state, rtol=0, atol=1e-9)
    assert np.max(np.abs(compiled.disturbance[:, 3])) > 0.9  # the pulse was flown


def test_python_controller_divergence_is_reported():
    class Falling:
        def control(self, t, state, reference):
            return np.zeros(4)

    log = simulate(Scenario("drop", Setpoint(0.0, 0.0, 0.0, 0.0), duration=10.0), Falling())
    # free fall leaves the 50 m position-error limit at about sqrt(2 * 50 / g) = 3.2 s
    assert log.diverged and 3.0 < log.diverged_at < 3.5
    assert log.metrics["diverged"] is True
    k = int(round(log.diverged_at / 0.01))
    assert np.all(np.isnan(log.state[k:])) and np.all(np.isfinite(log.state[:k]))


def test_controller_without_interface_raises():
    with pytest.raises(TypeError, match="control"):
        simulate("paper-step", object())


# --- options ---------------------------------------------------------------------------------
def test_unknown_scenario_suggests_the_close_one():
    with pytest.raises(ValueError, match="paper-step"):
        get_scenario("paper-stp")
    with pytest.raises(ValueError, match="paper-step"):
        simulate("paper-stp", FLCCascade())


def test_ideal_actuators_apply_the_command():
    qp = replace(QuadParams.paper(), motor_tau=0.0)
    log = simulate("paper-step", FLCCascade(), params=qp)
    assert not log.diverged
    np.testing.assert_array_equal(log.U_applied[1:], log.U)
    assert np.all(np.abs(log.errors[-1, :3]) < 0.02)
    lagged = flight("paper-step")
    assert np.max(np.abs(lagged.U_applied[1:] - lagged.U)) > 1e-3  # with tau = 0.05 s they differ
    assert lagged.U_applied[0, 0] == pytest.approx(QuadParams.paper().hover_thrust)


def test_x4_reading_flies():
    log = simulate("paper-step", FLCCascade(reading="x4"))
    assert log.state.shape == (2001, 12)
    assert log.controller == "flc"
    # a different law: the flight is not the default reading's
    assert np.max(np.abs(log.state[:500] - flight("paper-step").state[:500])) > 1e-3


def test_simulate_argument_checks():
    with pytest.raises(ValueError, match="dt"):
        simulate("paper-step", FLCCascade(), dt=0.5)
    with pytest.raises(ValueError, match="duration"):
        simulate("paper-step", FLCCascade(), duration=-1.0)
    with pytest.raises(ValueError, match="params"):
        simulate("paper-step", FLCCascade(), params="papr")
    log = simulate("paper-step", FLCCascade(), dt=0.005, duration=1.0)
    assert log.t.shape == (201,) and log.U.shape == (200, 4)


def test_separate_disturbances_are_separate_spans_in_the_figures():
    # two gusts, at 0.5 s and 10 s: two spans, the first from t = 0 (not "-1-11 s", their hull from before the flight)
    from quad_env import Scenario
    from quad_env.disturbance import GaussianPulse
    from quad_env.envs.recording import FlightRecorder
    from quad_env.envs.vector import QuadFLCVectorEnv
    from quad_env.plotting import _metrics_text, disturbance_label, disturbance_spans
    from quad_env.trajectory import Setpoint

    gusts = GaussianPulse(0.3, center=0.5, width=0.5, rows=("x",)) + GaussianPulse(0.3, center=10.0, width=0.3, rows=("y",))
    assert gusts.active_windows() == [(-1.0, 2.0), pytest.approx((9.1, 10.9))]
    assert gusts.active_window() == (-1.0, pytest.approx(10.9))
    point = np.zeros(12)
    point[10] = 1.0
    scenario = Scenario("two gusts", Setpoint(0.0, 0.0, 1.0, 0.0), point, gusts, duration=20.0)
    log = simulate(scenario, FLCCascade())
    assert disturbance_spans(log) == [(0.0, 2.0), pytest.approx((9.1, 10.9))]
    assert disturbance_label(log) == "0-2, 9.1-10.9 s" and "disturbance  0-2, 9.1-10.9 s" in _metrics_text(log)
    # the env's recorded flights carry the same spans
    venv = FlightRecorder(QuadFLCVectorEnv(num_envs=1, scenario=scenario), controller="flc")
    venv.reset(seed=0)
    while not venv.flights:
        venv.step(np.zeros((1, 6)))
    assert venv.flights[0].disturbance_windows == log.disturbance_windows
    many = sum((GaussianPulse(0.1, center=c, width=0.1) for c in (1.0, 3.0, 5.0, 7.0, 9.0)), GaussianPulse(0.1, center=11.0, width=0.1))
    log = simulate(Scenario("many", Setpoint(0.0, 0.0, 1.0, 0.0), point, many, duration=12.0), FLCCascade())
    assert disturbance_label(log) == "0.7-1.3, 2.7-3.3, 4.7-5.3 s (+3 more)"
