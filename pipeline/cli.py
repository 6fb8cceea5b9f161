"""The ``pipeline`` command: thin typer commands that parse, call the library and print.

Bad input raises one of the rooms' input errors; ``main`` turns it into one
line on stderr and exit code 2. Exit code 1 means a bug.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import sys
from contextlib import contextmanager, suppress
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer
import typer.exceptions

# Only what the options need at start-up: 'pipeline -h' loads neither numpy nor a stage.
from dictionary import (
    PAPER_RULES,
    SELECT_OPTIONS,
    DatabaseError,
    InputError,
    as_flags,
    printable,
    read_toml,
)
from dictionary.files import check_outputs, file_sha256
from ingest import INGEST_OPTIONS, IngestError
from ingest.ros2_names import TRAJECTORY_TOPIC
from pipeline._cli_options import Group, choice_parser, option_values, with_options
from pipeline._command_options import (
    BATCH_RUN_OPTIONS,
    COMMAND_OPTIONS,
    DATABASE_OPTIONS,
    FIGURES_OPTIONS,
    GAMEPAD_OPTIONS,
    PLAN_OPTIONS,
    PLAY_OPTIONS,
    REFINE_OPTIONS,
    STUDY_OPTIONS,
    auto_as_none,
)
from pipeline._errors import BatchError
from playback import PlaybackError

if TYPE_CHECKING:
    from collections import abc

    from dictionary import Family
    from pipeline._stats import StudySummary
    from playback import Ros2Link

INPUT_ERRORS = (InputError,)  # every room's input error derives from it
CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 120}
HELP = """From a motion-captured hand demonstration to a gamepad interface for a humanoid's hand.

The stages in order: 'database build' (once), 'ingest' a recording, 'select' stored movements,
'play' them with a gamepad; 'refine' the database, 'batch' a whole study, 'study' and 'figures'
for the paper's evaluation. Bad input: one line on stderr, exit 2. See docs/ingestion.md for the
formats.
"""
# Rich panels on a terminal; plain help for pipes, scripts and the generated reference, where
# loading rich (about 0.2 s of CPU, more than the rest of 'pipeline -h') buys nothing.
MARKUP: Literal["rich"] | None = (
    "rich" if sys.stdout.isatty() and os.environ.get("TYPER_USE_RICH") != "0" else None
)
app = typer.Typer(
    cls=Group,
    help=HELP,
    context_settings=CONTEXT,
    invoke_without_command=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=MARKUP,
    add_completion=True,
)
database_app = typer.Typer(
    cls=Group,
    help="Build, inspect and plot movement databases.",
    context_settings=CONTEXT,
    rich_markup_mode=MARKUP,
    invoke_without_command=True,
)
app.add_typer(database_app, name="database")

FOXGLOVE_PORT = 8765  # Foxglove's default for a WebSocket connection


class Compression(StrEnum):
    """MCAP chunk compression: lz4 (fast, the default), zstd (smaller files) or none."""

    lz4 = "lz4"
    zstd = "zstd"
    none = "none"


class Timing(StrEnum):
    """Whose timing playback follows: the database's, or the demonstration's (through the
    selection's warp)."""

    auto = "auto"
    database = "database"
    demonstrated = "demonstrated"


JsonOption = Annotated[bool, typer.Option("--json", help="Print only a JSON summary on stdout.")]
PaperOption = Annotated[
    bool,
    typer.Option(
        "--paper",
        help="The paper's rules exactly: the tilt family's database, the four largest |x*| and the "
        "database's timing (the defaults fit people's own spirals better; docs/selection.md).",
    ),
]
DatabaseOption = Annotated[
    Path | None,
    typer.Option("--database", "-d", help="Movement database (.npz); default: built and cached."),
]


def _version() -> str:
    from pipeline import __version__

    return __version__


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"spiralkit {_version()}")
        raise typer.Exit()


