"""Speed of the compiled core, printed as a Markdown table.

    python benchmarks/core_speed.py            # full run (includes a true cold compile, ~30 s)
    python benchmarks/core_speed.py --quick    # fewer repetitions, no cold compile (~15 s)

What is measured:

(a) compilation: a subprocess with a fresh, empty ``NUMBA_CACHE_DIR`` imports the package, flies
    one scenario (compiles the rollout kernel) and takes one env step (compiles the env kernel):
    a true cold compile.  A second subprocess on the now-populated cache gives the warm
    import + first-call time.  The rest of the benchmark then runs on that same cache, so it
    never pays for (or writes) the repository's own ``__pycache__``.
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
    """Import, first simulate(), first env step: each timed, printed as JSON."""
    t0 = time.perf_counter()
    import quad_env
    from baselines.fuzzy import FLCCascade

    t1 = time.perf_counter()
    quad_env.simulate(SCENARIO, FLCCascade(), dt=DT)
    t2 = time.perf_counter()
    EnvBench(4, 1).run()
    t3 = time.perf_counter()
    print(json.dumps({"import": t1 - t0, "simulate": t2 - t1, "env_step": t3 - t2}))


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and no cold compile (~15 s)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child()
        return 0

    reps = 3 if args.quick else 9
    steps = 50 if args.quick else 200
    rows: list[tuple[str, str, str, str]] = []
    cache_dir = None
    if args.quick:
        rows.append(("cold compile (fresh NUMBA_CACHE_DIR)", "not measured (--quick)", "-", "-"))
        warm = _run_child(None)
        warm_label = "import + first calls (default numba cache)"
    else:
        cache_dir = tempfile.mkdtemp(prefix="quadflc-numba-")
        cold = _run_child(cache_dir)
        rows += [
            ("cold: import quad_env + baselines", f"{cold['import']:.2f} s", "-", "-"),
            ("cold: first simulate() (compiles the rollout kernel)", f"{cold['simulate']:.2f} s", "-", "-"),
            ("cold: first env step (compiles the env kernel)", f"{cold['env_step']:.2f} s", "-", "-"),
            ("cold: total", f"{sum(cold.values()):.2f} s", "-", "-"),
        ]
        warm = _run_child(cache_dir)
        warm_label = "warm cache: import + first simulate() + first env step"
        # the rest runs on the cache just built (set before numba is imported in this process)
        os.environ["NUMBA_CACHE_DIR"] = cache_dir
    rows.append((warm_label, f"{sum(warm.values()):.2f} s "
                 f"({warm['import']:.2f} + {warm['simulate']:.2f} + {warm['env_step']:.2f})", "-", "-"))  # fmt: skip

    try:
        import numba

        import quad_env
        from baselines.fuzzy import FLCCascade
        from quad_env.core import rollout_serial as rollout_kernel

        # (b) one 60 s scenario
        controller = FLCCascade()
        log = quad_env.simulate(SCENARIO, controller, dt=DT)  # compiled already; also a sanity check
        assert not log.diverged and log.t[-1] == 60.0
        sim_ms = _median_ms(lambda: quad_env.simulate(SCENARIO, controller, dt=DT), max(reps, 7))
        ra = rollout_args()
        def bare_rollout():  # fresh initial state and memory each time (the kernel advances them in place)
            rollout_kernel(ra[0].copy(), ra[1].copy(), *ra[2:])

        bare_rollout()
        kernel_ms = _median_ms(bare_rollout, max(reps, 7))
        ok = sim_ms < REQUIRED_SCENARIO_MS
        rows.append((f"60 s scenario ({SCENARIO}, dt = {DT}): simulate(), median of {max(reps, 7)}",
                     f"{sim_ms:.2f} ms", f"< {REQUIRED_SCENARIO_MS:g} ms", _status(ok)))  # fmt: skip
        rows.append((f"60 s scenario: bare rollout_kernel, median of {max(reps, 7)}", f"{kernel_ms:.2f} ms",
                     f"< {REQUIRED_SCENARIO_MS:g} ms", _status(kernel_ms < REQUIRED_SCENARIO_MS)))  # fmt: skip

        # (c) the batched env step: the batch sizes in turn, round after round, so that each
        # median spans the whole measurement (the machine's speed drifts from minute to minute)
        env_reps = max(reps, 7)
        benches = {n: EnvBench(n, steps) for n in BATCH_SIZES}
        walls: dict[int, list[float]] = {n: [] for n in BATCH_SIZES}
        cpus: dict[int, list[float]] = {n: [] for n in BATCH_SIZES}
        for bench in benches.values():
            bench.run()  # warm up (and first-touch the arrays)
        for _ in range(env_reps):
            for n, bench in benches.items():
                walls[n].append(bench.run())
                cpus[n].append(bench.cpu_time)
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
    finally:
        if cache_dir is not None:
            shutil.rmtree(cache_dir, ignore_errors=True)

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
