"""The adversarial catalogue (issue 16): every public constructor argument of quad_env crossed with
every kind of bad value, bad actions and bad reset options.  For each entry: one ValueError or
TypeError whose message names the argument, raised before anything is built; the single env, the
vector env and the SB3 adapter give the same answer for the same kwarg; a reset that raises leaves
the env as it was.  Valid inputs at the edges of the documented bounds give finite results.

A seeded sample of the catalogue runs by default; the whole catalogue is marked ``adversarial``
(``pytest -m adversarial tests/test_adversarial.py``).
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baselines.fuzzy import FLCCascade
from quad_env import PAPER_SCENARIOS, ParamRandomization, PhysicalParams, QuadParams, Scenario, TaskDistribution, simulate
from quad_env._validation import MAX_EPISODE_STEPS, check_number
from quad_env.disturbance import TERM_SIZE, Composite, ConstantWind, Disturbance, DrawnGusts, GaussianPulse, RandomGusts
from quad_env.envs.config import CONTROL_MODES, MAX_NUM_ENVS, check_num_envs
from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.params import PARAM_BOUNDS, SCALE_MAX, SCALE_MIN
from quad_env.stability import DT_MIN, DT_REJECT, UnstableStepWarning, check_dt
from quad_env.trajectory import (
    Ellipse,
    FigureEight,
    Helix,
    Mixture,
    RandomEllipses,
    RandomFigureEights,
    RandomHelices,
    RandomSetpoints,
    Setpoint,
    SineSum,
)
from tests.test_bad_input import FailsAfterTheFirstReference

SAMPLE_SIZE = 250
SAMPLE_SEED = 16


@dataclass(frozen=True)
class Case:
    """One bad input: ``build()`` must raise ValueError or TypeError naming ``argument``."""

    id: str
    build: Callable[[], object]
    argument: str


# --- kinds of bad value ------------------------------------------------------------------------
#: values that are not real numbers, whatever the bounds
NOT_NUMBERS = {
    "True": True, "False": False, "np.bool_": np.bool_(True), "str": "0.01", "bytes": b"1", "complex": 0.01 + 0.0j,
    "np.complex128": np.complex128(1.0), "datetime64": np.datetime64("2020-01-01"), "timedelta64": np.timedelta64(1, "s"),
    "list": [0.01], "array": np.array([0.01]), "0-d array": np.array(0.01), "object": object(), "dict": {"value": 1.0},
}  # fmt: skip
#: values that are not finite
NOT_FINITE = {"nan": math.nan, "np.nan32": np.float32("nan"), "inf": math.inf, "-inf": -math.inf}
HUGE = {"1e308": 1e308, "-1e308": -1e308, "10**400": 10**400}


def bad_numbers(low: float | None, high: float | None, *, low_open: bool = False, integer: bool = False,
                optional: bool = False) -> dict[str, object]:
    """Every kind of bad value for a number allowed in [low, high] (``low_open``: (low, high])."""
    bad: dict[str, object] = {**NOT_NUMBERS, **NOT_FINITE}
    if not optional:
        bad["None"] = None
    for name, v in HUGE.items():
        if (low is not None and v < low) or (high is not None and v > high):
            bad[name] = v
    if low is not None:
        bad["below low"] = low - max(1.0, abs(low))
        bad["just below low"] = low if low_open else (low - abs(low) * 1e-3 if low else -5e-324)
    if high is not None:
        bad["above high"] = high * 10 + 1
        bad["just above high"] = high + max(abs(high) * 1e-3, 1e-9)
    if integer:
        bad["2.5"] = (low or 0) + 2.5
        bad["float nan"] = math.nan
    return bad


CATALOGUE: list[Case] = []


def add(prefix: str, argument: str, bad: dict[str, object], build: Callable[[object], object]) -> None:
    for name, value in bad.items():
        CATALOGUE.append(Case(f"{prefix}[{name}]", (lambda v=value: build(v)), argument))


# --- the env's kwargs --------------------------------------------------------------------------
ENV_NUMBERS = {
    # kwarg: (low, high, low_open, integer, optional)
    "dt": (DT_MIN, DT_REJECT, False, False, False),
    "decimation": (1, 1000, False, True, False),
    "gain_range": (1.0, 100.0, True, False, False),
    "residual_scale": (0.0, 10.0, False, False, False),
    "motor_tau": (0.0, 10.0, False, False, True),
    "max_tilt_deg": (0.0, 180.0, True, False, False),
    "max_position_error": (0.0, 100.0, True, False, False),
    "thrust_floor": (0.0, 1.0, False, False, False),
    "tilt_limit_deg": (0.0, 90.0, True, False, True),
}
BAD_GAINS = {
    "shape (6, 2)": np.ones((6, 2)), "shape (18,)": np.ones(18), "negative": -np.ones((6, 3)), "zero": np.zeros((6, 3)),
    "nan": np.full((6, 3), np.nan), "inf": np.full((6, 3), np.inf), "1e308": np.full((6, 3), 1e308),
    "complex": np.ones((6, 3), dtype=complex), "strings": np.full((6, 3), "1.0"), "bools": np.ones((6, 3), dtype=bool),
    "objects": np.full((6, 3), None), "datetime64": np.full((6, 3), np.datetime64("2020-01-01")), "str": "paper",
    "ragged": [[1.0] * 3] * 5 + [[1.0] * 2], "number": 1.0,
}  # fmt: skip
ENV_OTHER: dict[str, dict[str, object]] = {
    "scenario": {"int": 3, "float": 3.0, "bool": True, "typo": "paper-stp", "empty": "", "bytes": b"paper-step", "list": ["paper-step"],
                 "class": Scenario, "dict": {"name": "paper-step"}},
    "control": {"typo": "gain", "unknown": "torque", "int": 1, "None": None, "bool": True, "upper": "GAINS"},
    "params": {"typo": "papr", "int": 5, "dict": {"mass": 0.4}, "class": QuadParams, "list": ["paper"]},
    "param_randomization": {"dict": {"mass_scale": (0.9, 1.1)}, "str": "yes", "int": 1, "tuple": (0.9, 1.1)},
    "disturbance": {"str": "gusts", "int": 1, "class": GaussianPulse, "dict": {"amplitude": 1.0}, "array": np.zeros((1, TERM_SIZE))},
    "base_gains": BAD_GAINS,
    "reward_weights": {"list": [1.0, 0.1], "str": "x", "typo": {"positon": 1.0}, "negative": {"effort": -1.0}, "nan": {"effort": math.nan},
                       "1e308": {"position": 1e308}, "bool": {"yaw": True}, "complex": {"yaw": 1j}, "str value": {"yaw": "0.1"},
                       "int key": {1: 2.0}},
    "nonfinite_action": {"typo": "terminat", "unknown": "ignore", "None": None, "bool": False},
    "membership_reading": {"typo": "x5", "int": 4, "None": None},
    "render_mode": {"typo": "rgb", "unknown": "ansi", "int": 1, "bool": True},
}  # fmt: skip

for kwarg, (low, high, low_open, integer, optional) in ENV_NUMBERS.items():
    add(f"QuadFLCEnv({kwarg})", kwarg, bad_numbers(low, high, low_open=low_open, integer=integer, optional=optional),
        lambda v, k=kwarg: QuadFLCEnv(**{k: v}))
for kwarg, bad in ENV_OTHER.items():
    add(f"QuadFLCEnv({kwarg})", kwarg, bad, lambda v, k=kwarg: QuadFLCEnv(**{k: v}))
# a dt/duration pair that would need absurd work, and tiny dts
add("QuadFLCEnv(dt, duration)", "duration", {"1e-6 on paper-ellipse": ("paper-ellipse", 1e-6), "1e-6 on paper-step": ("paper-step", 1e-6)},
    lambda v: QuadFLCEnv(scenario=v[0], dt=v[1]))
add("QuadFLCEnv(dt tiny)", "dt", {"1e-300": 1e-300, "5e-324": 5e-324, "1e-7": 1e-7}, lambda v: QuadFLCEnv(dt=v))
# the vector env: its own kwargs
# (the vector env's own check has no upper bound yet: too many envs would be allocated, not refused)
add("QuadFLCEnv(param_randomization out of bounds)", "param_randomization",
    {"mass 1e-3 x 0.486 kg": ("consistent", ParamRandomization(mass_scale=(1e-3, 1.0))),
     "mass 1e-3 x 0.4 kg": ("paper", ParamRandomization(mass_scale=(1e-3, 1e-3)))},
    lambda v: QuadFLCEnv(params=v[0], param_randomization=v[1]))
add("QuadFLCVectorEnv(num_envs)", "num_envs",
    {k: v for k, v in bad_numbers(1, MAX_NUM_ENVS, integer=True).items() if k not in ("above high", "1e308", "10**400")},
    lambda v: QuadFLCVectorEnv(num_envs=v))
add("QuadFLCSB3VecEnv(num_envs)", "num_envs", bad_numbers(1, MAX_NUM_ENVS, integer=True), lambda v: QuadFLCSB3VecEnv(num_envs=v))
add("check_num_envs", "num_envs", bad_numbers(1, MAX_NUM_ENVS, integer=True), check_num_envs)


# --- parameters --------------------------------------------------------------------------------
for field_name, (low, high, low_open) in PARAM_BOUNDS.items():
    add(f"QuadParams({field_name})", field_name, bad_numbers(low, high, low_open=low_open),
        lambda v, f=field_name: replace(QuadParams.paper(), **{f: v}))
add("QuadParams(name)", "name", {"int": 1, "None": None}, lambda v: replace(QuadParams.paper(), name=v))
add("QuadParams.preset", "params", {"typo": "papr", "int": 1, "None": None}, QuadParams.preset)
for scale in ("mass_scale", "drag_scale", "friction_scale", "inertia_scale"):
    add(f"perturbed({scale})", scale, bad_numbers(SCALE_MIN, SCALE_MAX), lambda v, s=scale: QuadParams.paper().perturbed(**{s: v}))
add("perturbed(inertia_scale per axis)", "inertia_scale",
    {"2 entries": (1.0, 1.0), "negative": (1.0, -1.0, 1.0), "nan": (1.0, math.nan, 1.0), "complex": (1.0, 1j, 1.0), "strings": ("1", "1", "1")},
    lambda v: QuadParams.paper().perturbed(inertia_scale=v))
add("perturbed(result out of bounds)", "mass_scale", {"mass 0.4 kg x 1e3 x ... ": None},
    lambda v: QuadParams.paper().perturbed(mass_scale=1e3).perturbed(mass_scale=1e3))
for field_name, low, high, low_open in (("mass", 1e-3, 1e4, False), ("arm_length", 0.0, 100.0, True), ("gravity", 0.0, 100.0, True),
                                        ("rotor_thrust_coeff", 1e-12, 1.0, False), ("rotor_inertia", 0.0, 1.0, False)):
    add(f"PhysicalParams({field_name})", field_name, bad_numbers(low, high, low_open=low_open), lambda v, f=field_name: PhysicalParams(**{f: v}))
for field_name in ("inertia", "k_fa", "k_fd"):
    add(f"PhysicalParams({field_name})", field_name,
        {"2 entries": (1e-3, 1e-3), "negative": (1e-3, -1e-3, 1e-3), "nan": (1e-3, math.nan, 1e-3), "complex": (1e-3, 1e-3j, 1e-3),
         "str": "abc", "huge": (1e-3, 1e308, 1e-3)},
        lambda v, f=field_name: PhysicalParams(**{f: v}))

BAD_RANGES = {"reversed": (2.0, 1.0), "nan": (math.nan, 1.0), "inf": (1.0, math.inf), "str entry": ("1", 2.0), "complex": (1j, 2.0),
              "bool": (True, 2.0), "number": 1.0, "str": "ab", "3 entries": (1.0, 1.5, 2.0), "None": None}  # fmt: skip
for field_name in ("mass_scale", "inertia_scale", "drag_scale"):
    add(f"ParamRandomization({field_name})", field_name,
        {**BAD_RANGES, "zero": (0.0, 1.0), "below": (1e-4, 1.0), "huge": (1.0, 1e308)},
        lambda v, f=field_name: ParamRandomization(**{f: v}))

# --- the task distribution and scenarios -------------------------------------------------------
for field_name, low, high in (("duration", 0.0, 1e5), ("position_offset", 0.0, 1e3), ("velocity_offset", 0.0, 100.0),
                              ("attitude_offset", 0.0, math.pi), ("yaw_offset", 0.0, math.pi), ("gust_amplitude", 0.0, 1e4),
                              ("disturbance_probability", 0.0, 1.0), ("pulse_probability", 0.0, 1.0)):
    bad = bad_numbers(low, high, low_open=field_name == "duration")
    add(f"TaskDistribution({field_name})", field_name, bad, lambda v, f=field_name: TaskDistribution(**{f: v}))
add("TaskDistribution(gust_count)", "gust_count",
    {**BAD_RANGES, "non-integers": (0.5, 2.5), "negative": (-1, 2), "huge": (0, 10**6), "one float": (1, 2.5)},
    lambda v: TaskDistribution(gust_count=v))
add("TaskDistribution(pulse_amplitude)", "pulse_amplitude", {**BAD_RANGES, "huge": (0.0, 1e308)}, lambda v: TaskDistribution(pulse_amplitude=v))
add("TaskDistribution(trajectories)", "trajectories", {"int": 1, "str": "helix", "SineSum": Helix(), "None": None},
    lambda v: TaskDistribution(trajectories=v))
add("TaskDistribution(name)", "name", {"int": 1}, lambda v: TaskDistribution(name=v))


class _Trajectory:
    """A user trajectory returning ``value`` (shape (..., 4)) of ``kind``."""

    def __init__(self, kind: str) -> None:
        self.kind = kind

    def reference(self, t):
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape + (4,))
        if self.kind == "complex":
            return out + 1j
        if self.kind == "nan":
            return out + np.nan
        if self.kind == "shape":
            return out[..., :3]
        if self.kind == "strings":
            return np.full(t.shape + (4,), "0")
        if self.kind == "objects":
            return np.full(t.shape + (4,), None)
        return out

    def reference_rate(self, t):
        return np.zeros(np.shape(t) + (4,))


STEP = Setpoint(0.0, 0.0, 1.0, 0.0)
BAD_STATES = {
    "11 entries": np.zeros(11), "13 entries": np.zeros(13), "(3, 4)": np.zeros((3, 4)), "nan": np.full(12, np.nan), "inf": np.full(12, np.inf),
    "complex": np.zeros(12, dtype=complex), "complex list": [0j] * 12, "strings": ["0"] * 12, "bools": [False] * 12,
    "objects": [None] * 12, "datetime64": np.full(12, np.datetime64("2020-01-01")), "str": "zeros", "number": 0.0,
}  # fmt: skip
add("Scenario(name)", "name", {"int": 1, "None": None}, lambda v: Scenario(v, STEP))
add("Scenario(trajectory)", "trajectory", {"str": "helix", "object": object(), "None": None, "array": np.zeros((4, 11)),
                                           **{f"returns {k}": _Trajectory(k) for k in ("complex", "nan", "shape", "strings", "objects")}},
    lambda v: Scenario("s", v))
add("Scenario(initial_state)", "initial_state", BAD_STATES, lambda v: Scenario("s", STEP, v))
add("Scenario(disturbance)", "disturbance", {"str": "pulse", "int": 1, "class": GaussianPulse}, lambda v: Scenario("s", STEP, disturbance=v))
add("Scenario(duration)", "duration", bad_numbers(0.0, 1e5, low_open=True), lambda v: Scenario("s", STEP, duration=v))
add("Scenario(description)", "description", {"int": 1}, lambda v: Scenario("s", STEP, description=v))


# --- disturbances ------------------------------------------------------------------------------
class _Terms(Disturbance):
    """A user disturbance whose terms() returns ``table``."""

    def __init__(self, table) -> None:
        self.table = table

    def terms(self):
        return self.table


def _term(kind=0.0, start=-math.inf, end=math.inf, center=1.0, width=1.0, amplitude=1.0) -> np.ndarray:
    return np.array([[kind, start, end, center, width] + [amplitude] * 6])


BAD_TERMS = {
    "unknown kind 7": _term(kind=7.0), "kind nan": _term(kind=math.nan), "width 5e-324": _term(width=5e-324), "width 0": _term(width=0.0),
    "width -1": _term(width=-1.0), "amplitude nan": _term(amplitude=math.nan), "amplitude 1e308": _term(amplitude=1e308),
    "centre inf": _term(center=math.inf), "start > end": _term(start=2.0, end=1.0), "start nan": _term(start=math.nan),
    "shape (1, 10)": np.zeros((1, 10)), "shape (11,)": np.zeros(11), "complex": _term().astype(complex), "strings": _term().astype(str),
    "objects": _term().astype(object), "None": None,
}  # fmt: skip
add("Scenario(disturbance terms)", "disturbance", BAD_TERMS, lambda v: Scenario("s", STEP, disturbance=_Terms(v)))
add("QuadFLCEnv(disturbance terms)", "disturbance", BAD_TERMS, lambda v: QuadFLCEnv(disturbance=_Terms(v)))
add("DrawnGusts(table)", "DrawnGusts table", {**BAD_TERMS, "a box": _term(kind=1.0)}, lambda v: DrawnGusts(v))
BAD_AMPLITUDES = {**NOT_NUMBERS, **NOT_FINITE, **HUGE, "None": None, "list of 2": [1.0, 2.0]}
del BAD_AMPLITUDES["list"], BAD_AMPLITUDES["array"]  # (one entry per row: six rows by default, one number is fine)
add("GaussianPulse(amplitude)", "amplitude", BAD_AMPLITUDES, lambda v: GaussianPulse(amplitude=v))
add("GaussianPulse(amplitude per row)", "amplitude", {"complex": (1.0, 1j), "nan": (1.0, math.nan), "huge": (1.0, 1e308), "strings": ("1", "2")},
    lambda v: GaussianPulse(amplitude=v, rows=("x", "y")))
add("GaussianPulse(center)", "center", bad_numbers(-1e6, 1e6), lambda v: GaussianPulse(center=v))
add("GaussianPulse(width)", "width", {**bad_numbers(1e-6, 1e6), "5e-324": 5e-324, "1e-300": 1e-300}, lambda v: GaussianPulse(width=v))
BAD_ROWS = {"unknown": ("x", "yaw"), "empty": (), "repeated": ("x", "x"), "int": 1, "ints": (1, 2), "None": None, "unhashable": (["x"],)}
add("GaussianPulse(rows)", "GaussianPulse", BAD_ROWS, lambda v: GaussianPulse(rows=v))
add("ConstantWind(acceleration)", "ConstantWind acceleration",
    {"2 entries": (1.0, 0.0), "nan": (math.nan, 0.0, 0.0), "complex": (1j, 0.0, 0.0), "huge": (1e308, 0.0, 0.0), "str": "abc", "None": None},
    lambda v: ConstantWind(acceleration=v))
add("ConstantWind(start)", "start", bad_numbers(-1e6, 1e6), lambda v: ConstantWind(start=v))
add("ConstantWind(end)", "end", {**NOT_NUMBERS, "nan": math.nan, "-inf": -math.inf, "before start": -1.0, "at start": 0.0, "None": None},
    lambda v: ConstantWind(start=0.0, end=v))
add("RandomGusts(seed)", "seed", bad_numbers(0, None, integer=True), lambda v: RandomGusts(seed=v))
add("RandomGusts(count)", "count", bad_numbers(0, 1000, integer=True), lambda v: RandomGusts(count=v))
add("RandomGusts(amplitude)", "amplitude", bad_numbers(0.0, 1e4), lambda v: RandomGusts(amplitude=v))
add("RandomGusts(t_min)", "t_min", bad_numbers(-1e6, 1e6), lambda v: RandomGusts(t_min=v, t_max=1e6))
add("RandomGusts(t_max)", "t_max", {**bad_numbers(0.0, 1e6), "before t_min": -1.0}, lambda v: RandomGusts(t_min=0.0, t_max=v))
add("RandomGusts(width)", "width", {**BAD_RANGES, "zero": (0.0, 1.0), "5e-324": (5e-324, 1.0)}, lambda v: RandomGusts(width=v))
add("RandomGusts(rows)", "RandomGusts", BAD_ROWS, lambda v: RandomGusts(rows=v))
add("Composite(parts)", "Composite parts", {"str": "ab", "int": 1, "a string part": (GaussianPulse(), "wind"), "None": None},
    lambda v: Composite(v))
add("Disturbance(t)", "t", {"complex": 1j, "str": "now", "datetime64": np.datetime64("2020-01-01"), "nan": math.nan, "objects": [None]},
    lambda v: GaussianPulse()(v))


# --- trajectories ------------------------------------------------------------------------------
BUILDERS = {
    Setpoint: {"x": 1e4, "y": 1e4, "z": 1e4, "psi": 1e4},
    Helix: {"radius": (0.0, 1e4), "omega": 1e3, "climb_rate": 1e3, "psi": 1e4, "phase": 1e4, "y_phase_offset": 1e4, "z0": 1e4},
    Ellipse: {"x_amplitude": 1e4, "y_amplitude": 1e4, "z_amplitude": 1e4, "z_center": 1e4, "period": (0.1, 1e6), "psi": 1e4,
              "x_center": 1e4, "y_center": 1e4},
    FigureEight: {"x_amplitude": 1e4, "y_amplitude": 1e4, "z": 1e4, "period": (0.1, 1e6), "psi": 1e4, "x_center": 1e4,
                  "y_center": 1e4, "phase": 1e4},
}  # fmt: skip
for builder, args in BUILDERS.items():
    for arg, bound in args.items():
        low, high = bound if isinstance(bound, tuple) else (-bound, bound)
        base = {"x": 0.0, "y": 0.0, "z": 1.0, "psi": 0.0} if builder is Setpoint else {}
        add(f"{builder.__name__}({arg})", f"{builder.__name__} {arg}", bad_numbers(low, high),
            lambda v, b=builder, a=arg, base=base: b(**{**base, a: v}))
add("SineSum(coefficients)", "coefficients",
    {"shape (4, 3)": np.zeros((4, 3)), "nan": np.full((4, 11), np.nan), "1e308": np.full((4, 11), 1e308), "complex": np.zeros((4, 11), dtype=complex),
     "strings": np.full((4, 11), "0"), "objects": np.full((4, 11), None), "bools": np.zeros((4, 11), dtype=bool), "str": "helix",
     "list of complex": [[0j] * 11] * 4, "list with a huge": [[0.0] * 10 + [1e308]] + [[0.0] * 11] * 3},
    lambda v: SineSum(v))
add("SineSum(name)", "name", {"int": 1}, lambda v: SineSum(np.zeros((4, 11)), v))
FAMILIES = {
    RandomSetpoints: {"x": 1e4, "y": 1e4, "z": 1e4, "psi": 1e4},
    RandomHelices: {"radius": (0.0, 1e4), "omega": 1e3, "climb_rate": 1e3, "z0": 1e4, "psi": 1e4},
    RandomEllipses: {"x_amplitude": 1e4, "y_amplitude": 1e4, "z_amplitude": 1e4, "z_center": 1e4, "period": (0.1, 1e6), "psi": 1e4},
    RandomFigureEights: {"x_amplitude": 1e4, "y_amplitude": 1e4, "z": 1e4, "period": (0.1, 1e6), "psi": 1e4},
}  # fmt: skip
for family, args in FAMILIES.items():
    for arg, bound in args.items():
        low, high = bound if isinstance(bound, tuple) else (-bound, bound)
        bad = {**BAD_RANGES, "below low": (low - max(1.0, abs(low)), high), "above high": (low, high * 10 + 1)}
        add(f"{family.__name__}({arg})", f"{family.__name__} {arg}", bad, lambda v, f=family, a=arg: f(**{a: v}))
add("RandomEllipses(z_center + z_amplitude)", "RandomEllipses z_center", {"1e4 + 1": ((0.0, 1e4), (0.0, 1.0))},
    lambda v: RandomEllipses(z_center=v[0], z_amplitude=v[1]))
add("Mixture(families)", "Mixture families", {"empty": (), "int": 1, "str": "helix", "not a family": (RandomSetpoints(), 3)},
    lambda v: Mixture(families=v))
add("Mixture(weights)", "Mixture weights",
    {"negative": (1.0, -1.0, 0.0, 0.0), "zero sum": (0.0,) * 4, "nan": (math.nan, 1.0, 1.0, 1.0), "3 entries": (1.0, 1.0, 1.0),
     "complex": (1j, 1.0, 1.0, 1.0), "strings": ("1",) * 4, "str": "even", "inf": (math.inf, 1.0, 1.0, 1.0)},
    lambda v: Mixture(weights=v))


# --- simulate and the dt range -----------------------------------------------------------------
add("simulate(dt)", "dt", {**bad_numbers(DT_MIN, DT_REJECT), "1e-300": 1e-300}, lambda v: simulate("paper-step", FLCCascade(), dt=v))
add("simulate(duration)", "duration", {**bad_numbers(0.0, 1e5, low_open=True, optional=True), "1e5 at dt 1e-3": 1e5},
    lambda v: simulate("paper-step", FLCCascade(), dt=1e-3, duration=v))
add("simulate(dt, scenario duration)", "duration", {"1e-6 on paper-ellipse": 1e-6}, lambda v: simulate("paper-ellipse", FLCCascade(), dt=v))
add("simulate(metrics_from)", "metrics_from", {**bad_numbers(0.0, 1.0), "at the end": 1.0},
    lambda v: simulate("paper-step", FLCCascade(), duration=1.0, metrics_from=v))
add("simulate(scenario)", "scenario", {"typo": "paper-stp", "int": 3, "None": None, "TaskDistribution": TaskDistribution(), "random": "random"},
    lambda v: simulate(v, FLCCascade()))
add("simulate(params)", "params", {"typo": "papr", "int": 5, "dict": {"mass": 0.4}}, lambda v: simulate("paper-step", FLCCascade(), params=v))
add("simulate(controller)", "controller", {"object": object(), "None": None, "str": "flc", "class": FLCCascade},
    lambda v: simulate("paper-step", v))
add("check_dt", "dt", bad_numbers(DT_MIN, DT_REJECT), check_dt)


# --- actions -----------------------------------------------------------------------------------
def _stepped(make: Callable[[], object]):
    env = make()
    if isinstance(env, QuadFLCSB3VecEnv):  # (SB3's reset takes no seed)
        env.seed(0)
        env.reset()
    else:
        env.reset(seed=0)
    return env


BAD_ACTIONS = {
    "complex": np.zeros(6, dtype=complex), "complex list": [0j] * 6, "datetime64": np.full(6, np.datetime64("2020-01-01")),
    "timedelta64": np.zeros(6, dtype="m8[s]"), "strings": np.full(6, "0.5"), "str list": ["0"] * 6, "str": "up", "objects": np.full(6, None),
    "bools": np.zeros(6, dtype=bool), "None": None, "shape (5,)": np.zeros(5), "shape (7,)": np.zeros(7), "shape (2, 3)": np.zeros((2, 3)),
    "shape ()": np.zeros(()), "nan": np.full(6, np.nan), "inf": np.full(6, np.inf), "ragged": [[0.0], [0.0, 1.0]],
}  # fmt: skip
add("QuadFLCEnv.step(action)", "action", BAD_ACTIONS, lambda v: _stepped(lambda: QuadFLCEnv(scenario="paper-step")).step(v))
BAD_BATCH_ACTIONS = {k: (np.stack([v, v]) if isinstance(v, np.ndarray) and v.shape == (6,) else v) for k, v in BAD_ACTIONS.items()}
BAD_BATCH_ACTIONS["shape (6,)"] = np.zeros(6)
BAD_BATCH_ACTIONS["shape (3, 6)"] = np.zeros((3, 6))
add("QuadFLCVectorEnv.step(actions)", "actions", BAD_BATCH_ACTIONS,
    lambda v: _stepped(lambda: QuadFLCVectorEnv(num_envs=2, scenario="paper-step")).step(v))
add("QuadFLCSB3VecEnv.step(actions)", "actions", BAD_BATCH_ACTIONS,
    lambda v: _stepped(lambda: QuadFLCSB3VecEnv(num_envs=2, scenario="paper-step")).step(v))

# --- reset options -----------------------------------------------------------------------------
BAD_OPTIONS: dict[str, tuple[object, str]] = {
    "not a dict": ("scenario", "options"), "a list of pairs": ([("scenario", "paper-step")], "options"),
    "unknown key": ({"scenrio": "paper-step"}, "scenrio"), "scenario typo": ({"scenario": "paper-stp"}, "scenario"),
    "scenario int": ({"scenario": 3}, "scenario"), "scenario 'random'": ({"scenario": "random"}, "scenario"),
    "scenario TaskDistribution": ({"scenario": TaskDistribution()}, "scenario"),
    "scenario too long for dt": ({"scenario": Scenario("long", STEP, duration=1e5)}, "duration"),
    "params typo": ({"params": "papr"}, "params"), "params int": ({"params": 5}, "params"),
    **{f"initial_state {k}": ({"initial_state": v}, "initial_state") for k, v in BAD_STATES.items()},
}  # fmt: skip
for name, (options, argument) in BAD_OPTIONS.items():
    CATALOGUE.append(Case(f"QuadFLCEnv.reset(options)[{name}]", (lambda o=options: QuadFLCEnv(dt=1e-3).reset(seed=0, options=o)), argument))
    CATALOGUE.append(Case(f"QuadFLCVectorEnv.reset(options)[{name}]",
                          (lambda o=options: QuadFLCVectorEnv(num_envs=2, dt=1e-3).reset(seed=0, options=o)), argument))
    if isinstance(options, dict):
        CATALOGUE.append(Case(f"QuadFLCSB3VecEnv.set_options[{name}]",
                              (lambda o=options: QuadFLCSB3VecEnv(num_envs=2, dt=1e-3).set_options(o)), argument))
add("QuadFLCSB3VecEnv.seed", "seed", {"str": "1", "float": 1.5, "negative": -1, "complex": 1j, "nan": math.nan},
    lambda v: QuadFLCSB3VecEnv(num_envs=2).seed(v))

IDS = [c.id for c in CATALOGUE]
assert len(set(IDS)) == len(IDS), sorted({i for i in IDS if IDS.count(i) > 1})
SAMPLE = random.Random(SAMPLE_SEED).sample(CATALOGUE, SAMPLE_SIZE)


def check_case(case: Case) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (no warning instead of the error: a ComplexWarning, a RuntimeWarning)
        try:
            result = case.build()
        except (ValueError, TypeError) as exc:
            message = str(exc)
        else:
            pytest.fail(f"{case.id} was accepted: returned {result!r}")
    assert case.argument in message, f"{case.id}: the message does not name {case.argument!r}: {message}"
    assert "\n" not in message.strip(), message  # one error, one line


def test_the_catalogue_is_large():
    assert len(CATALOGUE) >= 600
    assert len({c.id.split("[")[0] for c in CATALOGUE}) >= 100  # entry points x arguments


@pytest.mark.parametrize("case", SAMPLE, ids=[c.id for c in SAMPLE])
def test_bad_input_sample(case):
    check_case(case)


@pytest.mark.adversarial
@pytest.mark.parametrize("case", CATALOGUE, ids=IDS)
def test_bad_input_catalogue(case):
    check_case(case)


# --- one answer everywhere ---------------------------------------------------------------------
def _error(build: Callable[[], object]) -> tuple[type, str]:
    try:
        build()
    except (ValueError, TypeError) as exc:
        return type(exc), str(exc)
    raise AssertionError("accepted")


ENV_CASES = [(f"{k}[{n}]", {k: v}) for k, (lo, hi, lopen, integer, opt) in ENV_NUMBERS.items()
             for n, v in bad_numbers(lo, hi, low_open=lopen, integer=integer, optional=opt).items()]
ENV_CASES += [(f"{k}[{n}]", {k: v}) for k, bad in ENV_OTHER.items() if k != "render_mode" for n, v in bad.items()]
ENV_SAMPLE = random.Random(SAMPLE_SEED).sample(ENV_CASES, 40)


def _same_answer(kwargs: dict) -> None:
    single = _error(lambda: QuadFLCEnv(**kwargs))
    assert _error(lambda: QuadFLCVectorEnv(num_envs=3, **kwargs)) == single
    assert _error(lambda: QuadFLCSB3VecEnv(num_envs=3, **kwargs)) == single


@pytest.mark.parametrize(("name", "kwargs"), ENV_SAMPLE, ids=[n for n, _ in ENV_SAMPLE])
def test_single_vector_and_sb3_envs_give_the_same_error(name, kwargs):
    _same_answer(kwargs)


@pytest.mark.adversarial
@pytest.mark.parametrize(("name", "kwargs"), ENV_CASES, ids=[n for n, _ in ENV_CASES])
def test_single_vector_and_sb3_envs_give_the_same_error_everywhere(name, kwargs):
    _same_answer(kwargs)


def test_non_integer_gust_counts_are_refused_by_every_env():
    # the compiled sampler and the Python one rounded such counts differently
    task_error = _error(lambda: TaskDistribution(gust_count=(0.5, 2.5)))
    assert task_error[0] is TypeError and "gust_count" in task_error[1]
    task = TaskDistribution(gust_count=(1.0, 3.0))  # integral floats are integers
    assert task.gust_count == (1, 3) and all(type(c) is int for c in task.gust_count)
    single, vector = QuadFLCEnv(scenario=task), QuadFLCVectorEnv(num_envs=2, scenario=task)
    obs, _ = single.reset(seed=5)
    np.testing.assert_array_equal(vector.reset(seed=5)[0][0], obs)


def test_the_same_bad_number_gets_the_same_message_in_every_class():
    # a dt, a width, a count: the check and its words are shared
    assert _error(lambda: QuadFLCEnv(dt=math.nan))[1] == _error(lambda: simulate("paper-step", FLCCascade(), dt=math.nan))[1]
    assert _error(lambda: QuadFLCEnv(dt=1e-300))[1] == _error(lambda: check_dt(1e-300))[1]
    assert _error(lambda: replace(QuadParams.paper(), motor_tau=-1.0)) == _error(lambda: QuadFLCEnv(motor_tau=-1.0))
    options_error = _error(lambda: QuadFLCEnv().reset(options={"params": "papr"}))
    assert options_error[0] is ValueError and _error(lambda: QuadFLCEnv(params="papr"))[0] is ValueError


# --- the env is left as it was ------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(BAD_OPTIONS), ids=sorted(BAD_OPTIONS))
def test_a_reset_that_raises_leaves_the_env_as_it_was(name):
    options, _ = BAD_OPTIONS[name]
    env, fresh = QuadFLCEnv(dt=1e-3), QuadFLCEnv(dt=1e-3)
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(np.full(6, 0.2))
    state = env.state
    with pytest.raises((ValueError, TypeError)):
        env.reset(seed=4, options=options)
    np.testing.assert_array_equal(env.state, state)
    # the episode goes on from where it was ...
    assert env.step(np.zeros(6))[4]["t"] == pytest.approx(6e-3)
    # ... and a good reset gives what a fresh env gives
    for options in (None, {"scenario": "paper-helix", "initial_state": np.full(12, 0.01), "params": "consistent"}):
        a, b = env.reset(seed=7, options=options)[0], fresh.reset(seed=7, options=options)[0]
        np.testing.assert_array_equal(a, b)
        for _ in range(3):
            np.testing.assert_array_equal(env.step(np.full(6, 0.1))[0], fresh.step(np.full(6, 0.1))[0])


def test_a_vector_reset_that_raises_leaves_the_envs_able_to_reset():
    venv, fresh = QuadFLCVectorEnv(num_envs=3, dt=1e-3), QuadFLCVectorEnv(num_envs=3, dt=1e-3)
    venv.reset(seed=1)
    for options, _ in BAD_OPTIONS.values():
        with pytest.raises((ValueError, TypeError)):
            venv.reset(seed=2, options=options)
    np.testing.assert_array_equal(venv.reset(seed=9)[0], fresh.reset(seed=9)[0])
    np.testing.assert_array_equal(venv.step(np.zeros((3, 6)))[0], fresh.step(np.zeros((3, 6)))[0])


def test_a_reset_that_fails_inside_a_user_trajectory_leaves_the_env_as_it_was():
    env, fresh = QuadFLCEnv(scenario="paper-step"), QuadFLCEnv(scenario="paper-step")
    env.reset(seed=0)
    env.step(np.full(6, 0.3))
    state = env.state
    with pytest.raises(ValueError, match="trajectory"):
        env.reset(seed=0, options={"scenario": Scenario("later", FailsAfterTheFirstReference())})
    np.testing.assert_array_equal(env.state, state)
    np.testing.assert_array_equal(env.reset(seed=0)[0], fresh.reset(seed=0)[0])
    np.testing.assert_array_equal(env.step(np.full(6, 0.3))[0], fresh.step(np.full(6, 0.3))[0])


def test_sb3_adapter_refuses_to_step_before_reset_and_recovers_from_a_failed_reset():
    venv, fresh = QuadFLCSB3VecEnv(num_envs=2), QuadFLCSB3VecEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step_async(np.zeros((2, 6)))
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()
    with pytest.raises(ValueError, match="scenario"):
        venv.set_options({"scenario": "paper-stp"})
    with pytest.raises(ValueError, match="one dict"):
        venv.set_options([{"scenario": "paper-step"}, {"scenario": "paper-helix"}])
    # a failure only the reset can see (a user trajectory) drops the options: later resets work
    venv.set_options({"scenario": Scenario("later", FailsAfterTheFirstReference())})
    with pytest.raises(ValueError, match="trajectory"):
        venv.reset()
    venv.seed(4)
    fresh.seed(4)
    np.testing.assert_array_equal(venv.reset(), fresh.reset())
    venv.step_async(np.zeros((2, 6)))
    fresh.step_async(np.zeros((2, 6)))
    np.testing.assert_array_equal(venv.step_wait()[0], fresh.step_wait()[0])


# --- valid extremes give finite results --------------------------------------------------------
def _finite_flight(env: QuadFLCEnv, steps: int = 20) -> None:
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs)), obs
    n_act = env.action_space.shape[0]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, n_act))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward), (obs, reward)
        assert all(math.isfinite(v) for k, v in info.items() if k.startswith("reward_"))
        if terminated or truncated:
            assert all(math.isfinite(v) for v in info["episode_metrics"].values()), info["episode_metrics"]
            obs, info = env.reset()
            assert np.all(np.isfinite(obs))


EDGE_KWARGS = {
    "mass 1e4 kg": {"params": replace(QuadParams.paper(), mass=1e4)},
    "mass 1e-3 kg": {"params": replace(QuadParams.paper(), mass=1e-3)},
    "heaviest mismatch in options": {"params": replace(QuadParams.paper(), mass=1e-3, a1=1e6, a2=-1e6, b1=1e6, b2=1e6, b3=1e6)},
    "gravity 100": {"params": replace(QuadParams.paper(), gravity=100.0)},
    "tiny rotor constants": {"params": replace(QuadParams.paper(), rotor_thrust_coeff=1e-12, rotor_drag_coeff=1e-12, rotor_inertia=1.0)},
    "slow motors": {"motor_tau": 10.0},
    "narrowest pulse": {"scenario": "paper-step", "disturbance": GaussianPulse(1e4, 0.05, 1e-6)},
    "widest pulse": {"disturbance": GaussianPulse(-1e4, 1e6, 1e6)},
    "strongest wind": {"disturbance": ConstantWind((1e4, -1e4, 1e4))},
    "most gusts": {"disturbance": RandomGusts(count=1000, amplitude=1e4, t_min=0.0, t_max=1.0, width=(1e-6, 1e-6))},
    "largest gains": {"base_gains": np.full((6, 3), 1e6)},
    "smallest gains": {"base_gains": np.full((6, 3), 1e-300)},
    "largest weights": {"reward_weights": dict.fromkeys(("position", "yaw", "effort", "smoothness", "termination"), 1e6)},
    "largest limits": {"max_position_error": 100.0, "max_tilt_deg": 180.0},
    "smallest limits": {"max_position_error": 5e-324, "max_tilt_deg": 5e-324},
    "largest decimation": {"decimation": 1000, "dt": 0.05},
    "smallest dt": {"dt": 1e-6, "scenario": Scenario("short", STEP, duration=1.0)},
    "widest random task": {"scenario": TaskDistribution(
        trajectories=Mixture((RandomSetpoints(x=(-1e4, 1e4)), RandomHelices(omega=(-1e3, 1e3), radius=(0.0, 1e4)),
                              RandomEllipses(period=(0.1, 1e6), z_center=(-5e3, 5e3), z_amplitude=(0.0, 5e3)),
                              RandomFigureEights(period=(0.1, 0.2)))),
        position_offset=1e3, velocity_offset=100.0, attitude_offset=math.pi, yaw_offset=math.pi, gust_amplitude=1e4,
        gust_count=(0, 1000), pulse_amplitude=(-1e4, 1e4), disturbance_probability=1.0, pulse_probability=1.0, duration=1e5)},
    "extreme trajectory": {"scenario": Scenario("far", SineSum(np.full((4, 11), 1e6)), duration=1e5)},
    "perturbed to the edge": {"param_randomization": ParamRandomization((1e-2, 1e-2), (1e3, 1e3), (1e3, 1e3)), "params": "consistent"},
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(EDGE_KWARGS), ids=sorted(EDGE_KWARGS))
def test_valid_extremes_stay_finite(name):
    kwargs = EDGE_KWARGS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableStepWarning)
        for control in sorted(CONTROL_MODES):
            _finite_flight(QuadFLCEnv(control=control, **kwargs))


def test_simulate_at_the_edges_stays_finite_until_a_divergence():
    log = simulate(Scenario("pulse", STEP, disturbance=GaussianPulse(1e4, 0.5, 1e-6), duration=1.0), FLCCascade(),
                   params=replace(QuadParams.paper(), mass=1e4))
    k = len(log.t) if log.diverged_at is None else int(round(log.diverged_at / log.dt))
    assert np.all(np.isfinite(log.state[:k])) and np.all(np.isfinite(log.U[:k - 1]))
    assert all(math.isfinite(v) for v in (log.metrics["ise_position"], log.metrics["effort"], log.metrics["max_tilt_deg"]))


def test_the_step_bound_is_the_documented_one():
    # MAX_EPISODE_STEPS dt steps are allowed, one more is not
    dt = 1e-3
    Scenario("edge", STEP, duration=MAX_EPISODE_STEPS * dt)
    QuadFLCEnv(scenario=Scenario("edge", STEP, duration=MAX_EPISODE_STEPS * dt), dt=dt)
    with pytest.raises(ValueError, match="10,000,000 steps"):
        QuadFLCEnv(scenario=Scenario("edge", STEP, duration=MAX_EPISODE_STEPS * dt * 1.001), dt=dt)
    with pytest.raises(ValueError, match="10,000,000 steps"):
        simulate("paper-ellipse", FLCCascade(), dt=1e-6)


# --- properties --------------------------------------------------------------------------------
PROPERTY_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


def log_uniform(low: float, high: float):
    return st.floats(math.log10(low), math.log10(high)).map(lambda e: min(max(10.0**e, low), high))


quad_params = st.builds(
    lambda mass, gravity, tau, gain, b: replace(QuadParams.paper(), mass=mass, gravity=gravity, motor_tau=tau, motor_gain=gain, b1=b, b2=b, b3=b),
    log_uniform(1e-3, 1e4), st.floats(0.1, 100.0), st.floats(0.0, 10.0), log_uniform(1e-3, 100.0), log_uniform(1e-3, 1e6),
)
disturbances = st.one_of(
    st.none(),
    st.builds(GaussianPulse, amplitude=st.floats(-1e4, 1e4), center=st.floats(-1e6, 1e6), width=log_uniform(1e-6, 1e6)),
    st.builds(ConstantWind, acceleration=st.tuples(*[st.floats(-1e4, 1e4)] * 3), start=st.floats(-1e6, 1e6)),
    st.builds(RandomGusts, seed=st.integers(0, 2**32), count=st.integers(0, 20), amplitude=st.floats(0.0, 1e4),
              t_min=st.just(0.0), t_max=st.floats(0.0, 1e6), width=st.tuples(log_uniform(1e-6, 1.0), st.just(1.0))),
)
tasks = st.one_of(
    st.sampled_from(["random", *sorted(PAPER_SCENARIOS)]),
    st.builds(TaskDistribution, duration=log_uniform(1e-3, 1e3), position_offset=st.floats(0.0, 1e3), velocity_offset=st.floats(0.0, 100.0),
              attitude_offset=st.floats(0.0, math.pi), yaw_offset=st.floats(0.0, math.pi), gust_amplitude=st.floats(0.0, 1e4),
              gust_count=st.tuples(st.integers(0, 5), st.integers(5, 10)), disturbance_probability=st.floats(0.0, 1.0)),
)
valid_kwargs = st.fixed_dictionaries(
    {
        "scenario": tasks,
        "control": st.sampled_from(sorted(CONTROL_MODES)),
        "params": st.one_of(st.sampled_from(["paper", "consistent"]), quad_params),
        "disturbance": disturbances,
        "dt": log_uniform(1e-4, 0.05),
        "decimation": st.integers(1, 1000),
        "motor_tau": st.one_of(st.none(), st.floats(0.0, 10.0)),
        "gain_range": st.floats(1.0, 100.0, exclude_min=True),
        "residual_scale": st.floats(0.0, 10.0),
        "base_gains": st.one_of(st.none(), st.lists(st.floats(-6.0, 6.0), min_size=18, max_size=18).map(lambda v: 10.0 ** np.array(v).reshape(6, 3))),
        "max_tilt_deg": st.floats(0.0, 180.0, exclude_min=True),
        "max_position_error": st.floats(0.0, 100.0, exclude_min=True),
        "thrust_floor": st.floats(0.0, 1.0),
        "tilt_limit_deg": st.one_of(st.none(), st.floats(0.0, 90.0, exclude_min=True)),
        "membership_reading": st.sampled_from(["default", "x4"]),
    }
)


@settings(max_examples=30, **PROPERTY_SETTINGS)
@given(kwargs=valid_kwargs, seed=st.integers(0, 2**31 - 1))
def test_random_valid_kwargs_give_a_finite_reset_observation(kwargs, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableStepWarning)
        env = QuadFLCEnv(**kwargs)
        obs, info = env.reset(seed=seed)
        assert np.all(np.isfinite(obs)) and obs in env.observation_space
        obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)


@settings(max_examples=200, **PROPERTY_SETTINGS)
@given(value=st.one_of(st.floats(), st.integers(-(10**400), 10**400), st.complex_numbers(), st.text(max_size=3), st.booleans(), st.none()),
       low=st.floats(-1e6, 0.0), width=st.floats(0.0, 1e6), integer=st.booleans())
def test_check_number_accepts_exactly_the_real_numbers_inside_the_bounds(value, low, width, integer):
    high = low + width
    real = isinstance(value, (int, float)) and not isinstance(value, bool)
    inside = real and not (isinstance(value, float) and math.isnan(value)) and low <= value <= high
    whole = inside and (not integer or float(value).is_integer())
    try:
        got = check_number("x", value, low=low, high=high, integer=integer)
    except (TypeError, ValueError) as exc:
        assert not whole and str(exc).startswith("x must be "), (value, exc)
    else:
        assert whole and got == value and type(got) is (int if integer else float)
