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


def _runs(missing: np.ndarray) -> np.ndarray:
    """Half-open index ranges [start, stop) where ``missing`` is True, shape (n_runs, 2)."""
    edges = np.flatnonzero(np.diff(missing.astype(np.int8), prepend=0, append=0))
    return edges.reshape(-1, 2)


def _edge_states(
    time_s: np.ndarray,
    track: np.ndarray,
    missing: np.ndarray,
    edges: np.ndarray,
    direction: int,
    context_s: float,
    step_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at each edge frame, from least-squares quadratics over the seen samples
    beside it.

    Fitting, rather than passing through the last sample, keeps measurement
    noise from being read as a velocity and swung across the gap. Batched
    over all edges: the samples taken run outwards from each edge while they
    are seen and within ``context_s`` (about ``context_s / step_s`` frames).
    """
    width = max(2, int(round(context_s / max(step_s, 1e-9))) + 1)
    index = edges[:, None] + direction * np.arange(width)  # (g, w), outwards
    inside = (index >= 0) & (index < len(time_s))
    index = np.clip(index, 0, len(time_s) - 1)
    dt = time_s[index] - time_s[edges][:, None]
    use = np.logical_and.accumulate(
        inside & ~missing[index] & (np.abs(dt) <= context_s + 1e-9), axis=1
    )
    # in [-1, 1]: the normal equations stay well conditioned
    u = np.where(use, dt / max(context_s, 1e-9), 0.0)
    u2 = u * u  # products, not u ** 3: numpy's general power is ten times slower
    values = np.where(use[..., None], track[index], 0.0)  # (g, w, 3)
    r0, r1, r2 = (
        values.sum(axis=1),
        np.einsum("gw,gwk->gk", u, values),
        np.einsum("gw,gwk->gk", u2, values),
    )
    # The normal matrix [[n00 n01 n02] [n01 n11 n12] [n02 n12 n22]]; where there are too few
    # samples for a term, its row and column are the identity's and its coefficient is 0.
    count = use.sum(axis=1)
    quadratic, linear = count >= 3, count >= 2
    n00, n01, n11 = (
        count.astype(float),
        np.where(linear, u.sum(axis=1), 0.0),
        np.where(linear, u2.sum(axis=1), 1.0),
    )
    n02 = np.where(quadratic, n11, 0.0)
    n12, n22 = (
        np.where(quadratic, (u2 * u).sum(axis=1), 0.0),
        np.where(quadratic, (u2 * u2).sum(axis=1), 1.0),
    )
    r1, r2 = np.where(linear[:, None], r1, 0.0), np.where(quadratic[:, None], r2, 0.0)
    # The first two rows of its inverse, by cofactors (3 x 3, symmetric: no batched LAPACK call
    # needed).
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12
    det = (n00 * c00 + n01 * c01 + n02 * c02)[:, None]
    position = (c00[:, None] * r0 + c01[:, None] * r1 + c02[:, None] * r2) / det
    velocity = (
        (c01[:, None] * r0 + c11[:, None] * r1 + c12[:, None] * r2) / det / max(context_s, 1e-9)
    )
    return position, velocity


def fill_gaps(
    time_s: np.ndarray,
    track: np.ndarray,
    max_gap_s: float,
    *,
    context_s: float = 0.06,
    out: np.ndarray | None = None,
) -> tuple[np.ndarray, GapReport]:
    """Fill interior gaps of one marker up to ``max_gap_s`` with a cubic from the motion on either
    side.

    Position and velocity at each edge of a gap come from a quadratic fitted to
    the ``context_s`` seconds of seen samples beside it, and a cubic Hermite
    joins them, so position and velocity stay continuous across the gap as a
    moving hand's do (a shape-preserving PCHIP flattens the arcs of a spiral;
    a spline through every noisy sample swings by millimetres in a long
    gap). Gaps at the ends and gaps longer than allowed are left missing and
    reported. All gaps are filled at once (an hour of 40 LEDs has many).

    Parameters
    ----------
    time_s : ndarray of shape (n,)
    track : ndarray of shape (n, 3)
        One marker, NaN where unseen.
    max_gap_s : float
    context_s : float
    out : ndarray of shape (n, 3), optional
        Where to write the filled track (``track`` itself to fill in place); a new array by default.

    Returns
    -------
    (ndarray of shape (n, 3), GapReport)
        The filled copy, and what was filled.
    """
    missing = np.isnan(track[:, 0])
    out = _output(track, out)
    if missing.all() or not missing.any():
        return out, GapReport(0, 0.0, 0, 0.0)
    runs = _runs(missing)
    interior = (runs[:, 0] > 0) & (runs[:, 1] < len(track))
    runs = runs[interior]
    duration = (
        time_s[np.minimum(runs[:, 1], len(track) - 1)] - time_s[np.maximum(runs[:, 0] - 1, 0)]
    )
    fill = duration <= max_gap_s
    todo = runs[fill]
    if len(todo):
        t0, t1 = time_s[todo[:, 0] - 1], time_s[todo[:, 1]]
        # The frame step, from the frames beside the gaps (a median over the whole recording costs
        # more).
        step = float(
            np.median(time_s[np.minimum(todo[:, 1] + 1, len(track) - 1)] - time_s[todo[:, 1]])
        )
        if not step > 0:  # the gaps are all at the last frames
            step = float(np.median(np.diff(time_s)))
        p0, v0 = _edge_states(time_s, track, missing, todo[:, 0] - 1, -1, context_s, step)
        p1, v1 = _edge_states(time_s, track, missing, todo[:, 1], 1, context_s, step)
        gap = np.repeat(np.arange(len(todo)), todo[:, 1] - todo[:, 0])
        frames = (
            np.concatenate([np.arange(a, b) for a, b in todo]) if len(todo) < 64 else _ranges(todo)
        )
        h = (t1 - t0)[gap, None]
        u = (time_s[frames] - t0[gap])[:, None] / h
        out[frames] = (
            (2 * u**3 - 3 * u**2 + 1) * p0[gap]
            + (u**3 - 2 * u**2 + u) * h * v0[gap]
            + (-2 * u**3 + 3 * u**2) * p1[gap]
            + (u**3 - u**2) * h * v1[gap]
        )
    filled, unfilled = duration[fill], duration[~fill]
    return out, GapReport(
        int(len(filled)),
        float(filled.max(initial=0.0)),
        int(len(unfilled)),
        float(unfilled.max(initial=0.0)),
    )


def _output(source: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """Where a step writes its result: ``out`` holding ``source`` (itself, in place), or a copy that
    keeps the source's memory layout (a column-major track stays column-major)."""
    if out is None:
        return source.copy(order="K")
    if out is not source:
        out[...] = source
    return out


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

    Parameters
    ----------
    positions : ndarray of shape (n, markers, 3)
        NaN where a marker was not seen.

    Returns
    -------
    ndarray of shape (n, 3)
    """
    seen = ~np.isnan(positions[..., 0])
    full = seen.all(axis=1)
    out = positions.sum(axis=1) / positions.shape[1]  # right where every marker is seen
    if full.all():
        return out
    n_full = int(full.sum())
    offsets = np.zeros(positions.shape[1:])
    if n_full:
        # Summed stretch by stretch of full frames: no temporary the size of the recording.
        starts = _runs(full).ravel()
        starts = starts[:-1] if starts[-1] == len(full) else starts
        # a view for C-ordered and column-major arrays alike
        flat = positions.reshape(len(positions), -1)
        mean_position = (
            np.add.reduceat(flat, starts, axis=0)[0::2].sum(axis=0).reshape(positions.shape[1:])
            / n_full
        )
        offsets = mean_position.mean(axis=0) - mean_position
    partial = np.flatnonzero(~full)
    mask = seen[partial]
    count = mask.sum(axis=1)
    total = np.nansum(positions[partial], axis=1) + mask.astype(float) @ offsets
    with np.errstate(invalid="ignore", divide="ignore"):
        out[partial] = total / count[:, None]
    out[partial[count == 0]] = np.nan
    return out


def lowpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass along the first axis: a 4th-order filter run forwards and
    backwards.

    Applied in the frequency domain, with the gain of the forward-backward
    pair, 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs)) ** (2 order)) -- the
    digital Butterworth of the bilinear transform, squared -- so it matches
    scipy's ``sosfiltfilt(butter(order, fc, fs=fs, output="sos"), ...)``
    away from the ends, in one FFT instead of a recursive loop (and without
    scipy's import time). As filtfilt does, each end is extended by an odd
    reflection, long enough for the filter's response to die out, so the
    ends do not ring.

    Parameters
    ----------
    signal : ndarray of shape (n, ...)
    rate_hz, cutoff_hz : float
    order : int

    Returns
    -------
    ndarray
        The same shape.
    """
    n = len(signal)
    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2 or n < 16:
        return signal.copy()
    pad = min(n - 1, int(np.ceil(4 * rate_hz / cutoff_hz)))  # four periods of the cut-off
    # a length the FFT is quick at, where it can be
    tail = min(n - 1, _fast_length(n + 2 * pad) - n - pad)
    extended = np.concatenate(
        [2 * signal[0] - signal[pad:0:-1], signal, 2 * signal[-1] - signal[-2 : -tail - 2 : -1]]
    )
    frequency = np.fft.rfftfreq(len(extended), d=1.0 / rate_hz)
    ratio = np.tan(np.pi * frequency / rate_hz) / np.tan(np.pi * cutoff_hz / rate_hz)
    with np.errstate(over="ignore"):
        gain = 1.0 / (1.0 + ratio ** (2 * order))
    spectrum = np.fft.rfft(extended, axis=0) * gain.reshape(-1, *([1] * (signal.ndim - 1)))
    return np.fft.irfft(spectrum, n=len(extended), axis=0)[pad : pad + n]


