"""Cleaning choices: outliers, rigid rebuild, long gaps, splitting, overrides, scale, origin,
timing."""

import numpy as np
import pytest

from ingest import (
    IngestError,
    IngestOptions,
    Recording,
    ingest_recording,
    reject_outliers,
    rigid_fill,
    split_recording,
)

RATE = 100.0


def _spiral(t, start, duration=1.5, radius=40.0):
    u = np.clip((t - start) / duration, 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    return np.stack(
        [radius * s * np.cos(4 * np.pi * s), radius * s * np.sin(4 * np.pi * s), 30 * s], 1
    )


def _recording(hand, t, offsets=((0, 30, 0), (26, -15, 0), (-26, -15, 8), (0, 0, 20))):
    """A rigid hand of LEDs (mm) that also turns about z as it moves."""
    angle = 0.3 * np.sin(t)
    rot = np.stack(
        [
            np.stack([np.cos(angle), -np.sin(angle), 0 * angle], 1),
            np.stack([np.sin(angle), np.cos(angle), 0 * angle], 1),
            np.stack([0 * angle, 0 * angle, 1 + 0 * angle], 1),
        ],
        1,
    )
    positions = (
        hand[:, None, :] + np.einsum("fij,mj->fmi", rot, np.asarray(offsets, float)) + 1000.0
    )
    return Recording(
        time_s=t,
        positions=positions,
        labels=tuple(f"L{i}" for i in range(len(offsets))),
        units="mm",
        rate_hz=RATE,
        source="synthetic.csv",
    )


def _options(**kw):
    return IngestOptions(**{"n_samples": 100, "duration_s": 1.2, "align": "none", **kw})


T = np.arange(0, 5.0, 1 / RATE)


def test_spikes_are_removed_and_real_motion_kept():
    track = _spiral(T, 1.0)
    spiky = track.copy()
    spiky[[150, 151, 300]] += [400.0, -300.0, 0.0]  # a glitch of two frames and one of one
    cleaned, removed = reject_outliers(T, spiky, max_speed=10_000.0)  # 10 m/s in mm/s
    assert removed == 3 and np.isnan(cleaned[[150, 151, 300]]).all()
    assert np.array_equal(cleaned[~np.isnan(cleaned[:, 0])], track[~np.isnan(cleaned[:, 0])])
    assert reject_outliers(T, track, 10_000.0)[1] == 0


def test_rigid_rebuild_puts_a_missing_led_where_it_was():
    rec = _recording(_spiral(T, 1.0), T)
    holed = rec.positions.copy()
    holed[100:160, 2] = np.nan  # 0.6 s: far beyond what interpolation may bridge
    filled, rebuilt = rigid_fill(holed, tolerance=5.0)
    assert rebuilt == 60
    assert np.abs(filled[100:160, 2] - rec.positions[100:160, 2]).max() < 1e-6


def test_rigid_rebuild_refuses_markers_that_do_not_move_together():
    rec = _recording(_spiral(T, 1.0), T)
    loose = rec.positions.copy()
    loose[:, 3] += np.stack([50 * np.sin(3 * T), 0 * T, 0 * T], 1)  # a marker that slides about
    loose[100:160, 2] = np.nan
    _, rebuilt = rigid_fill(loose, tolerance=5.0)
    assert rebuilt < 60


def test_long_gaps_are_refused_or_cut_never_bridged():
    rec = _recording(_spiral(T, 2.6, duration=1.4), T)
    holed = rec.positions.copy()
    holed[80:130] = np.nan  # every LED out for 0.5 s, before the movement
    rec = Recording(
        time_s=T, positions=holed, labels=rec.labels, units="mm", rate_hz=RATE, source="gap.csv"
    )
    with pytest.raises(IngestError, match="not seen for 0.5.*`long_gaps` cut"):
        ingest_recording(rec, _options())
    demo = ingest_recording(rec, _options(long_gaps="cut"))
    assert demo.quality["cut_s"] == [[0.8, 1.29]] and demo.quality["kept_s"][0] == pytest.approx(
        1.3
    )
    assert any("cut at 1 long gap" in w for w in demo.quality["warnings"])


def test_split_finds_each_movement():
    hand = _spiral(T, 0.5, duration=1.2) + _spiral(T, 3.0, duration=1.2)
    demos = split_recording(_recording(hand, T), _options())
    assert len(demos) == 2
    assert demos[0].quality["segment_s"][0] == pytest.approx(0.5, abs=0.08)
    assert demos[1].quality["segment_s"][0] == pytest.approx(3.0, abs=0.08)
    assert [d.quality["movement"] for d in demos] == [1, 2]
    one = ingest_recording(_recording(hand, T), _options())
    assert one.quality["duration_s"] > 3.0  # without --split: first motion to last


def test_start_and_end_override_detection():
    demo = ingest_recording(_recording(_spiral(T, 1.0), T), _options(start_s=0.9, end_s=2.7))
    assert (
        demo.quality["segment_s"] == pytest.approx([0.9, 2.7])
        and demo.quality["alignment"]["method"] == "given"
    )
    with pytest.raises(IngestError, match="`end_s`: 1.0 s must come after `start_s`"):
        ingest_recording(_recording(_spiral(T, 1.0), T), _options(start_s=2.0, end_s=1.0))


def test_scale_auto_matches_the_database_extent(database):
    options = IngestOptions(
        scale="auto", n_samples=database.n_samples, duration_s=database.duration_s
    )
    demo = ingest_recording(_recording(_spiral(T, 1.0), T), options, database.trajectories)
    target = np.median(np.ptp(database.trajectories, axis=1).max(axis=1))
    assert demo.quality["extent_m"] == pytest.approx(target, rel=1e-9)
    with pytest.raises(IngestError, match="auto needs the database"):
        ingest_recording(_recording(_spiral(T, 1.0), T), _options(scale="auto"))


def test_origin_and_timing_choices():
    rec = _recording(_spiral(T, 1.0), T)
    centred = ingest_recording(rec, _options(origin="centroid"))
    assert np.allclose(centred.trajectory.mean(axis=0), 0, atol=1e-12)
    even = ingest_recording(rec, _options(timing="arclength")).trajectory
    steps = np.linalg.norm(np.diff(even, axis=0), axis=1)
    assert steps.std() / steps.mean() < 0.05 and np.allclose(even[0], 0)
    timed = ingest_recording(rec, _options()).trajectory
    steps = np.linalg.norm(np.diff(timed, axis=0), axis=1)
    assert steps.std() / steps.mean() > 0.3  # minimum jerk: slow, fast, slow


def test_quality_report_says_what_cleaning_did():
    rec = _recording(_spiral(T, 1.0), T)
    positions = rec.positions.copy()
    positions[200, 0] += 500.0  # a spike
    positions[120:135, 1] = np.nan  # a short occlusion
    noisy = Recording(
        time_s=T,
        positions=positions + np.random.default_rng(0).normal(0, 0.3, positions.shape),
        labels=rec.labels,
        units="mm",
        rate_hz=RATE,
        source="q.csv",
    )
    q = ingest_recording(noisy, _options(rigid=False)).quality
    assert q["outliers_removed"] == 1 and q["per_marker"]["L0"]["outliers_removed"] == 1
    # the occlusion, the spike
    assert q["gaps_filled"] == 2 and q["longest_gap_filled_s"] == pytest.approx(0.16)
    assert 0.05e-3 < q["noise_m"] < 0.5e-3
    for key in ("missing_fraction_per_marker", "segment_s", "scale", "warnings", "units", "kept_s"):
        assert key in q
    assert q["warnings"] == []
    fast = _recording(_spiral(T, 1.0, duration=0.25, radius=400.0), T)
    warnings = ingest_recording(fast, _options()).quality["warnings"]
    assert any("short" in w for w in warnings) and any("fast" in w for w in warnings)
    assert any("raise `cutoff_hz`" in w for w in warnings)


def _holed_noisy_recording():
    rec = _recording(_spiral(T, 1.0), T)
    positions = rec.positions + np.random.default_rng(1).normal(0, 0.3, rec.positions.shape)
    positions[200, 0] += 500.0  # a spike
    positions[120:135, 1] = np.nan  # a short occlusion
    positions[300:420, 2] = np.nan  # a long one, rebuilt rigidly
    positions[0:3, 3] = np.nan  # at the start: left missing
    return Recording(
        time_s=T, positions=positions, labels=rec.labels, units="mm", rate_hz=RATE, source="r.csv"
    )


def test_cleaning_in_place_gives_the_raw_samples_back():
    rec = _holed_noisy_recording()
    raw = rec.positions.copy()
    demo = ingest_recording(rec, _options(max_gap_s=0.2))
    assert demo.quality["outliers_removed"] == 1 and demo.quality["markers_rebuilt_rigid"] > 0
    assert np.array_equal(rec.positions, raw, equal_nan=True)  # bit for bit, NaN where unseen
    # a refusal after cleaning puts them back too
    with pytest.raises(IngestError, match="keep 6 frames"):
        ingest_recording(rec, _options(max_gap_s=0.2, start_s=1.0, end_s=1.05))
    assert np.array_equal(rec.positions, raw, equal_nan=True)


def test_threads_clean_as_one_thread_does(monkeypatch):
    import ingest._ingest as module

    rec = _holed_noisy_recording()
    one = ingest_recording(rec, _options(max_gap_s=0.2))
    monkeypatch.setattr(module, "threads_for", lambda size: 3)
    three = ingest_recording(rec, _options(max_gap_s=0.2))
    assert np.array_equal(one.trajectory, three.trajectory)
    assert one.quality["per_marker"] == three.quality["per_marker"]


def test_column_major_recording_cleans_like_a_c_ordered_one():
    rec = _holed_noisy_recording()
    # (markers, 3, frames) in memory
    column_major = rec.positions.transpose(1, 2, 0).copy().transpose(2, 0, 1)
    assert column_major.strides[0] == 8
    other = Recording(
        time_s=T,
        positions=column_major,
        labels=rec.labels,
        units="mm",
        rate_hz=RATE,
        source="r.csv",
    )
    a, b = (
        ingest_recording(rec, _options(max_gap_s=0.2)),
        ingest_recording(other, _options(max_gap_s=0.2)),
    )
    assert (
        np.allclose(a.trajectory, b.trajectory, atol=1e-12)
        and a.quality["per_marker"] == b.quality["per_marker"]
    )


@pytest.mark.parametrize("cutoff", [4.0, 8.0, 20.0])
def test_lowpass_matches_scipy_forward_backward_butterworth(cutoff):
    from scipy.signal import butter, sosfiltfilt

    from ingest import lowpass

    rng = np.random.default_rng(2)
    t = np.arange(0, 30, 1 / RATE)
    signal = np.stack(
        [np.sin(2 * np.pi * 0.7 * t), np.cos(3 * t) + 0.1 * t, 0.2 * np.sin(2 * np.pi * 12 * t)], 1
    )
    signal += rng.normal(0, 0.02, signal.shape)
    ours = lowpass(signal, RATE, cutoff)
    # The same filter: equal to rounding once four periods of the cut-off from the ends, and close
    # at the ends too when scipy's odd extension is as long as ours.
    theirs = sosfiltfilt(butter(4, cutoff, fs=RATE, output="sos"), signal, axis=0, padlen=600)
    margin = int(4 * RATE / cutoff)
    assert np.abs(ours - theirs)[margin:-margin].max() < 1e-6
    assert np.abs(ours - theirs).max() < 1e-3
    assert np.array_equal(lowpass(signal, RATE, 0.0), signal)  # off
