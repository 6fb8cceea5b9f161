"""Ingestion: motion-capture recordings to a clean hand trajectory in the robot's frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dictionary.lazy import lazy_attributes

# Names are imported on first use: reading a CSV need not load scipy's filters, nor the MCAP
# readers.
_WHERE = {
    "Demonstration": "ingest._types",
    "FORMATS": "ingest._ingest",
    "INGEST_OPTIONS": "ingest._options",
    "Reader": "ingest.formats",
    "format_names": "ingest.formats",
    "readers": "ingest.formats",
    "recording_suffixes": "ingest.formats",
    "register_reader": "ingest.formats",
    "IngestError": "ingest._errors",
    "IngestOptions": "ingest._ingest",
    "Recording": "ingest._types",
    "QualityReport": "ingest._quality",
    "describe_recording": "ingest._ingest",
    "detect_format": "ingest.formats",
    "fill_gaps": "ingest._clean",
    "find_movement": "ingest._clean",
    "find_movements": "ingest._clean",
    "hand_point": "ingest._clean",
    "ingest_file": "ingest._ingest",
    "ingest_recording": "ingest._ingest",
    "lowpass": "ingest._clean",
    "parse_axes": "ingest._clean",
    "read_demonstration": "ingest._mcap",
    "read_recording": "ingest.formats",
    "read_wide_csv": "ingest._csv",
    "reject_outliers": "ingest._clean",
    "resample": "ingest._clean",
    "rigid_fill": "ingest._clean",
    "split_recording": "ingest._ingest",
    "write_demonstration": "ingest._mcap",
    "list_topics": "ingest._mcap_in",
    "capture": "ingest._live",
    "live_topic": "ingest._live",
    "set_thread_limit": "ingest._threads",
    "plan_kernels": "ingest._align",
}

if TYPE_CHECKING:  # the same names, for type checkers (lazy imports hide them)
    from ingest._align import plan_kernels
    from ingest._clean import (
        fill_gaps,
        find_movement,
        find_movements,
        hand_point,
        lowpass,
        parse_axes,
        reject_outliers,
        resample,
        rigid_fill,
    )
    from ingest._csv import read_wide_csv
    from ingest._errors import IngestError
    from ingest._ingest import (
        FORMATS,
        IngestOptions,
        describe_recording,
        ingest_file,
        ingest_recording,
        split_recording,
    )
    from ingest._live import capture, live_topic
    from ingest._mcap import read_demonstration, write_demonstration
    from ingest._mcap_in import list_topics
    from ingest._options import INGEST_OPTIONS
    from ingest._quality import QualityReport
    from ingest._threads import set_thread_limit
    from ingest._types import Demonstration, Recording
    from ingest.formats import (
        Reader,
        detect_format,
        format_names,
        read_recording,
        readers,
        recording_suffixes,
        register_reader,
    )


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)

__all__ = [
    "FORMATS",
    "INGEST_OPTIONS",
    "Demonstration",
    "IngestError",
    "IngestOptions",
    "Recording",
    "QualityReport",
    "describe_recording",
    "detect_format",
    "fill_gaps",
    "find_movement",
    "find_movements",
    "hand_point",
    "ingest_file",
    "ingest_recording",
    "lowpass",
    "parse_axes",
    "read_demonstration",
    "read_recording",
    "read_wide_csv",
    "reject_outliers",
    "resample",
    "rigid_fill",
    "split_recording",
    "write_demonstration",
    "list_topics",
    "capture",
    "live_topic",
    "Reader",
    "format_names",
    "readers",
    "recording_suffixes",
    "register_reader",
    "set_thread_limit",
    "plan_kernels",
]
