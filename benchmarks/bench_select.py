"""Lasso selection on the default database: the project against the solvers a user would pick
instead.

    python benchmarks/bench_select.py [--repeats 15] [--offgrid 8] [--json]

All solve the paper's problem, ||y - D x||^2 + lambda ||x||_1 with
lambda = 0.001, for each shipped sample and for off-grid spirals of
benchmarks/offgrid.py (held-out seeds), in the same run (the machine is
shared and noisy, so only ratios travel):

* project: ``SparseSelector.lasso().fit`` (Clarabel on a working set started from the lasso's
  homotopy path, polish, KKT) with its compiled kernels loaded, as celer and skglm are (a
  session's, a loop's or a batch's selections); project-numpy: the same with the path walked by
  numpy, as in a process's first selections (one ``pipeline select``);
* scikit-learn: ``Lasso`` coordinate descent with the Gram matrix
  precomputed, alpha = lambda / (2 * rows), tol 1e-8;
* celer and skglm (working-set coordinate descent, compiled with numba;
  the bench extra), alpha = lambda / (2 * rows), tol 1e-10, warmed up first
  so their compilation is not timed;
* naive: cvxpy ``sum_squares(y - D @ x) + lambda * norm1(x)``, built and
  solved by Clarabel for each demonstration, as a first script would;
* the floor: one solve of the 96 x 96 Gram system (numpy), what any exact
  method pays at least once.

Objective gaps are against the best of all, per demonstration; the project's
answer is also KKT-certified (``kkt_violation``), the others' are not.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
from sklearn.linear_model import Lasso

sys.path.insert(0, str(Path(__file__).resolve().parent))
import offgrid  # noqa: E402

from dictionary import SparseSelector, compiled, lasso_objective  # noqa: E402
from ingest import IngestOptions, ingest_file, ingest_recording  # noqa: E402
from pipeline import SAMPLE_OPTIONS, resolve_database, samples_dir  # noqa: E402

LAMBDA = 0.001


def _median_ms(run, repeats: int) -> tuple[float, np.ndarray]:
    times, x = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        x = run()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3), x


def _targets(db, offgrid_n: int) -> list[tuple[str, np.ndarray]]:
    options = IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s)
    out = [
        (path.stem, ingest_file(path, options, bases=db.trajectories).trajectory.ravel())
        for path in sorted(samples_dir().glob("spiral_*.csv"))
    ]
    options = IngestOptions(
        axes=offgrid.AXES, scale=offgrid.SCALE, n_samples=db.n_samples, duration_s=db.duration_s
    )
    return out + [
        (
            f"offgrid-{seed}",
            ingest_recording(
                offgrid.demonstration(seed), options, db.trajectories
            ).trajectory.ravel(),
        )
        for seed in range(200_000, 200_000 + offgrid_n)
    ]


def _fitted(kernels: str, selector: SparseSelector, d: np.ndarray, y: np.ndarray) -> np.ndarray:
    with compiled.using(kernels):
        return selector.fit(d, y).coef_


def _peers(d: np.ndarray) -> dict:
    """The compiled coordinate-descent solvers that install here, warmed up (numba compiles on first
    use)."""
    alpha = LAMBDA / (2 * d.shape[0])
    peers = {}
    for name in ("celer", "skglm"):
        try:
            module = __import__(name)
        except ImportError:
            continue
        model = module.Lasso(
            alpha=alpha, fit_intercept=False, tol=1e-10, max_iter=1000, max_epochs=100_000
        )
        model.fit(d, d[:, 0])
        peers[name] = model
    return peers


def bench(repeats: int, offgrid_n: int) -> dict:
    db, _ = resolve_database(None, paper=True)
    d = db.matrix
    targets = _targets(db, offgrid_n)
    selector = SparseSelector.lasso(LAMBDA)
    with compiled.using("compiled"):
        selector.fit(d, targets[0][1])  # set-up once per database and numba loaded, untimed
    gram = d.T @ d
    sklearn = Lasso(
        alpha=LAMBDA / (2 * d.shape[0]),
        fit_intercept=False,
        precompute=gram,
        tol=1e-8,
        max_iter=1_000_000,
    )
    peers = _peers(d)
    rows = []
    for name, y in targets:

        def naive(y=y):
            x = cp.Variable(d.shape[1])
            cp.Problem(cp.Minimize(cp.sum_squares(y - d @ x) + LAMBDA * cp.norm1(x))).solve(
                solver=cp.CLARABEL
            )
            return x.value

        runs = {
            "project": lambda y=y: _fitted("compiled", selector, d, y),
            "project-numpy": lambda y=y: _fitted("numpy", selector, d, y),
            "sklearn": lambda y=y: sklearn.fit(d, y).coef_.copy(),
            **{
                peer: (lambda y=y, m=model: m.fit(d, y).coef_.copy())
                for peer, model in peers.items()
            },
        }
        times, xs = {}, {}
        for solver, run in runs.items():
            times[solver], xs[solver] = _median_ms(run, repeats)
        times["naive"], xs["naive"] = _median_ms(naive, max(3, repeats // 5))
        times["floor"], _ = _median_ms(lambda y=y: np.linalg.solve(gram, d.T @ y), repeats)
        objectives = {solver: lasso_objective(d, y, x, LAMBDA) for solver, x in xs.items()}
        best = min(objectives.values())
        rows.append(
            {
                "target": name,
                "ms": times,
                "nnz": int(np.count_nonzero(xs["project"])),
                "kkt_violation": selector.fit(d, y).selection_.kkt_violation,
                "objective_gap": {k: v - best for k, v in objectives.items()},
            }
        )
    solvers = list(rows[0]["ms"])
    median = {s: float(np.median([r["ms"][s] for r in rows])) for s in solvers}
    groups = {
        "samples": [r for r in rows if not r["target"].startswith("offgrid-")],
        "off-grid": [r for r in rows if r["target"].startswith("offgrid-")],
    }
    by_group = {
        name: {s: float(np.median([r["ms"][s] for r in group])) for s in solvers}
        for name, group in groups.items()
        if group
    }
    return {
        "demonstrations": len(rows),
        "median_ms": median,
        "median_ms_by_group": by_group,
        "ratio_to_project": {s: median[s] / median["project"] for s in solvers},
        "max_objective_gap": {
            s: max(r["objective_gap"][s] for r in rows) for s in solvers if s != "floor"
        },
        "per_demonstration": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument(
        "--offgrid", type=int, default=8, help="off-grid spirals beside the shipped samples"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.repeats, args.offgrid)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(f"median over {r['demonstrations']} demonstrations, lambda = {LAMBDA}:")
    for solver, ms in r["median_ms"].items():
        gap = r["max_objective_gap"].get(solver)
        gap_text = f"   objective gap {gap:.1e}" if gap is not None else "   (one Gram solve)"
        print(
            f"  {solver:13s} {ms:8.2f} ms   {r['ratio_to_project'][solver]:6.2f}x the "
            f"project{gap_text}"
        )

    for group, medians in r["median_ms_by_group"].items():
        ratios = ", ".join(
            f"{solver} {ms / medians['project']:.2f}x"
            for solver, ms in medians.items()
            if solver not in ("project", "naive", "floor")
        )
        print(f"{group}: project {medians['project']:.2f} ms; {ratios} its time")
    floor = r["median_ms"]["floor"]
    print(f"the project takes {r['median_ms']['project'] / floor:.0f}x the floor, one Gram solve")


if __name__ == "__main__":
    main()
