"""Reference trajectories: x_d(t), y_d(t), z_d(t), psi_d(t) and their analytic first derivatives.

**The protocol** (all a trajectory needs, so you can bring your own)::

    class MyTrajectory:
        def reference(self, t: np.ndarray) -> np.ndarray:       # shape t.shape + (4,)
            ...  # columns x_d [m], y_d [m], z_d [m], psi_d [rad]
        def reference_rate(self, t: np.ndarray) -> np.ndarray:  # shape t.shape + (4,)
            ...  # their time derivatives [m/s, m/s, m/s, rad/s]

Both must accept any array of times and be vectorised.  The envs and :func:`quad_env.simulate`
sample them on the control grid.  Built-in trajectories are :class:`SineSum` objects, a form the
compiled core evaluates itself: per axis ``c0 + c1 t + sum_k A_k sin(w_k t + p_k)`` (three
sinusoids), which covers set-points, ramps, helices, ellipses, circles and figure-eights.

**Families** (``sample(rng) -> trajectory``) draw random members for training and for held-out
evaluation; :class:`Mixture` mixes families.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from quad_env._validation import MAX_DURATION, check_array, check_name, check_number, check_range, show

N_SINES = 3
AXIS_COEFFS = 2 + 3 * N_SINES  # c0, c1, then (A, w, p) per sinusoid
#: bounds of the built-in trajectories' arguments: |offset| (m, or rad for psi), |amplitude| (m),
#: |rate| (m/s, rad/s: omegas and climb rates), |phase| (rad), period (s)
OFFSET_MAX = 1e4
AMPLITUDE_MAX = 1e4
RATE_MAX = 1e3
PHASE_MAX = 1e4
PERIOD_RANGE = (0.1, 1e6)
#: |coefficient| of a SineSum: what the builders' bounds add up to, well below any overflow
COEFFICIENT_MAX = 1e6
#: the largest |reference| (m, rad) and |reference rate| (m/s, rad/s) a user trajectory may return:
#: what a SineSum reaches at most within MAX_DURATION (``c0 + c1 t + 3 A``, ``c1 + 3 A w``).  Far
#: beyond them the core's angle arithmetic loses every digit (a yaw reference of 1e23 rad made the
#: desired angles NaN)
REFERENCE_MAX = COEFFICIENT_MAX * (1 + MAX_DURATION + N_SINES)
REFERENCE_RATE_MAX = COEFFICIENT_MAX * (1 + N_SINES * COEFFICIENT_MAX)


@runtime_checkable
class Trajectory(Protocol):
    def reference(self, t: np.ndarray) -> np.ndarray: ...

    def reference_rate(self, t: np.ndarray) -> np.ndarray: ...


class SineSum:
    """Per axis ``c0 + c1 t + sum_k A_k sin(w_k t + p_k)``; coefficients of shape (4, 11), each
    |c| <= COEFFICIENT_MAX (1e6)."""

    def __init__(self, coefficients: np.ndarray, name: str = "sine-sum") -> None:
        if _finite_table(coefficients):  # nested lists of bounded floats (the builders' form): no array checks needed
            self.coefficients = np.array(coefficients, dtype=np.float64)
        else:
            self.coefficients = np.array(check_array("coefficients", coefficients, (4, AXIS_COEFFS), bound=COEFFICIENT_MAX))
        self.coefficients.setflags(write=False)
        self.name = check_name("SineSum name", name)

    def reference(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[..., None]
        c = self.coefficients
        out = c[:, 0] + c[:, 1] * t
        for k in range(N_SINES):
            a, w, p = c[:, 2 + 3 * k], c[:, 3 + 3 * k], c[:, 4 + 3 * k]
            out = out + a * np.sin(w * t + p)
        return out

    def reference_rate(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[..., None]
        c = self.coefficients
        out = c[:, 1] + 0.0 * t
        for k in range(N_SINES):
            a, w, p = c[:, 2 + 3 * k], c[:, 3 + 3 * k], c[:, 4 + 3 * k]
            out = out + a * w * np.cos(w * t + p)
        return out

    def start(self) -> list[float]:
        """``reference(0)`` as four floats, without array overhead (the env's resets use it)."""
        out = []
        for row in self.coefficients.tolist():
            v = row[0]
            for k in range(N_SINES):
                v = v + row[2 + 3 * k] * math.sin(row[4 + 3 * k])
            out.append(v)
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def _finite_table(value: object) -> bool:
    return (isinstance(value, list) and len(value) == 4
            and all(isinstance(r, list) and len(r) == AXIS_COEFFS and all(isinstance(v, float) and abs(v) <= COEFFICIENT_MAX for v in r)
                    for r in value))  # fmt: skip


class _Builder:
    """Fills a (4, 11) coefficient table axis by axis (Python lists: cheap for the env's resets)."""

    AXES = {"x": 0, "y": 1, "z": 2, "psi": 3}

    def __init__(self) -> None:
        self.rows = [[0.0] * AXIS_COEFFS for _ in range(4)]
        self.n = [0, 0, 0, 0]

    @property
    def c(self) -> list[list[float]]:
        return self.rows

    def const(self, axis: str, value: float, slope: float = 0.0) -> _Builder:
        row = self.rows[self.AXES[axis]]
        row[0] += value
        row[1] += slope
        return self

    def sine(self, axis: str, amplitude: float, omega: float, phase: float) -> _Builder:
        i = self.AXES[axis]
        k = self.n[i]
        self.rows[i][2 + 3 * k : 5 + 3 * k] = (amplitude, omega, phase)
        self.n[i] += 1
        return self


def _checked(builder: str, **values: tuple[float, float]) -> None:
    """Each value within +-bound (or within [low, high] for a (low, high) bound), named ``builder name``."""
    for name, (value, bound) in values.items():
        lo, hi = bound if isinstance(bound, tuple) else (-bound, bound)
        check_number(f"{builder} {name}", value, low=lo, high=hi)


def Setpoint(x: float, y: float, z: float, psi: float) -> SineSum:  # noqa: N802 - a constructor
    """A constant reference (m, m, m; psi in rad): |x|, |y|, |z|, |psi| <= 1e4."""
    _checked("Setpoint", x=(x, OFFSET_MAX), y=(y, OFFSET_MAX), z=(z, OFFSET_MAX), psi=(psi, OFFSET_MAX))
    return SineSum(_Builder().const("x", float(x)).const("y", float(y)).const("z", float(z)).const("psi", float(psi)).c, "setpoint")


def Helix(  # noqa: N802 - a constructor
    radius: float = 0.2, omega: float = 0.5, climb_rate: float = 1.0, psi: float = math.radians(60),
    phase: float = math.pi / 2, y_phase_offset: float = 1.0, z0: float = 0.0,
) -> SineSum:
    """The paper's helix (scenario 2) with its defaults:
    ``x_d = 0.2 sin((t + pi)/2)``, ``y_d = 0.2 sin((t + pi)/2 + 1)``, ``z_d = t``, ``psi_d = 60 deg``.
    Bounds: radius in [0, 1e4] m, |omega|, |climb_rate| <= 1e3, |psi|, |z0| <= 1e4, |phase|,
    |y_phase_offset| <= 1e4 rad.
    """
    _checked("Helix", radius=(radius, (0.0, AMPLITUDE_MAX)), omega=(omega, RATE_MAX), climb_rate=(climb_rate, RATE_MAX),
             psi=(psi, OFFSET_MAX), phase=(phase, PHASE_MAX), y_phase_offset=(y_phase_offset, PHASE_MAX), z0=(z0, OFFSET_MAX))
    radius, omega, phase = float(radius), float(omega), float(phase)
    b = _Builder().sine("x", radius, omega, phase).sine("y", radius, omega, phase + float(y_phase_offset))
    return SineSum(b.const("z", float(z0), float(climb_rate)).const("psi", float(psi)).c, "helix")


def Ellipse(  # noqa: N802 - a constructor
    x_amplitude: float = 1.0, y_amplitude: float = 3.0, z_amplitude: float = 3.0, z_center: float = 5.0,
    period: float = 60.0, psi: float = math.radians(90), x_center: float = 0.0, y_center: float = 0.0,
) -> SineSum:
    """The paper's large ellipse (scenario 3) with its defaults, w = pi/30:
    ``x_d = -sin(w t + pi/2)``, ``y_d = -3 sin(w t + pi)``, ``z_d = 5 - 3 sin(w t + pi/2)``,
    ``psi_d = 90 deg``.  Amplitudes scale each axis; ``period`` is 2 pi / w.  Bounds:
    amplitudes, centres and psi within +-1e4, period in [0.1, 1e6] s.
    """
    _checked("Ellipse", x_amplitude=(x_amplitude, AMPLITUDE_MAX), y_amplitude=(y_amplitude, AMPLITUDE_MAX),
             z_amplitude=(z_amplitude, AMPLITUDE_MAX), z_center=(z_center, OFFSET_MAX), period=(period, PERIOD_RANGE),
             psi=(psi, OFFSET_MAX), x_center=(x_center, OFFSET_MAX), y_center=(y_center, OFFSET_MAX))
    w = 2 * math.pi / float(period)
    b = (_Builder().const("x", float(x_center)).sine("x", -float(x_amplitude), w, math.pi / 2)
         .const("y", float(y_center)).sine("y", -float(y_amplitude), w, math.pi)
         .const("z", float(z_center)).sine("z", -float(z_amplitude), w, math.pi / 2).const("psi", float(psi)))  # fmt: skip
    return SineSum(b.c, "ellipse")


def FigureEight(  # noqa: N802 - a constructor
    x_amplitude: float = 1.5, y_amplitude: float = 1.0, z: float = 2.0, period: float = 12.0,
    psi: float = 0.0, x_center: float = 0.0, y_center: float = 0.0, phase: float = 0.0,
) -> SineSum:
    """A horizontal figure-eight (lemniscate of Gerono): ``x = X sin(w t)``, ``y = Y sin(2 w t)``.
    Bounds: amplitudes, z, centres and psi within +-1e4, period in [0.1, 1e6] s, |phase| <= 1e4 rad."""
    _checked("FigureEight", x_amplitude=(x_amplitude, AMPLITUDE_MAX), y_amplitude=(y_amplitude, AMPLITUDE_MAX), z=(z, OFFSET_MAX),
             period=(period, PERIOD_RANGE), psi=(psi, OFFSET_MAX), x_center=(x_center, OFFSET_MAX), y_center=(y_center, OFFSET_MAX),
             phase=(phase, PHASE_MAX))
    w = 2 * math.pi / float(period)
    phase = float(phase)
    b = (_Builder().const("x", float(x_center)).sine("x", float(x_amplitude), w, phase)
         .const("y", float(y_center)).sine("y", float(y_amplitude), 2 * w, 2 * phase).const("z", float(z)).const("psi", float(psi)))  # fmt: skip
    return SineSum(b.c, "figure-eight")


# families -----------------------------------------------------------------------------------
def _draw(rng: np.random.Generator, *bounds: Sequence[float]) -> list[float]:
    """One uniform draw in each (low, high) range, in a single generator call."""
    # rng.uniform(lo, hi) with arrays, draw for draw (low + (high - low) * next_double), at a
    # tenth of its cost on arrays this small
    return [float(lo) + (float(hi) - float(lo)) * r for (lo, hi), r in zip(bounds, rng.random(len(bounds)).tolist())]


def _check_ranges(family: object, **bounds: float | tuple[float, float]) -> None:
    """Each named field of ``family`` a (low, high) pair within +-bound (or [low, high]), stored as a tuple of floats."""
    for name, bound in bounds.items():
        lo, hi = bound if isinstance(bound, tuple) else (-bound, bound)
        object.__setattr__(family, name, check_range(f"{type(family).__name__} {name}", getattr(family, name), low=lo, high=hi))


@dataclass(frozen=True)
class RandomSetpoints:
    """Set-points with x, y, z, psi uniform in the given ranges (m, m, m, rad; within +-1e4)."""

    x: tuple[float, float] = (-2.0, 2.0)
    y: tuple[float, float] = (-2.0, 2.0)
    z: tuple[float, float] = (0.5, 4.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        _check_ranges(self, x=OFFSET_MAX, y=OFFSET_MAX, z=OFFSET_MAX, psi=OFFSET_MAX)

    def sample(self, rng: np.random.Generator) -> SineSum:
        x, y, z, psi = _draw(rng, self.x, self.y, self.z, self.psi)
        return Setpoint(x, y, z, psi)


@dataclass(frozen=True)
class RandomHelices:
    """Helices with random radius, angular rate, climb rate, phase and yaw (ranges within Helix's bounds)."""

    radius: tuple[float, float] = (0.1, 1.0)
    omega: tuple[float, float] = (0.2, 1.0)
    climb_rate: tuple[float, float] = (-0.3, 0.5)
    z0: tuple[float, float] = (1.0, 3.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        _check_ranges(self, radius=(0.0, AMPLITUDE_MAX), omega=RATE_MAX, climb_rate=RATE_MAX, z0=OFFSET_MAX, psi=OFFSET_MAX)

    def sample(self, rng: np.random.Generator) -> SineSum:
        radius, omega, climb, z0, psi, phase = _draw(rng, self.radius, self.omega, self.climb_rate, self.z0, self.psi,
                                                     (0.0, 2 * math.pi))
        return Helix(radius, omega, climb, psi, phase=phase, y_phase_offset=math.pi / 2, z0=z0)


@dataclass(frozen=True)
class RandomEllipses:
    """Ellipses with random axes, period, centre and yaw (ranges within Ellipse's bounds)."""

    x_amplitude: tuple[float, float] = (0.3, 2.0)
    y_amplitude: tuple[float, float] = (0.3, 3.0)
    z_amplitude: tuple[float, float] = (0.0, 1.5)
    z_center: tuple[float, float] = (1.5, 4.0)
    period: tuple[float, float] = (10.0, 60.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        _check_ranges(self, x_amplitude=AMPLITUDE_MAX, y_amplitude=AMPLITUDE_MAX, z_amplitude=AMPLITUDE_MAX, z_center=OFFSET_MAX,
                      period=PERIOD_RANGE, psi=OFFSET_MAX)
        # (the ellipse's z centre is drawn as z_center + z_amplitude, see sample)
        for k in (0, 1):
            if abs(self.z_center[k] + self.z_amplitude[k]) > OFFSET_MAX:
                raise ValueError(f"RandomEllipses z_center + z_amplitude must stay within +-{OFFSET_MAX:g} m (the ellipse's z centre), "
                                 f"got {self.z_center!r} + {self.z_amplitude!r}")

    def sample(self, rng: np.random.Generator) -> SineSum:
        ax, ay, az, zc, period, psi = _draw(rng, self.x_amplitude, self.y_amplitude, self.z_amplitude, self.z_center,
                                            self.period, self.psi)
        # centred so that the reference starts near the origin's column (x_d(0) = -ax + ax = 0)
        return Ellipse(ax, ay, az, zc + az, period, psi, x_center=ax)


@dataclass(frozen=True)
class RandomFigureEights:
    """Figure-eights with random size, period, altitude and yaw (ranges within FigureEight's bounds)."""

    x_amplitude: tuple[float, float] = (0.5, 2.0)
    y_amplitude: tuple[float, float] = (0.3, 1.5)
    z: tuple[float, float] = (1.0, 4.0)
    period: tuple[float, float] = (8.0, 30.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        _check_ranges(self, x_amplitude=AMPLITUDE_MAX, y_amplitude=AMPLITUDE_MAX, z=OFFSET_MAX, period=PERIOD_RANGE, psi=OFFSET_MAX)

    def sample(self, rng: np.random.Generator) -> SineSum:
        return FigureEight(*_draw(rng, self.x_amplitude, self.y_amplitude, self.z, self.period, self.psi))


@dataclass(frozen=True)
class Mixture:
    """Draw a family with the given weights, then a member of it."""

    families: tuple = (RandomSetpoints(), RandomHelices(), RandomEllipses(), RandomFigureEights())
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.families, (str, bytes)) or not hasattr(self.families, "__iter__"):
            raise TypeError(f"Mixture families must be a sequence of families (objects with sample(rng)), got {show(self.families)}")
        families = tuple(self.families)
        if not families:
            raise ValueError("Mixture families must not be empty")
        for i, f in enumerate(families):
            if not callable(getattr(f, "sample", None)):
                raise TypeError(f"Mixture families[{i}] must have a sample(rng) method, got {type(f).__name__}")
        object.__setattr__(self, "families", families)
        if self.weights is not None:
            w = check_array(f"Mixture weights ({len(families)} numbers >= 0)", self.weights, (len(families),), low=0.0)
            if not w.sum() > 0:
                raise ValueError(f"Mixture weights must be {len(families)} non-negative numbers with a positive sum, got {show(self.weights)}")
            object.__setattr__(self, "weights", tuple(w.tolist()))

    def sample(self, rng: np.random.Generator):
        if self.weights is None:
            i = int(rng.integers(len(self.families)))
        else:
            w = np.cumsum(np.asarray(self.weights, dtype=np.float64))
            i = min(int(np.searchsorted(w, rng.uniform() * w[-1], side="right")), len(self.families) - 1)
        return self.families[i].sample(rng)


def check_trajectory(value: object, argument: str = "trajectory") -> Trajectory:
    if not (callable(getattr(value, "reference", None)) and callable(getattr(value, "reference_rate", None))):
        raise TypeError(f"{argument} must implement reference(t) and reference_rate(t) (see quad_env.trajectory), got {type(value).__name__}")
    return value  # type: ignore[return-value]


def reference_table(trajectory: Trajectory, times: np.ndarray, argument: str = "trajectory") -> np.ndarray:
    """``[x_d, y_d, z_d, psi_d, dx_d, dy_d, dz_d, dpsi_d]`` at each time: shape times.shape + (8,).
    The trajectory must return real, finite numbers of shape times.shape + (4,), at most
    REFERENCE_MAX (REFERENCE_RATE_MAX for the rates) in magnitude."""
    expected = np.shape(times) + (4,)
    ref = check_array(f"{argument}.reference(t)", trajectory.reference(times), expected, bound=REFERENCE_MAX)
    rate = check_array(f"{argument}.reference_rate(t)", trajectory.reference_rate(times), expected, bound=REFERENCE_RATE_MAX)
    return np.concatenate([ref, rate], axis=-1)
