import json

import numpy as np
import pytest
from sklearn.linear_model import Lasso

from dictionary import DatabaseError, LassoProblem, SparseSelector, kkt_violation, lasso_objective
from tests.conftest import SAMPLE_OPTIONS, SAMPLES


def _target(database, seed=0):
    rng = np.random.default_rng(seed)
    w = np.zeros(database.n_bases)
    w[rng.choice(database.n_bases, 3, replace=False)] = rng.uniform(0.5, 1.5, 3)
    return database.matrix @ w + rng.normal(0, 1e-3, database.matrix.shape[0])


@pytest.mark.parametrize("method", ["clarabel", "cvxpy"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lasso_agrees_with_coordinate_descent(database, seed, method):
    d, y = database.matrix, _target(database, seed)
    sel = SparseSelector.paper(lam=0.001, method=method).fit(d, y).selection_
    # scikit-learn minimises ||y - Xw||^2 / (2 n) + alpha ||w||_1: alpha = lambda / (2 n).
    reference = Lasso(
        alpha=0.001 / (2 * d.shape[0]), fit_intercept=False, tol=1e-12, max_iter=200_000
    )
    reference.fit(d, y)
    assert sel.objective == pytest.approx(lasso_objective(d, y, reference.coef_, 0.001), abs=1e-6)
    assert sel.objective <= lasso_objective(d, y, reference.coef_, 0.001) + 1e-9


def test_support_is_exact_and_optimality_certified(database):
    d, y = database.matrix, _target(database, 3)
    sel = SparseSelector.paper().fit(d, y).selection_
    off = sel.x_star[sel.x_star != 0]
    assert sel.nnz == off.size and sel.nnz < database.n_bases
    assert np.all(np.abs(off) > 1e-6)  # no solver residue counted as a selection
    assert sel.kkt_violation < 1e-6
    assert kkt_violation(d.T @ d, d.T @ y, sel.x_star, 0.001) == pytest.approx(sel.kkt_violation)


def test_top_k_by_magnitude_and_refit(database):
    d, y = database.matrix, _target(database, 4)
    paper = SparseSelector.paper(k=2).fit(d, y).selection_
    assert list(paper.selected) == list(np.argsort(-np.abs(paper.x_star))[:2])
    assert np.array_equal(paper.weights, paper.x_star[paper.selected])
    refit = SparseSelector.paper(k=2, topk="refit").fit(d, y).selection_
    assert list(refit.selected) == list(paper.selected)
    assert refit.relative_error_topk <= paper.relative_error_topk + 1e-12


def test_larger_lambda_selects_fewer(database):
    d, y = database.matrix, _target(database, 5)
    path = SparseSelector.paper().lambda_path(d, y, [1e-4, 1e-3, 1e-2, 1e-1])
    sizes = [s.nnz for s in path]
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] < sizes[0]


def test_working_set_grows_until_every_basis_is_optimal(database):
    """A working set that starts with none of the right bases still ends at the full lasso."""
    d, y = database.matrix, _target(database, 6)
    full = SparseSelector.paper(method="cvxpy").fit(d, y).selection_
    problem = LassoProblem(d)
    wrong = np.argsort(np.abs(d.T @ y))[:5]  # the five least correlated bases
    x, _ = problem.solve(y, 0.001, warm=wrong)
    x = problem.polish(x, d.T @ y, 0.001)
    assert problem.rounds >= 2
    assert kkt_violation(problem.gram, d.T @ y, x, 0.001) < 1e-6
    assert lasso_objective(d, y, x, 0.001) == pytest.approx(full.objective, abs=1e-9)
    assert np.array_equal(np.flatnonzero(x), np.flatnonzero(full.x_star))


def test_bad_requests_are_refused(database):
    with pytest.raises(DatabaseError, match="`lam`: must be >= 0"):
        SparseSelector.paper(lam=-1).fit(database.matrix, _target(database))
    with pytest.raises(DatabaseError, match="method"):
        SparseSelector.paper(method="magic").fit(database.matrix, _target(database))
    with pytest.raises(DatabaseError, match="values"):
        SparseSelector.paper().fit(database.matrix, np.ones(7))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: r.update(selected=[0, 96, 3, 4]),
            "selected indices must be distinct and in 0..95",
        ),
        (lambda r: r.update(selected=[-1, 2, 3, 4]), "selected indices"),
        (lambda r: r.update(selected=[1.5, 2, 3, 4]), "whole numbers"),
        (lambda r: r.update(weights=r["weights"][:2]), "weights must be 4 numbers"),
        (lambda r: r.update(weights=[float("nan")] * 4), "weights holds NaN"),
        (lambda r: r.update(weights=[1e300] * 4), "huge"),
        (
            lambda r: r.update(demonstration=[[0.0, 0.0]] * 200),
            "demonstration must be rows of three",
        ),
        (lambda r: r.update(schema_version=7), "schema_version 7"),
        (lambda r: r.pop("x_star"), "x_star missing"),
    ],
)
def test_a_hand_edited_selection_is_refused_naming_the_field(tmp_path, edit, message):
    from dictionary import DatabaseError
    from pipeline import SelectionFile
    from tests.test_cli import run

    good = _selection_record()
    record = json.loads(json.dumps(good))
    edit(record)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(record))
    with pytest.raises(DatabaseError, match=message):
        SelectionFile.load(path)
    done = run(
        "play",
        path,
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "p.mcap",
        "--rrd",
        tmp_path / "p.rrd",
    )
    assert (
        done.returncode == 2
        and len(done.stderr.strip().splitlines()) == 1
        and "Traceback" not in done.stderr
    )
    assert not (tmp_path / "p.mcap").exists()