@app.callback()
def _root(
    context: typer.Context,
    verbose: Annotated[
        int,
        typer.Option(
            "--verbose", "-v", count=True, help="Log what the stages do to stderr (-vv: in detail)."
        ),
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors on stderr.")] = False,
    _: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_version_callback,
            is_eager=True,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    """Turn a motion-captured hand demonstration into a gamepad interface for a humanoid's hand."""
    setup_logging(verbose, quiet)
    _help_without_a_command(context)


def _help_without_a_command(context: typer.Context) -> None:
    """A group named alone ('pipeline', 'pipeline database') prints its help and exits 0, as -h
    does."""
    if context.invoked_subcommand is None:
        typer.echo(context.get_help())
        raise typer.Exit(0)


@database_app.callback()
def _database_root(context: typer.Context) -> None:
    """Build, inspect and plot movement databases."""
    _help_without_a_command(context)


def setup_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Standard logging on stderr: the CLI's own notes and warnings by default, the stages' logs
    with -v.

    Nothing logged ever reaches stdout, so ``--json`` stays clean.
    """
    detail = logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    stages = logging.ERROR if quiet else detail
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(stages)
    notes = logging.getLogger("pipeline.notes")  # the CLI's own lines: plain, shown unless --quiet
    plain = logging.StreamHandler(sys.stderr)
    plain.setFormatter(logging.Formatter("%(message)s"))
    notes.handlers[:] = [plain]
    notes.propagate = False
    notes.setLevel(logging.ERROR if quiet else logging.INFO)


def _emit(as_json: bool, payload: abc.Mapping[str, object], lines: list[str]) -> None:
    """Print the JSON alone on stdout, or readable lines."""
    if as_json:
        typer.echo(json.dumps(payload, indent=1, allow_nan=False))
    else:
        for line in lines:
            typer.echo(line)


def _note(message: str) -> None:
    """One of the CLI's own lines on stderr (a warning, a file written, a trial's result); --quiet
    hides it."""
    notes = logging.getLogger("pipeline.notes")
    message = _as_typed(message)
    notes.warning(message) if message.startswith("warning:") else notes.info(message)


# Options the library names by their Python name (`speed_m_s`) that are not in an option table.
_OTHER_FLAGS = {
    "live": "--live",
    "out": "--out",
    "database": "--database",
    "interface": "--interface",
    "input": "--input",
    "foxglove": "--foxglove",
    "ros2": "--ros2",
    "domain": "--domain",
    "paper": "--paper",
}


def _as_typed(text: str, argv: list[str] | None = None) -> str:
    """A library message with each option it names as the flag the user typed (``-k`` stays
    ``-k``)."""
    argv = sys.argv[1:] if argv is None else argv
    flags = dict(_OTHER_FLAGS)
    for option in (*INGEST_OPTIONS, *SELECT_OPTIONS, *COMMAND_OPTIONS):
        typed = option.short if option.short and option.short in argv else option.flag
        flags[option.field] = flags[option.name] = typed
    return as_flags(text, flags)


@contextmanager
def _progress(total: int, label: str):
    """A progress bar on stderr when it is a terminal; silent otherwise. Yields step()."""
    # or --quiet
    if not sys.stderr.isatty() or logging.getLogger("pipeline.notes").level >= logging.ERROR:
        yield lambda n=1: None
        return
    with typer.progressbar(length=total, label=label, file=sys.stderr) as bar:
        # click's update() takes the step count, which callers leave out
        yield lambda n=1: bar.update(n)


# --- database ---------------------------------------------------------------------------------


def _family(path: Path | None, paper: bool = False) -> Family:
    """The family to build: the default (tilt+phase), the paper's, or a file's, whose spirals are
    read as the command's default rotation unless the file names one."""
    from dictionary import default_family, family_from_dict

    if path is None:
        return default_family(paper)
    values = read_toml(path, "family file", DatabaseError)
    table = values.get("family", values)
    if not isinstance(table, dict):
        raise DatabaseError("[family] must be a table", path=path)
    if table.get("kind", "spiral") == "spiral":
        rotation = table.setdefault("rotation", default_family(paper).rotation)
        if paper and rotation != "tilt":
            raise DatabaseError(
                f"--paper reads rotation as the paper's tilt, not {rotation!r}",
                path=path,
                field="rotation",
                hint="drop --paper, or the file's rotation",
            )
    try:
        return family_from_dict(table)
    except DatabaseError as exc:
        raise DatabaseError(str(exc), path=path) from None


@database_app.command("build")
@with_options(DATABASE_OPTIONS, panel="Sampling")
def database_build(
    *,
    out: Annotated[Path, typer.Option("--out", "-o", help="Where to write the database (.npz).")],
    options: dict,
    family: Annotated[
        Path | None, typer.Option(help="TOML with the family's values (see docs/database.md).")
    ] = None,
    robot: Annotated[
        Path | None,
        typer.Option(
            help="Robot description TOML (default: the shipped humanoid; see playback/robot/)."
        ),
    ] = None,
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="The paper's family: its 96 spirals with rotation read as the axis tilt (the "
            "default, tilt+phase, also turns each spiral's start; docs/database.md).",
        ),
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Generate the movement family on the robot, solve it by IK and save it (the robot travels with
    it)."""
    from pipeline._database import build_database
    from playback import load_robot

    check_outputs({"--out": out}, (family, robot))  # before the build, which takes minutes
    db = build_database(
        _family(family, paper), options["samples"], robot=load_robot(robot) if robot else None
    )
    db.save(out)
    worst = max(db.metadata["ik_error_m"])
    _emit(
        as_json,
        {
            "output": str(out),
            "n_bases": db.n_bases,
            "n_samples": db.n_samples,
            "ik_error_max_m": worst,
            **db.metadata["conditioning"],
        },
        [
            f"wrote {out}: {db.n_bases} {db.metadata['family_kind'].replace('_', '-')} movements x "
            f"{db.n_samples} samples, largest IK error {worst * 1e6:.1f} um"
        ],
    )


@database_app.command("info")
def database_info(
    file: Annotated[Path, typer.Argument(help="Database .npz")], *, as_json: JsonOption = False
) -> None:
    """What a database holds: sizes, family, robot, IK errors, conditioning."""
    from dictionary import family_conditioning, load_database

    db = load_database(file)
    meta = db.metadata
    info = {
        "file": str(file),
        "sha256": file_sha256(file),
        "n_bases": db.n_bases,
        "n_samples": db.n_samples,
        "duration_s": db.duration_s,
        "n_joints": len(db.joint_names),
        "schema_version": meta.get("schema_version"),
        "robot": (meta.get("robot") or {}).get("name"),
        "robot_file": meta.get("robot_file"),
        "robot_sha256": meta.get("robot_sha256"),
        "end_effector_link": meta.get("end_effector_link"),
        "end_effector_offset": meta.get("end_effector_offset"),
        "ik_error_max_m": max(meta.get("ik_error_m", [0.0])),
        "family": meta.get("family"),
        "conditioning": family_conditioning(db.trajectories),
        "parent": meta.get("parent"),
    }
    cond = info["conditioning"]
    _emit(
        as_json,
        info,
        [
            f"{file}: {db.n_bases} bases x {db.n_samples} samples over {db.duration_s:.2f} s, "
            f"{info['n_joints']} joints",
            f"robot {info['robot'] or ''} {info['robot_file']} "
            f"(end effector {info['end_effector_link']} + {info['end_effector_offset']} m)",
            f"largest IK error {info['ik_error_max_m'] * 1e6:.2f} um",
            f"conditioning: rank {cond['rank_1e-3']} (1e-3) / {cond['rank_1e-6']} (1e-6), "
            f"largest column cosine {cond['max_column_cosine']:.3f}",
            *(
                [
                    f"refined from {info['parent']['path']} on "
                    f"{len(meta['refinement']['demonstrations'])} demonstration(s)"
                ]
                if info["parent"] and "refinement" in meta
                else []
            ),
        ],
    )


@database_app.command("plot")
def database_plot(
    file: Annotated[Path, typer.Argument(help="Database .npz")],
    *,
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")],
) -> None:
    """Draw the family's spirals so a person sees what the database holds."""
    from dictionary import load_database
    from pipeline._plots import plot_database

    plot_database(load_database(file), out)
    _note(f"wrote {out}")


# --- ingest -----------------------------------------------------------------------------------


def _scale_option(value: str) -> float | str:
    if value.strip().lower() == "auto":
        return "auto"
    try:
        return float(value)
    except ValueError:
        raise IngestError(Path("--scale"), f"must be a number or auto, not {value!r}") from None


def _list_recording(
    input: Path, format: str, topic: str | None, units: str | None, as_json: bool
) -> None:
    from ingest import describe_recording, read_recording
    from ingest import list_topics as topics

    kind = format
    if format == "auto":
        from ingest import detect_format

        kind = detect_format(input)
    listing: dict = {"file": str(input), "format": kind}
    if kind == "mcap":
        listing["topics"] = topics(input)
    try:
        listing |= describe_recording(read_recording(input, units=units, format=kind, topic=topic))
    except IngestError:
        if kind != "mcap":
            raise
        listing["note"] = "choose a marker topic with --topic to see its markers"
    lines = [f"{input}: {listing['format']}"]
    lines += [
        f"  topic {t['topic']} ({t['type']}, {t['messages']} messages)"
        for t in listing.get("topics") or []
    ]
    if "frames" in listing:
        lines.append(
            f"  {listing['frames']} frames at {listing['rate_hz']:.3f} Hz, {listing['units']}, "
            f"{listing['time_span_s'][1]:.2f} s; {len(listing['markers'])} markers (missing "
            "fraction):"
        )
        lines += [
            f"    {label}: {m:.1%}" for label, m in listing["missing_fraction_per_marker"].items()
        ]
    _emit(as_json, listing, lines)


@app.command("ingest")
@with_options(INGEST_OPTIONS, panel="Cleaning and alignment")
def ingest_command(
    input: Annotated[
        Path | None,
        typer.Argument(
            help="Recording: Visualeyez-style CSV (wide or long), C3D or MCAP (or --live)."
        ),
    ] = None,
    *,
    live: Annotated[
        str | None,
        typer.Option(
            metavar="ros2:TOPIC",
            help="Capture live from a ROS 2 topic (PoseArray, PointStamped or PoseStamped) "
            "over Zenoh; needs --ros2 and --duration.",
        ),
    ] = None,
    ros2: Annotated[
        str | None,
        typer.Option(
            metavar="ENDPOINT",
            help="With --live: the Zenoh router of the ROS 2 graph, e.g. tcp/127.0.0.1:7447.",
        ),
    ] = None,
    domain: Annotated[
        int | None,
        typer.Option(help="With --live: ROS domain id (default: ROS_DOMAIN_ID, else 0)."),
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="With --live: seconds to capture (Ctrl-C ends early).")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Demonstration MCAP to write.")
    ] = None,
    list_only: Annotated[
        bool, typer.Option("--list", help="Print what the file holds; convert nothing.")
    ] = False,
    database: DatabaseOption = None,
    split: Annotated[
        bool, typer.Option(help="One output per movement: OUT-1.mcap, OUT-2.mcap, ...")
    ] = False,
    compression: Annotated[
        Compression, typer.Option(help="MCAP chunk compression.")
    ] = Compression.lz4,
    paper: PaperOption = False,
    as_json: JsonOption = False,
    options: dict,
) -> None:
    """Clean a recording into a demonstration in the robot's frame, resampled to the database."""
    from ingest import (
        IngestOptions,
        ingest_recording,
        read_recording,
        split_recording,
        write_demonstration,
    )
    from pipeline._database import resolve_database, robot_frame

    values = option_values(options, INGEST_OPTIONS)
    source = _ingest_source(input, live, ros2, duration)
    if list_only and live is not None:
        raise IngestError(
            "--list",
            "lists what a file holds, not a live topic",
            hint="see the graph's topics with 'pipeline play SEL --ros2 ENDPOINT --dry-run'",
        )
    if list_only:
        return _list_recording(source, values["format"], values["topic"], values["units"], as_json)
    if out is None:
        raise IngestError(
            source, "--out is missing", hint="name the demonstration MCAP to write, or use --list"
        )
    check_outputs({"--out": out}, (input, database))
    IngestOptions(**values)  # every option checked before any file is read
    db, _ = resolve_database(database, paper=paper)
    ingest_options = IngestOptions(**values, n_samples=db.n_samples, duration_s=db.duration_s)
    if live is not None:
        assert ros2 is not None and duration is not None
        recording = _capture(live, ros2, domain, duration)
    # read, clean, write: an hour takes a while
    with _progress(3, f"ingesting {printable(str(source))}") as step:
        if live is None:
            recording = read_recording(
                source,
                units=ingest_options.units,
                format=ingest_options.format,
                topic=ingest_options.topic,
            )
        step()
        demos = (
            split_recording(recording, ingest_options, db.trajectories)
            if split
            else [ingest_recording(recording, ingest_options, db.trajectories)]
        )
        step()
        targets = (
            [out]
            if not split
            else [out.with_name(f"{out.stem}-{n + 1}{out.suffix}") for n in range(len(demos))]
        )
        frame = robot_frame(db)
        for target, demo in zip(targets, demos, strict=True):
            write_demonstration(target, demo, compression=compression.value, robot_frame=frame)
        step()
    for demo in demos:
        for warning in demo.quality["warnings"]:
            _note(f"warning: {warning}")
    payloads = [{**d.quality, "output": str(t)} for t, d in zip(targets, demos, strict=True)]
    _emit(
        as_json,
        payloads[0] if not split else {"movements": payloads},
        [
            f"wrote {p['output']}: {p['frames']} frames at {p['rate_hz']:.3f} Hz, {p['markers']} "
            f"markers, {p['missing_fraction']:.1%} missing, {p['gaps_filled']} gaps filled, "
            f"{p['outliers_removed']} outliers, movement {p['duration_s']:.2f} s at scale "
            f"{p['scale']:.3g}"
            for p in payloads
        ],
    )


