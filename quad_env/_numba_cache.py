"""Where numba caches the compiled core.

numba's on-disk cache (``cache=True``) is invalidated only by changes to the source file of the
function itself, not to the functions it inlines from other modules; the core spans several
modules, so an edit to one of them could leave stale machine code behind.  The compiled core is
therefore cached in a directory keyed by a hash of all their sources (and the numba version), so
any change compiles afresh.  ``NUMBA_CACHE_DIR``, if set, is respected.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

CORE_MODULES = ("_jit.py", "vecmath.py", "dynamics.py", "cascade.py", "core.py", "task_kernel.py", "disturbance.py")


def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadflc" / "numba"


def core_hash() -> str:
    import numba

    h = hashlib.sha1(numba.__version__.encode())
    here = Path(__file__).parent
    for name in CORE_MODULES:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


@contextlib.contextmanager
def keyed_cache_dir():
    """Point numba's cache at the hash-keyed directory while the core modules are decorated
    (numba picks the cache location at decoration time), then restore the user's setting."""
    from numba.core import config

    if os.environ.get("NUMBA_CACHE_DIR"):
        yield
        return
    previous = config.CACHE_DIR
    config.CACHE_DIR = str(_cache_root() / core_hash())
    try:
        yield
    finally:
        config.CACHE_DIR = previous
