"""ROS 2 without ROS: type hashes, rmw_zenoh's keys, attachments and tokens, a session that commands
a robot, its safety guards, and a demonstration captured live.

The ROS 2 side is an in-process Zenoh peer listening on 127.0.0.1 with multicast and gossip scouting
off: nothing here reaches any other address. Its samples are decoded with rosbags, an independent
CDR decoder, and the keys and tokens are checked against strings written out here from rmw_zenoh's
design, not built with the toolkit's own functions.
"""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from tests.conftest import SAMPLES, write_csv
from tests.test_cli import PIPELINE, run

zenoh = pytest.importorskip("zenoh", reason="eclipse-zenoh is a dependency of --ros2")

# RIHS01 hashes as real ROS 2 Jazzy systems report them, from public sources: `ros2 topic info
# /joint_states --verbose` against a joint_state_broadcaster, rmw_zenoh's own /chatter key example,
# and the keys of a Jazzy robot's /tf and /joy as captured by rmw_zenoh users.
REPORTED = {
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",  # noqa: E501
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",  # noqa: E501
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",  # noqa: E501
    "sensor_msgs/msg/Joy": "RIHS01_0d356c79cad3401e35ffeb75a96a96e08be3ef896b8b83841d73e890989372c5",  # noqa: E501
}
DDS = {
    "sensor_msgs/msg/JointState": "sensor_msgs::msg::dds_::JointState_",
    "tf2_msgs/msg/TFMessage": "tf2_msgs::msg::dds_::TFMessage_",
    "sensor_msgs/msg/Joy": "sensor_msgs::msg::dds_::Joy_",
    "std_msgs/msg/String": "std_msgs::msg::dds_::String_",
    "trajectory_msgs/msg/JointTrajectory": "trajectory_msgs::msg::dds_::JointTrajectory_",
}


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def ros_side(port: int):
    """The ROS 2 side: a Zenoh peer on 127.0.0.1:port, scouting off, as a robot's router would
    listen."""
    config = zenoh.Config()
    for key, value in {
        "mode": '"peer"',
        "listen/endpoints": json.dumps([f"tcp/127.0.0.1:{port}"]),
        "connect/endpoints": "[]",
        "scouting/multicast/enabled": "false",
        "scouting/gossip/enabled": "false",
        "timestamping/enabled": "true",
    }.items():
        config.insert_json5(key, value)
    session = zenoh.open(config)
    try:
        yield session
    finally:
        session.close()


# --- type identity ---------------------------------------------------------------------------


def test_type_hashes_are_those_ros2_systems_report():
    from ingest.ros2_types import type_hash

    for name, reported in REPORTED.items():
        assert type_hash(name) == reported, name


def test_every_written_type_hashes_as_rosbags_computes_it():
    from ingest import ros2
    from ingest.ros2_types import type_hash

    store = _store()
    for name in ros2.DEFINITIONS:
        assert type_hash(name) == store.hash_rihs01(name), name


