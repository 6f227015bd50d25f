"""The ``quadflc`` command: fly the paper's scenarios and write their metrics and figures.

``main`` is a click group.  A new subcommand lives in its own module ``quadflc/<name>.py`` as a
``@click.command`` that takes what it shares with the others (``resolve_controller``, the
``--params``/``--dt`` options, the output-path types, the metric tables) from
:mod:`quadflc.common`, and is registered below with ``main.add_command``.

No command ends in a traceback for a bad input: output paths are checked when the command line
is parsed (:class:`quadflc.common.OutputFile`, :class:`quadflc.common.OutputDir`), and a
ValueError or TypeError of the library (an argument it refuses) becomes a one-line usage error
(exit code 2) in :class:`QuadFLCGroup`, the one place that catches them; an OSError while a
command writes or reads (a full disk, a read-only folder) becomes a one-line error (exit code 1)
naming the file there too.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.table import Table

from quad_env.requirements import check_requirements
from quad_env.scenarios import PAPER_SCENARIOS
from quadflc.common import (
    CONTROLLERS,
    OutputDir,
    OutputFile,
    console,
    distinct_outputs,
    dt_option,
    err_console,
    flight_metrics_table,
    fly,
    json_safe,
    note_compiling,
    os_error_text,
    params_option,
    random_tasks,
    requirements_table,
    resolve_controller,
    scenario_argument,
    scenarios_metrics_table,
    write_json,
    write_rows_csv,
    writing_to,
)
from train.progress import progress

#: the scenarios ``quadflc paper`` flies: the registry's, in the paper's order (Section 5)
PAPER_RUN = tuple(PAPER_SCENARIOS)


class QuadFLCGroup(click.Group):
    """The ``quadflc`` group: a ValueError or TypeError raised by the library while a command runs
    (an argument it refuses, e.g. a dt with an absurd step count) is shown as a one-line usage
    error (exit code 2), an OSError (a full disk, a read-only folder) as a one-line error naming
    the file (exit code 1), not a traceback."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (ValueError, TypeError) as exc:
            message = " ".join(str(exc).split()) or type(exc).__name__
            raise click.UsageError(message) from exc
        except OSError as exc:  # a full disk, a read-only folder, a name too long: one line, exit code 1
            raise click.ClickException(os_error_text(exc)) from exc


def _task_description(task) -> str:
    """A random task in words, from its fields (train.evaluate.TASKS)."""
    disturbed = task.disturbance_probability
    when = "every episode" if disturbed >= 1.0 else f"{disturbed * 100:g} % of the episodes"
    return (f"random task: a set-point, helix, ellipse or figure-eight with random parameters, a start within "
            f"{task.position_offset:g} m of it; random gusts (and a Gaussian pulse in {task.pulse_probability * 100:g} % of "
            f"those) in {when}; --seed picks the episode")


@click.group(cls=QuadFLCGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="quadflc", prog_name="quadflc")
def main() -> None:
    """QuadFLC: the quadrotor of Medjghou, Slimane and Chafaa with its six-FLC Takagi-Sugeno cascade.

    Fly the paper's scenarios with the fuzzy controller (or a baseline), print tracking metrics and
    write paper-style figures (positions and angles against the reference, tracking errors,
    control inputs U1..U4, 3D path).
    """


@main.command("scenarios", short_help="List the scenarios and random tasks (name, duration, description).")
@click.option("--json", "as_json", is_flag=True, help="Print the list as JSON instead of a table.")
def scenarios_command(as_json: bool) -> None:
    """List what `quadflc fly` flies: the paper's scenarios (name, duration, disturbance window,
    description) and the random tasks (flown on the episode of `--seed`)."""
    rows = [{"name": s.name, "kind": "paper", "duration_s": s.duration, "disturbance_window_s": s.disturbance.active_window(),
             "description": s.description} for s in PAPER_SCENARIOS.values()]
    rows += [{"name": name, "kind": "random", "duration_s": task.duration, "disturbance_window_s": None,
              "description": _task_description(task)} for name, task in random_tasks().items()]
    if as_json:
        click.echo(json.dumps(json_safe(rows), indent=2))
        return
    table = Table(title="Scenarios (Section 5 of the paper) and random tasks", title_justify="left")
    table.add_column("name", no_wrap=True)
    table.add_column("duration (s)", justify="right")
    table.add_column("disturbance (s)", justify="right")
    table.add_column("description")
    for r in rows:
        window = r["disturbance_window_s"]
        window_text = ("random" if r["kind"] == "random" else "-") if window is None else f"{window[0]:g}-{window[1]:g}"
        table.add_row(r["name"], f"{r['duration_s']:g}", window_text, r["description"])
    console.print(table)