def _fast_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n: lengths the FFT handles fastest."""
    best, p5 = 2 * n, 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            p235 = p35
            while p235 < n:
                p235 *= 2
            best = min(best, p235)
            p35 *= 3
        p5 *= 5
    return best


@dataclass(frozen=True)
class Segment:
    start: int  # first frame of the movement
    stop: int  # last frame of the movement, inclusive
    peak_speed: float  # units per second


def find_movements(
    time_s: np.ndarray,
    path: np.ndarray,
    *,
    threshold: float = 0.05,
    rest: float = 0.005,
    min_duration_s: float = 0.3,
    min_pause_s: float | None = None,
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

    Parameters
    ----------
    time_s : ndarray of shape (n,)
    path : ndarray of shape (n, 3)
    threshold, rest : float
        Fractions of the peak speed: in motion above ``threshold``, at rest below ``rest``.
    min_duration_s : float
    min_pause_s : float, optional

    Returns
    -------
    list of Segment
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
    """The whole movement, from the first stretch of motion to the last (see find_movements).

    Parameters
    ----------
    time_s : ndarray of shape (n,)
    path : ndarray of shape (n, 3)
    **options
        As ``find_movements``.

    Returns
    -------
    Segment or None
        None when the hand never moves.
    """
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

    Parameters
    ----------
    spec : str

    Returns
    -------
    ndarray of shape (3, 3)
    """
    parts = [p.strip().lower() for p in spec.split(",")]
    if len(parts) != 3:
        raise ValueError(f"needs three comma-separated signed axes like -z,-x,y, got {spec!r}")
    matrix = np.zeros((3, 3))
    for row, part in enumerate(parts):
        sign = -1.0 if part.startswith("-") else 1.0
        name = part.lstrip("+-")
        if name not in AXIS_NAMES:
            raise ValueError(f"entry {part!r} is not x, y or z (optionally signed)")
        matrix[row, AXIS_NAMES[name]] = sign
    if sorted(np.abs(matrix).argmax(axis=1)) != [0, 1, 2]:
        raise ValueError(f"{spec!r} must name each of x, y and z once")
    return matrix


