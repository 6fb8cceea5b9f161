"""Studies: target-following trials with people or a model operator, recorded for analysis (Fig. 6
and 7).

One study folder holds one participant on one interface: ``study.json``
(the settings), ``target.json``, ``trials.csv`` and ``trials.parquet`` (one
row a trial, rewritten after every trial), and per session ``session-N.rrd``,
``session-N.mcap`` and, with a gamepad, ``sticks-N.csv``. A study that is
interrupted continues at its next trial when run again with the same
settings; any other setting, or a changed selection file, is refused.

Every study stores what a perfect controller could do on its target, for
both interfaces (``playback._oracle``): ``oracle_error_rms_relative`` per
trial, and ``oracles`` and ``fair`` in ``study.json``. A comparison whose
direct oracle misses by more than 5 % is flagged as unfair.

A study never ends quietly short: a stick script that runs out, a quit, or
a model operator out of time ends with ``StudyIncomplete`` (the CLI exits
3), the trials not run listed in the table with ``status`` ``not_run``.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NotRequired, TypedDict, TypeVar

import numpy as np

from dictionary import MovementDatabase, write_atomic
from dictionary.files import read_text, remove_stale_temporaries
from pipeline._command_options import STUDY_OPTIONS
from pipeline._errors import BatchError
from pipeline._play import open_device, scene_and_database
from pipeline._select import read_selection, write_json
from pipeline._stats import StudySummary
from pipeline._times import as_utc, timestamp_type, utc_now
from playback import (
    FAIR_ORACLE,
    ControlLoop,
    Mapping,
    OperatorParams,
    OracleProblem,
    PlaybackError,
    PlaybackScene,
    PreviewOperator,
    PreviewState,
    PursuitOperator,
    Robot,
    ScriptedSticks,
    SearchState,
    SessionSinks,
    SpiralOperator,
    StudyDisplay,
    TrialErrors,
    TrialResult,
    cursor_time_scale,
    direct_speed_limit,
    direct_window,
    interface_class,
    study_interface,
    trial_kind,
)
from playback.interfaces.direct import WORKSPACE_M

logger = logging.getLogger(__name__)

STUDY_SCHEMA = 2
TRIAL_COLUMNS = (
    "participant",
    "interface",
    "trial",
    "target",
    "operator",
    "session",
    "error_rms_m",
    "error_rms_relative",
    "error_shape_m",
    "oracle_error_rms_relative",
    "duration_s",
    "start_s",
    "end_s",
    "weights",
    "sticks",
    "wall_time",
    "status",
    "reason",
    "practice",
)
FLOAT_COLUMNS = (
    "error_rms_m",
    "error_rms_relative",
    "error_shape_m",
    "oracle_error_rms_relative",
    "duration_s",
    "start_s",
    "end_s",
)
SECONDS_PER_TRIAL_CAP = 60.0  # a model study that has not ended by then has gone wrong: stop it
MODEL_OPERATORS = ("model", "model-blind")  # the preview-using operator, and the blind (1+1)-ES


class StudyIncomplete(Exception):
    """A study session ended with fewer trials than asked (the trials done are saved; the CLI exits
    3)."""

    exit_code = 3


@dataclass(frozen=True)
class Target:
    """The path a study asks for: relative to the hand's home, robot frame, metres, on its time
    grid."""

    label: str
    path: np.ndarray
    time_s: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "path": self.path.tolist(), "time_s": self.time_s.tolist()}


def resolve_target(
    spec: str, scene: PlaybackScene, db: MovementDatabase, mapping: Mapping
) -> Target:
    """``basis:N``, ``modulated:SEED``, a demonstration MCAP, or a target file (JSON with path,
    time_s)."""
    if spec.startswith("basis:"):
        index = _integer(spec, "basis:N")
        if not 0 <= index < db.n_bases:
            raise PlaybackError(
                f"basis {index} is not in the database (0..{db.n_bases - 1})", field="--target"
            )
        return Target(spec, db.trajectories[index], db.time_s)
    if spec.startswith("modulated:"):
        rng = np.random.default_rng(_integer(spec, "modulated:SEED"))
        axes = rng.uniform(-1.0, 1.0, size=4)  # somewhere the sticks can reach
        gains = mapping.gains(len(scene.weights))
        weights = scene.weights.copy()
        driven = min(4, len(weights))
        weights[:driven] = (
            weights[:driven] + gains[:driven] * np.abs(weights[:driven]) * axes[:driven]
        )
        return Target(spec, scene.rest + np.tensordot(weights, scene.bases, axes=1), scene.time_s)
    path = Path(spec)
    if path.suffix.lower() == ".mcap":
        from ingest import read_demonstration

        demo = read_demonstration(path)
        return Target(str(path), demo.trajectory, demo.time_s)
    return _target_file(path)


def _integer(spec: str, form: str) -> int:
    try:
        value = int(spec.split(":", 1)[1])
    except ValueError:
        raise PlaybackError(f"{spec!r} is not of the form {form}", field="--target") from None
    if value < 0:
        raise PlaybackError(f"{spec!r}: {form.split(':')[1]} must be 0 or more", field="--target")
    return value


# a drawn movement: a target spanning hours is a unit slip, and would run for hours
MAX_TARGET_S = 120.0


def _target_file(path: Path) -> Target:
    if not path.exists():
        raise PlaybackError(
            "no such target file",
            path=path,
            hint="use basis:N, modulated:SEED, a demonstration .mcap or a JSON target",
        )
    text = read_text(path, "target file", PlaybackError)  # not a pipe, not /dev/zero
    try:
        data = json.loads(text)
        points = np.asarray(data["path"], dtype=float)
        times = np.asarray(data.get("time_s", np.linspace(0.0, 1.2, len(points))), dtype=float)
    except (ValueError, KeyError, TypeError, RecursionError) as exc:
        raise PlaybackError(
            f"not a target file ({exc})",
            path=path,
            hint='a JSON object with "path": [[x, y, z], ...] (metres) and "time_s"',
        ) from None
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2 or times.shape != (len(points),):
        raise PlaybackError(
            "path must be rows of three numbers, with one time each", path=path, field="path"
        )
    if not (np.all(np.isfinite(points)) and np.all(np.diff(times) > 0)):
        raise PlaybackError("path must be finite and time_s increasing", path=path, field="path")
    if not np.all(np.isfinite(times)) or times[-1] - times[0] > MAX_TARGET_S:
        raise PlaybackError(
            f"time_s spans {times[-1] - times[0]:.3g} s; a target is a movement of at most "
            f"{MAX_TARGET_S:g} s",
            path=path,
            field="time_s",
            hint="give time_s in seconds",
        )
    if np.abs(points - points[0]).max() > WORKSPACE_M * 10:
        raise PlaybackError(
            f"path reaches {np.abs(points - points[0]).max():.3g} m from its start; a hand "
            "target is in metres, within reach",
            path=path,
            field="path",
        )
    return Target(str(path), points - points[0], times - times[0])


@dataclass(frozen=True)
class StudySettings:
    """What a study is: everything its trials depend on, stored in ``study.json`` and checked on
    resume.

    ``speed_m_s`` and ``time_scale`` of None are derived (the direct
    interface's speed from the robot's joint velocity limits, the cursor's
    stretch so the speed can follow the target); a number sets them.

    Attributes
    ----------
    selection, interface, operator, target, participant : str
    trials, practice : int
        Trials in all, and how many of the first are practice (recorded, flagged, counted in no
        statistic).
    speed_m_s, time_scale : float or None
    mapping : dict or None
        The stick mapping's values (``Mapping.to_dict()``), for the spiral interface.
    """

    selection: str
    interface: str
    operator: str
    target: str
    trials: int = STUDY_OPTIONS.default("trials")
    participant: str = STUDY_OPTIONS.default("participant")
    speed_m_s: float | None = None
    time_scale: float | None = None
    mapping: dict | None = None
    practice: int = 0

    @classmethod
    def from_dict(cls, values: object, path: Path) -> StudySettings:
        """The settings ``study.json`` stores, every field checked (a file from before ``practice``
        has none).

        Parameters
        ----------
        values : object
            The file's ``settings``.
        path : Path
            The file, for the messages.

        Returns
        -------
        StudySettings
        """
        if not isinstance(values, dict):
            raise BatchError("settings must be an object", path=path, field="settings")
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        missing = [
            name for name in ("selection", "interface", "operator", "target") if name not in values
        ]
        if unknown or missing:
            what = f"unknown {', '.join(unknown)}" if unknown else f"no {', '.join(missing)}"
            raise BatchError(f"settings: {what}", path=path, hint="use a new --out folder")
        for name, value in values.items():
            if not _fits(name, value):
                raise BatchError(f"{value!r} is not a {name}", path=path, field=f"settings.{name}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``study.json`` stores."""
        return asdict(self)

    def difference(self, other: StudySettings) -> str | None:
        """The first setting (other than ``trials``, which may grow) that differs from a stored
        study's."""
        for key, value in asdict(self).items():
            stored = getattr(other, key)
            if key != "trials" and stored != value:
                return f"{key} is {stored!r} there, {value!r} now"
        return None


