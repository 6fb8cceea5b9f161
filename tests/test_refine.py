from pathlib import Path

import numpy as np
import pytest

from dictionary import DatabaseError, OnlineDictionaryLearning
from ingest import Demonstration
from pipeline._refine import RefineSettings, refine_database
from playback import HandChain


def _demos(database, indices, squash, seed):
    """Stored spirals squashed sideways (another shape when squash != 1), with noise."""
    rng = np.random.default_rng(seed)
    out = []
    for i in indices:
        path = database.trajectories[i] @ np.diag([1.0, squash, 1.0]) + rng.normal(
            0, 2e-4, (database.n_samples, 3)
        )
        path -= path[0]
        out.append(
            (
                Path(f"demo{i}.mcap"),
                Demonstration(
                    time_s=database.time_s,
                    trajectory=path,
                    quality={},
                    provenance={},
                    recording=None,
                ),
            )
        )
    return out


@pytest.fixture(scope="module")
def split():
    order = np.random.default_rng(0).permutation(96)
    return order[:24], order[24:32]


@pytest.fixture(scope="module")
def squashed(paper_database, paper_database_path, split):
    database, database_path = paper_database, paper_database_path  # the paper's family, refined
    train, held = split
    return refine_database(
        database,
        database_path,
        _demos(database, train, 0.6, 1),
        RefineSettings(passes=4),
        _demos(database, held, 0.6, 2),
    )


def test_refinement_learns_a_shape_the_database_lacks(squashed):
    _, report = squashed
    assert report.held_out_error_before > 0.08
    assert report.held_out_error_after < 0.7 * report.held_out_error_before
    assert report.training_error_after < report.training_error_before
    objective = report.objective
    assert all(b <= a + 1e-12 for a, b in zip(objective, objective[1:], strict=False))
    assert len(report.held_out) == 8


def test_refinement_changes_little_where_the_database_already_fits(database, database_path, split):
    train, held = split
    _, report = refine_database(
        database,
        database_path,
        _demos(database, train, 1.0, 3),
        RefineSettings(passes=3),
        _demos(database, held, 1.0, 4),
    )
    assert report.held_out_error_after == pytest.approx(report.held_out_error_before, abs=0.005)
    assert report.max_atom_moved_rms_m < 2e-3


def test_refined_atoms_are_reachable_and_recorded(squashed, paper_database_path, robot):
    database_path = paper_database_path
    refined, report = squashed
    moved = [a.index for a in report.atoms if a.status in ("refined", "projected")]
    assert moved and report.atoms_moved == len(moved)
    chain = HandChain(robot)
    joints = [robot.joint_names.index(j.name) for j in chain.joints]
    for i in moved[:10]:
        hand = chain.forward(refined.joint_trajectories[i][:, joints]) - chain.home()
        assert np.abs(hand - refined.trajectories[i]).max() < 5e-4
    assert np.allclose(refined.trajectories[:, 0], 0.0)  # every atom still starts at home
    meta = refined.metadata
    assert meta["parent"]["path"] == str(database_path) and len(meta["parent"]["sha256"]) == 64
    assert len(meta["refinement"]["demonstrations"]) == 24 and meta["refinement"]["lambda"] == 0.001
    assert max(meta["ik_error_m"]) <= 5e-4


def test_unused_and_frozen_atoms_never_change(database, database_path, split):
    train, _ = split
    demos = _demos(database, train[:6], 0.6, 5)
    frozen = tuple(int(i) for i in train[:2])
    refined, report = refine_database(
        database, database_path, demos, RefineSettings(passes=2, frozen=frozen)
    )
    status = {a.index: a.status for a in report.atoms}
    for i in range(database.n_bases):
        if status[i] in ("frozen", "unused"):
            assert np.array_equal(refined.trajectories[i], database.trajectories[i]), i
    assert {status[i] for i in frozen} == {"frozen"}
    assert "unused" in status.values()


def test_learner_checks_its_settings(database):
    ys = database.matrix[:, :2].T
    with pytest.raises(DatabaseError, match="frozen"):
        OnlineDictionaryLearning(frozen=[500]).fit(ys, dict_init=database.matrix)
    with pytest.raises(DatabaseError, match="anchor"):
        OnlineDictionaryLearning(anchor=0).fit(ys, dict_init=database.matrix)
    with pytest.raises(DatabaseError, match="values"):
        OnlineDictionaryLearning().fit(np.ones((1, 5)), dict_init=database.matrix)


@pytest.mark.slow  # about 45 s of lasso solves: make test-slow (CI runs it)
def test_the_learner_passes_scikit_learns_estimator_checks():
    """check_estimator passes, or skips with scikit-learn's own reasons (n_dims 0: data that are not
    paths)."""
    import warnings

    from sklearn.utils.estimator_checks import check_estimator

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(OnlineDictionaryLearning(n_passes=1, n_dims=0), on_fail=None)
    failed = [(r["check_name"], str(r["exception"])) for r in results if r["status"] == "failed"]
    assert not failed and len(results) > 40
    # each skip gives its reason
    assert all(r["exception"] for r in results if r["status"] == "skipped")


def test_the_learner_clones_and_codes_as_a_scikit_learn_transformer(database):
    from sklearn.base import clone

    ys = database.matrix[:, [3, 40]].T * 1.05
    learner = OnlineDictionaryLearning(dict_init=database.matrix, n_passes=1, random_state=7)
    twin = clone(learner).set_params(n_passes=1)
    assert twin.get_params()["random_state"] == 7
    np.testing.assert_array_equal(twin.get_params()["dict_init"], database.matrix)
    codes = learner.fit(ys).transform(ys)
    assert codes.shape == (2, database.n_bases) and learner.n_features_in_ == ys.shape[1]
    np.testing.assert_array_equal(twin.fit(ys).dictionary_, learner.dictionary_)
    np.testing.assert_array_equal(
        OnlineDictionaryLearning(n_passes=1, seed=7).fit(ys, dict_init=database.matrix).dictionary_,
        learner.dictionary_,
    )  # seed: the former name, the same order
