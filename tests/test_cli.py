"""The ``quadflc`` command end to end, run as a subprocess the way a user runs it."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_env.scenarios import PAPER_SCENARIOS
from train.evaluate import TASKS

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_cli(*args: str, cwd: Path | None = None, memory_limit: int | None = None) -> subprocess.CompletedProcess:
    """``quadflc ARGS`` in a subprocess; ``memory_limit`` (bytes) caps its address space, so that a
    command that would allocate without bound fails fast instead of filling the machine."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])])

    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    return subprocess.run([sys.executable, "-m", "quadflc.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd or REPO_ROOT, timeout=300, preexec_fn=limit if memory_limit else None)


def error_line(result: subprocess.CompletedProcess) -> str:
    """The single ``Error: ...`` line of a usage error (and no traceback)."""
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_scenarios_lists_every_paper_scenario_and_random_task():
    result = run_cli("scenarios")
    assert result.returncode == 0, result.stderr
    for name in [*PAPER_SCENARIOS, *TASKS]:
        assert name in result.stdout


def test_scenarios_json_matches_the_registry():
    result = run_cli("scenarios", "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert [r["name"] for r in rows] == [*PAPER_SCENARIOS, *TASKS]
    for r in rows[: len(PAPER_SCENARIOS)]:
        sc = PAPER_SCENARIOS[r["name"]]
        assert r["kind"] == "paper"
        assert r["duration_s"] == sc.duration
        assert r["description"] == sc.description
        assert (r["disturbance_window_s"] is None) == (sc.disturbance.active_window() is None)
    for r in rows[len(PAPER_SCENARIOS):]:
        assert r["kind"] == "random" and r["duration_s"] == TASKS[r["name"]].duration and "--seed" in r["description"]


def test_fly_random_task_is_reproducible_by_seed(tmp_path):
    reports = []
    for k, seed in enumerate(("3", "3", "4")):
        out = tmp_path / f"r{k}.json"
        result = run_cli("fly", "random", "--seed", seed, "--json", str(out))
        assert result.returncode == 0, result.stderr
        assert "random (seed " + seed + ")" in result.stdout and "RMSE position" in result.stdout
        reports.append(json.loads(out.read_text()))
    assert reports[0]["seed"] == 3 and reports[0]["scenario"] == "random"
    assert reports[0]["metrics"] == reports[1]["metrics"]  # the same episode
    assert reports[0]["metrics"]["rmse_position"] != reports[2]["metrics"]["rmse_position"]  # another episode
    # the flight is the recorder's (train.evaluate.record_flight) on that episode
    from baselines.fuzzy import FLCCascade
    from quadflc.common import flight_contender
    from train.evaluate import Episode, record_flight

    log = record_flight(flight_contender(FLCCascade()), Episode("random", 3, "paper"), {"dt": 0.01})
    assert reports[0]["metrics"]["rmse_position"] == pytest.approx(log.metrics["rmse_position"], rel=1e-12)


def test_fly_random_disturbed_with_the_pid_runs():
    result = run_cli("fly", "random-disturbed", "--controller", "pid", "--seed", "1")
    assert result.returncode == 0, result.stderr
    assert "random-disturbed (seed 1): pid" in result.stdout


def test_fly_unknown_scenario_lists_the_random_tasks_too():
    result = run_cli("fly", "randon")
    assert result.returncode == 2
    line = error_line(result)
    assert "did you mean 'random'?" in line
    for name in [*PAPER_SCENARIOS, *TASKS]:
        assert name in line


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
    assert header[:2] == ["t_s", "phi_rad"] and {"x_m", "dx_m_s", "x_d_m", "U1_cmd_N", "U4_applied_N_m", "phi_d_rad"} <= set(header)
    sc = PAPER_SCENARIOS["paper-step"]
    assert len(data) == round(sc.duration / 0.01) + 1
    assert all(len(r) == len(header) for r in data)
    assert float(data[-1][header.index("t_s")]) == pytest.approx(sc.duration)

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
        (["--controller", "pid", "--gains", "paper"], "pole-placement"),  # a PID gain set: lists the PID's
        (["--controller", "models/m.zip", "--gains", "cmaes"], "--gains"),  # no gain set for a model
        (["--params", "nope"], "consistent"),  # lists the presets
        (["--dt", "0.5"], "--dt"),
    ],
)
def test_fly_bad_option_is_a_one_line_usage_error(args, named):
    # (each is refused before anything flies)
    result = run_cli("fly", "paper-step", *args)
    assert result.returncode == 2
    assert named in error_line(result)


# --- output paths are refused before anything flies -------------------------------------------
def _bad_paths(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    (tmp_path / "a-dir").mkdir()
    return {"under a file": a_file / "x", "a directory": tmp_path / "a-dir"}


@pytest.mark.parametrize(("option", "suffix"), [("--plot", ".png"), ("--csv", ".csv"), ("--json", ".json"), ("--gif", ".gif")])
@pytest.mark.parametrize("kind", ["under a file", "a directory"])
def test_fly_refuses_an_unwritable_output_before_flying(tmp_path, option, suffix, kind):
    path = _bad_paths(tmp_path)[kind]
    target = path.with_suffix(suffix) if kind == "under a file" else path
    result = run_cli("fly", "paper-ellipse", option, str(target))
    assert result.returncode == 2, result.stderr
    line = error_line(result)
    assert option in line and ("is a file, not a directory" if kind == "under a file" else "is a directory; give a file name") in line
    assert result.stdout == ""  # refused when the command line was read: nothing flown, no table


@pytest.mark.parametrize(("option", "name"), [("--plot", "figure.txt"), ("--plot", "figure"), ("--gif", "flight.png")])
def test_fly_refuses_an_output_without_its_format_extension(tmp_path, option, name):
    result = run_cli("fly", "paper-step", option, str(tmp_path / name))
    assert result.returncode == 2
    line = error_line(result)
    assert option in line and "must end in one of" in line and (".gif" in line if option == "--gif" else ".png" in line)
    assert result.stdout == ""


def test_fly_refuses_two_outputs_on_one_file(tmp_path):
    result = run_cli("fly", "paper-step", "--csv", str(tmp_path / "x.out"), "--json", str(tmp_path / "x.out"))
    assert result.returncode == 2
    assert "--csv and --json" in error_line(result) and result.stdout == ""


@pytest.mark.parametrize("command", [["paper"], ["compare", "--episodes", "1", "--suite-episodes", "0", "--no-figures"]])
def test_output_directory_under_a_file_is_refused_before_running(tmp_path, command):
    path = _bad_paths(tmp_path)["under a file"]
    result = run_cli(*command, "--out", str(path))
    assert result.returncode == 2
    line = error_line(result)
    assert "--out" in line and "is a file, not a directory" in line
    result = run_cli(*command, "--out", str(tmp_path / "a-file"))
    assert result.returncode == 2 and "--out" in error_line(result)


def test_library_errors_are_one_line_usage_errors(monkeypatch, tmp_path):
    # the one place that catches them is the quadflc group: whatever command raised it
    from click.testing import CliRunner

    import quadflc.common
    import quadflc.gif
    from quadflc.cli import main

    def refuse(*args, **kwargs):
        raise TypeError("dt must be a number,\n got str 'x'")

    def refuse_render(*args, **kwargs):
        raise ValueError("render_mode refused")

    import train.evaluate

    runner = CliRunner()
    monkeypatch.setattr(train.evaluate, "record_flight", refuse)
    result = runner.invoke(main, ["fly", "paper-step"])
    assert result.exit_code == 2, result.output
    assert [line for line in result.output.splitlines() if line.startswith("Error:")] == ["Error: dt must be a number, got str 'x'"]
    monkeypatch.undo()
    monkeypatch.setattr(quadflc.gif, "write_gif", refuse_render)
    result = runner.invoke(main, ["fly", "paper-step", "--gif", str(tmp_path / "f.gif")])
    assert result.exit_code == 2 and "Error: render_mode refused" in result.output


def test_fly_a_dt_with_too_many_steps_is_a_one_line_usage_error():
    # 60 s at 1 us would be 6e7 steps (tens of GB): the library refuses it before allocating
    result = run_cli("fly", "paper-ellipse", "--dt", "1e-6", memory_limit=6 * 2**30)
    assert result.returncode == 2
    assert "dt" in error_line(result) and "steps" in error_line(result)


# --- what fly prints and writes ---------------------------------------------------------------
def test_fly_paper_scenario_prints_its_requirements():
    result = run_cli("fly", "paper-ellipse")
    assert result.returncode == 0, result.stderr
    assert "position RMSE over [10, 60] s below 3 cm" in result.stdout and "PASS" in result.stdout


@pytest.mark.slow
def test_a_yaw_that_chatters_to_the_end_is_reported_not_settled():
    # a yaw that leaves its 2 % band again and again over the last quarter of the flight has not
    # settled: the table says so, the JSON says null, the settling requirement fails
    import io

    from rich.console import Console

    from quad_env.requirements import check_requirements
    from quad_env.simulate import compute_metrics
    from quadflc.common import flight_metrics_table, json_safe

    log = _log_of("paper-step")
    n = len(log.t)
    tail = np.arange(n - 3 * n // 4)
    log.state[3 * n // 4:, 4] += 0.2 * np.sign(np.sin(0.3 * tail) + 1e-9)
    log.metrics = compute_metrics(log, 0.0, True)
    assert math.isnan(log.metrics["settling_time_psi"]) and json_safe(log.metrics)["settling_time_psi"] is None
    out = io.StringIO()
    Console(file=out, width=140).print(flight_metrics_table(log, "chatter"))
    psi_row = next(line for line in out.getvalue().splitlines() if "settling time psi" in line)
    assert "not settled" in psi_row
    settling = {c.name: c for c in check_requirements(log)}["settling (2 % band)"]
    assert settling.passed is False


def _log_of(scenario, duration=None):
    from baselines.fuzzy import FLCCascade
    from quad_env import simulate

    return simulate(scenario, FLCCascade(), duration=duration)


def test_csv_columns_carry_units_and_7_significant_digits(tmp_path):
    from quad_env.simulate import CSV_COLUMNS

    log = _log_of("paper-helix", duration=1.0)
    path = tmp_path / "log.csv"
    log.to_csv(path)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], rows[1:]
    assert header == list(CSV_COLUMNS) and len(set(header)) == len(header)
    units = ("_s", "_rad", "_rad_s", "_m", "_m_s", "_N", "_N_m")
    assert all(name.endswith(units) for name in header), [n for n in header if not n.endswith(units)]
    assert header[header.index("x_m") + 1] == "dx_m_s" and header[-2:] == ["phi_d_rad", "theta_d_rad"]
    digits = [len(v.lstrip("-").split("e")[0].replace(".", "").lstrip("0")) for row in data for v in row if v != "nan"]
    assert max(digits) <= 7 and max(digits) >= 6
    values = np.array([[float(v) for v in row] for row in data])
    np.testing.assert_allclose(values[:, header.index("x_m")], log.state[:, 6], rtol=1e-6, atol=1e-12)
    assert math.isnan(values[-1, header.index("U1_cmd_N")])  # the last sample has no command


def test_plot_3d_axes_span_at_least_half_a_metre():
    from baselines.fuzzy import FLCCascade
    from quad_env import Scenario, simulate
    from quad_env.plotting import MIN_SPAN_3D, plot_comparison, plot_flight
    from quad_env.trajectory import Setpoint

    # a hover with a tiny climb: z moves by micrometres, x and y not at all
    log = simulate(Scenario("flat", Setpoint(0.0, 0.0, 1e-6, 0.0), duration=1.0), FLCCascade())
    for fig in (plot_flight(log), plot_comparison({"flc": log})):
        (ax3,) = [ax for ax in fig.axes if ax.name == "3d"]
        for lo, hi in (ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim()):
            assert hi - lo >= MIN_SPAN_3D - 1e-12
    # a large flight keeps its own range
    ell = _log_of("paper-ellipse", duration=30.0)
    (ax3,) = [ax for ax in plot_flight(ell).axes if ax.name == "3d"]
    assert ax3.get_zlim()[1] - ax3.get_zlim()[0] > 5.0


def test_plot_position_errors_are_each_drawn_distinguishably():
    from quad_env.plotting import plot_flight

    fig = plot_flight(_log_of("paper-ellipse-disturbed", duration=35.0))
    (ax,) = [a for a in fig.axes if a.get_title() == "position errors (m)"]
    curves = [line for line in ax.get_lines() if line.get_label() in ("e$_x$", "e$_y$", "e$_z$")]
    assert len(curves) == 3
    # each its own dash pattern (solid, dashes, dots) and marker, so coinciding curves stay apart
    dash_patterns = {str(c._dash_pattern) for c in curves}  # (matplotlib reports any custom dash as "--")
    assert len(dash_patterns) == 3 and len({c.get_marker() for c in curves}) == 3
    assert len({c.get_zorder() for c in curves}) == 3  # a defined draw order, not plotting order alone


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
    rows = [line for line in out.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    assert rows and all(cell.strip() for row in rows for cell in row.split("|")[1:-1])  # no empty cell
    assert "not judged (--quick: N = 1024)" in out
    # its progress, on stderr (not a terminal: lines)
    for table in ("core speed", "env throughput"):
        assert f"quadflc bench: {table}: started" in result.stderr and f"quadflc bench: {table}: done" in result.stderr


def test_bench_tables_leave_no_cell_empty():
    from quadflc.bench_env import Row, markdown

    rows = [Row("reported", 1.0, "steps/s", "ref", None, "(reported)", None),
            Row("quick", 2.0, "steps/s", "ref", 2.0, ">= 1x", None, "not judged (--quick: N = 1024)"),
            Row("judged", 3.0, "steps/s", "ref", 3.0, ">= 1x", True)]
    lines = markdown(rows).splitlines()[2:]
    assert [line.split("|")[-2].strip() for line in lines] == ["-", "not judged (--quick: N = 1024)", "PASS"]
    assert all(cell.strip() for line in lines for cell in line.split("|")[1:-1])


@pytest.mark.slow
def test_paper_writes_figures_and_metrics(tmp_path):
    out = tmp_path / "results"
    result = run_cli("paper", "--out", str(out))
    assert result.returncode == 0, result.stderr
    # its progress, on stderr (not a terminal: a line at the start, per scenario and at the end)
    progress = [line for line in result.stderr.splitlines() if line.startswith("quadflc paper: ")]
    assert progress[0] == "quadflc paper: started (4 scenarios)" and progress[-1].startswith("quadflc paper: done, 4 scenarios in ")
    assert [line.split(": ")[1].split(" (")[0] for line in progress[1:-1]] == ["25 %", "50 %", "75 %", "100 %"]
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
    # the requirement rows: the measured figure and PASS for each, the ellipse's RMSE over [10, 60] s
    out_text = result.stdout
    assert "position RMSE over [10, 60] s below 3 cm" in out_text and "back within 4 cm from t = 42 s" in out_text
    assert out_text.count("PASS") == 8 and "FAIL" not in out_text  # 4 rows for the step, 1, 1, 2 for the others
    ellipse = {c["name"]: c for c in report["scenarios"]["paper-ellipse"]["requirements"]}
    rmse = ellipse["position RMSE over [10, 60] s"]["measured"]
    assert rmse < 0.025 and ellipse["position RMSE over [10, 60] s"]["passed"] is True
    assert f"{rmse * 100:.2f} cm" in out_text


@pytest.mark.slow
def test_compare_tiny_budget_writes_the_tables(tmp_path):
    out = tmp_path / "cmp"
    result = run_cli("compare", "--out", str(out), "--episodes", "2", "--suite-episodes", "1", "--no-figures")
    assert result.returncode == 0, result.stderr
    table = (out / "comparison.md").read_text()
    for contender in ("flc-paper", "flc-tuned", "pid", "ppo-gains", "ppo-residual", "ppo-direct"):
        assert contender in table and contender in result.stdout
    with (out / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["set"] for r in rows} >= {"paper-step", "in-distribution", "faster", "slow-rotor", "upsets",
                                         "out-of-distribution (pooled)"}
    assert all(math.isfinite(float(r["ise_position_mean"])) for r in rows if r["contender"] == "flc-paper")
    # piped: every Markdown row whole on its line (not wrapped at a terminal width), the tables as written
    rows_out = [line for line in result.stdout.splitlines() if line.startswith("|")]
    assert rows_out and all(line.endswith("|") for line in rows_out) and max(map(len, rows_out)) > 200
    assert result.stdout.strip() == table.strip()
    # and progress on stderr, as log lines: the start, every 10 % and the end
    progress = [line for line in result.stderr.splitlines() if line.startswith("comparing:")]
    assert progress[0].startswith("comparing: started") and progress[-1].startswith("comparing: done") and len(progress) >= 5


@pytest.mark.parametrize(("args", "message"), [
    (("--episodes", "100001"), "'--episodes'"),
    (("--suite-episodes", "9000"), "162,000 episodes over the 18 groups"),
])
def test_compare_refuses_episode_counts_beyond_the_bound(args, message):
    result = run_cli("compare", "--no-figures", *args)
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


def test_fly_the_pid_with_its_cmaes_gain_set(tmp_path):
    out = tmp_path / "m.json"
    result = run_cli("fly", "paper-helix", "--controller", "pid", "--gains", "cmaes", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["metrics"]["rmse_position"] < 0.1