def reject_outliers(
    time_s: np.ndarray, track: np.ndarray, max_speed: float, half_window: int = 3
) -> tuple[np.ndarray, int]:
    """Mark as missing the samples a hand could not have reached: glitches beyond ``max_speed``.

    Each seen sample is compared with the median of itself and its
    ``half_window`` seen neighbours on either side; a hand moving at no more
    than ``max_speed`` cannot be further from that median than it travels in
    the window's time span, so a sample that is further is a glitch. The
    median ignores glitches of up to ``half_window`` frames, so a jump that
    lasts a few frames is caught as well as a single spike.

    Returns the cleaned track (the same array when nothing was removed) and how many samples were
    removed.

    Parameters
    ----------
    time_s : ndarray of shape (n,)
    track : ndarray of shape (n, 3)
    max_speed : float
        Units of the track per second (0: off).
    half_window : int

    Returns
    -------
    (ndarray of shape (n, 3), int)
        The track with the glitches set to NaN, and how many there were.
    """
    glitch = find_outliers(time_s, track, max_speed, half_window)
    if not len(glitch):
        return track, 0  # nothing to remove: the track itself, no copy
    out = track.copy(order="K")
    out[glitch] = np.nan
    return out, int(len(glitch))


def find_outliers(
    time_s: np.ndarray, track: np.ndarray, max_speed: float, half_window: int = 3
) -> np.ndarray:
    """The frames reject_outliers would mark as missing, ascending."""
    seen = np.flatnonzero(~np.isnan(track[:, 0]))
    if max_speed <= 0 or len(seen) < 2 * half_window + 1:
        return np.zeros(0, dtype=np.intp)
    # Only a sample next to a step faster than the limit can be a glitch: test those alone.
    fast = _fast_steps(time_s, track, seen, max_speed)
    if not len(fast):
        return np.zeros(0, dtype=np.intp)
    near = np.unique(
        np.clip(
            (fast[:, None] + np.arange(-half_window, half_window + 2)).ravel(), 0, len(seen) - 1
        )
    )
    window = seen[
        np.clip(near[:, None] + np.arange(-half_window, half_window + 1), 0, len(seen) - 1)
    ]
    median = np.median(track[window], axis=1)  # (near, 3): only around the fast steps
    span = np.abs(time_s[window] - time_s[seen[near], None]).max(axis=1)
    glitch = near[
        np.linalg.norm(track[seen[near]] - median, axis=1) > max_speed * np.maximum(span, 1e-9)
    ]
    return seen[glitch]


