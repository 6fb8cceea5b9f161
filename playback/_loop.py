"""The one control loop: read a device, ask an interface what to do, move the robot, log the
session.

Every interface (the paper's spiral modulation, the direct Cartesian
baseline, a study trial) runs in this loop, so pacing, holding, quitting,
executing, joint limits, the simulation and the session files are written
once:

* **pacing**: a live device keeps to the wall clock at ``LOOP_HZ``; a script
  runs as fast as it can, on the same tick times;
* **streaming**: an executed movement is planned off the tick path (a worker
  thread in a live session, ``playback._motion``) and then sent to the
  simulator one tick at a time, so no tick waits for planning and every
  sink gets one sample a tick; the preview keeps answering the sticks while
  a movement plays;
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
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from playback._commands import (
    Command,
    Execute,
    InputDevice,
    Interface,
    Movement,
    Preview,
    RobotState,
    Tick,
    Track,
)
from playback._kinematics import HandChain
from playback._motion import (
    LIMIT_MARGIN_RAD,
    LOOP_HZ,
    VELOCITY_MARGIN,
    Ease,
    Planner,
    StreamedMotion,
    plan_ease,
    plan_ease_in,
    plan_execution,
)
from playback._record import COLORS, NullLog, RerunLog, write_joint_states, write_trajectory_csv
from playback._robot import Robot
from playback._session import ExecutionReport, SessionReport, SessionSinks
from playback._sim import Simulation
from playback._sticks import PadState
from playback._timeline import TickGaps, Timeline

if TYPE_CHECKING:
    from playback._foxglove import FoxgloveLive
    from playback._ros2_live import Ros2Live

logger = logging.getLogger(__name__)

PREVIEW_EVERY = 10  # ticks between logged previews: 10 Hz is plenty for the viewer
STALL_PERIODS = 2.0  # a tick later than this many periods after the last one is a stall
# the interpreter's own, restored when a live session ends
SWITCH_INTERVAL_S = sys.getswitchinterval()
__all__ = [
    "LOOP_HZ",
    "plan_execution",
]  # re-exported: the loop's rate and planning live in playback._motion


# --- the loop --------------------------------------------------------------------------------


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
    background_planning : bool, optional
        Plan movements on a worker thread (default: in paced sessions). False
        plans inside the tick, stalling a live session while it plans; the
        live benchmark measures that as its peer.
    """

    def __init__(
        self,
        robot: Robot,
        interface: Interface,
        device: InputDevice,
        sinks: SessionSinks,
        *,
        duration_s: float | None = None,
        settings: dict | None = None,
        background_planning: bool | None = None,
    ):
        self.robot, self.interface, self.device, self.sinks = robot, interface, device, sinks
        self.duration_s = duration_s if duration_s is not None else device.duration_s
        self.extra_settings = settings or {}
        self.background_planning = background_planning
        self.chain = HandChain(robot)
        self.home = self.chain.home()
        self.dt = 1.0 / LOOP_HZ
        self.step_limit = VELOCITY_MARGIN * robot.velocity_limits * self.dt
        self._reachable: np.ndarray | None = None
        self._told = 0  # executed movements the interface has been told of
        self._epoch_s = 0.0
        self.planner = Planner(background=False)
        self.motion: StreamedMotion | None = None  # the movement being executed, a tick at a time
        # the ease-in ready for the next press
        self._eased: tuple[tuple[bytes, bytes], Ease] | None = None
        self._ended: StreamedMotion | None = None  # a movement that ended, its report not yet made
        self._live_q: np.ndarray | None = None  # the posture last sent to the live view
        self._live_weights: np.ndarray | None = None  # the weights of the last preview sent there
        self.log: RerunLog | None = None
        # while the session is served live
        self.live: FoxgloveLive | Ros2Live | _Views | None = None
        self.ros2: Ros2Live | None = None  # while a ROS 2 robot is commanded

    def run(self) -> SessionReport:
        """Run until the device's quit button, the duration, the script's end or Ctrl-C; write every
        file."""
        sinks = self.sinks
        log = self.log = (
            RerunLog(
                sinks.rrd,
                self.robot,
                k=self.interface.n_weights,
                serve=sinks.serve,
                connect=sinks.connect,
            )
            if sinks.rrd or sinks.serve or sinks.connect
            else NullLog()
        )
        try:
            self.live = self._open_views()
            self.interface.begin(log, self.home)
            timeline = Timeline()
            interrupted, loop_s = self._run_ticks(timeline, log)
            settings = {
                "interface": self.interface.name,
                **self.interface.settings(),
                "loop_hz": LOOP_HZ,
                "epoch_s": self._epoch_s,
                **self.extra_settings,
            }  # the files' time = epoch + session
            report = self._report(timeline, interrupted, loop_s, settings)
            logger.info(
                "%s session: %d ticks at %.0f Hz, %d movement(s), hand error p95 %.2f mm",
                report.interface,
                report.ticks,
                report.loop_hz,
                report.n_executions,
                report.hand_error_p95_m * 1e3,
            )
            self._write(timeline, log, report)
            log.close()
        except BaseException:
            log.abort()
            raise
        finally:
            if self.live is not None:
                self.live.close()
        return report

    def _open_views(self) -> FoxgloveLive | Ros2Live | _Views | None:
        """The live sinks asked for: Foxglove's WebSocket server, a ROS 2 graph (each only when
        asked for)."""
        views: list = []
        try:
            if self.sinks.foxglove is not None:
                from playback._foxglove import FoxgloveLive

                views.append(FoxgloveLive(self.sinks.foxglove, self.robot, self.home))
            if self.sinks.ros2 is not None:
                from playback._ros2_live import Ros2Live

                self.ros2 = Ros2Live(self.sinks.ros2, self.robot, self.robot.rest, self.dt)
                views.append(self.ros2)
        except BaseException:
            _Views(views).close()
            raise
        return None if not views else views[0] if len(views) == 1 else _Views(views)

    # one tick after another

    def _run_ticks(self, timeline: Timeline, log: RerunLog) -> tuple[bool, float]:
        interrupted = False
        # A live session (a pad, or a script watched live) is stamped by the wall clock; a script
        # alone by 0.
        self._epoch_s = 0.0  # set again at the first tick of a live session
        background = self._paced if self.background_planning is None else self.background_planning
        self.planner = Planner(background, self.robot)  # live: plan in a worker, the ticks go on
        with Simulation(self.robot) as sim:
            timeline.add_robot(0.0, sim.joint_positions(), sim.hand_point())
            # the loop's own rate: the simulator's start-up is not a tick
            start = time.perf_counter()
            try:
                self._ticks(sim, timeline, log)
            except KeyboardInterrupt:
                interrupted = True  # stop here; the files are still completed
            finally:
                self.planner.close()
                sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._settle(timeline)
            if self.motion is not None:  # stopped part way through a movement: keep what it did
                self._finish(timeline, self.motion)
                self.motion = None
            loop_s = time.perf_counter() - start
            timeline.stops, timeline.stop_depth_rad = sim.stops, sim.stop_depth_rad
        return interrupted, loop_s

    @property
    def _paced(self) -> bool:
        """Kept to the wall clock: a live device, or a script watched live."""
        return self.device.live or self.sinks.foxglove is not None or self.sinks.ros2 is not None

    def _ticks(self, sim: Simulation, timeline: Timeline, log: RerunLog) -> None:
        before: dict[str, bool] = {}
        command: Command = Preview()
        has_execute = False
        self.planner.wait_ready()
        wall0, i = time.perf_counter(), 0
        paced = self._paced
        if paced:  # the wall clock at tick 0: every stamp is when its tick was due
            self._epoch_s = time.time()
            # The live view's server thread waits for the interpreter's lock while a tick steps the
            # physics; a 1 ms switch interval (Python's default is 5 ms) lets it send each tick's
            # messages on time.
            sys.setswitchinterval(0.001)
        if self.live is not None:
            self.live.start(self._epoch_s)
        while self.duration_s is None or i * self.dt <= self.duration_s + 1e-9:
            t = i * self.dt
            if paced:  # keep to the wall clock; a script runs as fast as it can
                time.sleep(max(0.0, wall0 + t - time.perf_counter()))
            started = time.perf_counter()
            timeline.wall.append(started)
            pad = self.device.read(t)
            has_execute = has_execute or "execute" in pad.buttons
            pressed = {n: b and not before.get(n, False) for n, b in pad.buttons.items()}
            before = dict(pad.buttons)
            if pressed.get("quit") or self.interface.finished:
                break
            held = not pad.connected or not np.all(np.isfinite(pad.axes))
            settled = self._settle(timeline)
            state = self._state(timeline, t)
            tick = Tick(
                t, self.dt, pad, pressed, state, None if state.busy else self._finished(timeline)
            )
            if not held:
                command = self.interface.step(tick)
            # a held pad never executes: keep showing what it would do
            elif isinstance(command, Execute):
                command = Preview(command.path, command.weights)
            timeline.latency_s.append(time.perf_counter() - started)
            self._record(timeline, log, i, pad, command, held)
            self._act(sim, timeline, i, command, warm=not settled)
            if self.ros2 is not None:
                self.ros2.command(
                    self._commanded(timeline, command), not held and self.ros2.enabled(pad.buttons)
                )
            if self.live is not None:
                self._publish(tick, command, i)
            i += 1
        i = self._complete(sim, timeline, i, wall0)
        # a script without an execute column runs once, at its end
        if not has_execute and timeline.ticks:
            self._final_execute(sim, timeline, log, i - 1)

    def _complete(self, sim: Simulation, timeline: Timeline, i: int, wall0: float) -> int:
        """A movement under way when the session ends (its duration, quit) plays to its end, on
        time; the device is no longer read. (Ctrl-C does not come here: the robot holds where it
        is.)"""
        while self.motion is not None or self.planner.pending:
            t = i * self.dt
            if self._paced:
                time.sleep(max(0.0, wall0 + t - time.perf_counter()))
            timeline.wall.append(time.perf_counter())
            self._act(sim, timeline, i, Preview())
            if self.ros2 is not None:  # the pad is no longer read: a deadman cannot be seen held
                self.ros2.command(
                    self._commanded(timeline, Preview()), self.ros2.link.deadman is None
                )
            if self.live is not None:
                self._publish_state(t, self._state(timeline, t).q, np.zeros(4), {})
            i += 1
        return i

    def _commanded(self, timeline: Timeline, command: Command) -> np.ndarray | None:
        """The postures the robot is to take over the next ticks (n, n_joints), from the one the
        simulated robot was just sent; None when nothing moves."""
        motion = self.motion
        if motion is not None and motion.done_steps:
            return motion.plan.targets[motion.done_steps - 1 :: motion.per_tick]
        if isinstance(command, Track) and timeline.track_q:
            return np.asarray(timeline.track_q[-1])[None]
        return None

    def _publish_state(
        self, time_s: float, q: np.ndarray, axes: np.ndarray, buttons: dict[str, bool]
    ) -> None:
        """The robot and the pad on the live view at session time ``time_s``; velocities are the
        joints' change since the last tick sent."""
        assert self.live is not None
        last = q if self._live_q is None else self._live_q
        self.live.state(self._epoch_s + time_s, q, axes, buttons, (q - last) / self.dt)
        self._live_q = q

    def _publish(self, tick: Tick, command: Command, i: int) -> None:
        """The tick on the live view, stamped like the MCAP: the session's epoch plus its time.

        Velocities are the joints' change since the last tick; the preview is
        sent on the tick the sticks change it (and every PREVIEW_EVERY ticks).
        """
        assert self.live is not None
        t = self._epoch_s + tick.time_s
        self._publish_state(tick.time_s, tick.robot.q, tick.pad.axes, tick.pad.buttons)
        weights = None if command.weights is None else np.asarray(command.weights, dtype=float)
        last = self._live_weights
        changed = weights is not None and (last is None or not np.array_equal(weights, last))
        if command.path is not None and (changed or i % PREVIEW_EVERY == 0):
            self.live.path("/hand/preview", t, command.path)
        if weights is not None:
            self._live_weights = weights
        if tick.finished is not None:
            path = tick.finished.path
            self.live.path(
                "/hand/executed",
                self._epoch_s + tick.finished.end_s,
                path,
                (tick.finished.end_s - tick.finished.start_s) / max(len(path) - 1, 1),
            )

    def _finished(self, timeline: Timeline) -> Movement | None:
        """The latest executed movement, once, on the first tick after it ends."""
        if len(timeline.hand_paths) == self._told:
            return None
        self._told = len(timeline.hand_paths)
        end, path, _ = timeline.hand_paths[-1]
        return Movement(start_s=timeline.executions[-1].start_s, end_s=end, path=path)

    def _state(self, timeline: Timeline, t: float) -> RobotState:
        """The robot at tick time t: the timeline's sample at t, or the latest before it; busy while
        a movement is being planned or played."""
        busy = self.motion is not None or self.planner.pending
        at = bisect.bisect_right(timeline.robot_t, t + 1e-9) - 1
        return RobotState(
            t, timeline.robot_q[at], timeline.robot_hand[at] - self.home, busy, self._reachable
        )

    def _record(
        self,
        timeline: Timeline,
        log: RerunLog,
        i: int,
        pad: PadState,
        command: Command,
        held: bool,
    ) -> None:
        t = i * self.dt
        timeline.ticks.append(t)
        timeline.axes.append(np.asarray(pad.axes, dtype=float))
        timeline.buttons.append(dict(pad.buttons))
        if command.weights is not None:
            timeline.weights.append(np.asarray(command.weights, dtype=float))
        timeline.held += int(held)
        if command.path is not None and i % PREVIEW_EVERY == 0:
            log.path_at("preview", t, self.home + command.path, COLORS["preview"])

    def _settle(self, timeline: Timeline) -> bool:
        """The report of a movement that ended on the last tick (True if there was one to make)."""
        if self._ended is None:
            return False
        self._finish(timeline, self._ended)
        self._ended = None
        return True

    def _act(
        self, sim: Simulation, timeline: Timeline, i: int, command: Command, warm: bool = True
    ) -> None:
        """Move the robot from tick time t to the next: one tick of a movement, of tracking, or of
        holding.

        ``warm``: an idle tick may prepare the next movement's ease-in (not one that already did
        other work).
        """
        t = i * self.dt
        if self.motion is None and isinstance(command, Execute):
            self._start(sim, t, command)
        if self.motion is not None:
            if not self.motion.plan.complete:
                plan = self.planner.take()
                if plan is not None:
                    self.motion.complete(plan)
            self._stream(sim, timeline, t)
        elif isinstance(command, Track):
            self._track(sim, timeline, t, command)
        else:  # nothing moves: the robot holds its posture to the next tick
            timeline.add_robot(t + self.dt, timeline.robot_q[-1], timeline.robot_hand[-1])
            if warm and self.planner.background and command.path is not None:
                self._ease(sim, self.home + command.path[0])  # ready for the press

    def _start(self, sim: Simulation, t: float, command: Execute) -> None:
        """Begin a movement now. Live, it starts on its ease-in while a worker plans the rest;
        otherwise it is planned whole at once. Both run the same steps."""
        q_now, path = sim.joint_positions(), self.home + command.path
        self.planner.submit(
            self.robot, self.chain, q_now, path, command.time_s, sim.time_step, command.weights
        )
        ready = self.planner.take() if not self.planner.background else None
        plan = ready or plan_ease(self._ease(sim, path[0]), path, command.time_s, command.weights)
        per_tick = max(int(round(self.dt / sim.time_step)), 1)
        self.motion = StreamedMotion(plan, t, per_tick, self.dt)

    def _ease(self, sim: Simulation, first_point: np.ndarray) -> Ease:
        """The ease-in from where the robot is to a path's first point, kept while both stay the
        same.

        Idle ticks prepare it for the preview's path (every path of the spiral interface starts at
        the same point), so the tick that starts a movement need not solve IK on top of its
        physics."""
        q_now = sim.joint_positions()
        key = (q_now.tobytes(), np.asarray(first_point, dtype=float).tobytes())
        if self._eased is None or self._eased[0] != key:
            self._eased = (
                key,
                plan_ease_in(self.robot, self.chain, q_now, first_point, sim.time_step),
            )
        return self._eased[1]

    def _stream(self, sim: Simulation, timeline: Timeline, t: float) -> None:
        """One tick of the movement under way; its last steps, short of a whole tick, run with the
        last tick."""
        motion = self.motion
        assert motion is not None
        sample = motion.advance(sim)
        if sample is not None:
            timeline.add_robot(*sample)
        elif not motion.plan.complete:  # waiting for the rest of the plan: hold still
            timeline.add_robot(t + self.dt, timeline.robot_q[-1], timeline.robot_hand[-1])
        if motion.plan.complete and len(motion.plan.steps) - motion.done_steps < motion.per_tick:
            while not motion.finished:
                motion.advance(sim)
            self._ended, self.motion = (
                motion,
                None,
            )  # its report is made on the next tick, an idle one

    def _final_execute(self, sim: Simulation, timeline: Timeline, log: RerunLog, i: int) -> None:
        t = i * self.dt
        pad = PadState(time_s=t, axes=timeline.axes[-1], buttons={"execute": True})
        tick = Tick(t, self.dt, pad, {"execute": True}, self._state(timeline, t))
        command = self.interface.step(tick)
        if isinstance(command, Execute) and not tick.robot.busy:
            self.planner.close()
            # the session is over: nothing to keep answering
            self.planner = Planner(background=False)
            while True:  # the whole movement, tick after tick
                self._act(sim, timeline, i, command)
                if self.motion is None:
                    break
                i += 1

    # moving the robot

    def _finish(self, timeline: Timeline, motion: StreamedMotion) -> None:
        """A movement ended (or was stopped part way): its measured path, errors and report."""
        plan, t0 = motion.plan, motion.start_s
        timeline.trajectories.append(
            {"start_s": t0, "time_s": plan.times, "positions": plan.postures}
        )
        timeline.late_ticks += motion.late_ticks
        done = len(motion.measured)
        run_t, measured, hand = plan.steps[:done], np.array(motion.measured), np.array(motion.hand)
        ease_s, scale = plan.info["ease_s"], plan.info["time_scale"]
        on_path = run_t >= ease_s
        path_t = plan.time_s - plan.time_s[0]
        wanted = np.stack(
            [
                np.interp((run_t[on_path] - ease_s) / scale, path_t, plan.path[:, k])
                for k in range(3)
            ],
            1,
        )
        errors = np.linalg.norm(hand[on_path] - wanted, axis=1) if on_path.any() else np.zeros(1)
        timeline.violation = max(
            timeline.violation,
            _beyond(self.robot, measured),
            _beyond(self.robot, plan.targets[:done]),
        )
        timeline.hand_errors.append(errors)
        end = motion.time_of(done - 1)
        timeline.hand_paths.append((end, hand[on_path] - self.home, plan.steps[0]))
        timeline.executions.append(
            ExecutionReport(
                start_s=t0,
                duration_s=float(run_t[-1]),
                hand_error_p95_m=float(np.percentile(errors, 95)),
                time_scale=scale,
                ease_s=ease_s,
                ik_error_max_m=plan.info["ik_error_max_m"],
                unreachable_samples=plan.info["unreachable_samples"],
                ik_error_m=plan.info["ik_error_m"],
                clipped_samples=plan.info["clipped_samples"],
            )
        )
        timeline.samples += len(plan.path)

    def _track(self, sim: Simulation, timeline: Timeline, t: float, command: Track) -> None:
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
        timeline.violation = max(
            timeline.violation, _beyond(self.robot, run.measured), _beyond(self.robot, q_next)
        )
        timeline.track_t.append(t + self.dt)
        timeline.track_q.append(q_next)
        timeline.track_targets.append(reached)
        timeline.track_hand.append(run.hand[-1])

    # the session's report and files

    def _report(
        self, timeline: Timeline, interrupted: bool, loop_s: float, settings: dict
    ) -> SessionReport:
        every = timeline.hand_errors_all()
        latency = timeline.latency_s
        gaps = timeline.gaps(self.dt, STALL_PERIODS) if self._paced else TickGaps()
        return SessionReport(
            interface=self.interface.name,
            ticks=len(timeline.ticks),
            held_ticks=timeline.held,
            samples=timeline.samples + len(timeline.track_t),
            executions=tuple(timeline.executions),
            tracked_ticks=len(timeline.track_t),
            interrupted=interrupted,
            loop_hz=len(timeline.ticks) / loop_s if loop_s > 0 else 0.0,
            latency_ms_p95=float(np.percentile(latency, 95) * 1e3) if latency else 0.0,
            hand_error_p95_m=float(np.percentile(every, 95)),
            hand_error_max_m=float(every.max()),
            max_joint_limit_violation_rad=timeline.violation,
            settings=settings,
            limit_stops=timeline.stops,
            limit_stop_depth_rad=timeline.stop_depth_rad,
            tick_gap_ms_max=gaps.max_ms,
            tick_gap_ms_p99=gaps.p99_ms,
            stalls=gaps.stalls,
            late_plan_ticks=timeline.late_ticks,
            robot=self.ros2.tracking(self._hand_points) if self.ros2 is not None else None,
            files={
                "rrd": _text(self.sinks.rrd),
                "mcap": _text(self.sinks.mcap),
                "csv": _text(self.sinks.csv),
            },
        )

    def _hand_points(self, q: np.ndarray) -> np.ndarray:
        """The hand point of whole-robot postures (n, n_joints), in the root frame."""
        return self.chain.forward(np.asarray(q)[:, self.robot.chain_indices])

    def _write(self, timeline: Timeline, log: RerunLog, report: SessionReport) -> None:
        t = np.array(timeline.robot_t)
        order = np.argsort(t, kind="stable")
        t, q = t[order], np.array(timeline.robot_q)[order]
        hand = np.array(timeline.robot_hand)[order]
        log.joints(t, q)
        log.hand(t, hand)
        ticks = np.array(timeline.ticks)
        if len(ticks):
            log.scalars(
                "sticks",
                "axis",
                ticks,
                np.nan_to_num(np.array(timeline.axes).reshape(-1, 4), nan=0.0),
            )
        weights = None
        if timeline.weights and len(timeline.weights) == len(ticks):
            weights = (ticks, np.array(timeline.weights))
            log.scalars("weights", "w", *weights)
        for end, path, _ in timeline.hand_paths:
            log.path_at("executed", end, self.home + path, COLORS["executed"], 0.002)
        if timeline.track_t:
            end = timeline.track_t[-1]
            log.path_at("preview", end, np.array(timeline.track_targets), COLORS["preview"])
            log.path_at("executed", end, np.array(timeline.track_hand), COLORS["executed"], 0.002)
        trajectories, hand_paths = timeline.movements(self.dt, self.home)
        write_joint_states(
            self.sinks.mcap,
            self.robot.joint_names,
            t,
            q,
            trajectories=trajectories,
            joy=(ticks, np.array(timeline.axes).reshape(-1, 4), timeline.button_columns()),
            hand_paths=hand_paths,
            metadata={
                "settings": report.settings,
                "report": report.summary(),
                "robot": self.robot.to_metadata(),
            },
            frame_id=self.robot.root_link,
            home=self.home,
            epoch_s=self._epoch_s,
            robot=self.robot,
            compression=self.sinks.compression,
            feedback=self.ros2.feedback(self._epoch_s) if self.ros2 is not None else None,
            paths=log.paths,
            weights=weights,
        )
        if self.sinks.csv is not None:
            write_trajectory_csv(self.sinks.csv, self.robot.joint_names, trajectories)


def _beyond(robot: Robot, q: np.ndarray) -> float:
    """How far any joint of q (n, n_joints) or (n_joints,) is beyond its position limits,
    radians."""
    q = np.atleast_2d(q)
    return float(max(np.maximum(q - robot.upper, 0).max(), np.maximum(robot.lower - q, 0).max()))


def _text(path: str | Path | None) -> str | None:
    return None if path is None else str(path)


class _Views:
    """Several live sinks (Foxglove and ROS 2) fed as one."""

    def __init__(self, views: list):
        self.views = views

    def start(self, t: float) -> None:
        for view in self.views:
            view.start(t)

    def state(
        self,
        t: float,
        q: np.ndarray,
        axes: np.ndarray,
        buttons: dict[str, bool],
        velocity: np.ndarray | None = None,
    ) -> None:
        for view in self.views:
            view.state(t, q, axes, buttons, velocity)

    def path(self, topic: str, t: float, points: np.ndarray, step_s: float = 0.0) -> None:
        for view in self.views:
            view.path(topic, t, points, step_s)

    def close(self) -> None:
        for view in self.views:
            view.close()
