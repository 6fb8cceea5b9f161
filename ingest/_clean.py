"""Cleaning steps from raw markers to one smooth hand path, each a plain function on arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt


@dataclass(frozen=True)
class GapReport:
    """What gap filling did for one marker."""

    filled: int  # gaps filled
    longest_filled_s: float
    unfilled: int  # gaps longer than allowed, left missing
    longest_unfilled_s: float


def _runs(missing: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [start, stop) where ``missing`` is True."""
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def fill_gaps(time_s: np.ndarray, track: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, GapReport]:
    """Fill interior gaps of one marker up to ``max_gap_s`` with a cubic spline through the seen samples.

    The spline keeps position, velocity and acceleration continuous across a
    gap, as a moving hand does (a shape-preserving PCHIP flattens the arcs of
    a spiral). Gaps at the ends of the recording and gaps longer than allowed
    are left missing and reported.

    track : ndarray of shape (n_frames, 3), NaN where missing -> (filled copy, report)
    """
    missing = np.isnan(track[:, 0])
    seen = np.flatnonzero(~missing)
    out = track.copy()
    if seen.size < 2 or not missing.any():
        return out, GapReport(0, 0.0, 0, 0.0)
    interpolate = CubicSpline(time_s[seen], track[seen], axis=0, extrapolate=False)
    filled, unfilled = [], []
    for start, stop in _runs(missing):
        interior = start > 0 and stop < len(track)
        duration = time_s[min(stop, len(track) - 1)] - time_s[max(start - 1, 0)]
        if interior and duration <= max_gap_s:
            out[start:stop] = interpolate(time_s[start:stop])
            filled.append(duration)
        elif interior:
            unfilled.append(duration)
    return out, GapReport(len(filled), max(filled, default=0.0), len(unfilled), max(unfilled, default=0.0))


def hand_point(positions: np.ndarray) -> np.ndarray:
    """The centroid of the hand's markers, steady when some of them are missing.

    Where a marker is missing, the centroid of the others is shifted by their
    average offset from the full centroid over the frames where all were
    seen: the markers ride on one rigid hand, so the centroid does not jump
    when one drops out.

    positions : ndarray of shape (n_frames, n_markers, 3) -> ndarray of shape (n_frames, 3)
    """
    seen = ~np.isnan(positions[..., 0])
    full = seen.all(axis=1)
    out = np.full((len(positions), 3), np.nan)
    out[full] = positions[full].mean(axis=1)
    if full.all():
        return out
    for pattern in np.unique(seen[~full], axis=0):
        if not pattern.any():
            continue
        rows = np.flatnonzero((seen == pattern).all(axis=1))
        partial = positions[rows][:, pattern].mean(axis=1)
        if full.any():
            correction = (positions[full].mean(axis=1) - positions[full][:, pattern].mean(axis=1)).mean(axis=0)
        else:
            correction = np.zeros(3)
        out[rows] = partial + correction
    return out


def lowpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass along the first axis."""
    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2 or len(signal) < 16:
        return signal.copy()
    sos = butter(4, cutoff_hz, fs=rate_hz, output="sos")
    return sosfiltfilt(sos, signal, axis=0, padlen=min(len(signal) - 1, 3 * 7))


@dataclass(frozen=True)
class Segment:
    start: int  # first frame of the movement
    stop: int  # last frame of the movement, inclusive
    peak_speed: float  # units per second


def find_movement(
    time_s: np.ndarray, path: np.ndarray, *, threshold: float = 0.05, rest: float = 0.005,
    min_duration_s: float = 0.3,
) -> Segment | None:
    """Onset and offset of the movement, from the hand's speed relative to its peak.

    The movement is everything between the first and the last stretch of at
    least 50 ms above ``threshold`` times the peak speed (so a slow-down at
    the turn of a spiral does not split it), widened on both sides to where
    the hand is at rest (below ``rest`` times the peak): a movement that
    starts from rest is kept whole, as the stored movements are.
    """
    speed = np.linalg.norm(np.gradient(path, time_s, axis=0), axis=1)
    peak = float(np.nanmax(speed)) if np.isfinite(speed).any() else 0.0
    if peak <= 0:
        return None
    runs = [(a, b) for a, b in _runs(speed > threshold * peak) if time_s[b - 1] - time_s[a] >= 0.05]
    if not runs:
        return None
    start, stop = runs[0][0], runs[-1][1] - 1
    # Rest is judged against the stillest quarter second too, so that sensor
    # noise at rest does not read as movement.
    window = max(int(0.25 / np.median(np.diff(time_s))), 1)
    floor = np.convolve(speed, np.ones(window) / window, mode="valid").min() if len(speed) > window else 0.0
    still = speed <= max(rest * peak, 2.0 * floor)
    before = np.flatnonzero(still[:start])
    after = np.flatnonzero(still[stop:])
    start = before[-1] if before.size else 0
    stop = stop + after[0] if after.size else len(speed) - 1
    if time_s[stop] - time_s[start] < min_duration_s:
        return None
    return Segment(int(start), int(stop), peak)


AXIS_NAMES = {"x": 0, "y": 1, "z": 2}


def parse_axes(spec: str) -> np.ndarray:
    """The matrix that maps lab coordinates to robot coordinates, from e.g. "-z,-x,y".

    Entry i names the signed lab axis that becomes robot axis i. Raises
    ValueError for anything that is not a signed permutation of x, y, z.
    """
    parts = [p.strip().lower() for p in spec.split(",")]
    if len(parts) != 3:
        raise ValueError(f"--axes needs three comma-separated signed axes like -z,-x,y, got {spec!r}")
    matrix = np.zeros((3, 3))
    for row, part in enumerate(parts):
        sign = -1.0 if part.startswith("-") else 1.0
        name = part.lstrip("+-")
        if name not in AXIS_NAMES:
            raise ValueError(f"--axes entry {part!r} is not x, y or z (optionally signed)")
        matrix[row, AXIS_NAMES[name]] = sign
    if sorted(np.abs(matrix).argmax(axis=1)) != [0, 1, 2]:
        raise ValueError(f"--axes {spec!r} must name each of x, y and z once")
    return matrix


def resample(time_s: np.ndarray, path: np.ndarray, n_samples: int) -> np.ndarray:
    """The path at ``n_samples`` instants spread evenly over its time span (linear interpolation)."""
    grid = np.linspace(time_s[0], time_s[-1], n_samples)
    return np.stack([np.interp(grid, time_s, path[:, k]) for k in range(path.shape[1])], axis=1)
