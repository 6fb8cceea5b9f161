"""Sessions as a LeRobot dataset (format v3.0): one episode per session MCAP, one frame per control
tick.

Layout, as LeRobot's ``LeRobotDataset`` reads it (no video):

* ``meta/info.json``: the format version, fps, counts, file patterns and features;
* ``meta/stats.json``: min, max, mean, std and count of every feature over all frames;
* ``meta/tasks.parquet``: the tasks (index) and their ``task_index``;
* ``meta/episodes/chunk-000/file-000.parquet``: per episode its tasks, length, where its frames are
  and its own stats (``stats/<feature>/<stat>``);
* ``data/chunk-000/file-000.parquet``: the frames.

Per frame (the loop's tick, ``settings.loop_hz``): ``observation.state``, the measured joints (the
robot's own ``/robot/joint_states`` where a real robot was commanded, else the simulated
``/joint_states``), ``action``, the commanded joints (the ``/joint_trajectory`` under way, else the
last commanded posture), ``observation.sticks`` (the four axes), ``observation.hand`` (the hand's
position in the root frame, by forward kinematics of the measured joints), and LeRobot's
``timestamp``, ``frame_index``, ``episode_index``, ``index`` and ``task_index``. The task is the
interface and, for a study, its target.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

import numpy as np

from dictionary import write_atomic
from pipeline._errors import BatchError

CODEBASE_VERSION = "v3.0"
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
STICKS = ["left_x", "left_y", "right_x", "right_y"]


@dataclass
class Episode:
    """One session's frames, as arrays of shape (n_frames, ...)."""

    source: Path
    task: str
    time_s: np.ndarray
    state: np.ndarray
    action: np.ndarray
    sticks: np.ndarray
    hand: np.ndarray
    joint_names: list[str]
    fps: float
    robot: str


def session_files(paths: list[Path]) -> list[Path]:
    """The session MCAPs named, or found in the folders named (a study's ``session-N.mcap``, a
    demo's ``joints.mcap``), in order; BatchError when there is none."""
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found += sorted({*path.rglob("session-*.mcap"), *path.rglob("joints.mcap")})
        elif path.is_file():
            found.append(path)
        else:
            raise BatchError(f"{path}: no such file or folder")
    if not found:
        raise BatchError(
            f"no session MCAP in {', '.join(map(str, paths))}",
            hint="name session MCAPs, or study folders holding session-N.mcap",
        )
    return list(dict.fromkeys(found))


def read_episode(path: Path) -> Episode:
    """A session MCAP's ticks as one episode."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics: dict[str, list] = {
        "/joint_states": [],
        "/robot/joint_states": [],
        "/joy": [],
        "/joint_trajectory": [],
    }
    try:
        with open(path, "rb") as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            meta = {
                m.name: {k: json.loads(v) for k, v in m.metadata.items()}
                for m in reader.iter_metadata()
            }
            for _, channel, message, decoded in reader.iter_decoded_messages(topics=list(topics)):
                topics[channel.topic].append((message.log_time * 1e-9, decoded))
    # mcap and its decoders raise unrelated types on a file that is not a session
    except Exception as exc:
        raise BatchError(f"{path}: not a readable session MCAP ({exc})") from None
    if "settings" not in meta or not topics["/joy"] or not topics["/joint_states"]:
        raise BatchError(
            f"{path}: not a session MCAP (no settings, /joy or /joint_states)",
            hint="export what 'pipeline play' or 'pipeline study' wrote",
        )
    return _episode(path, meta, topics)


def _episode(path: Path, meta: dict, topics: dict) -> Episode:
    settings = meta["settings"]
    ticks = np.array([t for t, _ in topics["/joy"]])
    names = list(topics["/joint_states"][0][1].name)
    measured = topics["/robot/joint_states"] or topics["/joint_states"]
    state = _sampled(
        ticks, np.array([t for t, _ in measured]), np.array([m.position for _, m in measured])
    )
    action = _commanded(ticks, topics["/joint_trajectory"], state)
    sticks = np.array([m.axes[:4] for _, m in topics["/joy"]], dtype=float)
    robot = _robot(meta)
    study = settings.get("study") or {}  # a study's session names the interface the person used
    task = f"{study.get('interface', settings.get('interface', 'spiral'))} interface"
    if settings.get("target"):
        task += f", target {settings['target']}"
    return Episode(
        path,
        task,
        ticks - ticks[0],
        state,
        action,
        sticks,
        _hand(robot, state),
        names,
        float(settings.get("loop_hz", 1.0 / np.median(np.diff(ticks)))),
        robot.name,
    )


def _sampled(at: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (n, m) at times, each column linearly interpolated at ``at`` (held beyond the
    ends)."""
    return np.stack([np.interp(at, times, values[:, j]) for j in range(values.shape[1])], axis=1)


