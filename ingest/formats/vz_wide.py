"""Visualeyez-style CSV, wide layout: one row per frame, an X/Y/Z triple of columns per marker."""

from pathlib import Path

from ingest.formats import Reader, register_reader
from ingest.formats.vz_long import _text_lines


def _sniff(head: bytes, path: Path) -> bool:
    from ingest._csv import DELIMITERS, is_header, split_header

    lines = _text_lines(head)
    return lines is not None and any(
        is_header(split_header(line, d)) for line in lines[:200] for d in DELIMITERS if d in line
    )


def _read(path: Path, *, units: str | None = None, topic: str | None = None):
    from ingest._csv import read_wide_csv

    return read_wide_csv(path, units=units)


register_reader(
    Reader(
        "vz-wide",
        "Visualeyez-style CSV, one row per frame",
        (".csv", ".tsv", ".txt"),
        sniff=_sniff,
        read=_read,
        generic=True,
    )
)
