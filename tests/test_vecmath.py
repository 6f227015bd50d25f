"""The core's branch-free elementary functions against libm (through NumPy)."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env import vecmath


@nb.njit
def _evaluate(x, out_sin, out_cos, out_asin, out_exp):
    for i in range(x.size):
        out_sin[i], out_cos[i] = vecmath.sincos(x[i])
        out_asin[i] = vecmath.asin(min(max(x[i] / 1e5, -1.0), 1.0))
        out_exp[i] = vecmath.exp(x[i] / 150.0)


def _ulps(got: np.ndarray, ref: np.ndarray) -> float:
    """Largest error in units of the last place of the reference (at least the spacing of 1e-300)."""
    return float(np.max(np.abs(got - ref) / np.maximum(np.spacing(np.abs(ref)), np.spacing(1e-300))))


@pytest.fixture(scope="module")
def evaluated():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-1e5, 1e5, 200_000), rng.uniform(-10, 10, 200_000), rng.uniform(-1e-3, 1e-3, 20_000),
                        np.array([0.0, np.pi / 4, np.pi / 2, np.pi, -np.pi, 1e5, -1e5, 1e5 * 150 / 1e5])])  # fmt: skip
    out = [np.empty_like(x) for _ in range(4)]
    _evaluate(x, *out)
    return x, out


def test_sin_cos_within_2e_16_and_2_ulp_away_from_zeros(evaluated):
    x, (s, c, _, _) = evaluated
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(c - np.cos(x))) <= 2.3e-16
    # relative to the result away from its zeros (near a zero the absolute bound is the one)
    for got, ref in ((s, np.sin(x)), (c, np.cos(x))):
        away = np.abs(ref) > 0.1
        assert _ulps(got[away], ref[away]) <= 2.0


def test_asin_within_3_ulp_on_the_whole_interval(evaluated):
    x, (_, _, a, _) = evaluated
    arg = np.clip(x / 1e5, -1.0, 1.0)
    assert _ulps(a, np.arcsin(arg)) <= 3.0
    assert vecmath_asin(1.0) == np.arcsin(1.0) and vecmath_asin(-1.0) == -np.arcsin(1.0)


def test_exp_within_2_ulp(evaluated):
    x, (_, _, _, e) = evaluated
    assert _ulps(e, np.exp(x / 150.0)) <= 2.0


def vecmath_asin(v: float) -> float:
    return vecmath.asin(v)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_sin_squared_plus_cos_squared_is_one(x):
    s, c = vecmath.sincos(x)
    assert abs(s * s + c * c - 1.0) <= 4.5e-16
    assert abs(s) <= 1.0 and abs(c) <= 1.0


def test_exp_outside_its_range_clamps_and_nan_gives_nan():
    # a NaN must not turn into a table index (the core runs without bounds checks): a copy
    # compiled with them raises IndexError if it does
    checked = nb.njit(boundscheck=True)(vecmath.exp.py_func)
    assert np.isnan(checked(np.nan)) and np.isnan(vecmath.exp(np.nan))
    assert vecmath.exp(-np.inf) == vecmath.exp(-700.0) > 0.0
    assert vecmath.exp(np.inf) == vecmath.exp(700.0) < np.inf