def _fits(name: str, value: object) -> bool:
    """Whether a stored setting has its field's type (a whole number is a fine float)."""
    if name in ("trials", "practice"):
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0
    if name in ("speed_m_s", "time_scale"):
        return value is None or (isinstance(value, int | float) and not isinstance(value, bool))
    if name == "mapping":
        return value is None or isinstance(value, dict)
    return isinstance(value, str)


@dataclass(frozen=True)
class StudyConditions:
    """The interface settings a study resolved, and what a perfect controller could do on its
    target."""

    speed_m_s: float
    time_scale: float
    cursor_s: float
    window_s: float
    oracles: dict[str, float | None]  # None: the interface has no oracle

    @property
    def fair(self) -> bool:
        """A perfect controller can win with the direct interface (its oracle within
        FAIR_ORACLE)."""
        direct = self.oracles.get("direct")
        return direct is not None and direct <= FAIR_ORACLE

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"fair": self.fair, "fair_oracle": FAIR_ORACLE}


def study_conditions(
    settings: StudySettings,
    scene: PlaybackScene,
    db: MovementDatabase,
    mapping: Mapping,
    target: Target,
    robot: Robot,
) -> StudyConditions:
    """Resolve the direct interface's speed and window, and both interfaces' oracles on the
    target."""
    from playback import LOOP_HZ, REACTION_ALLOWANCE_S

    speed = settings.speed_m_s
    if speed is None:
        speed = direct_speed_limit(robot, db.trajectories[:, ::4])
    scale = settings.time_scale
    if scale is None:
        scale = cursor_time_scale(target.path, target.time_s, speed)
    cursor_s, window_s = direct_window(
        float(target.time_s[-1] - target.time_s[0]), scale, REACTION_ALLOWANCE_S
    )
    problem = OracleProblem(scene, target.path, mapping, speed, cursor_s, 1.0 / LOOP_HZ)
    oracles = {}
    for name in dict.fromkeys(("spiral", "direct", settings.interface)):  # fairness needs direct's
        oracle = getattr(interface_class(name), "oracle", None)
        oracles[name] = None if oracle is None else float(oracle(problem).error_rms_relative)
    return StudyConditions(speed, scale, cursor_s, window_s, oracles)