def _ingest_source(
    input: Path | None, live: str | None, ros2: str | None, duration: float | None
) -> Path:
    """The recording to read, or the live topic; the live options checked together."""
    from ingest import live_topic
    from ingest.rmw_zenoh import check_endpoint

    if live is None:
        for name, given in (("--ros2", ros2), ("--duration", duration)):
            if given is not None:
                raise IngestError(name, "only applies with --live ros2:TOPIC")
        if input is None:
            raise IngestError(
                "INPUT", "no recording given", hint="name a CSV, C3D or MCAP file, or use --live"
            )
        return input
    if input is not None:
        raise IngestError(input, "a file and --live were both given", hint="use one")
    topic = live_topic(live)
    if ros2 is None:
        raise IngestError(
            "--ros2",
            "--live needs the ROS 2 graph's Zenoh router",
            hint="e.g. --ros2 tcp/127.0.0.1:7447",
        )
    check_endpoint(ros2)
    if duration is None or not (math.isfinite(duration) and duration > 0):
        raise IngestError("--duration", f"must be a number of seconds above 0, not {duration}")
    return Path(f"ros2:{topic}")


def _capture(live: str, endpoint: str, domain: int | None, duration: float):
    """Record the live topic for ``duration`` seconds, with a bar on a terminal."""
    from ingest import capture, live_topic
    from ingest.rmw_zenoh import Ros2Node, check_domain

    topic = live_topic(live)
    with Ros2Node(endpoint, check_domain(domain), name="spiralkit_capture") as node:
        ticks = max(int(round(duration * 10)), 1)
        with _progress(ticks, f"capturing {topic}") as step:
            done = [0]

            def progress(elapsed: float) -> None:
                now = min(int(elapsed * 10), ticks)
                step(now - done[0])
                done[0] = now

            recording = capture(node, topic, duration, progress)
    _note(
        f"captured {recording.n_frames} frames of {recording.positions.shape[1]} marker(s) from "
        f"{topic}"
    )
    return recording


# --- select -----------------------------------------------------------------------------------


@app.command("select")
@with_options(SELECT_OPTIONS, panel="Selection", paper=PAPER_RULES)
def select_command(
    demos: Annotated[
        list[Path], typer.Argument(help="Demonstration MCAP(s) from 'pipeline ingest'.")
    ],
    *,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="SELECTION.json (a folder for several demos).")
    ],
    database: DatabaseOption = None,
    plot: Annotated[Path | None, typer.Option(help="PNG of the selection (first demo).")] = None,
    lambda_path: Annotated[
        Path | None,
        typer.Option(
            "--lambda-path",
            help="PNG of support size and error over a lambda grid (first demo); "
            "the path is stored in the JSON too.",
        ),
    ] = None,
    paper: PaperOption = False,
    as_json: JsonOption = False,
    options: dict,
) -> None:
    """Solve the paper's lasso for each demonstration and keep k bases: the best k (default) or,
    with --paper, the k largest weights."""
    from dictionary import Selector  # not SparseSelector: no scikit-learn import (1 s)
    from ingest import read_demonstration
    from pipeline._database import resolve_database
    from pipeline._select import (
        lambda_grid,
        lambda_path_rows,
        select_demonstration,
        selection_record,
        summary,
        write_json,
    )

    values = option_values(options, SELECT_OPTIONS)
    lam = values["lam"]
    several = len(demos) > 1  # several demos: --out is a folder
    check_outputs(
        {"--out": None if several else out, "--plot": plot, "--lambda-path": lambda_path},
        (*demos, database, *((out,) if several else ())),
    )
    db, db_path = resolve_database(database, paper=paper)
    selector = Selector(**values)
    records = []
    for i, demo_path in enumerate(demos):
        demo = read_demonstration(demo_path)
        path_rows = None
        if lambda_path is not None and i == 0:
            from pipeline._plots import plot_lambda_path  # matplotlib: 0.4 s, only for a plot

            path_rows = lambda_path_rows(selector, db, demo, lambda_grid(db, demo, lam))
            plot_lambda_path(path_rows, lam, lambda_path)
        sel = select_demonstration(demo, db, selector)
        record = selection_record(sel, demo, db, db_path, demo_path)
        if path_rows is not None:
            record["lambda_path"] = path_rows
        target = out if len(demos) == 1 else out / f"{demo_path.stem}.selection.json"
        write_json(target, record)
        records.append((target, record))
    if plot is not None:
        from pipeline._plots import plot_selection

        plot_selection(records[0][1], db, plot)
    payload = (
        summary(records[0][1]) | {"output": str(records[0][0])}
        if len(records) == 1
        else {"selections": [summary(r) | {"output": str(t)} for t, r in records]}
    )
    for target, record in records:
        for warning in record["warnings"]:
            _note(f"warning: {printable(str(target))}: {warning}")
    _emit(
        as_json,
        payload,
        [
            f"{t}: {r['nnz']} non-zero"
            + (f" at lambda {r['lambda']:.3g}" if r["lambda_requested"] is not None else "")
            + f", kept {r['selected']} (weights {', '.join(f'{w:+.3f}' for w in r['weights'])}), "
            f"error {r['relative_error']:.1%} (top {len(r['selected'])}: "
            f"{r['relative_error_topk']:.1%})"
            for t, r in records
        ],
    )


# --- refine -----------------------------------------------------------------------------------


def _parse_indices(text: str | None, n: int) -> tuple[int, ...]:
    if not text:
        return ()
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise DatabaseError(f"--freeze takes basis indices like 0,5,17, got {text!r}") from None
    bad = [v for v in values if not 0 <= v < n]
    if bad:
        raise DatabaseError(f"--freeze: bases {bad} are not in 0..{n - 1}")
    return values