def _controller_help() -> str:
    names = "; ".join(f"'{k}': {v}" for k, v in CONTROLLERS.items())
    return f"Controller to fly. {names}."


@main.command("fly", short_help="Fly one scenario; print metrics, write figure/CSV/JSON.")
@scenario_argument
@click.option("--controller", default="flc", show_default=True, metavar="NAME|PATH", help=_controller_help())
@click.option("--gains", default=None, metavar="NAME",
              help="Gain set: with --controller flc one of baselines.fuzzy.gain_sets() ('paper', 'tuned', 'cmaes': "
                   "baselines/gain_sets/), with --controller pid one of baselines.pid.pid_gain_sets() ('pole-placement', "
                   "'cmaes': baselines/gain_sets/pid/). Default: the paper's gains, the pole placement.")
@params_option
@dt_option
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True,
              help="The episode of a random task (its trajectory, start and disturbance); the paper scenarios are deterministic.")
@click.option("--plot", type=OutputFile(figure=True), default=None, metavar="FILE",
              help="Write the paper-style figure of the flight (PNG, or another format matplotlib writes: .pdf, .svg, ...).")
@click.option("--csv", "csv_path", type=OutputFile(), default=None, metavar="FILE",
              help="Write the flight log, one row per time step (states, references, U commanded and applied, "
                   "desired angles; units in the column names, 7 significant digits).")
@click.option("--json", "json_path", type=OutputFile(), default=None, metavar="FILE",
              help="Write the metrics as JSON (SI units, angles in rad; *_deg keys in degrees; NaN as null).")
@click.option("--gif", "gif_path", type=OutputFile((".gif",)), default=None, metavar="FILE",
              help="Write an animated GIF of the flight (the env's 3D view, about 120 frames).")
def fly_command(scenario: str, controller: str, gains: str | None, params: str, dt: float, seed: int, plot: Path | None,
                csv_path: Path | None, json_path: Path | None, gif_path: Path | None) -> None:
    """Fly one SCENARIO (a paper scenario or a random task, see `quadflc scenarios`) and print its
    tracking metrics.

    RMSE per axis and of the position, maximum tilt, control effort, and for a set-point the
    settling time (2 % band; "not settled" if the axis is outside the band, or enters it only in
    the last 10 % of the flight) and overshoot of each axis; for a paper scenario its
    requirements (PASS/FAIL).  A flight that diverges stops there and is reported as diverged.
    """
    distinct_outputs(plot=plot, csv=csv_path, json=json_path, gif=gif_path)
    ctrl = resolve_controller(controller, gains)
    random_task = scenario not in PAPER_SCENARIOS
    note_compiling()
    with err_console.status(f"flying {scenario} with {ctrl.name}..."):
        log = fly(scenario, ctrl, params, dt, seed)
    what = f"{scenario} (seed {seed})" if random_task else scenario
    console.print(flight_metrics_table(log, f"{what}: {log.controller}, params {params}, dt {dt:g} s"))
    checks = check_requirements(log)
    if checks:
        console.print(requirements_table(checks, f"{scenario}: requirements (docs/fidelity.md, 'What the project measured')"))
    if json_path is not None:
        report = {"scenario": scenario, "controller": log.controller, "params": params, "dt": dt}
        if random_task:
            report["seed"] = seed
        report["metrics"] = log.metrics
        if checks:
            report["requirements"] = [c.as_dict() for c in checks]
        with writing_to("--json", json_path):
            write_json(json_path, report)
        err_console.print(f"metrics written to {json_path}", highlight=False)
    if csv_path is not None:
        with writing_to("--csv", csv_path):
            csv_path.parent.mkdir(parents=True, exist_ok=True)
            log.to_csv(csv_path)
        err_console.print(f"flight log written to {csv_path}", highlight=False)
    if plot is not None:
        from quad_env.plotting import plot_flight

        with writing_to("--plot", plot):
            plot_flight(log, plot, title=f"{what}: {log.controller} (params {params}, dt {dt:g} s)")
        err_console.print(f"figure written to {plot}", highlight=False)
    if gif_path is not None:
        from quadflc.gif import write_gif

        with err_console.status(f"drawing the animation of {scenario}..."), writing_to("--gif", gif_path):
            n = write_gif(ctrl, scenario, params, dt, gif_path, seed=seed)
        err_console.print(f"animation ({n} frames) written to {gif_path}", highlight=False)


