"""How many threads a whole-recording pass over the markers may use."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

LIMIT: int | None = None  # None: a core each; batch workers, already one per core, set 1


def set_thread_limit(n: int | None) -> None:
    """Cap the threads a pass over the markers may use (None: a core each). Batch workers set 1.

    Parameters
    ----------
    n : int or None
    """
    global LIMIT
    if n is not None and n < 1:
        raise ValueError(f"the thread limit must be at least 1, got {n}")
    LIMIT = n


def threads_for(size: int) -> int:
    """Threads for ``size`` samples: one for a short recording (threads cost more than they save),
    else a core each.

    Markers are independent, and numpy lets go of the GIL on whole tracks, so
    passes that go marker by marker run on every core the process may use.
    """
    if size < 3_000_000:
        return 1
    if LIMIT is not None:
        return max(1, LIMIT)
    cores = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )
    return max(1, min(4, cores))


def map_threads(function: Callable[[T], R], items: Iterable[T], threads: int) -> list[R]:
    """``map`` on ``threads`` threads, in order; inline for one (starting a pool costs more than a
    short recording's pass: a few milliseconds a recording in a batch)."""
    if threads <= 1:
        return [function(item) for item in items]
    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(function, items))