class StudyRunSummary(TypedDict):
    """One study run: its trials' errors, and the conditions they were scored under."""

    folder: str
    trials: int
    sessions: int
    resumed_at_trial: int
    wall_s: float
    failed_trials: int
    error_first5_mean: float | None
    error_last5_mean: float | None
    error_best: float | None
    trials_table: str
    oracle_error_rms_relative: NotRequired[float | None]
    oracles: NotRequired[dict[str, float | None]]
    fair: NotRequired[bool]
    speed_m_s: NotRequired[float]
    time_scale: NotRequired[float]
    window_s: NotRequired[float]


@dataclass
class StudyReport:
    folder: str
    trials: list[TrialRow]
    sessions: int
    resumed_at: int
    wall_s: float
    conditions: StudyConditions | None = None
    interface: str = ""

    def summary(self) -> StudyRunSummary:
        """What ``study run`` prints and returns: the trials' first and last five, and the
        conditions."""
        errors = [
            r["error_rms_relative"]
            for r in self.trials
            if r.get("status", "ok") == "ok" and not r.get("practice")
        ]
        first, last = errors[:5], errors[-5:]
        out: StudyRunSummary = {
            "folder": self.folder,
            "trials": len(self.trials),
            "sessions": self.sessions,
            "resumed_at_trial": self.resumed_at,
            "wall_s": self.wall_s,
            "failed_trials": sum(r.get("status") == "failed" for r in self.trials),
            "error_first5_mean": float(np.mean(first)) if first else None,
            "error_last5_mean": float(np.mean(last)) if last else None,
            "error_best": float(np.min(errors)) if errors else None,
            "trials_table": str(Path(self.folder) / "trials.parquet"),
        }
        if self.conditions is not None:
            c = self.conditions
            out["oracle_error_rms_relative"] = c.oracles.get(self.interface)
            out["oracles"] = c.oracles
            out["fair"] = c.fair
            out["speed_m_s"] = c.speed_m_s
            out["time_scale"] = c.time_scale
            out["window_s"] = c.window_s
        return out


