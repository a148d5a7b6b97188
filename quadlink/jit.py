"""The one place numeric kernels are compiled (numba), with an on-disk cache that cannot go stale.

numba's own cache invalidates a function when its file changes, but not when a kernel it
calls in another file changes, so a cached closed loop could keep running an old mixer.
Keying the cache folder on a digest of every kernel source file closes that hole: any
edit, or a new release, compiles afresh into a new folder.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numba
from numba.core.compiler_lock import global_compiler_lock

try:
    import fcntl
except ImportError:  # Windows: no flock; processes may then compile a kernel twice
    fcntl = None  # type: ignore[assignment]

F = TypeVar("F", bound=Callable[..., Any])

#: Packages whose modules define or call kernels.
_KERNEL_PACKAGES = ("quadlink", "sitl")


def _source_digest() -> str:
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(numba.__version__.encode())
    for package in _KERNEL_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            source = path.read_bytes()
            if b"kernel" not in source and b"numba" not in source:  # no compiled code here
                continue
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(source)
    return digest.hexdigest()[:16]


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadlink" / f"numba-{_source_digest()}"


if not os.environ.get("NUMBA_CACHE_DIR"):
    # Set before any @kernel runs: numba reads CACHE_DIR when a function is decorated.
    numba.config.CACHE_DIR = str(_cache_dir())  # type: ignore[attr-defined]  # set at runtime


#: numba options of every kernel. ``error_model="numpy"``: a division by zero gives
#: inf/NaN instead of raising, which drops a branch from every division (about 20 % of a
#: closed-loop step); parameters are validated > 0, so no kernel divides by zero on
#: valid input. No fast-math: it would let LLVM reorder arithmetic differently in
#: different call sites, and batch and single runs must agree to the last bit.
KERNEL_OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy"}


def _compile_once_across_processes(dispatcher: Any) -> Any:
    """Make the processes that need ``dispatcher`` compiled at the same time compile it
    once: the first takes a file lock beside the cache, compiles and saves; the others
    wait on the lock, then find the kernel in the cache and load it.

    A fresh cache otherwise costs each process its own compile. The test suite starts
    four workers and their SITL children together, and they compiled the same kernels
    side by side: its first run in a fresh clone took 761 CPU-s against 489 warm
    (docs/testing.md). Waiting costs no CPU, so the two cores run the other tests.

    The lock is taken inside numba's own (in-process) compiler lock, so only one
    thread per process ever holds or waits on these file locks. A kernel being compiled
    only waits on the kernels it calls, and calls never form a cycle, so no two
    processes can wait on each other.
    """
    cache_dir = numba.config.CACHE_DIR  # type: ignore[attr-defined]
    if fcntl is None or not cache_dir:
        return dispatcher
    compile_here = dispatcher.compile
    py_func = dispatcher.py_func
    lock_path = Path(cache_dir) / "compile-locks" / f"{py_func.__module__}.{py_func.__qualname__}"
    held = [False]  # this process holds the lock (a kernel compiled for a second type)

    def compile_once(sig: Any) -> Any:
        with global_compiler_lock:
            if held[0]:
                return compile_here(sig)
            lock_path.parent.mkdir(parents=True, exist_ok=True)
            with open(lock_path, "a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
                held[0] = True
                try:
                    return compile_here(sig)  # loads from the cache if another compiled
                finally:
                    held[0] = False

    dispatcher.compile = compile_once
    return dispatcher


def kernel(function: F) -> F:
    """Compile ``function`` in nopython mode, cached on disk across processes."""
    return _compile_once_across_processes(numba.njit(**KERNEL_OPTIONS)(function))  # type: ignore[no-any-return]


def inline_kernel(function: F) -> F:
    """``kernel``, inlined into its compiled callers by numba itself.

    For the per-step kernels of the inner loops: LLVM declines to inline a function as
    long as the plant's rates into a caller that calls it four times (RK4), and the call
    (spilled arguments, a 12-tuple returned through memory) cost about a fifth of a
    batch vehicle-step. Inlining does not change the arithmetic (no fast-math), so
    every caller still computes the same bits.
    """
    return _compile_once_across_processes(  # type: ignore[no-any-return]
        numba.njit(inline="always", **KERNEL_OPTIONS)(function))


def parallel_kernel(function: F) -> F:
    """``kernel`` with numba's ``prange`` loops spread over threads (the batch runs)."""
    return _compile_once_across_processes(  # type: ignore[no-any-return]
        numba.njit(parallel=True, **KERNEL_OPTIONS)(function))


def is_loaded(function: Callable[..., Any]) -> bool:
    """Whether the kernel ``function`` has a specialization compiled, or loaded from the
    cache, in this process (so calling it again costs no compile or load)."""
    return bool(getattr(function, "signatures", ()))
