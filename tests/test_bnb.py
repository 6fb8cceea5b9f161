"""Branch and bound over supports: the exhaustive search's optimum, proven, on problems it did not
shape."""

from itertools import combinations

import numpy as np
import pytest

from dictionary import SparseSelector, best_subset, certified_best, exact_best, swap_search
from dictionary._bnb import _pairs, admissible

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


def _leaves(gram, c, energy, k):
    from dictionary._bnb import _Search

    search = _Search(gram, c, energy, k, 10**9)
    nodes = search.prefixes()
    return search, nodes[search.n - 1 - nodes[:, -1] >= 2]


@pytest.mark.parametrize("k", [3, 4, 5])
def test_both_scorers_give_every_leaf_the_same_best_pair(k, monkeypatch):
    """The compiled scorer reads each pair once, numpy's scores both triangles; per leaf the value
    agrees to rounding and the pair is the same, near-twins and degenerate pairs included."""
    gram, c, energy = _problem(k, n_bases=22, twins=5)
    search, nodes = _leaves(gram, c, energy, k)
    scored = {}
    for name in SCORERS:
        monkeypatch.setenv("SPIRALKIT_KERNELS", name)
        scored[name] = search._score(nodes, int(_pairs(search.n, nodes[:, -1]).sum()))
    (numpy_values, numpy_at), (compiled_values, compiled_at) = scored["numpy"], scored["compiled"]
    assert len(nodes) >= 20  # k = 3: every single basis but the last two
    np.testing.assert_allclose(compiled_values, numpy_values, rtol=0, atol=1e-12 * energy)
    lengths = search.n - 1 - nodes[:, -1]
    # numpy's winner may be the same pair read the other way round, (j, i)
    pairs = {
        name: [
            frozenset(divmod(int(at), int(length)))
            for at, length in zip(where, lengths, strict=True)
        ]
        for name, where in (("numpy", numpy_at), ("compiled", compiled_at))
    }
    assert pairs["numpy"] == pairs["compiled"]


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
