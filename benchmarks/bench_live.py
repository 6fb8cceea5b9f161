"""A live session that never stalls: gaps between /joint_states and stick-to-preview latency, over
Foxglove and over the ROS 2 link.

    python benchmarks/bench_live.py [--seconds 20] [--every 2] [--ros2] [--json]

A stick script (the sticks sweeping, execute every ``--every`` s) is played
live with ``pipeline play --foxglove PORT``, as a user runs it. A Foxglove
WebSocket client on 127.0.0.1 (offering only ``foxglove.websocket.v1``)
subscribes to ``/joint_states`` and ``/hand/preview`` and notes when each
message arrives. Reported, in loop periods (10 ms at 100 Hz):

* the largest and the 99th-percentile gap between consecutive
  ``/joint_states`` arrivals (target: the largest <= 2 periods);
* stick-to-preview latency: a preview's arrival less the time the sticks
  were read for it (its stamp), p95 (target: <= 10 ms);
* the session report's own ``tick_gap_ms_max`` and ``stalls``.

The peer, measured in the same run: the same session with movements planned
inside the tick (``ControlLoop(background_planning=False)``), as the loop
did before it streamed.

With ``--ros2`` the session also runs with ``--ros2`` against a Zenoh peer on
127.0.0.1 (a robot's router; scouting off), which notes the arrival of each
``/joint_states`` sample and of each command on the trajectory topic: the
robot's side of the link. The command gap is the longest wait after a
command that had the robot moving (target: under the watchdog's 100 ms).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the paper's path (make demo-paper), on which the published numbers were measured
DEMO = Path("out/demo-paper")
PERIOD_S = 0.01
SESSION = """
import json, sys
from pathlib import Path
from pipeline._play import scene_from_selection, scene_and_database
from pipeline._select import read_selection
from playback import ControlLoop, Robot, Ros2Link, ScriptedSticks, SessionSinks, make_interface
selection, script, port, out, background, link = sys.argv[1:7]
scene, db = scene_and_database(read_selection(Path(selection)), None)
if link == "foxglove":
    sinks = SessionSinks(mcap=Path(out) / "s.mcap", foxglove=int(port))
else:
    link_to = Ros2Link(f"tcp/127.0.0.1:{port}", feedback=False)
    sinks = SessionSinks(mcap=Path(out) / "s.mcap", ros2=link_to)
with ScriptedSticks(Path(script)) as pad:
    report = ControlLoop(Robot.from_database(db), make_interface("spiral", scene), pad, sinks,
                         background_planning=background == "1").run()
