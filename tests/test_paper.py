"""The defaults fit people's own spirals; --paper applies the paper's rules exactly, as they
were."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from dictionary import SparseSelector, load_database
from tests.conftest import SAMPLE_OPTIONS, SAMPLES
from tests.test_cli import run

# The shipped samples under the paper's rules on the paper's database, as the toolkit selected them
# before its defaults changed (selected, nnz, lasso error, four-basis error): --paper must give the
# same.
PAPER_SELECTIONS = {
    "spiral_a": ([56, 48, 65, 71], 7, 0.026433065914239228, 0.04005449664158525),
    "spiral_b": ([75, 74, 73, 89], 9, 0.02685943660922032, 0.04565738067909188),
    "spiral_c": ([45, 43, 41, 64], 8, 0.020870633462867227, 0.02818502083645816),
}
SOLVER_FIELDS = ("solve_ms", "database")  # what differs between two runs of the same selection
HELD_OUT_SEED = 200_000  # benchmarks/bench_fit.py's held-out spirals


def test_paper_selects_the_shipped_samples_as_before(tmp_path, paper_database, paper_database_path):
    from pipeline._figures import _selections

    selections = _selections(tmp_path, paper_database, paper_database_path, paper=True)
    for sample, path in selections.items():
        record = json.loads(path.read_text())
        selected, nnz, lasso, topk = PAPER_SELECTIONS[sample]
        assert (record["selected"], record["nnz"], record["topk"]) == (
            selected,
            nnz,
            "magnitude",
        ), sample
        assert record["relative_error"] == pytest.approx(lasso, abs=1e-9)
        assert record["relative_error_topk"] == pytest.approx(topk, abs=1e-9)
        assert record.get("warp") is None


def _comparable(path: Path) -> dict:
    record = json.loads(path.read_text())
    return {k: v for k, v in record.items() if k not in SOLVER_FIELDS}


def test_select_paper_is_the_paper_rules_on_the_paper_database(
    tmp_path, paper_database_path, database_path
):
    options = [f"--axes={SAMPLE_OPTIONS['axes']}", "--scale", str(SAMPLE_OPTIONS["scale"])]
    demo = tmp_path / "a.mcap"
    assert (
        run("ingest", SAMPLES / "spiral_c.csv", "--out", demo, "--paper", *options).returncode == 0
    )
    paper = run("select", demo, "--paper", "--out", tmp_path / "paper.json", "--json")
    assert paper.returncode == 0, paper.stderr
    spelled = run(
        "select",
        demo,
        "--database",
        paper_database_path,
        "--topk",
        "magnitude",
        "--warp",
        "none",
        "--out",
        tmp_path / "spelled.json",
    )
    assert spelled.returncode == 0, spelled.stderr
    assert _comparable(tmp_path / "paper.json") == _comparable(tmp_path / "spelled.json")
    assert json.loads((tmp_path / "paper.json").read_text())["database"] == str(paper_database_path)
    typed = run(
        "select", demo, "--paper", "--topk", "magnitude", "-k", "3", "--out", tmp_path / "k3.json"
    )
    # agreeing with --paper, or an option it leaves alone: fine
    assert typed.returncode == 0, typed.stderr
    default_demo = tmp_path / "d.mcap"
    assert run("ingest", SAMPLES / "spiral_c.csv", "--out", default_demo, *options).returncode == 0
    done = run("select", default_demo, "--out", tmp_path / "default.json", "--json")
    record = json.loads((tmp_path / "default.json").read_text())
    assert (record["topk"], record["exact"], record["database"]) == (
        "best",
        True,
        str(database_path),
    )
    assert record["warp"] is not None and json.loads(done.stdout)["relative_error_topk"] < 0.2


def test_database_build_defaults_paper_and_family_files(tmp_path, database, paper_database):
    built = {}
    for name, extra in (("default", []), ("paper", ["--paper"])):
        done = run("database", "build", "--out", tmp_path / f"{name}.npz", *extra)
        assert done.returncode == 0, done.stderr
        built[name] = load_database(tmp_path / f"{name}.npz")
    assert np.array_equal(built["default"].trajectories, database.trajectories)
    assert np.array_equal(built["paper"].trajectories, paper_database.trajectories)
    assert built["default"].metadata["family"]["rotation"] == "tilt+phase"
    # the paper's reading, written as it always was
    assert "rotation" not in built["paper"].metadata["family"]
    family = tmp_path / "small.toml"
    family.write_text("[family]\nsizes_m = [0.02, 0.03]\n")
    for extra, rotation in (([], "tilt+phase"), (["--paper"], None)):
        assert (
            run(
                "database", "build", "--family", family, "--out", tmp_path / "s.npz", *extra
            ).returncode
            == 0
        )
        assert load_database(tmp_path / "s.npz").metadata["family"].get("rotation") == rotation
        (tmp_path / "s.npz").unlink()
    family.write_text('[family]\nrotation = "phase"\n')
    refused = run("database", "build", "--family", family, "--paper", "--out", tmp_path / "r.npz")
    assert refused.returncode == 2 and not (tmp_path / "r.npz").exists()
    assert (
        "--paper reads rotation as the paper's tilt" in refused.stderr
        and len(refused.stderr.splitlines()) == 1
    )


def _offgrid(seed: int, db):
    """A spiral from benchmarks/offgrid.py (a generator of its own), ingested as a user's file
    is."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from offgrid import AXES, SCALE, demonstration

    from ingest import IngestOptions, ingest_recording

    options = IngestOptions(
        axes=AXES, scale=SCALE, n_samples=db.n_samples, duration_s=db.duration_s
    )
    return ingest_recording(demonstration(seed), options, db.trajectories)


