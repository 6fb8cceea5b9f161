"""A batch's tables: results.parquet and results.csv, one fixed schema whatever the rows hold."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from dictionary import write_atomic
from pipeline._errors import BatchError
from pipeline._times import as_text, as_utc, timestamp_type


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


def write_tables(out: Path, rows: list[dict]) -> None:
    """results.parquet and results.csv (lists as JSON text in the CSV), each atomically, in one
    fixed schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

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


def read_results(out: Path) -> list[dict]:
    """The rows of a batch's results.parquet."""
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
    return [{k: as_text(v) for k, v in row.items()} for row in table.to_pylist()]
