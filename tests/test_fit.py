"""k-basis interfaces that fit people's spirals: exact best subsets, the lasso path, a bound on the
support, a time warp, honest warnings, and the family's readings."""

from __future__ import annotations

import json
from itertools import combinations

import numpy as np
import pytest

from dictionary import (
    DatabaseError,
    SparseSelector,
    Spirals,
    best_subset,
    dp_warp,
    exact_best,
    generate_family,
    swap_search,
)
from tests.conftest import SAMPLE_OPTIONS, SAMPLES, write_csv
from tests.test_cli import run


def _admissible(d: np.ndarray, subset) -> bool:
    """As the search requires: every basis keeps 10 % of its norm outside the span of the others."""
    unit = d[:, list(subset)] / np.linalg.norm(d[:, list(subset)], axis=0)
    return bool(np.all(np.diag(np.linalg.cholesky(unit.T @ unit)) ** 2 > 0.01))


def _brute_force(d: np.ndarray, y: np.ndarray, k: int) -> tuple[set, float]:
    best = min(
        (np.linalg.norm(y - d[:, list(s)] @ np.linalg.lstsq(d[:, list(s)], y, rcond=None)[0]), s)
        for s in combinations(range(d.shape[1]), k)
        if _admissible(d, s)
    )
    return set(best[1]), best[0] / np.linalg.norm(y)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_topk_best_matches_brute_force_on_small_databases(seed, k):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(40, 11))
    # two nearly equal bases, as neighbouring spirals are
    d[:, 3] = d[:, 2] + 1e-3 * rng.normal(size=40)
    y = d[:, [1, 5, 7]] @ rng.normal(size=3) + 0.3 * rng.normal(size=40)
    support, error = _brute_force(d, y, k)
    sel = SparseSelector.paper(k=k, topk="best", lam=1e-3).fit(d, y).selection_
    assert set(sel.selected.tolist()) == support and sel.exact
    assert sel.relative_error_topk == pytest.approx(error, rel=1e-9)
    assert sel.relative_error_topk == pytest.approx(
        np.linalg.norm(y - sel.reconstruction_topk) / np.linalg.norm(y)
    )


def test_best_on_spirals_matches_brute_force_and_beats_every_other_rule():
    trajectories, _ = generate_family(Spirals(sizes_m=(0.015, 0.03), lengths_m=(0.01, 0.03)), 60)
    d = trajectories.reshape(len(trajectories), -1).T  # 32 spirals
    rng = np.random.default_rng(7)
    y = d @ np.where(rng.random(32) < 0.3, rng.normal(size=32), 0.0) + 1e-3 * rng.normal(
        size=len(d)
    )
    support, error = _brute_force(d, y, 3)
    best = SparseSelector.paper(k=3, topk="best").fit(d, y).selection_
    assert set(best.selected.tolist()) == support and best.relative_error_topk == pytest.approx(
        error, rel=1e-9
    )
    for rule in ("magnitude", "refit", "path"):
        assert (
            SparseSelector.paper(k=3, topk=rule).fit(d, y).selection_.relative_error_topk
            >= error - 1e-12
        )


def test_best_never_steers_by_cancelling_nearly_parallel_bases():
    """Two nearly equal columns would fit the residual with weights of +-1000; the search refuses
    the pair."""
    rng = np.random.default_rng(1)
    d = rng.normal(size=(50, 8))
    d[:, 1] = d[:, 0] + 1e-3 * rng.normal(size=50)
    y = 1000 * (d[:, 0] - d[:, 1]) + d[:, 4]
    sel = SparseSelector.paper(k=2, topk="best").fit(d, y).selection_
    assert not {0, 1} <= set(sel.selected.tolist()) and np.abs(sel.weights).max() < 100


