"""The tree's leaves scored in compiled code: every leaf's best pair in one pass over each unordered
pair of its tail.

A leaf T (k-2 bases in the tree's order, the last one b) adds a pair {i, j}
from the bases after b. With T projected out (residual Gram R, correlations
r, norms d), the pair explains

    r_i^2 / d_i + (r_j - R_ij r_i / d_i)^2 / (d_j - R_ij^2 / d_i)

more than T. In numpy this takes a dozen passes over a table per leaf; here
one loop reads each pair once, on the upper triangle only, so the table is
never stored, and T is projected out (Gram-Schmidt) leaf by leaf in the same
pass, so no leaf's coordinates are stored either. The arithmetic is the
numpy code's, the clamps too (a pair below the admissible floor scores less
than it explains; the caller checks every winner in full).

numba compiles it on first use and caches the machine code beside this file
(or in numba's user cache when that is read-only), so only the first run on a
machine pays for the compile.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Each loop over a row is its own small function of one-dimensional arrays, a form LLVM vectorises
# (written in one body over the leaf's two-dimensional views, it stayed scalar).
# error_model="numpy": a division by zero gives inf, as in numpy, with no check in the loop
_compiled = njit(cache=True, nogil=True, error_model="numpy")


@_compiled
def _shared(row, w_q, w_qi, start, n, first):  # pragma: no cover - compiled
    """row[j] (+)= w_qi w_q[j]: T's part of the Gram entries (i, j)."""
    if first:
        for j in range(start, n):
            row[j] = w_qi * w_q[j]
    else:
        for j in range(start, n):
            row[j] += w_qi * w_q[j]


@_compiled
def _values(row, g_i, r, d, start, n, a_i, inv, threshold, single):  # pragma: no cover - compiled
    """row[j] becomes what T, i and j explain beyond T (row held T's part of G_ij)."""
    for j in range(start, n):
        big_r = g_i[j] - row[j]
        x = r[j] - big_r * a_i
        kept = d[j] - big_r * big_r * inv
        kept = kept if kept > threshold else threshold
        row[j] = x * x / kept + single


@_compiled
def _project(gp, cp, leaf, w, r, d):  # pragma: no cover - compiled
    """Gram-Schmidt over the leaf's bases (as ``_Search._projected``, one leaf): w[q] is every
    basis's coordinate on T's q-th orthonormal direction; r and d are what is left of each basis's
    correlation and squared norm. Returns (what T explains, det G_TT)."""
    n = len(cp)
    explained, det = 0.0, 1.0
    z = np.empty(len(leaf))
    for q in range(len(leaf)):
        basis = leaf[q]
        for j in range(n):
            w[q, j] = gp[basis, j]
        z_q = cp[basis]
        for p in range(q):
            at = w[p, basis]
            for j in range(n):
                w[q, j] -= at * w[p, j]
            z_q -= at * z[p]
        pivot = max(w[q, basis], 2.2250738585072014e-308)  # the smallest normal double
        det *= pivot
        root = np.sqrt(pivot)
        for j in range(n):
            w[q, j] /= root
        z[q] = z_q / root
        explained += z[q] * z[q]
    for j in range(n):
        r[j] = cp[j]
        d[j] = 1.0
    for q in range(len(leaf)):
        for j in range(n):
            r[j] -= z[q] * w[q, j]
            d[j] -= w[q, j] * w[q, j]
    return explained, det


@_compiled
def best_pairs(
    gp: np.ndarray, cp: np.ndarray, leaves: np.ndarray, floor: float
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled; tests call it through the tree
    """Per leaf: what it and the best pair of its tail explain, and where that pair is
    (i * L + j in the tail's table).

    Parameters
    ----------
    gp : ndarray of shape (N, N)
        The normalised Gram matrix, in the tree's order.
    cp : ndarray of shape (N,)
        The normalised correlations with the demonstration, in the same order.
    leaves : ndarray of shape (B, k - 2)
        Ascending indices; the tail of a leaf is the bases after its last one, of length L.
    floor : float
        DEGENERATE^(k-2): det G_SS of an admissible support is above it.

    Returns
    -------
    best, where : ndarray of shape (B,)
        Ties keep the first pair in row order, as numpy's argmax over the table would.
    """
    n_leaves, n_dirs = leaves.shape
    n = len(cp)
    best = np.full(n_leaves, -np.inf)
    where = np.zeros(n_leaves, dtype=np.int64)
    w, r, d, row = np.empty((n_dirs, n)), np.empty(n), np.empty(n), np.empty(n)
    for leaf in range(n_leaves):
        explained, det = _project(gp, cp, leaves[leaf], w, r, d)
        start = leaves[leaf, n_dirs - 1] + 1
        length = n - start
        top, at = -np.inf, 0
        for i in range(start, n):
            d_i = d[i]
            d_safe = max(d_i, floor)
            # a basis (nearly) inside T's span: its row scores as if it were absent
            inv = 0.0 if d_i * det <= floor else 1.0 / d_safe
            a_i = r[i] * inv
            for q in range(n_dirs):
                _shared(row, w[q], w[q, i], i + 1, n, q == 0)
            threshold = floor / (det * d_safe)
            _values(row, gp[i], r, d, i + 1, n, a_i, inv, threshold, r[i] * a_i)
            for j in range(i + 1, n):
                if row[j] > top:
                    top, at = row[j], (i - start) * length + (j - start)
        best[leaf], where[leaf] = top + explained, at
    return best, where
