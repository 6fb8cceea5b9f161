"""Where the paper's claim holds: the direct interface's speed and window swept, each with its
oracle.

    python benchmarks/study_fairness.py [--operators 3] [--trials 30] [--workers 2] [--json] [--plot
    FIG.png]
                                        [--from-json EARLIER.json]

The spiral interface does not depend on the direct interface's settings, so
each operator seed runs one spiral study (the operator who watches the
preview) and one direct study per setting: ``--speed`` in {0.1, 0.3, auto}
m/s and ``--time-scale`` in {1, 2, auto}. Each target is ``modulated:SEED``
on the demo's selection. Per setting the table gives the direct oracle
(the best any controller could do: above 5 % the comparison is unfair),
the mean error of the last five trials, and the direct/spiral ratio as the
median of the per-operator ratios with its 95 % bootstrap interval.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from concurrent.futures import ProcessPoolExecutor
from itertools import product
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from pipeline import run_demo
from pipeline._stats import median_ci
from pipeline._study import StudySettings, run_study

# the paper's path (make demo-paper), on which the published numbers were measured
DEMO = Path("out/demo-paper")
SPEEDS = (0.1, 0.3, None)  # None: derived from the robot
SCALES = (1.0, 2.0, None)  # None: just long enough for the speed


def _last5(job: tuple) -> tuple[float, float, dict]:
    settings, folder = job
    report = run_study(settings, Path(folder), rrd=False)
    errors = [r["error_rms_relative"] for r in report.trials if r["status"] == "ok"]
    return float(np.mean(errors[-5:])), report.conditions.oracles["direct"], report.summary()


def sweep(operators: int, trials: int, workers: int) -> dict:
    if not (DEMO / "selection.json").is_file():
        run_demo(DEMO, paper=True)
    selection = str(DEMO / "selection.json")

    def settings(interface: str, seed: int, speed=None, scale=None) -> StudySettings:
        return StudySettings(
            selection=selection,
            interface=interface,
            operator=f"model:{seed}",
            target=f"modulated:{seed}",
            trials=trials,
            speed_m_s=speed,
            time_scale=scale,
        )

    with tempfile.TemporaryDirectory() as folder:
        jobs = [(settings("spiral", seed), f"{folder}/spiral-{seed}") for seed in range(operators)]
        jobs += [
            (settings("direct", seed, speed, scale), f"{folder}/direct-{speed}-{scale}-{seed}")
            for speed, scale in product(SPEEDS, SCALES)
            for seed in range(operators)
        ]
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
            results = list(pool.map(_last5, jobs))
    spiral = [r[0] for r in results[:operators]]
    rows = []
    for k, (speed, scale) in enumerate(product(SPEEDS, SCALES)):
        mine = results[operators * (k + 1) : operators * (k + 2)]
        direct = [r[0] for r in mine]
        summary = mine[0][2]
        ratio = median_ci([d / s for d, s in zip(direct, spiral, strict=True)])
        rows.append(
            {
                "speed": "auto" if speed is None else speed,
                "time_scale": "auto" if scale is None else scale,
                "speed_m_s": summary["speed_m_s"],
                "time_scale_used": [r[2]["time_scale"] for r in mine],
                "direct_oracle": [r[1] for r in mine],
                "fair": all(r[1] <= 0.05 for r in mine),
                "direct_last5": float(np.mean(direct)),
                "spiral_last5": float(np.mean(spiral)),
                "direct_over_spiral": ratio["median"],
                "ci95": ratio["ci95"],
            }
        )
    return {"operators": operators, "trials": trials, "rows": rows}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401 - the axis formatter below

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    labels = [f"{r['speed']}\n×{r['time_scale']}" for r in result["rows"]]
    x = np.arange(len(labels))
    ratio = np.array([r["direct_over_spiral"] for r in result["rows"]])
    low = np.array([(r["ci95"] or [r["direct_over_spiral"]] * 2)[0] for r in result["rows"]])
    high = np.array([(r["ci95"] or [r["direct_over_spiral"]] * 2)[1] for r in result["rows"]])
    colors = ["#d62728" if not r["fair"] else "#1f77b4" for r in result["rows"]]
    left.bar(x, ratio, color=colors, yerr=[ratio - low, high - ratio], capsize=3)
    left.axhline(1.0, color="black", lw=0.8)
    left.set_xticks(x, labels, fontsize=8)
    left.set_xlabel("--speed (m/s) and --time-scale", fontsize=9)
    left.set_yscale("log")
    left.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}×"))
    left.set_ylabel("direct / spiral, last five trials (median, 95 % CI)")
    left.set_title("red: unfair (a perfect direct controller misses by > 5 %)", fontsize=9)
    oracle = [100 * max(r["direct_oracle"]) for r in result["rows"]]
    right.bar(x, oracle, color=colors)
    right.axhline(5.0, color="black", ls="--", lw=0.8)
    right.set_xticks(x, labels, fontsize=8)
    right.set_xlabel("--speed (m/s) and --time-scale", fontsize=9)
    right.set_ylabel("direct oracle, worst target (%)")
    right.set_title("the best any controller could do with the direct interface", fontsize=9)
    fig.suptitle(
        f"Where the claim holds: {result['operators']} model operators, {result['trials']} trials"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--operators", type=int, default=3)
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--plot", type=Path)
    parser.add_argument(
        "--from-json", type=Path, help="Plot or print an earlier run's --json instead of running."
    )
    args = parser.parse_args()
    if args.from_json:
        result = json.loads(args.from_json.read_text())
    else:
        result = sweep(args.operators, args.trials, args.workers)
    if args.plot:
        plot(result, args.plot)
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(
        "| --speed | --time-scale | direct oracle (worst) | direct, trials 26-30 | spiral, trials "
        "26-30 | direct / spiral (95 % CI) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for r in result["rows"]:
        ci = f" ({r['ci95'][0]:.2f}-{r['ci95'][1]:.2f})" if r["ci95"] else ""
        flag = "" if r["fair"] else " (unfair)"
        print(
            f"| {r['speed']} | {r['time_scale']} | {max(r['direct_oracle']):.1%}{flag} | "
            f"{r['direct_last5']:.1%} | {r['spiral_last5']:.1%} | "
            f"{r['direct_over_spiral']:.2f}×{ci} |"
        )


if __name__ == "__main__":
    main()
