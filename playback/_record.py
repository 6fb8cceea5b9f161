"""Logging a session: a Rerun recording (.rrd) and ROS 2 joint states in MCAP.

Rerun entity paths (stable, documented in docs/viewing.md and docs/play.md):

* ``/robot/...``           the URDF (static), animated through ``/robot/joints/<joint>``
* ``/demonstration``       the person's aligned hand path (static)
* ``/reconstruction``      D x*, the lasso's reconstruction (static)
* ``/selection/basis_<i>`` the kept bases, each at its weight (static)
* ``/preview``             y~ = D x~ as the sticks move
* ``/executed``            the hand path measured in simulation, per execution
* ``/hand``                the measured hand point over time
* ``/sticks/axis<i>``      stick axes; ``/weights/w<i>`` the modulated weights
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dictionary import write_atomic
from dictionary.files import remove_stale_temporaries, temporary_path
from ingest import ros2  # the toolkit's ROS 2 message encoder, shared with ingest
from ingest.ros2 import Ros2McapWriter
from playback._errors import PlaybackError
from playback._robot import Robot

TIMELINE = "time"
COLORS = {
    "demonstration": (230, 120, 40),
    "reconstruction": (60, 140, 230),
    "preview": (40, 200, 120),
    "executed": (220, 40, 80),
}


def blueprint(k: int) -> rrb.Blueprint:
    """The viewer's layout: the scene (robot, demonstration, preview, executed path) beside the
    sticks, the weights and the selection.

    Parameters
    ----------
    k : int

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="robot and hand paths",
                origin="/",
                contents=[
                    "/robot/**",
                    "/demonstration",
                    "/reconstruction",
                    "/preview",
                    "/executed",
                    "/hand",
                ],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="sticks", origin="/sticks"),
                rrb.TimeSeriesView(name=f"weights of the {k} kept bases", origin="/weights"),
                rrb.Spatial3DView(
                    name="selection: kept bases at their weights",
                    origin="/",
                    contents=["/selection/**", "/demonstration"],
                ),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


# The paths a session shows that its MCAP carries too, as nav_msgs/Path: entity -> topic.
MCAP_PATHS = {
    "demonstration": "/demonstration",
    "reconstruction": "/reconstruction",
    "study/target": "/target",
    "preview": "/hand/preview",
}


class PathsForMcap:
    """The shown paths the session MCAP also carries: (topic, session time or None for static,
    points)."""

    def __init__(self) -> None:
        self.paths: list[tuple[str, float | None, np.ndarray]] = []
        self._last: dict[str, np.ndarray] = {}

    def keep(self, entity: str, t: float | None, points: np.ndarray) -> None:
        """Keep a shown path, unless it is the one its topic already shows (an idle preview, for
        hours)."""
        topic = MCAP_PATHS.get(entity)
        if topic is None:
            return
        last = self._last.get(topic)
        if last is not None and np.array_equal(last, points):
            return
        self._last[topic] = kept = np.array(points, dtype=float)
        self.paths.append((topic, t, kept))


