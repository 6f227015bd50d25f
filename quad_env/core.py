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
import types

import numba as nb
import numpy as np

from quad_env.cascade import _ONES6, _ZEROS6, LAW_FLC, LAW_NONE, LAW_PID, PAPER_FLC_GAINS, cascade_law, error_features, wrap_angle
from quad_env.dynamics import angle_trig, jit, load_applied, load_state, parallel_jit, rk4_lag_step, store_state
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


@jit
def advance(x, mem, i, n0, first, refs, r0, p, terms, law, gains, g, gu, res, ud, cc, dt, n_sub, u_hover, u_scale, pos_cap):
    """Advance vehicle i by ``n_sub`` RK4 steps of ``dt`` from substep ``n0`` (time n0 dt), the
    cascade (with gain set ``gains[g]``) or the held command ``ud`` acting before each;
    ``refs[i, r0 + j]`` is the reference at substep j (and ``r0 + n_sub`` at the end), ``p`` the
    vehicle's parameters (its row of the parameter array).

    Returns the last commanded U and the sums over the substeps, each taken at the end of its
    substep (so that rewards and metrics do not depend on the decimation): normalised effort
    ``|(U - U_hover) / u_scale|^2``, e_x^2, e_y^2, e_z^2, e_psi^2, min(|e_pos|^2, pos_cap^2),
    |e_pos|, and the smallest cos(tilt) = cos(phi) cos(theta).

    Everything is indexed, not sliced: array views inside a parallel loop cost atomic
    reference counts shared between threads."""
    uc = ud
    effort = 0.0
    sx = sy = sz = spsi = scap = sabs = 0.0
    min_cos = 1.0
    cap2 = pos_cap * pos_cap
    tr = angle_trig(load_state(x, i))  # carried from substep to substep by rk4_lag_step
    for j in range(n_sub):
        xs = load_state(x, i)
        ua = load_applied(x, i)
        if law != LAW_NONE:
            f = error_features(xs, refs, i, r0 + j)
            ct = tr[1] * tr[3]
            # the law as a constant in each call, so that the compiler drops the other law's code
            if law == LAW_FLC:
                out = cascade_law(LAW_FLC, f, ct, mem[i, 0], mem[i, 1], first and j == 0, gains, g, gu, res, mem, i, cc)
            else:
                out = cascade_law(LAW_PID, f, ct, mem[i, 0], mem[i, 1], first and j == 0, gains, g, gu, res, mem, i, cc)
            mem[i, 0] = out[4]
            mem[i, 1] = out[5]
            uc = (out[0], out[1], out[2], out[3])
        e0 = (uc[0] - u_hover[0]) / u_scale[0]
        e1 = (uc[1] - u_hover[1]) / u_scale[1]
        e2 = (uc[2] - u_hover[2]) / u_scale[2]
        e3 = (uc[3] - u_hover[3]) / u_scale[3]
        effort += e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
        xn, tr, un = rk4_lag_step(xs, tr, ua, uc, (n0 + j) * dt, dt, p, terms, i)
        store_state(x, i, xn, un)
        r = r0 + j + 1
        ex, ey, ez = refs[i, r, 0] - xn[6], refs[i, r, 1] - xn[8], refs[i, r, 2] - xn[10]
        epsi = wrap_angle(refs[i, r, 3] - xn[4])
        e2 = ex * ex + ey * ey + ez * ez
        sx += ex * ex
        sy += ey * ey
        sz += ez * ez
        spsi += epsi * epsi
        scap += min(e2, cap2)
        sabs += math.sqrt(e2)
        min_cos = min(min_cos, tr[1] * tr[3])
    return uc, (effort, sx, sy, sz, spsi, scap, sabs, min_cos)


@jit
def limit_code(x, i, refs, r, j, limits):
    """Termination code of state row i against reference ``refs[r, j]`` and
    ``limits = (max_tilt_rad, max_position_error_m)``."""
    total = 0.0
    for k in range(x.shape[1]):
        total += x[i, k]
    if not math.isfinite(total):  # any NaN or inf (or a state so large its sum overflows)
        return CODE_NONFINITE
    if abs(x[i, 0]) > limits[0] or abs(x[i, 2]) > limits[0]:
        return CODE_TILT
    ex, ey, ez = refs[r, j, 0] - x[i, 6], refs[r, j, 1] - x[i, 8], refs[r, j, 2] - x[i, 10]
    if ex * ex + ey * ey + ez * ez > limits[1] * limits[1]:
        return CODE_POSITION
    return CODE_OK


