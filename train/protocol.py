"""The benchmark protocol: one published training distribution, and the axes that tell whether an
evaluation set lies inside it.

**Protocol v1.**  Every shipped learned model is trained, and every shipped tuned gain set is
tuned, on :data:`TRAINING`: the env's default random task (``quad_env.TaskDistribution()``:
set-points, helices, ellipses and figure-eights; initial offsets up to 0.5 m, 0.3 m/s, 10 deg of
tilt and 30 deg of yaw; 10-s episodes; gusts and pulses in half of them) on vehicles drawn by
``quad_env.ParamRandomization()`` (mass and inertia x0.8-1.2, drag x0.5-2) with the paper's rotor
time constant of 0.05 s, scored by the env's default reward (:data:`OBJECTIVE`).  A contender
records the distribution it was trained or tuned on whole in its JSON
(``training_distribution``); :func:`protocol_of` reads it back and names the protocol, or
``None`` for anything else, which the tables mark.

**Tiers** (``train/compare.py``): (a) the in-distribution test set, :data:`TRAINING` on seeds of
its own; (b) the out-of-distribution suite (``train/suite.py``), every group of which lies beyond
:data:`TRAINING` on at least one named axis (:data:`AXES`) by :data:`MARGIN`, which
:func:`beyond` checks from the objects themselves; (c) the paper's four scenarios.

    from train.protocol import TRAINING
    TRAINING.episodes(100, first_seed=1_000_000)      # 100 in-distribution episodes
    TRAINING.env_kwargs()                             # QuadFLC-v0 kwargs of the distribution
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from quad_env.disturbance import ConstantWind
from quad_env.params import QuadParams
from quad_env.scenarios import ParamRandomization, TaskDistribution
from quad_env.trajectory import Mixture, RandomEllipses, RandomFigureEights, RandomHelices, RandomSetpoints

PROTOCOL = "v1"
#: what every contender is trained or tuned to minimise: minus the env's return at its default
#: reward weights (quad_env.envs.config.RewardWeights()), whose terms the learners may add shaping to
OBJECTIVE = ("minus the env's return at the default reward weights: the failure-charged ISE of the position error, plus "
             "0.1 x the yaw ISE, plus 0.01 x the control effort, plus 0.01 x the action change (zero for a fixed gain set)")
#: the relative margin by which an out-of-distribution group lies beyond the training range of its axis
MARGIN = 0.1


@dataclass(frozen=True)
class TrainingDistribution:
    """What a contender is trained or tuned on: a task distribution, a vehicle randomisation about
    the ``params`` preset, and a range of the rotor time constant (drawn per episode; a single
    value: fixed), under a name and a version."""

    name: str
    task: TaskDistribution = field(default_factory=TaskDistribution)
    vehicle: ParamRandomization = field(default_factory=ParamRandomization)
    motor_tau: tuple[float, float] = (0.05, 0.05)
    params: str = "paper"
    objective: str = OBJECTIVE

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.motor_tau)
        if not (0.0 < lo <= hi <= 1.0):
            raise ValueError(f"TrainingDistribution motor_tau must be (low, high) with 0 < low <= high <= 1 s, got {self.motor_tau!r}")
        object.__setattr__(self, "motor_tau", (lo, hi))

    def env_kwargs(self) -> dict[str, Any]:
        """The QuadFLC-v0 kwargs of the distribution (a fixed rotor time constant as ``motor_tau``;
        a range needs the training wrapper ``RotorRandomization``, see :meth:`wrappers`)."""
        kw: dict[str, Any] = {"scenario": self.task, "params": self.params, "param_randomization": self.vehicle}
        if self.motor_tau[0] == self.motor_tau[1] and self.motor_tau[0] != QuadParams.paper().motor_tau:
            kw["motor_tau"] = self.motor_tau[0]
        return kw

    def wrappers(self) -> dict[str, Any]:
        """The training wrappers (train/features.py) the distribution needs: the rotor range, if any."""
        return {} if self.motor_tau[0] == self.motor_tau[1] else {"motor_tau": list(self.motor_tau)}

    def env_section(self) -> dict[str, Any]:
        """The JSON-able ``env`` entries of the distribution, as a hyperparameter file writes them."""
        from train.config import task_section

        section: dict[str, Any] = {"scenario": task_section(self.task), "param_randomization": _ranges(asdict(self.vehicle))}
        if "motor_tau" in self.env_kwargs():
            section["motor_tau"] = self.motor_tau[0]
        return section

    def to_dict(self) -> dict[str, Any]:
        """The whole distribution, JSON-able (what a model's or gain set's JSON records)."""
        from train.config import task_section

        return {"protocol": self.name, "task": task_section(self.task), "param_randomization": _ranges(asdict(self.vehicle)),
                "motor_tau": list(self.motor_tau), "params": self.params, "objective": self.objective}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainingDistribution:
        """The inverse of :meth:`to_dict` (ValueError naming what is wrong)."""
        from train.config import task_distribution

        if not isinstance(data, dict):
            raise ValueError(f"training_distribution must be a mapping, got {type(data).__name__}")
        keys = {"protocol", "task", "param_randomization", "motor_tau", "params", "objective"}
        if set(data) != keys:
            raise ValueError(f"training_distribution must have the keys {sorted(keys)}, got {sorted(data)}")
        pr = data["param_randomization"]
        if not isinstance(pr, dict):
            raise ValueError(f"training_distribution.param_randomization must be a mapping of ranges, got {pr!r}")
        return cls(name=str(data["protocol"]), task=task_distribution(data["task"]),
                   vehicle=ParamRandomization(**{k: tuple(v) for k, v in pr.items()}), motor_tau=tuple(data["motor_tau"]),
                   params=str(data["params"]), objective=str(data["objective"]))

    def episodes(self, n: int, first_seed: int):
        """``n`` episodes of the distribution, seeds ``first_seed ..``."""
        from train.evaluate import episode_set

        kw = self.env_kwargs()
        extra = {"motor_tau": kw["motor_tau"]} if "motor_tau" in kw else None
        return episode_set(self.task, n, first_seed, self.vehicle, self.params, env_kwargs=extra)


def _ranges(d: dict[str, Any]) -> dict[str, list[float]]:
    return {k: [float(v[0]), float(v[1])] for k, v in d.items()}


#: protocol v1: the env's default task and vehicle randomisation, the paper's rotor
TRAINING = TrainingDistribution(PROTOCOL)
PROTOCOLS = {PROTOCOL: TRAINING}


def protocol_of(recorded: dict[str, Any] | None) -> str | None:
    """The name of the published protocol a contender's recorded ``training_distribution`` is,
    or None (not recorded, or any other distribution)."""
    if not recorded:
        return None
    try:
        dist = TrainingDistribution.from_dict(recorded)
    except (ValueError, TypeError):
        return None
    published = PROTOCOLS.get(dist.name)
    return dist.name if published is not None and published.to_dict() == dist.to_dict() else None


# --- the axes of a distribution ----------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """A named axis along which a set of episodes can lie beyond the training distribution; ``floor``
    is the smallest training value the margin is taken of (for axes whose training range is 0)."""

    name: str
    unit: str
    description: str
    floor: float


AXES: dict[str, Axis] = {a.name: a for a in (
    Axis("mass", "x nominal", "vehicle mass, not told to the controller", 1.0),
    Axis("inertia", "x nominal", "each principal moment of inertia", 1.0),
    Axis("drag", "x nominal", "aerodynamic friction and drag coefficients", 1.0),
    Axis("rotor tau", "s", "rotor time constant (Eq. 8)", 0.05),
    Axis("duration", "s", "flight length", 1.0),
    Axis("position error", "m", "norm of the initial position error", 0.5),
    Axis("velocity error", "m/s", "norm of the initial velocity error", 0.3),
    Axis("yaw error", "rad", "initial yaw error", 0.5),
    Axis("tilt", "rad", "initial tilt", 0.2),
    Axis("body rate", "rad/s", "norm of the initial attitude rates", 0.5),
    Axis("gusts", "per episode", "number of random gusts", 1.0),
    Axis("pulse", "m/s^2", "amplitude of the Gaussian pulse", 1.0),
    Axis("wind", "m/s^2", "constant wind acceleration", 0.5),
    Axis("helix rate", "rad/s", "angular rate of a helix", 1.0),
    Axis("helix climb", "m/s", "vertical speed of a helix", 0.5),
    Axis("ellipse rate", "rad/s", "angular rate of an ellipse (2 pi / period)", 0.5),
    Axis("figure-eight rate", "rad/s", "angular rate of a figure-eight (2 pi / period)", 0.5),
)}  # fmt: skip

#: the trajectory axes, by family: an episode of a mixture lies beyond on these when its family does
FAMILY_AXES = {RandomSetpoints: (), RandomHelices: ("helix rate", "helix climb"), RandomEllipses: ("ellipse rate",),
               RandomFigureEights: ("figure-eight rate",)}
Range = tuple[float, float]


@dataclass(frozen=True)
class Support:
    """The ranges a set of episodes covers: ``axes`` (axis name: (low, high)) shared by every
    episode, and ``families``, the ranges of each trajectory family it draws (family class name:
    {axis: range}); a family with no entry for an axis is not bounded on it."""

    axes: dict[str, Range]
    families: dict[str, dict[str, Range]]


def _norm_range(per_axis: float, lo: float = 0.0) -> Range:
    return (lo, per_axis * math.sqrt(3.0))


def support(task: TaskDistribution, vehicle: ParamRandomization | None = None, env_kwargs: dict[str, Any] | None = None,
            motor_tau: Range | None = None) -> Support:
    """The :class:`Support` of episodes of ``task`` on vehicles of ``vehicle`` with ``env_kwargs``
    (``motor_tau``, ``disturbance``); ``motor_tau`` a range (a training wrapper's) overrides.

    A task may tell its own initial-state ranges through a ``support_axes()`` method (the suite's
    tasks do); else they follow from the TaskDistribution fields (per-axis uniform offsets)."""
    env_kwargs = dict(env_kwargs or {})
    vehicle = vehicle or ParamRandomization((1.0, 1.0), (1.0, 1.0), (1.0, 1.0))
    tau = env_kwargs.get("motor_tau", QuadParams.paper().motor_tau)
    axes: dict[str, Range] = {
        "mass": tuple(vehicle.mass_scale), "inertia": tuple(vehicle.inertia_scale), "drag": tuple(vehicle.drag_scale),
        "rotor tau": tuple(motor_tau) if motor_tau is not None else (float(tau), float(tau)),
        "duration": (task.duration, task.duration),
        "position error": _norm_range(task.position_offset), "velocity error": _norm_range(task.velocity_offset),
        "yaw error": (0.0, task.yaw_offset), "tilt": (0.0, task.attitude_offset * math.sqrt(2.0)), "body rate": (0.0, 0.0),
    }
    disturbed = task.disturbance_probability > 0
    g_lo, g_hi = task.gust_count
    axes["gusts"] = (0.0 if task.disturbance_probability < 1 else float(g_lo), float(g_hi) if disturbed else 0.0)
    pulsed = disturbed and task.pulse_probability > 0
    p_lo, p_hi = sorted(abs(v) for v in task.pulse_amplitude)
    always = task.disturbance_probability >= 1 and task.pulse_probability >= 1
    axes["pulse"] = (p_lo if always else 0.0, p_hi if pulsed else 0.0)
    wind = env_kwargs.get("disturbance")
    w = math.sqrt(sum(float(a) ** 2 for a in wind.acceleration)) if isinstance(wind, ConstantWind) else 0.0
    axes["wind"] = (w, w)
    if callable(getattr(task, "support_axes", None)):
        axes.update(task.support_axes())
    traj = task.trajectories
    families = traj.families if isinstance(traj, Mixture) else (traj,)
    fam: dict[str, dict[str, Range]] = {}
    for k, f in enumerate(families):
        ranges: dict[str, Range] = {}
        if isinstance(f, RandomHelices):
            ranges = {"helix rate": tuple(f.omega), "helix climb": tuple(f.climb_rate)}
        elif isinstance(f, (RandomEllipses, RandomFigureEights)):
            key = "ellipse rate" if isinstance(f, RandomEllipses) else "figure-eight rate"
            ranges = {key: (2 * math.pi / f.period[1], 2 * math.pi / f.period[0])}
        fam[f"{k}:{type(f).__name__}"] = ranges
    return Support(axes, fam)


def training_support(dist: TrainingDistribution) -> Support:
    return support(dist.task, dist.vehicle, dist.env_kwargs(), motor_tau=dist.motor_tau)


def _beyond_range(group: Range, train: Range, axis: str) -> bool:
    """``group`` lies wholly outside ``train`` by MARGIN of the training bound it passes."""
    floor = AXES[axis].floor
    (g_lo, g_hi), (t_lo, t_hi) = group, train
    above = g_lo > t_hi + MARGIN * max(abs(t_hi), floor)
    below = g_hi < t_lo - MARGIN * max(abs(t_lo), floor)
    return above or below


def beyond(group: Support, train: Support) -> list[str]:
    """The axes on which every episode of ``group`` lies beyond ``train`` by :data:`MARGIN`: the
    shared axes whose range is disjoint from training's, and "trajectory" when every family the
    group draws lies beyond the training range of the same family on one of its axes (or is a
    family training never draws).  Empty: the group is (partly) in distribution."""
    out = [axis for axis, rng in group.axes.items() if axis in train.axes and _beyond_range(rng, train.axes[axis], axis)]
    train_by_type: dict[str, list[dict[str, Range]]] = {}
    for key, ranges in train.families.items():
        train_by_type.setdefault(key.split(":", 1)[1], []).append(ranges)

    def family_beyond(key: str, ranges: dict[str, Range]) -> bool:
        kind = key.split(":", 1)[1]
        if kind not in train_by_type:
            return True
        # beyond every training family of this kind on some axis
        return all(any(a in t and _beyond_range(r, t[a], a) for a, r in ranges.items()) for t in train_by_type[kind])

    if group.families and all(family_beyond(k, r) for k, r in group.families.items()):
        out.append("trajectory")
    return out


def describe(dist: TrainingDistribution) -> list[tuple[str, str]]:
    """The training distribution's ranges as (what, range) rows for the docs and RESULTS.md."""
    s = training_support(dist)

    def rng(axis: str, fmt: str = "{:g}") -> str:
        lo, hi = s.axes[axis]
        return fmt.format(lo) if lo == hi else f"{fmt.format(lo)}-{fmt.format(hi)}"

    task = dist.task
    fams = task.trajectories.families if isinstance(task.trajectories, Mixture) else (task.trajectories,)
    rows = [("task", f"{task.name!r}: {', '.join(type(f).__name__ for f in fams)}, {task.duration:g}-s episodes")]
    for f in fams:
        if isinstance(f, RandomHelices):
            rows.append(("helices", f"rate {f.omega[0]:g}-{f.omega[1]:g} rad/s, climb {f.climb_rate[0]:g} to {f.climb_rate[1]:g} m/s"))
        elif isinstance(f, RandomEllipses):
            rows.append(("ellipses", f"period {f.period[0]:g}-{f.period[1]:g} s"))
        elif isinstance(f, RandomFigureEights):
            rows.append(("figure-eights", f"period {f.period[0]:g}-{f.period[1]:g} s"))
        elif isinstance(f, RandomSetpoints):
            rows.append(("set-points", f"x, y {f.x[0]:g} to {f.x[1]:g} m, z {f.z[0]:g}-{f.z[1]:g} m"))
    rows += [
        ("initial offsets", f"position up to {task.position_offset:g} m and velocity up to {task.velocity_offset:g} m/s per axis, "
                            f"roll and pitch up to {math.degrees(task.attitude_offset):.0f} deg, yaw up to "
                            f"{math.degrees(task.yaw_offset):.0f} deg, at rest in attitude rate"),
        ("disturbance", f"in {task.disturbance_probability:.0%} of episodes: {task.gust_count[0]}-{task.gust_count[1]} gusts of up to "
                        f"{task.gust_amplitude:g} m/s^2, and in {task.pulse_probability:.0%} of those a pulse of amplitude "
                        f"{task.pulse_amplitude[0]:g}-{task.pulse_amplitude[1]:g}"),
        ("vehicle", f"{dist.params!r} preset: mass x{rng('mass')}, inertia x{rng('inertia')}, drag x{rng('drag')}"),
        ("rotor time constant", f"{rng('rotor tau')} s"),
        ("objective", dist.objective),
    ]
    return rows


def check_groups(groups: Sequence[Any], dists: dict[str, TrainingDistribution]) -> dict[str, dict[str, list[str]]]:
    """For each group (with ``support()``) and each named distribution, the axes it lies beyond on;
    ValueError naming the first group that lies inside one of them."""
    out: dict[str, dict[str, list[str]]] = {}
    for g in groups:
        out[g.name] = {}
        for name, dist in dists.items():
            axes = beyond(g.support(), training_support(dist))
            if not axes:
                raise ValueError(f"out-of-distribution group {g.name!r} lies inside the training distribution of {name}")
            out[g.name][name] = axes
    return out
