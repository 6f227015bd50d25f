"""The argument checks of every public entry point of quad_env.

One bad value gets one error, raised before any work is done, and the same error wherever it is
passed: a ``TypeError`` for a value of the wrong kind (a bool where a number is meant, a complex
number, a string, a datetime64, an object array, a float where an integer is meant), a
``ValueError`` for a number outside what is allowed (NaN, inf, outside the documented bounds).
Every message names the argument, the value and what is allowed.

The bounds are physically sensible ranges, wide enough for any quadrotor and narrow enough that
nothing downstream overflows (a mass of 1e308 kg would make the hover thrust infinite); each
class documents its own.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping

import numpy as np

#: dt steps in one episode (env) or one flight (simulate): bounds the work and the memory a
#: dt/duration pair can ask for (simulate() peaks at about 0.7 kB per step, 0.3 kB kept in the
#: log: about 7 GB at the bound; the env keeps nothing per step)
MAX_EPISODE_STEPS = 10_000_000
#: longest episode or flight (s)
MAX_DURATION = 1e5
#: NumPy dtype kinds accepted as numbers (float, signed and unsigned integer)
_NUMBER_KINDS = "fiu"
_KIND_NAMES = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "byte strings", "M": "datetime64 values",
               "m": "timedelta64 values", "O": "Python objects", "V": "structured records"}


def unknown_name_message(argument: str, value: object, options: Iterable[str]) -> str:
    """``"unknown scenario 'paper-stp'; did you mean 'paper-step'? valid: ..."``."""
    options = sorted(options)
    hint = ""
    if isinstance(value, str):
        close = difflib.get_close_matches(value, options, n=1, cutoff=0.5)
        if close:
            hint = f"; did you mean {close[0]!r}?"
    return f"unknown {argument} {show(value)}{hint} valid: {', '.join(options)}"


def check_choice(argument: str, value: object, options: Iterable[str]) -> str:
    options = list(options)
    if not isinstance(value, str) or value not in options:
        raise ValueError(unknown_name_message(argument, value, options))
    return value


def check_name(argument: str, value: object) -> str:
    """A string (a label such as a scenario's name)."""
    if not isinstance(value, str):
        raise TypeError(f"{argument} must be a string, got {type(value).__name__} {show(value)}")
    return value


def show(value: object, limit: int = 200) -> str:
    """``repr(value)`` on one line, shortened to about ``limit`` characters (for error messages)."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else f"{text[: limit - 5]} ...{text[-1]}"


def _g(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def allowed_interval(low: float | None, high: float | None, low_open: bool = False, high_open: bool = False,
                     unit: str = "") -> str:
    """``"> 0 and <= 0.05 s"``: the words of a bound for an error message."""
    unit = f" {unit}" if unit else ""
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {_g(low)}{unit}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {_g(high)}{unit}")
    return " and ".join(parts)


def _is_number(value: object) -> bool:
    # (bool is an int and np.timedelta64 an np.integer: neither is a number here)
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_, np.timedelta64)))  # fmt: skip


def check_number(
    argument: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    finite: bool = True,
    unit: str = "",
) -> float:
    """A real number inside the given bounds (an int when ``integer``), else a TypeError (not a
    real number; a non-integral number where an integer is meant) or a ValueError (NaN, inf
    unless ``finite=False``, outside the bounds) naming it."""
    if type(value) is float and not integer and value == value and (value - value == 0.0 or not finite):  # (the common case, fast)
        if (low is None or (value > low if low_open else value >= low)) and (high is None or (value < high if high_open else value <= high)):
            return value

    def fail(error: type[Exception], got: str) -> Exception:
        what = "an integer" if integer else ("a finite number" if finite else "a number")
        bounds = allowed_interval(low, high, low_open, high_open, unit)
        return error(f"{argument} must be {what}{' ' + bounds if bounds else ''}, got {got}")

    if not _is_number(value):
        raise fail(TypeError, f"{type(value).__name__} {show(value)}")
    if isinstance(value, (int, np.integer)):
        v: float | int = int(value)  # (exact: no float conversion of a huge int)
    else:
        v = float(value)
        if integer:  # (2.5, nan and inf are not integers)
            if not v.is_integer():
                raise fail(TypeError, repr(value))
            v = int(v)
        elif math.isnan(v) or (finite and math.isinf(v)):
            raise fail(ValueError, repr(value))
    if low is not None and (v <= low if low_open else v < low):
        raise fail(ValueError, repr(value))
    if high is not None and (v >= high if high_open else v > high):
        raise fail(ValueError, repr(value))
    if integer:
        return v
    try:
        return float(v)
    except OverflowError:
        raise fail(ValueError, "an int too large for a float") from None


def check_integer(argument: str, value: object, *, low: int | None = None, high: int | None = None) -> int:
    """An integer (an integral float such as 2.0 is accepted; 2.5, NaN and bool are not)."""
    return check_number(argument, value, low=low, high=high, integer=True)  # type: ignore[return-value]


def check_range(argument: str, value: object, *, low: float | None = None, high: float | None = None,
                low_open: bool = False, integer: bool = False, unit: str = "") -> tuple[float, float]:
    """A ``(low, high)`` pair with low <= high, each entry a number inside the bounds."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(f"{argument} must be a (low, high) pair of {'integers' if integer else 'numbers'}, got {show(value)}")
    a = check_number(f"{argument}[0]", value[0], low=low, high=high, low_open=low_open, integer=integer, unit=unit)
    b = check_number(f"{argument}[1]", value[1], low=low, high=high, low_open=low_open, integer=integer, unit=unit)
    if a > b:
        raise ValueError(f"{argument} must be a (low, high) pair with low <= high, got {show(value)}")
    return a, b


def check_array(argument: str, value: object, shape: tuple[int, ...], *, finite: bool = True, low: float | None = None,
                high: float | None = None, low_open: bool = False, bound: float | np.ndarray | None = None) -> np.ndarray:
    """A float64 array of exactly ``shape`` (``-1`` matches any length) of real numbers
    (booleans, complex numbers, strings, datetimes and objects are refused), finite unless
    ``finite=False`` (then NaN is still refused), inside [low, high] and, with ``bound``, with
    ``|value| <= bound`` (a number or one per entry)."""
    if type(value) is np.ndarray and value.dtype == np.float64:  # (the common case: no conversion)
        arr = value
    else:
        try:
            arr = value if isinstance(value, np.ndarray) else np.asarray(value)
        except (TypeError, ValueError) as exc:  # ragged nesting
            raise TypeError(f"{argument} must be an array of numbers with shape {shape}, got {show(value)}") from exc
        kind = arr.dtype.kind
        if kind not in _NUMBER_KINDS:
            got = _KIND_NAMES.get(kind, f"dtype {arr.dtype}")
            raise TypeError(f"{argument} must be an array of real numbers with shape {shape}, got {got}: {show(value)}")
        arr = arr.astype(np.float64, copy=False)
    if arr.ndim != len(shape) or any(s != -1 and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{argument} must have shape {shape}, got {arr.shape}")
    if finite:
        if not np.isfinite(arr).all():
            raise ValueError(f"{argument} must be finite, got {show(arr.tolist())}")
    elif np.isnan(arr).any():
        raise ValueError(f"{argument} must not hold NaN, got {show(arr.tolist())}")
    if low is not None or high is not None:
        lo = -np.inf if low is None else low
        hi = np.inf if high is None else high
        outside = ~(((arr > lo) if low_open else (arr >= lo)) & (arr <= hi))
        if outside.any():
            where = tuple(int(i) for i in np.argwhere(outside)[0])
            raise ValueError(f"{argument} entries must be {allowed_interval(low, high, low_open)}, got {arr[where]!r} at index {where}")
    if bound is not None:
        outside = ~(np.abs(arr) <= bound)
        if outside.any():
            where = tuple(int(i) for i in np.argwhere(outside)[0])
            b = np.broadcast_to(bound, arr.shape)[where]
            raise ValueError(f"{argument}{list(where)} must be in [-{_g(float(b))}, {_g(float(b))}], got {arr[where]!r}")
    return arr


def check_state(argument: str, value: object) -> np.ndarray:
    """12 finite real numbers in Eq. 10 order.  No magnitude bound: a state far out (a roll rate
    of 1e200 rad/s) ends the episode at its first step with ``non_finite_state`` or a limit, as
    documented, and simulate() reports the divergence."""
    return check_array(argument, value, (12,))


def check_action_array(argument: str, actions: object) -> np.ndarray:
    """``actions`` as a C-ordered float64 array, without a copy when it already is one; arrays
    of booleans, complex numbers, strings, datetimes or objects are a TypeError."""
    if type(actions) is not np.ndarray:
        try:
            actions = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{argument} must be an array of real numbers, got {type(actions).__name__} {show(actions)}") from exc
    kind = actions.dtype.kind
    if kind not in _NUMBER_KINDS:
        got = _KIND_NAMES.get(kind, f"dtype {actions.dtype}")
        raise TypeError(f"{argument} must be an array of real numbers (float or integer dtype), got {got}: {show(actions)}")
    if actions.dtype != np.float64 or not actions.flags.c_contiguous:
        actions = np.asarray(actions, dtype=np.float64, order="C")
    return actions


def check_episode_steps(dt: float, duration: float, argument: str) -> int:
    """dt steps of a ``duration`` s episode or flight, at most MAX_EPISODE_STEPS."""
    steps = duration / dt
    if not steps <= MAX_EPISODE_STEPS:
        raise ValueError(f"{argument} ({duration:g} s) at dt = {dt:g} s is {steps:.3g} steps; at most {MAX_EPISODE_STEPS:,} "
                         f"steps are allowed (a longer dt or a shorter duration: duration / dt <= {MAX_EPISODE_STEPS:,})")
    return int(round(steps))


def check_seed(argument: str, seed: object) -> int | None:
    """A seed: None or an integer >= 0, as a Python int: an ``int`` or a NumPy integer (what
    NumPy's generators accept).  A float is refused even when integral (``5.0``): a seed is a
    label, not a quantity, and every front (single env, vector env, SB3 adapter, disturbances,
    the training config) gives this one answer."""
    if seed is None:
        return None
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, (bool, np.bool_, np.timedelta64)):
        raise TypeError(f"{argument} must be an integer >= 0 (an int or a NumPy integer) or None, got {type(seed).__name__} {show(seed)}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"{argument} must be an integer >= 0 (an int or a NumPy integer) or None, got {seed!r}")
    return seed


def available_memory() -> int | None:
    """Bytes of memory a new allocation can have: Linux's ``MemAvailable`` (``/proc/meminfo``),
    else the free physical pages (``os.sysconf``); None where neither is known."""
    import os

    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


#: below this many bytes an estimate is not compared with the free memory (no machine lacks it)
MEMORY_CHECK_FROM = 256 << 20


def check_memory(needed: float, what: str, hint: str) -> None:
    """A ValueError when ``needed`` bytes (an estimate) exceed the memory available
    (:func:`available_memory`): ``what`` says what would take it, ``hint`` how to ask for less."""
    if needed < MEMORY_CHECK_FROM:
        return
    free = available_memory()
    if free is not None and needed > free:
        raise ValueError(f"{what} needs about {needed / 1e9:.3g} GB of memory; this machine has {free / 1e9:.3g} GB available: "
                         f"{hint}")


def check_reset_options(options: object, allowed: tuple[str, ...], dt: float):
    """``reset(options=...)``: a dict (or None) with keys from ``allowed``.  Returns
    (scenario, params, initial_state), each None where not given: ``"scenario"`` a paper scenario
    name or a Scenario (its duration within MAX_EPISODE_STEPS steps of ``dt``), ``"params"`` a
    preset name or a QuadParams, ``"initial_state"`` 12 numbers (check_state)."""
    if options is None:
        return None, None, None
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict with keys from {list(allowed)} or None, got {type(options).__name__} {show(options)}")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise ValueError(f"reset options has unknown keys {unknown}; valid: {list(allowed)}")
    from quad_env.params import resolve_params
    from quad_env.scenarios import get_scenario

    scenario = options.get("scenario")
    if scenario is not None:
        scenario = get_scenario(scenario, "options['scenario']")
        check_episode_steps(dt, scenario.duration, f"options['scenario'] {scenario.name!r} duration")
    params = options.get("params")
    if params is not None:
        params = resolve_params(params, "options['params']")
    x0 = options.get("initial_state")
    if x0 is not None:
        x0 = check_state("options['initial_state'] (Eq. 10 order)", x0)
    return scenario, params, x0


def check_terms(argument: str, table: object) -> np.ndarray:
    """A disturbance's term table (quad_env.disturbance): shape (K, TERM_SIZE), kinds
    KIND_GAUSSIAN, KIND_BOX or KIND_NONE, t_start <= t_end (either may be infinite), finite centres
    and amplitudes (|amplitude| <= AMPLITUDE_MAX, |centre| <= TIME_MAX) and Gaussian widths in
    [WIDTH_MIN, TIME_MAX] s."""
    from quad_env.disturbance import AMPLITUDE_MAX, KIND_BOX, KIND_GAUSSIAN, KIND_NONE, TERM_SIZE, TIME_MAX, WIDTH_MIN

    t = check_array(argument, table, (-1, TERM_SIZE), finite=False)
    if not len(t):
        return t
    kind = t[:, 0]
    known = (kind == KIND_GAUSSIAN) | (kind == KIND_BOX) | (kind == KIND_NONE)
    widths = t[:, 4][kind == KIND_GAUSSIAN]
    if (known.all() and (t[:, 1] <= t[:, 2]).all() and (np.abs(t[:, 3]) <= TIME_MAX).all() and (np.abs(t[:, 5:]) <= AMPLITUDE_MAX).all()
            and ((widths >= WIDTH_MIN) & (widths <= TIME_MAX)).all()):
        return t  # (one pass when the table is right; the checks below name what is wrong)
    if not known.all():
        raise ValueError(f"{argument}: term kinds must be {KIND_GAUSSIAN:g} (Gaussian), {KIND_BOX:g} (box) or {KIND_NONE:g} (none), "
                         f"got {kind[~known].tolist()}")
    if not np.all(t[:, 1] <= t[:, 2]):
        raise ValueError(f"{argument}: every term's t_start (column 1) must be <= its t_end (column 2), got {t[:, 1:3].tolist()}")
    check_array(f"{argument} centres (column 3)", t[:, 3], (-1,), bound=TIME_MAX)
    check_array(f"{argument} amplitudes (columns 5-10)", t[:, 5:], (-1, 6), bound=AMPLITUDE_MAX)
    gaussian = t[kind == KIND_GAUSSIAN, 4]
    check_array(f"{argument} Gaussian widths (column 4)", gaussian, (-1,), low=WIDTH_MIN, high=TIME_MAX)
    return t
