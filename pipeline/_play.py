"""Playing a selection: the database's kept bases handed to playback as a scene, run in the control
loop."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TypedDict

import numpy as np

from dictionary import MovementDatabase, SelectionFile, file_sha256, load_database
from pipeline._database import resolve_database
from pipeline._select import read_selection
from playback import (
    ControlLoop,
    Gamepad,
    Mapping,
    PlaybackError,
    PlaybackScene,
    RecordingPad,
    Robot,
    Ros2Link,
    ScriptedSticks,
    SessionReport,
    SessionSinks,
    make_interface,
)
from playback.interfaces.direct import DEFAULT_SPEED_M_S

logger = logging.getLogger(__name__)

TIMINGS = ("auto", "database", "demonstrated")


def scene_from_selection(
    selection: SelectionFile, database: Path | None = None, timing: str = "database"
) -> PlaybackScene:
    """The kept bases, their weights and the rest of D x*, from a selection and its database.

    Parameters
    ----------
    selection : SelectionFile
        A checked selection (``SelectionFile.load``).
    database : Path, optional
        Default: the selection's own database (checked against its SHA-256).
    timing : {"database", "demonstrated", "auto"}
        "database" plays the stored movements' timing; "demonstrated" the person's, from the
        selection's time warp (``select --warp dp``); "auto" the latter when there is a warp.

    Returns
    -------
    PlaybackScene
        The time base (M,) in seconds, the kept bases (k, M, 3) and the rest (M, 3) in metres from
        the hand's home, the weights (k,), the demonstration and its reconstruction (M, 3), the
        labels.
    """
    return scene_and_database(selection, database, timing)[0]


def resolve_timing(selection: SelectionFile, timing: str) -> str:
    """ "auto" is the person's timing when the selection holds a time warp (select's default), else
    the database's; the other two are themselves."""
    if timing == "auto":
        return "database" if selection.warp_time_s is None else "demonstrated"
    return timing


def check_paper_selection(selection: SelectionFile, path: Path) -> None:
    """--paper plays and studies only what the paper's rules selected: the k largest |x*|, no
    warp."""
    topk, warp = selection.topk, selection.warp_time_s is not None
    if topk != "magnitude" or warp:
        made = f"--topk {topk}" + (" --warp dp" if warp else "")
        raise PlaybackError(
            f"selected with {made}, not the paper's rules",
            path=path,
            hint="select again with --paper, or drop --paper here",
        )


def _time_base(selection: SelectionFile, db, timing: str) -> np.ndarray:
    timing = resolve_timing(selection, timing)
    if timing == "database":
        return db.time_s
    if selection.warp_time_s is None:
        raise PlaybackError(
            "the selection has no time warp, so no demonstrated timing",
            field="--timing",
            hint="select again with --warp dp, or play with --timing database",
        )
    return selection.warp_time_s


def scene_and_database(
    selection: SelectionFile, database: Path | None, timing: str = "database"
) -> tuple[PlaybackScene, MovementDatabase]:
    """The selection's scene and its database: the one it names (checked against its SHA-256), or
    ``database``; the file's own fields were checked when it was read, this checks it against the
    bases.

    Parameters
    ----------
    selection : SelectionFile
    database : Path, optional
    timing : {"database", "demonstrated", "auto"}

    Returns
    -------
    (PlaybackScene, MovementDatabase)
    """
    if database is None:
        db_path = selection.database
        if not db_path.exists():
            raise PlaybackError(f"the selection's database {db_path} is gone; pass --database")
        if selection.database_sha256 and file_sha256(db_path) != selection.database_sha256:
            raise PlaybackError(
                f"{db_path} changed since the selection was made; select again or pass --database"
            )
        db = load_database(db_path)
    else:
        db, db_path = resolve_database(database)
        if selection.database_sha256 and file_sha256(db_path) != selection.database_sha256:
            logger.warning(
                "%s is not the database the selection was made with (%s); its weights may not fit "
                "these bases: select again with it",
                db_path,
                selection.record["database"],
            )
    x = selection.x_star
    if x.shape != (db.n_bases,):
        raise PlaybackError(
            f"the selection has {x.size} weights, the database {db.n_bases} bases",
            field="x_star",
            hint="select again with this database",
        )
    if len(selection.demonstration) != db.n_samples:
        raise PlaybackError(
            f"the selection's demonstration has {len(selection.demonstration)} samples, the "
            f"database {db.n_samples}",
            field="demonstration",
            hint="select again with this database",
        )
    selected = np.asarray(selection.selected, dtype=int)
    # The paper's rule modulates the kept bases over the rest of x*; a refit rule's k bases are the
    # interface.
    others = x.copy() if selection.keeps_rest else 0.0 * x
    others[selected] = 0.0
    return PlaybackScene(
        time_s=_time_base(selection, db, timing),
        bases=db.trajectories[selected],
        weights=selection.weights,
        rest=np.tensordot(others, db.trajectories, axes=1),
        demonstration=selection.demonstration,
        reconstruction=np.tensordot(x, db.trajectories, axes=1),
        labels=[db.labels()[i] for i in selected],
    ), db


def open_device(source: Path | str, record: Path | None = None):
    """The input device for ``--input``: "gamepad" (a live pad) or a stick script; wrapped in a
    recorder if asked."""
    pad = Gamepad() if str(source) == "gamepad" else ScriptedSticks(Path(source))
    return RecordingPad(pad, record) if record is not None else pad


