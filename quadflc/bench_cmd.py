"""``quadflc bench``: the benchmark tables (core speed and env throughput)."""

from __future__ import annotations

import click

from quadflc.common import console


@click.command("bench", short_help="Print the benchmark tables (core speed, env throughput).")
@click.option("--quick", is_flag=True, help="Fewer repetitions, smaller batches, no cold-compile measurement (~1 min).")
@click.option("--only", type=click.Choice(["core", "env"]), default=None, help="Run one of the two tables.")
def bench_command(quick: bool, only: str | None) -> None:
    """Measure and print, as Markdown tables:

    \b
      core  cold compile time, one 60 s paper scenario with the FLC (simulate() and the bare
            kernel), the batched FLC + RK4 env step at N = 1 .. 4096 (env-steps/s)
      env   single env vs CartPole-v1, native vector env vs SyncVectorEnv(16),
            SB3 PPO throughput with the native adapter vs DummyVecEnv

    Each figure is a median of several runs; ratios are against references measured in the same run.
    """
    if only in (None, "core"):
        from quadflc.bench_core import main as core_main

        core_main(["--quick"] if quick else [])
    if only in (None, "env"):
        from quadflc.bench_env import markdown, run_env_benchmarks

        console.print("\n## Env throughput" + (" (--quick)" if quick else "") + "\n", highlight=False)
        click.echo(markdown(run_env_benchmarks(quick=quick)))
