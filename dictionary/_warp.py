"""A monotone time warp of a demonstration, estimated jointly with its sparse code.

A person's timing is not the database's power-law timing, and on a spiral a
timing error is a phase error: the same path drawn faster at first lands
each sample on another turn, and the lasso pays for it with more bases.

The warp w maps the database's grid (sample i) to the demonstration's own
time (sample w(i)), so that y(w(i)) is where the person was when a stored
movement is at sample i. It is piecewise linear over ``segments`` equal
stretches, fixed at both ends (ingestion found the movement's start and
stop), with every slope within [1/max_slope, max_slope]: the smoothness
bound. Dynamic programming finds the best such warp for a target exactly,
over knot values on a grid of the demonstration's samples.

Selection alternates: code the demonstration, warp it towards its k-basis
reconstruction, code the warped one again; a round is kept only while the
k-basis error falls, so the warp never makes a fit worse.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

SEGMENTS = 8
MAX_SLOPE = 2.0
ROUNDS = 4
KNOT_VALUES = 101  # a knot's possible places: every other sample of a 200-sample movement
REFINE_SAMPLES, REFINE_STEPS = 2.0, 17  # then within two samples of that, every quarter sample


def resample(y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """y (n, 3) at fractional sample indices ``at`` (linear interpolation)."""
    index = np.arange(len(y))
    return np.stack([np.interp(at, index, y[:, k]) for k in range(y.shape[1])], axis=1)


def dp_warp(
    target: np.ndarray, demo: np.ndarray, *, segments: int = SEGMENTS, max_slope: float = MAX_SLOPE
) -> np.ndarray:
    """The warp (sample indices into ``demo``, one per sample of ``target``) minimising
    sum_i |demo(w(i)) - target(i)|^2 over piecewise-linear monotone warps with bounded slopes.

    Two passes: knots on a grid of every other sample, then each knot within two samples of the
    first answer at a quarter-sample step (a sample is millimetres on a spiral's outer turn).

    Parameters
    ----------
    target : ndarray of shape (M, 3)
    demo : ndarray of shape (M, 3)
    segments : int
        Linear stretches of the warp.
    max_slope : float
        Each stretch's slope within [1/max_slope, max_slope].

    Returns
    -------
    ndarray of shape (M,)
        Increasing sample indices into ``demo``, w[0] = 0 and w[-1] = M - 1.
    """
    n = len(target)
    coarse = np.tile(np.linspace(0.0, n - 1, min(n, KNOT_VALUES)), (segments + 1, 1))
    knots = _dp(target, demo, coarse, segments, max_slope)
    fine = np.clip(
        knots[:, None] + np.linspace(-REFINE_SAMPLES, REFINE_SAMPLES, REFINE_STEPS)[None], 0, n - 1
    )
    knots = _dp(target, demo, fine, segments, max_slope)
    return np.interp(np.arange(n), np.linspace(0.0, n - 1, segments + 1), knots)


def _at_samples(y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """y (n, 3) at fractional sample indices ``at`` (any shape, within [0, n - 1]): what
    ``resample`` gives, by indexing instead of a search (the same arithmetic as np.interp, so the
    same values)."""
    j = np.minimum(at.astype(int), len(y) - 2)
    f = (at - j)[..., None]
    out = (y[j + 1] - y[j]) * f + y[j]
    last = at == len(y) - 1
    out[last] = y[-1]  # np.interp returns the last value itself there
    return out


def _dp(
    target: np.ndarray, demo: np.ndarray, candidates: np.ndarray, segments: int, max_slope: float
) -> np.ndarray:
    """Knot values (segments + 1,), each from its row of ``candidates``, first 0 and last n - 1."""
    n = len(target)
    grid = np.linspace(0.0, n - 1, segments + 1)
    span = grid[1] - grid[0]
    m = candidates.shape[1]
    cost = np.where(np.isclose(candidates[0], 0.0), 0.0, np.inf)
    choice = np.zeros((segments, m), dtype=int)
    # the stretch each sample lies in
    owner = np.minimum((np.arange(n) / span).astype(int), segments - 1)
    for s in range(segments):
        a, b = candidates[s], candidates[s + 1]
        slope = (b[None, :] - a[:, None]) / span
        allowed = (
            (slope >= 1.0 / max_slope - 1e-12)
            & (slope <= max_slope + 1e-12)
            & np.isfinite(cost)[:, None]
        )
        if s == segments - 1:
            allowed &= np.isclose(b, n - 1)[None, :]  # the warp ends where the demonstration ends
        samples = np.flatnonzero(owner == s)
        u = (samples - grid[s]) / span
        ia, ib = np.nonzero(allowed)  # only the pairs the slope bound admits from a reachable knot
        at = np.clip(a[ia, None] + u[None, :] * (b[ib] - a[ia])[:, None], 0, n - 1)
        seg = np.sum((_at_samples(demo, at) - target[samples][None]) ** 2, axis=(1, 2))
        total = np.full((m, m), np.inf)
        total[ia, ib] = cost[ia] + seg  # (a, b)
        choice[s] = np.argmin(total, axis=0)
        cost = total[choice[s], np.arange(m)]
    return backtrack(candidates, choice, cost)


def backtrack(candidates: np.ndarray, choice: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """The knots of the cheapest warp, from the last knot's costs and each stretch's best first
    knot."""
    segments = len(choice)
    knots = np.empty(segments + 1)
    j = int(np.argmin(cost))
    knots[-1] = candidates[-1, j]
    for s in range(segments - 1, -1, -1):
        j = choice[s, j]
        knots[s] = candidates[s, j]
    return knots


def alternate(
    code: Callable[[np.ndarray], tuple[object, np.ndarray, float]],
    y: np.ndarray,
    *,
    segments: int = SEGMENTS,
    max_slope: float = MAX_SLOPE,
    rounds: int = ROUNDS,
):
    """Alternate coding and warping; returns (the best code, its warp, the warped demonstration).

    code : y (n, 3) -> (result, its k-basis reconstruction (n, 3), its k-basis relative error).
    """
    identity = np.arange(len(y), dtype=float)
    best, reconstruction, error = code(y)
    best_warp, best_y = identity, y
    for _ in range(rounds):
        warp = dp_warp(reconstruction, y, segments=segments, max_slope=max_slope)
        warped = resample(y, warp)
        result, candidate, candidate_error = code(warped)
        if candidate_error >= error * (1 - 1e-3):
            break
        best, reconstruction, error, best_warp, best_y = (
            result,
            candidate,
            candidate_error,
            warp,
            warped,
        )
    return best, best_warp, best_y
