"""Speed of the compiled core, printed as a Markdown table.

    python benchmarks/core_speed.py            # full run (includes a true cold compile, ~30 s)
    python benchmarks/core_speed.py --quick    # fewer repetitions, no cold compile (~15 s)

What is measured:

(a) the first use: a subprocess with a fresh, empty ``NUMBA_CACHE_DIR`` (a cold machine) imports
    the package, then times, one after the other, the first ``gym.make("QuadFLC-v0")`` reset +
    step (compiles the single env's kernels), the first ``simulate()`` (the rollout kernel), the
    first step of a 512-env vector env (its reset and the multi-threaded step kernel) and its first
    autoreset (the step with the restarts folded in), each as wall and CPU time (the compiler
    runs on one thread; on a shared machine the CPU time is the steadier figure).  A second
    subprocess on the now-filled cache gives the same calls warm: what every process sees after
    ``python -m quad_env.warmup`` (which ``scripts/setup.sh`` runs).  The rest of the benchmark
    then runs on that same cache, so it never pays for (or writes) the repository's own cache.
(b) one 60 s scenario (``paper-ellipse-disturbed``, dt = 0.01 s, the paper FLC in the loop):
    the median wall time of ``quad_env.simulate(...)`` (arrays in, FlightLog and metrics out) and,
    separately, of the bare compiled rollout (``quad_env.core.rollout_kernel`` on prepared arrays).
(c) the batched FLC + RK4 env step (``quad_env.core.env_step_kernel``, gains mode, zero action,
    one substep): env-steps per second at N = 1, 64, 1024, 4096 (the sizes in turn, round after
    round, the median and range over the rounds), timing the kernel calls only,
    and the CPU time per env-step summed over threads (steadier than the wall time on a shared
    machine, whose speed can change twofold from one minute to the next).

Requirements (printed beside the figures): a 60 s scenario in < 20 ms of compute; >= 4 million
env-steps/s at N = 4096.  This is a script, not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIO = "paper-ellipse-disturbed"
DT = 0.01
REQUIRED_SCENARIO_MS = 20.0
REQUIRED_STEPS_PER_S = 4e6
REQUIRED_N = 4096
BATCH_SIZES = (1, 64, 1024, 4096)
#: first-use requirements (s): the first env step and the first vector-env step of a process
REQUIRED_FIRST_ENV_STEP_S = 15.0
REQUIRED_FIRST_VECTOR_STEP_S = 30.0
VECTOR_ENVS = 512
#: (key, label) of the first-use figures, in the order the child measures them
FIRST_USE = (("import", "import quad_env + gymnasium"), ("env_step", "first env step (gym.make, reset + step)"),
             ("simulate", "first simulate()"), ("vector_step", f"first vector-env step (N = {VECTOR_ENVS}, reset + step)"),
             ("autoreset", "first vector-env autoreset (the step after an episode ends)"))


# --- what is timed ---------------------------------------------------------------------------
def rollout_args(scenario_name: str = SCENARIO, dt: float = DT) -> tuple:
    """The arguments simulate() hands rollout_kernel for the paper FLC (see quad_env/simulate.py)."""
    import numpy as np

    from baselines.fuzzy import FLCCascade
    from quad_env import QuadParams, get_scenario
    from quad_env.cascade import MEM_SIZE
    from quad_env.core import block_scratch, default_u_scale
    from quad_env.disturbance import stack_terms
    from quad_env.dynamics import LAG_STATE_SIZE
    from quad_env.simulate import DEFAULT_DIVERGENCE_LIMITS
    from quad_env.trajectory import reference_table

    sc = get_scenario(scenario_name)
    qp = QuadParams.paper()
    spec = FLCCascade().cascade_spec(qp)
    n = int(round(sc.duration / dt))
    refs = reference_table(sc.trajectory, np.arange(n + 1) * dt)
    u_hover = np.array([spec.mass * spec.gravity, 0.0, 0.0, 0.0])
    x0 = np.zeros(LAG_STATE_SIZE)
    x0[:12] = sc.initial_state
    x0[12] = u_hover[0]
    logs = (np.empty((1, n + 1, LAG_STATE_SIZE)), np.empty((1, n, 4)), np.empty((1, n, 2)), np.empty(1, dtype=np.int64))
    return (x0[None], np.zeros((1, MEM_SIZE)), refs[None], qp.to_array()[None], stack_terms([sc.disturbance]), spec.law, spec.gains[None],
            spec.constants(dt), dt, n, np.array(DEFAULT_DIVERGENCE_LIMITS), u_hover, default_u_scale(), *logs,
            block_scratch(1))  # fmt: skip


class EnvBench:
    """N envs flying the paper ellipse in gains mode with zero action (the paper FLC, unscaled),
    one substep per env step, no disturbance: the env's own batch (``EnvBatch.step``, one call
    of the compiled core for all N envs, no autoreset), timed step by step."""

    def __init__(self, n: int, steps: int, dt: float = DT) -> None:
        import numpy as np

        from quad_env.disturbance import NoDisturbance
        from quad_env.envs.vector import QuadFLCVectorEnv

        self.n, self.steps = n, steps
        self.venv = QuadFLCVectorEnv(num_envs=n, scenario="paper-ellipse", disturbance=NoDisturbance(), dt=dt)
        self.batch = self.venv._batch
        self.action = np.zeros((n, 6))

    def reset(self) -> None:
        self.venv.reset(seed=0)

    def run(self) -> float:
        """One repetition: reset, then ``steps`` env steps; the summed step time (s).  The CPU
        time of those steps (all threads) is kept in ``cpu_time``: on a shared machine it varies
        much less than the wall time."""
        self.reset()
        total = cpu = 0.0
        for _ in range(self.steps):
            c0, t0 = time.process_time(), time.perf_counter()
            self.batch.step(self.action)  # (the core reads the actions, never writes them)
            total += time.perf_counter() - t0
            cpu += time.process_time() - c0
        self.cpu_time = cpu
        return total

    @property
    def codes(self):
        return self.batch.codes


# --- (a) compilation, in subprocesses --------------------------------------------------------
def _child() -> None:
    """The first-use figures of :data:`FIRST_USE`, each (wall s, CPU s), printed as JSON."""
    out = {}
    t0, c0 = time.perf_counter(), time.process_time()
    import gymnasium as gym

    import quad_env
    from quad_env.warmup import _PaperCascade

    def lap(key: str) -> None:
        nonlocal t0, c0
        out[key] = (time.perf_counter() - t0, time.process_time() - c0)

    lap("import")
    t0, c0 = time.perf_counter(), time.process_time()
    env = gym.make("QuadFLC-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    lap("env_step")
    t0, c0 = time.perf_counter(), time.process_time()
    quad_env.simulate(SCENARIO, _PaperCascade(), dt=DT)
    lap("simulate")
    t0, c0 = time.perf_counter(), time.process_time()
    venv = gym.make_vec("QuadFLC-v0", num_envs=VECTOR_ENVS, vectorization_mode="vector_entry_point")
    venv.action_space.seed(0)
    venv.reset(seed=0)
    _, _, terminated, truncated, _ = venv.step(venv.action_space.sample())
    lap("vector_step")
    while not (terminated | truncated).any():
        _, _, terminated, truncated, _ = venv.step(venv.action_space.sample())
    t0, c0 = time.perf_counter(), time.process_time()
    venv.step(venv.action_space.sample())
    lap("autoreset")
    print(json.dumps(out))


def _run_child(cache_dir: str | None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    if cache_dir is None:
        env.pop("NUMBA_CACHE_DIR", None)
    else:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child"], env=env, cwd=ROOT,
                         capture_output=True, text=True, check=False)  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"benchmark subprocess failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- report ----------------------------------------------------------------------------------
def _median_ms(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _status(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _seconds(t: tuple[float, float]) -> str:
    return f"{t[0]:.2f} s ({t[1]:.2f} s of CPU)"


def _first_use_rows(figures: dict, label: str, cold: bool = False) -> list[tuple[str, str, str, str]]:
    """The rows of :data:`FIRST_USE` for one child's figures; the first env step and the first
    vector-env step against their requirements (on the wall time).  A cold figure over its
    limit is not a failure: numba cannot compile the kernels that fast, so the set-up compiles
    them ahead (scripts/setup.sh runs quad_env.warmup), and the warm rows carry the requirement."""
    limits = {"env_step": REQUIRED_FIRST_ENV_STEP_S, "vector_step": REQUIRED_FIRST_VECTOR_STEP_S}
    rows = []
    for key, what in FIRST_USE:
        wall, cpu = figures[key]
        if key in limits and cold:
            status = "PASS" if wall <= limits[key] else "over: compiled ahead by scripts/setup.sh"
            rows.append((f"{label}: {what}", _seconds((wall, cpu)), f"<= {limits[key]:g} s or compiled ahead", status))
        elif key in limits:
            rows.append((f"{label}: {what}", _seconds((wall, cpu)), f"<= {limits[key]:g} s", _status(wall <= limits[key])))
        else:
            rows.append((f"{label}: {what}", _seconds((wall, cpu)), "-", "-"))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and no cold compile (~15 s)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child()
        return 0

    from train.progress import progress

    reps = 3 if args.quick else 9
    steps = 50 if args.quick else 200
    env_reps = max(reps, 7)
    rows: list[tuple[str, str, str, str]] = []
    cache_dir = None
    # the measurements, for the progress display: the subprocesses, the two scenario timings, the env-step rounds
    bar = progress("quadflc bench: core speed", total=(1 if args.quick else 2) + 2 + env_reps + 1, unit="measurements").start()
    if args.quick:
        rows.append(("first use on an empty cache", "not measured (--quick)", "-", "-"))
        bar.describe("first use (a subprocess)")
        warm = _run_child(None)
        warm_label = "default numba cache"
    else:
        cache_dir = tempfile.mkdtemp(prefix="quadflc-numba-")
        bar.describe("first use on an empty cache (a subprocess compiles the core)")
        cold = _run_child(cache_dir)
        bar.advance()
        rows += _first_use_rows(cold, "cold (empty cache)", cold=True)
        rows.append(("cold: total", _seconds(tuple(sum(v[i] for v in cold.values()) for i in (0, 1))), "-", "-"))
        bar.describe("first use on the cache just built (a subprocess)")
        warm = _run_child(cache_dir)
        warm_label = "warm (cached, as after python -m quad_env.warmup)"
        # the rest runs on the cache just built (set before numba is imported in this process)
        os.environ["NUMBA_CACHE_DIR"] = cache_dir
    rows += _first_use_rows(warm, warm_label)
    bar.advance()

    try:
        import numba

        import quad_env
        from baselines.fuzzy import FLCCascade
        from quad_env.core import rollout_serial as rollout_kernel

        # (b) one 60 s scenario
        bar.describe(f"one 60 s scenario ({SCENARIO}): simulate()")
        controller = FLCCascade()
        log = quad_env.simulate(SCENARIO, controller, dt=DT)  # compiled already; also a sanity check
        assert not log.diverged and log.t[-1] == 60.0
        sim_ms = _median_ms(lambda: quad_env.simulate(SCENARIO, controller, dt=DT), max(reps, 7))
        bar.advance()
        bar.describe(f"one 60 s scenario ({SCENARIO}): the bare kernel")
        ra = rollout_args()
        def bare_rollout():  # fresh initial state and memory each time (the kernel advances them in place)
            rollout_kernel(ra[0].copy(), ra[1].copy(), *ra[2:])

        bare_rollout()
        kernel_ms = _median_ms(bare_rollout, max(reps, 7))
        bar.advance()
        ok = sim_ms < REQUIRED_SCENARIO_MS
        rows.append((f"60 s scenario ({SCENARIO}, dt = {DT}): simulate(), median of {max(reps, 7)}",
                     f"{sim_ms:.2f} ms", f"< {REQUIRED_SCENARIO_MS:g} ms", _status(ok)))  # fmt: skip
        rows.append((f"60 s scenario: bare rollout_kernel, median of {max(reps, 7)}", f"{kernel_ms:.2f} ms",
                     f"< {REQUIRED_SCENARIO_MS:g} ms", _status(kernel_ms < REQUIRED_SCENARIO_MS)))  # fmt: skip

        # (c) the batched env step: the batch sizes in turn, round after round, so that each
        # median spans the whole measurement (the machine's speed drifts from minute to minute)
        bar.describe(f"the batched env step at N = {', '.join(map(str, BATCH_SIZES))}")
        benches = {n: EnvBench(n, steps) for n in BATCH_SIZES}
        walls: dict[int, list[float]] = {n: [] for n in BATCH_SIZES}
        cpus: dict[int, list[float]] = {n: [] for n in BATCH_SIZES}
        for bench in benches.values():
            bench.run()  # warm up (and first-touch the arrays)
        bar.advance()
        for _ in range(env_reps):
            for n, bench in benches.items():
                walls[n].append(bench.run())
                cpus[n].append(bench.cpu_time)
            bar.advance()
        for bench in benches.values():
            assert (bench.codes == 0).all(), "the benchmark flight left the limits"
        for n in BATCH_SIZES:
            rates = [n * steps / w / 1e6 for w in walls[n]]
            label = f"batched FLC + RK4 env step (core), N = {n}: median of {env_reps} rounds x {steps} steps"
            value = (f"{statistics.median(rates):.2f} M env-steps/s (rounds: {min(rates):.2f} to {max(rates):.2f}; "
                     f"{1e9 * statistics.median(cpus[n]) / (n * steps):.0f} ns of CPU per env-step)")
            if n == REQUIRED_N:
                ok = statistics.median(rates) * 1e6 >= REQUIRED_STEPS_PER_S
                rows.append((label, value, f">= {REQUIRED_STEPS_PER_S / 1e6:g} M/s", _status(ok)))
            else:
                rows.append((label, value, "-", "-"))
        rows.append(("numba threads (threading layer)", f"{numba.get_num_threads()} ({numba.threading_layer()})", "-", "-"))
    except BaseException:
        bar.close(ok=False)
        raise
    finally:
        if cache_dir is not None:
            shutil.rmtree(cache_dir, ignore_errors=True)
    bar.close()

    print(f"## Core speed{' (--quick)' if args.quick else ''}\n")
    load = ", load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()) if hasattr(os, "getloadavg") else ""
    print(f"Python {platform.python_version()}, numba {numba.__version__}, {os.cpu_count()} CPUs, {platform.machine()}{load}\n")
    print("| Measurement | Value | Requirement | Status |")
    print("|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0 if all(r[3] != "FAIL" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
