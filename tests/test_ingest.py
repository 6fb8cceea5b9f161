import numpy as np
import pytest

from ingest import (
    IngestError,
    IngestOptions,
    fill_gaps,
    hand_point,
    ingest_file,
    read_demonstration,
    read_wide_csv,
    write_demonstration,
)
from tests.conftest import SAMPLE_OPTIONS, SAMPLES


def _spiral_csv(
    path,
    *,
    delimiter=",",
    time_header="time (s)",
    time_scale=1.0,
    preamble="Rate,100\nUnits,mm\n",
    newline="\n",
    zeros_at=(),
):
    t = np.arange(0, 4.0, 0.01)
    u = np.clip((t - 1.0) / 2.0, 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    hand = (
        np.stack([100 * s * np.cos(4 * np.pi * s), 100 * s * np.sin(4 * np.pi * s), 30 * s], 1)
        + 1000
    )
    header = delimiter.join(["frame", time_header] + [f"M{i} {a}" for i in range(2) for a in "XYZ"])
    lines = [header]
    for f, (ti, p) in enumerate(zip(t, hand, strict=True)):
        cells = [str(f), f"{ti * time_scale:.6f}"]
        for m in range(2):
            q = p + (10 if m else -10)
            cells += ["0", "0", "0"] if (f, m) in zeros_at else [f"{v:.3f}" for v in q]
        lines.append(delimiter.join(cells))
    path.write_text(preamble.replace(",", delimiter) + newline.join(lines) + newline)
    return path, t, hand


@pytest.mark.parametrize("delimiter", [",", "\t", ";"])
@pytest.mark.parametrize(
    "time_header,scale", [("time (s)", 1.0), ("time_us", 1e6), ("timestamp (s)", 1.0)]
)
def test_wide_layout_variants_read_the_same(tmp_path, delimiter, time_header, scale):
    path, t, hand = _spiral_csv(
        tmp_path / "r.csv", delimiter=delimiter, time_header=time_header, time_scale=scale
    )
    rec = read_wide_csv(path)
    assert rec.labels == ("M0", "M1")
    assert rec.units == "mm" and rec.rate_hz == 100.0
    assert np.allclose(rec.time_s, t - t[0], atol=1e-6)
    assert np.allclose(rec.positions[:, 0], hand - 10, atol=1e-3)


def test_crlf_bom_and_zeros_as_missing(tmp_path):
    path, _, _ = _spiral_csv(tmp_path / "r.csv", newline="\r\n", zeros_at={(5, 0), (6, 0)})
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    rec = read_wide_csv(path)
    assert np.isnan(rec.positions[5:7, 0]).all() and not np.isnan(rec.positions[5:7, 1]).any()
    assert rec.missing_fraction()[0] == pytest.approx(2 / rec.n_frames)


def test_gap_filling_is_smooth_and_bounded():
    t = np.linspace(0, 1, 101)
    track = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), t], 1)
    holed = track.copy()
    holed[40:50] = np.nan
    holed[70:95] = np.nan  # 0.25 s: longer than allowed
    filled, report = fill_gaps(t, holed, max_gap_s=0.15)
    assert np.abs(filled[40:50] - track[40:50]).max() < 2e-3
    assert np.isnan(filled[70:95]).all()
    assert report.filled == 1 and report.unfilled == 1


def test_centroid_does_not_jump_when_a_marker_drops_out():
    t = np.linspace(0, 1, 200)
    centre = np.stack([t, t**2, np.zeros_like(t)], 1)
    offsets = np.array([[0.03, 0, 0], [-0.015, 0.026, 0], [-0.015, -0.026, 0.01]])
    markers = centre[:, None, :] + offsets
    markers[80:140, 1] = np.nan
    point = hand_point(markers)
    expected = centre + offsets.mean(axis=0)
    assert np.abs(point - expected).max() < 1e-9


def test_samples_ingest_into_the_robot_frame(database):
    options = IngestOptions(
        **SAMPLE_OPTIONS, n_samples=database.n_samples, duration_s=database.duration_s
    )
    for name in ("spiral_a", "spiral_b", "spiral_c"):
        demo = ingest_file(SAMPLES / f"{name}.csv", options)
        q = demo.quality
        assert demo.trajectory.shape == (200, 3)
        assert np.allclose(demo.trajectory[0], 0.0)
        assert q["markers"] == 3 and 99 < q["rate_hz"] < 101 and 0 < q["missing_fraction"] < 0.3
        assert q["gaps_filled"] > 0
        assert 1.2 < q["duration_s"] < 2.6
        # A person's spiral scaled by a third is the size of the stored ones (a few cm).
        assert 0.02 < q["extent_m"] < 0.08


