"""The interface: SDL's virtual pad through the real gamepad code, mappings, safety, exports,
replay."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from playback import (
    DrivenGamepad,
    Gamepad,
    Mapping,
    PlaybackError,
    RecordingPad,
    ScriptedSticks,
    WeightModulator,
    load_robot,
    play,
)
from tests.conftest import SAMPLES

pygame = pytest.importorskip("pygame", reason="pygame (SDL) is in the dev extra")


@pytest.fixture
def virtual():
    from playback import VirtualGamepad

    pad = VirtualGamepad()
    yield pad
    pad.detach()


def test_the_gamepad_reads_sdls_virtual_pad(virtual):
    with Gamepad(index=virtual.index) as pad:
        virtual.set_axes([0.5, -1.0, 0.0, 0.25])
        virtual.set_button("execute", True)
        state = pad.read(0.0)
        assert state.connected and state.axes == pytest.approx([0.5, -1.0, 0.0, 0.25], abs=1e-4)
        assert state.buttons["execute"] and not state.buttons["reset"]
        virtual.detach()
        gone = pad.read(0.01)
        assert not gone.connected and np.isnan(gone.axes).all()


def test_mappings():
    bases, weights, rest = np.ones((2, 5, 3)), np.array([0.4, -0.2]), np.zeros((5, 3))
    absolute = WeightModulator(bases, weights, rest, Mapping(gain=0.5, deadzone=0.1))
    # inside the dead zone
    assert absolute.weights_for([0.05, -0.05, 0, 0]) == pytest.approx(weights)
    assert absolute.weights_for([1.0, -1.0, 0, 0]) == pytest.approx([0.6, -0.3])
    rate = WeightModulator(
        bases, weights, rest, Mapping(mode="rate", gain=1.0, deadzone=0.0, clamp=0.5)
    )
    for _ in range(50):
        # integrates: +|x*| per second at full deflection
        x = rate.weights_for([1.0, 0.0, 0, 0], dt=0.01)
    assert x == pytest.approx([0.6, -0.2])  # clamped at x* + 0.5 |x*|
    assert rate.weights_for([np.nan, 0, 0, 0], dt=0.01) == pytest.approx(x)  # no reading: hold
    rate.reset()
    assert rate.current == pytest.approx(weights)
    with pytest.raises(PlaybackError, match="mode"):
        Mapping(mode="joystick")


def _scene(demo_dir):
    from pipeline import read_selection, scene_from_selection

    out, _ = demo_dir
    return scene_from_selection(read_selection(out / "selection.json"))


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory, database):
    from tests.test_cli import run

    out = tmp_path_factory.mktemp("demo")
    assert run("demo", "--out", out).returncode == 0
    return out, None


def _limits_hold(mcap, robot):
    states = [m.ros_msg for m in read_ros2_messages(str(mcap), topics=["/joint_states"])]
    q = np.array([s.position for s in states])
    v = np.array([s.velocity for s in states])
    assert list(states[0].name) == robot.joint_names and len(robot.joint_names) == 25
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    assert np.all(np.abs(v) <= robot.velocity_limits * 1.05)
    return states


# real time: run alone (make test-slow), so the session and its planner have the two cores
@pytest.mark.slow
def test_a_live_session_on_the_virtual_pad_records_and_replays_exactly(tmp_path, virtual, demo_dir):
    robot = load_robot()

    def script(t):  # sweep the sticks, press execute at 0.5 s
        return [0.9 * np.sin(3 * t), -0.5, np.cos(2 * t), 0.3], 0.5 <= t < 0.6

    # The promise is an exact replay of a session whose plans came in time (within the 0.4 s ease-
    # in). On a
    # busy machine a plan can be late, the robot waits and the session says so (late_plan_ticks):
    # such a
    # session is run again, a few times at most.
    for _ in range(5):
        with RecordingPad(DrivenGamepad(virtual, script), tmp_path / "session.csv") as pad:
            live = play(
                robot,
                _scene(demo_dir),
                pad,
                rrd=tmp_path / "live.rrd",
                mcap=tmp_path / "live.mcap",
                duration_s=1.5,
            )
        if live.late_plan_ticks == 0:
            break
    assert live.n_executions == 1 and live.interrupted is False and live.ticks == 151, live
    # a paced session measures its gaps
    assert live.tick_gap_ms_max is not None and live.stalls is not None
    _limits_hold(tmp_path / "live.mcap", robot)
    if live.late_plan_ticks:  # the robot waited, and the session said so: nothing exact to replay
        pytest.skip(
            f"the plans of 5 sessions all came late on this machine (the last by "
            f"{live.late_plan_ticks} ticks): an exact replay is promised for on-time sessions; "
            "planning time is measured by benchmarks/bench_live.py"
        )
    with ScriptedSticks(tmp_path / "session.csv") as pad:
        replay = play(
            robot, _scene(demo_dir), pad, rrd=tmp_path / "r.rrd", mcap=tmp_path / "r.mcap"
        )
    assert replay.n_executions == 1
    a = [
        m.ros_msg.position
        for m in read_ros2_messages(str(tmp_path / "live.mcap"), topics=["/joint_states"])
    ]
    b = [
        m.ros_msg.position
        for m in read_ros2_messages(str(tmp_path / "r.mcap"), topics=["/joint_states"])
    ]
    assert np.allclose(np.array(a), np.array(b), atol=1e-9)


def test_full_fast_deflection_keeps_every_limit(tmp_path, demo_dir):
    t = np.arange(0, 6.0, 0.01)
    square = np.sign(np.sin(2 * np.pi * 7 * t))  # full deflection, flipping 14 times a second
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    rows += [
        f"{ti:.2f},{s:.0f},{-s:.0f},{s:.0f},{-s:.0f},"
        f"{int(abs(ti - 1.0) < 0.02 or abs(ti - 4.0) < 0.02)}"
        for ti, s in zip(t, square, strict=True)
    ]
    (tmp_path / "wild.csv").write_text("\n".join(rows) + "\n")
    robot = load_robot()
    with ScriptedSticks(tmp_path / "wild.csv") as pad:
        report = play(
            robot,
            _scene(demo_dir),
            pad,
            rrd=tmp_path / "w.rrd",
            mcap=tmp_path / "w.mcap",
            mapping=Mapping(gain=1.0, clamp=2.0),
            csv=tmp_path / "w.csv",
        )
    assert report.n_executions == 2 and report.max_joint_limit_violation_rad == 0.0
    _limits_hold(tmp_path / "w.mcap", robot)
    trajectories = [
        m.ros_msg
        for m in read_ros2_messages(str(tmp_path / "w.mcap"), topics=["/joint_trajectory"])
    ]
    assert len(trajectories) == 2 and list(trajectories[0].joint_names) == robot.joint_names
    q = np.array([p.positions for p in trajectories[0].points])
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    joy = [m.ros_msg for m in read_ros2_messages(str(tmp_path / "w.mcap"), topics=["/joy"])]
    assert (
        len(joy) == report.ticks and len(joy[0].buttons) == 21 and joy[0].header.frame_id == "joy"
    )
    assert joy[100].buttons[0] == 1 and sum(joy[100].buttons) == 1  # execute is A, SDL's button 0
    assert len(report.executions[0].ik_error_m) == 200  # per sample of y~
    # Rerun's own MCAP loader reads the session: joint states, trajectories, joy and the Foxglove
    # hand path.
    import shutil
    import subprocess

    rerun = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    done = subprocess.run(
        [rerun, "mcap", "convert", str(tmp_path / "w.mcap"), "-o", str(tmp_path / "w2.rrd")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    from rerun.chunk import RrdReader

    entities = {c.entity_path for c in RrdReader(str(tmp_path / "w2.rrd")).stream()}
    assert {"/joint_states", "/joint_trajectory", "/joy", "/hand/executed"} <= entities
    rows = (tmp_path / "w.csv").read_text().splitlines()
    assert rows[0].startswith("movement,time_s,HeadYaw") and len(rows) == 1 + sum(
        len(t.points) for t in trajectories
    )


def test_a_pad_that_goes_away_holds_the_robot_still(tmp_path, demo_dir):
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute,connected"]
    for i in range(200):
        ti = i * 0.01
        away = 0.5 <= ti < 1.5
        axes = "nan,nan,nan,nan" if away else "0.5,0.5,0.5,0.5"
        rows.append(f"{ti:.2f},{axes},{int(abs(ti - 1.0) < 0.02)},{int(not away)}")
    (tmp_path / "away.csv").write_text("\n".join(rows) + "\n")
    with ScriptedSticks(tmp_path / "away.csv") as pad:
        report = play(
            load_robot(), _scene(demo_dir), pad, rrd=tmp_path / "a.rrd", mcap=tmp_path / "a.mcap"
        )
    # execute pressed while away: ignored
    assert report.n_executions == 0 and report.held_ticks == 100
    joy = [m.ros_msg for m in read_ros2_messages(str(tmp_path / "a.mcap"), topics=["/joy"])]
    assert joy[60].axes == pytest.approx([0.0] * 6)  # away: no reading
    # ROS joy: left and up positive
    assert joy[20].axes[:4] == pytest.approx([-0.5, 0.5, -0.5, 0.5])


def test_ctrl_c_still_closes_every_file(tmp_path, demo_dir):
    class Interrupting(ScriptedSticks):
        def read(self, t):
            if t >= 1.0:
                raise KeyboardInterrupt
            return super().read(t)

    with Interrupting(SAMPLES / "sticks.csv") as pad:
        report = play(
            load_robot(), _scene(demo_dir), pad, rrd=tmp_path / "c.rrd", mcap=tmp_path / "c.mcap"
        )
    assert report.interrupted is True and report.ticks == 100
    from rerun.chunk import RrdReader

    assert any(
        c.entity_path.startswith("/robot") for c in RrdReader(str(tmp_path / "c.rrd")).stream()
    )
    assert len(list(read_ros2_messages(str(tmp_path / "c.mcap"), topics=["/joint_states"]))) > 0
    assert not list(tmp_path.glob(".*.tmp"))


def test_session_settings_travel_with_the_recording(tmp_path, demo_dir):
    from mcap.reader import make_reader

    with ScriptedSticks(SAMPLES / "sticks.csv") as pad:
        play(
            load_robot(),
            _scene(demo_dir),
            pad,
            rrd=tmp_path / "s.rrd",
            mcap=tmp_path / "s.mcap",
            mapping=Mapping(mode="rate", gain=(0.5, 0.4, 0.3, 0.2)),
        )
    with open(tmp_path / "s.mcap", "rb") as handle:
        meta = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
    assert json.loads(meta["settings"]["mapping"]) == {
        "mode": "rate",
        "gain": [0.5, 0.4, 0.3, 0.2],
        "deadzone": 0.05,
        "clamp": 1.0,
    }


def test_the_direct_interface_logs_the_same_signals(tmp_path, demo_dir):
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    from playback import direct_velocity, play_direct

    # right stick up: forward
    assert direct_velocity([0, 0, 0, 1.0], 0.1) == pytest.approx([0.1, 0, 0])
    # left stick: right and up
    assert direct_velocity([1.0, 1.0, 0, 0], 0.1) == pytest.approx([0, -0.1, 0.1])
    rows = ["time_s,axis0,axis1,axis2,axis3"] + [f"{i * 0.01:.2f},0,0.5,0,1" for i in range(150)]
    (tmp_path / "push.csv").write_text("\n".join(rows) + "\n")
    robot = load_robot()
    with ScriptedSticks(tmp_path / "push.csv") as pad:
        report = play_direct(
            robot, pad, rrd=tmp_path / "d.rrd", mcap=tmp_path / "d.mcap", scene=_scene(demo_dir)
        )
    assert report.max_joint_limit_violation_rad == 0.0 and report.ticks == 150
    _limits_hold(tmp_path / "d.mcap", robot)
    with open(tmp_path / "d.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert {c.topic for c in summary.channels.values()} == {
        "/joint_states",
        "/joint_trajectory",
        "/joy",
        "/hand/executed",
        "/tf",
        "/robot_description",
        "/demonstration",
        "/reconstruction",
        "/hand/preview",
    }  # what the viewer shows, as paths
    entities = {c.entity_path for c in RrdReader(str(tmp_path / "d.rrd")).stream()}
    assert {"/sticks/axis0", "/hand", "/executed", "/preview", "/demonstration"} <= entities
    assert any(e.startswith("/robot/joints/") for e in entities)
    hand = [
        m.ros_msg for m in read_ros2_messages(str(tmp_path / "d.mcap"), topics=["/joint_states"])
    ]
    assert len(hand) > 100


def test_review_summarises_without_a_viewer(demo_dir):
    from tests.test_cli import run

    out, _ = demo_dir
    rrd = json.loads(run("review", out / "playback.rrd", "--json").stdout)
    assert rrd["kind"] == "rrd" and rrd["animated_joints"] == 25 and rrd["executed_movements"] == 2
    assert rrd["time_range_s"][1] > 5.0 and rrd["entities"]["/sticks/axis0"] > 500
    mcap = json.loads(run("review", out / "joints.mcap", "--json").stdout)
    assert mcap["topics"]["/joint_states"]["messages"] > 500 and mcap["executed_movements"] == 2
    assert mcap["limit_margins_rad"]["smallest"] >= 0 and mcap["report"]["hand_error_p95_m"] < 2e-3
    text = run("review", out / "joints.mcap", "--summary")
    assert text.returncode == 0 and "closest to a joint limit" in text.stdout
    bad = run("review", out / "selection.json")
    assert bad.returncode == 2 and "review takes a .rrd or .mcap" in bad.stderr


def test_gamepad_listing_and_play_input_gamepad(tmp_path, virtual, demo_dir, monkeypatch, capsys):
    from pipeline import play_selection
    from pipeline.cli import main
    from playback import list_gamepads

    assert any(p["name"] == "Virtual Controller" and p["game_controller"] for p in list_gamepads())
    monkeypatch.setattr(sys, "argv", ["pipeline", "gamepad", "--json"])
    with pytest.raises(SystemExit) as done:
        main()
    assert done.value.code == 0
    listed = json.loads(capsys.readouterr().out)["gamepads"]
    assert any(p["index"] == virtual.index for p in listed)
    out, _ = demo_dir
    virtual.set_axes([1.0, 0.0, 0.0, 0.0])
    report = play_selection(
        out / "selection.json",
        "gamepad",
        rrd=tmp_path / "g.rrd",
        mcap=tmp_path / "g.mcap",
        record=tmp_path / "g.csv",
        duration_s=0.3,
    )
    assert report.ticks == 31 and report.settings["input"] == "gamepad"
    recorded = (tmp_path / "g.csv").read_text().splitlines()
    assert (
        recorded[0].startswith("time_s,axis0,axis1,axis2,axis3,button_execute")
        and len(recorded) == 32
    )
    assert float(recorded[5].split(",")[1]) == pytest.approx(1.0, abs=1e-4)


def _rrd_hand(path):
    """The /hand points of an .rrd with their times (seconds)."""
    from rerun.chunk import RrdReader

    times, points = [], []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == "/hand":
            batch = chunk.to_record_batch()
            times += (
                batch.column("time").cast("int64").to_numpy(zero_copy_only=False) * 1e-9
            ).tolist()
            points += [
                np.asarray(p, dtype=float)[0]
                for p in batch.column("Points3D:positions").to_pylist()
            ]
    order = np.argsort(times)
    return np.array(times)[order], np.array(points)[order]


@pytest.mark.parametrize("interface", ["spiral", "direct"])
def test_logged_joints_and_hand_belong_to_the_same_instant(tmp_path, demo_dir, interface):
    """Forward kinematics of /joint_states lands on /hand at the same time stamp (no tick of
    lag)."""
    from pipeline import play_selection
    from playback import HandChain

    out, _ = demo_dir
    report = play_selection(
        out / "selection.json",
        SAMPLES / "sticks.csv",
        rrd=tmp_path / "p.rrd",
        mcap=tmp_path / "p.mcap",
        interface=interface,
    )
    assert report.interface == interface
    robot = load_robot()
    chain = HandChain(robot)
    states = list(read_ros2_messages(str(tmp_path / "p.mcap"), topics=["/joint_states"]))
    joint_t = np.array([m.log_time_ns * 1e-9 for m in states])
    q = np.array([m.ros_msg.position for m in states])[:, robot.chain_indices]
    hand_t, hand = _rrd_hand(tmp_path / "p.rrd")
    assert len(hand_t) == len(joint_t) and np.allclose(hand_t, joint_t, atol=1e-6)
    moving = np.linalg.norm(np.gradient(hand, axis=0), axis=1) > 1e-5
    assert moving.sum() > 50  # the check means something only where the hand moves
    assert np.abs(chain.forward(q) - hand).max() < 2e-4


def test_a_live_session_is_stamped_with_the_wall_clock(tmp_path, virtual, demo_dir):
    import time

    before = time.time()
    with DrivenGamepad(virtual, lambda t: ([0.2, 0.0, 0.0, 0.0], False)) as pad:
        report = play(
            load_robot(), _scene(demo_dir), pad, rrd=None, mcap=tmp_path / "w.mcap", duration_s=0.3
        )
    stamps = [
        m.log_time_ns * 1e-9
        for m in read_ros2_messages(str(tmp_path / "w.mcap"), topics=["/joint_states"])
    ]
    assert before - 1 <= stamps[0] <= time.time() and report.settings["epoch_s"] == pytest.approx(
        stamps[0], abs=1
    )
    # a script starts at 0: its replay writes the same file
    with ScriptedSticks(SAMPLES / "sticks.csv") as pad:
        play(load_robot(), _scene(demo_dir), pad, rrd=None, mcap=tmp_path / "s.mcap")
    first = next(iter(read_ros2_messages(str(tmp_path / "s.mcap"), topics=["/joint_states"])))
    assert first.log_time_ns == 0
