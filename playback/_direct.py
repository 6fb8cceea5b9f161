"""The baseline the paper compares against (its Fig. 7(B)): direct Cartesian control of the hand.

The left stick moves the hand in the robot's frontal plane (x of the stick:
to the robot's right, -y; y of the stick: up, +z), the right stick's y moves
it forward (+x), all as velocities: ``gain_m_s`` metres per second at full
deflection. Every tick the hand target is solved by the same IK, limited to
90 % of each joint's velocity limit and clipped to its position limits, and
tracked by the same simulation; the same signals are logged as for the
spiral interface, so a recording of each can be compared.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from playback._kinematics import HandChain
from playback._play import LOOP_HZ, VELOCITY_MARGIN
from playback._record import COLORS, RerunLog, write_joint_states, write_trajectory_csv
from playback._robot import Robot
from playback._sim import Simulation

DEFAULT_SPEED_M_S = 0.1
WORKSPACE_M = 0.08  # the target stays within this distance of home, along each axis
LIMIT_MARGIN_RAD = 0.02  # commands stay this far inside the limits: the joint overshoots a little when stopped


def direct_velocity(axes: np.ndarray, gain_m_s: float) -> np.ndarray:
    """Hand velocity (robot frame, m/s) for the four stick axes; NaN axes give none."""
    axes = np.nan_to_num(np.clip(np.asarray(axes, dtype=float), -1, 1), nan=0.0)
    return gain_m_s * np.array([axes[3], -axes[0], axes[1]])


def play_direct(robot: Robot, pad, *, rrd: str | Path | None, mcap: str | Path, gain_m_s: float = DEFAULT_SPEED_M_S,
                duration_s: float | None = None, serve: bool = False, connect: str | None = None,
                csv: str | Path | None = None, settings: dict | None = None, scene=None) -> dict:
    """Drive the hand directly with the sticks; write the same recording and session MCAP as ``play``.

    scene : optional PlaybackScene whose demonstration and reconstruction are shown for reference.
    """
    log = RerunLog(rrd, robot, k=0, serve=serve, connect=connect)
    try:
        if scene is not None:
            home = HandChain(robot).home()
            log.static_path("demonstration", home + scene.demonstration, COLORS["demonstration"])
            log.static_path("reconstruction", home + scene.reconstruction, COLORS["reconstruction"])
        report = _run(robot, pad, log, gain_m_s, duration_s if duration_s is not None else pad.duration_s)
        run_settings = {"interface": "direct", "gain_m_s": gain_m_s, "loop_hz": LOOP_HZ, **(settings or {})}
        trajectory = {"start_s": 0.0, "time_s": report.pop("_time"), "positions": report.pop("_q")}
        joy, hand = report.pop("_joy"), report.pop("_hand")
        log.joints(trajectory["time_s"], trajectory["positions"])
        write_joint_states(mcap, robot.joint_names, trajectory["time_s"], trajectory["positions"],
                           trajectories=[trajectory], joy=joy,
                           metadata={"settings": run_settings,
                                     "report": {k: v for k, v in report.items() if k != "execution_details"}},
                           hand_paths=[(float(trajectory["time_s"][-1]), hand)])
        if csv is not None:
            write_trajectory_csv(csv, robot.joint_names, [trajectory])
        log.close()
    except BaseException:
        log.abort()
        raise
    return report | {"settings": run_settings, "rrd": str(rrd) if rrd else None, "mcap": str(mcap)}


def _run(robot: Robot, pad, log: RerunLog, gain_m_s: float, duration_s: float | None) -> dict:
    chain = HandChain(robot)
    home = chain.home()
    target = home.copy()
    step_limit = VELOCITY_MARGIN * robot.velocity_limits / LOOP_HZ
    times, postures, hands, targets, axes_rows, errors = [0.0], [], [], [], [], []
    interrupted, commanded = False, 0.0
    with Simulation(robot) as sim:
        q = sim.joint_positions()
        postures.append(q)
        hands.append(sim.hand_point())
        wall0, i = time.perf_counter(), 0
        try:
            while duration_s is None or i / LOOP_HZ <= duration_s + 1e-9:
                t = i / LOOP_HZ
                if pad.live:
                    time.sleep(max(0.0, wall0 + t - time.perf_counter()))
                state = pad.read(t)
                if state.buttons.get("quit"):
                    break
                held = not state.connected or not np.all(np.isfinite(state.axes))
                if not held:
                    target = np.clip(target + direct_velocity(state.axes, gain_m_s) / LOOP_HZ,
                                     home - WORKSPACE_M, home + WORKSPACE_M)
                ik = chain.solve(target[None], q0=q[robot.chain_indices][None])
                wanted = robot.full_posture(ik.q)[0]
                if ik.error[0] > 1e-3:  # out of reach: the target stops where the hand can go
                    target = chain.forward(ik.q)[0]
                q_next = np.clip(q + np.clip(wanted - q, -step_limit, step_limit),
                                 robot.lower + LIMIT_MARGIN_RAD, robot.upper - LIMIT_MARGIN_RAD)
                run = sim.execute(np.array([0.0, 1.0 / LOOP_HZ]), np.stack([q, q_next]))
                q = run.measured[-1]
                times.append(t + 1.0 / LOOP_HZ)
                postures.append(q)
                hands.append(run.hand[-1])
                targets.append(target.copy())
                errors.append(float(np.linalg.norm(run.hand[-1] - target)))
                commanded = max(commanded, float(np.maximum(q_next - robot.upper, 0).max()),
                                float(np.maximum(robot.lower - q_next, 0).max()))
                axes_rows.append(np.asarray(state.axes, dtype=float))
                i += 1
        except KeyboardInterrupt:
            interrupted = True
    t = np.array(times)
    q_all, hand = np.array(postures), np.array(hands)
    ticks = t[1:]
    if len(ticks):
        log.scalars("sticks", "axis", ticks, np.nan_to_num(np.array(axes_rows), nan=0.0))
        log.path_at("preview", float(ticks[-1]), np.array(targets), COLORS["preview"])
        log.path_at("executed", float(ticks[-1]), hand, COLORS["executed"], 0.002)
        log.hand(t, hand)
    violation = max(commanded, float(np.maximum(q_all - robot.upper, 0).max()),
                    float(np.maximum(robot.lower - q_all, 0).max()))
    return {"interface": "direct", "samples": len(ticks), "executions": 1, "ticks": len(ticks),
            "interrupted": interrupted, "hand_error_p95_m": float(np.percentile(errors, 95)) if errors else 0.0,
            "max_joint_limit_violation_rad": violation, "execution_details": [],
            "_time": t, "_q": q_all, "_hand": hand - home,
            "_joy": (ticks, np.array(axes_rows).reshape(-1, 4), {})}