@jit
def observe(x, i, refs, j, mem, u_hover, u_scale, low, high, out):
    """Observation row i (see QuadFLCEnv's table), clipped to [low, high]: the cascade's 14 error
    features, the previous desired roll and pitch, the applied U normalised about hover, the
    reference velocity."""
    f = error_features(load_state(x, i), refs, i, j)
    for k in range(14):
        out[i, k] = f[k]
    out[i, 14] = mem[i, 0]
    out[i, 15] = mem[i, 1]
    for k in range(4):
        out[i, 16 + k] = (x[i, 12 + k] - u_hover[k]) / u_scale[k]
    out[i, 20] = refs[i, j, 4]
    out[i, 21] = refs[i, j, 5]
    out[i, 22] = refs[i, j, 6]
    for k in range(OBS_SIZE):
        out[i, k] = min(max(out[i, k], low[k]), high[k])


@jit
def _rollout_one(i, x, mem, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                 states, u_log, angle_log, diverged_at):
    pi = p[i]
    for c in range(16):
        states[i, 0, c] = x[i, c]
    diverged_at[i] = -1
    if limit_code(x, i, refs, i, 0, limits) != CODE_OK:
        diverged_at[i] = 0
    for k in range(n_steps):
        if diverged_at[i] >= 0:
            for c in range(16):
                states[i, k + 1, c] = np.nan
            for c in range(4):
                u_log[i, k, c] = np.nan
            angle_log[i, k, 0] = np.nan
            angle_log[i, k, 1] = np.nan
            continue
        uc, _ = advance(x, mem, i, k, k == 0, refs, k, pi, terms, law, gains, i, _ONES6, _ZEROS6,
                        (0.0, 0.0, 0.0, 0.0), cc, dt, 1, u_hover, u_scale, limits[1])
        for c in range(4):
            u_log[i, k, c] = uc[c]
        angle_log[i, k, 0] = mem[i, 0]
        angle_log[i, k, 1] = mem[i, 1]
        for c in range(16):
            states[i, k + 1, c] = x[i, c]
        if limit_code(x, i, refs, i, k + 1, limits) != CODE_OK:
            diverged_at[i] = k + 1


@parallel_jit
def rollout_kernel(x, mem, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                   states, u_log, angle_log, diverged_at):
    """Fly N vehicles for ``n_steps`` control steps of one substep each (simulate()).

    ``x`` (N, 16) holds the initial states and is advanced in place; ``mem`` (N, MEM_SIZE) is the
    cascade memory (zeros at the start).  ``refs`` (N, T+1, 8), ``gains`` (N, 6, 3).  Logs states
    (N, T+1, 16), commanded U (N, T, 4) and desired (phi_d, theta_d) (N, T, 2).  A vehicle that
    leaves ``limits`` stops; its remaining log rows are NaN and ``diverged_at`` holds the index of
    the first bad state (-1 if it never diverged).  ``rollout_serial`` is the same on one thread
    (simulate()'s one flight)."""
    for i in nb.prange(x.shape[0]):
        _rollout_one(i, x, mem, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                     states, u_log, angle_log, diverged_at)


