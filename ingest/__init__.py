"""Ingestion: motion-capture recordings to a clean hand trajectory in the robot's frame."""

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
    detect_format,
    ingest_file,
    ingest_recording,
    read_recording,
    split_recording,
)
from ingest._mcap import read_demonstration, write_demonstration
from ingest._types import Demonstration, Recording

__all__ = [
    "FORMATS",
    "Demonstration",
    "IngestError",
    "IngestOptions",
    "Recording",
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
]
