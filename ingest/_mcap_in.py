"""Marker recordings from MCAP files: ROS 2 and Foxglove messages, and the toolkit's own
demonstrations.

Each supported message type says how it holds markers:

* ``geometry_msgs/msg/PointStamped``, ``geometry_msgs/msg/PoseStamped``: one
  marker per topic, labelled by the topic;
* ``tf2_msgs/msg/TFMessage``: one marker per child frame;
* ``geometry_msgs/msg/PoseArray`` (what ``pipeline ingest`` writes on
  ``/mocap/markers``), Foxglove ``PosesInFrame`` and ``PointCloud``: one
  marker per pose or point, in order (a demonstration's labels come from its
  metadata, so a round trip is lossless).

Samples are placed in frames by their header stamps (the log time where a
stamp is zero). Positions are metres, the ROS convention, unless --units
says otherwise.
"""

from __future__ import annotations

import json
import struct
from collections import defaultdict
from pathlib import Path
from typing import TypedDict

import numpy as np

from ingest._errors import IngestError
from ingest._types import Recording, zeros_to_nan

MIN_FRAMES = 10
PER_TOPIC = {"geometry_msgs/msg/PointStamped", "geometry_msgs/msg/PoseStamped"}
PER_CHILD = {"tf2_msgs/msg/TFMessage"}
PER_INDEX = {"geometry_msgs/msg/PoseArray", "foxglove.PosesInFrame", "foxglove.PointCloud"}
SUPPORTED = PER_TOPIC | PER_CHILD | PER_INDEX
HINT = "list what it holds with 'pipeline ingest --list FILE'"
# Foxglove PackedElementField numeric types -> numpy dtypes.
FOXGLOVE_TYPES = {1: "<u1", 2: "<i1", 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}


def _open_error(path: Path, exc: Exception) -> IngestError:
    return IngestError(
        path,
        f"not a readable MCAP file ({type(exc).__name__}: {exc})"[:300],
        hint="was it cut short? re-record or re-export it",
    )


def decoding_reader(handle):
    """An MCAP reader that decodes ROS 2 (CDR) and protobuf messages."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoder
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoder

    # CRCs checked: a flipped bit in a chunk is a refusal, not wrong markers.
    return make_reader(
        handle, validate_crcs=True, decoder_factories=[Ros2Decoder(), ProtobufDecoder()]
    )


class TopicInfo(TypedDict):
    """One topic of an MCAP file: its name, message type and count."""

    topic: str
    type: str
    messages: int


def list_topics(path: str | Path) -> list[TopicInfo]:
    """Every topic of an MCAP file with its message type and count.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of TopicInfo
        ``topic``, ``type`` and ``messages`` of each.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            summary = decoding_reader(handle).get_summary()
    except FileNotFoundError:
        raise IngestError(path, "no such file") from None
    except Exception as exc:  # mcap's own errors have no common base
        raise _open_error(path, exc) from None
    if summary is None:
        raise IngestError(
            path,
            "the MCAP file has no summary section (cut short?)",
            hint="re-record or re-export it",
        )
    counts = summary.statistics.channel_message_counts if summary.statistics else _count(path)
    return [
        {
            "topic": c.topic,
            "type": summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "",
            "messages": int(counts.get(c.id, 0)),
        }
        for c in summary.channels.values()
    ]


def _count(path: Path) -> dict[int, int]:
    """Messages per channel of a file written without a statistics record (allowed by the
    specification)."""
    from collections import Counter

    try:
        with open(path, "rb") as handle:
            return dict(
                Counter(channel.id for _, channel, _ in decoding_reader(handle).iter_messages())
            )
    except Exception as exc:  # mcap's own errors have no common base
        raise _open_error(path, exc) from None


def _choose(path: Path, available: list[TopicInfo], topic: str | None) -> list[TopicInfo]:
    if topic:
        wanted = [t.strip() for t in topic.split(",") if t.strip()]
        chosen = [t for t in available if t["topic"] in wanted]
        missing = sorted(set(wanted) - {t["topic"] for t in chosen})
        if missing:
            raise IngestError(
                path,
                f"no topic {', '.join(missing)} in this file",
                hint=f"topics here: {', '.join(t['topic'] for t in available) or 'none'}",
            )
        bad = [t for t in chosen if t["type"] not in SUPPORTED]
        if bad:
            raise IngestError(
                path,
                f"topic {bad[0]['topic']} holds {bad[0]['type']}, which carries no markers",
                hint=f"marker types: {', '.join(sorted(SUPPORTED))}",
            )
    else:
        chosen = [t for t in available if t["type"] in SUPPORTED]
        if any(t["topic"] == "/mocap/markers" for t in chosen):
            # a demonstration's raw markers
            chosen = [t for t in chosen if t["topic"] == "/mocap/markers"]
        kinds = {t["type"] for t in chosen}
        if len(chosen) > 1 and not kinds <= PER_TOPIC:
            raise IngestError(
                path,
                f"several marker topics ({', '.join(t['topic'] for t in chosen)})",
                hint="choose one with `topic`",
            )
    if not chosen:
        raise IngestError(
            path,
            "no topic carries markers",
            hint="topics here: " + ", ".join(f"{t['topic']} ({t['type']})" for t in available),
        )
    empty = [t["topic"] for t in chosen if t["messages"] == 0]
    if empty:
        raise IngestError(path, f"topic {empty[0]} has no messages", hint=HINT)
    return chosen


