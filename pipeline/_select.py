"""Selection files: what the lasso chose for a demonstration, as plain JSON."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dictionary import DatabaseError, MovementDatabase, Selection, SparseSelector, file_sha256, write_atomic
from dictionary.files import read_text
from ingest import Demonstration
from playback import PlaybackError

SELECTION_SCHEMA = 1


def selection_record(sel: Selection, demo: Demonstration, db: MovementDatabase, db_path: Path,
                     demo_path: Path | None) -> dict:
    """Everything SELECTION.json holds, in plain JSON types (docs/selection.md lists the keys).

    Parameters
    ----------
    sel : Selection
        What ``select_demonstration`` returned.
    demo : Demonstration
        The demonstration it was made from.
    db : MovementDatabase
    db_path : Path
        The database's file (recorded with its SHA-256, so play can check it).
    demo_path : Path, optional
        The demonstration's file.

    Returns
    -------
    dict
        Paths and hashes, lambda, x* (N), the kept bases, weights and errors, the demonstration and
        reconstructions (M, 3) in metres, the warp, and warnings with what to try.
    """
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
        "quality": demo.quality.to_dict(),
        "lambda_requested": sel.lambda_requested,  # set when --max-bases raised lambda to "lambda"
        "exact": sel.exact,  # --topk best: the support is the proven optimum over every k-subset
        "keeps_rest": sel.keeps_rest,  # the sticks modulate the kept bases over the rest of D x* (the paper)
        "warnings": sel.warnings + _better_rule(sel, demo, db),
    } | _warp_fields(sel, db)


def _better_rule(sel: Selection, demo: Demonstration, db: MovementDatabase) -> list[str]:
    """Under the paper's rule, a poor fit measured against the default rule on the same database."""
    if sel.topk != "magnitude" or not sel.warnings:
        return []
    best = SparseSelector(lam=sel.lam, k=len(sel.selected), warp="none").fit(db.matrix, demo.trajectory.ravel())
    error = best.selection_.relative_error_topk
    if error >= 0.9 * sel.relative_error_topk:  # no better by a margin a person would notice
        return []
    return [f"the default rule (--topk best) keeps {len(sel.selected)} bases of this database at error "
            f"{error:.0%} instead of {sel.relative_error_topk:.0%}"]


def _warp_fields(sel: Selection, db: MovementDatabase) -> dict:
    """With a time warp: where in the demonstration's time each database sample lies, and the warped path."""
    if sel.warp is None:
        return {"warp": None}
    dt = float(db.time_s[1] - db.time_s[0]) if len(db.time_s) > 1 else 0.0
    assert sel.target is not None
    return {"warp": {"method": "dp", "demonstration_time_s": (sel.warp * dt).tolist()},
            "demonstration_warped": sel.target.reshape(-1, 3).tolist()}


SUMMARY_KEYS = ("database", "lambda", "lambda_requested", "topk", "selected", "selected_labels", "weights", "nnz",
                "objective", "relative_error", "relative_error_topk", "exact", "kkt_violation", "solve_ms", "warnings")


def summary(record: dict) -> dict:
    return {key: record.get(key) for key in SUMMARY_KEYS}


def select_demonstration(demo: Demonstration, db: MovementDatabase, selector: SparseSelector) -> Selection:
    """Select the kept bases of ``db`` for ``demo``.

    Parameters
    ----------
    demo : Demonstration
        M samples (x, y, z in metres, robot frame, from the hand's home), as ``ingest`` writes it.
    db : MovementDatabase
        Of the same M samples.
    selector : SparseSelector
        The rules: ``SparseSelector()`` (the defaults) or ``SparseSelector.paper()``.

    Returns
    -------
    Selection
    """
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
    """The selection at each lambda of a grid (largest first, each warm-started from the last), on the
    demonstration's own timing: the grid is made from it, and a warp per lambda would move the target."""
    from sklearn.base import clone

    plain = clone(selector).set_params(warp="none")
    path = plain.lambda_path(db.matrix, demo.trajectory.ravel(), lambdas)
    return [{"lambda": s.lam, "nnz": s.nnz, "relative_error": s.relative_error,
             "relative_error_topk": s.relative_error_topk, "selected": [int(i) for i in s.selected]}
            for s in path]


def write_json(path: Path, record: dict) -> Path:
    """A selection (or any record) as JSON, atomically; a relative ``database`` is written relative to the
    file's own folder, so a folder moved whole still finds it."""
    database = record.get("database")
    if isinstance(database, str) and not Path(database).is_absolute() and Path(database).exists():
        record = record | {"database": os.path.relpath(Path(database).resolve(), Path(path).resolve().parent)}
    text = readable_json(record) + "\n"
    write_atomic(Path(path), lambda handle: handle.write(text.encode()))
    return Path(path)


def readable_json(value, depth: int = 0) -> str:
    """JSON with a line per key of the first two levels and each value on one line: readable, and written
    by json's C encoder (``indent`` makes json fall back to Python: ten times slower on a selection)."""
    if isinstance(value, dict) and value and depth < 2:
        pad = " " * (depth + 1)
        items = ",\n".join(f"{pad}{json.dumps(str(k))}: {readable_json(v, depth + 1)}" for k, v in value.items())
        return "{\n" + items + "\n" + " " * depth + "}"
    return json.dumps(value, allow_nan=False)


MAX_WEIGHT = 1e6  # beyond this a weight is an edit gone wrong, not a movement


