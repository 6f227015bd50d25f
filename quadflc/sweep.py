"""``quadflc sweep CONFIG.yml``: a Ray Tune sweep of QuadFLC training (see :mod:`train.sweep`)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import click

from quadflc.common import console, err_console


@click.command("sweep", short_help="Ray Tune sweep (PPO hyperparameters or FLC gain sets); ranked table, best config.")
@click.argument("config", type=click.Path(dir_okay=False, exists=True, path_type=Path))
@click.option("--storage", type=click.Path(file_okay=False, path_type=Path), default=Path("runs/sweeps"), show_default=True,
              help="Directory of the experiments (the sweep's goes in STORAGE/NAME).")
@click.option("--address", default=None, metavar="ADDRESS",
              help="Ray cluster to run on ('auto': the cluster this machine belongs to; ray://HOST:10001). Default: a local Ray.")
@click.option("--num-cpus", type=click.IntRange(1), default=None, help="CPUs of the local Ray (default: all). Not with --address.")
@click.option("--resume", is_flag=True,
              help="Continue the interrupted sweep in STORAGE/NAME (Tuner.restore). This unpickles Ray's saved state "
                   "(tuner.pkl), which can run code: resume only your own sweeps (trusted input); a folder owned by "
                   "another user or writable by others is refused.")
def sweep_command(config: Path, storage: Path, address: str | None, num_cpus: int | None, resume: bool) -> None:
    """Run the sweep described in CONFIG (train/sweeps/*.yml): search space, searcher (Optuna TPE,
    CMA-ES, random or grid) and scheduler (ASHA or FIFO).

    Each trial trains PPO with the project's training code (or scores an FLC gain set) and is
    scored on held-out episodes by train/evaluate.py (metric: mean ise_position).  Writes, in
    STORAGE/NAME: Tune's experiment, results.md and results.csv (trials ranked), and
    best_hyperparams.yml (a hyperparameter file keyed by mode) or best_gains.json (a gain set).
    Exits with code 1 when every trial failed.
    """
    if address is not None and num_cpus is not None:
        raise click.UsageError("--num-cpus sizes a local Ray; a cluster (--address) has its own CPUs")
    from train.sweep import SweepSpec, experiment_folder, run_sweep

    try:  # (the whole file is checked, against the env and PPO, before Ray starts)
        spec = SweepSpec.from_yaml(config)
        experiment_folder(spec, storage)
    except (ValueError, TypeError) as exc:
        raise click.BadParameter(" ".join(str(exc).split()), param_hint="'CONFIG'") from exc
    if importlib.util.find_spec("ray") is None:
        raise click.ClickException("quadflc sweep needs Ray; install the extra: pip install -e '.[ray]' "
                                   "(in its own venv: ray pins gymnasium 1.2.2)")
    try:
        result = run_sweep(spec, storage, address=address, resume=resume, num_cpus=num_cpus)
    except (FileExistsError, FileNotFoundError) as exc:
        raise click.UsageError(str(exc)) from exc
    except PermissionError as exc:
        raise click.ClickException(str(exc)) from exc
    console.print(result.files["table_md"].read_text(), markup=False, highlight=False)
    for key, path in result.files.items():
        err_console.print(f"{key}: {path}", highlight=False)
    if result.all_failed:
        raise click.ClickException(result.failure_summary())
