"""What every ``quadflc`` subcommand shares: name resolution that fails as a one-line usage error
(exit code 2), the output-path types that refuse a path before anything is flown, the common
options, flying with a compile note, and the metric tables and files.

A command module (``quadflc/<name>.py``) imports from here, never from :mod:`quadflc.cli`, which
imports the command modules (so there is no import cycle).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
import os
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path

import click
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from quad_env._files import atomic_write_text
from quad_env._validation import unknown_name_message
from quad_env.params import PRESETS
from quad_env.requirements import RequirementCheck
from quad_env.scenarios import PAPER_SCENARIOS
from quad_env.simulate import FlightLog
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
            "flown in its own env mode (loaded as data: nothing in the file is run)",
}


def resolve_controller(name: str, gains: str | None = None):
    """The controller object for ``--controller NAME`` (and ``--gains``, FLC only).

    ``NAME`` is ``flc``, ``pid`` or the path of a trained model (``.zip`` with its metadata JSON
    beside it, see :mod:`train.models`); a name wins over a path.  A model's metadata is checked
    (control mode, observation and action sizes) before the model is loaded; the result is a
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
    if name == "pid":
        from baselines.pid import PIDCascade, pid_gain_sets

        sets = pid_gain_sets()
        if gains is not None and gains not in sets:
            raise click.BadParameter(unknown_name_message("PID gain set", gains, sets), param_hint="'--gains'")
        return PIDCascade(gains)
    if gains is not None:
        raise click.BadParameter(f"--gains names an FLC or PID gain set; it does not apply to --controller {name!r}",
                                 param_hint="'--gains'")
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


def random_tasks() -> dict:
    """The named random tasks (:data:`train.evaluate.TASKS`: ``random``, ``random-disturbed``), by name."""
    from train.evaluate import TASKS

    return TASKS


def check_scenario(ctx: click.Context | None, param: click.Parameter | None, value: str) -> str:
    """Click callback: a paper scenario or a random task, else a usage error listing them all
    and suggesting the closest."""
    names = [*PAPER_SCENARIOS, *random_tasks()]
    if value not in names:
        raise click.BadParameter(unknown_name_message("scenario", value, names))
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


#: the longest file name and path most file systems take (bytes): POSIX's NAME_MAX and PATH_MAX of Linux
NAME_MAX = 255
PATH_MAX = 4096


def name_problem(path: Path) -> str | None:
    """Why ``path`` is not a name a file system takes (a part over NAME_MAX bytes, the whole over
    PATH_MAX), or None.  (Asked before anything touches the path: the OS refuses such a name with
    ENAMETOOLONG even to look it up.)"""
    encoded = os.fsencode(path)
    if len(encoded) >= PATH_MAX:
        return f"the path is {len(encoded):,} bytes long; at most {PATH_MAX - 1:,} are allowed"
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            return f"the name {part[:40]}... is {size} bytes long; a file or folder name has at most {NAME_MAX}"
    return None


def os_error_text(exc: OSError) -> str:
    """An OSError as one line: ``FILE: No space left on device``."""
    name = exc.filename
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{name}: {reason}" if name is not None else reason


def output_problem(path: Path, directory: bool) -> str | None:
    """Why ``path`` cannot be written as a file (``directory`` False) or used as a directory
    (True), or None: an existing path must be of the right kind and writable; a missing one needs
    its nearest existing ancestor to be a writable directory (its parents are created)."""
    if str(path) == "":
        return "the path is empty"
    problem = name_problem(path)
    if problem is not None:
        return problem
    if path.exists():
        if directory and not path.is_dir():
            return f"{path} is a file, not a directory"
        if not directory and path.is_dir():
            return f"{path} is a directory; give a file name"
        if not os.access(path, os.W_OK | (os.X_OK if directory else 0)):
            return f"{path} is not writable"
        return None
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"cannot create {path.parent}: {ancestor} is a file, not a directory"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"cannot create {path}: {ancestor} is not writable"
    return None


class OutputFile(click.ParamType):
    """A file a command writes, checked when the command line is parsed (before anything is
    flown or trained): not a directory, its directory creatable and writable, and with
    ``suffixes`` (lower case, with the dot) or the figure formats of matplotlib (``figure``)
    one of those extensions."""

    name = "file"

    def __init__(self, suffixes: tuple[str, ...] = (), figure: bool = False) -> None:
        self.suffixes = tuple(suffixes)
        self.figure = figure

    def allowed_suffixes(self) -> tuple[str, ...]:
        if self.figure:
            from matplotlib.backend_bases import FigureCanvasBase

            return tuple(f".{k}" for k in sorted(FigureCanvasBase.get_supported_filetypes()))
        return self.suffixes

    def convert(self, value, param, ctx) -> Path:
        text = os.path.expanduser(str(value))
        path = Path(text)
        if text.endswith(("/", os.sep)):
            self.fail(f"{value!r} names a directory; give a file name", param, ctx)
        problem = output_problem(path, directory=False)
        if problem is not None:
            self.fail(problem, param, ctx)
        allowed = self.allowed_suffixes()
        if allowed and path.suffix.lower() not in allowed:
            self.fail(f"{value!r} must end in one of {', '.join(allowed)}", param, ctx)
        return path


class OutputDir(click.ParamType):
    """A directory a command writes into (created if missing), checked when the command line is
    parsed: an existing path must be a writable directory, else its nearest existing ancestor must be."""

    name = "directory"

    def convert(self, value, param, ctx) -> Path:
        path = Path(os.path.expanduser(str(value)))
        problem = output_problem(path, directory=True)
        if problem is not None:
            self.fail(problem, param, ctx)
        return path


