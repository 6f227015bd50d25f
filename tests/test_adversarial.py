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


# ================================================================================================
# Round three (issue 36): shared caches, sweep state, checkpoints, run folders, writes, resources.
# One family per item of the issue; each test failed on the code before it.
# ================================================================================================
import copy  # noqa: E402
import errno  # noqa: E402
import fcntl  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import os  # noqa: E402
import pickle  # noqa: E402
import shutil  # noqa: E402
import stat  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import zipfile  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from quad_env import _numba_cache  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str):
    from quadflc.cli import main

    return CliRunner().invoke(main, list(args))


def _one_error_line(result) -> str:
    """The CLI's one ``Error:`` line (no traceback)."""
    text = result.output  # (stdout and stderr, as a terminal shows them)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in text, text
    lines = [line for line in text.splitlines() if line.startswith("Error:")]
    assert len(lines) == 1, text
    return lines[0]


# --- 1. a numba cache this user owns ------------------------------------------------------------
@pytest.fixture
def shared_tmp(monkeypatch, tmp_path):
    """No usable ~/.cache (a file where the folder should be), and a sticky shared temporary folder."""
    blocker = tmp_path / "home-cache"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    shared = tmp_path / "tmp"
    shared.mkdir()
    shared.chmod(0o1777)
    monkeypatch.setattr(tempfile, "tempdir", str(shared))
    return shared


