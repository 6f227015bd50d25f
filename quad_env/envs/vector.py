"""The native vector env: N QuadFLC-v0 envs stepped in one call of the compiled core."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_env._validation import MAX_EPISODE_STEPS, check_integer, check_memory, check_reset_options, check_seed
from quad_env.envs.batch import EPISODE_METRICS, RESET_OPTIONS, REWARD_TERMS, EnvBatch, batch_bytes
from quad_env.envs.config import check_num_envs
from quad_env.envs.env import QuadFLCEnv, validate_actions
from quad_env.threads import max_threads, numba_threads

#: from this many envs on, the vector env compares its memory estimate with the free memory
#: (quad_env.envs.batch.batch_bytes, quad_env._validation.check_memory) before allocating
MEMORY_CHECK_ENVS = 4096


class QuadFLCVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`QuadFLCEnv` (same kwargs, see its docstring), batched.

    * Autoreset is gymnasium's ``NEXT_STEP`` mode: the step after an episode ends resets that env
      (its action is ignored) and returns the first observation with reward 0 and
      ``terminated = truncated = False``.
    * Seeding: ``reset(seed=s)`` seeds env i with ``s + i`` (or pass a list of seeds), so env i
      reproduces ``QuadFLCEnv`` seeded ``s + i`` step for step.
    * ``info`` of every step holds the same keys, arrays over envs each with its ``_key`` mask
      as gymnasium's vector envs do: ``t`` and the ``reward_*`` terms (every env),
      ``termination_reason`` (a NumPy string array, "" where not terminated; its mask is
      ``terminated``) and the ``episode_metrics`` keys (``quad_env.envs.batch.EPISODE_METRICS``, zero where
      no episode ended; their mask is ``terminated | truncated``).  ``reset`` returns ``t`` only.  The
      masks of the keys every env has (``_t``, ``_reward_*``), and on a step where no episode
      ends the episode keys and their all-False masks, are read-only arrays shared between keys
      and steps (nothing is built for them).
    * ``numba_threads``: the numba threads of the compiled calls of this env (1 .. NUMBA_NUM_THREADS;
      None: numba's setting, all cores by default).  numba's threads spin while they wait, so
      processes that share cores should each use the CPUs they were given
      (``quad_env.threads.threads_for``; the Ray integrations set it from their resource requests).
      The count is applied around each step and reset, in whatever thread calls them.
    * ``pickle`` and ``copy.deepcopy`` give an independent env in the same state (it steps on bit
      for bit as the original does); so does the SB3 adapter's.
    * From ``MEMORY_CHECK_ENVS`` envs on, the estimated memory of the envs
      (``quad_env.envs.batch.batch_bytes``) is compared with the memory available before anything
      is allocated: ValueError naming ``num_envs`` if it does not fit.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, max_episode_steps: int | None = None,
                 numba_threads: int | None = None, **kwargs: Any) -> None:
        self.num_envs = check_num_envs(num_envs)
        self.numba_threads = None if numba_threads is None else check_integer("numba_threads", numba_threads, low=1,
                                                                             high=max_threads())
        if render_mode is not None:
            raise ValueError("QuadFLCVectorEnv does not render; make a single QuadFLCEnv with render_mode to watch a flight")
        # the single env validates every kwarg and defines the spaces
        self._template = QuadFLCEnv(**kwargs)
        self.config = self._template.config
        self.single_action_space = self._template.action_space
        self.single_observation_space = self._template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.render_mode = None
        if self.num_envs >= MEMORY_CHECK_ENVS:  # (a few thousand envs fit anywhere: no estimate needed)
            check_memory(batch_bytes(self.config, self.num_envs), f"num_envs={self.num_envs:,}", "use fewer envs")
        self._batch = EnvBatch(self.config, self.num_envs, self._generators)
        if max_episode_steps is not None:
            # gym.make_vec passes the registered limit: episodes are truncated there at the latest
            self._batch.max_steps = check_integer("max_episode_steps", max_episode_steps, low=1, high=MAX_EPISODE_STEPS)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._generator_list = None  # numba's typed list of self._rngs (see _generators)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        # the info mask of the keys every env has (read-only: one array serves every step and key)
        self._everywhere = np.ones(self.num_envs, dtype=bool)
        self._everywhere.flags.writeable = False
        # the episode keys of a step where no episode ended (read-only, shared likewise)
        self._nowhere = np.zeros(self.num_envs, dtype=bool)
        self._no_reason = self._batch.termination_reasons(self._nowhere, None)  # all ""
        self._no_metrics = np.zeros((len(EPISODE_METRICS), self.num_envs))
        for shared in (self._nowhere, self._no_reason, self._no_metrics):
            shared.flags.writeable = False
        self._has_reset = False

    # gymnasium API ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        # (checked before anything changes: a failed reset neither reseeds nor touches the envs)
        check_reset_options(options, RESET_OPTIONS, self.config.dt)
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
            first = check_seed("seed", seed)  # (one seed: the single env's rule and message)
            seeds = [first + i for i in range(self.num_envs)]
        else:
            seeds = [check_seed(f"seed[{i}]", s) for i, s in enumerate(seed)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int, None or a list of {self.num_envs} seeds, got {len(seeds)} seeds")
        self._batch.new_outputs()  # (the arrays returned last step stay the caller's)
        for i, s in enumerate(seeds):
            if s is not None or not self._has_reset:
                self._rngs[i], _ = seeding.np_random(s)
                self._generator_list = None
        with self._threads():
            if options is None:  # (in one compiled call where the task allows: the same draws)
                self._batch.reset_envs(np.arange(self.num_envs), self._rngs)
            else:
                for i in range(self.num_envs):
                    self._batch.reset_env(i, self._rngs[i], options)
        self._autoreset[:] = False
        self._has_reset = True
        return self._batch.obs, self._base_info(self._batch.step_idx * self.config.dt_env)

    def step(self, actions):
        if not self._has_reset:
            raise RuntimeError("QuadFLCVectorEnv.step() called before reset()")
        b = self._batch
        a, bad = validate_actions(actions, self.config, "actions", self.num_envs)
        b.new_outputs()  # (the arrays returned last step stay the caller's)
        # next-step autoreset: the envs that ended last step restart instead (see EnvBatch.step)
        with self._threads():
            reward, terminated, truncated, terms = b.step(a, bad, self._autoreset, self._rngs)
        info = self._base_info(b.t, terms)
        done = terminated | truncated
        ended = np.nonzero(done)[0]
        if len(ended):
            info["termination_reason"] = b.termination_reasons(terminated, bad)
            info["_termination_reason"] = terminated.copy()
            table = b.metrics_table(ended)  # one row per metric, zero where no episode ended
            mask = done.copy()  # (one mask for all metric keys)
        else:
            info["termination_reason"], info["_termination_reason"] = self._no_reason, self._nowhere
            table, mask = self._no_metrics, self._nowhere
        for j, k in enumerate(EPISODE_METRICS):
            info[k] = table[j]
            info[f"_{k}"] = mask
        self._autoreset = done
        return b.obs, reward, terminated, truncated, info

    def _generators(self):
        """The envs' generators as a numba typed list (for the compiled resets), built once per seeding."""
        if self._generator_list is None:
            from numba.typed import List

            self._generator_list = List(self._rngs)
        return self._generator_list

    def __getstate__(self) -> dict[str, Any]:
        # (numba's typed list of the generators cannot be pickled or copied: it is built again from
        # the generators, which are, on first use)
        return {**self.__dict__, "_generator_list": None}

    def _base_info(self, t: np.ndarray, terms: np.ndarray | None = None) -> dict[str, Any]:
        everywhere = self._everywhere
        info: dict[str, Any] = {"t": t, "_t": everywhere}
        if terms is not None:  # (rows of the batch's reward terms, new at every step)
            for j, k in enumerate(REWARD_TERMS):
                info[k] = terms[j]
                info[f"_{k}"] = everywhere
        return info

    # used by the SB3 adapter ---------------------------------------------------------------------
    def _step_no_autoreset(self, actions: np.ndarray):
        """Step every env; the caller resets the envs that ended (SB3's same-step convention)."""
        a, bad = validate_actions(actions, self.config, "actions", self.num_envs)
        with self._threads():
            reward, terminated, truncated, terms = self._batch.step(a, bad)
        return reward, terminated, truncated, terms, bad

    def _reset_many(self, idx: np.ndarray) -> None:
        with self._threads():
            self._batch.reset_envs(idx, self._rngs)

    def _threads(self):
        """The numba thread count of this env's compiled calls (a no-op for numba's own setting)."""
        return contextlib.nullcontext() if self.numba_threads is None else numba_threads(self.numba_threads)

    def close_extras(self, **kwargs: Any) -> None:
        if hasattr(self, "_template"):  # (not there if __init__ raised before making it)
            self._template.close()
