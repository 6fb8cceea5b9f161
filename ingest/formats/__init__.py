"""Recording formats behind one registry: each module in this package declares one ``Reader``.

A reader has a ``name`` (what ``--format`` takes), the file ``suffixes`` it
owns (batch discovery), ``sniff(head, path)`` (True when the file's first
bytes are its format) and ``read(path, *, units, topic)``. Detection prefers
a reader that recognises the content, then one that owns the suffix; a file
neither claims is refused, naming every format tried.

A new format is one module here that calls ``register_reader`` (or, from
another package, an entry point in the ``spiralkit.readers`` group naming
such a module); ``--format``, auto-detection, ``ingest --list`` and batch
discovery all read this registry.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dictionary.plugins import Registry
from ingest._errors import IngestError
from ingest._units import UNIT_TO_M

if TYPE_CHECKING:
    from ingest._types import Recording

logger = logging.getLogger(__name__)

__all__ = [
    "Reader",
    "detect_format",
    "format_names",
    "read_recording",
    "readers",
    "recording_suffixes",
    "register_reader",
    "unregister_reader",
]


@dataclass(frozen=True)
class Reader:
    """One recording format.

    Attributes
    ----------
    name : str
        The ``--format`` value, e.g. "c3d".
    description : str
        One line for ``--help`` and error messages.
    suffixes : tuple of str
        Lower-case file endings it owns, with the dot, e.g. (".c3d",).
    sniff : callable (head: bytes, path: Path) -> bool
        Whether the first bytes (up to 64 KiB) are this format. Never raises.
    read : callable (path, *, units: str | None, topic: str | None) -> Recording
    topics : bool
        Whether it takes ``--topic`` (a file of several streams, like MCAP).
    generic : bool
        Whether it reads a file of its suffixes that no reader recognises, so
        that the reader's own error says what is wrong (the wide CSV layout
        for a ``.csv`` with no header).
    """

    name: str
    description: str
    suffixes: tuple[str, ...]
    sniff: Callable[[bytes, Path], bool]
    read: Callable[..., Recording]
    topics: bool = False
    generic: bool = False


# The built-ins first, most specific first: a file either long or wide layout sniffs as long.
_REGISTRY: Registry[Reader] = Registry(
    __name__,
    __path__,
    "spiralkit.readers",
    key=lambda reader: reader.name,
    first=("mcap", "c3d", "vz_long", "vz_wide"),
    origin=lambda reader: reader.read.__module__,
)


def register_reader(reader: Reader) -> Reader:
    """Add a format; registering a name again replaces it (a lab's reader may override a built-in).

    Parameters
    ----------
    reader : Reader

    Returns
    -------
    Reader
        ``reader``, registered.
    """
    return _REGISTRY.register(reader)


def unregister_reader(name: str) -> None:
    """Remove the reader registered as ``name``, if any (a test's or a session's own).

    Parameters
    ----------
    name : str
    """
    _REGISTRY.unregister(name)


def readers() -> dict[str, Reader]:
    """Every registered reader, built-in ones first, in detection order.

    Returns
    -------
    dict of str to Reader
    """
    return _REGISTRY.items()


def format_names() -> tuple[str, ...]:
    """What ``--format`` takes: "auto" and every reader's name.

    Returns
    -------
    tuple of str
    """
    return ("auto", *readers())


def recording_suffixes() -> set[str]:
    """The file endings batch discovery treats as recordings.

    Returns
    -------
    set of str
        Lower-case, with the dot (".csv").
    """
    return {s for reader in readers().values() for s in reader.suffixes}


def _head(path: Path) -> bytes:
    from ingest._csv import read_head

    return read_head(path, 1 << 16)


def detect_format(path: str | Path) -> str:
    """The name of the reader for a file: one that recognises its content, else one that owns its
    suffix.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str
        A registered reader's name.
    """
    path = Path(path)
    head = _head(path)
    found = readers()
    for reader in found.values():
        if reader.sniff(head, path):
            return reader.name
    suffix = path.suffix.lower()
    owners = sorted(
        (r for r in found.values() if suffix in r.suffixes), key=lambda r: not r.generic
    )
    if owners:
        return owners[0].name
    tried = "; ".join(f"{r.name} ({' '.join(r.suffixes) or 'by content'})" for r in found.values())
    raise IngestError(
        path,
        "no reader recognises this file",
        hint=f"formats tried: {tried}; or name one with `format`",
    )


def read_recording(
    path: str | Path, *, units: str | None = None, format: str = "auto", topic: str | None = None
) -> Recording:
    """Read any registered recording format (``format="auto"``: detected from the file).

    Parameters
    ----------
    path : str or Path
    units : {"mm", "cm", "m"}, optional
        Default: what the file says, else the reader's default.
    format : str
        "auto" or a reader's name.
    topic : str, optional
        An MCAP file's topic.

    Returns
    -------
    Recording
    """
    path = Path(path)
    names = format_names()
    if format not in names:
        raise IngestError(
            path, f"must be one of {', '.join(names)}, not {format!r}", field="`format`"
        )
    if units is not None and units not in UNIT_TO_M:
        raise IngestError(path, f"must be mm, cm or m, not {units!r}", field="`units`")
    if path.exists() and not path.is_file() and not path.is_dir():  # a folder has its own message
        raise IngestError(
            path,
            "not a regular file (a FIFO, socket or device): it may never end",
            hint="save the recording to a file first",
        )
    kind = detect_format(path) if format == "auto" else format
    reader = readers()[kind]
    logger.debug("%s: reading as %s", path, kind)
    if topic and not reader.topics:
        raise IngestError(path, f"`topic` applies to MCAP files; this one reads as {kind}")
    recording = reader.read(path, units=units, topic=topic)
    check_time_base(path, recording.time_s)
    return recording


MIN_RATE_HZ, MAX_RATE_HZ = 0.5, 1e6  # motion capture runs at tens to thousands of frames a second
MAX_SPAN_S = 24 * 3600.0


def check_time_base(path: Path, time_s) -> None:
    """Refuse time stamps whose unit cannot be right: the rate they imply, or their span, is
    implausible."""
    import numpy as np

    if len(time_s) < 2:
        return
    rate = 1.0 / float(np.median(np.diff(time_s)))
    span = float(time_s[-1] - time_s[0])
    if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ or span > MAX_SPAN_S:
        guess = (
            "microseconds or nanoseconds" if rate < MIN_RATE_HZ or span > MAX_SPAN_S else "seconds"
        )
        raise IngestError(
            path,
            f"{len(time_s)} frames over {span:.3g} s imply {rate:.3g} Hz: the time stamps "
            f"are not in the unit the file says",
            hint=f"are they in {guess}? name the unit in "
            "the time column's header, e.g. 'time (s)' or 'time (us)'",
        )
