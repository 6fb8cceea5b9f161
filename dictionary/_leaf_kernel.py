"""The tree's leaves scored in compiled code: every leaf that can beat the incumbent, with its best
pair, in one pass over each unordered pair of its tail.

A leaf T (k-2 bases in the tree's order, the last one b) adds a pair {i, j}
from the bases after b. With T projected out (residual Gram R, correlations
r, norms d), the pair explains

    r_i^2 / d_i + (r_j - R_ij r_i / d_i)^2 / (d_j - R_ij^2 / d_i)

more than T. The kernel walks the leaves by parent P (T without b): P's
directions are projected out once, and T adds one direction u (from b).
Each pair is first tested against what the leaf needs to beat the
incumbent, without a division (x^2 > need * kept): a test LLVM vectorises
and nearly every pair fails. Only a row with a pair that passes is scored in
full, with the numpy code's arithmetic, operation for operation, and the
same clamps (a pair below the admissible floor scores less than it
explains; the caller checks every winner in full). A leaf that cannot beat
the incumbent is not returned.

numba compiles it on first use and caches the machine code beside this file
(or in numba's user cache when that is read-only), so only the first run on a
machine pays for the compile.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# The loops LLVM vectorises run over unsigned indices, range(U(start), U(stop)): numba checks a
# signed index for wraparound, which turns a vector loop's loads into scalar ones (3 to 4 times
# slower here). The hot paths take no views (gp[i] is a new array and two atomic reference counts
# in numba: a quarter of the time, once per row).
# error_model="numpy": a division by zero gives inf, as in numpy, with no check in the loop.
_compiled = njit(cache=True, nogil=True, error_model="numpy")
U = np.uint64

TINY = 2.2250738585072014e-308  # the smallest normal double: a pivot is never below it
WIDTH = 8  # the pair test's vector loop takes 8 columns a turn (two AVX registers)


@_compiled
def _aligned(j):  # pragma: no cover - compiled
    """j rounded down to a multiple of WIDTH."""
    return j // WIDTH * WIDTH


@_compiled
def _shared(shared, w, q, i, start, n):  # pragma: no cover - compiled
    """shared[i, j] (+)= w[q, i] w[q, j]: P's part of the Gram entries (i, j)."""
    row, at, q = U(i), w[q, i], U(q)
    if q == 0:
        for j in range(U(start), U(n)):
            shared[row, j] = at * w[q, j]
    else:
        for j in range(U(start), U(n)):
            shared[row, j] += at * w[q, j]


@_compiled
def _project(gp, cp, bases, w, z, r, d):  # pragma: no cover - compiled
    """Gram-Schmidt over ``bases`` (as ``_Search._projected``): w[q] is every basis's coordinate on
    the q-th orthonormal direction, z[q] the demonstration's; r and d are what is left of each
    basis's correlation and squared norm. Returns (what the bases explain, their det G)."""
    n = len(cp)
    explained, det = 0.0, 1.0
    for q in range(len(bases)):
        basis = bases[q]
        for j in range(n):
            w[q, j] = gp[basis, j]
        z_q = cp[basis]
        for p in range(q):
            at = w[p, basis]
            for j in range(n):
                w[q, j] -= at * w[p, j]
            z_q -= at * z[p]
        pivot = max(w[q, basis], TINY)
        det *= pivot
        root = np.sqrt(pivot)
        for j in range(n):
            w[q, j] /= root
        z[q] = z_q / root
        explained += z[q] * z[q]
    for j in range(n):
        r[j] = cp[j]
        d[j] = 1.0
    for q in range(len(bases)):
        for j in range(n):
            r[j] -= z[q] * w[q, j]
            d[j] -= w[q, j] * w[q, j]
    return explained, det


