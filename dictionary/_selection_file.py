"""SELECTION.json, typed: what a selection records, every field checked on the way in.

The selection room owns its file: ``SelectionFile.load`` reads and checks
it (one line naming the file and the field for anything wrong), its
attributes are the typed values the other stages use, and ``save`` writes
it atomically. What is not typed here is kept, as read, in ``record``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dictionary._errors import DatabaseError
from dictionary.files import read_text, write_json

SELECTION_SCHEMA = 1

MAX_WEIGHT = 1e6  # beyond this a weight is an edit gone wrong, not a movement


def _array(
    record: dict, key: str, path: Path, ndim: int, *, length: int | None = None
) -> np.ndarray:
    try:
        value = np.asarray(record[key], dtype=float)
    except (TypeError, ValueError):
        raise DatabaseError(f"{key} must be numbers", path=path, field=key) from None
    if (
        value.ndim != ndim
        or (ndim == 2 and value.shape[1] != 3)
        or (length is not None and len(value) != length)
    ):
        want = f"{length} numbers" if ndim == 1 else "rows of three numbers"
        raise DatabaseError(f"{key} must be {want}, got shape {value.shape}", path=path, field=key)
    if not np.all(np.isfinite(value)) or np.abs(value).max(initial=0.0) > MAX_WEIGHT:
        raise DatabaseError(
            f"{key} holds NaN, infinite or huge values",
            path=path,
            field=key,
            hint="select again; SELECTION.json is written by 'pipeline select'",
        )
    return value


@dataclass(frozen=True)
class SelectionFile:
    """SELECTION.json, checked: what the lasso chose for a demonstration, and everything else it
    records.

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
    warp_time_s: np.ndarray | None = None

    @property
    def database(self) -> Path:
        """The database it was made with: a relative path is found beside the file first (where it
        is written from), then from the working folder (older files)."""
        stored = Path(self.record["database"])
        beside = self.path.parent / stored
        return beside if not stored.is_absolute() and beside.exists() else stored

    @property
    def database_sha256(self) -> str | None:
        return self.record.get("database_sha256")

    @property
    def topk(self) -> str:
        return str(self.record.get("topk", "magnitude"))

    @property
    def keeps_rest(self) -> bool:
        """Whether the interface modulates the kept bases over the rest of D x* (the paper's rule),
        or is the k bases alone at their refit weights; files written before ``keeps_rest`` say it
        by ``topk``."""
        return bool(self.record.get("keeps_rest", self.topk == "magnitude"))

    @property
    def warnings(self) -> list[str]:
        return list(self.record.get("warnings") or [])

    REQUIRED = ("schema_version", "database", "x_star", "selected", "weights", "demonstration")

    @classmethod
    def load(cls, path: str | Path) -> SelectionFile:
        """Read and check a selection file; DatabaseError names the file and the field that is
        wrong."""
        path = Path(path)
        if not path.exists():
            raise DatabaseError(
                "no such selection file", path=path, hint="make one with 'pipeline select'"
            )
        try:
            record = json.loads(read_text(path, "selection file", DatabaseError))
        except (json.JSONDecodeError, RecursionError) as exc:
            raise DatabaseError(f"not a selection JSON ({exc})", path=path) from None
        return cls.from_record(record, path)

    @classmethod
    def from_record(cls, record: object, path: Path) -> SelectionFile:
        """Check a selection's parsed JSON (see ``load``).

        Parameters
        ----------
        record : object
            What the file held.
        path : Path
            Where it came from, for the messages.

        Returns
        -------
        SelectionFile
        """
        if not isinstance(record, dict):
            raise DatabaseError("a selection file holds one JSON object", path=path)
        missing = [k for k in cls.REQUIRED if k not in record]
        if missing:
            raise DatabaseError(
                f"field(s) {', '.join(missing)} missing",
                path=path,
                hint="make it with 'pipeline select'",
            )
        if record["schema_version"] != SELECTION_SCHEMA:
            raise DatabaseError(
                f"schema_version {record['schema_version']!r} is not supported "
                f"(expected {SELECTION_SCHEMA})",
                path=path,
                field="schema_version",
            )
        if not isinstance(record["database"], str):
            raise DatabaseError("database must be a path", path=path, field="database")
        x_star = _array(record, "x_star", path, 1)
        selected = record["selected"]
        if (
            not isinstance(selected, list)
            or not selected
            or not all(isinstance(i, int) and not isinstance(i, bool) for i in selected)
        ):
            raise DatabaseError(
                "selected must list basis indices (whole numbers)", path=path, field="selected"
            )
        bad = [i for i in selected if not 0 <= i < len(x_star)]
        if bad or len(set(selected)) != len(selected):
            raise DatabaseError(
                f"selected indices must be distinct and in 0..{len(x_star) - 1}, got {selected}",
                path=path,
                field="selected",
            )
        weights = _array(record, "weights", path, 1, length=len(selected))
        demonstration = _array(record, "demonstration", path, 2)
        if "time_s" in record:
            _array(record, "time_s", path, 1, length=len(demonstration))
        if not isinstance(record.get("keeps_rest", False), bool):
            raise DatabaseError("keeps_rest must be true or false", path=path, field="keeps_rest")
        if not isinstance(record.get("topk", "magnitude"), str):
            raise DatabaseError("topk must be a rule's name", path=path, field="topk")
        warnings = record.get("warnings", [])
        if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
            raise DatabaseError("warnings must be a list of text", path=path, field="warnings")
        warp = _check_warp(record, path, len(demonstration))
        return cls(
            path=path,
            record=record,
            x_star=x_star,
            selected=tuple(selected),
            weights=weights,
            demonstration=demonstration,
            warp_time_s=warp,
        )

    def save(self, path: str | Path | None = None) -> Path:
        """Write it (atomically) to ``path``, or back where it was read.

        Parameters
        ----------
        path : str or Path, optional

        Returns
        -------
        Path
        """
        return write_json(Path(path) if path is not None else self.path, self.record)


def _check_warp(record: dict, path: Path, n: int) -> np.ndarray | None:
    warp = record.get("warp")
    if warp is None:
        return None
    if not isinstance(warp, dict) or "demonstration_time_s" not in warp:
        raise DatabaseError(
            "warp must be null or an object with demonstration_time_s", path=path, field="warp"
        )
    times = _array(warp, "demonstration_time_s", path, 1, length=n)
    if np.any(np.diff(times) <= 0) or times[0] < 0:
        raise DatabaseError(
            "warp.demonstration_time_s must increase from 0",
            path=path,
            field="warp.demonstration_time_s",
            hint="select again with `warp` dp",
        )
    return times
