"""Batched closed-loop kernels: the one compiled core behind simulate(), the env and the vector env.

Both kernels below advance vehicles with the same :func:`advance`, which runs the cascade
(:mod:`quad_env.cascade`) and the RK4 step with rotor lag (:mod:`quad_env.dynamics`).

State rows have 16 columns: the 12 states of Eq. 10 followed by the applied U1..U4 (the
rotor-lag states).  Memory rows (``MEM_SIZE``) hold the cascade's previous desired roll and pitch
and the PID integrals.  Time is always ``substep_index * dt`` so every front computes the same
floating-point times.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.cascade import (
    LAW_FLC,
    LAW_NONE,
    PAPER_FLC_GAINS,
    cascade_law,
    error_features,
)
from quad_env.dynamics import load_state, rk4_lag_step, store_state
from quad_env.params import QuadParams

MODE_GAINS = 0
MODE_RESIDUAL = 1
MODE_DIRECT = 2

OBS_SIZE = 23
#: Termination codes written by the env kernel.
CODE_OK, CODE_TILT, CODE_POSITION, CODE_NONFINITE = 0, 1, 2, 3
CODE_NAMES = {CODE_TILT: "tilt_limit", CODE_POSITION: "position_error_limit", CODE_NONFINITE: "non_finite_state"}


def default_u_scale() -> np.ndarray:
    """Normalisation of U about hover: twice the paper FLC's authority on each input,
    ``2 (m GU1, GU2, GU3, GU4)`` with the paper's m = 0.4 kg, i.e. (12 N, 4 N, 4 N, 6 N m)."""
    gu = PAPER_FLC_GAINS[:4, 2]
    return 2.0 * np.array([QuadParams.paper().mass * gu[0], gu[1], gu[2], gu[3]])


_ONES6 = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
_ZEROS6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@nb.njit(cache=True, error_model="numpy")
def advance(x, mem, n0, first, refs, p, terms, law, gains, gu, res, ud, cc, dt, n_sub, u_hover, u_scale):
    """Advance one vehicle by ``n_sub`` RK4 steps of ``dt``, the cascade (or the held ``ud``)
    acting before each.  ``refs[j]`` is the reference at substep j.  Returns the last commanded U
    and the sum over substeps of the normalised effort ``|(U - U_hover) / u_scale|^2``."""
    uc = ud
    effort = 0.0
    for j in range(n_sub):
        xs = load_state(x)
        ua = (x[12], x[13], x[14], x[15])
        if law != LAW_NONE:
            f = error_features(xs, refs[j])
            u1, u2, u3, u4, pd, td = cascade_law(law, f, mem[0], mem[1], first and j == 0, gains, gu, res, mem[2:], cc)
            mem[0] = pd
            mem[1] = td
            uc = (u1, u2, u3, u4)
        for i in range(4):
            e = (uc[i] - u_hover[i]) / u_scale[i]
            effort += e * e
        xn, un = rk4_lag_step(xs, ua, uc, (n0 + j) * dt, dt, p, terms)
        store_state(x, xn, un)
    return uc, effort


@nb.njit(cache=True)
def _finite(x):
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@nb.njit(cache=True)
def limit_code(x, ref, limits):
    """Termination code of a state row against ``limits = (max_tilt_rad, max_position_error_m)``."""
    if not _finite(x):
        return CODE_NONFINITE
    if abs(x[0]) > limits[0] or abs(x[2]) > limits[0]:
        return CODE_TILT
    ex, ey, ez = ref[0] - x[6], ref[1] - x[8], ref[2] - x[10]
    if ex * ex + ey * ey + ez * ez > limits[1] * limits[1]:
        return CODE_POSITION
    return CODE_OK


@nb.njit(cache=True)
def observe(x, ref, mem, u_hover, u_scale, out):
    """The observation row (see QuadFLCEnv's table): the cascade's 14 error features, the previous
    desired roll and pitch, the applied U normalised about hover, the reference velocity."""
    f = error_features(load_state(x), ref)
    for i in range(14):
        out[i] = f[i]
    out[14] = mem[0]
    out[15] = mem[1]
    for i in range(4):
        out[16 + i] = (x[12 + i] - u_hover[i]) / u_scale[i]
    out[20] = ref[4]
    out[21] = ref[5]
    out[22] = ref[6]


@nb.njit(cache=True, parallel=True, error_model="numpy")
def rollout_kernel(x0, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                   states, u_log, angle_log, diverged_at):
    """Fly N vehicles for ``n_steps`` control steps of one substep each (simulate()).

    Logs states (N, T+1, 16), commanded U (N, T, 4) and desired (phi_d, theta_d) (N, T, 2).  A
    vehicle that leaves ``limits`` stops; its remaining log rows are NaN and ``diverged_at`` holds
    the index of the first bad state (-1 if it never diverged)."""
    for i in nb.prange(x0.shape[0]):
        x = x0[i].copy()
        mem = np.zeros(8)
        states[i, 0] = x
        diverged_at[i] = -1
        code0 = limit_code(x, refs[i, 0], limits)
        if code0 != CODE_OK:
            diverged_at[i] = 0
        for k in range(n_steps):
            if diverged_at[i] >= 0:
                states[i, k + 1] = np.nan
                u_log[i, k] = np.nan
                angle_log[i, k] = np.nan
                continue
            uc, _ = advance(x, mem, k, k == 0, refs[i, k:], p[i], terms[i], law, gains[i], _ONES6, _ZEROS6,
                            (0.0, 0.0, 0.0, 0.0), cc, dt, 1, u_hover, u_scale)
            for j in range(4):
                u_log[i, k, j] = uc[j]
            angle_log[i, k, 0] = mem[0]
            angle_log[i, k, 1] = mem[1]
            states[i, k + 1] = x
            if limit_code(x, refs[i, k + 1], limits) != CODE_OK:
                diverged_at[i] = k + 1


