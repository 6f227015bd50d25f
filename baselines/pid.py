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

Named gain sets (:class:`PIDGains`): ``pole-placement`` (the above, the default) and every JSON
file in ``baselines/gain_sets/pid/`` (``cmaes``, made by ``train/cmaes.py``), each a set of
bandwidths and a multiplier on each of the 18 pole-placement gains, so a set keeps following the
flown vehicle's b1..b3.  ``PIDCascade("cmaes")`` flies one.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from baselines.fuzzy import read_gain_file
from quad_env._files import atomic_write_text
from quad_env._validation import check_array, unknown_name_message
from quad_env.cascade import LAW_PID, LOOPS, PAPER_FLC_GAINS, CascadeSpec
from quad_env.params import QuadParams

#: the folder of the named PID gain sets (one JSON file each, see PIDGains.to_json)
PID_GAIN_SET_DIR = Path(__file__).with_name("gain_sets") / "pid"
PID_COLUMNS = ("Kp", "Ki", "Kd")
DEFAULT_PID_GAINS = "pole-placement"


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


def pole_placement_gains(bw: PIDBandwidths, params: QuadParams) -> np.ndarray:
    """(Kp, Ki, Kd) per loop, rows z, roll, pitch, yaw, x, y: the triple poles of ``bw`` on the
    hover linearisation of ``params``."""
    return np.array([
        triple_pole_gains(bw.altitude),
        triple_pole_gains(bw.attitude, params.b1),
        triple_pole_gains(bw.attitude, params.b2),
        triple_pole_gains(bw.yaw, params.b3),
        triple_pole_gains(bw.position),
        triple_pole_gains(bw.position),
    ])  # fmt: skip


@dataclass(frozen=True)
class PIDGains:
    """A PID tuning: the pole placement of ``bandwidths`` with each of its 18 gains multiplied by
    ``multipliers`` (rows in ``LOOPS`` order z, roll, pitch, yaw, x, y; columns Kp, Ki, Kd; all
    ones: the pole placement itself)."""

    bandwidths: PIDBandwidths = field(default_factory=PIDBandwidths)
    multipliers: tuple[tuple[float, float, float], ...] = ((1.0, 1.0, 1.0),) * 6
    name: str = DEFAULT_PID_GAINS

    def __post_init__(self) -> None:
        if not isinstance(self.bandwidths, PIDBandwidths):
            raise TypeError(f"PID gain set {self.name!r}: bandwidths must be a PIDBandwidths, got {type(self.bandwidths).__name__}")
        arr = check_array(f"PID gain set {self.name!r} multipliers", self.multipliers, (6, 3))
        if np.any(arr <= 0):
            raise ValueError(f"PID gain set {self.name!r}: every multiplier must be > 0 (rows {LOOPS}, columns {PID_COLUMNS}), "
                             f"got {arr.tolist()}")
        object.__setattr__(self, "multipliers", tuple(tuple(float(v) for v in row) for row in arr))

    def gains(self, params: QuadParams) -> np.ndarray:
        """(Kp, Ki, Kd) per loop for the vehicle ``params``, rows z, roll, pitch, yaw, x, y."""
        return pole_placement_gains(self.bandwidths, params) * np.array(self.multipliers)

    def to_json(self, path, params: QuadParams | None = None, **meta) -> None:
        """Write the set (and ``meta``, its provenance) to ``path``; ``gains`` lists the gains it
        gives on ``params`` (default the paper's vehicle), for reading only."""
        params = params or QuadParams.paper()
        data = {"name": self.name, "loops": list(LOOPS), "columns": list(PID_COLUMNS), "bandwidths": asdict(self.bandwidths),
                "multipliers": [list(r) for r in self.multipliers], "gains": self.gains(params).tolist()}
        clash = sorted(set(meta) & set(data))
        if clash:
            raise ValueError(f"meta must not set the gain set's own keys {sorted(data)}, got {clash}")
        data.update(meta)
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")  # (a reader never sees half a file)

    @classmethod
    def from_json(cls, path) -> PIDGains:
        """The PID gain set of the JSON file ``path``; every failure is a one-line ValueError naming it."""
        data = read_gain_file(path)
        if data.get("loops", list(LOOPS)) != list(LOOPS) or data.get("columns", list(PID_COLUMNS)) != list(PID_COLUMNS):
            raise ValueError(f"{path}: PID gain rows must be in the order {LOOPS} and columns {PID_COLUMNS}, "
                             f"got {data.get('loops')} and {data.get('columns')}")
        bw = data.get("bandwidths", {})
        if not isinstance(bw, dict) or set(bw) - set(PIDBandwidths.__dataclass_fields__):
            raise ValueError(f"{path}: bandwidths must map some of {list(PIDBandwidths.__dataclass_fields__)} to rad/s, got {bw!r}")
        try:
            return cls(PIDBandwidths(**bw), tuple(map(tuple, data.get("multipliers", ((1.0, 1.0, 1.0),) * 6))),
                       data.get("name", Path(path).stem))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {' '.join(str(exc).split())}") from None


