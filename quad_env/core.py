"""Batched closed-loop kernels: the one compiled core behind simulate(), the env and the vector env.

Both kernels below advance vehicles in blocks of BLOCK with the same :func:`substep_block`,
which runs the cascade (:mod:`quad_env.cascade`) and the RK4 step with rotor lag
(:mod:`quad_env.dynamics`) on every lane of a block, as SIMD code (see "the block of vehicles").

State rows have 16 columns: the 12 states of Eq. 10 followed by the applied U1..U4 (the
rotor-lag states).  Memory rows (``MEM_SIZE``) hold the cascade's previous desired roll and pitch
and the PID integrals.  Time is always ``substep_index * dt`` so every front computes the same
floating-point times.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env._jit import renamed
from quad_env.cascade import (
    _ONES6,
    _ZEROS6,
    LAW_FLC,
    LAW_NONE,
    LAW_PID,
    MEM_SIZE,
    PAPER_FLC_GAINS,
    cascade_law,
    error_features,
    features_from_ref,
    gain_tuple,
    law_gains,
    load_cc,
    wrap_angle,
)
from quad_env.dynamics import angle_trig, disturbance_at, jit, lag_factors, load_state, parallel_jit, rk4_lag_step
from quad_env.params import QuadParams
from quad_env.trajectory import AXIS_COEFFS, N_SINES
from quad_env.vecmath import exp, sincos

MODE_GAINS = 0
MODE_RESIDUAL = 1
MODE_DIRECT = 2
MODE_RATES = 3
#: the env's "rates" mode: U1 and the attitude rates are held, an inner rate loop sets U2..U4 every dt
LAW_RATE = 3

OBS_SIZE = 23
#: Termination codes written by the env kernel.
CODE_OK, CODE_TILT, CODE_POSITION, CODE_NONFINITE = 0, 1, 2, 3
CODE_NAMES = {CODE_TILT: "tilt_limit", CODE_POSITION: "position_error_limit", CODE_NONFINITE: "non_finite_state"}
#: A state whose entries' magnitudes sum beyond this has diverged (CODE_NONFINITE, like a NaN or
#: inf entry): no rate, velocity or angle of a flying vehicle comes near it.
STATE_BOUND = 1e6
#: Cap of the normalised effort |u_n|^2 of one dt in the reward and the metrics (u_n =
#: (U_cmd - U_hover) / u_scale: ten times the scale on every input; direct mode never exceeds 4).
EFFORT_CAP = 100.0
#: Cap of the spin term |(dphi, dtheta, dpsi)|^2 of one dt in the reward ((rad/s)^2: 10 rad/s)
SPIN_CAP = 100.0


def default_u_scale() -> np.ndarray:
    """Normalisation of U about hover: twice the paper FLC's authority on each input,
    ``2 (m GU1, GU2, GU3, GU4)`` with the paper's m = 0.4 kg, i.e. (12 N, 4 N, 4 N, 6 N m)."""
    gu = PAPER_FLC_GAINS[:4, 2]
    return 2.0 * np.array([QuadParams.paper().mass * gu[0], gu[1], gu[2], gu[3]])


# --- the block of vehicles ------------------------------------------------------------------
#: Vehicles are stepped in blocks of BLOCK.  A block's working state lives in one scratch row of
#: ``ROWS * BLOCK`` numbers, structure of arrays: quantity r of lane k at ``r * BLOCK + k``.
#: The loops over a block's lanes (:func:`prepare_block`, :func:`start_substep_block`,
#: :func:`substep_block`, :func:`observe_block`) have no calls left after inlining, no array views and only
#: unit-stride, constant-offset memory accesses, so LLVM turns them into SIMD code (several
#: vehicles per instruction); the loops that gather a block's inputs from the envs' arrays and
#: scatter its results back are plain scalar code.
BLOCK = 32
#: Rows kept from one env step to the next (a lane is *resident*: the env kernel reloads them
#: from the envs' arrays only when ``reload[i]`` says that vehicle changed outside the kernel):
R_X = 0  # 16 rows: the 12 states, the applied U1..U4
R_TR = 16  # 6 rows: angle_trig of the state
R_MEM = 22  # 8 rows: previous desired roll and pitch, six PID integrals (the memory row)
R_P = 30  # 20 rows: the vehicle's parameters
R_LAG = 50  # 3 rows: lag_factors
R_G = 53  # 18 rows: the cascade's gains (law_gains)
R_RES = 71  # 6 rows: the correction added to each loop's output
R_UD = 77  # 4 rows: the held command (direct mode)
R_REF1 = 81  # 8 rows: the reference at the substep's end (values, then rates)
R_COEF = 89  # 44 rows: the SineSum coefficients of the vehicle's trajectory (4 axes x 11)
R_NSIN = 133  # 1 row: how many of those sinusoids are in use (see sine_count)
R_DN = 134  # 6 rows: the disturbance at the end of the lane's last substep (the start of its next)
#: Rows of one env step or substep:
R_SUM = 140  # 8 rows: the sums of substep_lane
R_UC = 148  # 4 rows: the last commanded U
R_ACT = 152  # 6 rows: the env's action
R_N0 = 158  # 1 row: the index of the env step's first substep
R_FIRST = 159  # 1 row: 1.0 on the episode's first substep (the desired-angle rates are zero)
R_REF = 160  # 8 rows: the reference at the substep's start
R_D = 168  # 12 rows: the disturbance at the first two RK4 stage times (the third's is R_DN)
R_LIVE = 180  # 1 row: 1.0 while the vehicle is within its limits in this env step, then 0.0 (frozen)
R_CODE = 181  # 1 row: the termination code of the substep at which it left them (CODE_OK: none)
R_FLOWN = 182  # 1 row: the substeps of this env step flown within the limits
R_TILT = 183  # 2 rows: the tilt and spin sums of substep_lane
ROWS = 185
#: 23 rows: the observation, written after the env step's last substep over rows that only the
#: substeps read (R_ACT to R_D), which the next env step rewrites before reading them
R_OBS = R_ACT
N_SUMS = 8


def block_scratch(n: int) -> np.ndarray:
    """The scratch the kernels need for n vehicles (one row per block of BLOCK lanes).  The env
    kernel keeps each vehicle's parameters and trajectory coefficients in it between calls, so an
    env batch keeps its scratch for its lifetime."""
    return np.zeros(((n + BLOCK - 1) // BLOCK, ROWS * BLOCK))


@jit
def _at(r, k):
    """Index of row r, lane k in a block's scratch.  Unsigned, so that numba emits no negative
    index wraparound: that keeps the address affine in k, which the vectoriser needs."""
    return np.uint64(r * BLOCK + k)


@jit
def _r4(s, r, k):
    return (s[_at(r, k)], s[_at(r + 1, k)], s[_at(r + 2, k)], s[_at(r + 3, k)])


@jit
def _r6(s, r, k):
    return (s[_at(r, k)], s[_at(r + 1, k)], s[_at(r + 2, k)], s[_at(r + 3, k)], s[_at(r + 4, k)],
            s[_at(r + 5, k)])  # fmt: skip


@jit
def _r12(s, r, k):
    a, b = _r6(s, r, k), _r6(s, r + 6, k)
    return (a[0], a[1], a[2], a[3], a[4], a[5], b[0], b[1], b[2], b[3], b[4], b[5])


@jit
def _r18(s, r, k):
    a, b, c = _r6(s, r, k), _r6(s, r + 6, k), _r6(s, r + 12, k)
    return (a[0], a[1], a[2], a[3], a[4], a[5], b[0], b[1], b[2], b[3], b[4], b[5],
            c[0], c[1], c[2], c[3], c[4], c[5])  # fmt: skip


@jit
def _r20(s, r, k):
    a, b = _r18(s, r, k), (s[_at(r + 18, k)], s[_at(r + 19, k)])
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15],
            a[16], a[17], b[0], b[1])  # fmt: skip


