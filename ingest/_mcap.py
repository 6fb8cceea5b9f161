"""Demonstration files: MCAP with ROS 2 messages, readable by ROS 2 tools, Foxglove and Rerun.

Layout (documented in docs/ingestion.md):

* ``/mocap/markers``: ``geometry_msgs/msg/PoseArray``, one message per
  recorded frame, the raw markers in the lab frame in metres (NaN where a
  marker was not seen), poses in the order of the ``labels`` metadata.
* ``/demonstration/hand``: ``nav_msgs/msg/Path``, one message, the aligned
  hand path in the robot frame (origin at the movement's start), metres,
  each pose stamped with its time on the database's grid.
* ``/mocap/markers/<label>``: ``geometry_msgs/msg/PointStamped``, one channel
  per marker with one message, the marker in the first frame, so the labels
  survive tools that drop metadata (a rosbags conversion, a ROS 1 round trip).
* ``/tf_static``: ``lab`` -> ``robot_home`` (where the aligned path starts, axes
  as ``--axes`` maps them; scaling is not a rigid transform, so a path scaled
  by ``--scale`` overlays its markers only at scale 1; a mirroring ``--axes``
  has no rotation and gets no such transform) and, when the robot is known,
  ``robot_home`` -> the robot's root link.
* metadata ``demonstration``: ``schema_version``, ``labels``, ``quality``,
  ``provenance`` (JSON strings; ``provenance.frame`` holds ``lab_axes``,
  ``origin_lab_m`` and ``scale``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dictionary import write_atomic  # the project's one atomic-write helper
from ingest import ros2
from ingest._errors import IngestError
from ingest._mcap_in import decoding_reader
from ingest._types import UNIT_TO_M, Demonstration
from ingest.ros2 import Ros2McapWriter

SCHEMA_VERSION = 1
MARKERS_TOPIC = "/mocap/markers"
HAND_TOPIC = "/demonstration/hand"
CHUNK_FRAMES = 10_000


def _markers(recording, start_ns: int) -> Iterator[tuple]:
    """/mocap/markers, a block of frames at a time (memory stays bounded), for ``add_blocks``."""
    ns = start_ns + np.round(recording.time_s * 1e9).astype(np.int64)
    for a in range(0, recording.n_frames, CHUNK_FRAMES):
        b = min(a + CHUNK_FRAMES, recording.n_frames)
        metres = recording.positions[a:b] * UNIT_TO_M[recording.units]
        stamps = ns[a:b] * 1e-9
        rows = ros2.pose_array_rows(stamps, metres, "lab")
        yield ns[a:b], MARKERS_TOPIC, "geometry_msgs/msg/PoseArray", rows


def _marker_channels(recording, start_ns: int) -> Iterator[tuple]:
    """A channel per marker, named by its label (made a valid ROS name), in pose order, with one
    message: where the marker is in the first frame (NaN if unseen), stamped as that frame.

    The positions stay in /mocap/markers; these channels carry the labels through tools that drop
    the metadata, and their points tie each label to its pose. A copy of every frame would triple
    the file's writing time.
    """
    metres = recording.positions[0] * UNIT_TO_M[recording.units]
    ns = start_ns + int(round(float(recording.time_s[0]) * 1e9))
    points = ros2.points_stamped(np.full(len(metres), ns * 1e-9), metres, "lab")
    for name, message in zip(_topic_names(recording.labels), points, strict=True):
        yield ros2.block(ns, f"{MARKERS_TOPIC}/{name}", "geometry_msgs/msg/PointStamped", message)


def _topic_names(labels) -> list[str]:
    """Labels as ROS name tokens (letters, digits, _; not starting with a digit), unique."""
    names: list[str] = []
    for i, label in enumerate(labels):
        name = (
            "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in str(label))
            or f"m{i}"
        )
        name = f"m{name}" if name[0].isdigit() else name
        names.append(name if name not in names else f"{name}_{i}")
    return names


def quaternion(matrix: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix: Shepperd's choice of the largest diagonal term, the
    arithmetic scipy's ``Rotation.from_matrix(m).as_quat()`` does (equal to the bit, tested), so an
    ingest need not import scipy.spatial (0.25 s)."""
    m = np.asarray(matrix, dtype=float)
    decision = np.array([m[0, 0], m[1, 1], m[2, 2], m[0, 0] + m[1, 1] + m[2, 2]])
    choice = int(np.argmax(decision))
    q = np.empty(4)
    if choice != 3:
        i = choice
        j, k = (i + 1) % 3, (i + 2) % 3
        q[i] = 1 - decision[3] + 2 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    else:
        q[:3] = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
        q[3] = 1 + decision[3]
    return q / np.linalg.norm(q)


