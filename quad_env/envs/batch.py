"""The state of N envs and their step, shared by QuadFLCEnv (N = 1) and QuadFLCVectorEnv.

One ``EnvBatch.step`` is one call of the compiled core for all N envs (which also evaluates the
built-in trajectories and, from PARALLEL_MIN envs on, restarts the envs the vector env
autoresets); ``EnvBatch.reset_envs`` resets many envs in one compiled call when their task is a
TaskDistribution the compiled sampler covers.  Per-env Python runs only for the other resets
(and reset options) and for user trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from quad_env._validation import check_reset_options
from quad_env.cascade import MEM_SIZE
from quad_env.core import (
    ACC_SIZE,
    CODE_NAMES,
    EFFORT_CAP,
    OBS_SIZE,
    SPIN_CAP,
    TRACE_SIZE,
    block_scratch,
    clear_step_outputs,
    env_step_kernel,
    env_step_serial,
    episode_table,
    extend_observation,
    extend_observation_serial,
    observe,
    reset_vehicle,
    termination_penalty,
)
from quad_env.disturbance import KIND_NONE, TERM_SIZE, checked_terms
from quad_env.dynamics import LAG_STATE_SIZE, PARALLEL_MIN
from quad_env.envs.config import EnvConfig
from quad_env.params import QuadParams
from quad_env.scenarios import Scenario
from quad_env.task_kernel import PARALLEL_RESETS, TaskCode, env_step_parallel, reset_sampled, reset_sampled_parallel
from quad_env.trajectory import AXIS_COEFFS, SineSum, check_trajectory, reference_table

NONFINITE_ACTION_REASON = "non_finite_action"
REWARD_TERMS = ("reward_position", "reward_yaw", "reward_effort", "reward_smoothness", "reward_termination", "reward_tilt",
                "reward_spin", "reward_position_abs")
#: episode metrics reported at the end of each episode (see QuadFLCEnv's docstring and
#: quad_env.core.episode_table); ``ise_position`` and ``rmse_position`` charge a failure
EPISODE_METRICS = ("ise_x", "ise_y", "ise_z", "ise_psi", "ise_position", "ise_position_flown", "iae_position",
                   "rmse_position", "effort", "max_tilt_deg", "duration", "time_charged", "failed")  # fmt: skip
RESET_OPTIONS = ("scenario", "initial_state", "params")
#: reason by termination code (CODE_OK: none), as a NumPy string array (cheaper to make than an object one)
_REASON_NAMES = [CODE_NAMES.get(c, "") for c in range(max(CODE_NAMES) + 1)]
_REASONS = np.array(_REASON_NAMES, dtype=f"<U{max(len(r) for r in [*_REASON_NAMES, NONFINITE_ACTION_REASON])}")


class EnvBatch:
    """N envs of one configuration.  ``generators`` gives the envs' generators as the numba typed
    list the compiled resets read (reset_envs, and step's autoresets); the vector env passes it,
    and from PARALLEL_MIN envs on it is required."""

    def __init__(self, config: EnvConfig, n: int, generators: Callable[[], object] | None = None) -> None:
        self.cfg = config
        self.n = n
        d = config.decimation
        self.x = np.zeros((n, LAG_STATE_SIZE))
        self.mem = np.zeros((n, MEM_SIZE))
        self.step_idx = np.zeros(n, dtype=np.int64)
        self.n_steps = np.ones(n, dtype=np.int64)
        self.p = np.tile(config.params.to_array(), (n, 1))
        self.terms = np.zeros((n, 1, TERM_SIZE))
        self.terms[:, :, 0] = KIND_NONE
        self.coefs = np.zeros((n, 4, AXIS_COEFFS))
        # envs changed since the kernel last held them in its scratch (see quad_env.core.env_step_kernel)
        self.reload = np.ones(n, dtype=np.bool_)
        self.custom: list[object | None] = [None] * n
        # envs the compiled resets do not cover (a user trajectory, or a vehicle from reset options)
        self.python_reset = np.zeros(n, dtype=np.bool_)
        self.refs = np.zeros((n, d + 1, 8))
        self.prev_action = np.zeros((n, config.action_size))
        self.obs = np.zeros((n, config.observation_size))
        self.codes = np.zeros(n, dtype=np.int64)
        self.trunc = np.zeros(n, dtype=np.bool_)
        self.term = np.zeros(n, dtype=np.bool_)
        self.t = np.zeros(n)  # the env time after the last step (s)
        self.acc = np.zeros((n, ACC_SIZE))  # the episode sums (quad_env.core.episode_table)
        self.scenarios = np.full(n, None, dtype=object)  # each env's Scenario (None: drawn by the compiled sampler)
        self.vehicle: list[QuadParams] = [config.params] * n
        self.cc = config.cascade.constants(config.dt)
        self.parallel = n >= PARALLEL_MIN  # (the step kernel runs the blocks on numba's threads)
        if self.parallel and generators is None:
            raise ValueError(f"EnvBatch of {n} envs (>= {PARALLEL_MIN}) needs the generators of its envs")
        self.generators = generators
        self.log_gain_range = math.log(config.gain_range)
        self.u_hover = config.u_hover
        self.limits = config.limits
        self.max_steps: int | None = None  # an outer cap on episode length (env steps)
        self.obs_low, self.obs_high = observation_bounds()  # (the paper's entries, which the kernels write)
        # the appended entries (config.observation: quad_env.envs.config.ObservationFeatures)
        features = config.observation
        self.extended = config.observation_size > OBS_SIZE
        self._extension = (features.heading_frame, features.rotation_matrix, np.array(features.lookahead, dtype=np.float64),
                           features.last_action, features.error_integral, features.heading_integral,
                           features.high(config.action_size))
        self.err_int = np.zeros((n, 3))  # the world-frame position-error integral (ObservationFeatures.error_integral)
        self._ahead = np.zeros((n, len(features.lookahead), 3))  # user trajectories' lookahead references
        self._all = np.arange(n, dtype=np.int64)
        self.gains = np.ascontiguousarray(config.base_gains[None])  # (1, 6, 3): one gain set for all envs
        self._custom_idx: list[int] = []
        self.is_custom = np.zeros(n, dtype=np.bool_)
        w = config.reward_weights
        self.weights = np.array([w.position, w.yaw, w.effort, w.smoothness, w.termination, w.tilt, w.spin, w.position_abs])
        self.rates = config.rate_params
        self.reward = np.zeros(n)
        self.reward_terms = np.zeros((len(REWARD_TERMS), n))
        self.scratch = block_scratch(n)
        self.trace = np.zeros((0, 0, TRACE_SIZE))  # (record_substeps)
        # the compiled sampler of the task distribution (None: resets run the Python path)
        self.task_code = TaskCode.of(config.task) if config.param_randomization is None else None
        if self.task_code is not None:
            self._grow_terms(self.task_code.max_terms)
        self._sample_scratch = np.zeros((n, 9))  # (a row per env: the parallel resets)

    # reset -------------------------------------------------------------------------------------
    def reset_env(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Reset env ``i`` (``options``: see QuadFLCEnv.reset).  The options are checked, and the
        scenario, vehicle, disturbance terms and user references computed, before anything of the
        batch changes: a reset that raises leaves the env as it was."""
        cfg = self.cfg
        scenario, vehicle, x0 = check_reset_options(options, RESET_OPTIONS, cfg.dt)
        if scenario is None:
            scenario = cfg.task if isinstance(cfg.task, Scenario) else cfg.task.sample(rng)
        if vehicle is None:
            vehicle = cfg.params if cfg.param_randomization is None else cfg.param_randomization.sample(cfg.params, rng)
        if x0 is None:
            x0 = scenario.initial_state
        disturbance = cfg.disturbance if cfg.disturbance is not None else scenario.disturbance
        terms = checked_terms(disturbance, f"scenario {scenario.name!r} disturbance terms()")
        traj = check_trajectory(scenario.trajectory)
        custom = None if isinstance(traj, SineSum) else traj
        # (the custom references of step 0 are read at step 0)
        custom_refs = None if custom is None else reference_table(custom, np.arange(cfg.decimation + 1) * cfg.dt)
        self.scenarios[i] = scenario
        if vehicle is not self.vehicle[i]:  # (the rows start as config.params)
            self.p[i] = vehicle.to_array()
        self.vehicle[i] = vehicle
        self.x[i, :12] = x0
        self.coefs[i] = 0.0 if custom is not None else traj.coefficients
        self.custom[i] = custom
        if self.is_custom[i] != (custom is not None):
            self.is_custom[i] = custom is not None
            self._custom_idx = list(np.nonzero(self.is_custom)[0])
        self.python_reset[i] = custom is not None or vehicle is not cfg.params
        self._grow_terms(len(terms))
        self.terms[i] = 0.0
        self.terms[i, :, 0] = KIND_NONE
        self.terms[i, : len(terms)] = terms
        self.step_idx[i] = 0
        if custom_refs is not None:
            self.refs[i] = custom_refs
        reset_vehicle(i, self.x, self.mem, self.refs, self.coefs, self.is_custom, cfg.decimation, cfg.dt, self.gains,
                      self.cc, self.u_hover, cfg.u_scale, self.obs_low, self.obs_high, self.obs, self.step_idx,
                      self.n_steps, self._episode_steps(scenario.duration), self.prev_action, self.acc, self.codes,
                      self.reload)
        if self.extended:
            self.extend_obs(np.array([i], dtype=np.int64))

    def _episode_steps(self, duration: float) -> int:
        """Env steps of an episode of ``duration`` s (at least one; capped by max_steps)."""
        n = max(1, int(round(duration / self.cfg.dt_env)))
        return n if self.max_steps is None else min(n, self.max_steps)

    def _grow_terms(self, k: int) -> None:
        if k > self.terms.shape[1]:
            grown = np.zeros((self.n, k, TERM_SIZE))
            grown[:, :, 0] = KIND_NONE
            grown[:, : self.terms.shape[1]] = self.terms
            self.terms = grown

    def reset_envs(self, idx: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Reset envs ``idx`` (no options), env i drawing from ``rngs[i]``: in one compiled call for
        the envs whose task the compiled sampler covers (quad_env.task_kernel; ``self.generators()``
        gives the generators as the typed list it reads), one by one in Python for the others.
        The two paths draw the same tasks."""
        cfg = self.cfg
        tc = self.task_code
        idx = np.asarray(idx, dtype=np.int64)
        slow = self.python_reset[idx] if tc is not None else np.ones(len(idx), dtype=np.bool_)
        if slow.any():
            for i in np.sort(idx[slow]).tolist():
                self.reset_env(i, rngs[i])
            idx = idx[~slow]
        if not len(idx):
            return
        n_steps = self._episode_steps(cfg.task.duration)
        self.scenarios[idx] = None  # (drawn into the arrays; not built as an object)
        kernel = reset_sampled_parallel if len(idx) >= PARALLEL_RESETS else reset_sampled
        kernel(idx, self.generators(), tc.constants, tc.family_codes, tc.family_ranges, tc.cumulative_weights, n_steps, self.x,
               self.u_hover, self.coefs, self.reload, self.terms, self.step_idx, self.n_steps, self.prev_action, self.acc,
               self.codes, self._sample_scratch, self.mem, self.refs, self.is_custom, cfg.decimation, cfg.dt, self.gains,
               self.cc, cfg.u_scale, self.obs_low, self.obs_high, self.obs)
        if self.extended:
            self.extend_obs(idx)

    def extend_obs(self, idx: np.ndarray) -> None:
        """The appended observation entries (config.observation) of envs ``idx``, after their
        paper entries are written (once per env step: the error integral advances), in the
        compiled core (quad_env.core.extend_row); the lookahead references of envs flying a user
        trajectory are evaluated here first."""
        cfg = self.cfg
        heading, rotation, lookahead, last_action, integral, heading_integral, high = self._extension
        if len(lookahead) and self._custom_idx:
            for i in set(self._custom_idx).intersection(np.asarray(idx).tolist()):
                self._ahead[i] = reference_table(self.custom[i], self.step_idx[i] * cfg.decimation * cfg.dt + lookahead)[:, :3]
        kernel = extend_observation if len(idx) >= PARALLEL_MIN else extend_observation_serial
        kernel(idx, self.x, self.step_idx, cfg.decimation, cfg.dt, self.coefs, self.is_custom, self.prev_action, heading, rotation,
               lookahead, self._ahead, last_action, integral, heading_integral, self.err_int, high, self.obs)

    # step --------------------------------------------------------------------------------------
    def _fill_custom_refs(self) -> None:
        """References of the current env step of the envs flying user trajectories (the built-in
        ones are evaluated inside the step kernel)."""
        for i in self._custom_idx:
            self._custom_refs(i)

    def _custom_refs(self, i: int) -> None:
        d = self.cfg.decimation
        times = (self.step_idx[i] * d + np.arange(d + 1)) * self.cfg.dt
        self.refs[i] = reference_table(self.custom[i], times)

    def new_outputs(self) -> None:
        """Give the next step new output arrays (observations, rewards, reward terms, termination
        and time-limit flags, env times), so that the ones the last step returned stay the caller's."""
        self.obs = np.empty_like(self.obs)
        self.reward = np.empty_like(self.reward)
        self.reward_terms = np.empty_like(self.reward_terms)
        self.trunc = np.empty_like(self.trunc)
        self.term = np.empty_like(self.term)
        self.t = np.empty_like(self.t)

    def step(self, action: np.ndarray, bad_action: np.ndarray | None = None, autoreset: np.ndarray | None = None,
             rngs: list[np.random.Generator] | None = None):
        """Advance all envs.  ``action`` (N, A) is finite; the kernel clips it to [-1, 1] as it
        reads it and never writes it.  ``bad_action`` marks envs whose action was non-finite (they
        do not move and terminate).  ``autoreset`` (N,) marks envs to restart instead (the vector
        env's next-step autoreset: they ended last step; env i draws from ``rngs[i]``): their
        action is ignored and they report their first observation, reward 0, zero reward terms,
        time 0 and neither flag.  Returns (reward, terminated, truncated, reward terms (7, N) in
        REWARD_TERMS order); the batch writes these arrays again at the next step (see
        new_outputs)."""
        cfg = self.cfg
        if self._custom_idx:
            self._fill_custom_refs()
        resetting = np.nonzero(autoreset)[0] if autoreset is not None else ()
        if len(resetting) and bad_action is not None:
            bad_action[resetting] = False
        bad = bad_action is not None and bool(bad_action.any())
        if bad:
            held = (self.x[bad_action].copy(), self.mem[bad_action].copy(), self.acc[bad_action].copy(),
                    self.prev_action[bad_action].copy())
        args = (self.x, self.mem, self.step_idx, self.n_steps, self.coefs, self.is_custom, self.refs, self.p, self.reload,
                self.terms, self.gains, action, self.prev_action, cfg.mode, self.cc, cfg.dt, cfg.decimation, self.u_hover,
                cfg.u_scale, cfg.residual_scale, self.log_gain_range, self.limits, self.obs_low, self.obs_high,
                self.weights, self.rates, self.obs, self.reward, self.reward_terms, self.codes, self.term, self.trunc, self.t,
                self.acc, self.scratch, self.trace)
        if self.parallel and len(resetting) and self.task_code is not None:
            # the same call restarts the resetting envs the compiled sampler covers
            tc = self.task_code
            slow = self.python_reset[resetting]
            fast = resetting[~slow]
            env_step_parallel(*args, fast, self.generators(), tc.constants, tc.family_codes, tc.family_ranges,
                              tc.cumulative_weights, self._episode_steps(cfg.task.duration), self._sample_scratch)
            self.scenarios[fast] = None  # (drawn into the arrays; not built as an object)
            resetting = resetting[slow]
        elif self.parallel:
            env_step_kernel(*args)
        else:
            env_step_serial(*args)
        terminated = self.term
        if bad:
            self.x[bad_action], self.mem[bad_action], self.acc[bad_action], self.prev_action[bad_action] = held
            self.reload |= bad_action
            self.reward_terms[:, bad_action] = 0.0
            for i in np.nonzero(bad_action)[0]:
                # the env does not move: every dt from this step's first on is charged (the
                # kernel has counted this step in step_idx)
                charged = (self.n_steps[i] - self.step_idx[i] + 1) * cfg.decimation
                self.reward_terms[4, i] = termination_penalty(charged, cfg.dt, self.weights, self.limits)
                self.reward[i] = self.reward_terms[4, i]
                self.acc[i, 8] = charged
                observe(self.x, i, self.refs, 0, self.mem, self.u_hover, cfg.u_scale, self.obs_low, self.obs_high, self.obs)
            terminated |= bad_action
            self.trunc[bad_action] = False
        if len(resetting):  # the resets the kernel did not do
            self.reset_envs(resetting, rngs)
            clear_step_outputs(resetting, self.reward, self.reward_terms, terminated, self.trunc, self.t)
        if self.extended:
            self.extend_obs(self._all)
        return self.reward, terminated, self.trunc, self.reward_terms

    def record_substeps(self, on: bool = True) -> None:
        """From the next step on, ``self.trace`` (N, decimation, TRACE_SIZE) holds the state of every
        env after each dt of the last step (quad_env.core.TRACE_SIZE; for figures at the dt
        resolution whatever the decimation); ``on=False`` stops it."""
        self.trace = np.zeros((self.n, self.cfg.decimation, TRACE_SIZE) if on else (0, 0, TRACE_SIZE))

    # reporting ---------------------------------------------------------------------------------
    def termination_reason(self, i: int, bad_action: bool = False) -> str:
        if bad_action:
            return NONFINITE_ACTION_REASON
        return CODE_NAMES.get(int(self.codes[i]), "")

    def termination_reasons(self, terminated: np.ndarray, bad_action: np.ndarray | None) -> np.ndarray:
        """``termination_reason`` of every env as a NumPy string array ("" where not terminated)."""
        reasons = np.zeros(self.n, dtype=_REASONS.dtype)
        ended = np.nonzero(terminated)[0]
        reasons[ended] = _REASONS[self.codes[ended]]
        if bad_action is not None:
            reasons[bad_action & terminated] = NONFINITE_ACTION_REASON
        return reasons

    def metrics_table(self, idx: np.ndarray) -> np.ndarray:
        """The episode metrics (EPISODE_METRICS order) of envs ``idx`` as a (13, N) table, zeros in
        the other columns (see quad_env.core.episode_table); the sums at the dt resolution."""
        idx = np.asarray(idx, dtype=np.int64)
        table = np.zeros((len(EPISODE_METRICS), self.n))
        episode_table(self.acc, self.cfg.dt, self.cfg.max_position_error, idx, idx, table)
        return table

    def episode_metrics(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """The same metrics as a dict of arrays over ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        table = np.empty((len(EPISODE_METRICS), len(idx)))
        episode_table(self.acc, self.cfg.dt, self.cfg.max_position_error, idx, np.arange(len(idx)), table)
        return dict(zip(EPISODE_METRICS, table))


#: Python objects of one env beyond its batch's arrays (its generator, typed-list entry, object-array
#: entries and the vector env's per-env arrays; measured: 8.5 kB per env of a default vector env
#: of 20,000, of which 3.3 kB are the batch's arrays)
OBJECT_BYTES_PER_ENV = 6 * 1024


def batch_bytes(config: EnvConfig, n: int) -> int:
    """The estimated memory (bytes) of ``n`` envs of ``config`` in a vector env: the arrays of an
    EnvBatch (from their shapes in a one-env batch; the kernels' scratch per block of BLOCK envs)
    plus OBJECT_BYTES_PER_ENV each.  Nothing of ``n`` envs is allocated."""
    from quad_env.core import BLOCK

    one = EnvBatch(config, 1)
    arrays = sum(v.nbytes for k, v in vars(one).items() if isinstance(v, np.ndarray) and k != "scratch")
    return int(n * (arrays + OBJECT_BYTES_PER_ENV) + -(-n // BLOCK) * one.scratch.nbytes)


def reward_lower_bound(config: EnvConfig, episode_duration: float) -> float:
    """The lowest reward one env step can return, for an episode of ``episode_duration`` s: every
    dt of the step at its caps (position error at ``max_position_error``, yaw error pi, effort
    EFFORT_CAP, roll and pitch at ``max_tilt``, spin SPIN_CAP, the action jumping from -1 to +1 in every entry) plus the termination charge of
    the whole episode.  Rewards are never positive; the bound holds by construction (each term is
    capped in the kernel, the limits are checked after every dt)."""
    w = config.reward_weights
    e2 = config.max_position_error**2
    per_dt = (w.position * e2 + w.yaw * math.pi**2 + w.effort * EFFORT_CAP + w.tilt * 2.0 * config.max_tilt**2
              + w.spin * SPIN_CAP + w.position_abs * config.max_position_error)
    charge = w.position * e2 + w.position_abs * config.max_position_error
    return -(config.dt_env * (per_dt + w.smoothness * 4.0 * config.action_size) + w.termination * charge * episode_duration)


def observation_bounds(config: EnvConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Finite bounds of each observation entry (the env's table) of an env of ``config`` (None:
    the paper's 23 entries); observations are clipped to them."""
    pi = math.pi
    high = np.array([100.0] * 3 + [100.0] * 3 + [pi, 100.0] + [pi, pi] + [100.0, 100.0] + [1.0, 1.0]
                    + [pi / 2, pi / 2] + [1000.0] * 4 + [100.0] * 3)
    if config is not None:
        high = np.concatenate([high, config.observation.high(config.action_size)])
    return -high, high
