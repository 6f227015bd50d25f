"""Flights of a vector env as :class:`~quad_env.simulate.FlightLog` objects, at the dt resolution."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from gymnasium.vector import VectorWrapper

from quad_env._validation import check_integer, check_memory
from quad_env.core import TRACE_SIZE
from quad_env.disturbance import Disturbance
from quad_env.envs.batch import EPISODE_METRICS, NONFINITE_ACTION_REASON
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.simulate import FlightLog, compute_metrics
from quad_env.trajectory import SineSum, reference_table

#: the most dt steps of one recorded flight, and the memory each takes while recorded and logged
#: (bytes; measured: 11.5 GB for a flight of 10,000,000 dt steps)
MAX_RECORDED_STEPS = 2_000_000
RECORDED_BYTES_PER_STEP = 1200


class FlightRecorder(VectorWrapper):
    """Record every flight of a :class:`QuadFLCVectorEnv` as a :class:`~quad_env.FlightLog`.

    The env records the state of each env after every ``dt`` plant step (whatever the decimation),
    so a log holds what ``quad_env.simulate`` logs: states, references, commanded and applied
    U1..U4, desired roll and pitch and the disturbance, every ``dt``; ``quad_env.plotting`` draws
    it (``plot_flight``).  Observations, rewards and flags pass through unchanged.

    * When an episode ends, its log is in ``info["flight"]`` (an object array over envs, None
      where no episode ended; its mask ``info["_flight"]`` is ``terminated | truncated``) and is
      appended to :attr:`flights` (the newest ``buffer_length``).
    * :meth:`flight` gives env ``i``'s flight so far.
    * A log's ``metrics`` are :func:`~quad_env.compute_metrics` of it; a finished flight's also
      hold the env's ``episode_metrics`` (``metrics["env_metrics"]``: the scoreboard's
      failure-charged ISE, effort, ...) and ``metrics["termination_reason"]``.
    * A flight that left the limits ends at the ``dt`` step that left them, with ``diverged_at``
      set; a flight ended by a non-finite action ends at the last state reached.
    * A reset whose episodes are longer than :data:`MAX_RECORDED_STEPS` dt steps (a tiny ``dt``),
      or would all together take more memory than is available, raises ValueError before
      anything is recorded.

    Args:
        env: a :class:`QuadFLCVectorEnv` (``gym.make_vec("QuadFLC-v0", vectorization_mode="vector_entry_point")``
            or the class itself).
        controller: the name written into each log's ``controller`` field.
        buffer_length: how many finished flights :attr:`flights` keeps (>= 1).

    Example::

        venv = FlightRecorder(QuadFLCVectorEnv(num_envs=4, scenario="paper-helix"), controller="flc")
        obs, _ = venv.reset(seed=0)
        while len(venv.flights) < 4:
            obs, reward, terminated, truncated, info = venv.step(np.zeros((4, 6)))  # the paper FLC
        quad_env.plotting.plot_flight(venv.flights[0])
    """

    def __init__(self, env, controller: str = "policy", buffer_length: int = 100) -> None:
        if not isinstance(env.unwrapped, QuadFLCVectorEnv):
            raise TypeError(f"env must be a QuadFLCVectorEnv (or a wrapper of one), got {type(env.unwrapped).__name__}")
        if not isinstance(controller, str):
            raise TypeError(f"controller must be a str, got {type(controller).__name__} {controller!r}")
        super().__init__(env)
        self.controller = controller
        self.flights: deque[FlightLog] = deque(maxlen=check_integer("buffer_length", buffer_length, low=1))
        self._batch = env.unwrapped._batch
        self._batch.record_substeps()
        self._config = env.unwrapped.config
        self._recording: list[_Recording | None] = [None] * self.num_envs
        self._restart = np.zeros(self.num_envs, dtype=bool)  # (ended last step: the next step resets them)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._check_size()
        self._recording = [_Recording(self._batch, i) for i in range(self.num_envs)]
        self._restart[:] = False
        return obs, info

    def step(self, actions):
        if self._recording[0] is None:
            return self.env.step(actions)  # (the env refuses a step before reset)
        obs, reward, terminated, truncated, info = self.env.step(actions)
        trace = self._batch.trace
        done = terminated | truncated
        for i in range(self.num_envs):
            if self._restart[i]:  # (this step reset env i: its new flight starts here)
                self._recording[i] = _Recording(self._batch, i)
            elif not (terminated[i] and info["termination_reason"][i] == NONFINITE_ACTION_REASON):
                self._recording[i].add(trace[i])
        ended = np.nonzero(done)[0]
        flights = np.full(self.num_envs, None, dtype=object)
        for i in ended:
            log = self.flight(i)
            log.metrics["env_metrics"] = {k: float(info[k][i]) for k in EPISODE_METRICS}
            log.metrics["termination_reason"] = str(info["termination_reason"][i])
            flights[i] = log
            self.flights.append(log)
        info["flight"], info["_flight"] = flights, done.copy()
        self._restart = done.copy()
        return obs, reward, terminated, truncated, info

    def _check_size(self) -> None:
        """Refuse (ValueError naming dt) episodes whose recording would exceed MAX_RECORDED_STEPS dt
        steps, or all together the memory available, before a step is recorded."""
        b, cfg = self._batch, self._config
        steps = b.n_steps * cfg.decimation  # (dt steps of each env's episode)
        longest = int(steps.max())
        if longest > MAX_RECORDED_STEPS:
            i = int(steps.argmax())
            name = b.scenarios[i].name if b.scenarios[i] is not None else cfg.task.name
            raise ValueError(f"dt = {cfg.dt:g} s: the flight of {name!r} ({longest * cfg.dt:g} s) is {longest:,} dt steps; "
                             f"a recorded flight holds at most {MAX_RECORDED_STEPS:,} (about {RECORDED_BYTES_PER_STEP} bytes "
                             f"each): use dt >= {longest * cfg.dt / MAX_RECORDED_STEPS:.3g} s")
        check_memory(float(steps.sum()) * RECORDED_BYTES_PER_STEP, f"recording {self.num_envs} flights of {longest:,} dt steps",
                     "record fewer or shorter flights, or use a longer dt")

    def flight(self, i: int) -> FlightLog:
        """Env ``i``'s flight since its last reset (or, once it ended, until its next one)."""
        i = check_integer("i", i, low=0, high=self.num_envs - 1)
        rec = self._recording[i]
        if rec is None:
            raise RuntimeError("FlightRecorder.flight() called before reset()")
        log = rec.log(self.controller, self._config)
        log.metrics = compute_metrics(log)
        return log


