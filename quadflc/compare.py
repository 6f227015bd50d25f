"""``quadflc compare``: score every controller on the same episodes (see :mod:`train.compare`)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from quadflc.common import OutputDir, err_console, writing_to
from train.limits import MAX_EVAL_EPISODES


@click.command("compare", short_help="FLCs, PIDs and PPO on the same episodes, in three tiers; tables, figures.")
@click.option("--out", "out_dir", type=OutputDir(), default="results", show_default=True, metavar="DIR",
              help="Directory of the tables and figures (created if missing).")
@click.option("--budget", type=click.Choice(["tiny", "small", "full"]), default="full", show_default=True,
              help="Episodes of the in-distribution test set and per out-of-distribution group: tiny 8 and 2, "
                   "small 64 and 8, full 500 and 64.")
@click.option("--episodes", type=click.IntRange(0, MAX_EVAL_EPISODES), default=None,
              help="Episodes of the in-distribution test set (overrides --budget; 0 skips it).")
@click.option("--suite-episodes", type=click.IntRange(0, MAX_EVAL_EPISODES), default=None,
              help="Episodes per out-of-distribution group (overrides --budget; 0 skips the suite).")
@click.option("--model", "models", multiple=True, metavar="MODE=PATH", callback=lambda ctx, param, value: parse_models(value),
              help="Score this PPO model (a .zip with its metadata JSON beside it, e.g. from python -m train.zoo import) "
                   "as the MODE contender (gains, residual, direct or rates) instead of the shipped one; repeatable, one per mode. "
                   "Modes not given keep the shipped models.")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--publish", is_flag=True,
              help="Also write train/RESULTS.md, train/results/ and the README's results section from this run "
                   "(only with --budget full and no overrides: the published numbers are the full budget's).")
def compare_command(out_dir: Path, budget: str, episodes: int | None, suite_episodes: int | None, models: dict[str, Path],
                    no_figures: bool, publish: bool) -> None:
    """Score the FLC (paper gains and every shipped gain set), the PIDs and PPO (gains, residual, direct, rates;
    the models of baselines/models) in three tiers: the out-of-distribution suite (train/suite.py), the
    in-distribution test set (the training distribution, protocol v1, on fresh seeds) and the four
    paper scenarios, by the failure-charged ISE; write comparison.md, comparison.csv,
    comparison.json, episodes.csv and figures/ to OUT.  Progress goes to stderr."""
    from train.compare import BUDGETS, publish_results, run_comparison
    from train.models import MODELS_DIR

    if publish and (budget != "full" or episodes is not None or suite_episodes is not None or models):
        raise click.UsageError("--publish writes the project's published results: use it with --budget full and no "
                               "--episodes/--suite-episodes/--model")
    n_in, n_suite = BUDGETS[budget]
    n_in = n_in if episodes is None else episodes
    n_suite = n_suite if suite_episodes is None else suite_episodes
    from train.suite import GROUPS

    if n_suite * len(GROUPS) > MAX_EVAL_EPISODES:
        raise click.BadParameter(f"{n_suite} per group is {n_suite * len(GROUPS):,} episodes over the {len(GROUPS)} groups; "
                                 f"at most {MAX_EVAL_EPISODES:,} in all", param_hint="'--suite-episodes'")
    t0 = time.perf_counter()
    with writing_to("--out", out_dir):
        table, rows = run_comparison(out_dir, n_in, n_suite, models=chosen_models(models, MODELS_DIR),
                                     figures=not no_figures, show_progress=True)
    click.echo(table)  # (not through rich: piped Markdown rows must not be wrapped at the terminal width)
    err_console.print(f"wrote comparison.md, comparison.csv, comparison.json, episodes.csv to {out_dir}/ "
                      f"in {time.perf_counter() - t0:.0f} s", highlight=False)
    if publish:
        publish_results(out_dir)
        err_console.print("wrote train/RESULTS.md, train/results/ and the README's results section", highlight=False)


def parse_models(values: tuple[str, ...]) -> dict[str, Path]:
    """``--model MODE=PATH`` values as {mode: path}: each mode once, each path a model zip with its
    metadata JSON for that mode (checked as ``quadflc fly --controller PATH`` checks it); else a
    one-line usage error."""
    from quadflc.common import resolve_model
    from train.config import MODES

    out: dict[str, Path] = {}
    for value in values:
        mode, sep, path = value.partition("=")
        if not sep or not path:
            raise click.BadParameter(f"{value!r} must be MODE=PATH (MODE one of {', '.join(MODES)})", param_hint="'--model'")
        if mode not in MODES:
            raise click.BadParameter(f"{value!r}: mode {mode!r}; allowed: {', '.join(MODES)}", param_hint="'--model'")
        if mode in out:
            raise click.BadParameter(f"mode {mode!r} given twice ({out[mode]} and {path}); one model per mode",
                                     param_hint="'--model'")
        try:
            controller = resolve_model(path)
        except click.BadParameter as exc:
            raise click.BadParameter(exc.message, param_hint="'--model'") from None
        if controller.mode != mode:
            raise click.BadParameter(f"{path} is a {controller.mode!r}-mode model, given as {mode!r}", param_hint="'--model'")
        out[mode] = Path(path).with_suffix(".zip")
    return out


def chosen_models(models: dict[str, Path], shipped_dir: Path) -> dict[str, Path]:
    """The models scored: the shipped ``ppo_<mode>.zip`` of each mode, replaced by ``models``'."""
    from train.config import MODES

    return {m: shipped_dir / f"ppo_{m}.zip" for m in MODES} | models

