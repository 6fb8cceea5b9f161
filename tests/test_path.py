"""The lasso by its homotopy path: exact where it holds, and the sharper answer where Clarabel's
residue blurs the support."""

import numpy as np
import pytest

from dictionary import LassoProblem, SparseSelector, kkt_violation
from dictionary._path import STEPS_PER_BASIS, _walk, weights_at
from dictionary._select import SHARP
from ingest import IngestOptions, ingest_file
from pipeline import SAMPLE_OPTIONS, samples_dir


def _problem(seed: int, rows: int = 80, bases: int = 30):
    """Bases with near-twins, as the database's rotated spirals are."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(rows, bases))
    d[:, -4:] = d[:, :4] + 0.1 * rng.normal(size=(rows, 4))
    y = d[:, 3:9] @ rng.uniform(0.5, 2.0, size=6) + 0.2 * rng.normal(size=rows)
    return d, y


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("fraction", [0.2, 0.05, 0.005])
def test_the_walk_ends_on_clarabel_s_certified_answer(seed, fraction):
    d, y = _problem(seed)
    problem = LassoProblem(d)
    c = d.T @ y
    lam = fraction * 2 * np.abs(c).max()
    clarabel = problem.polish(problem.solve(y, lam)[0], c, lam)
    walked = problem.walk(c, lam)
    assert kkt_violation(problem.gram, c, walked, lam) < SHARP * lam
    assert np.flatnonzero(walked).tolist() == np.flatnonzero(clarabel).tolist()
    np.testing.assert_allclose(walked, clarabel, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_both_twins_walk_the_same_path(seed, monkeypatch):
    d, y = _problem(seed + 10, bases=40)
    gram, c = d.T @ d, d.T @ y
    for fraction in (0.5, 0.1, 0.01, 0.001):
        lam = fraction * 2 * np.abs(c).max()
        monkeypatch.setenv("SPIRALKIT_KERNELS", "numpy")
        walked = weights_at(gram, c, lam)
        monkeypatch.setenv("SPIRALKIT_KERNELS", "compiled")
        compiled = weights_at(gram, c, lam)
        assert np.flatnonzero(compiled).tolist() == np.flatnonzero(walked).tolist()
        np.testing.assert_allclose(compiled, walked, rtol=0, atol=1e-9)


def test_the_walk_stops_at_lambda_max_and_gives_up_on_singular_or_endless_paths(monkeypatch):
    gram, c = np.eye(3), np.array([1.0, -0.5, 0.2])
    x, reached = _walk(gram, c, 2.5, 10)
    assert reached and not x.any()
    x, reached = _walk(gram, c, 1.5, 10)
    assert reached and x.tolist() == pytest.approx([0.25, 0.0, 0.0])
    x, reached = _walk(gram, c, 0.2, 10)
    assert reached and x.tolist() == pytest.approx([0.9, -0.4, 0.1])
    assert not _walk(gram, c, 0.2, 1)[1]  # three bases join: one step is not enough
    # Exact twins: one carries the weight, the other never joins (a lasso answer, not the only one).
    x, reached = _walk(np.ones((2, 2)), np.array([1.0, 1.0]), 0.1, 10)
    assert reached and x.tolist() == [0.95, 0.0]

    def singular(*args):
        raise np.linalg.LinAlgError("Singular matrix")

    from dictionary import _path

    monkeypatch.setenv("SPIRALKIT_KERNELS", "numpy")
    monkeypatch.setattr(_path, "_walk", singular)
    assert weights_at(gram, c, 0.2) is None
    assert STEPS_PER_BASIS >= 2


def test_every_sample_s_answer_is_certified(database):
    """Where Clarabel's residue keeps a basis of weight 1e-7 or hides one, the polished point
    fails the conditions; the path's answer replaces it."""
    options = IngestOptions(
        **SAMPLE_OPTIONS, n_samples=database.n_samples, duration_s=database.duration_s
    )
    for path in sorted(samples_dir().glob("spiral_*.csv")):
        y = ingest_file(path, options, bases=database.trajectories).trajectory.ravel()
        for lam in (0.01, 0.001):
            sel = SparseSelector.lasso(lam).fit(database.matrix, y).selection_
            assert sel.kkt_violation <= SHARP * lam, (path.name, lam)


def test_a_unique_answer_starts_clarabel_from_the_path_and_changes_no_bit(database):
    """Clarabel confirms the path's support in one round; the answer is the one the working set
    grown from the most correlated bases polishes to, to the bit."""
    d = database.matrix
    problem = LassoProblem(d)
    rng = np.random.default_rng(3)
    rounds = []
    for column in rng.choice(database.n_bases, size=6, replace=False):
        y = d[:, column] * 0.8 + d[:, (column + 9) % database.n_bases] * 0.3
        c = d.T @ y
        walked = problem.walk(c, 0.001)
        assert problem.unique(walked, c, 0.001)
        grown = problem.polish(problem.solve(y, 0.001)[0], c, 0.001)
        started = problem.polish(problem.solve(y, 0.001, np.flatnonzero(walked))[0], c, 0.001)
        rounds.append(problem.rounds)
        np.testing.assert_array_equal(started, grown)
        np.testing.assert_array_equal(SparseSelector.lasso().fit(d, y).coef_, grown)
    assert max(rounds) == 1