def _selection_record():
    from dictionary import SparseSelector
    from ingest import IngestOptions, ingest_file
    from pipeline import resolve_database, select_demonstration, selection_record

    db, db_path = resolve_database(None)
    demo = ingest_file(
        SAMPLES / "spiral_a.csv",
        IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s),
        db.trajectories,
    )
    return selection_record(
        select_demonstration(demo, db, SparseSelector.paper()), demo, db, db_path, None
    )


def test_the_selector_is_a_scikit_learn_estimator(database):
    import warnings

    from sklearn.base import clone
    from sklearn.exceptions import NotFittedError
    from sklearn.model_selection import GridSearchCV
    from sklearn.utils.estimator_checks import check_estimator

    assert SparseSelector().get_params() == {
        "lam": 0.001,
        "k": 4,
        "topk": "best",
        "method": "clarabel",
        "max_bases": None,
        "warp": "dp",
        "warp_slope": 2.0,
    }
    selector = SparseSelector.paper(lam=0.002, k=3)
    twin = clone(selector)
    assert twin.get_params() == {
        "lam": 0.002,
        "k": 3,
        "topk": "magnitude",
        "method": "clarabel",
        "max_bases": None,
        "warp": "none",
        "warp_slope": 2.0,
    }
    with pytest.raises(NotFittedError):
        twin.predict(database.matrix)
    y = _target(database)
    fitted = twin.fit(database.matrix, y)
    assert fitted is twin and twin.n_features_in_ == database.n_bases
    assert twin.predict(database.matrix) == pytest.approx(database.matrix @ twin.coef_)
    assert 0.9 < twin.score(database.matrix, y) <= 1.0
    search = GridSearchCV(SparseSelector.paper(), {"lam": [1e-4, 1e-3, 1e-2]}, cv=3).fit(
        database.matrix, y
    )
    assert search.best_params_["lam"] in (1e-4, 1e-3, 1e-2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # a warp needs a trajectory
        results = check_estimator(SparseSelector(warp="none"), on_fail=None)
    failed = [r["check_name"] for r in results if r["status"] == "failed"]
    assert failed == [] and sum(r["status"] == "passed" for r in results) >= 48


def test_online_dictionary_learning_streams_and_fit_returns_self(database):
    from dictionary import OnlineDictionaryLearning

    rng = np.random.default_rng(0)
    ys = np.stack(
        [
            database.matrix[:, i] * 1.2 + rng.normal(0, 1e-4, database.matrix.shape[0])
            for i in (3, 40)
        ]
    )
    whole = OnlineDictionaryLearning(n_passes=2, seed=4)
    assert whole.fit(ys, dict_init=database.matrix) is whole and len(whole.objective_) == 3
    streamed = OnlineDictionaryLearning(n_passes=2, seed=4)
    streamed.partial_fit(ys, dict_init=database.matrix).partial_fit(ys)  # A and B carry over
    assert (
        streamed.n_steps_ == 4
        and np.allclose(streamed.A_, whole.A_)
        and np.allclose(streamed.B_, whole.B_)
    )
    assert np.allclose(streamed.components_, whole.components_) and streamed.used_[[3, 40]].all()
    again = whole.fit(ys, dict_init=database.matrix)  # a refit starts afresh, with the same result
    assert again.n_steps_ == 4 and np.allclose(again.dictionary_, streamed.dictionary_)


@pytest.mark.parametrize("params", [{}, {"topk": "magnitude", "warp": "none"}, {"max_bases": 6}])
def test_the_plain_selector_selects_as_the_estimator_does(database, params):
    from dictionary import Selector

    y = _target(database, seed=3)
    plain = Selector(**params).fit(database.matrix, y).selection_
    estimator = SparseSelector(**params).fit(database.matrix, y).selection_
    assert plain.selected.tolist() == estimator.selected.tolist()
    np.testing.assert_array_equal(plain.weights, estimator.weights)
    np.testing.assert_array_equal(plain.x_star, estimator.x_star)
    assert Selector(**params).replaced(warp="none").warp == "none"


@pytest.mark.parametrize("topk", ["best", "refit", "path", "magnitude"])
def test_keeping_another_rule_s_lasso_solution_is_fitting_without_the_solve(database, topk):
    """Selector.keep on the paper's x* gives what fit gives under another rule at the same lambda:
    the lasso's answer does not depend on the rule."""
    from dictionary import Selector

    for seed in (4, 5):
        y = database.matrix @ np.random.default_rng(seed).normal(0, 0.3, database.n_bases)
        paper = Selector.paper().fit(database.matrix, y).selection_
        rule = Selector(topk=topk, warp="none")
        fitted = rule.fit(database.matrix, y).selection_
        kept = rule.keep(database.matrix, y, paper.x_star, paper.lam)
        assert kept.selected.tolist() == fitted.selected.tolist() and kept.exact == fitted.exact
        np.testing.assert_array_equal(kept.weights, fitted.weights)
        assert kept.relative_error_topk == fitted.relative_error_topk


@pytest.mark.parametrize(
    ("d", "y", "message"),
    [
        (np.ones((30, 4)), np.ones(7), "demonstration has 7 values, the database 30"),
        (np.ones(30), np.ones(30), "a matrix and the demonstration a vector"),
        (np.ones((30, 4)), np.full(30, np.nan), "NaN or infinity"),
        (np.ones((30, 4)), np.array(["a"] * 30), "must be numbers"),
    ],
)
def test_the_plain_selector_refuses_bad_arrays_in_one_line(d, y, message):
    from dictionary import Selector

    with pytest.raises(DatabaseError, match=message):
        Selector(warp="none").fit(d, y)


def test_a_command_line_selection_does_not_import_scikit_learn(tmp_path):
    """scikit-learn's import costs a second; 'pipeline select' uses the plain selector."""
    import subprocess
    import sys

    demo, out = tmp_path / "demo.mcap", tmp_path / "selection.json"
    flags = [f"--axes={SAMPLE_OPTIONS['axes']}", f"--scale={SAMPLE_OPTIONS['scale']}"]
    commands = [
        ["ingest", str(SAMPLES / "spiral_a.csv"), *flags, "-o", str(demo)],
        ["select", str(demo), "-o", str(out)],
    ]
    script = (
        "import json, sys\n"
        "from pipeline.cli import main\n"
        "for args in json.loads(sys.argv[1]):\n"
        "    sys.argv = ['pipeline', *args]\n"
        "    try:\n"
        "        main()\n"
        "    except SystemExit as exc:\n"
        "        assert not exc.code, exc.code\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('sklearn', 'matplotlib')))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", script, json.dumps(commands)], capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[]"
    assert len(json.loads(out.read_text())["selected"]) == 4