@jit
def _w4(s, r, k, v):
    s[_at(r, k)] = v[0]
    s[_at(r + 1, k)] = v[1]
    s[_at(r + 2, k)] = v[2]
    s[_at(r + 3, k)] = v[3]


@jit
def _w6(s, r, k, v):
    s[_at(r, k)] = v[0]
    s[_at(r + 1, k)] = v[1]
    s[_at(r + 2, k)] = v[2]
    s[_at(r + 3, k)] = v[3]
    s[_at(r + 4, k)] = v[4]
    s[_at(r + 5, k)] = v[5]


@jit
def substep_lane(law, s, k, dt, cc, u_hover, u_scale, max_tilt, cap2):
    """Lane k of a block (scratch ``s``) by one RK4 step of ``dt``: the cascade of ``law`` (or,
    for LAW_NONE, the held command) acts first.

    The limits are checked after every dt: a state beyond ``max_tilt`` (rad, |phi| or |theta|),
    with a squared position error beyond ``cap2``, or diverged (beyond STATE_BOUND, or not finite)
    ends the lane's flight at this substep (R_LIVE 0, its code in R_CODE).  The lane is then
    frozen: it keeps the state reached (the last finite one, for a divergence) and adds nothing
    more.  Each substep flown within the limits adds to the lane's sums, each taken at the end of
    the substep (so that rewards and metrics do not depend on the decimation): normalised effort
    ``min(|(U - U_hover) / u_scale|^2, EFFORT_CAP)``, e_x^2, e_y^2, e_z^2, e_psi^2, |e_pos|^2,
    |e_pos|, the smallest cos(tilt) = cos(phi) cos(theta), one to R_FLOWN, and in R_TILT
    phi^2 + theta^2 and ``min(dphi^2 + dtheta^2 + dpsi^2, SPIN_CAP)``."""
    xs = _r12(s, R_X, k)
    ua = _r4(s, R_X + 12, k)
    tr = _r6(s, R_TR, k)
    p = _r20(s, R_P, k)
    if law == LAW_NONE:
        uc = _r4(s, R_UD, k)
    elif law == LAW_RATE:  # R_UD: U1, then k_i times each commanded rate; R_G: k_i (see rate_command)
        ud = _r4(s, R_UD, k)
        uc = (ud[0], min(max(ud[1] - s[_at(R_G, k)] * xs[1], -u_scale[1]), u_scale[1]),
              min(max(ud[2] - s[_at(R_G + 1, k)] * xs[3], -u_scale[2]), u_scale[2]),
              min(max(ud[3] - s[_at(R_G + 2, k)] * xs[5], -u_scale[3]), u_scale[3]))
    else:
        f = features_from_ref(xs, (s[_at(R_REF, k)], s[_at(R_REF + 1, k)], s[_at(R_REF + 2, k)],
                                   s[_at(R_REF + 3, k)], s[_at(R_REF + 4, k)], s[_at(R_REF + 5, k)],
                                   s[_at(R_REF + 6, k)], s[_at(R_REF + 7, k)]))  # fmt: skip
        out = cascade_law(law, f, tr[1] * tr[3], s[_at(R_MEM, k)], s[_at(R_MEM + 1, k)], s[_at(R_FIRST, k)] != 0.0,
                          _r18(s, R_G, k), _r6(s, R_RES, k), _r6(s, R_MEM + 2, k), cc)
        if s[_at(R_LIVE, k)] != 0.0:
            s[_at(R_MEM, k)] = out[4]
            s[_at(R_MEM + 1, k)] = out[5]
            _w6(s, R_MEM + 2, k, out[6])
        uc = (out[0], out[1], out[2], out[3])
    e0 = (uc[0] - u_hover[0]) / u_scale[0]
    e1 = (uc[1] - u_hover[1]) / u_scale[1]
    e2 = (uc[2] - u_hover[2]) / u_scale[2]
    e3 = (uc[3] - u_hover[3]) / u_scale[3]
    d = (_r6(s, R_D, k), _r6(s, R_D + 6, k), _r6(s, R_DN, k))
    lag = (s[_at(R_LAG, k)], s[_at(R_LAG + 1, k)], s[_at(R_LAG + 2, k)])
    xn, trn, un = rk4_lag_step(xs, tr, ua, uc, dt, p, lag, d)
    ex = s[_at(R_REF1, k)] - xn[6]
    ey = s[_at(R_REF1 + 1, k)] - xn[8]
    ez = s[_at(R_REF1 + 2, k)] - xn[10]
    epsi = wrap_angle(s[_at(R_REF1 + 3, k)] - xn[4])
    ep2 = ex * ex + ey * ey + ez * ez
    # the limits after this dt (comparisons with NaN are false: a NaN state is not `bounded`)
    size = (abs(xn[0]) + abs(xn[1]) + abs(xn[2]) + abs(xn[3]) + abs(xn[4]) + abs(xn[5]) + abs(xn[6]) + abs(xn[7])
            + abs(xn[8]) + abs(xn[9]) + abs(xn[10]) + abs(xn[11]) + abs(un[0]) + abs(un[1]) + abs(un[2]) + abs(un[3]))
    bounded = size <= STATE_BOUND
    tilted = not (abs(xn[0]) <= max_tilt and abs(xn[2]) <= max_tilt)
    strayed = not (ep2 <= cap2)
    live = s[_at(R_LIVE, k)] != 0.0
    flown = live and bounded and not tilted and not strayed
    # (selects, not branches: the loop over lanes stays SIMD code)
    keep = live and bounded  # the state reached is kept (the crash state too; not a diverged one)
    _w6(s, R_X, k, _sel6(keep, xn[:6], xs[:6]))
    _w6(s, R_X + 6, k, _sel6(keep, xn[6:], xs[6:]))
    _w4(s, R_X + 12, k, _sel4(keep, un, ua))
    _w6(s, R_TR, k, _sel6(keep, trn, tr))
    _w4(s, R_UC, k, _sel4(live, uc, _r4(s, R_UC, k)))
    code = CODE_NONFINITE if not bounded else (CODE_TILT if tilted else CODE_POSITION)
    s[_at(R_CODE, k)] = s[_at(R_CODE, k)] if flown or not live else float(code)
    s[_at(R_LIVE, k)] = 1.0 if flown else 0.0
    s[_at(R_FLOWN, k)] += 1.0 if flown else 0.0
    s[_at(R_SUM, k)] += min(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3, EFFORT_CAP) if flown else 0.0
    s[_at(R_SUM + 1, k)] += ex * ex if flown else 0.0
    s[_at(R_SUM + 2, k)] += ey * ey if flown else 0.0
    s[_at(R_SUM + 3, k)] += ez * ez if flown else 0.0
    s[_at(R_SUM + 4, k)] += epsi * epsi if flown else 0.0
    s[_at(R_SUM + 5, k)] += ep2 if flown else 0.0
    s[_at(R_SUM + 6, k)] += math.sqrt(ep2) if flown else 0.0
    s[_at(R_SUM + 7, k)] = min(s[_at(R_SUM + 7, k)], trn[1] * trn[3]) if flown else s[_at(R_SUM + 7, k)]
    s[_at(R_TILT, k)] += xn[0] * xn[0] + xn[2] * xn[2] if flown else 0.0
    s[_at(R_TILT + 1, k)] += min(xn[1] * xn[1] + xn[3] * xn[3] + xn[5] * xn[5], SPIN_CAP) if flown else 0.0


