"""The time warp of `select --warp dp`: milliseconds per selection, against the search-based
reference.

    python benchmarks/bench_warp.py [--n 12] [--json]

On off-grid human-like spirals (benchmarks/offgrid.py, nothing shared with the
samples), each demonstration is selected with ``--topk best --warp dp``; every
dynamic-programming warp it computes is timed, and recomputed by the reference
below (the same DP, every knot pair scored with ``np.interp``, as the toolkit did
before) to check the two agree exactly and to give the ratio. Target: <= 100 ms of
warping per selection.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import offgrid  # noqa: E402

import dictionary._warp as warp  # noqa: E402
from dictionary import SparseSelector  # noqa: E402
from ingest import IngestOptions, ingest_recording  # noqa: E402
from pipeline import resolve_database  # noqa: E402


def reference_dp(target, demo, candidates, segments, max_slope):
    """The DP scoring every (a, b) knot pair, allowed or not, through np.interp (the former
    code)."""
    n = len(target)
    grid = np.linspace(0.0, n - 1, segments + 1)
    span = grid[1] - grid[0]
    m = candidates.shape[1]
    cost = np.where(np.isclose(candidates[0], 0.0), 0.0, np.inf)
    choice = np.zeros((segments, m), dtype=int)
    owner = np.minimum((np.arange(n) / span).astype(int), segments - 1)
    for s in range(segments):
        a, b = candidates[s], candidates[s + 1]
        slope = (b[None, :] - a[:, None]) / span
        allowed = (slope >= 1.0 / max_slope - 1e-12) & (slope <= max_slope + 1e-12)
        if s == segments - 1:
            allowed &= np.isclose(b, n - 1)[None, :]
        samples = np.flatnonzero(owner == s)
        u = (samples - grid[s]) / span
        at = a[:, None, None] + u[None, None, :] * (b[None, :, None] - a[:, None, None])
        fitted = warp.resample(demo, np.clip(at, 0, n - 1).ravel()).reshape(m, m, len(samples), 3)
        seg = np.sum((fitted - target[samples][None, None]) ** 2, axis=(2, 3))
        total = np.where(allowed, cost[:, None] + seg, np.inf)
        choice[s] = np.argmin(total, axis=0)
        cost = total[choice[s], np.arange(m)]
    return warp.backtrack(candidates, choice, cost)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=12)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    db, _ = resolve_database(None, paper=True)
    options = IngestOptions(
        axes=offgrid.AXES, scale=offgrid.SCALE, n_samples=db.n_samples, duration_s=db.duration_s
    )
    fast = warp.dp_warp
    calls: list[tuple[float, float, bool]] = []

    def timed(target, demo, **kwargs):
        start = time.perf_counter()
        result = fast(target, demo, **kwargs)
        mine = time.perf_counter() - start
        warp._dp, kept = reference_dp, warp._dp
        start = time.perf_counter()
        again = fast(target, demo, **kwargs)
        reference = time.perf_counter() - start
        warp._dp = kept
        calls.append((mine, reference, bool(np.array_equal(result, again))))
        return result

    warp.dp_warp = timed
    per_selection = []
    for seed in range(args.n):
        demo = ingest_recording(offgrid.demonstration(5000 + seed), options, db.trajectories)
        before = len(calls)
        SparseSelector(topk="best", warp="dp").fit(db.matrix, demo.trajectory.ravel())
        per_selection.append([c[0] for c in calls[before:]])
    mine = np.array([sum(s) for s in per_selection]) * 1e3
    reference = np.array([c[1] for c in calls]).sum() / len(per_selection) * 1e3
    result = {
        "selections": len(per_selection),
        "warps": len(calls),
        "identical": all(c[2] for c in calls),
        "warp_ms_per_selection_median": float(np.median(mine)),
        "warp_ms_per_selection_max": float(mine.max()),
        "reference_ms_per_selection_mean": float(reference),
        "speedup_vs_reference": float(reference / mine.mean()),
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(
        f"{result['selections']} selections, {result['warps']} warps, identical to the reference: "
        f"{result['identical']}"
    )
    print(
        f"warping per selection: median {result['warp_ms_per_selection_median']:.1f} ms, max "
        f"{result['warp_ms_per_selection_max']:.1f} ms (target <= 100 ms)"
    )
    print(
        f"reference (np.interp on every knot pair): {reference:.1f} ms per selection, "
        f"{result['speedup_vs_reference']:.1f}x slower"
    )


if __name__ == "__main__":
    main()
