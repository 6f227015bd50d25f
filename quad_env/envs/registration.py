"""Registration of QuadFLC-v0 with string entry points (nothing heavy is imported here).

No ``max_episode_steps`` is registered: every episode ends itself, ``truncated`` at its
scenario's duration (10 s for the random task, 20 or 60 s for the paper scenarios, whatever a
``Scenario`` of the user's says, up to 10 million dt steps), so ``gym.make`` adds no
``TimeLimit`` that would cut a longer scenario short.  ``gym.make(..., max_episode_steps=N)``
still adds one for a caller who wants it.
"""

from __future__ import annotations


def register_envs() -> None:
    import gymnasium as gym

    if "QuadFLC-v0" in gym.registry:
        return
    gym.register(
        id="QuadFLC-v0",
        entry_point="quad_env.envs.env:QuadFLCEnv",
        vector_entry_point="quad_env.envs.vector:QuadFLCVectorEnv",
    )
