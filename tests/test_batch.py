"""pipeline batch: datasets, manifests, resuming, workers and a real Dask cluster on loopback."""

import json
import shutil
import signal
import subprocess
import time

import pyarrow.parquet as pq
import pytest

from pipeline._batch import BatchError, discover, run_batch
from pipeline._batch import process as _original_process
from tests.conftest import SAMPLES, assert_utc_times
from tests.test_cli import PIPELINE, run

CONFIG = 'axes = "-z,-x,y"\nscale = 0.333\n'
# The paper's rules: a selection in milliseconds, for the tests of the batch machinery (the
# defaults' best four with a warp take a few hundred ms each;
# test_folder_dataset_gives_a_row_per_recording runs them).
FAST = CONFIG + 'topk = "magnitude"\nwarp = "none"\n'


def _rows(report):
    """A batch report's rows as their JSON, keyed as the tables' columns."""
    return [r.to_dict() for r in report.rows]


def _dataset(root, copies=1, config=FAST):
    """Two participants with the three samples, and one file that is not a recording."""
    for n in range(copies):
        for participant, names in (("p01", ("spiral_a", "spiral_b")), ("p02", ("spiral_c",))):
            (root / participant).mkdir(parents=True, exist_ok=True)
            for name in names:
                shutil.copy(SAMPLES / f"{name}.csv", root / participant / f"{name}_{n}.csv")
    (root / "p02" / "notes.csv").write_text("time,A X\n1,2\n")
    (root / "pipeline.toml").write_text(config)
    return root


def _table(out):
    return {r["path"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}


def test_folder_dataset_gives_a_row_per_recording(tmp_path, database_path):
    data = _dataset(tmp_path / "data", config=CONFIG)  # select's defaults
    result = run("batch", data, "--out", tmp_path / "out", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert (summary["recordings"], summary["ok"], summary["errors"]) == (4, 3, 1)
    rows = _table(tmp_path / "out")
    a = rows["p01/spiral_a_0.csv"]
    assert (a["participant"], a["trial"], a["status"]) == ("p01", "spiral_a_0", "ok")
    assert 4 <= a["nnz"] < 10 and len(a["selected"]) == 4 and len(a["weights"]) == 4
    for key in (
        "relative_error",
        "relative_error_topk",
        "frames",
        "missing_fraction",
        "read_s",
        "select_s",
    ):
        assert a[key] is not None
    bad = rows["p02/notes.csv"]
    assert bad["status"] == "error" and "notes.csv:1" in bad["error"] and bad["nnz"] is None
    selection = json.loads((tmp_path / "out" / "p01" / "spiral_a_0" / "selection.json").read_text())
    assert selection["topk"] == "best" and selection["warp"] is not None
    assert selection["database"] == str(database_path)
    assert (tmp_path / "out" / "summary.png").stat().st_size > 10_000
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    assert {"path", "participant", "trial", "status", "error", "nnz", "selected", "weights"} <= set(
        header
    )


def test_manifest_columns_override_the_config(tmp_path, database_path):
    data = _dataset(tmp_path / "data")
    manifest = data / "manifest.csv"
    manifest.write_text(
        "path,participant,trial,lambda\np01/spiral_a_0.csv,alice,1,\np01/spiral_b_0.csv,bob,2,0.05\n"
    )
    report = run_batch(manifest, tmp_path / "out")
    by_path = {r["path"]: r for r in _rows(report)}
    assert [r["participant"] for r in _rows(report)] == ["alice", "bob"]
    assert json.loads(by_path["p01/spiral_b_0.csv"]["options"]) == {
        "axes": "-z,-x,y",
        "scale": 0.333,
        "lambda": 0.05,
        "topk": "magnitude",
        "warp": "none",
    }
    assert by_path["p01/spiral_b_0.csv"]["nnz"] < by_path["p01/spiral_a_0.csv"]["nnz"]
    shutil.copy(SAMPLES / "sticks.csv", data / "sticks.csv")
    toml = data / "manifest.toml"
    toml.write_text(
        '[[recording]]\npath = "p02/spiral_c_0.csv"\nparticipant = "carol"\nk = 3\nsticks = '
        '"sticks.csv"\n'
    )
    (row,) = [r.to_dict() for r in run_batch(toml, tmp_path / "out2").rows]
    assert row["status"] == "ok" and len(row["selected"]) == 3 and row["participant"] == "carol"
    # With a stick script, each selection is also played on the robot, for export.
    assert row["max_joint_limit_violation_rad"] == 0.0 and row["hand_error_p95_m"] < 2e-3
    assert (tmp_path / "out2" / "p02" / "spiral_c_0" / "joints.mcap").is_file()
    assert (tmp_path / "out2" / "p02" / "spiral_c_0" / "playback.rrd").is_file()


def test_rerun_skips_what_is_done_and_redoes_what_changed(tmp_path, database_path):
    data = _dataset(tmp_path / "data")
    first = run_batch(data, tmp_path / "out")
    again = run_batch(data, tmp_path / "out")
    # only the bad file is tried again
    assert again.reused == 3 and again.summary()["processed"] == 1
    assert [r.get("weights") for r in _rows(again)] == [r.get("weights") for r in _rows(first)]
    text = (data / "p01" / "spiral_a_0.csv").read_text()
    (data / "p01" / "spiral_a_0.csv").write_text(text.replace("Trial,", "Trial,edited-", 1))
    assert run_batch(data, tmp_path / "out").reused == 2
    (data / "pipeline.toml").write_text(FAST + "lambda = 0.002\n")
    assert run_batch(data, tmp_path / "out").reused == 0
    # Another command writes into the batch's folder: that result no longer vouches for its files.
    folder = tmp_path / "out" / "p01" / "spiral_b_0"
    shutil.copy(
        tmp_path / "out" / "p01" / "spiral_a_0" / "selection.json", folder / "selection.json"
    )
    again = run_batch(data, tmp_path / "out")
    assert (
        again.reused == 2
        and json.loads((folder / "selection.json").read_text())["demonstration"]
        != json.loads((tmp_path / "out" / "p01" / "spiral_a_0" / "selection.json").read_text())[
            "demonstration"
        ]
    )


def test_a_killed_batch_loses_nothing_finished(tmp_path, database_path):
    data = _dataset(tmp_path / "data", copies=4)
    out = tmp_path / "out"
    process = subprocess.Popen(
        [*PIPELINE, "batch", str(data), "--out", str(out)],
        stderr=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
    )
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.rglob("result.json"))) < 3:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    finished = list(out.rglob("result.json"))
    assert 3 <= len(finished) < 13
    for result in finished:  # every file that exists under its real name is whole
        assert json.loads(result.read_text())["row"]["status"] in ("ok", "error")
    report = run_batch(data, out)
    assert report.reused >= len(
        [f for f in finished if json.loads(f.read_text())["row"]["status"] == "ok"]
    )
    assert report.summary()["ok"] == 12 and not list(out.rglob("*.tmp"))


