"""Every input format ingest reads: long layout, C3D (Phoenix's real exports too), MCAP topics,
--list."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from ingest import (
    IngestError,
    IngestOptions,
    detect_format,
    ingest_file,
    read_recording,
    write_demonstration,
)
from tests.conftest import SAMPLE_OPTIONS, SAMPLES, SHARED_MOCAP
from tests.test_cli import run

SEP = "=" * 80
HEADER = (
    f"{SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n{SEP}\nMSG: "
    "builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)
VECTORS = (
    f"{SEP}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n{SEP}\nMSG: "
    "geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
)
MSGDEFS = {
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n"
    + HEADER
    + VECTORS,
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + VECTORS,
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n"
    + f"{SEP}\nMSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "Transform transform\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n"
    f"{SEP}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + VECTORS,
}


def _track(n=60, markers=2):
    t = np.arange(n) * 0.01
    return t, np.stack(
        [np.stack([np.sin(t + m), np.cos(t) * (m + 1), t * 0.1 + m], 1) for m in range(markers)], 1
    )


def _stamp(t):
    return {"sec": int(t), "nanosec": int(round((t % 1) * 1e9))}


def _write_ros2(path, kind, t, xyz):
    from mcap_ros2.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef(kind, MSGDEFS[kind])
        for f, ti in enumerate(t):
            ns = int(round(ti * 1e9)) + 1
            if kind == "tf2_msgs/msg/TFMessage":
                msg = {
                    "transforms": [
                        {
                            "header": {"stamp": _stamp(ti + 1), "frame_id": "lab"},
                            "child_frame_id": f"led{m}",
                            "transform": {
                                "translation": dict(zip("xyz", map(float, xyz[f, m]), strict=True)),
                                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                            },
                        }
                        for m in range(xyz.shape[1])
                    ]
                }
                writer.write_message("/tf", schema, msg, log_time=ns, publish_time=ns)
                continue
            for m in range(xyz.shape[1]):
                point = dict(zip("xyz", map(float, xyz[f, m]), strict=True))
                body = (
                    {"point": point}
                    if kind.endswith("PointStamped")
                    else {
                        "pose": {
                            "position": point,
                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                        }
                    }
                )
                writer.write_message(
                    f"/hand/led{m}",
                    schema,
                    {"header": {"stamp": _stamp(ti + 1), "frame_id": "lab"}, **body},
                    log_time=ns,
                    publish_time=ns,
                )
        writer.finish()
    return path


def _write_foxglove(path, t, xyz):
    foxglove = pytest.importorskip("foxglove", reason="foxglove-sdk is in the dev extra")
    from foxglove.channels import PointCloudChannel, PosesInFrameChannel
    from foxglove.messages import (
        PackedElementField,
        PackedElementFieldNumericType,
        Pose,
        PosesInFrame,
        Quaternion,
        Timestamp,
        Vector3,
    )
    from foxglove.messages import PointCloud as Cloud

    writer = foxglove.open_mcap(str(path), allow_overwrite=True)
    cloud, poses = PointCloudChannel("/cloud"), PosesInFrameChannel("/poses")
    fields = [
        PackedElementField(name=n, offset=8 * k, type=PackedElementFieldNumericType.Float64)
        for k, n in enumerate("xyz")
    ]
    for f, ti in enumerate(t):
        stamp = Timestamp(sec=int(ti) + 1, nsec=int(round((ti % 1) * 1e9)))
        cloud.log(
            Cloud(
                timestamp=stamp,
                frame_id="lab",
                point_stride=24,
                fields=fields,
                data=np.ascontiguousarray(xyz[f], dtype="<f8").tobytes(),
            ),
            log_time=int(ti * 1e9) + 1,
        )
        poses.log(
            PosesInFrame(
                timestamp=stamp,
                frame_id="lab",
                poses=[
                    Pose(
                        position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                        orientation=Quaternion(x=0, y=0, z=0, w=1),
                    )
                    for p in xyz[f]
                ],
            ),
            log_time=int(ti * 1e9) + 1,
        )
    writer.close()
    return path


@pytest.mark.parametrize("kind", sorted(MSGDEFS))
def test_ros2_marker_topics(tmp_path, kind):
    t, xyz = _track()
    path = _write_ros2(tmp_path / "r.mcap", kind, t, xyz)
    rec = read_recording(path)
    assert rec.metadata["format"] == "mcap" and rec.units == "m" and rec.n_frames == len(t)
    assert rec.labels == (
        ("led0", "led1") if kind.startswith("tf2") else ("/hand/led0", "/hand/led1")
    )
    assert np.allclose(rec.positions, xyz, atol=1e-12)
    assert rec.time_s == pytest.approx(t, abs=1e-8) and rec.rate_hz == pytest.approx(100.0)


def test_foxglove_point_cloud_and_poses(tmp_path):
    t, xyz = _track()
    path = _write_foxglove(tmp_path / "f.mcap", t, xyz)
    with pytest.raises(IngestError, match="several marker topics.*`topic`"):
        read_recording(path)
    for topic in ("/cloud", "/poses"):
        rec = read_recording(path, topic=topic)
        assert rec.labels == ("0", "1") and np.allclose(rec.positions, xyz, atol=1e-12), topic
    with pytest.raises(IngestError, match="no topic /nope"):
        read_recording(path, topic="/nope")


def test_own_demonstration_round_trips_its_raw_markers(tmp_path):
    options = IngestOptions(**SAMPLE_OPTIONS, raw="all")
    demo = ingest_file(SAMPLES / "spiral_b.csv", options)
    back = read_recording(write_demonstration(tmp_path / "d.mcap", demo))
    original = demo.recording
    assert back.labels == original.labels and back.n_frames == original.n_frames
    assert np.array_equal(np.isnan(back.positions), np.isnan(original.positions))
    seen = ~np.isnan(original.positions)
    assert np.allclose(back.positions[seen], original.positions[seen] * 1e-3, rtol=1e-15, atol=0)
    assert np.allclose(back.time_s, original.time_s, atol=1e-9)
    again = ingest_file(tmp_path / "d.mcap", IngestOptions(**SAMPLE_OPTIONS))
    assert np.allclose(again.trajectory, demo.trajectory, atol=1e-9)
    # By default the file keeps the movement and two seconds either side.
    excerpt = ingest_file(SAMPLES / "spiral_b.csv", IngestOptions(**SAMPLE_OPTIONS)).recording
    start, stop = demo.quality["segment_s"]
    assert excerpt.time_s[0] == pytest.approx(max(start - 2.0, 0.0), abs=0.011)
    assert excerpt.time_s[-1] == pytest.approx(min(stop + 2.0, original.time_s[-1]), abs=0.011)


def test_long_layout_reads_like_the_wide_one(tmp_path):
    wide = read_recording(SAMPLES / "spiral_a.csv")
    rows = ["tcm,led,x (mm),y (mm),z (mm),time (s),good"]
    for f, t in enumerate(wide.time_s):
        for m in range(3):
            p = wide.positions[f, m]
            good = 0 if (f == 7 and m == 2) else 1
            cells = ["", "", ""] if np.isnan(p[0]) else [repr(float(v)) for v in p]
            rows.append(f"1,{m + 1},{','.join(cells)},{float(t)!r},{good}")
    path = tmp_path / "long.csv"
    path.write_text("Rate,99.84\n" + "\n".join(rows) + "\n")
    assert detect_format(path) == "vz-long"
    long = read_recording(path)
    assert long.labels == ("1:1", "1:2", "1:3") and long.units == "mm" and long.rate_hz == 99.84
    expected = wide.positions.copy()
    expected[7, 2] = np.nan  # good = 0
    assert np.array_equal(np.isnan(long.positions), np.isnan(expected))
    assert np.allclose(long.positions[~np.isnan(expected)], expected[~np.isnan(expected)])


@pytest.mark.filterwarnings("ignore:No analog data")
def test_residual_flags_in_c3d_are_honoured(tmp_path):
    c3d = pytest.importorskip("c3d")
    writer = c3d.Writer(point_rate=100.0, point_units="mm")
    for f in range(30):
        points = np.zeros((2, 5), dtype=np.float32)
        points[:, :3] = [[f, 1, 2], [3, f, 5]]
        points[1, 3] = -1.0 if f in (4, 5) else 0.0
        writer.add_frames([(points, np.zeros((0, 0), dtype=np.float32))])
    writer.set_point_labels(["WRIST", "KNUCKLE"])
    with open(tmp_path / "t.c3d", "wb") as handle:
        writer.write(handle)
    rec = read_recording(tmp_path / "t.c3d")
    assert rec.labels == ("WRIST", "KNUCKLE") and rec.rate_hz == 100.0 and rec.units == "mm"
    assert np.isnan(rec.positions[4:6, 1]).all() and not np.isnan(rec.positions[:, 0]).any()


PHOENIX = {
    "Dance.c3d": (499, 40, 65.053),
    "Dance1.c3d": (498, 40, 65.036),
    "golfswing.c3d": (514, 29, 107.527),
    "golfswing1.c3d": (513, 29, 107.527),
}


@pytest.mark.skipif(
    not SHARED_MOCAP.is_dir(), reason="the shared Visualeyez C3D files are not beside the checkout"
)
@pytest.mark.parametrize("name", sorted(PHOENIX))
def test_phoenix_visualeyez_exports_ingest(tmp_path, name, database_path):
    frames, markers, rate = PHOENIX[name]
    rec = read_recording(SHARED_MOCAP / name)
    assert (rec.n_frames, len(rec.labels), rec.units) == (frames, markers, "mm")
    assert rec.rate_hz == pytest.approx(rate, abs=1e-3) and rec.labels[0].startswith("Channel")
    assert rec.metadata["reader_warnings"]  # the export's faults are recorded, not printed
    listing = run("ingest", "--list", SHARED_MOCAP / name, "--json")
    assert listing.returncode == 0, listing.stderr
    info = json.loads(listing.stdout)
    assert (info["frames"], len(info["markers"]), info["units"]) == (frames, markers, "mm")
    assert info["rate_hz"] == pytest.approx(rate, abs=1e-3)
    out = tmp_path / "d.mcap"
    # Heights run along +X in these takes; the first marker is followed alone.
    result = run(
        "ingest",
        SHARED_MOCAP / name,
        "--out",
        out,
        "--marker",
        rec.labels[0],
        "--axes=y,z,x",
        "--scale",
        "auto",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    quality = json.loads(result.stdout)
    assert quality["frames"] == frames and quality["scale"] > 0 and out.is_file()


def test_list_prints_markers_without_converting(tmp_path):
    result = run("ingest", "--list", SAMPLES / "spiral_c.csv", "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert (
        info["markers"] == ["RH1", "RH2", "RH3"] and info["units"] == "mm" and info["frames"] > 300
    )
    assert info["rate_hz"] == pytest.approx(99.84) and set(info["missing_fraction_per_marker"]) == {
        "RH1",
        "RH2",
        "RH3",
    }
    t, xyz = _track()
    mcap = _write_ros2(tmp_path / "p.mcap", "geometry_msgs/msg/PointStamped", t, xyz)
    info = json.loads(run("ingest", "--list", mcap, "--json").stdout)
    assert {x["topic"] for x in info["topics"]} == {"/hand/led0", "/hand/led1"} and info[
        "frames"
    ] == len(t)


def test_c3d_reader_warnings_go_to_the_report_not_stderr(tmp_path):
    c3d = pytest.importorskip("c3d")
    writer = c3d.Writer(point_rate=100.0)
    for f in range(20):
        points = np.zeros((2, 5), dtype=np.float32)
        points[:, :3] = [[f, 1, 2], [3, f, 5]]
        writer.add_frames([(points, np.zeros((0, 0), dtype=np.float32))])
    with open(tmp_path / "unlabelled.c3d", "wb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write(handle)
    with warnings.catch_warnings(record=True) as escaped:
        warnings.simplefilter("always")
        rec = read_recording(tmp_path / "unlabelled.c3d")
    assert escaped == []
    assert rec.labels == ("marker1", "marker2")
    assert "missing parameter POINT:LABELS" in rec.metadata["reader_warnings"]


def _c3d_file(path, *, point_scale, analog, frames=40, cut=0):
    """A C3D with 3 points, the second invalid in frames 4-5, ``analog`` channels, ``cut`` bytes cut
    off the end."""
    c3d = pytest.importorskip("c3d")
    writer = c3d.Writer(point_rate=100.0, analog_rate=100.0 * bool(analog), point_scale=point_scale)
    rng = np.random.default_rng(5)
    for f in range(frames):
        points = np.zeros((3, 5), dtype=np.float32)
        points[:, :3] = rng.normal(500, 200, (3, 3)).round(1)
        points[1, 3] = -1.0 if f in (4, 5) else 0.0
        writer.add_frames([(points, rng.normal(0, 1, (analog, 1)).astype(np.float32))])
    with open(path, "wb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write(handle)
    if cut:
        path.write_bytes(path.read_bytes()[:-cut])
    return path


@pytest.mark.parametrize("point_scale", [-1.0, 0.1])  # floats, and scaled 16-bit integers
@pytest.mark.parametrize("analog", [0, 2])
# whole, and the last frames missing (as in Phoenix's exports)
@pytest.mark.parametrize("cut", [0, 700])
def test_c3d_read_at_once_equals_the_frame_loop(tmp_path, point_scale, analog, cut):
    from ingest._c3d import read_c3d

    path = _c3d_file(tmp_path / "t.c3d", point_scale=point_scale, analog=analog, cut=cut)
    at_once, looped = read_c3d(path), read_c3d(path, one_read=False)
    assert at_once.positions.shape == looped.positions.shape and (
        len(at_once.positions) < 40
    ) == bool(cut)
    assert any("end of file" in w for w in at_once.metadata["reader_warnings"]) == bool(cut)
    assert np.array_equal(at_once.positions, looped.positions, equal_nan=True)
    assert at_once.metadata["reader_warnings"] == looped.metadata["reader_warnings"]
    assert np.isnan(at_once.positions[4:6, 1]).all() and not np.isnan(at_once.positions[:, 0]).any()


@pytest.mark.skipif(
    not SHARED_MOCAP.is_dir(), reason="the shared Visualeyez C3D files are not beside the checkout"
)
@pytest.mark.parametrize("name", sorted(PHOENIX))
def test_phoenix_c3d_read_at_once_equals_the_frame_loop(name):
    from ingest._c3d import read_c3d

    at_once, looped = read_c3d(SHARED_MOCAP / name), read_c3d(SHARED_MOCAP / name, one_read=False)
    assert np.array_equal(at_once.positions, looped.positions, equal_nan=True)
    assert at_once.metadata["reader_warnings"] == looped.metadata["reader_warnings"]


def _long_file(path, frames=300, markers=3):
    rng = np.random.default_rng(3)
    rows = ["tcm,led,x,y,z,time"]
    for f in range(frames):
        for m in range(markers):
            rows.append(
                f"1,{m + 1},"
                + ",".join(f"{v:.2f}" for v in rng.normal(1000, 50, 3))
                + f",{f / 100:.2f}"
            )
    path.write_text("Units,mm\n" + "\n".join(rows) + "\n")
    return path


LONG_DAMAGE = {  # what a long stream log can hold, at which line, and what the error must say
    "truncated last row": (902, lambda cells: cells[:3], "row has"),
    "a word in x": (400, lambda cells: cells[:2] + ["abc"] + cells[3:], "not a number"),
    "a time before the last": (700, lambda cells: cells[:5] + ["0.5"], "goes back in time"),
    "an empty tcm": (250, lambda cells: [""] + cells[1:], "not a number"),
    "a led that is not whole": (
        555,
        lambda cells: cells[:1] + ["2.5"] + cells[2:],
        "not whole numbers",
    ),
}


@pytest.mark.parametrize("damage", LONG_DAMAGE, ids=list(LONG_DAMAGE))
def test_a_bad_line_in_a_big_long_file_is_found_without_reading_it_all_again(
    tmp_path, monkeypatch, damage
):
    import ingest._arrow as arrow
    import ingest._long as long

    line, harm, message = LONG_DAMAGE[damage]
    path = _long_file(tmp_path / "stream.csv")
    lines = path.read_text().split("\n")
    lines[line - 1] = ",".join(harm(lines[line - 1].split(",")))
    path.write_text("\n".join(lines))
    with pytest.raises(IngestError) as whole:  # what reading it all line by line says
        long._check(path, long._parse_rows(path, 2, ",", long._columns(lines[1].split(",")), 6))
    assert f":{line}:" in str(whole.value) and message in str(whole.value)
    monkeypatch.setattr(arrow, "SPAN_BYTES", 300)  # spans of a few lines
    monkeypatch.setattr(
        long, "_parse_rows", lambda *a: pytest.fail("read the whole file line by line")
    )
    with pytest.raises(IngestError) as found:
        read_recording(path)
    assert str(found.value) == str(whole.value)


def test_readers_come_from_one_registry(tmp_path):
    """--format choices, detection and batch discovery read the registry; an unclaimed file names
    the formats."""
    from ingest import Reader, format_names, readers, recording_suffixes, register_reader

    assert set(format_names()) == {"auto", "vz-wide", "vz-long", "c3d", "mcap"}
    assert recording_suffixes() == {".csv", ".tsv", ".txt", ".c3d", ".mcap"}
    odd = tmp_path / "take.trc"
    odd.write_text("PathFileType\t4\t(X/Y/Z)\ttake.trc\n")
    with pytest.raises(
        IngestError, match=r"no reader recognises this file; formats tried: mcap \(\.mcap\); c3d"
    ):
        detect_format(odd)
    done = run("ingest", odd, "--out", tmp_path / "o.mcap")
    assert done.returncode == 2 and "vz-wide (.csv .tsv .txt)" in done.stderr

    def read_trc(path, *, units=None, topic=None):  # a toy reader: one marker moving along x
        from ingest import Recording

        t = np.arange(0.0, 3.0, 0.01)
        xyz = np.stack([np.sin(t), np.zeros_like(t), np.zeros_like(t)], axis=1)[:, None, :]
        return Recording(
            time_s=t, positions=xyz, labels=("M1",), units="m", rate_hz=100.0, source=Path(path)
        )

    register_reader(
        Reader(
            "trc",
            "test",
            (".trc",),
            sniff=lambda head, path: head.startswith(b"PathFileType"),
            read=read_trc,
        )
    )
    try:
        assert detect_format(odd) == "trc" and ".trc" in recording_suffixes()
        assert read_recording(odd).labels == ("M1",)
    finally:
        from ingest.formats import unregister_reader

        unregister_reader("trc")
    assert "trc" not in readers()


def test_pose_arrays_read_in_place_equal_the_general_decoder(tmp_path, monkeypatch):
    """The PoseArray fast path (numpy on the CDR bytes) reads what mcap-ros2-support's decoder
    reads."""
    from pathlib import Path

    import ingest._mcap_in as mcap_in
    from ingest import Recording, read_recording, ros2
    from ingest._mcap import _markers

    rng = np.random.default_rng(4)
    positions = rng.normal(1000, 50, (300, 5, 3))
    positions[rng.random((300, 5)) < 0.1] = 0.0  # unseen, as Visualeyez writes them
    recording = Recording(
        time_s=np.arange(300) / 120.0,
        positions=positions,
        labels=tuple("abcde"),
        units="mm",
        rate_hz=120.0,
        source=Path("x"),
    )
    path = tmp_path / "poses.mcap"
    with open(path, "wb") as handle:
        writer = ros2.Ros2McapWriter(handle)
        writer.add_blocks(_markers(recording, 1_700_000_000 * 10**9))
        writer.finish()
    fast = read_recording(path)
    monkeypatch.setattr(mcap_in, "_pose_arrays", lambda *args: None)
    general = read_recording(path)
    assert fast.labels == general.labels and fast.n_frames == 300
    assert np.array_equal(np.isnan(fast.positions), np.isnan(general.positions))
    assert np.allclose(
        np.nan_to_num(fast.positions), np.nan_to_num(general.positions), rtol=0, atol=1e-12
    )
    assert np.allclose(fast.time_s, general.time_s, atol=1e-9) and fast.rate_hz == pytest.approx(
        120.0, rel=1e-4
    )
    assert fast.metadata["time_offset_s"] == pytest.approx(1.7e9)


@pytest.mark.parametrize("offset", [0, 1, 7, 9])
def test_pyarrow_columns_read_from_their_buffers_equal_pyarrow_s_own_conversion(offset):
    """ingest reads pyarrow's float columns through their buffers (to_numpy imports pandas)."""
    import pyarrow as pa

    from ingest._arrow import column_values, float_values

    values = [None if i % 3 == 1 else i * 0.25 - 2 for i in range(20)]
    for array in (pa.array(values, pa.float64()), pa.array([v or 0.5 for v in values])):
        part = array.slice(offset)
        np.testing.assert_array_equal(float_values(part), part.to_numpy(zero_copy_only=False))
    chunked = pa.chunked_array([pa.array(values[:5]), pa.array(values[5:]).slice(offset)])
    np.testing.assert_array_equal(column_values(chunked), chunked.to_numpy())
    assert column_values(pa.chunked_array([], pa.float64())).shape == (0,)
