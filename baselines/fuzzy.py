"""The paper's fuzzy controller: the zero-order Sugeno PD law of Eq. 14 and the six-FLC cascade.

``sugeno_pd(e, de)`` is the normalised law (no gains), output in [-1, 1], for scalars or arrays.
``FLCCascade(gains=None)`` is the six-FLC cascade of docs/fidelity.md section 2 with the paper's gains
(or a named or given gain set), flown by :func:`quad_env.simulate` in the compiled core.

Membership functions (docs/fidelity.md section 1): ``reading="default"`` uses
N = trapezoid(-25, -25, -3, 0), Z = triangle(-3, 0, 3), P = trapezoid(0, 3, 25, 25) with inputs
clipped to [-25, 25]; ``reading="x4"`` multiplies every breakpoint by 4 (the "4^X" of the text).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quad_env._files import atomic_write_text, read_json_object
from quad_env._validation import check_array, check_choice, unknown_name_message
from quad_env.cascade import LAW_FLC, LOOPS, PAPER_FLC_GAINS, CascadeSpec, sugeno_pd_array, sugeno_pd_scalar
from quad_env.params import QuadParams

READINGS = {"default": 1.0, "x4": 4.0}
GAIN_SET_DIR = Path(__file__).with_name("gain_sets")


def sugeno_pd(e, de, reading: str = "default"):
    """Eq. 14 with the docs/fidelity.md rule table: scalars give a float, arrays an array (broadcast)."""
    scale = READINGS[check_choice("reading", reading, READINGS)]
    if np.ndim(e) == 0 and np.ndim(de) == 0:
        return float(sugeno_pd_scalar(float(e), float(de), scale))
    ea, dea = np.broadcast_arrays(np.asarray(e, dtype=np.float64), np.asarray(de, dtype=np.float64))
    out = np.empty(ea.size)
    sugeno_pd_array(np.ascontiguousarray(ea).ravel(), np.ascontiguousarray(dea).ravel(), scale, out)
    return out.reshape(ea.shape)


@dataclass(frozen=True)
class FLCGains:
    """The (Ge, Gde, GU) of each of the six FLCs, rows in ``LOOPS`` order (z, roll, pitch, yaw, x, y)."""

    table: tuple[tuple[float, float, float], ...]
    name: str = "custom"

    def __post_init__(self) -> None:
        arr = check_array(f"gain set {self.name!r}", self.table, (6, 3))
        if np.any(arr <= 0):
            raise ValueError(f"gain set {self.name!r}: every gain must be > 0 (rows {LOOPS}, columns Ge, Gde, GU), got {arr.tolist()}")
        object.__setattr__(self, "table", tuple(tuple(float(v) for v in row) for row in arr))

    @classmethod
    def paper(cls) -> FLCGains:
        return cls.from_array(PAPER_FLC_GAINS, "paper")

    @classmethod
    def from_array(cls, arr, name: str = "custom") -> FLCGains:
        return cls(tuple(map(tuple, np.asarray(arr, dtype=np.float64))), name)

    def as_array(self) -> np.ndarray:
        return np.array(self.table, dtype=np.float64)

    def with_output_scales(self, scales, name: str | None = None) -> FLCGains:
        """Each loop's GU multiplied by ``scales`` (six numbers, LOOPS order)."""
        s = check_array("scales", scales, (6,))
        arr = self.as_array()
        arr[:, 2] *= s
        return FLCGains.from_array(arr, name or f"{self.name}-scaled")

    def to_json(self, path, **meta) -> None:
        """Write the set (and ``meta``, its provenance) to ``path``, atomically: a reader never
        sees half a file (quad_env._files.atomic_write_text)."""
        atomic_write_text(path, json.dumps({"name": self.name, "loops": list(LOOPS), "columns": ["Ge", "Gde", "GU"],
                                            "gains": [list(r) for r in self.table], **meta}, indent=2) + "\n")

    @classmethod
    def from_json(cls, path) -> FLCGains:
        """The gain set of the JSON file ``path``; every failure is a one-line ValueError naming it."""
        data = read_gain_file(path)
        if data.get("loops", list(LOOPS)) != list(LOOPS):
            raise ValueError(f"{path}: gain rows must be in the order {LOOPS}, got {data.get('loops')}")
        if "gains" not in data:
            raise ValueError(f"{path}: a gain set needs 'gains' (6 rows of Ge, Gde, GU)")
        try:
            return cls.from_array(data["gains"], data.get("name", Path(path).stem))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {' '.join(str(exc).split())}") from None


