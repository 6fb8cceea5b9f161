"""The data that ingestion hands on: a raw recording and a demonstration in the robot's frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ingest._quality import QualityReport
from ingest._units import UNIT_TO_M


def zeros_to_nan(positions: np.ndarray) -> np.ndarray:
    """Mark a marker written as exactly 0, 0, 0 as unseen (NaN), in place; returns ``positions``.

    Visualeyez and most C3D writers store an unseen marker so. Works on the
    (markers, 3, frames) view, which is contiguous for the CSV reader's
    column-major array and no slower for a C-ordered one.
    """
    view = positions.transpose(1, 2, 0)
    zero = (view[:, 0] == 0.0) & (view[:, 1] == 0.0) & (view[:, 2] == 0.0)
    np.copyto(view, np.nan, where=zero[:, None, :])
    return positions


@dataclass(frozen=True)
class Recording:
    """Marker positions as a motion-capture system wrote them.

    Attributes
    ----------
    time_s : ndarray of shape (n_frames,)
        Strictly increasing, seconds.
    positions : ndarray of shape (n_frames, n_markers, 3)
        Lab frame, in ``units``; NaN where a marker was not seen.
    labels : tuple of str, length n_markers
    units : str
        "mm", "cm" or "m".
    rate_hz : float
        The nominal rate (from the file, else from the time stamps).
    """

    time_s: np.ndarray
    positions: np.ndarray
    labels: tuple[str, ...]
    units: str
    rate_hz: float
    source: Path
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f, k = len(self.time_s), len(self.labels)
        if self.positions.shape != (f, k, 3):
            raise ValueError(f"positions must be ({f}, {k}, 3), got {self.positions.shape}")
        if self.units not in UNIT_TO_M:
            raise ValueError(f"units must be one of {sorted(UNIT_TO_M)}, got {self.units!r}")

    @property
    def n_frames(self) -> int:
        return len(self.time_s)

    def missing_fraction(self) -> np.ndarray:
        """Per marker, the fraction of frames where it was not seen, shape (n_markers,)."""
        return np.isnan(self.positions[..., 0]).mean(axis=0)


# Preamble keys that name when a recording started (lower case, as the CSV readers store them).
START_KEYS = (
    "start time",
    "start_time",
    "recording start",
    "recorded",
    "datetime",
    "timestamp",
    "capture time",
)
# 2001-09-09: a time stamp above this is wall-clock time, not time since the recording began
EPOCH_MIN_S = 1e9


def _parse_datetime(text: str) -> datetime | None:
    try:
        moment = datetime.fromisoformat(text.strip().replace("/", "-"))
    except ValueError:
        return None
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)  # no zone written: taken as UTC


def recording_start(recording: Recording) -> tuple[int, str]:
    """When the recording's first frame was taken, as (nanoseconds since 1970, where that came
    from).

    Sources, best first: time stamps that are themselves wall-clock time (an
    MCAP's log times, an epoch time column), then a date in a CSV preamble
    (``Start time``, or ``Date`` with ``Time``). (0, "none") where the source
    has no clock, as in C3D, whose standard parameters hold no date.
    """
    offset = float(recording.metadata.get("time_offset_s", 0.0))
    if offset >= EPOCH_MIN_S:
        return int(round(offset * 1e9)), "time stamps"
    meta = recording.metadata.get("preamble", {})
    texts = [meta[k] for k in START_KEYS if k in meta]
    if "date" in meta:
        texts.append(f"{meta['date']} {meta.get('time', '')}".strip())
    for text in texts:
        moment = _parse_datetime(text)
        if moment is not None:
            return int(round(moment.timestamp() * 1e9 + offset * 1e9)), "preamble"
    return 0, "none"


@dataclass(frozen=True)
class Demonstration:
    """A hand movement ready for selection: resampled, in the robot's frame, starting at the origin.

    Attributes
    ----------
    time_s : ndarray of shape (n_samples,)
        The database's time grid, seconds from the movement's onset.
    trajectory : ndarray of shape (n_samples, 3)
        Hand displacement, robot frame, metres.
    quality : QualityReport
        What cleaning found and did (frames, rate, missing fraction, gaps...).
    provenance : dict
        Where it came from and with which options.
    """

    time_s: np.ndarray
    trajectory: np.ndarray
    quality: QualityReport = field(default_factory=QualityReport)
    provenance: dict = field(default_factory=dict)
    recording: Recording | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.quality, QualityReport):  # a plain dict, e.g. read back from a file
            object.__setattr__(self, "quality", QualityReport.from_dict(self.quality))
        if self.trajectory.shape != (len(self.time_s), 3):
            raise ValueError(
                f"trajectory must be ({len(self.time_s)}, 3), got {self.trajectory.shape}"
            )

    @property
    def n_samples(self) -> int:
        return len(self.time_s)
