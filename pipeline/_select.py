"""Selection files: what the lasso chose for a demonstration, as plain JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dictionary import DatabaseError, MovementDatabase, Selection, SparseSelector, file_sha256, write_atomic
from ingest import Demonstration
from playback import PlaybackError

SELECTION_SCHEMA = 1


def selection_record(sel: Selection, demo: Demonstration, db: MovementDatabase, db_path: Path,
                     demo_path: Path | None) -> dict:
    """Everything SELECTION.json holds, in plain JSON types."""
    labels = db.labels()
    return {
        "schema_version": SELECTION_SCHEMA,
        "database": str(db_path),
        "database_sha256": file_sha256(db_path),
        "demonstration_file": str(demo_path) if demo_path else None,
        "lambda": sel.lam,
        "k": len(sel.selected),
        "topk": sel.topk,
        "x_star": sel.x_star.tolist(),
        "selected": [int(i) for i in sel.selected],
        "selected_labels": [labels[i] for i in sel.selected],
        "weights": sel.weights.tolist(),
        "nnz": sel.nnz,
        "objective": sel.objective,
        "relative_error": sel.relative_error,
        "relative_error_topk": sel.relative_error_topk,
        "kkt_violation": sel.kkt_violation,
        "solve_ms": sel.solve_ms,
        "time_s": db.time_s.tolist(),
        "demonstration": demo.trajectory.tolist(),
        "reconstruction": sel.reconstruction.reshape(-1, 3).tolist(),
        "reconstruction_topk": sel.reconstruction_topk.reshape(-1, 3).tolist(),
        "quality": demo.quality,
    }


SUMMARY_KEYS = ("database", "lambda", "selected", "selected_labels", "weights", "nnz", "objective",
                "relative_error", "relative_error_topk", "kkt_violation", "solve_ms")


def summary(record: dict) -> dict:
    return {key: record[key] for key in SUMMARY_KEYS}


def select_demonstration(demo: Demonstration, db: MovementDatabase, selector: SparseSelector) -> Selection:
    if demo.n_samples != db.n_samples:
        raise DatabaseError(
            f"the demonstration has {demo.n_samples} samples, the database {db.n_samples}; "
            "ingest it again with --database pointing at this database"
        )
    return selector.fit(db.matrix, demo.trajectory.ravel()).selection_


def lambda_grid(db: MovementDatabase, demo: Demonstration, lam: float, n: int = 40) -> np.ndarray:
    """A log grid from 1e-3 of lambda_max (where every basis is zero) to lambda_max, holding lam."""
    c = db.matrix.T @ demo.trajectory.ravel()
    top = 2.0 * float(np.abs(c).max())
    grid = np.geomspace(top * 1e-4, top, n)
    return np.unique(np.concatenate([grid, [lam]] if lam > 0 else [grid]))[::-1]


def lambda_path_rows(selector: SparseSelector, db: MovementDatabase, demo: Demonstration,
                     lambdas: np.ndarray) -> list[dict]:
    """The selection at each lambda of a grid (largest first, each warm-started from the last)."""
    path = selector.lambda_path(db.matrix, demo.trajectory.ravel(), lambdas)
    return [{"lambda": s.lam, "nnz": s.nnz, "relative_error": s.relative_error,
             "relative_error_topk": s.relative_error_topk, "selected": [int(i) for i in s.selected]}
            for s in path]


def write_json(path: Path, record: dict) -> Path:
    text = json.dumps(record, indent=1, allow_nan=False)
    write_atomic(Path(path), lambda handle: handle.write(text.encode()))
    return Path(path)


def read_selection(path: Path) -> dict:
    try:
        record = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise PlaybackError(f"{path}: no such selection file; make one with 'pipeline select'") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PlaybackError(f"{path}: not a selection JSON ({exc})") from None
    missing = [k for k in ("database", "x_star", "selected", "weights", "demonstration") if k not in record]
    if missing:
        raise PlaybackError(f"{path}: field(s) {', '.join(missing)} missing; make it with 'pipeline select'")
    record["x_star"] = np.asarray(record["x_star"], dtype=float)
    return record
