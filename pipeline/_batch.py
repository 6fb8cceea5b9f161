"""Whole datasets: every recording through ingest and select, resumable, in parallel or on a Dask
cluster.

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

The jobs come from ``pipeline._batch_jobs`` (discovery, manifests, options)
and the tables are written by ``pipeline._batch_tables``; this module runs
one recording, the pool or the Dask cluster, and the lock on OUT.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TypedDict

from dictionary import (
    NO_FIT,
    POOR_FIT,
    SELECT_OPTIONS,
    DatabaseError,
    Selector,
    file_sha256,
    search_numpy_s,
    walk_numpy_s,
)
from ingest import (
    INGEST_OPTIONS,
    IngestError,
    IngestOptions,
    ingest_recording,
    plan_kernels,
    read_recording,
    write_demonstration,
)
from pipeline._batch_jobs import Job, discover, utf8_name
from pipeline._batch_tables import BatchRow, write_tables
from pipeline._command_options import BATCH_RUN_OPTIONS
from pipeline._database import resolve_database, robot_frame
from pipeline._errors import BatchError
from pipeline._select import selection_record, write_json
from pipeline._times import utc_now
from playback import PlaybackError

logger = logging.getLogger(__name__)

RESULT_SCHEMA = 1
INPUT_ERRORS = (IngestError, DatabaseError, PlaybackError)


# --- one recording ----------------------------------------------------------------------------


def _toolkit_version() -> str:
    from pipeline import __version__

    return __version__


def job_key(job: Job, database_sha256: str) -> str:
    """What a result depends on: the recording's bytes, its options, the database, the toolkit."""
    sticks = job.options.get("sticks")
    text = json.dumps(
        {
            "file": file_sha256(job.source),
            "options": job.options,
            "database": database_sha256,
            "sticks": file_sha256(sticks) if sticks else None,
            "toolkit": _toolkit_version(),
            "schema": RESULT_SCHEMA,
        },
        sort_keys=True,
    )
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


def _selector(state, options: dict) -> Selector:
    params = SELECT_OPTIONS.fields(options, SELECT_OPTIONS.names)
    key = tuple(sorted(params.items()))
    if key not in state["selectors"]:
        state["selectors"][key] = Selector(**params)
    return state["selectors"][key]


QUALITY_COLUMNS = (
    "frames",
    "rate_hz",
    "markers",
    "missing_fraction",
    "gaps_filled",
    "longest_gap_filled_s",
    "duration_s",
    "recording_duration_s",
    "peak_speed_m_s",
    "extent_m",
)


def _fill_ok(row: BatchRow, sel, demo, timings: dict[str, float], warnings: list[str]) -> None:
    """A recording that went well: its cleaning, its selection and their timings, into its row."""
    q = demo.quality
    alignment = q.get("alignment", {})
    for key in QUALITY_COLUMNS:
        setattr(row, key, q.get(key))
    row.segment_start_s, row.segment_stop_s = q["segment_s"][0], q["segment_s"][1]
    row.alignment_shift_start_s = alignment.get("shift_start_s")
    row.alignment_shift_stop_s = alignment.get("shift_stop_s")
    row.nnz = sel.nnz
    row.selected = [int(i) for i in sel.selected]
    row.weights = [float(w) for w in sel.weights]
    row.relative_error, row.relative_error_topk = sel.relative_error, sel.relative_error_topk
    row.objective, row.kkt_violation = sel.objective, sel.kkt_violation
    row.solve_ms, row.lambda_ = sel.solve_ms, sel.lam
    row.warnings = warnings
    for key, seconds in timings.items():
        setattr(row, key, seconds)


