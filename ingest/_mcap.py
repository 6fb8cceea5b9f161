"""Demonstration files: MCAP with ROS 2 messages, readable by ROS 2 tools, Foxglove and Rerun.

Layout (documented in the README):

* ``/mocap/markers``: ``geometry_msgs/msg/PoseArray``, one message per
  recorded frame, the raw markers in the lab frame in metres (NaN where a
  marker was not seen), poses in the order of the ``labels`` metadata.
* ``/demonstration/hand``: ``nav_msgs/msg/Path``, one message, the aligned
  hand path in the robot frame (origin at the movement's start), metres,
  each pose stamped with its time on the database's grid.
* metadata ``demonstration``: ``schema_version``, ``labels``, ``quality``,
  ``provenance`` (JSON strings).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from mcap_ros2.writer import Writer

from dictionary import write_atomic  # the project's one atomic-write helper
from ingest._errors import IngestError
from ingest._types import UNIT_TO_M, Demonstration

SCHEMA_VERSION = 1
MARKERS_TOPIC = "/mocap/markers"
HAND_TOPIC = "/demonstration/hand"
_SEP = "=" * 80

_COMMON = f"""{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
{_SEP}
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"""
POSE_ARRAY = "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n" + _COMMON
PATH = f"""std_msgs/Header header
geometry_msgs/PoseStamped[] poses
{_SEP}
MSG: geometry_msgs/PoseStamped
std_msgs/Header header
Pose pose
""" + _COMMON


def _stamp(seconds: float) -> dict:
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _pose(p: np.ndarray) -> dict:
    return {"position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _write(handle, demo: Demonstration) -> None:
    writer = Writer(handle)
    recording = demo.recording
    labels: list[str] = []
    if recording is not None:
        labels = list(recording.labels)
        schema = writer.register_msgdef("geometry_msgs/msg/PoseArray", POSE_ARRAY)
        metres = recording.positions * UNIT_TO_M[recording.units]
        for t, frame in zip(recording.time_s, metres, strict=True):
            ns = int(round(t * 1e9))
            writer.write_message(MARKERS_TOPIC, schema, {
                "header": {"stamp": _stamp(t), "frame_id": "lab"}, "poses": [_pose(p) for p in frame],
            }, log_time=ns, publish_time=ns)
    schema = writer.register_msgdef("nav_msgs/msg/Path", PATH)
    writer.write_message(HAND_TOPIC, schema, {
        "header": {"stamp": _stamp(0.0), "frame_id": "robot_home"},
        "poses": [{"header": {"stamp": _stamp(t), "frame_id": "robot_home"}, "pose": _pose(p)}
                  for t, p in zip(demo.time_s, demo.trajectory, strict=True)],
    }, log_time=0, publish_time=0)
    writer.add_metadata("demonstration", {
        "schema_version": str(SCHEMA_VERSION),
        "labels": json.dumps(labels),
        "quality": json.dumps(demo.quality),
        "provenance": json.dumps(demo.provenance),
    })
    writer.finish()


def write_demonstration(path: str | Path, demo: Demonstration) -> Path:
    """Write a demonstration MCAP atomically: a failure leaves no file behind."""
    path = Path(path)
    write_atomic(path, lambda handle: _write(handle, demo))
    return path


def _stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def read_demonstration(path: str | Path) -> Demonstration:
    """Read back a demonstration MCAP written by :func:`write_demonstration` (the aligned path, losslessly)."""
    path = Path(path)
    if not path.is_file():
        raise IngestError(path, "no such file", hint="make one with 'pipeline ingest RECORDING --out FILE.mcap'")
    try:
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        messages = [m.ros_msg for m in read_ros2_messages(str(path), topics=[HAND_TOPIC])]
    except (McapError, OSError, ValueError, KeyError, EOFError) as exc:
        raise IngestError(path, f"not a readable demonstration MCAP ({type(exc).__name__}: {exc})",
                          hint="write it with 'pipeline ingest'") from None
    if "demonstration" not in meta or not messages:
        raise IngestError(path, f"no {HAND_TOPIC} path or demonstration metadata in this MCAP",
                          hint="write it with 'pipeline ingest'")
    poses = messages[-1].poses
    time_s = np.array([_stamp_seconds(p.header.stamp) for p in poses])
    trajectory = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses])
    info = meta["demonstration"]
    return Demonstration(
        time_s=time_s, trajectory=trajectory.reshape(-1, 3),
        quality=json.loads(info.get("quality", "{}")), provenance=json.loads(info.get("provenance", "{}")),
    )