@_compiled
def _direction(gp, w, n_dirs, b, start, n, u):  # pragma: no cover - compiled
    """u[j] = b's Gram row with P's directions taken out, as Gram-Schmidt takes them (in turn);
    returns the pivot, u[b]."""
    row = U(b)
    for j in range(U(start), U(n)):
        u[j] = gp[row, j]
    for p in range(n_dirs):
        at, q = w[p, b], U(p)
        for j in range(U(start), U(n)):
            u[j] -= at * w[q, j]
    return max(u[b], TINY)


@_compiled
def _extend(u, root, z_b, r_p, d_p, start, n, r, d):  # pragma: no cover - compiled
    """T's direction u made unit, and r, d with it taken out (Gram-Schmidt's last step)."""
    for j in range(U(start), U(n)):
        u[j] /= root
        r[j] = r_p[j] - z_b * u[j]
        d[j] = d_p[j] - u[j] * u[j]


@_compiled
def _pair(g_ij, s_ij, u_i, u_j, r_j, d_j, a_i, inv, threshold):  # pragma: no cover - compiled
    """Pair (i, j) of leaf T: x = r_j - R_ij r_i / d_i and what j keeps beside T and i, clamped (the
    numpy code's arithmetic, shared by the test and the full score)."""
    big_r = g_ij - (s_ij + u_i * u_j)
    kept = d_j - big_r * big_r * inv
    return r_j - big_r * a_i, kept if kept > threshold else threshold


@_compiled
def _row_best(
    gp, shared, u, r, d, i, n, a_i, inv, threshold, single, top, at, base
):  # pragma: no cover - compiled
    """(top, at) after row i's pairs are scored in full (the first best in row order)."""
    u_i = u[i]
    for j in range(i + 1, n):  # rare: a row with a pair that passed the test
        x, kept = _pair(gp[i, j], shared[i, j], u_i, u[j], r[j], d[j], a_i, inv, threshold)
        value = x * x / kept + single
        if value > top:
            top, at = value, base + j
    return top, at


@_compiled
def _rows(r, d, start, n, det, floor, inv, a, single, threshold):  # pragma: no cover - compiled
    """Each row i's own terms, in one vector loop: 1 / d_i (0 for a basis (nearly) inside T's
    span: its row scores as if it were absent), r_i / d_i, what i adds to T, and the clamp."""
    for i in range(U(start), U(n)):
        d_i = d[i]
        d_safe = max(d_i, floor)
        inv[i] = 0.0 if d_i * det <= floor else 1.0 / d_safe
        a[i] = r[i] * inv[i]
        single[i] = r[i] * a[i]
        threshold[i] = floor / (det * d_safe)


@_compiled
def _leaf(
    gp, shared, u, r, d, b, n, det, floor, need, slack, inv, a, single, threshold
):  # pragma: no cover - compiled
    """Leaf T = P + {b}: its best pair among those that can explain more than ``need`` beyond T
    (top, flat place), or (-inf, -1) when none can. Once a pair is found, the rows after it need
    only beat that pair (less ``slack``: the test's rounding is not the full score's). The last
    four are scratch rows."""
    _rows(r, d, b + 1, n, det, floor, inv, a, single, threshold)
    length = n - b - 1
    top, at = -np.inf, -1
    for i in range(b + 1, n - 1):
        u_i, a_i, inv_i, threshold_i = u[i], a[i], inv[i], threshold[i]
        need_i = need - single[i]
        # The division-free test of the row's pairs, written here, not called: most rows are
        # short, and a call per row cost as much as its pairs. The loop runs from a multiple of
        # WIDTH over the padded columns (NaN: they never pass), so it has no scalar tail; the few
        # columns j <= i it also reads can only call the exact scan, which skips them.
        hits = 0
        row = U(i)
        for j in range(U(_aligned(i + 1)), U(len(r))):
            x, kept = _pair(
                gp[row, j], shared[row, j], u_i, u[j], r[j], d[j], a_i, inv_i, threshold_i
            )
            if x * x > need_i * kept:
                hits += 1
        if hits:
            base = (i - b - 1) * length - (b + 1)
            top, at = _row_best(
                gp, shared, u, r, d, i, n, a_i, inv_i, threshold_i, single[i], top, at, base
            )
            need = max(need, top - slack)
    return top, at


