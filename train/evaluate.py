"""One evaluation function for every policy: the FLC, the PID and PPO are scored by
:func:`evaluate` on the same episodes with the same metric definitions.

An :class:`Episode` is a task (a paper scenario name, or a named random task), a seed and a
vehicle (a preset plus optional domain randomisation).  The seed fixes everything random in the
episode (trajectory, initial state, disturbance, mass/inertia/drag perturbation) and is drawn by
the env in the same order whatever the control mode, so a ``gains``-mode env and a ``direct``-mode
env seeded alike fly the same episode (``tests/test_train.py`` checks it).

Scoring (exactly what the env reports in ``info["episode_metrics"]`` at the end of an episode):

* errors are sampled after every ``dt`` plant step, whatever the decimation (the env integrates
  them inside each env step): ``ise_position = sum_k |p_d(t_k) - p(t_k)|^2 * dt`` over the
  episode's plant steps (``t_k = k dt``, k = 1..K; the position error capped at
  ``max_position_error``), ``rmse_position = sqrt(ise_position / duration)``;
* ``effort`` = sum over the plant steps of ``|(U_cmd - U_hover) / u_scale|^2 * dt``;
* ``max_tilt_deg`` = the largest tilt after any plant step;
* ``failed`` = the episode was terminated (tilt or position-error limit, or non-finite state;
  the env checks the limits at the end of each env step).

So every controller can be evaluated at its own decimation with the same metric definitions:
the comparison (``train/compare.py``) runs the FLC (paper or tuned gains, in a ``gains`` env with
the zero action) and the PID (in a ``direct`` env) at decimation 1, and each PPO model at the
decimation it was trained with (``gains``: 25, the gains held for 0.25 s while the FLC runs every
dt; ``residual``/``direct``: 2; see ``train/hyperparams/ppo.yml``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_env.envs.batch import EPISODE_METRICS
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization, Scenario, TaskDistribution
from quad_env.simulate import FlightLog, compute_metrics
from quad_env.trajectory import SineSum, reference_table

#: named random tasks: the env's default task, and the same with a disturbance in every episode
TASKS: dict[str, TaskDistribution] = {
    "random": TaskDistribution(),
    "random-disturbed": TaskDistribution(disturbance_probability=1.0, name="random-disturbed"),
}


def resolve_task(task: str | Scenario | TaskDistribution) -> str | Scenario | TaskDistribution:
    if isinstance(task, str) and task in TASKS:
        return TASKS[task]
    if isinstance(task, str) and task not in PAPER_SCENARIOS:
        raise ValueError(f"task must be a paper scenario {sorted(PAPER_SCENARIOS)} or a random task {sorted(TASKS)}, got {task!r}")
    return task


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: ``task`` (a paper scenario or random-task name, or an object),
    ``seed``, the vehicle preset ``params`` and its randomisation (None: the nominal vehicle)."""

    task: str | Scenario | TaskDistribution
    seed: int
    params: str = "paper"
    param_randomization: ParamRandomization | None = None

    @property
    def task_name(self) -> str:
        return self.task if isinstance(self.task, str) else self.task.name


def episode_set(task: str, n: int, first_seed: int, param_randomization: ParamRandomization | None = None,
                params: str = "paper") -> list[Episode]:
    """``n`` episodes of ``task`` with seeds ``first_seed .. first_seed + n - 1``."""
    return [Episode(task, first_seed + k, params, param_randomization) for k in range(n)]


def paper_episodes(params: str = "paper") -> list[Episode]:
    """The four paper scenarios, nominal vehicle (deterministic: the seed does not matter)."""
    return [Episode(name, 0, params) for name in PAPER_SCENARIOS]


@dataclass
class Contender:
    """A policy to score and the env it acts in: ``env_kwargs`` (including ``control``) are added
    to the episode's; ``make_policy(env)`` builds the policy for that env."""

    name: str
    env_kwargs: dict[str, Any]
    make_policy: Callable[[Any], Any]
    description: str = ""


@dataclass
class EpisodeResult:
    contender: str
    task: str
    seed: int
    failed: bool
    termination_reason: str
    episode_return: float
    metrics: dict[str, float] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        return {"contender": self.contender, "task": self.task, "seed": self.seed, "failed": self.failed,
                "termination_reason": self.termination_reason, "return": self.episode_return, **self.metrics}


def _group(episodes: Sequence[Episode]) -> list[tuple[tuple, list[int]]]:
    groups: dict[tuple, list[int]] = {}
    for k, ep in enumerate(episodes):
        key = (ep.task if isinstance(ep.task, str) else id(ep.task), ep.params, ep.param_randomization)
        groups.setdefault(key, []).append(k)
    return list(groups.items())


