"""``quadflc train MODE``: train PPO on QuadFLC-v0 (see :mod:`train.ppo`)."""

from __future__ import annotations

from pathlib import Path

import click
import yaml

from quad_env._files import loads_json
from quadflc.common import OutputDir, err_console, os_error_text
from train.limits import MAX_EVAL_EPISODES

MODES = ("gains", "residual", "direct", "rates")


@click.command("train", short_help="Train PPO (gains, residual, direct or rates mode); checkpoints, resume.")
@click.argument("mode", type=click.Choice(MODES), required=False)
@click.option("--timesteps", type=click.IntRange(1), default=None, help="Env-step budget (default: train/hyperparams/ppo.yml).")
@click.option("--num-envs", type=click.IntRange(1), default=None, help="Envs stepped together (default: the hyperparameter file).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of PPO and of the training envs.")
@click.option("--run-dir", type=OutputDir(), default=None,
              help="Directory of the run (default runs/ppo-MODE-sSEED).")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
              metavar="RUN_DIR", help="Continue RUN_DIR from its latest checkpoint (same total budget); MODE is read from it.")
@click.option("--eval-freq", type=click.IntRange(0), default=50_000, show_default=True, help="Held-out evaluation every N env steps.")
@click.option("--eval-episodes", type=click.IntRange(0, MAX_EVAL_EPISODES), default=32, show_default=True,
              help="Held-out episodes per evaluation (fixed seeds, apart from the comparison's).")
@click.option("--checkpoint-freq", type=click.IntRange(0), default=100_000, show_default=True, help="Checkpoint every N env steps.")
@click.option("--keep-checkpoints", type=click.IntRange(1), default=3, show_default=True,
              help="Checkpoints kept: the newest N and the one of the best held-out evaluation.")
@click.option("--env-kwargs", default="{}", metavar="JSON", help="QuadFLC-v0 kwargs overriding the hyperparameter file (JSON).")
@click.option("--hyperparams", "hyperparams_file", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              metavar="FILE", help="Hyperparameter file keyed by mode (default train/hyperparams/ppo.yml; e.g. a sweep's "
                                   "best_hyperparams.yml).")
@click.option("--no-progress", is_flag=True, help="No progress (a bar on a terminal, else a line every 10 % and 30 s, on stderr).")
def train_command(mode: str | None, timesteps: int | None, num_envs: int | None, seed: int, run_dir: Path | None,
                  resume_dir: Path | None, eval_freq: int, eval_episodes: int, checkpoint_freq: int, keep_checkpoints: int,
                  env_kwargs: str, hyperparams_file: Path | None, no_progress: bool) -> None:
    """Train SB3 PPO in MODE: 'gains' (PPO schedules the FLC's output gains), 'residual' (PPO
    corrects the FLC's outputs), 'direct' (PPO outputs U1..U4) or 'rates' (PPO commands the
    collective thrust and the attitude rates).

    The config, the hyperparameters, --env-kwargs and their resource bounds are checked before
    the run directory is created; it is then locked for the run's life (one writer per run).  It
    gets the config, hyperparameters, seed, versions and this command line, checkpoints without
    pickles (the newest --keep-checkpoints and the best), TensorBoard logs
    (tb/), evaluations.csv, and model.zip + model.json.  Ctrl-C during training saves model.zip
    before exiting; --resume RUN_DIR continues from the latest checkpoint.
    """
    from train.config import TrainConfig
    from train.limits import check_run_resources
    from train.ppo import RUN_FILE_BYTES, RunSetupError, TrainingInterrupted, resume, train
    from train.rundir import RunDirInUseError

    config = None
    try:
        if resume_dir is not None:
            path = resume(resume_dir)
        else:
            if mode is None:
                raise click.UsageError("give a MODE (gains, residual, direct, rates) or --resume RUN_DIR")
            if hyperparams_file is not None and hyperparams_file.stat().st_size > RUN_FILE_BYTES:
                raise click.BadParameter(f"{hyperparams_file} is {hyperparams_file.stat().st_size:,} bytes; a hyperparameter file "
                                         f"has at most {RUN_FILE_BYTES:,}", param_hint="'--hyperparams'")
            try:
                overrides = loads_json(env_kwargs, "")
            except ValueError as exc:
                raise click.BadParameter(str(exc).strip(), param_hint="'--env-kwargs'") from exc
            if not isinstance(overrides, dict):
                raise click.BadParameter(f"must be a JSON object of QuadFLC-v0 kwargs, got {env_kwargs}", param_hint="'--env-kwargs'")
            try:
                config = TrainConfig(mode=mode, total_timesteps=timesteps, num_envs=num_envs, seed=seed,
                                     run_dir=run_dir or Path(f"runs/ppo-{mode}-s{seed}"), eval_freq=eval_freq,
                                     eval_episodes=eval_episodes, checkpoint_freq=checkpoint_freq,
                                     keep_checkpoints=keep_checkpoints, env_kwargs=overrides, progress_bar=not no_progress,
                                     **({} if hyperparams_file is None else {"hyperparams_file": hyperparams_file}))
                hp = config.hyperparams()  # refused here, before the run directory exists
                check_run_resources(config, hp, f"hyperparameters of mode {mode!r}")
            except yaml.YAMLError as exc:
                raise click.BadParameter(f"{config.hyperparams_file}: not a hyperparameter file ({' '.join(str(exc).split())})",
                                         param_hint="'--hyperparams'") from exc
            except (ValueError, TypeError) as exc:
                raise click.UsageError(" ".join(str(exc).split())) from exc
            path = train(config)
    except TrainingInterrupted as exc:
        err_console.print(f"interrupted: the model so far is saved as {exc.model_path}", highlight=False)
        raise SystemExit(130) from None
    except KeyboardInterrupt:
        err_console.print(interrupted_message(resume_dir or (config.run_dir if config is not None else None)), highlight=False)
        raise SystemExit(130) from None
    except (FileExistsError, FileNotFoundError, RunSetupError) as exc:
        raise click.UsageError(str(exc)) from exc
    except RunDirInUseError as exc:
        raise click.ClickException(str(exc)) from exc
    except OSError as exc:  # a full disk, a read-only run folder
        raise click.ClickException(os_error_text(exc)) from exc
    click.echo(str(path))


def interrupted_message(run_dir: Path | None) -> str:
    """What a Ctrl-C outside training (during the set-up, or a second one while the model was being
    saved) left in ``run_dir``: said from what is there, not assumed."""
    from train.ppo import latest_checkpoint

    if run_dir is None or not (Path(run_dir) / "config.json").exists():
        return "interrupted before training started: no model was saved"
    latest = latest_checkpoint(Path(run_dir))
    model = Path(run_dir) / "model.zip"
    saved = f"{model} (from an earlier save) is kept; " if model.exists() else ""
    if latest is None:
        return f"interrupted: no model was saved this time; {saved}the run has no checkpoint yet, start it again"
    return (f"interrupted: no model was saved this time; {saved}the checkpoints are whole: quadflc train --resume "
            f"{run_dir} continues from {latest.name}")
