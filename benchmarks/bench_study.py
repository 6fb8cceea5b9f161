"""A 30-trial model-operator study of each interface, against the plain play loop as the baseline.

    python benchmarks/bench_study.py [--trials 30] [--json]

Baseline: ``pipeline play`` with a stick script that executes the same
number of movements (the loop, IK and simulation without the study). The
study adds the display, the operator, scoring and a trials table written
after every trial. Target: a 30-trial study of one interface in under 30 s
on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline import play_selection, run_demo
from pipeline._study import StudySettings, run_study

# the paper's path (make demo-paper), on which the published numbers were measured
DEMO = Path("out/demo-paper")


def _script(path: Path, executions: int) -> Path:
    """A stick script that presses execute every 2 s: one movement each (about 1.6 s with
    easing)."""
    t = np.arange(0.0, 2.0 * executions, 0.01)
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    rows += [f"{ti:.2f},0.3,-0.2,0.1,0.0,{int((ti % 2.0) < 0.005)}" for ti in t]
    path.write_text("\n".join(rows) + "\n")
    return path


def bench(trials: int) -> dict:
    if not (DEMO / "selection.json").is_file():
        run_demo(DEMO, paper=True)
    selection = DEMO / "selection.json"
    folder = Path(tempfile.mkdtemp())
    try:
        start = time.perf_counter()
        played = play_selection(
            selection, _script(folder / "s.csv", trials), rrd=None, mcap=folder / "p.mcap"
        )
        baseline_s = time.perf_counter() - start
        out = {
            "trials": trials,
            "baseline_play_s": baseline_s,
            "baseline_executions": played.n_executions,
        }
        for interface in ("spiral", "direct"):
            start = time.perf_counter()
            report = run_study(
                StudySettings(
                    selection=str(selection),
                    interface=interface,
                    operator="model:0",
                    target="modulated:0",
                    trials=trials,
                ),
                folder / interface,
                rrd=False,
            )
            seconds = time.perf_counter() - start
            out |= {
                f"{interface}_study_s": seconds,
                f"{interface}_trials": len(report.trials),
                f"{interface}_vs_baseline": seconds / baseline_s,
            }
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.trials)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(
        f"baseline: play, {r['baseline_executions']} executions from a stick script   "
        f"{r['baseline_play_s']:6.1f} s"
    )
    for interface in ("spiral", "direct"):
        print(
            f"{interface} study, {r[f'{interface}_trials']} trials, model operator          "
            f"{r[f'{interface}_study_s']:6.1f} s ({r[f'{interface}_vs_baseline']:.2f}x the "
            "baseline; target < 30 s)"
        )


if __name__ == "__main__":
    main()