@jit
def _sel4(c, a, b):
    return (a[0] if c else b[0], a[1] if c else b[1], a[2] if c else b[2], a[3] if c else b[3])


@jit
def _sel6(c, a, b):
    return (a[0] if c else b[0], a[1] if c else b[1], a[2] if c else b[2], a[3] if c else b[3], a[4] if c else b[4],
            a[5] if c else b[5])


@jit
def trig_lane(s, k):
    """Lane k's attitude trig (R_TR) from its state."""
    _w6(s, R_TR, k, angle_trig(_r12(s, R_X, k)))


@jit
def prepare_lane(mode, s, k, g0, log_gain_range, residual_scale):
    """What lane k's action (R_ACT) gives in the env's ``gains`` and ``residual`` modes: the
    scaled output gains, or the output corrections (``g0``: the base gains as 18 numbers, see
    gain_tuple; the other gain rows hold them from the lane's loading on)."""
    if mode == MODE_GAINS:
        a = _r6(s, R_ACT, k)
        r = log_gain_range
        # the output gains scaled by the action (written out: a loop here would not be unrolled
        # before vectorisation)
        s[_at(R_G + 2, k)] = g0[2] * exp(a[0] * r)
        s[_at(R_G + 5, k)] = g0[5] * exp(a[1] * r)
        s[_at(R_G + 8, k)] = g0[8] * exp(a[2] * r)
        s[_at(R_G + 11, k)] = g0[11] * exp(a[3] * r)
        s[_at(R_G + 14, k)] = g0[14] * exp(a[4] * r)
        s[_at(R_G + 17, k)] = g0[17] * exp(a[5] * r)
    elif mode == MODE_RESIDUAL:
        a = _r6(s, R_ACT, k)
        q = residual_scale
        _w6(s, R_RES, k, (a[0] * q * g0[2], a[1] * q * g0[5], a[2] * q * g0[8], a[3] * q * g0[11], a[4] * q * g0[14],
                          a[5] * q * g0[17]))


@jit
def prepare_block(mode, s, nl, g0, log_gain_range, residual_scale):
    """prepare_lane on lanes 0..nl-1 (the mode as a constant in each loop; direct mode has
    nothing to prepare)."""
    if mode == MODE_GAINS:
        for k in range(nl):
            prepare_lane(MODE_GAINS, s, k, g0, log_gain_range, residual_scale)
    elif mode == MODE_RESIDUAL:
        for k in range(nl):
            prepare_lane(MODE_RESIDUAL, s, k, g0, log_gain_range, residual_scale)


@jit
def substep_block(law, s, nl, dt, cc, u_hover, u_scale, max_tilt, cap2):
    """Lanes 0..nl-1 of a block by one substep (the law as a constant in each loop, so that the
    compiler keeps only that law's code in it)."""
    if law == LAW_FLC:
        for k in range(nl):
            substep_lane(LAW_FLC, s, k, dt, cc, u_hover, u_scale, max_tilt, cap2)
    elif law == LAW_PID:
        for k in range(nl):
            substep_lane(LAW_PID, s, k, dt, cc, u_hover, u_scale, max_tilt, cap2)
    elif law == LAW_RATE:
        for k in range(nl):
            substep_lane(LAW_RATE, s, k, dt, cc, u_hover, u_scale, max_tilt, cap2)
    else:
        for k in range(nl):
            substep_lane(LAW_NONE, s, k, dt, cc, u_hover, u_scale, max_tilt, cap2)


@jit
def load_lane(s, k, x, mem, i):
    """Vehicle i's state, its attitude trig and its memory into lane k."""
    for c in range(16):
        s[_at(R_X + c, k)] = x[i, c]
    trig_lane(s, k)
    for c in range(MEM_SIZE):
        s[_at(R_MEM + c, k)] = mem[i, c]


@jit
def start_sums(s, k):
    """Lane k's sums (substep_lane) at zero, the smallest cos(tilt) at 1, the lane live."""
    for c in range(N_SUMS):
        s[_at(R_SUM + c, k)] = 0.0
    s[_at(R_SUM + 7, k)] = 1.0
    s[_at(R_TILT, k)] = 0.0
    s[_at(R_TILT + 1, k)] = 0.0
    s[_at(R_LIVE, k)] = 1.0
    s[_at(R_CODE, k)] = 0.0
    s[_at(R_FLOWN, k)] = 0.0


@jit
def load_lane_params(s, k, p, i, dt):
    """Vehicle i's parameters and the lag factors they give for substeps of dt into lane k."""
    for c in range(20):
        s[_at(R_P + c, k)] = p[i, c]
    lag = lag_factors(p[i], dt)
    for c in range(3):
        s[_at(R_LAG + c, k)] = lag[c]


@jit
def sine_count(coefs, i):
    """How many of vehicle i's sinusoids per axis the SineSum needs: one more than the index of
    the last one with a non-zero amplitude on any axis (the ones after it add exact zeros)."""
    n = 0
    for a in range(4):
        for m in range(N_SINES):
            if coefs[i, a, 2 + 3 * m] != 0.0:
                n = max(n, m + 1)
    return n


@jit
def load_lane_coefs(s, k, coefs, i):
    """Vehicle i's SineSum coefficients (and how many sinusoids they use) into lane k."""
    for a in range(4):
        for c in range(AXIS_COEFFS):
            s[_at(R_COEF + AXIS_COEFFS * a + c, k)] = coefs[i, a, c]
    s[_at(R_NSIN, k)] = sine_count(coefs, i)


@jit
def set_lane_gains(s, k, g, res):
    """Lane k's 18 gains (law_gains) and six output corrections."""
    for c in range(18):
        s[_at(R_G + c, k)] = g[c]
    for c in range(6):
        s[_at(R_RES + c, k)] = res[c]


@jit
def set_lane_refs(s, k, refs, i, j):
    """Lane k's references of one substep: vehicle i's ``refs[i, j]`` and ``refs[i, j + 1]``."""
    for c in range(8):
        s[_at(R_REF + c, k)] = refs[i, j, c]
    for c in range(8):
        s[_at(R_REF1 + c, k)] = refs[i, j + 1, c]


@jit
def start_lane_disturbance(s, k, terms, i, t):
    """Lane k's R_DN: vehicle i's disturbance at time t, where its next substep starts (after a
    load; from then on each substep leaves there the disturbance at its end)."""
    _w6(s, R_DN, k, disturbance_at(terms, i, t))


@jit
def set_lane_disturbance(s, k, terms, i, n, dt, first):
    """Lane k's other inputs of substep n (from time n dt): vehicle i's disturbance at the three
    RK4 stage times, n dt (what the last substep left in R_DN), n dt + dt / 2 and (n + 1) dt (into
    R_DN, for the next substep), and the first-substep flag.  Each stage time is computed from
    the substep index, so the end of one substep is the start of the next to the bit and the
    disturbance is evaluated twice per substep, not three times."""
    _w6(s, R_D, k, _r6(s, R_DN, k))
    _w6(s, R_D + 6, k, disturbance_at(terms, i, n * dt + 0.5 * dt))
    _w6(s, R_DN, k, disturbance_at(terms, i, (n + 1) * dt))
    s[_at(R_FIRST, k)] = 1.0 if first else 0.0


