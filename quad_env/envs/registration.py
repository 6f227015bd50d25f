"""Registration of QuadFLC-v0 with string entry points (nothing heavy is imported here)."""

from __future__ import annotations

#: Upper bound on episode length in env steps: the longest paper scenario (60 s) at dt = 0.01.
#: Each scenario ends itself (truncated) at its own duration, before this limit.
MAX_EPISODE_STEPS = 6000


def register_envs() -> None:
    import gymnasium as gym

    if "QuadFLC-v0" in gym.registry:
        return
    gym.register(
        id="QuadFLC-v0",
        entry_point="quad_env.envs.env:QuadFLCEnv",
        vector_entry_point="quad_env.envs.vector:QuadFLCVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
