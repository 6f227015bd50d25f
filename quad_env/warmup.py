"""Compile the numba core ahead of its first use: ``python -m quad_env.warmup``.

numba compiles each kernel of the core on its first call in a process with no cached copy, once
per machine and per version of the core's sources (see :mod:`quad_env._numba_cache`), and each
kernel separately: the single env's step, ``simulate()``'s rollout, the vector env's
multi-threaded step (from ``quad_env.dynamics.PARALLEL_MIN`` envs on) and that step with the
next-step autoresets folded in.  This module calls each of them once, the way a user's first
calls do, so that the cache holds them all and every later process loads them in about a second:

1. a single env (``gym.make("QuadFLC-v0")``): reset, and the paper FLC's steps to the end of
   the episode (its episode metrics);
2. ``simulate()`` of a paper scenario with the paper FLC;
3. a vector env of :data:`VECTOR_ENVS` envs: reset, then random steps until an episode ends,
   and the step after it, which restarts that env (the autoreset, in the step's own kernel call);
4. a vector env of :data:`SMALL_VECTOR_ENVS` envs (below PARALLEL_MIN, as SB3's adapter usually
   runs): the same, its autoreset done after the step.

``scripts/setup.sh`` runs it after installing.  On a warm cache it only loads the kernels (a
few seconds).  It prints one line per stage to stderr with its wall and CPU time.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

import numpy as np

#: the vector env's size: above PARALLEL_MIN, so the multi-threaded kernels compile
VECTOR_ENVS = 512
#: the small vector env's size: below PARALLEL_MIN (one-thread step, resets after the step)
SMALL_VECTOR_ENVS = 16
#: the random steps a vector env takes at most before an episode ends (with random actions in
#: gains mode some of 512 episodes end within a few tens of steps)
MAX_STEPS_TO_AUTORESET = 2000


class _PaperCascade:
    """The paper's fuzzy cascade as ``simulate()`` takes a controller, built from ``quad_env``
    alone (``baselines.fuzzy.FLCCascade()`` gives the same spec).  Its gains are a writable copy:
    numba types a read-only array apart, and would compile the rollout again for it."""

    name = "paper FLC"

    def cascade_spec(self, params):
        from quad_env.cascade import LAW_FLC, PAPER_FLC_GAINS, CascadeSpec

        return CascadeSpec(LAW_FLC, PAPER_FLC_GAINS.copy(), params.mass, params.gravity)


def _single_env() -> None:
    import gymnasium as gym

    env = gym.make("QuadFLC-v0")
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape)
    while not any(env.step(action)[2:4]):
        pass
    env.close()


def _simulate() -> None:
    from quad_env import simulate

    simulate("paper-ellipse", _PaperCascade(), duration=1.0)


def _vector_env(num_envs: int) -> None:
    import gymnasium as gym

    venv = gym.make_vec("QuadFLC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    venv.action_space.seed(0)
    venv.reset(seed=0)
    for _ in range(MAX_STEPS_TO_AUTORESET):
        _, _, terminated, truncated, _ = venv.step(venv.action_space.sample())
        if (terminated | truncated).any():
            venv.step(venv.action_space.sample())  # restarts the ended envs in the step's own kernel call
            break
    else:
        raise RuntimeError(f"no episode of {num_envs} ended in {MAX_STEPS_TO_AUTORESET} random steps: the autoreset was not compiled")
    venv.close()


#: (name, what it compiles, function), in the order run
STAGES = (
    ("single env", "reset, and the steps to the end of an episode", _single_env),
    ("simulate", "simulate() of a paper scenario", _simulate),
    ("vector env", f"{VECTOR_ENVS} envs: the step on numba's threads, and its autoreset", lambda: _vector_env(VECTOR_ENVS)),
    ("small vector env", f"{SMALL_VECTOR_ENVS} envs: the resets after the step", lambda: _vector_env(SMALL_VECTOR_ENVS)),
)


def warm_up(stages=STAGES, report=None) -> dict[str, tuple[float, float]]:
    """Run ``stages`` (default: all of :data:`STAGES`), in order; return each one's (wall, CPU)
    time in seconds, and pass each stage's line to ``report`` (a callable taking a string)."""
    import quad_env  # noqa: F401  (registers the env and sets the core's cache location)
    from quad_env._numba_cache import cache_dir

    times = {}
    if report is not None:
        report(f"quad_env.warmup: compiling the core into {cache_dir()} (kernels already there are only loaded)")
    # the library's compile notice ends with a hint to run this very warm-up: not shown while it runs
    hint = _WithoutCompileNotice()
    logger = logging.getLogger("quad_env")
    logger.addFilter(hint)
    try:
        for name, what, run in stages:
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            times[name] = (time.perf_counter() - t0, time.process_time() - c0)
            if report is not None:
                report(f"quad_env.warmup: {name} ({what}): {times[name][0]:.1f} s ({times[name][1]:.1f} s of CPU)")
    finally:
        logger.removeFilter(hint)
    return times


class _WithoutCompileNotice(logging.Filter):
    """Drops the compile notice (quad_env._numba_cache.COMPILE_NOTICE); passes every other record."""

    def filter(self, record: logging.LogRecord) -> bool:
        from quad_env._numba_cache import COMPILE_NOTICE

        return not record.getMessage().startswith(COMPILE_NOTICE.split("{")[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m quad_env.warmup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quiet", action="store_true", help="print nothing (errors still go to stderr)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    report = None if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    warm_up(report=report)
    if report is not None:
        report(f"quad_env.warmup: done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
