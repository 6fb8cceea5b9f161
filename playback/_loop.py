"""The one control loop: read a device, ask an interface what to do, move the robot, log the session.

Every interface (the paper's spiral modulation, the direct Cartesian
baseline, a study trial) runs in this loop, so pacing, holding, quitting,
executing, joint limits, the simulation and the session files are written
once:

* **pacing**: a live device keeps to the wall clock at ``LOOP_HZ``; a script
  runs as fast as it can, on the same tick times;
* **holding**: while the device is away or reports NaN, the interface is not
  asked; its last command stands, nothing executes, the robot holds still;
* **buttons**: ``quit`` and ``execute`` act on a rising edge, the same for
  every interface; a script without an ``execute`` column executes once at
  its end;
* **limits**: every command sent to the robot is clipped to the position
  limits (with a margin while tracking) and slowed to ``VELOCITY_MARGIN`` of
  each velocity limit;
* **sinks**: one Rerun recording (file, server, viewer), one session MCAP and
  an optional CSV, completed and closed however the session ends.

The robot's state is sampled at the tick times themselves, so the joint
angles and the hand point logged at one time stamp belong to the same
instant.
"""

from __future__ import annotations

import bisect
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from playback._kinematics import HandChain
from playback._record import COLORS, NullLog, RerunLog, write_joint_states, write_trajectory_csv
from playback._robot import Robot
from playback._sim import Simulation
from playback._sticks import PadState

if TYPE_CHECKING:
    from playback._foxglove import FoxgloveLive

logger = logging.getLogger(__name__)

LOOP_HZ = 100.0
VELOCITY_MARGIN = 0.9  # plan for 90 % of each joint's velocity limit
MIN_EASE_S = 0.4
LIMIT_MARGIN_RAD = 0.02  # every command stays this far inside the limits: a joint stopped at speed overshoots
SOFT_BAND_RAD = 0.1  # an executed path bends smoothly towards a limit's margin over this last stretch
PREVIEW_EVERY = 10  # ticks between logged previews: 10 Hz is plenty for the viewer


# --- what the loop talks to ------------------------------------------------------------------

@runtime_checkable
class InputDevice(Protocol):
    """A source of pad readings: a real gamepad, a stick script, a virtual pad, a recorder around any of them.

    ``live`` devices are paced to the wall clock; ``duration_s`` is where a
    script ends (None: until quit, ``--duration`` or Ctrl-C).
    """

    live: bool

    @property
    def duration_s(self) -> float | None: ...

    def connect(self) -> InputDevice: ...

    def read(self, t: float) -> PadState: ...

    def disconnect(self) -> None: ...

    def __enter__(self) -> InputDevice: ...

    def __exit__(self, *exc: object) -> None: ...


@dataclass(frozen=True)
class RobotState:
    """The robot at a tick, as measured in simulation.

    Attributes
    ----------
    time_s : float
    q : ndarray of shape (n_joints,)
        Joint angles, radians.
    hand : ndarray of shape (3,)
        The hand point relative to its home position, robot frame, metres.
    busy : bool
        An executed movement is still under way.
    reachable : ndarray of shape (3,) or None
        Where the last tracked target could be reached (relative to home),
        when it could not be reached exactly; an interface clamps its target
        there so it does not run away beyond the arm's reach.
    """

    time_s: float
    q: np.ndarray
    hand: np.ndarray
    busy: bool = False
    reachable: np.ndarray | None = None


@dataclass(frozen=True)
class Movement:
    """An executed movement as measured: the hand path on the commanded path (after the ease-in)."""

    start_s: float
    end_s: float
    path: np.ndarray  # (n_steps, 3), relative to home, at the simulation's rate


@dataclass(frozen=True)
class Tick:
    """What an interface is told each tick: the time, the pad, its buttons' rising edges, the robot,
    and the executed movement that finished since the last tick, if one did."""

    time_s: float
    dt: float
    pad: PadState
    pressed: dict[str, bool]
    robot: RobotState
    finished: Movement | None = None


