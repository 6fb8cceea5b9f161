"""Visualeyez-style CSV, wide layout: one row per frame, a triple of columns per marker.

The layout is the one ../shared/FORMATS.md defines (and docs/ingestion.md repeats):
optional preamble lines, then a header with a time column and marker
triples, then one row per frame. Missing samples are empty cells, ``nan`` or
all three coordinates exactly 0 (how Visualeyez reports an unseen LED).
"""

from __future__ import annotations

import csv
import re
from bisect import bisect_right
from pathlib import Path

import numpy as np

from ingest._arrow import Refused, narrow, read_numeric
from ingest._errors import IngestError
from ingest._threads import map_threads, threads_for
from ingest._types import UNIT_TO_M, Recording, zeros_to_nan

DELIMITERS = (",", "\t", ";")
TIME_SECONDS = {"time", "time (s)", "time_s", "timestamp (s)", "time(s)", "timestamp_s"}
TIME_MICROSECONDS = {"time (us)", "time_us", "timestamp (us)", "time(us)", "timestamp_us"}
MARKER_COLUMN = re.compile(
    r"^(?P<label>.+?)[ _:.\-](?P<axis>[xyz])(?:\s*\((?P<unit>mm|cm|m)\))?$", re.IGNORECASE
)
MIN_FRAMES = 10
HINT_FORMAT = "see 'Visualeyez-style CSV' in docs/ingestion.md for the accepted layout"


