"""What a recording holds, without a viewer: entities and series of an .rrd, topics and limits of an
.mcap."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections import defaultdict
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from playback import PlaybackError, Robot, load_robot


@dataclass(frozen=True)
class ReviewSummary:
    """What a recording holds, read without a viewer (``pipeline review --summary``).

    Attributes
    ----------
    file : str
    kind : {"rrd", "mcap"}
    time_range_s : list of float or None
        [first, last] logged time, seconds; None for a recording with no timed data.
    executed_movements : int
    entities : dict of str to int, optional
        A Rerun recording's entity paths and their rows.
    animated_joints, stick_samples, preview_updates : int, optional
        A Rerun recording's joints, stick samples and preview updates.
    topics : dict, optional
        An MCAP's topics: each one's type and message count.
    limit_margins_rad : LimitMargins, optional
        How close the joint states came to a position limit: the smallest margin (radians; negative
        beyond it), its joint, and every joint's.
    settings, report, robot : dict, optional
        A session MCAP's stored settings, its report and the robot it was played on.
    """

    file: str
    kind: str
    time_range_s: list[float] | None
    executed_movements: int
    entities: dict[str, int] | None = None
    animated_joints: int | None = None
    stick_samples: int | None = None
    preview_updates: int | None = None
    topics: dict[str, dict] | None = None
    limit_margins_rad: LimitMargins | None = None
    settings: dict | None = None
    report: dict | None = None
    robot: dict | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``review --json`` prints: the fields this kind of file has."""
        always = ("file", "kind", "time_range_s", "executed_movements")
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name in always or getattr(self, f.name) is not None
        }


def _rrd_summary(path: Path) -> ReviewSummary:
    from rerun.chunk import RrdReader

    rows: dict[str, int] = defaultdict(int)
    start, stop = np.inf, -np.inf
    try:
        for chunk in RrdReader(str(path)).stream():
            if chunk.entity_path.startswith("/__"):
                continue
            rows[chunk.entity_path] += chunk.num_rows
            if "time" in chunk.timeline_names and not chunk.is_static:
                batch = chunk.to_record_batch()
                times = (
                    batch.column(batch.schema.names.index("time"))
                    .cast("int64")
                    .to_numpy(zero_copy_only=False)
                )
                if len(times):
                    start, stop = min(start, times.min() * 1e-9), max(stop, times.max() * 1e-9)
    except Exception as exc:  # the reader raises its own types for a damaged file
        raise PlaybackError(
            f"{path}: not a readable Rerun recording ({type(exc).__name__}: {exc})"
        ) from None
    joints = sorted(e for e in rows if e.startswith("/robot/joints/"))
    return ReviewSummary(
        file=str(path),
        kind="rrd",
        entities=dict(sorted(rows.items())),
        time_range_s=[float(start), float(stop)] if np.isfinite(start) else None,
        executed_movements=rows.get("/executed", 0),
        animated_joints=len(joints),
        stick_samples=rows.get("/sticks/axis0", 0),
        preview_updates=rows.get("/preview", 0),
    )


def _mcap_summary(path: Path) -> ReviewSummary:
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    try:
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            summary = reader.get_summary()
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        if summary is None or summary.statistics is None:
            raise ValueError("no summary section with statistics")
        counts = summary.statistics.channel_message_counts
        topics: dict[str, dict] = {
            c.topic: {
                "type": summary.schemas[c.schema_id].name,
                "messages": int(counts.get(c.id, 0)),
            }
            for c in summary.channels.values()
        }
        states = [m.ros_msg for m in read_ros2_messages(str(path), topics=["/joint_states"])]
    except Exception as exc:  # mcap raises several unrelated types for a damaged file
        raise PlaybackError(
            f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})"
        ) from None
    stats = summary.statistics
    stored = {
        name: {k: json.loads(v) for k, v in values.items()}
        for name, values in meta.items()
        if name in ("settings", "report", "robot")
    }
    robot = Robot.from_metadata(stored["robot"]) if "robot" in stored else load_robot()
    return ReviewSummary(
        file=str(path),
        kind="mcap",
        topics=topics,
        time_range_s=[stats.message_start_time * 1e-9, stats.message_end_time * 1e-9],
        executed_movements=int(topics.get("/joint_trajectory", {}).get("messages", 0)),
        limit_margins_rad=_margins(states, robot) if states else None,
        settings=stored.get("settings"),
        report=stored.get("report"),
        robot={"name": robot.name, "sha256": robot.sha256(), "joints": len(robot.joints)}
        if "robot" in stored
        else None,
    )


class LimitMargins(TypedDict):
    """How close a recording's joints came to their position limits, radians (negative: beyond)."""

    smallest: float
    joint: str
    per_joint: dict[str, float]


def _margins(states, robot: Robot) -> LimitMargins:
    """Per joint, how close the recording came to a position limit (negative: beyond it)."""
    names = list(states[0].name)
    columns = [c for c, name in enumerate(names) if name in robot.joint_names]
    index = [robot.joint_names.index(names[c]) for c in columns]
    q = np.array([s.position for s in states])[:, columns]
    margin = np.minimum(q - robot.lower[index], robot.upper[index] - q).min(axis=0)
    closest = int(np.argmin(margin))
    return {
        "smallest": float(margin[closest]),
        "joint": robot.joint_names[index[closest]],
        "per_joint": {robot.joint_names[i]: float(m) for i, m in zip(index, margin, strict=True)},
    }


def summarise(path: Path) -> ReviewSummary:
    """What a recording holds, without a viewer.

    Parameters
    ----------
    path : Path
        A Rerun .rrd or a session/demonstration .mcap written by the toolkit.

    Returns
    -------
    ReviewSummary
        The file's kind, its time span, its entities or topics with their counts, and the session's
        report when it has one; ``to_dict()`` gives its JSON.
    """
    path = Path(path)
    if not path.is_file():
        raise PlaybackError(
            f"{path}: no such file; review takes a .rrd or .mcap written by 'pipeline play'"
        )
    suffix = path.suffix.lower()
    if suffix == ".rrd":
        return _rrd_summary(path)
    if suffix == ".mcap":
        return _mcap_summary(path)
    raise PlaybackError(f"{path}: review takes a .rrd or .mcap file")


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(path: Path) -> bool:
    """Start the Rerun viewer on the file where a display exists; False where it cannot."""
    viewer = shutil.which("rerun")
    if not (has_display() and viewer):
        return False
    subprocess.Popen([viewer, str(path)])
    return True


def hand_paths(path: Path) -> list[tuple[float, np.ndarray]]:
    """The measured hand path of each movement in a session MCAP (``/hand/executed``): (end time,
    (n, 3)), relative to the hand's home, as the study and the database measure movements."""
    from mcap_ros2.reader import read_ros2_messages

    from playback import HandChain

    home = HandChain(session_robot(path)).home()
    out = []
    for m in read_ros2_messages(str(path), topics=["/hand/executed"]):
        points = np.array(
            [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in m.ros_msg.poses]
        )
        out.append((m.log_time_ns * 1e-9, points.reshape(-1, 3) - home))
    return out


def session_robot(path: Path) -> Robot:
    """The robot a session MCAP says it played (its ``robot`` metadata), else the default
    humanoid."""
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        meta = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
    if "robot" in meta:
        return Robot.from_metadata({k: json.loads(v) for k, v in meta["robot"].items()})
    return load_robot()
