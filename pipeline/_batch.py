"""Whole datasets: every recording through ingest and select, resumable, in parallel or on a Dask cluster.

A batch is a list of jobs (one per recording, with its merged options). Each
job runs in a worker (this process, a local process pool, or a Dask worker)
and writes its artifacts, then its ``result.json`` last, each atomically,
under ``OUT/<the recording's path in the dataset, without suffix>/``. The
result carries a key: the SHA-256 of the recording's bytes, the options,
the database and the toolkit's version. A rerun reuses every result whose
key is unchanged and whose status is ok, and redoes the rest, so a batch
killed at any moment (even by SIGKILL) loses nothing it finished. The
tables ``results.parquet`` and ``results.csv`` are rebuilt from the results
at the end.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import os
import re
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from dictionary import (
    NO_FIT,
    PAPER_RULES,
    POOR_FIT,
    SELECT_OPTIONS,
    DatabaseError,
    InputError,
    SparseSelector,
    file_sha256,
    read_toml,
    write_atomic,
)
from dictionary.files import read_text
from dictionary.options import Option, OptionSchema
from ingest import (
    INGEST_OPTIONS,
    IngestError,
    IngestOptions,
    ingest_recording,
    read_recording,
    recording_suffixes,
    write_demonstration,
)
from ingest.ros2 import COMPRESSIONS
from pipeline._database import resolve_database, robot_frame
from pipeline._errors import BatchError
from pipeline._select import selection_record, write_json
from pipeline._times import as_text, as_utc, timestamp_type, utc_now
from playback import PlaybackError

logger = logging.getLogger(__name__)

RESULT_SCHEMA = 1
CONFIG_NAME = "pipeline.toml"
# Every option a batch takes: the ingest and select tables, and a stick script to play each selection with.
BATCH_OPTIONS = INGEST_OPTIONS + SELECT_OPTIONS + OptionSchema((
    Option("sticks", str, None, "A stick script: play each selection on the robot, for export.", nullable=True),
    Option("compression", str, "lz4", "MCAP chunk compression: lz4 (fast), zstd (smaller) or none.",
           choices=COMPRESSIONS),
))
INPUT_ERRORS = (IngestError, DatabaseError, PlaybackError)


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
        return _utf8(str(Path(self.path).with_suffix("")).lstrip("/").replace("..", "__"))


def _utf8(name: str) -> str:
    """A file name as UTF-8 text: bytes that are not UTF-8 written as \\xNN, so the tables (Parquet, CSV, JSON)
    can hold it and the folder named after it can be found from them again."""
    return os.fsencode(name).decode("utf-8", errors="backslashreplace")


# --- options ----------------------------------------------------------------------------------

def _key_line(text: str, key: str) -> int | None:
    """The line of a TOML file that sets ``key`` (for a message that sends the user straight to it)."""
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*{re.escape(key)}\s*=", line):
            return number
    return None


def _checked(values: dict, where: str, text: str | None = None) -> dict:
    """Options checked against the tables; a bad one named with the file, its line and the key."""
    out: dict = {}
    for key, value in values.items():
        line = _key_line(text, key) if text is not None else None
        try:
            out |= BATCH_OPTIONS.check({key: value}, where=f"{where}:{line}" if line else where)
        except InputError as exc:
            raise BatchError(str(exc)) from None
    return out


def read_config(path: Path) -> dict:
    """Options from a TOML file whose keys are option names (e.g. axes = "-z,-x,y", lambda = 0.001)."""
    values = read_toml(path, "config file", BatchError)  # a regular file it could read: reading it again is safe
    return _checked(values, str(path), read_text(path, "config file", BatchError))


# --- discovery --------------------------------------------------------------------------------

def _manifest_rows(path: Path) -> list[tuple[str, dict]]:
    """(where, row) per recording of a CSV or TOML manifest."""
    if path.suffix.lower() == ".toml":
        table = read_toml(path, "manifest", BatchError)
        extra = set(table) - {"recording"}
        if extra or not isinstance(table.get("recording"), list):
            raise BatchError(f"{path}: a TOML manifest holds [[recording]] tables only (found {sorted(extra)})")
        return [(f"{path}: recording {i + 1}", row) for i, row in enumerate(table["recording"])]
    text = read_text(path, "manifest", BatchError, encoding="utf-8-sig")
    reader = csv.DictReader(io.StringIO(text))
    try:
        if "path" not in (reader.fieldnames or []):
            raise BatchError(f"{path}: a manifest needs a 'path' column (header: {reader.fieldnames})")
        return [(f"{path}:{n + 2}", {k: v for k, v in row.items() if k is not None and v not in ("", None)})
                for n, row in enumerate(reader)]
    except csv.Error as exc:  # a cell of 128 kB or more, a NUL byte
        raise BatchError(f"{path}:{reader.line_num}: not a manifest CSV ({exc})") from None


def _from_manifest(path: Path, defaults: dict) -> list[Job]:
    jobs = []
    for where, row in _manifest_rows(path):
        if "path" not in row:
            raise BatchError(f"{where}: no path")
        if not isinstance(row["path"], str) or not Path(row["path"]).name or Path(row["path"]).name in (".", ".."):
            raise BatchError(f"{where}: path {str(row['path'])[:80]!r} does not name a recording file")
        options = dict(defaults)
        options.update(_resolve_sticks(_checked({k: v for k, v in row.items()
                                                 if k not in ("path", "participant", "trial")}, where), path.parent))
        try:
            source = (path.parent / str(row["path"])).resolve()
        except (RuntimeError, OSError, ValueError) as exc:  # a symlink loop, a NUL byte
            raise BatchError(f"{where}: path {str(row['path'])[:80]!r} cannot be followed ({exc})") from None
        jobs.append(Job(source=str(source), path=str(row["path"]), participant=_text(row.get("participant")),
                        trial=_text(row.get("trial")), options=options))
    return jobs


def _resolve_sticks(options: dict, base: Path) -> dict:
    """A stick script named relative to the file that names it, checked now rather than per recording."""
    if "sticks" in options:
        sticks = (base / options["sticks"]).resolve()
        if not sticks.is_file():
            raise BatchError(f"{base}: sticks file {options['sticks']!r} not found (looked for {sticks})")
        options["sticks"] = str(sticks)
    return options


def _text(value) -> str | None:
    return None if value is None else str(value)


def _from_folder(root: Path, defaults: dict, exclude: Path | None) -> list[Job]:
    """Every recording below ``root`` (by the readers' suffixes), except hidden ones, the output folder's,
    and the files the options name (a stick script kept beside the data is not a recording)."""
    suffixes = recording_suffixes()
    named = {str(Path(v).resolve()) for k, v in defaults.items() if k == "sticks"}
    jobs = []
    for file in sorted(root.rglob("*")):
        relative = file.relative_to(root)
        if (not file.is_file() or file.suffix.lower() not in suffixes
                or any(part.startswith(".") for part in relative.parts)
                or (exclude is not None and exclude in file.resolve().parents)
                or str(file.resolve()) in named):
            continue
        participant = relative.parts[0] if len(relative.parts) > 1 else None
        jobs.append(Job(source=str(file.resolve()), path=relative.as_posix(), participant=participant,
                        trial=file.stem, options=dict(defaults)))
    return jobs


def discover(dataset: Path, config: Path | None = None, out: Path | None = None, *, paper: bool = False
             ) -> list[Job]:
    """The jobs of a dataset folder or manifest, options merged: the paper's rules (``paper``) < config <
    manifest columns."""
    dataset = Path(dataset)
    if not dataset.exists():
        raise BatchError(f"{dataset}: no such dataset folder or manifest")
    home = dataset if dataset.is_dir() else dataset.parent
    if config is None and (home / CONFIG_NAME).is_file():
        config = home / CONFIG_NAME
    defaults = _resolve_sticks(read_config(config), Path(config).parent) if config is not None else {}
    defaults = (dict(PAPER_RULES) if paper else {}) | defaults
    if dataset.is_dir():
        jobs = _from_folder(dataset, defaults, out.resolve() if out is not None else None)
    elif dataset.suffix.lower() in (".csv", ".toml"):
        jobs = _from_manifest(dataset, defaults)
    else:
        raise BatchError(f"{dataset}: a dataset is a folder of recordings or a .csv/.toml manifest")
    if not jobs:
        raise BatchError(f"{dataset}: no recordings found (looked for {', '.join(sorted(recording_suffixes()))})")
    folders = [j.folder for j in jobs]
    if len(set(folders)) != len(folders):
        twice = sorted({f for f in folders if folders.count(f) > 1})[0]
        raise BatchError(f"{dataset}: two recordings would share the output folder {twice!r}; rename one")
    return jobs


# --- one recording ----------------------------------------------------------------------------

def _toolkit_version() -> str:
    from pipeline import __version__

    return __version__


def job_key(job: Job, database_sha256: str) -> str:
    """What a result depends on: the recording's bytes, its options, the database, the toolkit."""
    sticks = job.options.get("sticks")
    text = json.dumps({"file": file_sha256(job.source), "options": job.options, "database": database_sha256,
                       "sticks": file_sha256(sticks) if sticks else None,
                       "toolkit": _toolkit_version(), "schema": RESULT_SCHEMA}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


_WORKER: dict = {}


def _state(database: str):
    """The database and selector, loaded once per worker process."""
    if _WORKER.get("path") != database:
        db, path = resolve_database(Path(database))
        _WORKER.update(path=database, db=db, db_path=path, sha=file_sha256(path), selectors={})
    return _WORKER


def _ingest_options(options: dict, db) -> IngestOptions:
    values = INGEST_OPTIONS.fields(options, INGEST_OPTIONS.names)
    return IngestOptions(**values, n_samples=db.n_samples, duration_s=db.duration_s)


def _selector(state, options: dict) -> SparseSelector:
    params = SELECT_OPTIONS.fields(options, SELECT_OPTIONS.names)
    key = tuple(sorted(params.items()))
    if key not in state["selectors"]:
        state["selectors"][key] = SparseSelector(**params)
    return state["selectors"][key]


QUALITY_COLUMNS = ("frames", "rate_hz", "markers", "missing_fraction", "gaps_filled", "longest_gap_filled_s",
                   "duration_s", "recording_duration_s", "peak_speed_m_s", "extent_m")


def _ok_row(sel, demo, timings: dict) -> dict:
    q = demo.quality
    row = {key: q.get(key) for key in QUALITY_COLUMNS}
    alignment = q.get("alignment", {})
    row |= {"segment_start_s": q["segment_s"][0], "segment_stop_s": q["segment_s"][1],
            "alignment_shift_start_s": alignment.get("shift_start_s"),
            "alignment_shift_stop_s": alignment.get("shift_stop_s"),
            "nnz": sel.nnz, "selected": [int(i) for i in sel.selected], "weights": [float(w) for w in sel.weights],
            "relative_error": sel.relative_error, "relative_error_topk": sel.relative_error_topk,
            "objective": sel.objective, "kkt_violation": sel.kkt_violation, "solve_ms": sel.solve_ms,
            "lambda": sel.lam, "warnings": sel.warnings}
    return row | timings


def process(job: Job, database: str, out: str) -> dict:
    """Ingest and select one recording; write its artifacts and result. Never raises for bad input."""
    start = time.perf_counter()
    state = _state(database)
    folder = Path(out) / job.folder
    row = _job_row(job)
    try:
        if not Path(job.source).is_file():
            raise IngestError(job.source, "no such file" if not Path(job.source).exists() else "not a regular file",
                              hint="check the manifest's path")
        key = job_key(job, state["sha"])
        timings = {}
        t0 = time.perf_counter()
        options = _ingest_options(job.options, state["db"])
        recording = read_recording(job.source, units=options.units, format=options.format, topic=options.topic)
        t1 = time.perf_counter()
        demo = ingest_recording(recording, options, state["db"].trajectories)
        t2 = time.perf_counter()
        sel = _selector(state, job.options).fit(state["db"].matrix, demo.trajectory.ravel()).selection_
        t3 = time.perf_counter()
        compression = job.options.get("compression", "lz4")
        if "robot_frame" not in state:  # once per worker, as the database is
            state["robot_frame"] = robot_frame(state["db"])
        write_demonstration(folder / "demonstration.mcap", demo, compression=compression,
                            robot_frame=state["robot_frame"])
        record = selection_record(sel, demo, state["db"], state["db_path"], folder / "demonstration.mcap")
        write_json(folder / "selection.json", record)
        t4 = time.perf_counter()
        timings = {"read_s": t1 - t0, "clean_s": t2 - t1, "select_s": t3 - t2, "write_s": t4 - t3}
        row |= {"status": "ok", "error": None, "key": key} | _ok_row(sel, demo, timings)
        if job.options.get("sticks"):
            row |= _play(folder, job.options["sticks"], state["db_path"], compression)
    except INPUT_ERRORS as exc:
        row |= {"status": "error", "error": str(exc), "key": None}
    except Exception as exc:  # a bug: recorded, and the batch goes on
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row |= {"status": "error", "key": None,
                "error": f"internal error {type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"}
    row["total_s"] = time.perf_counter() - start
    row["processed_at"] = utc_now()
    logger.info("%s: %s in %.2f s%s", job.path, row["status"], row["total_s"],
             f" ({row['error']})" if row.get("error") else "")
    try:
        write_json(folder / "result.json", {"schema_version": RESULT_SCHEMA, "row": row,
                                            "outputs": _outputs(folder) if row["status"] == "ok" else {}})
    except OSError as exc:  # e.g. a folder named result.json: the row still reaches the tables
        row |= {"status": "error", "key": None, "error": f"cannot write {folder / 'result.json'} ({exc.strerror})"}
    return row


def _play(folder: Path, sticks: str, database: Path, compression: str) -> dict:
    from pipeline._play import play_selection

    start = time.perf_counter()
    report = play_selection(folder / "selection.json", Path(sticks), rrd=folder / "playback.rrd",
                            mcap=folder / "joints.mcap", database=database, compression=compression)
    return {"hand_error_p95_m": report.hand_error_p95_m,
            "max_joint_limit_violation_rad": report.max_joint_limit_violation_rad,
            "play_s": time.perf_counter() - start}


OUTPUTS = ("demonstration.mcap", "selection.json")  # what a result vouches for, by content


def _outputs(folder: Path) -> dict[str, str]:
    return {name: file_sha256(folder / name) for name in OUTPUTS if (folder / name).is_file()}


def _reusable(job: Job, out: Path, database_sha256: str) -> dict | None:
    """A finished result of this very job whose files are the ones it wrote (not, say, an ingest run into the
    folder since); None when it must be done again."""
    folder = out / job.folder
    try:
        stored = json.loads((folder / "result.json").read_text())
        row, outputs = stored["row"], stored.get("outputs")
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(row, dict) or row.get("status") != "ok" or not (folder / "selection.json").is_file():
        return None
    try:
        if row.get("key") != job_key(job, database_sha256):
            return None
        if outputs is not None and outputs != _outputs(folder):  # a result from before outputs were kept: as is
            logger.warning("%s: its files changed since the batch wrote them; done again", folder)
            return None
    except OSError:
        return None
    return row


# --- the batch --------------------------------------------------------------------------------

@dataclass
class BatchReport:
    rows: list[dict]
    reused: int
    wall_s: float
    workers: int
    scheduler: str | None
    n_bases: int = 0  # the database's, for plots of how often each basis is kept
    interrupted: bool = False  # Ctrl-C: the rows are those finished (or reused) by then

    def summary(self) -> dict:
        ok = [r for r in self.rows if r["status"] == "ok"]
        done = len(self.rows) - self.reused
        slowest = sorted((r for r in self.rows if r.get("total_s")), key=lambda r: -r["total_s"])[:5]
        return {
            "recordings": len(self.rows), "ok": len(ok), "errors": len(self.rows) - len(ok), "reused": self.reused,
            "processed": done, "wall_s": self.wall_s,
            "throughput_per_s": done / self.wall_s if self.wall_s > 0 and done else 0.0,
            "workers": self.workers, "scheduler": self.scheduler, "interrupted": self.interrupted,
            "slowest": [{"path": r["path"], "total_s": r["total_s"]} for r in slowest],
            "error_messages": [{"path": r["path"], "error": r["error"]} for r in self.rows if r["status"] != "ok"][:20],
            # selections whose kept bases reconstruct poorly (above 25 %) or worse than no movement (above 100 %)
            "poor_fits": sum(1 for r in ok if (r.get("relative_error_topk") or 0) > POOR_FIT),
            "worse_than_empty": sum(1 for r in ok if (r.get("relative_error_topk") or 0) > NO_FIT),
        }


def _worker_start() -> None:
    """A local worker: one thread, and Ctrl-C left to the parent, which stops the batch cleanly."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _one_thread()


def _one_thread() -> None:
    """Workers are the parallelism: a BLAS or cleaning thread pool in each would oversubscribe the cores."""
    from threadpoolctl import threadpool_limits

    from ingest import set_thread_limit

    threadpool_limits(1)
    set_thread_limit(1)


def _run_local(jobs: list[Job], database: str, out: str, workers: int, on_row) -> Iterable[dict]:
    if workers <= 1:
        for job in jobs:
            yield on_row(process(job, database, out))
        return
    # A worker the OS kills (the OOM killer, SIGKILL) breaks the whole pool, and every recording in it
    # fails, whichever killed it. Each is then run alone in a fresh worker, where a death is its own: one
    # that dies alone is retried once more, then marked.
    broken = yield from _pool(jobs, database, out, workers, on_row)
    for job in broken:
        for attempt in range(2):
            if not (yield from _pool([job], database, out, 1, on_row)):
                break
            if attempt == 1:
                yield on_row(_dead_worker_row(job))


def _pool(jobs: list[Job], database: str, out: str, workers: int, on_row):
    """Run jobs in a pool; yields their rows, and returns the jobs whose worker died under them."""
    broken: list[Job] = []
    # fork: workers inherit the imported toolkit instead of importing it again (a second each).
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork"), initializer=_worker_start) as pool:
        futures = {pool.submit(process, job, database, out): job for job in jobs}
        told: set = set()
        try:
            for future in as_completed(futures):
                told.add(future)
                try:
                    row = future.result()
                except BrokenProcessPool:
                    broken.append(futures[future])
                    continue
                yield on_row(row)
        except KeyboardInterrupt:
            # What has not started will not; what runs finishes its files, and its row is in the tables too,
            # so the tables hold every result written on disk.
            running = [f for f in futures if not f.cancel() and f not in told]
            for future in wait(running).done:
                if future.exception() is None:
                    yield on_row(future.result())
            raise
        except GeneratorExit:
            for future in futures:
                future.cancel()
            raise
    return broken


def _job_row(job: Job) -> dict:
    """The columns every row has, whatever became of the recording."""
    return {"path": _utf8(job.path), "participant": job.participant and _utf8(job.participant),
            "trial": job.trial and _utf8(job.trial),
            "source": _utf8(job.source), "folder": job.folder, "options": json.dumps(job.options, sort_keys=True)}


def _dead_worker_row(job: Job) -> dict:
    logger.warning("%s: its worker died twice; marked as an error", job.path)
    return _job_row(job) | {"status": "error", "key": None, "processed_at": utc_now(),
                            "error": "the worker processing it died twice (killed by the operating system: out of "
                                     "memory?)"}


def _run_dask(jobs: list[Job], database: str, out: str, scheduler: str, on_row) -> Iterable[dict]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise BatchError("--scheduler needs Dask distributed: pip install 'spiralkit[cluster]'") from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise BatchError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
    with client:
        client.run(_one_thread)
        futures = client.map(process, jobs, database=database, out=out, pure=False)
        for future in dask_completed(futures):
            yield on_row(future.result())


def run_batch(dataset: Path, out: Path, *, database: Path | None = None, workers: int = 1,
              scheduler: str | None = None, config: Path | None = None,
              on_row: Callable[[dict], None] = lambda row: None, jobs: list[Job] | None = None,
              paper: bool = False) -> BatchReport:
    """Process a dataset; returns every row (reused ones included) in the dataset's order.

    jobs : the dataset's jobs, when the caller has discovered them already.
    paper : the paper's rules where the config does not say otherwise, and its database by default.
    """
    out = Path(out)
    jobs = discover(Path(dataset), config, out, paper=paper) if jobs is None else jobs
    with _batch_lock(out):
        return _run_locked(out, jobs, database, workers, scheduler, on_row, paper)


ARTIFACTS = ("demonstration.mcap", "selection.json", "result.json", "joints.mcap", "playback.rrd", "results.parquet",
             "results.csv", "summary.png")
STALE = re.compile(r"^\.(" + "|".join(re.escape(a) for a in ARTIFACTS) + r")(\.[A-Za-z0-9_]+)?\.tmp$")


@contextmanager
def _batch_lock(out: Path):
    """One batch at a time in an output folder: a second one is refused, not left to race the first."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".batch.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BatchError(f"{out}: another batch is writing here now; wait for it, or use another --out") from None
        yield


def _run_locked(out: Path, jobs: list[Job], database, workers: int, scheduler, on_row, paper: bool = False
                ) -> BatchReport:
    # A batch killed mid-write leaves a hidden temporary file beside an artifact: those, and only those, go.
    for stale in out.rglob(".*.tmp"):
        if STALE.match(stale.name):
            stale.unlink(missing_ok=True)
    db, db_path = resolve_database(database, paper=paper)  # built once, before any worker
    db_path = db_path.resolve()
    db_sha = file_sha256(db_path)
    start = time.perf_counter()
    rows: dict[str, dict] = {}
    todo = []
    for job in jobs:
        row = _reusable(job, out, db_sha)
        if row is None:
            todo.append(job)
        else:
            rows[job.folder] = row
            on_row(row)
    reused = len(rows)

    def collect(row: dict) -> dict:
        rows[row["folder"]] = row
        on_row(row)
        return row

    runner = (_run_dask(todo, str(db_path), str(out), scheduler, collect) if scheduler
              else _run_local(todo, str(db_path), str(out), workers, collect))
    interrupted = False
    try:
        for _ in runner:
            pass
    except KeyboardInterrupt:  # the tables are still made, from every recording finished so far
        interrupted = True
    report = BatchReport(rows=[rows[j.folder] for j in jobs if j.folder in rows], reused=reused,
                         wall_s=time.perf_counter() - start, workers=workers, scheduler=scheduler,
                         n_bases=db.n_bases, interrupted=interrupted)
    write_tables(out, report.rows)
    return report


# --- tables -----------------------------------------------------------------------------------

def results_schema():
    """The results table's columns, order and types: the same whatever the rows hold (an error is always text)."""
    import pyarrow as pa

    text, number, whole = pa.string(), pa.float64(), pa.int64()
    return pa.schema([
        ("path", text), ("participant", text), ("trial", text), ("source", text), ("folder", text),
        ("options", text), ("status", text), ("error", text), ("key", text),
        ("frames", whole), ("rate_hz", number), ("markers", whole), ("missing_fraction", number),
        ("gaps_filled", whole), ("longest_gap_filled_s", number), ("duration_s", number),
        ("recording_duration_s", number), ("peak_speed_m_s", number), ("extent_m", number),
        ("segment_start_s", number), ("segment_stop_s", number), ("alignment_shift_start_s", number),
        ("alignment_shift_stop_s", number), ("nnz", whole), ("selected", pa.list_(whole)),
        ("weights", pa.list_(number)), ("relative_error", number), ("relative_error_topk", number),
        ("objective", number), ("kkt_violation", number), ("solve_ms", number), ("read_s", number),
        ("clean_s", number), ("select_s", number), ("write_s", number), ("total_s", number),
        ("hand_error_p95_m", number), ("max_joint_limit_violation_rad", number), ("play_s", number),
        ("lambda", number), ("warnings", pa.list_(text)), ("processed_at", timestamp_type()),
    ])


def write_tables(out: Path, rows: list[dict]) -> None:
    """results.parquet and results.csv (lists as JSON text in the CSV), each atomically, in one fixed schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = results_schema()
    columns = schema.names
    table = pa.Table.from_pylist([{k: row.get(k) for k in columns} | {"processed_at": as_utc(row.get("processed_at"))}
                                  for row in rows], schema=schema)
    write_atomic(out / "results.parquet", lambda handle: pq.write_table(table, handle))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: json.dumps(v) if isinstance(v, list) else ("" if v is None else v)
                         for k, v in ((k, row.get(k)) for k in columns)})
    write_atomic(out / "results.csv", lambda handle: handle.write(text.getvalue().encode()))


def read_results(out: Path) -> list[dict]:
    """The rows of a batch's results.parquet."""
    import pyarrow.parquet as pq

    path = Path(out) / "results.parquet"
    if not path.is_file():
        raise BatchError(f"{out}: no results.parquet; run 'pipeline batch DATASET --out {out}' first")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several unrelated types for a bad file
        raise BatchError(f"{path}: not a readable results table ({exc})") from None
    missing = [c for c in ("path", "folder", "status") if c not in table.column_names]
    if missing:
        raise BatchError(f"{path}: not a 'pipeline batch' results table (no column {', '.join(missing)})")
    return [{k: as_text(v) for k, v in row.items()} for row in table.to_pylist()]

