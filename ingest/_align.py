"""Time alignment of a demonstration to the stored movements.

Speed thresholds find roughly where a movement starts and stops, but a
movement that starts from rest creeps off so slowly (speed grows as t^2
under minimum jerk) that any threshold lands tens of milliseconds late, and
noise or a slow drift at rest moves it further. For a spiral that error is a
phase error: a 3 % timing error puts the outer turn tens of degrees off,
which the lasso can only explain with many bases.

The stored movements say what a movement of this kind looks like from start
to stop, so the onset and offset are refined against them: every pair of
boundaries within a window around the detected ones is resampled to the
database's samples, and the pair that k stored movements explain best wins
(shift-invariant sparse coding, restricted to start and stop). The search is
coarse-to-fine and batched: about 7 ms a recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dictionary import compiled, greedy_residuals

# Coarse to fine: (half-width of the search around the best so far, step), seconds; the first
# half-width is the window itself. 21 x 21 + 11 x 11 + 5 x 5 candidates instead of 41 x 41.
STAGES = ((None, 0.02), (0.02, 0.004), (0.004, 0.002))


# What the compiled twins of the alignment's loops save a recording, against COLD_START_S in
# dictionary.compiled (measured together: docs/batch.md).
SAVED_S_PER_RECORDING = 0.0025


def plan_kernels(recordings: int, numpy_s: float = 0.0) -> bool:
    """Load the compiled kernels now when ``recordings`` to align make them pay
    (``dictionary.compiled``): a batch does before it starts its workers, which then inherit them.

    Parameters
    ----------
    recordings : int
        How many recordings this process (or the workers it forks) will ingest.
    numpy_s : float
        What else the kernels would save ahead, seconds (the best-subset searches of a batch).

    Returns
    -------
    bool
        Whether the compiled kernels are loaded and used.
    """
    if not compiled.plan(recordings * SAVED_S_PER_RECORDING + numpy_s):
        return False
    t = np.arange(0.0, 2.0, 0.01)
    path = np.stack([np.sin(t), np.cos(t), t], axis=1)
    bases = np.stack([path[::20][:8] * (i + 1) for i in range(4)])
    align_to_bases(t, path, 0.5, 1.5, bases, window_s=0.02, k=2)  # each kernel's first call
    return compiled.kernel(_load_kernel) is not None


@dataclass(frozen=True)
class Alignment:
    start_s: float
    stop_s: float
    residual: float  # relative residual of the best k-term fit at these boundaries
    residual_detected: float  # the same at the boundaries the speed thresholds found


def between(
    time_s: np.ndarray, path: np.ndarray, starts: np.ndarray, stops: np.ndarray, n_samples: int
) -> np.ndarray:
    """The path resampled evenly between each start and stop, moved to start at the origin
    (linear interpolation, held at the ends as np.interp holds).

    Returns an ndarray of shape (n_candidates, n_samples, 3).
    """
    return np.ascontiguousarray(_samples(time_s, path, starts, stops, n_samples).transpose(0, 2, 1))


def _samples(
    time_s: np.ndarray, path: np.ndarray, starts: np.ndarray, stops: np.ndarray, n_samples: int
) -> np.ndarray:
    """between()'s samples, a coordinate's side by side: shape (n_candidates, 3, n_samples).

    Where the frames are evenly spaced (a cleaned recording's are), the frame index is arithmetic
    where np.interp searches for it: for the alignment's 600 candidates a recording, 3x faster and
    equal to np.interp to rounding."""
    u = np.linspace(0.0, 1.0, n_samples)
    out = np.empty((len(starts), path.shape[1], n_samples))
    # the frame step where the frames are evenly spaced (np.interp's search otherwise)
    step = (time_s[-1] - time_s[0]) / (len(time_s) - 1) if _even(time_s) else None
    if step is not None and (resample := compiled.kernel(_load_kernel)) is not None:
        columns = np.ascontiguousarray(path.T, dtype=float)
        plain = [np.ascontiguousarray(a, dtype=float) for a in (starts, stops)]
        resample(columns, float(time_s[0]), step, *plain, u, out)  # ingest._align_kernel
        return out
    with compiled.numpy_time():
        _samples_numpy(time_s, path, starts, stops, u, step, out)
    return out


def _load_kernel():
    from ingest._align_kernel import resample

    return resample


def _samples_numpy(time_s, path, starts, stops, u, step: float | None, out: np.ndarray) -> None:
    if step is not None:
        at = ((starts - time_s[0]) / step)[:, None] + ((stops - starts) / step)[:, None] * u
        at = np.clip(at, 0, len(time_s) - 1)
        frame = np.minimum(at.astype(np.intp), len(time_s) - 2)
        fraction = at - frame
        for k, column in enumerate(np.ascontiguousarray(path.T)):
            low = column[frame]
            out[:, k] = low + fraction * (column[frame + 1] - low)
    else:
        grid = starts[:, None] + (stops - starts)[:, None] * u
        for k in range(path.shape[1]):
            out[:, k] = np.interp(grid, time_s, path[:, k])
    out -= out[:, :, :1]


def _even(time_s: np.ndarray) -> bool:
    """Whether the frames are evenly spaced, to rounding."""
    if len(time_s) < 2:
        return False
    step = (time_s[-1] - time_s[0]) / (len(time_s) - 1)
    return step > 0 and bool(np.abs(np.diff(time_s) - step).max() <= 1e-9 * step)


def _candidates(
    centre: tuple[float, float],
    half_width: float,
    step: float,
    limits: tuple[float, float],
    min_duration_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.arange(-half_width, half_width + step / 2, step)
    starts = np.clip(centre[0] + offsets, *limits)
    stops = np.clip(centre[1] + offsets, *limits)
    starts, stops = (a.ravel() for a in np.meshgrid(starts, stops, indexing="ij"))
    keep = stops - starts >= min_duration_s
    return starts[keep], stops[keep]


def align_to_bases(
    time_s: np.ndarray,
    path: np.ndarray,
    start_s: float,
    stop_s: float,
    bases: np.ndarray,
    *,
    window_s: float = 0.2,
    k: int = 4,
    min_duration_s: float = 0.3,
) -> Alignment:
    """Refine a movement's start and stop to where k stored movements explain it best.

    Parameters
    ----------
    time_s, path : the whole cleaned recording, shapes (n,) and (n, 3).
    start_s, stop_s : the detected boundaries.
    bases : ndarray of shape (n_bases, n_samples, 3), the stored movements.
    window_s : how far either boundary may move.
    """
    n_bases, n_samples, _ = bases.shape
    # features a coordinate's samples side by side, as _samples gives the candidates'
    d = bases.transpose(0, 2, 1).reshape(n_bases, -1).T
    gram = d.T @ d
    limits = (float(time_s[0]), float(time_s[-1]))

    def score(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        ys = _samples(time_s, path, starts, stops, n_samples).reshape(len(starts), -1)
        return greedy_residuals(d, ys, k, gram=gram)

    detected = float(score(np.array([start_s]), np.array([stop_s]))[0])
    best, residual = (start_s, stop_s), detected
    for half_width, step in STAGES:
        starts, stops = _candidates(
            best,
            window_s if half_width is None else min(half_width, window_s),
            step,
            limits,
            min_duration_s,
        )
        if not len(starts):
            break
        residuals = score(starts, stops)
        i = int(residuals.argmin())
        best, residual = (float(starts[i]), float(stops[i])), float(residuals[i])
    if residual >= detected:
        return Alignment(start_s, stop_s, detected, detected)
    return Alignment(best[0], best[1], residual, detected)