@app.command("refine")
@with_options(REFINE_OPTIONS, panel="Learning")
def refine_command(
    demos: Annotated[
        list[Path] | None, typer.Argument(help="Demonstration MCAP(s) to learn from.")
    ] = None,
    *,
    out: Annotated[Path, typer.Option("--out", "-o", help="Refined database NPZ to write.")],
    from_batch: Annotated[
        Path | None,
        typer.Option(
            "--from-batch",
            help="Learn from every recording a 'pipeline batch' run selected (its OUT folder).",
        ),
    ] = None,
    database: DatabaseOption = None,
    held_out: Annotated[
        list[Path] | None,
        typer.Option(
            "--held-out", help="Demonstration to evaluate on, not learned from (repeat for more)."
        ),
    ] = None,
    options: dict,
    freeze: Annotated[str | None, typer.Option(help="Bases never changed, e.g. 0,5,17.")] = None,
    plot: Annotated[
        Path | None, typer.Option(help="PNG: learning curve and the atoms that moved most.")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Refine the stored movements towards the demonstrations (online dictionary learning)."""
    from ingest import read_demonstration
    from pipeline._database import resolve_database
    from pipeline._refine import RefineSettings, refine_database

    check_outputs({"--out": out, "--plot": plot}, (database, *(demos or []), *(held_out or [])))
    db, db_path = resolve_database(database)
    settings = RefineSettings(
        **option_values(options, REFINE_OPTIONS), frozen=_parse_indices(freeze, db.n_bases)
    )
    paths = list(demos or [])
    if from_batch is not None:
        from pipeline._batch_tables import read_results

        paths += [
            from_batch / r.folder / "demonstration.mcap" for r in read_results(from_batch) if r.ok
        ]
    if not paths:
        raise DatabaseError("refine needs demonstrations: name MCAP files or --from-batch DIR")
    learned = {file_sha256(p): p for p in paths if Path(p).is_file()}
    for p in held_out or []:
        twin = learned.get(file_sha256(p)) if Path(p).is_file() else None
        if twin is not None:
            raise DatabaseError(
                f"is also learned from (as {twin})",
                path=p,
                field="--held-out",
                hint="hold out a demonstration that is not among those refined on",
            )
    train = [(p, read_demonstration(p)) for p in paths]
    held = [(p, read_demonstration(p)) for p in held_out or []]
    with _progress(settings.passes, "refining") as step:
        refined, report = refine_database(
            db, db_path, train, settings, held, progress=lambda done, total: step()
        )
    refined.save(out)
    if plot is not None:
        from pipeline._plots import plot_refinement

        plot_refinement(db, refined, report, plot)
    lines = [
        f"wrote {out}: {report.atoms_moved} of {db.n_bases} atoms moved (most "
        f"{report.max_atom_moved_rms_m * 1e3:.1f} mm rms), training error "
        f"{report.training_error_before:.1%} -> {report.training_error_after:.1%}"
    ]
    if report.held_out_error_before is not None:
        lines.append(
            f"held-out error {report.held_out_error_before:.1%} -> "
            f"{report.held_out_error_after:.1%}"
        )
    _emit(as_json, report.to_dict() | {"output": str(out)}, lines)


# --- batch ------------------------------------------------------------------------------------


@app.command("batch")
@with_options(BATCH_RUN_OPTIONS, panel="Workers")
def batch_command(
    dataset: Annotated[
        Path, typer.Argument(help="A folder of recordings, or a manifest (.csv or .toml).")
    ],
    *,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for artifacts and results tables.")
    ],
    database: DatabaseOption = None,
    options: dict,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address, e.g. tcp://host:8786.")
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(help="TOML of option defaults (default: pipeline.toml beside the data)."),
    ] = None,
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="The paper's rules (its tilt family's database, the four largest |x*|, no warp) "
            "where the config does not set them.",
        ),
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Ingest and select every recording of a dataset: resumable, parallel, on a cluster if
    asked."""
    import re

    from pipeline._batch import discover, run_batch
    from pipeline._plots import plot_batch

    if scheduler is not None and not re.fullmatch(
        r"(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(:\d+)?/?", scheduler
    ):
        raise BatchError(
            f"--scheduler: {scheduler!r} is not a Dask scheduler address",
            hint="give one like tcp://host:8786",
        )
    jobs = discover(dataset, config, out, paper=paper)
    with _progress(len(jobs), "recordings") as step:
        report = run_batch(
            dataset,
            out,
            database=database,
            workers=options["workers"],
            scheduler=scheduler,
            config=config,
            on_row=lambda row: step(),
            jobs=jobs,
            paper=paper,
        )
    plot_batch(report.rows, report.n_bases, out / "summary.png")
    s = report.summary()
    lines = [
        f"{s['recordings']} recordings: {s['ok']} ok, {s['errors']} errors, {s['reused']} reused "
        f"from an earlier run; {s['processed']} processed in {s['wall_s']:.1f} s "
        f"({s['throughput_per_s']:.1f}/s)",
        *[f"  slow: {r['path']} {r['total_s']:.2f} s" for r in s["slowest"][:3]],
        *[f"  error: {r['path']}: {r['error']}" for r in s["error_messages"][:5]],
        *(
            [
                f"  warning: {s['poor_fits']} selection(s) fit poorly (kept bases' error above 25 "
                f"%), {s['worse_than_empty']} worse than no movement (column 'warnings' says what "
                "to try)"
            ]
            if s["poor_fits"]
            else []
        ),
        f"results: {out / 'results.parquet'} and results.csv; summary plot {out / 'summary.png'}",
    ]
    if report.interrupted:
        lines.insert(
            0, "interrupted: the tables hold the recordings finished so far; run again to finish"
        )
    _emit(
        as_json,
        s | {"results": str(out / "results.parquet"), "summary_plot": str(out / "summary.png")},
        lines,
    )
    if report.interrupted:
        _stopped()


# --- play -------------------------------------------------------------------------------------


@app.command("play")
@with_options(PLAY_OPTIONS, panel="Playback")
def play_command(
    selection: Annotated[Path, typer.Argument(help="SELECTION.json from 'pipeline select'.")],
    *,
    input: Annotated[
        str, typer.Option("--input", "-i", help="'gamepad' (a live pad) or a stick script CSV.")
    ],
    mcap: Annotated[
        Path, typer.Option(help="Session MCAP to write (joint states, trajectories, joy, hand).")
    ],
    rrd: Annotated[Path | None, typer.Option(help="Rerun recording to write.")] = None,
    rerun: Annotated[
        list[str] | None,
        typer.Option(
            help="Also stream to Rerun: 'serve' (a gRPC server a viewer attaches to) or a viewer's "
            "URL to connect to, e.g. rerun+http://127.0.0.1:9876/proxy (repeatable)."
        ),
    ] = None,
    database: DatabaseOption = None,
    mapping: Annotated[
        Path | None, typer.Option(help="Stick mapping TOML (mode, gain, deadzone, clamp).")
    ] = None,
    record: Annotated[
        Path | None, typer.Option(help="Write what the pad did as a replayable stick CSV.")
    ] = None,
    csv: Annotated[
        Path | None, typer.Option(help="Also write the executed joint trajectories as a CSV.")
    ] = None,
    interface: Annotated[
        str,
        typer.Option(
            parser=choice_parser(lambda: _interface_names()),
            help="A registered interface: 'spiral' (sticks modulate the kept weights), 'direct' "
            "(the baseline: sticks move the hand), or one a plugin adds.",
        ),
    ] = "spiral",
    foxglove: Annotated[
        int | None,
        typer.Option(
            metavar="[PORT]",
            min=0,
            max=65535,
            help="Serve the session live to Foxglove over WebSocket (default port "
            f"{FOXGLOVE_PORT}); a script "
            "is then played in real time.",
        ),
    ] = None,
    ros2: Annotated[
        str | None,
        typer.Option(
            metavar="ENDPOINT",
            help="Join a ROS 2 graph over Zenoh, as rmw_zenoh does, at its router, e.g. "
            "tcp/192.168.1.20:7447: publish the session's topics and command the robot; "
            "a script is then played in real time.",
        ),
    ] = None,
    domain: Annotated[
        int | None, typer.Option(help="ROS domain id (default: ROS_DOMAIN_ID, else 0).")
    ] = None,
    trajectory_topic: Annotated[
        str,
        typer.Option(help="Where each movement is commanded (trajectory_msgs/JointTrajectory)."),
    ] = TRAJECTORY_TOPIC,
    feedback: Annotated[
        bool | None,
        typer.Option(
            "--feedback/--no-feedback",
            help="Subscribe to the robot's /joint_states, start from its posture, "
            "record it and report the tracking error (default: on with --ros2).",
        ),
    ] = None,
    deadman: Annotated[
        str | None,
        typer.Option(
            metavar="BUTTON",
            help="With --ros2: a pad button that must be held for the robot to move, e.g. "
            "previous (the left shoulder), or a script's button_<name> column.",
        ),
    ] = None,
    sim_namespace: Annotated[
        str | None,
        typer.Option(
            help="With --ros2: where the simulated robot's /joint_states, /tf, /tf_static and "
            "/robot_description go (default: /spiralkit beside a robot, with --feedback; the root "
            "without)."
        ),
    ] = None,
    dry_run: Annotated[
        bool,
        typer.Option("--dry-run", help="With --ros2: connect, show the graph, command nothing."),
    ] = False,
    compression: Annotated[
        Compression, typer.Option(help="MCAP chunk compression.")
    ] = Compression.lz4,
    timing: Annotated[
        Timing,
        typer.Option(
            help="'database': the stored movements' timing; 'demonstrated': the person's, from the "
            "selection's time warp (select --warp dp); 'auto': demonstrated when the selection "
            "holds a warp."
        ),
    ] = Timing.auto,
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="The paper's rules: the database's timing, on a selection made by 'select "
            "--paper'.",
        ),
    ] = False,
    as_json: JsonOption = False,
    options: dict,
) -> None:
    """Drive the kept weights with a gamepad or a script; execute on the simulated humanoid; log it
    all."""
    from pipeline._play import play_selection
    from playback import Mapping

    link = _ros2_link(ros2, domain, trajectory_topic, feedback, deadman, dry_run, sim_namespace)
    if dry_run:
        return _dry_run(link, as_json)

    gain, duration, speed = options["gain"], options["duration"], options["speed"]
    # --gain 0 means 0
    chosen = (
        Mapping.from_toml(mapping, gain=gain)
        if mapping
        else Mapping(**({"gain": gain} if gain is not None else {}))
    )
    check_outputs(
        {"--mcap": mcap, "--rrd": rrd, "--csv": csv, "--record": record},
        (selection, input if input != "gamepad" else None, database, mapping),
    )
    if paper:
        if timing is Timing.demonstrated:
            raise PlaybackError(
                "--paper plays the database's timing",
                field="--timing",
                hint="drop --timing demonstrated or --paper",
            )
        timing = Timing.database
    sinks = list(rerun or [])
    serve = "serve" in sinks
    connect = next((u.removeprefix("connect=") for u in sinks if u != "serve"), None)
    report = play_selection(
        selection,
        input,
        rrd=rrd,
        mcap=mcap,
        database=database,
        mapping=chosen,
        record=record,
        serve=serve,
        connect=connect,
        csv=csv,
        duration_s=duration,
        interface=interface,
        speed_m_s=speed,
        foxglove=foxglove,
        compression=compression.value,
        timing=timing.value,
        ros2=link,
        paper=paper,
    )
    payload = report.to_dict()
    payload["executions"] = payload.pop("execution_details")
    payload["warnings"] = _play_warnings(report)
    for warning in payload["warnings"]:
        _note(f"warning: {warning}")
    _emit(
        as_json,
        payload,
        [
            f"played {report.n_executions} movement(s), {report.samples} samples; hand error p95 "
            f"{report.hand_error_p95_m * 1e3:.2f} mm; joint limit violation "
            f"{report.max_joint_limit_violation_rad}"
            + ("; interrupted" if report.interrupted else ""),
            f"wrote {', '.join(str(p) for p in (rrd, mcap, csv, record) if p)}"
            + (f"; view with: rerun {rrd}" if rrd else ""),
        ],
    )
    if report.interrupted:
        _stopped()


