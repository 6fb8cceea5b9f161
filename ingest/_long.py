"""Visualeyez-style CSV, long layout: one row per marker sample, as Phoenix's streaming API delivers
them.

Header columns ``tcm``, ``led``, ``x``, ``y``, ``z`` and a time column (any
case, unit suffixes as in the wide layout), optionally ``good`` or
``status`` (0: invalid). Rows with the same time form one frame; a marker is
labelled ``<tcm>:<led>``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ingest._arrow import NULLS, column_values, narrow, read_columns
from ingest._csv import (
    DELIMITERS,
    MIN_FRAMES,
    TIME_MICROSECONDS,
    TIME_SECONDS,
    _decode,
    _head_lines,
    _preamble,
    _rate,
    _Recheck,
    _units,
    read_head,
    span_lines,
)
from ingest._errors import IngestError
from ingest._types import Recording, zeros_to_nan

REQUIRED = ("tcm", "led", "x", "y", "z")
UNIT_SUFFIX = re.compile(r"\s*\((mm|cm|m)\)$", re.IGNORECASE)
HINT = "the long layout needs the columns tcm, led, x, y, z and time; see docs/ingestion.md"


@dataclass(frozen=True)
class LongHeader:
    """A long-layout header: each column's index by name (time, tcm, led, x, y, z, maybe good),
    the time column's unit in seconds, and the length units the headers name ("mm", ...)."""

    index: dict[str, int]
    time_scale: float
    units: frozenset[str]

    def __contains__(self, name: str) -> bool:
        return name in self.index

    def __getitem__(self, name: str) -> int:
        return self.index[name]


def _columns(cells: list[str]) -> LongHeader | None:
    """The header, if the cells form a long-layout one."""
    index: dict[str, int] = {}
    units: set[str] = set()
    time_scale = 1.0
    for i, cell in enumerate(cells):
        low = cell.strip().strip('"').strip().lower()
        if low in TIME_SECONDS or low in TIME_MICROSECONDS:
            if "time" not in index:
                index["time"], time_scale = i, 1.0 if low in TIME_SECONDS else 1e-6
            continue
        if (m := UNIT_SUFFIX.search(low)) is not None:
            units.add(m[1])
            low = low[: m.start()].strip()
        if low in REQUIRED or low in ("good", "status"):
            index.setdefault("good" if low == "status" else low, i)
    if not all(k in index for k in (*REQUIRED, "time")):
        return None
    return LongHeader(index, time_scale, frozenset(units))


def looks_long(lines: list[str]) -> bool:
    """Whether a text file's head holds a long-layout header.

    The header is the first line with a time column (a preamble has none),
    so the search stops there: a wide file is not scanned to its 200th line.
    """
    times = TIME_SECONDS | TIME_MICROSECONDS
    for line in lines[:200]:
        for d in DELIMITERS:
            if d in line and any(
                c.strip().strip('"').strip().lower() in times for c in line.split(d)
            ):
                return _columns(line.split(d)) is not None
    return False


def _find_header(path: Path, lines: list[str]) -> tuple[int, str, LongHeader]:
    for number, line in enumerate(lines, start=1):
        for delimiter in DELIMITERS:
            if delimiter in line and (found := _columns(line.split(delimiter))) is not None:
                return number, delimiter, found
    raise IngestError(path, "no long-layout header row", hint=HINT)


def _parse_rows(
    path: Path, header_line: int, delimiter: str, cols: LongHeader, n_header: int
) -> dict[str, np.ndarray]:
    """Every body row's fields, line by line, with the line numbers (IngestError at the first bad
    one)."""
    lines = _decode(path, path.read_bytes()).splitlines()
    return _parse_lines(path, lines[header_line:], header_line + 1, delimiter, cols, n_header)


