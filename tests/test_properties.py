"""Property-based tests: random valid files round-trip, random junk only ever raises the toolkit's
input error."""

import contextlib
import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ingest import IngestError, fill_gaps, parse_axes, read_recording, reject_outliers

SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
coordinate = st.floats(min_value=-5000, max_value=5000, allow_nan=False, width=64).filter(
    lambda v: v != 0.0
)


@st.composite
def wide_recordings(draw):
    n_markers = draw(st.integers(1, 4))
    n_frames = draw(st.integers(10, 40))
    values = np.array(
        draw(
            st.lists(
                coordinate, min_size=n_frames * n_markers * 3, max_size=n_frames * n_markers * 3
            )
        )
    ).reshape(n_frames, n_markers, 3)
    unseen = np.array(
        draw(
            st.lists(
                st.sampled_from(["seen", "seen", "seen", "empty", "nan", "zeros"]),
                min_size=n_frames * n_markers,
                max_size=n_frames * n_markers,
            )
        )
    )
    unseen = unseen.reshape(n_frames, n_markers)
    # 20 us to 50 ms between frames (50 kHz to 20 Hz): faster than any motion capture is refused as
    # a unit error
    steps = draw(st.lists(st.integers(20, 50_000), min_size=n_frames, max_size=n_frames))
    micros = np.cumsum(steps)
    return values, unseen, micros, draw(st.sampled_from([",", "\t", ";"])), draw(st.booleans())


def _wide_text(values, unseen, micros, delimiter, in_us):
    n_frames, n_markers, _ = values.shape
    header = ["frame", "time (us)" if in_us else "time (s)"]
    header += [f"LED{m} {a}" for m in range(n_markers) for a in "XYZ"]
    lines = ["Units" + delimiter + "mm", delimiter.join(header)]
    for f in range(n_frames):
        cells = [str(f), str(int(micros[f])) if in_us else repr(float(micros[f]) / 1e6)]
        for m in range(n_markers):
            kind = unseen[f, m]
            cells += {
                "seen": [repr(float(v)) for v in values[f, m]],
                "empty": ["", "", ""],
                "nan": ["nan", "NaN", "nan"],
                "zeros": ["0", "0", "0"],
            }[kind]
        lines.append(delimiter.join(cells))
    return "\n".join(lines) + "\n"


@SETTINGS
@given(wide_recordings())
def test_random_wide_files_round_trip(tmp_path, sample):
    values, unseen, micros, delimiter, in_us = sample
    path = tmp_path / "r.csv"
    path.write_text(_wide_text(values, unseen, micros, delimiter, in_us))
    rec = read_recording(path)
    expected = values.copy()
    expected[unseen != "seen"] = np.nan
    assert rec.labels == tuple(f"LED{m}" for m in range(values.shape[1]))
    assert np.array_equal(np.isnan(rec.positions), np.isnan(expected))
    assert np.array_equal(rec.positions[~np.isnan(expected)], expected[~np.isnan(expected)])
    assert np.allclose(rec.time_s, (micros - micros[0]) / 1e6, rtol=0, atol=1e-12)


@SETTINGS
@given(wide_recordings())
def test_random_long_files_round_trip(tmp_path, sample):
    values, unseen, micros, _, _ = sample
    rows = ["tcm,led,x,y,z,time_us"]
    for f, m in itertools.product(range(values.shape[0]), range(values.shape[1])):
        if unseen[f, m] == "seen":
            rows.append(
                f"2,{m + 1},"
                + ",".join(repr(float(v)) for v in values[f, m])
                + f",{int(micros[f])}"
            )
        elif unseen[f, m] == "zeros":
            rows.append(f"2,{m + 1},0,0,0,{int(micros[f])}")
    seen_frames = sorted(
        {
            micros[f]
            for f in range(values.shape[0])
            for m in range(values.shape[1])
            if unseen[f, m] in ("seen", "zeros")
        }
    )
    path = tmp_path / "l.csv"
    path.write_text("\n".join(rows) + "\n")
    markers_present = {
        m
        for f in range(values.shape[0])
        for m in range(values.shape[1])
        if unseen[f, m] in ("seen", "zeros")
    }
    if len(seen_frames) < 10:
        try:
            read_recording(path)
        except IngestError as exc:
            assert "frames" in str(exc)
        return
    rec = read_recording(path)
    assert rec.labels == tuple(f"2:{m + 1}" for m in sorted(markers_present))
    assert np.allclose(rec.time_s, (np.array(seen_frames) - seen_frames[0]) / 1e6, atol=1e-12)
    frame_of = {t: i for i, t in enumerate(seen_frames)}
    for f, m in itertools.product(range(values.shape[0]), sorted(markers_present)):
        if unseen[f, m] == "seen":
            assert np.array_equal(
                rec.positions[frame_of[micros[f]], rec.labels.index(f"2:{m + 1}")], values[f, m]
            )


