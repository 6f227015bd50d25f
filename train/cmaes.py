"""Fairly tuned classical baselines: CMA-ES tunes the FLC's and the PID's gains on one objective.

Before the classical controllers are compared with PPO, each is tuned the way a controls engineer
would tune it: a black-box optimiser (CMA-ES, the ``cma`` package) minimises the same cost for
both, on the same training-distribution episodes.

**Objective** (:func:`objective`): the mean over the tuning episodes of minus the env's return
at its default reward weights (``train.protocol.OBJECTIVE``): the objective PPO's reward defines
(PPO's recipes add shaping terms to it, see ``train/hyperparams/ppo.yml``).  Its position term
charges a failed episode ``max_position_error^2`` for every second it did not fly, so a gain set
that crashes scores worse than any that flies.

**Episodes**: the protocol's training distribution (``train.protocol.TRAINING``, the one every
PPO model trains on), seeds ``TUNING_SEED`` = 3000000 .. 3000000 + episodes - 1: a range no other
episode set uses (PPO's training envs start at 0, its held-out evaluation at 500000, the
comparison's in-distribution test set at 1000000, the validation set at 5000000).  Every
controller acts every ``dt`` (decimation 1), as in the comparison.  After the search the start and
the tuned set are also scored on 200 validation episodes of the same distribution (seeds
5000000..; never seen by the search, and apart from every table's) and flown on the four paper
scenarios; both are recorded in the gain set's provenance, with the distribution whole
(``training_distribution``) and the search's wall and CPU time.

**Search spaces** (:data:`SPACES`), each a vector of log multipliers on a designed controller
(zero: the design itself), bounded to a decade either way (``LOG_BOUND``):

* ``flc``: the six output gains GU of the paper's FLC, flown as a ``gains``-mode env with the
  zero action and the candidate as ``base_gains`` (the comparison's "flc-tuned" contender);
* ``flc-inputs``: the same plus the twelve input gains Ge, Gde;
* ``pid``: the PID's Kp, Ki and Kd on each of its four loop groups (altitude; attitude, roll and
  pitch together; yaw; position, x and y together), as multipliers of the pole placement of
  :mod:`baselines.pid`, flown by :class:`baselines.policies.PIDPolicy` in a ``direct``-mode env.
  Twelve numbers rather than the four bandwidths: a bandwidth fixes each loop's shape (a triple
  pole, so its damping and how much integral action it has), and these multipliers can reshape
  each loop while including every bandwidth change (a bandwidth times c is Kp c^2, Ki c^3, Kd c).
  The x/y and roll/pitch loops share their multipliers because the task and the vehicle are
  symmetric in them, which keeps the search small enough for the budget;
* ``pid-bandwidths``: the four bandwidths only.

**Runs** are seeded (the CMA-ES seed and the episode seeds) and resumable without pickle: a run
folder holds ``config.json`` and ``generations.jsonl``, one line per finished generation (its
candidates and their fitness).  ``--resume`` replays the log into a new CMAEvolutionStrategy with
the same seed (ask, check the candidates are the logged ones, tell the logged fitness) and
continues; an interrupted run loses at most the generation in progress.  The ES draws its normal
samples from its own ``numpy.random.Generator``, so nothing else in the process shifts them.

The shipped sets (``baselines/gain_sets/cmaes.json``, ``baselines/gain_sets/pid/cmaes.json``)
are regenerated, with the default budget, by::

    python -m train.cmaes flc --out baselines/gain_sets/cmaes.json
    python -m train.cmaes pid --out baselines/gain_sets/pid/cmaes.json

(or ``quadflc tune flc|pid``).  Each run also writes ``gain_set.json`` into its run folder.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from baselines.fuzzy import GAIN_SET_DIR, FLCGains
from baselines.pid import PID_GAIN_SET_DIR, PIDBandwidths, PIDGains
from baselines.policies import PIDPolicy
from quad_env._files import atomic_write_text
from quad_env.cascade import LOOPS, PAPER_FLC_GAINS
from train.evaluate import Contender, Episode, EpisodeResult, evaluate, paper_episodes
from train.models import package_version, quadflc_version
from train.ppo import ZeroPolicy
from train.protocol import OBJECTIVE, TRAINING

TUNING_SEED = 3_000_000
#: the validation set's first seed (train/select.py): where the tuned sets are checked
HELDOUT_SEED = 5_000_000
HELDOUT_EPISODES = 200
#: every log multiplier lies in [-LOG_BOUND, LOG_BOUND]: a decade either way of the design
LOG_BOUND = math.log(10.0)
LOG_NAME = "generations.jsonl"
CONFIG_NAME = "config.json"
RESULT_NAME = "gain_set.json"
OBJECTIVE_DEFINITION = f"mean over the episodes of {OBJECTIVE}"


def episode_cost(result: EpisodeResult) -> float:
    """One episode's cost: minus its return in an env at the default reward weights (the
    failure-charged position ISE in m^2 s, plus the weighted yaw ISE, effort and action change)."""
    return -result.episode_return


def objective(results: Sequence[EpisodeResult]) -> float:
    """The tuning objective: the mean :func:`episode_cost` over ``results`` (lower is better)."""
    if not results:
        raise ValueError("results must hold at least one episode, got none")
    return float(np.mean([episode_cost(r) for r in results]))


# --- what is tuned ---------------------------------------------------------------------------------
class FLCSpace:
    """Log multipliers of the paper FLC's output gains GU (LOOPS order), and with ``inputs`` also
    of its input gains Ge and Gde (then GU, Ge, Gde, six each)."""

    controller = "flc"

    def __init__(self, inputs: bool = False) -> None:
        self.inputs = inputs
        self.columns = (2, 0, 1) if inputs else (2,)
        self.parameters = tuple(f"{('Ge', 'Gde', 'GU')[c]}_{loop}" for c in self.columns for loop in LOOPS)

    def decode(self, x: np.ndarray, name: str) -> FLCGains:
        arr = np.array(PAPER_FLC_GAINS)
        for k, c in enumerate(self.columns):
            arr[:, c] *= np.exp(np.asarray(x[6 * k:6 * k + 6], dtype=np.float64))
        return FLCGains.from_array(arr, name)

    def contender(self, gains: FLCGains) -> Contender:
        return Contender(f"flc[{gains.name}]", {"control": "gains", "decimation": 1, "base_gains": gains.as_array()},
                         lambda env: ZeroPolicy(), "FLC, a gains-mode env with the zero action")

    def write(self, gains: FLCGains, path: Path, **meta) -> None:
        gains.to_json(path, **meta)


#: the PID's loop groups: the loops (LOOPS rows) that share one Kp, Ki, Kd multiplier each
PID_GROUPS = {"altitude": ("z",), "attitude": ("roll", "pitch"), "yaw": ("yaw",), "position": ("x", "y")}


class PIDSpace:
    """Log multipliers of the pole-placement PID: ``"gains"``, Kp, Ki, Kd of each loop group of
    ``PID_GROUPS`` (twelve numbers); ``"bandwidths"``, the four bandwidths of PIDBandwidths."""

    controller = "pid"

    def __init__(self, kind: str = "gains") -> None:
        if kind not in ("gains", "bandwidths"):
            raise ValueError(f"kind must be 'gains' or 'bandwidths', got {kind!r}")
        self.kind = kind
        if kind == "gains":
            self.parameters = tuple(f"{col}_{group}" for group in PID_GROUPS for col in ("Kp", "Ki", "Kd"))
        else:
            self.parameters = tuple(f.name for f in fields(PIDBandwidths))

    def decode(self, x: np.ndarray, name: str) -> PIDGains:
        m = np.exp(np.asarray(x, dtype=np.float64))
        if self.kind == "bandwidths":
            bw = PIDBandwidths()
            return PIDGains(PIDBandwidths(**{p: getattr(bw, p) * float(v) for p, v in zip(self.parameters, m)}), name=name)
        mult = np.ones((6, 3))
        for k, loops in enumerate(PID_GROUPS.values()):
            for loop in loops:
                mult[LOOPS.index(loop)] = m[3 * k:3 * k + 3]
        return PIDGains(multipliers=tuple(map(tuple, mult)), name=name)

    def contender(self, gains: PIDGains) -> Contender:
        return Contender(f"pid[{gains.name}]", {"control": "direct", "decimation": 1}, lambda env: PIDPolicy(env, gains),
                         "cascade PID, a direct-mode env")

    def write(self, gains: PIDGains, path: Path, **meta) -> None:
        gains.to_json(path, **meta)


SPACES: dict[str, FLCSpace | PIDSpace] = {
    "flc": FLCSpace(),
    "flc-inputs": FLCSpace(inputs=True),
    "pid": PIDSpace("gains"),
    "pid-bandwidths": PIDSpace("bandwidths"),
}


# --- the run ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Budget:
    """How much a run evaluates."""

    episodes: int = 256
    """Tuning episodes per evaluation of a candidate (the same episodes for every candidate).  Fewer
    overfit more: tuned on 64, the FLC's output gains crash in 3 of the 200 held-out episodes and on
    paper-step; tuned on 256, in none of those, but in 2 of 400 other unseen episodes (seeds
    3500000..) where the paper gains crash in none.  Crashes of a tuned set are rare (under 1 %)
    and each costs the mean a lot, so a few hundred episodes see few of them."""
    popsize: int = 12
    """Candidates per CMA-ES generation."""
    generations: int = 40
    """Generations at most (CMA-ES may stop earlier on its own criteria)."""

    def __post_init__(self) -> None:
        for name, low in (("episodes", 1), ("popsize", 2), ("generations", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"Budget {name} must be an integer >= {low}, got {v!r}")


#: ``ppo``: the env steps of the shipped PPO gains model's training (6M env steps at decimation 25:
#: 150M dt steps; 256 episodes x 12 candidates x 49 generations x 1000 dt steps = 150.5M)
BUDGETS = {"tiny": Budget(episodes=4, popsize=4, generations=3), "small": Budget(episodes=16, popsize=8, generations=10),
           "default": Budget(), "ppo": Budget(episodes=256, popsize=12, generations=49)}


@dataclass(frozen=True)
class TuneConfig:
    """One CMA-ES run."""

    space: str = "flc"
    """What is tuned: a key of ``SPACES``."""
    budget: Budget = field(default_factory=Budget)
    seed: int = 0
    """Seed of CMA-ES's sampling."""
    sigma0: float = 0.5
    """Initial step size, in log-multiplier units (0.5: about x1.65)."""
    first_seed: int = TUNING_SEED
    """First seed of the tuning episodes."""
    dt: float = 0.01
    """Plant step (s); every controller acts every dt."""

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ValueError(f"space must be one of {sorted(SPACES)}, got {self.space!r}")
        if not isinstance(self.budget, Budget):
            raise TypeError(f"budget must be a Budget, got {type(self.budget).__name__}")
        if not (math.isfinite(self.sigma0) and 0 < self.sigma0 <= LOG_BOUND):
            raise ValueError(f"sigma0 must be in (0, {LOG_BOUND:.3f}] (log-multiplier units), got {self.sigma0!r}")
        for name in ("seed", "first_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TuneConfig:
        return cls(**{**data, "budget": Budget(**data["budget"])})

    def episodes(self) -> list[Episode]:
        return TRAINING.episodes(self.budget.episodes, self.first_seed)


def default_run_dir(config: TuneConfig) -> Path:
    return Path("runs") / f"cmaes-{config.space}-s{config.seed}"


def new_strategy(config: TuneConfig):
    """A CMAEvolutionStrategy at the design (all log multipliers 0), seeded by ``config.seed``."""
    import cma

    rng = np.random.default_rng(config.seed)
    dim = len(SPACES[config.space].parameters)
    opts = {"popsize": config.budget.popsize, "bounds": [-LOG_BOUND, LOG_BOUND], "verbose": -9,
            "randn": lambda *shape: rng.standard_normal(shape)}
    return cma.CMAEvolutionStrategy(np.zeros(dim), config.sigma0, opts)


def score(space: FLCSpace | PIDSpace, x: np.ndarray, episodes: Sequence[Episode], env_kwargs: dict[str, Any],
          name: str = "candidate") -> tuple[float, float]:
    """(objective, failure rate) of the candidate ``x`` of ``space`` on ``episodes``."""
    results = evaluate(space.contender(space.decode(x, name)), episodes, env_kwargs)
    return objective(results), float(np.mean([r.failed for r in results]))


def read_log(path: Path) -> list[dict[str, Any]]:
    """The finished generations of a run's log, in order.  A last line cut off while it was being
    written (the generation in progress) is dropped; any other unreadable line raises."""
    if not path.is_file():
        return []
    lines = path.read_text().splitlines()
    records = []
    for k, line in enumerate(lines):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                break
            raise ValueError(f"{path}: line {k + 1} is not a JSON generation record") from None
        if rec.get("generation") != len(records):
            raise ValueError(f"{path}: line {k + 1} holds generation {rec.get('generation')!r}, expected {len(records)}")
        records.append(rec)
    return records


def _append_line(path: Path, record: dict[str, Any]) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def replay(es, records: Sequence[dict[str, Any]]) -> None:
    """Put ``es`` (fresh, same seed) in the state after ``records``: ask, check, tell the logged fitness."""
    for rec in records:
        candidates = es.ask()
        logged = np.array(rec["candidates"], dtype=np.float64)
        if not np.array_equal(np.array(candidates), logged):
            raise ValueError(f"generation {rec['generation']}: CMA-ES asked other candidates than the log holds "
                             "(another seed, budget or cma version?); the run cannot be resumed")
        es.tell(candidates, rec["fitness"])


@dataclass
class TuneResult:
    """A finished run: the best candidate, its gain set and the provenance written beside it."""

    gains: FLCGains | PIDGains
    x: np.ndarray
    fitness: float
    provenance: dict[str, Any]
    records: list[dict[str, Any]]


def run(config: TuneConfig, run_dir: Path | None = None, *, resume: bool = False, out: Path | None = None,
        name: str = "cmaes", command: str | None = None, heldout_episodes: int = HELDOUT_EPISODES,
        on_generation: Callable[[dict[str, Any]], None] | None = None) -> TuneResult:
    """Run (or with ``resume`` continue) the CMA-ES search of ``config`` in ``run_dir`` (default
    ``runs/cmaes-<space>-s<seed>``); write the best set to ``run_dir/gain_set.json`` and to ``out``.

    A new run refuses a folder that already holds a log; ``resume`` needs the folder's config to
    equal ``config``.  ``heldout_episodes`` of the comparison's random set check the result (0: none).
    ``on_generation(record)`` is called after each generation is logged (and for each replayed one)."""
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir(config)
    space = SPACES[config.space]
    other_dir = PID_GAIN_SET_DIR if space.controller == "flc" else GAIN_SET_DIR
    if out is not None and Path(out).resolve().parent == other_dir.resolve():
        raise ValueError(f"out {out} is in the folder of the other controller's gain sets; a {space.controller.upper()} set goes in "
                         f"baselines/gain_sets/{'pid/' if space.controller == 'pid' else ''}")
    log_path, config_path = run_dir / LOG_NAME, run_dir / CONFIG_NAME
    command = command or "python -m train.cmaes " + config.space
    if resume:
        if not config_path.is_file():
            raise ValueError(f"run_dir {run_dir} holds no {CONFIG_NAME}: nothing to resume")
        saved = TuneConfig.from_dict(json.loads(config_path.read_text())["config"])
        if saved != config:
            diff = {k: (v, getattr(config, k)) for k, v in vars(saved).items() if getattr(config, k) != v}
            raise ValueError(f"run_dir {run_dir} was started with another config; (saved, given): {diff}")
        records = read_log(log_path)
        command = json.loads(config_path.read_text()).get("command", command)
    else:
        if log_path.exists():
            raise ValueError(f"run_dir {run_dir} already holds a run ({LOG_NAME}); resume it or choose another run_dir")
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(config_path, json.dumps({"config": config.to_dict(), "command": command, "quadflc_version": quadflc_version(),
                                                   "cma_version": package_version("cma")}, indent=2) + "\n")
        records = []
    if len(records) < config.budget.generations:
        # rewrite the log as replayed, so a line cut off in an interrupted write does not stay in it
        atomic_write_text(log_path, "".join(json.dumps(r) + "\n" for r in records))
    es = new_strategy(config)
    replay(es, records)
    for rec in records if on_generation is not None else ():
        on_generation(rec)
    episodes = config.episodes()
    env_kwargs = {"dt": config.dt}
    while len(records) < config.budget.generations and not es.stop():
        t0, c0 = time.perf_counter(), time.process_time()
        candidates = es.ask()
        scores = [score(space, x, episodes, env_kwargs) for x in candidates]
        fitness = [s[0] for s in scores]
        es.tell(candidates, fitness)
        rec = {"generation": len(records), "candidates": [np.asarray(x).tolist() for x in candidates], "fitness": fitness,
               "failure_rate": [s[1] for s in scores], "sigma": float(es.sigma), "wall_s": round(time.perf_counter() - t0, 3),
               "cpu_s": round(time.process_time() - c0, 3)}
        _append_line(log_path, rec)
        records.append(rec)
        if on_generation is not None:
            on_generation(rec)
    return finish(config, space, records, run_dir, out, name, command, heldout_episodes)


def best_of(records: Sequence[dict[str, Any]]) -> tuple[np.ndarray, float, int]:
    """The best candidate of the log, its fitness and its generation (the first of equals)."""
    best = min(((f, g, k) for g, rec in enumerate(records) for k, f in enumerate(rec["fitness"])), key=lambda t: (t[0], t[1], t[2]))
    f, g, k = best
    return np.array(records[g]["candidates"][k], dtype=np.float64), float(f), g


def finish(config: TuneConfig, space: FLCSpace | PIDSpace, records: list[dict[str, Any]], run_dir: Path, out: Path | None,
           name: str, command: str, heldout_episodes: int) -> TuneResult:
    """Score the start and the best candidate (tuning and held-out episodes, paper scenarios) and
    write the gain set with its provenance."""
    t0, c0 = time.perf_counter(), time.process_time()
    x, fitness, generation = best_of(records)
    gains = space.decode(x, name)
    start = np.zeros(len(space.parameters))
    env_kwargs = {"dt": config.dt}
    tuning = {label: score(space, v, config.episodes(), env_kwargs, label) for label, v in (("start", start), ("tuned", x))}
    heldout: dict[str, Any] = {}
    if heldout_episodes:
        eps = TRAINING.episodes(heldout_episodes, HELDOUT_SEED)
        for label, v in (("start", start), ("tuned", x)):
            obj, fail = score(space, v, eps, env_kwargs, label)
            heldout[label] = {"objective": obj, "failure_rate": fail}
        heldout = {"set": "validation (the training distribution)", "n": heldout_episodes, "first_seed": HELDOUT_SEED, **heldout}
    paper = {r.task: {"failed": r.failed, "rmse_position": r.metrics["rmse_position"], "cost": episode_cost(r)}
             for r in evaluate(space.contender(gains), paper_episodes(), env_kwargs)}
    search_wall = sum(r["wall_s"] for r in records)
    search_cpu = sum(r.get("cpu_s", 0.0) for r in records)
    steps_per_episode = round(TRAINING.task.duration / config.dt)  # (dt steps, failed episodes counted whole)
    provenance = {
        "description": f"{space.controller.upper()} gains tuned by CMA-ES ({config.space} space: log multipliers of "
                       f"{'the paper gains' if space.controller == 'flc' else 'the pole placement'}) on the objective "
                       "below (train/cmaes.py)",
        "command": command,
        "space": config.space,
        "parameters": list(space.parameters),
        "search_log_multipliers": dict(zip(space.parameters, np.round(x, 6).tolist())),
        "search_multipliers": dict(zip(space.parameters, np.round(np.exp(x), 4).tolist())),
        "log_bound": LOG_BOUND,
        "seed": config.seed,
        "sigma0": config.sigma0,
        "budget": asdict(config.budget),
        "generations_run": len(records),
        "evaluations": sum(len(r["fitness"]) for r in records),
        "best_generation": generation,
        "training_distribution": TRAINING.to_dict(),
        "tuning_episodes": {"n": config.budget.episodes, "first_seed": config.first_seed},
        "env_steps": sum(len(r["fitness"]) for r in records) * config.budget.episodes * steps_per_episode,
        "env_kwargs": {"dt": config.dt, "decimation": 1},
        "objective": {"definition": OBJECTIVE_DEFINITION,
                      "start": tuning["start"][0], "tuned": tuning["tuned"][0]},
        "tuning_failure_rate": {"start": tuning["start"][1], "tuned": tuning["tuned"][1]},
        "heldout": heldout,
        "paper_scenarios": paper,
        "wall_time_s": {"search": round(search_wall, 1), "total": round(search_wall + time.perf_counter() - t0, 1)},
        "cpu_time_s": {"search": round(search_cpu, 1), "total": round(search_cpu + time.process_time() - c0, 1)},
        "quadflc_version": quadflc_version(),
        "cma_version": package_version("cma"),
    }
    for path in [run_dir / RESULT_NAME] + ([Path(out)] if out is not None else []):
        path.parent.mkdir(parents=True, exist_ok=True)
        space.write(gains, path, **provenance)
    return TuneResult(gains, x, fitness, provenance, records)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("space", choices=sorted(SPACES), help="what is tuned")
    p.add_argument("--budget", choices=sorted(BUDGETS), default="default", help="episodes, popsize, generations (default: default)")
    p.add_argument("--episodes", type=int, default=None, help="tuning episodes per evaluation (overrides --budget)")
    p.add_argument("--popsize", type=int, default=None, help="candidates per generation (overrides --budget)")
    p.add_argument("--generations", type=int, default=None, help="generations (overrides --budget)")
    p.add_argument("--seed", type=int, default=0, help="CMA-ES seed (default 0)")
    p.add_argument("--run-dir", type=Path, default=None, help="run folder (default runs/cmaes-SPACE-sSEED)")
    p.add_argument("--resume", action="store_true", help="continue the run in the run folder")
    p.add_argument("--out", type=Path, default=None, help="also write the gain set here (e.g. baselines/gain_sets/cmaes.json)")
    p.add_argument("--name", default="cmaes", help="the gain set's name (default cmaes)")
    return p


def config_from(space: str, budget: str = "default", episodes: int | None = None, popsize: int | None = None,
                generations: int | None = None, seed: int = 0) -> TuneConfig:
    """The TuneConfig of a named budget with optional overrides (what the command line gives)."""
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {sorted(BUDGETS)}, got {budget!r}")
    b = BUDGETS[budget]
    b = Budget(episodes=episodes or b.episodes, popsize=popsize or b.popsize, generations=generations or b.generations)
    return TuneConfig(space=space, budget=b, seed=seed)


def summary_line(result: TuneResult) -> str:
    p = result.provenance
    held = p["heldout"]
    text = (f"{p['space']}: objective {p['objective']['start']:.4f} -> {p['objective']['tuned']:.4f} on the tuning episodes "
            f"(failure rate {p['tuning_failure_rate']['start']:.3f} -> {p['tuning_failure_rate']['tuned']:.3f})")
    if held:
        text += (f"; held-out {held['start']['objective']:.4f} -> {held['tuned']['objective']:.4f} "
                 f"(failure rate {held['start']['failure_rate']:.3f} -> {held['tuned']['failure_rate']:.3f})")
    return text + f"; {p['generations_run']} generations, {p['wall_time_s']['total']:.0f} s"


def main(argv: list[str] | None = None) -> None:
    import sys

    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(argv)
    config = config_from(args.space, args.budget, args.episodes, args.popsize, args.generations, args.seed)
    result = run(config, args.run_dir, resume=args.resume, out=args.out, name=args.name,
                 command="python -m train.cmaes " + shlex.join(argv))
    print(summary_line(result))


if __name__ == "__main__":
    main()
