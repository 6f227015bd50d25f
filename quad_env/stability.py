"""The range of control/integration steps dt over which the closed loop is known to be stable.

Measured by ``benchmarks/dt_stability.py`` (the paper's four scenarios, paper gains, both
presets, default rotor lag): every scenario meets its tracking bound for dt <= DT_STABLE_MAX.
Beyond it the discrete FLC loop (the backward-difference desired-angle rates and the fast
altitude loop) degrades and, past DT_REJECT, diverges.  A dt above DT_STABLE_MAX warns; above
DT_REJECT it is rejected.
"""

from __future__ import annotations

import warnings

DT_STABLE_MAX = 0.02  # s
DT_REJECT = 0.1  # s


class UnstableStepWarning(UserWarning):
    """dt is outside the measured stable range."""


def check_dt(dt: float, argument: str = "dt") -> None:
    if dt > DT_REJECT:
        raise ValueError(f"{argument} must be <= {DT_REJECT} s (the closed loop diverges beyond it; stable range 0 < dt <= {DT_STABLE_MAX} s), got {dt!r}")
    if dt > DT_STABLE_MAX:
        warnings.warn(f"{argument}={dt} s is above the measured stable range (dt <= {DT_STABLE_MAX} s); the flight may degrade or diverge",
                      UnstableStepWarning, stacklevel=3)