def test_local_search_is_a_swap_optimum_and_used_beyond_the_exact_limit():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(30, 14))
    y = rng.normal(size=30)
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    local = best_subset(gram, c, energy, 4, exact_limit=0)
    assert not local.exact and len(local.support) == 4
    exact = exact_best(gram, c, energy, 4)
    assert exact.relative_error <= local.relative_error + 1e-12
    # No single swap improves the local optimum.
    for out in local.support:
        for into in set(range(14)) - set(local.support.tolist()):
            trial = [i for i in local.support if i != out] + [into]
            if not _admissible(d, trial):
                continue
            w = np.linalg.lstsq(d[:, trial], y, rcond=None)[0]
            assert (
                np.linalg.norm(y - d[:, trial] @ w) / np.linalg.norm(y)
                >= local.relative_error - 1e-9
            )
    assert swap_search(gram, c, energy, [list(exact.support)]).relative_error == pytest.approx(
        exact.relative_error
    )


def test_max_bases_holds_its_bound_across_a_lambda_path(database):
    rng = np.random.default_rng(11)
    d = database.matrix
    for trial in range(4):
        y = d @ np.where(
            rng.random(d.shape[1]) < 0.4, rng.normal(size=d.shape[1]), 0
        ) + 1e-3 * rng.normal(size=len(d))
        for lam in (1e-5, 1e-4, 1e-3, 1e-2):
            for bound in (2, 5, 10):
                sel = SparseSelector.paper(lam=lam, max_bases=bound).fit(d, y).selection_
                assert sel.nnz < bound, (trial, lam, bound)
                assert sel.lam >= lam and sel.kkt_violation < 1e-6
                assert sel.lambda_requested == (lam if sel.lam != lam else None)
    plain = SparseSelector.paper(lam=1e-2).fit(d, y).selection_
    loose = SparseSelector.paper(lam=1e-2, max_bases=plain.nnz + 1).fit(d, y).selection_
    assert loose.lam == 1e-2 and loose.nnz == plain.nnz  # already under the bound: lambda untouched


def test_path_keeps_the_first_bases_to_enter(paper_database):
    d = paper_database.matrix
    rng = np.random.default_rng(5)
    y = d[:, [10, 40, 70]] @ np.array([1.0, 0.6, 0.3]) + 1e-4 * rng.normal(size=len(d))
    sel = SparseSelector.paper(k=1, topk="path").fit(d, y).selection_
    c = d.T @ y
    # at lambda_max the most correlated basis enters first
    assert sel.selected[0] == int(np.argmax(np.abs(c)))
    three = SparseSelector.paper(k=3, topk="path").fit(d, y).selection_
    # The same support as a fine path walked from lambda_max down to its first point with three
    # bases.
    top = 2 * np.abs(c).max()
    path = SparseSelector.paper().lambda_path(d, y, np.geomspace(top, top * 1e-6, 600))
    first = next(s for s in path if s.nnz >= 3)
    assert set(three.selected.tolist()) == set(np.argsort(-np.abs(first.x_star))[:3].tolist())
    weights = np.linalg.lstsq(d[:, three.selected], y, rcond=None)[0]
    assert three.weights == pytest.approx(weights)  # refit on that support


def test_the_warp_recovers_a_known_warp(paper_database):
    """A stored spiral drawn with another timing: the estimated warp is the one applied, within a
    sample or two, and the warped demonstration fits with fewer bases and less error."""
    from dictionary._warp import resample

    database = paper_database
    basis = database.trajectories[56]
    n = len(basis)
    knots = np.linspace(0, n - 1, 9)
    # slopes within [1/2, 2]
    true_knots = np.array([0, 30, 55, 72, 95, 120, 150, 178, n - 1], dtype=float)
    truth = np.interp(np.arange(n), knots, true_knots)
    # The person was at basis(i) at their own sample truth(i): the demonstration is basis at
    # truth's inverse.
    demo = resample(basis, np.interp(np.arange(n), truth, np.arange(n)))
    estimated = dp_warp(basis, demo)
    assert np.abs(estimated - truth).max() < 2.5
    plain = SparseSelector.paper(topk="best").fit(database.matrix, demo.ravel()).selection_
    warped = (
        SparseSelector.paper(topk="best", warp="dp").fit(database.matrix, demo.ravel()).selection_
    )
    assert warped.warp is not None and np.all(np.diff(warped.warp) > 0)
    assert warped.relative_error_topk < 0.02 < plain.relative_error_topk
    assert warped.nnz < plain.nnz
    assert 56 in warped.selected.tolist()


