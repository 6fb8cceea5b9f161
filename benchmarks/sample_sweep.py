"""How often the paper's lambda selects fewer than ten bases, over re-seeded samples.

    python benchmarks/sample_sweep.py [--seeds 24] [--json]

Each seed writes a fresh set of the three sample demonstrations (the same
people and spirals, new noise, occlusions, wobble and rest lengths), which
are ingested with database alignment and, as the baseline, without it, then
selected with lambda = 0.001. Prints, per variant, the share of
demonstrations with fewer than ten non-zero weights and the median
reconstruction error.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from dictionary import SparseSelector
from ingest import IngestOptions, ingest_file
from pipeline import resolve_database

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "samples"))
import make_samples  # noqa: E402

SAMPLE_OPTIONS = {"axes": "-z,-x,y", "scale": 0.333}


def sweep(n_seeds: int) -> dict:
    db, _ = resolve_database(None, paper=True)
    selector = SparseSelector.paper(lam=0.001, k=4)
    results: dict[str, list[tuple[int, float]]] = {"database": [], "none": []}
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(n_seeds):
            make_samples.write_samples(Path(folder), seed)
            for name in make_samples.SPIRALS:
                for align in results:
                    options = IngestOptions(
                        **SAMPLE_OPTIONS,
                        n_samples=db.n_samples,
                        duration_s=db.duration_s,
                        align=align,
                    )
                    demo = ingest_file(Path(folder) / f"{name}.csv", options, bases=db.trajectories)
                    sel = selector.fit(db.matrix, demo.trajectory.ravel()).selection_
                    results[align].append((sel.nnz, sel.relative_error))
            if sys.stderr.isatty():
                print(f"seed {seed + 1}/{n_seeds}", file=sys.stderr, end="\r", flush=True)
    return {
        align: {
            "demonstrations": len(rows),
            "fewer_than_ten": sum(nnz < 10 for nnz, _ in rows),
            "median_nnz": float(np.median([nnz for nnz, _ in rows])),
            "median_relative_error": float(np.median([err for _, err in rows])),
        }
        for align, rows in results.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=24)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    report = sweep(args.seeds)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    for align, r in report.items():
        label = (
            "aligned to the database" if align == "database" else "speed thresholds only (baseline)"
        )
        print(
            f"{label:34s} {r['fewer_than_ten']}/{r['demonstrations']} select < 10 bases, median "
            f"nnz {r['median_nnz']:.0f}, median error {r['median_relative_error']:.1%}"
        )


if __name__ == "__main__":
    main()
