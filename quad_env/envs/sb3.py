"""A stable-baselines3 ``VecEnv`` over the native vector env: PPO on N envs, no subprocesses.

SB3 expects same-step autoreset: when an episode ends, ``step_wait`` returns the first
observation of the next episode, with the last one in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` set so PPO bootstraps on time limits
(as ``DummyVecEnv.step_wait`` does).  ``info["episode"]`` carries ``r``, ``l``, ``t`` as SB3's
``Monitor`` would, so ``rollout/ep_rew_mean`` is logged without a Monitor wrapper.

    from quad_env.envs.sb3 import QuadFLCSB3VecEnv
    venv = QuadFLCSB3VecEnv(num_envs=64, control="gains")
    model = stable_baselines3.PPO("MlpPolicy", venv)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from quad_env.envs.vector import QuadFLCVectorEnv


class QuadFLCSB3VecEnv(VecEnv):
    """SB3 VecEnv of ``num_envs`` QuadFLC-v0 envs (kwargs as QuadFLCEnv)."""

    def __init__(self, num_envs: int = 16, **kwargs: Any) -> None:
        self.venv = QuadFLCVectorEnv(num_envs=num_envs, **kwargs)
        space = self.venv.single_observation_space
        # SB3 trains in float32: the adapter hands out float32 observations, and says so
        obs_space = gym.spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32)
        super().__init__(num_envs, obs_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._ep_return = np.zeros(num_envs)
        self._ep_length = np.zeros(num_envs, dtype=np.int64)
        self._t_start = time.time()

    @property
    def config(self):
        return self.venv.config

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        return obs.astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        assert self._actions is not None, "step_async() must come before step_wait()"
        venv = self.venv
        reward, terminated, truncated, _, bad = venv._step_no_autoreset(self._actions)
        obs = venv._batch.obs
        dones = terminated | truncated
        reward = reward.copy()
        self._ep_return += reward
        self._ep_length += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = np.nonzero(dones)[0]
        if len(ended):
            metrics = venv._batch.episode_metrics(ended)
            terminal = obs[ended].astype(np.float32)
            now = round(time.time() - self._t_start, 6)
            for j, i in enumerate(ended):
                info = infos[i]
                info["terminal_observation"] = terminal[j]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["episode"] = {"r": float(self._ep_return[i]), "l": int(self._ep_length[i]), "t": now}
                info["episode_metrics"] = {k: float(v[j]) for k, v in metrics.items()}
                if terminated[i]:
                    info["termination_reason"] = venv._batch.termination_reason(i, bool(bad is not None and bad[i]))
                self._ep_return[i] = 0.0
                self._ep_length[i] = 0
            venv._reset_many(ended)
        return venv._batch.obs.astype(np.float32), reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # the VecEnv attribute protocol: every env shares one configuration ------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv._template, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("QuadFLCSB3VecEnv envs share one configuration; build a new env to change it")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"QuadFLCSB3VecEnv does not forward {method_name!r} to single envs")

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