def pid_gain_sets() -> dict[str, PIDGains]:
    """Named PID gain sets: ``pole-placement`` and every JSON file in ``baselines/gain_sets/pid/``."""
    sets = {DEFAULT_PID_GAINS: PIDGains()}
    if PID_GAIN_SET_DIR.is_dir():
        for f in sorted(PID_GAIN_SET_DIR.glob("*.json")):
            sets[f.stem] = PIDGains.from_json(f)
    return sets


def resolve_pid_gains(gains: PIDGains | PIDBandwidths | str | None) -> PIDGains:
    """A :class:`PIDGains` from a set, bandwidths (their pole placement), a set name or None (the default)."""
    if gains is None:
        return PIDGains()
    if isinstance(gains, PIDGains):
        return gains
    if isinstance(gains, PIDBandwidths):
        return PIDGains(gains, name="custom")
    if isinstance(gains, str):
        sets = pid_gain_sets()
        if gains not in sets:
            raise ValueError(unknown_name_message("PID gain set", gains, sets))
        return sets[gains]
    raise TypeError(f"gains must be a PIDGains, a PIDBandwidths, a PID gain-set name {sorted(pid_gain_sets())} or None, "
                    f"got {type(gains).__name__}")


class PIDCascade:
    """The cascade PID.  ``gains``: None (the pole placement), a PID gain-set name
    (:func:`pid_gain_sets`), a :class:`PIDGains` or a :class:`PIDBandwidths` (their pole
    placement); ``mass`` is the controller's model mass (None: that of the flown params);
    ``integral_limit`` bounds each integral (anti-windup)."""

    def __init__(self, gains: PIDGains | PIDBandwidths | str | None = None, *, mass: float | None = None,
                 tilt_limit_deg: float = 45.0, integral_limit: float = 2.0) -> None:
        self.pid_gains = resolve_pid_gains(gains)
        self.bandwidths = self.pid_gains.bandwidths
        if not (0 < tilt_limit_deg <= 90):
            raise ValueError(f"tilt_limit_deg must be in (0, 90], got {tilt_limit_deg!r}")
        if not (math.isfinite(integral_limit) and integral_limit > 0):
            raise ValueError(f"integral_limit must be a finite number > 0, got {integral_limit!r}")
        if mass is not None and not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"mass must be a finite number > 0 kg or None, got {mass!r}")
        self.mass = mass
        self.tilt_limit = math.radians(tilt_limit_deg)
        self.integral_limit = integral_limit
        self.name = "pid" if self.pid_gains.name == DEFAULT_PID_GAINS else f"pid[{self.pid_gains.name}]"

    def gains(self, params: QuadParams) -> np.ndarray:
        """(Kp, Ki, Kd) per loop, rows z, roll, pitch, yaw, x, y."""
        return self.pid_gains.gains(params)

    def cascade_spec(self, params: QuadParams) -> CascadeSpec:
        return CascadeSpec(LAW_PID, self.gains(params), params.mass if self.mass is None else self.mass,
                           params.gravity, 1.0, self.tilt_limit, self.integral_limit,
                           output_limits=tuple(float(v) for v in PAPER_FLC_GAINS[:, 2]))

    def __repr__(self) -> str:
        return f"PIDCascade(gains={self.pid_gains.name!r}, {self.bandwidths})"
