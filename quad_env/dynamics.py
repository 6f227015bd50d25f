"""The quadrotor model of Eq. 13, the rotor lag of Eq. 8 and a fixed-step RK4 integrator.

Everything here is compiled with numba (``cache=True``) and is the one physics core that
:func:`quad_env.simulate`, the single env and the vector env all call.

* :func:`state_derivative` is ``f(t, x, u, params) + delta(t)`` for one vehicle (Eq. 9, Eq. 13).
* :func:`rk4_lag_step` advances one vehicle by one RK4 step.  The rotor lag (Eq. 8, gain k, time
  constant tau) acts on the four control inputs U: U is a linear map of the squared rotor speeds
  (Eq. 6), so a first-order lag on each rotor's thrust ``Cp w_i^2`` is the same lag on U1..U4.
  The lag is integrated *exactly* (``U(s) = kU_c + (U_0 - kU_c) exp(-s/tau)`` at every RK4 stage),
  so it is stable for any tau >= 0 and tau = 0 means ideal actuators.
* :func:`rk4_step` is the public, array-shaped entry point.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env._jit import CORE_OPTIONS, FASTMATH, PARALLEL_MIN, jit, parallel_jit  # noqa: F401 (re-exported)
from quad_env.disturbance import PULSE_CUTOFF, Disturbance, resolve_disturbance, stack_terms
from quad_env.params import QuadParams
from quad_env.vecmath import exp, sincos

# indices into QuadParams.to_array()
_A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10, _A11 = range(11)
_B1, _B2, _B3, _M, _G, _CP, _CD, _K, _TAU = range(11, 20)

STATE_NAMES = ("phi", "dphi", "theta", "dtheta", "psi", "dpsi", "x", "dx", "y", "dy", "z", "dz")
STATE_SIZE = 12
LAG_STATE_SIZE = 16  # the 12 states of Eq. 10, then the applied U1..U4 (the rotor-lag states)


@jit
def disturbance_at(terms, i, t):
    """The six acceleration terms of vehicle i's term table (see quad_env.disturbance) at time t."""
    d0 = d1 = d2 = d3 = d4 = d5 = 0.0
    for j in range(terms.shape[1]):
        kind = terms[i, j, 0]
        if kind < 0.0 or t < terms[i, j, 1] or t >= terms[i, j, 2]:
            continue
        if kind == 0.0:
            dt = t - terms[i, j, 3]
            w = terms[i, j, 4]
            if abs(dt) > PULSE_CUTOFF * w:
                continue
            s = math.exp(-(dt * dt) / (2.0 * w * w))
        else:
            s = 1.0
        d0 += s * terms[i, j, 5]
        d1 += s * terms[i, j, 6]
        d2 += s * terms[i, j, 7]
        d3 += s * terms[i, j, 8]
        d4 += s * terms[i, j, 9]
        d5 += s * terms[i, j, 10]
    return (d0, d1, d2, d3, d4, d5)


@jit
def load_params(p, i):
    """Row i of a (N, 20) parameter array as a tuple (no array views in the hot loops)."""
    return (
        p[i, 0], p[i, 1], p[i, 2], p[i, 3], p[i, 4], p[i, 5], p[i, 6], p[i, 7], p[i, 8], p[i, 9],
        p[i, 10], p[i, 11], p[i, 12], p[i, 13], p[i, 14], p[i, 15], p[i, 16], p[i, 17], p[i, 18], p[i, 19],
    )  # fmt: skip


@jit
def ideal_actuators(p):
    """A parameter tuple with k = 1 and tau = 0."""
    return (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9],
        p[10], p[11], p[12], p[13], p[14], p[15], p[16], p[17], 1.0, 0.0,
    )  # fmt: skip


@jit
def rotor_speeds(u, p):
    """Rotor speeds w1..w4 (rad/s) from U by inverting Eq. 6 (negative w^2 clipped to 0)."""
    icp = 1.0 / p[_CP]
    a = u[0] * icp
    b = u[1] * icp
    c = u[2] * icp
    d = u[3] / p[_CD]
    s13 = 0.5 * (a + d)
    s24 = 0.5 * (a - d)
    w1 = math.sqrt(max(0.5 * (s13 - b), 0.0))
    w3 = math.sqrt(max(0.5 * (s13 + b), 0.0))
    w2 = math.sqrt(max(0.5 * (s24 - c), 0.0))
    w4 = math.sqrt(max(0.5 * (s24 + c), 0.0))
    return (w1, w2, w3, w4)


@jit
def gyro_speed(u, p):
    """Omega = w1 - w2 + w3 - w4 of Eq. 4 (rad/s), from the applied U."""
    w1, w2, w3, w4 = rotor_speeds(u, p)
    return w1 - w2 + w3 - w4


