"""A batch's tables: results.parquet and results.csv, one fixed schema whatever the rows hold."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from dictionary import write_atomic
from pipeline._errors import BatchError
from pipeline._times import as_text, as_utc, timestamp_type


@dataclass
class BatchRow:
    """One recording of a batch: who and what it is, what became of it, and, when it went well,
    its cleaning, its selection and their timings. The results tables' columns, in their order.

    Attributes
    ----------
    path, source, folder : str
        The recording as the dataset names it, the file read, and its folder in the output.
    participant, trial : str or None
    options : str
        The options it was processed with, as JSON.
    status : {"ok", "error"}
    error : str or None
        For an error: the one line a command would have printed.
    key : str or None
        What the result depends on (file, options, database), for reuse.
    frames, markers, gaps_filled, nnz : int or None
    rate_hz, missing_fraction, longest_gap_filled_s : float or None
    duration_s, recording_duration_s, peak_speed_m_s, extent_m : float or None
    segment_start_s, segment_stop_s : float or None
        The cleaning's report (seconds, metres, m/s).
    alignment_shift_start_s, alignment_shift_stop_s : float or None
    selected : list of int or None
    weights : list of float or None
    relative_error, relative_error_topk, objective, kkt_violation, solve_ms, lambda_ : float or None
        The selection (``lambda`` in the tables).
    read_s, clean_s, select_s, write_s, total_s, play_s : float or None
        Where the time went, seconds.
    hand_error_p95_m, max_joint_limit_violation_rad : float or None
        With a stick script: the playback's tracking and limits.
    warnings : list of str or None
    processed_at : str or None
        UTC, ISO 8601.
    """

    path: str
    participant: str | None
    trial: str | None
    source: str
    folder: str
    options: str
    status: str = "error"
    error: str | None = None
    key: str | None = None
    frames: int | None = None
    rate_hz: float | None = None
    markers: int | None = None
    missing_fraction: float | None = None
    gaps_filled: int | None = None
    longest_gap_filled_s: float | None = None
    duration_s: float | None = None
    recording_duration_s: float | None = None
    peak_speed_m_s: float | None = None
    extent_m: float | None = None
    segment_start_s: float | None = None
    segment_stop_s: float | None = None
    alignment_shift_start_s: float | None = None
    alignment_shift_stop_s: float | None = None
    nnz: int | None = None
    selected: list[int] | None = None
    weights: list[float] | None = None
    relative_error: float | None = None
    relative_error_topk: float | None = None
    objective: float | None = None
    kkt_violation: float | None = None
    solve_ms: float | None = None
    read_s: float | None = None
    clean_s: float | None = None
    select_s: float | None = None
    write_s: float | None = None
    total_s: float | None = None
    hand_error_p95_m: float | None = None
    max_joint_limit_violation_rad: float | None = None
    play_s: float | None = None
    lambda_: float | None = None
    warnings: list[str] | None = None
    processed_at: str | None = None

    @classmethod
    def from_dict(cls, values: dict) -> BatchRow:
        """A row from its JSON (a result.json's ``row``): keys it does not have are ignored.

        Parameters
        ----------
        values : dict

        Returns
        -------
        BatchRow
        """
        known = {f.name for f in fields(cls)}
        renamed = {("lambda_" if k == "lambda" else k): v for k, v in values.items()}
        return cls(**{k: v for k, v in renamed.items() if k in known})

    def to_dict(self) -> dict[str, Any]:
        """Its JSON, keyed as the tables' columns (``lambda``, not ``lambda_``).

        Its values are numbers, text and lists of them: copied a level deep, as ``asdict`` would
        copy them, without its recursion (a row is turned to JSON three times a recording)."""
        out = {}
        for name in _NAMES:
            value = getattr(self, name)
            out["lambda" if name == "lambda_" else name] = (
                list(value) if isinstance(value, list) else value
            )
        return out

    @property
    def ok(self) -> bool:
        return self.status == "ok"


_NAMES = tuple(f.name for f in fields(BatchRow))


def results_schema():
    """The results table's columns, order and types: the same whatever the rows hold (an error is
    always text)."""
    import pyarrow as pa

    text, number, whole = pa.string(), pa.float64(), pa.int64()
    return pa.schema(
        [
            ("path", text),
            ("participant", text),
            ("trial", text),
            ("source", text),
            ("folder", text),
            ("options", text),
            ("status", text),
            ("error", text),
            ("key", text),
            ("frames", whole),
            ("rate_hz", number),
            ("markers", whole),
            ("missing_fraction", number),
            ("gaps_filled", whole),
            ("longest_gap_filled_s", number),
            ("duration_s", number),
            ("recording_duration_s", number),
            ("peak_speed_m_s", number),
            ("extent_m", number),
            ("segment_start_s", number),
            ("segment_stop_s", number),
            ("alignment_shift_start_s", number),
            ("alignment_shift_stop_s", number),
            ("nnz", whole),
            ("selected", pa.list_(whole)),
            ("weights", pa.list_(number)),
            ("relative_error", number),
            ("relative_error_topk", number),
            ("objective", number),
            ("kkt_violation", number),
            ("solve_ms", number),
            ("read_s", number),
            ("clean_s", number),
            ("select_s", number),
            ("write_s", number),
            ("total_s", number),
            ("hand_error_p95_m", number),
            ("max_joint_limit_violation_rad", number),
            ("play_s", number),
            ("lambda", number),
            ("warnings", pa.list_(text)),
            ("processed_at", timestamp_type()),
        ]
    )


def write_tables(out: Path, batch_rows: list[BatchRow]) -> None:
    """results.parquet and results.csv (lists as JSON text in the CSV), each atomically, in one
    fixed schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [r.to_dict() for r in batch_rows]
    schema = results_schema()
    columns = schema.names
    table = pa.Table.from_pylist(
        [
            {k: row.get(k) for k in columns} | {"processed_at": as_utc(row.get("processed_at"))}
            for row in rows
        ],
        schema=schema,
    )
    write_atomic(out / "results.parquet", lambda handle: pq.write_table(table, handle))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(
            {
                k: json.dumps(v) if isinstance(v, list) else ("" if v is None else v)
                for k, v in ((k, row.get(k)) for k in columns)
            }
        )
    write_atomic(out / "results.csv", lambda handle: handle.write(text.getvalue().encode()))


def read_results(out: Path) -> list[BatchRow]:
    """The rows of a batch's results.parquet (a table from an older toolkit: its missing columns
    empty)."""
    import pyarrow.parquet as pq

    path = Path(out) / "results.parquet"
    if not path.is_file():
        raise BatchError(
            f"{out}: no results.parquet; run 'pipeline batch DATASET --out {out}' first"
        )
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several unrelated types for a bad file
        raise BatchError(f"{path}: not a readable results table ({exc})") from None
    missing = [c for c in ("path", "folder", "status") if c not in table.column_names]
    if missing:
        raise BatchError(
            f"{path}: not a 'pipeline batch' results table (no column {', '.join(missing)})"
        )
    older = {"participant": None, "trial": None, "source": "", "options": "{}"}
    return [
        BatchRow.from_dict(older | {k: as_text(v) for k, v in row.items()})
        for row in table.to_pylist()
    ]
