"""The out-of-distribution suite: named groups of episodes, each beyond the training distribution.

Every shipped contender is trained or tuned on protocol v1 (``train.protocol.TRAINING``: the env's
default task, ``quad_env.TaskDistribution()``, on vehicles drawn by ``ParamRandomization()`` with
the paper's rotor).  Each group below changes the task, the vehicle or the env so that **every
episode of the group** lies beyond that distribution on at least one named axis
(``train.protocol.AXES``), by at least ``train.protocol.MARGIN`` (10 %) of the training bound:
``tests/test_protocol.py`` reads the distribution each shipped contender records and fails if a
group falls inside it.  Groups are fixed, seeded sets of episodes: group g uses the seeds
``SUITE_SEED + 10000 g ..``, which no training run, tuning run or other evaluation set uses
(training envs: ``seed + i`` from 0; held-out evaluation during training: 500000..; the
in-distribution test set: 1000000..; CMA-ES tuning: 3000000..; model selection's validation set:
5000000..).  Model mismatch is not told to the controller: the FLC and the PID keep the nominal
mass of the ``paper`` preset and the nominal rotor.  No model is selected on these groups.

    from train.suite import suite_episodes
    sets = suite_episodes(50)      # {group name: [Episode, ...]}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from quad_env.disturbance import ConstantWind
from quad_env.scenarios import ParamRandomization, Scenario, TaskDistribution
from quad_env.trajectory import Mixture, RandomEllipses, RandomFigureEights, RandomHelices, RandomSetpoints
from train.evaluate import Episode, episode_set
from train.protocol import Support, support

SUITE_SEED = 4_000_000
deg = math.radians
_NOMINAL = ParamRandomization(mass_scale=(1.0, 1.0), inertia_scale=(1.0, 1.0), drag_scale=(1.0, 1.0))
_TRAINING_VEHICLE = ParamRandomization()
#: faster than training: helices 1.2-2 rad/s, ellipses of 5-9 s, figure-eights of 4-7 s
_FAST = Mixture((RandomHelices(omega=(1.2, 2.0)), RandomEllipses(period=(5.0, 9.0)), RandomFigureEights(period=(4.0, 7.0))))
_SETPOINTS = Mixture((RandomSetpoints(),))


@dataclass(frozen=True)
class InitialErrors(TaskDistribution):
    """A TaskDistribution whose initial state is drawn beyond given sizes: the norm of the initial
    position error uniform in ``position_error`` (m, a direction uniform on the sphere), the yaw
    error's size in ``yaw_error`` (rad, either sign), the tilt in ``tilt`` (rad, in a uniform
    direction) and the norm of the attitude rates (dphi, dtheta, dpsi) in ``body_rate`` (rad/s, a
    uniform direction); None keeps the base draw (the TaskDistribution offsets).  The base task is
    drawn first, then these, from the same generator: a fixed seed gives a fixed episode.  (The
    vector env samples it on its Python path; training never draws it.)"""

    position_error: tuple[float, float] | None = None
    yaw_error: tuple[float, float] | None = None
    tilt: tuple[float, float] | None = None
    body_rate: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, high in (("position_error", 4.9), ("yaw_error", math.pi), ("tilt", deg(70)), ("body_rate", 20.0)):
            v = getattr(self, name)
            if v is not None:
                lo, hi = (float(x) for x in v)
                if not (0.0 <= lo <= hi <= high):
                    raise ValueError(f"InitialErrors {name} must be (low, high) with 0 <= low <= high <= {high:g}, got {v!r}")
                object.__setattr__(self, name, (lo, hi))
        for name, base in (("position_error", "position_offset"), ("yaw_error", "yaw_offset"), ("tilt", "attitude_offset")):
            if getattr(self, name) is not None and getattr(self, base) != 0:
                raise ValueError(f"InitialErrors {name} replaces the base draw: set {base} to 0, got {getattr(self, base)!r}")

    def sample(self, rng):
        import numpy as np

        base = super().sample(rng)
        x0 = np.array(base.initial_state)
        u = rng.random(6).tolist()
        g = rng.normal(size=6).tolist()

        def unit(v):
            n = math.sqrt(sum(a * a for a in v))
            return [a / max(n, 1e-12) for a in v]

        if self.position_error is not None:  # (the base offset is 0: x0 starts on the reference)
            lo, hi = self.position_error
            r, d = lo + (hi - lo) * u[0], unit(g[:3])
            for k, idx in enumerate((6, 8, 10)):
                x0[idx] += r * d[k]
        if self.yaw_error is not None:
            lo, hi = self.yaw_error
            x0[4] += (lo + (hi - lo) * u[1]) * (1.0 if u[2] < 0.5 else -1.0)
        if self.tilt is not None:
            lo, hi = self.tilt
            t, a = lo + (hi - lo) * u[3], 2 * math.pi * u[4]
            x0[0], x0[2] = t * math.cos(a), t * math.sin(a)
        if self.body_rate is not None:
            lo, hi = self.body_rate
            w, d = lo + (hi - lo) * u[5], unit(g[3:])
            x0[1], x0[3], x0[5] = w * d[0], w * d[1], w * d[2]
        return Scenario(self.name, base.trajectory, x0, base.disturbance, base.duration)

    def support_axes(self) -> dict[str, tuple[float, float]]:
        """The initial-state ranges of train.protocol's axes this task sets itself."""
        out = {}
        for name, axis in (("position_error", "position error"), ("yaw_error", "yaw error"), ("tilt", "tilt"),
                           ("body_rate", "body rate")):
            if getattr(self, name) is not None:
                out[axis] = getattr(self, name)
        return out