def process(job: Job, database: str, out: str) -> BatchRow:
    """Ingest and select one recording; write its artifacts and result. Never raises for bad
    input."""
    start = time.perf_counter()
    state = _state(database)
    folder = Path(out) / job.folder
    row = _job_row(job)
    try:
        if not Path(job.source).is_file():
            raise IngestError(
                job.source,
                "no such file" if not Path(job.source).exists() else "not a regular file",
                hint="check the manifest's path",
            )
        key = job_key(job, state["sha"])
        t0 = time.perf_counter()
        options = _ingest_options(job.options, state["db"])
        recording = read_recording(
            job.source, units=options.units, format=options.format, topic=options.topic
        )
        t1 = time.perf_counter()
        demo = ingest_recording(recording, options, state["db"].trajectories)
        t2 = time.perf_counter()
        sel = (
            _selector(state, job.options)
            .fit(state["db"].matrix, demo.trajectory.ravel())
            .selection_
        )
        t3 = time.perf_counter()
        compression = job.options.get("compression", "lz4")
        if "robot_frame" not in state:  # once per worker, as the database is
            state["robot_frame"] = robot_frame(state["db"])
        write_demonstration(
            folder / "demonstration.mcap",
            demo,
            compression=compression,
            robot_frame=state["robot_frame"],
        )
        record = selection_record(
            sel, demo, state["db"], state["db_path"], folder / "demonstration.mcap"
        )
        write_json(folder / "selection.json", record)
        t4 = time.perf_counter()
        timings = {"read_s": t1 - t0, "clean_s": t2 - t1, "select_s": t3 - t2, "write_s": t4 - t3}
        # The table's warnings are selection.json's, the measured alternative rule included.
        row.status, row.error, row.key = "ok", None, key
        _fill_ok(row, sel, demo, timings, record["warnings"])
        if job.options.get("sticks"):
            _play(row, folder, job.options["sticks"], state["db_path"], compression)
    except INPUT_ERRORS as exc:
        row.status, row.error, row.key = "error", str(exc), None
    except Exception as exc:  # a bug: recorded, and the batch goes on
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row.status, row.key = "error", None
        row.error = (
            f"internal error {type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"
        )
    row.total_s = time.perf_counter() - start
    row.processed_at = utc_now()
    logger.info(
        "%s: %s in %.2f s%s",
        job.path,
        row.status,
        row.total_s,
        f" ({row.error})" if row.error else "",
    )
    try:
        write_json(
            folder / "result.json",
            {
                "schema_version": RESULT_SCHEMA,
                "row": row.to_dict(),
                "outputs": _outputs(folder) if row.ok else {},
            },
        )
    except OSError as exc:  # e.g. a folder named result.json: the row still reaches the tables
        row.status, row.key = "error", None
        row.error = f"cannot write {folder / 'result.json'} ({exc.strerror})"
    return row


def _play(row: BatchRow, folder: Path, sticks: str, database: Path, compression: str) -> None:
    """Play the selection with the job's stick script; its tracking and limits, into its row."""
    from pipeline._play import play_selection

    start = time.perf_counter()
    report = play_selection(
        folder / "selection.json",
        Path(sticks),
        rrd=folder / "playback.rrd",
        mcap=folder / "joints.mcap",
        database=database,
        compression=compression,
    )
    row.hand_error_p95_m = report.hand_error_p95_m
    row.max_joint_limit_violation_rad = report.max_joint_limit_violation_rad
    row.play_s = time.perf_counter() - start


OUTPUTS = ("demonstration.mcap", "selection.json")  # what a result vouches for, by content


def _outputs(folder: Path) -> dict[str, str]:
    return {name: file_sha256(folder / name) for name in OUTPUTS if (folder / name).is_file()}


def _reusable(job: Job, out: Path, database_sha256: str) -> BatchRow | None:
    """A finished result of this very job whose files are the ones it wrote (not, say, an ingest run
    into the folder since); None when it must be done again."""
    folder = out / job.folder
    try:
        stored = json.loads((folder / "result.json").read_text())
        row, outputs = stored["row"], stored.get("outputs")
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if (
        not isinstance(row, dict)
        or row.get("status") != "ok"
        or not (folder / "selection.json").is_file()
    ):
        return None
    try:
        if row.get("key") != job_key(job, database_sha256):
            return None
        # a result from before outputs were kept: as is
        if outputs is not None and outputs != _outputs(folder):
            logger.warning("%s: its files changed since the batch wrote them; done again", folder)
            return None
    except OSError:
        return None
    return BatchRow.from_dict(row)


# --- the batch --------------------------------------------------------------------------------


class SlowRow(TypedDict):
    path: str
    total_s: float | None


class ErrorRow(TypedDict):
    path: str
    error: str | None