@jit
def store_lane(s, k, x, mem, i):
    """Lane k's state and memory back to vehicle i's rows."""
    for c in range(16):
        x[i, c] = s[_at(R_X + c, k)]
    for c in range(MEM_SIZE):
        mem[i, c] = s[_at(R_MEM + c, k)]


@jit
def lane_state(s, k):
    """Lane k's 16 state columns as a tuple."""
    a, b = _r12(s, R_X, k), _r4(s, R_X + 12, k)
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], b[0], b[1], b[2], b[3])


@jit
def state_code(xs, ref, limits):
    """Termination code of a 16-tuple state against the reference position ``ref`` (x_d, y_d, z_d)
    and ``limits = (max_tilt_rad, max_position_error_m)``."""
    total = 0.0
    for k in range(16):
        total += xs[k]
    if not math.isfinite(total):  # any NaN or inf (or a state so large its sum overflows)
        return CODE_NONFINITE
    if abs(xs[0]) > limits[0] or abs(xs[2]) > limits[0]:
        return CODE_TILT
    ex, ey, ez = ref[0] - xs[6], ref[1] - xs[8], ref[2] - xs[10]
    if ex * ex + ey * ey + ez * ez > limits[1] * limits[1]:
        return CODE_POSITION
    return CODE_OK


@jit
def limit_code(x, i, refs, r, j, limits):
    """Termination code of state row i against reference ``refs[r, j]`` (see state_code)."""
    xs = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10],
          x[i, 11], x[i, 12], x[i, 13], x[i, 14], x[i, 15])  # fmt: skip
    return state_code(xs, (refs[r, j, 0], refs[r, j, 1], refs[r, j, 2]), limits)


@jit
def observation(xs, r, m0, m1, u_hover, u_scale):
    """The observation (see QuadFLCEnv's table) of a 16-tuple state against the 8-tuple reference
    ``r``, with the cascade's previous desired roll and pitch (m0, m1): the cascade's 14 error
    features, m0 and m1, the applied U normalised about hover, the reference velocity."""
    f = features_from_ref(xs, r)
    return (f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9], f[10], f[11], f[12], f[13], m0, m1,
            (xs[12] - u_hover[0]) / u_scale[0], (xs[13] - u_hover[1]) / u_scale[1],
            (xs[14] - u_hover[2]) / u_scale[2], (xs[15] - u_hover[3]) / u_scale[3], r[4], r[5], r[6])  # fmt: skip


@jit
def observe(x, i, refs, j, mem, u_hover, u_scale, low, high, out):
    """Observation row i against ``refs[i, j]``, clipped to [low, high] (see observation)."""
    xs = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10],
          x[i, 11], x[i, 12], x[i, 13], x[i, 14], x[i, 15])  # fmt: skip
    r = (refs[i, j, 0], refs[i, j, 1], refs[i, j, 2], refs[i, j, 3], refs[i, j, 4], refs[i, j, 5], refs[i, j, 6],
         refs[i, j, 7])  # fmt: skip
    o = observation(xs, r, mem[i, 0], mem[i, 1], u_hover, u_scale)
    for k in range(OBS_SIZE):
        out[i, k] = min(max(o[k], low[k]), high[k])


@jit
def observe_lane(s, k, u_hover, u_scale, lo, hi):
    """``observe`` of lane k (its state, memory and end-of-substep reference) into its R_OBS
    rows; ``lo``/``hi`` are the bounds as tuples (written out: a loop would not vectorise)."""
    r = (s[_at(R_REF1, k)], s[_at(R_REF1 + 1, k)], s[_at(R_REF1 + 2, k)], s[_at(R_REF1 + 3, k)],
         s[_at(R_REF1 + 4, k)], s[_at(R_REF1 + 5, k)], s[_at(R_REF1 + 6, k)], s[_at(R_REF1 + 7, k)])  # fmt: skip
    o = observation(lane_state(s, k), r, s[_at(R_MEM, k)], s[_at(R_MEM + 1, k)], u_hover, u_scale)
    s[_at(R_OBS + 0, k)] = min(max(o[0], lo[0]), hi[0])
    s[_at(R_OBS + 1, k)] = min(max(o[1], lo[1]), hi[1])
    s[_at(R_OBS + 2, k)] = min(max(o[2], lo[2]), hi[2])
    s[_at(R_OBS + 3, k)] = min(max(o[3], lo[3]), hi[3])
    s[_at(R_OBS + 4, k)] = min(max(o[4], lo[4]), hi[4])
    s[_at(R_OBS + 5, k)] = min(max(o[5], lo[5]), hi[5])
    s[_at(R_OBS + 6, k)] = min(max(o[6], lo[6]), hi[6])
    s[_at(R_OBS + 7, k)] = min(max(o[7], lo[7]), hi[7])
    s[_at(R_OBS + 8, k)] = min(max(o[8], lo[8]), hi[8])
    s[_at(R_OBS + 9, k)] = min(max(o[9], lo[9]), hi[9])
    s[_at(R_OBS + 10, k)] = min(max(o[10], lo[10]), hi[10])
    s[_at(R_OBS + 11, k)] = min(max(o[11], lo[11]), hi[11])
    s[_at(R_OBS + 12, k)] = min(max(o[12], lo[12]), hi[12])
    s[_at(R_OBS + 13, k)] = min(max(o[13], lo[13]), hi[13])
    s[_at(R_OBS + 14, k)] = min(max(o[14], lo[14]), hi[14])
    s[_at(R_OBS + 15, k)] = min(max(o[15], lo[15]), hi[15])
    s[_at(R_OBS + 16, k)] = min(max(o[16], lo[16]), hi[16])
    s[_at(R_OBS + 17, k)] = min(max(o[17], lo[17]), hi[17])
    s[_at(R_OBS + 18, k)] = min(max(o[18], lo[18]), hi[18])
    s[_at(R_OBS + 19, k)] = min(max(o[19], lo[19]), hi[19])
    s[_at(R_OBS + 20, k)] = min(max(o[20], lo[20]), hi[20])
    s[_at(R_OBS + 21, k)] = min(max(o[21], lo[21]), hi[21])
    s[_at(R_OBS + 22, k)] = min(max(o[22], lo[22]), hi[22])


@jit
def observe_block(s, nl, u_hover, u_scale, lo, hi):
    for k in range(nl):
        observe_lane(s, k, u_hover, u_scale, lo, hi)


