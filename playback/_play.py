"""The control loop: read the pad, modulate the kept weights, preview, execute on the humanoid."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from playback._kinematics import HandChain
from playback._modulate import Mapping, WeightModulator
from playback._record import COLORS, RerunLog, write_joint_states, write_trajectory_csv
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
        self.trajectories: list[dict] = []  # commanded, per execution: start_s, time_s, positions
        self.hand_paths: list[tuple[float, np.ndarray]] = []  # measured, per execution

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
        # An unreachable sample is clamped to the nearest hand position IK reaches; say how far, per sample.
        info = {"time_scale": scale, "ease_s": ease_s, "ik_error_max_m": float(ik.error.max()),
                "unreachable_samples": int(np.sum(ik.error > 5e-4)), "ik_error_m": ik.error.tolist()}
        return times, np.clip(postures, self.robot.lower, self.robot.upper), info

    def execute(self, sim: Simulation, t_start: float, trajectory: np.ndarray) -> float:
        """Run one modulated trajectory on the robot from time t_start; returns when it ends."""
        target = self.home + trajectory
        q_now = sim.joint_positions()
        times, postures, info = self.plan(q_now, target)
        self.trajectories.append({"start_s": t_start, "time_s": times, "positions": postures})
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
        self.hand_paths.append((t_start + float(run.time_s[-1]), run.hand[on_path] - self.home))
        self.log.hand(t_abs, run.hand[::decimate])
        self.report.executions.append({"start_s": t_start, "duration_s": float(run.time_s[-1]),
                                       "hand_error_p95_m": float(np.percentile(errors, 95)), **info})
        return t_start + float(run.time_s[-1])


def play(robot: Robot, scene: PlaybackScene, pad, *, rrd: str | Path | None, mcap: str | Path,
         mapping: Mapping | None = None, serve: bool = False, connect: str | None = None,
         csv: str | Path | None = None, duration_s: float | None = None, settings: dict | None = None) -> dict:
    """Run a pad (scripted or live) against a selection; write the recording, the session MCAP and a CSV.

    Whenever the pad's ``execute`` button goes down (or once at the end of a
    script without that button), the current y~ runs on the simulated
    humanoid. A live pad runs until its quit button, ``duration_s``, or
    Ctrl-C; whichever ends it, every file is completed and closed.
    """
    mapping = mapping or Mapping()
    modulator = WeightModulator(scene.bases, scene.weights, scene.rest, mapping)
    log = RerunLog(rrd, robot, k=len(scene.weights), serve=serve, connect=connect)
    try:
        loop = _Loop(robot, scene, pad, modulator, log, duration_s)
        summary = loop.run()
        grid, q = _joint_timeline(loop.session, robot)
        run_settings = {"mapping": mapping.to_dict(), "loop_hz": LOOP_HZ, **(settings or {})}
        report = {k: v for k, v in summary.items() if k != "execution_details"}
        write_joint_states(mcap, robot.joint_names, grid, q, trajectories=loop.session.trajectories,
                           joy=(loop.ticks, loop.axes, loop.buttons), hand_paths=loop.session.hand_paths,
                           metadata={"settings": run_settings, "report": report})
        if csv is not None:
            write_trajectory_csv(csv, robot.joint_names, loop.session.trajectories)
        log.close()
    except BaseException:
        log.abort()
        raise
    return {**summary, "settings": run_settings, "rrd": str(rrd) if rrd else None, "mcap": str(mcap),
            "csv": str(csv) if csv else None}


def _log_scene(log: RerunLog, scene: PlaybackScene, home: np.ndarray) -> None:
    log.static_path("demonstration", home + scene.demonstration, COLORS["demonstration"])
    log.static_path("reconstruction", home + scene.reconstruction, COLORS["reconstruction"])
    for i, (basis, w) in enumerate(zip(scene.bases, scene.weights, strict=True)):
        log.static_path(f"selection/basis_{i}", home + w * basis, (150, 150, 150), 0.0008)


class _Loop:
    """The 100 Hz loop: read the pad, update x~, preview y~, execute on a rising execute button."""

    def __init__(self, robot: Robot, scene: PlaybackScene, pad, modulator: WeightModulator, log: RerunLog,
                 duration_s: float | None):
        self.robot, self.scene, self.pad, self.modulator, self.log = robot, scene, pad, modulator, log
        self.session = Session(robot, scene, modulator, log)
        self.duration_s = duration_s if duration_s is not None else pad.duration_s
        self.ticks: list[float] = []
        self.axes_rows: list[np.ndarray] = []
        self.weight_rows: list[np.ndarray] = []
        self.button_rows: list[dict[str, bool]] = []
        self.latency_s: list[float] = []
        self.held_ticks = 0
        self.interrupted = False
        self.loop_s = 0.0

    def run(self) -> dict:
        _log_scene(self.log, self.scene, self.session.home)
        with Simulation(self.robot) as sim:
            self.session.timeline_t.append(np.array([0.0]))
            self.session.timeline_q.append(sim.joint_positions()[None])
            start = time.perf_counter()
            try:
                self._ticks(sim)
            except KeyboardInterrupt:
                self.interrupted = True  # stop here; the files are still completed below
            self.loop_s = time.perf_counter() - start
        self._log_series()
        return self.session.report.summary() | {
            "ticks": len(self.ticks), "held_ticks": self.held_ticks, "interrupted": self.interrupted,
            "loop_hz": len(self.ticks) / self.loop_s if self.loop_s > 0 else 0.0,
            "latency_ms_p95": float(np.percentile(self.latency_s, 95) * 1e3) if self.latency_s else 0.0}

    def _ticks(self, sim: Simulation) -> None:
        pressed_before: dict[str, bool] = {}
        busy_until, weights, i = -1.0, self.modulator.current.copy(), 0
        has_execute = False
        wall0 = time.perf_counter()
        while self.duration_s is None or i / LOOP_HZ <= self.duration_s + 1e-9:
            t = i / LOOP_HZ
            if self.pad.live:  # keep to the wall clock; a script runs as fast as it can
                time.sleep(max(0.0, wall0 + t - time.perf_counter()))
            start = time.perf_counter()
            state = self.pad.read(t)
            has_execute = has_execute or "execute" in state.buttons
            edge = {n: b and not pressed_before.get(n, False) for n, b in state.buttons.items()}
            pressed_before = dict(state.buttons)
            if edge.get("quit"):
                break
            weights = self._update(state, edge, weights)
            preview = self.modulator.trajectory(weights)
            self.latency_s.append(time.perf_counter() - start)
            if i % 10 == 0:  # the preview at 10 Hz is plenty for the viewer
                self.log.path_at("preview", t, self.session.home + preview, COLORS["preview"])
            self._record(t, state, weights)
            if edge.get("execute") and state.connected and t >= busy_until:
                busy_until = self.session.execute(sim, t, preview)
            i += 1
        if not has_execute and self.ticks:
            self.session.execute(sim, self.ticks[-1], self.modulator.trajectory(weights))

    def _update(self, state, edge: dict, weights: np.ndarray) -> np.ndarray:
        """x~ after one reading: a pad that is away or reports NaN holds everything still."""
        if not state.connected or not np.all(np.isfinite(state.axes)):
            self.held_ticks += 1
            return weights
        if edge.get("reset"):
            self.modulator.reset()
        if edge.get("next") or edge.get("previous"):
            self.modulator.cycle(1 if edge.get("next") else -1)
        return self.modulator.weights_for(state.axes, 1.0 / LOOP_HZ)

    def _record(self, t: float, state, weights: np.ndarray) -> None:
        self.ticks.append(t)
        self.axes_rows.append(np.asarray(state.axes, dtype=float))
        self.weight_rows.append(weights)
        self.button_rows.append(dict(state.buttons))

    @property
    def axes(self) -> np.ndarray:
        return np.array(self.axes_rows).reshape(-1, 4)

    @property
    def buttons(self) -> dict[str, np.ndarray]:
        names = dict.fromkeys(name for row in self.button_rows for name in row)  # every button, first seen first
        return {n: np.array([row.get(n, False) for row in self.button_rows], dtype=np.int32) for n in names}

    def _log_series(self) -> None:
        if not self.ticks:
            return
        ticks = np.array(self.ticks)
        self.log.scalars("sticks", "axis", ticks, np.nan_to_num(self.axes, nan=0.0))
        self.log.scalars("weights", "w", ticks, np.array(self.weight_rows))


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