def distinct_outputs(**paths: Path | None) -> None:
    """A usage error if two output options name the same file (one would overwrite the other)."""
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = path.resolve()
        if key in seen:
            raise click.UsageError(f"--{seen[key]} and --{option} name the same file {path}; give each its own")
        seen[key] = option


@contextlib.contextmanager
def writing_to(option: str, path: Path) -> Iterator[None]:
    """An OSError while writing ``path`` (a disk full, a permission the checks could not see)
    becomes a one-line usage error naming ``option``."""
    try:
        yield
    except OSError as exc:
        raise click.BadParameter(f"cannot write {path}: {exc.strerror or exc}", param_hint=f"'{option}'") from exc


class _ConsoleNotice(logging.Handler):
    """Shows the library's compile notice (logger ``"quad_env"``, see :mod:`quad_env._numba_cache`)
    on :data:`err_console`, above a running status spinner."""

    def emit(self, record: logging.LogRecord) -> None:
        err_console.print(f"[dim]{escape(record.getMessage())}[/dim]", highlight=False, soft_wrap=True)


def note_compiling() -> None:
    """Show the library's one-line compile notice, printed when the compiled core is first compiled
    in this process (a cache miss), on the CLI's stderr console; so the command and the library
    never both say it.  Nothing is shown when the core is cached.  A logging configuration of the
    caller's own (a handler for ``"quad_env"`` or the root logger) is left to show it instead."""
    logger = logging.getLogger("quad_env")
    if not logger.hasHandlers():
        logger.addHandler(_ConsoleNotice())


def flight_contender(controller):
    """The :class:`train.evaluate.Contender` that flies ``controller`` in the env: the FLC in a
    ``"gains"`` env (its gains as the env's base gains, the zero action), the PID in a
    ``"direct"`` env with :class:`baselines.policies.PIDPolicy`.  (A trained model brings its own
    env and flight: :class:`quadflc.model_controller.ModelController`.)"""
    from baselines.fuzzy import FLCCascade
    from baselines.pid import PIDCascade
    from baselines.policies import FLCPolicy, PIDPolicy
    from train.evaluate import Contender

    if isinstance(controller, FLCCascade):
        kwargs = {"control": "gains", "base_gains": controller.gains, "membership_reading": controller.reading,
                  "thrust_floor": controller.thrust_floor, "tilt_limit_deg": controller.tilt_limit_deg}
        return Contender(controller.name, kwargs, FLCPolicy)
    if isinstance(controller, PIDCascade):
        return Contender(controller.name, {"control": "direct"}, lambda env: PIDPolicy(env, controller.pid_gains))
    raise TypeError(f"controller must be an FLCCascade or a PIDCascade, got {type(controller).__name__}")


def fly(scenario: str, controller, params: str, dt: float, seed: int = 0) -> FlightLog:
    """Fly ``scenario`` with ``controller``, a dt warning shown as a one-line note.

    Every flight is :func:`train.evaluate.record_flight`, the loop the comparison scores (a paper
    scenario is deterministic; a random task (:func:`random_tasks`) is the episode of ``seed``): the
    FLC and the PID through :func:`flight_contender`, a trained model through its own ``fly``
    (the same recorder, in the model's env).  Errors of the library (ValueError, TypeError) pass
    through: ``quadflc``'s group turns them into one-line usage errors."""
    from train.evaluate import Episode, record_flight

    paper = scenario in PAPER_SCENARIOS
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnstableStepWarning)
        if hasattr(controller, "fly"):  # a trained model: flown in its env (quadflc.model_controller)
            log = controller.fly(scenario, params=params, dt=dt, seed=seed)
        else:
            log = record_flight(flight_contender(controller), Episode(scenario, seed, params), {"dt": dt})
            log.metrics.pop("env_metrics", None)
    if not paper:
        log.metrics["seed"] = seed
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
    """``data`` as JSON in ``path``, atomically (a reader never sees half a file)."""
    atomic_write_text(path, json.dumps(json_safe(data), indent=2) + "\n")


def write_rows_csv(path: Path, rows: Iterable[Mapping]) -> None:
    """One row per mapping; the columns are the union of the keys in order of appearance."""
    rows = [json_safe(r) for r in rows]
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=columns, restval="")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: "" if v is None else v for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())  # (a reader never sees half a file)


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
    """``-`` for a tracking run (no settling time), ``not settled`` for a set-point axis that did
    not settle within the flight (NaN, see :func:`quad_env.simulate.compute_metrics`)."""
    if value is None:
        return "-"
    return "not settled" if not math.isfinite(value) else f"{value:.2f}"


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


def requirement_value_text(check: RequirementCheck, value: float) -> str:
    """A requirement's figure in the unit docs/fidelity.md uses: cm for positions, deg for angles."""
    if not math.isfinite(value):
        return "not settled" if check.unit == "s" else "-"
    if check.unit == "m":
        return f"{value * 100:.2f} cm"
    if check.unit == "rad":
        return f"{math.degrees(value):.3f} deg"
    return f"{value:.2f} {check.unit}"


def requirements_table(checks: Iterable[RequirementCheck], title: str) -> Table:
    """One row per requirement check: scenario, requirement, measured, bound, PASS/FAIL."""
    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False)
    table.add_column("scenario", overflow="fold")
    table.add_column("requirement", overflow="fold")
    table.add_column("measured", justify="right", no_wrap=True)
    table.add_column("bound", justify="right", no_wrap=True)
    table.add_column("result", no_wrap=True)
    previous = None
    for c in checks:
        bound = ("> " if c.at_least else "< ") + requirement_value_text(c, c.limit)
        result = "[green]PASS[/green]" if c.passed else "[red]FAIL[/red]"
        table.add_row(c.scenario if c.scenario != previous else "", c.requirement, requirement_value_text(c, c.measured), bound,
                      result)
        previous = c.scenario
    return table
