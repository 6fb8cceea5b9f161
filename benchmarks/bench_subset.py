"""The best k stored movements, certified: the branch and bound against every peer a user might
pick.

    python benchmarks/bench_subset.py [--n 8] [--k 4 5 6] [--scip-cases 2] [--scip-seconds 30]
    [--json]

Each demonstration is an off-grid spiral of benchmarks/offgrid.py (held-out
seeds, 200000 and up), ingested as a user's file would be, against two
database readings (tilt and tilt+phase, 96 spirals each). For every k it is
solved by:

* ``certified_best`` (dictionary._bnb): branch and bound, ``exact`` when the
  tree is searched to the end, its leaves scored by the compiled scorer (the
  time reported; loaded before the first case, and its one-off loading
  measured apart, in a fresh process) and again by numpy's;
* the exhaustive search it replaces (``exact_best``, k <= 4 only: k = 5 would
  score 6.6e8 pairs);
* the swap search alone (the tree's first incumbent);
* abess (adaptive best subset selection by splicing: fast, not certified;
  ``support_size=k``, no intercept), where it installs;
* a mixed-integer quadratic program in SCIP (pyscipopt), where it installs:
  min x^T G x - 2 c^T x with |x_i| <= M z_i and sum z <= k, M ten times the
  largest certified weight, under a time limit.

abess and SCIP do not know the admissibility rule (no basis nearly inside the
span of the others), so a support of theirs may fit better and still be one
the toolkit refuses; the table says how often. Times are wall-clock on this
machine, measured in the same run; ratios are against the branch and bound.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from offgrid import AXES, SCALE, demonstration  # noqa: E402

from dictionary import (  # noqa: E402
    certified_best,
    compiled,
    exact_best,
    greedy_support,
    swap_search,
)
from dictionary._bnb import admissible  # noqa: E402
from ingest import IngestOptions, ingest_recording  # noqa: E402
from pipeline import resolve_database  # noqa: E402

HELD_OUT_SEED = 200_000


def _databases():
    return {"tilt": resolve_database(None, paper=True)[0], "tilt+phase": resolve_database(None)[0]}


def _demonstrations(db, n: int) -> list[np.ndarray]:
    options = IngestOptions(
        axes=AXES, scale=SCALE, n_samples=db.n_samples, duration_s=db.duration_s
    )
    return [
        ingest_recording(
            demonstration(HELD_OUT_SEED + i), options, db.trajectories
        ).trajectory.ravel()
        for i in range(n)
    ]


def _timed(function, *args, **kwargs):
    start = time.perf_counter()
    out = function(*args, **kwargs)
    return out, (time.perf_counter() - start) * 1e3


def _error(d: np.ndarray, y: np.ndarray, support) -> float:
    s = list(support)
    w = np.linalg.lstsq(d[:, s], y, rcond=None)[0]
    return float(np.linalg.norm(y - d[:, s] @ w) / np.linalg.norm(y))


def _abess(d: np.ndarray, y: np.ndarray, k: int):
    try:
        from abess import LinearRegression
    except ImportError:
        return None
    model = LinearRegression(support_size=[k], fit_intercept=False)
    model.fit(d, y)
    return np.flatnonzero(model.coef_)


def _scip(gn: np.ndarray, cn: np.ndarray, k: int, big_m: float, seconds: float):
    """(support, status, gap) of the MIQP on the normalised Gram matrix, or None without
    pyscipopt."""
    try:
        import pyscipopt
    except ImportError:
        return None
    n = len(cn)
    model = pyscipopt.Model()
    model.hideOutput()
    model.setParam("limits/time", seconds)
    x = [model.addVar(lb=-big_m, ub=big_m) for _ in range(n)]
    z = [model.addVar(vtype="B") for _ in range(n)]
    t = model.addVar(lb=-1e9)
    for i in range(n):
        model.addCons(x[i] <= big_m * z[i])
        model.addCons(-big_m * z[i] <= x[i])
    model.addCons(pyscipopt.quicksum(z) <= k)
    quad = pyscipopt.quicksum(gn[i, j] * x[i] * x[j] for i in range(n) for j in range(n))
    model.addCons(t >= quad - 2 * pyscipopt.quicksum(cn[i] * x[i] for i in range(n)))
    model.setObjective(t)
    model.optimize()
    values = np.array([model.getVal(v) for v in x])
    return np.flatnonzero(np.abs(values) > 1e-9), model.getStatus(), model.getGap()


def _with_scorer(name: str, *args):
    with compiled.using(name):
        return _timed(certified_best, *args)


def _cold_start_s() -> float:
    """What loading the compiled scorer costs a fresh process: import and a first call, less
    numpy's import."""
    load = (
        "import time, numpy as np; t = time.perf_counter(); "
        "from dictionary._leaf_kernel import leaves_above; "
        "leaves_above(np.eye(5), np.ones(5), np.zeros((1, 0), dtype=np.int64), 0.0, 1e-4, 4); "
        "print(time.perf_counter() - t)"
    )
    runs = [
        subprocess.run([sys.executable, "-c", load], capture_output=True, text=True, check=True)
        for _ in range(3)
    ]
    return float(np.median([float(r.stdout) for r in runs]))


