"""Selection files: what the lasso chose for a demonstration, as plain JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NotRequired, TypedDict

import numpy as np

from dictionary import (
    SELECTION_SCHEMA,
    DatabaseError,
    MovementDatabase,
    Selection,
    SelectionFile,
    Selector,
    file_sha256,
)
from dictionary.files import readable_json, write_json  # noqa: F401 - re-exported
from ingest import Demonstration


class Warp(TypedDict):
    """A dynamic time warp: where in the demonstration's time each database sample lies."""

    method: str
    demonstration_time_s: list[float]


# One lambda of ``select --lambda-path`` (the functional form: "lambda" is a keyword)
LambdaPathRow = TypedDict(
    "LambdaPathRow",
    {
        "lambda": float,
        "nnz": int,
        "relative_error": float,
        "relative_error_topk": float,
        "selected": list[int],
    },
)

# SELECTION.json as ``select`` writes it (docs/selection.md says what each key means); the
# functional form, as "lambda" is a keyword
SelectionRecord = TypedDict(
    "SelectionRecord",
    {
        "schema_version": int,
        "database": str,
        "database_sha256": str,
        "demonstration_file": str | None,
        "lambda": float,
        "k": int,
        "topk": str,
        "x_star": list[float],
        "selected": list[int],
        "selected_labels": list[str],
        "weights": list[float],
        "nnz": int,
        "objective": float,
        "relative_error": float,
        "relative_error_topk": float,
        "kkt_violation": float,
        "solve_ms": float,
        "time_s": list[float],
        "demonstration": list[list[float]],
        "reconstruction": list[list[float]],
        "reconstruction_topk": list[list[float]],
        "quality": dict[str, Any],
        "lambda_requested": float | None,
        "exact": bool | None,
        "keeps_rest": bool,
        "warnings": list[str],
        "warp": Warp | None,
        "demonstration_warped": NotRequired[list[list[float]]],
        # select --lambda-path: the selection per lambda
        "lambda_path": NotRequired[list[LambdaPathRow]],
    },
)


def selection_record(
    sel: Selection, demo: Demonstration, db: MovementDatabase, db_path: Path, demo_path: Path | None
) -> SelectionRecord:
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
    SelectionRecord
        Plain JSON types: paths and hashes, lambda, x* (N), the kept bases, weights and errors, the
        demonstration and reconstructions (M, 3) in metres, the warp, and warnings with what to
        try.
    """
    labels = db.labels()
    record: SelectionRecord = {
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
        # set when --max-bases raised lambda to "lambda"
        "lambda_requested": sel.lambda_requested,
        # --topk best: the support is the proven optimum over every k-subset
        "exact": sel.exact,
        # the sticks modulate the kept bases over the rest of D x* (the paper)
        "keeps_rest": sel.keeps_rest,
        "warnings": sel.warnings + _better_rule(sel, demo, db),
        "warp": None,
    }
    if sel.warp is not None:  # where in the demonstration's time each database sample lies
        assert sel.target is not None
        dt = float(db.time_s[1] - db.time_s[0]) if len(db.time_s) > 1 else 0.0
        record["warp"] = {"method": "dp", "demonstration_time_s": (sel.warp * dt).tolist()}
        record["demonstration_warped"] = sel.target.reshape(-1, 3).tolist()
    return record


def _better_rule(sel: Selection, demo: Demonstration, db: MovementDatabase) -> list[str]:
    """Under the paper's rule, a poor fit measured against the default rule on the same database."""
    if sel.topk != "magnitude" or not sel.warnings:
        return []
    rule = Selector(lam=sel.lam, k=len(sel.selected), warp="none")
    y = demo.trajectory.ravel()
    # the same lambda, so the same x*: only the rule changes (a raised lambda is solved again, as
    # the paper's search reached it from another start)
    best = (
        rule.keep(db.matrix, y, sel.x_star, sel.lam)
        if sel.lambda_requested is None
        else rule.fit(db.matrix, y).selection_
    )
    error = best.relative_error_topk
    if error >= 0.9 * sel.relative_error_topk:  # no better by a margin a person would notice
        return []
    return [
        f"the default rule (--topk best) keeps {len(sel.selected)} bases of this database at error "
        f"{error:.0%} instead of {sel.relative_error_topk:.0%}"
    ]


SUMMARY_KEYS = (
    "database",
    "lambda",
    "lambda_requested",
    "topk",
    "selected",
    "selected_labels",
    "weights",
    "nnz",
    "objective",
    "relative_error",
    "relative_error_topk",
    "exact",
    "kkt_violation",
    "solve_ms",
    "warnings",
)


def summary(record: SelectionRecord) -> dict[str, object]:
    """What ``select`` prints of a selection (``SUMMARY_KEYS``), for ``--json``."""
    return {key: record.get(key) for key in SUMMARY_KEYS}


def select_demonstration(
    demo: Demonstration, db: MovementDatabase, selector: Selector
) -> Selection:
    """Select the kept bases of ``db`` for ``demo``.

    Parameters
    ----------
    demo : Demonstration
        M samples (x, y, z in metres, robot frame, from the hand's home), as ``ingest`` writes it.
    db : MovementDatabase
        Of the same M samples.
    selector : Selector (or SparseSelector)
        The rules: ``Selector()`` (the defaults) or ``Selector.paper()``.

    Returns
    -------
    Selection
    """
    if demo.n_samples != db.n_samples:
        raise DatabaseError(
            f"the demonstration has {demo.n_samples} samples, the database {db.n_samples}; ingest "
            "it again with --database pointing at this database"
        )
    return selector.fit(db.matrix, demo.trajectory.ravel()).selection_


def lambda_grid(db: MovementDatabase, demo: Demonstration, lam: float, n: int = 40) -> np.ndarray:
    """A log grid from 1e-3 of lambda_max (where every basis is zero) to lambda_max, holding lam."""
    c = db.matrix.T @ demo.trajectory.ravel()
    top = 2.0 * float(np.abs(c).max())
    grid = np.geomspace(top * 1e-4, top, n)
    return np.unique(np.concatenate([grid, [lam]] if lam > 0 else [grid]))[::-1]


def lambda_path_rows(
    selector: Selector, db: MovementDatabase, demo: Demonstration, lambdas: np.ndarray
) -> list[LambdaPathRow]:
    """The selection at each lambda of a grid (largest first, each warm-started from the last), on
    the demonstration's own timing: the grid is made from it, and a warp per lambda would move the
    target."""
    plain = selector.replaced(warp="none")
    path = plain.lambda_path(db.matrix, demo.trajectory.ravel(), lambdas)
    return [
        {
            "lambda": s.lam,
            "nnz": s.nnz,
            "relative_error": s.relative_error,
            "relative_error_topk": s.relative_error_topk,
            "selected": [int(i) for i in s.selected],
        }
        for s in path
    ]


def read_selection(path: Path) -> SelectionFile:
    """A selection file, checked: ``SelectionFile.load`` (kept here for scripts written against it).

    Parameters
    ----------
    path : Path
        A SELECTION.json.

    Returns
    -------
    SelectionFile
        Its typed fields; ``database`` found beside the file first, then from the working folder.
    """
    return SelectionFile.load(path)
