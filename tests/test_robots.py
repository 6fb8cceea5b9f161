"""A second robot through the whole toolkit, the robot travelling with its database, and bad
descriptions."""

import json
import shutil

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from playback import HandChain, PlaybackError, Robot, Simulation, load_robot
from tests.conftest import SAMPLES
from tests.test_cli import run

ROBOTS = SAMPLES.parent / "playback" / "robot"
ARM = ROBOTS / "arm6.toml"


@pytest.fixture(scope="module")
def arm():
    return load_robot(ARM)


def test_fixed_joints_are_kept_as_transforms(arm):
    assert arm.joint_names == [
        "shoulder_pan",
        "shoulder_lift",
        "elbow",
        "wrist_1",
        "wrist_2",
        "wrist_3",
    ]
    assert {j.name for j in arm.fixed} == {"upper_arm_to_elbow_mount", "tool0_joint"}
    assert [j.name for j in arm.path_to("tool0")][-1] == "tool0_joint"
    chain = HandChain(arm)
    rng = np.random.default_rng(3)
    q = rng.uniform(arm.lower * 0.6, arm.upper * 0.6, size=(12, 6))
    with Simulation(arm) as sim:
        for qi in q:
            sim.reset(qi)
            assert np.linalg.norm(sim.hand_point() - chain.forward(qi[None])[0]) < 1e-6


@pytest.mark.slow  # a second robot's database, about 6 s: make test-slow (CI runs it)
def test_the_arm_builds_selects_and_plays_end_to_end(tmp_path):
    db = tmp_path / "arm.npz"
    built = run("database", "build", "--robot", ARM, "--out", db, "--json")
    assert built.returncode == 0, built.stderr
    info = json.loads(run("database", "info", db, "--json").stdout)
    assert info["robot"] == "arm6" and info["n_joints"] == 6
    assert (
        run(
            "ingest",
            SAMPLES / "spiral_a.csv",
            "--axes=-z,-x,y",
            "--scale",
            "0.333",
            "--database",
            db,
            "--out",
            tmp_path / "d.mcap",
        ).returncode
        == 0
    )
    assert (
        run(
            "select", tmp_path / "d.mcap", "--database", db, "--out", tmp_path / "s.json"
        ).returncode
        == 0
    )
    robot = load_robot(ARM)
    for interface in ("spiral", "direct"):
        mcap = tmp_path / f"{interface}.mcap"
        played = run(
            "play",
            tmp_path / "s.json",
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            mcap,
            "--rrd",
            tmp_path / f"{interface}.rrd",
            "--interface",
            interface,
            "--json",
        )
        assert played.returncode == 0, played.stderr
        report = json.loads(played.stdout)
        assert report["max_joint_limit_violation_rad"] == 0.0 and report["hand_error_p95_m"] < 2e-3
        states = [m.ros_msg for m in read_ros2_messages(str(mcap), topics=["/joint_states"])]
        # the database's robot played, not the humanoid
        assert list(states[0].name) == robot.joint_names
        q = np.array([s.position for s in states])
        assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    review = json.loads(run("review", tmp_path / "spiral.mcap", "--json").stdout)
    assert (
        review["robot"]["name"] == "arm6"
        and review["limit_margins_rad"]["joint"] in robot.joint_names
    )
    assert review["settings"]["interface"] == "spiral"


def test_the_database_carries_its_robot_and_refuses_another(database, robot):
    from dictionary import MovementDatabase

    again = Robot.from_database(database)
    assert again.sha256() == robot.sha256() == database.metadata["robot_sha256"]
    assert again.joint_names == robot.joint_names
    tampered = json.loads(json.dumps(database.metadata))
    tampered["robot"]["description"] += "\n# edited\n"
    with pytest.raises(PlaybackError, match="sha256"):
        Robot.from_database(
            MovementDatabase(
                database.trajectories,
                database.time_s,
                database.joint_trajectories,
                database.joint_names,
                tampered,
            )
        )
    wrong = MovementDatabase(
        database.trajectories,
        database.time_s,
        database.joint_trajectories[..., :6],
        tuple(f"j{i}" for i in range(6)),
        database.metadata,
    )
    with pytest.raises(PlaybackError, match="joints"):
        Robot.from_database(wrong)


def test_editing_the_robot_toml_changes_the_cache_key(tmp_path):
    from pipeline import default_database_path

    for name in ("humanoid.toml", "humanoid.urdf"):
        shutil.copy(ROBOTS / name, tmp_path / name)
    same = default_database_path(robot=load_robot(tmp_path / "humanoid.toml"))
    assert same == default_database_path()
    text = (tmp_path / "humanoid.toml").read_text().replace("0.0578", "0.0600")
    (tmp_path / "humanoid.toml").write_text(text)
    assert default_database_path(robot=load_robot(tmp_path / "humanoid.toml")) != same


URDF = """<robot name="r">
  <link name="a"/><link name="b"/>
  <joint name="j1" type="revolute">{parent}<child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"""


@pytest.mark.parametrize(
    ("urdf", "toml", "message"),
    [
        (
            URDF.format(parent=""),
            'urdf = "r.urdf"\n[end_effector]\nlink = "b"\nchain = ["j1"]\n',
            "joint j1: no parent link specified",
        ),
        (
            URDF.format(parent='<parent link="a"/>'),
            'urdf = "r.urdf"\n',
            r"no \[end_effector\] table",
        ),
        (
            URDF.format(parent='<parent link="a"/>'),
            'urdf = "r.urdf"\n[end_effector]\nlink = "b"\nchain = ["j9"]\n',
            "unknown joints",
        ),
        ("<robot><joint", 'urdf = "r.urdf"\n', "not well-formed XML"),
        (
            URDF.format(parent='<parent link="a"/>'),
            'urdf = "r.urdf"\n[end_effector]\nlink = "b"\nchain = ["j1"]\noffset_m = [0, "x", 0]\n',
            "offset_m must be three numbers",
        ),
    ],
)
def test_a_bad_robot_description_is_one_line_and_exit_2(tmp_path, urdf, toml, message):
    (tmp_path / "r.urdf").write_text(urdf)
    (tmp_path / "r.toml").write_text(toml)
    with pytest.raises(PlaybackError, match=message):
        load_robot(tmp_path / "r.toml")
    done = run("database", "build", "--robot", tmp_path / "r.toml", "--out", tmp_path / "db.npz")
    assert (
        done.returncode == 2
        and len(done.stderr.strip().splitlines()) == 1
        and "Traceback" not in done.stderr
    )
    assert not (tmp_path / "db.npz").exists()