def _play_warnings(report) -> list[str]:
    """What a session did that its user should hear of: movements the robot could not reach."""
    out = []
    for n, e in enumerate(report.executions, start=1):
        samples = len(e.ik_error_m) or 1
        if e.unreachable_samples > 0.1 * samples:
            out.append(
                f"movement {n}: {e.unreachable_samples} of {samples} samples were out of the "
                f"robot's reach (IK error up to {e.ik_error_max_m * 1e3:.0f} mm); the weights "
                "drive the hand beyond it: lower --gain, or select again"
            )
    return out


def _ros2_link(
    endpoint: str | None,
    domain: int | None,
    topic: str,
    feedback: bool | None,
    deadman: str | None,
    dry_run: bool,
    sim_namespace: str | None = None,
) -> Ros2Link | None:
    """The ROS 2 options, checked together before anything starts."""
    from ingest.rmw_zenoh import check_domain, check_endpoint
    from ingest.ros2_names import is_ros2_name
    from playback import Ros2Link

    if endpoint is None:
        for name, given in (
            ("--dry-run", dry_run),
            ("--domain", domain is not None),
            ("--deadman", deadman),
            ("--feedback", feedback is not None),
            ("--trajectory-topic", topic != TRAJECTORY_TOPIC),
            ("--sim-namespace", sim_namespace is not None),
        ):
            if given:
                raise PlaybackError(
                    "needs --ros2 ENDPOINT", field=name, hint="e.g. --ros2 tcp/127.0.0.1:7447"
                )
        return None
    for name, value in (("--trajectory-topic", topic), ("--sim-namespace", sim_namespace)):
        if value is not None and not is_ros2_name(value):
            raise PlaybackError(
                f"{value!r} is not a ROS 2 name", field=name, hint=f"e.g. {TRAJECTORY_TOPIC}"
            )
    return Ros2Link(
        check_endpoint(endpoint),
        check_domain(domain),
        topic,
        True if feedback is None else feedback,
        deadman,
        sim_namespace=sim_namespace,
    )


def _dry_run(link: Ros2Link | None, as_json: bool) -> None:
    from pipeline._play import ros2_graph

    assert link is not None
    graph = ros2_graph(link)
    lines = [f"ROS 2 graph at {link.endpoint}, domain {link.domain}: {len(graph['nodes'])} node(s)"]
    lines += [
        f"  {row['topic']} [{row['type']}] {len(row['publishers'])} publisher(s), "
        f"{len(row['subscriptions'])} subscription(s)"
        for row in graph["topics"]
    ]
    lines.append(
        f"controller on {link.trajectory_topic}: {'yes' if graph['controller'] else 'none heard'}; "
        f"robot {link.feedback_topic}: {'yes' if graph['joint_states'] else 'none heard'}"
    )
    _emit(as_json, graph, lines)


@app.command("gamepad")
@with_options(GAMEPAD_OPTIONS, panel="Watch")
def gamepad_command(
    *,
    options: dict,
    as_json: JsonOption = False,
) -> None:
    """List the gamepads SDL sees, and show one's live values: check a pad before an experiment."""
    import time

    from playback import Gamepad, list_gamepads

    pads = list_gamepads()
    watch = options["watch"]
    if watch > 0 and not pads:
        raise PlaybackError(
            "no gamepad to watch",
            field="--watch",
            hint="plug one in; 'pipeline gamepad' lists what SDL sees",
        )
    if watch <= 0 or not pads:
        _emit(
            as_json,
            {"gamepads": pads},
            [
                f"{p['index']}: {p['name']}"
                + ("" if p["game_controller"] else " (no game-controller mapping)")
                for p in pads
            ]
            or ["no gamepad found"],
        )
        return
    with Gamepad() as pad:
        start = time.perf_counter()
        while (t := time.perf_counter() - start) < watch:
            s = pad.read(t)
            down = " ".join(n for n, b in s.buttons.items() if b)
            typer.echo(
                f"\r{pad.name}: axes {' '.join(f'{a:+.2f}' for a in s.axes)}  {down:<30}",
                err=True,
                nl=False,
            )
            time.sleep(0.05)
        typer.echo("", err=True)


