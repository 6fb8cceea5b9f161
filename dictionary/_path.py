"""The lasso's homotopy path: where the answer is unique, its support and the answer itself.

The lasso's path from lambda_max down is piecewise linear (LARS with drops,
Efron et al. 2004): with A the active bases and s their signs, x_A moves
along G_AA^-1 s as lambda falls, until an inactive basis's correlation
reaches the boundary (it joins) or an active weight reaches zero (it
leaves). At each event x_A is solved afresh from G_AA x_A = c_A - mu s, so
no error accumulates over the steps. Followed to the requested lambda, A is
the support and x the answer.

The walk is only trusted where it can be checked (``Selector._solve``):
``LassoProblem.polish`` solves the support's system exactly, the KKT
conditions on every basis certify it, and it must be the lasso's only
answer (``LassoProblem.unique``). Then it starts Clarabel's working set,
and whichever twin walked, the answer is the same. Where bases at the
boundary are dependent the walk's choice among the equally good answers
would depend on rounding, so it is not used. The kernel
(``dictionary._path_kernel``) is the same walk in compiled code, step for
step; the two may round differently.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgesv  # numpy's solve, without its 5 us of wrapping a step

from dictionary import compiled

STEPS_PER_BASIS = 4  # joins and leaves followed, per basis, before the walk gives up
# What numpy spends on a walk, per basis, against the compiled twin's loading
# (dictionary.compiled): 1.7 ms over the 96 bases (benchmarks/bench_select.py).
NUMPY_S_PER_BASIS = 1.8e-5


def _load_kernel():
    from dictionary._path_kernel import path_weights

    return path_weights


def walk_numpy_s(n_bases: int) -> float:
    """What one lasso selection over ``n_bases`` spends walking its path in numpy, the estimate
    ``dictionary.compiled`` weighs against loading the compiled walk.

    Parameters
    ----------
    n_bases : int
        Bases in the database.

    Returns
    -------
    float
        Seconds.
    """
    return n_bases * NUMPY_S_PER_BASIS


def weights_at(gram: np.ndarray, c: np.ndarray, lam: float) -> np.ndarray | None:
    """The weights at ``lam`` on the path of min x^T G x - 2 c^T x + lam ||x||_1, or None where
    the walk cannot follow it (a singular step, or more than STEPS_PER_BASIS events a basis)."""
    kernel = compiled.kernel(_load_kernel, walk_numpy_s(len(c)))
    try:
        if kernel is not None:
            x, reached = kernel(gram, c, lam, STEPS_PER_BASIS * len(c))
        else:
            with compiled.numpy_time():
                x, reached = _walk(gram, c, lam, STEPS_PER_BASIS * len(c))
    except np.linalg.LinAlgError:  # (nearly) dependent bases on the path
        return None
    return x if reached else None


def _walk(gram: np.ndarray, c: np.ndarray, lam: float, max_steps: int) -> tuple[np.ndarray, bool]:
    """The numpy twin of ``_path_kernel.path_weights``: (x, whether lam was reached)."""
    target = lam / 2.0  # the path's correlations sit at lam / 2 on the support
    n = len(c)
    x = np.zeros(n)
    j = int(np.argmax(np.abs(c)))
    mu = abs(float(c[j]))
    if mu <= target:
        return x, True
    active = [j]
    # Each basis's c_i and, once active, its sign: the right-hand sides [c_A, s] in one array.
    sides = np.zeros((n, 2))
    sides[:, 0], sides[j, 1] = c, np.sign(c[j])
    free = np.ones(n, dtype=bool)
    free[j] = False
    left = -1  # the basis that just left: at the boundary, but moving inwards
    buffers = np.empty((3, 2, n))
    for _ in range(max_steps):
        cols, s, both = _on_active(gram, active, sides, mu)
        x_active, v = both[:, 0], both[:, 1]
        moved = cols @ both
        r, a = c - moved[:, 0], moved[:, 1]
        join = _join_times(mu, r, a, free, buffers)
        if left >= 0:
            join[left] = np.inf
        leave = _leave_times(x_active, v, s)
        joins, leaves = int(np.argmin(join)), int(np.argmin(leave))
        step = min(float(join[joins]), float(leave[leaves]), mu - target)
        mu -= step
        x[active] = x_active + step * v
        if step == leave[leaves] and step < join[joins]:
            left = active.pop(leaves)
            x[left], free[left], sides[left, 1] = 0.0, True, 0.0
        elif step == join[joins] and mu > target:
            active.append(joins)
            sides[joins, 1] = np.sign(r[joins] - step * a[joins])
            free[joins], left = False, -1
        else:
            return x, True
    return x, False


def _on_active(gram: np.ndarray, active: list[int], sides: np.ndarray, mu: float) -> tuple:
    """The active columns of G, the signs s and [x_A v] at mu: G_AA x_A = c_A - mu s, and x_A
    moves along v = G_AA^-1 s as mu falls.

    Solved afresh at each event, so no error builds up over the steps (and not as G_AA^-1 c_A less
    mu v, which cancels digits where bases are nearly dependent).
    """
    cols = gram[:, active]
    rhs = sides[active]
    rhs[:, 0] -= mu * rhs[:, 1]
    _, _, both, singular = dgesv(cols[active], rhs)
    if singular:
        raise np.linalg.LinAlgError("the active bases' Gram matrix is singular")
    return cols, rhs[:, 1], both


def _join_times(
    mu: float, r: np.ndarray, a: np.ndarray, free: np.ndarray, buffers: np.ndarray
) -> np.ndarray:
    """How far mu falls before each free basis's correlation r - t a meets the boundary +-(mu - t),
    from below and from above (inf for the active ones)."""
    gaps, rates, times = buffers
    np.subtract(mu, r, out=gaps[0])
    np.add(mu, r, out=gaps[1])
    np.maximum(gaps, 0.0, out=gaps)
    np.subtract(1.0, a, out=rates[0])
    np.add(1.0, a, out=rates[1])
    times.fill(np.inf)
    np.divide(gaps, rates, out=times, where=(rates > 0.0) & free)
    return times.min(axis=0)


def _leave_times(x_active: np.ndarray, v: np.ndarray, s: np.ndarray) -> np.ndarray:
    """How far mu falls before each active weight, moving against its sign, reaches zero."""
    leave = np.full(len(x_active), np.inf)
    np.divide(-x_active, v, out=leave, where=v * s < 0.0)
    return np.maximum(leave, 0.0, out=leave)
