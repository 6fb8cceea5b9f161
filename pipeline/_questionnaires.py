"""Workload and usability after each interface block: the raw NASA-TLX and the SUS.

* **NASA-TLX, raw** (Hart & Staveland 1988; Hart 2006, "NASA-Task Load
  Index (NASA-TLX); 20 years later", for the unweighted form): six scales,
  0-100 in steps of 5; the score is their mean. Performance runs from 0
  (perfect) to 100 (failure), so on every scale higher means more load.
* **SUS** (Brooke 1996, "SUS: a quick and dirty usability scale"): ten
  statements, 1 (strongly disagree) to 5 (strongly agree); the score is
  2.5 x (the sum of (answer - 1) over the odd items and (5 - answer) over
  the even ones), 0-100, higher is more usable.

A person answers on the terminal after each block (a number and Enter, one
question at a time; a wrong answer is asked again), or the answers come
from a CSV collected on paper (``QUESTIONNAIRE_COLUMNS``). A model operator
answers nothing. Each participant's folder gets ``questionnaires.parquet``
and ``questionnaires.csv``, a row per interface.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, TextIO

from dictionary import write_atomic
from pipeline._errors import BatchError
from pipeline._times import as_utc, timestamp_type, utc_now

TLX = (  # (column, the question) as the instrument asks it
    (
        "tlx_mental",
        "Mental demand: how mentally demanding was the task? (0 very low - 100 very high)",
    ),
    (
        "tlx_physical",
        "Physical demand: how physically demanding was the task? (0 very low - 100 very high)",
    ),
    (
        "tlx_temporal",
        "Temporal demand: how hurried or rushed was the pace? (0 very low - 100 very high)",
    ),
    (
        "tlx_performance",
        "Performance: how successful were you in doing what you were asked? (0 perfect - 100 "
        "failure)",
    ),
    (
        "tlx_effort",
        "Effort: how hard did you have to work for your level of performance? (0 very low - 100 "
        "very high)",
    ),
    (
        "tlx_frustration",
        "Frustration: how insecure, discouraged, irritated, stressed or annoyed were you? (0 "
        "very low - 100 very high)",
    ),
)
SUS = (
    "I think that I would like to use this system frequently.",
    "I found the system unnecessarily complex.",
    "I thought the system was easy to use.",
    "I think that I would need the support of a technical person to be able to use this system.",
    "I found the various functions in this system were well integrated.",
    "I thought there was too much inconsistency in this system.",
    "I would imagine that most people would learn to use this system very quickly.",
    "I found the system very cumbersome to use.",
    "I felt very confident using the system.",
    "I needed to learn a lot of things before I could get going with this system.",
)
SUS_COLUMNS = tuple(f"sus_{i}" for i in range(1, len(SUS) + 1))
QUESTIONNAIRE_COLUMNS = ("participant", "interface", *(c for c, _ in TLX), *SUS_COLUMNS)
STORED_COLUMNS = (*QUESTIONNAIRE_COLUMNS, "tlx_raw", "sus_score", "source", "wall_time")


def tlx_raw(answers: dict) -> float:
    """The raw (unweighted) NASA-TLX: the mean of the six scales, 0-100."""
    return sum(float(answers[c]) for c, _ in TLX) / len(TLX)


def sus_score(answers: dict) -> float:
    """The SUS score, 0-100: 2.5 x (sum over odd items of (a - 1) + sum over even items of (5 -
    a))."""
    values = [int(answers[c]) for c in SUS_COLUMNS]
    return 2.5 * sum((v - 1) if i % 2 == 0 else (5 - v) for i, v in enumerate(values))


def _check(column: str, value: str) -> int | None:
    """The answer as a number, or None when it is not one the instrument allows."""
    try:
        number = int(value.strip())
    except ValueError:
        return None
    if column.startswith("tlx_"):
        return number if 0 <= number <= 100 and number % 5 == 0 else None
    return number if 1 <= number <= 5 else None


def scored(row: dict[str, Any], source: str) -> dict[str, Any]:
    """A questionnaire row (keyed by column: tlx_*, sus_*), with its scores, source and time."""
    return row | {
        "tlx_raw": tlx_raw(row),
        "sus_score": sus_score(row),
        "source": source,
        "wall_time": utc_now(),
    }


def ask(participant: str, interface: str, read: TextIO, write: TextIO) -> dict[str, Any]:
    """Ask both instruments on a terminal, one question at a time; a wrong answer is asked again."""
    row: dict[str, Any] = {"participant": participant, "interface": interface}
    write.write(
        f"\n{participant}, the {interface} interface: six questions on workload, then ten on "
        "usability.\n"
    )
    questions = [(c, q, "0-100, in steps of 5") for c, q in TLX]
    questions += [
        (c, s, "1 strongly disagree - 5 strongly agree")
        for c, s in zip(SUS_COLUMNS, SUS, strict=True)
    ]
    for number, (column, question, scale) in enumerate(questions, start=1):
        while True:
            write.write(f"[{number}/{len(questions)}] {question}\n  {scale}: ")
            write.flush()
            line = read.readline()
            if not line:
                raise BatchError(
                    "the questionnaire's input ended before the last answer",
                    hint="run the same command to continue; answers already given are not kept",
                )
            value = _check(column, line)
            if value is not None:
                row[column] = value
                break
            write.write(f"  not an answer on this scale ({scale}); again\n")
    return scored(row, "terminal")


def read_answers(path: Path) -> list[dict[str, Any]]:
    """Answers collected on paper: a CSV with ``QUESTIONNAIRE_COLUMNS``, one row per participant and
    interface; a bad value is one line naming the file, line and column."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise BatchError(f"cannot read questionnaire answers ({exc})", path=path) from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in QUESTIONNAIRE_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise BatchError(
            f"missing columns {', '.join(missing)}",
            path=path,
            line=1,
            hint=f"the header is {','.join(QUESTIONNAIRE_COLUMNS)}",
        )
    rows = []
    for line, raw in enumerate(reader, start=2):
        row: dict = {
            "participant": raw["participant"].strip(),
            "interface": raw["interface"].strip(),
        }
        for column in QUESTIONNAIRE_COLUMNS[2:]:
            value = _check(column, raw[column] or "")
            if value is None:
                scale = "0-100 in steps of 5" if column.startswith("tlx_") else "1-5"
                raise BatchError(
                    f"{raw[column]!r} is not an answer on this scale ({scale})",
                    path=path,
                    line=line,
                    field=column,
                )
            row[column] = value
        rows.append(scored(row, f"file:{Path(path).name}"))
    return rows