class RerunLog(PathsForMcap):
    """A Rerun recording: to a file (renamed into place only when complete), a gRPC server a viewer
    attaches to (``serve``), a running viewer (``connect``), or any combination.

    Parameters
    ----------
    path : str or Path, optional
    robot : Robot
    k : int
    app_id : str
    serve : bool
    connect : str, optional
    """

    def __init__(
        self,
        path: str | Path | None,
        robot: Robot,
        *,
        k: int,
        app_id: str = "spiralkit",
        serve: bool = False,
        connect: str | None = None,
    ):
        super().__init__()
        self.path = Path(path) if path is not None else None
        self._tmp = None
        sinks: list[Any] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_temporaries(self.path.parent, self.path)  # a killed session's
            # unique: two sessions on one --rrd never share it
            self._tmp = temporary_path(self.path)
            sinks.append(rr.FileSink(str(self._tmp)))
        if serve:
            sinks.append(rr.GrpcServerSink())
        if connect:
            sinks.append(rr.GrpcSink(connect))
        if not sinks:
            raise PlaybackError(
                "nowhere to log the session: give an .rrd path, serve, or a viewer to connect to"
            )
        self.stream = rr.RecordingStream(app_id)
        self.stream.set_sinks(*sinks, default_blueprint=blueprint(k))
        self.robot = robot
        self._tree = rr.urdf.UrdfTree.from_file_path(robot.urdf_path, entity_path_prefix="robot")
        # rerun-sdk 0.46 renamed log_urdf_to_recording (deprecated there) to log_to_recording.
        log = getattr(self._tree, "log_to_recording", None) or self._tree.log_urdf_to_recording
        log(self.stream)

    def static_path(self, entity: str, points: np.ndarray, color, radius: float = 0.0015) -> None:
        self.keep(entity, None, points)
        self.stream.log(
            entity, rr.LineStrips3D([points], colors=[color], radii=[radius]), static=True
        )

    def path_at(
        self, entity: str, t: float, points: np.ndarray, color, radius: float = 0.0015
    ) -> None:
        self.keep(entity, t, points)
        self.stream.set_time(TIMELINE, duration=t)
        self.stream.log(entity, rr.LineStrips3D([points], colors=[color], radii=[radius]))

    def point_at(
        self, entity: str, t: float, point: np.ndarray, color, radius: float = 0.003
    ) -> None:
        self.stream.set_time(TIMELINE, duration=t)
        self.stream.log(entity, rr.Points3D([point], colors=[color], radii=[radius]))

    def scalars(self, prefix: str, name: str, time_s: np.ndarray, values: np.ndarray) -> None:
        """Columns of values (n_times, n) as ``prefix/name<i>``, sent in bulk."""
        times = rr.TimeColumn(TIMELINE, duration=time_s)
        for i in range(values.shape[1]):
            self.stream.send_columns(
                f"{prefix}/{name}{i}",
                indexes=[times],
                columns=rr.Scalars.columns(scalars=values[:, i]),
            )

    def joints(self, time_s: np.ndarray, q: np.ndarray) -> None:
        """Animate the robot: one transform column per joint (q of shape (n_times, n_joints))."""
        times = rr.TimeColumn(TIMELINE, duration=time_s)
        for j, name in enumerate(self.robot.joint_names):
            joint = self._tree.get_joint_by_name(name)
            # a joint Rerun's URDF tree does not animate (cannot happen for our own URDFs)
            if joint is None:
                continue
            columns = joint.compute_transform_columns(q[:, j].tolist(), clamp=False)
            self.stream.send_columns(f"robot/joints/{name}", indexes=[times], columns=columns)

    def hand(self, time_s: np.ndarray, points: np.ndarray) -> None:
        times = rr.TimeColumn(TIMELINE, duration=time_s)
        self.stream.send_columns(
            "hand",
            indexes=[times],
            columns=rr.Points3D.columns(positions=points).partition([1] * len(points)),
        )

    def close(self) -> Path | None:
        self.stream.flush()
        self.stream.disconnect()
        if self._tmp is not None and self.path is not None:
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self.stream.disconnect()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)


class NullLog(RerunLog):
    """No Rerun recording at all (a session that writes only its MCAP, such as a batch of model
    studies)."""

    def __init__(self) -> None:  # no stream, no sinks
        PathsForMcap.__init__(self)
        self.path = None

    def static_path(self, entity: str, points: np.ndarray, *args, **kwargs) -> None:
        self.keep(entity, None, points)

    def path_at(self, entity: str, t: float, points: np.ndarray, *args, **kwargs) -> None:
        self.keep(entity, t, points)

    def _nothing(self, *args, **kwargs) -> None:
        pass

    point_at = scalars = joints = hand = _nothing

    def close(self) -> None:
        return None

    def abort(self) -> None:
        pass