def _commanded(ticks: np.ndarray, trajectories: list, state: np.ndarray) -> np.ndarray:
    """The posture commanded at each tick: the latest trajectory begun, followed in time and held at
    its end (np.interp holds the last point); the state itself until the first."""
    action = state.copy()
    order = sorted(trajectories, key=lambda started: started[0])
    for start, message in order:
        times = start + np.array(
            [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in message.points]
        )
        positions = np.array([p.positions for p in message.points])
        after = ticks >= start - 1e-9  # a later trajectory overrides this one from its own start
        action[after] = _sampled(ticks[after], times, positions)
    return action


def _robot(meta: dict):
    from playback import Robot

    if "robot" not in meta:
        raise BatchError(
            "a session MCAP without its robot metadata", hint="export what 'pipeline play' wrote"
        )
    return Robot.from_metadata(meta["robot"])


def _hand(robot, state: np.ndarray) -> np.ndarray:
    from playback import HandChain

    return HandChain(robot).forward(state[:, robot.chain_indices])


class Feature(TypedDict):
    """One column of a LeRobot dataset, as ``info.json`` describes it."""

    dtype: str
    shape: list[int]
    names: list[str] | None


class LeRobotInfo(TypedDict):
    """A LeRobot v3.0 dataset's ``meta/info.json``."""

    codebase_version: str
    robot_type: str
    total_episodes: int
    total_frames: int
    total_tasks: int
    chunks_size: int
    data_files_size_in_mb: int
    video_files_size_in_mb: int
    fps: int
    splits: dict[str, str]
    data_path: str
    video_path: str | None
    features: dict[str, Feature]


def export_lerobot(
    paths: list[Path], out: Path, *, progress=lambda done, total: None
) -> LeRobotInfo:
    """Write the sessions in ``paths`` as a LeRobot v3.0 dataset in ``out``; returns its
    info.json."""
    files = session_files(paths)
    episodes = []
    for n, path in enumerate(files):
        episodes.append(read_episode(path))
        progress(n + 1, len(files))
    _check_compatible(episodes)
    tasks = list(dict.fromkeys(e.task for e in episodes))
    frames = _frames(episodes, tasks)
    features = _features(episodes[0])
    info = _info(episodes, tasks, features)
    out.mkdir(parents=True, exist_ok=True)
    _write_parquet(out / DATA_FILE, frames)
    _write_parquet(out / EPISODES_FILE, _episode_rows(episodes, frames))
    _write_parquet(out / "meta/tasks.parquet", _tasks_table(tasks))
    _write_json(out / "meta/stats.json", _stats(frames))
    _write_json(out / "meta/info.json", info)
    return info


def _check_compatible(episodes: list[Episode]) -> None:
    first = episodes[0]
    for e in episodes[1:]:
        if e.joint_names != first.joint_names or abs(e.fps - first.fps) > 1e-9:
            raise BatchError(
                f"{e.source}: other joints or rate than {first.source}",
                hint="one dataset holds sessions of one robot at one loop rate",
            )


