"""Studies: target-following trials with people or a model operator, recorded for analysis (Fig. 6 and 7).

One study folder holds one participant on one interface: ``study.json``
(the settings), ``target.json``, ``trials.csv`` and ``trials.parquet`` (one
row a trial, rewritten after every trial), and per session ``session-N.rrd``,
``session-N.mcap`` and, with a gamepad, ``sticks-N.csv``. A study that is
interrupted continues at its next trial when run again with the same
settings.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from dictionary import MovementDatabase, write_atomic
from pipeline._errors import BatchError
from pipeline._play import _scene_and_database, open_device
from pipeline._select import read_selection, write_json
from playback import (
    ControlLoop,
    DirectTrials,
    Mapping,
    OperatorParams,
    PlaybackError,
    PlaybackScene,
    PursuitOperator,
    Robot,
    SearchState,
    SessionSinks,
    SpiralOperator,
    SpiralTrials,
    StudyDisplay,
    TrialResult,
)

STUDY_SCHEMA = 1
TRIAL_COLUMNS = ("participant", "interface", "trial", "target", "operator", "session", "error_rms_m",
                 "error_rms_relative", "error_shape_m", "duration_s", "start_s", "end_s", "weights", "sticks",
                 "wall_time")
SECONDS_PER_TRIAL_CAP = 60.0  # a model study that has not ended by then has gone wrong: stop it


@dataclass(frozen=True)
class Target:
    """The path a study asks for: relative to the hand's home, robot frame, metres, on its time grid."""

    label: str
    path: np.ndarray
    time_s: np.ndarray

    def to_dict(self) -> dict:
        return {"label": self.label, "path": self.path.tolist(), "time_s": self.time_s.tolist()}


def resolve_target(spec: str, scene: PlaybackScene, db: MovementDatabase, mapping: Mapping) -> Target:
    """``basis:N``, ``modulated:SEED``, a demonstration MCAP, or a target file (JSON with path, time_s)."""
    if spec.startswith("basis:"):
        index = _integer(spec, "basis:N")
        if not 0 <= index < db.n_bases:
            raise PlaybackError(f"basis {index} is not in the database (0..{db.n_bases - 1})", field="--target")
        return Target(spec, db.trajectories[index], db.time_s)
    if spec.startswith("modulated:"):
        rng = np.random.default_rng(_integer(spec, "modulated:SEED"))
        axes = rng.uniform(-1.0, 1.0, size=4)  # somewhere the sticks can reach
        gains = mapping.gains(len(scene.weights))
        weights = scene.weights.copy()
        driven = min(4, len(weights))
        weights[:driven] = weights[:driven] + gains[:driven] * np.abs(weights[:driven]) * axes[:driven]
        return Target(spec, scene.rest + np.tensordot(weights, scene.bases, axes=1), scene.time_s)
    path = Path(spec)
    if path.suffix.lower() == ".mcap":
        from ingest import read_demonstration

        demo = read_demonstration(path)
        return Target(str(path), demo.trajectory, demo.time_s)
    return _target_file(path)


def _integer(spec: str, form: str) -> int:
    try:
        return int(spec.split(":", 1)[1])
    except ValueError:
        raise PlaybackError(f"{spec!r} is not of the form {form}", field="--target") from None


def _target_file(path: Path) -> Target:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        points = np.asarray(data["path"], dtype=float)
        times = np.asarray(data.get("time_s", np.linspace(0.0, 1.2, len(points))), dtype=float)
    except FileNotFoundError:
        raise PlaybackError("no such target file", path=path,
                            hint="use basis:N, modulated:SEED, a demonstration .mcap or a JSON target") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PlaybackError(f"not a target file ({exc})", path=path,
                            hint='a JSON object with "path": [[x, y, z], ...] (metres) and "time_s"') from None
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2 or times.shape != (len(points),):
        raise PlaybackError("path must be rows of three numbers, with one time each", path=path, field="path")
    if not (np.all(np.isfinite(points)) and np.all(np.diff(times) > 0)):
        raise PlaybackError("path must be finite and time_s increasing", path=path, field="path")
    return Target(str(path), points - points[0], times - times[0])


@dataclass(frozen=True)
class StudySettings:
    selection: str
    interface: str
    operator: str
    target: str
    trials: int = 30
    participant: str = "P01"
    speed_m_s: float = 0.1
    time_scale: float = 1.0
    mapping: dict | None = None

    def matches(self, other: dict) -> bool:
        keys = ("interface", "operator", "target", "participant", "selection")
        return all(other.get(k) == getattr(self, k) for k in keys)


