"""A session on a real ROS 2 robot, over Zenoh (``play --ros2``): the topics, the commands and their
guards.

The robot is commanded the way teleoperation drives ros2_control's
JointTrajectoryController: every tick of a movement sends a short
trajectory_msgs/JointTrajectory, the next ``HORIZON_TICKS`` ticks of the
commanded postures, to start on arrival (a zero stamp, so the two machines'
clocks need not agree). The controller replaces each with the next, so the
robot follows the session tick by tick and never runs more than a horizon
past the last tick it was sent.

Safety, in this order:

* every commanded point passes a limiter that keeps each joint inside its
  position limits, its velocity limit and an acceleration limit (the
  velocity limit reached in no less than ``ACCELERATION_TIME_S``), starting
  from the posture the robot reports (``--feedback``) so the first command
  never jumps;
* a watchdog thread stops the robot (a trajectory that decelerates to rest
  within those limits) when no tick has come for ``WATCHDOG_S``, and the loop
  does the same when the pad disconnects or the deadman button is let go;
  commands resume only with the next movement.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ingest import ros2
from ingest.rmw_zenoh import LATCHED, Qos, Ros2Node
from ingest.ros2_names import TRAJECTORY_TOPIC
from playback._record import joint_transforms, ros_joy, static_transforms
from playback._robot import Robot
from playback._session import RobotTracking

logger = logging.getLogger(__name__)

HORIZON_TICKS = 10  # each command holds the next 0.1 s at 100 Hz
WATCHDOG_S = 0.1  # no tick for this long: the robot is stopped
ACCELERATION_TIME_S = 0.1  # the acceleration limit: a joint's velocity limit reached in this long
LIMIT_MARGIN_RAD = 1e-3  # commanded postures stay this far inside the position limits
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joy": "sensor_msgs/msg/Joy",
}
LATCHED_TOPICS = {
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
}
SIM_NAMESPACE = "/spiralkit"  # the simulated robot's topics beside a real robot


@dataclass(frozen=True)
class Ros2Link:
    """Where and how a session reaches a ROS 2 robot (``play --ros2`` and its options).

    Attributes
    ----------
    endpoint : str
        The Zenoh router, e.g. tcp/127.0.0.1:7447.
    domain : int
    trajectory_topic : str
    feedback : bool
    deadman : str, optional
    feedback_topic : str
    sim_namespace : str, optional
    """

    endpoint: str
    domain: int = 0
    trajectory_topic: str = TRAJECTORY_TOPIC
    feedback: bool = True  # subscribe to the robot's /joint_states and start from its posture
    deadman: str | None = None  # a button that must be held for the robot to move
    feedback_topic: str = "/joint_states"
    # where the simulated robot's topics go; None: SIM_NAMESPACE with feedback
    sim_namespace: str | None = None

    @property
    def namespace(self) -> str:
        """The simulated robot's topics sit at the root for a graph without a robot, and under
        SIM_NAMESPACE beside a real robot, whose own /joint_states and /tf they must not mix
        with."""
        if self.sim_namespace is not None:
            return self.sim_namespace.rstrip("/")
        return SIM_NAMESPACE if self.feedback else ""


class LimitGuard:
    """Commanded postures that never break a joint's position, velocity or acceleration limit.

    ``step`` moves the commanded posture one period towards a target as far as
    the limits allow; ``ahead`` previews the next targets the same way without
    committing; ``brake`` gives the points that bring every joint to rest.

    Parameters
    ----------
    lower, upper : ndarray of shape (J,)
        Position limits, radians.
    velocity : ndarray of shape (J,)
        Velocity limits, rad/s.
    q0 : ndarray of shape (J,)
        The starting posture.
    acceleration_time_s : float
        Time to reach full speed (the acceleration limit is velocity over it).
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity: np.ndarray,
        q0: np.ndarray,
        acceleration_time_s: float = ACCELERATION_TIME_S,
    ):
        self.lower, self.upper = lower + LIMIT_MARGIN_RAD, upper - LIMIT_MARGIN_RAD
        self.v_max = np.asarray(velocity, dtype=float)
        self.a_max = self.v_max / acceleration_time_s
        self.q = np.clip(np.asarray(q0, dtype=float), self.lower, self.upper)
        self.v = np.zeros_like(self.q)
        self.limited = 0  # steps on which a target could not be reached within the limits

    def _next(
        self, q: np.ndarray, v: np.ndarray, target: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        # Towards a limit no faster than can still stop before it, braking at a_max a step at a
        # time:
        # v^2/(2 a) + 3 v dt/2 <= distance (the step itself, then a discrete stop).
        half = 1.5 * self.a_max * dt
        up = np.sqrt(half**2 + 2.0 * self.a_max * np.maximum(self.upper - q, 0.0)) - half
        down = np.sqrt(half**2 + 2.0 * self.a_max * np.maximum(q - self.lower, 0.0)) - half
        wanted = np.clip(
            (np.clip(target, self.lower, self.upper) - q) / dt,
            -np.minimum(self.v_max, down),
            np.minimum(self.v_max, up),
        )
        v_new = v + np.clip(wanted - v, -self.a_max * dt, self.a_max * dt)
        q_new = np.clip(q + v_new * dt, self.lower, self.upper)
        return q_new, (q_new - q) / dt

    def step(self, target: np.ndarray, dt: float) -> np.ndarray:
        q, v = self._next(self.q, self.v, target, dt)
        self.limited += int(np.max(np.abs(q - target)) > 1e-6)
        self.q, self.v = q, v
        return q

    def ahead(self, targets: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (n, n_joints) of the next targets, from the committed state."""
        q, v, qs, vs = self.q, self.v, [], []
        for target in targets:
            q, v = self._next(q, v, target, dt)
            qs.append(q)
            vs.append(v)
        return np.array(qs), np.array(vs)

    def brake(self, q: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Points from posture q moving at v that bring every joint to rest at the acceleration
        limit."""
        qs: list[np.ndarray] = []
        vs: list[np.ndarray] = []
        while np.any(v) or not qs:
            v = np.sign(v) * np.maximum(np.abs(v) - self.a_max * dt, 0.0)
            q = np.clip(q + v * dt, self.lower, self.upper)
            qs.append(q)
            vs.append(v)
        return np.array(qs), np.array(vs)

    def reset(self, q: np.ndarray) -> None:
        """Start again from a posture the robot reports, at rest."""
        self.q, self.v = (
            np.clip(np.asarray(q, dtype=float), self.lower, self.upper),
            np.zeros_like(self.q),
        )


class Ros2Live:
    """Publish a session to a ROS 2 graph and command the robot; close it at the end.

    Parameters
    ----------
    link : Ros2Link
    robot : Robot
    q0 : ndarray of shape (n_joints,)
        The simulated robot's starting posture (the guard's start without feedback).
    dt : float
        The loop's period.
    """

    def __init__(self, link: Ros2Link, robot: Robot, q0: np.ndarray, dt: float):
        self.link, self.robot, self.dt = link, robot, dt
        self.names = list(robot.joint_names)
        self.node = Ros2Node(link.endpoint, link.domain)
        ns = link.namespace  # /joy is the pad's, never the simulated robot's: it stays at the root
        self.pubs = {
            topic: self.node.publisher(topic if topic == "/joy" else ns + topic, kind)
            for topic, kind in TOPICS.items()
        }
        self.pubs |= {
            topic: self.node.publisher(ns + topic, kind, LATCHED)
            for topic, kind in LATCHED_TOPICS.items()
        }
        self.trajectory = self.node.publisher(
            link.trajectory_topic, "trajectory_msgs/msg/JointTrajectory", Qos(depth=1)
        )
        self.guard = LimitGuard(robot.lower, robot.upper, robot.velocity_limits, q0)
        self._lock = threading.Lock()
        self.feedback_t: list[float] = []  # wall clock of each robot /joint_states heard
        self.feedback_q: list[np.ndarray] = []
        self.commanded_t: list[float] = []
        self.commanded_q: list[np.ndarray] = []
        self.holds = 0  # times the robot was stopped (watchdog, pad, deadman)
        self._moving = False  # commands sent since the last stop
        self._held = False  # stopped part way through a movement: no more commands until the next
        self._window = (np.zeros((1, len(self.names))), np.zeros((1, len(self.names))), 0.0)
        # the guard starts from the robot's own posture once it is heard
        self._synced = not link.feedback
        self._last_tick = time.perf_counter()
        self._closing = threading.Event()
        self._told_deadman = False
        self._told_waiting = False
        self._foreign = ""  # why the robot's joint states were not taken, if they were not
        if link.feedback:
            self.node.subscribe(
                link.feedback_topic, "sensor_msgs/msg/JointState", self._heard, Qos(depth=5)
            )
        self._watchdog = threading.Thread(target=self._watch, name="ros2-watchdog", daemon=True)
        self._watchdog.start()
        logger.info(
            "ROS 2: node /%s on %s, domain %d; commands on %s",
            self.node.name,
            link.endpoint,
            link.domain,
            link.trajectory_topic,
        )

    # what the robot says

    def _heard(self, _kind: str, payload: bytes) -> None:
        try:
            _, names, position, _ = ros2.read_joint_state(payload)
        except ValueError as exc:
            logger.warning(
                "ROS 2: a %s message that cannot be read (%s)", self.link.feedback_topic, exc
            )
            return
        index = {n: i for i, n in enumerate(names)}
        missing = [n for n in self.names if n not in index]
        if missing:  # another node's joints (a hand, a base), or another robot: not this one's
            self._foreign = (
                f"; the {self.link.feedback_topic} heard lacks {', '.join(missing[:3])}"
                + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
            )
            return
        q = position[[index[n] for n in self.names]]
        with self._lock:
            self.feedback_t.append(time.time())
            self.feedback_q.append(q)
            if not self._synced:
                self.guard.reset(q)
                self._synced = True

    # what goes out, each tick

    def start(self, t: float) -> None:
        """The robot's description and fixed transforms, kept for late subscribers."""
        self.pubs["/robot_description"].publish(ros2.string_message(self.robot.urdf_text))
        static = static_transforms(self.robot, t)
        if static is not None:
            self.pubs["/tf_static"].publish(static)

    def state(
        self,
        t: float,
        q: np.ndarray,
        axes: np.ndarray,
        buttons: dict[str, bool],
        velocity: np.ndarray | None = None,
    ) -> None:
        """The simulated robot and the pad at time t (seconds since 1970): /joint_states, /tf and
        /joy."""
        velocity = np.zeros_like(q) if velocity is None else velocity
        self.pubs["/joint_states"].publish(ros2.joint_state(t, self.names, q, velocity))
        parents, children, translations, quaternions = joint_transforms(self.robot, q[None])
        self.pubs["/tf"].publish(
            ros2.tf_messages(np.array([t]), parents, children, translations, quaternions)[0]
        )
        ros_axes, ros_buttons = ros_joy(
            np.asarray(axes, dtype=float)[None], {n: np.array([b]) for n, b in buttons.items()}
        )
        self.pubs["/joy"].publish(ros2.joy(t, ros_axes[0], ros_buttons[0]))

    def path(self, topic: str, t: float, points: np.ndarray, step_s: float = 0.0) -> None:
        """Hand paths are for viewers (Foxglove, Rerun); a robot has no use for them."""

    def enabled(self, buttons: dict[str, bool]) -> bool:
        """Whether the deadman button (if one is required) is held."""
        if self.link.deadman is None:
            return True
        if self.link.deadman not in buttons and buttons and not self._told_deadman:
            self._told_deadman = True
            logger.warning(
                "ROS 2: the pad has no button %r (it has %s): the robot will not move",
                self.link.deadman,
                ", ".join(sorted(buttons)),
            )
        return bool(buttons.get(self.link.deadman, False))

    def command(self, targets: np.ndarray | None, allowed: bool) -> None:
        """One tick: the next commanded postures (n, n_joints) of a movement (None between
        movements).

        ``allowed`` is False when the pad is away or the deadman is let go: the robot is stopped,
        and stays so until the next movement starts."""
        self._last_tick = time.perf_counter()
        with self._lock:
            if targets is None or not len(targets):
                # the last command ran to its end, at rest
                self._moving = self._held = self._told_waiting = False
                return
            if not self._synced:
                if not self._told_waiting:  # once a movement, not at every tick
                    logger.warning(
                        "ROS 2: no %s from the robot yet; it is not commanded%s",
                        self.link.feedback_topic,
                        self._foreign,
                    )
                    self._told_waiting = True
                return
            if not allowed or self._held:
                if self._moving:
                    self._stop("the pad is away or the deadman button is released")
                self._held = True
                return
            positions, velocities = self.guard.ahead(targets[:HORIZON_TICKS], self.dt)
            self.guard.step(targets[0], self.dt)
            tail_q, tail_v = self.guard.brake(positions[-1], velocities[-1], self.dt)
            self._send(np.concatenate([positions, tail_q]), np.concatenate([velocities, tail_v]))
            self._moving = True
            self.commanded_t.append(time.time())
            self.commanded_q.append(self.guard.q.copy())

    def idle(self) -> None:
        """A tick with nothing to command: the watchdog stays fed."""
        self._last_tick = time.perf_counter()

    def _send(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        """A trajectory that starts on arrival; every one ends at rest, so a robot that hears no
        more stops."""
        times = self.dt * np.arange(1, len(positions) + 1)
        self.trajectory.publish(
            ros2.joint_trajectory(0.0, self.names, times, positions, velocities)
        )
        self._window = (positions, velocities, time.perf_counter())

    def _stop(self, why: str) -> None:
        """Bring the robot to rest from where the last command has it now (the lock is held)."""
        positions, velocities, sent = self._window
        at = min(int((time.perf_counter() - sent) / self.dt), len(positions) - 1)
        q, v = self.guard.brake(positions[at], velocities[at], self.dt)
        self._send(q, v)
        self.guard.reset(q[-1])
        self._moving = False
        self.holds += 1
        logger.warning("ROS 2: robot stopped: %s", why)

    def _watch(self) -> None:
        while not self._closing.wait(0.01):
            if self._moving and time.perf_counter() - self._last_tick > WATCHDOG_S:
                with self._lock:
                    if self._moving:
                        self._stop(f"no tick for {WATCHDOG_S * 1e3:.0f} ms")

    # the session's record of the robot

    def feedback(self, epoch_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The robot's reported postures: session times (s) and positions (n, n_joints)."""
        with self._lock:
            t = np.array(self.feedback_t) - epoch_s
            q = np.array(self.feedback_q).reshape(-1, len(self.names))
        return t, q

    def tracking(self, forward: Callable[[np.ndarray], np.ndarray] | None = None) -> RobotTracking:
        """How far the robot's reported postures were from the commanded ones at the same moments;
        with ``forward`` (postures (n, n_joints) -> hand points (n, 3)), how far its hand was too:
        the measured path is then the robot's own."""
        with self._lock:
            ft, fq, ct, cq = (
                np.array(self.feedback_t),
                np.array(self.feedback_q),
                np.array(self.commanded_t),
                np.array(self.commanded_q),
            )
        out: RobotTracking = {
            "feedback_samples": len(ft),
            "robot_holds": self.holds,
            "limited_commands": self.guard.limited,
        }
        if len(ct) and len(ft):
            inside = (ft >= ct[0]) & (ft <= ct[-1])
            if inside.any():
                wanted = np.stack(
                    [np.interp(ft[inside], ct, cq[:, j]) for j in range(cq.shape[1])], 1
                )
                error = np.abs(fq[inside] - wanted).max(axis=1)
                out["tracking_error_rad_p95"] = float(np.percentile(error, 95))
                out["tracking_error_rad_max"] = float(error.max())
                if forward is not None:
                    hand = np.linalg.norm(forward(fq[inside]) - forward(wanted), axis=1)
                    out["hand_tracking_error_m_p95"] = float(np.percentile(hand, 95))
                    out["hand_tracking_error_m_max"] = float(hand.max())
        return out

    def close(self) -> None:
        self._closing.set()
        self._watchdog.join(timeout=1.0)
        with self._lock:
            if self._moving:
                self._stop("the session ended")
        self.node.close()
