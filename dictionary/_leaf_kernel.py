"""The tree's leaves scored in compiled code: every leaf's best pair in one pass over each unordered
pair of its tail.

A leaf T (k-2 bases in the tree's order, the last one b) adds a pair {i, j}
from the bases after b. With T projected out (residual Gram R, correlations
r, norms d), the pair explains

    r_i^2 / d_i + (r_j - R_ij r_i / d_i)^2 / (d_j - R_ij^2 / d_i)

more than T. In numpy this took a dozen passes over a table per leaf; here
one loop reads each pair once, on the upper triangle only, so the table is
never stored. The arithmetic per pair is the numpy code's, the clamps too
(a pair below the admissible floor scores less than it explains; the caller
checks every winner in full).

numba compiles it on first use and caches the machine code beside this file
(or in numba's user cache when that is read-only), so only the first run on a
machine pays for the compile.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Each loop over a row is its own small function of one-dimensional arrays: that is what LLVM
# vectorises (in one body with the leaf's two-dimensional views it kept to scalar code).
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
def best_pairs(
    gp: np.ndarray,
    w: np.ndarray,
    r: np.ndarray,
    d: np.ndarray,
    det_t: np.ndarray,
    last: np.ndarray,
    floor: float,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled; tests call it through the tree
    """Per leaf: the most a pair of its tail adds to it, and where (i * L + j in the tail's table).

    Parameters
    ----------
    gp : ndarray of shape (N, N)
        The normalised Gram matrix, in the tree's order.
    w : ndarray of shape (B, |T|, N)
        Every basis's coordinates on each leaf's orthonormal directions.
    r, d : ndarray of shape (B, N)
        Correlation with the demonstration and squared norm of every basis, T projected out.
    det_t : ndarray of shape (B,)
        det G_TT.
    last : ndarray of shape (B,)
        b, each leaf's last index; its tail is b + 1 .. N - 1, of length L.
    floor : float
        DEGENERATE^(k-2): det G_SS of an admissible support is above it.

    Returns
    -------
    best, where : ndarray of shape (B,)
        Ties keep the first pair in row order, as numpy's argmax over the table would.
    """
    n_leaves, n_dirs, n = w.shape
    best = np.full(n_leaves, -np.inf)
    where = np.zeros(n_leaves, dtype=np.int64)
    row = np.empty(n)
    for leaf in range(n_leaves):
        start = last[leaf] + 1
        length = n - start
        det = det_t[leaf]
        r_leaf, d_leaf = r[leaf], d[leaf]
        top, at = -np.inf, 0
        for i in range(start, n):
            d_i = d_leaf[i]
            d_safe = max(d_i, floor)
            # a basis (nearly) inside T's span: its row scores as if it were absent
            inv = 0.0 if d_i * det <= floor else 1.0 / d_safe
            a_i = r_leaf[i] * inv
            for q in range(n_dirs):
                _shared(row, w[leaf, q], w[leaf, q, i], i + 1, n, q == 0)
            threshold = floor / (det * d_safe)
            _values(row, gp[i], r_leaf, d_leaf, i + 1, n, a_i, inv, threshold, r_leaf[i] * a_i)
            for j in range(i + 1, n):
                if row[j] > top:
                    top, at = row[j], (i - start) * length + (j - start)
        best[leaf], where[leaf] = top, at
    return best, where