@dataclass
class StudyReport:
    folder: str
    trials: list[dict]
    sessions: int
    resumed_at: int
    wall_s: float

    def summary(self) -> dict:
        errors = [r["error_rms_relative"] for r in self.trials]
        first, last = errors[:5], errors[-5:]
        return {"folder": self.folder, "trials": len(self.trials), "sessions": self.sessions,
                "resumed_at_trial": self.resumed_at, "wall_s": self.wall_s,
                "error_first5_mean": float(np.mean(first)) if first else None,
                "error_last5_mean": float(np.mean(last)) if last else None,
                "error_best": float(np.min(errors)) if errors else None,
                "trials_table": str(Path(self.folder) / "trials.parquet")}


def _operator_kind(operator: str) -> tuple[str, int]:
    """("model", seed), ("gamepad", 0) or ("script", 0)."""
    if operator == "model" or operator.startswith("model:"):
        try:
            return "model", int(operator.split(":", 1)[1]) if ":" in operator else 0
        except ValueError:
            raise PlaybackError(f"{operator!r}: the model operator's seed must be a whole number",
                                field="--operator") from None
    return ("gamepad", 0) if operator == "gamepad" else ("script", 0)


def _read_rows(out: Path) -> list[dict]:
    path = out / "trials.csv"
    if not path.is_file():
        return []
    rows = list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))
    numbers = ("error_rms_m", "error_rms_relative", "error_shape_m", "duration_s", "start_s", "end_s")
    for row in rows:
        row.update({k: float(row[k]) for k in numbers} | {"trial": int(row["trial"]), "session": int(row["session"])})
        row["weights"] = json.loads(row["weights"]) if row["weights"] else None
        row["sticks"] = json.loads(row["sticks"]) if row["sticks"] else []
    return rows


def write_trials(out: Path, rows: list[dict]) -> None:
    """trials.parquet and trials.csv: the same columns, order and types whatever the rows hold."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([("participant", pa.string()), ("interface", pa.string()), ("trial", pa.int64()),
                        ("target", pa.string()), ("operator", pa.string()), ("session", pa.int64()),
                        ("error_rms_m", pa.float64()), ("error_rms_relative", pa.float64()),
                        ("error_shape_m", pa.float64()), ("duration_s", pa.float64()), ("start_s", pa.float64()),
                        ("end_s", pa.float64()), ("weights", pa.list_(pa.float64())),
                        ("sticks", pa.list_(pa.float64())), ("wall_time", pa.string())])
    table = pa.Table.from_pylist([{k: r.get(k) for k in TRIAL_COLUMNS} for r in rows], schema=schema)
    write_atomic(out / "trials.parquet", lambda handle: pq.write_table(table, handle))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=TRIAL_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: json.dumps(r[k]) if isinstance(r.get(k), list) else ("" if r.get(k) is None else r[k])
                         for k in TRIAL_COLUMNS})
    write_atomic(out / "trials.csv", lambda handle: handle.write(text.getvalue().encode()))


def run_study(settings: StudySettings, out: Path, *, database: Path | None = None, rrd: bool = True,
              serve: bool = False, status=lambda line: None, params: OperatorParams | None = None) -> StudyReport:
    """Run (or continue) one participant's trials on one interface; returns every trial so far."""
    out = Path(out)
    started = time.perf_counter()
    scene, db = _scene_and_database(read_selection(Path(settings.selection)), database)
    mapping = Mapping(**settings.mapping) if settings.mapping else Mapping()
    target = resolve_target(settings.target, scene, db, mapping)
    rows = _resume(settings, out, target)
    session = max((r["session"] for r in rows), default=0) + 1
    resumed_at = len(rows) + 1
    report = StudyReport(str(out), rows, session, resumed_at, 0.0)
    if resumed_at > settings.trials:
        report.wall_s = time.perf_counter() - started
        return report
    display = StudyDisplay(target=target.path, target_time_s=target.time_s, interface=settings.interface,
                           n_trials=settings.trials, trial=resumed_at)
    if rows:
        display.last_error = rows[-1]["error_rms_relative"]
        display.best_error = min(r["error_rms_relative"] for r in rows)
    kind, seed = _operator_kind(settings.operator)
    state = _operator_state(out) if kind == "model" else None

    def on_trial(result: TrialResult) -> None:
        rows.append(_row(settings, result, session))
        write_trials(out, rows)
        status(display.status())

    interface: SpiralTrials | DirectTrials
    if settings.interface == "spiral":
        interface = SpiralTrials(scene, display, on_trial, mapping)
    elif settings.interface == "direct":
        interface = DirectTrials(display, on_trial, settings.speed_m_s, settings.time_scale, scene)
    else:
        raise PlaybackError(f"a study's interface is spiral or direct, not {settings.interface!r}",
                            field="--interface")
    device = _device(kind, seed, settings, display, out, session, state, params)
    sinks = SessionSinks(mcap=out / f"session-{session}.mcap", rrd=out / f"session-{session}.rrd" if rrd else None,
                         serve=serve)
    cap = SECONDS_PER_TRIAL_CAP * (settings.trials - resumed_at + 1) if kind == "model" else None
    with device:
        loop = ControlLoop(Robot.from_database(db), interface, device, sinks, duration_s=cap,
                           settings={"study": asdict(settings), "target": target.label})
        result = loop.run()
    report.sessions, report.wall_s = session, time.perf_counter() - started
    if result.interrupted:
        raise KeyboardInterrupt  # the finished trials are saved; the CLI exits 130
    return report