@nb.njit(cache=True, parallel=True, error_model="numpy")
def env_step_kernel(x, mem, step, refs, p, terms, base_gains, action, prev_action, mode, cc, dt, n_sub,
                    u_hover, u_scale, residual_scale, log_gain_range, limits, obs, costs, codes):
    """One env step of N envs (the vector env and the single env, N = 1).

    ``step`` (N,) is each env's env-step index; ``refs`` (N, n_sub + 1, 8) the references at the
    substeps and at the end of the step.  Writes observations (N, OBS_SIZE), costs (N, 4) =
    (|e_pos|^2, e_psi^2, mean normalised effort, |a - a_prev|^2) and termination codes (N,).
    A non-finite state is rolled back to the last finite one (so observations stay finite)."""
    n_act = action.shape[1]
    for i in nb.prange(x.shape[0]):
        first = step[i] == 0
        x_prev = x[i].copy()
        a = action[i]
        gu = _ONES6
        res = _ZEROS6
        ud = (0.0, 0.0, 0.0, 0.0)
        law = LAW_FLC
        if mode == MODE_GAINS:
            gu = (math.exp(a[0] * log_gain_range), math.exp(a[1] * log_gain_range), math.exp(a[2] * log_gain_range),
                  math.exp(a[3] * log_gain_range), math.exp(a[4] * log_gain_range), math.exp(a[5] * log_gain_range))
        elif mode == MODE_RESIDUAL:
            s = residual_scale
            res = (a[0] * s * base_gains[0, 2], a[1] * s * base_gains[1, 2], a[2] * s * base_gains[2, 2],
                   a[3] * s * base_gains[3, 2], a[4] * s * base_gains[4, 2], a[5] * s * base_gains[5, 2])
        else:
            law = LAW_NONE
            ud = (u_hover[0] + a[0] * u_scale[0], u_hover[1] + a[1] * u_scale[1],
                  u_hover[2] + a[2] * u_scale[2], u_hover[3] + a[3] * u_scale[3])
            # the paper cascade's desired angles, kept for the observation (its memory)
            f = error_features(load_state(x[i]), refs[i, 0])
            out = cascade_law(LAW_FLC, f, mem[i, 0], mem[i, 1], first, base_gains, _ONES6, _ZEROS6, mem[i, 2:], cc)
            mem[i, 0] = out[4]
            mem[i, 1] = out[5]
        _, effort = advance(x[i], mem[i], step[i] * n_sub, first, refs[i], p[i], terms[i], law, base_gains, gu, res, ud,
                            cc, dt, n_sub, u_hover, u_scale)
        ref_end = refs[i, n_sub]
        code = limit_code(x[i], ref_end, limits)
        if code == CODE_NONFINITE:
            x[i] = x_prev
        codes[i] = code
        observe(x[i], ref_end, mem[i], u_hover, u_scale, obs[i])
        e2 = obs[i, 0] * obs[i, 0] + obs[i, 1] * obs[i, 1] + obs[i, 2] * obs[i, 2]
        costs[i, 0] = min(e2, limits[1] * limits[1])
        costs[i, 1] = obs[i, 6] * obs[i, 6]
        costs[i, 2] = effort / n_sub if math.isfinite(effort) else 4.0 * 1e6
        da = 0.0
        for j in range(n_act):
            d = a[j] - prev_action[i, j]
            da += d * d
        costs[i, 3] = da


@nb.njit(cache=True, parallel=True)
def sine_sum_refs(coefs, step, n_sub, dt, out):
    """References of SineSum trajectories (coefficients (N, 4, 11)) at the substeps of the env
    step ``step`` (N,) and at its end: out (N, n_sub + 1, 8) = values then rates."""
    for i in nb.prange(coefs.shape[0]):
        for j in range(n_sub + 1):
            t = (step[i] * n_sub + j) * dt
            for a in range(4):
                c = coefs[i, a]
                v = c[0] + c[1] * t
                r = c[1]
                for k in range(3):
                    amp = c[2 + 3 * k]
                    if amp != 0.0:
                        w = c[3 + 3 * k]
                        ph = w * t + c[4 + 3 * k]
                        v += amp * math.sin(ph)
                        r += amp * w * math.cos(ph)
                out[i, j, a] = v
                out[i, j, 4 + a] = r


@nb.njit(cache=True)
def reset_memory(x, ref, gains, cc, mem):
    """Memory at the start of an episode: PID integrals zero, the previous desired roll and pitch
    set to the cascade's current ones (so the first desired-angle rates are zero)."""
    for i in range(mem.shape[0]):
        mem[i] = 0.0
    f = error_features(load_state(x), ref)
    out = cascade_law(LAW_FLC, f, 0.0, 0.0, True, gains, _ONES6, _ZEROS6, mem[2:], cc)
    mem[0] = out[4]
    mem[1] = out[5]