@jit
def _rollout_block(b, x, mem, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                   states, u_log, angle_log, diverged_at, scratch):
    s = scratch[b]
    lo = b * BLOCK
    nl = min(BLOCK, x.shape[0] - lo)
    for k in range(nl):
        i = lo + k
        for c in range(16):
            states[i, 0, c] = x[i, c]
        diverged_at[i] = -1
        if limit_code(x, i, refs, i, 0, limits) != CODE_OK:
            diverged_at[i] = 0
        load_lane(s, k, x, mem, i)
        start_sums(s, k)
        load_lane_params(s, k, p, i, dt)
        set_lane_gains(s, k, law_gains(law, gains, i, _ONES6), _ZEROS6)
        start_lane_disturbance(s, k, terms, i, 0.0)
    cap2 = limits[1] * limits[1]
    for step in range(n_steps):
        for k in range(nl):
            set_lane_refs(s, k, refs, lo + k, step)
            set_lane_disturbance(s, k, terms, lo + k, step, dt, step == 0)
        substep_block(law, s, nl, dt, cc, u_hover, u_scale, limits[0], cap2)
        for k in range(nl):
            i = lo + k
            if diverged_at[i] >= 0:  # a diverged vehicle's lane is frozen; its log is NaN
                for c in range(16):
                    states[i, step + 1, c] = np.nan
                for c in range(4):
                    u_log[i, step, c] = np.nan
                angle_log[i, step, 0] = np.nan
                angle_log[i, step, 1] = np.nan
                continue
            for c in range(4):
                u_log[i, step, c] = s[_at(R_UC + c, k)]
            angle_log[i, step, 0] = s[_at(R_MEM, k)]
            angle_log[i, step, 1] = s[_at(R_MEM + 1, k)]
            store_lane(s, k, x, mem, i)
            for c in range(16):
                states[i, step + 1, c] = x[i, c]
            if s[_at(R_LIVE, k)] == 0.0:  # (the state logged is the one reached, or the last finite one)
                diverged_at[i] = step + 1


@parallel_jit
def rollout_kernel(x, mem, refs, p, terms, law, gains, cc, dt, n_steps, limits, u_hover, u_scale,
                   states, u_log, angle_log, diverged_at, scratch):
    """Fly N vehicles for ``n_steps`` control steps of one substep each (simulate()).

    ``x`` (N, 16) holds the initial states and is advanced in place (up to each vehicle's
    divergence); ``mem`` (N, MEM_SIZE) is the cascade memory (zeros at the start); ``scratch``
    is ``block_scratch(N)``.  ``refs`` (N, T+1, 8), ``gains`` (N, 6, 3).  Logs states
    (N, T+1, 16), commanded U (N, T, 4) and desired (phi_d, theta_d) (N, T, 2).  A vehicle that
    leaves ``limits`` stops; its remaining log rows are NaN and ``diverged_at`` holds the index
    of the first bad state (-1 if it never diverged).  ``rollout_serial`` is the same on one
    thread (simulate()'s one flight)."""
    c = load_cc(cc)
    uh = (u_hover[0], u_hover[1], u_hover[2], u_hover[3])
    us = (u_scale[0], u_scale[1], u_scale[2], u_scale[3])
    for b in nb.prange(scratch.shape[0]):
        _rollout_block(b, x, mem, refs, p, terms, law, gains, c, dt, n_steps, limits, uh, us,
                       states, u_log, angle_log, diverged_at, scratch)


@jit
def rate_command(a, u_hover, u_scale, rates):
    """The "rates" mode's held command from the clipped action ``a``: U1 = U1_hover + a_0 u_scale_0,
    and for the inner rate loop ``k_i w_i,cmd`` with ``w_i,cmd = a_i rates[i - 1]`` (rad/s) the
    commanded roll, pitch and yaw rates and ``k_i = rates[2 + i]`` the loop gains: each dt the loop
    sets ``U_i = clip(k_i (w_i,cmd - w_i), +-u_scale_i)`` (substep_lane, LAW_RATE)."""
    return (u_hover[0] + a[0] * u_scale[0], rates[3] * a[1] * rates[0], rates[4] * a[2] * rates[1], rates[5] * a[3] * rates[2])


@jit
def clip_action(action, i, j):
    """Entry (i, j) of the env's action, finite, clipped to [-1, 1] (the kernel reads the caller's
    array and never writes it)."""
    return min(max(action[i, j], -1.0), 1.0)


@jit
def _env_block(b, x, mem, step, n_steps, coefs, custom, refs, p, reload, terms, g0, action, prev_action, mode, cc, dt,
               n_sub, u_hover, u_scale, residual_scale, log_gain_range, limits, obs_low, obs_high, obs_lo, obs_hi, weights,
               rates, obs, reward, reward_terms, codes, term, trunc, t_out, acc, scratch, trace):
    s = scratch[b]
    lo = b * BLOCK
    nl = min(BLOCK, x.shape[0] - lo)
    n_act = action.shape[1]
    dte = dt * n_sub
    law = LAW_NONE if mode == MODE_DIRECT else (LAW_RATE if mode == MODE_RATES else LAW_FLC)  # (else the FLC)
    n_sin = 0  # the most sinusoids a lane of the block uses
    any_custom = False
    for k in range(nl):
        i = lo + k
        if custom[i]:
            any_custom = True
        elif step[i] > 0:  # (step 0's references were written at reset)
            # this step starts where the last one ended (its end reference is in R_REF1)
            for c in range(refs.shape[2]):
                refs[i, 0, c] = refs[i, n_sub, c]
        if reload[i]:  # vehicle i changed outside the kernel: its lane is loaded again
            load_lane(s, k, x, mem, i)
            load_lane_params(s, k, p, i, dt)
            load_lane_coefs(s, k, coefs, i)
            set_lane_gains(s, k, g0, _ZEROS6)  # (prepare_block writes the part the action sets)
            for c in range(8):
                s[_at(R_REF1 + c, k)] = refs[i, 0, c]
            start_lane_disturbance(s, k, terms, i, (step[i] * n_sub) * dt)
            reload[i] = False
        n_sin = max(n_sin, np.int64(s[_at(R_NSIN, k)]))
        start_sums(s, k)
        s[_at(R_N0, k)] = step[i] * n_sub
        if mode == MODE_GAINS or mode == MODE_RESIDUAL:  # prepare_block turns the action into gains or corrections
            for j in range(6):
                s[_at(R_ACT + j, k)] = clip_action(action, i, j)
        else:
            a = (clip_action(action, i, 0), clip_action(action, i, 1), clip_action(action, i, 2), clip_action(action, i, 3))
            if mode == MODE_DIRECT:
                ud = (u_hover[0] + a[0] * u_scale[0], u_hover[1] + a[1] * u_scale[1], u_hover[2] + a[2] * u_scale[2],
                      u_hover[3] + a[3] * u_scale[3])
            else:
                ud = rate_command(a, u_hover, u_scale, rates)
                for c in range(3):
                    s[_at(R_G + c, k)] = rates[3 + c]
            for c in range(4):
                s[_at(R_UD + c, k)] = ud[c]
            # the base cascade's desired angles, kept for the observation (its memory)
            xs = _r12(s, R_X, k)
            tr = _r6(s, R_TR, k)
            out = cascade_law(LAW_FLC, error_features(xs, refs, i, 0), tr[1] * tr[3], s[_at(R_MEM, k)],
                              s[_at(R_MEM + 1, k)], step[i] == 0, g0, _ZEROS6, _r6(s, R_MEM + 2, k), cc)
            s[_at(R_MEM, k)] = out[4]
            s[_at(R_MEM + 1, k)] = out[5]
    prepare_block(mode, s, nl, g0, log_gain_range, residual_scale)
    lim2 = limits[1] * limits[1]
    for j in range(n_sub):
        start_substep_block(s, nl, j + 1, dt, n_sin)
        if any_custom:  # (their coefficients are zeros: the sine sum gave zeros)
            for k in range(nl):
                if custom[lo + k]:
                    set_lane_refs(s, k, refs, lo + k, j)
        for k in range(nl):
            i = lo + k
            set_lane_disturbance(s, k, terms, i, step[i] * n_sub + j, dt, step[i] == 0 and j == 0)
        substep_block(law, s, nl, dt, cc, u_hover, u_scale, limits[0], lim2)
        if trace.shape[0] > 0:
            for k in range(nl):
                trace_lane(s, k, trace, lo + k, j)
    observe_block(s, nl, u_hover, u_scale, obs_lo, obs_hi)
    for k in range(nl):
        i = lo + k
        if not custom[i]:
            for c in range(8):
                refs[i, n_sub, c] = s[_at(R_REF1 + c, k)]
        # the lane holds the state it reached (frozen where it left the limits; always finite)
        store_lane(s, k, x, mem, i)
        for c in range(OBS_SIZE):
            obs[i, c] = s[_at(R_OBS + c, k)]
        code = np.int64(s[_at(R_CODE, k)])
        codes[i] = code
        flown = s[_at(R_FLOWN, k)]
        # reward terms (see RewardWeights): integrals over the substeps flown, at the dt resolution
        effort, sx, sy, sz, spsi, sp2 = _r6(s, R_SUM, k)
        sabs, min_cos = s[_at(R_SUM + 6, k)], s[_at(R_SUM + 7, k)]
        da = 0.0
        for j in range(n_act):  # the smoothness term; the action becomes the previous one
            aj = clip_action(action, i, j)
            d = aj - prev_action[i, j]
            da += d * d
            prev_action[i, j] = aj
        r_pos = -dt * weights[0] * sp2
        r_yaw = -dt * weights[1] * spsi
        r_eff = -dt * weights[2] * effort
        r_smooth = -dte * weights[3] * da
        r_tilt = -dt * weights[5] * s[_at(R_TILT, k)]
        r_spin = -dt * weights[6] * s[_at(R_TILT + 1, k)]
        r_abs = -dt * weights[7] * sabs
        r_term = 0.0
        if code != CODE_OK:  # every dt from the one that left the limits to the episode's end is charged
            charged = n_steps[i] * n_sub - (step[i] * n_sub + flown)
            r_term = termination_penalty(charged, dt, weights, limits)
            acc[i, 8] = charged
        reward_terms[0, i] = r_pos
        reward_terms[1, i] = r_yaw
        reward_terms[2, i] = r_eff
        reward_terms[3, i] = r_smooth
        reward_terms[4, i] = r_term
        reward_terms[5, i] = r_tilt
        reward_terms[6, i] = r_spin
        reward_terms[7, i] = r_abs
        reward[i] = r_pos + r_yaw + r_eff + r_smooth + r_term + r_tilt + r_spin + r_abs
        # episode metrics, at the dt resolution
        acc[i, 0] += sx * dt
        acc[i, 1] += sy * dt
        acc[i, 2] += sz * dt
        acc[i, 3] += spsi * dt
        acc[i, 4] += sabs * dt
        acc[i, 5] += effort * dt
        acc[i, 6] = min(acc[i, 6], min_cos)
        acc[i, 7] += flown
        step[i] += 1
        term[i] = code != CODE_OK
        trunc[i] = code == CODE_OK and step[i] >= n_steps[i]
        t_out[i] = step[i] * dte


