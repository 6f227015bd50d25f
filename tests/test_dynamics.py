"""The model of Eq. 13, the rotor lag of Eq. 8 and the RK4 integrator: physical invariants.

Every test here would fail on a plausible modelling slip (a sign, a row mix-up, a missing
drag term, a wrong coefficient, an integrator of the wrong order).
"""

from __future__ import annotations

import math
from dataclasses import replace
from decimal import Decimal

import numpy as np
import pytest

from quad_env.disturbance import ConstantWind, GaussianPulse, NoDisturbance, RandomGusts
from quad_env.dynamics import LAG_STATE_SIZE, STATE_NAMES, STATE_SIZE, derivative, rk4_step
from quad_env.params import PhysicalParams, QuadParams

PRESETS = {"paper": QuadParams.paper, "consistent": QuadParams.consistent}
IDX = {name: i for i, name in enumerate(STATE_NAMES)}


@pytest.fixture(params=sorted(PRESETS))
def params(request) -> QuadParams:
    return PRESETS[request.param]()


def hover_u(p: QuadParams) -> np.ndarray:
    return np.array([p.mass * p.gravity, 0.0, 0.0, 0.0])


def fly(x: np.ndarray, U: np.ndarray, dt: float, n: int, p: QuadParams, disturbance=None) -> np.ndarray:
    """n RK4 steps from x under a constant U; returns the states (n + 1, len(x))."""
    out = [np.array(x, dtype=np.float64)]
    for k in range(n):
        out.append(rk4_step(out[-1], U, dt, p, t=k * dt, disturbance=disturbance))
    return np.array(out)


# --- equilibria and simple motions -----------------------------------------------------------
def test_hover_is_an_equilibrium(params):
    xs = fly(np.zeros(STATE_SIZE), hover_u(params), 0.01, 1000, params)
    assert np.max(np.abs(xs)) < 1e-12


def test_hover_is_an_equilibrium_with_rotor_lag(params):
    x0 = np.zeros(LAG_STATE_SIZE)
    x0[12:] = hover_u(params)
    xs = fly(x0, hover_u(params), 0.01, 1000, params)
    assert np.max(np.abs(xs[:, :12])) < 1e-12
    np.testing.assert_allclose(xs[:, 12:], np.tile(hover_u(params), (len(xs), 1)), rtol=0, atol=1e-12)


def test_hover_derivative_is_zero(params):
    np.testing.assert_allclose(derivative(np.zeros(12), hover_u(params), params), 0.0, atol=1e-14)


@pytest.mark.parametrize("dz0", [0.0, 2.0])
def test_free_fall_with_vertical_drag(params, dz0):
    """U = 0: z'' = a11 dz - g, so dz = dz0 e^{a t} + (g/a)(1 - e^{a t}) with a = a11."""
    a, g = params.a11, params.gravity
    x0 = np.zeros(STATE_SIZE)
    x0[IDX["dz"]] = dz0
    dt, n = 0.01, 1000
    xs = fly(x0, np.zeros(4), dt, n, params)
    t = np.arange(n + 1) * dt
    ea = np.exp(a * t)
    dz = dz0 * ea + (g / a) * (1.0 - ea)
    z = dz0 * (ea - 1.0) / a + (g / a) * (t - (ea - 1.0) / a)
    np.testing.assert_allclose(xs[:, IDX["dz"]], dz, rtol=0, atol=1e-10)
    np.testing.assert_allclose(xs[:, IDX["z"]], z, rtol=0, atol=1e-9)
    # the drag term is visible: without it z(10 s) would be g t^2 / 2 lower by ~0.6 m
    assert abs(xs[-1, IDX["z"]] - (dz0 * 10.0 - 0.5 * g * 100.0)) > 0.1
    others = [i for i in range(12) if i not in (IDX["z"], IDX["dz"])]
    assert np.all(xs[:, others] == 0.0)


