"""A movement planned off the control loop's tick path, then streamed to the simulator one tick at a
time.

Planning a movement (IK along the path, timing within the velocity limits,
an ease-in, the physics targets) takes a large part of a second; a loop
that planned inside a tick would stall the session for that long. So the
loop hands planning to a ``Planner``: on a worker thread in a live session
(the ticks go on, the robot holds still, the preview keeps answering the
sticks), at once for a script (the same result, deterministically). The
planned movement then runs as a ``StreamedMotion``: each tick steps the
physics to the next tick time and records the robot there, so every sink
gets one sample a tick, on time.

Everything here before ``StreamedMotion.advance`` is arithmetic on arrays
and never touches the simulator, so it is safe on another thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from playback._kinematics import HandChain
from playback._robot import Robot
from playback._sim import Simulation, physics_targets

LOOP_HZ = 100.0
VELOCITY_MARGIN = 0.9  # plan for 90 % of each joint's velocity limit
MIN_EASE_S = 0.4
# every command stays this far inside the limits: a joint stopped at speed overshoots
LIMIT_MARGIN_RAD = 0.02
# an executed path bends smoothly towards a limit's margin over this last stretch
SOFT_BAND_RAD = 0.1


def quintic(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """n postures from q0 to q1 along a minimum-jerk path (rest to rest)."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    return q0 + (q1 - q0) * (u**3 * (10 - 15 * u + 6 * u * u))


def time_scale(time_s: np.ndarray, q: np.ndarray, limits: np.ndarray) -> float:
    """The factor (>= 1) by which to slow a trajectory so no joint exceeds its velocity limit."""
    velocity = np.abs(np.diff(q, axis=0)) / np.diff(time_s)[:, None]
    return float(max(1.0, (velocity / (VELOCITY_MARGIN * limits)).max()))


def soft_limits(
    q: np.ndarray, low: np.ndarray, high: np.ndarray, band: float = SOFT_BAND_RAD
) -> np.ndarray:
    """q with each joint bent smoothly (tanh) into [low, high] over the last ``band`` before either
    bound.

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


def plan_execution(
    robot: Robot, chain: HandChain, q_now: np.ndarray, target: np.ndarray, time_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Joint trajectory (times, postures) for the hand path ``target`` (root frame), eased in from
    ``q_now``.

    The path is solved by IK from the current posture (an unreachable sample
    is clamped to the nearest hand position IK reaches), slowed down where a
    joint would pass ``VELOCITY_MARGIN`` of its limit, preceded by a
    minimum-jerk ease from ``q_now`` to its first posture, and clipped to the
    position limits. The last time is a whole number of ticks, so the robot
    is sampled at tick times throughout.

    Parameters
    ----------
    robot : Robot
    chain : HandChain
    q_now : ndarray of shape (J,)
    target : ndarray of shape (n, 3)
    time_s : ndarray of shape (n,)

    Returns
    -------
    (ndarray, ndarray, dict)
        Times (m,), postures (m, J) in radians, and the plan's report.
    """
    ik = chain.solve_paths(target, q0=q_now[robot.chain_indices])
    low, high = robot.lower + LIMIT_MARGIN_RAD, robot.upper - LIMIT_MARGIN_RAD
    raw = robot.full_posture(ik.q)
    q = soft_limits(raw, low, high)  # before timing, so the slowing-down knows the bent path
    scale = time_scale(time_s, q, robot.velocity_limits)
    t_move = (time_s - time_s[0]) * scale
    ease_s, ease_times, ease_postures = ease_in(robot, q_now, q[0])
    times = np.concatenate([ease_times, ease_s + t_move[1:] + 1e-9])
    postures = np.concatenate([ease_postures, q[1:]])
    end = np.ceil(times[-1] * LOOP_HZ - 1e-6) / LOOP_HZ
    if end > times[-1] + 1e-9:  # hold the last posture to the next tick
        times, postures = np.append(times, end), np.vstack([postures, postures[-1]])
    info = {
        "time_scale": scale,
        "ease_s": ease_s,
        "ik_error_max_m": float(ik.error.max()),
        "unreachable_samples": int(np.sum(ik.error > 5e-4)),
        "ik_error_m": ik.error.tolist(),
        "clipped_samples": int(np.sum(np.any(np.abs(raw - q) > 1e-3, axis=1))),
    }
    return times, np.clip(postures, low, high), info