def operator_kind(operator: str) -> tuple[str, int]:
    """("model", seed), ("model-blind", seed), ("gamepad", 0) or ("script", 0)."""
    name, _, seed = operator.partition(":")
    if name in MODEL_OPERATORS:
        if not (seed or "0").isdigit():
            raise PlaybackError(
                f"{operator!r}: the model operator's seed must be a whole number, 0 or more",
                field="--operator",
            )
        return name, int(seed or 0)
    return ("gamepad", 0) if operator == "gamepad" else ("script", 0)


def read_rows(out: Path) -> list[TrialRow]:
    """A study folder's trials.csv as rows (numbers parsed; a table from before the oracle reads as
    NaN)."""
    path = out / "trials.csv"
    if not path.is_file():
        return []
    try:
        return [
            _parsed(raw) for raw in csv.DictReader(io.StringIO(path.read_text(encoding="utf-8")))
        ]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, csv.Error) as exc:
        raise BatchError(
            f"{path}: not a study's trials table ({exc})",
            hint="restore it, or move the folder aside and run the study again",
        ) from None


def _parsed(raw: dict[str, str]) -> TrialRow:
    """One line of trials.csv, its numbers, lists and flags parsed."""
    number = {k: _number(raw.get(k)) for k in FLOAT_COLUMNS}
    return {
        "participant": raw["participant"],
        "interface": raw["interface"],
        "trial": int(raw["trial"]),
        "target": raw.get("target") or "",
        "operator": raw.get("operator") or "",
        "session": int(raw["session"]),
        "error_rms_m": number["error_rms_m"],
        "error_rms_relative": number["error_rms_relative"],
        "error_shape_m": number["error_shape_m"],
        "oracle_error_rms_relative": number["oracle_error_rms_relative"],
        "duration_s": number["duration_s"],
        "start_s": number["start_s"],
        "end_s": number["end_s"],
        "weights": json.loads(raw["weights"]) if raw["weights"] else None,
        "sticks": json.loads(raw["sticks"]) if raw["sticks"] else [],
        "wall_time": raw.get("wall_time") or "",
        "status": raw.get("status") or "ok",
        "reason": raw.get("reason") or "",
        "practice": raw.get("practice") in ("True", "true", "1"),
    }


def _number(text: str | None) -> float:
    return float(text) if text not in (None, "") else float("nan")