class BatchSummary(TypedDict):
    """What a batch prints (and summary.json holds): counts, throughput, the slowest and the
    errors."""

    recordings: int
    ok: int
    errors: int
    reused: int
    processed: int
    wall_s: float
    throughput_per_s: float
    workers: int
    scheduler: str | None
    interrupted: bool
    slowest: list[SlowRow]
    error_messages: list[ErrorRow]
    poor_fits: int
    worse_than_empty: int


@dataclass
class BatchReport:
    rows: list[BatchRow]
    reused: int
    wall_s: float
    workers: int
    scheduler: str | None
    n_bases: int = 0  # the database's, for plots of how often each basis is kept
    interrupted: bool = False  # Ctrl-C: the rows are those finished (or reused) by then

    def summary(self) -> BatchSummary:
        ok = [r for r in self.rows if r.ok]
        failed = [r for r in self.rows if not r.ok]
        done = len(self.rows) - self.reused
        slowest = sorted((r for r in self.rows if r.total_s), key=lambda r: -(r.total_s or 0.0))[:5]
        return {
            "recordings": len(self.rows),
            "ok": len(ok),
            "errors": len(self.rows) - len(ok),
            "reused": self.reused,
            "processed": done,
            "wall_s": self.wall_s,
            "throughput_per_s": done / self.wall_s if self.wall_s > 0 and done else 0.0,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "interrupted": self.interrupted,
            "slowest": [{"path": r.path, "total_s": r.total_s} for r in slowest],
            "error_messages": [{"path": r.path, "error": r.error} for r in failed[:20]],
            # selections whose kept bases reconstruct poorly (above 25 %) or worse than no movement
            # (above 100 %)
            "poor_fits": sum(1 for r in ok if (r.relative_error_topk or 0) > POOR_FIT),
            "worse_than_empty": sum(1 for r in ok if (r.relative_error_topk or 0) > NO_FIT),
        }


