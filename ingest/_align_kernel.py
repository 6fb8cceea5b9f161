"""The alignment's resampling (``ingest._align._samples``, evenly spaced frames) in compiled code.

The arithmetic is the numpy code's, operation for operation, so the samples
are equal to the bit; what goes is numpy's half-dozen (candidates x samples)
temporaries and its gathers, per coordinate.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def resample(columns, t0, step, starts, stops, u, out):  # pragma: no cover - compiled
    """out[c, k] = coordinate k (a row of ``columns``, (3, n_frames)) at n evenly spaced times from
    starts[c] to stops[c], linearly interpolated, held at the ends, less its first sample."""
    last = columns.shape[1] - 1
    for c in range(len(starts)):
        offset = (starts[c] - t0) / step
        span = (stops[c] - starts[c]) / step
        for j in range(len(u)):
            at = offset + span * u[j]
            at = min(max(at, 0.0), float(last))
            frame = min(int(at), last - 1)
            fraction = at - frame
            for k in range(columns.shape[0]):
                low = columns[k, frame]
                out[c, k, j] = low + fraction * (columns[k, frame + 1] - low)
        for k in range(columns.shape[0]):
            first = out[c, k, 0]
            for j in range(len(u)):
                out[c, k, j] -= first
