"""Playing a selection: the database's kept bases handed to playback as a scene, run in the control loop."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from dictionary import file_sha256, load_database
from pipeline._database import resolve_database
from pipeline._select import keeps_rest, read_selection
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


def scene_from_selection(record: dict, database: Path | None = None, timing: str = "database") -> PlaybackScene:
    """The kept bases, their weights and the rest of D x*, from a selection and its database.

    Parameters
    ----------
    record : dict
        A selection, as ``read_selection`` gives it.
    database : Path, optional
        Default: the selection's own database (checked against its SHA-256).
    timing : {"database", "demonstrated", "auto"}
        "database" plays the stored movements' timing; "demonstrated" the person's, from the
        selection's time warp (``select --warp dp``); "auto" the latter when there is a warp.

    Returns
    -------
    PlaybackScene
        The time base (M,) in seconds, the kept bases (k, M, 3) and the rest (M, 3) in metres from the
        hand's home, the weights (k,), the demonstration and its reconstruction (M, 3), the labels.
    """
    return _scene_and_database(record, database, timing)[0]


def resolve_timing(record: dict, timing: str) -> str:
    """ "auto" is the person's timing when the selection holds a time warp (select's default), else the
    database's; the other two are themselves."""
    if timing == "auto":
        return "database" if record.get("warp") is None else "demonstrated"
    return timing


def check_paper_selection(record: dict, path: Path) -> None:
    """--paper plays and studies only what the paper's rules selected: the k largest |x*|, no warp."""
    topk, warp = record.get("topk", "magnitude"), record.get("warp") is not None
    if topk != "magnitude" or warp:
        made = f"--topk {topk}" + (" --warp dp" if warp else "")
        raise PlaybackError(f"selected with {made}, not the paper's rules", path=path,
                            hint="select again with --paper, or drop --paper here")


def _time_base(record: dict, db, timing: str) -> np.ndarray:
    timing = resolve_timing(record, timing)
    if timing == "database":
        return db.time_s
    if record.get("warp") is None:
        raise PlaybackError("the selection has no time warp, so no demonstrated timing", field="--timing",
                            hint="select again with --warp dp, or play with --timing database")
    return np.asarray(record["warp"]["demonstration_time_s"], dtype=float)


def _scene_and_database(record: dict, database: Path | None, timing: str = "database"):
    if database is None:
        db_path = Path(record["database"])
        if not db_path.exists():
            raise PlaybackError(f"the selection's database {db_path} is gone; pass --database")
        if record.get("database_sha256") and file_sha256(db_path) != record["database_sha256"]:
            raise PlaybackError(f"{db_path} changed since the selection was made; select again or pass --database")
        db = load_database(db_path)
    else:
        db, db_path = resolve_database(database)
        if record.get("database_sha256") and file_sha256(db_path) != record["database_sha256"]:
            logger.warning("%s is not the database the selection was made with (%s); its weights may not fit "
                           "these bases: select again with it", db_path, record["database"])
    x = np.asarray(record["x_star"], dtype=float)
    if x.shape != (db.n_bases,):
        raise PlaybackError(f"the selection has {x.size} weights, the database {db.n_bases} bases",
                            field="x_star", hint="select again with this database")
    if len(record["demonstration"]) != db.n_samples:
        raise PlaybackError(f"the selection's demonstration has {len(record['demonstration'])} samples, the "
                            f"database {db.n_samples}", field="demonstration", hint="select again with this database")
    selected = np.asarray(record["selected"], dtype=int)
    weights = np.asarray(record["weights"], dtype=float)
    # The paper's rule modulates the kept bases over the rest of x*; a refit rule's k bases are the interface.
    others = x.copy() if keeps_rest(record) else 0.0 * x
    others[selected] = 0.0
    return PlaybackScene(
        time_s=_time_base(record, db, timing), bases=db.trajectories[selected], weights=weights,
        rest=np.tensordot(others, db.trajectories, axes=1),
        demonstration=np.asarray(record["demonstration"], dtype=float),
        reconstruction=np.tensordot(x, db.trajectories, axes=1),
        labels=[db.labels()[i] for i in selected],
    ), db


def open_device(source: Path | str, record: Path | None = None):
    """The input device for ``--input``: "gamepad" (a live pad) or a stick script; wrapped in a recorder if asked."""
    pad = Gamepad() if str(source) == "gamepad" else ScriptedSticks(Path(source))
    return RecordingPad(pad, record) if record is not None else pad


def play_selection(selection: Path, sticks: Path | str, *, rrd: Path | None, mcap: Path, database: Path | None = None,
                   mapping: Mapping | None = None, record: Path | None = None, interface: str = "spiral",
                   speed_m_s: float = DEFAULT_SPEED_M_S, serve: bool = False, connect: str | None = None,
                   csv: Path | None = None,
                   duration_s: float | None = None, foxglove: int | None = None,
                   compression: str = "lz4", timing: str = "auto", ros2: Ros2Link | None = None) -> SessionReport:
    """Play a selection with a stick script or a live pad on the simulated robot, and log the session.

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

    Returns
    -------
    SessionReport
        Ticks, executions, hand error (metres), joint-limit violation (radians), pacing and files.
    """
    chosen_record = read_selection(selection)
    timing = resolve_timing(chosen_record, timing)
    scene, db = _scene_and_database(chosen_record, database, timing)
    robot = Robot.from_database(db)  # the robot the database was built on, never a default
    chosen = make_interface(interface, scene, mapping=mapping, speed_m_s=speed_m_s)
    settings = {"selection": str(selection), "input": str(sticks), "database": str(database) if database else None,
                "timing": timing}
    sinks = SessionSinks(mcap=mcap, rrd=rrd, serve=serve, connect=connect, csv=csv, foxglove=foxglove,
                         compression=compression, ros2=ros2)
    with open_device(sticks, record) as pad:
        return ControlLoop(robot, chosen, pad, sinks, duration_s=duration_s, settings=settings).run()


def ros2_graph(link: Ros2Link, wait_s: float = 1.0) -> dict:
    """``play --ros2 ... --dry-run``: join the graph, wait for discovery, and say what is there; nothing is
    published but this node's own liveliness token.

    Returns the nodes, each topic with its type and its publishers' and subscriptions' nodes, and whether
    a controller listens on the trajectory topic and the robot publishes its joint states.
    """
    import time

    from ingest.rmw_zenoh import NODE, PUBLISHER, SUBSCRIPTION, Ros2Node

    with Ros2Node(link.endpoint, link.domain, name="spiralkit_dry_run") as node:
        time.sleep(wait_s)  # liveliness tokens of the graph arrive as the router forwards them
        entities = [e for e in node.graph() if e.zid != node.zid]
    topics: dict[str, dict] = {}
    for e in entities:
        if e.kind in (PUBLISHER, SUBSCRIPTION) and e.topic:
            row = topics.setdefault(e.topic, {"topic": e.topic, "type": e.type_name, "publishers": [],
                                              "subscriptions": []})
            row["publishers" if e.kind == PUBLISHER else "subscriptions"].append(e.node_name)
    return {"endpoint": link.endpoint, "domain": link.domain,
            "nodes": sorted({e.node_name for e in entities if e.kind == NODE}),
            "topics": [topics[t] for t in sorted(topics)],
            "controller": bool(topics.get(link.trajectory_topic, {}).get("subscriptions")),
            "joint_states": bool(topics.get(link.feedback_topic, {}).get("publishers"))}
