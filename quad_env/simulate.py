"""Fly any controller through any scenario and score the flight.

``simulate(scenario, controller)`` runs the compiled closed loop when the controller offers a
``cascade_spec(params)`` (the FLC and the PID of :mod:`baselines` do), and a Python loop over the
same compiled plant step otherwise.  A Python controller needs one method::

    def control(self, t: float, state: np.ndarray, reference: np.ndarray) -> np.ndarray:  # U (4,)

(``state`` has the 12 states of Eq. 10, ``reference`` is ``[x_d, y_d, z_d, psi_d, dx_d, dy_d,
dz_d, dpsi_d]``) and optionally ``reset()``.

Time convention: at t_k = k dt the controller reads X(t_k) and the reference at t_k; the command
is held over [t_k, t_k+1).  Error metrics sum the errors at t_1 .. t_T times dt (so that they
agree with the env's per-step reward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_env._validation import MAX_DURATION, check_episode_steps, check_memory, check_number
from quad_env.cascade import MEM_SIZE, CascadeSpec, error_features
from quad_env.core import block_scratch, default_u_scale, rollout_serial
from quad_env.disturbance import stack_terms
from quad_env.dynamics import LAG_STATE_SIZE, _rk4_serial
from quad_env.params import QuadParams, resolve_params
from quad_env.scenarios import Scenario, get_scenario
from quad_env.stability import check_dt
from quad_env.trajectory import SineSum, reference_table

#: the peak memory of simulate() per dt step (bytes; the log keeps about 0.3 kB of it)
SIMULATE_BYTES_PER_STEP = 700

AXES = ("x", "y", "z", "psi")
#: a set-point axis has settled only if it stays in its band over at least this last fraction of the flight
SETTLE_HOLD_FRACTION = 0.1
#: simulate() stops a flight whose tilt or position error passes these (rad, m)
DEFAULT_DIVERGENCE_LIMITS = (math.radians(89.0), 50.0)


#: units of the 12 states of Eq. 10 and of U1..U4 (U2, U3 are force differences: b1 = l / Ix)
_STATE_UNITS = (("phi", "rad"), ("dphi", "rad_s"), ("theta", "rad"), ("dtheta", "rad_s"), ("psi", "rad"), ("dpsi", "rad_s"),
                ("x", "m"), ("dx", "m_s"), ("y", "m"), ("dy", "m_s"), ("z", "m"), ("dz", "m_s"))  # fmt: skip
_U_UNITS = ("N", "N", "N", "N_m")
#: the columns of FlightLog.to_csv, each name ending with its unit
CSV_COLUMNS = (
    ["t_s"] + [f"{name}_{unit}" for name, unit in _STATE_UNITS] + ["x_d_m", "y_d_m", "z_d_m", "psi_d_rad"]
    + [f"U{i}_cmd_{u}" for i, u in enumerate(_U_UNITS, 1)] + [f"U{i}_applied_{u}" for i, u in enumerate(_U_UNITS, 1)]
    + ["phi_d_rad", "theta_d_rad"]
)  # fmt: skip


@dataclass
class FlightLog:
    """One flight.  Arrays: ``t`` (T+1,), ``state`` (T+1, 12), ``reference`` (T+1, 4) =
    (x_d, y_d, z_d, psi_d), ``reference_rate`` (T+1, 4), ``U`` (T, 4) commanded,
    ``U_applied`` (T+1, 4) after the rotor lag, ``desired_angles`` (T, 2) = (phi_d, theta_d),
    ``disturbance`` (T+1, 6); ``hover_thrust`` (N, a force) is the controller's U_hover, the origin of
    the effort metric.  ``disturbance_windows`` are the separate spans where the disturbance acts
    (:meth:`quad_env.disturbance.Disturbance.active_windows`), ``disturbance_window`` their hull.
    After a divergence the remaining rows are NaN."""

    scenario: str
    controller: str
    dt: float
    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    reference_rate: np.ndarray
    U: np.ndarray
    U_applied: np.ndarray
    desired_angles: np.ndarray
    disturbance: np.ndarray
    diverged_at: float | None
    disturbance_window: tuple[float, float] | None
    hover_thrust: float
    metrics: dict = field(default_factory=dict)
    disturbance_windows: tuple[tuple[float, float], ...] = ()

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None

    @property
    def errors(self) -> np.ndarray:
        """Tracking errors X_d - X for x, y, z (m) and psi (rad, wrapped): shape (T+1, 4)."""
        e = self.reference - self.state[:, [6, 8, 10, 4]]
        e[:, 3] = (e[:, 3] + np.pi) % (2 * np.pi) - np.pi
        return e

    def to_csv(self, path) -> None:
        """Write the log as CSV, one row per sample, 7 significant digits; every column name ends
        with its unit (``t_s``, ``phi_rad``, ``dx_m_s``, ``U4_cmd_N_m``).  The U columns hold the
        command of that step (the last row has none: NaN); a diverged flight's rows are NaN."""
        u = np.vstack([self.U, np.full((1, 4), np.nan)])
        ang = np.vstack([self.desired_angles, np.full((1, 2), np.nan)])
        data = np.hstack([self.t[:, None], self.state, self.reference, u, self.U_applied, ang])
        header = CSV_COLUMNS
        if data.shape[1] != len(header):
            raise ValueError(f"the log's arrays give {data.shape[1]} CSV columns, expected {len(header)}: {header}")
        np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.7g")