def _frames(episodes: list[Episode], tasks: list[str]) -> dict[str, np.ndarray]:
    lengths = [len(e.time_s) for e in episodes]
    return {
        "observation.state": np.concatenate([e.state for e in episodes]).astype(np.float32),
        "action": np.concatenate([e.action for e in episodes]).astype(np.float32),
        "observation.sticks": np.concatenate([e.sticks for e in episodes]).astype(np.float32),
        "observation.hand": np.concatenate([e.hand for e in episodes]).astype(np.float32),
        "timestamp": np.concatenate([e.time_s for e in episodes]).astype(np.float32),
        "frame_index": np.concatenate([np.arange(n) for n in lengths]).astype(np.int64),
        "episode_index": np.repeat(np.arange(len(episodes)), lengths).astype(np.int64),
        "index": np.arange(sum(lengths), dtype=np.int64),
        "task_index": np.repeat([tasks.index(e.task) for e in episodes], lengths).astype(np.int64),
    }


def _features(first: Episode) -> dict[str, Feature]:
    joints: Feature = {
        "dtype": "float32",
        "shape": [len(first.joint_names)],
        "names": list(first.joint_names),
    }
    features: dict[str, Feature] = {
        "observation.state": joints,
        "action": {**joints},
        "observation.sticks": {"dtype": "float32", "shape": [4], "names": list(STICKS)},
        "observation.hand": {"dtype": "float32", "shape": [3], "names": ["x", "y", "z"]},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    }
    for name in ("frame_index", "episode_index", "index", "task_index"):
        features[name] = {"dtype": "int64", "shape": [1], "names": None}
    return features


def _info(episodes: list[Episode], tasks: list[str], features: dict[str, Feature]) -> LeRobotInfo:
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": episodes[0].robot,
        "total_episodes": len(episodes),
        "total_frames": int(sum(len(e.time_s) for e in episodes)),
        "total_tasks": len(tasks),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": int(round(episodes[0].fps)),
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
    }


def _stats_of(values: np.ndarray) -> dict[str, list]:
    column = values.reshape(len(values), -1).astype(np.float64)
    return {
        "min": column.min(axis=0).tolist(),
        "max": column.max(axis=0).tolist(),
        "mean": column.mean(axis=0).tolist(),
        "std": column.std(axis=0).tolist(),
        "count": [len(column)],
    }


def _stats(frames: dict[str, np.ndarray]) -> dict[str, dict[str, list]]:
    return {name: _stats_of(values) for name, values in frames.items()}


def _episode_rows(episodes: list[Episode], frames: dict[str, np.ndarray]) -> dict[str, list]:
    rows: dict[str, list] = {
        "episode_index": [],
        "tasks": [],
        "length": [],
        "data/chunk_index": [],
        "data/file_index": [],
        "dataset_from_index": [],
        "dataset_to_index": [],
        "meta/episodes/chunk_index": [],
        "meta/episodes/file_index": [],
    }
    start = 0
    for n, e in enumerate(episodes):
        length = len(e.time_s)
        for key, value in (
            ("episode_index", n),
            ("tasks", [e.task]),
            ("length", length),
            ("data/chunk_index", 0),
            ("data/file_index", 0),
            ("dataset_from_index", start),
            ("dataset_to_index", start + length),
            ("meta/episodes/chunk_index", 0),
            ("meta/episodes/file_index", 0),
        ):
            rows[key].append(value)
        for name, values in frames.items():
            for stat, value in _stats_of(values[start : start + length]).items():
                rows.setdefault(f"stats/{name}/{stat}", []).append(value)
        start += length
    return rows


def _tasks_table(tasks: list[str]):
    """tasks.parquet as pandas writes a frame indexed by task: LeRobot reads the task from the
    index."""
    import pyarrow as pa

    pandas = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    table = pa.table(
        {
            "task_index": pa.array(range(len(tasks)), pa.int64()),
            "task": pa.array(tasks, pa.string()),
        }
    )
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas).encode()})


def _arrow(values):
    import pyarrow as pa

    if isinstance(values, np.ndarray) and values.ndim == 2:
        return pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), values.shape[1])
    return pa.array(values)


def _write_parquet(path: Path, columns) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = (
        columns
        if isinstance(columns, pa.Table)
        else pa.table({k: _arrow(v) for k, v in columns.items()})
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda handle: pq.write_table(table, handle))


def _write_json(path: Path, value: Mapping[str, object]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda handle: handle.write((json.dumps(value, indent=2) + "\n").encode()))
