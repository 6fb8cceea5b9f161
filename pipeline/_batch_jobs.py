"""A batch's jobs: the dataset (a folder or a manifest) read into one job per recording, each with
its options merged and checked (the paper's rules with ``--paper`` < the config < the manifest's
columns)."""

from __future__ import annotations

import csv
import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dictionary import PAPER_RULES, SELECT_OPTIONS, InputError, read_toml
from dictionary.files import read_text
from dictionary.options import Option, OptionSchema
from ingest import INGEST_OPTIONS, recording_suffixes
from ingest.ros2 import COMPRESSIONS
from pipeline._errors import BatchError

CONFIG_NAME = "pipeline.toml"
# Every option a batch takes: the ingest and select tables, and a stick script to play each
# selection with.
BATCH_OPTIONS = (
    INGEST_OPTIONS
    + SELECT_OPTIONS
    + OptionSchema(
        (
            Option(
                "sticks",
                str,
                None,
                "A stick script: play each selection on the robot, for export.",
                nullable=True,
            ),
            Option(
                "compression",
                str,
                "lz4",
                "MCAP chunk compression: lz4 (fast), zstd (smaller) or none.",
                choices=COMPRESSIONS,
            ),
        )
    )
)


@dataclass(frozen=True)
class Job:
    source: str  # absolute path of the recording
    path: str  # the recording's path relative to the dataset (or as the manifest wrote it)
    participant: str | None = None
    trial: str | None = None
    options: dict = field(default_factory=dict)

    @property
    def folder(self) -> str:
        """Where its artifacts go, relative to OUT: the path without its suffix.

        A manifest may name files outside its folder ("../other/x.csv"); their
        artifacts stay inside OUT all the same.
        """
        return utf8_name(str(Path(self.path).with_suffix("")).lstrip("/").replace("..", "__"))


def utf8_name(name: str) -> str:
    """A file name as UTF-8 text: bytes that are not UTF-8 written as \\xNN, so the tables (Parquet,
    CSV, JSON) can hold it and the folder named after it can be found from them again."""
    return os.fsencode(name).decode("utf-8", errors="backslashreplace")


# --- options ----------------------------------------------------------------------------------


def _key_line(text: str, key: str) -> int | None:
    """The line of a TOML file that sets ``key`` (for a message that sends the user straight to
    it)."""
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*{re.escape(key)}\s*=", line):
            return number
    return None