def _case(d, y, k: int, scip: tuple[bool, float]) -> dict:
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    tree, tree_ms = _with_scorer("compiled", gram, c, energy, k)
    ours = set(tree.support.tolist())
    numpy_tree, numpy_ms = _with_scorer("numpy", gram, c, energy, k)
    row: dict = {
        "k": k,
        "exact": tree.exact,
        "bnb_ms": tree_ms,
        "numpy_ms": numpy_ms,
        "numpy_exact": numpy_tree.exact,
        "numpy_same": set(numpy_tree.support.tolist()) == ours
        and np.allclose(np.sort(numpy_tree.weights), np.sort(tree.weights), rtol=0, atol=1e-9),
        "error": tree.relative_error,
        "pairs": tree.candidates,
    }
    if k <= 4:
        full, row["exhaustive_ms"] = _timed(exact_best, gram, c, energy, k)
        row["exhaustive_same"] = set(full.support.tolist()) == ours
    local, row["swap_ms"] = _timed(swap_search, gram, c, energy, [greedy_support(gram, c, k)])
    row["swap_same"] = set(local.support.tolist()) == ours
    scale = np.sqrt(np.diag(gram))
    gn, cn = gram / np.outer(scale, scale), c / scale
    found, abess_ms = _timed(_abess, d, y, k)
    if found is not None:
        row.update(
            abess_ms=abess_ms,
            abess_same=set(found.tolist()) == ours,
            abess_admissible=len(found) == k and admissible(gn, found),
            abess_error=_error(d, y, found) if len(found) else 1.0,
        )
    if scip[0]:
        big_m = 10 * float(np.abs(tree.weights * scale[tree.support]).max())
        out, scip_ms = _timed(_scip, gn, cn, k, big_m, scip[1])
        if out is not None:
            support, status, gap = out
            row.update(
                scip_ms=scip_ms,
                scip_status=status,
                scip_gap=float(gap),
                scip_same=set(support.tolist()) == ours,
                scip_admissible=len(support) == k and admissible(gn, support),
                scip_error=_error(d, y, support) if len(support) else 1.0,
            )
    return row


def _summary(rows: list[dict]) -> dict:
    out: dict = {}
    for k in sorted({r["k"] for r in rows}):
        mine = [r for r in rows if r["k"] == k]
        bnb = np.array([r["bnb_ms"] for r in mine])
        s: dict = {
            "cases": len(mine),
            "certified": sum(r["exact"] for r in mine),
            "bnb_ms_median": float(np.median(bnb)),
            "bnb_ms_max": float(bnb.max()),
            "swap_found_optimum": sum(r["swap_same"] for r in mine if r["exact"]),
            "numpy_ms_median": float(np.median([r["numpy_ms"] for r in mine])),
            "numpy_over_bnb": float(np.median([r["numpy_ms"] / r["bnb_ms"] for r in mine])),
            "numpy_same": sum(r["numpy_same"] for r in mine),
            "numpy_certified": sum(r["numpy_exact"] for r in mine),
        }
        if "exhaustive_ms" in mine[0]:
            full = np.array([r["exhaustive_ms"] for r in mine])
            s.update(
                exhaustive_ms_median=float(np.median(full)),
                exhaustive_same=sum(r["exhaustive_same"] for r in mine),
                exhaustive_over_bnb=float(np.median(full / bnb)),
            )
        if "abess_ms" in mine[0]:
            ab = np.array([r["abess_ms"] for r in mine])
            s.update(
                abess_ms_median=float(np.median(ab)),
                abess_found_optimum=sum(r["abess_same"] for r in mine),
                abess_admissible=sum(r["abess_admissible"] for r in mine),
                abess_over_bnb=float(np.median(ab / bnb)),
                abess_error_over_ours_median=float(
                    np.median([r["abess_error"] / r["error"] for r in mine])
                ),
            )
        scip = [r for r in mine if "scip_ms" in r]
        if scip:
            s.update(
                scip_cases=len(scip),
                scip_ms_median=float(np.median([r["scip_ms"] for r in scip])),
                scip_optimal=sum(r["scip_status"] == "optimal" for r in scip),
                scip_gap_median=float(np.median([r["scip_gap"] for r in scip])),
                scip_found_optimum=sum(r["scip_same"] for r in scip),
                scip_over_bnb=float(np.median([r["scip_ms"] / r["bnb_ms"] for r in scip])),
            )
        out[str(k)] = s
    return out


