"""The ``quadflc`` command end to end, run as a subprocess the way a user runs it."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from quad_env.scenarios import PAPER_SCENARIOS

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run([sys.executable, "-m", "quadflc.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd or REPO_ROOT, timeout=300)


def error_line(result: subprocess.CompletedProcess) -> str:
    """The single ``Error: ...`` line of a usage error (and no traceback)."""
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_scenarios_lists_every_paper_scenario():
    result = run_cli("scenarios")
    assert result.returncode == 0, result.stderr
    for name in PAPER_SCENARIOS:
        assert name in result.stdout


def test_scenarios_json_matches_the_registry():
    result = run_cli("scenarios", "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert [r["name"] for r in rows] == list(PAPER_SCENARIOS)
    for r in rows:
        sc = PAPER_SCENARIOS[r["name"]]
        assert r["duration_s"] == sc.duration
        assert r["description"] == sc.description
        assert (r["disturbance_window_s"] is None) == (sc.disturbance.active_window() is None)


@pytest.mark.slow
def test_fly_writes_figure_log_and_metrics(tmp_path):
    png, log_csv, metrics_json = tmp_path / "step.png", tmp_path / "step.csv", tmp_path / "out" / "step.json"
    result = run_cli("fly", "paper-step", "--plot", str(png), "--csv", str(log_csv), "--json", str(metrics_json))
    assert result.returncode == 0, result.stderr
    assert "RMSE position" in result.stdout

    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert png.stat().st_size > 50_000  # a full page of panels, not an empty canvas

    with log_csv.open() as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], rows[1:]
    assert header[:2] == ["t", "phi"] and {"x", "x_d", "U1_cmd", "U1_applied", "phi_d"} <= set(header)
    sc = PAPER_SCENARIOS["paper-step"]
    assert len(data) == round(sc.duration / 0.01) + 1
    assert all(len(r) == len(header) for r in data)
    assert float(data[-1][header.index("t")]) == pytest.approx(sc.duration)

    report = json.loads(metrics_json.read_text())
    assert report["scenario"] == "paper-step" and report["controller"] == "flc" and report["params"] == "paper"
    metrics = report["metrics"]
    for key in ("rmse_x", "rmse_y", "rmse_z", "rmse_psi", "rmse_position", "max_tilt_deg", "settling_time_z"):
        assert math.isfinite(metrics[key]), key
    assert metrics["diverged"] is False
    # the numbers are those of the library call the command wraps
    from baselines.fuzzy import FLCCascade
    from quad_env import simulate

    expected = simulate("paper-step", FLCCascade(), params="paper", dt=0.01).metrics
    assert metrics["rmse_position"] == pytest.approx(expected["rmse_position"], rel=1e-12)
    assert metrics["max_tilt_deg"] == pytest.approx(expected["max_tilt_deg"], rel=1e-12)


def test_fly_pid_runs():
    result = run_cli("fly", "paper-helix", "--controller", "pid", "--params", "consistent")
    assert result.returncode == 0, result.stderr
    assert "paper-helix: pid" in result.stdout


def test_fly_misspelt_scenario_is_a_one_line_usage_error():
    result = run_cli("fly", "paper-stp")
    assert result.returncode == 2
    line = error_line(result)
    assert "'paper-step'" in line and "did you mean" in line


def test_fly_unknown_controller_lists_the_valid_ones():
    result = run_cli("fly", "paper-step", "--controller", "nope")
    assert result.returncode == 2
    line = error_line(result)
    assert "nope" in line and "flc" in line and "pid" in line


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--gains", "nope"], "paper"),  # lists the gain sets
        (["--controller", "pid", "--gains", "paper"], "--gains"),  # gains are FLC-only
        (["--params", "nope"], "consistent"),  # lists the presets
        (["--dt", "0.5"], "--dt"),
    ],
)
def test_fly_bad_option_is_a_one_line_usage_error(args, named):
    result = run_cli("fly", "paper-step", *args)
    assert result.returncode == 2
    assert named in error_line(result)


@pytest.mark.parametrize("command", [[], ["scenarios"], ["fly"], ["paper"], ["bench"]])
def test_help(command):
    result = run_cli(*command, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("Usage: quadflc")
    if not command:
        for sub in ("scenarios", "fly", "paper", "bench"):
            assert f"  {sub} " in result.stdout


@pytest.mark.slow
def test_fly_gif_is_an_animation(tmp_path):
    from PIL import Image

    gif = tmp_path / "flight.gif"
    result = run_cli("fly", "paper-step", "--gif", str(gif))
    assert result.returncode == 0, result.stderr
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 50
        assert im.size == (640, 480)


@pytest.mark.slow
def test_bench_quick_prints_both_tables():
    result = run_cli("bench", "--quick")
    assert result.returncode in (0, 1), result.stderr  # 1: a requirement not met on this machine right now
    out = result.stdout
    assert "## Core speed" in out and "## Env throughput" in out
    assert "batched FLC + RK4 env step (core), N = 4096" in out
    assert "single env, gym.make, random actions" in out and "CartPole-v1" in out
    assert "Traceback" not in result.stderr


@pytest.mark.slow
def test_paper_writes_figures_and_metrics(tmp_path):
    out = tmp_path / "results"
    result = run_cli("paper", "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("paper-step", "paper-helix", "paper-ellipse", "paper-ellipse-disturbed"):
        assert name in result.stdout
        assert (out / f"{name}.png").read_bytes()[:8] == PNG_SIGNATURE
    report = json.loads((out / "paper-metrics.json").read_text())
    assert report["gains"] == "paper" and set(report["scenarios"]) == set(PAPER_SCENARIOS)
    with (out / "paper-metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["scenario"] for r in rows] == list(PAPER_SCENARIOS)
    assert all(math.isfinite(float(r["rmse_position"])) for r in rows)
    assert rows[0]["settling_time_x"] != "" and rows[1]["settling_time_x"] == ""  # set-point metrics only for the step


@pytest.mark.slow
def test_compare_tiny_budget_writes_the_tables(tmp_path):
    out = tmp_path / "cmp"
    result = run_cli("compare", "--out", str(out), "--episodes", "2", "--no-figures")
    assert result.returncode == 0, result.stderr
    table = (out / "comparison.md").read_text()
    for contender in ("flc-paper", "flc-tuned", "pid", "ppo-gains", "ppo-residual", "ppo-direct"):
        assert contender in table and contender in result.stdout
    with (out / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["set"] for r in rows} >= {"paper-step", "random", "random-disturbed"}
    assert all(math.isfinite(float(r["ise_position_mean"])) for r in rows if r["contender"] == "flc-paper")