def _parse_lines(
    path: Path, lines: list[str], first_line: int, delimiter: str, cols: LongHeader, n_header: int
) -> dict[str, np.ndarray]:
    names = ["time", "tcm", "led", "x", "y", "z"] + (["good"] if "good" in cols else [])
    out: dict[str, list] = {n: [] for n in (*names, "line")}
    for number, line in enumerate(lines, start=first_line):
        if not line.strip():
            continue
        cells = line.split(delimiter)
        if len(cells) != n_header:
            raise IngestError(
                path,
                f"row has {len(cells)} cells, the header {n_header}",
                line=number,
                hint="check for a truncated row or a mixed delimiter",
            )
        for name in names:
            text = cells[cols[name]].strip().strip('"')
            try:
                value = np.nan if (text in NULLS and name in ("x", "y", "z")) else float(text)
            except ValueError:
                raise IngestError(
                    path,
                    f"column {name!r} holds {text[:30]!r}, not a number",
                    line=number,
                    hint="tcm, led and time must be numbers; a missing x, y, z may be empty",
                ) from None
            out[name].append(value)
        out["line"].append(number)
    return {k: np.array(v) for k, v in out.items()}


def _fast_rows(
    path: Path, offset: int, delimiter: str, cols: LongHeader, n_header: int
) -> dict[str, np.ndarray]:
    """Every body row's fields by pyarrow; raises _Recheck where pyarrow refuses the body or a
    check fails, with the few KB of lines that hold the first bad one (found by halving)."""
    fields = [n for n in ("time", "tcm", "led", "x", "y", "z", "good") if n in cols]
    layout = (n_header, delimiter, [cols[n] for n in fields])
    size = path.stat().st_size
    arrays = read_columns(path, offset, *layout)
    if arrays is None:
        raise _Recheck(narrow(path, offset, size, *layout))
    rows = {name: column_values(column) for name, column in zip(fields, arrays, strict=True)}
    if (row := _first_problem(rows)) is not None:  # the lines of the row before it, and its own
        raise _Recheck(narrow(path, offset, size, *layout, rows=(max(row - 1, 0), row)))
    return rows


def _first_problem(rows: dict[str, np.ndarray]) -> int | None:
    """The first row with an empty id or time, a time before the last, or an id not a whole
    number."""
    time = rows["time"]
    bad = np.isnan(time) | _bad_ids(rows)  # NaN ids are not whole numbers either
    bad[1:] |= np.diff(time) < 0
    found = np.flatnonzero(bad)
    return int(found[0]) if found.size else None


def _check(path: Path, rows: dict[str, np.ndarray]) -> None:
    line = rows.get("line")

    def at(i: int) -> int | None:
        return int(line[i]) if line is not None else None

    step = np.diff(rows["time"])
    if (bad := np.flatnonzero(step < 0)).size:
        raise IngestError(
            path,
            f"time {rows['time'][bad[0] + 1]:g} goes back in time",
            line=at(bad[0] + 1),
            hint="rows must be in time order; one frame's rows share a time",
        )
    if (bad := np.flatnonzero(_bad_ids(rows))).size:
        i = int(bad[0])
        ids = [float(rows["tcm"][i]), float(rows["led"][i])]
        raise IngestError(path, f"tcm/led {ids} are not whole numbers", line=at(i))


def _bad_ids(rows: dict[str, np.ndarray]) -> np.ndarray:
    """Per row, whether tcm or led is not a whole number at least 0."""
    ids = np.stack([rows["tcm"], rows["led"]], axis=1)
    return ((ids != np.round(ids)) | (ids < 0)).any(axis=1)


def _check_span(
    path: Path, start: int, stop: int, delimiter: str, cols: LongHeader, n_header: int
) -> None:
    """The line-by-line checks on bytes [start, stop) of the body alone: IngestError at a bad line
    there."""
    rows = _parse_lines(path, *span_lines(path, start, stop), delimiter, cols, n_header)
    if len(rows["line"]):
        _check(path, rows)


def read_long_csv(path: str | Path, *, units: str | None = None) -> Recording:
    """Read a long-layout Visualeyez-style CSV into a Recording."""
    path = Path(path)
    raw, lines = _head_lines(path, read_head(path))
    header_line, delimiter, cols = _find_header(path, lines)
    n_header = len(lines[header_line - 1].split(delimiter))
    offset = sum(len(line) + 1 for line in raw[:header_line])
    try:
        rows = _fast_rows(path, offset, delimiter, cols, n_header)
    except _Recheck as recheck:
        if recheck.span is not None:  # find the bad line there first: a big file is not read twice
            _check_span(path, *recheck.span, delimiter, cols, n_header)
        # exact line of what is wrong
        rows = _parse_rows(path, header_line, delimiter, cols, n_header)
        _check(path, rows)
    return _to_recording(path, rows, cols, _preamble(lines[: header_line - 1]), units, delimiter)


