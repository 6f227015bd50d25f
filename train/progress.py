"""Progress of long work, on stderr: a live bar on a terminal, log lines everywhere else.

    from train.progress import progress

    with progress("comparing", total=len(episodes), unit="episodes") as bar:
        for chunk in chunks:
            bar.describe(f"flying {chunk.name}")       # optional: what it is doing now
            ...
            bar.advance(len(chunk))                    # or bar.update(completed=k)

    for scenario in progress("flying", total=4).track(scenarios):   # the same, around an iterable
        ...

On a terminal (the stream's ``isatty()``) it is a rich progress bar with the count, percentage,
elapsed and remaining time.  Anywhere else (a file, a pipe, CI, a notebook's captured stderr) it
writes plain lines: one when the work starts, one each time another 10 % of ``total`` is done,
one at least every 30 s whatever happens (a heartbeat thread writes it while a single step of the
work runs long), and one at the end::

    training gains: started (6,000,000 env steps)
    training gains: 10 % (600,000/6,000,000 env steps), 1 min 02 s, about 9 min 18 s left
    comparing: 40 % (560/1,400 episodes), 2 min 10 s, about 3 min 15 s left - flying ppo-gains
    training gains: done, 6,000,000 env steps in 10 min 21 s

``total=None`` (unknown): no percentage, a line every 30 s with the count so far.
``enabled=False`` shows nothing (a ``--no-progress`` flag).  A bar is used once (start, updates,
close); leaving the ``with`` block by an exception ends it with ``stopped at ...``.  ``stream``,
``tty``, ``every_fraction``, ``every_s`` and ``clock`` are there for callers and tests that
need other ones.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import IO, Any, TypeVar

T = TypeVar("T")

#: a line at least this often when not on a terminal (s)
EVERY_S = 30.0
#: and one each time this fraction of the total is done
EVERY_FRACTION = 0.1


def duration_text(seconds: float) -> str:
    """``42 s``, ``1 min 02 s``, ``1 h 03 min``."""
    s = max(0, int(round(seconds)))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _count(x: float) -> str:
    return f"{int(x):,}" if float(x).is_integer() else f"{x:,.4g}"


class Progress:
    """A progress display for one piece of long work (see the module docstring).

    ``description`` names the work (``"training gains"``); ``total`` is the amount of it (None:
    unknown) in ``unit`` (``"env steps"``, ``"episodes"``); ``completed`` the amount done before
    the display starts (a resumed run)."""

    def __init__(self, description: str, total: float | None = None, *, unit: str = "", completed: float = 0,
                 enabled: bool = True, stream: IO[str] | None = None, tty: bool | None = None,
                 every_fraction: float = EVERY_FRACTION, every_s: float = EVERY_S, clock: Callable[[], float] = time.monotonic,
                 heartbeat: bool = True, transient: bool = False) -> None:
        if not isinstance(description, str) or not description:
            raise ValueError(f"description must be a non-empty string, got {description!r}")
        if total is not None and not (isinstance(total, (int, float)) and not isinstance(total, bool) and math.isfinite(total) and total >= 0):
            raise ValueError(f"total must be None or a finite number >= 0, got {total!r}")
        if not (isinstance(every_fraction, (int, float)) and 0 < every_fraction <= 1):
            raise ValueError(f"every_fraction must be in (0, 1], got {every_fraction!r}")
        if not (isinstance(every_s, (int, float)) and every_s > 0):
            raise ValueError(f"every_s must be a number > 0, got {every_s!r}")
        self.description = description
        self.total = total
        self.unit = unit
        self.completed = float(completed)
        self.activity: str | None = None
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.every_fraction = every_fraction
        self.every_s = every_s
        self.clock = clock
        self.heartbeat = heartbeat
        self.transient = transient
        self._lock = threading.RLock()
        self._started = self._closed = False
        self._t0 = self._last_line = 0.0
        self._completed_at_start = self.completed
        self._last_step = 0
        self._rich: Any = None
        self._task: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- the public API ---------------------------------------------------------------------------
    def start(self) -> Progress:
        """Show the display (``with`` does it); returns self."""
        with self._lock:
            if self._started or not self.enabled:
                self._started = True
                return self
            self._started = True
            self._t0 = self._last_line = self.clock()
            self._completed_at_start = self.completed
            if self.tty:
                self._start_bar()
            else:
                self._last_step = self._step_of(self.completed)
                of = f" ({self._amount(self.total)})" if self.total is not None else ""
                since = f", {self._amount(self.completed)} done before" if self.completed else ""
                self._write(f"{self.description}: started{of}{since}")
                if self.heartbeat:
                    self._thread = threading.Thread(target=self._beat, name="progress-heartbeat", daemon=True)
                    self._thread.start()
        return self

    def advance(self, amount: float = 1) -> None:
        """``amount`` more of the work is done."""
        self.update(completed=self.completed + amount)

    def update(self, completed: float | None = None, activity: str | None = None) -> None:
        """Set the amount done so far and/or what the work is doing now."""
        with self._lock:
            if completed is not None:
                self.completed = float(completed)
            if activity is not None:
                self.activity = activity
            if not self.enabled or not self._started or self._closed:
                return
            if self._rich is not None:
                self._rich.update(self._task, completed=self.completed, description=self._label())
            else:
                self.poll()

    def describe(self, activity: str) -> None:
        """Say what the work is doing now (shown beside the bar, at the end of the lines)."""
        self.update(activity=activity)

    def _label(self) -> str:
        return self.description if not self.activity else f"{self.description}: {self.activity}"

    def poll(self) -> None:
        """Write the line that is due, if one is (a further 10 % done, or 30 s since the last line).
        ``update`` calls it; the heartbeat thread calls it between updates."""
        with self._lock:
            if not self.enabled or not self._started or self._closed or self.tty:
                return
            now = self.clock()
            step = self._step_of(self.completed)
            if step > self._last_step or now - self._last_line >= self.every_s:
                self._last_step = max(step, self._last_step)
                self._last_line = now
                self._write(self._line(now))

    def close(self, ok: bool = True) -> None:
        """End the display: a last line ``done, N in T`` (``ok``) or ``stopped at ...``."""
        with self._lock:
            if self._closed or not self.enabled or not self._started:
                self._closed = True
                return
            self._closed = True
            self._stop.set()
            if self._rich is not None:
                self._rich.stop()
                return
            elapsed = duration_text(self.clock() - self._t0)
            done = self._amount(self.completed)
            if ok:
                self._write(f"{self.description}: done, {done} in {elapsed}")
            else:
                of = f" of {_count(self.total)}" if self.total is not None else ""
                self._write(f"{self.description}: stopped at {done}{of} after {elapsed}")
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)

    def track(self, items: Iterable[T]) -> Iterator[T]:
        """Iterate over ``items``, one unit of progress each (started and closed around the loop)."""
        with self:
            for item in items:
                yield item
                self.advance(1)

    def __enter__(self) -> Progress:
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(ok=exc_type is None)

    # --- the two displays ---------------------------------------------------------------------------
    def _step_of(self, completed: float) -> int:
        if not self.total:
            return 0
        return int(math.floor(min(completed / self.total, 1.0) / self.every_fraction + 1e-9))

    def _amount(self, x: float) -> str:
        return f"{_count(x)} {self.unit}".rstrip()

    def _line(self, now: float) -> str:
        elapsed = now - self._t0
        if not self.total:
            return f"{self.description}: {self._amount(self.completed)} so far, {duration_text(elapsed)}" + (
                f" - {self.activity}" if self.activity else "")
        fraction = min(self.completed / self.total, 1.0)
        text = f"{self.description}: {100 * fraction:.0f} % ({_count(self.completed)}/{self._amount(self.total)}), {duration_text(elapsed)}"
        rate_done = self.completed - self._completed_at_start
        if 0 < rate_done and fraction < 1:
            text += f", about {duration_text(elapsed * (self.total - self.completed) / rate_done)} left"
        return text + (f" - {self.activity}" if self.activity else "")

    def _write(self, line: str) -> None:
        try:
            self.stream.write(line + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # a closed stream: progress is never worth an error
            pass

    def _beat(self) -> None:
        while not self._stop.wait(min(1.0, self.every_s / 4)):
            self.poll()

    def _start_bar(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, TaskProgressColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        from rich.progress import Progress as RichProgress

        columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn(self.unit),
                   TaskProgressColumn(), TimeElapsedColumn(), TextColumn("elapsed,"), TimeRemainingColumn(), TextColumn("left")]
        self._rich = RichProgress(*columns, console=Console(file=self.stream, force_terminal=True), transient=self.transient)
        self._rich.start()
        self._task = self._rich.add_task(self._label(), total=self.total, completed=self.completed)


def progress(description: str, total: float | None = None, **kwargs) -> Progress:
    """A :class:`Progress` (use it in a ``with`` block, or ``.track(items)``); ``kwargs`` as its."""
    return Progress(description, total, **kwargs)