@parallel_jit
def env_step_kernel(x, mem, step, n_steps, coefs, custom, refs, p, terms, base_gains, action, prev_action, mode, cc, dt,
                    n_sub, u_hover, u_scale, residual_scale, log_gain_range, limits, obs_low, obs_high, weights,
                    obs, reward, reward_terms, codes, trunc, acc):
    """One env step of N envs (the vector env and the single env, N = 1).

    ``step`` (N,) is each env's env-step index and ``n_steps`` its episode length; ``refs``
    (N, n_sub + 1, 8) the references at the substeps and at the end of the step, filled here from
    ``coefs`` unless ``custom[i]`` (then the caller filled them; for step 0, ``reset_vehicle``
    did); ``base_gains`` (1, 6, 3);
    ``weights`` = (position, yaw, effort, smoothness, termination).  Writes observations
    (N, OBS_SIZE), rewards (N,) and their five terms (N, 5), termination codes (N,), the
    time-limit flags (N,) (``step`` is advanced here), and
    accumulates the episode metrics in ``acc`` (N, 7) = ISE x, y, z, psi, IAE position, effort,
    min cos(tilt) (start it at 1).  A non-finite state is rolled back to the last finite one (so observations
    stay finite)."""
    n_act = action.shape[1]
    dte = dt * n_sub
    for i in nb.prange(x.shape[0]):
        for j in range(n_act):  # finite actions outside [-1, 1] are clipped (the caller owns this array)
            action[i, j] = min(max(action[i, j], -1.0), 1.0)
        if not custom[i] and step[i] > 0:  # (step 0's references were written at reset)
            # this step starts where the last one ended: only the new substeps are evaluated
            for c in range(refs.shape[2]):
                refs[i, 0, c] = refs[i, n_sub, c]
            sine_sum_row(coefs, i, step[i], 1, n_sub, dt, refs)
        first = step[i] == 0
        x_prev = load_state(x, i)
        u_prev = load_applied(x, i)
        gu = _ONES6
        res = _ZEROS6
        ud = (0.0, 0.0, 0.0, 0.0)
        law = LAW_FLC
        if mode == MODE_GAINS:
            r = log_gain_range
            gu = (math.exp(action[i, 0] * r), math.exp(action[i, 1] * r), math.exp(action[i, 2] * r),
                  math.exp(action[i, 3] * r), math.exp(action[i, 4] * r), math.exp(action[i, 5] * r))
        elif mode == MODE_RESIDUAL:
            s = residual_scale
            res = (action[i, 0] * s * base_gains[0, 0, 2], action[i, 1] * s * base_gains[0, 1, 2],
                   action[i, 2] * s * base_gains[0, 2, 2], action[i, 3] * s * base_gains[0, 3, 2],
                   action[i, 4] * s * base_gains[0, 4, 2], action[i, 5] * s * base_gains[0, 5, 2])
        else:
            law = LAW_NONE
            ud = (u_hover[0] + action[i, 0] * u_scale[0], u_hover[1] + action[i, 1] * u_scale[1],
                  u_hover[2] + action[i, 2] * u_scale[2], u_hover[3] + action[i, 3] * u_scale[3])
            # the base cascade's desired angles, kept for the observation (its memory)
            f = error_features(x_prev, refs, i, 0)
            ct = math.cos(x_prev[0]) * math.cos(x_prev[2])
            out = cascade_law(LAW_FLC, f, ct, mem[i, 0], mem[i, 1], first, base_gains, 0, _ONES6, _ZEROS6, mem, i, cc)
            mem[i, 0] = out[4]
            mem[i, 1] = out[5]
        mem_prev = (mem[i, 0], mem[i, 1])
        _, sums = advance(x, mem, i, step[i] * n_sub, first, refs, 0, p[i], terms, law, base_gains, 0,
                            gu, res, ud, cc, dt, n_sub, u_hover, u_scale, limits[1])
        code = limit_code(x, i, refs, i, n_sub, limits)
        if code == CODE_NONFINITE:
            store_state(x, i, x_prev, u_prev)
            # the cascade's desired angles too: the observation reads them (entries 14-15)
            mem[i, 0], mem[i, 1] = mem_prev
        codes[i] = code
        observe(x, i, refs, n_sub, mem, u_hover, u_scale, obs_low, obs_high, obs)
        # reward terms (see RewardWeights): integrals over the env step at the dt resolution
        effort, sx, sy, sz, spsi, scap, sabs, min_cos = sums
        lim2 = limits[1] * limits[1]
        if code == CODE_NONFINITE:  # the error sums are not finite: charge the limits
            sx, sy, sz, spsi, sabs, min_cos = lim2 * n_sub, lim2 * n_sub, lim2 * n_sub, 0.0, limits[1] * n_sub, -1.0
            scap = lim2 * n_sub
            if not math.isfinite(effort):  # a finite command (direct mode, always) keeps its own effort
                effort = 1e6 * n_sub
        effort = min(effort, 1e6 * n_sub)
        da = 0.0
        for j in range(n_act):
            d = action[i, j] - prev_action[i, j]
            da += d * d
        r_pos = -dt * weights[0] * scap
        r_yaw = -dt * weights[1] * spsi
        r_eff = -dt * weights[2] * effort
        r_smooth = -dte * weights[3] * da
        r_term = 0.0
        if code != CODE_OK:
            remaining = max(n_steps[i] - step[i] - 1, 0) * dte
            r_term = -weights[4] * weights[0] * lim2 * remaining
        reward_terms[i, 0] = r_pos
        reward_terms[i, 1] = r_yaw
        reward_terms[i, 2] = r_eff
        reward_terms[i, 3] = r_smooth
        reward_terms[i, 4] = r_term
        reward[i] = r_pos + r_yaw + r_eff + r_smooth + r_term
        # episode metrics, at the dt resolution
        acc[i, 0] += sx * dt
        acc[i, 1] += sy * dt
        acc[i, 2] += sz * dt
        acc[i, 3] += spsi * dt
        acc[i, 4] += sabs * dt
        acc[i, 5] += effort * dt
        acc[i, 6] = min(acc[i, 6], min_cos)
        for j in range(n_act):
            prev_action[i, j] = action[i, j]
        step[i] += 1
        trunc[i] = code == CODE_OK and step[i] >= n_steps[i]


