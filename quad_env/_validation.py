"""Shared argument checks: every message names the argument, the value and what is allowed."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable

import numpy as np


def unknown_name_message(argument: str, value: object, options: Iterable[str]) -> str:
    """``"unknown scenario 'paper-stp'; did you mean 'paper-step'? valid: ..."``."""
    options = sorted(options)
    hint = ""
    if isinstance(value, str):
        close = difflib.get_close_matches(value, options, n=1, cutoff=0.5)
        if close:
            hint = f"; did you mean {close[0]!r}?"
    return f"unknown {argument} {value!r}{hint} valid: {', '.join(options)}"


def check_choice(argument: str, value: object, options: Iterable[str]) -> str:
    options = list(options)
    if not isinstance(value, str) or value not in options:
        raise ValueError(unknown_name_message(argument, value, options))
    return value


def check_number(
    argument: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    integer: bool = False,
) -> float:
    """A finite real number inside the given bounds, else a ValueError/TypeError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{argument} must be a number, got {type(value).__name__} {value!r}")
    if integer and int(value) != value:
        raise TypeError(f"{argument} must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{argument} must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{argument} must be {'>' if low_open else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{argument} must be <= {high}, got {value!r}")
    return int(value) if integer else float(value)


def check_array(argument: str, value: object, shape: tuple[int, ...], *, finite: bool = True) -> np.ndarray:
    """A float64 array of exactly ``shape`` (``-1`` matches any length)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{argument} must be an array of numbers with shape {shape}, got {value!r}") from exc
    if arr.ndim != len(shape) or any(s != -1 and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{argument} must have shape {shape}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{argument} must be finite, got {arr!r}")
    return arr
