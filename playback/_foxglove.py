"""A live session over the Foxglove WebSocket protocol, for every Foxglove client.

The server carries the same ROS 2 messages, CDR-encoded with the same
definitions, as the session MCAP (``ingest.ros2``): Foxglove decodes them
alike live and from a file, and one layout serves both. Channels:

* ``/joint_states`` sensor_msgs/msg/JointState (positions and velocities) and ``/tf``
  tf2_msgs/msg/TFMessage at every tick;
* ``/robot_description`` std_msgs/msg/String and ``/tf_static``: latched, sent when the session
  starts and to each subscriber as it subscribes (only to that one);
* ``/hand/preview`` nav_msgs/msg/Path, what the sticks would play, on the tick they change it;
* ``/hand/executed`` nav_msgs/msg/Path, each movement's measured hand path once it ends;
* ``/joy`` sensor_msgs/msg/Joy, as the ROS 2 joy node publishes it.

Why a server of our own (on the ``websockets`` package) rather than
foxglove-sdk's: the SDK's server accepts only the ``foxglove.sdk.v1``
subprotocol, so Foxglove Studio before the SDK, Lichtblick and
roslibjs-style clients, which offer only ``foxglove.websocket.v1``, are
refused at the handshake; and it re-sends a latched message to every
client when any one subscribes. The protocol is small (the server
advertises channels, a client subscribes, each message is a binary frame
of opcode, subscription id, time and payload) and both subprotocols carry
it unchanged, so one server speaks both. Each client has its own bounded
queue: a slow client loses its oldest data messages, never stalls the loop.
"""

from __future__ import annotations

import asyncio
import json
import logging
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ingest import ros2
from playback._errors import PlaybackError
from playback._record import _ns, joint_transforms, ros_joy, static_transforms
from playback._robot import Robot

logger = logging.getLogger(__name__)

DEFAULT_PORT = 8765  # Foxglove's own default for a WebSocket connection
SUBPROTOCOLS = (
    "foxglove.sdk.v1",
    "foxglove.websocket.v1",
)  # the SDK's name first, the original second
BACKLOG = 1024  # data messages queued per client before the oldest are dropped
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/hand/preview": "nav_msgs/msg/Path",
    "/hand/executed": "nav_msgs/msg/Path",
    "/joy": "sensor_msgs/msg/Joy",
}
LATCHED = ("/robot_description", "/tf_static")


@dataclass
class _Client:
    """One connected client: its subscriptions (channel id -> subscription id) and its outgoing
    queue."""

    connection: Any
    subscriptions: dict[int, int] = field(default_factory=dict)
    queue: deque = field(default_factory=lambda: deque(maxlen=BACKLOG))
    ready: asyncio.Event = field(default_factory=asyncio.Event)


def message_frame(subscription: int, log_time_ns: int, payload: bytes) -> bytes:
    """Message Data: opcode 0x01, the subscription id (uint32), the time (uint64 ns), the
    payload."""
    return struct.pack("<BIQ", 1, subscription, log_time_ns) + payload


