"""The humanoid in PyBullet: execute a joint trajectory with position control, measure the hand."""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np

from playback._robot import Robot


@contextlib.contextmanager
def stdout_to_stderr():
    """Send what native code prints to stdout (PyBullet's banner) to stderr instead.

    ``--json`` promises that stdout holds only the JSON; PyBullet writes
    from C, below Python's ``sys.stdout``, so the file descriptor itself is
    redirected.

    Returns
    -------
    contextmanager
        stdout's file descriptor points at stderr inside it.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _pybullet():
    with stdout_to_stderr():
        import pybullet

    return pybullet


@dataclass(frozen=True)
class Execution:
    """What the simulated robot did.

    Attributes
    ----------
    time_s : ndarray of shape (n_steps,)
        Simulation time of each measurement, from the start of the move.
    commanded : ndarray of shape (n_steps, n_joints)
        Joint targets sent, radians, always within limits.
    measured : ndarray of shape (n_steps, n_joints)
        Joint angles the simulation reached.
    hand : ndarray of shape (n_steps, 3)
        Measured hand point, root frame, metres.
    """

    time_s: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    hand: np.ndarray


def physics_targets(
    robot: Robot, time_step: float, time_s: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What position control is sent at each physics step of a joint trajectory: (steps, targets,
    velocities).

    Pure arithmetic, no simulator: a movement can be prepared off the control
    loop's tick path and then stepped a tick at a time (``Simulation.run``).
    The target sent before a step is where the joint should be after it.
    """
    steps = np.arange(time_step, time_s[-1] - time_s[0] + 1e-12, time_step)
    targets = np.clip(
        np.stack(
            [np.interp(steps, time_s - time_s[0], q[:, j]) for j in range(q.shape[1])], axis=1
        ),
        robot.lower,
        robot.upper,
    )
    velocities = (
        np.gradient(targets, time_step, axis=0) if len(steps) > 1 else np.zeros_like(targets)
    )
    return steps, targets, velocities


class Simulation:
    """A PyBullet world with the robot's torso fixed in place; DIRECT mode (no window).

    Use as a context manager so the physics server is always disconnected.

    Parameters
    ----------
    robot : Robot
    time_step : float
    """

    def __init__(self, robot: Robot, *, time_step: float = 1.0 / 1000.0):
        self.robot = robot
        self.time_step = time_step
        self._p = _pybullet()
        self._client: int | None = None
        self.stops = 0  # joint-steps a hard stop caught (see _hard_stops)
        self.stop_depth_rad = 0.0  # how far past a limit the physics had carried a joint, at most

    def __enter__(self) -> Simulation:
        p = self._p
        with stdout_to_stderr():
            self._client = p.connect(p.DIRECT)
            self._body = p.loadURDF(
                str(self.robot.urdf_path),
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=self._client,
            )
        p.setGravity(0, 0, -9.81, physicsClientId=self._client)
        p.setTimeStep(self.time_step, physicsClientId=self._client)
        infos = [
            p.getJointInfo(self._body, j, physicsClientId=self._client)
            for j in range(p.getNumJoints(self._body, physicsClientId=self._client))
        ]
        names = [info[1].decode() for info in infos]
        links = [info[12].decode() for info in infos]  # PyBullet's link j is joint j's child
        self._indices = [names.index(n) for n in self.robot.joint_names]
        self._ee = links.index(self.robot.end_effector_link)  # the link that carries the hand point
        self.reset(self.robot.rest)
        return self

    def __exit__(self, *exc) -> None:
        if self._client is not None:
            self._p.disconnect(physicsClientId=self._client)
            self._client = None

    def reset(self, q: np.ndarray) -> None:
        """Place the robot at posture q (all joints, radians) at rest."""
        for index, value in zip(self._indices, q, strict=True):
            self._p.resetJointState(
                self._body, index, float(value), 0.0, physicsClientId=self._client
            )

    def joint_positions(self) -> np.ndarray:
        states = self._p.getJointStates(self._body, self._indices, physicsClientId=self._client)
        return np.array([s[0] for s in states])

    def hand_point(self) -> np.ndarray:
        state = self._p.getLinkState(
            self._body, self._ee, computeForwardKinematics=True, physicsClientId=self._client
        )
        rotation = np.array(self._p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]) + rotation @ self.robot.end_effector_offset

    def execute(self, time_s: np.ndarray, q: np.ndarray) -> Execution:
        """Track joint trajectory q (n_samples, n_joints) given at times time_s with position
        control.

        Targets between samples are interpolated linearly at the physics
        rate and clipped to the joint limits before they are sent.
        """
        steps, targets, velocities = physics_targets(self.robot, self.time_step, time_s, q)
        measured, hand = self.run(targets, velocities)
        return Execution(time_s=steps, commanded=targets, measured=measured, hand=hand)

    def run(self, targets: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One physics step per row of targets (n_steps, n_joints): the measured joints and hand
        after each."""
        p, body, indices, client = self._p, self._body, self._indices, self._client
        lower, upper = self.robot.lower, self.robot.upper
        effort = [j.effort for j in self.robot.joints]
        gains = [1.0] * len(effort)
        measured = np.empty_like(targets)
        hand = np.empty((len(targets), 3))
        # Lists made once for the whole chunk: a live session steps ten of these every tick.
        for i, (target, velocity) in enumerate(
            zip(targets.tolist(), velocities.tolist(), strict=True)
        ):
            p.setJointMotorControlArray(
                body,
                indices,
                p.POSITION_CONTROL,
                targetPositions=target,
                targetVelocities=velocity,
                forces=effort,
                positionGains=gains,
                velocityGains=gains,
                physicsClientId=client,
            )
            p.stepSimulation(physicsClientId=client)
            measured[i] = self._hard_stops(self.joint_positions(), lower, upper)
            hand[i] = self.hand_point()
        return measured, hand

    def _hard_stops(self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """A joint the physics carried past its limit stops there, at rest, as on a real servo's end
        stop.

        PyBullet's joint limits are soft constraints: a joint swung hard into one (or pushed by its
        neighbours' coupling) goes past it by a few hundredths of a radian before it is pulled back.
        Every such stop is counted (``stops``, ``stop_depth_rad``) and reported by the session.
        """
        beyond = (q < lower) | (q > upper)
        if not beyond.any():
            return q
        stopped = np.clip(q, lower, upper)
        self.stops += int(beyond.sum())
        self.stop_depth_rad = max(self.stop_depth_rad, float(np.abs(q - stopped).max()))
        for j in np.flatnonzero(beyond):
            self._p.resetJointState(
                self._body, self._indices[j], float(stopped[j]), 0.0, physicsClientId=self._client
            )
        return stopped