@app.command("review")
def review_command(
    file: Annotated[Path, typer.Argument(help="A .rrd or .mcap written by 'pipeline play'.")],
    *,
    summary: Annotated[
        bool, typer.Option("--summary", help="Print what it holds; open no viewer.")
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Open a recording in the Rerun viewer (where a display exists), or summarise it."""
    from pipeline._review import open_viewer, summarise

    info = summarise(file)
    if not summary and not as_json and open_viewer(file):
        _note(f"opened the Rerun viewer on {file}")
        return
    lines = [f"{file}: {info.kind}, time {info.time_range_s}"]
    if info.kind == "rrd":
        lines += [
            f"  {info.executed_movements} executed movement(s), {info.animated_joints} animated "
            f"joints, {info.stick_samples} stick samples, {info.preview_updates} preview updates",
            *[f"  {entity}: {rows} rows" for entity, rows in (info.entities or {}).items()],
        ]
    else:
        lines += [
            f"  {topic} ({t['type']}): {t['messages']} messages"
            for topic, t in (info.topics or {}).items()
        ]
        if info.limit_margins_rad is not None:
            m = info.limit_margins_rad
            lines.append(f"  closest to a joint limit: {m['joint']} at {m['smallest']:.3f} rad")
        if info.report is not None:
            lines.append(
                f"  hand error p95 {info.report['hand_error_p95_m'] * 1e3:.2f} mm, "
                f"{info.report['executions']} execution(s)"
            )
    if not summary and not as_json:
        lines.append("no display here: this is the summary (on a desktop, review opens the viewer)")
    _emit(as_json, info.to_dict(), lines)


# --- study ------------------------------------------------------------------------------------


def _interface_names() -> list[str]:
    """The registered interfaces' names, for --interface (loaded only when a command needs them)."""
    from playback import registered_interfaces

    return list(registered_interfaces())


def _study_interfaces() -> list[str]:
    return [*_interface_names(), "counterbalanced"]


class _StudyGroup(Group):
    """'pipeline study SELECTION.json ...' is 'pipeline study run SELECTION.json ...': the study's
    commands beside the one users type most."""

    def parse_args(self, ctx, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ctx.help_option_names:
            args = ["run", *args]
        return super().parse_args(ctx, args)


study_app = typer.Typer(
    cls=_StudyGroup,
    context_settings=CONTEXT,
    no_args_is_help=True,
    rich_markup_mode=MARKUP,
    help="Target-following trials with people or the model operator (the paper's figures 6 and 7): "
    "plan a study, run a participant, summarize or report. 'pipeline study SELECTION.json ...' is "
    "'study run'.",
)
app.add_typer(study_app, name="study")


@study_app.command("run")
@with_options(STUDY_OPTIONS, panel="Trials")
def study_command(
    selection: Annotated[
        Path, typer.Argument(help="The SELECTION.json to study.", metavar="SELECTION.json")
    ],
    *,
    interface: Annotated[
        str,
        typer.Option(
            parser=choice_parser(lambda: _study_interfaces()),
            help="A registered interface: 'spiral' (the paper's), 'direct' (the baseline), one a "
            "plugin adds; or 'counterbalanced': spiral and direct, in the order the participant's "
            "number gives (odd: spiral first), into OUT/spiral and OUT/direct.",
        ),
    ] = "spiral",
    operator: Annotated[
        str | None,
        typer.Option(
            help="'gamepad' (a person), a stick script CSV, 'model[:SEED]' (the model operator, "
            "who watches the preview), or 'model-blind[:SEED]' (a model operator judging executed "
            "movements only)."
        ),
    ] = None,
    target: Annotated[
        str | None,
        typer.Option(
            help="basis:N, modulated:SEED (a reachable modulation of the kept bases), a "
            "demonstration .mcap, or a target JSON."
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="The study folder (resumed if it exists).")
    ] = None,
    database: DatabaseOption = None,
    mapping: Annotated[
        Path | None, typer.Option(help="Stick mapping TOML for the spiral interface.")
    ] = None,
    rerun: Annotated[
        str | None, typer.Option(help="'serve': a Rerun server the viewer attaches to, live.")
    ] = None,
    plan: Annotated[
        Path | None,
        typer.Option(
            help="A plan from 'study plan': run --participant's blocks, in the plan's order, on "
            "its targets, into OUT/<interface>."
        ),
    ] = None,
    questionnaires: Annotated[
        Path | None,
        typer.Option(
            help="Answers collected on paper (CSV: participant, interface, tlx_*, sus_1..sus_10) "
            "instead of asking the NASA-TLX and SUS on the terminal after each block; a model "
            "operator answers none."
        ),
    ] = None,
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="Study only a selection made by the paper's rules ('select --paper'); trials play "
            "the database's timing either way.",
        ),
    ] = False,
    as_json: JsonOption = False,
    options: dict,
) -> None:
    """Target-following trials with a person or the model operator (the paper's figures 6 and 7);
    resumable.

    Each study says how close a perfect controller could come (the oracle); direct over 5 % is
    flagged unfair.
    """
    from pipeline._study import StudyIncomplete, StudySettings, counterbalanced, run_study
    from playback import Mapping

    trials, participant = options["trials"], options["participant"]
    if paper:
        from pipeline._play import check_paper_selection
        from pipeline._select import read_selection

        check_paper_selection(read_selection(selection), selection)
    blocks: list[tuple[str, str]] = []
    if plan is not None:
        blocks, trials, practice = _planned_blocks(plan, participant, target)
    else:
        practice = 0
    speed_m_s, scale = auto_as_none(options["speed"]), auto_as_none(options["time_scale"])
    if operator is None or (target is None and not blocks) or out is None:
        raise BatchError(
            "study needs --operator, --target (or --plan) and --out", hint="see 'pipeline study -h'"
        )
    mapping_values = Mapping.from_toml(mapping).to_dict() if mapping else None
    if not blocks:
        order = counterbalanced(participant) if interface == "counterbalanced" else (interface,)
        blocks = [(name, str(target)) for name in order]
    live = operator == "gamepad"
    answers = _paper_answers(questionnaires, participant, [name for name, _ in blocks])
    reports = []
    for name, block_target in blocks:
        settings = StudySettings(
            selection=str(selection),
            interface=name,
            operator=operator,
            target=block_target,
            trials=trials + practice,
            participant=participant,
            speed_m_s=speed_m_s,
            time_scale=scale,
            mapping=mapping_values,
            practice=practice,
        )
        folder = out / name if len(blocks) > 1 else out
        if live:
            practising = f"{practice} practice + " if practice else ""
            _note(
                f"{participant}: {name} interface, {practising}{trials} trials; A executes, Back "
                "quits (resume later)"
            )
        try:
            report = run_study(
                settings,
                folder,
                database=database,
                serve=rerun == "serve",
                status=(lambda line: _note(line)) if live or not as_json else (lambda line: None),
            )
        except KeyboardInterrupt:
            _note(
                f"interrupted: the finished trials are in {folder}; run the same command to "
                "continue"
            )
            _stopped()
        except StudyIncomplete as exc:
            typer.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        reports.append(report.summary() | {"interface": name, "selection": str(selection)})
        _questionnaire_after_block(out, participant, name, answers, live)
    payload = reports[0] if len(reports) == 1 else {"studies": reports}
    _emit(as_json, payload, [_study_line(r) for r in reports])


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{value:.1%}"


def _study_line(r: dict) -> str:
    line = (
        f"{r['interface']}: {r['trials']} trials in {r['folder']}; error trials 1-5 "
        f"{_percent(r['error_first5_mean'])}, last five {_percent(r['error_last5_mean'])}; oracle "
        f"{_percent(r.get('oracle_error_rms_relative'))}"
    )
    if r.get("failed_trials"):
        line += f"; {r['failed_trials']} failed"
    if r.get("fair") is False:
        line += (
            f"; unfair: a perfect direct controller misses by {_percent(r['oracles']['direct'])} "
            "(over 5 %) at this --speed and --time-scale"
        )
    return line


def _paper_answers(
    path: Path | None, participant: str, interfaces: list[str]
) -> dict[str, dict] | None:
    """The participant's rows of a questionnaire CSV, one per block's interface, checked before any
    trial."""
    if path is None:
        return None
    from pipeline._questionnaires import read_answers

    mine = {r["interface"]: r for r in read_answers(path) if r["participant"] == participant}
    missing = [name for name in interfaces if name not in mine]
    if missing:
        raise BatchError(
            f"no answers for {participant} on {', '.join(missing)}",
            path=path,
            hint="add a row per participant and interface",
        )
    return mine


def _questionnaire_after_block(
    out: Path, participant: str, interface: str, answers: dict[str, dict] | None, live: bool
) -> None:
    """Store the block's NASA-TLX and SUS: from the paper answers, or asked on the terminal after a
    person's block (a model operator or a stick script answers none)."""
    from pipeline._questionnaires import ask, read_stored, store

    if answers is not None:
        store(out, [answers[interface]])
    elif live and any(
        r["participant"] == participant and r["interface"] == interface for r in read_stored(out)
    ):
        return  # answered in an earlier session of this study: a resumed block is not asked again
    elif live and sys.stdin.isatty():
        store(out, [ask(participant, interface, sys.stdin, sys.stderr)])
    elif live:
        _note(
            "questionnaires: stdin is not a terminal; give --questionnaires FILE.csv with the "
            "answers"
        )


def _planned_blocks(
    plan: Path, participant: str, target: str | None
) -> tuple[list[tuple[str, str]], int, int]:
    """A participant's (interface, target) blocks from a plan, and the plan's counted and practice
    trials."""
    from pipeline._plan import StudyPlan

    if target is not None:
        raise BatchError(
            "--target and --plan: the plan holds every block's target; give one or the other"
        )
    study_plan = StudyPlan.load(plan)
    person = study_plan.participant(participant)
    return [(b.interface, b.target) for b in person.blocks], study_plan.trials, study_plan.practice


@study_app.command("plan")
@with_options(PLAN_OPTIONS, panel="Plan")
def study_plan_command(
    selection: Annotated[
        Path,
        typer.Argument(
            help="The SELECTION.json every participant is studied on.", metavar="SELECTION.json"
        ),
    ],
    *,
    participants: Annotated[int, typer.Option(help="How many participants (P01, P02, ...).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The plan file to write (JSON).")],
    options: dict,
    power: Annotated[
        bool,
        typer.Option(
            "--power",
            help="Run the model operator as a pilot on the plan's targets and store the "
            "participants needed for 80 % power (direct against spiral).",
        ),
    ] = False,
    database: DatabaseOption = None,
    as_json: JsonOption = False,
) -> None:
    """Write a study plan: each participant's order of interfaces, a target per block, practice
    trials."""
    from pipeline._plan import make_plan, power_from_model

    interfaces = options["interfaces"]
    made = make_plan(
        selection,
        participants,
        options["trials"],
        options["practice"],
        tuple(i.strip() for i in interfaces.split(",") if i.strip()),
        options["seed"],
    )
    pilot_seeds = options["pilot_seeds"]
    if power and pilot_seeds < 2:
        raise BatchError(
            f"must be at least 2 for a paired comparison, not {pilot_seeds}", field="--pilot-seeds"
        )
    made.save(out)
    payload = made.to_dict() | {"file": str(out)}
    lines = [
        f"plan: {participants} participants, {len(made.interfaces)} interfaces, {made.practice} "
        f"practice + {made.trials} trials a block -> {out}"
    ]
    if power:
        found = power_from_model(
            made,
            out.with_name(out.stem + "-pilot"),
            seeds=pilot_seeds,
            database=database,
            status=_note if not as_json else (lambda line: None),
        )
        made.save(out, power=found)
        payload["power"] = found
        dz = found["cohens_dz"] or 0.0
        lines.append(
            f"power: the model pilot ({found['pilot_seeds']} seeds) gives d_z = {dz:.2f}; "
            f"{found['participants_needed']} participants for 80 % power (a lower bound: the "
            "model's spread is an assumption)"
        )
    _emit(as_json, payload, lines)


@study_app.command("summarize")
def study_summarize_command(
    folders: Annotated[
        list[Path],
        typer.Argument(
            help="Study folders (a counterbalanced or planned one holds one per interface).",
            metavar="DIR",
        ),
    ],
    *,
    as_json: JsonOption = False,
) -> None:
    """Per interface and per participant: blocks of five, first and last five, ratios across
    participants."""
    from pipeline._study import summarize

    info = summarize(folders)
    _emit(as_json, info, _summary_lines(info))


@study_app.command("report")
def study_report_command(
    folders: Annotated[
        list[Path], typer.Argument(help="Every participant's study folder.", metavar="DIR")
    ],
    *,
    out: Annotated[Path, typer.Option("--out", "-o", help="The report folder.")],
    as_json: JsonOption = False,
) -> None:
    """A report a lab can attach to a paper: tidy tables, stats.json (paired tests, effect sizes,
    learning) and a self-contained report.html."""
    from pipeline._report import study_report

    stats = study_report(folders, out)
    comparison = stats.get("direct_vs_spiral")
    line = f"report: {len(stats['participants'])} participants -> {out / 'report.html'}"
    if comparison:
        line += (
            f"; direct/spiral median {comparison['ratio']['median']:.2f} (n = {comparison['n']})"
        )
        if comparison["t_test"]:
            line += f", paired t p = {comparison['t_test']['p']:.3g}"
    _emit(as_json, stats, [line])


def _summary_lines(info: StudySummary) -> list[str]:
    lines = [
        f"{len(info['participants'])} participant(s); spreads across participants of their own "
        "means"
    ]
    for name, data in info["interfaces"].items():
        ci = data["last5"]["ci95"]
        interval = f" (95 % CI {ci[0]:.1%} to {ci[1]:.1%})" if ci else ""
        oracle = data["oracle_error_rms_relative"]
        lines.append(
            f"  {name}: trials 1-5 {data['first5_mean']:.1%}, last five "
            f"{data['last5_mean']:.1%}{interval}, oracle "
            f"{_percent(oracle['mean'] if oracle else None)}"
        )
    ratio = info.get("direct_over_spiral")
    if ratio:
        ci = ratio["ci95"]
        lines.append(
            f"  direct over spiral, last five: median {ratio['median']:.2f}x of {ratio['n']} "
            f"participant(s)" + (f" (95 % CI {ci[0]:.2f} to {ci[1]:.2f})" if ci else "")
        )
    if info.get("fair") is False:
        lines.append(
            "  unfair: a perfect direct controller misses by up to "
            f"{info['direct_oracle_worst']:.1%} (over 5 %)"
        )
    return lines


@app.command("figures")
@with_options(FIGURES_OPTIONS, panel="Model studies")
def figures_command(
    *,
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="Folder for fig4.png, fig6.png, fig7.png, figures.json."),
    ],
    participants: Annotated[
        list[Path] | None,
        typer.Option(help="A real participant's study folder to overlay on Fig. 6 (repeatable)."),
    ] = None,
    interface: Annotated[
        list[str] | None,
        typer.Option(
            parser=choice_parser(lambda: _interface_names()),
            help="Also study this registered interface with the model operator and draw it in Fig. "
            "6 and 7 (repeatable).",
        ),
    ] = None,
    database: DatabaseOption = None,
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="As the paper drew them: the tilt family's database and the four largest |x*| "
            "(default: the toolkit's defaults, which fit people's own spirals better).",
        ),
    ] = False,
    as_json: JsonOption = False,
    options: dict,
) -> None:
    """Regenerate the paper's figures 4, 6 and 7 with the model operator (and real participants, if
    given)."""
    from pipeline._figures import make_figures, variants

    operators, trials, workers = options["operators"], options["trials"], options["workers"]
    chosen = variants(interface or ())
    with _progress(len(chosen) * operators, "model studies") as step:
        numbers = make_figures(
            out,
            operators=operators,
            trials=trials,
            participants=participants or [],
            database=database,
            workers=workers,
            progress=step,
            paper=paper,
            interfaces=interface or (),
        )
    s = numbers["summary"]
    lines = [
        f"wrote {', '.join(numbers['files'].values())} and {out / 'figures.json'}",
        f"spiral interface (watching the preview): trials 1-5 {s['spiral_first5']:.1%}, last five "
        f"{s['spiral_last5']:.1%}; blind: last five {s['spiral_blind_last5']:.1%}",
        f"direct: last five {s['direct_last5']:.1%}, median {s['direct_over_spiral_last5']:.1f}x "
        f"the spiral's per operator; oracles: spiral {s['spiral_oracle']:.1%}, direct up to "
        f"{s['direct_oracle_worst']:.1%}",
    ]
    for name, _, _ in chosen[3:]:
        info = numbers["fig6"]["summary"]["interfaces"][name]
        lines.append(
            f"{name}: trials 1-5 {info['first5_mean']:.1%}, last five {info['last5_mean']:.1%}"
        )
    if not s["fair"]:
        lines.append("unfair: a perfect direct controller misses by more than 5 %")
    _emit(as_json, numbers, lines)