def _to_recording(
    path: Path, rows: dict, cols: LongHeader, meta: dict, units: str | None, delimiter: str
) -> Recording:
    time_raw = rows["time"] * cols.time_scale
    if not len(time_raw):
        raise IngestError(path, "no rows after the header", hint="is this the whole recording?")
    # Rows come in time order (checked): a frame starts where the time steps up. No sorting: an
    # hour of 40 markers is 14 million rows.
    starts = np.concatenate([[True], np.diff(time_raw) > 0])
    frame, frame_times = np.cumsum(starts) - 1, time_raw[starts]
    if len(frame_times) < MIN_FRAMES:
        raise IngestError(
            path,
            f"only {len(frame_times)} frames; at least {MIN_FRAMES} are needed",
            hint="is this the whole recording?",
        )
    ids = np.stack([rows["tcm"], rows["led"]], axis=1)
    if len(ids) and ids.max() >= 2**31:  # a whole number, but no tracker or LED is numbered so
        line = int(rows["line"][np.argmax(ids.max(axis=1))]) if "line" in rows else None
        raise IngestError(
            path,
            f"a tcm or led id of {ids.max():.3g} is out of range",
            line=line,
            hint="ids are small whole numbers such as 1:3",
        )
    ids = ids.astype(np.int64)
    pairs, marker = _markers(ids)
    cell = frame * len(pairs) + marker
    taken = np.zeros(len(frame_times) * len(pairs), dtype=bool)
    taken[cell] = True
    if np.count_nonzero(taken) != len(cell):
        dup = _first_duplicate(cell)
        where = f" (line {int(rows['line'][dup])})" if "line" in rows else ""
        raise IngestError(
            path,
            f"marker {ids[dup][0]}:{ids[dup][1]} appears twice at time {time_raw[dup]:g}{where}",
            hint="each marker has at most one row per frame",
        )
    positions = np.full((len(frame_times), len(pairs), 3), np.nan)
    xyz = np.stack([rows["x"], rows["y"], rows["z"]], axis=1)
    if "good" in rows:
        xyz[rows["good"] == 0] = np.nan
    positions[frame, marker] = xyz
    zeros_to_nan(positions)
    warnings: list[str] = []
    rate = _rate(path, meta, frame_times, warnings)
    return Recording(
        time_s=frame_times - frame_times[0],
        positions=positions,
        labels=tuple(f"{t}:{led}" for t, led in pairs),
        units=_units(path, meta, {str(i): u for i, u in enumerate(sorted(cols.units))}, units),
        rate_hz=rate,
        source=path,
        metadata={
            "format": "vz-long",
            "delimiter": delimiter,
            "preamble": meta,
            "time_offset_s": float(frame_times[0]),
            "reader_warnings": warnings,
        },
    )


def _markers(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct (tcm, led) pairs, sorted, and each row's index into them.

    Ids are small whole numbers, so a table indexed by tcm and led does in
    one pass what np.unique does by sorting millions of rows.
    """
    high = ids.max(axis=0) + 1 if len(ids) else np.ones(2, dtype=np.int64)
    if high[0] * high[1] > 10_000_000:  # ids too large for a table
        pairs, marker = np.unique(ids, axis=0, return_inverse=True)
        return pairs, marker.ravel()
    key = ids[:, 0] * high[1] + ids[:, 1]
    present = np.zeros(high[0] * high[1], dtype=bool)
    present[key] = True
    found = np.flatnonzero(present)
    index = np.cumsum(present) - 1
    return np.stack([found // high[1], found % high[1]], axis=1), index[key]


def _first_duplicate(keys: np.ndarray) -> int:
    order = np.argsort(keys, kind="stable")
    same = np.flatnonzero(np.diff(keys[order]) == 0)
    return int(order[same[0] + 1])