@pytest.mark.slow  # three batches and a Dask cluster, about 10 s: make test-slow (CI runs it)
def test_two_workers_and_a_dask_cluster_agree_with_one(tmp_path, database_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is in the dev extra")
    data = _dataset(tmp_path / "data")
    one = run_batch(data, tmp_path / "one")
    two = run_batch(data, tmp_path / "two", workers=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        dask = run_batch(data, tmp_path / "dask", scheduler=cluster.scheduler_address)
    key = ("path", "status", "nnz", "selected", "weights", "relative_error")
    rows = [[tuple(r.get(k) for k in key) for r in _rows(report)] for report in (one, two, dask)]
    assert rows[0] == rows[1] == rows[2]
    assert dask.summary()["ok"] == 3


def test_a_batch_that_cannot_run_exits_2(tmp_path, database_path):
    result = run("batch", tmp_path / "nowhere", "--out", tmp_path / "out")
    assert (
        result.returncode == 2
        and "no such dataset" in result.stderr
        and "Traceback" not in result.stderr
    )
    (tmp_path / "empty").mkdir()
    assert (
        "no recordings found" in run("batch", tmp_path / "empty", "--out", tmp_path / "out").stderr
    )
    data = _dataset(tmp_path / "data")
    (data / "pipeline.toml").write_text('axes = "-z,-x,y"\nscael = 0.3\n')
    with pytest.raises(BatchError, match=r"pipeline.toml:2: unknown option 'scael'"):
        discover(data)
    (data / "pipeline.toml").write_text('axes = "-z,-x,y"\nk = "four"\n')
    result = run("batch", data, "--out", tmp_path / "out")
    assert (
        result.returncode == 2
        and "pipeline.toml:2: option 'k' must be a whole number" in result.stderr
    )
    assert len(result.stderr.strip().splitlines()) == 1
    # a typo in a choice: refused before any work
    (data / "pipeline.toml").write_text('align = "databse"\n')
    result = run("batch", data, "--out", tmp_path / "out")
    assert (
        result.returncode == 2
        and "pipeline.toml:1: option 'align' must be one of database, none" in result.stderr
    )
    (data / "pipeline.toml").write_text('axes = "-z,-x,y"\nk = = 3\n')
    result = run("batch", data, "--out", tmp_path / "out")
    assert result.returncode == 2 and "line 2" in result.stderr and "pipeline.toml" in result.stderr


def test_refine_from_a_batch(tmp_path, database_path):
    data = _dataset(tmp_path / "data")
    run_batch(data, tmp_path / "out")
    result = run(
        "refine",
        "--from-batch",
        tmp_path / "out",
        "--out",
        tmp_path / "refined.npz",
        "--passes",
        "1",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["demonstrations"] == 3


def test_batch_removes_only_its_own_temporary_files_and_refuses_a_second_batch(
    tmp_path, database_path
):
    import fcntl

    data = _dataset(tmp_path / "data")
    out = tmp_path / "out"
    (out / "notes").mkdir(parents=True)
    mine = out / "notes" / ".draft.tmp"  # a user's file that happens to look temporary
    mine.write_text("keep me")
    stale = out / "p01" / "take1" / ".selection.json.abc123.tmp"  # what a killed batch leaves
    stale.parent.mkdir(parents=True)
    stale.write_text("{")
    run_batch(data, out)
    assert mine.read_text() == "keep me" and not stale.exists()
    with open(out / ".batch.lock", "w") as handle:  # another batch holds the folder
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        done = run("batch", data, "--out", out)
    assert done.returncode == 2 and "another batch is writing here" in done.stderr


def test_two_batches_read_together_whatever_their_rows(tmp_path, database_path):
    """One batch with an error row and one without share one schema: data tools read them as one
    table."""
    import polars as pl
    import pyarrow.dataset as ds

    good = _dataset(tmp_path / "good")
    (good / "p02" / "notes.csv").unlink()  # every row ok
    bad = _dataset(tmp_path / "bad")  # its notes.csv is an error row
    run_batch(good, tmp_path / "results-a")
    run_batch(bad, tmp_path / "results-b")
    a = pq.read_table(tmp_path / "results-a" / "results.parquet")
    b = pq.read_table(tmp_path / "results-b" / "results.parquet")
    assert a.schema == b.schema and str(a.schema.field("error").type) == "string"
    assert (
        a.column("status").to_pylist().count("error") == 0
        and b.column("status").to_pylist().count("error") == 1
    )
    together = ds.dataset(
        [str(tmp_path / f"results-{x}" / "results.parquet") for x in "ab"]
    ).to_table()
    assert together.num_rows == a.num_rows + b.num_rows
    frame = pl.scan_parquet(str(tmp_path / "results-*" / "results.parquet")).collect()
    assert frame.height == together.num_rows and frame.columns == a.schema.names
    assert_utc_times(tmp_path / "results-b" / "results.parquet", "processed_at")


@pytest.mark.parametrize("workers", ["1", pytest.param("2", marks=pytest.mark.slow)])
def test_ctrl_c_finishes_the_tables_prints_the_summary_and_exits_130(
    tmp_path, database_path, workers
):
    # 31 files: enough work that the signal lands mid-batch
    data = _dataset(tmp_path / "data", copies=10)
    out = tmp_path / "out"
    # Ctrl-C as a terminal delivers it: the batch starts with SIGINT at its default, even when this
    # test runs under a launcher that ignores it (a background job of a non-interactive shell
    # does).
    batch = subprocess.Popen(
        [*PIPELINE, "batch", str(data), "--out", str(out), "--workers", workers],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 60
    while not list(out.rglob("result.json")) and time.time() < deadline:
        time.sleep(0.05)
    batch.send_signal(signal.SIGINT)
    stdout, stderr = batch.communicate(timeout=60)
    assert batch.returncode == 130, stderr
    assert "interrupted" in stdout and "recordings" in stdout and "Traceback" not in stderr
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert 1 <= len(rows) < 31 and all(r["status"] in ("ok", "error") for r in rows)
    assert not [p for p in out.rglob("*.tmp")]
    # and a rerun finishes the rest, reusing what was done
    again = run("batch", data, "--out", out, "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["reused"] >= len(
        [r for r in rows if r["status"] == "ok"]
    )


def _process_that_kills_its_worker(job, database, out):
    """What the OOM killer does to a worker: SIGKILL, no goodbye. spiral_b always; spiral_c only the
    first time."""
    import os
    from pathlib import Path

    once = Path(out) / "spiral_c-killed-once"
    if "spiral_c" in job.path and not once.exists():
        once.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    if "spiral_b" in job.path:
        os.kill(os.getpid(), signal.SIGKILL)
    return _original_process(job, database, out)


def test_a_dead_worker_is_retried_once_then_its_recording_marked(
    tmp_path, database_path, monkeypatch
):
    import pipeline._batch as batch

    data = _dataset(tmp_path / "data")
    out = tmp_path / "out"
    # forked workers inherit it
    monkeypatch.setattr(batch, "process", _process_that_kills_its_worker)
    report = run_batch(data, out, workers=2)
    rows = {r["path"]: r for r in _rows(report)}
    assert rows["p01/spiral_a_0.csv"]["status"] == "ok"
    # died once, then done
    assert rows["p02/spiral_c_0.csv"]["status"] == "ok", rows["p02/spiral_c_0.csv"]["error"]
    assert (
        rows["p01/spiral_b_0.csv"]["status"] == "error"
        and "died twice" in rows["p01/spiral_b_0.csv"]["error"]
    )
    assert set(_table(out)) == set(rows) and (out / "spiral_c-killed-once").exists()


@pytest.mark.parametrize("damage", ["null", "[]", '{"row": 5}', "folder", "garbage"])
def test_a_damaged_result_is_redone_not_fatal(tmp_path, database_path, damage):
    data = _dataset(tmp_path / "data")
    out = tmp_path / "out"
    run_batch(data, out)
    result = out / "p01" / "spiral_a_0" / "result.json"
    result.unlink()
    if damage == "folder":
        result.mkdir()
    else:
        result.write_text(damage)
    report = run_batch(data, out)
    rows = {r["path"]: r for r in _rows(report)}
    # the other two reused; the damaged one processed again
    assert report.reused == 2 and len(rows) == 4
    if damage == "folder":  # not ours to delete: the row says why it cannot be written
        assert (
            rows["p01/spiral_a_0.csv"]["status"] == "error"
            and "result.json" in rows["p01/spiral_a_0.csv"]["error"]
        )
    else:
        assert (
            rows["p01/spiral_a_0.csv"]["status"] == "ok"
            and json.loads(result.read_text())["row"]["status"] == "ok"
        )


def test_a_manifest_row_naming_a_missing_file_is_an_input_error_row(tmp_path, database_path):
    (tmp_path / "m.csv").write_text(
        f'path,axes,scale\n{SAMPLES / "spiral_a.csv"},"-z,-x,y",0.333\ngone.csv,,\n'
    )
    report = run_batch(tmp_path / "m.csv", tmp_path / "out")
    rows = {r["path"]: r for r in _rows(report)}
    assert rows["gone.csv"]["status"] == "error" and "no such file" in rows["gone.csv"]["error"]
    assert "internal error" not in rows["gone.csv"]["error"]
    assert sum(r["status"] == "ok" for r in _rows(report)) == 1


def test_batch_paper_takes_the_paper_rules_where_the_config_is_silent(
    tmp_path, paper_database_path
):
    data = _dataset(tmp_path / "data", config=CONFIG + "k = 3\n")
    (data / "p02" / "notes.csv").unlink()
    result = run("batch", data, "--out", tmp_path / "out", "--paper", "--json")
    assert result.returncode == 0, result.stderr
    selection = json.loads((tmp_path / "out" / "p02" / "spiral_c_0" / "selection.json").read_text())
    assert (selection["topk"], selection["warp"], selection["k"]) == (
        "magnitude",
        None,
        3,
    )  # k: the config's
    assert selection["database"] == str(paper_database_path)


def test_a_batch_row_has_the_tables_columns_in_their_order():
    from dataclasses import fields

    from pipeline._batch_tables import BatchRow, results_schema

    names = ["lambda" if f.name == "lambda_" else f.name for f in fields(BatchRow)]
    assert names == results_schema().names
    row = BatchRow.from_dict(
        {
            "path": "a",
            "participant": None,
            "trial": None,
            "source": "a.csv",
            "folder": "a",
            "options": "{}",
            "lambda": 0.001,
            "status": "ok",
            "from_a_newer_version": 1,
        }
    )
    assert row.lambda_ == 0.001 and row.ok and row.to_dict()["lambda"] == 0.001
    assert BatchRow.from_dict(row.to_dict()) == row
    row.selected, row.warnings = [3, 1], ["poor fit"]
    as_json = row.to_dict()
    assert list(as_json) == names and as_json["selected"] == [3, 1]
    as_json["selected"].append(9)  # a copy, as asdict gives
    assert row.selected == [3, 1]