@main.command("paper", short_help="Fly the four paper scenarios with the FLC; table, figures.")
@click.option("--out", "out_dir", type=OutputDir(), default="out", show_default=True,
              metavar="DIR", help="Directory for the figures and the metric files (created if missing).")
@params_option
@dt_option
def paper_command(out_dir: Path, params: str, dt: float) -> None:
    """Reproduce the paper's results: fly its four scenarios with the FLC (paper gains).

    Prints the metrics (RMSE x/y/z/position over the whole flight, max tilt, settling time of
    the slowest axis for the step, divergence) and the requirements of each scenario with the
    measured figure and PASS/FAIL (the step's final errors and settling, the helix's largest
    error from t = 5 s, the ellipse's RMSE over [10, 60] s, the disturbed ellipse's push and
    recovery: see quad_env.requirements), and writes, in DIR:

    \b
      <scenario>.png       a figure per scenario (the layout of Figs 5-15)
      paper-metrics.csv    every metric of every scenario, one row per scenario
      paper-metrics.json   the same, by scenario, with the requirement checks (SI units; *_deg keys in degrees)
    """
    from quad_env.plotting import plot_flight

    with writing_to("--out", out_dir):
        out_dir.mkdir(parents=True, exist_ok=True)
    ctrl = resolve_controller("flc")
    note_compiling()
    results: dict[str, dict] = {}
    checks = []
    with progress("quadflc paper", total=len(PAPER_RUN), unit="scenarios", transient=True) as bar:
        for scenario in PAPER_RUN:
            bar.describe(f"flying {scenario}")
            log = fly(scenario, ctrl, params, dt)
            bar.describe(f"plotting {scenario}")
            with writing_to("--out", out_dir):
                plot_flight(log, out_dir / f"{scenario}.png", title=f"{scenario}: FLC, paper gains (params {params}, dt {dt:g} s)")
            results[scenario] = log.metrics
            checks += check_requirements(log)
            bar.advance()
    console.print(scenarios_metrics_table(results, f"Paper scenarios: FLC (paper gains), params {params}, dt {dt:g} s"))
    console.print(requirements_table(checks, "Requirements (docs/fidelity.md, 'What the project measured'; RMSE above is over the whole flight)"))
    meta = {"controller": ctrl.name, "gains": ctrl.gains.name, "params": params, "dt": dt}
    by_scenario = {s: {**m, "requirements": [c.as_dict() for c in checks if c.scenario == s]} for s, m in results.items()}
    with writing_to("--out", out_dir):
        write_rows_csv(out_dir / "paper-metrics.csv", [{"scenario": s, **meta, **m} for s, m in results.items()])
        write_json(out_dir / "paper-metrics.json", {**meta, "scenarios": by_scenario})
    err_console.print(f"wrote {len(results)} figures, paper-metrics.csv and paper-metrics.json to {out_dir}/", highlight=False)


from quadflc.bench_cmd import bench_command  # noqa: E402

main.add_command(bench_command)


from quadflc.compare import compare_command  # noqa: E402 - commands register after the group is defined
from quadflc.sweep import sweep_command  # noqa: E402
from quadflc.train import train_command  # noqa: E402
from quadflc.tune import tune_command  # noqa: E402

main.add_command(train_command)
main.add_command(tune_command)
main.add_command(compare_command)
main.add_command(sweep_command)

if __name__ == "__main__":
    main(prog_name="quadflc")