def write_joint_states(
    path: str | Path,
    names: list[str],
    time_s: np.ndarray,
    q: np.ndarray,
    *,
    trajectories: Sequence[dict] = (),
    joy: tuple[np.ndarray, np.ndarray, dict] | None = None,
    hand_paths: Sequence[tuple[float, np.ndarray, float]] = (),
    metadata: dict | None = None,
    frame_id: str = "base_link",
    home: np.ndarray | None = None,
    epoch_s: float = 0.0,
    robot: Robot | None = None,
    compression: str = "lz4",
    feedback: tuple[np.ndarray, np.ndarray] | None = None,
    paths: Sequence[tuple[str, float | None, np.ndarray]] = (),
    weights: tuple[np.ndarray, np.ndarray] | None = None,
) -> Path:
    """The session for ROS 2 tools, Foxglove and Rerun: CDR channels only, in log-time order.

    * ``/joint_states`` sensor_msgs/msg/JointState, one message per row of q (n_times, n_joints);
    * ``/joint_trajectory`` trajectory_msgs/msg/JointTrajectory, one per executed movement
      (``trajectories``: dicts with ``start_s``, ``time_s`` and ``positions``);
    * ``/joy`` sensor_msgs/msg/Joy, the stick axes and buttons (``joy``: times, axes, buttons);
    * ``/hand/executed`` nav_msgs/msg/Path, the measured hand path of each movement in ``frame_id``
      (``hand_paths``: (end time, points relative to ``home``, the hand's home in that frame, and
      the seconds between points));
    * with ``robot``: ``/robot_description`` std_msgs/msg/String (the URDF) and ``/tf_static``
      tf2_msgs/msg/TFMessage (its fixed joints), once, latched; ``/tf`` (every movable joint) at
      each row of q, so Foxglove's 3-D panel shows the robot moving;
    * ``/robot/joint_states`` sensor_msgs/msg/JointState, the real robot's own report of its joints
      (``feedback``: session times and positions (n, n_joints)), beside the simulated
      ``/joint_states``;
    * ``/demonstration``, ``/reconstruction``, ``/target`` and ``/hand/preview`` nav_msgs/msg/Path
      in ``frame_id``, what the viewer shows (``paths``: topic, session time or None for the
      start, points);
    * ``/weights`` std_msgs/msg/Float64MultiArray, the interface's weights at every tick
      (``weights``: times, values (n_times, k)), for a plot beside the sticks;
    * metadata: one record per entry of ``metadata`` (e.g. ``settings``, ``report``), values as
      JSON.

    Every stamp and log time is ``epoch_s`` plus the session's time (a live session passes the wall
    clock at its start; a scripted one 0, so a replay writes the same file).

    Parameters
    ----------
    path : str or Path
    names : list of str
        Joint names (J).
    time_s : ndarray of shape (n,)
    q : ndarray of shape (n, J)
        Radians.
    trajectories, joy, hand_paths, metadata, frame_id, home, epoch_s, robot, compression
        What else the session MCAP holds: commanded trajectories, the pad, hand paths, the robot's
        description and transforms.
    feedback, paths
        The real robot's feedback, and the paths the viewer shows.

    Returns
    -------
    Path
    """
    path = Path(path)
    # before the epoch
    velocity = np.gradient(q, time_s, axis=0) if len(time_s) > 1 else np.zeros_like(q)
    time_s = np.asarray(time_s, dtype=float) + epoch_s
    trajectories = [run | {"start_s": run["start_s"] + epoch_s} for run in trajectories]
    hand_paths = [(end + epoch_s, points, step) for end, points, step in hand_paths]
    joy = None if joy is None else (np.asarray(joy[0], dtype=float) + epoch_s, joy[1], joy[2])
    offset = np.zeros(3) if home is None else np.asarray(home, dtype=float)

    def states():
        for t, pos, vel in zip(time_s, q, velocity, strict=True):
            yield (
                _ns(t),
                "/joint_states",
                "sensor_msgs/msg/JointState",
                ros2.joint_state(float(t), names, pos, vel),
            )

    def commanded():
        for run in sorted(trajectories, key=lambda r: r["start_s"]):
            yield (
                _ns(run["start_s"]),
                "/joint_trajectory",
                "trajectory_msgs/msg/JointTrajectory",
                ros2.joint_trajectory(run["start_s"], names, run["time_s"], run["positions"]),
            )

    def sticks():
        if joy is None:
            return
        times, axes, buttons = joy
        ros_axes, ros_buttons = ros_joy(axes, buttons)
        for t, a, b in zip(times, ros_axes, ros_buttons, strict=True):
            yield _ns(t), "/joy", "sensor_msgs/msg/Joy", ros2.joy(float(t), a, b)

    def hands():
        for end, points, step in sorted(hand_paths, key=lambda h: h[0]):
            # each pose at the time it was measured
            stamps = end - step * np.arange(len(points))[::-1]
            yield (
                _ns(end),
                "/hand/executed",
                "nav_msgs/msg/Path",
                ros2.path(float(end), frame_id, stamps, offset + np.asarray(points)),
            )

    def weighted():
        if weights is None:
            return
        times = np.asarray(weights[0], dtype=float) + epoch_s
        for t, data in zip(
            times, ros2.float64_arrays(np.asarray(weights[1], dtype=float)), strict=True
        ):
            yield _ns(t), "/weights", "std_msgs/msg/Float64MultiArray", data

    def shown():
        start = time_s[0] if len(time_s) else epoch_s
        timed = sorted(
            (((start if t is None else t + epoch_s), topic, points) for topic, t, points in paths),
            key=lambda shown: shown[0],
        )
        for t, topic, points in timed:  # every pose of a shown path at the moment it is shown
            yield (
                _ns(t),
                topic,
                "nav_msgs/msg/Path",
                ros2.path(float(t), frame_id, np.full(len(points), t), points),
            )

    def description():
        if robot is None or not len(time_s):
            return
        start = _ns(time_s[0])
        yield (
            start,
            "/robot_description",
            "std_msgs/msg/String",
            ros2.string_message(robot.urdf_text),
        )
        static = static_transforms(robot, float(time_s[0]))
        if static is not None:
            yield start, "/tf_static", "tf2_msgs/msg/TFMessage", static

    def transforms():
        if robot is None:
            return
        for a in range(0, len(time_s), 1000):  # in blocks: memory stays bounded
            parents, children, translations, quaternions = joint_transforms(robot, q[a : a + 1000])
            for t, data in zip(
                time_s[a : a + 1000],
                ros2.tf_messages(
                    time_s[a : a + 1000], parents, children, translations, quaternions
                ),
                strict=True,
            ):
                yield _ns(t), "/tf", "tf2_msgs/msg/TFMessage", data

    def reported():
        if feedback is None:
            return
        for t, pos in zip(np.asarray(feedback[0], dtype=float) + epoch_s, feedback[1], strict=True):
            yield (
                _ns(t),
                "/robot/joint_states",
                "sensor_msgs/msg/JointState",
                ros2.joint_state(float(t), names, pos, np.zeros(0)),
            )

    def write(handle) -> None:
        writer = Ros2McapWriter(handle, compression=compression)
        writer.add_merged(
            description(),
            states(),
            transforms(),
            commanded(),
            sticks(),
            hands(),
            reported(),
            shown(),
            weighted(),
        )
        records = dict(metadata or {})
        if joy is not None:
            records["joy"] = joy_mapping(joy[2])
        for name, values in records.items():
            writer.metadata(name, {k: json.dumps(v) for k, v in values.items()})
        writer.finish()

    write_atomic(path, write)
    return path