def _seconds(stamp, log_time: int) -> float:
    if stamp is None:
        return log_time * 1e-9
    sec = getattr(stamp, "sec", None)
    if sec is None:  # google.protobuf.Timestamp
        sec, nsec = stamp.seconds, stamp.nanos
    else:
        nsec = stamp.nanosec
    value = sec + nsec * 1e-9
    return value if value > 0 else log_time * 1e-9


def _points(kind: str, topic: str, msg) -> list[tuple[str, tuple[float, float, float]]]:
    """(label, xyz) of every marker one message holds."""
    if kind == "geometry_msgs/msg/PointStamped":
        return [(topic, (msg.point.x, msg.point.y, msg.point.z))]
    if kind == "geometry_msgs/msg/PoseStamped":
        p = msg.pose.position
        return [(topic, (p.x, p.y, p.z))]
    if kind == "tf2_msgs/msg/TFMessage":
        return [
            (
                t.child_frame_id,
                (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z),
            )
            for t in msg.transforms
        ]
    if kind == "foxglove.PointCloud":
        return [(str(i), tuple(p)) for i, p in enumerate(_cloud(msg))]
    return [(str(i), (p.position.x, p.position.y, p.position.z)) for i, p in enumerate(msg.poses)]


def _cloud(msg) -> np.ndarray:
    fields = {f.name: f for f in msg.fields}
    if not {"x", "y", "z"} <= set(fields) or msg.point_stride <= 0:
        raise ValueError("a PointCloud needs x, y and z fields")
    data = bytes(msg.data)
    n = len(data) // msg.point_stride
    raw = np.frombuffer(data, dtype=np.uint8)[: n * msg.point_stride].reshape(n, msg.point_stride)
    out = np.empty((n, 3))
    for k, name in enumerate("xyz"):
        f = fields[name]
        dtype = np.dtype(FOXGLOVE_TYPES[f.type])
        out[:, k] = raw[:, f.offset : f.offset + dtype.itemsize].copy().view(dtype)[:, 0]
    return out


def _header_stamp(kind: str, msg):
    if kind == "tf2_msgs/msg/TFMessage":
        return msg.transforms[0].header.stamp if msg.transforms else None
    if kind.startswith("foxglove."):
        return msg.timestamp
    return msg.header.stamp


def _samples(path: Path, chosen: list[TopicInfo]) -> tuple[dict, dict]:
    """time -> label -> xyz, and the demonstration metadata if the file is one."""
    kinds = {t["topic"]: t["type"] for t in chosen}
    frames: dict[float, dict[str, tuple]] = defaultdict(dict)
    meta = {}
    try:
        with open(path, "rb") as handle:
            reader = decoding_reader(handle)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
            for _, channel, message, msg in reader.iter_decoded_messages(topics=list(kinds)):
                kind = kinds[channel.topic]
                t = _seconds(_header_stamp(kind, msg), message.log_time)
                frames[t].update(_points(kind, channel.topic, msg))
    except IngestError:
        raise
    # mcap, protobuf and the ROS 2 decoder raise unrelated types on a cut file
    except Exception as exc:
        raise _open_error(path, exc) from None
    return frames, meta


def read_mcap(path: str | Path, *, units: str | None = None, topic: str | None = None) -> Recording:
    """Read markers from an MCAP file into a Recording (lab frame as recorded, NaN where unseen)."""
    path = Path(path)
    available = list_topics(path)
    chosen = _choose(path, available, topic)
    fast = (
        _pose_arrays(path, chosen) if len(chosen) == 1 and chosen[0]["type"] == POSE_ARRAY else None
    )
    if fast is not None:
        times, positions, meta = fast
        labels = [str(i) for i in range(positions.shape[1])]
    else:
        frames, meta = _samples(path, chosen)
        times, positions, labels = _from_frames(frames)
    if len(times) < MIN_FRAMES:
        raise IngestError(
            path, f"only {len(times)} frames; at least {MIN_FRAMES} are needed", hint=HINT
        )
    names = (
        _stored_labels(path, meta, labels, available, positions[0])
        if chosen[0]["topic"] == "/mocap/markers"
        else {}
    )
    zeros_to_nan(positions)
    rate = float(1.0 / np.median(np.diff(times)))
    return Recording(
        time_s=times - times[0],
        positions=positions,
        labels=tuple(names.get(lb, lb) for lb in labels),
        units=units or "m",
        rate_hz=rate,
        source=path,
        metadata={
            "format": "mcap",
            "topics": [t["topic"] for t in chosen],
            "types": [t["type"] for t in chosen],
            "time_offset_s": float(times[0]),
        },
    )


