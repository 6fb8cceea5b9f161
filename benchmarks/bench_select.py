"""Lasso selection on the default database and the shipped samples: the project against two baselines.

    python benchmarks/bench_select.py [--repeats 15] [--json]

All three solve the paper's problem, ||y - D x||^2 + lambda ||x||_1 with
lambda = 0.001, for each sample, in the same run (the machine is shared and
noisy, so only ratios travel):

* project: ``SparseSelector().fit`` (Clarabel on a working set, polish, KKT);
* scikit-learn: ``Lasso`` coordinate descent with the Gram matrix
  precomputed, alpha = lambda / (2 * rows), tol 1e-8;
* naive: cvxpy ``sum_squares(y - D @ x) + lambda * norm1(x)``, built and
  solved by Clarabel for each demonstration, as a first script would.

Objective gaps are against the best of the three, per sample.
"""

from __future__ import annotations

import argparse
import json
import time

import cvxpy as cp
import numpy as np
from sklearn.linear_model import Lasso

from dictionary import SparseSelector, lasso_objective
from ingest import IngestOptions, ingest_file
from pipeline import SAMPLE_OPTIONS, resolve_database, samples_dir

LAMBDA = 0.001


def _median_ms(run, repeats: int) -> tuple[float, np.ndarray]:
    times, x = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        x = run()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3), x


def _targets(db) -> list[np.ndarray]:
    options = IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s)
    return [ingest_file(path, options, bases=db.trajectories).trajectory.ravel()
            for path in sorted(samples_dir().glob("spiral_*.csv"))]


def bench(repeats: int) -> dict:
    db, _ = resolve_database(None)
    d = db.matrix
    selector = SparseSelector(lam=LAMBDA)
    selector.fit(d, _targets(db)[0])  # set-up once per database, as in a session
    sklearn = Lasso(alpha=LAMBDA / (2 * d.shape[0]), fit_intercept=False, precompute=d.T @ d, tol=1e-8,
                    max_iter=1_000_000)
    rows = []
    for y in _targets(db):
        def naive(y=y):
            x = cp.Variable(d.shape[1])
            cp.Problem(cp.Minimize(cp.sum_squares(y - d @ x) + LAMBDA * cp.norm1(x))).solve(solver=cp.CLARABEL)
            return x.value

        project_ms, x_project = _median_ms(lambda y=y: selector.fit(d, y).coef_, repeats)
        sklearn_ms, x_sklearn = _median_ms(lambda y=y: sklearn.fit(d, y).coef_.copy(), repeats)
        naive_ms, x_naive = _median_ms(naive, max(3, repeats // 5))
        objectives = {name: lasso_objective(d, y, x, LAMBDA)
                      for name, x in (("project", x_project), ("sklearn", x_sklearn), ("naive", x_naive))}
        best = min(objectives.values())
        rows.append({"project_ms": project_ms, "sklearn_ms": sklearn_ms, "naive_ms": naive_ms,
                     "nnz": int(np.count_nonzero(x_project)),
                     "objective_gap": {k: v - best for k, v in objectives.items()}})
    project_ms = float(np.median([r["project_ms"] for r in rows]))
    sklearn_ms = float(np.median([r["sklearn_ms"] for r in rows]))
    naive_ms = float(np.median([r["naive_ms"] for r in rows]))
    return {
        "samples": len(rows), "project_ms": project_ms, "sklearn_ms": sklearn_ms, "naive_ms": naive_ms,
        "project_vs_sklearn": project_ms / sklearn_ms, "naive_vs_project": naive_ms / project_ms,
        "max_objective_gap": max(r["objective_gap"]["project"] for r in rows),
        "max_objective_gap_sklearn": max(r["objective_gap"]["sklearn"] for r in rows),
        "max_objective_gap_naive": max(r["objective_gap"]["naive"] for r in rows),
        "per_sample": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.repeats)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(f"median over {r['samples']} samples, lambda = {LAMBDA}:")
    print(f"  project (Clarabel, working set)  {r['project_ms']:7.2f} ms   objective gap {r['max_objective_gap']:.1e}")
    print(f"  scikit-learn (Gram, CD)          {r['sklearn_ms']:7.2f} ms   objective gap "
          f"{r['max_objective_gap_sklearn']:.1e}   project/sklearn = {r['project_vs_sklearn']:.2f}x")
    print(f"  naive cvxpy                      {r['naive_ms']:7.2f} ms   objective gap "
          f"{r['max_objective_gap_naive']:.1e}   naive/project = {r['naive_vs_project']:.0f}x")


if __name__ == "__main__":
    main()
