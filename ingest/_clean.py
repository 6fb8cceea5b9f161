"""Cleaning steps from raw markers to one smooth hand path, each a plain function on arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


def _edge_states(time_s: np.ndarray, track: np.ndarray, missing: np.ndarray, edges: np.ndarray, direction: int,
                 context_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at each edge frame, from least-squares quadratics over the seen samples beside it.

    Fitting, rather than passing through the last sample, keeps measurement
    noise from being read as a velocity and swung across the gap. Batched
    over all edges: the samples taken run outwards from each edge while they
    are seen and within ``context_s``.
    """
    step = float(np.median(np.diff(time_s))) if len(time_s) > 1 else 1.0
    width = max(2, int(round(context_s / max(step, 1e-9))) + 1)
    index = edges[:, None] + direction * np.arange(width)  # (g, w), outwards
    inside = (index >= 0) & (index < len(time_s))
    index = np.clip(index, 0, len(time_s) - 1)
    use = np.cumprod(inside & ~missing[index], axis=1).astype(bool)
    use &= np.abs(time_s[index] - time_s[edges][:, None]) <= context_s + 1e-9
    dt = np.where(use, time_s[index] - time_s[edges][:, None], 0.0)
    count = use.sum(axis=1)
    degree = np.minimum(2, count - 1)
    powers = dt[..., None] ** np.arange(3)  # (g, w, 3): 1, dt, dt^2
    powers[degree < 2, :, 2] = 0.0
    powers[degree < 1, :, 1] = 0.0
    weights = use[..., None].astype(float)
    normal = np.einsum("gwi,gwj->gij", powers * weights, powers)
    normal[degree < 2, 2, 2] = 1.0  # unused terms: keep the system solvable, their coefficient 0
    normal[degree < 1, 1, 1] = 1.0
    values = np.where(use[..., None], track[index], 0.0)
    rhs = np.einsum("gwi,gwk->gik", powers * weights, values)
    coeffs = np.linalg.solve(normal, rhs)  # (g, 3 terms, 3 coords)
    return coeffs[:, 0], coeffs[:, 1]


def fill_gaps(time_s: np.ndarray, track: np.ndarray, max_gap_s: float, *,
              context_s: float = 0.06) -> tuple[np.ndarray, GapReport]:
    """Fill interior gaps of one marker up to ``max_gap_s`` with a cubic from the motion on either side.

    Position and velocity at each edge of a gap come from a quadratic fitted to
    the ``context_s`` seconds of seen samples beside it, and a cubic Hermite
    joins them, so position and velocity stay continuous across the gap as a
    moving hand's do (a shape-preserving PCHIP flattens the arcs of a spiral;
    a spline through every noisy sample swings by millimetres in a long
    gap). Gaps at the ends and gaps longer than allowed are left missing and
    reported. All gaps are filled at once (an hour of 40 LEDs has many).

    track : ndarray of shape (n_frames, 3), NaN where missing -> (filled copy, report)
    """
    missing = np.isnan(track[:, 0])
    out = track.copy()
    if missing.all() or not missing.any():
        return out, GapReport(0, 0.0, 0, 0.0)
    runs = np.array(_runs(missing))
    interior = (runs[:, 0] > 0) & (runs[:, 1] < len(track))
    runs = runs[interior]
    duration = time_s[np.minimum(runs[:, 1], len(track) - 1)] - time_s[np.maximum(runs[:, 0] - 1, 0)]
    fill = duration <= max_gap_s
    todo = runs[fill]
    if len(todo):
        t0, t1 = time_s[todo[:, 0] - 1], time_s[todo[:, 1]]
        p0, v0 = _edge_states(time_s, track, missing, todo[:, 0] - 1, -1, context_s)
        p1, v1 = _edge_states(time_s, track, missing, todo[:, 1], 1, context_s)
        gap = np.repeat(np.arange(len(todo)), todo[:, 1] - todo[:, 0])
        frames = np.concatenate([np.arange(a, b) for a, b in todo]) if len(todo) < 64 else _ranges(todo)
        h = (t1 - t0)[gap, None]
        u = (time_s[frames] - t0[gap])[:, None] / h
        out[frames] = ((2 * u**3 - 3 * u**2 + 1) * p0[gap] + (u**3 - 2 * u**2 + u) * h * v0[gap]
                       + (-2 * u**3 + 3 * u**2) * p1[gap] + (u**3 - u**2) * h * v1[gap])
    filled, unfilled = duration[fill], duration[~fill]
    return out, GapReport(int(len(filled)), float(filled.max(initial=0.0)), int(len(unfilled)),
                          float(unfilled.max(initial=0.0)))


