"""ROS 2 messages for MCAP files: their definitions and a small CDR encoder.

mcap-ros2-support serialises a message from nested dicts, one field at a
time in Python, which costs milliseconds for a recording's thousand frames.
The few messages the toolkit writes have simple layouts, so they are encoded
here directly (little-endian CDR, as ROS 2 writes it); tests read every file
back with mcap-ros2-support's decoder, which checks the encoding.
"""

from __future__ import annotations

import functools
import heapq
import struct
from dataclasses import dataclass
from operator import itemgetter
from typing import Literal

import numpy as np

SEP = "=" * 80
# Each message's ROS 2 Jazzy .msg text, comments and blank lines stripped (tests/data/ros2_msgs
# holds the originals, with their sources): what `ros2 interface show` gives, and what ROS 2 tools
# parse.
MSG = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "std_msgs/Float64MultiArray": "MultiArrayLayout  layout\nfloat64[]         data\n",
    "std_msgs/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseArray": "std_msgs/Header header\nPose[] poses\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/PointStamped": "std_msgs/Header header\nPoint point\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform "
    "transform\n",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
    ),
    "sensor_msgs/Joy": "std_msgs/Header header\nfloat32[] axes\nint32[] buttons\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "trajectory_msgs/JointTrajectory": (
        "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points\n"
    ),
    "trajectory_msgs/JointTrajectoryPoint": (
        "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\n"
        "float64[] effort\nbuiltin_interfaces/Duration time_from_start\n"
    ),
}
_BUILTIN = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
    "wstring",
}


def _dependencies(name: str) -> list[str]:
    """Every message ``name`` uses, depth first in field order, each once (as rosbag2 lists
    them)."""
    package = name.split("/")[0]
    seen: list[str] = []
    for line in MSG[name].splitlines():
        kind = line.split()[0].split("[")[0].split("<=")[0]
        if kind in _BUILTIN:
            continue
        full = kind if "/" in kind else f"{package}/{kind}"
        for dependency in (full, *_dependencies(full)):
            if dependency not in seen:
                seen.append(dependency)
    return seen


def _definition(name: str) -> str:
    """The ros2msg schema text of ``name``: its .msg, then each message it uses under a MSG:
    line."""
    blocks = [MSG[name]] + [f"{SEP}\nMSG: {d}\n{MSG[d]}" for d in _dependencies(name)]
    return "".join(blocks)


WRITTEN = (
    "geometry_msgs/PoseArray",
    "nav_msgs/Path",
    "sensor_msgs/JointState",
    "sensor_msgs/Joy",
    "trajectory_msgs/JointTrajectory",
    "std_msgs/String",
    "geometry_msgs/PointStamped",
    "geometry_msgs/PoseStamped",
    "tf2_msgs/TFMessage",
    "std_msgs/Float64MultiArray",
)
DEFINITIONS = {name.replace("/", "/msg/"): _definition(name) for name in WRITTEN}

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little-endian
_FOREVER = "\n    sec: 2147483647\n    nsec: 4294967295"
LATCHED_TOPICS = ("/tf_static", "/robot_description")
# The QoS rosbag2 records for a reliable, volatile publisher; the ros2 profile of MCAP asks every
# channel for its offered_qos_profiles, so that 'ros2 bag play' offers the topics as they were
# published.
OFFERED_QOS = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n"
    f"  deadline:{_FOREVER}\n  lifespan:{_FOREVER}\n  liveliness: 1\n"
    f"  liveliness_lease_duration:{_FOREVER}\n  avoid_ros_namespace_conventions: false"
)