@dataclass(frozen=True)
class Group:
    """One out-of-distribution group: its task, its vehicle randomisation and env kwargs of its own."""

    name: str
    description: str
    task: TaskDistribution
    param_randomization: ParamRandomization = _TRAINING_VEHICLE
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def episodes(self, n: int, first_seed: int) -> list[Episode]:
        return episode_set(self.task, n, first_seed, self.param_randomization, env_kwargs=self.env_kwargs)

    def support(self) -> Support:
        """The ranges the group's episodes cover, on the axes of train.protocol."""
        return support(self.task, self.param_randomization, self.env_kwargs)


def _task(name: str, **changes: Any) -> TaskDistribution:
    return replace(TaskDistribution(), name=name, **changes)


def _errors(name: str, **changes: Any) -> InitialErrors:
    return InitialErrors(name=name, **changes)


#: the groups, in the order of the tables
GROUPS: tuple[Group, ...] = (
    Group("faster", "helices, ellipses and figure-eights 1.1-2x faster than any in training",
          _task("faster", trajectories=_FAST)),
    Group("larger-steps", "set-point steps of 1.5-3 m (training: up to 0.87 m)",
          _errors("larger-steps", trajectories=_SETPOINTS, position_offset=0.0, velocity_offset=0.0, position_error=(1.5, 3.0))),
    Group("yaw-offset", "initial yaw 60-180 deg off the reference (training: up to 30 deg)",
          _errors("yaw-offset", yaw_offset=0.0, yaw_error=(deg(60), deg(180)))),
    Group("position-offset", "initial position 1.2-2 m and velocity up to 1 m/s per axis off, on every trajectory family",
          _errors("position-offset", position_offset=0.0, velocity_offset=1.0, position_error=(1.2, 2.0))),
    Group("mass-up", "mass x1.35-1.6, not told to the controller (training: x0.8-1.2)", _task("mass-up"),
          replace(_NOMINAL, mass_scale=(1.35, 1.6))),
    Group("mass-down", "mass x0.55-0.7, not told to the controller", _task("mass-down"), replace(_NOMINAL, mass_scale=(0.55, 0.7))),
    Group("inertia", "inertia x1.5-2 on each axis (training: x0.8-1.2)", _task("inertia"), replace(_NOMINAL, inertia_scale=(1.5, 2.0))),
    Group("drag", "aerodynamic friction and drag x3-5 (training: x0.5-2)", _task("drag"), replace(_NOMINAL, drag_scale=(3.0, 5.0))),
    Group("slow-rotor", "rotor time constant 0.08 s (training: 0.05 s)", _task("slow-rotor"), env_kwargs={"motor_tau": 0.08}),
    Group("fast-rotor", "rotor time constant 0.02 s", _task("fast-rotor"), env_kwargs={"motor_tau": 0.02}),
    Group("strong-pulses", "a Gaussian pulse of amplitude 2-3 in every episode (training: up to 1.5, in a quarter)",
          _task("strong-pulses", disturbance_probability=1.0, pulse_probability=1.0, pulse_amplitude=(2.0, 3.0))),
    Group("wind", "a constant wind of 1.1 m/s^2 (1 along x, 0.5 along y) for the whole flight, no gusts",
          _task("wind"), env_kwargs={"disturbance": ConstantWind((1.0, 0.5, 0.0))}),
    Group("strong-gusts", "6-9 gusts of up to 3 m/s^2 in every episode (training: at most 4, of up to 1.5)",
          _task("strong-gusts", disturbance_probability=1.0, pulse_probability=0.0, gust_amplitude=3.0, gust_count=(6, 9))),
    Group("combined", "faster trajectories, mass x1.2-1.4, a 0.07 s rotor and gusts up to 2.5 m/s^2 in every episode",
          _task("combined", trajectories=_FAST, disturbance_probability=1.0, gust_amplitude=2.5),
          replace(_NOMINAL, mass_scale=(1.2, 1.4)), {"motor_tau": 0.07}),
    Group("long-flights", "the training task flown for 60 s (training: 10-s episodes)", _task("long-flights", duration=60.0)),
    Group("climbs", "helices climbing or descending at 0.8-1.2 m/s (training: -0.3 to 0.5 m/s)",
          _task("climbs", trajectories=Mixture((RandomHelices(climb_rate=(0.8, 1.2)),
                                                RandomHelices(climb_rate=(-1.2, -0.8), z0=(10.0, 14.0)))))),
    Group("manoeuvres", "set-points 3-4 m away with a heading change of 120-180 deg, from rest",
          _errors("manoeuvres", trajectories=_SETPOINTS, position_offset=0.0, velocity_offset=0.0, yaw_offset=0.0,
                  position_error=(3.0, 4.0), yaw_error=(deg(120), deg(180)))),
    Group("upsets", "starts tilted 25-40 deg and spinning at 1-2.5 rad/s (training: up to 14 deg, at rest)",
          _errors("upsets", attitude_offset=0.0, tilt=(deg(25), deg(40)), body_rate=(1.0, 2.5))),
)  # fmt: skip
GROUP_NAMES = tuple(g.name for g in GROUPS)


def suite_episodes(n: int, groups: tuple[Group, ...] = GROUPS) -> dict[str, list[Episode]]:
    """``n`` episodes of each group, group g seeded from ``SUITE_SEED + 10000 g``."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive number of episodes per group, got {n!r}")
    return {g.name: g.episodes(n, SUITE_SEED + 10_000 * k) for k, g in enumerate(groups)}