@jit
def angle_trig(x):
    """(sin, cos) of roll, pitch and yaw of the 12-tuple ``x``: (s_phi, c_phi, s_theta, c_theta, s_psi, c_psi)."""
    s0, c0 = sincos(x[0])
    s1, c1 = sincos(x[2])
    s2, c2 = sincos(x[4])
    return (s0, c0, s1, c1, s2, c2)


@jit
def state_derivative(x, tr, u, p, d, omega):
    """Eq. 13 (with Eq. 5 for Ux, Uy) plus delta.

    ``x`` is the 12-tuple of Eq. 10 and ``tr`` its ``angle_trig``, ``u`` the applied
    (U1, U2, U3, U4), ``p`` the vehicle's parameters (its row of the (N, 20) parameter array, or
    a tuple from ``load_params``), ``d`` the six acceleration
    disturbances, ``omega`` the gyroscopic rotor speed of ``u`` (:func:`gyro_speed`).  Returns
    the 12-tuple dX/dt.
    """
    sphi, cphi, sth, cth, spsi, cpsi = tr
    ux = cphi * sth * cpsi + sphi * spsi  # Eq. 5
    uy = cphi * sth * spsi - sphi * cpsi
    u1m = u[0] / p[_M]
    return (
        x[1],
        p[_A1] * x[3] * x[5] + p[_A2] * x[1] * x[1] + p[_A3] * omega * x[3] + p[_B1] * u[1] + d[0],
        x[3],
        p[_A4] * x[1] * x[5] + p[_A5] * x[3] * x[3] + p[_A6] * omega * x[1] + p[_B2] * u[2] + d[1],
        x[5],
        p[_A7] * x[1] * x[3] + p[_A8] * x[5] * x[5] + p[_B3] * u[3] + d[2],
        x[7],
        p[_A9] * x[7] + ux * u1m + d[3],
        x[9],
        p[_A10] * x[9] + uy * u1m + d[4],
        x[11],
        p[_A11] * x[11] + cphi * cth * u1m - p[_G] + d[5],
    )


@jit
def _axpy(x, h, k):
    return (
        x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
        x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7],
        x[8] + h * k[8], x[9] + h * k[9], x[10] + h * k[10], x[11] + h * k[11],
    )  # fmt: skip


@jit
def _lag(target, u0, f):
    return (
        target[0] + (u0[0] - target[0]) * f,
        target[1] + (u0[1] - target[1]) * f,
        target[2] + (u0[2] - target[2]) * f,
        target[3] + (u0[3] - target[3]) * f,
    )


@jit
def lag_factors(p, h):
    """The rotor lag's weights on the applied U over an RK4 step of h: (1, exp(-h / 2 tau),
    exp(-h / tau)), or zeros for ideal actuators (tau = 0: the applied U is k U_cmd).  Selects,
    not branches, so that it vectorises."""
    tau = p[_TAU]
    on = tau > 0.0
    t = max(tau, 1e-300)
    return (1.0 if on else 0.0, exp(-0.5 * h / t) if on else 0.0, exp(-h / t) if on else 0.0)


@jit
def disturbance_stages(terms, i, t, h):
    """Vehicle i's disturbance at the three RK4 stage times of a step of h from t."""
    return disturbance_at(terms, i, t), disturbance_at(terms, i, t + 0.5 * h), disturbance_at(terms, i, t + h)


@jit
def rk4_lag_step(x, tr, u_applied, u_cmd, h, p, lag, d):
    """One RK4 step of Eq. 13 of h from (x, U_applied) under the held command U_cmd; ``tr`` is
    ``angle_trig(x)``, ``lag`` the ``lag_factors`` of (p, h), ``d`` the disturbances at the
    stage times (``disturbance_stages``).  Returns ``(x_next, angle_trig(x_next),
    u_applied_next)``.  A pure function (no arrays, no libm calls, no branches the compiler
    cannot turn into selects), so that the core's loops over vehicles vectorise."""
    k = p[_K]
    target = (k * u_cmd[0], k * u_cmd[1], k * u_cmd[2], k * u_cmd[3])
    lagged = lag[0] != 0.0  # (selects, not branches: they vectorise)
    u_start = u_applied if lagged else target
    u_mid = _lag(target, u_applied, lag[1]) if lagged else target
    u_end = _lag(target, u_applied, lag[2]) if lagged else target
    w_start = gyro_speed(u_start, p)
    w_mid = gyro_speed(u_mid, p)
    w_end = gyro_speed(u_end, p)
    hh = 0.5 * h
    k1 = state_derivative(x, tr, u_start, p, d[0], w_start)
    x2 = _axpy(x, hh, k1)
    k2 = state_derivative(x2, angle_trig(x2), u_mid, p, d[1], w_mid)
    x3 = _axpy(x, hh, k2)
    k3 = state_derivative(x3, angle_trig(x3), u_mid, p, d[1], w_mid)
    x4 = _axpy(x, h, k3)
    k4 = state_derivative(x4, angle_trig(x4), u_end, p, d[2], w_end)
    h6 = h / 6.0
    dx = (
        h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        h6 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
        h6 * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
        h6 * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
        h6 * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
        h6 * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
        h6 * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
    )
    xn = _axpy(x, 1.0, dx)
    return xn, angle_trig(xn), u_end


