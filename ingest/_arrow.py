"""Numeric CSV bodies parsed by pyarrow: as arrow columns, or straight into one column-major array.

pyarrow parses a CSV on every core, block by block. For a big recording the
body is read in parts of about PART_BYTES, each parsed by pyarrow and copied
into one (columns, rows) array before the next is read: pyarrow then reuses
the memory of the previous part, so the whole file never sits in memory
twice (once as arrow columns, once as the array). Where pyarrow refuses a
part, narrow() halves it with pyarrow down to the few lines that hold the
bad one, for the line-by-line reader to name.
"""

from __future__ import annotations

import io
import mmap
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PART_BYTES = 64 << 20
SPAN_BYTES = 64 << 10  # narrow() stops halving at this: the line-by-line reader reads no more
# pyarrow's unit of parallel parsing: 32 per part; each becomes a chunk to copy
BLOCK_BYTES = 2 << 20
NULLS = ["", "nan", "NaN", "NAN", "na", "NA", "n/a", "N/A", "-nan"]


def read_columns(path: Path, offset: int, n_columns: int, delimiter: str, columns: list[int]):
    """Columns of the CSV body from byte ``offset`` on, as float64 pyarrow ChunkedArrays (parsed
    multi-threaded, in blocks); None where pyarrow refuses the body (the line-by-line reader then
    says why)."""
    import pyarrow as pa

    with pa.OSFile(str(path)) as source:
        source.seek(offset)
        table = _parse(source, n_columns, delimiter, columns)
    if table is None or not table.num_rows:
        return None
    return [table.column(i) for i in range(len(columns))]


class Refused(Exception):
    """pyarrow refused the body's bytes [start, stop): its first bad line lies there."""

    def __init__(self, start: int, stop: int) -> None:
        super().__init__(start, stop)
        self.start, self.stop = start, stop


@dataclass(frozen=True)
class Part:
    start: int  # byte offset of its first line
    stop: int  # byte offset after its last line
    first_row: int  # the body row its first line becomes


def read_numeric(
    path: Path, offset: int, n_columns: int, delimiter: str, columns: list[int]
) -> tuple[np.ndarray, list[Part]]:
    """The chosen columns of the CSV body as one float64 array of shape (len(columns), rows), each
    column contiguous, and the parts it was read in; raises Refused for the first part pyarrow
    refuses.

    The array is a view of a larger allocation whose unused end is never
    touched, so it costs no memory.
    """
    size = path.stat().st_size
    spans = _parts(path, offset, size)
    out, rows, parts = column_array(len(columns), 0), 0, []
    # The next part is parsed on a thread while this one is copied in; a one-part file needs no
    # thread.
    with (
        open(path, "rb", buffering=0) as handle,
        ThreadPoolExecutor(1) if len(spans) > 1 else _Inline() as reader,
    ):

        def parse(span: tuple[int, int]):
            handle.seek(span[0])
            return _parse(_Slice(handle, span[1] - span[0]), n_columns, delimiter, columns)

        pending = reader.submit(parse, spans[0])
        for i, (start, stop) in enumerate(spans):
            table = pending.result()
            if table is None:
                raise Refused(start, stop)
            if i + 1 < len(spans):
                pending = reader.submit(parse, spans[i + 1])
            n, arrays = table.num_rows, [table.column(k) for k in range(table.num_columns)]
            del table  # the arrays alone hold the memory now: each is freed once copied
            # the first part, or later rows shorter than the first part's
            if rows + n > out.shape[1]:
                out = _grown(
                    out,
                    rows,
                    _capacity(n, stop - start, size - offset) if not i else 2 * (rows + n),
                )
            _copy_in(arrays, out, rows)
            parts.append(Part(start, stop, rows))
            rows += n
    return out[:, :rows], parts