def test_twin_bases_make_the_answer_not_unique_and_the_grown_working_set_decides():
    d, y = _problem(5)
    d = np.column_stack([d, d[:, 4]])  # basis 30 is basis 4 again
    problem = LassoProblem(d)
    c = d.T @ y
    lam = 0.05 * 2 * np.abs(c).max()
    walked = problem.walk(c, lam)
    assert walked[4] != 0 and kkt_violation(problem.gram, c, walked, lam) < SHARP * lam
    assert not problem.unique(walked, c, lam)
    grown = problem.polish(problem.solve(y, lam)[0], c, lam)
    np.testing.assert_array_equal(SparseSelector.lasso(lam).fit(d, y).coef_, grown)


def test_a_selection_is_the_same_whichever_twin_walked(database):
    """The default database's dependent bases make the two walks round apart; the answers agree
    (the same support, weights to rounding)."""
    from dictionary import compiled

    d = database.matrix
    rng = np.random.default_rng(11)
    for _ in range(12):
        y = d[:, rng.choice(database.n_bases, size=3, replace=False)] @ rng.uniform(-1, 1, 3)
        y = y + 0.02 * np.abs(y).max() * rng.normal(size=len(y))
        answers = []
        for how in ("numpy", "compiled"):
            with compiled.using(how):
                answers.append(SparseSelector.lasso(1e-4).fit(d, y).coef_)
        assert np.flatnonzero(answers[0]).tolist() == np.flatnonzero(answers[1]).tolist()
        np.testing.assert_allclose(answers[0], answers[1], rtol=0, atol=1e-12)


def test_a_point_on_a_face_of_answers_is_moved_to_a_vertex_on_independent_bases():
    """Twin bases make every split of their weight an answer; the vertex keeps one of them, with
    the same objective, certified."""
    from dictionary import lasso_objective

    d, y = _problem(7)
    problem = LassoProblem(d)
    c = d.T @ y
    lam = 0.05 * 2 * np.abs(c).max()
    single = problem.walk(c, lam)
    assert problem.unique(single, c, lam)
    held = int(np.argmax(np.abs(single)))
    twins = LassoProblem(np.column_stack([d, d[:, held]]))
    c2 = np.append(c, c[held])
    split = np.append(single, 0.0)
    split[held] *= 0.4
    split[-1] = single[held] * 0.6
    rng = np.random.default_rng(0)
    near = split + 1e-11 * rng.normal(size=len(split)) * (split != 0)  # an interior point's residue
    vertex = twins.vertex(near, c2, lam)
    assert np.count_nonzero(vertex) == np.count_nonzero(single)
    assert (vertex[held] == 0) != (vertex[-1] == 0)
    assert kkt_violation(twins.gram, c2, vertex, lam) < SHARP * lam
    d2 = np.column_stack([d, d[:, held]])
    assert lasso_objective(d2, y, vertex, lam) == pytest.approx(
        lasso_objective(d, y, single, lam), rel=1e-12
    )
    assert twins.vertex(near, c2, lam).tolist() == vertex.tolist()  # the same point, the same one


def test_a_residue_basis_with_the_wrong_sign_is_dropped_on_the_way_to_the_vertex():
    """Just above the lambda where basis j joins, j sits at the boundary with no weight; a residue
    of the wrong sign there comes out of the support's system wrong again, and is dropped."""
    d, y = _problem(3)
    problem = LassoProblem(d)
    c = d.T @ y
    top = 2 * np.abs(c).max()
    lams = np.geomspace(top * 0.5, top * 0.01, 60)
    sizes = [np.count_nonzero(problem.walk(c, lam)) for lam in lams]
    i = next(k for k in range(len(lams) - 1) if sizes[k + 1] == sizes[k] + 1)
    high, low = lams[i], lams[i + 1]
    for _ in range(12):  # to the join, within about 1e-5 of lambda
        mid = np.sqrt(high * low)
        before_join = np.count_nonzero(problem.walk(c, mid)) == sizes[i]
        high, low = (mid, low) if before_join else (high, mid)
    x = problem.walk(c, high)
    assert problem.unique(x, c, high)
    (j,) = np.setdiff1d(np.flatnonzero(problem.walk(c, low)), np.flatnonzero(x))
    g = 2 * (problem.gram @ x - c)
    assert 1 - 1e-3 < abs(g[j]) / high < 1
    raw = x.copy()
    raw[j] = np.sign(g[j]) * 1e-4 * np.abs(x).max()  # the sign it would not take on joining
    vertex = problem.vertex(raw, c, high)
    np.testing.assert_allclose(vertex, x, rtol=0, atol=1e-12)
    assert kkt_violation(problem.gram, c, vertex, high) < SHARP * high