def _static_frames(demo: Demonstration, stamp_s: float, robot_frame) -> bytes | None:
    """/tf_static: lab -> robot_home (a proper rotation only) and robot_home -> the robot's root."""
    # parent, child, translation, quaternion
    links: list[tuple[str, str, np.ndarray, np.ndarray]] = []
    frame = demo.provenance.get("frame") or {}
    axes = np.array(frame.get("lab_axes", np.zeros((3, 3))), dtype=float)
    # a mirror is no rotation; a file from before frames were kept has none
    if np.linalg.det(axes) > 0:
        links.append(
            (
                "lab",
                "robot_home",
                np.array(frame["origin_lab_m"]),
                quaternion(axes.T),
            )
        )
    if robot_frame is not None:
        root, home = robot_frame
        links.append(
            ("robot_home", root, -np.asarray(home, dtype=float), np.array([0.0, 0.0, 0.0, 1.0]))
        )
    if not links:
        return None
    parents, children, moves, turns = zip(*links, strict=True)
    return ros2.tf_messages(
        np.array([stamp_s]),
        list(parents),
        list(children),
        np.array([moves], dtype=float),
        np.array([turns], dtype=float),
    )[0]


def _movement_times(demo: Demonstration) -> np.ndarray:
    """The aligned path's samples at the movement's own times in the recording (one time base per
    file)."""
    start, stop = (
        demo.quality.segment_s if len(demo.quality.segment_s) == 2 else (0.0, demo.time_s[-1])
    )
    grid = demo.time_s - demo.time_s[0]
    return start + grid / max(grid[-1], 1e-12) * (stop - start)


def _write(handle, demo: Demonstration, compression: str, robot_frame) -> None:
    writer = Ros2McapWriter(handle, compression=compression)
    recording = demo.recording
    labels: list[str] = list(recording.labels) if recording is not None else []
    # One time base for every topic: the recording's own clock where it has one, else time since
    # its first frame.
    start_ns = int(demo.provenance.get("start_time_ns", 0))
    relative = _movement_times(demo)
    times = relative + start_ns * 1e-9
    hand = (
        start_ns + int(round(relative[0] * 1e9)),
        HAND_TOPIC,
        "nav_msgs/msg/Path",
        ros2.path(float(times[0]), "robot_home", times, demo.trajectory),
    )
    first_ns = (
        start_ns + int(round(float(recording.time_s[0]) * 1e9))
        if recording is not None
        else hand[0]
    )
    static_ns = min(first_ns, hand[0])  # the file's first instant: the frames hold from there
    static = _static_frames(demo, static_ns * 1e-9, robot_frame)
    frames = (
        [ros2.block(static_ns, "/tf_static", "tf2_msgs/msg/TFMessage", static)] if static else []
    )
    raw = (
        (_markers(recording, start_ns), _marker_channels(recording, start_ns))
        if recording is not None
        else ()
    )
    writer.add_blocks(iter(frames), *raw, iter([ros2.block(*hand)]))
    writer.metadata(
        "demonstration",
        {
            "schema_version": str(SCHEMA_VERSION),
            "labels": json.dumps(labels),
            "quality": json.dumps(demo.quality.to_dict()),
            "provenance": json.dumps(demo.provenance),
            # the path's own time grid
            "grid_duration_s": json.dumps(float(demo.time_s[-1] - demo.time_s[0])),
            # 0: stamps count from the recording's first frame
            "start_time_ns": json.dumps(start_ns),
            "start_time_source": json.dumps(demo.provenance.get("start_time_source", "none")),
        },
    )
    writer.finish()


