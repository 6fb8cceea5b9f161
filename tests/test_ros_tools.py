"""Files and live views for ROS 2 and Foxglove tools: time bases, compression, the WebSocket live
view, and the long commands on a real terminal."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from ingest import ros2
from tests.conftest import SAMPLES, write_csv
from tests.test_cli import PIPELINE, on_a_terminal, run

SAMPLE_ARGS = ("--axes=-z,-x,y", "--scale", "0.333")


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("demo")
    assert run("demo", "--out", out).returncode == 0
    return out, None


def _summary(path):
    with open(path, "rb") as handle:
        return make_reader(handle).get_summary()


def _with_preamble(tmp_path, preamble: str):
    body = (SAMPLES / "spiral_a.csv").read_text()
    return write_csv(tmp_path / "take.csv", preamble + body)


def test_a_recording_with_a_start_time_keeps_it_on_every_topic(tmp_path):
    take = _with_preamble(tmp_path, "Start time: 2026-03-04T10:20:30Z\n")
    out = tmp_path / "d.mcap"
    done = run("ingest", take, "--out", out, *SAMPLE_ARGS)
    assert done.returncode == 0, done.stderr
    start = 1772619630  # 2026-03-04T10:20:30Z
    summary = _summary(out)
    assert start <= summary.statistics.message_start_time / 1e9 < start + 1
    assert summary.statistics.message_end_time / 1e9 < start + 60
    from mcap_ros2.reader import read_ros2_messages

    for message in read_ros2_messages(str(out)):  # header stamps on the same clock as the log times
        headers = (
            [t.header for t in message.ros_msg.transforms]
            if message.channel.topic == "/tf_static"
            else [message.ros_msg.header]
        )
        for stamp in (h.stamp for h in headers):
            assert abs(stamp.sec + stamp.nanosec * 1e-9 - message.log_time_ns * 1e-9) < 1e-6
    with open(out, "rb") as handle:
        meta = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}["demonstration"]
    assert json.loads(meta["start_time_source"]) == "preamble"
    assert json.loads(meta["start_time_ns"]) == start * 10**9


def test_a_date_and_time_preamble_and_a_recording_without_a_clock(tmp_path):
    dated = _with_preamble(tmp_path, "Date: 2026-03-04\nTime: 10:20:30\n")
    assert run("ingest", dated, "--out", tmp_path / "a.mcap", *SAMPLE_ARGS).returncode == 0
    assert _summary(tmp_path / "a.mcap").statistics.message_start_time // 10**9 == 1772619630
    plain = tmp_path / "plain.csv"
    plain.write_bytes((SAMPLES / "spiral_a.csv").read_bytes())
    assert run("ingest", plain, "--out", tmp_path / "b.mcap", *SAMPLE_ARGS).returncode == 0
    # since the first frame
    assert _summary(tmp_path / "b.mcap").statistics.message_start_time < 60 * 10**9


def test_a_converted_mcap_keeps_its_source_clock(tmp_path):
    """Re-ingesting a demonstration's raw markers keeps their time stamps, whatever their clock."""
    first = tmp_path / "first.mcap"
    take = _with_preamble(tmp_path, "Start time: 2026-03-04T10:20:30Z\n")
    assert run("ingest", take, "--out", first, *SAMPLE_ARGS, "--raw", "all").returncode == 0
    again = tmp_path / "again.mcap"
    done = run("ingest", first, "--out", again, *SAMPLE_ARGS)
    assert done.returncode == 0, done.stderr
    assert (
        _summary(again).statistics.message_start_time
        == _summary(first).statistics.message_start_time
    )