#: the largest gain-set file read (bytes; the shipped ones are a few kB)
MAX_GAIN_FILE_BYTES = 1 << 20


def read_gain_file(path) -> dict:
    """The JSON object of a gain-set file (FLC or PID), or a one-line ValueError naming the file."""
    return read_json_object(path, "gain-set file", MAX_GAIN_FILE_BYTES)


def gain_sets() -> dict[str, FLCGains]:
    """Named gain sets: ``paper`` and every JSON file in ``baselines/gain_sets/``."""
    sets = {"paper": FLCGains.paper()}
    if GAIN_SET_DIR.is_dir():
        for f in sorted(GAIN_SET_DIR.glob("*.json")):
            sets[f.stem] = FLCGains.from_json(f)
    return sets


def resolve_gains(gains: FLCGains | str | None | np.ndarray) -> FLCGains:
    if gains is None:
        return FLCGains.paper()
    if isinstance(gains, FLCGains):
        return gains
    if isinstance(gains, str):
        sets = gain_sets()
        if gains not in sets:
            raise ValueError(unknown_name_message("gain set", gains, sets))
        return sets[gains]
    return FLCGains.from_array(check_array("gains", gains, (6, 3)))


class FLCCascade:
    """The six-FLC cascade (docs/fidelity.md section 2).

    ``gains``: None (the paper's), a gain-set name, an :class:`FLCGains` or a (6, 3) array.
    ``reading``: membership functions, ``"default"`` or ``"x4"``.  ``tilt_limit_deg`` clips the
    desired roll and pitch of Eq. 7 (None: no limit beyond the arcsin's).  ``mass``: the mass the
    controller assumes (kg; None: that of the flown params, i.e. a perfect model).
    ``thrust_floor``: the floor, as a fraction of m g, on the U1 of the Eq. 5 inversion (0 is
    the literal reading; see :class:`quad_env.cascade.CascadeSpec`).
    """

    def __init__(self, gains: FLCGains | str | None | np.ndarray = None, *, reading: str = "default",
                 tilt_limit_deg: float | None = None, mass: float | None = None, thrust_floor: float = 0.5) -> None:
        if not (math.isfinite(thrust_floor) and 0 <= thrust_floor <= 1):
            raise ValueError(f"thrust_floor must be in [0, 1] (a fraction of the hover thrust), got {thrust_floor!r}")
        self.thrust_floor = float(thrust_floor)
        self.gains = resolve_gains(gains)
        self.reading = check_choice("reading", reading, READINGS)
        if tilt_limit_deg is not None and not (0 < tilt_limit_deg <= 90):
            raise ValueError(f"tilt_limit_deg must be in (0, 90] or None, got {tilt_limit_deg!r}")
        self.tilt_limit_deg = None if tilt_limit_deg is None else float(tilt_limit_deg)
        self.tilt_limit = math.pi / 2 if tilt_limit_deg is None else math.radians(tilt_limit_deg)
        if mass is not None and not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"mass must be a finite number > 0 kg or None, got {mass!r}")
        self.mass = mass
        self.name = "flc" if self.gains.name == "paper" else f"flc[{self.gains.name}]"

    def cascade_spec(self, params: QuadParams) -> CascadeSpec:
        return CascadeSpec(LAW_FLC, self.gains.as_array(), params.mass if self.mass is None else self.mass,
                           params.gravity, READINGS[self.reading], self.tilt_limit, thrust_floor=self.thrust_floor)

    def __repr__(self) -> str:
        return f"FLCCascade(gains={self.gains.name!r}, reading={self.reading!r})"
