"""An animated GIF of a flight, drawn by the env's rgb_array renderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def flight_policy(controller, scenario: str, params: str, dt: float):
    """The env (``render_mode="rgb_array"``) and the policy that fly ``controller`` through
    ``scenario`` (a paper scenario or a random task): the env and policy of
    :func:`quadflc.common.flight_contender`, or a trained model's own ``make_env`` and ``predict``."""
    from quad_env.envs.env import QuadFLCEnv
    from quadflc.common import flight_contender
    from train.evaluate import resolve_task

    task = resolve_task(scenario)
    if hasattr(controller, "make_env") and hasattr(controller, "predict"):
        return controller.make_env(scenario=task, params=params, dt=dt, render_mode="rgb_array"), controller
    contender = flight_contender(controller)
    env = QuadFLCEnv(scenario=task, params=params, dt=dt, render_mode="rgb_array", **contender.env_kwargs)
    return env, contender.make_policy(env)


def write_gif(controller, scenario: str, params: str, dt: float, path: Path, frames: int = 120, fps: int = 15,
              seed: int = 0) -> int:
    """Fly the episode of ``seed`` and write ``path``; returns the number of frames drawn (about
    ``frames``, evenly spaced)."""
    from PIL import Image

    env, policy = flight_policy(controller, scenario, params, dt)
    obs, _ = env.reset(seed=seed)
    n_steps = int(round(env.unwrapped.scenario.duration / env.unwrapped.config.dt_env))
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
