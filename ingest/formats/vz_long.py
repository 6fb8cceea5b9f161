"""Visualeyez-style CSV, long layout: one row per marker sample (tcm, led, x, y, z, time)."""

from pathlib import Path

from ingest.formats import Reader, register_reader

SNIFF_LINES = 200  # a header lies within a file's first 200 lines, or it is not sniffed


def _text_lines(head: bytes) -> list[str] | None:
    """The head's first complete lines, at most SNIFF_LINES (a final partial line dropped)."""
    if b"\x00" in head:
        return None
    # sniffing only: never raises
    text = head.decode("utf-8-sig", errors="replace").split("\n", SNIFF_LINES)
    return [line.rstrip("\r") for line in text[:-1] or text]


def _sniff(head: bytes, path: Path) -> bool:
    from ingest._long import looks_long

    lines = _text_lines(head)
    return lines is not None and looks_long(lines)


def _read(path: Path, *, units: str | None = None, topic: str | None = None):
    from ingest._long import read_long_csv

    return read_long_csv(path, units=units)


register_reader(
    Reader(
        "vz-long",
        "Visualeyez-style CSV, one row per marker sample",
        (".csv", ".tsv", ".txt"),
        sniff=_sniff,
        read=_read,
    )
)
