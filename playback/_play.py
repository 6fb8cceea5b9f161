"""The control loop: read the pad, modulate the kept weights, preview, execute on the humanoid."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from playback._kinematics import HandChain
from playback._modulate import WeightModulator
from playback._record import COLORS, RerunLog, write_joint_states
from playback._robot import Robot
from playback._sim import Simulation

LOOP_HZ = 100.0
VELOCITY_MARGIN = 0.9  # plan for 90 % of each joint's velocity limit
MIN_EASE_S = 0.4


@dataclass(frozen=True)
class PlaybackScene:
    """What a session needs to know about the selection, all in the robot frame, metres.

    Attributes
    ----------
    time_s : ndarray of shape (n_samples,)
    bases : ndarray of shape (k, n_samples, 3)
        The kept bases' trajectories.
    weights : ndarray of shape (k,)
    rest : ndarray of shape (n_samples, 3)
        D x* without the kept bases' share.
    demonstration, reconstruction : ndarray of shape (n_samples, 3)
    """

    time_s: np.ndarray
    bases: np.ndarray
    weights: np.ndarray
    rest: np.ndarray
    demonstration: np.ndarray
    reconstruction: np.ndarray
    labels: list[str] = field(default_factory=list)


@dataclass
class PlaybackReport:
    executions: list[dict] = field(default_factory=list)
    samples: int = 0
    hand_errors: list[np.ndarray] = field(default_factory=list)
    max_joint_limit_violation_rad: float = 0.0

    def summary(self) -> dict:
        errors = np.concatenate(self.hand_errors) if self.hand_errors else np.zeros(1)
        return {
            "samples": self.samples,
            "executions": len(self.executions),
            "hand_error_p95_m": float(np.percentile(errors, 95)),
            "hand_error_max_m": float(errors.max()),
            "max_joint_limit_violation_rad": self.max_joint_limit_violation_rad,
            "execution_details": self.executions,
        }


def quintic(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """n postures from q0 to q1 along a minimum-jerk path (rest to rest)."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    return q0 + (q1 - q0) * (u**3 * (10 - 15 * u + 6 * u * u))


def time_scale(time_s: np.ndarray, q: np.ndarray, limits: np.ndarray) -> float:
    """The factor (>= 1) by which to slow a trajectory so no joint exceeds its velocity limit."""
    velocity = np.abs(np.diff(q, axis=0)) / np.diff(time_s)[:, None]
    return float(max(1.0, (velocity / (VELOCITY_MARGIN * limits)).max()))