def static_transforms(robot: Robot, t: float) -> bytes | None:
    """The robot's fixed joints as one tf2_msgs/TFMessage stamped t (for /tf_static), or None if it
    has none."""
    fixed = robot.fixed
    if not fixed:
        return None
    return ros2.tf_messages(
        np.array([t]),
        [j.parent for j in fixed],
        [j.child for j in fixed],
        np.stack([j.origin_xyz for j in fixed])[None],
        _quaternions(np.stack([j.origin_rotation for j in fixed])[None]),
    )[0]


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (..., 3, 3), by the largest-component
    method.

    Vectorised: every sample of every joint goes through here when a session writes /tf.
    """
    r = rotations.reshape(-1, 3, 3)
    m00, m11, m22 = r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]
    # Per matrix, the largest of 4w^2, 4x^2, 4y^2, 4z^2 (minus 1) keeps the division well away from
    # zero.
    big = np.stack([m00 + m11 + m22, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11], axis=1)
    k = np.argmax(big, axis=1)
    s = 2.0 * np.sqrt(np.maximum(1.0 + big[np.arange(len(r)), k], 1e-300))
    d21, d02, d10 = r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]
    s01, s02, s12 = r[:, 0, 1] + r[:, 1, 0], r[:, 0, 2] + r[:, 2, 0], r[:, 1, 2] + r[:, 2, 1]
    forms = np.stack(
        [
            np.stack([d21 / s, d02 / s, d10 / s, 0.25 * s], axis=1),  # w largest
            np.stack([0.25 * s, s01 / s, s02 / s, d21 / s], axis=1),  # x largest
            np.stack([s01 / s, 0.25 * s, s12 / s, d02 / s], axis=1),  # y largest
            np.stack([s02 / s, s12 / s, 0.25 * s, d10 / s], axis=1),  # z largest
        ]
    )
    q = forms[k, np.arange(len(r))]
    return (q / np.linalg.norm(q, axis=1, keepdims=True)).reshape(*rotations.shape[:-2], 4)


def _rodrigues(s: np.ndarray, c: np.ndarray, k: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """I + sin(q) K + (1 - cos(q)) K^2: the turn about a joint's axis, broadcast over samples and
    joints."""
    return np.eye(3) + s * k + (1 - c) * k2


def joint_transforms(
    robot: Robot, q: np.ndarray
) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """Each movable joint's transform, parent link to child link, at postures q (n, n_joints): for
    /tf.

    All joints and samples at once (a live view calls this every tick)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    xyz, origin, k, k2 = robot.joint_frames
    s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
    if len(q) <= 64:  # a tick or a few: every joint at once, Python's overhead is the cost
        rotations = origin @ _rodrigues(s, c, k, k2)
    else:  # a whole session: joint by joint, so the temporaries stay small
        rotations = np.empty((len(q), len(robot.joints), 3, 3))
        for j in range(len(robot.joints)):
            rotations[:, j] = origin[j] @ _rodrigues(s[:, j], c[:, j], k[j], k2[j])
    translations = np.broadcast_to(xyz, (len(q), *xyz.shape)).copy()
    return (
        [j.parent for j in robot.joints],
        [j.child for j in robot.joints],
        translations,
        _quaternions(rotations),
    )