def test_demonstration_mcap_round_trip_is_lossless(tmp_path, database):
    options = IngestOptions(**SAMPLE_OPTIONS, raw="all")
    demo = ingest_file(SAMPLES / "spiral_a.csv", options)
    path = write_demonstration(tmp_path / "d.mcap", demo)
    back = read_demonstration(path)
    assert np.array_equal(back.trajectory, demo.trajectory)
    assert np.allclose(back.time_s, demo.time_s, atol=1e-9)
    assert back.quality == demo.quality
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    topics = {
        c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()
    }
    n = demo.quality["frames"]
    assert topics == {
        "/mocap/markers": n,
        "/demonstration/hand": 1,
        "/tf_static": 1,
        **{f"/mocap/markers/{label}": 1 for label in ("RH1", "RH2", "RH3")},
    }
    # The raw markers decode with the ROS 2 reader to exactly what was recorded (NaN where unseen).
    from mcap_ros2.reader import read_ros2_messages

    frames = [m.ros_msg for m in read_ros2_messages(str(path), topics=["/mocap/markers"])]
    raw = np.array([[[p.position.x, p.position.y, p.position.z] for p in f.poses] for f in frames])
    expected = demo.recording.positions * 1e-3
    assert np.array_equal(np.isnan(raw), np.isnan(expected))
    assert np.allclose(raw[~np.isnan(raw)], expected[~np.isnan(expected)], rtol=0, atol=1e-15)
    stamps = np.array([f.header.stamp.sec + f.header.stamp.nanosec * 1e-9 for f in frames])
    assert (
        np.allclose(stamps, demo.recording.time_s, atol=1e-9) and frames[0].header.frame_id == "lab"
    )
    assert frames[0].poses[0].orientation.w == 1.0


BAD = {
    "empty.csv": ("", "the file is empty"),
    "no_time.csv": ("frame,A X,A Y,A Z\n1,1,2,3\n", "no header row"),
    "half_triplet.csv": ("time (s),A X,A Y\n0,1,2\n", None),
    "binary.csv": (b"\x00\x01\x02\xff" * 50, "binary"),
}


