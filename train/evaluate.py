"""One evaluation function for every policy: the FLC, the PID and PPO are scored by
:func:`evaluate` on the same episodes with the same metric definitions, and flown by the same
loop: :func:`record_flight` (the CLI's flights and the comparison's figures) is :func:`evaluate`
on one episode with its substeps recorded.

An :class:`Episode` is a task (a paper scenario name, or a named random task), a seed, a
vehicle (a preset plus optional domain randomisation) and env kwargs of its own (a rotor time
constant, a disturbance: the out-of-distribution suite's model mismatch).  The seed fixes everything
random in the episode (trajectory, initial state, disturbance, mass/inertia/drag perturbation)
and is drawn by the env in the same order whatever the control mode, so a ``gains``-mode env and
a ``direct``-mode env seeded alike fly the same episode (``tests/test_train.py`` checks it).

**The score** (exactly what the env reports in ``info["episode_metrics"]`` at the end of an
episode; see the env's docstring, "Episode End"):

* the limits (tilt, position error, divergence) are checked after every ``dt`` plant step,
  whatever the decimation; a vehicle that leaves them stops at that ``dt``;
* ``ise_position`` is the **failure-charged** ISE of the position error:
  ``sum_k |p_d(t_k) - p(t_k)|^2 dt`` over the dt steps flown, plus ``max_position_error^2 dt``
  for every dt step from the one that left the limits to the episode's scheduled end (the same
  charge as the env's ``reward_termination`` at its default weight), so a crash never lowers a
  score; ``ise_position_flown`` is the first sum alone, ``rmse_position =
  sqrt(ise_position / T)`` over the scheduled length T;
* ``effort`` = sum over the dt steps flown of ``min(|(U_cmd - U_hover) / u_scale|^2, 100) dt``;
* ``max_tilt_deg`` = the largest tilt of the thrust axis after any dt step flown;
* ``failed`` = the episode was terminated (``termination_reason`` says why).

Every controller is evaluated at its own decimation with the same metric definitions: the
comparison (``train/compare.py``) runs the FLCs in a ``gains`` env with the zero action and the
PIDs in a ``direct`` env at decimation 1, and each PPO model at the decimation it was trained
with (``train/hyperparams/ppo.yml``).  :func:`summarize` gives the mean, median and failure rate;
:func:`paired_change` the change of the mean against a baseline on the same episodes with a
paired bootstrap interval.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quad_env.envs.batch import EPISODE_METRICS
from quad_env.envs.recording import FlightRecorder
from quad_env.envs.vector import QuadFLCVectorEnv
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization, Scenario, TaskDistribution
from quad_env.simulate import FlightLog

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
    ``seed``, the vehicle preset ``params`` and its randomisation (None: the nominal vehicle), and
    ``env_kwargs`` of the episode's own as (name, value) pairs (e.g. ``(("motor_tau", 0.08),)``:
    a vehicle whose rotors the controller does not know), added to the contender's."""

    task: str | Scenario | TaskDistribution
    seed: int
    params: str = "paper"
    param_randomization: ParamRandomization | None = None
    env_kwargs: tuple[tuple[str, Any], ...] = ()

    @property
    def task_name(self) -> str:
        return self.task if isinstance(self.task, str) else self.task.name


def episode_set(task: str | TaskDistribution, n: int, first_seed: int, param_randomization: ParamRandomization | None = None,
                params: str = "paper", env_kwargs: dict[str, Any] | None = None) -> list[Episode]:
    """``n`` episodes of ``task`` with seeds ``first_seed .. first_seed + n - 1``."""
    kw = tuple(sorted((env_kwargs or {}).items()))
    return [Episode(task, first_seed + k, params, param_randomization, kw) for k in range(n)]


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
    #: how it was made: the protocol it was trained or tuned on (None: another distribution;
    #: "design": not tuned), and its training or tuning compute (wall_s, cpu_s, env_steps in dt steps)
    record: dict[str, Any] = field(default_factory=dict)


@dataclass
class EpisodeResult:
    contender: str
    task: str
    seed: int
    failed: bool
    termination_reason: str
    episode_return: float
    metrics: dict[str, float] = field(default_factory=dict)
    #: the flight at the dt resolution (``evaluate(..., record=True)``)
    log: FlightLog | None = None

    def row(self) -> dict[str, Any]:
        return {"contender": self.contender, "task": self.task, "seed": self.seed, "failed": self.failed,
                "termination_reason": self.termination_reason, "return": self.episode_return, **self.metrics}