def play_selection(
    selection: Path,
    sticks: Path | str,
    *,
    rrd: Path | None,
    mcap: Path,
    database: Path | None = None,
    mapping: Mapping | None = None,
    record: Path | None = None,
    interface: str = "spiral",
    speed_m_s: float = DEFAULT_SPEED_M_S,
    serve: bool = False,
    connect: str | None = None,
    csv: Path | None = None,
    duration_s: float | None = None,
    foxglove: int | None = None,
    compression: str = "lz4",
    timing: str = "auto",
    ros2: Ros2Link | None = None,
    paper: bool = False,
) -> SessionReport:
    """Play a selection with a stick script or a live pad on the simulated robot, and log the
    session.

    Parameters
    ----------
    selection : Path
        A SELECTION.json.
    sticks : Path or "gamepad"
        A stick script (CSV) or a live pad.
    rrd, mcap : Path
        The Rerun recording (None: none) and the session MCAP.
    database : Path, optional
        Default: the selection's own.
    mapping : Mapping, optional
        How the sticks modulate the weights (gain, deadzone, clamp).
    record : Path, optional
        Where to write what the pad did, as a stick script that replays the session exactly.
    interface : str
        A registered interface (``playback.INTERFACES``): "spiral" (the paper's: sticks modulate the
        kept weights) or "direct" (the baseline: sticks move the hand).
    speed_m_s : float
        Direct interface: hand speed at full deflection, m/s.
    serve, connect : bool, str
        Also stream to Rerun: a gRPC server, or a viewer's URL.
    csv : Path, optional
        The executed joint trajectories as CSV.
    duration_s : float, optional
        Stop a live session after this long.
    foxglove : int, optional
        A port to serve the session on, live, over the Foxglove WebSocket protocol.
    compression : {"lz4", "zstd", "none"}
        Of the session MCAP's chunks.
    timing : {"auto", "database", "demonstrated"}
        "database": the stored movements' timing; "demonstrated": the selection's time warp; "auto"
        (the default): demonstrated when the selection holds a warp, else the database's.
    ros2 : Ros2Link, optional
        A ROS 2 graph to join over Zenoh: the session's topics published, the robot commanded.
    paper : bool
        Play only a selection the paper's rules made (``check_paper_selection``), refused before
        anything is written.

    Returns
    -------
    SessionReport
        Ticks, executions, hand error (metres), joint-limit violation (radians), pacing and files.
    """
    chosen = read_selection(selection)
    if paper:
        check_paper_selection(chosen, selection)
    timing = resolve_timing(chosen, timing)
    scene, db = scene_and_database(chosen, database, timing)
    robot = Robot.from_database(db)  # the robot the database was built on, never a default
    made = make_interface(interface, scene, mapping=mapping, speed_m_s=speed_m_s)
    settings = {
        "selection": str(selection),
        "input": str(sticks),
        "database": str(database) if database else None,
        "timing": timing,
    }
    sinks = SessionSinks(
        mcap=mcap,
        rrd=rrd,
        serve=serve,
        connect=connect,
        csv=csv,
        foxglove=foxglove,
        compression=compression,
        ros2=ros2,
    )
    with open_device(sticks, record) as pad:
        return ControlLoop(robot, made, pad, sinks, duration_s=duration_s, settings=settings).run()


class GraphTopic(TypedDict):
    """One topic of a ROS 2 graph: its type, and the nodes that publish and subscribe to it."""

    topic: str
    type: str | None
    publishers: list[str]
    subscriptions: list[str]


class Ros2Graph(TypedDict):
    """What ``play --ros2 ... --dry-run`` found on the graph."""

    endpoint: str
    domain: int
    nodes: list[str]
    topics: list[GraphTopic]
    controller: bool  # something subscribes to the trajectory topic
    joint_states: bool  # something publishes the feedback topic


def ros2_graph(link: Ros2Link, wait_s: float = 1.0) -> Ros2Graph:
    """``play --ros2 ... --dry-run``: join the graph, wait for discovery, and say what is there;
    nothing is published but this node's own liveliness token.

    Returns the nodes, each topic with its type and its publishers' and subscriptions' nodes, and
    whether a controller listens on the trajectory topic and the robot publishes its joint states.
    """
    import time

    from ingest.rmw_zenoh import NODE, PUBLISHER, SUBSCRIPTION, Ros2Node

    with Ros2Node(link.endpoint, link.domain, name="spiralkit_dry_run") as node:
        time.sleep(wait_s)  # liveliness tokens of the graph arrive as the router forwards them
        entities = [e for e in node.graph() if e.zid != node.zid]
    topics: dict[str, GraphTopic] = {}
    for e in entities:
        if e.kind in (PUBLISHER, SUBSCRIPTION) and e.topic:
            row = topics.setdefault(
                e.topic,
                {"topic": e.topic, "type": e.type_name, "publishers": [], "subscriptions": []},
            )
            row["publishers" if e.kind == PUBLISHER else "subscriptions"].append(e.node_name)
    return {
        "endpoint": link.endpoint,
        "domain": link.domain,
        "nodes": sorted({e.node_name for e in entities if e.kind == NODE}),
        "topics": [topics[t] for t in sorted(topics)],
        "controller": link.trajectory_topic in topics
        and bool(topics[link.trajectory_topic]["subscriptions"]),
        "joint_states": link.feedback_topic in topics
        and bool(topics[link.feedback_topic]["publishers"]),
    }