def write_trials(out: Path, rows: Sequence[TrialRow]) -> None:
    """trials.parquet and trials.csv: the same columns, order and types whatever the rows hold."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema(
        [
            ("participant", pa.string()),
            ("interface", pa.string()),
            ("trial", pa.int64()),
            ("target", pa.string()),
            ("operator", pa.string()),
            ("session", pa.int64()),
            ("error_rms_m", pa.float64()),
            ("error_rms_relative", pa.float64()),
            ("error_shape_m", pa.float64()),
            ("oracle_error_rms_relative", pa.float64()),
            ("duration_s", pa.float64()),
            ("start_s", pa.float64()),
            ("end_s", pa.float64()),
            ("weights", pa.list_(pa.float64())),
            ("sticks", pa.list_(pa.float64())),
            ("wall_time", timestamp_type()),
            ("status", pa.string()),
            ("reason", pa.string()),
            ("practice", pa.bool_()),
        ]
    )
    table = pa.Table.from_pylist(
        [
            {k: r.get(k) for k in TRIAL_COLUMNS}
            | {"wall_time": as_utc(r.get("wall_time")), "practice": bool(r.get("practice"))}
            for r in rows
        ],
        schema=schema,
    )
    write_atomic(out / "trials.parquet", lambda handle: pq.write_table(table, handle))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=TRIAL_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        values: dict[str, Any] = {k: r.get(k) for k in TRIAL_COLUMNS}
        writer.writerow(
            {
                k: json.dumps(v) if isinstance(v, list) else ("" if v is None else v)
                for k, v in values.items()
            }
        )
    write_atomic(out / "trials.csv", lambda handle: handle.write(text.getvalue().encode()))


def run_study(
    settings: StudySettings,
    out: Path,
    *,
    database: Path | None = None,
    rrd: bool = True,
    serve: bool = False,
    status=lambda line: None,
    params: OperatorParams | None = None,
) -> StudyReport:
    """Run (or continue) one participant's trials on one interface; returns every trial so far.

    Raises ``StudyIncomplete`` (after saving every trial, and listing those
    not run) when the session ends with fewer trials than asked.
    """
    out = Path(out)
    started = time.perf_counter()
    # what a killed run of this study left half-written, provably its own (a dead pid)
    if out.is_dir():
        remove_stale_temporaries(out)
    scene, db = scene_and_database(read_selection(Path(settings.selection)), database)
    robot = Robot.from_database(db)
    mapping = Mapping(**settings.mapping) if settings.mapping else Mapping()
    target = resolve_target(settings.target, scene, db, mapping)
    rows, conditions = _resume(
        settings,
        out,
        target,
        lambda: study_conditions(settings, scene, db, mapping, target, robot),
        inputs_fingerprint(settings, db),
    )
    session = max((r["session"] for r in rows), default=0) + 1
    resumed_at = len(rows) + 1
    report = StudyReport(str(out), rows, session, resumed_at, 0.0, conditions, settings.interface)
    if resumed_at > settings.trials:
        report.wall_s = time.perf_counter() - started
        return report
    display = StudyDisplay(
        target=target.path,
        target_time_s=target.time_s,
        interface=settings.interface,
        n_trials=settings.trials,
        trial=resumed_at,
    )
    scored = [r["error_rms_relative"] for r in rows if r["status"] == "ok"]
    if scored:
        display.last_error, display.best_error = scored[-1], min(scored)
    kind, seed = operator_kind(settings.operator)
    known = conditions.oracles.get(settings.interface)
    oracle = float("nan") if known is None else known  # an interface without an oracle

    def on_trial(result: TrialResult) -> None:
        rows.append(_row(settings, result, session, oracle))
        write_trials(out, rows)
        status(
            display.status()
            + (f" (trial {result.trial} failed: {result.reason})" if result.reason else "")
        )

    interface = study_interface(
        settings.interface,
        scene,
        display,
        on_trial,
        time_scale=conditions.time_scale,
        mapping=mapping,
        speed_m_s=conditions.speed_m_s,
    )
    state = out / "operator.json"
    # the state this session begins with: a session lost to a kill is redone from it
    if state.is_file():
        shutil.copyfile(state, out / f"operator-at-session-{session}.json")
    device = _device(kind, seed, settings, conditions, display, out, session, rows, params)
    sinks = SessionSinks(
        mcap=out / f"session-{session}.mcap",
        rrd=out / f"session-{session}.rrd" if rrd else None,
        serve=serve,
    )
    cap = (
        SECONDS_PER_TRIAL_CAP * (settings.trials - resumed_at + 1)
        if kind in MODEL_OPERATORS
        else None
    )
    with device:
        loop = ControlLoop(
            robot,
            interface,
            device,
            sinks,
            duration_s=cap,
            settings={
                "study": asdict(settings),
                "target": target.label,
                "conditions": conditions.to_dict(),
            },
        )
        result = loop.run()
    report.sessions, report.wall_s = session, time.perf_counter() - started
    if result.interrupted:
        raise KeyboardInterrupt  # the finished trials are saved; the CLI exits 130
    if len(rows) < settings.trials:
        _incomplete(settings, out, rows, session, kind, oracle)
    return report


def _incomplete(
    settings: StudySettings, out: Path, rows: list[TrialRow], session: int, kind: str, oracle: float
) -> None:
    """The session ended short: list the trials not run in the table, then say why."""
    done = len(rows)
    why = {"script": "the stick script ran out", "gamepad": "quit was pressed"}.get(
        kind, f"the model operator took more than {SECONDS_PER_TRIAL_CAP:g} s a trial"
    )
    missing = [
        TrialResult.failed(trial, float("nan"), why)
        for trial in range(done + 1, settings.trials + 1)
    ]
    shown = rows + [{**_row(settings, r, session, oracle), "status": "not_run"} for r in missing]
    write_trials(out, shown)
    raise StudyIncomplete(
        f"{out}: {why} after {done} of {settings.trials} trials; the trials not run are marked "
        "not_run in trials.csv; run the same command to continue"
        + (" with a longer script" if kind == "script" else "")
    )


def _resume(
    settings: StudySettings,
    out: Path,
    target: Target,
    resolve,
    inputs: dict[str, str | None] | None = None,
) -> tuple[list[TrialRow], StudyConditions]:
    """The trials already done in ``out`` by the same study (none for a new one), and its
    conditions.

    A study there with any other setting, or whose selection file, database, target or operator
    script changed since, is refused in one line naming the difference.
    """
    inputs = inputs or {}
    stored = out / "study.json"
    selection_sha256 = selection_fingerprint(Path(settings.selection))
    if stored.is_file():
        try:
            before = json.loads(stored.read_text(encoding="utf-8"))
            conditions = StudyConditions(**before["conditions"])
        except (OSError, ValueError, KeyError, TypeError):
            raise BatchError(
                f"{stored}: not a study file of this version", hint="use a new --out folder"
            ) from None
        settings_before = StudySettings.from_dict(before.get("settings"), stored)
        changed = settings.difference(settings_before)
        if changed:
            raise BatchError(
                f"{out} holds another study: {changed}",
                hint="run it with its own settings, or use a new --out folder",
            )
        if before.get("selection_sha256") not in (None, selection_sha256):
            raise BatchError(
                f"{out}: the selection {settings.selection} changed since this study began",
                hint="restore it, or use a new --out folder",
            )
        for name, sha in inputs.items():
            # a study from before inputs were stored
            stored_sha = (before.get("inputs") or {}).get(name, sha)
            if stored_sha != sha:
                raise BatchError(
                    f"{out}: the {name} changed since this study began",
                    hint="restore it, or use a new --out folder",
                )
        _check_target(out, target)
        return _recorded(out, [r for r in read_rows(out) if r["status"] != "not_run"]), conditions
    conditions = resolve()
    write_json(
        stored,
        {
            "schema_version": STUDY_SCHEMA,
            "settings": settings.to_dict(),
            "conditions": asdict(conditions),
            "fair": conditions.fair,
            "selection_sha256": selection_sha256,
            "inputs": inputs,
            "started": datetime.now(UTC).isoformat(),
        },
    )
    write_json(out / "target.json", target.to_dict())
    return [], conditions


def _recorded(out: Path, rows: list[TrialRow]) -> list[TrialRow]:
    """The trials whose session recording exists. A session killed outright (SIGKILL, a power cut)
    left its rows in trials.csv but never wrote its MCAP: its trials, and any after, are run again,
    from the operator state that session began with, so no trial's recording is lost."""
    lost = sorted(
        {r["session"] for r in rows if not (out / f"session-{r['session']}.mcap").is_file()}
    )
    if not lost:
        return rows
    first = lost[0]
    kept = [r for r in rows if r["session"] < first]
    logger.warning(
        "%s: session %d's recording is missing; its %d trial(s) are run again",
        out,
        first,
        len(rows) - len(kept),
    )
    began = out / f"operator-at-session-{first}.json"
    if began.is_file():
        os.replace(began, out / "operator.json")
    else:
        (out / "operator.json").unlink(missing_ok=True)
    write_trials(out, kept)
    return kept


