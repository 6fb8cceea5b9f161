"""pipeline export lerobot: sessions as a LeRobot dataset, checked against the session MCAPs."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap_ros2.reader import read_ros2_messages

from tests.test_cli import run

LEROBOT_PYTHON = Path(
    os.environ.get("LEROBOT_PYTHON", Path(__file__).parents[1] / ".venv-lerobot/bin/python")
)


@pytest.fixture(scope="module")
def study(tmp_path_factory, database):
    """A counterbalanced model participant: a spiral session and a direct one."""
    out = tmp_path_factory.mktemp("export")
    assert run("demo", "--out", out / "demo").returncode == 0
    done = run(
        "study",
        out / "demo" / "selection.json",
        "--operator",
        "model:1",
        "--target",
        "modulated:1",
        "--interface",
        "counterbalanced",
        "--participant",
        "P01",
        "--trials",
        "2",
        "--out",
        out / "P01",
    )
    assert done.returncode == 0, done.stderr
    return out


def _ticks(mcap: Path) -> tuple[np.ndarray, np.ndarray]:
    joy = list(read_ros2_messages(str(mcap), topics=["/joy"]))
    return np.array([m.log_time_ns * 1e-9 for m in joy]), np.array(
        [m.ros_msg.axes[:4] for m in joy]
    )


def test_a_study_exports_one_episode_per_session_with_its_ticks(study, tmp_path):
    done = run("export", "lerobot", study / "P01", "--out", tmp_path / "ds", "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads((tmp_path / "ds" / "meta" / "info.json").read_text())
    sessions = sorted((study / "P01").rglob("session-*.mcap"))
    assert json.loads(done.stdout)["total_episodes"] == info["total_episodes"] == len(sessions) == 2
    frames = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet")
    episodes = pq.read_table(
        tmp_path / "ds" / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    )
    assert info["total_frames"] == frames.num_rows == sum(len(_ticks(s)[0]) for s in sessions)
    tasks = [t[0] for t in episodes.column("tasks").to_pylist()]
    assert {t.split(",")[0] for t in tasks} == {"spiral interface", "direct interface"}
    assert all("target modulated:1" in t for t in tasks)
    for n, session in enumerate(sessions):
        times, sticks = _ticks(session)
        mine = frames.filter(np.array(frames.column("episode_index")) == n)
        np.testing.assert_allclose(
            np.array(mine.column("observation.sticks").to_pylist()), sticks, atol=1e-6
        )
        np.testing.assert_allclose(mine.column("timestamp").to_numpy(), times - times[0], atol=1e-5)
        states = list(read_ros2_messages(str(session), topics=["/joint_states"]))
        q = np.array([m.ros_msg.position for m in states])
        t = np.array([m.log_time_ns * 1e-9 for m in states])
        expected = np.stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])], axis=1)
        np.testing.assert_allclose(
            np.array(mine.column("observation.state").to_pylist()), expected, atol=1e-6
        )
    stats = json.loads((tmp_path / "ds" / "meta" / "stats.json").read_text())
    assert stats["observation.state"]["count"] == [frames.num_rows]


def test_export_refuses_what_it_cannot_use_in_one_line(study, tmp_path):
    (tmp_path / "f").write_text("x")
    for args, message in (
        (["export", "lerobot", tmp_path / "nothing", "--out", tmp_path / "o"], "no such file"),
        (["export", "lerobot", study / "P01", "--out", tmp_path / "f"], "is a file"),
        (["export", "lerobot", tmp_path / "f", "--out", tmp_path / "o"], "not a readable"),
    ):
        done = run(*args)
        assert (
            done.returncode == 2
            and message in done.stderr
            and len(done.stderr.strip().splitlines()) == 1
        )


@pytest.mark.slow  # LeRobot's own reader, in its own environment (torch): make lerobot-env
def test_lerobots_own_dataset_class_reads_the_export(study, tmp_path):
    if not LEROBOT_PYTHON.is_file():
        pytest.skip(f"no LeRobot environment at {LEROBOT_PYTHON}: make lerobot-env")
    assert run("export", "lerobot", study / "P01", "--out", tmp_path / "ds").returncode == 0
    loaded = subprocess.run(
        [
            str(LEROBOT_PYTHON),
            str(Path(__file__).parent / "lerobot" / "load.py"),
            str(tmp_path / "ds"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    read = json.loads(loaded.stdout)
    sessions = sorted((study / "P01").rglob("session-*.mcap"))
    assert read["episodes"] == len(sessions) and read["fps"] == 100
    frames = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet")
    assert read["frames"] == frames.num_rows
    for key in ("observation.state", "action", "observation.sticks", "observation.hand"):
        np.testing.assert_allclose(
            np.array(read[key]), np.array(frames.column(key).to_pylist()), atol=1e-6
        )
    for n, session in enumerate(sessions):
        times, sticks = _ticks(session)
        mask = np.array(read["episode_index"]) == n
        np.testing.assert_allclose(np.array(read["observation.sticks"])[mask], sticks, atol=1e-6)
        assert len(set(np.array(read["tasks"])[mask])) == 1
