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

from quad_env._validation import check_array, check_number

N_SINES = 3
AXIS_COEFFS = 2 + 3 * N_SINES  # c0, c1, then (A, w, p) per sinusoid


@runtime_checkable
class Trajectory(Protocol):
    def reference(self, t: np.ndarray) -> np.ndarray: ...

    def reference_rate(self, t: np.ndarray) -> np.ndarray: ...


class SineSum:
    """Per axis ``c0 + c1 t + sum_k A_k sin(w_k t + p_k)``; coefficients of shape (4, 11)."""

    def __init__(self, coefficients: np.ndarray, name: str = "sine-sum") -> None:
        if _finite_table(coefficients):  # nested lists of finite floats (the builders' form): no array checks needed
            self.coefficients = np.array(coefficients, dtype=np.float64)
        else:
            self.coefficients = check_array("coefficients", coefficients, (4, AXIS_COEFFS))
        self.coefficients.setflags(write=False)
        self.name = name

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
            and all(isinstance(r, list) and len(r) == AXIS_COEFFS and all(isinstance(v, float) and math.isfinite(v) for v in r) for r in value))  # fmt: skip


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


def Setpoint(x: float, y: float, z: float, psi: float) -> SineSum:  # noqa: N802 - a constructor
    """A constant reference (psi in rad)."""
    for name, v in (("x", x), ("y", y), ("z", z), ("psi", psi)):
        check_number(f"Setpoint {name}", v)
    return SineSum(_Builder().const("x", x).const("y", y).const("z", z).const("psi", psi).c, "setpoint")


def Helix(  # noqa: N802 - a constructor
    radius: float = 0.2, omega: float = 0.5, climb_rate: float = 1.0, psi: float = math.radians(60),
    phase: float = math.pi / 2, y_phase_offset: float = 1.0, z0: float = 0.0,
) -> SineSum:
    """The paper's helix (scenario 2) with its defaults:
    ``x_d = 0.2 sin((t + pi)/2)``, ``y_d = 0.2 sin((t + pi)/2 + 1)``, ``z_d = t``, ``psi_d = 60 deg``.
    """
    check_number("Helix radius", radius, low=0.0)
    check_number("Helix omega", omega)
    b = _Builder().sine("x", radius, omega, phase).sine("y", radius, omega, phase + y_phase_offset)
    return SineSum(b.const("z", z0, climb_rate).const("psi", psi).c, "helix")


def Ellipse(  # noqa: N802 - a constructor
    x_amplitude: float = 1.0, y_amplitude: float = 3.0, z_amplitude: float = 3.0, z_center: float = 5.0,
    period: float = 60.0, psi: float = math.radians(90), x_center: float = 0.0, y_center: float = 0.0,
) -> SineSum:
    """The paper's large ellipse (scenario 3) with its defaults, w = pi/30:
    ``x_d = -sin(w t + pi/2)``, ``y_d = -3 sin(w t + pi)``, ``z_d = 5 - 3 sin(w t + pi/2)``,
    ``psi_d = 90 deg``.  Amplitudes scale each axis; ``period`` is 2 pi / w.
    """
    check_number("Ellipse period", period, low=0.0, low_open=True)
    w = 2 * math.pi / period
    b = (_Builder().const("x", x_center).sine("x", -x_amplitude, w, math.pi / 2)
         .const("y", y_center).sine("y", -y_amplitude, w, math.pi)
         .const("z", z_center).sine("z", -z_amplitude, w, math.pi / 2).const("psi", psi))  # fmt: skip
    return SineSum(b.c, "ellipse")


def FigureEight(  # noqa: N802 - a constructor
    x_amplitude: float = 1.5, y_amplitude: float = 1.0, z: float = 2.0, period: float = 12.0,
    psi: float = 0.0, x_center: float = 0.0, y_center: float = 0.0, phase: float = 0.0,
) -> SineSum:
    """A horizontal figure-eight (lemniscate of Gerono): ``x = X sin(w t)``, ``y = Y sin(2 w t)``."""
    check_number("FigureEight period", period, low=0.0, low_open=True)
    w = 2 * math.pi / period
    b = (_Builder().const("x", x_center).sine("x", x_amplitude, w, phase)
         .const("y", y_center).sine("y", y_amplitude, 2 * w, 2 * phase).const("z", z).const("psi", psi))  # fmt: skip
    return SineSum(b.c, "figure-eight")


# families -----------------------------------------------------------------------------------
def _draw(rng: np.random.Generator, *bounds: Sequence[float]) -> list[float]:
    """One uniform draw in each (low, high) range, in a single generator call."""
    # rng.uniform(lo, hi) with arrays, draw for draw (low + (high - low) * next_double), at a
    # tenth of its cost on arrays this small
    return [float(lo) + (float(hi) - float(lo)) * r for (lo, hi), r in zip(bounds, rng.random(len(bounds)).tolist())]


def _check_range(name: str, bounds: Sequence[float]) -> tuple[float, float]:
    if len(bounds) != 2 or not all(math.isfinite(b) for b in bounds) or bounds[0] > bounds[1]:
        raise ValueError(f"{name} must be a (low, high) pair of finite numbers with low <= high, got {bounds!r}")
    return float(bounds[0]), float(bounds[1])