def _ranges(runs: np.ndarray) -> np.ndarray:
    """Concatenated np.arange(a, b) for each row (a, b), without a Python loop."""
    lengths = runs[:, 1] - runs[:, 0]
    starts = np.repeat(runs[:, 0] - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return starts + np.arange(lengths.sum())


def hand_point(positions: np.ndarray) -> np.ndarray:
    """The centroid of the hand's markers, steady when some of them are missing.

    Each marker's average offset from the full centroid is learnt over the
    frames where all were seen; where some are missing, the point is the
    mean of the seen markers each shifted by its offset, so the centroid does
    not jump when one drops out (for a rigid hand this is the full centroid).
    Vectorised over frames: no loop over which markers are missing.

    positions : ndarray of shape (n_frames, n_markers, 3) -> ndarray of shape (n_frames, 3)
    """
    seen = ~np.isnan(positions[..., 0])
    full = seen.all(axis=1)
    out = np.einsum("fmk->fk", positions) / positions.shape[1]  # right where every marker is seen
    if full.all():
        return out
    n_full = int(full.sum())
    offsets = np.zeros(positions.shape[1:])
    if n_full:
        mean_position = sum(np.einsum("fmk->mk", positions[a : a + 50_000][full[a : a + 50_000]])
                            for a in range(0, len(positions), 50_000)) / n_full  # in blocks: no full-size copy
        offsets = mean_position.mean(axis=0) - mean_position
    partial = np.flatnonzero(~full)
    mask = seen[partial]
    count = mask.sum(axis=1)
    total = np.nansum(positions[partial], axis=1) + mask.astype(float) @ offsets
    with np.errstate(invalid="ignore", divide="ignore"):
        out[partial] = total / count[:, None]
    out[partial[count == 0]] = np.nan
    return out


def lowpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass along the first axis."""
    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2 or len(signal) < 16:
        return signal.copy()
    from scipy.signal import butter, sosfiltfilt  # half a second to import: only when filtering

    sos = butter(4, cutoff_hz, fs=rate_hz, output="sos")
    return sosfiltfilt(sos, signal, axis=0, padlen=min(len(signal) - 1, 3 * 7))


@dataclass(frozen=True)
class Segment:
    start: int  # first frame of the movement
    stop: int  # last frame of the movement, inclusive
    peak_speed: float  # units per second


def find_movements(
    time_s: np.ndarray, path: np.ndarray, *, threshold: float = 0.05, rest: float = 0.005,
    min_duration_s: float = 0.3, min_pause_s: float | None = None,
) -> list[Segment]:
    """The movements of a recording, from the hand's speed relative to its peak.

    A movement is a group of stretches of at least 50 ms above ``threshold``
    times the peak speed; stretches closer than ``min_pause_s`` belong to one
    movement (so a slow-down at the turn of a spiral does not split it), and
    with ``min_pause_s=None`` everything from the first stretch to the last is
    one movement. Each is widened on both sides for as long as the speed
    keeps falling and is above ``rest`` times the peak: a movement that starts
    from rest is kept whole, as the stored movements are, while the jitter of
    a hand at rest (noise, drift, filled gaps) never widens it further. The
    boundaries are rough by tens of milliseconds; the database alignment
    (ingest._align) refines them.
    """
    speed = np.linalg.norm(np.gradient(path, time_s, axis=0), axis=1)
    peak = float(np.nanmax(speed)) if np.isfinite(speed).any() else 0.0
    if peak <= 0:
        return []
    runs = [(a, b) for a, b in _runs(speed > threshold * peak) if time_s[b - 1] - time_s[a] >= 0.05]
    groups: list[list[int]] = []
    for a, b in runs:
        if groups and (min_pause_s is None or time_s[a] - time_s[groups[-1][1] - 1] < min_pause_s):
            groups[-1][1] = b
        else:
            groups.append([a, b])
    out = []
    for a, b in groups:
        start, stop = _widen(speed, a, -1, rest * peak), _widen(speed, b - 1, 1, rest * peak)
        if time_s[stop] - time_s[start] >= min_duration_s:
            out.append(Segment(int(start), int(stop), float(speed[start : stop + 1].max())))
    return out


def find_movement(time_s: np.ndarray, path: np.ndarray, **options) -> Segment | None:
    """The whole movement, from the first stretch of motion to the last (see find_movements)."""
    found = find_movements(time_s, path, **options)
    return found[0] if found else None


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


def reject_outliers(time_s: np.ndarray, track: np.ndarray, max_speed: float, half_window: int = 3
                    ) -> tuple[np.ndarray, int]:
    """Mark as missing the samples a hand could not have reached: glitches beyond ``max_speed``.

    Each seen sample is compared with the median of itself and its
    ``half_window`` seen neighbours on either side; a hand moving at no more
    than ``max_speed`` cannot be further from that median than it travels in
    the window's time span, so a sample that is further is a glitch. The
    median ignores glitches of up to ``half_window`` frames, so a jump that
    lasts a few frames is caught as well as a single spike.

    track : (n_frames, 3), NaN where missing; max_speed in track units per second (0: off).
    Returns the cleaned track (the same array when nothing was removed) and how many samples were removed.
    """
    missing = np.isnan(track[:, 0])
    seen = np.flatnonzero(~missing)
    if max_speed <= 0 or len(seen) < 2 * half_window + 1:
        return track, 0
    values, times = (track[seen], time_s[seen]) if missing.any() else (track, time_s)
    # Only a sample next to a step faster than the limit can be a glitch: test those alone.
    step = np.diff(values, axis=0)
    fast = np.flatnonzero(np.einsum("ij,ij->i", step, step) > (max_speed * np.diff(times)) ** 2)
    if not len(fast):
        return track, 0  # nothing to remove: the track itself, no copy
    out = track.copy()
    near = np.unique(np.clip((fast[:, None] + np.arange(-half_window, half_window + 2)).ravel(), 0, len(seen) - 1))
    window = np.clip(near[:, None] + np.arange(-half_window, half_window + 1), 0, len(seen) - 1)
    median = np.median(values[window], axis=1)
    span = np.abs(times[window] - times[near, None]).max(axis=1)
    glitch = near[np.linalg.norm(values[near] - median, axis=1) > max_speed * np.maximum(span, 1e-9)]
    out[seen[glitch]] = np.nan
    return out, int(len(glitch))


def rigid_fill(positions: np.ndarray, tolerance: float) -> tuple[np.ndarray, int]:
    """Rebuild missing markers of a rigid body from the ones seen in the same frame.

    The body's shape is taken from the first frame where every marker is
    seen; in a frame where at least three markers are seen and they fit that
    shape within ``tolerance`` (rms, file units), the missing ones are placed
    by the best rigid motion of the shape onto the seen ones (Kabsch, batched
    over frames). Frames with fewer markers, or markers that do not move as
    one body, are left alone.

    positions : (n_frames, n_markers, 3) -> (filled copy, markers rebuilt)
    """
    out = positions.copy()
    seen = ~np.isnan(positions[..., 0])
    full = np.flatnonzero(seen.all(axis=1))
    if positions.shape[1] < 4 or not len(full):
        return out, 0  # three markers: with one missing, two cannot fix a rotation
    frames = np.flatnonzero(~seen.all(axis=1) & (seen.sum(axis=1) >= 3))
    if not len(frames):
        return out, 0
    template = positions[full[0]]
    w = seen[frames].astype(float)[..., None]  # (f, m, 1)
    points = np.where(w > 0, positions[frames], 0.0)
    n = w.sum(axis=1)  # (f, 1)
    a = (w * template).sum(axis=1) / n
    b = (w * points).sum(axis=1) / n
    h = np.einsum("fmi,fmj->fij", w * (template - a[:, None]), w * (points - b[:, None]))
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("fji,fkj->fik", vt, u)))
    flip = np.ones((len(frames), 3))
    flip[:, 2] = d
    rotation = np.einsum("fji,fj,fkj->fik", vt, flip, u)  # V diag(1, 1, d) U^T
    fitted = np.einsum("fij,mj->fmi", rotation, template) + (b - np.einsum("fij,fj->fi", rotation, a))[:, None]
    error = np.where(w[..., 0] > 0, np.sum((fitted - points) ** 2, axis=2), 0.0).sum(axis=1) / n[:, 0]
    good = np.sqrt(error) <= tolerance
    fill = ~seen[frames] & good[:, None]
    block = out[frames]
    block[fill] = fitted[fill]
    out[frames] = block
    return out, int(fill.sum())


def noise_estimate(raw: np.ndarray, smooth: np.ndarray, rate_hz: float, window_s: float = 0.5) -> float:
    """Measurement noise, rms per coordinate: what the low-pass removes where the hand is stillest.

    During a movement the filter also removes some of the movement, so the
    estimate is taken over the quietest ``window_s`` seconds.
    """
    residual = np.nanmean((raw - smooth) ** 2, axis=1)
    width = max(int(window_s * rate_hz), 1)
    if len(residual) <= width:
        return float(np.sqrt(np.nanmean(residual)))
    return float(np.sqrt(np.convolve(residual, np.ones(width) / width, mode="valid").min()))


def resample_arclength(path: np.ndarray, n_samples: int) -> np.ndarray:
    """The path at ``n_samples`` points spread evenly along its length (timing discarded)."""
    distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if distance[-1] <= 0:
        return np.repeat(path[:1], n_samples, axis=0)
    keep = np.concatenate([[True], np.diff(distance) > 0])
    grid = np.linspace(0.0, distance[-1], n_samples)
    return np.stack([np.interp(grid, distance[keep], path[keep, k]) for k in range(path.shape[1])], axis=1)


def resample(time_s: np.ndarray, path: np.ndarray, n_samples: int) -> np.ndarray:
    """The path at ``n_samples`` instants spread evenly over its time span (linear interpolation)."""
    grid = np.linspace(time_s[0], time_s[-1], n_samples)
    return np.stack([np.interp(grid, time_s, path[:, k]) for k in range(path.shape[1])], axis=1)