class Session:
    """One playback session: the robot in simulation, the kinematics, and the logs."""

    def __init__(self, robot: Robot, scene: PlaybackScene, modulator: WeightModulator, log: RerunLog):
        self.robot, self.scene, self.modulator, self.log = robot, scene, modulator, log
        self.chain = HandChain(robot)
        self.home = self.chain.home()
        self.report = PlaybackReport()
        self.timeline_t: list[np.ndarray] = []
        self.timeline_q: list[np.ndarray] = []

    def plan(self, q_now: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """Joint trajectory (times, postures) for hand path ``target``, eased in from ``q_now``."""
        chain_now = q_now[self.robot.chain_indices]
        ik = self.chain.solve_paths(target, q0=chain_now)
        q = self.robot.full_posture(ik.q)
        scale = time_scale(self.scene.time_s, q, self.robot.velocity_limits)
        t_move = (self.scene.time_s - self.scene.time_s[0]) * scale
        distance = np.abs(q[0] - q_now)
        ease_s = max(MIN_EASE_S, float((1.875 * distance / (VELOCITY_MARGIN * self.robot.velocity_limits)).max()))
        n_ease = max(int(ease_s * LOOP_HZ), 2)
        t_ease = np.linspace(0.0, ease_s, n_ease)
        times = np.concatenate([t_ease, ease_s + t_move[1:] + 1e-9])
        postures = np.concatenate([quintic(q_now, q[0], n_ease), q[1:]])
        info = {"time_scale": scale, "ease_s": ease_s, "ik_error_max_m": float(ik.error.max()),
                "unreachable_samples": int(np.sum(ik.error > 5e-4))}
        return times, np.clip(postures, self.robot.lower, self.robot.upper), info

    def execute(self, sim: Simulation, t_start: float, trajectory: np.ndarray) -> float:
        """Run one modulated trajectory on the robot from time t_start; returns when it ends."""
        target = self.home + trajectory
        q_now = sim.joint_positions()
        times, postures, info = self.plan(q_now, target)
        run = sim.execute(times, postures)
        ease_s = info["ease_s"]
        on_path = run.time_s >= ease_s
        wanted = np.stack([np.interp((run.time_s[on_path] - ease_s) / info["time_scale"],
                                     self.scene.time_s - self.scene.time_s[0], target[:, k]) for k in range(3)], 1)
        errors = np.linalg.norm(run.hand[on_path] - wanted, axis=1)
        violation = max(float(np.maximum(run.measured - self.robot.upper, 0).max()),
                        float(np.maximum(self.robot.lower - run.measured, 0).max()),
                        float(np.maximum(run.commanded - self.robot.upper, 0).max()),
                        float(np.maximum(self.robot.lower - run.commanded, 0).max()))
        self.report.max_joint_limit_violation_rad = max(self.report.max_joint_limit_violation_rad, violation)
        self.report.hand_errors.append(errors)
        self.report.samples += len(trajectory)
        decimate = max(int(round(1.0 / (LOOP_HZ * sim.time_step))), 1)
        t_abs = t_start + run.time_s[::decimate]
        self.timeline_t.append(t_abs)
        self.timeline_q.append(run.measured[::decimate])
        self.log.path_at("executed", t_start + run.time_s[-1], run.hand[on_path], COLORS["executed"], 0.002)
        self.log.hand(t_abs, run.hand[::decimate])
        self.report.executions.append({"start_s": t_start, "duration_s": float(run.time_s[-1]),
                                       "hand_error_p95_m": float(np.percentile(errors, 95)), **info})
        return t_start + float(run.time_s[-1])


def play(robot: Robot, scene: PlaybackScene, pad, *, rrd: str | Path, mcap: str | Path,
         gain: float = 0.5) -> dict:
    """Replay a pad (scripted or live) against a selection; write the .rrd and the joint-state MCAP.

    Whenever the pad's ``execute`` button goes down (or once at the end when
    it has no such button), the current y~ runs on the simulated humanoid.
    """
    k = len(scene.weights)
    modulator = WeightModulator(scene.bases, scene.weights, scene.rest, gain=gain)
    log = RerunLog(rrd, robot, k=k)
    try:
        summary, session = _run(robot, scene, pad, modulator, log)
        write_joint_states(mcap, robot.joint_names, *_joint_timeline(session, robot))
        log.close()
    except BaseException:
        log.abort()
        raise
    return {**summary, "rrd": str(rrd), "mcap": str(mcap)}


def _log_scene(log: RerunLog, scene: PlaybackScene, home: np.ndarray) -> None:
    log.static_path("demonstration", home + scene.demonstration, COLORS["demonstration"])
    log.static_path("reconstruction", home + scene.reconstruction, COLORS["reconstruction"])
    for i, (basis, w) in enumerate(zip(scene.bases, scene.weights, strict=True)):
        log.static_path(f"selection/basis_{i}", home + w * basis, (150, 150, 150), 0.0008)


def _run(robot: Robot, scene: PlaybackScene, pad, modulator: WeightModulator, log: RerunLog):
    session = Session(robot, scene, modulator, log)
    _log_scene(log, scene, session.home)
    ticks = np.arange(0.0, pad.duration_s + 1e-9, 1.0 / LOOP_HZ)
    axes_log, weights_log = np.zeros((len(ticks), 4)), np.zeros((len(ticks), len(scene.weights)))
    busy_until, pressed_before = -1.0, False
    has_execute = "execute" in pad.read(0.0).buttons
    with Simulation(robot) as sim:
        session.timeline_t.append(np.array([0.0]))
        session.timeline_q.append(sim.joint_positions()[None])
        for i, t in enumerate(ticks):
            state = pad.read(float(t))
            weights = modulator.weights_for(state.axes)
            axes_log[i], weights_log[i] = state.axes, weights
            if i % 10 == 0:  # the preview at 10 Hz is plenty for the viewer
                log.path_at("preview", float(t), session.home + modulator.trajectory(weights), COLORS["preview"])
            pressed = state.buttons.get("execute", False)
            if pressed and not pressed_before and t >= busy_until:
                busy_until = session.execute(sim, float(t), modulator.trajectory(weights))
            pressed_before = pressed
        if not has_execute:
            session.execute(sim, float(ticks[-1]), modulator.trajectory(weights))
    log.scalars("sticks", "axis", ticks, axes_log)
    log.scalars("weights", "w", ticks, weights_log)
    return session.report.summary(), session


def _joint_timeline(session: Session, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Joint states for the whole session at LOOP_HZ: executions as measured, holding still between them."""
    t = np.concatenate(session.timeline_t)
    q = np.concatenate(session.timeline_q)
    order = np.argsort(t, kind="stable")
    t, q = t[order], q[order]
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / LOOP_HZ)
    index = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    session.log.joints(grid, q[index])
    return grid, q[index]