@SETTINGS
@given(st.binary(min_size=0, max_size=3000), st.sampled_from([".csv", ".txt", ".c3d", ".mcap"]))
def test_junk_only_raises_the_input_error(tmp_path, data, suffix):
    path = tmp_path / f"junk{suffix}"
    path.write_bytes(data)
    try:
        read_recording(path)
    except IngestError as exc:
        assert str(exc).startswith(str(path))


@SETTINGS
@given(st.text(max_size=400), st.sampled_from([",", ";", "\t"]))
def test_junk_text_only_raises_the_input_error(tmp_path, text, delimiter):
    path = tmp_path / "junk.csv"
    path.write_text(
        "frame"
        + delimiter
        + "time (s)"
        + delimiter
        + "A X"
        + delimiter
        + "A Y"
        + delimiter
        + "A Z\n"
        + text.replace(",", delimiter)
    )
    try:
        read_recording(path)
    except IngestError as exc:
        assert str(exc).startswith(str(path))


@SETTINGS
@given(st.lists(st.booleans(), min_size=20, max_size=120), st.floats(0.0, 0.3))
def test_gap_filling_never_touches_seen_samples(missing, max_gap):
    t = np.arange(len(missing)) * 0.01
    track = np.stack([np.sin(t * 7), np.cos(t * 3), t], 1)
    holed = track.copy()
    holed[np.array(missing)] = np.nan
    filled, report = fill_gaps(t, holed, max_gap)
    seen = ~np.array(missing)
    assert np.array_equal(filled[seen], track[seen])
    assert report.filled + report.unfilled <= len(missing)
    assert np.all(np.isfinite(filled) | np.isnan(holed))


@SETTINGS
@given(st.floats(0.1, 3.0), st.floats(0.5, 20.0))
def test_outlier_rejection_keeps_any_movement_slower_than_the_limit(speed, frequency):
    t = np.arange(300) * 0.01
    radius = speed / (2 * np.pi * frequency)  # a circle at exactly `speed` m/s
    track = np.stack(
        [
            radius * np.cos(2 * np.pi * frequency * t),
            radius * np.sin(2 * np.pi * frequency * t),
            0 * t,
        ],
        1,
    )
    assert reject_outliers(t, track, max_speed=speed * 1.01)[1] == 0


@SETTINGS
@given(st.permutations(["x", "y", "z"]), st.lists(st.booleans(), min_size=3, max_size=3))
def test_every_signed_permutation_is_a_rotation_or_reflection(order, signs):
    spec = ",".join(("-" if s else "") + a for a, s in zip(order, signs, strict=True))
    m = parse_axes(spec)
    assert np.allclose(m @ m.T, np.eye(3)) and abs(np.linalg.det(m)) == 1.0


@SETTINGS
@given(st.text(max_size=20))
def test_bad_axes_only_raise_value_error(spec):
    with contextlib.suppress(ValueError):
        parse_axes(spec)


DAMAGE = {  # a way a line goes wrong -> how to do it to a wide row
    "cut": lambda cells: cells[: len(cells) // 2],
    "word": lambda cells: cells[:2] + ["x1"] + cells[3:],
    "no time": lambda cells: cells[:1] + [""] + cells[2:],
    "huge": lambda cells: cells[:2] + ["3e9"] + cells[3:],
    "inf": lambda cells: cells[:2] + ["inf"] + cells[3:],
}


@SETTINGS
@given(wide_recordings(), st.integers(64, 2048), st.integers(40, 600), st.data())
def test_reading_in_parts_reads_and_refuses_as_one_read_does(
    tmp_path, monkeypatch, sample, part, span, data
):
    import ingest._arrow as arrow

    values, unseen, micros, delimiter, in_us = sample
    text = _wide_text(values, unseen, micros, delimiter, in_us)
    lines = text.splitlines()
    if data.draw(st.booleans()):  # damage one row, or two rows' times
        row = data.draw(st.integers(2, len(lines) - 1))
        kind = data.draw(st.sampled_from([*DAMAGE, "repeat"]))
        cells = lines[row].split(delimiter)
        if kind == "repeat":
            cells[1] = lines[row - 1].split(delimiter)[1] if row > 2 else cells[1]
        lines[row] = delimiter.join(DAMAGE[kind](cells) if kind in DAMAGE else cells)
    path = tmp_path / "p.csv"
    path.write_text("\n".join(lines) + "\n")
    whole = _outcome(path)
    monkeypatch.setattr(arrow, "PART_BYTES", part)
    monkeypatch.setattr(arrow, "SPAN_BYTES", span)
    # and grow, part by part
    monkeypatch.setattr(arrow, "_capacity", lambda rows, part_bytes, body_bytes: rows)
    parts = _outcome(path)
    if isinstance(whole, str):
        assert parts == whole
    else:
        assert not isinstance(parts, str), parts
        assert np.array_equal(parts.positions, whole.positions, equal_nan=True)
        assert np.array_equal(parts.time_s, whole.time_s)


def _outcome(path):
    """The recording read from ``path``, or the one-line error."""
    try:
        return read_recording(path)
    except IngestError as exc:
        return str(exc)
