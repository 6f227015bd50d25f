"""The env's configuration: every kwarg of QuadFLC-v0, validated once, with its default here."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_env._validation import check_array, check_choice, check_episode_steps, check_integer, check_number, show
from quad_env.cascade import LAW_FLC, PAPER_FLC_GAINS, CascadeSpec
from quad_env.core import MODE_DIRECT, MODE_GAINS, MODE_RATES, MODE_RESIDUAL, OBS_SIZE, default_u_scale
from quad_env.disturbance import Disturbance, checked_terms
from quad_env.params import QuadParams, check_param, resolve_params
from quad_env.scenarios import ParamRandomization, Scenario, TaskDistribution, get_scenario
from quad_env.stability import check_dt

CONTROL_MODES = {"gains": MODE_GAINS, "residual": MODE_RESIDUAL, "direct": MODE_DIRECT, "rates": MODE_RATES}
#: the "rates" mode: the attitude rates (dphi, dtheta, dpsi) an action of +-1 commands (rad/s), and the
#: bandwidth of the inner rate loop (rad/s; below the rotor-lag corner of 20 rad/s), whose gains are
#: k_i = RATE_BANDWIDTH / b_i on the env's nominal vehicle (phi'' = b1 U2 etc. near hover)
RATE_SCALE = (3.0, 3.0, 2.0)
RATE_BANDWIDTH = 12.0
NONFINITE_ACTION = ("raise", "terminate")
RENDER_MODES = ("rgb_array", "human")
#: the most dt steps per env step (the batch holds decimation + 1 references per env)
MAX_DECIMATION = 1000
#: the most envs of one vector env
MAX_NUM_ENVS = 1 << 20
#: largest reward weight, FLC base gain and position-error limit (m; the observation's bound is 100 m)
MAX_REWARD_WEIGHT = 1e6
MAX_BASE_GAIN = 1e6
MAX_POSITION_ERROR = 100.0
#: the most lookahead times of an observation, and the longest (s)
MAX_LOOKAHEAD = 8
MAX_LOOKAHEAD_TIME = 10.0
#: the bound of the position-error integral of an observation (m s)
INTEGRAL_BOUND = 10.0


@dataclass(frozen=True)
class RewardWeights:
    """Per-step reward: minus the integral over the env step, at the ``dt`` resolution, of
    ``position |e_p|^2 + yaw e_psi^2 + effort |u_n|^2 + tilt (phi^2 + theta^2) + spin |omega|^2
    + position_abs |e_p|``, minus ``smoothness |a - a_prev|^2 dt_env``.

    ``|e_p|`` is the position error (m, capped at the position limit), ``e_psi`` the wrapped yaw
    error (rad), ``u_n`` the commanded U normalised about hover (see the env docstring, capped at
    100), phi and theta the roll and pitch (rad), ``|omega|^2 = dphi^2 + dtheta^2 + dpsi^2``
    ((rad/s)^2, capped at 100) and ``a`` the action.  ``tilt``, ``spin`` and ``position_abs`` are
    0 by default: shaping terms for learning (the scoreboard scores the position error alone).
    ``position_abs`` charges the error itself, not its square, so a small steady error (a few cm)
    still costs in proportion: the squared term alone barely sees it next to the transients.  The errors are
    sampled after every ``dt`` step, whatever the decimation, so
    the sum over an episode is minus a weighted ISE with the same definition for every
    controller.  On termination the episode
    gets ``termination`` times the cost of the position error staying at its limit for the
    remaining time (its squared and absolute terms), so ending an episode early never pays.  Each weight is in [0, 1e6].
    """

    position: float = 1.0
    yaw: float = 0.1
    effort: float = 0.01
    smoothness: float = 0.01
    termination: float = 1.0
    tilt: float = 0.0
    spin: float = 0.0
    position_abs: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "yaw", "effort", "smoothness", "termination", "tilt", "spin", "position_abs"):
            object.__setattr__(self, name, check_number(f"reward_weights.{name}", getattr(self, name), low=0.0, high=MAX_REWARD_WEIGHT))


@dataclass(frozen=True)
class ObservationFeatures:
    """Entries appended to the paper's 23 observation entries (QuadFLCEnv's table), in this order:

    * ``heading_frame``: the position and velocity errors (entries 0-5) rotated into the heading
      frame, ``R_z(psi)^T e`` (6 entries, m and m/s): "ahead", "left" and "up" of the vehicle
      whatever its yaw;
    * ``rotation_matrix``: the body-to-world rotation R = R_z(psi) R_y(theta) R_x(phi), row by
      row (9 entries, in [-1, 1]);
    * ``lookahead``: for each time h (s), the reference position at ``t + h`` minus the vehicle's
      position, in the heading frame (3 entries per time, m): where the reference is going;
    * ``last_action``: the previous action, clipped to [-1, 1] (4 or 6 entries; zeros after a reset);
    * ``error_integral``: the integral of the world-frame position error (entries 0-2) since the
      reset, advanced once per env step by ``e dt_env`` and clipped to +-10 m s (3 entries): what
      an integral controller would see, so that a policy can remove a steady error (a mass or a
      wind it is not told of);
    * ``heading_integral``: the same integral rotated into the heading frame, ``R_z(psi)^T int e``
      (3 entries, m s, clipped to +-10 m s): where the accumulated error lies for a vehicle whose
      yaw drifts.

    ``ObservationFeatures()`` is the paper's observation; ``OBSERVATIONS["extended"]`` has all
    but ``heading_integral`` (lookahead 0.25, 0.5 and 1 s).  The FLC and PID policies read
    entries 0-15 only, so they fly from either."""

    heading_frame: bool = False
    rotation_matrix: bool = False
    lookahead: tuple[float, ...] = ()
    last_action: bool = False
    error_integral: bool = False
    heading_integral: bool = False

    def __post_init__(self) -> None:
        for name in ("heading_frame", "rotation_matrix", "last_action", "error_integral", "heading_integral"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"observation.{name} must be True or False, got {show(getattr(self, name))}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        la = self.lookahead
        if isinstance(la, (str, bytes)) or not hasattr(la, "__len__"):
            raise TypeError(f"observation.lookahead must be a sequence of times in (0, {MAX_LOOKAHEAD_TIME:g}] s, got {show(la)}")
        if len(la) > MAX_LOOKAHEAD:
            raise ValueError(f"observation.lookahead has {len(la)} times; at most {MAX_LOOKAHEAD} are allowed")
        times = tuple(check_number(f"observation.lookahead[{k}]", h, low=0.0, low_open=True, high=MAX_LOOKAHEAD_TIME, unit="s")
                      for k, h in enumerate(la))
        object.__setattr__(self, "lookahead", times)

    def size(self, action_size: int) -> int:
        """How many entries are appended for an env of ``action_size`` actions."""
        return (6 * self.heading_frame + 9 * self.rotation_matrix + 3 * len(self.lookahead) + action_size * self.last_action
                + 3 * self.error_integral + 3 * self.heading_integral)

    def labels(self, action_size: int) -> tuple[str, ...]:
        out: list[str] = []
        if self.heading_frame:
            out += ["e_x heading", "e_y heading", "e_z", "de_x heading", "de_y heading", "de_z"]
        if self.rotation_matrix:
            out += [f"R{r}{c}" for r in range(3) for c in range(3)]
        for h in self.lookahead:
            out += [f"r_x(t+{h:g}) heading", f"r_y(t+{h:g}) heading", f"r_z(t+{h:g})"]
        if self.last_action:
            out += [f"a_{k} (previous)" for k in range(action_size)]
        if self.error_integral:
            out += ["int (x_d - x) dt", "int (y_d - y) dt", "int (z_d - z) dt"]
        if self.heading_integral:
            out += ["int e_x dt heading", "int e_y dt heading", "int e_z dt"]
        return tuple(out)

    def high(self, action_size: int) -> np.ndarray:
        """The bound of each appended entry (observations are clipped to +-bound)."""
        return np.array([100.0] * 6 * self.heading_frame + [1.0] * 9 * self.rotation_matrix + [100.0] * 3 * len(self.lookahead)
                        + [1.0] * action_size * self.last_action
                        + [INTEGRAL_BOUND] * 3 * (self.error_integral + self.heading_integral))

    def to_dict(self) -> dict:
        """The JSON form (a model's metadata records it; ``observation=`` takes it back)."""
        return {"heading_frame": self.heading_frame, "rotation_matrix": self.rotation_matrix,
                "lookahead": list(self.lookahead), "last_action": self.last_action, "error_integral": self.error_integral,
                "heading_integral": self.heading_integral}


#: the named observations of the ``observation`` kwarg
OBSERVATIONS = {
    "paper": ObservationFeatures(),
    "extended": ObservationFeatures(heading_frame=True, rotation_matrix=True, lookahead=(0.25, 0.5, 1.0), last_action=True,
                                    error_integral=True),
}


@dataclass(frozen=True)
class EnvConfig:
    """Validated kwargs of QuadFLCEnv / QuadFLCVectorEnv (see QuadFLCEnv's docstring)."""

    task: TaskDistribution | Scenario
    params: QuadParams
    param_randomization: ParamRandomization | None
    disturbance: Disturbance | None
    dt: float
    decimation: int
    control: str
    mode: int
    gain_range: float
    residual_scale: float
    base_gains: np.ndarray
    reward_weights: RewardWeights
    max_tilt: float  # rad
    max_position_error: float  # m
    nonfinite_action: str
    cascade: CascadeSpec
    u_scale: np.ndarray
    observation: ObservationFeatures = OBSERVATIONS["paper"]

    @property
    def dt_env(self) -> float:
        return self.dt * self.decimation

    @property
    def action_size(self) -> int:
        return 4 if self.mode in (MODE_DIRECT, MODE_RATES) else 6

    @property
    def observation_size(self) -> int:
        """The paper's 23 entries and the appended features (ObservationFeatures)."""
        return OBS_SIZE + self.observation.size(self.action_size)

    @property
    def rate_params(self) -> np.ndarray:
        """The "rates" mode's rate scales (rad/s) and rate-loop gains (quad_env.core.rate_command)."""
        p = self.params
        return np.array([*RATE_SCALE, RATE_BANDWIDTH / p.b1, RATE_BANDWIDTH / p.b2, RATE_BANDWIDTH / p.b3])

    @property
    def u_hover(self) -> np.ndarray:
        return np.array([self.cascade.mass * self.cascade.gravity, 0.0, 0.0, 0.0])

    @property
    def limits(self) -> np.ndarray:
        return np.array([self.max_tilt, self.max_position_error])


def _base_gains(value) -> np.ndarray:
    if value is None:
        return np.array(PAPER_FLC_GAINS)
    if callable(getattr(value, "as_array", None)):
        value = value.as_array()
    arr = check_array("base_gains", value, (6, 3))
    if np.any(arr <= 0) or np.any(arr > MAX_BASE_GAIN):
        raise ValueError(f"base_gains must all be > 0 and <= {MAX_BASE_GAIN:g} (rows z, roll, pitch, yaw, x, y; columns Ge, Gde, GU), "
                         f"got {arr.tolist()}")
    return np.array(arr)


def _task(scenario) -> TaskDistribution | Scenario:
    if scenario is None:
        return TaskDistribution()
    if isinstance(scenario, (Scenario, TaskDistribution)):
        return scenario
    if isinstance(scenario, str):
        return TaskDistribution() if scenario == "random" else get_scenario(scenario)
    raise TypeError(f"scenario must be a scenario name, 'random', a Scenario or a TaskDistribution, got {type(scenario).__name__} {show(scenario)}")


def _from_fields(cls, argument: str, value: dict):
    """The dataclass ``cls`` from a dict of its fields (unknown keys refused by name)."""
    allowed = list(cls.__dataclass_fields__)
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise ValueError(f"{argument} has unknown keys {unknown}; valid: {allowed}")
    return cls(**value)


def _observation(value) -> ObservationFeatures:
    if isinstance(value, ObservationFeatures):
        return value
    if isinstance(value, str):
        return OBSERVATIONS[check_choice("observation", value, OBSERVATIONS)]
    if isinstance(value, dict):
        return _from_fields(ObservationFeatures, "observation", value)
    raise TypeError(f"observation must be {' or '.join(repr(k) for k in OBSERVATIONS)}, an ObservationFeatures or a dict of its "
                    f"fields, got {type(value).__name__} {show(value)}")


def _reward_weights(value) -> RewardWeights:
    if value is None:
        return RewardWeights()
    if isinstance(value, RewardWeights):
        return value
    if isinstance(value, dict):
        return _from_fields(RewardWeights, "reward_weights", value)
    raise TypeError(f"reward_weights must be a RewardWeights, a dict or None, got {type(value).__name__} {show(value)}")


def check_num_envs(num_envs: object) -> int:
    """The vector env's ``num_envs``: an integer in [1, MAX_NUM_ENVS]."""
    return check_integer("num_envs", num_envs, low=1, high=MAX_NUM_ENVS)


def make_config(
    scenario: str | Scenario | TaskDistribution | None,
    params: str | QuadParams | None,
    param_randomization: ParamRandomization | None,
    disturbance: Disturbance | None,
    dt: float,
    decimation: int,
    control: str,
    gain_range: float,
    residual_scale: float,
    base_gains,
    reward_weights: RewardWeights | dict | None,
    motor_tau: float | None,
    max_tilt_deg: float,
    max_position_error: float,
    nonfinite_action: str,
    membership_reading: str,
    thrust_floor: float,
    observation: str | ObservationFeatures | dict = "paper",
    tilt_limit_deg: float | None = None,
) -> EnvConfig:
    """Every kwarg checked (quad_env._validation) before anything is built.  Bounds beyond each
    class's own: dt in [1e-6, 0.05] s, decimation an integer in [1, 1000], the task's duration
    at most MAX_EPISODE_STEPS (10 million) dt steps, reward weights and base gains <= 1e6,
    max_position_error in (0, 100] m, motor_tau as QuadParams' (0 to 10 s)."""
    task = _task(scenario)
    qp = resolve_params(params)
    if motor_tau is not None:
        from dataclasses import replace

        qp = replace(qp, motor_tau=check_param("motor_tau", motor_tau))
    if param_randomization is not None:
        if not isinstance(param_randomization, ParamRandomization):
            raise TypeError(f"param_randomization must be a ParamRandomization or None, got {type(param_randomization).__name__} "
                            f"{show(param_randomization)}")
        param_randomization.check(qp)
    if disturbance is not None:
        if not isinstance(disturbance, Disturbance):
            raise TypeError(f"disturbance must be a quad_env.disturbance.Disturbance or None, got {type(disturbance).__name__} {show(disturbance)}")
        checked_terms(disturbance, "disturbance terms()")
    dt = check_dt(dt)
    decimation = check_integer("decimation", decimation, low=1, high=MAX_DECIMATION)
    check_episode_steps(dt, task.duration, f"scenario {task.name!r} duration")
    control = check_choice("control", control, CONTROL_MODES)
    gain_range = check_number("gain_range", gain_range, low=1.0, low_open=True, high=100.0)
    residual_scale = check_number("residual_scale", residual_scale, low=0.0, high=10.0)
    weights = _reward_weights(reward_weights)
    max_tilt_deg = check_number("max_tilt_deg", max_tilt_deg, low=0.0, low_open=True, high=180.0)
    max_position_error = check_number("max_position_error", max_position_error, low=0.0, low_open=True, high=MAX_POSITION_ERROR, unit="m")
    nonfinite_action = check_choice("nonfinite_action", nonfinite_action, NONFINITE_ACTION)
    reading = check_choice("membership_reading", membership_reading, ("default", "x4"))
    thrust_floor = check_number("thrust_floor", thrust_floor, low=0.0, high=1.0)
    if tilt_limit_deg is not None:
        tilt_limit_deg = check_number("tilt_limit_deg", tilt_limit_deg, low=0.0, low_open=True, high=90.0, unit="deg")
    gains = _base_gains(base_gains)
    features = _observation(observation)
    cascade = CascadeSpec(LAW_FLC, gains, qp.mass, qp.gravity, 1.0 if reading == "default" else 4.0,
                          math.pi / 2 if tilt_limit_deg is None else math.radians(tilt_limit_deg), thrust_floor=thrust_floor)
    return EnvConfig(
        task=task, params=qp, param_randomization=param_randomization, disturbance=disturbance, dt=dt,
        decimation=decimation, control=control, mode=CONTROL_MODES[control], gain_range=gain_range,
        residual_scale=residual_scale, base_gains=gains, reward_weights=weights, max_tilt=math.radians(max_tilt_deg),
        max_position_error=max_position_error, nonfinite_action=nonfinite_action, cascade=cascade,
        u_scale=default_u_scale(), observation=features,
    )