print(json.dumps(report.summary()))
"""


def _script(path: Path, seconds: float, every: float) -> Path:
    lines = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    for t in np.arange(0.0, seconds, PERIOD_S):
        pressed = (t % every) < 0.05 and t > 0.5
        a = 0.6 * np.sin(2 * np.pi * 0.37 * t)
        lines.append(
            f"{t:.2f},{a:.4f},{0.5 * np.cos(2 * np.pi * 0.23 * t):.4f},0.2,"
            f"{-a / 2:.4f},{int(pressed)}"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _watch(port: int, seconds: float) -> dict[str, list[tuple[float, int]]]:
    """(arrival on the wall clock, stamp in ns) of every /joint_states and /hand/preview message."""
    import websockets

    for _ in range(600):
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"]
            )
            break
        except OSError:
            await asyncio.sleep(0.05)
    else:
        raise SystemExit("the live view never came up")
    topics, arrivals = {}, {"/joint_states": [], "/hand/preview": []}
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    async with ws:
        while loop.time() < end:
            try:
                message = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            now = time.time()
            if isinstance(message, str):
                op = json.loads(message)
                if op["op"] == "advertise":
                    wanted = [c for c in op["channels"] if c["topic"] in arrivals]
                    topics = {c["id"]: c["topic"] for c in wanted}
                    await ws.send(
                        json.dumps(
                            {
                                "op": "subscribe",
                                "subscriptions": [
                                    {"id": c["id"], "channelId": c["id"]} for c in wanted
                                ],
                            }
                        )
                    )
            elif message[0] == 1:
                subscription, stamp = struct.unpack_from("<IQ", message, 1)
                arrivals[topics[subscription]].append((now, stamp))
    return arrivals


def _robot_side(port: int, seconds: float) -> dict[str, list[float]]:
    """A Zenoh peer listening on 127.0.0.1:port (scouting off): arrivals of /joint_states and of
    commands."""
    import zenoh

    config = zenoh.Config()
    for key, value in {
        "mode": '"peer"',
        "listen/endpoints": json.dumps([f"tcp/127.0.0.1:{port}"]),
        "scouting/multicast/enabled": "false",
        "scouting/gossip/enabled": "false",
    }.items():
        config.insert_json5(key, value)
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    arrivals: dict[str, list] = {"/joint_states": [], "commands": []}

    def command(sample) -> None:
        msg = store.deserialize_cdr(
            sample.payload.to_bytes(), "trajectory_msgs/msg/JointTrajectory"
        )
        first, last = msg.points[0].positions, msg.points[-1].positions
        # still on its way
        arrivals["commands"].append((time.time(), bool(np.abs(last - first).max() > 1e-4)))

    with zenoh.open(config) as session:
        session.declare_subscriber(
            "0/joint_states/*/*", lambda s: arrivals["/joint_states"].append(time.time())
        )
        session.declare_subscriber("0/joint_trajectory_controller/joint_trajectory/*/*", command)
        time.sleep(seconds)
    return arrivals


def _command_gaps(commands: list[tuple[float, bool]]) -> np.ndarray:
    """Gaps after a command that had the robot moving (after one at rest, a pause between movements
    is none)."""
    gaps = [b - a for (a, moving), (b, _) in zip(commands, commands[1:], strict=False) if moving]
    return np.array(gaps) if gaps else np.zeros(1)


def measure(
    selection: Path, seconds: float, every: float, background: bool, link: str = "foxglove"
) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        script = _script(Path(folder) / "sticks.csv", seconds, every)
        port = _free_port()
        session = subprocess.Popen(
            [
                sys.executable,
                "-c",
                SESSION,
                str(selection),
                str(script),
                str(port),
                folder,
                "1" if background else "0",
                link,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        if link == "foxglove":
            arrivals = asyncio.run(_watch(port, seconds + 4.0))
        else:
            heard = _robot_side(port, seconds + 6.0)
            arrivals = {
                "/joint_states": [(t, 0) for t in heard["/joint_states"]],
                "/hand/preview": [],
            }
        report = json.loads(session.communicate(timeout=120)[0])
    states = np.array([a for a, _ in arrivals["/joint_states"]])
    # past the first second: the client is subscribed by then
    gaps = np.diff(states[len(states) // 20 :])
    previews = np.array([a - s * 1e-9 for a, s in arrivals["/hand/preview"]])
    row = {
        "planning": "worker process" if background else "inside the tick (peer)",
        "link": link,
        "joint_states": len(states),
        "gap_max_periods": float(gaps.max() / PERIOD_S),
        "gap_p99_periods": float(np.percentile(gaps, 99) / PERIOD_S),
        "preview_latency_ms_p95": float(np.percentile(previews, 95) * 1e3)
        if len(previews)
        else None,
        "previews": len(previews),
        "report_tick_gap_ms_max": report["tick_gap_ms_max"],
        "report_stalls": report["stalls"],
        "executions": report["executions"],
    }
    if link == "ros2":
        commands = _command_gaps(heard["commands"])
        row |= {
            "commands": len(heard["commands"]),
            "command_gap_ms_max": float(commands.max() * 1e3),
            "robot_holds": report["robot"]["robot_holds"],
        }
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--every", type=float, default=2.0)
    parser.add_argument(
        "--ros2", action="store_true", help="also measure the ROS 2 link (a Zenoh peer)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not (DEMO / "selection.json").is_file():
        from pipeline import run_demo

        run_demo(DEMO, paper=True)
    rows = [
        measure(DEMO / "selection.json", args.seconds, args.every, background)
        for background in (True, False)
    ]
    ours, peer = rows
    if args.ros2:
        rows += [
            measure(DEMO / "selection.json", args.seconds, args.every, background, "ros2")
            for background in (True, False)
        ]
    result = {
        "rows": rows,
        "targets": {"gap_max_periods": 2.0, "preview_latency_ms_p95": 10.0},
        "met": ours["gap_max_periods"] <= 2.0 and ours["preview_latency_ms_p95"] <= 10.0,
        "peer_over_ours_gap_max": peer["gap_max_periods"] / ours["gap_max_periods"],
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    for r in rows:
        preview = (
            f"preview latency p95 {r['preview_latency_ms_p95']:.1f} ms"
            if r["preview_latency_ms_p95"] is not None
            else f"{r['commands']} commands, gap max {r['command_gap_ms_max']:.1f} ms, "
            f"{r['robot_holds']} watchdog stops"
        )
        print(
            f"{r['link']:>8} {r['planning']:>26}: {r['executions']} movements; /joint_states gap "
            f"max {r['gap_max_periods']:.2f} periods (p99 {r['gap_p99_periods']:.2f}); {preview}; "
            f"session report: gap max {r['report_tick_gap_ms_max']:.1f} ms, {r['report_stalls']} "
            "stalls"
        )
    print(
        "targets: gap max <= 2 periods, preview p95 <= 10 ms: "
        f"{'met' if result['met'] else 'NOT met'}; the peer's largest gap is "
        f"{result['peer_over_ours_gap_max']:.1f}x ours"
    )


if __name__ == "__main__":
    main()
