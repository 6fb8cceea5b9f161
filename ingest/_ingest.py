"""From a recording file to a Demonstration: read, clean, segment, align, resample."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ingest._align import align_to_bases, between
from ingest._clean import fill_gaps, find_movement, hand_point, lowpass, parse_axes
from ingest._csv import read_wide_csv
from ingest._errors import IngestError
from ingest._types import UNIT_TO_M, Demonstration, Recording

ALIGN_METHODS = ("database", "none")


@dataclass(frozen=True)
class IngestOptions:
    """How to turn a recording into a demonstration.

    Attributes
    ----------
    marker : str
        "centroid" (all markers of the file ride on the hand), one label, or
        several labels separated by commas (their centroid).
    units : str or None
        Override the file's units ("mm", "cm", "m").
    axes : str
        For each robot axis, the signed lab axis that becomes it, e.g. "-z,-x,y".
    scale : float
        Multiplies the demonstration after conversion to metres: a person's
        spiral is larger than a small humanoid's.
    max_gap_s : float
        Longest occlusion filled by interpolation, seconds.
    cutoff_hz : float
        Low-pass cut-off; 0 disables the filter.
    n_samples, duration_s :
        The database's sample count and duration, to which the movement is resampled.
    align : str
        "database": refine the detected start and stop to where the stored
        movements explain the demonstration best (when bases are given);
        "none": keep the speed-threshold boundaries.
    align_window_s : float
        How far alignment may move either boundary, seconds.
    """

    marker: str = "centroid"
    units: str | None = None
    axes: str = "x,y,z"
    scale: float = 1.0
    max_gap_s: float = 0.25
    cutoff_hz: float = 8.0
    n_samples: int = 200
    duration_s: float = 1.2
    align: str = "database"
    align_window_s: float = 0.2

    def to_dict(self) -> dict:
        return asdict(self)


def read_recording(path: str | Path, *, units: str | None = None) -> Recording:
    """Read any supported recording file (today: the wide Visualeyez-style CSV)."""
    path = Path(path)
    if path.suffix.lower() in (".c3d", ".mcap"):
        raise IngestError(path, f"{path.suffix} input is not supported by this version",
                          hint="export the take as Visualeyez-style CSV")
    return read_wide_csv(path, units=units)


def _marker_indices(recording: Recording, marker: str) -> list[int]:
    if marker == "centroid":
        return list(range(len(recording.labels)))
    wanted = [m.strip() for m in marker.split(",") if m.strip()]
    unknown = [m for m in wanted if m not in recording.labels]
    if unknown or not wanted:
        raise IngestError(recording.source, f"no marker {', '.join(unknown) or marker!r} in the file",
                          hint=f"markers here: {', '.join(recording.labels)}; or use --marker centroid")
    return [recording.labels.index(m) for m in wanted]


def _clean_hand(recording: Recording, indices: list[int], options: IngestOptions) -> tuple[np.ndarray, dict]:
    """Gap-filled hand point in the lab frame (file units), and what filling did."""
    t = recording.time_s
    tracks, reports = [], {}
    for i in indices:
        label = recording.labels[i]
        if np.isnan(recording.positions[:, i, 0]).all():
            raise IngestError(recording.source, f"marker {label!r} is never seen",
                              hint="choose another with --marker, or check the LED")
        track, report = fill_gaps(t, recording.positions[:, i], options.max_gap_s)
        tracks.append(track)
        reports[label] = report
    hand = hand_point(np.stack(tracks, axis=1))
    seen = np.flatnonzero(~np.isnan(hand[:, 0]))
    first, last = seen[0], seen[-1]
    interior_missing = np.isnan(hand[first : last + 1, 0])
    if interior_missing.any():
        at = t[first + np.flatnonzero(interior_missing)[0]]
        longest = max((r.longest_unfilled_s for r in reports.values()), default=0.0)
        raise IngestError(recording.source, f"the hand is not seen for {longest:.2f} s from t = {at:.2f} s",
                          hint=f"allow longer gaps with --max-gap (now {options.max_gap_s} s)")
    return hand[first : last + 1], {"first_frame": int(first), "last_frame": int(last), "gaps": reports}


def _check_options(recording: Recording, options: IngestOptions) -> np.ndarray:
    """The axes matrix, after checking the options that need no data."""
    try:
        axes = parse_axes(options.axes)
    except ValueError as exc:
        raise IngestError(recording.source, str(exc)) from None
    if not np.isfinite(options.scale) or options.scale <= 0:
        raise IngestError(recording.source, f"--scale must be a positive number, got {options.scale}")
    if options.align not in ALIGN_METHODS:
        raise IngestError(recording.source, f"--align must be one of {', '.join(ALIGN_METHODS)}, not {options.align!r}")
    if not 0 <= options.align_window_s <= 2:
        raise IngestError(recording.source, f"--align-window must be 0-2 s, got {options.align_window_s}")
    return axes


def _boundaries(t: np.ndarray, smooth: np.ndarray, segment, options: IngestOptions,
                bases: np.ndarray | None) -> tuple[float, float, dict]:
    """Start and stop of the movement, seconds, and how they were found."""
    start, stop = float(t[segment.start]), float(t[segment.stop])
    if bases is None or options.align == "none":
        return start, stop, {"method": "speed"}
    found = align_to_bases(t, smooth, start, stop, bases, window_s=options.align_window_s)
    return found.start_s, found.stop_s, {
        "method": "database", "shift_start_s": found.start_s - start, "shift_stop_s": found.stop_s - stop,
        "fit_residual_k4": found.residual, "fit_residual_k4_detected": found.residual_detected,
    }


def ingest_recording(recording: Recording, options: IngestOptions, bases: np.ndarray | None = None) -> Demonstration:
    """Clean one recording into a demonstration in the robot's frame.

    bases : ndarray of shape (n_bases, n_samples, 3), optional
        The database's trajectories; with ``options.align == "database"`` the
        movement's start and stop are refined against them.
    """
    axes = _check_options(recording, options)
    indices = _marker_indices(recording, options.marker)
    hand, filled = _clean_hand(recording, indices, options)
    t = recording.time_s[filled["first_frame"] : filled["last_frame"] + 1]
    metres = hand * UNIT_TO_M[recording.units]
    robot = (metres @ axes.T) * options.scale
    smooth = lowpass(robot, recording.rate_hz, options.cutoff_hz)
    segment = find_movement(t, smooth)
    if segment is None:
        raise IngestError(recording.source, "no movement found: the hand stays still or moves for under 0.3 s",
                          hint="check --marker, or that the take holds the demonstration")
    start, stop, alignment = _boundaries(t, smooth, segment, options, bases)
    path = between(t, smooth, np.array([start]), np.array([stop]), options.n_samples)[0]
    gaps = filled["gaps"]
    missing = recording.missing_fraction()[indices]
    quality = {
        "frames": recording.n_frames,
        "rate_hz": recording.rate_hz,
        "markers": len(indices),
        "marker_labels": [recording.labels[i] for i in indices],
        "missing_fraction": float(missing.mean()),
        "missing_fraction_per_marker": {recording.labels[i]: float(m) for i, m in zip(indices, missing, strict=True)},
        "gaps_filled": int(sum(r.filled for r in gaps.values())),
        "longest_gap_filled_s": float(max((r.longest_filled_s for r in gaps.values()), default=0.0)),
        "duration_s": stop - start,
        "recording_duration_s": float(recording.time_s[-1] - recording.time_s[0]),
        "segment_s": [start, stop],
        "alignment": alignment,
        "peak_speed_m_s": float(segment.peak_speed),
        "extent_m": float(np.ptp(path, axis=0).max()),
    }
    provenance = {
        "source": str(recording.source),
        "format": recording.metadata.get("format", "unknown"),
        "units": recording.units,
        "options": options.to_dict(),
    }
    return Demonstration(
        time_s=np.linspace(0.0, options.duration_s, options.n_samples), trajectory=path,
        quality=quality, provenance=provenance, recording=recording,
    )


def ingest_file(path: str | Path, options: IngestOptions | None = None,
                bases: np.ndarray | None = None) -> Demonstration:
    """Read and clean one recording file into a Demonstration (see ingest_recording)."""
    options = options or IngestOptions()
    return ingest_recording(read_recording(path, units=options.units), options, bases)