def _decode(path: Path, data: bytes, first_line: int = 1) -> str:
    """The text of ``data``, which starts at line ``first_line`` of the file."""
    if b"\x00" in data[:65536]:
        raise IngestError(
            path,
            "this is a binary file, not a CSV",
            hint="pass a text export, or a .c3d/.mcap file",
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = first_line + data[: exc.start].count(b"\n")
        raise IngestError(
            path, "the file is not UTF-8 text", line=line, hint="re-export it as UTF-8 CSV"
        ) from None


def _header_columns(
    cells: list[str],
) -> tuple[int, float, dict[str, dict[str, int]], dict[str, str]] | None:
    """(time column, time scale to s, label -> axis -> column, label -> unit) if the cells form a
    header."""
    names = [c.strip().strip('"').strip() for c in cells]
    time_col, scale = None, 1.0
    triples: dict[str, dict[str, int]] = {}
    units: dict[str, str] = {}
    for i, name in enumerate(names):
        low = name.lower()
        if low in TIME_SECONDS and time_col is None:
            time_col, scale = i, 1.0
        elif low in TIME_MICROSECONDS and time_col is None:
            time_col, scale = i, 1e-6
        elif (m := MARKER_COLUMN.match(name)) is not None:
            axes = triples.setdefault(m["label"].strip(), {})
            if m["axis"].lower() in axes:  # the second would silently replace the first marker
                raise _Duplicate(name)
            axes[m["axis"].lower()] = i
            if m["unit"]:
                units[m["label"].strip()] = m["unit"].lower()
    if time_col is None or not triples:
        return None
    return time_col, scale, triples, units


class _Duplicate(Exception):
    """A header names one marker column twice."""


def is_header(cells: list[str]) -> bool:
    """Whether the cells form a wide-layout header (one with a duplicate column is one: the reader
    says so)."""
    try:
        return _header_columns(cells) is not None
    except _Duplicate:
        return True


def split_header(line: str, delimiter: str) -> list[str]:
    """A header row's cells, quoted as CSV quotes them: "Hand, right X" is one cell."""
    try:
        return next(csv.reader([line], delimiter=delimiter), [])
    except csv.Error:  # a stray quote or carriage return: the cells as they stand
        return line.split(delimiter)


def _find_header(path: Path, lines: list[str]):
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        for delimiter in DELIMITERS:
            if delimiter not in line:
                continue
            try:
                found = _header_columns(split_header(line, delimiter))
            except _Duplicate as dup:
                raise IngestError(
                    path,
                    f"column {str(dup)!r} appears twice in the header",
                    line=number,
                    hint="give each marker its own label",
                ) from None
            if found is not None:
                return number, delimiter, found
    raise IngestError(
        path,
        "no header row with a time column and marker X/Y/Z columns",
        line=None,
        hint="the header needs e.g. 'time (s)' and 'RH1 X,RH1 Y,RH1 Z'; " + HINT_FORMAT,
    )


def _preamble(lines: list[str]) -> dict[str, str]:
    meta = {}
    for line in lines:
        m = re.match(r"^\s*([^:,;\t]+?)\s*[:,;\t]\s*(.*?)\s*$", line)
        if m and m[2]:
            meta[m[1].strip().lower()] = m[2].strip().strip('"')
    return meta


def _parse_float(
    path: Path, cell: str, line: int, column: str, *, coordinate: bool = True
) -> float:
    text = cell.strip().strip('"')
    if not text or text.lower() in ("nan", "na", "n/a", "-nan"):
        return np.nan
    try:
        value = float(text)
    except ValueError:
        raise IngestError(
            path,
            f"column {column!r} holds {text[:30]!r}, not a number",
            line=line,
            hint="leave a missing sample empty or write nan",
        ) from None
    if coordinate and (not np.isfinite(value) or abs(value) > 1e7):
        raise IngestError(
            path,
            f"column {column!r} holds {text[:30]!r}, not a plausible coordinate",
            line=line,
            hint="check the export; missing samples are empty, nan or 0,0,0",
        )
    return value


def _check_triples(path: Path, header_line: int, triples: dict[str, dict[str, int]]) -> None:
    for label, axes in triples.items():
        missing = sorted(set("xyz") - set(axes))
        if missing:
            raise IngestError(
                path,
                f"marker {label!r} has no {'/'.join(a.upper() for a in missing)} column",
                line=header_line,
                hint="every marker needs X, Y and Z columns",
            )


def _units(
    path: Path, meta: dict[str, str], column_units: dict[str, str], override: str | None
) -> str:
    if override:
        return override
    found = set(column_units.values())
    if "units" in meta or "unit" in meta:
        found.add(meta.get("units", meta.get("unit", "")).strip().lower())
    if len(found) > 1:
        raise IngestError(
            path, f"the file mixes units {sorted(found)}", hint="pass `units` to say which applies"
        )
    units = found.pop() if found else "mm"
    if units not in UNIT_TO_M:
        raise IngestError(path, f"unknown units {units!r}", hint="use mm, cm or m, or pass `units`")
    return units


def _rate(
    path: Path, meta: dict[str, str], time_s: np.ndarray, warnings: list[str] | None = None
) -> float:
    """The preamble's rate where it agrees with the time column (within 10 %); else the column's,
    with a warning."""
    measured = float(1.0 / np.median(np.diff(time_s))) if len(time_s) > 1 else 0.0
    for key in ("rate", "sample rate", "sample rate (hz)", "rate (hz)", "frame rate"):
        if key in meta:
            try:
                value = float(meta[key].lower().replace("hz", "").strip())
            except ValueError:
                raise IngestError(
                    path, f"preamble field {key!r} is {meta[key]!r}, not a rate in Hz"
                ) from None
            if measured and not (
                np.isfinite(value) and value > 0 and abs(value / measured - 1) <= 0.1
            ):
                if warnings is not None:
                    warnings.append(
                        f"the preamble's {key} {meta[key]!r} contradicts the time column "
                        f"({measured:.4g} Hz); the time column's rate is used"
                    )
                return measured
            if value > 0:
                return value
    return measured


HEAD_BYTES = 1 << 20  # the preamble and header must lie within the first MiB


def read_head(path: Path, size: int = HEAD_BYTES) -> bytes:
    """The first ``size`` bytes of a file, or one clear error for a missing, unreadable or empty
    one."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(size)
    except FileNotFoundError:
        raise IngestError(path, "no such file") from None
    except IsADirectoryError:
        raise IngestError(
            path,
            "this is a folder, not a recording",
            hint="for a whole folder use 'pipeline batch'",
        ) from None
    except OSError as exc:
        raise IngestError(path, f"cannot read the file ({exc.strerror})") from None
    if not head.strip():
        raise IngestError(path, "the file is empty", hint="export the recording again")
    return head


def _head_lines(path: Path, head: bytes) -> tuple[list[bytes], list[str]]:
    """The head's lines as bytes and as text without their '\\r' (a final partial line dropped
    when the file goes on); decoded in one call, not a line at a time."""
    lines = head.split(b"\n")
    if len(head) == HEAD_BYTES and len(lines) > 1:
        lines = lines[:-1]
    # binary junk and bad encodings fail here, with a line
    text = _decode(path, b"\n".join(lines))
    return lines, [line.rstrip("\r") for line in text.split("\n")]


def read_wide_csv(path: str | Path, *, units: str | None = None) -> Recording:
    """Read a wide Visualeyez-style CSV into a Recording (NaN where a marker was not seen).

    Well-formed files are parsed by pyarrow's CSV reader (multi-threaded, in
    bounded memory); anything it refuses, or that fails a check, is parsed
    again line by line to say exactly which line is wrong.

    Parameters
    ----------
    path : str or Path
    units : {"mm", "cm", "m"}, optional

    Returns
    -------
    Recording
    """
    path = Path(path)
    head = read_head(path)
    raw_lines, lines = _head_lines(path, head)
    header_line, delimiter, (time_col, time_scale, triples, column_units) = _find_header(
        path, lines
    )
    _check_triples(path, header_line, triples)
    header = [c.strip().strip('"') for c in split_header(lines[header_line - 1], delimiter)]
    meta = _preamble(lines[: header_line - 1])
    labels = list(triples)
    columns = [time_col] + [triples[label][axis] for label in labels for axis in "xyz"]
    body_offset = sum(len(line) + 1 for line in raw_lines[:header_line])
    try:
        time_raw, positions = _fast_body(
            path, body_offset, len(header), delimiter, columns, len(labels)
        )
    except _Recheck as recheck:
        if recheck.span is not None:  # find the bad line there first: a big file is not read twice
            _check_span(path, header, delimiter, columns, *recheck.span)
        time_raw, positions = _slow_body(path, header_line, header, delimiter, columns, len(labels))
        zeros_to_nan(positions)
    time_s = time_raw * time_scale
    warnings: list[str] = []
    rate = _rate(path, meta, time_s, warnings)
    return Recording(
        time_s=time_s - time_s[0],
        positions=positions,
        labels=tuple(labels),
        units=_units(path, meta, column_units, units),
        rate_hz=rate,
        source=path,
        metadata={
            "format": "vz-wide",
            "delimiter": delimiter,
            "preamble": meta,
            "time_offset_s": float(time_s[0]),
            "reader_warnings": warnings,
        },
    )


class _Recheck(Exception):
    """The fast path cannot vouch for the body: read it line by line, starting with ``span`` if
    known."""

    def __init__(self, span: tuple[int, int] | None = None) -> None:
        super().__init__(span)
        self.span = span


def _fast_body(
    path: Path, offset: int, n_columns: int, delimiter: str, columns: list[int], n_markers: int
) -> tuple[np.ndarray, np.ndarray]:
    """(time, positions, NaN where unseen) by pyarrow; raises _Recheck where pyarrow refuses the
    body or a check the slow path makes per cell fails, with the bytes that hold the bad line.

    The positions are a (frames, markers, 3) view of a (markers, 3, frames)
    array: each coordinate of each marker is one contiguous run, so a column
    is copied in as a plain memory copy, and cleaning, which goes marker by
    marker, reads contiguous memory.
    """
    layout = (n_columns, delimiter, columns)
    try:
        values, parts = read_numeric(path, offset, *layout)
    except Refused as refused:
        raise _Recheck(narrow(path, refused.start, refused.stop, *layout)) from None
    if values.shape[1] < MIN_FRAMES:
        raise _Recheck()
    time_raw, markers = values[0], values[1:].reshape(n_markers, 3, -1)
    # the lines of the row before it, and its own
    if (row := _first_bad_time(time_raw)) is not None:
        raise _Recheck(_row_span(path, parts, (max(row - 1, 0), row), layout))
    largest = max(map_threads(_unseen_and_largest, markers, threads_for(markers.size)), default=0.0)
    if not largest <= 1e7:  # inf, or a value no lab measures
        row = _first_implausible_row(markers)
        raise _Recheck(_row_span(path, parts, (row, row), layout))
    return time_raw, markers.transpose(2, 0, 1)


def _first_bad_time(time_raw: np.ndarray) -> int | None:
    """The first row whose time is missing or not after the one before, if any."""
    if not np.isfinite(time_raw[0]):
        return 0
    bad = np.flatnonzero(~np.isfinite(time_raw[1:]) | ~(np.diff(time_raw) > 0))
    return int(bad[0]) + 1 if bad.size else None


def _row_span(path: Path, parts: list, rows: tuple[int, int], layout: tuple) -> tuple[int, int]:
    """A few KB of whole lines holding body rows first to last, from the parts that hold them."""
    starts = [p.first_row for p in parts]
    first, last = (parts[bisect_right(starts, row) - 1] for row in rows)
    return narrow(
        path,
        first.start,
        last.stop,
        *layout,
        rows=(rows[0] - first.first_row, rows[1] - first.first_row),
    )


def _unseen_and_largest(xyz: np.ndarray) -> float:
    """For one marker's (3, frames) rows: 0, 0, 0 marked unseen in place, then the largest
    magnitude."""
    zeros_to_nan(xyz.T[:, None, :])
    high, low = np.fmax.reduce(xyz, axis=None), np.fmin.reduce(xyz, axis=None)
    return 0.0 if np.isnan(high) else float(max(high, -low))  # NaN: never seen


def _first_implausible_row(markers: np.ndarray) -> int:
    rows = [np.flatnonzero((np.isinf(xyz) | (np.abs(xyz) > 1e7)).any(axis=0)) for xyz in markers]
    return int(min(r[0] for r in rows if r.size))


def _rows(
    path: Path,
    lines: list[str],
    first_line: int,
    header: list[str],
    delimiter: str,
    columns: list[int],
) -> tuple[list[int], list[list[float]]]:
    """Line numbers and the chosen columns' values of body lines, raising IngestError at the first
    bad one."""
    numbers, rows = [], []
    for number, line in enumerate(lines, start=first_line):
        if not line.strip():
            continue
        cells = line.split(delimiter)
        if len(cells) != len(header):
            raise IngestError(
                path,
                f"row has {len(cells)} cells, the header {len(header)}",
                line=number,
                hint="check for a truncated row or a mixed delimiter",
            )
        numbers.append(number)
        rows.append(
            [
                _parse_float(path, cells[c], number, header[c], coordinate=k > 0)
                for k, c in enumerate(columns)
            ]
        )
    return numbers, rows


def _slow_body(
    path: Path,
    header_line: int,
    header: list[str],
    delimiter: str,
    columns: list[int],
    n_markers: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Parse the body line by line, raising IngestError at the first bad line."""
    lines = _decode(path, path.read_bytes()).splitlines()
    numbers, rows = _rows(path, lines[header_line:], header_line + 1, header, delimiter, columns)
    if len(rows) < MIN_FRAMES:
        raise IngestError(
            path,
            f"only {len(rows)} frames; at least {MIN_FRAMES} are needed",
            hint="is this the whole recording?",
        )
    values = np.array(rows)
    _check_time(path, values[:, 0], numbers)
    return values[:, 0], values[:, 1:].reshape(len(rows), n_markers, 3)