def test_the_warp_never_makes_a_fit_worse(database):
    d = database.matrix
    y = d[:, [3, 50]] @ np.array([1.0, 0.5])
    plain = SparseSelector.paper(topk="best").fit(d, y).selection_
    warped = SparseSelector.paper(topk="best", warp="dp").fit(d, y).selection_
    assert warped.relative_error_topk <= plain.relative_error_topk + 1e-9


def _zigzag_csv(tmp_path):
    """A hand moving back and forth in a straight line: no spiral at all."""
    t = np.arange(0, 5, 0.01)
    moving = (t > 1.5) & (t < 3.5)
    x = np.where(moving, 80 * np.sign(np.sin(2 * np.pi * 3 * (t - 1.5))), 0.0)
    x = np.convolve(x, np.ones(7) / 7, mode="same")
    rows = "\n".join(
        f"{i},{ti:.3f},{1000 + xi:.2f},1200.00,1500.00"
        for i, (ti, xi) in enumerate(zip(t, x, strict=True))
    )
    return write_csv(tmp_path / "zigzag.csv", "frame,time (s),H X,H Y,H Z\n" + rows + "\n")


def test_a_mismatched_demonstration_is_warned_about(tmp_path, database_path):
    demo = tmp_path / "zz.mcap"
    done = run(
        "ingest",
        _zigzag_csv(tmp_path),
        "--out",
        demo,
        "--axes=-z,-x,y",
        "--scale",
        "0.333",
        "--database",
        database_path,
        "--align",
        "none",
    )
    assert done.returncode == 0, done.stderr
    done = run("select", demo, "--out", tmp_path / "s.json", "--database", database_path, "--json")
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    assert payload["relative_error_topk"] > 0.25 and payload["warnings"]
    # the defaults: what else
    assert "`max_bases` 10" in payload["warnings"][0] and "--max-bases 10" in done.stderr
    assert json.loads((tmp_path / "s.json").read_text())["warnings"] == payload["warnings"]
    paper = run(
        "select",
        demo,
        "--out",
        tmp_path / "p.json",
        "--database",
        database_path,
        "--json",
        "--paper",
    )
    # the paper's rule: the defaults
    assert "without `paper`" in json.loads(paper.stdout)["warnings"][0]
    assert "without --paper (--topk best" in paper.stderr  # the terminal names the flags
    good = run(
        "select",
        tmp_path / "zz.mcap",
        "--out",
        tmp_path / "t.json",
        "--database",
        database_path,
        "--json",
        "-k",
        "1",
    )
    assert json.loads(good.stdout)["warnings"]  # one basis fits a zigzag no better


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_select_best_bounded_and_warped_end_to_end_and_playback_timing(tmp_path, database_path):
    sample = tmp_path / "a.csv"
    sample.write_bytes((SAMPLES / "spiral_b.csv").read_bytes())
    demo = tmp_path / "a.mcap"
    assert (
        run(
            "ingest",
            sample,
            "--out",
            demo,
            "--axes",
            SAMPLE_OPTIONS["axes"],
            "--scale",
            SAMPLE_OPTIONS["scale"],
            "--database",
            database_path,
        ).returncode
        == 0
    )
    done = run(
        "select",
        demo,
        "--out",
        tmp_path / "s.json",
        "--database",
        database_path,
        "--topk",
        "best",
        "--max-bases",
        "4",
        "--warp",
        "dp",
        "--json",
    )
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    assert payload["nnz"] < 4 and payload["exact"] is True and payload["topk"] == "best"
    assert payload["lambda"] > 0.001 and payload["lambda_requested"] == 0.001
    record = json.loads((tmp_path / "s.json").read_text())
    times = np.array(record["warp"]["demonstration_time_s"])
    assert (
        len(times) == len(record["time_s"])
        and np.all(np.diff(times) > 0)
        and record["keeps_rest"] is False
    )
    assert times[-1] == pytest.approx(record["time_s"][-1])
    for timing in ("database", "demonstrated"):
        played = run(
            "play",
            tmp_path / "s.json",
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            tmp_path / "p.mcap",
            "--database",
            database_path,
            "--timing",
            timing,
            "--json",
        )
        assert played.returncode == 0, played.stderr
        report = json.loads(played.stdout)
        assert (
            report["settings"]["timing"] == timing
            and report["max_joint_limit_violation_rad"] == 0.0
        )
    played = run(
        "play",
        tmp_path / "s.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "p.mcap",
        "--database",
        database_path,
        "--json",
    )
    # auto: the selection has a warp
    assert json.loads(played.stdout)["settings"]["timing"] == "demonstrated"
    plain = run(
        "select",
        demo,
        "--out",
        tmp_path / "plain.json",
        "--database",
        database_path,
        "--warp",
        "none",
    )
    assert plain.returncode == 0
    refused = run(
        "play",
        tmp_path / "plain.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "q.mcap",
        "--database",
        database_path,
        "--timing",
        "demonstrated",
    )
    assert (
        refused.returncode == 2
        and "--warp dp" in refused.stderr
        and len(refused.stderr.strip().splitlines()) == 1
    )