def _fast_steps(
    time_s: np.ndarray, track: np.ndarray, seen: np.ndarray, max_speed: float
) -> np.ndarray:
    """Indices j into ``seen`` where the step from seen[j] to seen[j + 1] is faster than
    ``max_speed``.

    Steps between neighbouring frames come from whole-column differences
    (contiguous for a column-major track, and no gathered copy of it); the
    few steps across a gap are taken one by one.
    """
    squared = np.zeros(len(track) - 1)
    # a coordinate at a time: temporaries of one column, not of the track
    for k in range(track.shape[1]):
        step = np.diff(track[:, k])
        squared += step * step  # NaN beside a missing frame: never fast
    limit = (max_speed * np.diff(time_s)) ** 2
    adjacent = np.flatnonzero(squared > limit)  # frame i, seen, to frame i + 1, seen
    across = np.flatnonzero(np.diff(seen) > 1)  # seen[j] to seen[j + 1] across a gap
    a, b = seen[across], seen[across + 1]
    jump = np.sum((track[b] - track[a]) ** 2, axis=1) > (max_speed * (time_s[b] - time_s[a])) ** 2
    return np.union1d(np.searchsorted(seen, adjacent), across[jump])


def rigid_fill(
    positions: np.ndarray, tolerance: float, *, out: np.ndarray | None = None
) -> tuple[np.ndarray, int]:
    """Rebuild missing markers of a rigid body from the ones seen in the same frame.

    The body's shape is taken from the first frame where every marker is
    seen; in a frame where at least three markers are seen and they fit that
    shape within ``tolerance`` (rms, file units), the missing ones are placed
    by the best rigid motion of the shape onto the seen ones (Kabsch, batched
    over frames). Frames with fewer markers, or markers that do not move as
    one body, are left alone.

    Parameters
    ----------
    positions : ndarray of shape (n, markers, 3)
    tolerance : float
        rms fit of the seen markers to the body's shape, in the file's units.
    out : ndarray, optional
        Where to write the result (``positions`` itself to fill in place); a new array by default.

    Returns
    -------
    (ndarray of shape (n, markers, 3), int)
        The positions with rebuilt markers, and how many marker samples were rebuilt.
    """
    out = _output(positions, out)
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
    fitted = (
        np.einsum("fij,mj->fmi", rotation, template)
        + (b - np.einsum("fij,fj->fi", rotation, a))[:, None]
    )
    error = (
        np.where(w[..., 0] > 0, np.sum((fitted - points) ** 2, axis=2), 0.0).sum(axis=1) / n[:, 0]
    )
    good = np.sqrt(error) <= tolerance
    fill = ~seen[frames] & good[:, None]
    block = out[frames]
    block[fill] = fitted[fill]
    out[frames] = block
    return out, int(fill.sum())


def noise_estimate(
    raw: np.ndarray, smooth: np.ndarray, rate_hz: float, window_s: float = 0.5
) -> float:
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
    return np.stack(
        [np.interp(grid, distance[keep], path[keep, k]) for k in range(path.shape[1])], axis=1
    )


def resample(time_s: np.ndarray, path: np.ndarray, n_samples: int) -> np.ndarray:
    """The path at ``n_samples`` instants spread evenly over its time span (linear interpolation).

    Parameters
    ----------
    time_s : ndarray of shape (n,)
    path : ndarray of shape (n, 3)
    n_samples : int

    Returns
    -------
    ndarray of shape (n_samples, 3)
    """
    grid = np.linspace(time_s[0], time_s[-1], n_samples)
    return np.stack([np.interp(grid, time_s, path[:, k]) for k in range(path.shape[1])], axis=1)