def _check_span(
    path: Path, header: list[str], delimiter: str, columns: list[int], start: int, stop: int
) -> None:
    """The checks of the slow path on bytes [start, stop) of the body alone: IngestError at a bad
    line there."""
    lines, first_line = span_lines(path, start, stop)
    numbers, rows = _rows(path, lines, first_line, header, delimiter, columns)
    if rows:
        _check_time(path, np.array([r[0] for r in rows]), numbers)


def span_lines(path: Path, start: int, stop: int, block: int = 1 << 24) -> tuple[list[str], int]:
    """The lines of bytes [start, stop) of a text file, and the file's line number of the first."""
    newlines = 0
    with open(path, "rb") as handle:
        while handle.tell() < start and (data := handle.read(min(block, start - handle.tell()))):
            newlines += data.count(b"\n")
        data = handle.read(stop - start)
    return _decode(path, data, newlines + 1).splitlines(), newlines + 1


def _check_time(path: Path, time_s: np.ndarray, line_numbers: list[int]) -> None:
    bad = np.flatnonzero(~np.isfinite(time_s))
    if bad.size:
        raise IngestError(
            path, "the time cell is empty", line=line_numbers[bad[0]], hint="every row needs a time"
        )
    step = np.diff(time_s)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = bad[0] + 1
        what = "repeats the previous time" if step[bad[0]] == 0 else "goes back in time"
        raise IngestError(
            path,
            f"time {time_s[i]:g} {what} ({time_s[i - 1]:g})",
            line=line_numbers[i],
            hint="rows must be in time order, one per frame",
        )