def test_a_refit_interface_is_the_k_bases_alone(database_path, database, tmp_path):
    from dictionary import SelectionFile
    from pipeline import scene_from_selection

    rng = np.random.default_rng(2)
    y = database.trajectories[[5, 60, 80]].transpose(1, 2, 0) @ np.array([1.0, 0.4, 0.2])
    y += rng.normal(0, 1e-4, y.shape)
    for topk, keeps in (("magnitude", True), ("best", False), ("refit", False)):
        sel = SparseSelector.paper(k=2, topk=topk).fit(database.matrix, y.ravel()).selection_
        record = {
            "schema_version": 1,
            "database": str(database_path),
            "x_star": sel.x_star.tolist(),
            "selected": sel.selected.tolist(),
            "weights": sel.weights.tolist(),
            "demonstration": y.tolist(),
            "topk": topk,
            "keeps_rest": sel.keeps_rest,
        }
        scene = scene_from_selection(
            SelectionFile.from_record(record, tmp_path / "s.json"), database_path
        )
        assert sel.keeps_rest == keeps
        assert np.any(scene.rest != 0) == keeps
        at_rest = scene.rest + np.tensordot(scene.weights, scene.bases, axes=1)
        expected = sel.reconstruction if keeps else sel.reconstruction_topk
        assert at_rest.ravel() == pytest.approx(expected, abs=1e-12)


def test_family_readings_build_and_the_original_keeps_its_key():
    # the default reading: cache keys of existing databases stay
    assert "rotation" not in Spirals().to_dict()
    for rotation in ("phase", "tilt+phase"):
        family = Spirals(rotation=rotation)
        assert Spirals.from_dict(family.to_dict()) == family
        trajectories, _ = generate_family(family, 50)
        assert trajectories.shape == (96, 50, 3) and np.all(trajectories[:, 0] == 0)
    tilt, _ = generate_family(Spirals(), 50)
    both, _ = generate_family(Spirals(rotation="tilt+phase"), 50)
    # rotation 0 is the same spiral
    assert np.allclose(tilt[0], both[0]) and not np.allclose(tilt[1], both[1])
    with pytest.raises(DatabaseError, match="rotation must be one of"):
        Spirals(rotation="spin")


def test_the_warps_indexed_interpolation_is_np_interp_exactly():
    """The DP scores knot pairs by indexing; the values are resample's (np.interp) to the last
    bit."""
    from dictionary._warp import _at_samples, resample

    rng = np.random.default_rng(3)
    y = rng.normal(size=(200, 3))
    at = np.concatenate([rng.uniform(0, 199, 5000), np.arange(200.0), [199.0, 0.0]])
    np.testing.assert_array_equal(_at_samples(y, at.reshape(-1, 2)).reshape(-1, 3), resample(y, at))
