"""Progress of long work (train/progress.py): away from a terminal a line when the work starts,
one per further 10 % and at least one every 30 s, one at the end; on a terminal a live bar.
Clocks are simulated: nothing here depends on how fast the machine is."""

from __future__ import annotations

import io
import re
import threading

import pytest

from train.progress import Progress, duration_text, progress


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_a_line_every_ten_percent_and_at_the_start_and_end():
    out, clock = io.StringIO(), Clock()
    with progress("work", 1000, unit="items", stream=out, clock=clock, heartbeat=False) as bar:
        for _ in range(100):
            clock.t += 0.1  # (fast: the 30 s rule never fires)
            bar.advance(10)
    text = lines(out)
    assert text[0] == "work: started (1,000 items)"
    assert [int(re.match(r"work: (\d+) %", line).group(1)) for line in text[1:-1]] == list(range(10, 101, 10))
    assert text[-1] == "work: done, 1,000 items in 10 s"
    assert "about 9 s left" in text[1]


def test_a_line_at_least_every_30_s_while_the_work_is_slow():
    out, clock = io.StringIO(), Clock()
    bar = progress("slow", 10_000, stream=out, clock=clock, heartbeat=False).start()
    for _ in range(20):
        clock.t += 10.0
        bar.advance(1)  # 0.01 % a step: only the clock writes lines
    bar.close()
    progress_lines = lines(out)[1:-1]
    assert len(progress_lines) == 6 and all("slow: 0 %" in line for line in progress_lines)


def test_the_heartbeat_writes_while_one_step_of_the_work_runs_long():
    out, clock = io.StringIO(), Clock()
    wrote = threading.Event()

    class Stream(io.StringIO):
        def write(self, s):
            n = super().write(s)
            if "so far" in s:
                wrote.set()
            return n

    out = Stream()
    bar = progress("one long step", None, unit="trials", stream=out, clock=clock, every_s=30.0).start()
    clock.t = 31.0  # no update comes: the heartbeat thread must write the line
    assert wrote.wait(timeout=60)
    bar.close()
    assert lines(out)[1] == "one long step: 0 trials so far, 31 s"


def test_a_stopped_run_says_where_it_stopped():
    out, clock = io.StringIO(), Clock()
    with pytest.raises(KeyboardInterrupt):
        with progress("run", 100, stream=out, clock=clock, heartbeat=False) as bar:
            bar.advance(42)
            clock.t = 65.0
            raise KeyboardInterrupt
    assert lines(out)[-1] == "run: stopped at 42 of 100 after 1 min 05 s"


def test_track_describe_and_a_resumed_start():
    out, clock = io.StringIO(), Clock()
    items = list(progress("flying", 4, stream=out, clock=clock, heartbeat=False, every_fraction=0.25).track("abcd"))
    assert items == list("abcd") and len(lines(out)) == 6
    out = io.StringIO()
    bar = progress("training", 100, unit="env steps", completed=50, stream=out, clock=clock, heartbeat=False).start()
    bar.describe("evaluating")
    clock.t += 10.0
    bar.update(completed=60)
    bar.close()
    assert lines(out)[0] == "training: started (100 env steps), 50 env steps done before"
    assert lines(out)[1] == "training: 60 % (60/100 env steps), 10 s, about 40 s left - evaluating"  # (the rate since the start)
    assert lines(out)[2] == "training: done, 60 env steps in 10 s"


def test_disabled_shows_nothing_and_a_terminal_gets_a_bar():
    out = io.StringIO()
    with progress("quiet", 10, stream=out, enabled=False) as bar:
        bar.advance(10)
    assert out.getvalue() == ""
    out = io.StringIO()
    with progress("bar", 3, stream=out, tty=True, unit="scenarios") as bar:
        bar.advance(3)
    shown = re.sub(r"\x1b\[[0-9;?]*[a-zA-Z]", "", out.getvalue())  # (without the terminal's colour codes)
    assert "bar" in shown and "3/3 scenarios" in shown and "100%" in shown


@pytest.mark.parametrize("kwargs, match", [({"description": ""}, "description"), ({"total": -1}, "total"),
                                           ({"total": float("nan")}, "total"), ({"every_fraction": 0}, "every_fraction"),
                                           ({"every_s": 0}, "every_s")])
def test_bad_arguments_are_refused_by_name(kwargs, match):
    args = {"description": "x", "total": 1, **kwargs}
    with pytest.raises(ValueError, match=match):
        Progress(args.pop("description"), args.pop("total"), **args)


def test_duration_text():
    assert [duration_text(s) for s in (0, 42.4, 62, 3600 + 180)] == ["0 s", "42 s", "1 min 02 s", "1 h 03 min"]


def test_a_sweep_counts_its_finished_trials():
    """The Tune callback's logic (train/sweep_progress.py), with stand-in trials: it pickles
    without its display (Tune stores it with the experiment) and starts one in setup."""
    import pickle
    import types

    from train.sweep_progress import SweepProgress

    callback = pickle.loads(pickle.dumps(SweepProgress("tiny", 4)))
    assert callback.bar is None
    out, clock = io.StringIO(), Clock()
    callback.setup(total_num_samples=4)
    assert callback.bar.total == 4 and callback.bar.unit == "trials"
    callback.bar.close()
    callback.bar = Progress("sweep tiny", 4, unit="trials", stream=out, clock=clock, heartbeat=False).start()
    trials = [types.SimpleNamespace(status=s) for s in ("TERMINATED", "RUNNING", "ERROR", "PENDING")]
    clock.t = 10.0
    callback.on_step_end(1, trials)
    for t in trials:
        t.status = "TERMINATED"
    callback.on_experiment_end(trials)
    assert lines(out) == ["sweep tiny: started (4 trials)", "sweep tiny: 50 % (2/4 trials), 10 s, about 10 s left - 1 running",
                          "sweep tiny: 100 % (4/4 trials), 10 s - 0 running", "sweep tiny: done, 4 trials in 10 s"]
