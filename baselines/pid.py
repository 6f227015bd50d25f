"""A classical baseline: a cascade PID with the FLC's structure (position -> nonholonomic angles
-> attitude), in the same compiled core.

Tuning standard: each loop is treated as the double integrator of its hover linearisation
(x'' = v_x, y'' = v_y, z'' = v_z for the outer loops; phi'' = b1 U2, theta'' = b2 U3,
psi'' = b3 U4 for the inner loops) and its PID places the three closed-loop poles at -w
(``(s + w)^3``): ``Kd = 3 w / b``, ``Kp = 3 w^2 / b``, ``Ki = w^3 / b``.  The bandwidths keep a
time-scale separation of about five between the loops and stay below the rotor-lag corner
(1/tau = 20 rad/s): position 1.2 rad/s, altitude 2 rad/s, attitude 7 rad/s, yaw 4 rad/s.
Each loop's output is bounded by the paper FLC's output gain GU on that loop (the FLC's outputs
are bounded by GU by construction), so both controllers have the same authority.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_env.cascade import LAW_PID, PAPER_FLC_GAINS, CascadeSpec
from quad_env.params import QuadParams


@dataclass(frozen=True)
class PIDBandwidths:
    """Closed-loop pole (rad/s) of each loop; the gains follow from them and the params."""

    position: float = 1.2
    altitude: float = 2.0
    attitude: float = 7.0
    yaw: float = 4.0

    def __post_init__(self) -> None:
        for name in ("position", "altitude", "attitude", "yaw"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PIDBandwidths {name} must be a finite number > 0 rad/s, got {v!r}")


def triple_pole_gains(w: float, b: float = 1.0) -> tuple[float, float, float]:
    """(Kp, Ki, Kd) placing all three poles of PID on x'' = b u at -w."""
    return 3 * w * w / b, w**3 / b, 3 * w / b


class PIDCascade:
    """The cascade PID.  ``bandwidths`` sets the poles; ``mass`` is the controller's model mass
    (None: that of the flown params); ``integral_limit`` bounds each integral (anti-windup)."""

    def __init__(self, bandwidths: PIDBandwidths | None = None, *, mass: float | None = None,
                 tilt_limit_deg: float = 45.0, integral_limit: float = 2.0) -> None:
        self.bandwidths = bandwidths or PIDBandwidths()
        if not (0 < tilt_limit_deg <= 90):
            raise ValueError(f"tilt_limit_deg must be in (0, 90], got {tilt_limit_deg!r}")
        if not (math.isfinite(integral_limit) and integral_limit > 0):
            raise ValueError(f"integral_limit must be a finite number > 0, got {integral_limit!r}")
        if mass is not None and not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"mass must be a finite number > 0 kg or None, got {mass!r}")
        self.mass = mass
        self.tilt_limit = math.radians(tilt_limit_deg)
        self.integral_limit = integral_limit
        self.name = "pid"

    def gains(self, params: QuadParams) -> np.ndarray:
        """(Kp, Ki, Kd) per loop, rows z, roll, pitch, yaw, x, y."""
        bw = self.bandwidths
        return np.array([
            triple_pole_gains(bw.altitude),
            triple_pole_gains(bw.attitude, params.b1),
            triple_pole_gains(bw.attitude, params.b2),
            triple_pole_gains(bw.yaw, params.b3),
            triple_pole_gains(bw.position),
            triple_pole_gains(bw.position),
        ])  # fmt: skip

    def cascade_spec(self, params: QuadParams) -> CascadeSpec:
        return CascadeSpec(LAW_PID, self.gains(params), params.mass if self.mass is None else self.mass,
                           params.gravity, 1.0, self.tilt_limit, self.integral_limit,
                           output_limits=tuple(float(v) for v in PAPER_FLC_GAINS[:, 2]))

    def __repr__(self) -> str:
        return f"PIDCascade({self.bandwidths})"