# --- demo -------------------------------------------------------------------------------------

export_app = typer.Typer(
    cls=Group,
    help="Write sessions in the formats other tools train or analyse on.",
    context_settings=CONTEXT,
    rich_markup_mode=MARKUP,
    invoke_without_command=True,
)
app.add_typer(export_app, name="export")


@export_app.callback()
def _export_root(context: typer.Context) -> None:
    """Write sessions in the formats other tools train or analyse on."""
    _help_without_a_command(context)


@export_app.command("lerobot")
def export_lerobot_command(
    sessions: Annotated[
        list[Path],
        typer.Argument(
            help="Session MCAPs ('pipeline play --mcap'), or study or demo folders holding them."
        ),
    ],
    *,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for the LeRobot dataset (format v3.0).")
    ],
    as_json: JsonOption = False,
) -> None:
    """Write sessions as a LeRobot dataset: one episode per session, a frame per tick (joints,
    sticks, hand)."""
    from pipeline._lerobot import export_lerobot, session_files

    files = session_files(sessions)
    if out.exists() and not out.is_dir():
        raise BatchError(f"{out}: is a file", field="--out", hint="name a folder for the dataset")
    if (out / "meta" / "info.json").is_file():
        raise BatchError(f"{out}: already holds a dataset", field="--out", hint="name a new folder")
    with _progress(len(files), "reading sessions") as step:
        info = export_lerobot(files, out, progress=lambda done, total: step())
    _emit(
        as_json,
        {
            "output": str(out),
            **{
                k: info[k]
                for k in ("total_episodes", "total_frames", "total_tasks", "fps", "robot_type")
            },
        },
        [
            f"wrote {out}: {info['total_episodes']} episodes, {info['total_frames']} frames at "
            f"{info['fps']} fps, {info['total_tasks']} task(s)"
        ],
    )


def _sample_names() -> list[str]:
    """The shipped samples' names, for demo --sample."""
    from pipeline._demo import samples_dir

    return sorted(p.stem for p in samples_dir().glob("spiral_*.csv"))