def inputs_fingerprint(settings: StudySettings, db: MovementDatabase) -> dict[str, str | None]:
    """SHA-256s of what a study's trials depend on beyond its settings and selection: the database's
    bases and, for a scripted operator, its stick script."""
    import hashlib

    from dictionary import file_sha256

    script = Path(settings.operator)
    scripted = operator_kind(settings.operator)[0] == "script" and script.is_file()
    return {
        "database": hashlib.sha256(np.ascontiguousarray(db.trajectories).tobytes()).hexdigest(),
        "operator script": file_sha256(script) if scripted else None,
    }


def _check_target(out: Path, target: Target) -> None:
    """The target a resumed study asks for must be the one its first trials had (a target file
    edited, a demonstration replaced)."""
    stored = out / "target.json"
    try:
        before = np.asarray(
            json.loads(read_text(stored, "target file", BatchError))["path"], dtype=float
        )
    except (ValueError, KeyError, TypeError):
        raise BatchError(f"{stored}: not a study's target", hint="use a new --out folder") from None
    if before.shape != target.path.shape or not np.allclose(
        before, target.path, rtol=0, atol=1e-12
    ):
        raise BatchError(
            f"{out}: the target {target.label} changed since this study began",
            hint="restore it, or use a new --out folder",
        )


SELECTION_KEYS = (
    "x_star",
    "selected",
    "weights",
    "topk",
    "keeps_rest",
    "database_sha256",
    "demonstration",
    "warp",
)