@_compiled
def leaves_above(
    gp: np.ndarray,
    cp: np.ndarray,
    parents: np.ndarray,
    cut: float,
    slack: float,
    floor: float,
    capacity: int = 4096,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The leaves below ``parents`` whose best pair can explain more than ``cut``, each with what it
    and its best pair explain and where that pair is (i * L + j in the tail's table).

    Parameters
    ----------
    gp : ndarray of shape (N, N)
        The normalised Gram matrix, in the tree's order.
    cp : ndarray of shape (N,)
        The normalised correlations with the demonstration, in the same order.
    parents : ndarray of shape (P, k - 3)
        Ascending indices; a parent's leaves add one basis b after its last, with two after b.
    cut : float
        A leaf whose best pair explains no more is left out (the incumbent, less ``slack``).
    slack : float
        Far more than the rounding between the division-free test and the full score.
    floor : float
        DEGENERATE^(k-2): det G_SS of an admissible support is above it.
    capacity : int
        Room for leaves at first; it doubles as they come.

    Returns
    -------
    leaves : ndarray of shape (M, k - 2)
    values, where : ndarray of shape (M,)
        Ties keep the first pair in row order, as numpy's argmax over the table would.
    """
    n_parents, n_dirs = parents.shape
    n = len(cp)
    # Columns padded to a multiple of WIDTH: zero Gram entries, NaN correlations (never passing)
    n_pad = _aligned(n + WIDTH - 1)
    gp_pad, cp_pad = np.zeros((n_pad, n_pad)), np.full(n_pad, np.nan)
    gp_pad[:n, :n], cp_pad[:n] = gp, cp
    leaves = np.zeros((max(capacity, 1), n_dirs + 1), dtype=np.int64)
    values, where = np.empty(max(capacity, 1)), np.zeros(max(capacity, 1), dtype=np.int64)
    w, z = np.empty((n_dirs + 1, n_pad)), np.empty(n_dirs + 1)
    r_p, d_p, r, d = np.empty(n_pad), np.empty(n_pad), np.empty(n_pad), np.empty(n_pad)
    u, inv, a = np.zeros(n_pad), np.zeros(n_pad), np.zeros(n_pad)
    single, threshold = np.zeros(n_pad), np.zeros(n_pad)
    shared = np.zeros((n_pad, n_pad))  # shared[i, j]: P's part of the Gram entry (i, j), i < j
    count = 0
    for parent in range(n_parents):
        bases = parents[parent]
        start = bases[n_dirs - 1] + 1 if n_dirs else 0
        explained_p, det_p = _project(gp_pad, cp_pad, bases, w, z, r_p, d_p)
        for i in range(start, n):
            for q in range(n_dirs):
                _shared(shared, w, q, i, _aligned(i + 1), n_pad)
        for b in range(start, n - 2):
            pivot = _direction(gp_pad, w, n_dirs, b, _aligned(b), n_pad, u)
            root = np.sqrt(pivot)
            z_b = r_p[b] / root
            _extend(u, root, z_b, r_p, d_p, _aligned(b), n_pad, r, d)
            explained, det = explained_p + z_b * z_b, det_p * pivot
            need = cut - explained
            top, at = _leaf(
                gp_pad, shared, u, r, d, b, n, det, floor, need, slack, inv, a, single, threshold
            )
            if at >= 0 and top + explained > cut:
                if count == len(values):
                    leaves = np.concatenate((leaves, np.zeros_like(leaves)))
                    values = np.concatenate((values, np.empty_like(values)))
                    where = np.concatenate((where, np.zeros_like(where)))
                leaves[count, :n_dirs] = bases
                leaves[count, n_dirs] = b
                values[count], where[count] = top + explained, at
                count += 1
    return leaves[:count], values[:count], where[:count]
