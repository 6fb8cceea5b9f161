"""A live session that never stalls: gaps between /joint_states and stick-to-preview latency, over Foxglove.

    python benchmarks/bench_live.py [--seconds 20] [--every 2] [--json]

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

DEMO = Path("out/demo")
PERIOD_S = 0.01
SESSION = """
import json, sys
from pathlib import Path
from pipeline._play import scene_from_selection, _scene_and_database
from pipeline._select import read_selection
from playback import ControlLoop, Robot, ScriptedSticks, SessionSinks, make_interface
selection, script, port, out, background = sys.argv[1:6]
scene, db = _scene_and_database(read_selection(Path(selection)), None)
sinks = SessionSinks(mcap=Path(out) / "s.mcap", foxglove=int(port))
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
        lines.append(f"{t:.2f},{a:.4f},{0.5 * np.cos(2 * np.pi * 0.23 * t):.4f},0.2,{-a / 2:.4f},{int(pressed)}")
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
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"])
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
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in wanted]}))
            elif message[0] == 1:
                subscription, stamp = struct.unpack_from("<IQ", message, 1)
                arrivals[topics[subscription]].append((now, stamp))
    return arrivals


def measure(selection: Path, seconds: float, every: float, background: bool) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        script = _script(Path(folder) / "sticks.csv", seconds, every)
        port = _free_port()
        session = subprocess.Popen([sys.executable, "-c", SESSION, str(selection), str(script), str(port), folder,
                                    "1" if background else "0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                   text=True)
        arrivals = asyncio.run(_watch(port, seconds + 4.0))
        report = json.loads(session.communicate(timeout=120)[0])
    states = np.array([a for a, _ in arrivals["/joint_states"]])
    gaps = np.diff(states[len(states) // 20:])  # past the first second: the client is subscribed by then
    previews = np.array([a - s * 1e-9 for a, s in arrivals["/hand/preview"]])
    return {"planning": "worker process" if background else "inside the tick (peer)",
            "joint_states": len(states), "gap_max_periods": float(gaps.max() / PERIOD_S),
            "gap_p99_periods": float(np.percentile(gaps, 99) / PERIOD_S),
            "preview_latency_ms_p95": float(np.percentile(previews, 95) * 1e3), "previews": len(previews),
            "report_tick_gap_ms_max": report["tick_gap_ms_max"], "report_stalls": report["stalls"],
            "executions": report["executions"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--every", type=float, default=2.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not (DEMO / "selection.json").is_file():
        from pipeline import run_demo

        run_demo(DEMO)
    rows = [measure(DEMO / "selection.json", args.seconds, args.every, background)
            for background in (True, False)]
    ours, peer = rows
    result = {"rows": rows, "targets": {"gap_max_periods": 2.0, "preview_latency_ms_p95": 10.0},
              "met": ours["gap_max_periods"] <= 2.0 and ours["preview_latency_ms_p95"] <= 10.0,
              "peer_over_ours_gap_max": peer["gap_max_periods"] / ours["gap_max_periods"]}
    if args.json:
        print(json.dumps(result, indent=1))
        return
    for r in rows:
        print(f"{r['planning']:>26}: {r['executions']} movements; /joint_states gap max {r['gap_max_periods']:.2f} "
              f"periods (p99 {r['gap_p99_periods']:.2f}); preview latency p95 {r['preview_latency_ms_p95']:.1f} ms; "
              f"session report: gap max {r['report_tick_gap_ms_max']:.1f} ms, {r['report_stalls']} stalls")
    print(f"targets: gap max <= 2 periods, preview p95 <= 10 ms: {'met' if result['met'] else 'NOT met'}; "
          f"the peer's largest gap is {result['peer_over_ours_gap_max']:.1f}x ours")


if __name__ == "__main__":
    main()
