"""Disturbances: additive terms on the six acceleration rows of Eq. 13 (the delta of Eq. 9).

A disturbance is an object; objects compose with ``+``.  Each one lowers to a small table of
*terms* that the compiled core evaluates at every Runge-Kutta stage, so a disturbance costs the
same whether it is flown by :func:`quad_env.simulate`, the single env or the vector env.

Rows are named ``"phi", "theta", "psi"`` (rad/s^2, the angular acceleration rows) and
``"x", "y", "z"`` (m/s^2).  The paper's pulse acts on all six (docs/fidelity.md section 4).

Bring your own: subclass :class:`Disturbance` and implement ``terms()`` returning an array of
shape ``(K, TERM_SIZE)`` built with :func:`gaussian_term` / :func:`box_term`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quad_env._validation import check_array, check_integer, check_number, check_range, check_terms, show, unknown_name_message

ROWS = ("phi", "theta", "psi", "x", "y", "z")
#: A term is [kind, t_start, t_end, center, width, d_phi, d_theta, d_psi, d_x, d_y, d_z].
TERM_SIZE = 11
KIND_GAUSSIAN = 0.0  # amplitude * exp(-(t - center)^2 / (2 width^2)) for t_start <= t < t_end
KIND_BOX = 1.0  # amplitude for t_start <= t < t_end
KIND_NONE = -1.0  # padding
#: a Gaussian term counts within this many widths of its centre (beyond, its relative size is < 2e-14)
PULSE_CUTOFF = 8.0
#: bounds of every disturbance: |amplitude| (m/s^2 or rad/s^2), |time| (s: centres, windows), width (s)
AMPLITUDE_MAX = 1e4
TIME_MAX = 1e6
WIDTH_MIN = 1e-6
#: most gusts one RandomGusts draws
MAX_GUSTS = 1000


@functools.lru_cache(maxsize=64)
def _row_indices(rows: tuple[str, ...], argument: str) -> tuple[int, ...]:
    if not rows:
        raise ValueError(f"{argument}: rows must name at least one of {ROWS}")
    for r in rows:
        if r not in ROWS:
            raise ValueError(unknown_name_message(f"{argument} row", r, ROWS))
    if len(set(rows)) != len(rows):
        raise ValueError(f"{argument}: rows must not repeat, got {rows}")
    return tuple(ROWS.index(r) for r in rows)


def _row_vector(rows: Sequence[str], amplitude: float | Sequence[float], argument: str) -> np.ndarray:
    """The six-row vector of ``amplitude`` (one number, or one per row; |amplitude| <= AMPLITUDE_MAX) on ``rows``."""
    if isinstance(rows, str):
        rows = (rows,)
    try:
        idx = _row_indices(tuple(rows), argument)
    except TypeError:  # not a sequence, or unhashable row names
        raise ValueError(f"{argument}: rows must be names from {ROWS}, got {show(rows)}") from None
    vec = np.zeros(6)
    if isinstance(amplitude, (int, float)) and not isinstance(amplitude, bool):  # the common case, without arrays
        vec[list(idx)] = check_number(f"{argument} amplitude", amplitude, low=-AMPLITUDE_MAX, high=AMPLITUDE_MAX)
        return vec
    if np.ndim(amplitude) == 0 and not isinstance(amplitude, (str, bytes)):
        vec[list(idx)] = check_number(f"{argument} amplitude", amplitude, low=-AMPLITUDE_MAX, high=AMPLITUDE_MAX)
        return vec
    amp = check_array(f"{argument} amplitude (one number or one per row, {len(idx)})", amplitude, (len(idx),), bound=AMPLITUDE_MAX)
    vec[list(idx)] = amp
    return vec


def gaussian_term(vec6: np.ndarray, center: float, width: float, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
    return np.array([KIND_GAUSSIAN, start, end, center, width, *vec6], dtype=np.float64)


def box_term(vec6: np.ndarray, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
    return np.array([KIND_BOX, start, end, 0.0, 1.0, *vec6], dtype=np.float64)


class Disturbance:
    """Base class.  ``terms()`` gives the compiled form; ``d(t)`` evaluates it (shape (..., 6))."""

    def terms(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __add__(self, other: Disturbance) -> Disturbance:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return Composite((self, other))

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """The six acceleration terms at time(s) ``t``: shape ``t.shape + (6,)``."""
        times = check_array("t", t, np.shape(t), finite=False)
        return evaluate_terms(self.terms(), times)

    def active_window(self) -> tuple[float, float] | None:
        """The time span from the first to the last moment the disturbance is non-negligible (the
        hull of :meth:`active_windows`)."""
        windows = self.active_windows()
        return (windows[0][0], windows[-1][1]) if windows else None

    def active_windows(self) -> list[tuple[float, float]]:
        """The separate time spans where the disturbance is non-negligible, in order (for shading
        figures): a Gaussian term within 3 widths of its centre, a box term between its ends;
        spans that overlap or touch are one."""
        spans = []
        for term in self.terms():
            if term[0] == KIND_GAUSSIAN:
                spans.append((max(term[3] - 3 * term[4], term[1]), min(term[3] + 3 * term[4], term[2])))
            elif term[0] == KIND_BOX:
                spans.append((float(term[1]), float(term[2])))
        merged: list[tuple[float, float]] = []
        for lo, hi in sorted(s for s in spans if s[0] < s[1]):
            if merged and lo <= merged[-1][1]:
                merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
            else:
                merged.append((float(lo), float(hi)))
        return merged


def evaluate_terms(terms: np.ndarray, t: np.ndarray) -> np.ndarray:
    """NumPy evaluation of a term table, the same formulas as the compiled core."""
    out = np.zeros(t.shape + (6,))
    for term in terms:
        kind, start, end, center, width = term[:5]
        inside = (t >= start) & (t < end)
        if kind == KIND_GAUSSIAN:
            inside = inside & (np.abs(t - center) <= PULSE_CUTOFF * width)
            shape = np.exp(-((t - center) ** 2) / (2.0 * width * width)) * inside
        elif kind == KIND_BOX:
            shape = inside.astype(np.float64)
        else:
            continue
        out += shape[..., None] * term[5:]
    return out


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """delta = 0."""

    def terms(self) -> np.ndarray:
        return np.zeros((0, TERM_SIZE))


@dataclass(frozen=True)
class GaussianPulse(Disturbance):
    """The paper's pulse ``delta(t) = A exp(-(t - c)^2 / (2 b^2))`` (Section 5, docs/fidelity.md section 4).

    ``amplitude`` is one number for every row, or one per row in ``rows`` (|A| <= 1e4);
    |center| <= 1e6 s; ``width`` in [1e-6, 1e6] s.
    """

    amplitude: float | tuple[float, ...] = 1.0
    center: float = 30.0  #: s
    width: float = 1.0  #: s, the b of the formula
    rows: tuple[str, ...] = ROWS

    def __post_init__(self) -> None:
        check_number("GaussianPulse center", self.center, low=-TIME_MAX, high=TIME_MAX, unit="s")
        check_number("GaussianPulse width", self.width, low=WIDTH_MIN, high=TIME_MAX, unit="s")
        object.__setattr__(self, "_vec", _row_vector(self.rows, self.amplitude, "GaussianPulse"))

    def terms(self) -> np.ndarray:
        return gaussian_term(self._vec, self.center, self.width)[None, :]


@dataclass(frozen=True)
class ConstantWind(Disturbance):
    """A constant acceleration (m/s^2 on x, y, z, each |a| <= 1e4) from ``start`` (|start| <= 1e6
    s) to ``end`` (> start, may be inf): steady wind."""

    acceleration: tuple[float, float, float] = (0.5, 0.0, 0.0)
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self) -> None:
        start = check_number("ConstantWind start", self.start, low=-TIME_MAX, high=TIME_MAX, unit="s")
        if not check_number("ConstantWind end", self.end, finite=False, unit="s") > start:
            raise ValueError(f"ConstantWind end must be > start ({start:g} s; inf: no end), got {self.end!r}")
        object.__setattr__(self, "_vec", _row_vector(("x", "y", "z"), self.acceleration, "ConstantWind acceleration"))

    def terms(self) -> np.ndarray:
        return box_term(self._vec, self.start, self.end)[None, :]


@dataclass(frozen=True)
class RandomGusts(Disturbance):
    """``count`` Gaussian gusts at seeded random times, directions and strengths.

    Gust ``i`` is centred uniformly in ``[t_min, t_max]``, lasts ``width`` s (uniform in the
    ``width`` range), and points along a uniformly random unit vector over ``rows`` with a
    magnitude uniform in ``[0, amplitude]``.  The same ``seed`` always gives the same gusts.
    Bounds: ``seed`` an integer >= 0, ``count`` in [0, 1000], ``amplitude`` in [0, 1e4],
    -1e6 <= ``t_min`` <= ``t_max`` <= 1e6 s, widths in [1e-6, 1e6] s.
    """

    seed: int = 0
    count: int = 3
    amplitude: float = 1.0  #: largest gust magnitude (m/s^2 or rad/s^2)
    t_min: float = 0.0
    t_max: float = 20.0
    width: tuple[float, float] = (0.3, 1.5)
    rows: tuple[str, ...] = ("x", "y", "z")
    _terms: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_integer("RandomGusts seed", self.seed, low=0)
        check_integer("RandomGusts count", self.count, low=0, high=MAX_GUSTS)
        check_number("RandomGusts amplitude", self.amplitude, low=0.0, high=AMPLITUDE_MAX)
        t_min = check_number("RandomGusts t_min", self.t_min, low=-TIME_MAX, high=TIME_MAX, unit="s")
        if check_number("RandomGusts t_max", self.t_max, low=-TIME_MAX, high=TIME_MAX, unit="s") < t_min:
            raise ValueError(f"RandomGusts t_max must be >= t_min ({t_min:g} s), got {self.t_max!r}")
        object.__setattr__(self, "width", check_range("RandomGusts width", self.width, low=WIDTH_MIN, high=TIME_MAX, unit="s"))
        _row_vector(self.rows, 1.0, "RandomGusts")
        rng = np.random.default_rng(int(self.seed))
        terms = draw_gust_terms(rng, int(self.count), self.amplitude, self.t_min, self.t_max, self.width, self.rows)
        object.__setattr__(self, "_terms", terms)

    def terms(self) -> np.ndarray:
        return self._terms


def draw_gust_terms(rng: np.random.Generator, count: int, amplitude: float, t_min: float, t_max: float,
                    width: tuple[float, float] = (0.3, 1.5), rows: Sequence[str] = ("x", "y", "z")) -> np.ndarray:
    """The term table of ``count`` random gusts drawn from ``rng`` (see RandomGusts): per gust,
    three uniform draws (centre, width, magnitude), then six normal draws (the direction, masked
    to ``rows``).  The compiled task sampler (quad_env.task_kernel) draws the same numbers the
    same way."""
    mask = _row_vector(rows, 1.0, "RandomGusts").tolist()
    u = rng.random((count, 3)).tolist()  # centre, width, magnitude (= rng.uniform(0, 1, (count, 3)))
    normal = rng.normal(size=(count, 6)).tolist()
    (w_lo, w_hi), span = width, t_max - t_min
    out = []  # (scalar arithmetic: a handful of gusts, drawn at every env reset)
    for (uc, uw, um), g in zip(u, normal):
        direction = [a * b for a, b in zip(g, mask)]
        scale = amplitude * um / max(math.sqrt(sum(a * a for a in direction)), 1e-12)
        out.append([KIND_GAUSSIAN, -math.inf, math.inf, t_min + span * uc, w_lo + (w_hi - w_lo) * uw, *(a * scale for a in direction)])
    return np.array(out) if out else np.zeros((0, TERM_SIZE))


@dataclass(frozen=True)
class DrawnGusts(Disturbance):
    """Gusts given by their term table (``draw_gust_terms``): what a TaskDistribution draws from
    the env's own generator."""

    table: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(check_terms("DrawnGusts table", self.table))
        if not np.all(t[:, 0] == KIND_GAUSSIAN):
            raise ValueError(f"DrawnGusts table must hold Gaussian terms only (kind {KIND_GAUSSIAN:g}), got kinds {t[:, 0].tolist()}")
        t.setflags(write=False)
        object.__setattr__(self, "table", t)

    def terms(self) -> np.ndarray:
        return self.table