def _worker_start() -> None:
    """A local worker: one thread, and Ctrl-C left to the parent, which stops the batch cleanly."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _one_thread()


def _one_thread() -> None:
    """Workers are the parallelism: a BLAS or cleaning thread pool in each would oversubscribe the
    cores."""
    from threadpoolctl import threadpool_limits

    from ingest import set_thread_limit

    threadpool_limits(1)
    set_thread_limit(1)  # the cleaning passes' and the compiled kernels' (one cap)


def _run_local(
    jobs: list[Job], database: str, out: str, workers: int, on_row
) -> Iterable[BatchRow]:
    if workers <= 1:
        from threadpoolctl import threadpool_limits

        from dictionary import compiled

        # one worker is one core, as each of N is: a BLAS pool of its own would spin on the others
        with threadpool_limits(1), compiled.limited_threads(1):
            for job in jobs:
                yield on_row(process(job, database, out))
        return
    # A worker the OS kills (the OOM killer, SIGKILL) breaks the whole pool, and every recording in
    # it fails, whichever killed it. Each is then run alone in a fresh worker, where a death is its
    # own: one that dies alone is retried once more, then marked.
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
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("fork"), initializer=_worker_start
    ) as pool:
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
            # What has not started will not; what runs finishes its files, and its row is in the
            # tables too, so the tables hold every result written on disk.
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


def _job_row(job: Job) -> BatchRow:
    """The columns every row has, whatever became of the recording (an error until it is done)."""
    return BatchRow(
        path=utf8_name(job.path),
        participant=job.participant and utf8_name(job.participant),
        trial=job.trial and utf8_name(job.trial),
        source=utf8_name(job.source),
        folder=job.folder,
        options=json.dumps(job.options, sort_keys=True),
    )


def _dead_worker_row(job: Job) -> BatchRow:
    logger.warning("%s: its worker died twice; marked as an error", job.path)
    row = _job_row(job)
    row.processed_at = utc_now()
    row.error = (
        "the worker processing it died twice (killed by the operating system: out of memory?)"
    )
    return row


def _run_dask(
    jobs: list[Job], database: str, out: str, scheduler: str, on_row
) -> Iterable[BatchRow]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise BatchError(
            "--scheduler needs Dask distributed: pip install 'spiralkit[cluster]'"
        ) from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise BatchError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
    with client:
        client.run(_one_thread)
        futures = client.map(process, jobs, database=database, out=out, pure=False)
        for future in dask_completed(futures):
            yield on_row(future.result())


def run_batch(
    dataset: Path,
    out: Path,
    *,
    database: Path | None = None,
    workers: int = BATCH_RUN_OPTIONS.default("workers"),
    scheduler: str | None = None,
    config: Path | None = None,
    on_row: Callable[[BatchRow], None] = lambda row: None,
    jobs: list[Job] | None = None,
    paper: bool = False,
) -> BatchReport:
    """Ingest and select every recording of a dataset, reusing results whose key is unchanged.

    Parameters
    ----------
    dataset : Path
        A folder of recordings, or a manifest (.csv or .toml).
    out : Path
        Where each recording's artifacts and the results tables go (locked while the batch runs).
    database : Path, optional
        Default: the default database (with ``paper``, the paper's), built once before any worker.
    workers : int
        Local worker processes (1: this process).
    scheduler : str, optional
        A Dask scheduler address (tcp://host:port) instead of local workers.
    config : Path, optional
        Option defaults (TOML); default: pipeline.toml beside the data.
    on_row : callable(BatchRow)
        Called with each row as it is finished or reused.
    jobs : list of Job, optional
        The dataset's jobs, when the caller has discovered them already.
    paper : bool
        The paper's rules where the config does not say otherwise, and its database by default.

    Returns
    -------
    BatchReport
        Every row (reused ones included) in the dataset's order, with the counts and timings.
    """
    out = Path(out)
    jobs = discover(Path(dataset), config, out, paper=paper) if jobs is None else jobs
    with _batch_lock(out):
        return _run_locked(out, jobs, database, workers, scheduler, on_row, paper)


ARTIFACTS = (
    "demonstration.mcap",
    "selection.json",
    "result.json",
    "joints.mcap",
    "playback.rrd",
    "results.parquet",
    "results.csv",
    "summary.png",
)
STALE = re.compile(
    r"^\.(" + "|".join(re.escape(a) for a in ARTIFACTS) + r")(\.[A-Za-z0-9_]+)?\.tmp$"
)


@contextmanager
def _batch_lock(out: Path):
    """One batch at a time in an output folder: a second one is refused, not left to race the
    first."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".batch.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BatchError(
                f"{out}: another batch is writing here now; wait for it, or use another --out"
            ) from None
        yield


def _run_locked(
    out: Path, jobs: list[Job], database, workers: int, scheduler, on_row, paper: bool = False
) -> BatchReport:
    # A batch killed mid-write leaves a hidden temporary file beside an artifact: those, and only
    # those, go.
    for stale in out.rglob(".*.tmp"):
        if STALE.match(stale.name):
            stale.unlink(missing_ok=True)
    db, db_path = resolve_database(database, paper=paper)  # built once, before any worker
    db_path = db_path.resolve()
    db_sha = file_sha256(db_path)
    start = time.perf_counter()
    rows: dict[str, BatchRow] = {}
    todo = []
    for job in jobs:
        row = _reusable(job, out, db_sha)
        if row is None:
            todo.append(job)
        else:
            rows[job.folder] = row
            on_row(row)
    reused = len(rows)

    def collect(row: BatchRow) -> BatchRow:
        rows[row.folder] = row
        on_row(row)
        return row

    if not scheduler:  # loaded once here, inherited by the forked workers
        # Every recording walks the lasso's path at least once; with --topk best it also runs a
        # certified search: what numpy would spend on them.
        searches_s = len(todo) * walk_numpy_s(db.n_bases) + sum(
            search_numpy_s(db.n_bases, int(job.options.get("k", SELECT_OPTIONS.default("k"))))
            for job in todo
            if job.options.get("topk", "best") == "best"
        )
        plan_kernels(len(todo), searches_s)
    runner = (
        _run_dask(todo, str(db_path), str(out), scheduler, collect)
        if scheduler
        else _run_local(todo, str(db_path), str(out), workers, collect)
    )
    interrupted = False
    try:
        for _ in runner:
            pass
    except KeyboardInterrupt:  # the tables are still made, from every recording finished so far
        interrupted = True
    report = BatchReport(
        rows=[rows[j.folder] for j in jobs if j.folder in rows],
        reused=reused,
        wall_s=time.perf_counter() - start,
        workers=workers,
        scheduler=scheduler,
        n_bases=db.n_bases,
        interrupted=interrupted,
    )
    write_tables(out, report.rows)
    return report