#: columns of a substep trace (EnvBatch.record_substeps): the 16 state columns, the commanded
#: U1..U4, the cascade's desired roll and pitch, 1.0 while within the limits
TRACE_SIZE = 23


@jit
def trace_lane(s, k, trace, i, j):
    """Lane k's state after substep j of the env step into ``trace[i, j]`` (see TRACE_SIZE)."""
    for c in range(16):
        trace[i, j, c] = s[_at(R_X + c, k)]
    for c in range(4):
        trace[i, j, 16 + c] = s[_at(R_UC + c, k)]
    trace[i, j, 20] = s[_at(R_MEM, k)]
    trace[i, j, 21] = s[_at(R_MEM + 1, k)]
    trace[i, j, 22] = s[_at(R_LIVE, k)]


@jit
def _tuple23(a):
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13], a[14], a[15],
            a[16], a[17], a[18], a[19], a[20], a[21], a[22])  # fmt: skip


@jit
def all_finite(a):
    """Whether every entry of the C-contiguous 2-D array ``a`` is finite (no temporary arrays; a
    comparison per entry, which vectorises, rather than an early exit)."""
    flat = a.reshape(-1)
    ok = True
    for q in range(flat.size):
        ok &= abs(flat[q]) <= 1.7976931348623157e308  # (False for inf and NaN)
    return ok


#: columns of the episode sums ``acc`` (N, ACC_SIZE) that the env kernel accumulates
ACC_SIZE = 9  # ISE x, y, z, psi; IAE position; effort; min cos(tilt); dt steps flown; dt steps charged


@jit
def episode_table(acc, dt, max_error, idx, cols, out):
    """The episode metrics of envs ``idx`` (EnvBatch's EPISODE_METRICS, in that order) from their
    sums ``acc`` (see env_step_kernel), env ``idx[q]`` into column ``cols[q]`` of ``out`` (13, M):
    ISE x, y, z, psi, the failure-charged ISE of the position (the ISE flown plus
    ``max_error^2`` for every dt from the one that left the limits to the episode's end), the
    ISE flown, IAE position, the RMS position error of the charged ISE over the whole episode,
    effort, the largest tilt (deg), the time flown (s), the time charged (s), and 1.0 for a
    failed episode."""
    for q in range(len(idx)):
        i, j = idx[q], cols[q]
        flown = acc[i, 7] * dt
        charged = acc[i, 8] * dt
        ise = acc[i, 0] + acc[i, 1] + acc[i, 2]
        total = ise + max_error * max_error * charged
        out[0, j] = acc[i, 0]
        out[1, j] = acc[i, 1]
        out[2, j] = acc[i, 2]
        out[3, j] = acc[i, 3]
        out[4, j] = total
        out[5, j] = ise
        out[6, j] = acc[i, 4]
        out[7, j] = math.sqrt(total / max(flown + charged, 1e-12))
        out[8, j] = acc[i, 5]
        out[9, j] = math.acos(min(max(acc[i, 6], -1.0), 1.0)) * (180.0 / math.pi)
        out[10, j] = flown
        out[11, j] = charged
        out[12, j] = 1.0 if acc[i, 8] > 0.0 else 0.0


@jit
def clear_step_outputs(idx, reward, reward_terms, term, trunc, t_out):
    """The step outputs of envs ``idx`` that restart instead of stepping (the vector env's
    next-step autoreset): reward 0, zero reward terms, neither flag, env time 0."""
    for q in range(len(idx)):
        i = idx[q]
        reward[i] = 0.0
        for j in range(reward_terms.shape[0]):
            reward_terms[j, i] = 0.0
        term[i] = False
        trunc[i] = False
        t_out[i] = 0.0


@jit
def termination_penalty(charged_steps, dt, weights, limits):
    """The termination term of the reward: the position terms (squared and absolute) at the limit
    for each of the ``charged_steps`` dt steps not flown (the one that left the limits and all
    after it, to the episode's end), times ``weights[4]``."""
    charged = max(charged_steps, 0)
    return (-weights[4] * weights[0] * limits[1] * limits[1] * charged * dt
            - weights[4] * weights[7] * limits[1] * charged * dt)