class _Inline:
    """The part of an executor ``column_array``'s reader uses, run on the calling thread."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, function, *args):
        future: Future = Future()
        try:
            future.set_result(function(*args))
        except BaseException as exc:  # noqa: BLE001 - delivered by result(), as a thread's would be
            future.set_exception(exc)
        return future


def narrow(
    path: Path,
    start: int,
    stop: int,
    n_columns: int,
    delimiter: str,
    columns: list[int],
    *,
    rows: tuple[int, int] | None = None,
) -> tuple[int, int]:
    """A span of whole lines, of about SPAN_BYTES, within bytes [start, stop) of a CSV body, holding
    the first line pyarrow refuses there, or (given ``rows``) rows first to last, counted from
    ``start``.

    Halving with pyarrow finds it in a big file in about the time of one
    parse of [start, stop), so the line-by-line reader need only read the
    span to say what is wrong. A bad line is bad on its own, so it lies in
    the first half that pyarrow refuses.
    """
    with open(path, "rb", buffering=0) as handle, open(path, "rb") as lines:
        while stop - start > SPAN_BYTES:
            middle = _line_start(lines, (start + stop) // 2)
            if not start < middle < stop:
                break
            handle.seek(start)
            table = _parse(_Slice(handle, middle - start), n_columns, delimiter, columns)
            if rows is None:
                start, stop = (start, middle) if table is None else (middle, stop)
            # the rows lie on either side
            elif table is None or rows[0] < table.num_rows <= rows[1]:
                break
            elif rows[1] < table.num_rows:
                stop = middle
            else:
                start, rows = middle, (rows[0] - table.num_rows, rows[1] - table.num_rows)
    return start, stop


def _line_start(handle, near: int) -> int:
    """The byte offset of the first line that starts after byte ``near`` (of a buffered file)."""
    handle.seek(near)
    handle.readline()
    return handle.tell()


def column_array(n_columns: int, capacity: int) -> np.ndarray:
    """An uninitialised float64 array of shape (n_columns, capacity) in a plain anonymous mapping.

    Not numpy's allocator: for arrays this large it asks the kernel for
    transparent huge pages, and on a busy machine the compaction that takes
    made filling the array two to four times slower, and erratic; it also
    backs the untouched capacity. Plain pages are faulted in only where
    written.
    """
    nbytes = max(n_columns * capacity * 8, 8)
    memory = (
        mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE)
        if hasattr(mmap, "MAP_PRIVATE")
        else bytearray(nbytes)
    )
    return np.frombuffer(memory, dtype=np.float64, count=n_columns * capacity).reshape(
        n_columns, capacity
    )


def _parse(source, n_columns: int, delimiter: str, columns: list[int]):
    """A pyarrow Table of the chosen columns as float64, or None where pyarrow refuses the text."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    names = [f"c{i}" for i in range(n_columns)]
    wanted = [names[c] for c in columns]
    try:
        return pacsv.read_csv(
            source,
            read_options=pacsv.ReadOptions(column_names=names, block_size=BLOCK_BYTES),
            parse_options=pacsv.ParseOptions(delimiter=delimiter),
            convert_options=pacsv.ConvertOptions(
                include_columns=wanted,
                null_values=NULLS,
                column_types=dict.fromkeys(wanted, pa.float64()),
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError, OSError, ValueError):
        return None


class _Slice(io.RawIOBase):
    """Bytes [start, start + size) of a file opened unbuffered and placed at start, as a stream."""

    def __init__(self, handle, size: int) -> None:
        self.handle, self.left = handle, size

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        n = self.handle.readinto(memoryview(buffer)[: min(len(buffer), self.left)])
        self.left -= n
        return n


def _parts(path: Path, offset: int, size: int) -> list[tuple[int, int]]:
    """Byte ranges of the body, about PART_BYTES each, each ending at a line end."""
    count = max(1, -(-(size - offset) // PART_BYTES))
    bounds = [offset]
    with open(path, "rb") as handle:
        for i in range(1, count):
            at = _line_start(handle, max(offset + (size - offset) * i // count, bounds[-1]))
            if bounds[-1] < at < size:
                bounds.append(at)
    return list(zip(bounds, [*bounds[1:], size], strict=True))


def _capacity(rows: int, part_bytes: int, body_bytes: int) -> int:
    """Rows to allocate, from the rows of the first part: a margin for rows that get shorter."""
    if part_bytes >= body_bytes:
        return rows
    return int(rows * body_bytes / part_bytes * 1.2) + 1024


def _grown(out: np.ndarray, rows: int, capacity: int) -> np.ndarray:
    bigger = column_array(out.shape[0], capacity)
    bigger[:, :rows] = out[:, :rows]
    return bigger


def float_values(chunk) -> np.ndarray:
    """A float64 pyarrow Array's values as numpy reads its buffers, NaN where null.

    pyarrow's own ``to_numpy`` imports pandas the first time (0.2 s of an ingest's start-up) where
    it is installed; the buffers are the same numbers."""
    end = chunk.offset + len(chunk)
    validity, data = chunk.buffers()[:2]
    values = np.frombuffer(data, dtype=np.float64, count=end)[chunk.offset :]
    if not chunk.null_count:
        return values
    valid = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), count=end, bitorder="little")
    return np.where(valid[chunk.offset :].astype(bool), values, np.nan)


def column_values(column) -> np.ndarray:
    """A float64 pyarrow ChunkedArray as one numpy array (``float_values`` per chunk)."""
    chunks = [float_values(chunk) for chunk in column.chunks]
    return np.concatenate(chunks) if chunks else np.zeros(0)


def _copy_in(arrays: list, out: np.ndarray, at: int) -> None:
    """Copy each ChunkedArray into its row of ``out`` from column ``at`` on, dropping each once
    copied."""
    for k in range(len(arrays)):
        column, arrays[k] = arrays[k], None
        start = at
        for chunk in column.chunks:  # chunk by chunk: no concatenated copy of the column
            out[k, start : start + len(chunk)] = float_values(chunk)
            start += len(chunk)
