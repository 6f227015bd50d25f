"""The numba options of the compiled core, in one place (every core module compiles with them)."""

from __future__ import annotations

import types

import llvmlite.binding as llvm
import numba as nb

#: LLVM's inline threshold, raised from its default (about 250) so that the whole cascade + RK4
#: step of a vehicle is inlined into the core's loop over a block of vehicles: a loop with a
#: call left in it is not vectorised.  This is an LLVM command-line option, so it holds for
#: everything numba compiles in this process after quad_env is imported (code compiled
#: earlier, and code loaded from numba's cache, is unaffected); it makes large jitted functions
#: compile a little slower and larger, never differently.
INLINE_THRESHOLD = 20000
llvm.set_option("", f"-inline-threshold={INLINE_THRESHOLD}")


def _full_width_features() -> str | None:
    """The host's CPU features with LLVM's ``prefer-256-bit`` tuning turned off, on x86 CPUs
    with AVX-512 (None elsewhere).  LLVM tunes its Intel AVX-512 targets to vectorise with
    256-bit registers (4 doubles); the core's loops over a block of vehicles are pure
    arithmetic on rows of doubles, and with 512-bit registers (8 doubles) an env-step costs
    about 7 % less CPU (see docs/speed.md).  The results are the same bits: the core uses no
    fused multiply-adds and no reductions across lanes."""
    features = llvm.get_host_cpu_features().flatten()
    if "+avx512f" not in features.split(","):
        return None
    return features + ",-prefer-256-bit"


def _use_full_vector_width() -> None:
    """Compile with :func:`_full_width_features`, unless the user set ``NUMBA_CPU_FEATURES``
    (or ``NUMBA_CPU_NAME``) or numba's CPU target already exists in this process (numba fixes
    its features when the target is created, at the first ``njit`` decoration; the core then
    compiles with whatever numba was set to, which changes its speed, not its results).  Like
    the inline threshold this holds for everything numba compiles in the process afterwards;
    numba keys its on-disk cache by the CPU features, so cached code is never mixed up."""
    from numba.core import config
    from numba.core.registry import cpu_target

    if config.CPU_FEATURES is not None or config.CPU_NAME is not None:
        return
    if "_toplevel_target_context" in vars(cpu_target):
        return
    config.CPU_FEATURES = _full_width_features()


_use_full_vector_width()

#: fastmath flags: only "no signed zeros".  No fused multiply-adds ("contract") and no
#: reciprocals ("arcp"): with them LLVM rounds a function differently depending on where it is
#: inlined and on whether a vehicle falls in the SIMD body of a loop or in its scalar remainder,
#: and an env must give the same bits alone, in a vector env and in simulate().  Plain IEEE
#: arithmetic also keeps NaN/inf semantics (the divergence checks rely on them).
FASTMATH = {"nsz"}
#: Below this many vehicles the serial kernels are used: waking the thread pool costs more than
#: it saves, and on a busy machine a woken thread can wait a whole scheduler slice.
PARALLEL_MIN = 256
#: numba options of every function of the core.  ``_nrt=False`` compiles without numba's
#: reference-counting runtime: the core never allocates (callers pass every array in), and
#: without the runtime, handing an array to a helper costs no atomic reference-count updates
#: (with it, about 70 per vehicle step, on counters both threads share).
CORE_OPTIONS = {"cache": True, "fastmath": FASTMATH, "error_model": "numpy", "_nrt": False}
jit = nb.njit(**CORE_OPTIONS)
#: the same, with ``prange`` loops run on numba's thread pool
parallel_jit = nb.njit(parallel=True, **CORE_OPTIONS)


def renamed(f, name: str, doc: str):
    """The Python function ``f`` under another name, to compile it a second way (serial and
    parallel).  numba keys its on-disk cache by a function's module, qualified name and first
    line, not by its compile options: two variants of one function under one name share a cache
    entry, and each process loads whichever variant was compiled first, for both."""
    twin = types.FunctionType(f.__code__, f.__globals__, name, f.__defaults__, f.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = doc
    return twin