def write_demonstration(
    path: str | Path,
    demo: Demonstration,
    *,
    compression: str = "lz4",
    robot_frame: tuple[str, np.ndarray] | None = None,
) -> Path:
    """Write a demonstration MCAP atomically: a failure leaves no file behind.

    Parameters
    ----------
    path : str or Path
    demo : Demonstration
    compression : {"lz4", "zstd", "none"}
        Of the MCAP chunks; zstd files are smaller, lz4 ones faster to write and read.
    robot_frame : (root link, hand home of shape (3,) in it, metres), optional
        Where robot_home is on the robot, for the ``robot_home`` -> root transform.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    write_atomic(path, lambda handle: _write(handle, demo, compression, robot_frame))
    return path


def _stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def read_demonstration(path: str | Path) -> Demonstration:
    """Read back a demonstration MCAP written by :func:`write_demonstration` (the aligned path,
    losslessly).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Demonstration
    """
    path = Path(path)
    if not path.is_file():
        raise IngestError(
            path, "no such file", hint="make one with 'pipeline ingest RECORDING --out FILE.mcap'"
        )
    try:
        with open(path, "rb") as handle:  # one pass: the metadata and the path from the same reader
            reader = decoding_reader(handle)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
            messages = [msg for _, _, _, msg in reader.iter_decoded_messages(topics=[HAND_TOPIC])]
    # mcap, lz4, zstd and the CDR decoder raise unrelated types on a damaged file
    except Exception as exc:
        raise IngestError(
            path,
            f"not a readable demonstration MCAP ({type(exc).__name__}: {str(exc)[:120]})",
            hint="write it with 'pipeline ingest'",
        ) from None
    if "demonstration" not in meta or not messages:
        raise IngestError(
            path,
            f"no {HAND_TOPIC} path or demonstration metadata in this MCAP",
            hint="write it with 'pipeline ingest'",
        )
    poses = messages[-1].poses
    info = meta["demonstration"]
    quality, provenance = (
        _field(path, info, "quality", dict),
        _field(path, info, "provenance", dict),
    )
    # stamped at the movement's times; the demonstration's grid is stored
    if "grid_duration_s" in info:
        duration = _field(path, info, "grid_duration_s", float)
        if not (np.isfinite(duration) and 0 < duration < 3600):
            raise IngestError(
                path,
                f"grid_duration_s {duration!r} is not a movement's duration",
                field="demonstration.grid_duration_s",
                hint="write it with 'pipeline ingest'",
            )
        time_s = np.linspace(0.0, duration, len(poses))
    else:  # written before: stamped on the grid itself
        time_s = np.array([_stamp_seconds(p.header.stamp) for p in poses])
    trajectory = np.array(
        [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses]
    )
    if not len(poses) or not np.all(np.isfinite(trajectory)):
        raise IngestError(
            path,
            f"the {HAND_TOPIC} path is empty or not finite",
            field=HAND_TOPIC,
            hint="write it with 'pipeline ingest'",
        )
    try:
        return Demonstration(
            time_s=time_s,
            trajectory=trajectory.reshape(-1, 3),
            quality=quality,
            provenance=provenance,
        )
    except (TypeError, ValueError) as exc:  # quality fields of the wrong types
        raise IngestError(
            path,
            f"demonstration metadata does not fit ({exc})",
            field="demonstration.quality",
            hint="write it with 'pipeline ingest'",
        ) from None


def _field(path: Path, info: dict, key: str, kind: type):
    """One JSON value of the demonstration metadata, of the type it must have (a missing one:
    empty)."""
    text = info.get(key, "{}" if kind is dict else "null")
    try:
        value = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise IngestError(
            path,
            f"{key} is not JSON",
            field=f"demonstration.{key}",
            hint="write it with 'pipeline ingest'",
        ) from None
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, kind):
        raise IngestError(
            path,
            f"{key} must be a JSON {'object' if kind is dict else 'number'}, not {value!r:.40}",
            field=f"demonstration.{key}",
            hint="write it with 'pipeline ingest'",
        )
    return value
