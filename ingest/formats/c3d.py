"""C3D, Phoenix's own malformed exports included."""

from pathlib import Path

from ingest.formats import Reader, register_reader


def _sniff(head: bytes, path: Path) -> bool:
    # Byte 2 of every C3D header is 0x50; the parameter block holds binary zeros.
    return len(head) > 512 and head[1] == 0x50 and b"\x00" in head[:512]


def _read(path: Path, *, units: str | None = None, topic: str | None = None):
    from ingest._c3d import read_c3d

    return read_c3d(path, units=units)


register_reader(Reader("c3d", "C3D motion-capture file", (".c3d",), sniff=_sniff, read=_read))