@dataclass(frozen=True)
class RandomSetpoints:
    """Set-points with x, y, z, psi uniform in the given ranges (m, m, m, rad)."""

    x: tuple[float, float] = (-2.0, 2.0)
    y: tuple[float, float] = (-2.0, 2.0)
    z: tuple[float, float] = (0.5, 4.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "psi"):
            _check_range(f"RandomSetpoints {name}", getattr(self, name))

    def sample(self, rng: np.random.Generator) -> SineSum:
        x, y, z, psi = _draw(rng, self.x, self.y, self.z, self.psi)
        return Setpoint(x, y, z, psi)


@dataclass(frozen=True)
class RandomHelices:
    """Helices with random radius, angular rate, climb rate, phase and yaw."""

    radius: tuple[float, float] = (0.1, 1.0)
    omega: tuple[float, float] = (0.2, 1.0)
    climb_rate: tuple[float, float] = (-0.3, 0.5)
    z0: tuple[float, float] = (1.0, 3.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("radius", "omega", "climb_rate", "z0", "psi"):
            _check_range(f"RandomHelices {name}", getattr(self, name))

    def sample(self, rng: np.random.Generator) -> SineSum:
        radius, omega, climb, z0, psi, phase = _draw(rng, self.radius, self.omega, self.climb_rate, self.z0, self.psi,
                                                     (0.0, 2 * math.pi))
        return Helix(radius, omega, climb, psi, phase=phase, y_phase_offset=math.pi / 2, z0=z0)


@dataclass(frozen=True)
class RandomEllipses:
    """Ellipses with random axes, period, centre and yaw."""

    x_amplitude: tuple[float, float] = (0.3, 2.0)
    y_amplitude: tuple[float, float] = (0.3, 3.0)
    z_amplitude: tuple[float, float] = (0.0, 1.5)
    z_center: tuple[float, float] = (1.5, 4.0)
    period: tuple[float, float] = (10.0, 60.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("x_amplitude", "y_amplitude", "z_amplitude", "z_center", "period", "psi"):
            _check_range(f"RandomEllipses {name}", getattr(self, name))
        if self.period[0] <= 0:
            raise ValueError(f"RandomEllipses period must be > 0, got {self.period!r}")

    def sample(self, rng: np.random.Generator) -> SineSum:
        ax, ay, az, zc, period, psi = _draw(rng, self.x_amplitude, self.y_amplitude, self.z_amplitude, self.z_center,
                                            self.period, self.psi)
        # centred so that the reference starts near the origin's column (x_d(0) = -ax + ax = 0)
        return Ellipse(ax, ay, az, zc + az, period, psi, x_center=ax)


@dataclass(frozen=True)
class RandomFigureEights:
    """Figure-eights with random size, period, altitude and yaw."""

    x_amplitude: tuple[float, float] = (0.5, 2.0)
    y_amplitude: tuple[float, float] = (0.3, 1.5)
    z: tuple[float, float] = (1.0, 4.0)
    period: tuple[float, float] = (8.0, 30.0)
    psi: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("x_amplitude", "y_amplitude", "z", "period", "psi"):
            _check_range(f"RandomFigureEights {name}", getattr(self, name))
        if self.period[0] <= 0:
            raise ValueError(f"RandomFigureEights period must be > 0, got {self.period!r}")

    def sample(self, rng: np.random.Generator) -> SineSum:
        return FigureEight(*_draw(rng, self.x_amplitude, self.y_amplitude, self.z, self.period, self.psi))


@dataclass(frozen=True)
class Mixture:
    """Draw a family with the given weights, then a member of it."""

    families: tuple = (RandomSetpoints(), RandomHelices(), RandomEllipses(), RandomFigureEights())
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not self.families:
            raise ValueError("Mixture families must not be empty")
        for f in self.families:
            if not hasattr(f, "sample"):
                raise TypeError(f"Mixture families must have a sample(rng) method, got {type(f).__name__}")
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=np.float64)
            if w.shape != (len(self.families),) or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
                raise ValueError(f"Mixture weights must be {len(self.families)} non-negative numbers with a positive sum, got {self.weights!r}")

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


def reference_table(trajectory: Trajectory, times: np.ndarray) -> np.ndarray:
    """``[x_d, y_d, z_d, psi_d, dx_d, dy_d, dz_d, dpsi_d]`` at each time: shape times.shape + (8,)."""
    ref = np.asarray(trajectory.reference(times), dtype=np.float64)
    rate = np.asarray(trajectory.reference_rate(times), dtype=np.float64)
    expected = np.shape(times) + (4,)
    if ref.shape != expected or rate.shape != expected:
        raise ValueError(f"trajectory.reference/reference_rate must return shape {expected}, got {ref.shape} and {rate.shape}")
    table = np.concatenate([ref, rate], axis=-1)
    if not np.all(np.isfinite(table)):
        raise ValueError("trajectory returned non-finite references")
    return table
