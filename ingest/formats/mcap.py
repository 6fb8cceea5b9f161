"""MCAP: ROS 2 and Foxglove marker topics, and the toolkit's own demonstration files."""

from pathlib import Path

from ingest.formats import Reader, register_reader

MAGIC = b"\x89MCAP"


def _read(path: Path, *, units: str | None = None, topic: str | None = None):
    from ingest._mcap_in import read_mcap

    return read_mcap(path, units=units, topic=topic)


register_reader(
    Reader(
        "mcap",
        "MCAP: ROS 2 / Foxglove marker topics",
        (".mcap",),
        sniff=lambda head, path: head.startswith(MAGIC),
        read=_read,
        topics=True,
    )
)