def test_horizontal_velocity_decays_with_drag(params):
    """U = 0 and no tilt: dx' = a9 dx, dy' = a10 dy."""
    x0 = np.zeros(STATE_SIZE)
    x0[IDX["dx"]], x0[IDX["dy"]] = 1.5, -0.7
    xs = fly(x0, np.zeros(4), 0.01, 500, params)
    t = np.arange(501) * 0.01
    np.testing.assert_allclose(xs[:, IDX["dx"]], 1.5 * np.exp(params.a9 * t), rtol=1e-12)
    np.testing.assert_allclose(xs[:, IDX["dy"]], -0.7 * np.exp(params.a10 * t), rtol=1e-12)
    np.testing.assert_allclose(xs[:, IDX["x"]], 1.5 * np.expm1(params.a9 * t) / params.a9, rtol=1e-10)


def test_yaw_torque_spins_only_yaw(params):
    """U = (m g, 0, 0, U4) from rest: psi'' = a8 dpsi^2 + b3 U4, nothing else moves.

    With k = -a8 > 0 and c = b3 U4: dpsi = sqrt(c/k) tanh(sqrt(c k) t), psi = ln cosh(sqrt(c k) t) / k.
    """
    u4 = 0.01
    U = hover_u(params)
    U[3] = u4
    dt, n = 0.01, 300
    xs = fly(np.zeros(STATE_SIZE), U, dt, n, params)
    t = np.arange(n + 1) * dt
    c, k = params.b3 * u4, -params.a8
    np.testing.assert_allclose(xs[:, IDX["dpsi"]], math.sqrt(c / k) * np.tanh(math.sqrt(c * k) * t), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(xs[:, IDX["psi"]], np.log(np.cosh(math.sqrt(c * k) * t)) / k, rtol=1e-9, atol=1e-12)
    assert xs[-1, IDX["psi"]] > 1.0  # it really spun
    for name in ("phi", "dphi", "theta", "dtheta", "x", "dx", "y", "dy"):
        assert np.all(xs[:, IDX[name]] == 0.0), name
    assert np.max(np.abs(xs[:, [IDX["z"], IDX["dz"]]])) < 1e-12


@pytest.mark.parametrize("axis_rate, column, coefficient", [("dphi", 1, "b1"), ("dtheta", 2, "b2"), ("dpsi", 3, "b3")])
def test_torque_gives_angular_acceleration_at_rest(params, axis_rate, column, coefficient):
    U = hover_u(params)
    U[column] = 0.03
    xdot = derivative(np.zeros(12), U, params)
    expected = np.zeros(12)
    expected[IDX[axis_rate]] = getattr(params, coefficient) * 0.03
    np.testing.assert_allclose(xdot, expected, rtol=1e-14, atol=1e-14)


def test_gyroscopic_and_coupling_terms(params):
    """The phi row is a1 dtheta dpsi + a2 dphi^2 + a3 Omega dtheta + b1 U2, Omega = w1 - w2 + w3 - w4."""
    x = np.zeros(12)
    x[IDX["dphi"]], x[IDX["dtheta"]], x[IDX["dpsi"]] = 0.4, -0.3, 0.7
    U = np.array([params.hover_thrust, 0.002, -0.001, 0.004])
    cp, cd = params.rotor_thrust_coeff, params.rotor_drag_coeff
    # Eq. 6: U1 = Cp sum w^2, U2 = Cp (w3^2 - w1^2), U3 = Cp (w4^2 - w2^2), U4 = Cd (w1^2 - w2^2 + w3^2 - w4^2)
    m = np.array([[cp, cp, cp, cp], [-cp, 0, cp, 0], [0, -cp, 0, cp], [cd, -cd, cd, -cd]])
    w = np.sqrt(np.linalg.solve(m, U))
    omega = w[0] - w[1] + w[2] - w[3]
    assert abs(omega) > 1.0
    xdot = derivative(x, U, params)
    dphi, dth, dpsi = 0.4, -0.3, 0.7
    a = params
    np.testing.assert_allclose(xdot[1], a.a1 * dth * dpsi + a.a2 * dphi**2 + a.a3 * omega * dth + a.b1 * U[1], rtol=1e-12)
    np.testing.assert_allclose(xdot[3], a.a4 * dphi * dpsi + a.a5 * dth**2 + a.a6 * omega * dphi + a.b2 * U[2], rtol=1e-12)
    np.testing.assert_allclose(xdot[5], a.a7 * dphi * dth + a.a8 * dpsi**2 + a.b3 * U[3], rtol=1e-12)


@pytest.mark.parametrize("psi", [0.0, math.pi / 2, 0.7])
def test_tilt_sign_conventions(params, psi):
    """Eq. 5 / Eq. 13: x'' = (c phi s theta c psi + s phi s psi) U1/m, y'' = (c phi s theta s psi - s phi c psi) U1/m.

    With psi = 0, a positive theta accelerates +x and a positive phi accelerates -y.
    """
    U = hover_u(params)
    g = params.gravity
    for phi, theta in ((0.0, 0.1), (0.1, 0.0), (0.15, -0.2)):
        x = np.zeros(12)
        x[IDX["phi"]], x[IDX["theta"]], x[IDX["psi"]] = phi, theta, psi
        xdot = derivative(x, U, params)
        ux = math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)
        uy = math.cos(phi) * math.sin(theta) * math.sin(psi) - math.sin(phi) * math.cos(psi)
        np.testing.assert_allclose(xdot[IDX["dx"]], ux * g, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(xdot[IDX["dy"]], uy * g, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(xdot[IDX["dz"]], math.cos(phi) * math.cos(theta) * g - g, rtol=1e-12, atol=1e-14)
    x = np.zeros(12)
    x[IDX["theta"]] = 0.1
    assert derivative(x, U, params)[IDX["dx"]] > 0.9  # pitch forward -> +x (psi = 0)
    x = np.zeros(12)
    x[IDX["phi"]] = 0.1
    assert derivative(x, U, params)[IDX["dy"]] < -0.9  # roll right -> -y (psi = 0)


def test_kinematic_rows_are_the_rates(params):
    rng = np.random.default_rng(5)
    x = rng.normal(size=12) * 0.3
    xdot = derivative(x, hover_u(params) * 1.05, params)
    np.testing.assert_array_equal(xdot[0::2], x[1::2])


def test_disturbance_adds_to_the_six_acceleration_rows(params):
    rng = np.random.default_rng(6)
    x = rng.normal(size=12) * 0.3
    U = hover_u(params) + np.array([0.1, 0.01, -0.01, 0.002])
    dist = GaussianPulse((0.1, 0.2, 0.3, 0.4, 0.5, 0.6), 30.0, 1.0)
    diff = derivative(x, U, params, t=30.0, disturbance=dist) - derivative(x, U, params, t=30.0)
    np.testing.assert_allclose(diff[1::2], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6], rtol=1e-12)
    np.testing.assert_array_equal(diff[0::2], 0.0)


# --- the integrator --------------------------------------------------------------------------
X_NONTRIVIAL = np.array([0.2, 0.5, -0.1, 0.3, 0.4, -0.6, 0.1, 0.5, -0.2, -0.3, 1.0, 0.4])


@pytest.mark.parametrize("lag", [False, True], ids=["ideal", "rotor-lag"])
def test_rk4_is_fourth_order(lag):
    """Halving dt divides the error at a fixed horizon by ~2^4 = 16."""
    p = QuadParams.paper()
    U = np.array([1.1 * p.hover_thrust, 0.01, -0.02, 0.005])
    x0 = X_NONTRIVIAL if not lag else np.concatenate([X_NONTRIVIAL, [0.8 * p.hover_thrust, 0.0, 0.0, 0.0]])
    horizon = 1.0

    def final(h: float) -> np.ndarray:
        return fly(x0, U, h, int(round(horizon / h)), p)[-1, :12]

    ref = final(2.5e-4)
    e1 = np.max(np.abs(final(0.02) - ref))
    e2 = np.max(np.abs(final(0.01) - ref))
    assert e1 > 1e-9  # the errors are far above the reference's and round-off
    assert 12.0 <= e1 / e2 <= 20.0, (e1, e2, e1 / e2)


def test_batched_equals_one_by_one():
    p = QuadParams.consistent()
    rng = np.random.default_rng(0)
    n = 64
    x = rng.normal(size=(n, LAG_STATE_SIZE)) * 0.3
    x[:, 12] += p.hover_thrust
    U = np.column_stack([p.hover_thrust * rng.uniform(0.5, 1.5, n), rng.normal(size=(n, 3)) * 0.02])
    t = rng.uniform(25.0, 35.0, n)
    dist = GaussianPulse(1.0, 30.0, 1.0) + ConstantWind((0.3, -0.2, 0.1))
    for cols in (STATE_SIZE, LAG_STATE_SIZE):
        batch = rk4_step(x[:, :cols], U, 0.01, p, t=t, disturbance=dist)
        single = np.array([rk4_step(x[i, :cols], U[i], 0.01, p, t=float(t[i]), disturbance=dist) for i in range(n)])
        assert batch.shape == (n, cols)
        np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12)
        # and the disturbance really acted
        undisturbed = rk4_step(x[:, :cols], U, 0.01, p, t=t)
        assert np.max(np.abs(batch - undisturbed)) > 1e-4