def compute_metrics(log: FlightLog, t_start: float = 0.0, setpoint: bool | None = None) -> dict:
    """Flight metrics over samples with t > t_start (see the module docstring).

    Per axis (x, y, z, psi): ``rmse_*``, ``iae_*``, ``ise_*``, ``itae_*``; ``rmse_position`` (norm),
    ``ise_position`` (sum over x, y, z); ``max_tilt_deg`` (the angle of the body z axis from the
    vertical); ``effort`` (integral of |(U - U_hover)/u_scale|^2, the env's effort term); for
    set-points, ``settling_time_*`` (2 % band, at least 2 cm / 1 deg) and ``overshoot_*`` (% of
    the step); ``diverged``.

    An axis that is still outside its band, or that enters it for good only within the last
    ``SETTLE_HOLD_FRACTION`` (10 %) of the flight, has not settled: its settling time is NaN (a
    last sample that happens to fall inside the band of a chattering signal is not settling).
    """
    dt = log.dt
    valid = np.isfinite(log.state).all(axis=1)
    sel = (log.t > t_start + 1e-12) & valid
    e = log.errors[sel]
    t = log.t[sel]
    m: dict[str, float | bool | None] = {}
    for i, axis in enumerate(AXES):
        ei = e[:, i]
        m[f"rmse_{axis}"] = float(np.sqrt(np.mean(ei**2))) if len(ei) else math.nan
        m[f"iae_{axis}"] = float(np.sum(np.abs(ei)) * dt)
        m[f"ise_{axis}"] = float(np.sum(ei**2) * dt)
        m[f"itae_{axis}"] = float(np.sum(t * np.abs(ei)) * dt)
    pos2 = np.sum(e[:, :3] ** 2, axis=1)
    m["rmse_position"] = float(np.sqrt(np.mean(pos2))) if len(pos2) else math.nan
    m["ise_position"] = float(np.sum(pos2) * dt)
    m["max_position_error"] = float(np.sqrt(pos2.max())) if len(pos2) else math.nan
    st = log.state[valid]
    tilt = np.degrees(np.arccos(np.clip(np.cos(st[:, 0]) * np.cos(st[:, 2]), -1, 1)))
    m["max_tilt_deg"] = float(tilt.max())
    u = log.U[np.isfinite(log.U).all(axis=1)]
    u_hover = np.array([log.hover_thrust, 0.0, 0.0, 0.0])
    m["effort"] = float(np.sum(((u - u_hover) / default_u_scale()) ** 2) * dt)
    if setpoint is None:
        setpoint = bool(np.all(np.ptp(log.reference, axis=0) == 0))
    if setpoint:
        start = log.state[0, [6, 8, 10, 4]]
        target = log.reference[0]
        hold_from = float(log.t[-1] - SETTLE_HOLD_FRACTION * (log.t[-1] - log.t[0]))
        for i, axis in enumerate(AXES):
            step = target[i] - start[i]
            band = max(0.02 * abs(step), 0.02 if i < 3 else math.radians(1.0))
            err = log.errors[:, i]
            outside = np.nonzero(~(np.abs(err) <= band))[0]
            if not len(outside):
                settle = 0.0
            elif outside[-1] + 1 < len(log.t) and log.t[outside[-1] + 1] <= hold_from:
                settle = float(log.t[outside[-1] + 1])  # from then on inside the band
            else:
                settle = math.nan  # outside at the end, or inside only for the last moments of the flight
            m[f"settling_time_{axis}"] = settle
            y = log.state[valid][:, [6, 8, 10, 4][i]]
            over = (y - target[i]) * np.sign(step) if step != 0 else np.abs(y - target[i])
            m[f"overshoot_{axis}"] = float(max(0.0, over.max()) / abs(step) * 100.0) if step != 0 else math.nan
    m["diverged"] = log.diverged
    m["diverged_at"] = log.diverged_at
    return m


def _controller_name(controller) -> str:
    return getattr(controller, "name", type(controller).__name__)