def test_bounded_fixed_and_nested_fields_hash_as_rosbags_computes_them():
    """Arrays, bounded sequences, bounded strings, constants and comments, in a type of a lab's
    own."""
    from rosbags.typesys import get_types_from_msg

    from ingest.ros2_types import rihs01, type_description

    text = (
        "# a comment\nint8 MODE_A=1\nstring<=8 name  # bounded\nfloat64[3] xyz\nint32[<=5] "
        "ids\nuint8[] data\nbool flag\ngeometry_msgs/Point[] points\nbyte "
        "b\n================================================================================\nMSG: "
        "geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    )
    store = _store()
    store.register(get_types_from_msg(text.split("=" * 80)[0], "lab_msgs/msg/Probe"))
    assert rihs01(type_description("lab_msgs/msg/Probe", text)) == store.hash_rihs01(
        "lab_msgs/msg/Probe"
    )
    # rosidl_adapter turns a .msg 'char' into IDL uint8 before the hash is taken
    assert type_description("lab_msgs/msg/C", "char c\n") == type_description(
        "lab_msgs/msg/C", "uint8 c\n"
    )


def test_rmw_zenoh_names_and_qos():
    from ingest.rmw_zenoh import LATCHED, Qos, parse_token
    from ingest.ros2_types import dds_name, ros_name

    assert (
        dds_name("trajectory_msgs/msg/JointTrajectory")
        == DDS["trajectory_msgs/msg/JointTrajectory"]
    )
    assert ros_name("sensor_msgs::msg::dds_::JointState_") == "sensor_msgs/msg/JointState"
    # reliable, volatile, keep last 10, infinite deadline/lifespan
    assert Qos().keyexpr() == "1:2:1,10:,:,:,,"
    assert LATCHED.keyexpr() == "1:1:1,1:,:,:,,"  # transient local, depth 1
    assert Qos.parse("::,7:,:,:,,") == Qos(depth=7)  # rmw_zenoh's own shorthand for its defaults
    entity = parse_token(
        "@ros2_lv/3/aa11/0/12/MS/%/%robot/controller/%arm%joint_trajectory/"
        "trajectory_msgs::msg::dds_::JointTrajectory_/RIHS01_x/2:1:1,5:,:,:,,"
    )
    assert (entity.kind, entity.node_name, entity.topic, entity.type_name) == (
        "MS",
        "/robot/controller",
        "/arm/joint_trajectory",
        "trajectory_msgs/msg/JointTrajectory",
    )
    assert entity.qos == Qos("best_effort", "transient_local", 5)
    with pytest.raises(ValueError, match="not a DDS type name"):
        ros_name("JointState")


def test_an_attachment_is_two_int64_and_a_sixteen_byte_gid():
    import xxhash

    from ingest.rmw_zenoh import attachment, gid, parse_attachment

    token = "@ros2_lv/0/aa/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/RIHS01_x/1:2:1,10:,:,:,,"
    g = gid(token)
    digest = xxhash.xxh3_128(token.encode()).digest()  # canonical: high 64 bits first, big-endian
    # rmw_zenoh copies low64 then high64, little-endian
    assert g == digest[8:][::-1] + digest[:8][::-1]
    data = attachment(7, 1_700_000_000_123_456_789, g)
    assert (
        len(data) == 33
        and data[:8] == (7).to_bytes(8, "little")
        and data[16] == 16
        and data[17:] == g
    )
    assert parse_attachment(data) == (7, 1_700_000_000_123_456_789, g)


def test_endpoints_and_domains_are_checked():
    from ingest.rmw_zenoh import Ros2Error, check_domain, check_endpoint

    assert check_endpoint("tcp/192.168.1.20:7447") == "tcp/192.168.1.20:7447"
    for bad in ("localhost", "tcp/host", "http://a:1", "tcp/a:0"):
        with pytest.raises(Ros2Error, match="`ros2`.*not a Zenoh endpoint"):
            check_endpoint(bad)
    with pytest.raises(Ros2Error, match="`domain`"):
        check_domain(300)


# --- the guard -------------------------------------------------------------------------------


def test_the_guard_never_breaks_a_limit_whatever_it_is_asked(robot):
    from playback import LimitGuard

    rng = np.random.default_rng(5)
    dt = 0.01
    guard = LimitGuard(robot.lower, robot.upper, robot.velocity_limits, robot.rest)
    q, v = guard.q.copy(), guard.v.copy()
    span = robot.upper - robot.lower
    for _ in range(400):  # targets that jump anywhere, even outside the limits
        target = robot.lower - 0.2 * span + 1.4 * span * rng.random(len(span))
        q_new = guard.step(target, dt)
        v_new = (q_new - q) / dt
        assert np.all(q_new >= robot.lower) and np.all(q_new <= robot.upper)
        assert np.all(np.abs(v_new) <= robot.velocity_limits * (1 + 1e-9))
        assert np.all(np.abs(v_new - v) <= guard.a_max * dt * (1 + 1e-9) + 1e-12)
        q, v = q_new, v_new
    stop_q, stop_v = guard.brake(guard.q, guard.v, dt)
    assert not np.any(stop_v[-1]) and np.all(
        np.abs(np.diff(np.vstack([guard.v, stop_v]), axis=0)) <= guard.a_max * dt * (1 + 1e-9)
    )


# --- a session on a robot --------------------------------------------------------------------


class PretendRobot:
    """A robot's ROS 2 side: it takes the first point of each trajectory it is sent as its posture,
    and reports it on /joint_states at 50 Hz; it decodes what it hears with rosbags."""

    def __init__(self, session, names: list[str], q0: np.ndarray):
        from ingest import ros2

        self.session, self.names, self.q = session, names, np.array(q0, dtype=float)
        self.trajectories: list = []
        self.store = _store()
        self._stop = threading.Event()
        self._pub = session.declare_publisher(
            "0/joint_states/sensor_msgs::msg::dds_::JointState_/"
            + REPORTED["sensor_msgs/msg/JointState"]
        )
        self._sub = session.declare_subscriber(
            "0/joint_trajectory_controller/joint_trajectory/*/*", self._take
        )
        self._ros2 = ros2
        self._thread = threading.Thread(target=self._report, daemon=True)
        self._thread.start()

    def _take(self, sample) -> None:
        msg = self.store.deserialize_cdr(
            sample.payload.to_bytes(), "trajectory_msgs/msg/JointTrajectory"
        )
        self.trajectories.append((time.perf_counter(), msg))
        self.q = np.array(msg.points[0].positions)

    def _report(self) -> None:
        while not self._stop.wait(0.02):
            self._pub.put(self._ros2.joint_state(time.time(), self.names, self.q, np.zeros(0)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


def _short_script(tmp_path):
    """Half a second of sticks, one execute; the movement then plays to its end."""
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    rows += [f"{t:.2f},0.3,0,0,0,{int(0.2 <= t < 0.3)}" for t in np.arange(0.0, 0.6, 0.1)]
    return write_csv(tmp_path / "short.csv", "\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def selection(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("demo")
    assert run("demo", "--out", out).returncode == 0
    return out / "selection.json"


def test_a_session_joins_the_graph_as_rmw_zenoh_does_and_commands_the_robot(
    selection, tmp_path, robot
):
    from mcap.reader import make_reader

    port, store = _free_port(), _store()
    samples: dict[str, list] = {}
    tokens: list[str] = []
    with ros_side(port) as ros:
        ros.declare_subscriber(
            "0/**",
            lambda s: samples.setdefault(str(s.key_expr), []).append(
                (
                    s.payload.to_bytes(),
                    s.attachment.to_bytes() if s.attachment is not None else None,
                    time.time_ns(),
                )
            ),
        )
        ros.liveliness().declare_subscriber(
            "@ros2_lv/0/**", lambda s: tokens.append(str(s.key_expr))
        )
        arm = PretendRobot(ros, robot.joint_names, robot.rest)
        late: list = []
        play = subprocess.Popen(
            [
                *PIPELINE,
                "play",
                str(selection),
                "--input",
                str(_short_script(tmp_path)),
                "--mcap",
                str(tmp_path / "s.mcap"),
                "--ros2",
                f"tcp/127.0.0.1:{port}",
                "--json",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            # the session has ticked (so it published its description)...
            deadline = time.monotonic() + 90
            while (
                not any("/spiralkit/joint_states/" in k for k in list(samples))
                and time.monotonic() < deadline
            ):
                time.sleep(0.05)
            # ...and then a late subscriber, as rmw_zenoh's, still gets the latched description
            time.sleep(0.5)
            key = (
                "0/spiralkit/robot_description/std_msgs::msg::dds_::String_/"
                + REPORTED["std_msgs/msg/String"]
            )
            later = zenoh.ext.declare_advanced_subscriber(
                ros,
                key,
                lambda s: late.append(s.payload.to_bytes()),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
            )
            # as rmw_zenoh's querying subscriber before Zenoh 1.2 asks
            queried = [
                r.ok.payload.to_bytes()
                for r in ros.get(f"*/{key}", accept_replies=zenoh.ReplyKeyExpr.ANY)
                if r.ok is not None
            ]
            stdout, stderr = play.communicate(timeout=120)
        finally:
            arm.close()
            if play.poll() is None:
                play.kill()
        later.undeclare()
    assert play.returncode == 0, stderr
    report = json.loads(stdout)

    # the keys: <domain>/<topic>/<dds type>/<hash>; beside a robot, the simulated one's under
    # /spiralkit
    keys = {k.split("/")[-3]: k for k in samples if k.split("/")[1] in ("spiralkit", "joy")}
    keys["trajectory"] = next(k for k in samples if k.startswith("0/joint_trajectory_controller/"))
    for topic, name in (
        ("spiralkit/joint_states", "sensor_msgs/msg/JointState"),
        ("spiralkit/tf", "tf2_msgs/msg/TFMessage"),
        ("joy", "sensor_msgs/msg/Joy"),
        ("spiralkit/robot_description", "std_msgs/msg/String"),
    ):
        assert keys[topic.split("/")[-1]] == f"0/{topic}/{DDS[name]}/{store.hash_rihs01(name)}"
    assert keys["trajectory"] == (
        "0/joint_trajectory_controller/joint_trajectory/"
        + f"{DDS['trajectory_msgs/msg/JointTrajectory']}/"
        + store.hash_rihs01("trajectory_msgs/msg/JointTrajectory")
    )

    # the tokens: the node, a publisher per topic with its QoS, a subscription to the robot's
    # /joint_states
    ours = [t for t in tokens if "/spiralkit" in t]
    zid = ours[0].split("/")[2]
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/spiralkit" in ours
    publishers = {t.split("/")[9]: t for t in ours if t.split("/")[5] == "MP"}
    assert publishers["%spiralkit%joint_states"].endswith(
        f"/MP/%/%/spiralkit/%spiralkit%joint_states/{DDS['sensor_msgs/msg/JointState']}/"
        f"{REPORTED['sensor_msgs/msg/JointState']}/1:2:1,10:,:,:,,"
    )
    # transient local, depth 1
    assert publishers["%spiralkit%robot_description"].endswith("/1:1:1,1:,:,:,,")
    assert "%joint_trajectory_controller%joint_trajectory" in publishers
    assert any(t.split("/")[5] == "MS" and t.split("/")[9] == "%joint_states" for t in ours)

    # the attachments: a sequence from 1, the source time, the GID hashed from the publisher's token
    import xxhash

    for topic, token in (
        ("joint_states", publishers["%spiralkit%joint_states"]),
        ("tf", publishers["%spiralkit%tf"]),
    ):
        got = samples[keys[topic]]
        seqs = [int.from_bytes(a[:8], "little") for _, a, _ in got]
        assert seqs == list(range(1, len(seqs) + 1))
        digest = xxhash.xxh3_128(token.encode()).intdigest().to_bytes(16, "little")
        assert all(a[16] == 16 and a[17:] == digest for _, a, _ in got)
        assert all(abs(int.from_bytes(a[8:16], "little") - t) < 2e9 for _, a, t in got)
        assert all(p[:4] == b"\x00\x01\x00\x00" for p, _, _ in got)  # CDR, little-endian

    # what was published decodes, and the robot was never asked to break a limit
    states = [
        store.deserialize_cdr(p, "sensor_msgs/msg/JointState")
        for p, _, _ in samples[keys["joint_states"]]
    ]
    assert (
        list(states[0].name) == robot.joint_names
        and max(np.abs(s.velocity).max() for s in states) > 0.1
    )
    commands = [
        store.deserialize_cdr(p, "trajectory_msgs/msg/JointTrajectory")
        for p, _, _ in samples[keys["trajectory"]]
    ]
    assert len(commands) > 100 and all(list(c.joint_names) == robot.joint_names for c in commands)
    a_max = 10.0 * robot.velocity_limits
    for c in commands:
        q = np.array([p.positions for p in c.points])
        v = np.array([p.velocities for p in c.points])
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        assert np.all(np.abs(v) <= robot.velocity_limits * (1 + 1e-9))
        assert np.all(np.abs(np.diff(v, axis=0)) <= a_max * 0.01 * (1 + 1e-9))
        # ends at rest, now
        assert not np.any(v[-1]) and c.header.stamp.sec == 0 and c.header.stamp.nanosec == 0
    assert late == [queried[0]] and b"<robot" in late[0]

    # the robot's own report is in the session and its tracking is reported
    assert report["robot"]["feedback_samples"] > 50 and report["robot"]["robot_holds"] == 0
    assert report["robot"]["tracking_error_rad_p95"] < 0.05
    # the robot's hand, by its own report
    assert 0 < report["robot"]["hand_tracking_error_m_p95"] < 0.01
    with open(tmp_path / "s.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    counts = {
        c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()
    }
    assert counts["/robot/joint_states"] > 50 and counts["/joint_states"] > 50


def test_the_watchdog_stops_the_robot_when_ticks_stop(robot):
    """No tick for 100 ms: a trajectory that brings every joint to rest from where it is, once."""
    from playback import Ros2Link, Ros2Live

    port = _free_port()
    with ros_side(port) as ros:
        arm = PretendRobot(ros, robot.joint_names, robot.rest)
        live = Ros2Live(Ros2Link(f"tcp/127.0.0.1:{port}", feedback=False), robot, robot.rest, 0.01)
        try:
            time.sleep(0.5)
            path = robot.rest + np.linspace(0, 0.3, 60)[:, None] * np.sign(robot.upper)[None]
            for i in range(30):  # a movement under way, then the ticks stop
                last_tick = time.perf_counter()
                live.command(path[i:], allowed=True)
                time.sleep(0.01)
            time.sleep(0.6)
            assert live.holds == 1
            (_, window), (stop_at, stop) = arm.trajectories[-2:]
            # never before the 100 ms have passed (a busy machine only adds)
            assert stop_at - last_tick >= 0.099
            moving = np.array([p.velocities for p in window.points])
            # every command ends at rest...
            assert np.abs(moving[0]).max() > 0 and not np.any(moving[-1])
            # ...and the stop holds where that one ends
            assert not np.any(stop.points[-1].velocities)
            np.testing.assert_allclose(
                stop.points[-1].positions, window.points[-1].positions, atol=1e-12
            )
            before = len(arm.trajectories)
            # a pad away: nothing more is sent for this movement
            live.command(path[31:], allowed=False)
            live.command(path[32:], allowed=True)
            time.sleep(0.2)
            assert len(arm.trajectories) == before
        finally:
            live.close()
            arm.close()


def test_the_deadman_and_a_pad_away_stop_the_robot(robot):
    from playback import Ros2Link, Ros2Live

    port = _free_port()
    with ros_side(port) as ros:
        arm = PretendRobot(ros, robot.joint_names, robot.rest)
        live = Ros2Live(
            Ros2Link(f"tcp/127.0.0.1:{port}", feedback=False, deadman="enable"),
            robot,
            robot.rest,
            0.01,
        )
        try:
            assert not live.enabled({"execute": True}) and live.enabled({"enable": True})
            path = robot.rest + np.linspace(0, 0.2, 40)[:, None] * np.sign(robot.upper)[None]
            for i in range(10):
                live.command(path[i:], allowed=live.enabled({"enable": True}))
                time.sleep(0.01)
            live.command(path[10:], allowed=live.enabled({}))  # let go
            time.sleep(0.3)
            assert live.holds == 1
            live.command(None, allowed=True)  # the movement ends; the next may move again
            live.command(path, allowed=True)
            time.sleep(0.2)
            assert not np.any(np.array([p.velocities for p in arm.trajectories[-1][1].points])[-1])
        finally:
            live.close()
            arm.close()


def test_dry_run_shows_the_graph_and_commands_nothing(selection, tmp_path):
    port = _free_port()
    data: list[str] = []
    with ros_side(port) as ros:
        zid = str(ros.zid())
        trajectory = (
            f"{DDS['trajectory_msgs/msg/JointTrajectory']}/"
            "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"
        )
        held = [
            ros.liveliness().declare_token(k)
            for k in (
                f"@ros2_lv/0/{zid}/0/0/NN/%/%/joint_trajectory_controller",
                f"@ros2_lv/0/{zid}/0/10/MS/%/%/joint_trajectory_controller/%joint_trajectory_controller"
                f"%joint_trajectory/{trajectory}/::,1:,:,:,,",
                f"@ros2_lv/0/{zid}/1/1/NN/%/%/joint_state_broadcaster",
                f"@ros2_lv/0/{zid}/1/11/MP/%/%/joint_state_broadcaster/%joint_states/{DDS['sensor_msgs/msg/JointState']}/"
                f"{REPORTED['sensor_msgs/msg/JointState']}/::,1:,:,:,,",
            )
        ]
        ros.declare_subscriber("0/**", lambda s: data.append(str(s.key_expr)))
        done = run(
            "play",
            selection,
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            tmp_path / "d.mcap",
            "--ros2",
            f"tcp/127.0.0.1:{port}",
            "--dry-run",
            "--json",
        )
        for token in held:
            token.undeclare()
    assert done.returncode == 0, done.stderr
    graph = json.loads(done.stdout)
    assert graph["controller"] and graph["joint_states"]
    assert graph["nodes"] == ["/joint_state_broadcaster", "/joint_trajectory_controller"]
    assert data == [] and not (tmp_path / "d.mcap").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--dry-run"], "--dry-run: needs --ros2 ENDPOINT"),
        (["--ros2", "localhost"], "--ros2: 'localhost' is not a Zenoh endpoint"),
        (
            ["--ros2", "tcp/127.0.0.1:9", "--trajectory-topic", "arm"],
            "--trajectory-topic: 'arm' is not a ROS 2 name",
        ),
        (["--ros2", "tcp/127.0.0.1:9", "--domain", "999"], "--domain: 999 is not a ROS 2 domain"),
    ],
)
def test_bad_ros2_options_are_one_line(selection, tmp_path, args, message):
    done = run(
        "play", selection, "--input", SAMPLES / "sticks.csv", "--mcap", tmp_path / "x.mcap", *args
    )
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, (
        done.stderr
    )
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_router_that_does_not_answer_is_one_line(tmp_path):
    done = run(
        "ingest",
        "--live",
        "ros2:/mocap/markers",
        "--ros2",
        f"tcp/127.0.0.1:{_free_port()}",
        "--duration",
        "1",
        "--out",
        tmp_path / "d.mcap",
    )
    assert (
        done.returncode == 2 and "nothing answered" in done.stderr and "rmw_zenohd" in done.stderr
    )
    assert "Traceback" not in done.stderr and not (tmp_path / "d.mcap").exists()


# --- live capture ----------------------------------------------------------------------------


def _publish_when_heard(session, key: str, messages: list[bytes], timeout_s: float = 30.0) -> None:
    """A mocap driver's publisher: it waits for a subscriber, then sends every frame."""
    pub = session.declare_publisher(key)
    end = time.perf_counter() + timeout_s
    while not pub.matching_status.matching and time.perf_counter() < end:
        time.sleep(0.02)
    for message in messages:
        pub.put(message)
        time.sleep(0.001)
    pub.undeclare()


def test_a_live_capture_gives_the_demonstration_a_file_gives(tmp_path):
    """spiral_a's markers published as geometry_msgs/PoseArray, stamped as recorded, become the same
    demonstration as the file itself."""
    from ingest import read_demonstration, read_recording, ros2

    recording = read_recording(SAMPLES / "spiral_a.csv")
    metres = recording.positions * 1e-3
    messages = ros2.pose_arrays(1_700_000_000.0 + recording.time_s, np.nan_to_num(metres), "lab")
    port = _free_port()
    args = ("--axes=-z,-x,y", "--scale", "0.333")
    with ros_side(port) as ros:
        key = "0/mocap/markers/geometry_msgs::msg::dds_::PoseArray_/" + _store().hash_rihs01(
            "geometry_msgs/msg/PoseArray"
        )
        driver = threading.Thread(target=_publish_when_heard, args=(ros, key, messages))
        driver.start()
        done = run(
            "ingest",
            "--live",
            "ros2:/mocap/markers",
            "--ros2",
            f"tcp/127.0.0.1:{port}",
            "--duration",
            "4",
            "--out",
            tmp_path / "live.mcap",
            *args,
            "--json",
        )
        driver.join()
    assert done.returncode == 0, done.stderr
    assert (
        run("ingest", SAMPLES / "spiral_a.csv", "--out", tmp_path / "file.mcap", *args).returncode
        == 0
    )
    live, file = (
        read_demonstration(tmp_path / "live.mcap"),
        read_demonstration(tmp_path / "file.mcap"),
    )
    assert json.loads(done.stdout)["frames"] == recording.n_frames
    # stamps near 1.7e9 s hold 0.2 us as float64: a micrometre is the same demonstration
    np.testing.assert_allclose(live.trajectory, file.trajectory, atol=1e-6)
    np.testing.assert_allclose(live.time_s, file.time_s, atol=1e-6)


def test_a_live_topic_without_markers_is_one_line(tmp_path):
    from ingest import ros2

    port = _free_port()
    with ros_side(port) as ros:
        key = "0/mocap/markers/std_msgs::msg::dds_::String_/" + REPORTED["std_msgs/msg/String"]
        driver = threading.Thread(
            target=_publish_when_heard, args=(ros, key, [ros2.string_message("x")] * 20, 10.0)
        )
        driver.start()
        done = run(
            "ingest",
            "--live",
            "ros2:/mocap/markers",
            "--ros2",
            f"tcp/127.0.0.1:{port}",
            "--duration",
            "1.5",
            "--out",
            tmp_path / "d.mcap",
        )
        driver.join()
    assert (
        done.returncode == 2
        and "0 marker messages" in done.stderr
        and "std_msgs/msg/String" in done.stderr
    )
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "d.mcap").exists()


def test_without_a_robot_the_topics_are_at_the_root(robot):
    """--no-feedback (a graph with no robot, watched in RViz or recorded with ros2 bag): the names
    the table gives, on keys that a subscriber of each type matches."""
    from playback import Ros2Link, Ros2Live

    port, got = _free_port(), {}
    with ros_side(port) as ros:
        ros.declare_subscriber(
            "0/**", lambda s: got.setdefault(str(s.key_expr).split("/")[1], s.payload.to_bytes())
        )
        live = Ros2Live(Ros2Link(f"tcp/127.0.0.1:{port}", feedback=False), robot, robot.rest, 0.01)
        try:
            time.sleep(0.3)
            live.start(1.0)
            live.state(1.0, robot.rest, np.zeros(4), {"execute": True})
            time.sleep(0.3)
        finally:
            live.close()
    assert {"joint_states", "tf", "joy", "robot_description"} <= set(got)
    assert _store().deserialize_cdr(got["joy"], "sensor_msgs/msg/Joy").buttons[0] == 1
    assert Ros2Link("tcp/127.0.0.1:1").namespace == "/spiralkit"
    assert Ros2Link("tcp/127.0.0.1:1", sim_namespace="/").namespace == ""


def test_a_live_capture_on_a_terminal_shows_its_progress(tmp_path):
    from ingest import read_recording, ros2
    from tests.test_cli import on_a_terminal

    recording = read_recording(SAMPLES / "spiral_b.csv")
    messages = ros2.pose_arrays(
        1_700_000_000.0 + recording.time_s, np.nan_to_num(recording.positions * 1e-3), "lab"
    )
    port = _free_port()
    with ros_side(port) as ros:
        key = "0/mocap/markers/geometry_msgs::msg::dds_::PoseArray_/" + _store().hash_rihs01(
            "geometry_msgs/msg/PoseArray"
        )
        driver = threading.Thread(target=_publish_when_heard, args=(ros, key, messages))
        driver.start()
        code, printed = on_a_terminal(
            "ingest",
            "--live",
            "ros2:/mocap/markers",
            "--ros2",
            f"tcp/127.0.0.1:{port}",
            "--duration",
            "2.5",
            "--out",
            tmp_path / "live.mcap",
            "--axes=-z,-x,y",
            "--scale",
            "0.333",
        )
        driver.join()
    assert code == 0, printed
    assert (
        "capturing /mocap/markers" in printed and f"captured {recording.n_frames} frames" in printed
    )
    assert "wrote" in printed and (tmp_path / "live.mcap").is_file()


def test_a_robot_with_other_joints_is_never_commanded_and_says_why(robot, caplog):
    """Feedback on: until the robot's own joints are heard, nothing is sent; the warning names what
    lacks."""
    from playback import Ros2Link, Ros2Live

    port = _free_port()
    with ros_side(port) as ros:
        arm = PretendRobot(ros, ["shoulder", "elbow"], np.zeros(2))
        live = Ros2Live(Ros2Link(f"tcp/127.0.0.1:{port}"), robot, robot.rest, 0.01)
        try:
            time.sleep(0.5)
            for i in range(5):
                live.command(np.tile(robot.rest, (10, 1)) + 0.01 * i, allowed=True)
        finally:
            live.close()
            arm.close()
    assert arm.trajectories == [] and live.feedback_q == []
    warnings = [r.getMessage() for r in caplog.records if "not commanded" in r.getMessage()]
    assert len(warnings) == 1 and f"lacks {robot.joint_names[0]}" in warnings[0]


def test_the_lab_frame_s_quaternion_is_scipy_s_to_the_bit():
    """/tf_static's rotation is computed without scipy.spatial, by the same arithmetic."""
    import itertools

    from scipy.spatial.transform import Rotation

    from ingest._mcap import quaternion

    matrices = [Rotation.random(random_state=seed).as_matrix() for seed in range(200)]
    for order in itertools.permutations(range(3)):
        for signs in itertools.product([1.0, -1.0], repeat=3):
            m = np.zeros((3, 3))
            m[range(3), order] = signs
            if np.linalg.det(m) > 0:  # the 24 axis maps --axes can give
                matrices.append(m)
    for m in matrices:
        np.testing.assert_array_equal(quaternion(m), Rotation.from_matrix(m).as_quat())