def test_rk4_step_rejects_bad_shapes():
    p = QuadParams.paper()
    with pytest.raises(ValueError, match="state"):
        rk4_step(np.zeros(13), np.zeros(4), 0.01, p)
    with pytest.raises(ValueError, match="U"):
        rk4_step(np.zeros((3, 12)), np.zeros((2, 4)), 0.01, p)
    with pytest.raises(ValueError, match="dt"):
        rk4_step(np.zeros(12), np.zeros(4), 0.0, p)


# --- the rotor lag (Eq. 8) -------------------------------------------------------------------
def test_zero_tau_applies_k_times_the_command():
    p = replace(QuadParams.paper(), motor_tau=0.0, motor_gain=0.9)
    x0 = np.zeros(LAG_STATE_SIZE)
    x0[12:] = (3.0, 0.2, -0.1, 0.05)  # whatever was applied before
    cmd = np.array([4.5, 0.01, -0.02, 0.003])
    x1 = rk4_step(x0, cmd, 0.01, p)
    np.testing.assert_array_equal(x1[12:], 0.9 * cmd)


def test_zero_tau_unit_gain_equals_ideal_actuators():
    p = replace(QuadParams.consistent(), motor_tau=0.0)
    rng = np.random.default_rng(1)
    x = rng.normal(size=12) * 0.3
    U = np.array([1.2 * p.hover_thrust, 0.01, -0.02, 0.004])
    lagged = rk4_step(np.concatenate([x, np.zeros(4)]), U, 0.01, p)
    np.testing.assert_allclose(lagged[:12], rk4_step(x, U, 0.01, p), rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(lagged[12:], U)


@pytest.mark.parametrize("tau", [0.05, 0.2])
def test_lag_follows_the_exact_exponential(tau):
    p = replace(QuadParams.paper(), motor_tau=tau, motor_gain=1.1)
    u0 = np.array([p.hover_thrust, 0.0, 0.0, 0.0])
    cmd = np.array([5.0, 0.02, -0.03, 0.01])
    x0 = np.concatenate([np.zeros(12), u0])
    dt, n = 0.01, 100
    xs = fly(x0, cmd, dt, n, p)
    t = np.arange(n + 1) * dt
    target = 1.1 * cmd
    expected = target + (u0 - target) * np.exp(-t / tau)[:, None]
    np.testing.assert_allclose(xs[:, 12:], expected, rtol=1e-12, atol=1e-14)
    # the lag is felt by the plant: the climb is slower than with ideal actuators
    ideal = fly(np.zeros(12), target, dt, n, p)
    assert xs[-1, IDX["z"]] < ideal[-1, IDX["z"]] - 1e-3


# --- parameters (Table 2) --------------------------------------------------------------------
PRINTED_TABLE_2 = {
    "a1": "-1", "a2": "-0.1454", "a3": "-0.0074", "a4": "1", "a5": "-0.1454", "a6": "0.0074",
    "a7": "-1.3061e-4", "a8": "-0.0830", "a9": "-0.0011", "a11": "-0.0013",
    "b1": "65.3117", "b2": "65.2946", "b3": "130.6063",
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(PRINTED_TABLE_2))
def test_consistent_preset_reproduces_table_2_to_its_printed_digits(name):
    printed = Decimal(PRINTED_TABLE_2[name])
    derived = Decimal(repr(getattr(QuadParams.consistent(), name)))
    assert derived.quantize(printed) == printed, (name, derived, printed)
    assert getattr(QuadParams.paper(), name) == float(printed)


def test_a10_is_a_truncation_in_table_2():
    derived = QuadParams.consistent().a10
    assert QuadParams.paper().a10 == -0.001
    assert Decimal(repr(derived)).quantize(Decimal("-0.0001")) == Decimal("-0.0011")  # rounds to -0.0011 ...
    assert math.trunc(derived * 1000) / 1000 == -0.001  # ... and truncates to the printed -0.001


def test_consistent_preset_is_derived_from_physics():
    phys = PhysicalParams()
    qp = QuadParams.consistent()
    assert qp.mass == phys.mass == 0.486
    assert qp.b1 == phys.arm_length / phys.inertia[0]
    assert qp.a9 == -phys.k_fd[0] / phys.mass
    heavier = replace(phys, mass=2 * phys.mass).to_quad_params()
    assert heavier.a9 == pytest.approx(qp.a9 / 2, rel=1e-14)
    assert QuadParams.paper().mass == 0.4


def test_perturbed_mass_scale():
    p = QuadParams.paper()
    q = p.perturbed(mass_scale=2.0)
    assert q.mass == 2 * p.mass
    for name in ("a9", "a10", "a11"):
        assert getattr(q, name) == pytest.approx(getattr(p, name) / 2, rel=1e-15)
    for name in ("a1", "a2", "a3", "a4", "a5", "a6", "a7", "a8", "b1", "b2", "b3"):
        assert getattr(q, name) == getattr(p, name)


def test_perturbed_uniform_inertia_scale():
    p = QuadParams.consistent()
    q = p.perturbed(inertia_scale=2.0)
    for name in ("a2", "a3", "a5", "a6", "a8", "b1", "b2", "b3"):
        assert getattr(q, name) == pytest.approx(getattr(p, name) / 2, rel=1e-15), name
    for name in ("a1", "a4", "a7", "a9", "a10", "a11", "mass"):
        assert getattr(q, name) == getattr(p, name), name
    # it equals the physical set with every inertia (and Jr, which enters as Jr / I) doubled
    phys = PhysicalParams()
    doubled = replace(phys, inertia=tuple(2 * v for v in phys.inertia)).to_quad_params()
    for name in ("a1", "a2", "a4", "a5", "a7", "a8", "b1", "b2", "b3"):
        assert getattr(q, name) == pytest.approx(getattr(doubled, name), rel=1e-12), name


def test_perturbed_per_axis_inertia_and_drag_and_friction():
    p = QuadParams.paper()
    q = p.perturbed(inertia_scale=(1.0, 2.0, 4.0), drag_scale=3.0, friction_scale=0.5)
    assert (q.b1, q.b2, q.b3) == pytest.approx((p.b1, p.b2 / 2, p.b3 / 4), rel=1e-15)
    assert (q.a1, q.a4, q.a7) == pytest.approx((p.a1, p.a4 / 2, p.a7 / 4), rel=1e-15)
    assert (q.a2, q.a5, q.a8) == pytest.approx((p.a2 * 0.5, p.a5 * 0.25, p.a8 * 0.125), rel=1e-15)
    assert (q.a9, q.a10, q.a11) == pytest.approx((p.a9 * 3, p.a10 * 3, p.a11 * 3), rel=1e-15)


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        ({"mass_scale": 0.0}, "mass_scale"),
        ({"mass_scale": -1.0}, "mass_scale"),
        ({"drag_scale": float("nan")}, "drag_scale"),
        ({"friction_scale": -0.5}, "friction_scale"),
        ({"inertia_scale": 0.0}, "inertia_scale"),
        ({"inertia_scale": (1.0, -1.0, 1.0)}, r"inertia_scale\[1\]"),
        ({"inertia_scale": (1.0, 2.0)}, "inertia_scale"),
    ],
)
def test_perturbed_rejects_bad_scales(kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        QuadParams.paper().perturbed(**kwargs)


def test_params_validation_names_the_field():
    with pytest.raises(ValueError, match="motor_tau"):
        replace(QuadParams.paper(), motor_tau=-0.1)
    with pytest.raises(ValueError, match="mass"):
        replace(QuadParams.paper(), mass=0.0)
    with pytest.raises(ValueError, match="paper"):
        QuadParams.preset("papr")


# --- disturbances ----------------------------------------------------------------------------
def test_gaussian_pulse_peak_and_shape():
    pulse = GaussianPulse(1.0, 30.0, 1.0)
    np.testing.assert_array_equal(pulse(30.0), np.ones(6))
    np.testing.assert_allclose(pulse(31.0), np.full(6, math.exp(-0.5)), rtol=1e-15)
    np.testing.assert_allclose(pulse(np.array([28.0, 32.0])), np.full((2, 6), math.exp(-2.0)), rtol=1e-15)
    assert pulse(np.zeros((3, 2))).shape == (3, 2, 6)
    assert np.max(pulse(0.0)) < 1e-190
    one_row = GaussianPulse(2.0, 30.0, 1.0, rows=("z",))
    np.testing.assert_array_equal(one_row(30.0), [0, 0, 0, 0, 0, 2.0])


def test_disturbances_compose_by_addition():
    a = GaussianPulse(1.0, 30.0, 1.0)
    b = ConstantWind((0.5, -0.25, 0.1), start=29.0, end=31.0)
    c = RandomGusts(seed=2, t_min=25.0, t_max=35.0)
    t = np.linspace(20.0, 40.0, 401)
    total = (a + b + c)(t)
    np.testing.assert_allclose(total, a(t) + b(t) + c(t), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(b(30.0), [0, 0, 0, 0.5, -0.25, 0.1])
    np.testing.assert_array_equal(b(31.0), np.zeros(6))  # the window is [start, end)
    np.testing.assert_array_equal(NoDisturbance()(t), np.zeros((len(t), 6)))


def test_random_gusts_are_seeded():
    g1, g2, g3 = RandomGusts(seed=7, count=4), RandomGusts(seed=7, count=4), RandomGusts(seed=8, count=4)
    assert g1.terms().shape == (4, 11)
    np.testing.assert_array_equal(g1.terms(), g2.terms())
    assert not np.allclose(g1.terms(), g3.terms())
    t = np.linspace(0, 20, 201)
    assert np.max(np.abs(g1(t) - g3(t))) > 1e-3
    # the gusts act on the translational rows only by default, each no stronger than amplitude
    assert np.all(g1(t)[:, :3] == 0.0)
    assert np.all(np.linalg.norm(g1.terms()[:, 5:], axis=1) <= g1.amplitude + 1e-12)


def test_compiled_disturbance_matches_numpy_evaluation():
    p = QuadParams.paper()
    dist = RandomGusts(seed=3, count=5, rows=("phi", "theta", "psi", "x", "y", "z"), t_max=10.0) + ConstantWind()
    x, U = np.zeros(12), hover_u(p)
    base = derivative(x, U, p)
    for t in np.linspace(0.0, 10.0, 23):
        np.testing.assert_allclose(derivative(x, U, p, t=t, disturbance=dist)[1::2] - base[1::2], dist(t), rtol=0, atol=1e-13)


def test_disturbance_validation():
    with pytest.raises(ValueError, match="width"):
        GaussianPulse(1.0, 30.0, 0.0)
    with pytest.raises(ValueError, match="row"):
        GaussianPulse(1.0, 30.0, 1.0, rows=("w",))
    with pytest.raises(ValueError, match="end"):
        ConstantWind(start=5.0, end=1.0)