def read_stored(folder: Path) -> list[dict[str, Any]]:
    """A participant folder's questionnaires.csv, if any, as rows."""
    path = folder / "questionnaires.csv"
    if not path.is_file():
        return []
    rows = list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))
    for row in rows:
        for column in (*QUESTIONNAIRE_COLUMNS[2:], "tlx_raw", "sus_score"):
            row[column] = float(row[column])
    return rows


def store(folder: Path, rows: list[dict]) -> None:
    """Add ``rows`` to the folder's questionnaires (a participant and interface answered again
    replaces its row), as questionnaires.parquet and questionnaires.csv."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    kept = {(r["participant"], r["interface"]): r for r in read_stored(folder)}
    kept |= {(r["participant"], r["interface"]): r for r in rows}
    table_rows = sorted(kept.values(), key=lambda r: (r["participant"], r["interface"]))
    fields = [("participant", pa.string()), ("interface", pa.string())]
    fields += [(c, pa.float64()) for c in (*QUESTIONNAIRE_COLUMNS[2:], "tlx_raw", "sus_score")]
    fields += [("source", pa.string()), ("wall_time", timestamp_type())]
    table = pa.Table.from_pylist(
        [
            {k: r.get(k) for k in STORED_COLUMNS} | {"wall_time": as_utc(r.get("wall_time"))}
            for r in table_rows
        ],
        schema=pa.schema(fields),
    )
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "questionnaires.parquet", lambda handle: pq.write_table(table, handle))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=STORED_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in table_rows:
        writer.writerow({k: r.get(k) for k in STORED_COLUMNS})
    write_atomic(
        folder / "questionnaires.csv", lambda handle: handle.write(text.getvalue().encode())
    )