def simulate(
    scenario: str | Scenario,
    controller,
    *,
    params: QuadParams | str | None = None,
    dt: float = 0.01,
    duration: float | None = None,
    metrics_from: float = 0.0,
) -> FlightLog:
    """Fly ``controller`` through ``scenario`` (a name or a :class:`Scenario`).

    ``params`` is the true vehicle (a preset name or a QuadParams; default the paper preset);
    a cascade controller keeps its own model of the mass (see ``cascade_spec``).  ``duration``
    overrides the scenario's; ``metrics_from`` starts the metric window (s).  Every argument is
    checked before the flight: ``dt`` in [1e-6, 0.05] s (quad_env.stability), ``duration`` in
    (0, 1e5] s and at most 10 million dt steps (quad_env._validation.MAX_EPISODE_STEPS; a flight
    peaks at about 0.7 kB per step, and is refused when that exceeds the memory available),
    ``metrics_from`` in [0, duration).
    """
    sc = get_scenario(scenario)
    qp = resolve_params(params)
    dt = check_dt(dt)
    if duration is None:
        T_total = sc.duration
        n = check_episode_steps(dt, T_total, f"scenario {sc.name!r} duration")
    else:
        T_total = check_number("duration", duration, low=0.0, low_open=True, high=MAX_DURATION, unit="s")
        n = check_episode_steps(dt, T_total, "duration")
    if n < 1:
        raise ValueError(f"duration ({T_total} s) must be at least one step of dt ({dt} s)")
    metrics_from = check_number("metrics_from", metrics_from, low=0.0, high=T_total, high_open=True, unit="s")
    check_memory(n * SIMULATE_BYTES_PER_STEP, f"a flight of {n:,} dt steps ({T_total:g} s at dt = {dt:g} s)", "use a longer dt")
    if isinstance(controller, type) or not (hasattr(controller, "cascade_spec") or callable(getattr(controller, "control", None))):
        raise TypeError(f"controller must be an object with cascade_spec(params) (a baselines cascade) or control(t, state, reference), "
                        f"got {controller!r}")
    t = np.arange(n + 1) * dt
    refs = reference_table(sc.trajectory, t)
    terms = stack_terms([sc.disturbance])
    x0 = np.zeros(LAG_STATE_SIZE)
    x0[:12] = sc.initial_state
    u_scale = default_u_scale()
    spec = controller.cascade_spec(qp) if hasattr(controller, "cascade_spec") else None
    if spec is not None:
        if not isinstance(spec, CascadeSpec):
            raise TypeError(f"controller.cascade_spec() must return a CascadeSpec, got {type(spec).__name__}")
        u_hover = np.array([spec.mass * spec.gravity, 0.0, 0.0, 0.0])
        x0[12] = u_hover[0]  # the rotors start at the controller's hover thrust
        states = np.empty((1, n + 1, LAG_STATE_SIZE))
        u_log = np.empty((1, n, 4))
        ang = np.empty((1, n, 2))
        div = np.empty(1, dtype=np.int64)
        rollout_serial(x0[None], np.zeros((1, MEM_SIZE)), refs[None], qp.to_array()[None], terms, spec.law, spec.gains[None],
                       spec.constants(dt), dt, n, np.array(DEFAULT_DIVERGENCE_LIMITS), u_hover, u_scale,
                       states, u_log, ang, div, block_scratch(1))
        states, u_log, ang, div_k = states[0], u_log[0], ang[0], int(div[0])
    else:
        if not callable(getattr(controller, "control", None)):
            raise TypeError("controller must have cascade_spec(params) (a baselines cascade) or control(t, state, reference)")
        u_hover = np.array([qp.hover_thrust, 0.0, 0.0, 0.0])
        x0[12] = u_hover[0]
        states, u_log, ang, div_k = _python_loop(controller, x0, refs, qp, terms, dt, n)
    log = FlightLog(
        scenario=sc.name, controller=_controller_name(controller), dt=dt, t=t, state=states[:, :12],
        reference=refs[:, :4], reference_rate=refs[:, 4:], U=u_log, U_applied=states[:, 12:],
        desired_angles=ang, disturbance=sc.disturbance(t), diverged_at=None if div_k < 0 else float(t[div_k]),
        disturbance_window=sc.disturbance.active_window(), hover_thrust=float(u_hover[0]),
        disturbance_windows=tuple(sc.disturbance.active_windows()),
    )
    setpoint = isinstance(sc.trajectory, SineSum) and not np.any(sc.trajectory.coefficients[:, 1:])
    log.metrics = compute_metrics(log, metrics_from, setpoint)
    log.metrics["hover_thrust"] = float(u_hover[0])
    return log


def _python_loop(controller, x0, refs, qp, terms, dt, n):
    from quad_env.core import limit_code

    if callable(getattr(controller, "reset", None)):
        controller.reset()
    states = np.full((n + 1, LAG_STATE_SIZE), np.nan)
    u_log = np.full((n, 4), np.nan)
    ang = np.full((n, 2), np.nan)
    states[0] = x0
    p = qp.to_array()[None]
    limits = np.array(DEFAULT_DIVERGENCE_LIMITS)
    refs = np.ascontiguousarray(refs)
    x = x0[None].copy()
    out = np.empty_like(x)
    div_k = -1
    for k in range(n):
        u = np.asarray(controller.control(k * dt, x[0, :12].copy(), refs[k].copy()), dtype=np.float64).reshape(4)
        u_log[k] = u
        _rk4_serial(x, u[None], np.array([k * dt]), dt, p, terms, True, out)
        x[:] = out
        states[k + 1] = x[0]
        if limit_code(x, 0, refs[None], 0, k + 1, limits) != 0:
            div_k = k + 1
            states[k + 1 :] = np.nan
            break
    return states, u_log, ang, div_k


__all__ = ["FlightLog", "compute_metrics", "simulate", "error_features"]
