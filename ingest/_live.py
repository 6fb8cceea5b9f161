"""A demonstration captured live from a ROS 2 topic (``pipeline ingest --live ros2:TOPIC``).

The markers arrive over Zenoh as a mocap driver publishes them; once the
capture ends they form a Recording like one read from a file, and go through
the same cleaning (gaps, outliers, low-pass, movement detection) and the same
demonstration MCAP.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ingest import ros2
from ingest._errors import IngestError
from ingest._types import Recording, zeros_to_nan
from ingest.rmw_zenoh import Ros2Node
from ingest.ros2_names import is_ros2_name

LIVE_PREFIX = "ros2:"
MIN_FRAMES = 10


def live_topic(source: str) -> str:
    """The topic of a ``--live`` source such as ``ros2:/mocap/markers``.

    Parameters
    ----------
    source : str

    Returns
    -------
    str
    """
    topic = source[len(LIVE_PREFIX) :] if source.startswith(LIVE_PREFIX) else ""
    if topic == "/" or not is_ros2_name(topic):
        raise IngestError(
            "`live`",
            f"{source!r} is not a live source",
            hint="name a ROS 2 topic: ros2:/mocap/markers",
        )
    return topic


class _Frames:
    """Marker frames as they arrive (Zenoh's thread appends, the capture reads)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.times: list[float] = []
        self.markers: list[np.ndarray] = []
        self.kinds: set[str] = set()
        self.foreign: set[str] = set()  # types on the topic that carry no markers

    def take(self, kind: str, payload: bytes) -> None:
        if kind not in ros2.MARKER_TYPES:
            self.foreign.add(kind)
            return
        try:
            stamp_s, xyz = ros2.read_markers(kind, payload)
        except ValueError:
            self.foreign.add(kind)
            return
        with self.lock:
            # a driver that leaves stamps at 0
            self.times.append(stamp_s if stamp_s > 0 else time.time())
            self.markers.append(xyz)
            self.kinds.add(kind)

    def __len__(self) -> int:
        with self.lock:
            return len(self.times)


def capture(
    node: Ros2Node,
    topic: str,
    duration_s: float,
    progress: Callable[[float], None] | None = None,
) -> Recording:
    """Record markers from ``topic`` for ``duration_s`` seconds; a Recording in the lab frame,
    metres.

    PoseArray messages give one marker per pose (labelled by index), PointStamped and PoseStamped
    one marker. Ctrl-C ends the capture early and keeps what came.

    Parameters
    ----------
    node : Ros2Node
    topic : str
    duration_s : float
    progress : callable(float), optional
        Told the seconds captured so far.

    Returns
    -------
    Recording
    """
    frames = _Frames()
    sub = node.subscribe(topic, None, frames.take)
    start = time.perf_counter()
    try:
        while (elapsed := time.perf_counter() - start) < duration_s:
            time.sleep(min(0.1, duration_s - elapsed))
            if progress is not None:
                progress(min(time.perf_counter() - start, duration_s))
    except KeyboardInterrupt:
        pass
    finally:
        sub.close()
    return _recording(frames, topic, duration_s)


def _recording(frames: _Frames, topic: str, duration_s: float) -> Recording:
    source = Path(f"{LIVE_PREFIX}{topic}")
    with frames.lock:
        times, markers, kinds = np.array(frames.times), list(frames.markers), sorted(frames.kinds)
    if len(times) < MIN_FRAMES:
        why = f" (it carries {', '.join(sorted(frames.foreign))})" if frames.foreign else ""
        raise IngestError(
            source,
            f"{len(times)} marker messages in {duration_s:g} s; at least {MIN_FRAMES} are "
            f"needed{why}",
            hint=f"publish {' or '.join(ros2.MARKER_TYPES)} on {topic}, "
            "check it with 'pipeline play SEL --ros2 ... --dry-run'",
        )
    order = np.argsort(times, kind="stable")
    keep = np.concatenate([[True], np.diff(times[order]) > 0])  # one frame per time stamp
    order = order[keep]
    n = max(len(m) for m in markers)
    positions = np.full((len(order), n, 3), np.nan)
    for row, i in enumerate(order):
        positions[row, : len(markers[i])] = markers[i]
    times = times[order]
    zeros_to_nan(positions)  # as from a file: a driver's (0, 0, 0) is a marker it did not see
    return Recording(
        time_s=times - times[0],
        positions=positions,
        labels=tuple(str(i) for i in range(n)),
        units="m",
        rate_hz=float(1.0 / np.median(np.diff(times))),
        source=source,
        metadata={
            "format": "ros2-live",
            "topics": [topic],
            "types": kinds,
            "time_offset_s": float(times[0]),
        },
    )
