"""Batch throughput on a synthetic dataset: one worker (the baseline) against two, in the same run.

    python benchmarks/bench_batch.py [--recordings 500] [--keep DIR] [--defaults] [--json]

The dataset: ten-second, 100 Hz recordings with three LEDs on the hand, in
the shipped samples' lab frame (a person imitating a random stored spiral,
with noise, occlusions and rest), in 10 participant folders. It is written
once (to --keep DIR, reused when it is already there, or to a temporary
folder), then processed by ``run_batch`` into a fresh output folder with 1
and with 2 workers. Printed: throughput (recordings/s) for each and their
ratio; per recording, the time in read, clean (with database alignment),
select and write; and the batch machinery's own overhead (wall time per
recording with one worker, minus those four) against the solve time.

The selection follows the paper's rules (``batch --paper``: the four largest
|x*|, no warp), the configuration the throughput target was set on;
``--defaults`` measures the toolkit's defaults instead (the best four by
branch and bound, with the time warp: about 0.2 s a recording more).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from dictionary import SpiralFamily
from pipeline._batch import run_batch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "samples"))
import make_samples  # noqa: E402

RATE_HZ = 100.0
SECONDS = 10.0


def _rows(report):
    """A batch report's rows as their JSON, keyed as the tables' columns."""
    return [r.to_dict() for r in report.rows]


def write_dataset(root: Path, n: int, seed: int = 7) -> None:
    rng = np.random.default_rng(seed)
    params = SpiralFamily().params()
    spec_base = dict(make_samples.SPIRALS["spiral_a"])
    for i in range(n):
        p = params[rng.integers(len(params))]
        spec = spec_base | {
            "radius": 3 * p["size_m"],
            "turns": p["turns"],
            "travel": 3 * p["length_m"],
            "tilt": p["tilt_deg"] + rng.normal(0, 3),
            "azimuth": p["azimuth_deg"] + rng.normal(0, 3),
            "duration": rng.uniform(1.4, 2.2),
        }
        rest = rng.uniform(2.0, 6.0)
        t = np.arange(0.0, SECONDS, 1.0 / RATE_HZ)
        hand = make_samples.human_spiral(rng, spec, t - rest)
        folder = root / f"p{i % 10:02d}"
        folder.mkdir(parents=True, exist_ok=True)
        positions = make_samples.drop_out(rng, make_samples.leds(rng, hand, t))
        make_samples.write_csv(folder / f"trial{i:04d}.csv", spec, t, positions)
    (root / "pipeline.toml").write_text('axes = "-z,-x,y"\nscale = 0.333\n')


def _run(dataset: Path, out: Path, workers: int, paper: bool = True) -> dict:
    report = run_batch(dataset, out, workers=workers, paper=paper)
    ok = [r for r in _rows(report) if r["status"] == "ok"]
    split = {
        k: float(np.mean([r[k] for r in ok])) for k in ("read_s", "clean_s", "select_s", "write_s")
    }
    return {
        "throughput": len(report.rows) / report.wall_s,
        "wall_s": report.wall_s,
        "ok": len(ok),
        "errors": len(report.rows) - len(ok),
        "split": split,
    }


def bench(n: int, keep: Path | None, paper: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as scratch:
        dataset = keep or Path(scratch) / "dataset"
        if not (dataset / "pipeline.toml").is_file() or len(list(dataset.rglob("*.csv"))) != n:
            print(f"writing {n} recordings to {dataset}", file=sys.stderr)
            write_dataset(dataset, n)
        one = _run(dataset, Path(scratch) / "out1", 1, paper)
        two = _run(dataset, Path(scratch) / "out2", 2, paper)
    work = sum(one["split"].values())
    overhead = one["wall_s"] / n - work
    return {
        "recordings": n,
        "rules": "paper" if paper else "defaults",
        "throughput_1": one["throughput"],
        "throughput_2": two["throughput"],
        "ratio": two["throughput"] / one["throughput"],
        "errors": one["errors"],
        "per_recording_ms": {k.removesuffix("_s"): v * 1e3 for k, v in one["split"].items()},
        "batch_overhead_ms": overhead * 1e3,
        "solve_ms": one["split"]["select_s"] * 1e3,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=500)
    parser.add_argument(
        "--keep", type=Path, help="write the dataset here and reuse it on later runs"
    )
    parser.add_argument(
        "--defaults", action="store_true", help="select by the defaults, not the paper's rules"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.recordings, args.keep, paper=not args.defaults)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    split = ", ".join(f"{k} {v:.1f}" for k, v in r["per_recording_ms"].items())
    print(
        f"{r['recordings']} recordings of {SECONDS:.0f} s at {RATE_HZ:.0f} Hz ({r['errors']} "
        "errors), selected by the "
        f"{'paper' + chr(39) + 's rules' if r['rules'] == 'paper' else 'defaults'}"
    )
    print(f"  1 worker (baseline)  {r['throughput_1']:6.1f} recordings/s")
    print(f"  2 workers            {r['throughput_2']:6.1f} recordings/s   ratio {r['ratio']:.2f}x")
    print(f"  per recording (ms): {split}")
    print(
        f"  batch overhead {r['batch_overhead_ms']:.1f} ms per recording, solve "
        f"{r['solve_ms']:.1f} ms"
    )


if __name__ == "__main__":
    main()