def test_zstd_compression_is_an_option_and_ros_tools_read_it(tmp_path):
    pytest.importorskip("rosbags", reason="rosbags is in the dev extra")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "z.mcap"
    take = tmp_path / "take.csv"
    take.write_bytes((SAMPLES / "spiral_a.csv").read_bytes())
    assert run("ingest", take, "--out", out, *SAMPLE_ARGS, "--compression", "zstd").returncode == 0
    assert {c.compression for c in _summary(out).chunk_indexes} == {"zstd"}
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        assert (
            sum(1 for conn, _, raw in reader.messages() if reader.deserialize(raw, conn.msgtype))
            > 100
        )
    bad = run("ingest", take, "--out", tmp_path / "y.mcap", "--compression", "brotli")
    assert (
        bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "brotli" in bad.stderr
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _watch(
    port: int, seconds: float, subprotocol: str = "foxglove.sdk.v1"
) -> tuple[dict, dict]:
    """A Foxglove WebSocket client offering one subprotocol: subscribe to every advertised channel;
    (schemas by topic, messages by topic)."""
    import websockets
    from websockets.asyncio.client import (
        connect,
    )  # the client of websockets >= 13, as the server is

    for _ in range(300):  # the server starts once the command has loaded the robot
        try:
            ws = await connect(f"ws://127.0.0.1:{port}", subprotocols=[subprotocol])
            assert ws.subprotocol == subprotocol
            break
        except OSError:
            await asyncio.sleep(0.1)
    else:
        raise AssertionError("the live view never came up")
    channels: dict[int, dict] = {}
    received: dict[str, list[bytes]] = {}
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    async with ws:
        while loop.time() < end:
            try:
                message = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(message, str):
                op = json.loads(message)
                if op["op"] == "advertise":
                    channels.update({c["id"]: c for c in op["channels"]})
                    await ws.send(
                        json.dumps(
                            {
                                "op": "subscribe",
                                "subscriptions": [
                                    {"id": c["id"], "channelId": c["id"]} for c in op["channels"]
                                ],
                            }
                        )
                    )
            elif message[0] == 1:  # message data: opcode, subscription id, log time, payload
                subscription = struct.unpack_from("<I", message, 1)[0]
                received.setdefault(channels[subscription]["topic"], []).append(message[13:])
    return {c["topic"]: c for c in channels.values()}, received


@pytest.mark.parametrize(
    "subprotocol",
    ["foxglove.sdk.v1", pytest.param("foxglove.websocket.v1", marks=pytest.mark.slow)],
)
def test_play_serves_the_session_live_to_foxglove(demo_dir, tmp_path, subprotocol):
    """A WebSocket client offering either subprotocol (the SDK's, or the original one of older
    Foxglove Studio and Lichtblick) receives joint states with velocities, TF, the robot description
    once, preview and executed paths and /joy, as CDR that decodes with the same ROS 2 definitions
    the MCAP carries."""
    pytest.importorskip("websockets", reason="websockets is in the dev extra")
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from playback import load_robot

    out, _ = demo_dir
    port = _free_port()
    play = subprocess.Popen(
        [
            *PIPELINE,
            "play",
            str(out / "selection.json"),
            "--input",
            str(SAMPLES / "sticks.csv"),
            "--mcap",
            str(tmp_path / "s.mcap"),
            "--foxglove",
            str(port),
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        channels, received = asyncio.run(_watch(port, 12.0, subprotocol))
    finally:
        stdout, stderr = play.communicate(timeout=60)
    assert play.returncode == 0, stderr
    json.loads(stdout)  # stdout holds only the JSON, the server's logs go to stderr
    wanted = {
        "/joint_states",
        "/tf",
        "/robot_description",
        "/hand/preview",
        "/hand/executed",
        "/joy",
    }
    assert wanted <= set(received), sorted(received)
    assert all(
        channels[t]["encoding"] == "cdr" and channels[t]["schemaEncoding"] == "ros2msg"
        for t in wanted
    )
    factory = DecoderFactory()

    def decode(topic, data):
        schema = Schema(
            id=channels[topic]["id"],
            name=channels[topic]["schemaName"],
            encoding="ros2msg",
            data=channels[topic]["schema"].encode(),
        )
        return factory.decoder_for("cdr", schema)(data)

    robot = load_robot()
    state = decode("/joint_states", received["/joint_states"][-1])
    assert list(state.name) == robot.joint_names
    q = np.array(state.position)
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    assert decode("/robot_description", received["/robot_description"][0]).data == robot.urdf_text
    # latched: once
    assert len(received["/robot_description"]) == 1 and len(received.get("/tf_static", [])) <= 1
    speeds = np.array([decode("/joint_states", m).velocity for m in received["/joint_states"]])
    assert np.abs(speeds).max() > 0.1  # the joints' real velocities while a movement plays
    executed = decode("/hand/executed", received["/hand/executed"][0])
    assert executed.header.frame_id == robot.root_link and len(executed.poses) > 10
    assert len(decode("/joy", received["/joy"][0]).axes) == 6
    assert (
        not (tmp_path / "s.mcap").with_name(".s.mcap.tmp").exists()
        and (tmp_path / "s.mcap").is_file()
    )


def test_latched_topics_go_only_to_the_subscriber_that_just_subscribed():
    """Two clients: the second one's subscription sends the latched message to it alone; the first
    keeps its one copy. A client offering neither subprotocol is refused at the handshake."""
    pytest.importorskip("websockets", reason="websockets is in the dev extra")
    import websockets
    from websockets.asyncio.client import connect

    from playback._foxglove import FoxgloveServer

    server = FoxgloveServer(
        "127.0.0.1",
        0,
        {
            "/latched": ("std_msgs/msg/String", "string data\n"),
            "/live": ("std_msgs/msg/String", "string data\n"),
        },
    )

    async def client(subprotocol, subscribe_to):
        ws = await connect(f"ws://127.0.0.1:{server.port}", subprotocols=[subprotocol])
        info, advertise = json.loads(await ws.recv()), json.loads(await ws.recv())
        assert info["op"] == "serverInfo" and advertise["op"] == "advertise"
        ids = {c["topic"]: c["id"] for c in advertise["channels"]}
        await ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": 10 + ids[t], "channelId": ids[t]} for t in subscribe_to
                    ],
                }
            )
        )
        return ws, ids

    async def frames(ws, seconds=0.5):
        got = []
        try:
            while True:
                message = await asyncio.wait_for(ws.recv(), seconds)
                if isinstance(message, bytes):
                    got.append(struct.unpack_from("<IQ", message, 1) + (message[13:],))
        except TimeoutError:
            return got

    async def scenario():
        first, ids = await client("foxglove.websocket.v1", ["/latched", "/live"])
        await asyncio.sleep(0.2)
        server.latch("/latched", b"robot", 5)
        server.log("/live", b"tick", 6)
        assert sorted(f[2] for f in await frames(first)) == [b"robot", b"tick"]
        second, _ = await client("foxglove.sdk.v1", ["/latched"])
        late = await frames(second)
        assert [(f[0], f[1], f[2]) for f in late] == [(10 + ids["/latched"], 5, b"robot")]
        assert await frames(first) == []  # nothing sent again to the first client
        with pytest.raises(websockets.InvalidHandshake):
            await connect(f"ws://127.0.0.1:{server.port}", subprotocols=["something.else"])
        await first.close()
        await second.close()

    try:
        asyncio.run(scenario())
    finally:
        server.close()