@parallel_jit
def env_step_kernel(x, mem, step, n_steps, coefs, custom, refs, p, reload, terms, base_gains, action, prev_action, mode,
                    cc, dt, n_sub, u_hover, u_scale, residual_scale, log_gain_range, limits, obs_low, obs_high, weights,
                    rates, obs, reward, reward_terms, codes, term, trunc, t_out, acc, scratch, trace):
    """One env step of N envs (the vector env and the single env, N = 1).

    ``scratch`` is ``block_scratch(N)``, kept by the caller from one step to the next: each
    vehicle's lane in it holds the vehicle (state, memory, parameters, trajectory coefficients,
    current reference) between steps, and is loaded again from the arrays below only where
    ``reload[i]`` is set (then cleared).  Whoever changes row i of ``x``, ``mem``, ``p``,
    ``coefs``, ``terms`` or ``refs[i, 0]`` outside this kernel sets ``reload[i]``
    (``reset_vehicle`` does).
    The kernel writes ``x`` and ``mem`` back after every step.

    ``step`` (N,) is each env's env-step index and ``n_steps`` its episode length; ``p`` (N, 20)
    the vehicles' parameters; ``coefs`` (N, 4, 11) the SineSum coefficients of their
    trajectories; ``refs`` (N, n_sub + 1, 8) the references at the substeps and at the end of
    the step: filled by the caller where ``custom[i]`` (for step 0, by ``reset_vehicle``);
    otherwise evaluated here from the coefficients, and only ``refs[i, 0]`` (the start of the
    step) and ``refs[i, n_sub]`` (its end) are written.  ``base_gains`` (1, 6, 3); ``weights``
    = (position, yaw, effort, smoothness, termination, tilt, spin); ``rates`` (6,) the "rates" mode's rate
    scales (rad/s) and rate-loop gains (see rate_command).  Writes observations (N, OBS_SIZE),
    rewards (N,) and their seven terms (7, N), termination codes (N,) and flags (N,), the
    time-limit flags (N,) and the env time after the step (N,) (``step`` is advanced here), and
    accumulates the episode sums in ``acc`` (N, ACC_SIZE) (see episode_table; reset_vehicle starts
    them).  The limits are checked after every dt (substep_lane): a vehicle that leaves them stops
    there, with the state it reached (the last finite one if it diverged), and its reward
    charges every dt from that one to the episode's end (termination_penalty).  ``trace`` is
    (N, n_sub, TRACE_SIZE) to record every substep (trace_lane), or empty (0, 0, TRACE_SIZE)."""
    c = load_cc(cc)
    uh = (u_hover[0], u_hover[1], u_hover[2], u_hover[3])
    us = (u_scale[0], u_scale[1], u_scale[2], u_scale[3])
    g0 = gain_tuple(base_gains, 0, _ONES6)
    olo, ohi = _tuple23(obs_low), _tuple23(obs_high)
    rt = (rates[0], rates[1], rates[2], rates[3], rates[4], rates[5])
    for b in nb.prange(scratch.shape[0]):
        _env_block(b, x, mem, step, n_steps, coefs, custom, refs, p, reload, terms, g0, action, prev_action, mode, c, dt,
                   n_sub, uh, us, residual_scale, log_gain_range, limits, obs_low, obs_high, olo, ohi, weights, rt, obs,
                   reward, reward_terms, codes, term, trunc, t_out, acc, scratch, trace)


def _serial_twin(kernel, name: str):
    """The same Python function compiled without ``parallel`` (prange runs as range), under its
    own name so that numba caches the two variants apart: one source, two kernels."""
    f = kernel.py_func
    return jit(renamed(f, name, f"{f.__name__} on one thread (for small batches)."))


@jit
def _clip(v, high):
    return min(max(v, -high), high)


@jit
def _heading(cp, sp, ex, ey):
    """The world-frame (ex, ey) in the heading frame of yaw psi (cp, sp = cos psi, sin psi): R_z(psi)^T."""
    return cp * ex + sp * ey, cp * ey - sp * ex


@jit
def _ref_axis(n, coefs, i, a, t):
    """Axis a of vehicle i's SineSum reference at time t (its value)."""
    v, _ = _axis(n, coefs[i, a, 0], coefs[i, a, 1], coefs[i, a, 2], coefs[i, a, 3], coefs[i, a, 4], coefs[i, a, 5],
                 coefs[i, a, 6], coefs[i, a, 7], coefs[i, a, 8], coefs[i, a, 9], coefs[i, a, 10], t)
    return v


@jit
def extend_row(i, x, step, n_sub, dt, coefs, custom, prev_action, heading, rotation, lookahead, ahead, last_action,
               integral, heading_integral, err_int, high, obs):
    """The appended observation entries of env i (quad_env.envs.config.ObservationFeatures), from
    column OBS_SIZE on, clipped to +-``high`` (one bound per appended entry): after the step
    kernel or a reset has written the paper's entries of ``obs``, from the state ``x`` (N, 16),
    the env-step index ``step`` (the observation's time is ``step n_sub dt``), the trajectory
    coefficients and the previous actions.  The lookahead references of an env flying a user
    trajectory (``custom[i]``) are read from ``ahead[i]`` (one reference position per lookahead
    time, filled by the caller); the others are evaluated from the coefficients.  With
    ``integral`` or ``heading_integral``, ``err_int[i]`` (N, 3), the integral of the world-frame
    position error, is zeroed at step 0 and otherwise advanced by one env step (rectangle rule,
    clipped to its bound), so call this once per env step; ``integral`` appends it as it is,
    ``heading_integral`` rotated into the heading frame."""
    c = OBS_SIZE
    sp, cp = sincos(x[i, 4])
    if heading:
        for k in range(2):
            hx, hy = _heading(cp, sp, obs[i, 3 * k], obs[i, 3 * k + 1])
            obs[i, c] = _clip(hx, high[c - OBS_SIZE])
            obs[i, c + 1] = _clip(hy, high[c + 1 - OBS_SIZE])
            obs[i, c + 2] = _clip(obs[i, 3 * k + 2], high[c + 2 - OBS_SIZE])
            c += 3
    if rotation:
        sf, cf = sincos(x[i, 0])
        st, ct = sincos(x[i, 2])
        obs[i, c + 0] = ct * cp
        obs[i, c + 1] = sf * st * cp - cf * sp
        obs[i, c + 2] = cf * st * cp + sf * sp
        obs[i, c + 3] = ct * sp
        obs[i, c + 4] = sf * st * sp + cf * cp
        obs[i, c + 5] = cf * st * sp - sf * cp
        obs[i, c + 6] = -st
        obs[i, c + 7] = sf * ct
        obs[i, c + 8] = cf * ct
        c += 9
    n = sine_count(coefs, i)
    t0 = step[i] * n_sub * dt
    for h in range(lookahead.shape[0]):
        t = t0 + lookahead[h]
        if custom[i]:
            dx, dy, dz = ahead[i, h, 0] - x[i, 6], ahead[i, h, 1] - x[i, 8], ahead[i, h, 2] - x[i, 10]
        else:
            dx = _ref_axis(n, coefs, i, 0, t) - x[i, 6]
            dy = _ref_axis(n, coefs, i, 1, t) - x[i, 8]
            dz = _ref_axis(n, coefs, i, 2, t) - x[i, 10]
        j = c + 3 * h
        hx, hy = _heading(cp, sp, dx, dy)
        obs[i, j] = _clip(hx, high[j - OBS_SIZE])
        obs[i, j + 1] = _clip(hy, high[j + 1 - OBS_SIZE])
        obs[i, j + 2] = _clip(dz, high[j + 2 - OBS_SIZE])
    c += 3 * lookahead.shape[0]
    if last_action:
        for k in range(prev_action.shape[1]):
            obs[i, c + k] = prev_action[i, k]
        c += prev_action.shape[1]
    if integral or heading_integral:
        bound = high[high.shape[0] - 1]  # (the integral's entries come last)
        for a in range(3):
            v = 0.0 if step[i] == 0 else err_int[i, a] + obs[i, a] * n_sub * dt
            err_int[i, a] = _clip(v, bound)
    if integral:
        for a in range(3):
            obs[i, c + a] = err_int[i, a]
        c += 3
    if heading_integral:
        hx, hy = _heading(cp, sp, err_int[i, 0], err_int[i, 1])
        obs[i, c] = _clip(hx, high[c - OBS_SIZE])
        obs[i, c + 1] = _clip(hy, high[c + 1 - OBS_SIZE])
        obs[i, c + 2] = err_int[i, 2]