def _group(episodes: Sequence[Episode]) -> list[tuple[tuple, list[int]]]:
    groups: dict[tuple, list[int]] = {}
    for k, ep in enumerate(episodes):
        key = (ep.task if isinstance(ep.task, str) else id(ep.task), ep.params, ep.param_randomization, ep.env_kwargs)
        groups.setdefault(key, []).append(k)
    return list(groups.items())


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """torch on one thread inside the block, if torch is loaded (restored after): a policy's small
    MLP gains nothing from more, its results do not depend on the machine's thread count, and on
    a loaded machine torch's thread pool costs 20x the CPU time (measured: a 128-128 policy flying
    the 60-s ellipse, 29 s of CPU on 2 threads beside two trainings, 1.3 s on 1)."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def evaluate(contender: Contender, episodes: Sequence[Episode], env_kwargs: dict[str, Any] | None = None,
             batch_size: int = 256, record: bool = False) -> list[EpisodeResult]:
    """Score ``contender`` on ``episodes`` (results in the order of ``episodes``).

    ``env_kwargs`` are shared by every contender of a comparison (``dt``, ...); the contender's
    own (``control``, ``decimation``, ``base_gains``) and then the episode's are added.  Episodes
    of the same task, vehicle and env kwargs run together in one :class:`QuadFLCVectorEnv`, each
    env seeded with its episode's seed; the policy acts deterministically; each env's first
    episode is scored.  ``record``: each result also holds the flight as a :class:`FlightLog`
    sampled every ``dt`` (the env records its substeps), whatever the decimation.  torch runs on one
    thread meanwhile (:func:`one_torch_thread`).
    """
    with one_torch_thread():
        return _evaluate(contender, episodes, env_kwargs, batch_size, record)


def _evaluate(contender: Contender, episodes: Sequence[Episode], env_kwargs: dict[str, Any] | None,
              batch_size: int, record: bool) -> list[EpisodeResult]:
    """The loop of :func:`evaluate`."""
    shared = dict(env_kwargs or {})
    results: list[EpisodeResult | None] = [None] * len(episodes)
    for _, idx in _group(episodes):
        for start in range(0, len(idx), batch_size):
            chunk = idx[start:start + batch_size]
            ep0 = episodes[chunk[0]]
            venv = QuadFLCVectorEnv(num_envs=len(chunk), scenario=resolve_task(ep0.task), params=ep0.params,
                                    param_randomization=ep0.param_randomization,
                                    **{**shared, **contender.env_kwargs, **dict(ep0.env_kwargs)})
            recorder = FlightRecorder(venv, contender.name) if record else None
            policy = contender.make_policy(venv)
            stepper = recorder if recorder is not None else venv
            obs, _ = stepper.reset(seed=[episodes[k].seed for k in chunk])
            n = len(chunk)
            done = np.zeros(n, dtype=bool)
            returns = np.zeros(n)
            state = None
            starts = np.ones(n, dtype=bool)
            while not done.all():
                action, state = policy.predict(obs, state, starts, deterministic=True)
                obs, reward, terminated, truncated, info = stepper.step(action)
                returns += np.where(done, 0.0, reward)
                ended = (terminated | truncated) & ~done
                for j in np.nonzero(ended)[0]:
                    ep = episodes[chunk[j]]
                    metrics = {key: float(info[key][j]) for key in EPISODE_METRICS}
                    reason = str(info["termination_reason"][j]) if terminated[j] else ""
                    log = replace(info["flight"][j], scenario=ep.task_name) if recorder is not None else None
                    results[chunk[j]] = EpisodeResult(contender.name, ep.task_name, ep.seed, bool(terminated[j]), reason,
                                                      float(returns[j]), metrics, log)
                done |= ended
                starts = terminated | truncated
            venv.close()
    return results  # type: ignore[return-value]


#: the metrics of the comparison table: (key, label, unit)
TABLE_METRICS = (("rmse_position", "RMSE pos", "m"), ("ise_position", "ISE pos", "m^2 s"), ("effort", "effort", "norm. s"),
                 ("max_tilt_deg", "max tilt", "deg"), ("ise_psi", "ISE yaw", "rad^2 s"))


def summarize(results: Sequence[EpisodeResult]) -> dict[str, float]:
    """Mean, standard deviation and median of each table metric, the failure rate with its 95 %
    Wilson interval, the number of failures and the episode count.  ``ise_position`` and ``rmse_position`` charge failures (see
    the module docstring); ``effort``, ``max_tilt_deg`` and ``ise_psi`` are over the time flown."""
    failures = int(sum(r.failed for r in results))
    low, high = failure_interval(failures, len(results))
    out: dict[str, float] = {"episodes": len(results), "failure_rate": failures / len(results), "failures": failures,
                             "failure_rate_low": low, "failure_rate_high": high}
    for key, _, _ in TABLE_METRICS:
        v = np.array([r.metrics[key] for r in results])
        out[f"{key}_mean"] = float(v.mean())
        out[f"{key}_std"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        out[f"{key}_median"] = float(np.median(v))
    return out


def failure_interval(failures: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95 % Wilson score interval (low, high) of a failure rate from ``failures`` of ``n``
    episodes: with 0 failures its upper end is what "no failure" can claim (about 3.8 / n)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1 or not 0 <= failures <= n:
        raise ValueError(f"failures and n must satisfy 0 <= failures <= n, n >= 1; got {failures!r} of {n!r}")
    p = failures / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (0.0 if failures == 0 else max(0.0, centre - half)), (1.0 if failures == n else min(1.0, centre + half))


def group_ratios(values: dict[str, np.ndarray], baseline: dict[str, np.ndarray]) -> dict[str, float]:
    """Per group, the mean of ``values`` over the mean of ``baseline`` (the same episodes)."""
    return {g: float(np.mean(values[g]) / np.mean(baseline[g])) for g in values}


def geometric_mean(ratios: Sequence[float]) -> float:
    """The geometric mean of positive ratios: each group counts the same, whatever its scale (the
    pooled mean is dominated by the group with the largest errors)."""
    r = np.asarray(list(ratios), dtype=np.float64)
    if not len(r) or not np.all(r > 0):
        raise ValueError(f"ratios must be a non-empty sequence of positive numbers, got {r.tolist()}")
    return float(np.exp(np.mean(np.log(r))))


def paired_change(values: np.ndarray, baseline: np.ndarray, resamples: int = 2000, seed: int = 0,
                  strata: np.ndarray | None = None) -> tuple[float, float, float]:
    """The change of the mean of ``values`` against the mean of ``baseline`` (same episodes, same
    order), as a percentage, and its 95 % paired bootstrap interval: episodes are resampled with
    replacement (within each stratum, if ``strata`` labels them) and both means taken over the
    same resample.  Returns (change, low, high) in percent."""
    values = np.asarray(values, dtype=np.float64)
    baseline = np.asarray(baseline, dtype=np.float64)
    if values.shape != baseline.shape or values.ndim != 1 or not len(values):
        raise ValueError(f"values and baseline must be 1-D arrays of one length, got shapes {values.shape} and {baseline.shape}")
    change = 100.0 * (values.mean() / baseline.mean() - 1.0)
    rng = np.random.default_rng(seed)
    groups = [np.arange(len(values))] if strata is None else [np.nonzero(strata == g)[0] for g in np.unique(strata)]
    idx = np.concatenate([g[rng.integers(0, len(g), (resamples, len(g)))] for g in groups], axis=1)
    ratios = 100.0 * (values[idx].mean(axis=1) / baseline[idx].mean(axis=1) - 1.0)
    low, high = np.percentile(ratios, [2.5, 97.5])
    return float(change), float(low), float(high)


# a flight record for figures ---------------------------------------------------------------------
def record_flight(contender: Contender, episode: Episode, env_kwargs: dict[str, Any] | None = None) -> FlightLog:
    """Fly ``episode`` once and return a :class:`FlightLog` sampled every ``dt`` (the paper-style
    figures, ``quadflc fly``): :func:`evaluate` on that one episode, recorded, so the flight is
    exactly the one the tables score, at the contender's own decimation.  ``U`` is the commanded
    U (the FLC's or PID's command, or the policy's in ``direct`` mode).  The env's episode
    metrics are in ``metrics["env_metrics"]``."""
    result = evaluate(contender, [episode], env_kwargs, record=True)[0]
    log = result.log
    log.metrics["effort"] = result.metrics["effort"]  # (the env's definition: capped per dt, over the time flown)
    decimation = int({**dict(env_kwargs or {}), **contender.env_kwargs, **dict(episode.env_kwargs)}.get("decimation", 1))
    log.metrics.update(hover_thrust=log.hover_thrust, decimation=decimation)
    return log