def test_the_foxglove_port_taken_is_one_line(demo_dir, tmp_path):
    out, _ = demo_dir
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = run(
            "play",
            out / "selection.json",
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            tmp_path / "s.mcap",
            "--foxglove",
            port,
        )
    assert done.returncode == 2 and "--foxglove" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "s.mcap").exists()


@pytest.mark.slow  # a 20-minute recording and a demo, about 10 s: make test-slow (CI runs it)
def test_ingest_of_a_big_file_and_demo_on_a_terminal(tmp_path, database_path):
    """A 20-minute recording at 100 Hz ingested under a pseudo-terminal draws its bar and writes the
    file."""
    t = np.arange(0, 1200, 0.01)
    phase = np.clip((t - 600) / 1.5, 0, 1) * 4 * np.pi
    hand = (
        np.stack([300 * np.cos(phase) - 300, 300 * np.sin(phase), 0 * t], axis=1)
        * np.clip(phase, 0, 1)[:, None]
    )
    rows = "\n".join(
        f"{a:.2f},{x:.3f},{y:.3f},{z:.3f}" for a, (x, y, z) in zip(t, hand + 1000, strict=True)
    )
    big = write_csv(tmp_path / "big.csv", "time,hand X,hand Y,hand Z\n" + rows + "\n")
    code, text = on_a_terminal(
        "ingest", big, "--out", tmp_path / "big.mcap", "--database", database_path
    )
    assert code == 0, text
    assert "ingesting" in text and (tmp_path / "big.mcap").is_file()
    code, text = on_a_terminal("demo", "--out", tmp_path / "demo")
    assert code == 0, text
    assert (tmp_path / "demo" / "joints.mcap").is_file() and "selected" in text