def test_a_poor_fit_under_the_paper_rules_names_the_defaults_with_a_measurement(
    paper_database, paper_database_path
):
    from pipeline._select import selection_record

    demo = _offgrid(1006, paper_database)
    sel = SparseSelector.paper().fit(paper_database.matrix, demo.trajectory.ravel()).selection_
    warnings = selection_record(sel, demo, paper_database, paper_database_path, None)["warnings"]
    assert sel.relative_error_topk > 0.25 and "select without `paper`" in warnings[0]
    best = (
        SparseSelector(warp="none").fit(paper_database.matrix, demo.trajectory.ravel()).selection_
    )
    assert warnings[1] == (
        "the default rule (--topk best) keeps 4 bases of this database at error "
        f"{best.relative_error_topk:.0%} instead of {sel.relative_error_topk:.0%}"
    )


def _selection(**fields):
    """A SelectionFile of two bases over two samples, with ``fields`` on top (``warp``,
    ``topk``)."""
    from dictionary import SelectionFile

    record = {
        "schema_version": 1,
        "database": "db.npz",
        "x_star": [0.5, 0.2],
        "selected": [0, 1],
        "weights": [0.5, 0.2],
        "demonstration": [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]],
    } | fields
    return SelectionFile.from_record(record, Path("s.json"))


def test_play_timing_auto_follows_the_selection():
    from pipeline._play import check_paper_selection, resolve_timing
    from playback import PlaybackError

    warp = {"warp": {"demonstration_time_s": [0.0, 1.0]}}
    warped = _selection(**warp, topk="best")
    assert resolve_timing(warped, "auto") == "demonstrated"
    assert resolve_timing(_selection(topk="magnitude"), "auto") == "database"
    assert resolve_timing(warped, "database") == "database"
    check_paper_selection(_selection(topk="magnitude", warp=None), Path("s.json"))
    # written before topk was recorded: the paper's rule
    check_paper_selection(_selection(), Path("old.json"))
    for selection in (warped, _selection(topk="refit"), _selection(topk="magnitude", **warp)):
        with pytest.raises(PlaybackError, match="not the paper's rules"):
            check_paper_selection(selection, Path("s.json"))


@pytest.mark.slow  # 40 selections by branch and bound with a warp, and as many by the paper's rules
def test_the_defaults_fit_held_out_generated_spirals_within_ten_percent(database, paper_database):
    """The done-when of 'defaults that fit people': spirals from a generator that shares nothing
    with the database's or the samples' (benchmarks/offgrid.py, held-out seeds), ingested as a
    user's file is."""
    errors: dict[str, list[float]] = {"defaults": [], "paper": []}
    for seed in range(HELD_OUT_SEED, HELD_OUT_SEED + 40):  # bench_fit.py --n 40 --held-out
        for name, db, selector in (
            ("defaults", database, SparseSelector()),
            ("paper", paper_database, SparseSelector.paper()),
        ):
            y = _offgrid(seed, db).trajectory.ravel()
            errors[name].append(selector.fit(db.matrix, y).selection_.relative_error_topk)
    medians = {name: float(np.median(values)) for name, values in errors.items()}
    assert medians["defaults"] <= 0.10, medians
    assert medians["paper"] > 2 * medians["defaults"], medians