# /joy as ROS 2's joy package publishes an SDL game controller (game_controller_node): the six SDL
# axes in SDL order, each negated so that left and up are positive; the 21 SDL buttons in SDL
# order; frame "joy".
JOY_AXES = ("LEFTX", "LEFTY", "RIGHTX", "RIGHTY", "TRIGGERLEFT", "TRIGGERRIGHT")
JOY_BUTTONS = (
    "A",
    "B",
    "X",
    "Y",
    "BACK",
    "GUIDE",
    "START",
    "LEFTSTICK",
    "RIGHTSTICK",
    "LEFTSHOULDER",
    "RIGHTSHOULDER",
    "DPAD_UP",
    "DPAD_DOWN",
    "DPAD_LEFT",
    "DPAD_RIGHT",
    "MISC1",
    "PADDLE1",
    "PADDLE2",
    "PADDLE3",
    "PADDLE4",
    "TOUCHPAD",
)
TOOLKIT_BUTTONS = {
    "execute": "A",
    "reset": "B",
    "quit": "BACK",
    "previous": "LEFTSHOULDER",
    "next": "RIGHTSHOULDER",
}


def ros_joy(axes: np.ndarray, buttons: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The toolkit's sticks (axis0..3, right and up positive) and named buttons as the joy node's
    arrays.

    Buttons the toolkit does not map to a pad button (a script's own) follow the 21 SDL ones, in the
    order ``joy_mapping`` names them.
    """
    axes = np.nan_to_num(np.asarray(axes, dtype=float).reshape(-1, 4), nan=0.0)
    out = np.zeros((len(axes), len(JOY_AXES)))
    out[:, :4] = axes * np.array([-1.0, 1.0, -1.0, 1.0])  # x: right positive -> left positive
    extra = sorted(n for n in buttons if n not in TOOLKIT_BUTTONS)
    pressed = np.zeros((len(axes), len(JOY_BUTTONS) + len(extra)), dtype=np.int32)
    for name, values in buttons.items():
        index = (
            JOY_BUTTONS.index(TOOLKIT_BUTTONS[name])
            if name in TOOLKIT_BUTTONS
            else len(JOY_BUTTONS) + extra.index(name)
        )
        pressed[:, index] = values
    return out, pressed


class JoyMapping(TypedDict):
    """What a session's /joy arrays mean (its ``joy`` metadata)."""

    convention: str
    axes: list[str]
    buttons: list[str]
    frame_id: str
    toolkit_buttons: dict[str, str]  # action -> button
    toolkit_axes: dict[str, str]


def joy_mapping(buttons) -> JoyMapping:
    """What the /joy arrays mean, stored with the session (metadata ``joy``)."""
    extra = sorted(n for n in buttons if n not in TOOLKIT_BUTTONS)
    return {
        "convention": "ROS 2 joy game_controller_node (SDL game controller): left and up positive",
        "axes": list(JOY_AXES),
        "buttons": [*JOY_BUTTONS, *extra],
        "frame_id": "joy",
        "toolkit_buttons": TOOLKIT_BUTTONS,
        "toolkit_axes": {
            "axis0": "-LEFTX",
            "axis1": "LEFTY",
            "axis2": "-RIGHTX",
            "axis3": "RIGHTY",
        },
    }


def _ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


def write_trajectory_csv(path: str | Path, names: list[str], trajectories: list[dict]) -> Path:
    """The executed joint trajectories as a plain table: movement, time_s, one column per joint
    (radians).

    Parameters
    ----------
    path : str or Path
    names : list of str
    trajectories : list of dict

    Returns
    -------
    Path
    """
    rows = ["movement,time_s," + ",".join(names)]
    for n, run in enumerate(trajectories, start=1):
        for t, q in zip(run["time_s"], run["positions"], strict=True):
            rows.append(f"{n},{run['start_s'] + t:.6f}," + ",".join(f"{v:.9f}" for v in q))
    text = "\n".join(rows) + "\n"
    write_atomic(Path(path), lambda handle: handle.write(text.encode()))
    return Path(path)