def selection_fingerprint(path: Path) -> str:
    """A SHA-256 of what a study's trials depend on in a selection: the weights, the kept bases, the
    database and the demonstration (not the solver's timings, which differ each time the same
    selection is made)."""
    import hashlib

    # the JSON as written: the hash of a resumed study stays the same
    record = read_selection(path).record
    kept = {
        key: np.asarray(record[key]).tolist() if key == "x_star" else record.get(key)
        for key in SELECTION_KEYS
    }
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()


State = TypeVar("State", PreviewState, SearchState)


def _operator_state(out: Path, kind: type[State]) -> State | None:
    """A model operator's saved state (operator.json), to resume from; None if there is none."""
    path = out / "operator.json"
    if not path.is_file():
        return None
    try:
        return kind(**json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError):
        return None


def _device(
    kind: str,
    seed: int,
    settings: StudySettings,
    conditions: StudyConditions,
    display: StudyDisplay,
    out: Path,
    session: int,
    rows: list[TrialRow],
    params: OperatorParams | None,
):
    def save(state) -> None:
        write_json(out / "operator.json", asdict(state))

    if kind in MODEL_OPERATORS and trial_kind(settings.interface) == "track":
        return PursuitOperator(display, conditions.speed_m_s, seed, params)
    if kind == "model":
        preview = _operator_state(out, PreviewState)
        return PreviewOperator(display, seed, params, preview, on_state=save)
    if kind == "model-blind":
        search = _operator_state(out, SearchState)
        return SpiralOperator(display, seed, params, search, on_state=save)
    if kind == "script":  # a resumed script continues where the scored trials' sticks stopped
        return ScriptedSticks(Path(settings.operator), start_s=script_offset(rows))
    return open_device(settings.operator, out / f"sticks-{session}.csv")