@jit
def load_state(x, i):
    """The 12 plant states of row i of a state array as a tuple."""
    return (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10], x[i, 11])


@jit
def load_applied(x, i):
    """The applied U1..U4 (rotor-lag states) of row i."""
    return (x[i, 12], x[i, 13], x[i, 14], x[i, 15])


@jit
def _rk4_one(i, x, u, t, h, p, terms, lag, out):
    xs = load_state(x, i)
    uc = (u[i, 0], u[i, 1], u[i, 2], u[i, 3])
    pi = load_params(p, i)
    if lag:
        ua = load_applied(x, i)
    else:
        ua = uc
        pi = ideal_actuators(pi)  # ideal actuators: U is applied as given
    xn, _, un = rk4_lag_step(xs, angle_trig(xs), ua, uc, h, pi, lag_factors(pi, h), disturbance_stages(terms, i, t[i], h))
    for j in range(12):
        out[i, j] = xn[j]
    if lag:
        for j in range(4):
            out[i, 12 + j] = un[j]


@parallel_jit
def _rk4_batch(x, u, t, h, p, terms, lag, out):
    for i in nb.prange(x.shape[0]):
        _rk4_one(i, x, u, t, h, p, terms, lag, out)


@jit
def _rk4_serial(x, u, t, h, p, terms, lag, out):
    for i in range(x.shape[0]):
        _rk4_one(i, x, u, t, h, p, terms, lag, out)


def rk4_step(
    state: np.ndarray,
    U: np.ndarray,
    dt: float,
    params: QuadParams,
    t: float | np.ndarray = 0.0,
    disturbance: Disturbance | None = None,
) -> np.ndarray:
    """One RK4 step of Eq. 13 for one vehicle (shape (12,)) or a batch (shape (N, 12)).

    ``U`` (shape (4,) or (N, 4)) is held over the step.  With 12 state columns the actuators are
    ideal: ``U`` is the applied input.  With 16 columns (the 12 states, then the applied U1..U4),
    ``U`` is the command and the rotor lag of ``params`` (``motor_gain``, ``motor_tau``) acts.
    """
    from quad_env._validation import check_number

    x = np.asarray(state, dtype=np.float64)
    u = np.asarray(U, dtype=np.float64)
    single = x.ndim == 1
    if single:
        x, u = x[None, :], u.reshape(1, -1)
    if x.ndim != 2 or x.shape[1] not in (STATE_SIZE, LAG_STATE_SIZE):
        raise ValueError(f"state must have shape (12,), (16,), (N, 12) or (N, 16), got {np.shape(state)}")
    if u.shape != (x.shape[0], 4):
        raise ValueError(f"U must have shape (4,) or (N, 4) matching state, got {np.shape(U)} for state {np.shape(state)}")
    dt = check_number("dt", dt, low=0.0, low_open=True)
    if not isinstance(params, QuadParams):
        raise TypeError(f"params must be a QuadParams, got {type(params).__name__}")
    n = x.shape[0]
    tt = np.broadcast_to(np.asarray(t, dtype=np.float64), (n,)).copy()
    p = np.tile(params.to_array(), (n, 1))
    terms = np.repeat(stack_terms([resolve_disturbance(disturbance)]), n, axis=0)
    lag = x.shape[1] == LAG_STATE_SIZE
    out = np.empty_like(x)
    kernel = _rk4_batch if n >= PARALLEL_MIN else _rk4_serial
    kernel(np.ascontiguousarray(x), np.ascontiguousarray(u), tt, dt, p, terms, lag, out)
    return out[0] if single else out


def derivative(state: np.ndarray, U: np.ndarray, params: QuadParams, t: float = 0.0,
               disturbance: Disturbance | None = None) -> np.ndarray:
    """dX/dt of Eq. 13 for one state (12,) and applied input (4,): a NumPy view of the core."""
    x = np.asarray(state, dtype=np.float64)
    if x.shape != (STATE_SIZE,):
        raise ValueError(f"state must have shape (12,), got {x.shape}")
    u = tuple(float(v) for v in np.asarray(U, dtype=np.float64).reshape(4))
    p = tuple(params.to_array())
    d = disturbance_at(stack_terms([resolve_disturbance(disturbance)]), 0, float(t))
    xs = tuple(x)
    return np.array(state_derivative(xs, angle_trig(xs), u, p, d, gyro_speed(u, p)))

