"""The main job: a shipped sample through ingest, select and play."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from dictionary import Selector
from ingest import IngestError, IngestOptions, ingest_file, write_demonstration
from pipeline._database import REPO_ROOT, resolve_database, robot_frame
from pipeline._play import play_selection
from pipeline._plots import plot_selection
from pipeline._select import select_demonstration, selection_record, write_json


def samples_dir() -> Path:
    """The shipped samples' folder: installed beside this package (pipeline/samples, from a wheel),
    or the checkout's samples/.

    Returns
    -------
    Path
        Holds spiral_a.csv, spiral_b.csv, spiral_c.csv (lab frame, mm) and sticks.csv.
    """
    installed = Path(__file__).resolve().parent / "samples"
    return installed if (installed / "sticks.csv").is_file() else REPO_ROOT / "samples"


# The shipped samples were recorded in a lab with +Y up and +Z towards the back (samples/README.md).
SAMPLE_OPTIONS: dict[str, Any] = {"axes": "-z,-x,y", "scale": 0.333}


@dataclass(frozen=True)
class DemoResult:
    """What ``make demo`` did: the rules, the selection, the playback and the files.

    Attributes
    ----------
    sample, rules : str
    nnz : int
        Non-zero weights of x*.
    selected : list of int
    weights : list of float
    relative_error, relative_error_topk : float
        Of D x* and of the kept bases alone.
    hand_error_p95_m : float
    max_joint_limit_violation_rad : float
    files : dict of str to str
        Each output's name and path.
    """

    sample: str
    rules: str
    nnz: int
    selected: list[int]
    weights: list[float]
    relative_error: float
    relative_error_topk: float
    hand_error_p95_m: float
    max_joint_limit_violation_rad: float
    files: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``pipeline demo --json`` prints."""
        return asdict(self)


def run_demo(
    out: Path,
    *,
    sample: str = "spiral_a",
    progress: Callable[[str], None] = lambda _: None,
    paper: bool = False,
) -> DemoResult:
    """A shipped sample ingested, selected and played: ``make demo``.

    Parameters
    ----------
    out : Path
        Folder for demonstration.mcap, selection.json, selection.png, playback.rrd and joints.mcap.
    sample : str
        spiral_a, spiral_b or spiral_c.
    progress : callable(str)
        Told what each stage did.
    paper : bool
        The paper's rules (its tilt family's database, the four largest |x*|, the database's timing)
        instead of the defaults.

    Returns
    -------
    DemoResult
        The rules used, the selection (nnz, selected, weights, relative errors), the hand error
        (p95, metres), the largest joint-limit violation (radians) and the files written.
    """
    out = Path(out)
    samples = samples_dir()
    recording = samples / f"{sample}.csv"
    if not recording.is_file():
        raise IngestError(
            recording,
            f"no shipped sample {sample!r}",
            hint="choose one of " + ", ".join(sorted(p.stem for p in samples.glob("spiral_*.csv"))),
        )
    db, db_path = resolve_database(None, paper=paper)
    progress(f"database: {db_path}")
    options = IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s)
    demo = ingest_file(recording, options, bases=db.trajectories)
    files = {
        "demonstration.mcap": out / "demonstration.mcap",
        "selection.json": out / "selection.json",
        "selection.png": out / "selection.png",
        "playback.rrd": out / "playback.rrd",
        "joints.mcap": out / "joints.mcap",
    }
    write_demonstration(files["demonstration.mcap"], demo, robot_frame=robot_frame(db))
    progress(
        f"ingested {recording.name}: {demo.quality['frames']} frames, movement "
        f"{demo.quality['duration_s']:.2f} s"
    )
    sel = select_demonstration(demo, db, Selector.paper() if paper else Selector())
    record = selection_record(sel, demo, db, db_path, files["demonstration.mcap"])
    write_json(files["selection.json"], record)
    plot_selection(record, db, files["selection.png"])
    progress(
        f"selected {record['selected']} ({record['nnz']} non-zero) in {record['solve_ms']:.1f} ms"
    )
    report = play_selection(
        files["selection.json"],
        samples / "sticks.csv",
        rrd=files["playback.rrd"],
        mcap=files["joints.mcap"],
        timing="database" if paper else "auto",
    )
    # Ctrl-C or SIGTERM during the play step: its files are whole, the demo is not
    if report.interrupted:
        raise KeyboardInterrupt
    progress(f"played {report.n_executions} movement(s)")
    return DemoResult(
        sample=sample,
        rules="the paper's" if paper else "the defaults",
        nnz=record["nnz"],
        selected=record["selected"],
        weights=record["weights"],
        relative_error=record["relative_error"],
        relative_error_topk=record["relative_error_topk"],
        hand_error_p95_m=report.hand_error_p95_m,
        max_joint_limit_violation_rad=report.max_joint_limit_violation_rad,
        files={name: str(path) for name, path in files.items()},
    )
