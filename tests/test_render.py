"""The env's renderer (quad_env.envs.render): rgb_array frames of the right shape that follow the
flight, drawn without matplotlib, and recorded by gymnasium's RecordVideo with the [video]
extra; human mode warns where no window can open."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.render import PATH, FlightRenderer, view_basis

REPO_ROOT = Path(__file__).resolve().parents[1]


def trace_of(positions: np.ndarray) -> np.ndarray:
    """(K, 12) states at the given (K, 3) positions, level."""
    trace = np.zeros((len(positions), 12))
    trace[:, [6, 8, 10]] = positions
    return trace


def test_env_frames_have_the_env_size_and_follow_the_flight():
    env = QuadFLCEnv(scenario="paper-helix", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(3):
        for _ in range(50):
            env.step(np.zeros(env.action_space.shape))
        frames.append(env.render())
    env.close()
    for f in frames:
        assert isinstance(f, np.ndarray) and f.shape == (480, 640, 3) and f.dtype == np.uint8
        assert f.flags.writeable
    for a, b in zip(frames, frames[1:]):
        assert np.any(a != b)  # the path grows, the vehicle moves, the clock runs


def test_a_flat_path_is_drawn_at_a_readable_size():
    # a hover that moves by micrometres: each axis spans at least 1 m, so the path is a dot, not a smear
    renderer = FlightRenderer()
    pos = np.column_stack([np.zeros(50), np.zeros(50), 1.0 + 1e-6 * np.arange(50)])
    frame = renderer.draw(trace_of(pos), pos, pos[-1], 0.5, "flat")
    path_pixels = np.all(frame == PATH, axis=-1)
    assert 0 < path_pixels.sum() < 200
    # a long path covers much of the frame
    t = np.linspace(0, 2 * np.pi, 400)
    ring = np.column_stack([3 * np.cos(t), 3 * np.sin(t), np.full_like(t, 2.0)])
    frame = renderer.draw(trace_of(ring), ring, ring[-1], 1.0, "ring")
    rows, cols = np.nonzero(np.all(frame == PATH, axis=-1))
    assert cols.max() - cols.min() > 300 and rows.max() - rows.min() > 100


def test_a_diverged_trace_still_draws():
    renderer = FlightRenderer(width=320, height=240)
    pos = np.column_stack([np.linspace(0, 1, 30), np.zeros(30), np.ones(30)])
    trace = trace_of(pos)
    trace[20:] = np.nan
    frame = renderer.draw(trace, pos, pos[-1], 0.3, "diverged")
    assert frame.shape == (240, 320, 3) and np.all(frame == PATH, axis=-1).sum() > 0


def test_view_basis_is_orthonormal():
    b = view_basis(30.0, -45.0)
    np.testing.assert_allclose(b @ b.T, np.eye(2), atol=1e-12)


def test_rendering_does_not_load_matplotlib():
    # the frames are rasterised with NumPy and PIL; matplotlib's 3D axes take tens of ms a frame
    code = ("import sys, numpy as np\n"
            "from quad_env.envs.env import QuadFLCEnv\n"
            "env = QuadFLCEnv(scenario='paper-step', render_mode='rgb_array'); env.reset(seed=0)\n"
            "for _ in range(5):\n"
            "    env.step(np.zeros(6)); env.render()\n"
            "print(sorted(m for m in sys.modules if m.startswith('matplotlib')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO_ROOT, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


HUMAN_WITHOUT_DISPLAY = """
import json, warnings
import numpy as np
import pytest
from quad_env.envs.env import QuadFLCEnv
env = QuadFLCEnv(scenario="paper-step", render_mode="human")
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(6))
env.close()
print(json.dumps([str(w.message) for w in caught if issubclass(w.category, UserWarning)]))
"""


def test_human_rendering_without_a_display_warns_once():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MPLBACKEND"] = "agg"  # (what matplotlib picks where there is no display)
    out = subprocess.run([sys.executable, "-c", HUMAN_WITHOUT_DISPLAY], capture_output=True, text=True, cwd=REPO_ROOT, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    messages = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(messages) == 1 and "render_mode='human'" in messages[0] and "'agg'" in messages[0] and "nothing is shown" in messages[0]


def test_record_video_writes_the_env_frames_with_the_video_extra(tmp_path):
    pytest.importorskip("moviepy", reason="the [video] extra (pip install -e '.[video]')")
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    import quad_env
    from quad_env.trajectory import Setpoint

    point = np.zeros(12)
    point[10] = 1.0
    scenario = quad_env.Scenario("short hover", Setpoint(0.5, 0.0, 1.0, 0.0), point, duration=0.5)
    env = RecordVideo(gym.make("QuadFLC-v0", scenario=scenario, render_mode="rgb_array"), str(tmp_path / "videos"), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(6))
        done = terminated or truncated
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_the_video_extra_brings_moviepy():
    import re

    assert re.search(r'^video = \[\s*"moviepy', (REPO_ROOT / "pyproject.toml").read_text(), re.MULTILINE)
