"""One writer per run folder: an exclusive lock held for the whole life of a run.

A run (``quadflc train``, its ``--resume``, ``quadflc tune``) takes the lock on its folder before
it reads or sets up anything, and holds it until it ends::

    with RunLock(run_dir):      # RunDirInUseError if another process holds it
        ...                     # check the folder, build, train, save

The lock is ``fcntl.flock(LOCK_EX | LOCK_NB)`` on the file ``RUN_DIR/.lock`` (the holder's pid
and start time are written in it, for the second writer's message).  The operating system
releases it when the holder exits, however it exits (a crash, SIGKILL), so a stale lock never
blocks a later run.  The lock file is only removed together with a folder the lock itself
created and nothing else was put in (a run refused during its set-up leaves no folder behind);
whoever locks checks that the file it locked is still the one at the path, so removing it is safe.
"""

from __future__ import annotations

import contextlib
import errno
import os
import time
from pathlib import Path

#: the lock file of a run folder
LOCK_NAME = ".lock"


class RunDirInUseError(RuntimeError):
    """Another process holds the lock of the run folder."""


class RunLock:
    """The exclusive lock of the run folder ``run_dir`` (see the module docstring); a context
    manager.  ``create``: make the folder if missing (a new run); else it must exist (a resume)."""

    def __init__(self, run_dir: Path | str, create: bool = True) -> None:
        self.run_dir = Path(run_dir)
        self.create = create
        self.path = self.run_dir / LOCK_NAME
        self._fd: int | None = None
        self._created: list[Path] = []

    def acquire(self) -> RunLock:
        import fcntl

        if self.create:
            missing = []
            folder = self.run_dir
            while not folder.exists() and folder != folder.parent:
                missing.append(folder)
                folder = folder.parent
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self._created = missing  # (deepest first)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd)
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise RunDirInUseError(f"{self.run_dir} is in use by another run{holder}: one process writes a run folder "
                                      "at a time; wait for it to end, or use another run folder") from None
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # (the file was removed by its last holder after we opened it: lock the new one)
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} since {time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if self._created and _only_the_lock(self.run_dir):
                # a refused new run: remove what the lock created, while still holding it
                os.unlink(self.path)
                for folder in self._created:
                    with contextlib.suppress(OSError):
                        folder.rmdir()
        finally:
            os.close(fd)

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    with contextlib.suppress(OSError):
        text = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
        if text:
            return f" ({text})"
    return ""


def _only_the_lock(folder: Path) -> bool:
    try:
        return [p.name for p in folder.iterdir()] == [LOCK_NAME]
    except OSError:
        return False
