"""When the compiled kernels pay for themselves: rent (numpy) before buying (numba).

A few hot loops have a numba twin with the same arithmetic, bit for bit
(the leaf scorer of the best-subset search, the alignment's greedy fit and
its resampling). Loading numba and a kernel's cached machine code costs a
process about 0.6 s (docs/selection.md), more than one selection or one
recording spends in numpy. So a process runs numpy until the numpy time it
has spent on such loops, with what the next call would spend, reaches that
cost; then it loads the kernels and keeps them. No process spends more
than about twice the better choice. A process that knows it has long work
ahead (a batch of many recordings) commits at once with ``plan``.

``SPIRALKIT_KERNELS`` (or the older ``SPIRALKIT_LEAF_SCORER``) overrides the
rule: ``auto``, ``numpy`` or ``compiled``. Without numba, or where its
library cannot load, numpy is used: it is exact too.

A kernel that releases the GIL may be run on several threads at once for
long work (the leaf scorer on a k = 5 or 6 search): a core each, or
``set_thread_limit``'s cap (batch workers set 1: the workers are the
parallelism).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")

# What loading numba and a cached kernel costs a process, measured (docs/selection.md).
COLD_START_S = 0.6


@dataclass
class _Ledger:
    numpy_s: float = 0.0  # spent in the numpy twins so far
    committed: bool = False  # compiled code from now on
    failed: bool = False  # numba cannot load here


_LEDGER = _Ledger()
_THREAD_LIMIT: int | None = None
_CHOICE: str | None = None  # ``using``'s choice, over the environment's
CHOICES = ("auto", "numpy", "compiled")


def set_thread_limit(n: int | None) -> None:
    """Cap the threads a kernel's long work, or a pass over a recording's markers, may use (None: a
    core each). Batch workers set 1.

    Parameters
    ----------
    n : int or None
    """
    global _THREAD_LIMIT
    if n is not None and n < 1:
        raise ValueError(f"the thread limit must be at least 1, got {n}")
    _THREAD_LIMIT = n


def thread_limit() -> int | None:
    """The cap ``set_thread_limit`` set, or None."""
    return _THREAD_LIMIT


@contextmanager
def limited_threads(n: int | None) -> Iterator[None]:
    """``set_thread_limit(n)`` inside, the previous cap after."""
    before = _THREAD_LIMIT
    set_thread_limit(n)
    try:
        yield
    finally:
        set_thread_limit(before)


def threads() -> int:
    """Threads long kernel work may use here: the cap, else the cores this process may run on."""
    if _THREAD_LIMIT is not None:
        return _THREAD_LIMIT
    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    return max(1, len(cores) if cores else os.cpu_count() or 1)


def choice() -> str:
    """The override: ``using``'s, else the environment's: "auto" (the rule), "numpy" or
    "compiled"."""
    if _CHOICE is not None:
        return _CHOICE
    return os.environ.get("SPIRALKIT_KERNELS", os.environ.get("SPIRALKIT_LEAF_SCORER", "auto"))


@contextmanager
def using(how: str) -> Iterator[None]:
    """The kernels fixed to ``how`` inside, whatever ``SPIRALKIT_KERNELS`` says (to compare them).

    Parameters
    ----------
    how : {"auto", "numpy", "compiled"}
    """
    global _CHOICE
    if how not in CHOICES:
        raise ValueError(f"kernels must be one of {', '.join(CHOICES)}, got {how!r}")
    before, _CHOICE = _CHOICE, how
    try:
        yield
    finally:
        _CHOICE = before


def kernel(load: Callable[[], T], numpy_s: float = 0.0) -> T | None:
    """``load()`` (a compiled kernel, imported) when compiled code pays here, else None for numpy.

    Parameters
    ----------
    load : callable
        Imports and returns the kernel (numba is imported only then).
    numpy_s : float
        What numpy would spend on this call, seconds (0 when it is small or unknown).
    """
    how = choice()
    if how == "numpy" or _LEDGER.failed:
        return None
    ahead = _LEDGER.numpy_s + numpy_s
    if how != "compiled" and not _LEDGER.committed and ahead < COLD_START_S:
        return None
    try:
        loaded = load()
    except (ImportError, OSError):  # numba missing or broken here: numpy is exact too
        _LEDGER.failed = True
        return None
    _LEDGER.committed = True  # numba is loaded: every kernel is cheap from now on
    return loaded


def plan(numpy_s: float) -> bool:
    """Commit to the compiled kernels now when the work ahead would spend ``numpy_s`` seconds in
    numpy, at least their loading cost; returns whether compiled code will be used."""
    how = choice()
    if how == "auto" and numpy_s >= COLD_START_S:
        _LEDGER.committed = True
    return how != "numpy" and (_LEDGER.committed or how == "compiled")


@contextmanager
def numpy_time() -> Iterator[None]:
    """Count the time spent inside towards the loading cost (wrap the numpy twin of a kernel)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        _LEDGER.numpy_s += time.perf_counter() - start
