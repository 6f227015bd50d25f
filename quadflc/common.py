"""What every ``quadflc`` subcommand shares: name resolution that fails as a one-line usage error
(exit code 2), the common options, flying with a compile note, and the metric tables and files.

A command module (``quadflc/<name>.py``) imports from here, never from :mod:`quadflc.cli`, which
imports the command modules (so there is no import cycle).
"""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import click
from rich import box
from rich.console import Console
from rich.table import Table

from quad_env._validation import unknown_name_message
from quad_env.params import PRESETS
from quad_env.scenarios import PAPER_SCENARIOS
from quad_env.simulate import FlightLog, simulate
from quad_env.stability import DT_REJECT, DT_STABLE_MAX, UnstableStepWarning


def _console(stderr: bool = False) -> Console:
    c = Console(stderr=stderr)
    if not c.is_terminal and "COLUMNS" not in os.environ:
        c.width = 120  # piped or captured output: rich's default of 80 columns would fold the tables
    return c


#: results go to stdout, notes and progress to stderr (so ``quadflc ... > file`` keeps only results)
console = _console()
err_console = _console(stderr=True)

#: ``--controller`` names and what they fly
CONTROLLERS = {
    "flc": "the paper's six-FLC Takagi-Sugeno cascade (baselines.fuzzy.FLCCascade; --gains picks its gain set)",
    "pid": "the cascade PID baseline with the same structure (baselines.pid.PIDCascade)",
    "PATH": "a trained PPO model (.zip with its metadata .json beside it, e.g. baselines/models/ppo_gains.zip), "
            "flown in its own env mode; it runs pickled code, so only your own or shipped models",
}


def resolve_controller(name: str, gains: str | None = None):
    """The controller object for ``--controller NAME`` (and ``--gains``, FLC only).

    ``NAME`` is ``flc``, ``pid`` or the path of a trained model (``.zip`` with its metadata JSON
    beside it, see :mod:`train.models`); a name wins over a path.  A model's metadata is checked
    (control mode, observation and action sizes) before SB3 opens the zip; the result is a
    :class:`quadflc.model_controller.ModelController`, which :func:`fly` flies in its own env mode.
    Raises :class:`click.BadParameter` (a one-line usage error, exit code 2) for an unknown name,
    a missing model or metadata file, or a model that does not fit this version's env.
    """
    if name == "flc":
        from baselines.fuzzy import FLCCascade, gain_sets

        sets = gain_sets()
        if gains is not None and gains not in sets:
            raise click.BadParameter(unknown_name_message("gain set", gains, sets), param_hint="'--gains'")
        return FLCCascade(gains)
    if gains is not None:
        raise click.BadParameter(f"--gains names an FLC gain set; it does not apply to --controller {name!r}",
                                 param_hint="'--gains'")
    if name == "pid":
        from baselines.pid import PIDCascade

        return PIDCascade()
    if looks_like_path(name):
        return resolve_model(name)
    names = {k: v for k, v in CONTROLLERS.items() if k != "PATH"}
    raise click.BadParameter(unknown_name_message("controller", name, names) + " (or the path of a model .zip)",
                             param_hint="'--controller'")


def looks_like_path(name: str) -> bool:
    return name.endswith((".zip", ".json")) or os.sep in name or "/" in name or Path(name).exists()


def resolve_model(path_text: str):
    """A :class:`ModelController` for the model at ``path_text``, or a one-line usage error."""
    from train.models import check_metadata, read_metadata

    path = Path(path_text)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")

    def bad(message: str) -> click.BadParameter:
        return click.BadParameter(" ".join(str(message).split()), param_hint="'--controller'")

    if not path.is_file():
        raise bad(f"no model file {path}")
    try:
        meta = read_metadata(path)
        check_metadata(meta, path, None)
    except FileNotFoundError as exc:
        raise bad(str(exc)) from exc
    except (ValueError, AttributeError, TypeError) as exc:  # mismatched, or not a QuadFLC metadata JSON at all
        raise bad(f"{path}: {exc}" if str(path) not in str(exc) else str(exc)) from exc
    from quadflc.model_controller import ModelController

    try:
        return ModelController(path)
    except Exception as exc:  # noqa: BLE001 - a corrupt zip: SB3 raises many kinds; report it as one line
        raise bad(f"{path}: cannot load the model ({type(exc).__name__}: {exc})") from exc


def check_scenario(ctx: click.Context | None, param: click.Parameter | None, value: str) -> str:
    """Click callback: a registered scenario name, else a usage error suggesting the closest."""
    if value not in PAPER_SCENARIOS:
        raise click.BadParameter(unknown_name_message("scenario", value, PAPER_SCENARIOS))
    return value


def scenario_argument(f: Callable) -> Callable:
    return click.argument("scenario", metavar="SCENARIO", callback=check_scenario)(f)


def params_option(f: Callable) -> Callable:
    return click.option("--params", "params", type=click.Choice(sorted(PRESETS)), default="paper", show_default=True,
                        help="Vehicle parameter preset: 'paper' (the printed Eq. 13 coefficients) or 'consistent' "
                             "(coefficients derived from one physical parameter set).")(f)


