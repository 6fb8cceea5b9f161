"""The pipeline command end to end: exit codes, stdout, files.

``run`` calls the command in this process, with stdout and stderr captured at the file
descriptors (so a native library's banner is caught as a subprocess would catch it);
``run_subprocess`` starts a real process, for what only a process shows: signals, a
pseudo-terminal, the environment read at start-up.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

import numpy as np
import pytest
import typer
from mcap_ros2.reader import read_ros2_messages

from tests.conftest import SAMPLES

PIPELINE = [sys.executable, "-m", "pipeline.cli"]


@dataclass
class Done:
    """What a finished command left: as ``subprocess.CompletedProcess`` has it."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str


def run(*args, cwd=None, env=None) -> Done:
    """Run ``pipeline ARGS`` in this process (a new process only when ``env`` is given)."""
    if env:
        return run_subprocess(*args, cwd=cwd, env=env)
    from pipeline import cli

    argv = [str(a) for a in args]
    with ExitStack() as stack:
        out, err = (stack.enter_context(tempfile.TemporaryFile()) for _ in range(2))
        code = _called(cli.main, argv, out, err, cwd)
        return Done(argv, code, *(_text(f) for f in (out, err)))


def run_subprocess(*args, cwd=None, env=None) -> Done:
    done = subprocess.run(
        [*PIPELINE, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=os.environ | (env or {}),
    )
    return Done(done.args, done.returncode, done.stdout, done.stderr)


def _text(file) -> str:
    file.seek(0)
    return file.read().decode("utf-8", errors="replace")


def _called(main, argv, out, err, cwd) -> int:
    with _process_state(argv, cwd), _descriptors(out, err):
        try:
            main()
        except SystemExit as exc:
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        return 0


@contextmanager
def _process_state(argv, cwd):
    """argv, the working directory, the SIGTERM handler and the logging set-up, restored
    afterwards."""
    saved_argv, saved_cwd = sys.argv, os.getcwd()
    saved_signal = signal.getsignal(signal.SIGTERM)
    root, notes = logging.getLogger(), logging.getLogger("pipeline.notes")
    saved_logging = root.handlers[:], root.level, notes.handlers[:], notes.level, notes.propagate
    sys.argv = ["pipeline", *argv]
    if cwd is not None:
        os.chdir(cwd)
    try:
        yield
    finally:
        sys.argv = saved_argv
        os.chdir(saved_cwd)
        signal.signal(signal.SIGTERM, saved_signal)
        root.handlers[:], root.level, notes.handlers[:], notes.level, notes.propagate = (
            saved_logging
        )


@contextmanager
def _descriptors(out, err):
    """fds 1 and 2, and sys.stdout and sys.stderr, point into ``out`` and ``err``."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved_fds, saved_streams = (os.dup(1), os.dup(2)), (sys.stdout, sys.stderr)
    os.dup2(out.fileno(), 1)
    os.dup2(err.fileno(), 2)
    try:
        with (
            open(1, "w", encoding="utf-8", buffering=1, closefd=False) as sys.stdout,
            open(2, "w", encoding="utf-8", buffering=1, closefd=False) as sys.stderr,
        ):
            yield
    finally:
        sys.stdout, sys.stderr = saved_streams
        for fd, saved in zip((1, 2), saved_fds, strict=True):
            os.dup2(saved, fd)
            os.close(saved)


def on_a_terminal(*args) -> tuple[int, str]:
    """Run the command under a pseudo-terminal, as from a shell: (exit code, everything it
    printed)."""
    import pty

    chunks = []

    def read(fd):
        data = os.read(fd, 4096)
        chunks.append(data)
        return data

    status = pty.spawn([*PIPELINE, *map(str, args)], read)
    return os.waitstatus_to_exitcode(status), b"".join(chunks).decode(errors="replace")


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("demo")
    result = run("demo", "--out", out, "--json")
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


def test_demo_writes_every_output(demo_dir):
    out, summary = demo_dir
    for name in (
        "demonstration.mcap",
        "selection.json",
        "selection.png",
        "playback.rrd",
        "joints.mcap",
    ):
        assert (out / name).stat().st_size > 0
    assert not list(out.glob(".*tmp"))  # nothing half-written left behind
    assert summary["max_joint_limit_violation_rad"] == 0.0
    assert summary["nnz"] >= len(summary["selected"])


def test_selection_json_holds_the_documented_fields(demo_dir):
    out, _ = demo_dir
    record = json.loads((out / "selection.json").read_text())
    for key in (
        "database",
        "database_sha256",
        "lambda",
        "x_star",
        "selected",
        "weights",
        "nnz",
        "objective",
        "relative_error",
        "relative_error_topk",
        "kkt_violation",
        "solve_ms",
        "demonstration",
        "reconstruction",
    ):
        assert key in record
    x = np.array(record["x_star"])
    assert np.count_nonzero(x) == record["nnz"] and len(x) == 96
    assert np.array(record["demonstration"]).shape == (200, 3)
    assert np.array(record["reconstruction"]).shape == (200, 3)
    # The defaults: the best four, refit, on a time warp; the paper's rule would keep x*'s own
    # weights.
    assert record["topk"] == "best" and record["keeps_rest"] is False and record["exact"] is True
    assert len(record["warp"]["demonstration_time_s"]) == 200 and len(record["weights"]) == 4


def test_joint_states_mcap_respects_limits(demo_dir, robot):
    out, _ = demo_dir
    messages = [
        m.ros_msg for m in read_ros2_messages(str(out / "joints.mcap"), topics=["/joint_states"])
    ]
    assert len(messages) > 100
    assert list(messages[0].name) == robot.joint_names
    q = np.array([m.position for m in messages])
    assert q.shape[1] == 25
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    assert np.ptp(q[:, robot.chain_indices], axis=0).max() > 0.05  # the arm moved


def test_rerun_recording_holds_robot_and_series(demo_dir):
    from rerun.chunk import RrdReader

    out, _ = demo_dir
    entities = {str(chunk.entity_path) for chunk in RrdReader(out / "playback.rrd").stream()}
    assert any(e.startswith("/robot/humanoid25/visual_geometries") for e in entities)
    for entity in (
        "/robot/joints/RElbowRoll",
        "/demonstration",
        "/reconstruction",
        "/preview",
        "/executed",
        "/hand",
        "/sticks/axis0",
        "/sticks/axis3",
        "/weights/w0",
    ):
        assert entity in entities, entity


def test_staged_commands_and_json_stdout(tmp_path, database_path):
    demo = tmp_path / "d.mcap"
    result = run(
        "ingest",
        SAMPLES / "spiral_b.csv",
        "--out",
        demo,
        "--axes=-z,-x,y",
        "--scale",
        "0.333",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    for key in ("frames", "rate_hz", "markers", "missing_fraction", "duration_s", "output"):
        assert key in info
    sel = tmp_path / "s.json"
    result = run("select", demo, "--out", sel, "--plot", tmp_path / "s.png", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["nnz"] > 0 and (tmp_path / "s.png").exists()
    result = run(
        "play",
        sel,
        "--input",
        SAMPLES / "sticks.csv",
        "--rrd",
        tmp_path / "p.rrd",
        "--mcap",
        tmp_path / "j.mcap",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)  # PyBullet's banner went to stderr, not here
    for key in ("samples", "hand_error_p95_m", "max_joint_limit_violation_rad", "rrd", "mcap"):
        assert key in report
    assert report["max_joint_limit_violation_rad"] == 0.0


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_lambda_path_and_refine_commands(tmp_path, demo_dir, database_path):
    out, _ = demo_dir
    demos = []
    for name in ("spiral_b", "spiral_c"):
        demos.append(tmp_path / f"{name}.mcap")
        assert (
            run(
                "ingest",
                SAMPLES / f"{name}.csv",
                "--out",
                demos[-1],
                "--axes=-z,-x,y",
                "--scale",
                "0.333",
            ).returncode
            == 0
        )
    sel = tmp_path / "s.json"
    result = run(
        "select",
        demos[0],
        "--out",
        sel,
        "--lambda-path",
        tmp_path / "path.png",
        "--method",
        "cvxpy",
    )
    assert result.returncode == 0, result.stderr
    path = json.loads(sel.read_text())["lambda_path"]
    assert (tmp_path / "path.png").stat().st_size > 10_000
    assert path[0]["nnz"] == 0 and path[-1]["nnz"] > 10 and any(r["lambda"] == 0.001 for r in path)

    refined = tmp_path / "refined.npz"
    result = run(
        "refine",
        *demos,
        "--held-out",
        out / "demonstration.mcap",
        "--out",
        refined,
        "--passes",
        "2",
        "--plot",
        tmp_path / "refine.png",
        "--freeze",
        "75",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for key in (
        "held_out_error_before",
        "held_out_error_after",
        "held_out",
        "atoms",
        "objective",
        "output",
    ):
        assert key in report
    assert report["atoms"][75]["status"] == "frozen" and report["atoms"][75]["moved_rms_m"] == 0.0
    assert report["training_error_after"] < report["training_error_before"]
    info = json.loads(run("database", "info", refined, "--json").stdout)
    assert info["n_bases"] == 96
    assert (
        run("select", demos[1], "--database", refined, "--out", tmp_path / "s2.json").returncode
        == 0
    )
    bad = run("refine", *demos, "--out", tmp_path / "x.npz", "--freeze", "7,x")
    assert bad.returncode == 2 and "--freeze" in bad.stderr and not (tmp_path / "x.npz").exists()


def test_database_commands(tmp_path):
    out = tmp_path / "db.npz"
    assert run("database", "build", "--out", out, "--samples", "50").returncode == 0
    info = run("database", "info", out, "--json")
    assert json.loads(info.stdout)["n_samples"] == 50
    assert run("database", "plot", out, "--out", tmp_path / "db.png").returncode == 0
    assert (tmp_path / "db.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "content,match",
    [
        (None, "no such file"),
        ("", "the file is empty"),
        (
            "time (s),A X,A Y,A Z\n" + "".join(f"{i * 0.01},1,x,3\n" for i in range(20)),
            ":2: column 'A Y'",
        ),
        (b"\x89PNG\x00\x00junk" * 20, "binary"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, content, match, database_path):
    source = tmp_path / "in.csv"
    if content is not None:
        source.write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / "out.mcap"
    result = run("ingest", source, "--out", out)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_help_and_version():
    assert run("-h").returncode == 0
    version = run("--version")
    assert version.returncode == 0 and version.stdout.startswith("spiralkit")


def test_progress_bars_work_on_a_terminal(tmp_path):
    """batch and refine under a pseudo-terminal: the bar draws on stderr and the results are
    written."""
    import shutil

    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(SAMPLES / "spiral_a.csv", data / "a.csv")
    (data / "pipeline.toml").write_text('axes = "-z,-x,y"\nscale = 0.333\n')

    code, text = on_a_terminal("batch", data, "--out", tmp_path / "out")
    assert code == 0, text
    assert (tmp_path / "out" / "results.parquet").is_file() and "recordings" in text
    code, text = on_a_terminal(
        "refine",
        tmp_path / "out" / "a" / "demonstration.mcap",
        "--passes",
        "2",
        "--out",
        tmp_path / "r.npz",
    )
    assert code == 0, text
    assert (tmp_path / "r.npz").is_file() and "refining" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["ingest", "no-such-file.csv", "--out", "o.mcap", "--align", "databse"],
            "'databse' is not one of",
        ),
        (
            ["ingest", "no-such-file.csv", "--out", "o.mcap", "--cutoff", "nan"],
            "--cutoff: must be finite",
        ),
        (
            ["ingest", "no-such-file.csv", "--out", "o.mcap", "--max-gap", "-1"],
            "--max-gap: must be >= 0",
        ),
        (
            ["ingest", "no-such-file.csv", "--out", "o.mcap", "--axes", "x,x,y"],
            "--axes: 'x,x,y' must name each",
        ),
        (
            ["select", "no-such-file.mcap", "--out", "o.json", "--lambda", "-1"],
            "--lambda: must be >= 0",
        ),
        (
            ["select", "no-such-file.mcap", "--out", "o.json", "-k", "0"],
            "-k: must be >= 1",
        ),  # as typed
        (["select", "no-such-file.mcap", "--out", "o.json", "--k", "0"], "--k: must be >= 1"),
        (["batch", "no-such-folder", "--out", "o", "--workers", "0"], "--workers"),
    ],
)
def test_a_bad_option_is_refused_in_one_line_before_any_file_is_read(tmp_path, args, message):
    done = run(*args, cwd=tmp_path)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    # no file was opened
    assert len(done.stderr.strip().splitlines()) == 1 and "no such" not in done.stderr
    assert not list(tmp_path.iterdir())


def test_every_table_option_is_a_cli_option_with_its_choices():
    from dictionary import SELECT_OPTIONS
    from ingest import INGEST_OPTIONS

    for command, table in (("ingest", INGEST_OPTIONS), ("select", SELECT_OPTIONS)):
        text = run(command, "-h", env={"COLUMNS": "200"}).stdout
        for option in table:
            assert option.flag in text, (command, option.flag)
            if option.allowed():
                assert "|".join(option.allowed()) in text


def test_an_output_that_is_an_input_is_refused_before_any_work(tmp_path, demo_dir):
    out, _ = demo_dir
    copy = tmp_path / "take.csv"
    copy.write_bytes((SAMPLES / "spiral_a.csv").read_bytes())
    before = copy.read_bytes()
    for args in (
        ["ingest", copy, "--out", copy],
        ["ingest", copy, "--out", tmp_path],
        ["refine", out / "demonstration.mcap", "--out", out / "demonstration.mcap"],
        [
            "play",
            out / "selection.json",
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            tmp_path / "s.mcap",
            "--rrd",
            tmp_path / "s.mcap",
        ],
    ):
        done = run(*args)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, (
            args,
            done.stderr,
        )
        assert any(
            m in done.stderr for m in ("would overwrite the input", "is a folder", "is also --mcap")
        )
    assert copy.read_bytes() == before and not (tmp_path / "s.mcap").exists()


def test_gain_zero_means_zero(tmp_path, demo_dir):
    out, _ = demo_dir
    done = run(
        "play",
        out / "selection.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "g.mcap",
        "--gain",
        "0",
        "--json",
    )
    assert done.returncode == 0 and json.loads(done.stdout)["settings"]["mapping"]["gain"] == 0.0


def test_top_level_help_is_for_users_and_completion_is_offered():
    text = run("-h", env={"COLUMNS": "200"}).stdout
    assert "gamepad interface for a humanoid's hand" in text and "thin typer" not in text
    assert "--install-completion" in text and "study" in text and "figures" in text


def test_help_on_a_terminal_shows_flags_without_a_type_and_panels_for_users():
    """Rich help, as a shell shows it: a flag takes no value, so no <bool>; the table options' panel
    is named for what they do."""
    import re

    code, text = on_a_terminal("select", "--help")
    plain = re.sub(r"\x1b\[[0-9;]*m", "", text)
    assert code == 0 and "--json" in plain and "--paper" in plain
    assert "<bool>" not in plain and "option table" not in plain and "Selection" in plain
    code, text = on_a_terminal("-h")
    assert code == 0 and "<bool>" not in re.sub(r"\x1b\[[0-9;]*m", "", text)


def _commands(group, path=()):
    """Every command's path under a click group (``("study", "plan")``, ...)."""
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            yield from _commands(command, (*path, name))
        else:
            yield (*path, name)


def test_no_help_shows_a_python_type_for_a_repeatable_or_flag_parameter():
    """``<path>``, not ``<list[Path]>``; a flag shows no ``<bool>``: every command's help."""
    from typer.testing import CliRunner

    from pipeline.cli import app

    group = typer.main.get_command(app)
    paths = list(_commands(group))
    assert ("study", "plan") in paths and ("refine",) in paths
    for path in paths:
        text = CliRunner().invoke(app, [*path, "--help"]).output
        assert "Usage:" in text, path
        assert "<list" not in text and "<bool>" not in text and "typing." not in text, path


def _log_times_and_encodings(path):
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        times = [message.log_time for _, _, message in reader.iter_messages(log_time_order=False)]
    return times, {c.message_encoding for c in summary.channels.values()}


def test_every_mcap_is_in_log_time_order_with_cdr_channels_only(demo_dir):
    out, _ = demo_dir
    for name in ("demonstration.mcap", "joints.mcap"):
        times, encodings = _log_times_and_encodings(out / name)
        assert times == sorted(times), name  # as written, across topics and chunks
        assert encodings == {"cdr"}, name  # the ros2 profile: CDR channels only
    from mcap_ros2.reader import read_ros2_messages

    markers = [
        m.log_time_ns
        for m in read_ros2_messages(str(out / "demonstration.mcap"), topics=["/mocap/markers"])
    ]
    hand = next(
        iter(read_ros2_messages(str(out / "demonstration.mcap"), topics=["/demonstration/hand"]))
    )
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in hand.ros_msg.poses]
    # one time base: the recording's
    assert markers[0] * 1e-9 < stamps[0] < stamps[-1] < markers[-1] * 1e-9
    executed = next(iter(read_ros2_messages(str(out / "joints.mcap"), topics=["/hand/executed"])))
    # a frame the robot has; absolute positions in it
    assert executed.ros_msg.header.frame_id == "torso"


