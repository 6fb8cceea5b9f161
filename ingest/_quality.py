"""The quality report of a demonstration: what cleaning found and did, typed, and readable as a
mapping."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import Any


@dataclass(frozen=True)
class QualityReport(Mapping):
    """What ingestion found in a recording and did to it (``--json``, and the demonstration's
    metadata).

    Read it by attribute (``report.missing_fraction``) or, for JSON and
    tables, as the mapping ``to_dict()`` gives; keys a newer toolkit wrote
    that this one does not know are kept in ``extra``.

    Attributes
    ----------
    frames : int
    rate_hz : float
    units : str
        As read: "mm", "cm" or "m".
    markers : int
    missing_fraction : float
        Of marker samples not seen, before any filling.
    """

    frames: int = 0
    rate_hz: float = 0.0
    units: str = "m"
    markers: int = 0
    marker_labels: list[str] = field(default_factory=list)
    missing_fraction: float = 0.0
    missing_fraction_per_marker: dict[str, float] = field(default_factory=dict)
    gaps_filled: int = 0
    longest_gap_filled_s: float = 0.0
    outliers_removed: int = 0
    markers_rebuilt_rigid: int = 0
    per_marker: dict[str, dict] = field(default_factory=dict)
    noise_m: float = 0.0
    recording_duration_s: float = 0.0
    cut_s: list[list[float]] = field(default_factory=list)
    kept_s: list[float] = field(default_factory=list)
    reader_warnings: list[str] = field(default_factory=list)
    movement: int = 1
    duration_s: float = 0.0
    segment_s: list[float] = field(default_factory=list)
    alignment: dict[str, Any] = field(default_factory=dict)
    scale: float = 1.0
    peak_speed_m_s: float = 0.0
    extent_m: float = 0.0
    filtered_out_m: float = 0.0
    warnings: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, values: Mapping) -> QualityReport:
        known = {f.name for f in fields(cls)} - {"extra"}
        return cls(
            **{k: v for k, v in values.items() if k in known},
            extra={k: v for k, v in values.items() if k not in known and k != "extra"},
        )

    def __post_init__(self) -> None:
        # Built once: a batch reads a report many times, and asdict() deep-copies every value each
        # time.
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        object.__setattr__(self, "_values", values | self.extra)

    def to_dict(self) -> dict[str, Any]:
        return dict(self._values)  # type: ignore[attr-defined]

    def __getitem__(self, key: str) -> Any:
        return self._values[key]  # type: ignore[attr-defined]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)  # type: ignore[attr-defined]

    def __len__(self) -> int:
        return len(self._values)  # type: ignore[attr-defined]
