"""Compile the numba core ahead of its first use: ``python -m quad_env.warmup``.

numba compiles each kernel of the core on its first call in a process with no cached copy, once
per machine and per version of the core's sources (see :mod:`quad_env._numba_cache`), and each
kernel separately, and once per set of argument types.  This module makes each call the commands
make (``quadflc fly``, ``compare`` and ``train``, and the Python API under them) once, with the
same argument types, so that the cache holds them all and every later process loads them in
about a second:

1. a single env (``gym.make("QuadFLC-v0")``): reset, and the paper FLC's steps to the end of
   the episode (its episode metrics);
2. ``simulate()`` of a paper scenario with the paper FLC;
3. a vector env of :data:`VECTOR_ENVS` envs: reset, then random steps until an episode ends,
   and the step after it, which restarts that env (the autoreset, in the step's own kernel call);
4. a vector env of :data:`SMALL_VECTOR_ENVS` envs (below PARALLEL_MIN): the same, its autoreset
   done after the step;
5. the observation features (the extended observation of the direct and rates models: heading
   frame, rotation matrix, lookahead, last action, integrals), in a small and a large vector env;
6. the training's steps (SB3's adapter: every env stepped, then the ended ones reset, on a random
   vehicle), in a small and a large vector env;
7. the FLC and the PID as policies over a batch (``baselines.policies``: the cascade of each law
   computed from observations), as the comparison and ``fly`` run them.

``scripts/setup.sh`` runs it after installing.  On a warm cache it only loads the kernels (a
few seconds).  It prints one line per stage to stderr with its wall and CPU time.
``tests/test_adversarial.py`` checks that after it the flights, comparisons and training runs of
the commands compile nothing more.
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


def _extended_observation(num_envs: int) -> None:
    import gymnasium as gym

    features = {"heading_frame": True, "rotation_matrix": True, "lookahead": [0.25, 0.5], "last_action": True,
                "error_integral": True, "heading_integral": True}
    venv = gym.make_vec("QuadFLC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", control="direct",
                        observation=features)
    venv.action_space.seed(0)
    venv.reset(seed=0)
    for _ in range(3):
        venv.step(venv.action_space.sample())
    venv.close()


def _training_steps(num_envs: int) -> None:
    """The SB3 adapter's steps (quad_env.envs.sb3): every env stepped, then the ended ones reset,
    on vehicles drawn per episode (ParamRandomization)."""
    from quad_env.envs.vector import QuadFLCVectorEnv
    from quad_env.scenarios import ParamRandomization

    venv = QuadFLCVectorEnv(num_envs=num_envs, param_randomization=ParamRandomization())
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(MAX_STEPS_TO_AUTORESET):
        _, terminated, truncated, _, _ = venv._step_no_autoreset(rng.uniform(-1, 1, (num_envs, venv.config.action_size)))
        ended = np.nonzero(terminated | truncated)[0]
        if len(ended):
            venv._reset_many(ended)
            break
    venv.close()


def _cascade_policies() -> None:
    """The FLC's and the PID's cascade over a batch of observations (baselines.policies)."""
    from quad_env.cascade import LAW_FLC, LAW_PID, MEM_SIZE, PAPER_FLC_GAINS, CascadeSpec, cascade_batch
    from quad_env.envs.vector import QuadFLCVectorEnv

    venv = QuadFLCVectorEnv(num_envs=2, control="direct")
    obs, _ = venv.reset(seed=0)
    obs = np.ascontiguousarray(np.asarray(obs, dtype=np.float64))
    config = venv.config
    for law in (LAW_FLC, LAW_PID):
        spec = CascadeSpec(law, PAPER_FLC_GAINS.copy(), config.params.mass, config.params.gravity)
        n = len(obs)
        u, ang = np.empty((n, 4)), np.empty((n, 2))
        cascade_batch(law, obs.copy(), np.zeros((n, MEM_SIZE)), np.ones(n, dtype=np.bool_), spec.gains, spec.constants(config.dt_env),
                      u, ang)
    venv.close()


#: (name, what it compiles, function), in the order run
STAGES = (
    ("single env", "reset, and the steps to the end of an episode", _single_env),
    ("simulate", "simulate() of a paper scenario", _simulate),
    ("vector env", f"{VECTOR_ENVS} envs: the step on numba's threads, and its autoreset", lambda: _vector_env(VECTOR_ENVS)),
    ("small vector env", f"{SMALL_VECTOR_ENVS} envs: the resets after the step", lambda: _vector_env(SMALL_VECTOR_ENVS)),
    ("observation features", f"the extended observation, {SMALL_VECTOR_ENVS} and {VECTOR_ENVS} envs",
     lambda: (_extended_observation(SMALL_VECTOR_ENVS), _extended_observation(VECTOR_ENVS))),
    ("training steps", f"SB3's adapter on random vehicles, {SMALL_VECTOR_ENVS} and {VECTOR_ENVS} envs",
     lambda: (_training_steps(SMALL_VECTOR_ENVS), _training_steps(VECTOR_ENVS))),
    ("FLC and PID policies", "the cascade of each law over a batch of observations", _cascade_policies),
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