def _mode(path: Path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def test_the_fallback_cache_folder_is_created_private(shared_tmp):
    where = _numba_cache.cache_dir()
    assert where == shared_tmp / f"quadflc-numba-{os.getuid()}" / _numba_cache.core_hash()
    assert _mode(where) == _mode(where.parent) == 0o700


@pytest.mark.parametrize("mode", [0o777, 0o775])
def test_a_fallback_cache_folder_others_can_write_is_refused(shared_tmp, caplog, mode):
    # another local user pre-creates the predictable folder, writable by all, and plants an index
    planted = shared_tmp / f"quadflc-numba-{os.getuid()}"
    (planted / _numba_cache.core_hash()).mkdir(parents=True)
    (planted / _numba_cache.core_hash() / "core.env_step_kernel-1.py311.nbi").write_bytes(pickle.dumps(print))
    planted.chmod(mode)
    with caplog.at_level(logging.WARNING, logger="quad_env"):
        where = _numba_cache.cache_dir()
    assert planted not in where.parents and where.parent == shared_tmp  # a fresh private mkdtemp
    assert _mode(where) == 0o700 and stat.S_IMODE(os.lstat(where).st_mode) & 0o022 == 0
    [record] = [r for r in caplog.records if "not using the numba cache folder" in r.getMessage()]
    assert str(planted) in record.getMessage() and "writable by" in record.getMessage() and "\n" not in record.getMessage()


def test_a_fallback_cache_folder_owned_by_another_user_is_refused(shared_tmp, monkeypatch, caplog):
    planted = shared_tmp / f"quadflc-numba-{os.getuid()}"
    planted.mkdir(mode=0o700)
    real_lstat = os.lstat

    def lstat(path, *args, **kwargs):  # (the folder belongs to uid + 1: simulated, no second user needed)
        st = real_lstat(path, *args, **kwargs)
        if Path(path) == planted:
            return os.stat_result((st.st_mode, st.st_ino, st.st_dev, st.st_nlink, os.getuid() + 1, *st[5:10]))
        return st

    monkeypatch.setattr(os, "lstat", lstat)
    with caplog.at_level(logging.WARNING, logger="quad_env"):
        where = _numba_cache.cache_dir()
    assert planted not in where.parents
    assert any("owned by another user" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(("mode", "used"), [(0o700, True), (0o770, True), (0o777, False)])
def test_the_users_own_cache_folder_may_be_group_writable_but_not_world_writable(shared_tmp, monkeypatch, tmp_path, mode, used):
    home = tmp_path / "cache"
    (home / "quadflc" / "numba").mkdir(parents=True)
    (home / "quadflc" / "numba").chmod(mode)  # (a umask of 002 makes 0775 folders)
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    where = _numba_cache.cache_dir()
    assert (where == home / "quadflc" / "numba" / _numba_cache.core_hash()) is used


def test_a_symlinked_cache_folder_is_refused(shared_tmp, tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    (shared_tmp / f"quadflc-numba-{os.getuid()}").symlink_to(target)
    where = _numba_cache.cache_dir()
    assert target not in where.parents and where.parent == shared_tmp


def test_the_private_folder_check():
    from quad_env import _files

    with tempfile.TemporaryDirectory() as d:
        assert _files.private_dir_problem(d) is None  # (mkdtemp: 0700)
        os.chmod(d, 0o777)
        assert "writable by everyone" in _files.private_dir_problem(d)
        os.chmod(d, 0o770)
        assert "writable by its group" in _files.private_dir_problem(d)
        assert _files.private_dir_problem(Path(d) / "missing").startswith("cannot be read")


# --- 2. sweep --resume loads Ray's pickled state: trusted input only --------------------------------
def _readme_section(title: str) -> str:
    text = (REPO_ROOT / "README.md").read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end != -1 else None]


def test_the_readme_says_sweep_resume_unpickles_rays_state():
    section = _readme_section("Guarantees and limits")
    safe = section[section.index("**Safe loading**"):]
    safe = safe[:safe.find("\n* **", 1)]
    assert "sweep" in safe and "--resume" in safe and "tuner.pkl" in safe and "trusted" in safe, safe


def test_sweep_resume_says_so_and_refuses_an_experiment_others_can_write(tmp_path, monkeypatch):
    from quadflc.sweep import sweep_command
    from train.sweep import TUNER_STATE, check_restorable

    assert "unpickles" in sweep_command.params[[p.name for p in sweep_command.params].index("resume")].help
    experiment = tmp_path / "exp"
    experiment.mkdir(mode=0o700)
    (experiment / TUNER_STATE).write_bytes(b"")
    os.chmod(experiment / TUNER_STATE, 0o600)
    check_restorable(experiment)  # (one's own: fine)
    experiment.chmod(0o777)
    with pytest.raises(PermissionError, match="writable by everyone.*unpickles Ray's state"):
        check_restorable(experiment)
    experiment.chmod(0o700)
    os.chmod(experiment / TUNER_STATE, 0o666)
    with pytest.raises(PermissionError, match="tuner.pkl is writable by everyone"):
        check_restorable(experiment)


# --- 3. checkpoints are untrusted input -----------------------------------------------------------
TINY_RUN_PPO = {"n_steps": 32, "batch_size": 64, "n_epochs": 2}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A tiny finished run (VecNormalize, evaluations, a checkpoint every rollout) and the model
    built for it, as a resume builds it."""
    from train.config import TrainConfig
    from train.ppo import build_model, latest_checkpoint, make_train_env, read_run_files, train

    config = TrainConfig(mode="gains", total_timesteps=384, num_envs=4, seed=7, eval_episodes=2, eval_freq=128,
                         checkpoint_freq=128, keep_checkpoints=2, run_dir=tmp_path_factory.mktemp("runs") / "run",
                         ppo_kwargs=TINY_RUN_PPO, progress_bar=False, tensorboard=False)
    train(config)
    config, hp = read_run_files(config.run_dir)
    model = build_model(config, hp, make_train_env(config.mode, hp, config.seed))
    return config, hp, model, latest_checkpoint(config.run_dir)


def _tampered(tiny_run, tmp_path, change) -> Path:
    """A copy of the run's latest checkpoint folder, ``change(folder)`` applied."""
    folder = tmp_path / tiny_run[3].name
    shutil.copytree(tiny_run[3], folder)
    change(folder)
    return folder


def _npz(change):
    def apply(folder: Path) -> None:
        with np.load(folder / "arrays.npz") as npz:
            arrays = {k: npz[k] for k in npz.files}
        change(arrays)
        np.savez(folder / "arrays.npz", **arrays)
    return apply


def _state(change):
    def apply(folder: Path) -> None:
        state = json.loads((folder / "state.json").read_text())
        change(state)
        (folder / "state.json").write_text(json.dumps(state))
    return apply


def _tensors(name: str, change):
    def apply(folder: Path) -> None:
        data = torch.load(folder / name, weights_only=True)
        change(data)
        torch.save(data, folder / name)
    return apply


def _set(mapping, key, value):
    mapping[key] = value


def _first_weight(sd):
    return next(k for k in sd if k.endswith("weight"))


TAMPERED_CHECKPOINTS = {
    # arrays.npz: the values the compiled core indexes with, and every other array
    "step_idx 1e12": ("arrays.npz", "batch.step_idx", _npz(lambda a: a["batch.step_idx"].fill(10**12))),
    "step_idx -1": ("arrays.npz", "batch.step_idx", _npz(lambda a: a["batch.step_idx"].fill(-1))),
    "_all -1e6": ("arrays.npz", "batch._all", _npz(lambda a: a["batch._all"].fill(-10**6))),
    "n_steps 1e9": ("arrays.npz", "batch.n_steps", _npz(lambda a: a["batch.n_steps"].fill(10**9))),
    "codes 99": ("arrays.npz", "batch.codes", _npz(lambda a: a["batch.codes"].fill(99))),
    "x shape": ("arrays.npz", "batch.x", _npz(lambda a: _set(a, "batch.x", np.zeros((4, 3))))),
    "x float32": ("arrays.npz", "batch.x", _npz(lambda a: _set(a, "batch.x", a["batch.x"].astype(np.float32)))),
    "x nan": ("arrays.npz", "batch.x", _npz(lambda a: a["batch.x"].fill(np.nan))),
    "x more envs": ("arrays.npz", "batch.x", _npz(lambda a: _set(a, "batch.x", np.zeros((4000, 16))))),
    "refs fewer rows": ("arrays.npz", "batch.refs", _npz(lambda a: _set(a, "batch.refs", a["batch.refs"][:, :2].copy()))),
    "terms 1e6 per env": ("arrays.npz", "batch.terms", _npz(lambda a: _set(a, "batch.terms", np.zeros((4, 100_000, 11))))),
    "terms bad kind": ("arrays.npz", "batch.terms", _npz(lambda a: a["batch.terms"].fill(7.0))),
    "coefs 1e308": ("arrays.npz", "coefficients", _npz(lambda a: a["batch.coefs"].fill(1e308))),
    "p negative mass": ("arrays.npz", "batch.p", _npz(lambda a: a["batch.p"].fill(-1.0))),
    "prev_action 5": ("arrays.npz", "batch.prev_action", _npz(lambda a: a["batch.prev_action"].fill(5.0))),
    "obs out of bounds": ("arrays.npz", "batch.obs", _npz(lambda a: a["batch.obs"].fill(1e9))),
    "gains changed": ("arrays.npz", "batch.gains", _npz(lambda a: a["batch.gains"].fill(1e6))),
    "user trajectories": ("arrays.npz", "batch.is_custom", _npz(lambda a: a["batch.is_custom"].fill(True))),
    "ep_length -1": ("arrays.npz", "env.ep_length", _npz(lambda a: a["env.ep_length"].fill(-1))),
    "last_obs nan": ("arrays.npz", "model._last_obs", _npz(lambda a: a["model._last_obs"].fill(np.nan))),
    "vecnorm var < 0": ("arrays.npz", "vecnorm.obs_var", _npz(lambda a: a["vecnorm.obs_var"].fill(-1.0))),
    "numpy keys int64": ("arrays.npz", "rng.numpy_keys", _npz(lambda a: _set(a, "rng.numpy_keys", a["rng.numpy_keys"].astype(np.int64)))),
    "torch rng garbage": ("arrays.npz", "rng.torch", _npz(lambda a: a["rng.torch"].fill(255))),
    "an array missing": ("arrays.npz", "batch.mem", _npz(lambda a: a.pop("batch.mem"))),
    "an array too many": ("arrays.npz", "planted", _npz(lambda a: _set(a, "planted", np.zeros(3)))),
    "object array": ("arrays.npz", "batch.x", _npz(lambda a: _set(a, "batch.x", np.array([None, 1], dtype=object)))),
    "empty file": ("arrays.npz", "not a readable npz", lambda f: (f / "arrays.npz").write_bytes(b"")),
    "truncated": ("arrays.npz", "", lambda f: (f / "arrays.npz").write_bytes((f / "arrays.npz").read_bytes()[:5000])),
    # state.json: every number, its type and its consistency with num_timesteps
    "num_timesteps 1e12": ("state.json", "num_timesteps", _state(lambda s: _set(s, "num_timesteps", 10**12))),
    "num_timesteps float": ("state.json", "num_timesteps", _state(lambda s: _set(s, "num_timesteps", 256.0))),
    "num_timesteps mid-rollout": ("state.json", "rollouts", _state(lambda s: _set(s, "num_timesteps", 200))),
    "num_timesteps of another folder": ("state.json", "folder", _state(lambda s: _set(s, "num_timesteps", 128))),
    "updates": ("state.json", "_n_updates", _state(lambda s: s["model"].update(_n_updates=10**9))),
    "progress": ("state.json", "_current_progress_remaining", _state(lambda s: s["model"].update(_current_progress_remaining=7.0))),
    "last_eval ahead": ("state.json", "last_eval", _state(lambda s: s["callback"].update(last_eval=10**6))),
    "best_ise not the best": ("state.json", "best_ise", _state(lambda s: s["callback"].update(best_ise=-1.0))),
    "history rows": ("state.json", "history", _state(lambda s: s["callback"].update(history=[{"score": "x"}] * 3))),
    "generator state": ("state.json", "generators[0]", _state(lambda s: s["env"]["generators"][0]["state"].update(state=-5))),
    "generator kind": ("state.json", "generators[1]", _state(lambda s: s["env"]["generators"][1].update(bit_generator="MT19937"))),
    "generators count": ("state.json", "env.generators", _state(lambda s: s["env"]["generators"].pop())),
    "legacy pos 1e6": ("state.json", "rng.numpy", _state(lambda s: s["rng"]["numpy"].__setitem__(1, 10**6))),
    "random state": ("state.json", "rng.random", _state(lambda s: s["rng"]["random"].__setitem__(1, [1, 2, 3]))),
    "vec_normalize count": ("state.json", "obs_count", _state(lambda s: s["vec_normalize"].update(obs_count=-1.0))),
    "a key missing": ("state.json", "exactly the keys", _state(lambda s: s.pop("rng"))),
    "format": ("state.json", "format", _state(lambda s: _set(s, "format", 99))),
    "not JSON": ("state.json", "not JSON", lambda f: (f / "state.json").write_text("{")),
    "nested": ("state.json", "nested deeper", lambda f: (f / "state.json").write_text("[" * 100_000)),
    "huge": ("state.json", "bytes", lambda f: os.truncate(f / "state.json", 3 << 30)),
    # policy.pth and optimizer.pth: shapes, dtypes, finiteness, settings
    "weight nan": ("policy.pth", "finite", _tensors("policy.pth", lambda sd: sd[_first_weight(sd)].fill_(math.nan))),
    "weight 3e38": ("policy.pth", "beyond", _tensors("policy.pth", lambda sd: sd[_first_weight(sd)].fill_(3e38))),
    "weight complex": ("policy.pth", "complex", _tensors("policy.pth", lambda sd: _set(sd, _first_weight(sd), sd[_first_weight(sd)].to(torch.complex64)))),
    "weight shape": ("policy.pth", "shape", _tensors("policy.pth", lambda sd: _set(sd, _first_weight(sd), torch.zeros(3, 3)))),
    "policy not torch": ("policy.pth", "refused", lambda f: (f / "policy.pth").write_bytes(b"junk" * 10)),
    "lr 5": ("optimizer.pth", "lr", _tensors("optimizer.pth", lambda o: o["param_groups"][0].update(lr=5.0))),
    "betas": ("optimizer.pth", "betas", _tensors("optimizer.pth", lambda o: o["param_groups"][0].update(betas=(0.0, 0.0)))),
    "moment shape": ("optimizer.pth", "exp_avg", _tensors("optimizer.pth", lambda o: o["state"][0].update(exp_avg=torch.zeros(100)))),
    "moment < 0": ("optimizer.pth", "exp_avg_sq", _tensors("optimizer.pth", lambda o: o["state"][0]["exp_avg_sq"].fill_(-1.0))),
    "moment index": ("optimizer.pth", "parameter indices", _tensors("optimizer.pth", lambda o: _set(o["state"], 10**6, o["state"][0]))),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(TAMPERED_CHECKPOINTS), ids=sorted(TAMPERED_CHECKPOINTS))
def test_a_tampered_checkpoint_is_refused_naming_its_file_before_anything_is_assigned(tiny_run, tmp_path, name):
    from train.ppo import _vec_envs
    from train.resume_checks import CheckpointError, read_checkpoint

    config, hp, model, _ = tiny_run
    file, fragment, change = TAMPERED_CHECKPOINTS[name]
    folder = _tampered(tiny_run, tmp_path, change)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    vecnorm, raw = _vec_envs(model)
    with pytest.raises(CheckpointError) as info:
        read_checkpoint(folder, model, config, hp, vecnorm, raw)
    message = str(info.value)
    assert message.startswith(f"{folder / file}: ") and fragment in message and "\n" not in message, message
    assert all(torch.equal(before[k], v) for k, v in model.policy.state_dict().items())


def test_the_untampered_checkpoint_passes_every_check(tiny_run):
    from train.ppo import _vec_envs
    from train.resume_checks import read_checkpoint

    config, hp, model, latest = tiny_run
    ckpt = read_checkpoint(latest, model, config, hp, *_vec_envs(model))
    assert ckpt.state["num_timesteps"] == int(latest.name.removeprefix("ckpt_"))


@pytest.mark.parametrize("name", ["step_idx 1e12", "num_timesteps 1e12", "empty file", "weight complex"])
def test_resume_of_a_tampered_checkpoint_is_one_line_naming_the_file(tiny_run, tmp_path, name):
    file, fragment, change = TAMPERED_CHECKPOINTS[name]
    run = tmp_path / "run"
    shutil.copytree(tiny_run[0].run_dir, run)
    (run / "model.zip").unlink()
    change(sorted((run / "checkpoints").glob("ckpt_*"))[-1])
    result = _cli("train", "--resume", str(run), "--no-progress")
    assert result.exit_code == 2
    line = _one_error_line(result)
    assert line.startswith("Error: cannot resume: ") and file in line and fragment in line, line
    assert not (run / "model.zip").exists()  # nothing was trained or shipped


def test_a_tampered_run_config_is_refused_naming_its_file(tiny_run, tmp_path):
    from train.ppo import RunSetupError, resume

    run = tmp_path / "run"
    shutil.copytree(tiny_run[0].run_dir, run)
    (run / "hyperparams.yml").write_text("gains: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(RunSetupError, match=r"cannot resume: .*hyperparams.yml: not a hyperparameter file"):
        resume(run)
    (run / "hyperparams.yml").write_text((tiny_run[0].run_dir / "hyperparams.yml").read_text())
    (run / "config.json").write_text("[" * 10_000)
    with pytest.raises(RunSetupError, match=r"cannot resume: .*config.json: .*nested deeper"):
        resume(run)


# --- 4. one writer per run folder -------------------------------------------------------------------
def _tiny_train_config(run_dir: Path, **overrides):
    from train.config import TrainConfig

    kw = dict(mode="gains", total_timesteps=128, num_envs=4, seed=1, eval_episodes=0, checkpoint_freq=0, run_dir=run_dir,
              ppo_kwargs=TINY_RUN_PPO, progress_bar=False, tensorboard=False)
    return TrainConfig(**{**kw, **overrides})


def test_a_second_writer_of_a_run_folder_is_refused_before_any_set_up(tmp_path, monkeypatch):
    from train import ppo
    from train.rundir import RunDirInUseError, RunLock

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    built = []
    monkeypatch.setattr(ppo, "make_train_env", lambda *a, **k: built.append(a))
    with RunLock(run_dir):  # (another run holds it: flock conflicts between two open files, in one process too)
        with pytest.raises(RunDirInUseError, match=rf"{run_dir} is in use by another run \(pid {os.getpid()} since .*\)"):
            ppo.train(_tiny_train_config(run_dir))
        with pytest.raises(RunDirInUseError):
            ppo.resume(run_dir)
        result = _cli("train", "gains", "--run-dir", str(run_dir), "--no-progress")
        assert result.exit_code == 1 and "is in use by another run" in _one_error_line(result)
    assert built == [] and sorted(p.name for p in run_dir.iterdir()) == [".lock"]


def test_the_lock_is_held_from_before_the_set_up_to_the_end_of_the_run(tmp_path, monkeypatch):
    from train import ppo
    from train.rundir import LOCK_NAME

    run_dir = tmp_path / "run"
    seen = []
    real = ppo.make_train_env

    def probe(*args, **kwargs):  # (during the set-up: a second flock on the lock file must fail)
        fd = os.open(run_dir / LOCK_NAME, os.O_RDWR)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            seen.append("locked")
        finally:
            os.close(fd)
        return real(*args, **kwargs)

    monkeypatch.setattr(ppo, "make_train_env", probe)
    ppo.train(_tiny_train_config(run_dir))
    assert seen == ["locked"]
    fd = os.open(run_dir / LOCK_NAME, os.O_RDWR)  # released at the end
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.close(fd)
    with pytest.raises(FileExistsError, match="already holds a run"):
        ppo.train(_tiny_train_config(run_dir))


def test_a_lock_held_by_another_process_is_refused_and_a_dead_holders_is_not(tmp_path):
    from train.rundir import RunDirInUseError, RunLock

    run_dir = tmp_path / "run"
    code = ("import sys, time; from train.rundir import RunLock\n"
            f"lock = RunLock({str(run_dir)!r}).acquire(); print('held', flush=True); sys.stdin.read()")
    holder = subprocess.Popen([sys.executable, "-c", code], cwd=REPO_ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunDirInUseError, match=rf"pid {holder.pid}"):
            RunLock(run_dir).acquire()
    finally:
        holder.kill()
        holder.wait()
    with RunLock(run_dir):  # (the OS released the dead holder's lock)
        pass


def test_a_refused_new_run_leaves_no_folder_and_an_existing_folder_keeps_its_files(tmp_path):
    from train.ppo import train

    config = _tiny_train_config(tmp_path / "new" / "run", env_kwargs={"decimation": -3})
    with pytest.raises(ValueError, match="decimation"):
        train(config)
    assert not (tmp_path / "new").exists()


# --- 5. atomic writes; parse errors name the file -------------------------------------------------------
def _crash_before_the_rename(monkeypatch):
    def crash(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)


@pytest.mark.parametrize("writer", ["flc", "pid", "json", "csv"])
def test_a_crash_while_writing_leaves_the_old_file_whole(tmp_path, monkeypatch, writer):
    from baselines.fuzzy import FLCGains
    from baselines.pid import PIDGains
    from quadflc.common import write_json, write_rows_csv

    target = tmp_path / "out" / ("set.json" if writer != "csv" else "rows.csv")
    write = {"flc": lambda: FLCGains.paper().to_json(target), "pid": lambda: PIDGains().to_json(target),
             "json": lambda: write_json(target, {"a": 1}), "csv": lambda: write_rows_csv(target, [{"a": 1}])}[writer]
    write()
    before = target.read_bytes()
    _crash_before_the_rename(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        write()
    assert target.read_bytes() == before
    assert [p.name for p in target.parent.iterdir()] == [target.name]  # no temporary file left


def test_a_gain_set_file_that_does_not_parse_is_named(tmp_path, monkeypatch):
    from baselines import fuzzy, pid

    folder = tmp_path / "gain_sets"
    shutil.copytree(fuzzy.GAIN_SET_DIR, folder)
    (folder / "cmaes.json").write_text('{"name": "cmaes", "gains": [[1.0, 2')  # cut off mid-write
    monkeypatch.setattr(fuzzy, "GAIN_SET_DIR", folder)
    with pytest.raises(ValueError, match=rf"{folder / 'cmaes.json'}: the gain-set file is not JSON"):
        fuzzy.gain_sets()
    result = _cli("fly", "paper-step", "--gains", "tuned")
    assert result.exit_code == 2 and str(folder / "cmaes.json") in _one_error_line(result)
    (folder / "pid").joinpath("cmaes.json").write_text("[1, 2]")
    monkeypatch.setattr(pid, "PID_GAIN_SET_DIR", folder / "pid")
    with pytest.raises(ValueError, match=r"pid/cmaes.json: the gain-set file must hold a JSON object"):
        pid.pid_gain_sets()


def test_tune_writes_its_run_files_atomically(tmp_path, monkeypatch):
    from train import cmaes

    written = []
    real = cmaes.atomic_write_text
    monkeypatch.setattr(cmaes, "atomic_write_text", lambda path, text: (written.append(Path(path).name), real(path, text)))
    config = cmaes.config_from("flc", "tiny", episodes=1, popsize=2, generations=1)
    cmaes.run(config, tmp_path / "run", heldout_episodes=0, out=tmp_path / "set.json")
    assert {"config.json", "generations.jsonl"} <= set(written)
    json.loads((tmp_path / "set.json").read_text())


# --- 6. resource bounds, checked before anything is allocated -----------------------------------------
def _model_variant(tmp_path, change) -> Path:
    from train.models import shipped_model

    src = shipped_model("gains")
    dst = tmp_path / "m.zip"
    shutil.copy(src, dst)
    meta = json.loads(src.with_suffix(".json").read_text())
    change(meta)
    dst.with_suffix(".json").write_text(json.dumps(meta))
    return dst


@pytest.mark.parametrize(("arch", "message"), [
    ([12000, 12000], r"288,684,013 weights .* at most 16,777,216"),
    ({"pi": [64] * 40, "vf": [64]}, r"40 hidden layers; at most 32"),
    ([2000, 2000], r"policy.pth' is [\d,]+ bytes; the network of its metadata has 8,[\d,]+ float32 weights"),
])
def test_a_network_beyond_the_bounds_or_the_files_weights_is_refused_before_it_is_built(tmp_path, monkeypatch, arch, message):
    import stable_baselines3

    from train.models import load_model

    path = _model_variant(tmp_path, lambda m: m["policy_kwargs"].update(net_arch=arch))
    monkeypatch.setattr(stable_baselines3.PPO, "_setup_model", lambda self: pytest.fail("the network was built"))
    with pytest.raises(ValueError, match=message):
        load_model(path)


def test_a_huge_metadata_file_is_not_read(tmp_path):
    from train.models import load_model

    path = _model_variant(tmp_path, lambda m: None)
    os.truncate(path.with_suffix(".json"), 3 << 30)  # (sparse: 3 GB that take no disk)
    with pytest.raises(ValueError, match=r"the model metadata is 3,221,225,472 bytes; at most 1,048,576 are read"):
        load_model(path)


def test_a_hyperparameter_files_network_and_sizes_are_bounded_before_the_run(tmp_path, monkeypatch):
    from quad_env import _validation
    from train.ppo import train

    with pytest.raises(ValueError, match="288,684,013 weights"):
        train(_tiny_train_config(tmp_path / "a", ppo_kwargs={**TINY_RUN_PPO, "policy_kwargs": {"net_arch": [12000, 12000]}}))
    with pytest.raises(ValueError, match=r"eval_episodes is 1,000,000,000; at most 100,000"):
        train(_tiny_train_config(tmp_path / "b", eval_episodes=10**9))
    monkeypatch.setattr(_validation, "available_memory", lambda: 8 << 30)  # (the estimate against 8.6 GB, on any machine)
    with pytest.raises(ValueError, match=r"1,048,576 envs.* needs about [\d.]+ GB of memory; this machine has 8.59 GB available"):
        train(_tiny_train_config(tmp_path / "c", num_envs=1 << 20))
    with pytest.raises(ValueError, match=r"ppo.n_steps must be an integer in \[1, 1048576\], got 0"):
        train(_tiny_train_config(tmp_path / "d", ppo_kwargs={**TINY_RUN_PPO, "n_steps": 0}))
    assert not any((tmp_path / d).exists() for d in "abcd")
    result = _cli("train", "gains", "--eval-episodes", "1000000000", "--run-dir", str(tmp_path / "e"))
    assert result.exit_code == 2 and "1000000000 is not in the range 0<=x<=100000" in _one_error_line(result)


def test_a_vector_env_that_would_not_fit_in_memory_is_refused_before_it_is_allocated(monkeypatch):
    from quad_env import _validation

    monkeypatch.setattr(_validation, "available_memory", lambda: 1 << 30)
    with pytest.raises(ValueError, match=r"num_envs=1,048,576 needs about [\d.]+ GB of memory; this machine has 1.07 GB"):
        QuadFLCVectorEnv(num_envs=1 << 20)
    with pytest.raises(ValueError, match="needs about"):
        QuadFLCSB3VecEnv(num_envs=1 << 20)


def test_a_recorded_flight_of_a_tiny_dt_is_refused_before_it_is_flown():
    result = _cli("fly", "paper-step", "--dt", "2e-6")
    assert result.exit_code == 2
    assert "10,000,000 dt steps; a recorded flight holds at most 2,000,000" in _one_error_line(result)


def test_simulate_refuses_a_flight_that_would_not_fit_in_memory(monkeypatch):
    from quad_env import _validation

    monkeypatch.setattr(_validation, "available_memory", lambda: 1 << 30)
    with pytest.raises(ValueError, match=r"a flight of 2,000,000 dt steps .* needs about 1.4 GB"):
        simulate("paper-step", FLCCascade(), dt=1e-5)


# --- 7. a corrupt cache entry compiles again, once, with a warning --------------------------------------
def test_a_truncated_cache_index_recompiles_once_with_a_one_line_warning(tmp_path):
    code = "import numpy as np\nimport quad_env\nfrom quad_env.core import all_finite\nprint(all_finite(np.zeros(3)))\n"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(REPO_ROOT)}

    def run() -> str:
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0 and out.stdout.strip() == "True", out.stderr
        return out.stderr

    run()  # (cold: compiles all_finite into the cache)
    [index] = list(tmp_path.rglob("*all_finite*.nbi"))
    index.write_bytes(index.read_bytes()[:7])
    warned = [line for line in run().splitlines() if "numba cache entry" in line]
    assert len(warned) == 1 and str(index) in warned[0] and "compiling it again" in warned[0]
    assert "numba cache entry" not in run()  # (the entry was written again)


# --- 8. one line, not a traceback --------------------------------------------------------------------
def test_a_yaml_tag_in_a_hyperparameter_file_is_one_line(tmp_path):
    evil = tmp_path / "evil.yml"
    evil.write_text("gains: !!python/object/apply:os.system ['touch planted']\n")
    result = _cli("train", "gains", "--hyperparams", str(evil), "--run-dir", str(tmp_path / "run"))
    assert result.exit_code == 2 and f"{evil}: not a hyperparameter file" in _one_error_line(result)
    assert not (tmp_path / "run").exists() and not (REPO_ROOT / "planted").exists()


@pytest.mark.parametrize("option", ["--json", "--csv", "--plot"])
def test_an_output_name_too_long_for_the_file_system_is_one_line(tmp_path, option):
    name = "x" * 300 + (".png" if option == "--plot" else ".json")
    result = _cli("fly", "paper-step", option, str(tmp_path / name))
    assert result.exit_code == 2 and "bytes long; a file or folder name has at most 255" in _one_error_line(result)


def test_a_run_folder_name_too_long_is_one_line(tmp_path):
    result = _cli("train", "gains", "--run-dir", str(tmp_path / ("r" * 300)))
    assert result.exit_code == 2 and "at most 255" in _one_error_line(result)


@pytest.mark.parametrize("text", ["[" * 100_000, '{"a": ' * 40 + "1" + "}" * 40, "{"])
def test_deeply_nested_or_broken_env_kwargs_are_one_line(tmp_path, text):
    result = _cli("train", "gains", "--env-kwargs", text, "--run-dir", str(tmp_path / "run"))
    assert result.exit_code == 2 and "--env-kwargs" in _one_error_line(result)


@pytest.mark.skipif(__import__("importlib").util.find_spec("ray") is not None, reason="ray is installed")
def test_sweep_without_ray_says_to_install_the_extra():
    result = _cli("sweep", str(REPO_ROOT / "train" / "sweeps" / "flc-gains-cmaes.yml"))
    assert result.exit_code == 1 and "install the extra: pip install -e '.[ray]'" in _one_error_line(result)


@pytest.mark.parametrize(("body", "message"), [
    ("name: x\nspace: {seed: [1", "not a YAML sweep file"),
    ("name: x\n", "a sweep needs a space"),
    ("name: x\nspace: 3\n", "space must be a mapping"),
    ("- 1\n", "a sweep file is a mapping"),
])
def test_a_malformed_sweep_file_is_one_line_naming_it(tmp_path, body, message):
    path = tmp_path / "sweep.yml"
    path.write_text(body)
    result = _cli("sweep", str(path))
    assert result.exit_code == 2
    line = _one_error_line(result)
    assert str(path) in line and message in line, line


def _os_error(code: int):
    def fail(path, *args, **kwargs):
        raise OSError(code, os.strerror(code), str(path))
    return fail


def test_a_full_disk_or_a_read_only_folder_is_one_line(tmp_path, monkeypatch):
    from train import cmaes, ppo, rundir

    monkeypatch.setattr(cmaes, "atomic_write_text", _os_error(errno.ENOSPC))
    result = _cli("tune", "flc", "--budget", "tiny", "--run-dir", str(tmp_path / "tune"))
    assert result.exit_code == 1 and "config.json: No space left on device" in _one_error_line(result)
    monkeypatch.setattr(ppo, "atomic_write_bytes", _os_error(errno.ENOSPC))
    result = _cli("train", "gains", "--timesteps", "128", "--num-envs", "4", "--eval-episodes", "0", "--run-dir", str(tmp_path / "full"),
                  "--no-progress")
    assert result.exit_code == 1 and "config.json: No space left on device" in _one_error_line(result)
    (tmp_path / "ro").mkdir()
    monkeypatch.setattr(rundir.os, "open", _os_error(errno.EROFS))  # (root ignores permission bits: simulated)
    result = _cli("train", "--resume", str(tmp_path / "ro"), "--no-progress")
    assert result.exit_code == 1 and ".lock: Read-only file system" in _one_error_line(result)


# --- 9. no wrong result accepted silently ---------------------------------------------------------------
class _HugeYaw:
    """A yaw reference of ``rate`` x max(t, 1) rad."""

    def __init__(self, rate: float) -> None:
        self.rate = rate

    def reference(self, t):
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape + (4,))
        out[..., 2], out[..., 3] = 1.0, self.rate * np.maximum(t, 1.0)
        return out

    def reference_rate(self, t):
        return np.zeros(np.shape(t) + (4,))


def test_a_yaw_reference_beyond_the_cores_precision_is_refused():
    # (it made obs[14:16] NaN from the reset on)
    bound = r"reference\(t\)\[.*\] must be in \[-1\.0+4e\+11, 1\.0+4e\+11\], got 6.3e\+22"
    with pytest.raises(ValueError, match=bound):
        Scenario("far yaw", _HugeYaw(6.3e22), duration=2.0)
    ok = Scenario("a fast yaw", _HugeYaw(1e10), duration=2.0)  # (within the bound: flown, finite)
    obs, _ = QuadFLCEnv(scenario=ok).reset(seed=0)
    assert np.isfinite(obs).all()
    log = simulate(ok, FLCCascade())
    assert np.isfinite(log.state).all()


@pytest.mark.parametrize(("space", "message"), [
    ({"env.dt": 0.15}, r"env_kwargs\['dt'\] = 0.15 is refused"),
    ({"env.dtt": 0.01}, "unknown key 'dtt'"),
    ({"ppo.n_steps": 0}, r"ppo.n_steps must be an integer in \[1, 1048576\], got 0"),
    ({"ppo.n_steps": {"uniform": [8, 64]}}, r"ppo.n_steps must be an integer .*got 8.0"),
    ({"ppo.gamma": {"choice": [0.9, 1.5]}}, r"space\['ppo.gamma'\] = 1.5.*ppo.gamma must be a number in \(0, 1\]"),
    ({"ppo.batch_size": -1}, "ppo.batch_size must be an integer"),
    ({"mode": {"choice": ["gains", "torque"]}}, r"space\['mode'\] must be one of"),
    ({"seed": 5.0}, r"space\['seed'\] must be an integer >= 0"),
    ({"num_envs": 10**9}, "num_envs is 1,000,000,000"),
    ({"ppo.policy_kwargs.net_arch": [12000, 12000]}, "288,684,013 weights"),
])
def test_a_sweep_space_is_checked_against_the_env_and_ppo_before_ray_starts(space, message):
    from train.sweep import SweepSpec

    with pytest.raises((ValueError, TypeError), match=message):
        SweepSpec(name="x", space=space)


@pytest.mark.parametrize(("trial", "message"), [({"total_timesteps": -5}, "trial.total_timesteps"),
                                                ({"eval_episodes": 10**9}, "trial.eval_episodes"),
                                                ({"report_every": 0}, "trial.report_every")])
def test_a_sweeps_trial_settings_are_checked(trial, message):
    from train.sweep import SweepSpec

    with pytest.raises(ValueError, match=message):
        SweepSpec(name="x", trial=trial, space={"seed": 0})


@pytest.mark.parametrize("name", ["../../../x", "a/b", "..", ".hidden", "x\0y", ""])
def test_a_sweeps_experiment_stays_inside_its_storage(tmp_path, name):
    from train.sweep import SweepSpec, experiment_folder

    with pytest.raises(ValueError, match="name must be a folder name"):
        SweepSpec(name=name, space={"seed": 0})
    spec = SweepSpec(name="ok", space={"seed": 0})
    (tmp_path / "storage").mkdir()
    (tmp_path / "storage" / "ok").symlink_to(tmp_path)
    with pytest.raises(ValueError, match="outside the storage folder"):
        experiment_folder(spec, tmp_path / "storage")


def test_a_sweep_whose_every_trial_failed_exits_non_zero(tmp_path, monkeypatch):
    import importlib.util

    from train import sweep

    def failed_sweep(spec, storage, **kwargs):
        rows = [{"trial_id": f"t{i}", "status": "error", "ise_position": None, "_error": f"ValueError: trial {i} blew up"}
                for i in range(3)]
        return sweep.SweepResult(tmp_path, rows, sweep.write_outputs(tmp_path, spec, rows))

    monkeypatch.setattr(sweep, "run_sweep", failed_sweep)
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "ray" else real_find_spec(name, *a))
    result = _cli("sweep", str(REPO_ROOT / "train" / "sweeps" / "flc-gains-cmaes.yml"), "--storage", str(tmp_path))
    assert result.exit_code == 1
    assert "every trial failed (3 of 3); the first error: ValueError: trial 0 blew up" in _one_error_line(result)


@pytest.mark.parametrize(("value", "message"), [(math.nan, "non-finite"), (math.inf, "non-finite"), (3e38, r"beyond 1e\+06"),
                                                ("complex", "complex64")])
def test_non_finite_huge_or_complex_weights_are_refused_at_load(tmp_path, value, message):
    from train.models import load_model, shipped_model

    path = tmp_path / "m.zip"
    src = shipped_model("gains")
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "policy.pth":
                sd = torch.load(io.BytesIO(raw), weights_only=True)
                key = next(k for k in sd if k.endswith("weight"))
                sd[key] = sd[key].to(torch.complex64) if value == "complex" else torch.full_like(sd[key], value)
                buf = io.BytesIO()
                torch.save(sd, buf)
                raw = buf.getvalue()
            zout.writestr(item, raw)
    shutil.copy(src.with_suffix(".json"), path.with_suffix(".json"))
    with pytest.raises(ValueError, match=message):
        load_model(path)


# --- 10. one answer on every front ---------------------------------------------------------------------
def test_numpy_integer_seeds_are_accepted_by_every_front_alike():
    single = QuadFLCEnv().reset(seed=np.int64(5))[0]
    np.testing.assert_array_equal(single, QuadFLCEnv().reset(seed=5)[0])
    np.testing.assert_array_equal(QuadFLCVectorEnv(num_envs=2).reset(seed=np.int64(5))[0][0], single)
    np.testing.assert_array_equal(QuadFLCVectorEnv(num_envs=2).reset(seed=[np.uint32(5), np.int8(6)])[0][0], single)
    sb3 = QuadFLCSB3VecEnv(num_envs=2)
    sb3.seed(np.int64(5))
    np.testing.assert_array_equal(sb3.reset()[0], single.astype(np.float32))


@pytest.mark.parametrize("seed", [5.0, np.float64(5.0), True, "5", -1, 2.5])
def test_a_seed_that_is_not_an_integer_gets_one_answer_everywhere(seed):
    answers = {_error(lambda: QuadFLCEnv().reset(seed=seed)), _error(lambda: QuadFLCVectorEnv(num_envs=2).reset(seed=seed)),
               _error(lambda: QuadFLCSB3VecEnv(num_envs=2).seed(seed))}
    assert len(answers) == 1, answers
    [(kind, message)] = answers
    assert message.startswith("seed must be an integer >= 0 (an int or a NumPy integer) or None, got")


def test_the_vector_env_and_the_sb3_adapter_pickle_and_copy_into_the_same_flight():
    venv = QuadFLCVectorEnv(num_envs=3)
    venv.reset(seed=1)
    sb3 = QuadFLCSB3VecEnv(num_envs=3)
    sb3.seed(1)
    sb3.reset()
    venv_copies = [pickle.loads(pickle.dumps(venv)), copy.deepcopy(venv)]
    sb3_copies = [pickle.loads(pickle.dumps(sb3)), copy.deepcopy(sb3)]
    for k in range(40):
        a = np.full((3, 6), 0.1 * (k % 7) - 0.3)
        obs = venv.step(a)[0]
        for c in venv_copies:
            np.testing.assert_array_equal(c.step(a)[0], obs)
        for env in (sb3, *sb3_copies):
            env.step_async(a)
        obs = sb3.step_wait()[0]
        for c in sb3_copies:
            np.testing.assert_array_equal(c.step_wait()[0], obs)


def test_a_second_ctrl_c_while_saving_says_what_was_kept(tmp_path, monkeypatch):
    from train import ppo

    def interrupted_twice(config):  # the run checkpointed, then Ctrl-C, then Ctrl-C again inside save_model
        (config.run_dir / "checkpoints" / "ckpt_000000000128").mkdir(parents=True)
        (config.run_dir / "checkpoints" / "ckpt_000000000128" / "state.json").write_text("{}")
        (config.run_dir / "config.json").write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(ppo, "train", interrupted_twice)
    run_dir = tmp_path / "run"
    result = _cli("train", "gains", "--run-dir", str(run_dir), "--no-progress")
    assert result.exit_code == 130
    said = " ".join(result.output.split())
    assert "no model was saved this time" in said and f"--resume {run_dir} continues from ckpt_000000000128" in said
    assert "before training started" not in said


METADATA_MUTATIONS = {
    "num_timesteps inf": ("num_timesteps", math.inf), "num_timesteps 10**400": ("num_timesteps", 10**400),
    "num_timesteps list": ("num_timesteps", [1]), "policy list": ("policy", ["MlpPolicy"]), "policy dict": ("policy", {}),
    "mode list": ("mode", ["gains"]), "action_size float": ("action_size", 6.5), "action_size huge": ("action_size", 10**400),
    "observation_size str": ("observation_size", "23"), "policy_kwargs list": ("policy_kwargs", [1]),
    "env_kwargs list": ("env_kwargs", [1]), "format str": ("format", "2"), "obs var huge int": ("obs_normalization.var", 10**400),
    "net_arch nested": ("policy_kwargs.net_arch", [[64]]), "log_std_init 1e400": ("policy_kwargs.log_std_init", 10**400),
    "decimation 1e400": ("env_kwargs.decimation", 10**400), "algorithm list": ("algorithm", ["PPO"]),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(METADATA_MUTATIONS), ids=sorted(METADATA_MUTATIONS))
def test_load_model_raises_value_error_for_any_malformed_metadata(tmp_path, name):
    from train.models import load_model

    key, value = METADATA_MUTATIONS[name]

    def change(meta):
        *path, last = key.split(".")
        target = meta
        for part in path:
            target = target[part]
        target[last] = [value] * len(target[last]) if last == "var" else value

    path = _model_variant(tmp_path, change)
    with pytest.raises(ValueError) as info:
        load_model(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


# --- 11. the warm-up compiles every kernel the commands use --------------------------------------------
WARMED_UP_COMMANDS = """
import importlib, json, pkgutil, sys
from pathlib import Path
from numba.core.registry import CPUDispatcher
import quad_env
from quad_env.warmup import warm_up

def signatures():
    out = {}
    for info in pkgutil.walk_packages(quad_env.__path__, "quad_env."):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == module.__name__:
                out[f"{module.__name__}.{name}"] = {str(s) for s in value.signatures}
    return out

warm_up()
warm = signatures()
from baselines.fuzzy import FLCCascade
from baselines.pid import PIDCascade
from quadflc.common import flight_contender, fly
from quadflc.model_controller import ModelController
from train.config import TrainConfig, load_hyperparams
from train.evaluate import episode_set, evaluate
from train.models import shipped_model
from train.ppo import train

for controller in (FLCCascade(), PIDCascade(), *(ModelController(shipped_model(m)) for m in ("gains", "residual", "direct", "rates"))):
    fly("paper-step", controller, "paper", 0.01)
    fly("random", controller, "paper", 0.01, seed=3)
for controller in (FLCCascade(), PIDCascade()):
    evaluate(flight_contender(controller), episode_set("random-disturbed", 3, 0), {"dt": 0.01})
for mode in ("gains", "direct"):  # (256 envs: the parallel kernels; 64 envs with the extended observation)
    n = load_hyperparams(mode)["num_envs"]
    train(TrainConfig(mode=mode, total_timesteps=32 * n, num_envs=n, eval_episodes=2, eval_freq=1, checkpoint_freq=32 * n,
                      run_dir=Path(sys.argv[1]) / mode, ppo_kwargs={"n_steps": 32, "batch_size": 32 * n, "n_epochs": 1},
                      progress_bar=False, tensorboard=False))
print(json.dumps({k: sorted(v - warm.get(k, set())) for k, v in signatures().items() if v - warm.get(k, set())}))
"""


@pytest.mark.slow
def test_after_the_warm_up_the_commands_flights_comparisons_and_training_compile_nothing(tmp_path):
    """In a process of its own: the warm-up's calls (loaded from the cache, or compiled), then what
    ``fly``, ``compare`` and ``train`` run, at tiny sizes.  No kernel of the core may get a
    signature the warm-up did not give it: each would compile on a user's first command."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO_ROOT)}
    out = subprocess.run([sys.executable, "-c", WARMED_UP_COMMANDS, str(tmp_path)], env=env, cwd=REPO_ROOT, capture_output=True,
                         text=True, timeout=1800)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}
