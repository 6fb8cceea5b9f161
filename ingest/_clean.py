"""Cleaning steps from raw markers to one smooth hand path, each a plain function on arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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


def _edge_state(time_s: np.ndarray, track: np.ndarray, at: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at time ``at`` from a least-squares quadratic through a few samples.

    Fitting, rather than passing through the last sample, keeps measurement
    noise from being read as a velocity and swung across the gap.
    """
    dt = time_s - at
    degree = min(2, len(dt) - 1)
    coeffs = np.polynomial.polynomial.polyfit(dt, track, degree)
    velocity = coeffs[1] if degree >= 1 else np.zeros(track.shape[1])
    return coeffs[0], velocity


def _hermite(t0: float, t1: float, p0, v0, p1, v1, time_s: np.ndarray) -> np.ndarray:
    h = t1 - t0
    u = ((time_s - t0) / h)[:, None]
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1


def fill_gaps(time_s: np.ndarray, track: np.ndarray, max_gap_s: float, *,
              context_s: float = 0.06) -> tuple[np.ndarray, GapReport]:
    """Fill interior gaps of one marker up to ``max_gap_s`` with a cubic from the motion on either side.

    Position and velocity at each edge of a gap come from a quadratic fitted to
    the ``context_s`` seconds of seen samples beside it, and a cubic Hermite
    joins them, so position and velocity stay continuous across the gap as a
    moving hand's do (a shape-preserving PCHIP flattens the arcs of a spiral;
    a spline through every noisy sample swings by millimetres in a long
    gap). Gaps at the ends and gaps longer than allowed are left missing and
    reported.

    track : ndarray of shape (n_frames, 3), NaN where missing -> (filled copy, report)
    """
    missing = np.isnan(track[:, 0])
    out = track.copy()
    if missing.all() or not missing.any():
        return out, GapReport(0, 0.0, 0, 0.0)
    filled, unfilled = [], []
    for start, stop in _runs(missing):
        interior = start > 0 and stop < len(track)
        duration = time_s[min(stop, len(track) - 1)] - time_s[max(start - 1, 0)]
        if interior and duration <= max_gap_s:
            before = _side(time_s, missing, start - 1, -1, context_s)
            after = _side(time_s, missing, stop, 1, context_s)
            t0, t1 = time_s[start - 1], time_s[stop]
            p0, v0 = _edge_state(time_s[before], track[before], t0)
            p1, v1 = _edge_state(time_s[after], track[after], t1)
            out[start:stop] = _hermite(t0, t1, p0, v0, p1, v1, time_s[start:stop])
            filled.append(duration)
        elif interior:
            unfilled.append(duration)
    return out, GapReport(len(filled), max(filled, default=0.0), len(unfilled), max(unfilled, default=0.0))


def _side(time_s: np.ndarray, missing: np.ndarray, edge: int, direction: int, context_s: float) -> np.ndarray:
    """Indices of the seen samples next to a gap, from ``edge`` outwards, within ``context_s``."""
    indices = []
    i = edge
    while 0 <= i < len(missing) and not missing[i] and abs(time_s[i] - time_s[edge]) <= context_s:
        indices.append(i)
        i += direction
    return np.array(sorted(indices))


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
    the turn of a spiral does not split it), widened on both sides for as
    long as the speed keeps falling and is above ``rest`` times the peak: a
    movement that starts from rest is kept whole, as the stored movements
    are, while the jitter of a hand at rest (noise, drift, filled gaps) never
    widens it further. The boundaries are rough by tens of milliseconds; the
    database alignment (ingest._align) refines them.
    """
    speed = np.linalg.norm(np.gradient(path, time_s, axis=0), axis=1)
    peak = float(np.nanmax(speed)) if np.isfinite(speed).any() else 0.0
    if peak <= 0:
        return None
    runs = [(a, b) for a, b in _runs(speed > threshold * peak) if time_s[b - 1] - time_s[a] >= 0.05]
    if not runs:
        return None
    start = _widen(speed, runs[0][0], -1, rest * peak)
    stop = _widen(speed, runs[-1][1] - 1, 1, rest * peak)
    if time_s[stop] - time_s[start] < min_duration_s:
        return None
    return Segment(int(start), int(stop), peak)


def _widen(speed: np.ndarray, i: int, direction: int, rest: float) -> int:
    """Step outward from frame i while the speed keeps falling and the hand is not yet at rest."""
    while 0 <= i + direction < len(speed) and speed[i] > rest and speed[i + direction] < speed[i]:
        i += direction
    return i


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