def script_offset(rows: Sequence[TrialRow]) -> float:
    """Where in a stick script the next session starts: the end of each earlier session's last
    trial."""
    ends: dict[int, float] = {}
    for r in rows:
        ends[r["session"]] = max(
            ends.get(r["session"], 0.0), r["end_s"] if np.isfinite(r["end_s"]) else 0.0
        )
    return float(sum(ends.values()))


class TrialRow(TrialErrors):
    """One trial as trials.parquet holds it: who, which interface, how far off, when."""

    participant: str
    interface: str
    trial: int
    target: str
    operator: str
    session: int
    oracle_error_rms_relative: float
    duration_s: float
    start_s: float
    end_s: float
    weights: list[float] | None
    sticks: list[float]
    wall_time: str
    status: str
    reason: str
    practice: bool


def _row(settings: StudySettings, result: TrialResult, session: int, oracle: float) -> TrialRow:
    row: TrialRow = {
        "participant": settings.participant,
        "interface": settings.interface,
        "trial": result.trial,
        "target": settings.target,
        "operator": settings.operator,
        "session": session,
        "error_rms_m": result.errors["error_rms_m"],
        "error_rms_relative": result.errors["error_rms_relative"],
        "error_shape_m": result.errors["error_shape_m"],
        "oracle_error_rms_relative": oracle,
        "duration_s": result.end_s - result.start_s,
        "start_s": result.start_s,
        "end_s": result.end_s,
        "weights": result.weights,
        "sticks": result.sticks,
        "wall_time": utc_now(),
        "status": result.status,
        "reason": result.reason,
        "practice": result.trial <= settings.practice,
    }
    return row


def counterbalanced(participant: str) -> tuple[str, str]:
    """The interface order for a participant: alternating by the number in its id (P01 spiral
    first)."""
    digits = "".join(c for c in participant if c.isdigit())
    return ("spiral", "direct") if not digits or int(digits) % 2 == 1 else ("direct", "spiral")


def study_folders(paths: list[Path]) -> list[Path]:
    """Study folders under the paths given (a counterbalanced folder holds spiral/ and direct/);
    each once.

    The same folder given twice, by any path, is refused: it would count its participant twice.
    """
    found: list[Path] = []
    for path in map(Path, paths):
        inside = (
            [path]
            if (path / "study.json").is_file()
            else sorted(p.parent for p in path.glob("*/study.json"))
        )
        if not inside:
            raise BatchError(
                f"{path}: no study here (no study.json and trials.csv, nor in a folder below)",
                hint="give the --out folder of a study",
            )
        found += inside
    seen: dict[Path, Path] = {}
    for folder in found:
        real = folder.resolve()
        if real in seen:
            raise BatchError(
                f"{folder}: the same study as {seen[real]}; give each study folder once"
            )
        seen[real] = folder
    return found


def summarize(folders: list[Path]) -> StudySummary:
    """Study folders' trials, per interface and per person: see
    ``pipeline._stats.summarize_rows``."""
    from pipeline._stats import summarize_rows

    rows: list[TrialRow] = []
    owner: dict[tuple[str, str], Path] = {}
    for folder in study_folders(folders):
        mine = [r for r in read_rows(folder) if r["status"] != "not_run"]
        for key in {(r["participant"], r["interface"]) for r in mine}:
            if key in owner:
                raise BatchError(
                    f"{folder}: participant {key[0]} on the {key[1]} interface is in {owner[key]} "
                    "too; give each participant's study once"
                )
            owner[key] = folder
        rows += mine
    if not rows:
        raise BatchError(f"no trials in {', '.join(map(str, folders))}")
    return summarize_rows(rows)