@parallel_jit
def extend_observation(idx, x, step, n_sub, dt, coefs, custom, prev_action, heading, rotation, lookahead, ahead,
                       last_action, integral, heading_integral, err_int, high, obs):
    """extend_row of the envs ``idx``, on numba's threads."""
    for k in nb.prange(idx.shape[0]):
        extend_row(idx[k], x, step, n_sub, dt, coefs, custom, prev_action, heading, rotation, lookahead, ahead, last_action,
                   integral, heading_integral, err_int, high, obs)


env_step_serial = _serial_twin(env_step_kernel, "env_step_serial")
rollout_serial = _serial_twin(rollout_kernel, "rollout_serial")
extend_observation_serial = _serial_twin(extend_observation, "extend_observation_serial")


@jit
def _axis(n, c0, c1, a0, w0, p0, a1, w1, p1, a2, w2, p2, t):
    """One axis of a SineSum at time t (value, rate) from its first n sinusoids (n = 0..3, a
    constant where it is inlined).  The sinusoids after the first n must have zero amplitude:
    they would add exact zeros, so every n from there on gives the same bits."""
    v = c0 + c1 * t
    r = c1
    if n >= 1:
        s0, k0 = sincos(w0 * t + p0)
        v = v + a0 * s0
        r = r + a0 * w0 * k0
    if n >= 2:
        s1, k1 = sincos(w1 * t + p1)
        v = v + a1 * s1
        r = r + a1 * w1 * k1
    if n >= 3:
        s2, k2 = sincos(w2 * t + p2)
        v = v + a2 * s2
        r = r + a2 * w2 * k2
    return v, r


@jit
def sine_sum_row(coefs, i, step, j0, n_sub, dt, out):
    """References of vehicle i's SineSum trajectory (coefficients (N, 4, 11)) at substeps
    ``j0 .. n_sub`` of env step ``step`` (substep n_sub is the step's end): out[i, j] = values
    then rates, at time (step n_sub + j) dt (the arithmetic of start_substep_lane)."""
    n = sine_count(coefs, i)
    for j in range(j0, n_sub + 1):
        t = (step * n_sub + j) * dt
        for a in range(4):
            v, r = _axis(n, coefs[i, a, 0], coefs[i, a, 1], coefs[i, a, 2], coefs[i, a, 3], coefs[i, a, 4],
                         coefs[i, a, 5], coefs[i, a, 6], coefs[i, a, 7], coefs[i, a, 8], coefs[i, a, 9], coefs[i, a, 10],
                         t)
            out[i, j, a] = v
            out[i, j, 4 + a] = r


@jit
def _lane_axis(n, s, k, a, t):
    """Axis a of lane k's SineSum at time t into its R_REF1 rows (value, rate)."""
    r0 = R_COEF + AXIS_COEFFS * a
    c = _r6(s, r0, k)
    d = _r4(s, r0 + 6, k)
    v, r = _axis(n, c[0], c[1], c[2], c[3], c[4], c[5], d[0], d[1], d[2], d[3], s[_at(r0 + 10, k)], t)
    s[_at(R_REF1 + a, k)] = v
    s[_at(R_REF1 + 4 + a, k)] = r


@jit
def start_substep_lane(n, s, k, j, dt):
    """Lane k's references of substep j of the env step: the last end reference becomes the
    start one (R_REF), the end one (R_REF1) is its SineSum's, from its first n sinusoids (the
    axes written out: a loop would not be unrolled before vectorisation)."""
    _w4(s, R_REF, k, _r4(s, R_REF1, k))
    _w4(s, R_REF + 4, k, _r4(s, R_REF1 + 4, k))
    t = (s[_at(R_N0, k)] + j) * dt
    _lane_axis(n, s, k, 0, t)
    _lane_axis(n, s, k, 1, t)
    _lane_axis(n, s, k, 2, t)
    _lane_axis(n, s, k, 3, t)


@jit
def start_substep_block(s, nl, j, dt, n_sin):
    """start_substep_lane on lanes 0..nl-1, with the most sinusoids any of them uses (as a
    constant in each loop: a setpoint evaluates no sine, the built-in curves one per axis)."""
    if n_sin == 0:
        for k in range(nl):
            start_substep_lane(0, s, k, j, dt)
    elif n_sin == 1:
        for k in range(nl):
            start_substep_lane(1, s, k, j, dt)
    elif n_sin == 2:
        for k in range(nl):
            start_substep_lane(2, s, k, j, dt)
    else:
        for k in range(nl):
            start_substep_lane(N_SINES, s, k, j, dt)


@jit
def reset_memory(x, i, refs, gains, cc, mem):
    """Memory of vehicle i at the start of an episode: PID integrals zero, the previous desired
    roll and pitch set to the cascade's current ones (so the first desired-angle rates are zero)."""
    for k in range(mem.shape[1]):
        mem[i, k] = 0.0
    xs = load_state(x, i)
    tr = angle_trig(xs)
    out = cascade_law(LAW_FLC, error_features(xs, refs, i, 0), tr[1] * tr[3], 0.0, 0.0, True, gain_tuple(gains, 0, _ONES6),
                      _ZEROS6, _ZEROS6, load_cc(cc))
    mem[i, 0] = out[4]
    mem[i, 1] = out[5]


@jit
def reset_vehicle(i, x, mem, refs, coefs, custom, n_sub, dt, gains, cc, u_hover, u_scale, obs_low, obs_high, obs,
                  step, n_steps, episode_steps, prev_action, acc, codes, reload):
    """The compiled part of starting vehicle i's episode (its initial state in ``x[i, :12]``, its
    parameters, trajectory and disturbance already written), for every reset path: the rotors at
    the controller's hover thrust, the step counters (``episode_steps`` env steps), the previous
    action, the episode sums and the termination code cleared, the references of step 0 (from
    its SineSum coefficients unless ``custom[i]``, whose references the caller wrote), the
    cascade memory, the first observation; ``reload[i]`` set, so that the env kernel loads the
    vehicle anew."""
    for k in range(4):
        x[i, 12 + k] = u_hover[k]
    step[i] = 0
    n_steps[i] = episode_steps
    for k in range(prev_action.shape[1]):
        prev_action[i, k] = 0.0
    for k in range(acc.shape[1]):
        acc[i, k] = 0.0
    acc[i, 6] = math.cos(x[i, 0]) * math.cos(x[i, 2])  # (the smallest cos(tilt) so far)
    codes[i] = CODE_OK
    if not custom[i]:
        sine_sum_row(coefs, i, 0, 0, n_sub, dt, refs)
    reset_memory(x, i, refs, gains, cc, mem)
    observe(x, i, refs, 0, mem, u_hover, u_scale, obs_low, obs_high, obs)
    reload[i] = True