def evaluate(contender: Contender, episodes: Sequence[Episode], env_kwargs: dict[str, Any] | None = None,
             batch_size: int = 256) -> list[EpisodeResult]:
    """Score ``contender`` on ``episodes`` (results in the order of ``episodes``).

    ``env_kwargs`` are shared by every contender of a comparison (``dt``, ``decimation``, ...); the
    contender's own (``control``, ``base_gains``) are added.  Episodes of the same task and vehicle
    run together in one :class:`QuadFLCVectorEnv`, each env seeded with its episode's seed; the
    policy acts deterministically; each env's first episode is scored.
    """
    shared = dict(env_kwargs or {})
    results: list[EpisodeResult | None] = [None] * len(episodes)
    for _, idx in _group(episodes):
        for start in range(0, len(idx), batch_size):
            chunk = idx[start:start + batch_size]
            ep0 = episodes[chunk[0]]
            venv = QuadFLCVectorEnv(num_envs=len(chunk), scenario=resolve_task(ep0.task), params=ep0.params,
                                    param_randomization=ep0.param_randomization, **{**shared, **contender.env_kwargs})
            policy = contender.make_policy(venv)
            obs, _ = venv.reset(seed=[episodes[k].seed for k in chunk])
            n = len(chunk)
            done = np.zeros(n, dtype=bool)
            returns = np.zeros(n)
            state = None
            starts = np.ones(n, dtype=bool)
            while not done.all():
                action, state = policy.predict(obs, state, starts, deterministic=True)
                obs, reward, terminated, truncated, info = venv.step(action)
                returns += np.where(done, 0.0, reward)
                ended = (terminated | truncated) & ~done
                for j in np.nonzero(ended)[0]:
                    ep = episodes[chunk[j]]
                    metrics = {key: float(info[key][j]) for key in EPISODE_METRICS}
                    reason = str(info["termination_reason"][j]) if terminated[j] else ""
                    results[chunk[j]] = EpisodeResult(contender.name, ep.task_name, ep.seed, bool(terminated[j]), reason,
                                                      float(returns[j]), metrics)
                done |= ended
                starts = terminated | truncated
            venv.close()
    return results  # type: ignore[return-value]


#: the metrics of the comparison table: (key, label, unit)
TABLE_METRICS = (("rmse_position", "RMSE pos", "m"), ("ise_position", "ISE pos", "m^2 s"), ("effort", "effort", "norm. s"),
                 ("max_tilt_deg", "max tilt", "deg"))


def summarize(results: Sequence[EpisodeResult]) -> dict[str, float]:
    """Mean and standard deviation of each table metric, the failure rate and the episode count.
    Failed episodes count with the metrics they reached (their ISE up to the failure)."""
    out: dict[str, float] = {"episodes": len(results), "failure_rate": float(np.mean([r.failed for r in results]))}
    for key, _, _ in TABLE_METRICS:
        v = np.array([r.metrics[key] for r in results])
        out[f"{key}_mean"] = float(v.mean())
        out[f"{key}_std"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        out[f"{key}_median"] = float(np.median(v))
    return out


# a flight record for figures ---------------------------------------------------------------------
def record_flight(contender: Contender, episode: Episode, env_kwargs: dict[str, Any] | None = None) -> FlightLog:
    """Fly ``episode`` once in a single env and return a :class:`FlightLog` sampled every ``dt``
    (for the paper-style figures and ``quadflc fly --controller PATH``).

    The env runs at decimation 1 and the policy's action is held for the contender's decimation
    (what an env at that decimation does inside one step), so every controller's log has the
    ``dt`` resolution.  ``U`` is the commanded U in ``direct`` mode; in ``gains``/``residual`` mode
    the env does not expose the FLC's command, so ``U`` is the applied U of the observation (after
    the rotor lag) and ``effort`` is the env's own (computed from the commanded U).  The env's
    episode metrics are in ``metrics["env_metrics"]``."""
    from quad_env.envs.env import QuadFLCEnv

    kw = {**dict(env_kwargs or {}), **contender.env_kwargs}
    decimation = int(kw.pop("decimation", 1))
    env = QuadFLCEnv(scenario=resolve_task(episode.task), params=episode.params,
                     param_randomization=episode.param_randomization, decimation=1, **kw)
    policy = contender.make_policy(env)
    obs, _ = env.reset(seed=episode.seed)
    cfg = env.config
    direct = cfg.control == "direct"
    states, us, cmds, angs = [env.state], [], [], []
    us.append(cfg.u_hover + obs[16:20] * cfg.u_scale)
    state = None
    start = True
    action = None
    k = 0
    terminated = truncated = False
    info: dict[str, Any] = {}
    while not (terminated or truncated):
        if k % decimation == 0:  # a new action every `decimation` dt steps, held in between
            action, state = policy.predict(obs, state, np.array([start]), deterministic=True)
            action = np.asarray(action, dtype=np.float64).reshape(-1)
            start = False
        obs, _, terminated, truncated, info = env.step(action)
        k += 1
        states.append(env.state)
        us.append(cfg.u_hover + obs[16:20] * cfg.u_scale)
        if direct:
            cmds.append(cfg.u_hover + np.clip(action, -1.0, 1.0) * cfg.u_scale)
        angs.append(obs[14:16].copy())
    env.close()
    t = np.arange(len(states)) * cfg.dt
    scenario = env._batch.scenarios[0]
    u_applied = np.array(us)
    refs = reference_table(scenario.trajectory, t)  # (x_d, y_d, z_d, psi_d) and their rates, as simulate() logs them
    log = FlightLog(
        scenario=episode.task_name, controller=contender.name, dt=cfg.dt, t=t, state=np.array(states),
        reference=refs[:, :4], reference_rate=refs[:, 4:], U=np.array(cmds) if direct else u_applied[1:],
        U_applied=u_applied, desired_angles=np.array(angs), disturbance=scenario.disturbance(t),
        diverged_at=float(t[-1]) if terminated else None, disturbance_window=scenario.disturbance.active_window(),
        hover_thrust=float(cfg.u_hover[0]),
    )
    setpoint = isinstance(scenario.trajectory, SineSum) and not np.any(scenario.trajectory.coefficients[:, 1:])
    metrics = compute_metrics(log, 0.0, setpoint)
    env_metrics = info.get("episode_metrics", {})
    if not direct and "effort" in env_metrics:
        metrics["effort"] = env_metrics["effort"]
    log.metrics = {**metrics, "hover_thrust": float(cfg.u_hover[0]), "decimation": decimation, "env_metrics": env_metrics}
    return log