def stamp(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a time in seconds, as builtin_interfaces/Time holds it."""
    ns = int(round(seconds * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


class CdrWriter:
    """Append CDR fields with their alignment (counted from after the encapsulation header)."""

    def __init__(self) -> None:
        self.buffer = bytearray(ENCAPSULATION)

    def align(self, size: int) -> None:
        self.buffer += b"\x00" * (-(len(self.buffer) - 4) % size)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.buffer += struct.pack("<I", value)

    def time(self, seconds: float) -> None:
        self.align(4)
        self.buffer += struct.pack("<iI", *stamp(seconds))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.uint32(len(data))
        self.buffer += data

    def header(self, seconds: float, frame_id: str) -> None:
        self.time(seconds)
        self.string(frame_id)

    def float64s(self, values: np.ndarray) -> None:
        """Consecutive float64 fields (a struct of doubles, or an array's payload)."""
        self.align(8)
        self.buffer += np.ascontiguousarray(values, dtype="<f8").tobytes()

    def float64_sequence(self, values: np.ndarray) -> None:
        self.uint32(len(values))
        if len(values):
            self.float64s(values)

    def bytes(self) -> bytes:
        return bytes(self.buffer)


def _poses(positions: np.ndarray) -> np.ndarray:
    """(n, 7) position + identity quaternion, as geometry_msgs/Pose lays them out."""
    out = np.zeros((len(positions), 7))
    out[:, :3] = positions
    out[:, 6] = 1.0
    return out


def _filled(
    template: CdrWriter, doubles: np.ndarray, times_s: np.ndarray | None = None
) -> np.ndarray:
    """Messages of one layout, encoded at once, a row of bytes each (n, size): ``template`` (the
    fields before the doubles, 8-aligned), then each row of ``doubles`` (n, m); with ``times_s``,
    each header's stamp (bytes 4-12) set to its time."""
    prefix = len(template.buffer)
    values = np.ascontiguousarray(doubles, dtype="<f8").reshape(len(doubles), -1)
    data = np.zeros((len(values), prefix + 8 * values.shape[1]), dtype=np.uint8)
    data[:, :prefix] = np.frombuffer(template.bytes(), dtype=np.uint8)
    if times_s is not None:
        ns = np.round(np.asarray(times_s, dtype=float) * 1e9).astype(np.int64)
        data[:, 4:8] = (ns // 1_000_000_000).astype("<i4")[:, None].view(np.uint8)
        data[:, 8:12] = (ns % 1_000_000_000).astype("<u4")[:, None].view(np.uint8)
    data[:, prefix:] = values.view(np.uint8)
    return data


def _rows(data: np.ndarray) -> list[bytes]:
    return [row.tobytes() for row in data]


def pose_array_rows(times_s: np.ndarray, positions: np.ndarray, frame_id: str) -> np.ndarray:
    """One PoseArray per frame, positions (n_frames, n_poses, 3), encoded at once: a row of bytes
    each, (n_frames, size).

    Every message has the same layout; only the stamp and the doubles change,
    so one template is filled by numpy.
    """
    n_frames, n_poses, _ = positions.shape
    template = CdrWriter()
    template.header(0.0, frame_id)
    template.uint32(n_poses)
    template.align(8)
    poses = np.zeros((n_frames, n_poses, 7), dtype="<f8")
    poses[..., :3] = positions
    poses[..., 6] = 1.0
    return _filled(template, poses, times_s)


def pose_arrays(times_s: np.ndarray, positions: np.ndarray, frame_id: str) -> list[bytes]:
    """One PoseArray per frame, positions (n_frames, n_poses, 3), encoded at once."""
    return _rows(pose_array_rows(times_s, positions, frame_id))


def float64_arrays(values: np.ndarray) -> list[bytes]:
    """One std_msgs/Float64MultiArray per row of values (n, m): no layout dimensions, the row as
    data."""
    template = CdrWriter()
    template.uint32(0)  # layout.dim: none
    template.uint32(0)  # layout.data_offset
    template.uint32(values.shape[1])
    template.align(8)
    return _rows(_filled(template, values))


def points_stamped(times_s: np.ndarray, positions: np.ndarray, frame_id: str) -> list[bytes]:
    """One geometry_msgs/PointStamped per time, positions (n_times, 3), from one template filled by
    numpy."""
    template = CdrWriter()
    template.header(0.0, frame_id)
    template.align(8)
    return _rows(_filled(template, positions, times_s))


@functools.lru_cache(maxsize=32)
def _path_layout(frame_id: str, n: int) -> tuple[bytes, np.ndarray, np.ndarray]:
    """A nav_msgs/Path of n poses with zero stamps and poses, and where each stamp and each pose
    begins.

    Offsets count from the buffer's start; CDR aligns from after the 4-byte encapsulation header.
    """
    name = frame_id.encode() + b"\x00"
    header = CdrWriter()
    header.header(0.0, frame_id)
    header.uint32(n)
    stamps, lengths, poses = [4], [], []
    at = len(header.buffer)
    # integers only: a long executed path is laid out in a fraction of a millisecond
    for _ in range(n):
        at += -(at - 4) % 4
        stamps.append(at)
        lengths.append(at + 8)
        at += 12 + len(name)
        at += -(at - 4) % 8
        poses.append(at)
        at += 56
    data = np.zeros(at, dtype=np.uint8)
    data[: len(header.buffer)] = np.frombuffer(header.bytes(), dtype=np.uint8)
    starts = np.array(lengths, dtype=int)
    if n:
        data[starts[:, None] + np.arange(4)] = np.frombuffer(
            struct.pack("<I", len(name)), dtype=np.uint8
        )
        data[starts[:, None] + 4 + np.arange(len(name))] = np.frombuffer(name, dtype=np.uint8)
    return data.tobytes(), np.array(stamps), np.array(poses, dtype=int)


def path(seconds: float, frame_id: str, times_s: np.ndarray, positions: np.ndarray) -> bytes:
    """nav_msgs/Path: each pose stamped with its own time.

    The layout is the same for every path of the same length and frame, so
    a template (cached) is filled by numpy: a 200-pose preview takes tens of
    microseconds, not milliseconds, and a live view can send one every tick.
    """
    positions = np.asarray(positions, dtype=float)
    template, stamp_at, pose_at = _path_layout(frame_id, len(positions))
    data = np.frombuffer(template, dtype=np.uint8).copy()
    ns = np.round(np.concatenate([[seconds], np.asarray(times_s, dtype=float)]) * 1e9).astype(
        np.int64
    )
    stamp_bytes = np.empty((len(ns), 2), dtype="<u4")
    stamp_bytes[:, 0] = (ns // 1_000_000_000).astype("<i4").view("<u4")
    stamp_bytes[:, 1] = ns % 1_000_000_000
    data[stamp_at[:, None] + np.arange(8)] = stamp_bytes.view(np.uint8).reshape(-1, 8)
    if len(positions):
        data[pose_at[:, None] + np.arange(56)] = (
            _poses(positions).astype("<f8").view(np.uint8).reshape(-1, 56)
        )
    return data.tobytes()


def string_message(text: str) -> bytes:
    """std_msgs/String."""
    w = CdrWriter()
    w.string(text)
    return w.bytes()


@functools.lru_cache(maxsize=32)
def _tf_layout(
    parents: tuple[str, ...], children: tuple[str, ...]
) -> tuple[bytes, list[int], list[int]]:
    """A TFMessage's bytes with zero stamps and doubles, and where each transform's stamp and
    doubles begin."""
    template = CdrWriter()
    template.uint32(len(parents))
    stamps, doubles = [], []
    for parent, child in zip(parents, children, strict=True):
        template.align(4)
        stamps.append(len(template.buffer))
        template.header(0.0, parent)
        template.string(child)
        template.align(8)
        doubles.append(len(template.buffer))
        template.float64s(np.zeros(7))
    return template.bytes(), stamps, doubles


def tf_messages(
    times_s: np.ndarray,
    parents: list[str],
    children: list[str],
    translations: np.ndarray,
    quaternions: np.ndarray,
) -> list[bytes]:
    """One tf2_msgs/TFMessage per time: transform j from ``parents[j]`` to ``children[j]``.

    translations (n_times, n_transforms, 3), quaternions (n_times, n_transforms, 4) as x, y, z, w.
    Every message has the same layout, so one template is written and its stamps and doubles filled
    by numpy.
    """
    template, stamps, doubles = _tf_layout(tuple(parents), tuple(children))
    n = len(times_s)
    data = np.tile(np.frombuffer(template, dtype=np.uint8), (n, 1))
    ns = np.round(np.asarray(times_s, dtype=float) * 1e9).astype(np.int64)
    sec, nsec = (ns // 1_000_000_000).astype("<i4"), (ns % 1_000_000_000).astype("<u4")
    values = np.concatenate([translations, quaternions], axis=2).astype("<f8")  # (n, J, 7)
    for j, (at, first) in enumerate(zip(stamps, doubles, strict=True)):
        data[:, at : at + 4] = sec[:, None].view(np.uint8)
        data[:, at + 4 : at + 8] = nsec[:, None].view(np.uint8)
        data[:, first : first + 56] = values[:, j].view(np.uint8).reshape(n, 56)
    return [row.tobytes() for row in data]


def joy(seconds: float, axes: np.ndarray, buttons: np.ndarray, frame_id: str = "joy") -> bytes:
    """sensor_msgs/Joy: axes as float32, buttons as int32 (NaN axes, where the pad was away, as
    0)."""
    w = CdrWriter()
    w.header(seconds, frame_id)
    w.uint32(len(axes))
    w.align(4)
    w.buffer += np.nan_to_num(np.asarray(axes, dtype="<f4"), nan=0.0).tobytes()
    w.uint32(len(buttons))
    w.buffer += np.asarray(buttons, dtype="<i4").tobytes()
    return w.bytes()


def joint_trajectory(
    seconds: float,
    names: list[str],
    times_s: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
) -> bytes:
    """trajectory_msgs/JointTrajectory: positions and velocities (by default their gradient) at each
    time from the start; a zero ``seconds`` stamp means "start on arrival" to a
    JointTrajectoryController."""
    w = CdrWriter()
    w.header(seconds, "")
    w.uint32(len(names))
    for name in names:
        w.string(name)
    velocity = (
        velocities
        if velocities is not None
        else (
            np.gradient(positions, times_s, axis=0)
            if len(times_s) > 1
            else np.zeros_like(positions)
        )
    )
    w.uint32(len(times_s))
    for t, q, v in zip(times_s, positions, velocity, strict=True):
        w.float64_sequence(q)
        w.float64_sequence(v)
        w.float64_sequence(np.zeros(0))
        w.float64_sequence(np.zeros(0))
        w.time(float(t))  # builtin_interfaces/Duration has Time's layout
    return w.bytes()


def joint_state(
    seconds: float,
    names: list[str],
    position: np.ndarray,
    velocity: np.ndarray,
    effort: np.ndarray | None = None,
) -> bytes:
    """sensor_msgs/JointState."""
    w = CdrWriter()
    w.header(seconds, "")
    w.uint32(len(names))
    for name in names:
        w.string(name)
    w.float64_sequence(position)
    w.float64_sequence(velocity)
    w.float64_sequence(np.zeros(0) if effort is None else effort)
    return w.bytes()


COMPRESSIONS = ("lz4", "zstd", "none")


@dataclass
class _Block:
    """A block of one stream being written: its messages from ``at`` on are still to come."""

    times: np.ndarray
    topic: str
    type_name: str
    data: np.ndarray
    at: int = 0

    @property
    def next_time(self) -> int:
        return int(self.times[self.at])


def _next_block(stream) -> _Block | None:
    """A stream's next block that holds a message; None once it has none."""
    for times, topic, type_name, data in stream:
        if len(times):
            return _Block(np.asarray(times, dtype=np.uint64), topic, type_name, data)
    return None


def block(log_time_ns: int, topic: str, type_name: str, data: bytes) -> tuple:
    """One message as a block of one, for ``Ros2McapWriter.add_blocks``."""
    row = np.frombuffer(data, dtype=np.uint8)[None]
    return np.array([log_time_ns], dtype=np.uint64), topic, type_name, row


class Ros2McapWriter:
    """An MCAP writer for ROS 2 messages already encoded as CDR: schemas and channels on first
    use."""

    def __init__(self, handle, compression: str = "lz4") -> None:
        from ingest._mcap_writer import McapWriter

        if compression not in COMPRESSIONS:
            raise ValueError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
            )
        # LZ4 by default: an hour of raw markers is hundreds of MB, and zstd takes longer to write.
        self._writer = McapWriter(handle, compression="" if compression == "none" else compression)
        self._writer.start(profile="ros2", library="spiralkit")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def add(self, topic: str, type_name: str, data: bytes, log_time_ns: int) -> None:
        channel = self._channels.get(topic) or self._channel(topic, type_name)
        self._writer.add_message(channel, log_time_ns, data, log_time_ns)

    def _channel(self, topic: str, type_name: str) -> int:
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=DEFINITIONS[type_name].encode()
            )
        # /tf_static and /robot_description are latched in ROS: transient local, depth 1.
        qos = (
            OFFERED_QOS.replace("durability: 2", "durability: 1").replace("depth: 0", "depth: 1")
            if topic in LATCHED_TOPICS
            else OFFERED_QOS
        )
        self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos},
        )
        return self._channels[topic]

    def add_merged(self, *streams) -> None:
        """Messages from several streams, each of (log_time_ns, topic, type_name, data) in time
        order, written in log-time order across them (a k-way merge: nothing is held but one message
        a stream)."""
        add = self.add
        for log_time, topic, type_name, data in heapq.merge(*streams, key=itemgetter(0)):
            add(topic, type_name, data, log_time)

    def add_blocks(self, *streams) -> None:
        """Blocks from several streams, each of (log_times_ns (n,), topic, type_name, data (n, size)
        uint8), the times in order within a stream: the same file ``add_merged`` writes from their
        messages one by one (ties to the earlier stream), with each run between two other
        streams' messages written at once."""
        heads = {i: head for i, stream in enumerate(streams) if (head := _next_block(stream))}
        while heads:
            # the stream whose next message comes first, and the first message of any other
            nexts = sorted((head.next_time, i) for i, head in heads.items())
            i = nexts[0][1]
            head = heads[i]
            stop = len(head.times)
            if len(nexts) > 1:
                time, j = nexts[1]
                # a tie goes to the earlier stream
                side: Literal["left", "right"] = "right" if i < j else "left"
                stop = head.at + max(1, int(np.searchsorted(head.times[head.at :], time, side)))
            channel = self._channels.get(head.topic) or self._channel(head.topic, head.type_name)
            self._writer.add_messages(
                channel, head.times[head.at : stop], head.data[head.at : stop]
            )
            head.at = stop
            if head.at == len(head.times):
                if (after := _next_block(streams[i])) is None:
                    del heads[i]
                else:
                    heads[i] = after

    def metadata(self, name: str, values: dict[str, str]) -> None:
        self._writer.add_metadata(name, values)

    def finish(self) -> None:
        self._writer.finish()


class CdrReader:
    """Read little-endian CDR fields in order, with their alignment; ValueError on a cut or foreign
    message."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[:2] != ENCAPSULATION[:2]:
            raise ValueError("not a little-endian CDR message")
        self.body, self.at = (
            memoryview(data)[4:],
            0,
        )  # alignment counts from after the encapsulation header

    def _take(self, fmt: str, size: int) -> tuple:
        self.at += -self.at % size
        if self.at + struct.calcsize(fmt) > len(self.body):
            raise ValueError("the message ends early")
        values = struct.unpack_from(fmt, self.body, self.at)
        self.at += struct.calcsize(fmt)
        return values

    def uint32(self) -> int:
        return self._take("<I", 4)[0]

    def time(self) -> float:
        sec, nanosec = self._take("<iI", 4)
        return sec + nanosec * 1e-9

    def string(self) -> str:
        n = self.uint32()
        if n == 0 or self.at + n > len(self.body):
            raise ValueError("a string runs past the message")
        text = bytes(self.body[self.at : self.at + n - 1]).decode("utf-8", errors="replace")
        self.at += n
        return text

    def header(self) -> float:
        stamp_s = self.time()
        self.string()  # frame_id
        return stamp_s

    def float64s(self, n: int) -> np.ndarray:
        if n == 0:
            return np.zeros(0)
        self.at += -self.at % 8
        if self.at + 8 * n > len(self.body):
            raise ValueError("an array runs past the message")
        values = np.frombuffer(self.body, dtype="<f8", count=n, offset=self.at).copy()
        self.at += 8 * n
        return values

    def float64_sequence(self) -> np.ndarray:
        return self.float64s(self.uint32())


def read_joint_state(data: bytes) -> tuple[float, list[str], np.ndarray, np.ndarray]:
    """(stamp, names, positions, velocities) of a sensor_msgs/JointState; velocities may be
    empty."""
    r = CdrReader(data)
    stamp_s = r.header()
    names = [r.string() for _ in range(r.uint32())]
    position, velocity = r.float64_sequence(), r.float64_sequence()
    if len(position) != len(names) or len(velocity) not in (0, len(names)):
        raise ValueError(
            f"{len(names)} names but {len(position)} positions and {len(velocity)} velocities"
        )
    return stamp_s, names, position, velocity


MARKER_TYPES = (
    "geometry_msgs/msg/PoseArray",
    "geometry_msgs/msg/PointStamped",
    "geometry_msgs/msg/PoseStamped",
)


def read_markers(type_name: str, data: bytes) -> tuple[float, np.ndarray]:
    """(stamp, positions (n_markers, 3)) of a message that carries markers (one of MARKER_TYPES)."""
    r = CdrReader(data)
    stamp_s = r.header()
    if type_name == "geometry_msgs/msg/PoseArray":
        n = r.uint32()
        return stamp_s, r.float64s(7 * n).reshape(n, 7)[:, :3]
    if type_name in ("geometry_msgs/msg/PointStamped", "geometry_msgs/msg/PoseStamped"):
        return stamp_s, r.float64s(3)[None]
    raise ValueError(f"{type_name} carries no markers (one of {', '.join(MARKER_TYPES)})")
