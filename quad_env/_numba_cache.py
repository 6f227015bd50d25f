"""Where numba caches the compiled core.

numba's on-disk cache (``cache=True``) is invalidated only by changes to the source file of the
function itself, not to the functions it inlines from other modules; the core spans several
modules, so an edit to one of them could leave stale machine code behind.  The compiled core is
therefore always cached in a directory keyed by a hash of all their sources (and the numba
version), so any change compiles afresh:

* under ``$NUMBA_CACHE_DIR/quadflc/<hash>`` when ``NUMBA_CACHE_DIR`` is set, else under
  ``$XDG_CACHE_HOME/quadflc/numba/<hash>`` (``~/.cache`` by default);
* if that directory cannot be created or written, under the system's temporary directory,
  ``<temp>/quadflc-numba-<uid>/<hash>``;
* failing both, in a new private temporary directory of this process (``mkdtemp``: the core then
  compiles in every process, but never from stale code).

**A cache this user owns.**  numba's cache index files are pickles: whoever can write the cache
folder can run code in every process that loads it.  A cache folder (the ``<hash>`` folder and
the folder holding it) is therefore created with mode 0700 and used only when it is a real folder
owned by this user (:func:`quad_env._files.private_dir_problem`), writable by no one else in the
shared temporary directory and not writable by everyone elsewhere; one that is not (the
predictable temporary one pre-created by another local user, say) is refused with a one-line
warning and the next candidate tried.

**A corrupt cache entry** (a truncated index or data file) is removed and its kernel compiled
again, once, with a one-line warning (:data:`CORRUPT_NOTICE`); numba alone would raise the same
``UnpicklingError`` in every later process.

numba itself falls back to a cache beside the source files (keyed by each file alone) when the
directory it is given is not writable; choosing only directories that were just written to
keeps it from ever doing so.

**The compile notice.**  The first time in a process that numba compiles a function of
``quad_env`` (a cache miss: a kernel loaded from the cache compiles nothing), one line goes to
the ``logging`` logger ``"quad_env"`` at WARNING (:data:`COMPILE_NOTICE`).  With logging not
configured, Python prints it to stderr as it is; ``logging.getLogger("quad_env").setLevel(logging.ERROR)``
silences it.  It is a log record, not a :mod:`warnings` warning: nothing is wrong with the
caller's code, the line must not be swallowed by the warnings registry's once-per-location
rule, and a test suite run with ``-W error`` must not fail because the core compiled.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
from pathlib import Path

from numba.core import event

from quad_env._files import private_dir_problem

CORE_MODULES = ("_jit.py", "vecmath.py", "dynamics.py", "cascade.py", "core.py", "task_kernel.py", "disturbance.py")


def _cache_root() -> Path:
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / "quadflc"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadflc" / "numba"


def core_hash() -> str:
    import numba

    h = hashlib.sha1(numba.__version__.encode())
    here = Path(__file__).parent
    for name in CORE_MODULES:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def _usable(path: Path, shared: bool) -> str | None:
    """Why ``path`` cannot be the cache folder, or None.  The folder holding it, then ``path``
    itself, is created (mode 0700) if missing and must be this user's (module docstring): writable
    by no one else in a ``shared`` place (the temporary directory), not writable by everyone in
    the user's own (a group-writable cache there is the user's choice, e.g. a umask of 002).  Then a
    file is written in it: tried, not inferred from permission bits (which root ignores, and which
    say nothing of a read-only file system).  An unwritable folder gives ``""`` (nothing to warn
    about: the next candidate is tried)."""
    for folder in (path.parent, path):
        try:
            folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError:
            return ""
        problem = private_dir_problem(folder, allow_group=not shared)
        if problem is not None:
            return REFUSED_NOTICE.format(folder=folder, why=problem)
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError:
        return ""
    return None


def _candidates(key: str) -> list[tuple[Path, bool]]:
    """The cache folders tried, in order, each with whether it lies in a shared place."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return [(_cache_root() / key, False), (Path(tempfile.gettempdir()) / f"quadflc-numba-{uid}" / key, True)]


