"""Branch-free sin/cos, arcsin and exp for the compiled core.

libm's functions are calls the compiler cannot vectorise: a loop over vehicles that calls
``math.sin`` runs one vehicle at a time.  These are written with arithmetic, ``floor``, ``sqrt``
and selects only, so that LLVM turns the core's loop over a block of vehicles into SIMD code
(several vehicles per instruction).  They also give the same bits in a SIMD lane and in the
scalar remainder of that loop, so an env flown alone and the same env inside a vector env agree
exactly.

Accuracy (checked in ``tests/test_vecmath.py`` against libm): sin/cos within 2.3e-16 absolute
for |x| <= 1e5, and within 2 ulp where |sin x| or |cos x| > 0.1 (Cody-Waite reduction by pi/2
in three parts); arcsin within 3 ulp on [-1, 1] (fdlibm's rational approximation); exp within
2 ulp on [-666, 666].
"""

from __future__ import annotations

import math

import numpy as np

from quad_env._jit import jit

# pi/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): q * PIO2_1 is exact for |q| < 2**20
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 0.63661977236758134308


@jit
def sincos(x):
    """(sin x, cos x): reduction to r in [-pi/4, pi/4] by multiples of pi/2, then the minimax
    polynomials of Cephes' sin/cos on that interval, the quadrant chosen by selects."""
    q = math.floor(x * _TWO_OVER_PI + 0.5)
    r = x - q * _PIO2_1
    r = r - q * _PIO2_2
    r = r - q * _PIO2_3
    z = r * r
    s = r + r * z * (-1.66666666666666307295e-1 + z * (8.33333333332211858878e-3 + z * (
        -1.98412698295895385996e-4 + z * (2.75573136213857245213e-6 + z * (
            -2.50507477628578072866e-8 + z * 1.58962301576546568060e-10)))))
    c = 1.0 - 0.5 * z + z * z * (4.16666666666665929218e-2 + z * (-1.38888888888730564116e-3 + z * (
        2.48015872888517045348e-5 + z * (-2.75573141792967388112e-7 + z * (
            2.08757008419747316778e-9 + z * -1.13585365213876817300e-11)))))
    k = q - 4.0 * math.floor(q * 0.25)  # the quadrant, 0..3, as a float (selects on floats vectorise)
    sin_x = s if k == 0.0 else (c if k == 1.0 else (-s if k == 2.0 else -c))
    cos_x = c if k == 0.0 else (-s if k == 1.0 else (-c if k == 2.0 else s))
    return sin_x, cos_x


_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PS0 = 1.66666666666666657415e-01
_PS1 = -3.25565818622400915405e-01
_PS2 = 2.01212532134862925881e-01
_PS3 = -4.00555345006794114027e-02
_PS4 = 7.91534994289814532176e-04
_PS5 = 3.47933107596021167570e-05
_QS1 = -2.40339491173441421878e00
_QS2 = 2.02094576023350569471e00
_QS3 = -6.88283971605453293030e-01
_QS4 = 7.70381505559019352791e-02


@jit
def _asin_r(z):
    p = z * (_PS0 + z * (_PS1 + z * (_PS2 + z * (_PS3 + z * (_PS4 + z * _PS5)))))
    q = 1.0 + z * (_QS1 + z * (_QS2 + z * (_QS3 + z * _QS4)))
    return p / q


@jit
def asin(x):
    """arcsin x for x in [-1, 1] (fdlibm's e_asin, without branches): x + x R(x^2) for
    |x| < 1/2, and pi/2 - 2 asin(sqrt((1 - |x|) / 2)) above."""
    a = abs(x)
    small = a + a * _asin_r(a * a)
    t = (1.0 - min(a, 1.0)) * 0.5
    s = math.sqrt(t)
    large = _PIO2_HI - (2.0 * (s + s * _asin_r(t)) - _PIO2_LO)
    y = small if a < 0.5 else large
    return y if x >= 0.0 else -y


_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_LOG2E = 1.44269504088896338700e00
#: 2**n for n = -1022 .. 1023 (exp scales its polynomial by a table entry: a gather in SIMD code)
POW2 = np.ldexp(1.0, np.arange(-1022, 1024))
POW2.setflags(write=False)


@jit
def exp(x):
    """e**x for x in [-700, 700] (clamped to it outside): x = n ln 2 + r with |r| <= ln(2)/2, e**r from its Taylor
    series to r**13 (truncation below 1e-17), times 2**n from a table.  NaN gives NaN (and
    never a table index out of range)."""
    nan = x != x
    x = 0.0 if nan else min(max(x, -700.0), 700.0)
    n = math.floor(x * _LOG2E + 0.5)
    r = x - n * _LN2_HI
    r = r - n * _LN2_LO
    p = 1.0 + r * (1.0 + r * (1.0 / 2.0 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (
        1.0 / 720.0 + r * (1.0 / 5040.0 + r * (1.0 / 40320.0 + r * (1.0 / 362880.0 + r * (
            1.0 / 3628800.0 + r * (1.0 / 39916800.0 + r * (1.0 / 479001600.0 + r * (1.0 / 6227020800.0)))))))))))))
    y = p * POW2[np.int64(n) + 1022]
    return math.nan if nan else y
