"""Ingestion: motion-capture recordings to a clean hand trajectory in the robot's frame."""

from ingest._clean import fill_gaps, find_movement, hand_point, lowpass, parse_axes, resample
from ingest._csv import read_wide_csv
from ingest._errors import IngestError
from ingest._ingest import IngestOptions, ingest_file, ingest_recording, read_recording
from ingest._mcap import read_demonstration, write_demonstration
from ingest._types import Demonstration, Recording

__all__ = [
    "Demonstration",
    "IngestError",
    "IngestOptions",
    "Recording",
    "fill_gaps",
    "find_movement",
    "hand_point",
    "ingest_file",
    "ingest_recording",
    "lowpass",
    "parse_axes",
    "read_demonstration",
    "read_recording",
    "read_wide_csv",
    "resample",
    "write_demonstration",
]
