import numpy as np
import pytest

from dictionary import SparseSelector, greedy_residuals
from ingest import IngestOptions, find_movement, ingest_file
from ingest._align import align_to_bases, between
from tests.conftest import SAMPLE_OPTIONS, SAMPLES


def _naive_omp(d, y, k):
    support, r = [], y.copy()
    for _ in range(k):
        score = np.abs(d.T @ r) / np.linalg.norm(d, axis=0)
        score[support] = -np.inf
        support.append(int(score.argmax()))
        x, *_ = np.linalg.lstsq(d[:, support], y, rcond=None)
        r = y - d[:, support] @ x
    return np.linalg.norm(r) / np.linalg.norm(y)


@pytest.fixture(params=["numpy", "compiled"])
def kernels(request, monkeypatch):
    """The alignment's loops run in numpy and in their compiled twins."""
    monkeypatch.setenv("SPIRALKIT_KERNELS", request.param)
    return request.param


def test_the_compiled_greedy_fit_and_resampling_are_numpy_s_to_the_bit(monkeypatch, database):
    """The same arithmetic in the same order: equal residuals and samples, not merely close, on the
    database's bases and on candidates that degenerate (repeated bases, a zero candidate)."""
    rng = np.random.default_rng(8)
    bases = database.trajectories
    d = bases.transpose(0, 2, 1).reshape(len(bases), -1).T
    ys = np.concatenate(
        [rng.normal(size=(40, d.shape[0])), d[:, [3, 3, 7]].T, np.zeros((1, d.shape[0]))]
    )
    twins = np.concatenate([d, d[:, :5]], axis=1)  # bases in the span of those chosen
    t = np.arange(0.0, 6.0, 0.01)
    path = np.stack([np.sin(t), np.cos(3 * t), t**2], axis=1)
    starts = rng.uniform(-0.5, 3.0, 300)
    stops = starts + rng.uniform(0.0, 4.0, 300)  # some run past either end
    got = {}
    for name in ("numpy", "compiled"):
        monkeypatch.setenv("SPIRALKIT_KERNELS", name)
        got[name] = (
            [greedy_residuals(m, ys, k) for m in (d, twins) for k in (1, 4, 7)],
            between(t, path, starts, stops, 100),
        )
    for numpy_value, compiled_value in zip(got["numpy"][0], got["compiled"][0], strict=True):
        np.testing.assert_array_equal(compiled_value, numpy_value)
    np.testing.assert_array_equal(got["compiled"][1], got["numpy"][1])


def test_batched_greedy_fit_matches_a_plain_loop(kernels):
    rng = np.random.default_rng(3)
    d, ys = rng.normal(size=(90, 25)), rng.normal(size=(6, 90))
    ys[0] = d[:, 4] * 2.0 - d[:, 9]  # exactly two bases
    got = greedy_residuals(d, ys, 4)
    assert got == pytest.approx([_naive_omp(d, y, 4) for y in ys], abs=1e-10)
    assert got[0] < 1e-10 and np.all((got >= 0) & (got <= 1))


def test_a_basis_repeated_in_the_database_is_fitted_once_without_dividing_by_zero(kernels):
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 40))
    d = np.stack([a, a, b, 0.5 * b], axis=1)  # rank 2: a fit of 3 or 4 bases repeats one
    ys = np.stack([a + b, a - 3 * b, rng.normal(size=40)])
    got = greedy_residuals(d, ys, 4)
    assert np.all(np.isfinite(got)) and got[:2] == pytest.approx([0.0, 0.0], abs=1e-7)
    assert got[2] == pytest.approx(_naive_omp(d[:, [0, 2]], ys[2], 2), abs=1e-10)


def test_unevenly_spaced_frames_are_interpolated_as_np_interp_does(kernels):
    t = np.cumsum(np.random.default_rng(5).uniform(0.005, 0.015, 300))
    path = np.stack([np.sin(t), np.cos(3 * t), t**2], axis=1)
    # the second runs past the end
    starts, stops = np.array([t[3], t[10]]), np.array([t[200], t[-1] + 0.5])
    even = np.linspace(t[0], t[-1], len(t))  # the same path evenly framed: arithmetic, not search
    path_even = np.stack([np.interp(even, t, path[:, k]) for k in range(3)], axis=1)
    for frames, values in ((t, path), (even, path_even)):
        got = between(frames, values, starts, stops, 50)
        for c in range(2):
            grid = np.linspace(starts[c], stops[c], 50)
            want = np.stack([np.interp(grid, frames, values[:, k]) for k in range(3)], axis=1)
            assert got[c] == pytest.approx(want - want[0], abs=1e-12)


