"""A sweep's progress in finished trials (:mod:`train.progress`), as a Ray Tune callback.

:func:`train.sweep.run_sweep` passes one to Tune (``RunConfig(callbacks=[...])``): a bar on a
terminal, else a line each further 10 % of the trials and every 30 s, on the driver's stderr::

    sweep ppo-gains-asha: 25 % (4/16 trials), 12 min 40 s, about 38 min left - 2 running

Tune pickles its run configuration with the experiment (``Tuner.restore`` reads it back), so the
callback pickles without its display and starts a new one in ``setup``; a resumed sweep counts
the trials finished before it too.  Without Ray the class is a plain object (its logic is tested
so).
"""

from __future__ import annotations

from typing import Any

try:
    from ray.tune import Callback
except ImportError:  # pragma: no cover - Ray is the [ray] extra
    Callback = object

from train.progress import Progress, progress

#: the statuses of a trial that will not run again
FINISHED = ("TERMINATED", "ERROR")


class SweepProgress(Callback):
    """Progress of the sweep ``name`` of ``total`` trials (Tune's own count wins when it gives one)."""

    def __init__(self, name: str, total: int | None = None) -> None:
        self.name = name
        self.total = total
        self.bar: Progress | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"name": self.name, "total": self.total, "bar": None}

    def setup(self, stop=None, num_samples=None, total_num_samples=None, **info) -> None:
        total = total_num_samples or self.total
        self.bar = progress(f"sweep {self.name}", total, unit="trials").start()

    def on_step_end(self, iteration: int, trials: list, **info) -> None:
        if self.bar is None:
            return
        finished = sum(getattr(t, "status", None) in FINISHED for t in trials)
        running = sum(getattr(t, "status", None) == "RUNNING" for t in trials)
        self.bar.update(completed=finished, activity=f"{running} running")

    def on_experiment_end(self, trials: list, **info) -> None:
        if self.bar is not None:
            self.on_step_end(0, trials)
            self.bar.close()
            self.bar = None
