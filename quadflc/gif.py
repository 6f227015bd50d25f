"""An animated GIF of a flight, drawn by the env's rgb_array renderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def flight_policy(controller, scenario: str, params: str, dt: float):
    """The env and the policy that fly ``controller`` through ``scenario``.

    The FLC flies in a ``"gains"`` env (its gains as the env's base gains, zero action), the PID
    in a ``"direct"`` env with :class:`baselines.policies.PIDPolicy`; any other controller must
    bring its own ``make_env(scenario, params, dt, render_mode)`` and ``predict``.
    """
    from baselines.fuzzy import FLCCascade
    from baselines.pid import PIDCascade
    from baselines.policies import FLCPolicy, PIDPolicy
    from quad_env.envs.env import QuadFLCEnv

    if isinstance(controller, FLCCascade):
        env = QuadFLCEnv(scenario=scenario, control="gains", params=params, dt=dt, base_gains=controller.gains,
                         membership_reading=controller.reading, thrust_floor=controller.thrust_floor, render_mode="rgb_array")
        return env, FLCPolicy(env)
    if isinstance(controller, PIDCascade):
        env = QuadFLCEnv(scenario=scenario, control="direct", params=params, dt=dt, render_mode="rgb_array")
        return env, PIDPolicy(env, controller.bandwidths)
    if hasattr(controller, "make_env") and hasattr(controller, "predict"):
        return controller.make_env(scenario=scenario, params=params, dt=dt, render_mode="rgb_array"), controller
    raise TypeError(f"cannot animate a {type(controller).__name__}: it needs make_env() and predict()")


def write_gif(controller, scenario: str, params: str, dt: float, path: Path, frames: int = 120, fps: int = 15) -> int:
    """Fly and write ``path``; returns the number of frames drawn (about ``frames``, evenly spaced)."""
    from PIL import Image

    env, policy = flight_policy(controller, scenario, params, dt)
    obs, _ = env.reset(seed=0)
    n_steps = int(round(env.unwrapped._batch.scenarios[0].duration / env.unwrapped.config.dt_env))
    stride = max(1, n_steps // frames)
    images = [Image.fromarray(env.render())]
    state, start = None, True
    for k in range(n_steps):
        action, state = policy.predict(obs, state, np.array([start]))
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        if (k + 1) % stride == 0 or terminated or truncated:
            images.append(Image.fromarray(env.render()))
        if terminated or truncated:
            break
    env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0, optimize=True)
    return len(images)