def _resume(settings: StudySettings, out: Path, target: Target) -> list[dict]:
    """The trials already done in ``out`` by the same study, or none; a different study there is refused."""
    stored = out / "study.json"
    if stored.is_file():
        try:
            before = json.loads(stored.read_text(encoding="utf-8"))["settings"]
        except (OSError, ValueError, KeyError, TypeError):
            raise BatchError(f"{stored}: not a study file; use a new --out folder") from None
        if not settings.matches(before):
            raise BatchError(f"{out} holds another study ({before.get('participant')}, {before.get('interface')}, "
                             f"{before.get('target')}); use a new --out folder")
        return _read_rows(out)
    write_json(stored, {"schema_version": STUDY_SCHEMA, "settings": asdict(settings),
                        "started": datetime.now(UTC).isoformat()})
    write_json(out / "target.json", target.to_dict())
    return []


def _operator_state(out: Path) -> SearchState | None:
    path = out / "operator.json"
    if not path.is_file():
        return None
    try:
        return SearchState(**json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError):
        return None


def _device(kind: str, seed: int, settings: StudySettings, display: StudyDisplay, out: Path, session: int,
            state: SearchState | None, params: OperatorParams | None):
    if kind == "model":
        if settings.interface == "spiral":
            return SpiralOperator(display, seed, params, state,
                                  on_state=lambda s: write_json(out / "operator.json", asdict(s)))
        return PursuitOperator(display, settings.speed_m_s, seed, params)
    record = out / f"sticks-{session}.csv" if kind == "gamepad" else None
    return open_device(settings.operator, record)


def _row(settings: StudySettings, result: TrialResult, session: int) -> dict:
    return {"participant": settings.participant, "interface": settings.interface, "trial": result.trial,
            "target": settings.target, "operator": settings.operator, "session": session, **result.errors,
            "duration_s": result.end_s - result.start_s, "start_s": result.start_s, "end_s": result.end_s,
            "weights": result.weights, "sticks": result.sticks,
            "wall_time": datetime.now(UTC).isoformat(timespec="seconds")}


def counterbalanced(participant: str) -> tuple[str, str]:
    """The interface order for a participant: alternating by the number in its id (P01 spiral first)."""
    digits = "".join(c for c in participant if c.isdigit())
    return ("spiral", "direct") if not digits or int(digits) % 2 == 1 else ("direct", "spiral")


def summarize(folders: list[Path]) -> dict:
    """Every study folder's trials together: per interface, the mean and sd per block of five trials."""
    rows = [r for folder in folders for r in _read_rows(Path(folder))]
    if not rows:
        raise BatchError(f"no trials.csv in {', '.join(map(str, folders))}")
    out: dict = {"participants": sorted({r["participant"] for r in rows}), "interfaces": {}}
    for interface in sorted({r["interface"] for r in rows}):
        mine = [r for r in rows if r["interface"] == interface]
        n = max(r["trial"] for r in mine)
        blocks = []
        for start in range(1, n + 1, 5):
            errors = [r["error_rms_relative"] for r in mine if start <= r["trial"] < start + 5]
            blocks.append({"trials": [start, min(start + 4, n)], "mean": float(np.mean(errors)),
                           "sd": float(np.std(errors)), "n": len(errors)})
        out["interfaces"][interface] = {"participants": len({r["participant"] for r in mine}), "blocks": blocks,
                                        "first5_mean": blocks[0]["mean"], "last5_mean": blocks[-1]["mean"]}
    if {"spiral", "direct"} <= set(out["interfaces"]):
        out["direct_over_spiral_last5"] = (out["interfaces"]["direct"]["last5_mean"]
                                           / max(out["interfaces"]["spiral"]["last5_mean"], 1e-12))
    return out
