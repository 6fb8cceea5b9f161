"""The paper's evaluation: study trials with the model operator and on SDL's virtual pad, scoring,
resume, figures."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from tests.conftest import assert_utc_times
from tests.test_cli import run


@pytest.fixture(scope="module")
def selection(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("selection")
    assert run("demo", "--out", out).returncode == 0
    return out / "selection.json"


def test_trial_errors_tell_timing_from_shape():
    from playback import trial_errors

    t = np.linspace(0, 1, 200)
    circle = np.stack(
        [np.zeros_like(t), 0.02 * np.sin(2 * np.pi * t), 0.02 * (1 - np.cos(2 * np.pi * t))], 1
    )
    same = trial_errors(circle, circle)
    assert same["error_rms_m"] == pytest.approx(0, abs=1e-12) and same["error_shape_m"] < 1e-4
    late = circle[np.clip(np.arange(200) - 30, 0, 199)]  # the same path, drawn late
    errors = trial_errors(late, circle)
    assert errors["error_rms_m"] > 0.005 and errors["error_shape_m"] < 0.001
    assert errors["error_rms_relative"] == pytest.approx(
        errors["error_rms_m"] / 0.02 * np.sqrt(2) / 2 * 2**0.5, rel=0.05
    )


@pytest.mark.parametrize("interface", ["spiral", "direct"])
def test_a_model_study_is_scored_from_what_the_robot_did(tmp_path, selection, interface):
    from pipeline._review import hand_paths
    from playback import trial_errors

    out = tmp_path / interface
    done = run(
        "study",
        selection,
        "--interface",
        interface,
        "--operator",
        "model:2",
        "--target",
        "modulated:2",
        "--trials",
        "4",
        "--out",
        out,
        "--json",
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (
        summary["trials"] == 4
        and (out / "trials.parquet").is_file()
        and (out / "session-1.rrd").is_file()
    )
    table = pq.read_table(out / "trials.parquet").to_pylist()
    assert [r["trial"] for r in table] == [1, 2, 3, 4] and {r["interface"] for r in table} == {
        interface
    }
    assert_utc_times(out / "trials.parquet", "wall_time")
    with open(out / "session-1.mcap", "rb") as handle:
        topics = {c.topic for c in make_reader(handle).get_summary().channels.values()}
    assert {
        "/target",
        "/hand/executed",
        "/tf",
    } <= topics  # the whole scene, as the shipped layout shows it
    target = np.array(json.loads((out / "target.json").read_text())["path"])
    # the trials table agrees with the executed hand paths in the session MCAP
    if interface == "spiral":
        paths = hand_paths(out / "session-1.mcap")
        assert len(paths) == 4
        for row, (_, path) in zip(table, paths, strict=True):
            again = trial_errors(path, target)
            assert row["error_rms_m"] == pytest.approx(again["error_rms_m"], rel=1e-9)
            assert row["error_shape_m"] == pytest.approx(again["error_shape_m"], rel=1e-9)
            assert len(row["weights"]) == 4 and len(row["sticks"]) == 4
    else:
        from pipeline._figures import _window

        for row in table:
            again = trial_errors(_window(out / f"session-{row['session']}.mcap", row), target)
            assert row["error_rms_m"] == pytest.approx(again["error_rms_m"], rel=0.02)
            run_s = json.loads((out / "study.json").read_text())["conditions"]["cursor_s"]
            # the run
            assert row["weights"] is None and row["duration_s"] == pytest.approx(run_s, abs=0.011)
            assert row["oracle_error_rms_relative"] <= 0.05
    csv_rows = (out / "trials.csv").read_text().splitlines()
    assert csv_rows[0].startswith("participant,interface,trial,target") and len(csv_rows) == 5


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_an_interrupted_model_study_resumes_where_it_stopped(tmp_path, selection):
    """Two sessions of 3 + 3 trials make the operator's choices of one of 6: its state is saved.
    (The robot starts the second session at rest, so its tracking differs by a fraction of a
    millimetre.)"""
    args = ["study", selection, "--operator", "model:5", "--target", "modulated:5"]
    assert run(*args, "--trials", "6", "--out", tmp_path / "once").returncode == 0
    assert run(*args, "--trials", "3", "--out", tmp_path / "twice").returncode == 0
    refused = run(*args, "--trials", "6", "--out", tmp_path / "twice", "--participant", "P09")
    assert refused.returncode == 2 and "holds another study" in refused.stderr
    again = run(*args, "--trials", "6", "--out", tmp_path / "twice", "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["resumed_at_trial"] == 4
    once = pq.read_table(tmp_path / "once" / "trials.parquet").to_pylist()
    twice = pq.read_table(tmp_path / "twice" / "trials.parquet").to_pylist()
    assert [r["session"] for r in twice] == [1, 1, 1, 2, 2, 2]
    assert [r["sticks"] for r in twice] == [r["sticks"] for r in once]
    assert [r["weights"] for r in twice] == [r["weights"] for r in once]
    assert [r["error_rms_m"] for r in twice] == pytest.approx(
        [r["error_rms_m"] for r in once], abs=5e-4
    )
    from pipeline._figures import _executed
    from playback import trial_errors

    target = np.array(json.loads((tmp_path / "twice" / "target.json").read_text())["path"])
    # the last trial of session 1 and the first of session 2, read back from their MCAPs
    for row in twice[2:4]:
        again = trial_errors(_executed(tmp_path / "twice", row), target)
        assert again["error_rms_m"] == pytest.approx(row["error_rms_m"], rel=1e-9)
    twice_again = run("study", "summarize", tmp_path / "once", tmp_path / "twice", "--json")
    assert (
        twice_again.returncode == 2
        and "participant P01 on the spiral interface" in twice_again.stderr
    )
    summary = json.loads(run("study", "summarize", tmp_path / "once", "--json").stdout)
    # one participant's trials 1-5
    assert summary["interfaces"]["spiral"]["blocks"][0]["trial_count"] == 5
    assert summary["interfaces"]["spiral"]["blocks"][0]["n"] == 1


def test_study_inputs_are_refused_in_one_line(tmp_path, selection):
    for args, message in (
        (["--target", "basis:999"], "basis 999 is not in the database"),
        (["--target", "nowhere.json"], "no such target file"),
        (["--target", "modulated:x"], "is not of the form modulated:SEED"),
        (["--target", "basis:1", "--operator", "model:abc"], "seed must be a whole number"),
        (["--target", "basis:1", "--trials", "0"], "--trials: must be >= 1"),
    ):
        done = run("study", selection, "--operator", "model:0", *args, "--out", tmp_path / "x")
        assert (
            done.returncode == 2
            and message in done.stderr
            and len(done.stderr.strip().splitlines()) == 1
        )


# real time, replayed to 1e-9: run alone (make test-slow), the planner needs its core
@pytest.mark.slow
def test_a_person_runs_a_study_on_the_virtual_pad_and_resumes_after_ctrl_c(
    tmp_path, selection, monkeypatch
):
    """Human mode on SDL's virtual game controller: execute presses, an interruption, then the
    rest."""
    pytest.importorskip("pygame", reason="pygame (SDL) is in the dev extra")
    import pipeline._study as study
    from pipeline._study import StudySettings, run_study
    from playback import DrivenGamepad, VirtualGamepad

    virtual = VirtualGamepad()
    presses = {"n": 0}

    def person(t):  # a hand on the pad: a slight push on one stick, execute every 2.5 s
        pressed = (t % 2.5) < 0.05
        return [0.2, 0.0, 0.0, 0.0], pressed

    class Interrupting(DrivenGamepad):
        def read(self, t):
            if presses["n"] >= 2 and t > 6.0:
                raise KeyboardInterrupt  # Ctrl-C in the middle of the session
            state = super().read(t)
            presses["n"] += int(state.buttons.get("execute", False) and (t % 2.5) < 0.011)
            return state

    monkeypatch.setattr(
        study,
        "open_device",
        lambda source, record=None: __import__("playback").RecordingPad(
            Interrupting(virtual, person), record
        ),
    )
    settings = StudySettings(
        selection=str(selection),
        interface="spiral",
        operator="gamepad",
        target="basis:56",
        trials=4,
    )
    try:
        with pytest.raises(KeyboardInterrupt):
            run_study(settings, tmp_path, rrd=True)
        first = pq.read_table(tmp_path / "trials.parquet").to_pylist()
        assert 1 <= len(first) < 4 and (tmp_path / "sticks-1.csv").is_file()
        presses["n"] = -100  # no more interruptions
        report = run_study(settings, tmp_path, rrd=True)
    finally:
        virtual.detach()
    rows = pq.read_table(tmp_path / "trials.parquet").to_pylist()
    assert [r["trial"] for r in rows] == [1, 2, 3, 4] and report.resumed_at == len(first) + 1
    assert {r["session"] for r in rows} == {1, 2} and (tmp_path / "sticks-2.csv").is_file()
    # what the pad read at execute
    assert all(r["sticks"][0] == pytest.approx(0.2, abs=1e-3) for r in rows)
    monkeypatch.undo()  # the replay reads the recorded stick file, as a user would
    replay = run_study(
        StudySettings(
            selection=str(selection),
            interface="spiral",
            operator=str(tmp_path / "sticks-1.csv"),
            target="basis:56",
            trials=len(first),
        ),
        tmp_path / "replay",
        rrd=False,
    )
    assert [r["error_rms_m"] for r in replay.trials] == pytest.approx(
        [r["error_rms_m"] for r in first], abs=1e-9
    )


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_figures_are_built(tmp_path, database):
    done = run("figures", "--out", tmp_path, "--operators", "2", "--trials", "5", "--json")
    assert done.returncode == 0, done.stderr
    numbers = json.loads(done.stdout)
    for name in ("fig4", "fig6", "fig7"):
        assert (tmp_path / f"{name}.png").stat().st_size > 20_000
    assert set(numbers["fig4"]) == {"spiral_a", "spiral_b", "spiral_c"}
    assert len(numbers["fig6"]["spiral"]["mean"]) == 1 and numbers["fig6"]["operators"] == 2
    assert set(numbers["learning"]) == {"spiral", "spiral-blind", "direct"}
    assert numbers["summary"]["fair"] and numbers["summary"]["direct_oracle_worst"] <= 0.05
    per_seed = numbers["fig6"]["summary"]["direct_over_spiral"]["values"]
    assert numbers["summary"]["direct_over_spiral_last5"] == pytest.approx(np.median(per_seed))
    assert json.loads((tmp_path / "figures.json").read_text())["summary"] == numbers["summary"]


def test_a_trial_row_names_exactly_the_trials_table_columns():
    """TrialRow (what code reads and writes) and TRIAL_COLUMNS (the tables' order) describe one
    table: a column added to one must be added to the other."""
    from pipeline._study import TRIAL_COLUMNS, TrialRow

    assert set(TrialRow.__required_keys__) | set(TrialRow.__optional_keys__) == set(TRIAL_COLUMNS)
    assert len(TRIAL_COLUMNS) == len(set(TRIAL_COLUMNS))
