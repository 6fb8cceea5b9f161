"""How many threads a whole-recording pass over the markers may use."""

from __future__ import annotations

import os

LIMIT: int | None = None  # None: a core each; batch workers, already one per core, set 1


def set_thread_limit(n: int | None) -> None:
    """Cap the threads a pass over the markers may use (None: a core each). Batch workers set 1."""
    global LIMIT
    if n is not None and n < 1:
        raise ValueError(f"the thread limit must be at least 1, got {n}")
    LIMIT = n


def threads_for(size: int) -> int:
    """Threads for ``size`` samples: one for a short recording (threads cost more than they save), else a core each.

    Markers are independent, and numpy lets go of the GIL on whole tracks, so
    passes that go marker by marker run on every core the process may use.
    """
    if size < 3_000_000:
        return 1
    if LIMIT is not None:
        return max(1, LIMIT)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(4, cores))