class FoxgloveServer:
    """The Foxglove WebSocket protocol v1 on a thread of its own: channels advertised, messages
    fanned out.

    Parameters
    ----------
    host, port : str, int
        Where to listen (0: any free port; ``self.port`` tells which).
    channels : dict of str to (str, str)
        Topic -> (schema name, ros2msg definition); every channel carries CDR.
    """

    def __init__(
        self, host: str, port: int, channels: dict[str, tuple[str, str]], name: str = "spiralkit"
    ):
        self.name = name
        self.channels = [
            {
                "id": i + 1,
                "topic": topic,
                "encoding": "cdr",
                "schemaName": schema,
                "schema": definition,
                "schemaEncoding": "ros2msg",
            }
            for i, (topic, (schema, definition)) in enumerate(channels.items())
        ]
        self.ids: dict[str, int] = {topic: i + 1 for i, topic in enumerate(channels)}
        # channel id -> (time, payload), for late subscribers
        self.latched: dict[int, tuple[int, bytes]] = {}
        self.clients: list[_Client] = []
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._serve, args=(host, port), name="foxglove", daemon=True
        )
        self._thread.start()
        self._started.wait()
        if self._error is not None:
            raise self._error

    # the server's own thread

    def _serve(self, host: str, port: int) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._server = self._loop.run_until_complete(self._start(host, port))
        except (
            OSError,
            OverflowError,
        ) as exc:  # the port is taken, not ours to bind, or no port at all
            self._error = exc
            self._started.set()
            return
        self.port = self._server.sockets[0].getsockname()[1]
        self._started.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._stop())
        self._loop.close()

    async def _start(self, host: str, port: int):
        from websockets.asyncio.server import serve
        from websockets.typing import Subprotocol

        return await serve(
            self._handle,
            host,
            port,
            subprotocols=[Subprotocol(p) for p in SUBPROTOCOLS],
            compression=None,
            max_size=1 << 20,
            server_header=None,
        )

    async def _stop(self) -> None:
        self._server.close()
        await self._server.wait_closed()

    async def _handle(self, connection) -> None:
        client = _Client(connection)
        self.clients.append(client)
        sender = asyncio.ensure_future(self._send(client))
        try:
            await connection.send(
                json.dumps(
                    {
                        "op": "serverInfo",
                        "name": self.name,
                        "capabilities": [],
                        "supportedEncodings": [],
                        "metadata": {},
                        "sessionId": str(time.time_ns()),
                    }
                )
            )
            await connection.send(json.dumps({"op": "advertise", "channels": self.channels}))
            async for message in connection:
                if isinstance(message, str):
                    self._on_request(client, message)
        except Exception as exc:  # a client that goes away mid-message is not the session's problem
            logger.debug("Foxglove client left: %s", exc)
        finally:
            self.clients.remove(client)
            sender.cancel()

    def _on_request(self, client: _Client, text: str) -> None:
        try:
            request = json.loads(text)
        except ValueError:
            return
        if request.get("op") == "subscribe":
            for sub in request.get("subscriptions", []):
                channel, subscription = sub.get("channelId"), sub.get("id")
                if channel in {c["id"] for c in self.channels} and isinstance(subscription, int):
                    client.subscriptions[channel] = subscription
                    if channel in self.latched:  # a latched topic: to this subscriber, now
                        stamp, payload = self.latched[channel]
                        self._queue(client, message_frame(subscription, stamp, payload))
        elif request.get("op") == "unsubscribe":
            gone = set(request.get("subscriptionIds", []))
            client.subscriptions = {c: s for c, s in client.subscriptions.items() if s not in gone}

    def _queue(self, client: _Client, frame: bytes) -> None:
        client.queue.append(frame)  # a full queue drops its oldest frame
        client.ready.set()

    async def _send(self, client: _Client) -> None:
        while True:
            await client.ready.wait()
            client.ready.clear()
            while client.queue:
                await client.connection.send(client.queue.popleft())

    def _fanout(self, channel: int, stamp: int, payload: bytes) -> None:
        for client in self.clients:
            subscription = client.subscriptions.get(channel)
            if subscription is not None:
                self._queue(client, message_frame(subscription, stamp, payload))

    # the session's thread

    def log(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        """Send a message to every subscriber of the topic (returns at once: the server's thread
        sends it)."""
        self._loop.call_soon_threadsafe(self._fanout, self.ids[topic], log_time_ns, payload)

    def latch(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        """Keep a message for every later subscriber of the topic, and send it to the present
        ones."""
        channel = self.ids[topic]

        def keep() -> None:
            self.latched[channel] = (log_time_ns, payload)
            self._fanout(channel, log_time_ns, payload)

        self._loop.call_soon_threadsafe(keep)

    def close(self) -> None:
        if self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)


class FoxgloveLive:
    """Publish a session as it runs, for Foxglove's 3-D, plot and raw-message panels (``play
    --foxglove``).

    Parameters
    ----------
    port : int
        TCP port on 127.0.0.1 (0: any free port; ``self.port`` tells which).
    robot : Robot
    home : ndarray of shape (3,)
        The hand's home in the robot's root frame: paths are sent relative to the root, as in the
        MCAP.
    """

    def __init__(self, port: int, robot: Robot, home: np.ndarray, host: str = "127.0.0.1"):
        self.robot, self.home, self.frame_id = robot, np.asarray(home, dtype=float), robot.root_link
        channels = {topic: (kind, ros2.DEFINITIONS[kind]) for topic, kind in TOPICS.items()}
        try:
            self.server = FoxgloveServer(host, port, channels)
        except (OSError, OverflowError) as exc:
            raise PlaybackError(
                f"cannot serve Foxglove on {host}:{port} ({getattr(exc, 'strerror', None) or exc})",
                field="`foxglove`",
                hint="choose another port, e.g. `foxglove` 8766",
            ) from None
        self.port = self.server.port
        logger.info(
            "Foxglove live view: open ws://%s:%d in Foxglove "
            "(Open connection > Foxglove WebSocket)",
            host,
            self.port,
        )

    def start(self, t: float) -> None:
        """The robot's description and fixed transforms, kept for every client that subscribes
        later."""
        self.server.latch("/robot_description", ros2.string_message(self.robot.urdf_text), _ns(t))
        static = static_transforms(self.robot, t)
        if static is not None:
            self.server.latch("/tf_static", static, _ns(t))

    def state(
        self,
        t: float,
        q: np.ndarray,
        axes: np.ndarray,
        buttons: dict[str, bool],
        velocity: np.ndarray | None = None,
    ) -> None:
        """One tick: the robot's posture at time t (seconds since 1970) and its joint velocities
        (rad/s), its transforms and the pad."""
        ns = _ns(t)
        velocity = np.zeros_like(q) if velocity is None else velocity
        self.server.log(
            "/joint_states", ros2.joint_state(t, self.robot.joint_names, q, velocity), ns
        )
        parents, children, translations, quaternions = joint_transforms(self.robot, q[None])
        self.server.log(
            "/tf",
            ros2.tf_messages(np.array([t]), parents, children, translations, quaternions)[0],
            ns,
        )
        ros_axes, ros_buttons = ros_joy(
            np.asarray(axes, dtype=float)[None], {n: np.array([b]) for n, b in buttons.items()}
        )
        self.server.log("/joy", ros2.joy(t, ros_axes[0], ros_buttons[0]), ns)

    def path(self, topic: str, t: float, points: np.ndarray, step_s: float = 0.0) -> None:
        """A hand path relative to home (n, 3): each pose stamped ``step_s`` after the last, ending
        at t."""
        stamps = t - step_s * np.arange(len(points))[::-1]
        self.server.log(
            topic, ros2.path(t, self.frame_id, stamps, self.home + np.asarray(points)), _ns(t)
        )

    def close(self) -> None:
        self.server.close()


def foxglove_layout() -> Path:
    """The shipped Foxglove layout (Layouts > Import from file): the robot, the hand paths and the
    markers in a 3-D panel, plots of the sticks and the weights; for a session MCAP with its
    demonstration MCAP.

    Returns
    -------
    Path
    """
    return Path(__file__).parent / "layouts" / "foxglove.json"