class _Recording:
    """One env's flight from its substep trace (quad_env.core.TRACE_SIZE), taken at reset."""

    def __init__(self, batch, i: int) -> None:
        self.x0 = batch.x[i].copy()
        scenario = batch.scenarios[i]
        # a task drawn by the compiled sampler is in the batch's arrays only
        self.scenario = scenario.name if scenario is not None else batch.cfg.task.name
        self.trajectory = scenario.trajectory if scenario is not None else SineSum(batch.coefs[i].copy(), "drawn")
        self.terms = batch.terms[i].copy()
        self.rows: list[np.ndarray] = []

    def add(self, trace: np.ndarray) -> None:
        self.rows.append(trace.copy())

    def log(self, controller: str, config: Any) -> FlightLog:
        trace = np.concatenate(self.rows) if self.rows else np.zeros((0, TRACE_SIZE))
        live = trace[:, 22] != 0.0
        left = not live.all()
        k = int(np.argmin(live)) + 1 if left else len(trace)  # the dt steps logged: to the one that left the limits
        trace = trace[:k]
        t = np.arange(k + 1) * config.dt
        refs = reference_table(self.trajectory, t)  # (x_d, y_d, z_d, psi_d) and their rates, as simulate() logs them
        states = np.concatenate([self.x0[None], trace[:, :16]])
        disturbance = _Terms(self.terms)
        return FlightLog(
            scenario=self.scenario, controller=controller, dt=config.dt, t=t, state=states[:, :12],
            reference=refs[:, :4], reference_rate=refs[:, 4:], U=trace[:, 16:20], U_applied=states[:, 12:16],
            desired_angles=trace[:, 20:22], disturbance=disturbance(t),
            diverged_at=float(t[-1]) if left else None,
            disturbance_window=disturbance.active_window(), hover_thrust=float(config.u_hover[0]),
            disturbance_windows=tuple(disturbance.active_windows()),
        )


class _Terms(Disturbance):
    """A disturbance given by its compiled terms (what a recorded env flew)."""

    def __init__(self, table: np.ndarray) -> None:
        self.table = table

    def terms(self) -> np.ndarray:
        return self.table
