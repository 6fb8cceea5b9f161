"""How many threads a whole-recording pass over the markers may use."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from dictionary import compiled

T = TypeVar("T")
R = TypeVar("R")


def set_thread_limit(n: int | None) -> None:
    """Cap the threads a pass over the markers may use (None: a core each). Batch workers set 1.

    One cap for the process: the compiled kernels' (``dictionary.compiled.set_thread_limit``).

    Parameters
    ----------
    n : int or None
    """
    compiled.set_thread_limit(n)


def threads_for(size: int) -> int:
    """Threads for ``size`` samples: one for a short recording (threads cost more than they save),
    else a core each (up to four), or the cap.

    Markers are independent, and numpy lets go of the GIL on whole tracks, so
    passes that go marker by marker run on every core the process may use.
    """
    if size < 3_000_000:
        return 1
    limit = compiled.thread_limit()
    return limit if limit is not None else min(4, compiled.threads())


def map_threads(function: Callable[[T], R], items: Iterable[T], threads: int) -> list[R]:
    """``map`` on ``threads`` threads, in order; inline for one (starting a pool costs more than a
    short recording's pass: a few milliseconds a recording in a batch)."""
    if threads <= 1:
        return [function(item) for item in items]
    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(function, items))