@dataclass(frozen=True)
class Preview:
    """Show a movement (and the weights behind it) without moving the robot."""

    path: np.ndarray | None = None  # (n_samples, 3), relative to home
    weights: np.ndarray | None = None


@dataclass(frozen=True)
class Execute:
    """Run a hand path on the robot: solved by IK, eased in, slowed to the velocity limits, executed."""

    path: np.ndarray  # (n_samples, 3), relative to home
    time_s: np.ndarray  # (n_samples,)
    weights: np.ndarray | None = None


@dataclass(frozen=True)
class Track:
    """Move the hand towards a target this tick (velocity-limited), as direct control does."""

    target: np.ndarray  # (3,), relative to home
    path: np.ndarray | None = None  # an optional reference to show, e.g. the target being followed
    weights: np.ndarray | None = None


Command = Preview | Execute | Track


class Interface(Protocol):
    """A way of turning pad readings into robot commands; the loop asks it once a tick.

    ``n_weights`` sizes the viewer's weight plot (0: none); ``begin`` logs
    static context (a demonstration, the kept bases) once; ``settings`` is
    recorded in the session MCAP; ``finished`` ends the session (a study
    after its last trial).
    """

    name: str
    finished: bool

    @property
    def n_weights(self) -> int: ...

    def begin(self, log: RerunLog, home: np.ndarray) -> None: ...

    def step(self, tick: Tick) -> Command: ...

    def settings(self) -> dict: ...


# --- what the loop reports -------------------------------------------------------------------

@dataclass(frozen=True)
class ExecutionReport:
    """One executed movement: when, how it was timed, how well the robot followed it."""

    start_s: float
    duration_s: float
    hand_error_p95_m: float
    time_scale: float
    ease_s: float
    ik_error_max_m: float
    unreachable_samples: int
    ik_error_m: list[float]
    clipped_samples: int = 0  # samples of the path held inside the limits' margin


@dataclass(frozen=True)
class SessionReport:
    """What a session did; ``to_dict()`` gives the JSON that ``pipeline play --json`` prints."""

    interface: str
    ticks: int
    held_ticks: int
    samples: int
    executions: tuple[ExecutionReport, ...]
    tracked_ticks: int
    interrupted: bool
    loop_hz: float
    latency_ms_p95: float
    hand_error_p95_m: float
    hand_error_max_m: float
    max_joint_limit_violation_rad: float
    settings: dict = field(default_factory=dict)
    files: dict[str, str | None] = field(default_factory=dict)
    limit_stops: int = 0  # joint-steps that met a hard stop: the physics would have carried them past a limit
    limit_stop_depth_rad: float = 0.0  # how far past, at most, before the stop

    @property
    def n_executions(self) -> int:
        """Executed movements; a tracking session counts as one."""
        return len(self.executions) + (1 if self.tracked_ticks else 0)

    def summary(self) -> dict:
        """The figures without per-execution detail (stored as the MCAP's ``report`` metadata)."""
        out = {k: v for k, v in asdict(self).items() if k not in ("executions", "settings", "files")}
        return out | {"executions": self.n_executions}

    def to_dict(self) -> dict:
        return self.summary() | {"execution_details": [asdict(e) for e in self.executions],
                                 "settings": self.settings, **self.files}


@dataclass(frozen=True)
class SessionSinks:
    """Where a session is logged: an .rrd file, a gRPC server (``serve``), a viewer URL, the MCAP, a CSV."""

    mcap: str | Path
    rrd: str | Path | None = None
    serve: bool = False
    connect: str | None = None
    csv: str | Path | None = None
    foxglove: int | None = None  # a port: the session live over the Foxglove WebSocket protocol
    compression: str = "lz4"  # of the session MCAP's chunks: lz4, zstd or none


# --- planning a movement ---------------------------------------------------------------------