@app.command("demo")
def demo_command(
    *,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the outputs.")] = Path(
        "out/demo"
    ),
    sample: Annotated[
        str,
        typer.Option(
            parser=choice_parser(lambda: _sample_names()), help="Which shipped sample to use."
        ),
    ] = "spiral_a",
    paper: Annotated[
        bool,
        typer.Option(
            "--paper",
            help="The paper's path: its tilt family's database, the four largest |x*|, the "
            "database's timing.",
        ),
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """The main job: a shipped sample through ingest, select and play."""
    from pipeline._demo import run_demo

    result = run_demo(out, sample=sample, progress=_note, paper=paper)
    _emit(
        as_json,
        result.to_dict(),
        [
            f"demo: {result.sample} -> {result.nnz} bases non-zero, kept {result.selected}, "
            f"reconstruction error {result.relative_error_topk:.1%} with those "
            f"{len(result.selected)} ({result.rules}); hand error p95 "
            f"{result.hand_error_p95_m * 1e3:.2f} mm",
            *[f"  {name}: {path}" for name, path in result.files.items()],
            f"open the recording with: {_rerun_command()} {result.files['playback.rrd']}",
        ],
    )


def _rerun_command() -> str:
    """How to start the viewer installed beside this Python: `rerun` when its folder is on PATH (an
    activated environment), else its path (`make demo` runs the environment without activating
    it)."""
    import shutil

    beside = Path(sys.executable).parent / "rerun"
    if not beside.exists() or shutil.which("rerun") == str(beside):
        return "rerun"
    try:
        return str(beside.relative_to(Path.cwd()))
    except ValueError:
        return str(beside)


def _usage_line(exc: Exception) -> str:
    """A parser error as one line: the option, what is wrong, where to look."""
    ctx = getattr(exc, "ctx", None)
    command = ctx.command_path if ctx is not None else "pipeline"
    text = exc.format_message() if hasattr(exc, "format_message") else str(exc)
    message = " ".join(text.split()).replace("Value error, ", "").rstrip(".")
    return printable(f"error: {message}; see '{command} -h'")


OPTIONAL_VALUES = {"--foxglove": str(FOXGLOVE_PORT)}  # options whose value may be left out: [PORT]


GLOBAL_FLAGS = {"-q", "--quiet", "--verbose"} | {"-" + "v" * n for n in range(1, 4)}


def _global_flags_first(args: list[str]) -> list[str]:
    """``-v`` and ``-q`` are taken anywhere before ``--``, as most tools take them: moved ahead of
    the subcommand, where click looks for them. No subcommand has an option of its own with these
    names."""
    end = args.index("--") if "--" in args else len(args)
    flags = [a for a in args[:end] if a in GLOBAL_FLAGS]
    return flags + [a for a in args[:end] if a not in GLOBAL_FLAGS] + args[end:]


def _optional_values(args: list[str]) -> list[str]:
    """``--foxglove`` alone means ``--foxglove 8765`` (click has no option with an optional
    value)."""
    out = []
    for i, arg in enumerate(args):
        out.append(arg)
        following = args[i + 1] if i + 1 < len(args) else None
        if arg in OPTIONAL_VALUES and (following is None or following.startswith("-")):
            out.append(OPTIONAL_VALUES[arg])
    return out


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler, ``timeout``, ``kill``): stopped as Ctrl-C stops a command, files
    completed or their temporary files removed, but exit 143 as a shell expects."""


_SIGNALLED: list[int] = []  # SIGTERM seen: an interrupted command exits 143, not 130


def _on_sigterm(signum, frame) -> None:
    _SIGNALLED.append(signum)
    raise Terminated()


_HELD: list[type[KeyboardInterrupt]] = []  # a stop that landed where it could not be raised


def _raise_held(signum, frame) -> None:
    import signal

    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    raise _HELD.pop()()


def _redeliver(unraisable) -> None:
    """Stop the command when its signal landed where Python cannot raise (a weakref callback, a
    ``__del__``, an import lock's cleanup), instead of printing "Exception ignored" and going on.

    The stop is raised again a moment later, from an alarm: raised inside this hook it would be
    ignored in turn. If the alarm lands in such a place too, this hook sets another."""
    import signal

    stop = unraisable.exc_value
    alarm = signal.getsignal(signal.SIGALRM)
    if not isinstance(stop, KeyboardInterrupt) or alarm not in (signal.SIG_DFL, _raise_held):
        sys.__unraisablehook__(unraisable)
        return
    _HELD[:] = [type(stop)]
    signal.signal(signal.SIGALRM, _raise_held)
    signal.setitimer(signal.ITIMER_REAL, 0.001)


class _ArrowLeavesSignals:
    """An import hook: pyarrow, once imported, leaves SIGINT and SIGTERM to Python's handlers.

    pyarrow swaps in its own handlers while it reads a CSV, to cancel the read, and can lose a
    signal that lands there (18 and 26 both do): a batch then ran to its end after Ctrl-C. Python's
    own handler raises once the read returns (a part of at most 64 MB). Turned off as pyarrow
    loads, so that a command that never reads a table does not pay for importing it."""

    def find_spec(self, name, path, target=None):
        if name != "pyarrow.lib":
            return None
        import importlib.util

        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _ThenQuiet(spec.loader)
        return spec


class _ThenQuiet:
    """A loader that runs pyarrow.lib's own, then turns its signal handling off."""

    def __init__(self, loader) -> None:
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        self.loader.exec_module(module)
        module.__loader__ = module.__spec__.loader = self.loader  # as if loaded without the hook
        module.enable_signal_handlers(False)


def _install_signal_handlers() -> None:
    """SIGTERM stops a command as Ctrl-C does (exit 143), wherever in Python it lands."""
    import atexit
    import signal

    signal.signal(signal.SIGTERM, _on_sigterm)
    sys.unraisablehook = _redeliver
    if "pyarrow.lib" in sys.modules:
        sys.modules["pyarrow.lib"].enable_signal_handlers(False)
    else:
        sys.meta_path.insert(0, _ArrowLeavesSignals())
    # a command that ends before a held stop's alarm (see _redeliver) must not then die of it
    atexit.register(signal.setitimer, signal.ITIMER_REAL, 0)


def _interrupted_code() -> int:
    """Exit code of a command stopped part way: 143 after SIGTERM, 130 after Ctrl-C."""
    return 143 if _SIGNALLED else 130


def _stopped() -> None:
    """End a command that Ctrl-C or SIGTERM stopped part way (its files complete): one word, then
    its code.

    The interpreter is not torn down: a native library's thread caught mid-call by the signal can
    abort the process during finalisation (exit 134 instead of 143), and every file is already
    complete or removed."""
    typer.echo("terminated" if _SIGNALLED else "interrupted", err=True)
    for stream in (sys.stdout, sys.stderr):
        with suppress(OSError, ValueError):  # a closed pipe: nothing more can be said
            stream.flush()
    logging.shutdown()
    os._exit(_interrupted_code())


# sysexits' EX_IOERR: the machine refused (a full disk, a size limit, a read-only mount)
MACHINE_FAULT = 74
_FAULT_HINTS = {
    errno.ENOSPC: "free some space, or write elsewhere",
    errno.EDQUOT: "free some of your quota, or write elsewhere",
    errno.EFBIG: "the file-size limit (ulimit -f) is below what this writes; raise it",
    errno.EROFS: "the file system is read-only; write elsewhere",
    errno.ENAMETOOLONG: "shorten the name",
    errno.EACCES: "no permission; write elsewhere",
    errno.EPERM: "not permitted; write elsewhere",
    errno.EMFILE: "too many open files; raise ulimit -n",
}


def _machine_fault(exc: BaseException) -> str | None:
    """One line for a fault of the machine (what the OS refused, and where), or None for anything
    else."""
    if isinstance(exc, MemoryError):
        return "out of memory; close other programs, or give the command less at once"
    if isinstance(exc, OSError) and exc.errno in _FAULT_HINTS:
        where = printable(os.fsdecode(exc.filename)) + ": " if exc.filename else ""
        return f"{where}{exc.strerror or os.strerror(exc.errno)}; {_FAULT_HINTS[exc.errno]}"
    return None


def main() -> None:
    """Entry point: bad input of any kind becomes one line on stderr and exit code 2.

    Click runs without its standalone mode so that its usage errors (a typo
    in a choice, a missing option) are said in one line like the toolkit's
    own; Ctrl-C exits 130, SIGTERM 143; what the machine refuses (a full disk,
    a size limit, a read-only mount, a name too long, no memory) is one line
    and exit 74, once every temporary file is gone. Anything else is a bug:
    exit 1 with its traceback.
    """
    _install_signal_handlers()
    try:
        code = app(
            args=_optional_values(_global_flags_first(sys.argv[1:])),
            prog_name="pipeline",
            standalone_mode=False,
        )
    except INPUT_ERRORS as exc:
        typer.echo(f"error: {_as_typed(str(exc))}", err=True)
        sys.exit(2)
    except typer.Exit as exc:  # --help, --version
        sys.exit(exc.exit_code)
    except (
        Terminated,
        typer.Abort,
        KeyboardInterrupt,
    ):  # click turns a SIGTERM inside a command into Abort
        _stopped()
    except (OSError, MemoryError) as exc:
        line = _machine_fault(exc)
        if line is None:
            raise
        typer.echo(f"error: {line}", err=True)
        sys.exit(MACHINE_FAULT)
    # the parser's usage errors (typer vendors click's)
    except typer.exceptions.TyperException as exc:
        typer.echo(_usage_line(exc), err=True)
        sys.exit(getattr(exc, "exit_code", 2) or 2)
    # typer returns Ctrl-C, and SIGTERM (raised as KeyboardInterrupt), as 130 without a word
    if code == 130:
        _stopped()
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
