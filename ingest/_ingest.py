"""From a recording file to a Demonstration: read, clean, segment, align, resample."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from ingest._align import align_to_bases, between
from ingest._clean import (
    GapReport,
    Segment,
    _runs,
    fill_gaps,
    find_movements,
    find_outliers,
    hand_point,
    lowpass,
    noise_estimate,
    parse_axes,
    resample_arclength,
    rigid_fill,
)
from ingest._errors import IngestError
from ingest._options import INGEST_OPTIONS
from ingest._quality import QualityReport
from ingest._threads import map_threads, threads_for
from ingest._types import UNIT_TO_M, Demonstration, Recording, recording_start
from ingest.formats import format_names, read_recording

logger = logging.getLogger(__name__)


def _default(attr: str) -> Any:
    """An IngestOptions default, read from the one table of ingest options (its ``max_gap`` is
    ``max_gap_s``)."""
    return next(option.default for option in INGEST_OPTIONS if option.field == attr)


@dataclass(frozen=True)
class IngestOptions:
    """How to turn a recording into a demonstration (every choice is recorded in the output).

    Attributes
    ----------
    marker : str
        "centroid" (all markers of the file ride on the hand), one label, or
        several labels separated by commas (their centroid).
    units : str or None
        Override the file's units ("mm", "cm", "m").
    format : str
        "auto" (from the file's first bytes), "vz-wide", "vz-long", "c3d", "mcap".
    topic : str or None
        MCAP topic(s) holding the markers, comma-separated.
    axes : str
        For each robot axis, the signed lab axis that becomes it, e.g. "-z,-x,y".
    scale : float or "auto"
        Multiplies the demonstration after conversion to metres: a person's
        spiral is larger than a small humanoid's. "auto" makes its extent the
        median extent of the database's spirals.
    max_gap_s : float
        Longest occlusion filled by interpolation, seconds.
    long_gaps : str
        Where the hand stays unseen for longer: "refuse" the recording, or
        "cut" it to its longest stretch without such a gap.
    rigid : bool
        Rebuild a missing marker from the others seen in the same frame, when
        at least three are seen and they move as one rigid body.
    max_speed_m_s : float
        Samples that imply a faster jump (and back) are outliers; 0 disables.
    cutoff_hz : float
        Low-pass cut-off; 0 disables the filter.
    start_s, end_s : float or None
        The movement's start and end in the recording's time, overriding the
        detection (and the alignment).
    align : str
        "database": refine the detected start and stop to where the stored
        movements explain the demonstration best (when bases are given);
        "none": keep the speed-threshold boundaries.
    align_window_s : float
        How far alignment may move either boundary, seconds.
    origin : str
        "start": the movement starts at the origin, as the stored ones do;
        "centroid": its mean is at the origin.
    timing : str
        "time": samples evenly spread in time (the database's timing);
        "arclength": evenly spread along the path, timing discarded.
    raw : str
        Which raw markers the demonstration file keeps: "context" (the
        movement and ``raw_context_s`` seconds either side), "all" (the whole
        recording: an hour of 40 LEDs is most of a gigabyte), or "none".
    raw_context_s : float
    n_samples, duration_s :
        The database's sample count and duration, to which the movement is resampled.
    """

    marker: str = _default("marker")
    units: str | None = _default("units")
    format: str = _default("format")
    topic: str | None = _default("topic")
    axes: str = _default("axes")
    scale: float | str = _default("scale")
    max_gap_s: float = _default("max_gap_s")
    long_gaps: str = _default("long_gaps")
    rigid: bool = _default("rigid")
    max_speed_m_s: float = _default("max_speed_m_s")
    cutoff_hz: float = _default("cutoff_hz")
    start_s: float | None = _default("start_s")
    end_s: float | None = _default("end_s")
    align: str = _default("align")
    align_window_s: float = _default("align_window_s")
    origin: str = _default("origin")
    timing: str = _default("timing")
    raw: str = _default("raw")
    raw_context_s: float = _default("raw_context_s")
    n_samples: int = 200
    duration_s: float = 1.2

    def __post_init__(self) -> None:
        # Checked at construction against the one table of options: a typo is refused before a file
        # is read.
        INGEST_OPTIONS.check_fields(self)
        if self.n_samples < 2 or not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise IngestError(
                "options",
                f"n_samples ({self.n_samples}) and duration_s ({self.duration_s}) "
                "must come from a database",
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def __getattr__(name: str):
    if name == "FORMATS":  # the registry's names, read when asked (a reader may be registered late)
        return format_names()
    raise AttributeError(name)


def _marker_indices(recording: Recording, marker: str) -> list[int]:
    if marker == "centroid":
        return list(range(len(recording.labels)))
    wanted = [m.strip() for m in marker.split(",") if m.strip()]
    unknown = [m for m in wanted if m not in recording.labels]
    if unknown or not wanted:
        shown = ", ".join(recording.labels[:12]) + (" ..." if len(recording.labels) > 12 else "")
        raise IngestError(
            recording.source,
            f"no marker {', '.join(unknown) or marker!r} in the file",
            hint=f"markers here: {shown}; or use `marker` centroid (see 'pipeline ingest --list')",
        )
    return [recording.labels.index(m) for m in wanted]


def _check_options(recording: Recording, options: IngestOptions) -> np.ndarray:
    """The axes matrix; every option was checked against its table when the options were made."""
    if (
        options.start_s is not None
        and options.end_s is not None
        and options.end_s <= options.start_s
    ):
        raise IngestError(
            recording.source,
            f"{options.end_s} s must come after `start_s` ({options.start_s} s)",
            field="`end_s`",
        )
    return parse_axes(options.axes)


@contextmanager
def _cleaned_markers(
    recording: Recording, indices: list[int], options: IngestOptions
) -> Iterator[tuple[np.ndarray, dict]]:
    """Outliers out, short gaps filled, longer ones rebuilt rigidly: the chosen markers (file
    units), a report.

    Interpolation bridges the short gaps of each marker; where a gap is
    longer than ``max_gap_s`` and other markers of the same rigid hand are
    seen, the missing one is rebuilt from them (rigid_fill).

    An hour of 40 markers is hundreds of megabytes, and copying it costs
    more than cleaning it, so with every marker chosen the cleaning is done
    in place on the recording's own array and the samples it changed are
    put back exactly when the block ends, error or not (a recording is not
    to be shared with another thread meanwhile).
    """
    everything = (
        indices == list(range(len(recording.labels))) and recording.positions.flags.writeable
    )
    # a subset is a copy
    markers = recording.positions if everything else recording.positions[:, indices]
    saved: list[tuple[int, np.ndarray, np.ndarray]] = []  # (marker, frames, raw rows) to put back
    try:
        yield _clean_in_place(recording, markers, indices, options, saved if everything else None)
    finally:
        for k, frames, rows in saved:
            markers[frames, k] = rows


def _clean_in_place(
    recording: Recording,
    markers: np.ndarray,
    indices: list[int],
    options: IngestOptions,
    saved: list | None,
) -> tuple[np.ndarray, dict]:
    unit = UNIT_TO_M[recording.units]
    labels = [recording.labels[i] for i in indices]
    # before anything changes: a refusal leaves nothing to put back
    for k, label in enumerate(labels):
        if np.isnan(markers[:, k, 0]).all():
            raise IngestError(
                recording.source,
                f"marker {label!r} is never seen",
                hint="choose another with `marker`, or check the LED "
                "(see 'pipeline ingest --list')",
            )

    def clean(k: int) -> tuple[int, GapReport]:
        track = markers[:, k]  # a view: column-major for the CSV reader
        glitch = find_outliers(recording.time_s, track, options.max_speed_m_s / unit)
        if saved is not None:  # only the missing samples (filled) and the glitches change
            frames = np.concatenate([np.flatnonzero(np.isnan(track[:, 0])), glitch])
            saved.append((k, frames, track[frames]))
        track[glitch] = np.nan
        return len(glitch), fill_gaps(recording.time_s, track, options.max_gap_s, out=track)[1]

    # markers are independent
    done = map_threads(clean, range(len(labels)), threads_for(markers.size))
    gaps = {label: gap for label, (_, gap) in zip(labels, done, strict=True)}
    report = {
        label: {
            "outliers_removed": removed,
            "gaps_filled": gap.filled,
            "longest_gap_filled_s": gap.longest_filled_s,
            "gaps_unfilled": gap.unfilled,
            "longest_gap_unfilled_s": gap.longest_unfilled_s,
        }
        for label, (removed, gap) in zip(labels, done, strict=True)
    }
    rebuilt = 0
    if options.rigid and any(g.unfilled for g in gaps.values()):
        # 5 mm: beyond that it is not rigid
        rebuilt = rigid_fill(markers, tolerance=0.005 / unit, out=markers)[1]
    return markers, {"markers": report, "rebuilt_rigid": rebuilt, "gaps": gaps}


def _seen_range(
    recording: Recording, hand: np.ndarray, options: IngestOptions, gaps: dict
) -> tuple[int, int, list]:
    """First and last frame to keep: where the hand is seen, cut or refused at long gaps."""
    t = recording.time_s
    seen = ~np.isnan(hand[:, 0])
    if not seen.any():
        raise IngestError(
            recording.source,
            "the hand is never seen",
            hint="check `marker` (see 'pipeline ingest --list')",
        )
    first, last = np.flatnonzero(seen)[[0, -1]]
    holes = [(a, b) for a, b in _runs(~seen) if a > first and b <= last]
    if not holes:
        return int(first), int(last), []
    if options.long_gaps == "refuse":
        longest = max((g.longest_unfilled_s for g in gaps.values()), default=0.0)
        raise IngestError(
            recording.source,
            f"the hand is not seen for {longest:.2f} s from t = {t[holes[0][0]]:.2f} s",
            hint=f"allow longer gaps with `max_gap_s` (now {options.max_gap_s} s), "
            "or keep the longest clean stretch with `long_gaps` cut",
        )
    edges = [first, *[x for a, b in holes for x in (a - 1, b)], last]
    stretches = [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2)]
    keep = max(stretches, key=lambda s: t[s[1]] - t[s[0]])
    cut = [[float(t[a]), float(t[b - 1])] for a, b in holes]
    return int(keep[0]), int(keep[1]), cut


def _segments(
    t: np.ndarray, smooth: np.ndarray, options: IngestOptions, split: bool, source
) -> list[Segment]:
    if options.start_s is not None or options.end_s is not None:
        a = np.searchsorted(t, options.start_s if options.start_s is not None else t[0])
        b = (
            np.searchsorted(t, options.end_s if options.end_s is not None else t[-1], side="right")
            - 1
        )
        if b - a < 10:
            raise IngestError(
                source,
                f"`start_s`/`end_s` keep {max(b - a + 1, 0)} frames of {t[0]:.2f}-{t[-1]:.2f} s",
                hint="give times inside the recording, at least 10 frames apart",
            )
        speed = np.linalg.norm(np.gradient(smooth[a : b + 1], t[a : b + 1], axis=0), axis=1)
        return [Segment(int(a), int(b), float(speed.max()))]
    found = find_movements(t, smooth, min_pause_s=0.5 if split else None)
    if not found:
        raise IngestError(
            source,
            "no movement found: the hand stays still or moves for under 0.3 s",
            hint="check `marker`, or give the movement's time with `start_s`/`end_s`",
        )
    return found


def _boundaries(
    t: np.ndarray,
    smooth: np.ndarray,
    segment: Segment,
    options: IngestOptions,
    bases: np.ndarray | None,
) -> tuple[float, float, dict]:
    """Start and stop of the movement, seconds, and how they were found."""
    start, stop = float(t[segment.start]), float(t[segment.stop])
    if options.start_s is not None or options.end_s is not None:
        return start, stop, {"method": "given"}
    if bases is None or options.align == "none":
        return start, stop, {"method": "speed"}
    found = align_to_bases(t, smooth, start, stop, bases, window_s=options.align_window_s)
    return (
        found.start_s,
        found.stop_s,
        {
            "method": "database",
            "shift_start_s": found.start_s - start,
            "shift_stop_s": found.stop_s - stop,
            "fit_residual_k4": found.residual,
            "fit_residual_k4_detected": found.residual_detected,
        },
    )


def _scale(path: np.ndarray, options: IngestOptions, bases: np.ndarray | None, source) -> float:
    """The scale to apply: the given one, or the database's median extent over the
    demonstration's."""
    if options.scale != "auto":
        return float(options.scale)
    if bases is None:
        raise IngestError(
            source,
            "`scale` auto needs the database's spirals",
            hint="give a number, or a `database`",
        )
    extent = float(np.ptp(path, axis=0).max())
    if extent <= 0:
        raise IngestError(
            source, "the movement has no extent to scale", hint="give `scale` a number"
        )
    return float(np.median(np.ptp(bases, axis=1).max(axis=1))) / extent


def _resampled(t, smooth, start, stop, options: IngestOptions) -> np.ndarray:
    if options.timing == "arclength":
        inside = (t >= start) & (t <= stop)
        path = resample_arclength(smooth[inside], options.n_samples)
        return path - path[0]
    return between(t, smooth, np.array([start]), np.array([stop]), options.n_samples)[0]


def _warnings(quality: QualityReport, noise_m: float, options: IngestOptions) -> list[str]:
    out = []
    if quality["duration_s"] < 0.5:
        out.append(
            f"the movement is short ({quality['duration_s']:.2f} s): is it the whole demonstration?"
        )
    if quality["peak_speed_m_s"] / max(quality["scale"], 1e-12) > 3.0:
        out.append(
            f"the hand peaks at {quality['peak_speed_m_s'] / quality['scale']:.1f} m/s, fast for a "
            "drawn spiral: check `units`"
        )
    extent = quality["extent_m"] / max(quality["scale"], 1e-12)
    if noise_m > 0.02 * extent:
        out.append(
            f"noise ({noise_m * 1e3:.1f} mm rms at rest) is over 2 % of the movement's extent: "
            "check the markers, or lower `cutoff_hz`"
        )
    if options.cutoff_hz > 0 and quality["filtered_out_m"] > max(3 * noise_m, 0.01 * extent):
        out.append(
            f"the {options.cutoff_hz:g} Hz filter takes {quality['filtered_out_m'] * 1e3:.1f} mm "
            "rms out of the movement itself: raise `cutoff_hz`"
        )
    if options.cutoff_hz > 0 and options.cutoff_hz >= quality["rate_hz"] / 2:
        out.append(
            f"`cutoff_hz` {options.cutoff_hz} Hz is at or above the Nyquist rate; the filter is off"
        )
    if quality.get("cut_s"):
        out.append(
            f"cut at {len(quality['cut_s'])} long gap(s): kept "
            f"{quality['kept_s'][0]:.2f}-{quality['kept_s'][1]:.2f} s"
        )
    stored, moved = getattr(options, "duration_s", None), quality["duration_s"]
    if stored and moved > 0 and not 0.2 <= stored / moved <= 5.0:
        out.append(
            f"the movement lasts {moved:.2f} s but the database's spirals {stored:g} s: resampled "
            f"onto them it plays {max(stored / moved, moved / stored):.0f}x "
            f"{'slower' if stored > moved else 'faster'}; check the database's family"
        )
    return out


def _demonstrations(
    recording: Recording, options: IngestOptions, bases: np.ndarray | None, split: bool
) -> list[Demonstration]:
    axes = _check_options(recording, options)
    indices = _marker_indices(recording, options.marker)
    with _cleaned_markers(recording, indices, options) as (markers, report):
        hand = hand_point(markers)
    first, last, cut = _seen_range(recording, hand, options, report["gaps"])
    t = recording.time_s[first : last + 1]
    robot = (hand[first : last + 1] * UNIT_TO_M[recording.units]) @ axes.T
    smooth = lowpass(robot, recording.rate_hz, options.cutoff_hz)
    noise_m = noise_estimate(robot, smooth, recording.rate_hz)
    common = _common_quality(recording, indices, report, noise_m, cut, t)
    provenance = {
        "source": str(recording.source),
        "format": recording.metadata.get("format", "unknown"),
        "units": recording.units,
        "options": options.to_dict(),
        "reader_warnings": recording.metadata.get("reader_warnings", []),
    }
    provenance["start_time_ns"], provenance["start_time_source"] = recording_start(recording)
    segments = _segments(t, smooth, options, split, recording.source)
    logger.info(
        "%s: %d frames at %.3f Hz, %d marker(s) used, %.1f%% missing; %d movement(s)",
        recording.source,
        recording.n_frames,
        recording.rate_hz,
        len(indices),
        100 * common.missing_fraction,
        len(segments),
    )
    return [
        _demonstration(
            n, segment, t, robot, smooth, options, bases, common, noise_m, provenance, recording
        )
        for n, segment in enumerate(segments)
    ]


def _demonstration(
    n: int,
    segment: Segment,
    t,
    robot,
    smooth,
    options: IngestOptions,
    bases,
    common: QualityReport,
    noise_m: float,
    provenance: dict,
    recording: Recording,
) -> Demonstration:
    """One movement of a cleaned recording: aligned, resampled, scaled, with its quality report."""
    start, stop, alignment = _boundaries(t, smooth, segment, options, bases)
    path = _resampled(t, smooth, start, stop, options)
    scale = _scale(path, options, bases, recording.source)
    path = path * scale
    origin = np.array([np.interp(start, t, smooth[:, k]) for k in range(3)])  # robot axes, unscaled
    if options.origin == "centroid":
        origin = origin + path.mean(axis=0) / scale
        path = path - path.mean(axis=0)
    provenance = provenance | {"frame": _frame(parse_axes(options.axes), origin, scale)}
    inside = slice(segment.start, segment.stop + 1)
    quality = replace(
        common,
        movement=n + 1,
        duration_s=stop - start,
        segment_s=[start, stop],
        alignment=alignment,
        scale=scale,
        peak_speed_m_s=segment.peak_speed * scale,
        extent_m=float(np.ptp(path, axis=0).max()),
        # what the low-pass took out of the movement itself (noise, and signal if the cut-off is
        # too low)
        filtered_out_m=float(np.sqrt(np.mean((robot[inside] - smooth[inside]) ** 2))),
    )
    warnings = _warnings(quality, noise_m, options) + common.reader_warnings
    return Demonstration(
        time_s=np.linspace(0.0, options.duration_s, options.n_samples),
        trajectory=path,
        quality=replace(quality, warnings=warnings),
        provenance=provenance,
        recording=_raw(recording, start, stop, options),
    )


class RobotFrame(TypedDict):
    """Where a demonstration's robot frame sits in the lab (its provenance's ``frame``)."""

    lab_axes: list[list[float]]
    origin_lab_m: list[float]
    scale: float


def _frame(axes: np.ndarray, origin: np.ndarray, scale: float) -> RobotFrame:
    """Where robot_home sits in the lab: a robot-frame point h is the lab point axes^T h / scale +
    origin_lab_m.

    ``lab_axes`` rows are the lab's signed axes for the robot's x, y and z (as --axes gives them).
    """
    return {
        "lab_axes": axes.tolist(),
        "origin_lab_m": (axes.T @ origin).tolist(),
        "scale": float(scale),
    }


def _raw(
    recording: Recording, start: float, stop: float, options: IngestOptions
) -> Recording | None:
    """The raw markers the demonstration file keeps (a view, not a copy)."""
    if options.raw == "none":
        return None
    if options.raw == "all":
        return recording
    t = recording.time_s
    a = int(np.searchsorted(t, start - options.raw_context_s))
    b = int(np.searchsorted(t, stop + options.raw_context_s, side="right"))
    return Recording(
        time_s=t[a:b],
        positions=recording.positions[a:b],
        labels=recording.labels,
        units=recording.units,
        rate_hz=recording.rate_hz,
        source=recording.source,
        metadata=recording.metadata | {"excerpt_s": [float(t[a]), float(t[b - 1])]},
    )


def _common_quality(
    recording: Recording, indices: list[int], report: dict, noise_m: float, cut: list, t: np.ndarray
) -> QualityReport:
    """The quality report's recording-wide part, which every movement of the recording shares."""
    missing = recording.missing_fraction()[indices]
    markers = report["markers"]
    return QualityReport(
        frames=recording.n_frames,
        rate_hz=recording.rate_hz,
        units=recording.units,
        markers=len(indices),
        marker_labels=[recording.labels[i] for i in indices],
        missing_fraction=float(missing.mean()),
        missing_fraction_per_marker={
            recording.labels[i]: float(m) for i, m in zip(indices, missing, strict=True)
        },
        gaps_filled=int(sum(m["gaps_filled"] for m in markers.values())),
        longest_gap_filled_s=float(
            max((m["longest_gap_filled_s"] for m in markers.values()), default=0.0)
        ),
        outliers_removed=int(sum(m["outliers_removed"] for m in markers.values())),
        markers_rebuilt_rigid=report["rebuilt_rigid"],
        per_marker=markers,
        noise_m=noise_m,
        recording_duration_s=float(recording.time_s[-1] - recording.time_s[0]),
        cut_s=cut,
        kept_s=[float(t[0]), float(t[-1])],
        reader_warnings=list(recording.metadata.get("reader_warnings", []))[:5],
    )


def ingest_recording(
    recording: Recording, options: IngestOptions, bases: np.ndarray | None = None
) -> Demonstration:
    """Clean one recording into a demonstration in the robot's frame.

    Parameters
    ----------
    recording : Recording
        Marker positions (frames, markers, 3) in the lab frame, with their times.
    options : IngestOptions
        The cleaning (marker, axes, scale, gaps, filter, alignment) and the database's sample count
        and duration.
    bases : ndarray of shape (n_bases, n_samples, 3), optional
        The database's trajectories; with ``options.align == "database"`` the
        movement's start and stop are refined against them (and ``scale="auto"``
        needs them).

    Returns
    -------
    Demonstration
        ``n_samples`` hand positions (metres, robot frame, from the start), their times and the
        quality report.
    """
    return _demonstrations(recording, options, bases, split=False)[0]


def split_recording(
    recording: Recording, options: IngestOptions, bases: np.ndarray | None = None
) -> list[Demonstration]:
    """One demonstration per movement of a recording (movements apart by at least 0.5 s of rest).

    Parameters
    ----------
    recording : Recording
    options : IngestOptions
    bases : ndarray of shape (n_bases, n_samples, 3), optional

    Returns
    -------
    list of Demonstration
    """
    return _demonstrations(recording, options, bases, split=True)


def ingest_file(
    path: str | Path, options: IngestOptions | None = None, bases: np.ndarray | None = None
) -> Demonstration:
    """Read and clean one recording file into a Demonstration (see ingest_recording).

    Parameters
    ----------
    path : str or Path
    options : IngestOptions, optional
    bases : ndarray of shape (n_bases, n_samples, 3), optional

    Returns
    -------
    Demonstration
    """
    options = options or IngestOptions()
    return ingest_recording(
        read_recording(path, units=options.units, format=options.format, topic=options.topic),
        options,
        bases,
    )


class RecordingDescription(TypedDict):
    """What ``pipeline ingest --list`` says of a recording."""

    file: str
    format: str
    markers: list[str]
    frames: int
    rate_hz: float
    units: str
    time_span_s: list[float]
    missing_fraction_per_marker: dict[str, float]
    marker_topics: list[str] | None
    reader_warnings: list[str]


def describe_recording(recording: Recording) -> RecordingDescription:
    """What a recording holds, for ``pipeline ingest --list``.

    Parameters
    ----------
    recording : Recording

    Returns
    -------
    RecordingDescription
        Frames, rate, time span, units, and each marker with its label and how often it was seen.
    """
    missing = recording.missing_fraction()
    return {
        "file": str(recording.source),
        "format": recording.metadata.get("format", "unknown"),
        "markers": list(recording.labels),
        "frames": recording.n_frames,
        "rate_hz": recording.rate_hz,
        "units": recording.units,
        "time_span_s": [0.0, float(recording.time_s[-1])],
        "missing_fraction_per_marker": {
            label: float(m) for label, m in zip(recording.labels, missing, strict=True)
        },
        "marker_topics": recording.metadata.get("topics"),
        "reader_warnings": recording.metadata.get("reader_warnings", []),
    }
