"""The lasso's homotopy walk (``dictionary._path``) in compiled code, step for step."""

from __future__ import annotations

import numpy as np
from numba import njit

jit = njit(cache=True, nogil=True, error_model="numpy")


@jit
def path_weights(
    gram: np.ndarray, c: np.ndarray, lam: float, max_steps: int
) -> tuple[np.ndarray, bool]:  # pragma: no cover - compiled
    """The weights at ``lam`` on the lasso's path and whether it was reached
    (``dictionary._path._walk``)."""
    n = len(c)
    target = lam / 2.0
    x = np.zeros(n)
    j = 0
    for i in range(n):
        if abs(c[i]) > abs(c[j]):
            j = i
    mu = abs(c[j])
    if mu <= target:
        return x, True
    active, signs = np.empty(n, dtype=np.int64), np.empty(n)
    free = np.ones(n, dtype=np.bool_)
    r, a = np.empty(n), np.empty(n)
    m, left = 1, -1
    active[0], signs[0], free[j] = j, np.sign(c[j]), False
    for _ in range(max_steps):
        both = _on_active(gram, c, active[:m], signs[:m], mu)
        _correlations(gram, c, active[:m], both, r, a)
        join, joins = _first_join(mu, r, a, free, left)
        leave, leaves = _first_leave(both, signs[:m])
        step = min(join, leave, mu - target)
        mu -= step
        for p in range(m):
            x[active[p]] = both[p, 0] + step * both[p, 1]
        if step == leave and step < join:
            left = active[leaves]
            x[left], free[left] = 0.0, True
            for p in range(leaves, m - 1):
                active[p], signs[p] = active[p + 1], signs[p + 1]
            m -= 1
        elif step == join and mu > target:
            active[m], signs[m], free[joins] = joins, np.sign(r[joins] - step * a[joins]), False
            m += 1
            left = -1
        else:
            return x, True
    return x, False


@jit
def _on_active(gram, c, active, signs, mu):  # pragma: no cover - compiled
    """[x_A v]: G_AA x_A = c_A - mu s and G_AA v = s (``dictionary._path._on_active``)."""
    m = len(active)
    factor, rhs = np.empty((m, m)), np.empty((m, 2))
    for p in range(m):
        for q in range(m):
            factor[p, q] = gram[active[p], active[q]]
        rhs[p, 0], rhs[p, 1] = c[active[p]] - mu * signs[p], signs[p]
    return np.linalg.solve(factor, rhs)


@jit
def _correlations(gram, c, active, both, r, a):  # pragma: no cover - compiled
    """r = c - G_:A x_A and a = G_:A v, in place."""
    for i in range(len(c)):
        moved_x, moved_v = 0.0, 0.0
        for p in range(len(active)):
            moved_x += gram[i, active[p]] * both[p, 0]
            moved_v += gram[i, active[p]] * both[p, 1]
        r[i], a[i] = c[i] - moved_x, moved_v


@jit
def _first_join(mu, r, a, free, left):  # pragma: no cover - compiled
    """The free basis whose correlation meets the boundary first, and how far mu falls till then."""
    join, joins = np.inf, -1
    for i in range(len(r)):
        if free[i] and i != left:
            down = max(mu - r[i], 0.0) / (1.0 - a[i]) if 1.0 - a[i] > 0.0 else np.inf
            up = max(mu + r[i], 0.0) / (1.0 + a[i]) if 1.0 + a[i] > 0.0 else np.inf
            t = min(down, up)
            if t < join:
                join, joins = t, i
    return join, joins


@jit
def _first_leave(both, signs):  # pragma: no cover - compiled
    """The active weight that reaches zero first, moving against its sign, and how far mu falls."""
    leave, leaves = np.inf, -1
    for p in range(len(signs)):
        if both[p, 1] * signs[p] < 0.0:
            t = max(-both[p, 0] / both[p, 1], 0.0)
            if t < leave:
                leave, leaves = t, p
    return leave, leaves