def test_sigterm_stops_a_session_cleanly_with_exit_143(demo_dir, tmp_path):
    """What a scheduler or 'timeout' sends: the session's files are completed, none half-written,
    exit 143."""
    import signal
    import time

    out, _ = demo_dir
    mcap = tmp_path / "s.mcap"
    play = subprocess.Popen(
        [
            *PIPELINE,
            "play",
            str(out / "selection.json"),
            "--input",
            str(SAMPLES / "sticks.csv"),
            "--mcap",
            str(mcap),
            "--rrd",
            str(tmp_path / "s.rrd"),
            "--foxglove",
            str(_free_port()),
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(300):  # the session runs in real time once the live view is up
        time.sleep(0.1)
        if play.poll() is not None:
            break
        if _listening(play.args[play.args.index("--foxglove") + 1]):
            time.sleep(1.5)
            break
    play.send_signal(signal.SIGTERM)
    stdout, stderr = play.communicate(timeout=60)
    assert play.returncode == 143, stderr
    assert json.loads(stdout)["interrupted"] is True
    assert _summary(mcap).statistics.message_count > 100 and (tmp_path / "s.rrd").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def _listening(port: str) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", int(port))) == 0


def test_paths_and_transforms_encode_as_the_general_cdr_writer_does():
    """The template encoders (a preview every tick, /tf every tick) give the very bytes of the
    field-by-field writer, for any frame name and length, and decode with mcap-ros2-support."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from ingest import ros2
    from ingest.ros2 import CdrWriter, _poses

    def by_fields(seconds, frame_id, times, positions):
        w = CdrWriter()
        w.header(seconds, frame_id)
        w.uint32(len(positions))
        for t, pose in zip(times, _poses(positions), strict=True):
            w.header(float(t), frame_id)
            w.float64s(pose)
        return w.bytes()

    rng = np.random.default_rng(7)
    for frame in ("", "a", "ab", "abc", "torso", "base_link_with_a_long_name"):
        for n in (0, 1, 2, 3, 5, 200, 1201):
            times, points = 1.7e9 + np.sort(rng.uniform(0, 9, n)), rng.normal(size=(n, 3))
            assert ros2.path(1.7e9 + 0.5, frame, times, points) == by_fields(
                1.7e9 + 0.5, frame, times, points
            )
    schema = Schema(
        id=1,
        name="nav_msgs/msg/Path",
        encoding="ros2msg",
        data=ros2.DEFINITIONS["nav_msgs/msg/Path"].encode(),
    )
    decoded = DecoderFactory().decoder_for("cdr", schema)(ros2.path(12.25, "torso", times, points))
    assert decoded.header.frame_id == "torso" and len(decoded.poses) == len(points)
    assert (
        decoded.poses[-1].pose.position.z == points[-1, 2]
        and decoded.poses[0].pose.orientation.w == 1.0
    )


def test_joint_transforms_for_one_posture_and_for_many_agree(robot):
    from playback._record import joint_transforms

    q = np.random.default_rng(3).uniform(-1, 1, (300, len(robot.joints)))
    _, _, many_t, many_q = joint_transforms(robot, q)  # the per-joint path (a whole session)
    for k in (0, 17, 299):  # the all-joints-at-once path (a live tick)
        _, _, one_t, one_q = joint_transforms(robot, q[k])
        np.testing.assert_allclose(one_t[0], many_t[k], atol=1e-15)
        np.testing.assert_allclose(one_q[0], many_q[k], atol=1e-12)


# ROS 2 Jazzy's own texts; SOURCE.md names them
ROS2_MSGS = Path(__file__).parent / "data" / "ros2_msgs"


def _stripped(text: str) -> str:
    """A .msg text without comments or blank lines: what the toolkit writes for it."""
    lines = (line.split("#", 1)[0].rstrip() for line in text.splitlines())
    return "".join(f"{line}\n" for line in lines if line)


@pytest.mark.parametrize("type_name", sorted(ros2.DEFINITIONS))
def test_every_definition_is_ros2_jazzys_own_text(type_name):
    """Each block of each written schema equals the Jazzy .msg of its type, comments stripped."""
    blocks = ros2.DEFINITIONS[type_name].split(ros2.SEP + "\n")
    named = [(type_name.replace("/msg/", "/"), blocks[0])]
    named += [tuple(block.split("\n", 1)) for block in blocks[1:]]
    for name, text in named:
        package, message = name.removeprefix("MSG: ").split("/")
        original = (ROS2_MSGS / package / "msg" / f"{message}.msg").read_text(encoding="utf-8")
        assert text == _stripped(original), name
    assert len({name for name, _ in named}) == len(named)  # each message once


def test_marker_labels_and_frames_survive_a_rosbags_round_trip(tmp_path, database_path):
    """Written through rosbags (which drops MCAP metadata), the markers keep their labels and
    values, and /tf_static still links the lab through robot_home to the robot's root."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ingest import read_recording

    mcap = tmp_path / "d.mcap"
    assert (
        run(
            "ingest",
            SAMPLES / "spiral_a.csv",
            "--axes",
            "-z,-x,y",
            "--scale",
            "0.333",
            "--out",
            mcap,
            "--database",
            database_path,
        ).returncode
        == 0
    )
    copy = tmp_path / "copy"
    store = get_typestore(Stores.ROS2_JAZZY)
    with (
        AnyReader([mcap], default_typestore=store) as reader,
        Writer(copy, version=9, storage_plugin=StoragePlugin.MCAP) as writer,
    ):
        # In reverse order, as a tool that reorders channels would: the labels must not depend on
        # it.
        out = {
            c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
            for c in reader.connections[::-1]
        }
        for conn, stamp, raw in reader.messages():
            writer.write(out[conn.id], stamp, raw)
        frames = [
            reader.deserialize(raw, conn.msgtype)
            for conn, _, raw in reader.messages()
            if conn.topic == "/tf_static"
        ][0]
    original, again = read_recording(mcap), read_recording(next(copy.glob("*.mcap")))
    assert original.labels == again.labels == ("RH1", "RH2", "RH3")
    np.testing.assert_array_equal(again.positions, original.positions)
    links = [(t.header.frame_id, t.child_frame_id) for t in frames.transforms]
    assert links == [("lab", "robot_home"), ("robot_home", "torso")]


def test_the_lab_to_robot_home_transform_puts_the_path_on_its_markers(tmp_path, database_path):
    """At scale 1, lab <- robot_home applied to the aligned path lands on the hand markers'
    centroid."""
    from scipy.spatial.transform import Rotation

    from ingest import read_demonstration, read_recording

    mcap = tmp_path / "d.mcap"
    assert (
        run(
            "ingest",
            SAMPLES / "spiral_a.csv",
            "--axes",
            "-z,-x,y",
            "--scale",
            "1",
            "--out",
            mcap,
            "--database",
            database_path,
        ).returncode
        == 0
    )
    demo = read_demonstration(mcap)
    ((_, _, frame),) = [(c, m, msg) for _, c, m, msg in _decoded(mcap, "/tf_static")]
    lab = frame.transforms[0].transform
    rotation = Rotation.from_quat([lab.rotation.x, lab.rotation.y, lab.rotation.z, lab.rotation.w])
    on_lab = rotation.apply(demo.trajectory) + [
        lab.translation.x,
        lab.translation.y,
        lab.translation.z,
    ]
    raw = read_recording(mcap)  # the raw markers it keeps, in metres, time from their first frame
    raw_t = raw.time_s + raw.metadata["time_offset_s"] - demo.provenance["start_time_ns"] * 1e-9
    start, stop = demo.quality["segment_s"]
    times = np.linspace(start, stop, len(on_lab))
    centroid = np.nanmean(raw.positions, axis=1)
    markers = np.stack([np.interp(times, raw_t, centroid[:, k]) for k in range(3)], axis=1)
    # low-passed, so mm apart
    assert np.percentile(np.linalg.norm(on_lab - markers, axis=1), 50) < 0.005


def _decoded(path, topic):
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as handle:
        yield from make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=[topic]
        )


def test_the_shipped_foxglove_layout_names_only_topics_the_files_have(demo_dir):
    """Every topic the layout shows exists in the demo's session or demonstration MCAP; the robot,
    sticks and weights come from the session, the markers from the demonstration."""
    import re

    from playback import foxglove_layout

    out, _ = demo_dir
    layout = json.loads(foxglove_layout().read_text())
    named = set(layout["configById"]["3D!scene"]["topics"])
    named |= {
        layer["topic"]
        for layer in layout["configById"]["3D!scene"]["layers"].values()
        if "topic" in layer
    }
    for panel in ("Plot!sticks", "Plot!weights"):
        named |= {
            re.match(r"(/[\w/]+)\.", p["value"])[1] for p in layout["configById"][panel]["paths"]
        }
    session, demonstration = (
        {c.topic for c in _summary(out / name).channels.values()}
        for name in ("joints.mcap", "demonstration.mcap")
    )
    assert named - {"/target"} <= session | demonstration  # /target: a study's session (test_study)
    assert {"/robot_description", "/joy", "/weights", "/hand/preview"} <= session
    assert {"/mocap/markers", "/demonstration/hand"} <= demonstration
    assert layout["layout"]["first"] == "3D!scene"