def _rows(n=20, bad_row=None, cell="abc", backwards=False, ragged=False):
    lines = ["time (s),A X,A Y,A Z"]
    for i in range(n):
        t = i * 0.01
        if backwards and i == 12:
            t = 0.05
        row = [f"{t:.3f}", f"{i}.0", "1.0", "2.0"]
        if i == bad_row:
            row[2] = cell
        if ragged and i == 7:
            row = row[:3]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text,match",
    [
        ("", "the file is empty"),
        ("frame,A X,A Y,A Z\n1,1,2,3\n", "no header row"),
        ("time (s),A X,A Y,B X,B Y,B Z\n", "marker 'A' has no Z column"),
        (_rows(bad_row=5), r":7: column 'A Y' holds 'abc', not a number"),
        (_rows(backwards=True), r":14: time 0.05 goes back in time"),
        (_rows(ragged=True), r":9: row has 3 cells, the header 4"),
        (_rows(n=5), "only 5 frames"),
        (_rows(bad_row=3, cell="1e300"), "not a plausible coordinate"),
    ],
)
def test_bad_csv_gets_one_clear_error(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(IngestError, match=match) as info:
        read_wide_csv(path)
    assert str(info.value).startswith(str(path))
    assert "\n" not in str(info.value)


def test_binary_junk_and_missing_file(tmp_path):
    path = tmp_path / "junk.csv"
    path.write_bytes(bytes(range(256)) * 10)
    with pytest.raises(IngestError, match="binary"):
        read_wide_csv(path)
    with pytest.raises(IngestError, match="no such file"):
        read_wide_csv(tmp_path / "absent.csv")


def test_a_hand_marker_never_seen_is_refused(tmp_path):
    path, _, _ = _spiral_csv(tmp_path / "r.csv", zeros_at={(f, 1) for f in range(400)})
    with pytest.raises(IngestError, match="marker 'M1' is never seen"):
        ingest_file(path, IngestOptions())
    with pytest.raises(IngestError, match="no marker 'Q'"):
        ingest_file(path, IngestOptions(marker="Q"))


def test_a_body_read_in_parts_equals_one_read(tmp_path, monkeypatch):
    import ingest._arrow as arrow

    path, _, _ = _spiral_csv(tmp_path / "parts.csv", zeros_at={(5, 0), (200, 1)})
    whole = read_wide_csv(path)
    # dozens of parts, and a capacity that has to grow
    monkeypatch.setattr(arrow, "PART_BYTES", 997)
    monkeypatch.setattr(arrow, "_capacity", lambda rows, part, body: rows)
    parts = read_wide_csv(path)
    assert parts.positions.shape == whole.positions.shape == (400, 2, 3)
    assert np.array_equal(parts.positions, whole.positions, equal_nan=True)
    assert np.array_equal(parts.time_s, whole.time_s)
    assert np.isnan(parts.positions[5, 0]).all() and np.isnan(parts.positions[200, 1]).all()
    assert parts.positions.strides[0] == 8  # column-major: each coordinate of a marker contiguous


def _damaged(path, line, damage):
    lines = path.read_bytes().split(b"\n")
    lines[line - 1] = damage(lines[line - 1], lines[line - 2])
    path.write_bytes(b"\n".join(lines))
    return path


def _cells(line, column, text):
    cells = line.split(b",")
    cells[column] = text
    return b",".join(cells)


BIG_FILE_DAMAGE = {  # what a long export can hold, and the line the error must name
    "truncated last row": (403, lambda line, before: line[:25], "row has"),
    "a word in a cell": (150, lambda line, before: _cells(line, 3, b"abc"), "not a number"),
    "a repeated time": (
        333,
        lambda line, before: _cells(line, 1, before.split(b",")[1]),
        "repeats the previous",
    ),
    "a huge value": (77, lambda line, before: _cells(line, 5, b"1e9"), "not a plausible"),
    "an empty time": (222, lambda line, before: _cells(line, 1, b""), "time cell is empty"),
    "a byte that is not UTF-8": (
        260,
        lambda line, before: line[:8] + b"\xff" + line[9:],
        "not UTF-8",
    ),
}


@pytest.mark.parametrize("damage", BIG_FILE_DAMAGE, ids=list(BIG_FILE_DAMAGE))
def test_a_bad_line_in_a_big_file_is_found_without_reading_it_all_again(
    tmp_path, monkeypatch, damage
):
    import ingest._arrow as arrow
    import ingest._csv as csv

    line, harm, message = BIG_FILE_DAMAGE[damage]
    path = _damaged(_spiral_csv(tmp_path / "big.csv")[0], line, harm)
    with pytest.raises(IngestError) as whole:  # what reading it all line by line says
        csv._slow_body(*_slow_arguments(path))
    assert f":{line}:" in str(whole.value) and message in str(whole.value)
    monkeypatch.setattr(arrow, "PART_BYTES", 4096)  # parts, and spans narrowed to a few lines
    monkeypatch.setattr(arrow, "SPAN_BYTES", 300)
    monkeypatch.setattr(
        csv, "_slow_body", lambda *a: pytest.fail("read the whole file line by line")
    )
    with pytest.raises(IngestError) as found:
        read_wide_csv(path)
    assert str(found.value) == str(whole.value)


def _slow_arguments(path):
    """_slow_body's arguments for a _spiral_csv file (preamble of two lines, then the header)."""
    header = path.read_text(errors="replace").splitlines()[2].split(",")
    return path, 3, header, ",", [1, 2, 3, 4, 5, 6, 7], 2


def test_line_by_line_reading_takes_microsecond_times_beyond_the_coordinate_bound(tmp_path):
    """A cell pyarrow does not take for missing ("N/a") sends the file line by line; its time, in
    microseconds, is not held to the bound on coordinates (20 s is 2e7 us)."""
    path, t, hand = _spiral_csv(tmp_path / "us.csv", time_header="time_us")
    lines = path.read_text().splitlines()
    lines[3:] = [
        ",".join([str(f), f"{f * 50_000}"] + line.split(",")[2:])
        for f, line in enumerate(lines[3:])
    ]
    lines[10] = ",".join(lines[10].split(",")[:2] + ["N/a"] + lines[10].split(",")[3:])
    path.write_text("\n".join(lines) + "\n")
    recording = read_wide_csv(path)
    assert recording.n_frames == 400 and recording.time_s[-1] == pytest.approx(19.95)
    assert np.isnan(recording.positions[7, 0, 0]) and np.allclose(
        recording.positions[8:, 0], hand[8:] - 10, atol=1e-3
    )


def test_the_quality_report_is_typed_and_round_trips(tmp_path, database):
    from ingest import QualityReport, read_demonstration

    options = IngestOptions(
        **SAMPLE_OPTIONS, n_samples=database.n_samples, duration_s=database.duration_s
    )
    demo = ingest_file(SAMPLES / "spiral_a.csv", options, database.trajectories)
    q = demo.quality
    assert (
        isinstance(q, QualityReport)
        and q.frames == q["frames"] > 400
        and 0 < q.missing_fraction < 0.2
    )
    assert q.alignment["method"] == "database" and q.markers == len(q.marker_labels) == 3
    write_demonstration(tmp_path / "d.mcap", demo)
    again = read_demonstration(tmp_path / "d.mcap").quality
    assert isinstance(again, QualityReport) and again == q
    assert QualityReport.from_dict({"frames": 3, "from_the_future": 1}).extra == {
        "from_the_future": 1
    }