def _recording_of(basis, start_s, duration_s, rate_hz=100.0, noise_m=1e-4, seed=0):
    """A basis played from rest at start_s over duration_s, with rest after and noise."""
    t = np.arange(0.0, start_s + duration_s + 1.0, 1.0 / rate_hz)
    u = np.clip((t - start_s) / duration_s, 0.0, 1.0)
    grid = np.linspace(0.0, 1.0, len(basis))
    path = np.stack([np.interp(u, grid, basis[:, k]) for k in range(3)], axis=1)
    return t, path + np.random.default_rng(seed).normal(0.0, noise_m, path.shape) * 0.05


def test_alignment_recovers_where_a_stored_movement_starts_and_stops(database, kernels):
    t, path = _recording_of(database.trajectories[50], start_s=1.0, duration_s=1.5)
    found = align_to_bases(t, path, 1.09, 2.44, database.trajectories)
    assert found.start_s == pytest.approx(1.0, abs=0.011)
    assert found.stop_s == pytest.approx(2.5, abs=0.011)
    assert found.residual < 0.02 < found.residual_detected


def test_alignment_never_makes_the_fit_worse(database):
    t, path = _recording_of(database.trajectories[7], start_s=1.0, duration_s=1.2)
    found = align_to_bases(t, path, 1.0, 2.2, database.trajectories, window_s=0.0)
    assert (found.start_s, found.stop_s) == (1.0, 2.2)
    assert found.residual == found.residual_detected


def test_rest_jitter_does_not_widen_the_movement():
    t = np.arange(0.0, 5.0, 0.01)
    u = np.clip((t - 2.0) / 1.5, 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    path = np.stack([0.05 * s, 0.02 * np.sin(6 * s), np.zeros_like(s)], axis=1)
    # The hand circles by a fraction of a millimetre at 2-4 mm/s all through the rest before the
    # movement and into its start, as drift and filled gaps do: never below 0.5 % of the peak.
    fade = np.clip((2.4 - t) / 0.4, 0.0, 1.0)
    amplitude = 3e-4 * fade * (1 + 0.3 * np.sin(2 * np.pi * 0.3 * t))
    path[:, 1] += amplitude * np.cos(2 * np.pi * 1.7 * t)
    path[:, 2] += amplitude * np.sin(2 * np.pi * 1.7 * t)
    segment = find_movement(t, path)
    assert 1.75 < t[segment.start] <= 2.1
    assert 3.4 <= t[segment.stop] < 3.7


def test_shipped_samples_select_fewer_than_ten_bases(paper_database):
    database = paper_database  # the paper's claim, on the paper's database
    options = IngestOptions(
        **SAMPLE_OPTIONS, n_samples=database.n_samples, duration_s=database.duration_s
    )
    for name in ("spiral_a", "spiral_b", "spiral_c"):
        demo = ingest_file(SAMPLES / f"{name}.csv", options, bases=database.trajectories)
        assert demo.quality["alignment"]["method"] == "database"
        sel = (
            SparseSelector.paper(lam=0.001, k=4)
            .fit(database.matrix, demo.trajectory.ravel())
            .selection_
        )
        assert 4 <= sel.nnz < 10, name
        assert sel.relative_error < 0.05, name


def test_a_batch_loads_the_kernels_only_when_its_recordings_pay_for_them(monkeypatch):
    from dictionary import compiled
    from ingest import plan_kernels

    monkeypatch.setenv("SPIRALKIT_KERNELS", "auto")
    monkeypatch.setattr(compiled, "_LEDGER", compiled._Ledger())
    assert not plan_kernels(10)  # a few recordings: numpy, no load
    assert not plan_kernels(10, numpy_s=0.1)
    assert plan_kernels(10, numpy_s=compiled.COLD_START_S)  # ten best-subset searches ahead
    monkeypatch.setattr(compiled, "_LEDGER", compiled._Ledger())
    assert plan_kernels(1000)
    monkeypatch.setenv("SPIRALKIT_KERNELS", "numpy")
    monkeypatch.setattr(compiled, "_LEDGER", compiled._Ledger())
    assert not plan_kernels(10**6)