def test_gamepad_watch_without_a_pad_is_refused():
    done = run("gamepad", "--watch", "1", env={"SDL_JOYSTICK_DEVICE": "/nonexistent"})
    if done.returncode == 0:
        pytest.skip("this machine has a gamepad attached")
    assert done.returncode == 2 and "no gamepad to watch" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_verbose_and_quiet_go_through_logging_and_never_touch_json(tmp_path):
    args = [
        "ingest",
        SAMPLES / "spiral_a.csv",
        "--axes=-z,-x,y",
        "--scale",
        "0.333",
        "--cutoff",
        "0.5",
        "--out",
        tmp_path / "d.mcap",
        "--json",
    ]
    plain, loud, quiet = run(*args), run("-v", *args), run("-q", *args)
    for done in (plain, loud, quiet):
        # stdout is the JSON alone
        assert done.returncode == 0 and json.loads(done.stdout)["frames"] > 400
    assert "warning: the 0.5 Hz filter" in plain.stderr and "INFO" not in plain.stderr
    assert "INFO ingest._ingest:" in loud.stderr and "435 frames" in loud.stderr
    assert "warning" not in quiet.stderr and "INFO" not in quiet.stderr


def test_ros_bag_tools_read_every_file_unchanged(demo_dir, tmp_path):
    """rosbags' AnyReader opens the demonstration and session MCAPs and decodes every message."""
    rosbags = pytest.importorskip("rosbags", reason="rosbags is in the dev extra")  # noqa: F841
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out, _ = demo_dir
    for name in ("demonstration.mcap", "joints.mcap"):
        with AnyReader([out / name], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            decoded = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()]
            assert len(decoded) > 100 and {c.msgtype for c in reader.connections} >= (
                {"nav_msgs/msg/Path"}
            )
        with open(out / name, "rb") as handle:
            summary = make_reader(handle).get_summary()
        assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values()), name