def cache_dir() -> Path:
    """The hash-keyed directory the compiled core is cached in (see the module docstring)."""
    key = core_hash()
    for path, shared in _candidates(key):
        problem = _usable(path, shared)
        if problem is None:
            return path
        if problem:
            logger.warning(problem)
    return Path(tempfile.mkdtemp(prefix=f"quadflc-numba-{key}-"))


#: the logger of the compile notice
logger = logging.getLogger("quad_env")
#: the compile notice (``{cache}``: the cache directory)
COMPILE_NOTICE = ("quad_env: compiling the numba core for this version (about 20 s per kernel on first use, once; "
                  "cached in {cache}; python -m quad_env.warmup compiles them all ahead)")


class _CompileNotice(event.Listener):
    """Logs :data:`COMPILE_NOTICE` when numba starts compiling a function of ``quad_env``, once per
    process (numba sends its ``numba:compile`` event only on a cache miss)."""

    def __init__(self, cache: Path) -> None:
        self.cache = cache
        self.sent = False

    def on_start(self, ev: event.Event) -> None:
        if self.sent:
            return
        module = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__module__", "") or ""
        if module.startswith("quad_env."):
            self.sent = True
            logger.warning(COMPILE_NOTICE.format(cache=self.cache))

    def on_end(self, ev: event.Event) -> None:
        pass


#: the warning of a refused cache folder (``{folder}``, ``{why}``)
REFUSED_NOTICE = ("quad_env: not using the numba cache folder {folder}: it {why}; whoever can write it can run code "
                  "in this process. Trying the next cache folder (or a private temporary one)")
#: the warning of a corrupt cache entry (``{file}``, ``{error}``)
CORRUPT_NOTICE = "quad_env: the numba cache entry {file} is unreadable ({error}); removed, compiling it again"


def _guard_cache(dispatcher) -> None:
    """Make the on-disk cache of ``dispatcher`` recover from a corrupt entry (module docstring):
    an index or data file that fails to load is removed, a warning logged, and the kernel compiled
    (numba then saves a fresh entry)."""
    cache = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "load_overload", None)
    if load is None or getattr(load, "_quadflc_guarded", False):
        return

    def load_overload(sig, target_context):
        try:
            return load(sig, target_context)
        except Exception as exc:  # noqa: BLE001 - any failure to read an entry: pickle, EOF, a bad rebuild
            cache_file = cache._cache_file
            logger.warning(CORRUPT_NOTICE.format(file=cache_file._index_path, error=f"{type(exc).__name__}: {exc}"[:200]))
            with contextlib.suppress(OSError):
                os.unlink(cache_file._index_path)  # (its data files are numbered anew and overwritten)
            return None

    load_overload._quadflc_guarded = True
    cache.load_overload = load_overload


def _guard_core_caches() -> None:
    """:func:`_guard_cache` on every compiled function of the core modules imported so far."""
    import sys

    from numba.core.registry import CPUDispatcher

    for name, module in list(sys.modules.items()):
        if name.startswith("quad_env.") and module is not None:
            for value in list(vars(module).values()):
                if isinstance(value, CPUDispatcher) and value.__module__ == name:
                    _guard_cache(value)


_notice: _CompileNotice | None = None


def _register_notice(cache: Path) -> None:
    global _notice
    if _notice is None:
        _notice = _CompileNotice(cache)
        event.register("numba:compile", _notice)


@contextlib.contextmanager
def keyed_cache_dir():
    """Point numba's cache at :func:`cache_dir` while the core modules are decorated (numba picks
    the cache location at decoration time), then restore the previous setting; register the
    compile notice and guard every cache entry against corruption (see the module docstring)."""
    from numba.core import config

    previous = config.CACHE_DIR
    config.CACHE_DIR = str(cache_dir())
    _register_notice(Path(config.CACHE_DIR))
    try:
        yield
    finally:
        config.CACHE_DIR = previous
        _guard_core_caches()