def quintic(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """n postures from q0 to q1 along a minimum-jerk path (rest to rest)."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    return q0 + (q1 - q0) * (u**3 * (10 - 15 * u + 6 * u * u))


def time_scale(time_s: np.ndarray, q: np.ndarray, limits: np.ndarray) -> float:
    """The factor (>= 1) by which to slow a trajectory so no joint exceeds its velocity limit."""
    velocity = np.abs(np.diff(q, axis=0)) / np.diff(time_s)[:, None]
    return float(max(1.0, (velocity / (VELOCITY_MARGIN * limits)).max()))


def soft_limits(q: np.ndarray, low: np.ndarray, high: np.ndarray, band: float = SOFT_BAND_RAD) -> np.ndarray:
    """q with each joint bent smoothly (tanh) into [low, high] over the last ``band`` before either bound.

    Unlike a clip, the path's slope goes to zero at the bound, so a joint
    decelerates on its way there instead of stopping dead at speed (which
    the simulated servo overshoots). Values well inside are unchanged.
    """
    band = np.minimum(band, 0.25 * (high - low))
    top, bottom = high - band, low + band
    out = np.asarray(q, dtype=float).copy()
    above, below = out > top, out < bottom
    out = np.where(above, top + band * np.tanh((out - top) / band), out)
    return np.where(below, bottom - band * np.tanh((bottom - out) / band), out)


def plan_execution(robot: Robot, chain: HandChain, q_now: np.ndarray, target: np.ndarray,
                   time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Joint trajectory (times, postures) for the hand path ``target`` (root frame), eased in from ``q_now``.

    The path is solved by IK from the current posture (an unreachable sample
    is clamped to the nearest hand position IK reaches), slowed down where a
    joint would pass ``VELOCITY_MARGIN`` of its limit, preceded by a
    minimum-jerk ease from ``q_now`` to its first posture, and clipped to the
    position limits. The last time is a whole number of ticks, so the robot
    is sampled at tick times throughout.
    """
    ik = chain.solve_paths(target, q0=q_now[robot.chain_indices])
    low, high = robot.lower + LIMIT_MARGIN_RAD, robot.upper - LIMIT_MARGIN_RAD
    raw = robot.full_posture(ik.q)
    q = soft_limits(raw, low, high)  # before timing, so the slowing-down knows the bent path
    scale = time_scale(time_s, q, robot.velocity_limits)
    t_move = (time_s - time_s[0]) * scale
    distance = np.abs(q[0] - q_now)
    ease_s = max(MIN_EASE_S, float((1.875 * distance / (VELOCITY_MARGIN * robot.velocity_limits)).max()))
    n_ease = max(int(ease_s * LOOP_HZ), 2)
    times = np.concatenate([np.linspace(0.0, ease_s, n_ease), ease_s + t_move[1:] + 1e-9])
    postures = np.concatenate([quintic(q_now, q[0], n_ease), q[1:]])
    end = np.ceil(times[-1] * LOOP_HZ - 1e-6) / LOOP_HZ
    if end > times[-1] + 1e-9:  # hold the last posture to the next tick
        times, postures = np.append(times, end), np.vstack([postures, postures[-1]])
    info = {"time_scale": scale, "ease_s": ease_s, "ik_error_max_m": float(ik.error.max()),
            "unreachable_samples": int(np.sum(ik.error > 5e-4)), "ik_error_m": ik.error.tolist(),
            "clipped_samples": int(np.sum(np.any(np.abs(raw - q) > 1e-3, axis=1)))}
    return times, np.clip(postures, low, high), info


# --- the loop --------------------------------------------------------------------------------

class _Timeline:
    """The robot sampled at every tick time, and what each tick read and chose."""

    def __init__(self) -> None:
        self.robot_t: list[float] = []
        self.robot_q: list[np.ndarray] = []
        self.robot_hand: list[np.ndarray] = []  # root frame
        self.ticks: list[float] = []
        self.axes: list[np.ndarray] = []
        self.buttons: list[dict[str, bool]] = []
        self.weights: list[np.ndarray] = []
        self.latency_s: list[float] = []
        self.trajectories: list[dict] = []  # commanded, per movement: start_s, time_s, positions
        self.hand_paths: list[tuple[float, np.ndarray, float]] = []  # measured: end, path from home, step
        self.hand_errors: list[np.ndarray] = []
        self.executions: list[ExecutionReport] = []
        self.track_t: list[float] = []
        self.track_q: list[np.ndarray] = []
        self.track_targets: list[np.ndarray] = []
        self.track_hand: list[np.ndarray] = []
        self.violation = 0.0
        self.stops, self.stop_depth_rad = 0, 0.0
        self.held = 0  # ticks the device was away or gave NaN
        self.samples = 0  # hand-path samples executed

    def add_robot(self, t: float, q: np.ndarray, hand: np.ndarray) -> None:
        self.robot_t.append(t)
        self.robot_q.append(q)
        self.robot_hand.append(hand)

    def button_columns(self) -> dict[str, np.ndarray]:
        names = dict.fromkeys(name for row in self.buttons for name in row)  # every button, first seen first
        return {n: np.array([row.get(n, False) for row in self.buttons], dtype=np.int32) for n in names}


class ControlLoop:
    """Runs one session of an interface against a device on the simulated robot, and logs it.

    Parameters
    ----------
    robot : Robot
    interface : Interface
    device : InputDevice
        Already connected (use it as a context manager around ``run``).
    sinks : SessionSinks
    duration_s : float, optional
        Stop after this long (default: the device's own duration, or never).
    settings : dict, optional
        Recorded with the session, beside the interface's own settings.
    """

    def __init__(self, robot: Robot, interface: Interface, device: InputDevice, sinks: SessionSinks, *,
                 duration_s: float | None = None, settings: dict | None = None):
        self.robot, self.interface, self.device, self.sinks = robot, interface, device, sinks
        self.duration_s = duration_s if duration_s is not None else device.duration_s
        self.extra_settings = settings or {}
        self.chain = HandChain(robot)
        self.home = self.chain.home()
        self.dt = 1.0 / LOOP_HZ
        self.step_limit = VELOCITY_MARGIN * robot.velocity_limits * self.dt
        self._reachable: np.ndarray | None = None
        self._told = 0  # executed movements the interface has been told of
        self._epoch_s = 0.0
        self.log: RerunLog | None = None
        self.live: FoxgloveLive | None = None  # while the session is served live

    def run(self) -> SessionReport:
        """Run until the device's quit button, the duration, the script's end or Ctrl-C; write every file."""
        sinks = self.sinks
        log = self.log = (RerunLog(sinks.rrd, self.robot, k=self.interface.n_weights, serve=sinks.serve,
                                   connect=sinks.connect) if sinks.rrd or sinks.serve or sinks.connect else NullLog())
        try:
            if sinks.foxglove is not None:
                from playback._foxglove import FoxgloveLive  # the WebSocket server only when asked for

                self.live = FoxgloveLive(sinks.foxglove, self.robot, self.home)
            self.interface.begin(log, self.home)
            timeline = _Timeline()
            interrupted, loop_s = self._run_ticks(timeline, log)
            settings = {"interface": self.interface.name, **self.interface.settings(), "loop_hz": LOOP_HZ,
                        "epoch_s": self._epoch_s, **self.extra_settings}  # the files' time = epoch + session
            report = self._report(timeline, interrupted, loop_s, settings)
            logger.info("%s session: %d ticks at %.0f Hz, %d movement(s), hand error p95 %.2f mm", report.interface,
                     report.ticks, report.loop_hz, report.n_executions, report.hand_error_p95_m * 1e3)
            self._write(timeline, log, report)
            log.close()
        except BaseException:
            log.abort()
            raise
        finally:
            if self.live is not None:
                self.live.close()
        return report

    # one tick after another

    def _run_ticks(self, timeline: _Timeline, log: RerunLog) -> tuple[bool, float]:
        interrupted = False
        # A live session (a pad, or a script watched live) is stamped by the wall clock; a script alone by 0.
        self._epoch_s = time.time() if self.device.live or self.sinks.foxglove is not None else 0.0
        with Simulation(self.robot) as sim:
            timeline.add_robot(0.0, sim.joint_positions(), sim.hand_point())
            start = time.perf_counter()  # the loop's own rate: the simulator's start-up is not a tick
            try:
                self._ticks(sim, timeline, log)
            except KeyboardInterrupt:
                interrupted = True  # stop here; the files are still completed
            loop_s = time.perf_counter() - start
            timeline.stops, timeline.stop_depth_rad = sim.stops, sim.stop_depth_rad
        return interrupted, loop_s

    def _ticks(self, sim: Simulation, timeline: _Timeline, log: RerunLog) -> None:
        before: dict[str, bool] = {}
        command: Command = Preview()
        has_execute = False
        wall0, i = time.perf_counter(), 0
        paced = self.device.live or self.live is not None  # a live view of a script is watched in real time
        if self.live is not None:
            self.live.start(self._epoch_s)
        while self.duration_s is None or i * self.dt <= self.duration_s + 1e-9:
            t = i * self.dt
            if paced:  # keep to the wall clock; a script runs as fast as it can
                time.sleep(max(0.0, wall0 + t - time.perf_counter()))
            started = time.perf_counter()
            pad = self.device.read(t)
            has_execute = has_execute or "execute" in pad.buttons
            pressed = {n: b and not before.get(n, False) for n, b in pad.buttons.items()}
            before = dict(pad.buttons)
            if pressed.get("quit") or self.interface.finished:
                break
            held = not pad.connected or not np.all(np.isfinite(pad.axes))
            state = self._state(timeline, t)
            tick = Tick(t, self.dt, pad, pressed, state, None if state.busy else self._finished(timeline))
            if not held:
                command = self.interface.step(tick)
            elif isinstance(command, Execute):  # a held pad never executes: keep showing what it would do
                command = Preview(command.path, command.weights)
            timeline.latency_s.append(time.perf_counter() - started)
            self._record(timeline, log, i, pad, command, held)
            self._act(sim, timeline, i, command, tick.robot.busy)
            if self.live is not None:
                self._publish(tick, command, i)
            i += 1
        if not has_execute and timeline.ticks:  # a script without an execute column runs once, at its end
            self._final_execute(sim, timeline, log, i - 1)

    def _publish(self, tick: Tick, command: Command, i: int) -> None:
        """The tick on the live view, stamped like the MCAP: the session's epoch plus its time."""
        assert self.live is not None
        t = self._epoch_s + tick.time_s
        self.live.state(t, tick.robot.q, tick.pad.axes, tick.pad.buttons)
        if command.path is not None and i % PREVIEW_EVERY == 0:
            self.live.path("/hand/preview", t, command.path)
        if tick.finished is not None:
            path = tick.finished.path
            self.live.path("/hand/executed", self._epoch_s + tick.finished.end_s, path,
                           (tick.finished.end_s - tick.finished.start_s) / max(len(path) - 1, 1))

    def _finished(self, timeline: _Timeline) -> Movement | None:
        """The latest executed movement, once, on the first tick after it ends."""
        if len(timeline.hand_paths) == self._told:
            return None
        self._told = len(timeline.hand_paths)
        end, path, _ = timeline.hand_paths[-1]
        return Movement(start_s=timeline.executions[-1].start_s, end_s=end, path=path)

    def _state(self, timeline: _Timeline, t: float) -> RobotState:
        """The robot at tick time t: the timeline's sample at t, or the latest before it."""
        busy = timeline.robot_t[-1] > t + 1e-9
        at = bisect.bisect_right(timeline.robot_t, t + 1e-9) - 1 if busy else -1
        return RobotState(t, timeline.robot_q[at], timeline.robot_hand[at] - self.home, busy, self._reachable)

    def _record(self, timeline: _Timeline, log: RerunLog, i: int, pad: PadState, command: Command,
                held: bool) -> None:
        t = i * self.dt
        timeline.ticks.append(t)
        timeline.axes.append(np.asarray(pad.axes, dtype=float))
        timeline.buttons.append(dict(pad.buttons))
        if command.weights is not None:
            timeline.weights.append(np.asarray(command.weights, dtype=float))
        timeline.held += int(held)
        if command.path is not None and i % PREVIEW_EVERY == 0:
            log.path_at("preview", t, self.home + command.path, COLORS["preview"])

    def _act(self, sim: Simulation, timeline: _Timeline, i: int, command: Command, busy: bool) -> None:
        t = i * self.dt
        if busy:
            return  # the robot is still executing; its states up to now are logged already
        if isinstance(command, Execute):
            self._execute(sim, timeline, t, command)
        elif isinstance(command, Track):
            self._track(sim, timeline, t, command)
        else:  # nothing moves: the robot holds its posture to the next tick
            timeline.add_robot(t + self.dt, timeline.robot_q[-1], timeline.robot_hand[-1])

    def _final_execute(self, sim: Simulation, timeline: _Timeline, log: RerunLog, i: int) -> None:
        t = i * self.dt
        pad = PadState(time_s=t, axes=timeline.axes[-1], buttons={"execute": True})
        tick = Tick(t, self.dt, pad, {"execute": True}, self._state(timeline, t))
        command = self.interface.step(tick)
        if isinstance(command, Execute) and not tick.robot.busy:
            self._execute(sim, timeline, t, command)

    # moving the robot

    def _execute(self, sim: Simulation, timeline: _Timeline, t0: float, command: Execute) -> None:
        target = self.home + command.path
        times, postures, info = plan_execution(self.robot, self.chain, sim.joint_positions(), target,
                                               command.time_s)
        timeline.trajectories.append({"start_s": t0, "time_s": times, "positions": postures})
        run = sim.execute(times, postures)
        ease_s, scale = info["ease_s"], info["time_scale"]
        on_path = run.time_s >= ease_s
        wanted = np.stack([np.interp((run.time_s[on_path] - ease_s) / scale, command.time_s - command.time_s[0],
                                     target[:, k]) for k in range(3)], 1)
        errors = np.linalg.norm(run.hand[on_path] - wanted, axis=1)
        timeline.violation = max(timeline.violation, _beyond(self.robot, run.measured),
                                 _beyond(self.robot, run.commanded))
        timeline.hand_errors.append(errors)
        per_tick = max(int(round(self.dt / sim.time_step)), 1)
        for k in range(per_tick - 1, len(run.time_s), per_tick):  # the robot at each tick time it spans
            timeline.add_robot(t0 + float(run.time_s[k]), run.measured[k], run.hand[k])
        end = t0 + float(run.time_s[-1])
        timeline.hand_paths.append((end, run.hand[on_path] - self.home, sim.time_step))
        timeline.executions.append(ExecutionReport(
            start_s=t0, duration_s=float(run.time_s[-1]), hand_error_p95_m=float(np.percentile(errors, 95)),
            time_scale=scale, ease_s=ease_s, ik_error_max_m=info["ik_error_max_m"],
            unreachable_samples=info["unreachable_samples"], ik_error_m=info["ik_error_m"],
            clipped_samples=info["clipped_samples"]))
        timeline.samples += len(command.path)

    def _track(self, sim: Simulation, timeline: _Timeline, t: float, command: Track) -> None:
        q = timeline.robot_q[-1]
        target = self.home + np.asarray(command.target, dtype=float)
        ik = self.chain.solve(target[None], q0=q[self.robot.chain_indices][None])
        wanted = self.robot.full_posture(ik.q)[0]
        reached = target
        self._reachable = None
        if ik.error[0] > 1e-3:  # out of reach: the target stops where the hand can go
            reached = self.chain.forward(ik.q)[0]
            self._reachable = reached - self.home
        low, high = self.robot.lower + LIMIT_MARGIN_RAD, self.robot.upper - LIMIT_MARGIN_RAD
        q_next = np.clip(q + np.clip(wanted - q, -self.step_limit, self.step_limit), low, high)
        run = sim.execute(np.array([0.0, self.dt]), np.stack([q, q_next]))
        timeline.add_robot(t + self.dt, run.measured[-1], run.hand[-1])
        timeline.violation = max(timeline.violation, _beyond(self.robot, run.measured), _beyond(self.robot, q_next))
        timeline.track_t.append(t + self.dt)
        timeline.track_q.append(q_next)
        timeline.track_targets.append(reached)
        timeline.track_hand.append(run.hand[-1])

    # the session's report and files

    def _report(self, timeline: _Timeline, interrupted: bool, loop_s: float, settings: dict) -> SessionReport:
        errors = list(timeline.hand_errors)
        if timeline.track_t:
            errors.append(np.linalg.norm(np.array(timeline.track_hand) - np.array(timeline.track_targets), axis=1))
        every = np.concatenate(errors) if errors else np.zeros(1)
        latency = timeline.latency_s
        return SessionReport(
            interface=self.interface.name, ticks=len(timeline.ticks), held_ticks=timeline.held,
            samples=timeline.samples + len(timeline.track_t),
            executions=tuple(timeline.executions), tracked_ticks=len(timeline.track_t), interrupted=interrupted,
            loop_hz=len(timeline.ticks) / loop_s if loop_s > 0 else 0.0,
            latency_ms_p95=float(np.percentile(latency, 95) * 1e3) if latency else 0.0,
            hand_error_p95_m=float(np.percentile(every, 95)), hand_error_max_m=float(every.max()),
            max_joint_limit_violation_rad=timeline.violation, settings=settings,
            limit_stops=timeline.stops, limit_stop_depth_rad=timeline.stop_depth_rad,
            files={"rrd": _text(self.sinks.rrd), "mcap": _text(self.sinks.mcap), "csv": _text(self.sinks.csv)})

    def _write(self, timeline: _Timeline, log: RerunLog, report: SessionReport) -> None:
        t = np.array(timeline.robot_t)
        order = np.argsort(t, kind="stable")
        t, q = t[order], np.array(timeline.robot_q)[order]
        hand = np.array(timeline.robot_hand)[order]
        log.joints(t, q)
        log.hand(t, hand)
        ticks = np.array(timeline.ticks)
        if len(ticks):
            log.scalars("sticks", "axis", ticks, np.nan_to_num(np.array(timeline.axes).reshape(-1, 4), nan=0.0))
        if timeline.weights and len(timeline.weights) == len(ticks):
            log.scalars("weights", "w", ticks, np.array(timeline.weights))
        for end, path, _ in timeline.hand_paths:
            log.path_at("executed", end, self.home + path, COLORS["executed"], 0.002)
        trajectories = list(timeline.trajectories)
        hand_paths = list(timeline.hand_paths)
        if timeline.track_t:
            end = timeline.track_t[-1]
            log.path_at("preview", end, np.array(timeline.track_targets), COLORS["preview"])
            log.path_at("executed", end, np.array(timeline.track_hand), COLORS["executed"], 0.002)
            start = timeline.track_t[0] - self.dt
            trajectories.append({"start_s": start, "time_s": np.array(timeline.track_t) - start,
                                 "positions": np.array(timeline.track_q)})
            hand_paths.append((end, np.array(timeline.track_hand) - self.home, self.dt))
        write_joint_states(self.sinks.mcap, self.robot.joint_names, t, q, trajectories=trajectories,
                           joy=(ticks, np.array(timeline.axes).reshape(-1, 4), timeline.button_columns()),
                           hand_paths=hand_paths, metadata={"settings": report.settings, "report": report.summary(),
                                                             "robot": self.robot.to_metadata()},
                           frame_id=self.robot.root_link, home=self.home, epoch_s=self._epoch_s,
                           robot=self.robot, compression=self.sinks.compression)
        if self.sinks.csv is not None:
            write_trajectory_csv(self.sinks.csv, self.robot.joint_names, trajectories)


def _beyond(robot: Robot, q: np.ndarray) -> float:
    """How far any joint of q (n, n_joints) or (n_joints,) is beyond its position limits, radians."""
    q = np.atleast_2d(q)
    return float(max(np.maximum(q - robot.upper, 0).max(), np.maximum(robot.lower - q, 0).max()))


def _text(path: str | Path | None) -> str | None:
    return None if path is None else str(path)
