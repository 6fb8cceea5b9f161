"""The live loop: rate, stick-to-preview latency and IK time, with the scripted source as the
baseline.

    python benchmarks/bench_play.py [--seconds 5] [--json]

Both runs play the demo's selection (``pipeline demo`` is run first if its
output is missing) with the same stick motion and no execution, so the loop
itself is measured:

* scripted: a stick CSV, replayed as fast as the loop can go (its rate is the
  loop's headroom);
* gamepad: the real gamepad code reading SDL's virtual pad, paced to the
  wall clock at 100 Hz, as a live session is.

Latency is from reading the pad to the updated preview y~ = D x~ (p95);
IK time is the planner's per sample, on the kept bases' full spiral.
Targets: loop at 100 Hz or better, latency under 20 ms.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline import read_selection, run_demo, scene_from_selection
from playback import (
    DrivenGamepad,
    HandChain,
    ScriptedSticks,
    VirtualGamepad,
    load_robot,
    plan_execution,
    play,
)

# the paper's path (make demo-paper), on which the published numbers were measured
DEMO = Path("out/demo-paper")


def _script(path: Path, seconds: float) -> Path:
    t = np.arange(0.0, seconds, 0.01)
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    rows += [
        f"{ti:.2f},{np.sin(3 * ti):.4f},{np.cos(2 * ti):.4f},{np.sin(ti):.4f},0.3,0" for ti in t
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


def _sticks(t: float):
    """The same stick motion as the script's, and no execution."""
    return [np.sin(3 * t), np.cos(2 * t), np.sin(t), 0.3], False


def bench(seconds: float) -> dict:
    if not (DEMO / "selection.json").is_file():
        run_demo(DEMO, paper=True)
    robot = load_robot()
    scene = scene_from_selection(read_selection(DEMO / "selection.json"))
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        with ScriptedSticks(_script(folder / "s.csv", seconds)) as pad:
            start = time.perf_counter()
            scripted = play(robot, scene, pad, rrd=folder / "s.rrd", mcap=folder / "s.mcap")
            scripted_s = time.perf_counter() - start
        virtual = VirtualGamepad()
        try:
            with DrivenGamepad(virtual, _sticks) as pad:
                start = time.perf_counter()
                live = play(
                    robot,
                    scene,
                    pad,
                    rrd=folder / "g.rrd",
                    mcap=folder / "g.mcap",
                    duration_s=seconds,
                )
                live_s = time.perf_counter() - start
        finally:
            virtual.detach()
    chain = HandChain(robot)
    target = chain.home() + scene.reconstruction
    start = time.perf_counter()
    plan_execution(robot, chain, robot.rest, target, scene.time_s)
    ik_ms = (time.perf_counter() - start) / len(target) * 1e3
    return {
        "seconds": seconds,
        "loop_hz": live.loop_hz,
        "session_s": live_s,
        "latency_ms_p95": live.latency_ms_p95,
        "ik_ms_per_sample": ik_ms,
        "scripted_loop_hz": scripted.loop_hz,
        "scripted_session_s": scripted_s,
        "scripted_latency_ms_p95": scripted.latency_ms_p95,
        "latency_vs_scripted": live.latency_ms_p95 / max(scripted.latency_ms_p95, 1e-9),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.seconds)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(
        f"scripted source (baseline)  loop {r['scripted_loop_hz']:7.0f} Hz as fast as it goes, "
        f"latency p95 {r['scripted_latency_ms_p95']:.2f} ms"
    )
    print(
        f"gamepad (SDL virtual pad)   loop {r['loop_hz']:7.1f} Hz against the wall clock, latency "
        f"p95 {r['latency_ms_p95']:.2f} ms ({r['latency_vs_scripted']:.1f}x the scripted)"
    )
    print(f"IK {r['ik_ms_per_sample']:.3f} ms per sample")


if __name__ == "__main__":
    main()