def _from_frames(frames: dict) -> tuple[np.ndarray, np.ndarray, list[str]]:
    times = np.array(sorted(frames))
    labels = list(dict.fromkeys(label for t in times for label in frames[t]))
    index = {label: i for i, label in enumerate(labels)}
    positions = np.full((len(times), len(labels), 3), np.nan)
    for f, t in enumerate(times):
        for label, xyz in frames[t].items():
            positions[f, index[label]] = xyz
    return times, positions, labels


def _stored_labels(
    path: Path, meta: dict, labels: list[str], available: list[TopicInfo], first: np.ndarray
) -> dict[str, str]:
    """A demonstration's raw markers are poses in the order of its ``labels`` metadata; where a tool
    dropped the metadata, its channels ``/mocap/markers/<label>`` name them (``first``: the poses of
    the first frame, which tie each channel to its pose)."""
    if "demonstration" not in meta:
        return _labels_from_channels(path, available, labels, first)
    try:
        stored = json.loads(meta["demonstration"].get("labels", "[]"))
    except json.JSONDecodeError:
        stored = None
    if (
        not isinstance(stored, list)
        or len(stored) != len(labels)
        or not all(isinstance(x, str) for x in stored)
    ):
        raise IngestError(
            path,
            f"the demonstration's labels do not name its {len(labels)} markers",
            field="demonstration.labels",
            hint="write it with 'pipeline ingest'",
        )
    return dict(zip(labels, stored, strict=True))


def _labels_from_channels(
    path: Path, available: list[TopicInfo], labels: list[str], first: np.ndarray
) -> dict[str, str]:
    """Each label channel's point is one pose of the first frame: that pose gets its name. Channels
    that fit no pose, or fit several, name nothing (the poses keep their numbers)."""
    topics = [t["topic"] for t in available if t["topic"].startswith("/mocap/markers/")]
    if len(topics) != len(labels):
        return {}
    points: dict[str, np.ndarray] = {}
    with open(path, "rb") as handle:
        for _, channel, _, msg in decoding_reader(handle).iter_decoded_messages(topics=topics):
            points.setdefault(channel.topic, np.array([msg.point.x, msg.point.y, msg.point.z]))
    names: dict[str, str] = {}
    for topic, point in points.items():
        fits = [i for i in range(len(labels)) if np.array_equal(first[i], point, equal_nan=True)]
        if len(fits) == 1:
            names[labels[fits[0]]] = topic.removeprefix("/mocap/markers/")
    return names if len(set(names.values())) == len(names) == len(labels) else {}


POSE_ARRAY = "geometry_msgs/msg/PoseArray"


def _pose_arrays(path: Path, chosen: list[TopicInfo]) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """One PoseArray topic read straight from its CDR bytes: (times, positions (frames, poses, 3),
    metadata).

    The general path decodes each message into Python objects, which for an hour of markers takes
    minutes; a PoseArray's layout is fixed, so numpy reads each message's doubles in place. None
    (use the general path) for anything else: big-endian CDR, pose counts that change, time stamps
    out of order.
    """
    times, frames = [], []
    try:
        with open(path, "rb") as handle:
            reader = decoding_reader(handle)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
            for _, channel, message in reader.iter_messages(topics=[chosen[0]["topic"]]):
                parsed = (
                    _pose_array_cdr(message.data) if channel.message_encoding == "cdr" else None
                )
                if parsed is None:
                    return None
                stamp, xyz = parsed
                times.append(stamp if stamp > 0 else message.log_time * 1e-9)
                frames.append(xyz)
    except Exception as exc:  # mcap raises unrelated types on a damaged file
        raise _open_error(path, exc) from None
    if len({len(f) for f in frames}) > 1 or np.any(np.diff(times) <= 0):
        return None
    return np.array(times), np.stack(frames) if frames else np.zeros((0, 0, 3)), meta


def _pose_array_cdr(data: bytes) -> tuple[float, np.ndarray] | None:
    """(stamp, positions (n, 3)) of a little-endian CDR geometry_msgs/PoseArray, or None if it is
    not one."""
    body = memoryview(data)[4:]  # after the encapsulation header; alignment counts from here
    if len(data) < 16 or data[1] != 1 or len(body) < 12:
        return None
    sec, nanosec, length = struct.unpack_from("<iII", body, 0)
    at = 12 + length
    at += -at % 4
    if at + 4 > len(body):
        return None
    (n,) = struct.unpack_from("<I", body, at)
    at += 4
    at += -at % 8
    if at + 56 * n > len(body):
        return None
    poses = np.frombuffer(body, dtype="<f8", count=7 * n, offset=at).reshape(n, 7)
    return sec + nanosec * 1e-9, poses[:, :3].copy()