def _array(record: dict, key: str, path: Path, ndim: int, *, length: int | None = None) -> np.ndarray:
    try:
        value = np.asarray(record[key], dtype=float)
    except (TypeError, ValueError):
        raise PlaybackError(f"{key} must be numbers", path=path, field=key) from None
    if value.ndim != ndim or (ndim == 2 and value.shape[1] != 3) or (length is not None and len(value) != length):
        want = f"{length} numbers" if ndim == 1 else "rows of three numbers"
        raise PlaybackError(f"{key} must be {want}, got shape {value.shape}", path=path, field=key)
    if not np.all(np.isfinite(value)) or np.abs(value).max(initial=0.0) > MAX_WEIGHT:
        raise PlaybackError(f"{key} holds NaN, infinite or huge values", path=path, field=key,
                            hint="select again; SELECTION.json is written by 'pipeline select'")
    return value


@dataclass(frozen=True)
class SelectionFile:
    """SELECTION.json, checked: what the lasso chose for a demonstration, and everything else it records.

    Attributes
    ----------
    path : Path
    record : dict
        The file's content (plain JSON types), every key checked.
    x_star : ndarray of shape (n_bases,)
    selected : tuple of int
        Indices into the database, each within it, none twice.
    weights : ndarray of shape (k,)
    demonstration : ndarray of shape (n_samples, 3)
    """

    path: Path
    record: dict
    x_star: np.ndarray
    selected: tuple[int, ...]
    weights: np.ndarray
    demonstration: np.ndarray

    REQUIRED = ("schema_version", "database", "x_star", "selected", "weights", "demonstration")

    @classmethod
    def load(cls, path: str | Path) -> SelectionFile:
        """Read and check a selection file; PlaybackError names the file and the field that is wrong."""
        path = Path(path)
        if not path.exists():
            raise PlaybackError("no such selection file", path=path, hint="make one with 'pipeline select'")
        try:
            record = json.loads(read_text(path, "selection file", PlaybackError))
        except (json.JSONDecodeError, RecursionError) as exc:
            raise PlaybackError(f"not a selection JSON ({exc})", path=path) from None
        return cls.from_record(record, path)

    @classmethod
    def from_record(cls, record: object, path: Path) -> SelectionFile:
        if not isinstance(record, dict):
            raise PlaybackError("a selection file holds one JSON object", path=path)
        missing = [k for k in cls.REQUIRED if k not in record]
        if missing:
            raise PlaybackError(f"field(s) {', '.join(missing)} missing", path=path,
                                hint="make it with 'pipeline select'")
        if record["schema_version"] != SELECTION_SCHEMA:
            raise PlaybackError(f"schema_version {record['schema_version']!r} is not supported "
                                f"(expected {SELECTION_SCHEMA})", path=path, field="schema_version")
        if not isinstance(record["database"], str):
            raise PlaybackError("database must be a path", path=path, field="database")
        x_star = _array(record, "x_star", path, 1)
        selected = record["selected"]
        if (not isinstance(selected, list) or not selected
                or not all(isinstance(i, int) and not isinstance(i, bool) for i in selected)):
            raise PlaybackError("selected must list basis indices (whole numbers)", path=path, field="selected")
        bad = [i for i in selected if not 0 <= i < len(x_star)]
        if bad or len(set(selected)) != len(selected):
            raise PlaybackError(f"selected indices must be distinct and in 0..{len(x_star) - 1}, got {selected}",
                                path=path, field="selected")
        weights = _array(record, "weights", path, 1, length=len(selected))
        demonstration = _array(record, "demonstration", path, 2)
        if "time_s" in record:
            _array(record, "time_s", path, 1, length=len(demonstration))
        if not isinstance(record.get("keeps_rest", False), bool):
            raise PlaybackError("keeps_rest must be true or false", path=path, field="keeps_rest")
        _check_warp(record, path, len(demonstration))
        return cls(path=path, record=record, x_star=x_star, selected=tuple(selected), weights=weights,
                   demonstration=demonstration)

    def save(self, path: str | Path | None = None) -> Path:
        return write_json(Path(path) if path is not None else self.path, self.record)


def _check_warp(record: dict, path: Path, n: int) -> None:
    warp = record.get("warp")
    if warp is None:
        return
    if not isinstance(warp, dict) or "demonstration_time_s" not in warp:
        raise PlaybackError("warp must be null or an object with demonstration_time_s", path=path, field="warp")
    times = _array(warp, "demonstration_time_s", path, 1, length=n)
    if np.any(np.diff(times) <= 0) or times[0] < 0:
        raise PlaybackError("warp.demonstration_time_s must increase from 0", path=path,
                            field="warp.demonstration_time_s", hint="select again with --warp dp")


def keeps_rest(record: dict) -> bool:
    """Whether a selection's interface modulates its kept bases over the rest of D x* (the paper's rule), or
    is the k bases alone at their refit weights; files written before ``keeps_rest`` say it by ``topk``."""
    return bool(record.get("keeps_rest", record.get("topk", "magnitude") == "magnitude"))


def read_selection(path: Path) -> dict:
    """A selection file's record, checked (see SelectionFile).

    Parameters
    ----------
    path : Path
        A SELECTION.json.

    Returns
    -------
    dict
        Its keys, ``x_star`` as an array of shape (N,); a relative ``database`` is found beside the file
        first (where it is written from), then from the working folder (older files).
    """
    selection = SelectionFile.load(path)
    record = selection.record | {"x_star": selection.x_star}
    stored = Path(record["database"])
    beside = Path(path).parent / stored
    if not stored.is_absolute() and beside.exists():
        record["database"] = str(beside)
    return record