def dt_option(f: Callable) -> Callable:
    return click.option("--dt", type=click.FloatRange(0.0, DT_REJECT, min_open=True), default=0.01, show_default=True,
                        metavar="SECONDS",
                        help=f"Control and integration step (s). Stable for dt <= {DT_STABLE_MAX}; "
                             f"up to {DT_REJECT} is allowed with a warning.")(f)


def core_needs_compiling() -> bool:
    """Whether the first flight will compile the numba core (no on-disk cache yet).  Best effort:
    numba exposes no public query, so an unexpected layout counts as "compiling"."""
    from quad_env.core import rollout_serial

    if rollout_serial.signatures:
        return False
    try:
        return not Path(rollout_serial._cache._cache_file._index_path).exists()
    except AttributeError:
        return True


def note_compiling() -> None:
    if core_needs_compiling():
        err_console.print("[dim]compiling the core (first run only)...[/dim]")


def fly(scenario: str, controller, params: str, dt: float) -> FlightLog:
    """:func:`quad_env.simulate` (or a model controller's own ``fly``), with a dt warning as a one-line note and errors as usage errors."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnstableStepWarning)
        try:
            if hasattr(controller, "fly"):  # a trained model: flown in its env (quadflc.model_controller)
                log = controller.fly(scenario, params=params, dt=dt)
            else:
                log = simulate(scenario, controller, params=params, dt=dt)
        except ValueError as exc:
            raise click.UsageError(str(exc)) from exc
    for w in caught:
        if issubclass(w.category, UnstableStepWarning):
            err_console.print(f"[yellow]warning:[/yellow] {w.message}", highlight=False)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return log


def json_safe(value):
    """NaN and infinities become None (JSON has no NaN); numpy scalars become Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(data), indent=2) + "\n")


def write_rows_csv(path: Path, rows: Iterable[Mapping]) -> None:
    """One row per mapping; the columns are the union of the keys in order of appearance."""
    rows = [json_safe(r) for r in rows]
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, restval="")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: "" if v is None else v for k, v in r.items()})


def fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}"


def slowest_settling(metrics: Mapping) -> float | None:
    """The largest settling time over x, y, z, psi (NaN: never settled); None for a tracking run."""
    values = [metrics[k] for k in ("settling_time_x", "settling_time_y", "settling_time_z", "settling_time_psi") if k in metrics]
    if not values:
        return None
    return math.nan if any(v is None or not math.isfinite(v) for v in values) else max(values)


def settling_text(value: float | None) -> str:
    """``-`` for a tracking run (no settling time), ``never`` for a set-point not reached."""
    if value is None:
        return "-"
    return "never" if not math.isfinite(value) else f"{value:.2f}"


def diverged_text(metrics: Mapping) -> str:
    return f"at {metrics['diverged_at']:.2f} s" if metrics.get("diverged") else "no"


def flight_metrics_table(log: FlightLog, title: str) -> Table:
    """The metrics of one flight, one row per metric (psi in degrees)."""
    m = log.metrics
    table = Table(title=title, title_justify="left", min_width=len(title))
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_column("unit")
    rows = [("RMSE x", m["rmse_x"], "m"), ("RMSE y", m["rmse_y"], "m"), ("RMSE z", m["rmse_z"], "m"),
            ("RMSE position", m["rmse_position"], "m"), ("RMSE psi", math.degrees(m["rmse_psi"]), "deg"),
            ("max position error", m["max_position_error"], "m"), ("max tilt", m["max_tilt_deg"], "deg"),
            ("control effort", m["effort"], "norm. s")]  # fmt: skip
    for axis in ("x", "y", "z", "psi"):
        if f"settling_time_{axis}" in m:
            rows.append((f"settling time {axis} (2 %)", settling_text(m[f"settling_time_{axis}"]), "s"))
    for axis in ("x", "y", "z", "psi"):
        if f"overshoot_{axis}" in m:
            rows.append((f"overshoot {axis}", m[f"overshoot_{axis}"], "%"))
    for name, value, unit in rows:
        table.add_row(name, value if isinstance(value, str) else fmt(value), unit)
    table.add_row("diverged", diverged_text(m), "")
    return table


def scenarios_metrics_table(results: Mapping[str, Mapping], title: str,
                            caption: str | None = "settling: 2 % band, slowest of x, y, z, psi (set-points only)") -> Table:
    """One row per scenario: RMSE x/y/z/position, max tilt, settling time (set-points), divergence."""
    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False, caption=caption,
                  caption_justify="left")
    table.add_column("scenario", overflow="fold")
    for name in ("RMSE x\n(m)", "RMSE y\n(m)", "RMSE z\n(m)", "RMSE pos\n(m)", "max tilt\n(deg)", "settling\n(s)"):
        table.add_column(name, justify="right", min_width=5)  # numbers never wrap; a narrow terminal folds names
    table.add_column("diverged", min_width=7)
    for scenario, m in results.items():
        table.add_row(scenario, fmt(m["rmse_x"]), fmt(m["rmse_y"]), fmt(m["rmse_z"]), fmt(m["rmse_position"]),
                      fmt(m["max_tilt_deg"], 2), settling_text(slowest_settling(m)), diverged_text(m))
    return table