def test_the_session_carries_a_tf_tree_and_the_robot_description(demo_dir):
    """Foxglove's 3-D panel needs /robot_description and /tf: chaining /tf_static and /tf from the
    root to the hand's link lands where the robot's own forward kinematics puts the hand."""
    pytest.importorskip("rosbags", reason="rosbags is in the dev extra")
    import numpy as np
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from playback import HandChain, load_robot

    out, _ = demo_dir
    robot = load_robot()
    with AnyReader(
        [out / "joints.mcap"], default_typestore=get_typestore(Stores.ROS2_HUMBLE)
    ) as reader:
        found = {}
        for conn, _, raw in reader.messages():
            if (
                conn.topic in ("/tf", "/robot_description", "/joint_states")
                and conn.topic not in found
            ):
                found[conn.topic] = reader.deserialize(raw, conn.msgtype)
            elif conn.topic == "/tf" and "tf_late" not in found and len(found) == 3:
                found["tf_late"] = reader.deserialize(raw, conn.msgtype)
    assert found["/robot_description"].data == robot.urdf_text
    tf = found["/tf"]
    frames = {t.child_frame_id: t for t in tf.transforms}
    assert set(frames) == {j.child for j in robot.joints}

    def matrix(t):
        x, y, z, w = (
            t.transform.rotation.x,
            t.transform.rotation.y,
            t.transform.rotation.z,
            t.transform.rotation.w,
        )
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = (
            r,
            [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
        )
        return m

    pose = np.eye(4)
    # the humanoid has no fixed joints on this path
    for joint in robot.path_to(robot.end_effector_link):
        pose = pose @ matrix(frames[joint.child])
        assert frames[joint.child].header.frame_id == joint.parent
    hand = (pose @ np.append(robot.end_effector_offset, 1.0))[:3]
    q = np.array(found["/joint_states"].position)[robot.chain_indices]
    assert hand == pytest.approx(HandChain(robot).forward(q[None])[0], abs=1e-9)


def test_a_bare_command_prints_its_help_and_exits_0():
    for args in ([], ["database"]):
        done = run(*args)
        assert (
            done.returncode == 0 and done.stdout.startswith("Usage: pipeline") and done.stderr == ""
        )


def test_quiet_hides_the_progress_bar_and_flags_work_after_the_subcommand(tmp_path, database_path):
    ingest = ("ingest", SAMPLES / "spiral_a.csv", "--database", database_path, "--out")
    code, shown = on_a_terminal(*ingest, tmp_path / "a.mcap")
    assert code == 0 and "ingesting" in shown
    code, quiet = on_a_terminal(*ingest, tmp_path / "b.mcap", "-q")
    assert code == 0 and "ingesting" not in quiet and (tmp_path / "b.mcap").is_file()
    done = run(*ingest, tmp_path / "c.mcap", "-v")
    assert done.returncode == 0 and "INFO ingest" in done.stderr


def test_a_python_caller_is_told_the_parameter_and_the_command_line_the_flag(tmp_path):
    """The library names an option as Python passes it; the CLI names the flag the user typed."""
    from ingest import IngestError, IngestOptions, ingest_file

    with pytest.raises(IngestError) as caught:
        ingest_file(
            SAMPLES / "spiral_a.csv", IngestOptions(marker="nope", axes="-z,-x,y", scale=0.333)
        )
    assert "`marker`" in str(caught.value) and "--marker" not in str(caught.value)
    done = run("ingest", SAMPLES / "spiral_a.csv", "--out", tmp_path / "d.mcap", "--marker", "nope")
    assert done.returncode == 2 and "--marker centroid" in done.stderr and "`" not in done.stderr, (
        done.stderr
    )
