"""A live session over the Foxglove WebSocket protocol (foxglove-sdk's server).

The server carries the same ROS 2 messages, CDR-encoded with the same
definitions, as the session MCAP (``ingest.ros2``): Foxglove decodes them
alike live and from a file, and one layout serves both. Channels:

* ``/joint_states`` sensor_msgs/msg/JointState and ``/tf`` tf2_msgs/msg/TFMessage at every tick;
* ``/robot_description`` std_msgs/msg/String and ``/tf_static``: sent when the session starts and
  again to each client that subscribes (the WebSocket protocol has no latching);
* ``/hand/preview`` nav_msgs/msg/Path, what the sticks would play (every few ticks);
* ``/hand/executed`` nav_msgs/msg/Path, each movement's measured hand path once it ends;
* ``/joy`` sensor_msgs/msg/Joy, as the ROS 2 joy node publishes it.
"""

from __future__ import annotations

import logging

import foxglove
import numpy as np
from foxglove.websocket import ServerListener

from ingest import ros2
from playback._errors import PlaybackError
from playback._record import _ns, joint_transforms, ros_joy, static_transforms
from playback._robot import Robot

logger = logging.getLogger(__name__)

DEFAULT_PORT = 8765  # Foxglove's own default for a WebSocket connection
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/hand/preview": "nav_msgs/msg/Path",
    "/hand/executed": "nav_msgs/msg/Path",
    "/joy": "sensor_msgs/msg/Joy",
}


class _Resend(ServerListener):
    """Server listener: a client that subscribes to a latched topic gets its message at once."""

    def __init__(self, live: FoxgloveLive):
        self.live = live

    def on_subscribe(self, client, channel) -> None:
        if channel.topic in self.live.latched:
            self.live.send_latched(channel.topic)


class FoxgloveLive:
    """Publish a session as it runs, for Foxglove's 3-D, plot and raw-message panels (``play --foxglove``).

    Parameters
    ----------
    port : int
        TCP port on 127.0.0.1 (0: any free port; ``self.port`` tells which).
    robot : Robot
    home : ndarray of shape (3,)
        The hand's home in the robot's root frame: paths are sent relative to the root, as in the MCAP.
    """

    def __init__(self, port: int, robot: Robot, home: np.ndarray, host: str = "127.0.0.1"):
        self.robot, self.home, self.frame_id = robot, np.asarray(home, dtype=float), robot.root_link
        self.context = foxglove.Context()  # its own: nothing else logged in this process reaches the clients
        self.channels = {
            topic: foxglove.Channel(topic, schema=foxglove.Schema(name=kind, encoding="ros2msg",
                                                                  data=ros2.DEFINITIONS[kind].encode()),
                                    message_encoding="cdr", context=self.context)
            for topic, kind in TOPICS.items()}
        self.latched: dict[str, bytes] = {}
        try:
            self.server = foxglove.start_server(name="spiralkit", host=host, port=port, context=self.context,
                                                server_listener=_Resend(self))
        except RuntimeError as exc:  # the port is taken, or not ours to bind
            raise PlaybackError(f"cannot serve Foxglove on {host}:{port} ({exc})", field="--foxglove",
                                hint="choose another port, e.g. --foxglove 8766") from None
        self.port = self.server.port
        logger.info("Foxglove live view: open ws://%s:%d in Foxglove (Open connection > Foxglove WebSocket)",
                    host, self.port)

    def start(self, t: float) -> None:
        """The robot's description and fixed transforms, kept for every client that subscribes later."""
        self.latched["/robot_description"] = ros2.string_message(self.robot.urdf_text)
        static = static_transforms(self.robot, t)
        if static is not None:
            self.latched["/tf_static"] = static
        for topic in self.latched:
            self.send_latched(topic)

    def send_latched(self, topic: str) -> None:
        self.channels[topic].log(self.latched[topic])

    def state(self, t: float, q: np.ndarray, axes: np.ndarray, buttons: dict[str, bool]) -> None:
        """One tick: the robot's posture at time t (seconds since 1970), its transforms and the pad."""
        ns = _ns(t)
        self.channels["/joint_states"].log(
            ros2.joint_state(t, self.robot.joint_names, q, np.zeros_like(q)), log_time=ns)
        parents, children, translations, quaternions = joint_transforms(self.robot, q[None])
        self.channels["/tf"].log(ros2.tf_messages(np.array([t]), parents, children, translations,
                                                  quaternions)[0], log_time=ns)
        ros_axes, ros_buttons = ros_joy(np.asarray(axes, dtype=float)[None],
                                        {n: np.array([b]) for n, b in buttons.items()})
        self.channels["/joy"].log(ros2.joy(t, ros_axes[0], ros_buttons[0]), log_time=ns)

    def path(self, topic: str, t: float, points: np.ndarray, step_s: float = 0.0) -> None:
        """A hand path relative to home (n, 3): each pose stamped ``step_s`` after the last, ending at t."""
        stamps = t - step_s * np.arange(len(points))[::-1]
        self.channels[topic].log(ros2.path(t, self.frame_id, stamps, self.home + np.asarray(points)),
                                 log_time=_ns(t))

    def close(self) -> None:
        self.server.stop()
