"""QuadFLC-v0: quadrotor trajectory tracking with the paper's fuzzy cascade in the loop."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quad_env._validation import check_action_array, check_choice, check_reset_options, check_seed
from quad_env.core import all_finite
from quad_env.disturbance import Disturbance
from quad_env.envs.batch import RESET_OPTIONS, REWARD_TERMS, EnvBatch, observation_bounds
from quad_env.envs.config import RENDER_MODES, EnvConfig, ObservationFeatures, RewardWeights, make_config
from quad_env.params import QuadParams
from quad_env.scenarios import ParamRandomization, Scenario, TaskDistribution

#: Observation bounds: every entry is finite; Box bounds are infinite (see the table).
OBS_LABELS = (
    "x_d - x", "y_d - y", "z_d - z", "dx_d - dx", "dy_d - dy", "dz_d - dz", "wrap(psi_d - psi)", "dpsi_d - dpsi",
    "phi", "theta", "dphi", "dtheta", "sin(psi_d)", "cos(psi_d)", "phi_d (previous)", "theta_d (previous)",
    "U1 applied (normalised)", "U2 applied (normalised)", "U3 applied (normalised)", "U4 applied (normalised)",
    "dx_d", "dy_d", "dz_d",
)  # fmt: skip


class QuadFLCEnv(gym.Env):
    """
    ## Description

    A quadrotor (12 states, aerodynamic friction, drag, gyroscopic effects and rotor lag: Eq. 13
    of Medjghou, Slimane and Chafaa) tracks a reference trajectory ``(x_d, y_d, z_d, psi_d)``.
    The paper's controller, a cascade of six zero-order Takagi-Sugeno fuzzy PD controllers with
    the desired roll and pitch deduced from the nonholonomic constraints (Eq. 7), is part of the
    env: the agent tunes its output gains, corrects its outputs, or replaces it (``control``).

    ## Action Space

    ``Box(-1, 1, (6,), float32)`` in the ``"gains"`` and ``"residual"`` modes (loops in the order
    z, roll, pitch, yaw, x, y), ``Box(-1, 1, (4,), float32)`` in ``"direct"`` and ``"rates"``.  Finite actions
    outside [-1, 1] are clipped; non-finite ones raise ``ValueError`` (or terminate the episode
    with ``nonfinite_action="terminate"``).

    | mode | action a_i in [-1, 1] means |
    |------|------------------------------|
    | ``"gains"`` | output gain GU_i = GU_i(base) * gain_range ** a_i (x0.25 to x4 by default); a = 0 is the paper's FLC |
    | ``"residual"`` | the FLC (base gains) with a_i * residual_scale * GU_i(base) added to loop i's output |
    | ``"direct"`` | U = U_hover + a * u_scale, U_hover = (m g, 0, 0, 0), u_scale = (12 N, 4 N, 4 N, 6 N m) |
    | ``"rates"`` | U1 = m g + a_0 12 N; rates (dphi, dtheta, dpsi) = a_1..3 x (3, 3, 2) rad/s held by a rate loop every dt (core.rate_command) |

    The FLC and the plant run at ``dt``; one env step is ``decimation`` of those steps with the
    action held.

    ## Observation Space

    ``Box(low, high, (23,), float64)`` with the paper's observation (``observation="paper"``, the
    default); errors are reference minus vehicle, in the world frame.  Observations are clipped
    to the bounds below (reached only in flights that are failing).

    | index | observation | unit | bound |
    |-------|-------------|------|-------|
    | 0-2 | position error x_d - x, y_d - y, z_d - z | m | 100 |
    | 3-5 | velocity error dx_d - dx, dy_d - dy, dz_d - dz | m/s | 100 |
    | 6 | yaw error psi_d - psi, wrapped to [-pi, pi) | rad | pi |
    | 7 | yaw rate error dpsi_d - dpsi | rad/s | 100 |
    | 8-9 | roll phi, pitch theta | rad | pi |
    | 10-11 | roll rate dphi, pitch rate dtheta | rad/s | 100 |
    | 12-13 | sin(psi_d), cos(psi_d) | - | 1 |
    | 14-15 | desired roll, pitch of Eq. 7 from the cascade's previous update (its memory; in ``"direct"`` mode, of the base-gain cascade) | rad | pi/2 |
    | 16-19 | applied U1..U4 (after the rotor lag), (U - U_hover) / u_scale | - | 1000 |
    | 20-22 | reference velocity dx_d, dy_d, dz_d | m/s | 100 |

    Entries 0-15 are exactly the cascade's inputs, so the paper's FLC can act from the
    observation alone (``baselines.policies.FLCPolicy`` does, in ``"direct"`` mode).

    ``observation="extended"`` (or an :class:`ObservationFeatures`) appends, after entry 22:

    | index | observation | unit | bound |
    |-------|-------------|------|-------|
    | 23-28 | position and velocity errors in the heading frame, R_z(psi)^T e | m, m/s | 100 |
    | 29-37 | body-to-world rotation matrix R = R_z(psi) R_y(theta) R_x(phi), row by row | - | 1 |
    | 38-46 | reference position at t + 0.25, 0.5, 1 s minus the position, heading frame | m | 100 |
    | 47- | the previous action (6 entries in ``"gains"``/``"residual"``, 4 in ``"direct"``/``"rates"``) | - | 1 |
    | last 3 | integral of the position error (0-2) since the reset, e dt_env per env step | m s | 10 |

    (56 entries in ``"gains"`` and ``"residual"``, 54 in ``"direct"`` and ``"rates"``.)  With
    ``heading_integral`` (not in ``"extended"``), 3 more follow: that integral rotated into the
    heading frame, R_z(psi)^T int e (m s, bound 10).

    ## Rewards

    ``r = -sum_j dt (w_p |e_p|^2 + w_psi e_psi^2 + w_u |u_n|^2 + w_tilt (phi^2 + theta^2) + w_spin |omega|^2
    + w_abs |e_p|) - dt_env w_a |a - a_prev|^2``, the sum over the ``decimation`` substeps j of the env step with
    the errors taken after each ``dt`` step, ``u_n = (U_cmd - U_hover) / u_scale`` and
    ``omega = (dphi, dtheta, dpsi)`` (weights in :class:`RewardWeights`: 1, 0.1, 0.01, 0, 0, 0, 0.01;
    tilt, spin and abs are shaping terms, off by default), summed over the dt steps flown within the limits.  An episode's return is
    minus a weighted ISE, defined the same way whatever the decimation; ``info["episode_metrics"]``
    uses the same sampling.  A terminated episode also gets ``-w_term (w_p max_position_error^2
    + w_abs max_position_error) T_charged``, T_charged the time from the dt that left the limits to the episode's end.  Every
    term is capped (|e_p| at the limit, e_psi at pi, |u_n|^2 and |omega|^2 at 100 per dt, the tilt by its
    limit), so every reward lies in
    ``[quad_env.envs.batch.reward_lower_bound(config, T), 0]`` (docs/scoring.md).  Each term is in
    ``info`` as ``reward_position``, ``reward_yaw``, ``reward_effort``, ``reward_smoothness``,
    ``reward_termination``, ``reward_tilt``, ``reward_spin``, ``reward_position_abs``.

    ## Starting State

    The scenario's initial state (Eq. 10), with the rotors at the hover thrust.  The default
    task (``scenario="random"``, a :class:`quad_env.TaskDistribution`) draws a trajectory
    (set-point, helix, ellipse or figure-eight), starts within 0.5 m / 0.3 m/s / 10 deg / 30 deg
    yaw of it, and adds random gusts and pulses in half the episodes.

    ## Episode End

    * ``terminated``: after any dt step of the env step, tilt |phi| or |theta| above
      ``max_tilt_deg`` (80), position error above ``max_position_error`` (5 m) or a diverged state
      (non-finite, or its entries' magnitudes summing above 1e6); or a non-finite action under
      ``nonfinite_action="terminate"``.  The vehicle stops at that dt with the state it reached (the
      last finite one, for a divergence), so the observation stays finite;
      ``info["termination_reason"]`` says which.
    * ``truncated``: the scenario's duration (10 s for the random task, 20 or 60 s for the paper
      scenarios, a user's ``Scenario``'s own) is reached.  QuadFLC-v0 registers no
      ``max_episode_steps``: ``gym.make`` adds no ``TimeLimit`` that would end a long scenario first.

    At the end of an episode ``info["episode_metrics"]`` holds the failure-charged ise_position
    and rmse_position (docs/scoring.md), ise_position_flown, ise_x, ise_y, ise_z, ise_psi,
    iae_position, effort, max_tilt_deg, duration (the time flown), time_charged and failed.

    ## Arguments

    | name | type | default | meaning |
    |------|------|---------|---------|
    | ``scenario`` | str, Scenario or TaskDistribution | ``"random"`` | a paper scenario name (see ``quadflc scenarios``), the random task, or your own |
    | ``control`` | str | ``"gains"`` | ``"gains"``, ``"residual"``, ``"direct"`` or ``"rates"`` |
    | ``params`` | str or QuadParams | ``"paper"`` | the vehicle: ``"paper"``, ``"consistent"`` or a QuadParams |
    | ``param_randomization`` | ParamRandomization or None | None | domain randomisation of mass, inertia and drag at each reset |
    | ``disturbance`` | Disturbance or None | None | replaces the scenario's disturbance (None keeps it) |
    | ``dt`` | float | 0.01 | control and integration step (s); stable range dt <= 0.02 |
    | ``decimation`` | int | 1 | dt steps per env step |
    | ``motor_tau`` | float or None | None | rotor-lag time constant override (s; 0 = ideal) |
    | ``gain_range`` | float | 4.0 | ``"gains"`` mode: the factor at a = +-1 |
    | ``residual_scale`` | float | 0.5 | ``"residual"`` mode: correction at a = +-1, as a fraction of GU |
    | ``base_gains`` | (6, 3) array, FLCGains or None | None | the FLC's (Ge, Gde, GU) per loop (None: the paper's) |
    | ``reward_weights`` | RewardWeights or dict | ``RewardWeights()`` | weights of the reward terms |
    | ``max_tilt_deg`` | float | 80.0 | tilt termination limit (deg) |
    | ``max_position_error`` | float | 5.0 | position-error termination limit (m) |
    | ``nonfinite_action`` | str | ``"raise"`` | ``"raise"`` or ``"terminate"`` |
    | ``membership_reading`` | str | ``"default"`` | FLC membership functions: ``"default"`` or ``"x4"`` |
    | ``thrust_floor`` | float | 0.5 | floor on U1 in the Eq. 5 inversion, fraction of m g |
    | ``tilt_limit_deg`` | float or None | None | clips the FLC's desired roll and pitch (deg, in (0, 90]; None: the paper, no clip) |
    | ``observation`` | str, ObservationFeatures or dict | ``"paper"`` | ``"paper"`` (23 entries), ``"extended"``, or the features to append |
    | ``render_mode`` | str or None | None | ``"rgb_array"`` (``RecordVideo``: the ``[video]`` extra) or ``"human"`` (warns without a display) |

    ``reset(seed=..., options=...)`` accepts ``options`` with ``"scenario"`` (a name or
    Scenario for this episode), ``"initial_state"`` (12 numbers) and ``"params"`` (a preset name
    or QuadParams for this episode).

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 25}

    def __init__(
        self,
        scenario: str | Scenario | TaskDistribution | None = "random",
        control: str = "gains",
        params: str | QuadParams | None = "paper",
        param_randomization: ParamRandomization | None = None,
        disturbance: Disturbance | None = None,
        dt: float = 0.01,
        decimation: int = 1,
        motor_tau: float | None = None,
        gain_range: float = 4.0,
        residual_scale: float = 0.5,
        base_gains=None,
        reward_weights: RewardWeights | dict | None = None,
        max_tilt_deg: float = 80.0,
        max_position_error: float = 5.0,
        nonfinite_action: str = "raise",
        membership_reading: str = "default",
        thrust_floor: float = 0.5,
        observation: str | ObservationFeatures | dict = "paper",
        tilt_limit_deg: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            check_choice("render_mode", render_mode, RENDER_MODES)
        self.config: EnvConfig = make_config(
            scenario, params, param_randomization, disturbance, dt, decimation, control, gain_range, residual_scale,
            base_gains, reward_weights, motor_tau, max_tilt_deg, max_position_error, nonfinite_action,
            membership_reading, thrust_floor, observation, tilt_limit_deg,
        )  # fmt: skip
        self.render_mode = render_mode
        # (per instance: RecordVideo and human rendering play one frame per env step)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.dt_env}
        self.action_space = spaces.Box(-1.0, 1.0, (self.config.action_size,), np.float32)
        low, high = observation_bounds(self.config)
        self.observation_space = spaces.Box(low, high, (self.config.observation_size,), np.float64)
        self._batch = EnvBatch(self.config, 1)
        self._needs_reset = True
        self._renderer = None
        self._trace: list[np.ndarray] = []

    # gymnasium API ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # (checked before anything changes: a failed reset neither reseeds nor touches the env)
        seed = check_seed("seed", seed)  # (a NumPy integer becomes the int gymnasium's seeding takes)
        check_reset_options(options, RESET_OPTIONS, self.config.dt)
        super().reset(seed=seed)
        self._batch.reset_env(0, self.np_random, options)
        self._needs_reset = False
        self._trace = [self._batch.x[0, :12].copy()]
        if self.render_mode == "human":
            self.render()
        return self._batch.obs[0].copy(), self._info(reset=True)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("QuadFLCEnv.step() called before reset() or after the episode ended; call reset() first")
        a, bad = validate_actions(action, self.config, "action")
        b = self._batch
        reward, terminated, truncated, terms = b.step(a, bad)
        term, trunc = bool(terminated[0]), bool(truncated[0])
        info = self._info(terms=terms)
        if term:
            info["termination_reason"] = b.termination_reason(0, bool(bad is not None and bad[0]))
        if term or trunc:
            info["episode_metrics"] = {k: float(v[0]) for k, v in b.episode_metrics(np.array([0])).items()}
            self._needs_reset = True
        if self.render_mode is not None:
            self._trace.append(b.x[0, :12].copy())
            if self.render_mode == "human":
                self.render()
        return b.obs[0].copy(), float(reward[0]), term, trunc, info

    def _info(self, reset: bool = False, terms: np.ndarray | None = None) -> dict[str, Any]:
        b = self._batch
        info: dict[str, Any] = {"t": int(b.step_idx[0]) * self.config.dt_env, "scenario": b.scenarios[0].name}
        if terms is not None:
            info.update(zip(REWARD_TERMS, terms[:, 0].tolist()))
        return info

    # rendering -------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from quad_env.envs.render import FlightRenderer

        if self._renderer is None:
            self._renderer = FlightRenderer(human=self.render_mode == "human")
        b = self._batch
        scenario = b.scenarios[0]
        if scenario is None:
            raise RuntimeError("render() needs a reset() first")
        t_now = float(b.step_idx[0] * self.config.dt_env)
        times = np.linspace(0.0, scenario.duration, 300)
        ref_path = np.asarray(scenario.trajectory.reference(times))[:, :3]
        frame = self._renderer.draw(np.array(self._trace), ref_path, b.refs[0, -1, :3], t_now, scenario.name)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # conveniences ----------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The 12 states of Eq. 10 (a copy)."""
        return self._batch.x[0, :12].copy()

    @property
    def scenario(self) -> Scenario | None:
        """The scenario flown this episode (drawn from the task at reset; None before the first reset)."""
        return self._batch.scenarios[0]

    @property
    def vehicle(self) -> QuadParams:
        """The parameters of the vehicle flown this episode (after domain randomisation)."""
        return self._batch.vehicle[0]


def validate_actions(actions, config: EnvConfig, argument: str, num_envs: int | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Dtype and shape checks and the non-finite policy.  ``num_envs`` None: one env's action, shape
    (A,) (or (1, A)); else a batch of shape (num_envs, A).  Real numbers only: booleans, complex
    numbers, strings, datetimes and objects are a TypeError (check_action_array).  Returns (the
    actions as float64 (N, A), mask of non-finite rows or None).  The core clips the actions to
    [-1, 1] as it reads them and never writes them, so a C-ordered, aligned, writeable float64
    array is passed on as it is, not copied (a read-only one is copied: the kernel is compiled
    for writeable arrays)."""
    n_act = config.action_size
    actions = check_action_array(argument, actions)
    if not (actions.flags.writeable and actions.flags.aligned):
        actions = actions.copy()
    expected = (n_act,) if num_envs is None else (num_envs, n_act)
    # no reshaping of other shapes: a (2, 3) array is not a (6,) action
    if not (actions.shape == expected or (num_envs is None and actions.shape == (1, n_act))):
        raise ValueError(f"{argument} must have shape {expected} for control={config.control!r}, got {actions.shape}")
    actions = actions.reshape(-1, n_act)
    bad = None
    if not all_finite(actions):
        finite = np.isfinite(actions).all(axis=1)
        if config.nonfinite_action == "raise":
            rows = np.nonzero(~finite)[0].tolist()
            raise ValueError(f"{argument} must be finite, got non-finite values in env(s) {rows}: {actions[~finite].tolist()} "
                             "(pass nonfinite_action='terminate' to end those episodes instead)")
        bad = ~finite
        actions = np.where(finite[:, None], actions, 0.0)
    return actions, bad