def _print(summary: dict) -> None:
    for k, s in summary.items():
        print(
            f"k = {k}: {s['cases']} cases, certified {s['certified']}; branch and bound median "
            f"{s['bnb_ms_median']:.0f} ms, max {s['bnb_ms_max']:.0f} ms; the swap search alone "
            f"found the optimum {s['swap_found_optimum']} times"
        )
        if s["numpy_certified"]:
            print(
                f"  the same tree scored by numpy: median {s['numpy_ms_median']:.0f} ms "
                f"({s['numpy_over_bnb']:.1f}x), the same support and weights "
                f"{s['numpy_same']}/{s['cases']}"
            )
        else:
            print(
                "  scored by numpy, beyond its budget: the swap search, unproven, the optimum "
                f"{s['numpy_same']}/{s['cases']}"
            )
        if "exhaustive_ms_median" in s:
            print(
                f"  exhaustive search: median {s['exhaustive_ms_median']:.0f} ms, "
                f"{s['exhaustive_over_bnb']:.1f}x the tree's time, the same support "
                f"{s['exhaustive_same']}/{s['cases']}"
            )
        if "abess_ms_median" in s:
            print(
                f"  abess: median {s['abess_ms_median']:.1f} ms ({s['abess_over_bnb']:.2f}x), the "
                f"optimum {s['abess_found_optimum']}/{s['cases']}, admissible "
                f"{s['abess_admissible']}/{s['cases']}, error "
                f"{s['abess_error_over_ours_median']:.2f}x ours (median)"
            )
        if "scip_cases" in s:
            print(
                f"  SCIP MIQP: median {s['scip_ms_median']:.0f} ms ({s['scip_over_bnb']:.0f}x), "
                f"optimal {s['scip_optimal']}/{s['scip_cases']} within the limit, median gap "
                f"{s['scip_gap_median']:.2g}, the same support "
                f"{s['scip_found_optimum']}/{s['scip_cases']}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=8, help="demonstrations per database reading")
    parser.add_argument("--k", type=int, nargs="+", default=[4, 5, 6])
    parser.add_argument(
        "--scip-cases", type=int, default=2, help="demonstrations per reading and k given to SCIP"
    )
    parser.add_argument("--scip-seconds", type=float, default=30.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cold_start = _cold_start_s()
    rng = np.random.default_rng(0)
    warm = rng.normal(size=(30, 12))
    _with_scorer(
        "compiled", warm.T @ warm, warm.T @ warm[:, 0], float(warm[:, 0] @ warm[:, 0]), 4
    )  # loaded, not timed
    rows = []
    for reading, db in _databases().items():
        for i, y in enumerate(_demonstrations(db, args.n)):
            for k in args.k:
                row = _case(db.matrix, y, k, (i < args.scip_cases, args.scip_seconds))
                rows.append({"reading": reading, "seed": HELD_OUT_SEED + i, **row})
                print(
                    f"{reading} {HELD_OUT_SEED + i} k={k}: {row['bnb_ms']:.0f} ms "
                    f"exact={row['exact']}",
                    file=sys.stderr,
                )
    summary = _summary(rows)
    if args.json:
        out = {"summary": summary, "cold_start_s": cold_start, "cases": rows}
        print(json.dumps(out, indent=1, default=str))
        return
    print(f"loading the compiled scorer: {cold_start:.2f} s, once a process")
    _print(summary)


if __name__ == "__main__":
    main()