@dataclass(frozen=True)
class Composite(Disturbance):
    """The sum of several disturbances (what ``a + b`` builds)."""

    parts: tuple[Disturbance, ...]

    def __post_init__(self) -> None:
        if isinstance(self.parts, (str, bytes)) or not hasattr(self.parts, "__iter__"):
            raise TypeError(f"Composite parts must be a sequence of Disturbance objects, got {type(self.parts).__name__} {show(self.parts)}")
        parts = tuple(self.parts)
        for i, p in enumerate(parts):
            if not isinstance(p, Disturbance):
                raise TypeError(f"Composite parts[{i}] must be a quad_env.disturbance.Disturbance, got {type(p).__name__} {show(p)}")
        object.__setattr__(self, "parts", parts)

    def terms(self) -> np.ndarray:
        if not self.parts:
            return np.zeros((0, TERM_SIZE))
        return np.concatenate([p.terms() for p in self.parts], axis=0)


def checked_terms(disturbance: Disturbance, argument: str) -> np.ndarray:
    """``disturbance.terms()``, checked (quad_env._validation.check_terms) unless the disturbance
    is built of this module's classes, whose constructors check their terms."""
    if _checks_itself(disturbance):
        return disturbance.terms()
    return check_terms(argument, disturbance.terms())


def _checks_itself(d: Disturbance) -> bool:
    if type(d) is Composite:
        return all(_checks_itself(p) for p in d.parts)
    return type(d) in (NoDisturbance, GaussianPulse, ConstantWind, RandomGusts, DrawnGusts)


def resolve_disturbance(value: Disturbance | None, argument: str = "disturbance") -> Disturbance:
    if value is None:
        return NoDisturbance()
    if isinstance(value, Disturbance):
        return value
    raise TypeError(f"{argument} must be a quad_env.disturbance.Disturbance or None, got {type(value).__name__}")


def stack_terms(disturbances: Sequence[Disturbance], min_terms: int = 1) -> np.ndarray:
    """Term tables of several envs padded to one array of shape (N, K, TERM_SIZE)."""
    tables = [d.terms() for d in disturbances]
    k = max([min_terms] + [len(t) for t in tables])
    out = np.zeros((len(tables), k, TERM_SIZE))
    out[:, :, 0] = KIND_NONE
    for i, t in enumerate(tables):
        out[i, : len(t)] = t
    return out