def _serial_twin(kernel, name: str):
    """The same Python function compiled without ``parallel`` (prange runs as range), under its
    own name so that numba caches the two variants apart: one source, two kernels."""
    f = kernel.py_func
    twin = types.FunctionType(f.__code__, f.__globals__, name, f.__defaults__, f.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = f"{f.__name__} on one thread (for small batches)."
    return jit(twin)


env_step_serial = _serial_twin(env_step_kernel, "env_step_serial")
rollout_serial = _serial_twin(rollout_kernel, "rollout_serial")


@jit
def sine_sum_row(coefs, i, step, j0, n_sub, dt, out):
    """References of vehicle i's SineSum trajectory (coefficients (N, 4, 11)) at substeps
    ``j0 .. n_sub`` of env step ``step`` (substep n_sub is the step's end): out[i, j] = values
    then rates, at time (step n_sub + j) dt."""
    for j in range(j0, n_sub + 1):
        t = (step * n_sub + j) * dt
        for a in range(4):
            v = coefs[i, a, 0] + coefs[i, a, 1] * t
            r = coefs[i, a, 1]
            for k in range(3):
                amp = coefs[i, a, 2 + 3 * k]
                if amp != 0.0:
                    w = coefs[i, a, 3 + 3 * k]
                    ph = w * t + coefs[i, a, 4 + 3 * k]
                    v += amp * math.sin(ph)
                    r += amp * w * math.cos(ph)
            out[i, j, a] = v
            out[i, j, 4 + a] = r


@jit
def reset_memory(x, i, refs, gains, cc, mem):
    """Memory of vehicle i at the start of an episode: PID integrals zero, the previous desired
    roll and pitch set to the cascade's current ones (so the first desired-angle rates are zero)."""
    for k in range(mem.shape[1]):
        mem[i, k] = 0.0
    xs = load_state(x, i)
    f = error_features(xs, refs, i, 0)
    out = cascade_law(LAW_FLC, f, math.cos(xs[0]) * math.cos(xs[2]), 0.0, 0.0, True, gains, 0, _ONES6, _ZEROS6, mem, i, cc)
    mem[i, 0] = out[4]
    mem[i, 1] = out[5]


@jit
def reset_vehicle(i, x, mem, refs, coefs, custom, n_sub, dt, gains, cc, u_hover, u_scale, obs_low, obs_high, obs):
    """The compiled part of resetting vehicle i (its state and parameters already written): the
    references of step 0 (from its SineSum coefficients unless ``custom[i]``, whose references
    the caller wrote), the cascade memory, the first observation."""
    if not custom[i]:
        sine_sum_row(coefs, i, 0, 0, n_sub, dt, refs)
    reset_memory(x, i, refs, gains, cc, mem)
    observe(x, i, refs, 0, mem, u_hover, u_scale, obs_low, obs_high, obs)
