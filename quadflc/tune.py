"""``quadflc tune SPACE``: CMA-ES tunes the FLC's or the PID's gains (see :mod:`train.cmaes`)."""

from __future__ import annotations

import shlex
from pathlib import Path

import click

from quadflc.common import OutputDir, OutputFile, console, err_console, os_error_text, writing_to
from train.limits import MAX_EVAL_EPISODES

SPACES = ("flc", "flc-inputs", "pid", "pid-bandwidths")
#: the most candidates of a generation (each holds a gain set and its episodes' results)
MAX_POPSIZE = 10_000
BUDGETS = ("tiny", "small", "default")


def command_line(space: str, **options) -> str:
    """The ``quadflc tune`` command that reproduces a run: SPACE and the options given."""
    parts = ["quadflc", "tune", space]
    for key, value in options.items():
        if value is True:
            parts.append(f"--{key.replace('_', '-')}")
        elif value not in (None, False):
            parts += [f"--{key.replace('_', '-')}", str(value)]
    return shlex.join(parts)


@click.command("tune", short_help="CMA-ES tunes the FLC's or the PID's gains; seeded, resumable.")
@click.argument("space", type=click.Choice(SPACES))
@click.option("--budget", type=click.Choice(BUDGETS), default="default", show_default=True,
              help="Tuning episodes, popsize, generations: tiny 4/4/3, small 16/8/10, default 256/12/40.")
@click.option("--episodes", type=click.IntRange(1, MAX_EVAL_EPISODES), default=None,
              help="Tuning episodes per evaluation (overrides --budget).")
@click.option("--popsize", type=click.IntRange(2, MAX_POPSIZE), default=None, help="Candidates per generation (overrides --budget).")
@click.option("--generations", type=click.IntRange(1), default=None, help="Generations (overrides --budget).")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of CMA-ES.")
@click.option("--run-dir", type=OutputDir(), default=None,
              help="Run folder: config.json, generations.jsonl, gain_set.json (default runs/cmaes-SPACE-sSEED).")
@click.option("--resume", is_flag=True, help="Continue the run in the run folder (the same SPACE, budget and seed).")
@click.option("--out", type=OutputFile((".json",)), default=None, metavar="FILE",
              help="Also write the gain set here (baselines/gain_sets/NAME.json for the FLC, baselines/gain_sets/pid/NAME.json for the PID).")
@click.option("--name", default="cmaes", show_default=True, help="The gain set's name.")
def tune_command(space: str, budget: str, episodes: int | None, popsize: int | None, generations: int | None, seed: int,
                 run_dir: Path | None, resume: bool, out: Path | None, name: str) -> None:
    """Tune SPACE with CMA-ES on the training distribution (random tasks, randomised vehicle,
    seeds 3000000..): 'flc' the paper FLC's output gains GU, 'flc-inputs' also its input gains,
    'pid' the PID's Kp, Ki, Kd per loop group, 'pid-bandwidths' its four bandwidths.

    The objective is the mean failure-charged position ISE plus 0.01 x effort.  Every generation
    is logged to the run folder (one run at a time: a second one is refused while it is locked);
    Ctrl-C loses at most the generation in progress and --resume continues bit-identically.  The result is checked on 200 held-out episodes (the comparison's)
    and the paper scenarios, and written with its provenance to RUN_DIR/gain_set.json (and --out).
    """
    from train.cmaes import config_from, default_run_dir, run, summary_line
    from train.progress import progress
    from train.rundir import RunDirInUseError, RunLock

    config = config_from(space, budget, episodes, popsize, generations, seed)
    folder = run_dir or default_run_dir(config)
    command = command_line(space, budget=None if budget == "default" else budget, episodes=episodes, popsize=popsize,
                           generations=generations, seed=seed or None, run_dir=run_dir, out=out, name=None if name == "cmaes" else name)
    try:
        if out is not None:
            with writing_to("--out", out):
                out.parent.mkdir(parents=True, exist_ok=True)
        with RunLock(folder), progress(f"CMA-ES on {space}", config.budget.generations, unit="generations") as bar:

            def advance(record: dict) -> None:
                bar.advance(1)
                bar.describe(f"best of generation {min(record['fitness']):.4f}")

            result = run(config, folder, resume=resume, out=out, name=name, command=command, on_generation=advance)
    except KeyboardInterrupt:
        err_console.print(f"interrupted: the finished generations are in {folder}/; --resume continues", highlight=False)
        raise SystemExit(130) from None
    except RunDirInUseError as exc:
        raise click.ClickException(str(exc)) from exc
    except OSError as exc:  # a read-only or full run folder (or --out)
        raise click.ClickException(os_error_text(exc)) from exc
    console.print(summary_line(result), highlight=False)
    err_console.print(f"gain set written to {folder}/gain_set.json" + (f" and {out}" if out is not None else ""), highlight=False)