def _checked(values: dict, where: str, text: str | None = None) -> dict[str, Any]:
    """Options checked against the tables; a bad one named with the file, its line and the key."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        line = _key_line(text, key) if text is not None else None
        try:
            out |= BATCH_OPTIONS.check({key: value}, where=f"{where}:{line}" if line else where)
        except InputError as exc:
            raise BatchError(str(exc)) from None
    return out


def read_config(path: Path) -> dict[str, Any]:
    """Options from a TOML file whose keys are option names (e.g. axes = "-z,-x,y", lambda =
    0.001)."""
    # a regular file it could read: reading it again is safe
    values = read_toml(path, "config file", BatchError)
    return _checked(values, str(path), read_text(path, "config file", BatchError))


# --- discovery --------------------------------------------------------------------------------


def _manifest_rows(path: Path) -> list[tuple[str, dict]]:
    """(where, row) per recording of a CSV or TOML manifest."""
    if path.suffix.lower() == ".toml":
        table = read_toml(path, "manifest", BatchError)
        extra = set(table) - {"recording"}
        if extra or not isinstance(table.get("recording"), list):
            raise BatchError(
                f"{path}: a TOML manifest holds [[recording]] tables only (found {sorted(extra)})"
            )
        return [(f"{path}: recording {i + 1}", row) for i, row in enumerate(table["recording"])]
    text = read_text(path, "manifest", BatchError, encoding="utf-8-sig")
    reader = csv.DictReader(io.StringIO(text))
    try:
        if "path" not in (reader.fieldnames or []):
            raise BatchError(
                f"{path}: a manifest needs a 'path' column (header: {reader.fieldnames})"
            )
        return [
            (
                f"{path}:{n + 2}",
                {k: v for k, v in row.items() if k is not None and v not in ("", None)},
            )
            for n, row in enumerate(reader)
        ]
    except csv.Error as exc:  # a cell of 128 kB or more, a NUL byte
        raise BatchError(f"{path}:{reader.line_num}: not a manifest CSV ({exc})") from None


def _from_manifest(path: Path, defaults: dict) -> list[Job]:
    jobs = []
    for where, row in _manifest_rows(path):
        if "path" not in row:
            raise BatchError(f"{where}: no path")
        if (
            not isinstance(row["path"], str)
            or not Path(row["path"]).name
            or Path(row["path"]).name in (".", "..")
        ):
            raise BatchError(
                f"{where}: path {str(row['path'])[:80]!r} does not name a recording file"
            )
        options = dict(defaults)
        options.update(
            _resolve_sticks(
                _checked(
                    {k: v for k, v in row.items() if k not in ("path", "participant", "trial")},
                    where,
                ),
                path.parent,
            )
        )
        try:
            source = (path.parent / str(row["path"])).resolve()
        except (RuntimeError, OSError, ValueError) as exc:  # a symlink loop, a NUL byte
            raise BatchError(
                f"{where}: path {str(row['path'])[:80]!r} cannot be followed ({exc})"
            ) from None
        jobs.append(
            Job(
                source=str(source),
                path=str(row["path"]),
                participant=_text(row.get("participant")),
                trial=_text(row.get("trial")),
                options=options,
            )
        )
    return jobs


def _resolve_sticks(options: dict[str, Any], base: Path) -> dict[str, Any]:
    """A stick script named relative to the file that names it, checked now rather than per
    recording."""
    if "sticks" in options:
        sticks = (base / options["sticks"]).resolve()
        if not sticks.is_file():
            raise BatchError(
                f"{base}: sticks file {options['sticks']!r} not found (looked for {sticks})"
            )
        options["sticks"] = str(sticks)
    return options


def _text(value) -> str | None:
    return None if value is None else str(value)


def _from_folder(root: Path, defaults: dict, exclude: Path | None) -> list[Job]:
    """Every recording below ``root`` (by the readers' suffixes), except hidden ones, the output
    folder's, and the files the options name (a stick script kept beside the data is not a
    recording)."""
    suffixes = recording_suffixes()
    named = {str(Path(v).resolve()) for k, v in defaults.items() if k == "sticks"}
    jobs = []
    for file in sorted(root.rglob("*")):
        relative = file.relative_to(root)
        if (
            not file.is_file()
            or file.suffix.lower() not in suffixes
            or any(part.startswith(".") for part in relative.parts)
            or (exclude is not None and exclude in file.resolve().parents)
            or str(file.resolve()) in named
        ):
            continue
        participant = relative.parts[0] if len(relative.parts) > 1 else None
        jobs.append(
            Job(
                source=str(file.resolve()),
                path=relative.as_posix(),
                participant=participant,
                trial=file.stem,
                options=dict(defaults),
            )
        )
    return jobs


def discover(
    dataset: Path, config: Path | None = None, out: Path | None = None, *, paper: bool = False
) -> list[Job]:
    """The jobs of a dataset folder or manifest, each with its options merged and checked.

    Parameters
    ----------
    dataset : Path
        A folder of recordings (first level: the participant) or a .csv/.toml manifest.
    config : Path, optional
        Option defaults; default: pipeline.toml beside the data, if there is one.
    out : Path, optional
        The batch's output folder, skipped if it lies inside the dataset.
    paper : bool
        Start from the paper's rules (``dictionary.PAPER_RULES``); the config and the manifest's
        columns override them, in that order.

    Returns
    -------
    list of Job
        One per recording, in the dataset's order.
    """
    dataset = Path(dataset)
    if not dataset.exists():
        raise BatchError(f"{dataset}: no such dataset folder or manifest")
    home = dataset if dataset.is_dir() else dataset.parent
    if config is None and (home / CONFIG_NAME).is_file():
        config = home / CONFIG_NAME
    defaults = (
        _resolve_sticks(read_config(config), Path(config).parent) if config is not None else {}
    )
    defaults = (dict(PAPER_RULES) if paper else {}) | defaults
    if dataset.is_dir():
        jobs = _from_folder(dataset, defaults, out.resolve() if out is not None else None)
    elif dataset.suffix.lower() in (".csv", ".toml"):
        jobs = _from_manifest(dataset, defaults)
    else:
        raise BatchError(f"{dataset}: a dataset is a folder of recordings or a .csv/.toml manifest")
    if not jobs:
        raise BatchError(
            f"{dataset}: no recordings found (looked for {', '.join(sorted(recording_suffixes()))})"
        )
    folders = [j.folder for j in jobs]
    if len(set(folders)) != len(folders):
        twice = sorted({f for f in folders if folders.count(f) > 1})[0]
        raise BatchError(
            f"{dataset}: two recordings would share the output folder {twice!r}; rename one"
        )
    return jobs
