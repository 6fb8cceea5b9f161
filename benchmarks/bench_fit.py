"""How well k stored movements fit spirals people draw: every selection strategy on off-grid
spirals.

    python benchmarks/bench_fit.py [--n 40] [--held-out] [--workers 2] [--json] [--plot fit.png]

Each demonstration comes from benchmarks/offgrid.py (its own generator: other
radii, turns, travel, tilts, start phases, radius growth, wobble, ellipses,
speed laws and time warps than the database's), is recorded in a lab frame
and goes through ``ingest_recording`` with ``--axes=-z,-x,y --scale 0.333``,
as a user's file would. ``--held-out`` draws from seeds never used while the
strategies were developed (200000 and up) instead of 0 and up.

Reported per family reading and strategy: bases selected at lambda = 0.001
(median, 90th percentile, share under ten), the lasso's error, the k-basis
interface's error (median, 90th percentile, worst) and the time per
selection; the k = 2..6 sweep; the local search's gap to the exact best four;
whether the branch and bound keeps the exhaustive search's best four on every
case (with each leaf scorer);
and refinement: each person's held-out spirals before and after learning
from ten others of theirs (``refine_database``, with IK, as 'pipeline
refine' runs it). Every strategy row is the named rule over the paper's
(``SparseSelector.paper(**params)``); "select's defaults" is ``SparseSelector()``
on the default database, what ``pipeline select`` does. The baseline every
row is compared with is the paper's rules (``select --paper``: the tilt
family, ``--topk magnitude``, no warp) on the same demonstrations.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from offgrid import AXES, SCALE, demonstration, people  # noqa: E402

from dictionary import (  # noqa: E402
    SparseSelector,
    Spirals,
    certified_best,
    compiled,
    exact_best,
    greedy_support,
    swap_search,
)
from ingest import IngestOptions, ingest_recording  # noqa: E402
from pipeline import RefineSettings, build_database, refine_database, resolve_database  # noqa: E402

STRATEGIES = {  # name -> SparseSelector parameters over the paper's rules (SparseSelector.paper)
    "magnitude": {},
    "refit": {"topk": "refit"},
    "path": {"topk": "path"},
    "magnitude, max-bases 10": {"max_bases": 10},
    "best": {"topk": "best"},
    "magnitude, warp": {"warp": "dp"},
    "best, warp": {"topk": "best", "warp": "dp"},
}
# SparseSelector() on the default database: what 'pipeline select' does
DEFAULTS = "select's defaults"
FAMILIES = {"tilt": {}, "phase": {"rotation": "phase"}, "tilt+phase": {"rotation": "tilt+phase"}}
FAMILY_STRATEGIES = ("magnitude", "best", "best, warp")  # on the other readings
HELD_OUT_SEED = 200_000  # 100000-100039 were a first held-out set, seen before the last change

_STATE: dict = {}


def _database(reading: str):
    if reading in (
        "tilt",
        "tilt+phase",
    ):  # the paper's database and the default one, as the CLI builds them
        return resolve_database(None, paper=reading == "tilt")[0]
    return build_database(Spirals(**FAMILIES[reading]))


def _init(readings: list[str]) -> None:
    _STATE["dbs"] = {r: _database(r) for r in readings}


def _ingest(db, recording):
    options = IngestOptions(
        axes=AXES, scale=SCALE, n_samples=db.n_samples, duration_s=db.duration_s
    )
    return ingest_recording(recording, options, db.trajectories).trajectory.ravel()


def _one(job: tuple[int, str, tuple[str, ...]]) -> dict:
    """Every strategy on one demonstration against one family reading."""
    seed, reading, strategies = job
    db = _STATE["dbs"][reading]
    y = _ingest(db, demonstration(seed))
    out: dict = {"seed": seed, "family": reading, "strategies": {}}
    for name in strategies:
        start = time.perf_counter()
        selector = (
            SparseSelector() if name == DEFAULTS else SparseSelector.paper(**STRATEGIES[name])
        )
        s = selector.fit(db.matrix, y).selection_
        out["strategies"][name] = {
            "nnz": s.nnz,
            "lasso_error": s.relative_error,
            "topk_error": s.relative_error_topk,
            "ms": (time.perf_counter() - start) * 1e3,
            "lambda": s.lam,
        }
    out["tree_vs_exhaustive"] = _agreement(db.matrix, y)
    if reading == "tilt":

        def error(k: int, rule: str) -> float:
            return (
                SparseSelector.paper(k=k, topk=rule)
                .fit(db.matrix, y)
                .selection_.relative_error_topk
            )

        out["k_sweep"] = {
            k: {rule: error(k, rule) for rule in ("magnitude", "best")} for k in range(2, 7)
        }
        out["local_vs_exact"] = _gap(db.matrix, y)
    return out


def _agreement(d: np.ndarray, y: np.ndarray, k: int = 4) -> dict:
    """Whether the branch and bound (with each leaf scorer) keeps the exhaustive search's support,
    weights within 1e-9."""
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    full = exact_best(gram, c, energy, k)
    out = {}
    for scorer in ("compiled", "numpy"):
        with compiled.using(scorer):
            tree = certified_best(gram, c, energy, k)
        out[scorer] = bool(
            tree.exact
            and set(tree.support.tolist()) == set(full.support.tolist())
            and np.allclose(np.sort(tree.weights), np.sort(full.weights), rtol=0, atol=1e-9)
        )
    return out


def _gap(d: np.ndarray, y: np.ndarray) -> dict:
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    start = time.perf_counter()
    exact = exact_best(gram, c, energy, 4)
    exact_ms = (time.perf_counter() - start) * 1e3
    lasso = SparseSelector.paper().fit(d, y).selection_.selected
    start = time.perf_counter()
    local = swap_search(gram, c, energy, [greedy_support(gram, c, 4), list(lasso)])
    return {
        "exact": exact.relative_error,
        "local": local.relative_error,
        "exact_ms": exact_ms,
        "local_ms": (time.perf_counter() - start) * 1e3,
        "same": set(local.support.tolist()) == set(exact.support.tolist()),
    }


def _refinement(seed: int, n_people: int) -> list[dict]:
    """Per person: held-out spirals' four-basis error before and after refining on ten of theirs."""
    db, _ = resolve_database(None, paper=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        parent = Path(tmp) / "db.npz"
        db.save(parent)
        for p, recordings in enumerate(people(n_people, 15, seed)):
            ys = [_ingest(db, r) for r in recordings]
            train = [
                (r.source, _demo(db, y)) for r, y in zip(recordings[:10], ys[:10], strict=True)
            ]
            refined, _ = refine_database(db, parent, train, RefineSettings(passes=5))
            row = {"person": p}
            for name, d in (("before", db.matrix), ("after", refined.matrix)):
                for rule in ("magnitude", "best"):
                    errors = [
                        SparseSelector.paper(topk=rule).fit(d, y).selection_.relative_error_topk
                        for y in ys[10:]
                    ]
                    row[f"{rule}_{name}"] = float(np.median(errors))
            rows.append(row)
    return rows


def _demo(db, y: np.ndarray):
    from ingest import Demonstration

    return Demonstration(time_s=db.time_s, trajectory=y.reshape(-1, 3))


def _stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def summarise(results: list[dict]) -> dict:
    table = {}
    for reading in dict.fromkeys(r["family"] for r in results):
        rows = [r for r in results if r["family"] == reading]
        for name in rows[0]["strategies"]:
            cells = [r["strategies"][name] for r in rows]
            table[f"{reading} / {name}"] = {
                "nnz": _stats([c["nnz"] for c in cells]),
                "under_ten": float(np.mean([c["nnz"] < 10 for c in cells])),
                "lasso_error": _stats([c["lasso_error"] for c in cells]),
                "topk_error": _stats([c["topk_error"] for c in cells]),
                "ms": _stats([c["ms"] for c in cells]),
            }
    tilt = [r for r in results if r["family"] == "tilt"]
    sweep = {
        k: {
            rule: float(np.median([r["k_sweep"][k][rule] for r in tilt]))
            for rule in ("magnitude", "best")
        }
        for k in range(2, 7)
    }
    gaps = [r["local_vs_exact"] for r in tilt]
    return {
        "demonstrations": len(tilt),
        "tree_vs_exhaustive": {
            "cases": len(results),
            **{
                scorer: sum(r["tree_vs_exhaustive"][scorer] for r in results)
                for scorer in ("compiled", "numpy")
            },
        },
        "table": table,
        "k_sweep": sweep,
        "local_vs_exact": {
            "same_support": float(np.mean([g["same"] for g in gaps])),
            "gap_median": float(np.median([g["local"] - g["exact"] for g in gaps])),
            "gap_max": float(max(g["local"] - g["exact"] for g in gaps)),
            "exact_ms": float(np.median([g["exact_ms"] for g in gaps])),
            "local_ms": float(np.median([g["local_ms"] for g in gaps])),
        },
    }


def plot(summary: dict, results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["table"])
    data = []
    for name in names:
        family, strategy = name.split(" / ")
        data.append(
            [
                r["strategies"][strategy]["topk_error"] * 100
                for r in results
                if r["family"] == family
            ]
        )
    fig, (left, right) = plt.subplots(
        1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [2.2, 1]}
    )
    left.boxplot(data, orientation="horizontal", tick_labels=names, showfliers=True)
    left.axvline(10, color="tab:green", ls="--", lw=1, label="10 %")
    left.invert_yaxis()
    left.set_xlabel("four-basis interface error, % of the demonstration")
    left.set_title(f"{summary['demonstrations']} off-grid spirals")
    left.legend()
    ks = sorted(summary["k_sweep"], key=int)
    for rule in ("magnitude", "best"):
        right.plot(
            [int(k) for k in ks], [summary["k_sweep"][k][rule] * 100 for k in ks], "o-", label=rule
        )
    right.set_xlabel("k (bases kept)")
    right.set_ylabel("median error, %")
    right.set_title("k sweep (tilt family)")
    right.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def run(
    n: int, held_out: bool, workers: int, refine_people: int, first_seed: int | None = None
) -> tuple[dict, list[dict]]:
    first = first_seed if first_seed is not None else HELD_OUT_SEED if held_out else 0
    jobs = [(s, "tilt", tuple(STRATEGIES)) for s in range(first, first + n)]
    jobs += [
        (s, r, FAMILY_STRATEGIES + ((DEFAULTS,) if r == "tilt+phase" else ()))
        for r in FAMILIES
        if r != "tilt"
        for s in range(first, first + n)
    ]
    with ProcessPoolExecutor(workers, initializer=_init, initargs=(list(FAMILIES),)) as pool:
        results = list(pool.map(_one, jobs))
    summary = summarise(results)
    summary["seeds"] = [first, first + n - 1]
    if refine_people:
        summary["refinement"] = _refinement(first + 7, refine_people)
    return summary, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="demonstrations per family reading")
    parser.add_argument("--held-out", action="store_true", help="seeds never used in development")
    parser.add_argument(
        "--first-seed", type=int, default=None, help="the first seed (overrides --held-out)"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--refine-people", type=int, default=3, help="persons for the refinement rows (0: none)"
    )
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--plot", type=Path, default=None)
    args = parser.parse_args()
    summary, results = run(args.n, args.held_out, args.workers, args.refine_people, args.first_seed)
    if args.plot:
        plot(summary, results, args.plot)
    if args.json:
        print(json.dumps(summary, indent=1))
        return
    base = summary["table"]["tilt / magnitude"]["topk_error"]["median"]
    print(
        f"{summary['demonstrations']} off-grid spirals, seeds "
        f"{summary['seeds'][0]}..{summary['seeds'][1]}; baseline: the paper's rules (tilt / "
        f"magnitude: 'select --paper'), median four-basis error {base:.1%}"
    )
    print(
        f"{'family / strategy':36} {'bases med/p90':>13} {'<10':>5} {'lasso':>7} "
        f"{'4-basis med':>11} {'p90':>6} {'worst':>6} {'vs base':>8} {'ms':>7}"
    )
    for name, row in summary["table"].items():
        print(
            f"{name:36} {row['nnz']['median']:6.1f}/{row['nnz']['p90']:<6.1f} "
            f"{row['under_ten']:5.0%} {row['lasso_error']['median']:7.1%} "
            f"{row['topk_error']['median']:11.1%} {row['topk_error']['p90']:6.1%} "
            f"{row['topk_error']['max']:6.1%} {row['topk_error']['median'] / base:7.2f}x "
            f"{row['ms']['median']:7.1f}"
        )
    print(
        "k sweep (tilt), median error: "
        + ", ".join(
            f"k={k}: {v['magnitude']:.1%} -> {v['best']:.1%}" for k, v in summary["k_sweep"].items()
        )
    )
    t = summary["tree_vs_exhaustive"]
    print(
        f"branch and bound against the exhaustive search (best four, every reading): the same "
        f"support and weights {t['compiled']}/{t['cases']} (compiled leaf scorer), "
        f"{t['numpy']}/{t['cases']} (numpy's)"
    )
    g = summary["local_vs_exact"]
    print(
        f"local search vs exact best four: same support {g['same_support']:.0%}, gap median "
        f"{g['gap_median']:.2%} max {g['gap_max']:.2%}; {g['local_ms']:.1f} ms against "
        f"{g['exact_ms']:.0f} ms"
    )
    for row in summary.get("refinement", []):
        print(
            f"refinement, person {row['person']}: held-out four-basis error magnitude "
            f"{row['magnitude_before']:.1%} -> {row['magnitude_after']:.1%}, best "
            f"{row['best_before']:.1%} -> {row['best_after']:.1%}"
        )


if __name__ == "__main__":
    main()
