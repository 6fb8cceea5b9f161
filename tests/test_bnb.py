"""Branch and bound over supports: the exhaustive search's optimum, proven, on problems it did not
shape."""

from functools import lru_cache
from itertools import combinations

import numpy as np
import pytest

from dictionary import SparseSelector, best_subset, certified_best, exact_best, swap_search
from dictionary._bnb import admissible

SCORERS = ["numpy", "compiled"]


@pytest.fixture(params=SCORERS)
def scorer(request, monkeypatch):
    """Each proof is checked with both leaf scorers: numpy's and the compiled one."""
    monkeypatch.setenv("SPIRALKIT_KERNELS", request.param)
    return request.param


def _problem(seed: int, n_rows: int = 60, n_bases: int = 16, twins: int = 3):
    """Random bases with a few near-twins (the database's rotated spirals are alike in the same
    way)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_rows, n_bases))
    for t in range(twins):
        d[:, n_bases - 1 - t] = d[:, t] + rng.uniform(0.02, 0.3) * rng.normal(size=n_rows)
    y = d[:, :5] @ rng.normal(size=5) + 0.3 * rng.normal(size=n_rows)
    return d.T @ d, d.T @ y, float(y @ y)


def _brute_force(gram, c, energy, k):
    """Every k-subset the admissibility rule allows, scored by least squares."""
    scale = np.sqrt(np.diag(gram))
    gn, cn = gram / np.outer(scale, scale), c / scale
    best, support = -np.inf, None
    for s in combinations(range(len(c)), k):
        s = list(s)
        if admissible(gn, s):
            value = cn[s] @ np.linalg.solve(gn[np.ix_(s, s)], cn[s])
            if value > best:
                best, support = value, s
    return set(support), float(np.sqrt(max(energy - best, 0.0) / energy))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [3, 4])
def test_the_same_support_and_weights_as_the_exhaustive_search(seed, k, scorer):
    gram, c, energy = _problem(seed)
    tree, full = certified_best(gram, c, energy, k), exact_best(gram, c, energy, k)
    assert tree.exact
    assert set(tree.support.tolist()) == set(full.support.tolist())
    np.testing.assert_allclose(np.sort(tree.weights), np.sort(full.weights), atol=1e-9, rtol=0)
    assert tree.relative_error == pytest.approx(full.relative_error, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("k", [5, 6])
def test_beyond_the_exhaustive_search_it_is_the_optimum_of_every_subset(seed, k, scorer):
    gram, c, energy = _problem(seed + 10, n_bases=13)
    tree = certified_best(gram, c, energy, k)
    support, error = _brute_force(gram, c, energy, k)
    assert tree.exact
    assert set(tree.support.tolist()) == support
    assert tree.relative_error == pytest.approx(error, abs=1e-12)


def test_a_spent_budget_gives_up_the_certificate_not_the_answer():
    gram, c, energy = _problem(2, n_bases=24)
    bounded = certified_best(gram, c, energy, 5, max_pairs=10)
    assert not bounded.exact and len(bounded.support) == 5
    full = certified_best(gram, c, energy, 5)
    assert full.exact and full.relative_error <= bounded.relative_error + 1e-12
    scale = np.sqrt(np.diag(gram))
    assert admissible(gram / np.outer(scale, scale), bounded.support)


def test_the_winner_is_never_a_cancelling_pair(scorer):
    """A support the rule refuses (two columns 0.1 degrees apart) never wins, however much it
    explains."""
    rng = np.random.default_rng(4)
    d = rng.normal(size=(40, 12))
    d[:, 7] = d[:, 2] + 2e-3 * rng.normal(size=40)
    y = 300 * (d[:, 2] - d[:, 7]) + d[:, 5] + d[:, 9]
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    for k in (3, 4):
        fit = certified_best(gram, c, energy, k)
        assert fit.exact and not {2, 7} <= set(fit.support.tolist())
        assert set(fit.support.tolist()) == set(exact_best(gram, c, energy, k).support.tolist())


def test_on_the_database_the_tree_proves_what_the_exhaustive_search_finds(database, scorer):
    """A demonstration drawn off the database's grid (another radius law and phase) against 96
    spirals."""
    t = np.linspace(0, 1, database.n_samples)
    turns = 2.6 * np.pi * 2 * t
    radius = 0.03 * (1 - 0.6 * t) ** 1.4
    y = np.stack(
        [radius * np.cos(turns + 0.7), 0.012 * np.sin(3 * t), radius * np.sin(turns + 0.7)], 1
    )
    y = (y + database.matrix[:, 0].reshape(-1, 3).mean(0)).ravel()
    d = database.matrix
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    tree, full = certified_best(gram, c, energy, 4), exact_best(gram, c, energy, 4)
    assert tree.exact and set(tree.support.tolist()) == set(full.support.tolist())
    local = swap_search(gram, c, energy, [list(tree.support)])
    assert local.relative_error == pytest.approx(tree.relative_error, abs=1e-12)
    selection = SparseSelector.paper(topk="best").fit(d, y).selection_
    assert selection.exact and set(selection.selected.tolist()) == set(full.support.tolist())


def test_best_subset_keeps_its_limit_semantics():
    gram, c, energy = _problem(5)
    assert not best_subset(gram, c, energy, 4, exact_limit=0).exact
    assert best_subset(gram, c, energy, 4).exact


def test_with_no_admissible_subset_the_most_correlated_bases_are_kept_unproven():
    """Collinear columns (as scikit-learn's estimator checks draw): k distinct bases, exact False,
    no crash."""
    d = np.ones((10, 3))
    y = np.arange(10.0)
    fit = exact_best(d.T @ d, d.T @ y, float(y @ y), 2)
    assert fit.exact is False and sorted(fit.support.tolist()) == [0, 1]
    sel = SparseSelector(warp="none", k=2).fit(d, y).selection_
    assert len(set(sel.selected.tolist())) == 2 and sel.exact is False


@pytest.mark.parametrize("length", [2, 3, 16, 17, 40, 95])
def test_the_scored_blocks_hold_every_pair_of_a_tail(length):
    from dictionary._bnb import _blocks

    seen = set()
    for rows, cols in _blocks(length):
        seen |= {
            frozenset((i, j))
            for i in range(rows.start, rows.stop)
            for j in range(cols.start, cols.stop)
        }
    assert seen == {frozenset((i, j)) for i in range(length) for j in range(length)}
    assert (
        sum((r.stop - r.start) * (c.stop - c.start) for r, c in _blocks(length))
        <= 0.8 * length**2 + 256
    )


def _every_prefix(n: int, depth: int, room: int) -> np.ndarray:
    """Every ascending run of ``depth`` indices with ``room`` bases after its last."""
    runs = [s for s in combinations(range(n), depth) if not s or s[-1] <= n - 1 - room]
    return np.array(runs, dtype=np.int64).reshape(len(runs), depth)


@pytest.mark.parametrize("k", [3, 4, 5])
def test_the_compiled_scorer_returns_the_leaves_above_the_cut_with_numpys_best_pair(k):
    """The compiled scorer walks each parent's leaves and tests pairs without a division; per leaf
    that can beat the cut the value agrees with numpy's to rounding and the pair is the same,
    near-twins and degenerate pairs included, and no other leaf comes back."""
    from dictionary._bnb import DEGENERATE, _load_leaf_kernel, _Search

    gram, c, energy = _problem(k, n_bases=22, twins=5)
    search = _Search(gram, c, energy, k, 10**9)
    leaves = _every_prefix(search.n, k - 2, 2)
    numpy_values, numpy_at = search._score_numpy_leaves(leaves)
    ordered = np.sort(numpy_values)
    at_cut = int(0.6 * len(ordered))
    cut = float(ordered[at_cut - 1] + ordered[at_cut]) / 2  # between two leaves
    found, values, at = _load_leaf_kernel()(
        search.gp,
        search.cp,
        _every_prefix(search.n, k - 3, 3),
        cut,
        1e-9 * energy,
        DEGENERATE ** (k - 2),
    )
    assert len(leaves) >= 20 and 0 < len(found) < len(leaves)
    expected = {tuple(t): row for row, t in enumerate(leaves.tolist()) if numpy_values[row] > cut}
    assert {tuple(t) for t in found.tolist()} == set(expected)
    rows = [expected[tuple(t)] for t in found.tolist()]
    np.testing.assert_allclose(values, numpy_values[rows], rtol=0, atol=1e-12 * energy)
    lengths = search.n - 1 - found[:, -1]
    # numpy's winner may be the same pair read the other way round, (j, i)
    assert [frozenset(divmod(int(a), int(n))) for a, n in zip(at, lengths, strict=True)] == [
        frozenset(divmod(int(numpy_at[row]), int(n))) for row, n in zip(rows, lengths, strict=True)
    ]


def test_the_leaf_list_grows_past_its_first_room():
    """With no incumbent every leaf comes back: more than the room the kernel starts with."""
    from dictionary import _bnb

    gram, c, energy = _problem(7, n_bases=18)
    search = _bnb._Search(gram, c, energy, 4, 10**9, _bnb._load_leaf_kernel())
    parents = search.prefixes(1)
    args = (search.gp, search.cp, parents, -np.inf, 1e-9 * energy, _bnb.DEGENERATE**2)
    small, roomy = search.kernel(*args, 2), search.kernel(*args, 4096)
    assert len(small[0]) == len(_every_prefix(search.n, 2, 2)) > 2
    for a, b in zip(small, roomy, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(small[1]).all()


def test_split_over_threads_the_leaves_are_those_of_one_thread(monkeypatch):
    """Each thread takes every T-th parent; merged, the leaves come back in the tree's order, the
    values and places the same to the bit."""
    from dictionary import _bnb, compiled

    gram, c, energy = _problem(8, n_bases=26, twins=6)
    search = _bnb._Search(gram, c, energy, 5, 10**9, _bnb._load_leaf_kernel())
    parents = search.prefixes(2)  # no incumbent: every leaf comes back
    pairs = int(search._below(parents).sum())
    monkeypatch.setattr(_bnb, "PAIRS_A_THREAD", 1)
    with compiled.limited_threads(1):
        one = search._score_compiled(parents, pairs)
    with compiled.limited_threads(3):
        three = search._score_compiled(parents, pairs)
    assert len(one[0]) == len(_every_prefix(search.n, 3, 2))
    for a, b in zip(one, three, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_thread_limit_is_checked_and_restored():
    from dictionary import compiled

    with pytest.raises(ValueError, match="at least 1"):
        compiled.set_thread_limit(0)
    with compiled.limited_threads(1):
        assert compiled.threads() == 1
        with compiled.limited_threads(2):
            assert compiled.threads() == 2
        assert compiled.threads() == 1
    assert compiled.threads() >= 1


@lru_cache
def _exhaustive_six(seed: int):
    return exact_best(*_problem(seed + 20, n_bases=32, twins=8), 6)


@pytest.mark.parametrize("seed", range(2))
def test_six_of_thirty_two_is_the_exhaustive_searchs_optimum(seed, scorer):
    """k = 6, where the compiled scorer's budget lets the tree finish on the database too: the
    exhaustive search's support among near-twins."""
    gram, c, energy = _problem(seed + 20, n_bases=32, twins=8)
    tree, full = certified_best(gram, c, energy, 6), _exhaustive_six(seed)
    assert tree.exact
    assert set(tree.support.tolist()) == set(full.support.tolist())
    np.testing.assert_allclose(np.sort(tree.weights), np.sort(full.weights), atol=1e-9, rtol=0)


def test_six_of_the_databases_ninety_six_are_certified_with_the_compiled_scorer(
    database, monkeypatch
):
    """The paper's database, an off-grid demonstration: k = 6 is proven (9e8 pairs), and explains
    at least what the swap search's local optimum does."""
    monkeypatch.setenv("SPIRALKIT_KERNELS", "compiled")
    t = np.linspace(0, 1, database.n_samples)
    turns = 2.3 * np.pi * 2 * t
    radius = 0.035 * (1 - 0.5 * t) ** 1.2
    y = np.stack([radius * np.sin(turns + 1.1), 0.01 * t, radius * np.cos(turns + 1.1)], 1)
    y = (y + database.matrix[:, 3].reshape(-1, 3).mean(0)).ravel()
    d = database.matrix
    gram, c, energy = d.T @ d, d.T @ y, float(y @ y)
    tree = certified_best(gram, c, energy, 6)
    local = swap_search(gram, c, energy, [list(range(6))])
    assert tree.exact and len(set(tree.support.tolist())) == 6
    assert tree.relative_error <= local.relative_error + 1e-12
    assert tree.candidates > 5e8


def _fresh_ledger(monkeypatch):
    from dictionary import compiled

    monkeypatch.setattr(compiled, "_LEDGER", compiled._Ledger())
    return compiled


def test_the_compiled_scorer_is_loaded_once_numpy_has_spent_its_cost(monkeypatch):
    from dictionary import _bnb

    monkeypatch.setenv("SPIRALKIT_KERNELS", "auto")
    compiled = _fresh_ledger(monkeypatch)
    one_selection = 3_300_000  # k = 4 of 96: about 60 ms in numpy
    assert _bnb._leaf_engine(one_selection) is None
    compiled._LEDGER.numpy_s = compiled.COLD_START_S
    assert _bnb._leaf_engine(one_selection) is not None
    compiled = _fresh_ledger(monkeypatch)
    assert _bnb._leaf_engine(60_000_000) is not None  # k = 5: worth it at once
    assert _bnb._leaf_engine(1) is not None  # and kept


def test_a_plan_of_long_work_commits_to_compiled_code_at_once(monkeypatch):
    from dictionary import _bnb

    monkeypatch.setenv("SPIRALKIT_KERNELS", "auto")
    compiled = _fresh_ledger(monkeypatch)
    assert not compiled.plan(0.1) and _bnb._leaf_engine(1) is None
    assert compiled.plan(compiled.COLD_START_S) and _bnb._leaf_engine(1) is not None
    monkeypatch.setenv("SPIRALKIT_KERNELS", "numpy")
    assert not compiled.plan(100.0) and _bnb._leaf_engine(10**9) is None


def test_without_numba_the_tree_scores_in_numpy(monkeypatch):
    import sys

    from dictionary import _bnb

    monkeypatch.setenv("SPIRALKIT_KERNELS", "compiled")
    _fresh_ledger(monkeypatch)
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "dictionary._leaf_kernel", raising=False)
    assert _bnb._leaf_engine(10**9) is None
    gram, c, energy = _problem(3)
    fit = certified_best(gram, c, energy, 4)
    assert fit.exact
    assert set(fit.support.tolist()) == set(exact_best(gram, c, energy, 4).support.tolist())


def test_a_level_the_incumbent_cuts_whole_ends_the_tree_with_no_leaves():
    from dictionary._bnb import _Search

    gram, c, energy = _problem(1)
    search = _Search(gram, c, energy, 5, 10**9)
    search.best_value = 2 * energy  # nothing can beat it: every node is cut at the first level
    leaves = search.prefixes()
    assert leaves is not None and leaves.shape == (0, 3)
    assert search.run()
