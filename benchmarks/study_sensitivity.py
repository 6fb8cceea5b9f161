"""How the model operator's two human limits move the result: delay x motor noise, both interfaces.

    python benchmarks/study_sensitivity.py [--operators 3] [--trials 30] [--json]

For each visual-motor delay in {0.1, 0.2, 0.3} s and motor-noise coefficient
of variation in {0.05, 0.10}, every operator seed runs a spiral and a direct
study on the demo's selection (target ``modulated:SEED``); the table gives
the mean error of the last five trials of each and their ratio. The
nominal operator (0.2 s, 0.05) is the one ``pipeline figures`` uses; the
others only show how much the comparison depends on those two values.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from itertools import product
from pathlib import Path

import numpy as np

from pipeline import run_demo
from pipeline._study import StudySettings, run_study
from playback import OperatorParams

# the paper's path (make demo-paper), on which the published numbers were measured
DEMO = Path("out/demo-paper")


def sweep(operators: int, trials: int) -> list[dict]:
    if not (DEMO / "selection.json").is_file():
        run_demo(DEMO, paper=True)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for delay, noise in product((0.1, 0.2, 0.3), (0.05, 0.10)):
            params = OperatorParams(delay_s=delay, motor_cv=noise)
            last = {}
            for interface in ("spiral", "direct"):
                errors = []
                for seed in range(operators):
                    settings = StudySettings(
                        selection=str(DEMO / "selection.json"),
                        interface=interface,
                        operator=f"model:{seed}",
                        target=f"modulated:{seed}",
                        trials=trials,
                    )
                    out = Path(folder) / f"{delay}-{noise}-{interface}-{seed}"
                    report = run_study(settings, out, rrd=False, params=params)
                    errors.append(np.mean([r["error_rms_relative"] for r in report.trials[-5:]]))
                last[interface] = float(np.mean(errors))
            rows.append(
                {
                    "delay_s": delay,
                    "motor_cv": noise,
                    "spiral_last5": last["spiral"],
                    "direct_last5": last["direct"],
                    "direct_over_spiral": last["direct"] / last["spiral"],
                }
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--operators", type=int, default=3)
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = sweep(args.operators, args.trials)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print("delay (s)  motor cv  spiral last 5  direct last 5  direct / spiral")
    for r in rows:
        print(
            f"{r['delay_s']:9.1f}  {r['motor_cv']:8.2f}  {r['spiral_last5']:13.1%}  "
            f"{r['direct_last5']:13.1%}  {r['direct_over_spiral']:15.1f}"
        )


if __name__ == "__main__":
    main()