def ease_in(
    robot: Robot, q_now: np.ndarray, q_first: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """(ease_s, times, postures): the minimum-jerk ease from q_now to a path's first posture, within
    the velocity limits and never shorter than MIN_EASE_S."""
    distance = np.abs(q_first - q_now)
    ease_s = max(
        MIN_EASE_S, float((1.875 * distance / (VELOCITY_MARGIN * robot.velocity_limits)).max())
    )
    n_ease = max(int(ease_s * LOOP_HZ), 2)
    return ease_s, np.linspace(0.0, ease_s, n_ease), quintic(q_now, q_first, n_ease)


@dataclass(frozen=True)
class PlannedMotion:
    """A movement ready to run: the hand path asked for, its joint plan and the physics targets.

    Attributes
    ----------
    path, time_s : ndarray of shape (n, 3) and (n,)
        The hand path asked for (root frame, metres) and its time base.
    times, postures : ndarray of shape (m,) and (m, n_joints)
        The joint trajectory: eased in, slowed to the velocity limits.
    steps, targets, velocities : ndarray of shape (k,), (k, n_joints), (k, n_joints)
        What position control is sent at each physics step.
    info : dict
        ``time_scale``, ``ease_s``, the IK errors and clipped samples.
    """

    path: np.ndarray
    time_s: np.ndarray
    times: np.ndarray
    postures: np.ndarray
    steps: np.ndarray
    targets: np.ndarray
    velocities: np.ndarray
    info: dict
    weights: np.ndarray | None = None
    # False: only the ease-in, while the rest is being planned (``plan_ease``)
    complete: bool = True


def plan_motion(
    robot: Robot,
    chain: HandChain,
    q_now: np.ndarray,
    path: np.ndarray,
    time_s: np.ndarray,
    time_step: float,
    weights: np.ndarray | None = None,
) -> PlannedMotion:
    """Plan a hand path (root frame) from posture q_now, down to the physics targets; no simulator
    needed."""
    times, postures, info = plan_execution(robot, chain, q_now, path, time_s)
    steps, targets, velocities = physics_targets(robot, time_step, times, postures)
    return PlannedMotion(
        path,
        np.asarray(time_s, dtype=float),
        times,
        postures,
        steps,
        targets,
        velocities,
        info,
        weights,
    )


@dataclass(frozen=True)
class Ease:
    """The start of a movement from q_now to a path's first point: its ease-in down to the physics
    targets."""

    times: np.ndarray
    postures: np.ndarray
    steps: np.ndarray
    targets: np.ndarray
    velocities: np.ndarray
    info: dict


def plan_ease_in(
    robot: Robot, chain: HandChain, q_now: np.ndarray, first_point: np.ndarray, time_step: float
) -> Ease:
    """The ease-in to a path that starts at ``first_point`` (root frame): one IK solve, a few ms.

    Its physics targets are those of the whole plan (``plan_motion``) to the
    last bit: the same first posture, the same timing, the same
    interpolation. It stops two physics steps short of the ease's end, where
    the velocities begin to depend on the path after it.
    """
    low, high = robot.lower + LIMIT_MARGIN_RAD, robot.upper - LIMIT_MARGIN_RAD
    first = chain.solve(
        np.asarray(first_point, dtype=float)[None], q0=q_now[robot.chain_indices][None]
    )
    q_first = soft_limits(robot.full_posture(first.q), low, high)[0]
    ease_s, times, postures = ease_in(robot, q_now, q_first)
    steps, targets, velocities = physics_targets(
        robot, time_step, times, np.clip(postures, low, high)
    )
    keep = steps < ease_s - 2.5 * time_step
    info = {
        "time_scale": 1.0,
        "ease_s": ease_s,
        "ik_error_max_m": float(first.error.max()),
        "unreachable_samples": int(np.sum(first.error > 5e-4)),
        "ik_error_m": first.error.tolist(),
        "clipped_samples": 0,
    }
    return Ease(times, postures, steps[keep], targets[keep], velocities[keep], info)


def plan_ease(
    ease: Ease, path: np.ndarray, time_s: np.ndarray, weights: np.ndarray | None = None
) -> PlannedMotion:
    """A movement that can start on its ease-in alone while the rest is planned (``complete``
    False)."""
    return PlannedMotion(
        path,
        np.asarray(time_s, dtype=float),
        ease.times,
        ease.postures,
        ease.steps,
        ease.targets,
        ease.velocities,
        ease.info,
        weights,
        complete=False,
    )


class Planner:
    """Plans one movement at a time: in a worker process (``background``) or at once.

    ``submit`` starts a plan; ``take`` returns it once it is ready (and None
    before), so a tick never waits for planning. The worker
    (``playback._planner``) is started with the planner, so the first
    movement need not wait for it to load.
    """

    def __init__(self, background: bool, robot: Robot | None = None):
        from playback._planner import PlannerProcess

        self.background = background
        self._worker = PlannerProcess(robot) if background and robot is not None else None
        self._asked = 0
        self._done: PlannedMotion | None = None

    @property
    def pending(self) -> bool:
        return self._asked > 0 or self._done is not None

    def submit(
        self,
        robot: Robot,
        chain: HandChain,
        q_now: np.ndarray,
        path: np.ndarray,
        time_s: np.ndarray,
        time_step: float,
        weights: np.ndarray | None = None,
    ) -> None:
        if self._worker is None:
            self._done = plan_motion(robot, chain, q_now, path, time_s, time_step, weights)
        else:
            self._worker.submit(q_now, path, time_s, time_step, weights)
            self._asked += 1

    def take(self) -> PlannedMotion | None:
        """The planned movement, once; None while it is still being planned (or none was asked
        for)."""
        if self._worker is not None and self._asked:
            answer = self._worker.poll()  # a planning error surfaces here
            if answer is not None:
                self._asked -= 1
                self._done = answer
        done, self._done = self._done, None
        return done

    def wait_ready(self) -> None:
        """Wait for the worker to be ready (it loads while the simulator does)."""
        if self._worker is not None:
            self._worker.wait_ready()

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close()
            self._worker = None


@dataclass
class StreamedMotion:
    """A planned movement being executed from ``start_s``: one tick of physics per ``advance``.

    It may start on its ease-in alone (``plan_ease``); ``complete`` swaps in
    the whole plan when the worker has it. A tick that would run past the
    steps known so far waits instead (the robot holds; ``late_ticks``
    counts them), so planning never stalls a tick.
    """

    plan: PlannedMotion
    start_s: float
    per_tick: int
    tick_s: float = 1.0 / LOOP_HZ
    done_steps: int = 0
    late_ticks: int = 0
    measured: list[np.ndarray] = field(default_factory=list)
    hand: list[np.ndarray] = field(default_factory=list)

    @property
    def finished(self) -> bool:
        return self.plan.complete and self.done_steps >= len(self.plan.steps)

    def complete(self, plan: PlannedMotion) -> None:
        """The whole plan, which begins with the very steps already run."""
        self.plan = plan

    def advance(self, sim: Simulation) -> tuple[float, np.ndarray, np.ndarray] | None:
        """Step the physics to the next tick; the robot there (time, joints, hand), or None (past
        the end, or waiting for the rest of the plan)."""
        if not self.plan.complete and self.done_steps + self.per_tick > len(self.plan.steps):
            self.late_ticks += 1
            return None
        chunk = slice(self.done_steps, self.done_steps + self.per_tick)
        measured, hand = sim.run(self.plan.targets[chunk], self.plan.velocities[chunk])
        self.measured += list(measured)
        self.hand += list(hand)
        self.done_steps += len(measured)
        if len(measured) < self.per_tick:  # a last partial tick: no sample at a tick time
            return None
        return self.time_of(self.done_steps - 1), measured[-1], hand[-1]

    def time_of(self, step: int) -> float:
        """The session time of a physics step, after any ticks the movement waited for its plan."""
        return self.start_s + self.late_ticks * self.tick_s + float(self.plan.steps[step])
