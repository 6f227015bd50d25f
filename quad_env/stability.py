"""The range of control/integration steps dt over which the closed loop is known to be stable.

Measured by ``benchmarks/dt_stability.py`` (the paper's four scenarios, paper gains, both
presets, the default 50 ms rotor lag): every scenario meets its tracking bound for
dt <= 0.015 s; at 0.02 s all four still fly (the step scenario's final attitude just misses its
0.5 deg bound); at 0.03 s tracking errors reach metres, and from 0.04 s on every scenario
diverges.  The limit comes from the discrete FLC loops (the fast altitude loop and the
backward-difference desired-angle rates), not from RK4 on the plant.

A dt above ``DT_STABLE_MAX`` warns (:class:`UnstableStepWarning`); above ``DT_REJECT`` it is
rejected with a ValueError.
"""

from __future__ import annotations

import warnings

DT_STABLE_MAX = 0.02  # s
DT_REJECT = 0.05  # s


class UnstableStepWarning(UserWarning):
    """dt is outside the measured stable range."""


def check_dt(dt: float, argument: str = "dt") -> None:
    if dt > DT_REJECT:
        raise ValueError(f"{argument} must be <= {DT_REJECT} s (the closed loop diverges beyond it; stable range "
                         f"0 < dt <= {DT_STABLE_MAX} s), got {dt!r}")
    if dt > DT_STABLE_MAX:
        warnings.warn(f"{argument}={dt} s is above the measured stable range (dt <= {DT_STABLE_MAX} s); "
                      "the flight may degrade or diverge", UnstableStepWarning, stacklevel=3)
