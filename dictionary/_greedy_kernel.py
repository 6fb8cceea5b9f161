"""The greedy k-term fit of ``dictionary._greedy`` in compiled code, candidate by candidate.

Each step is the numpy code's, operation for operation (no fused or
reordered arithmetic: numba leaves IEEE order alone without fastmath), so
the residuals are equal to the bit; what goes is the dozen temporary
(candidates x bases) arrays numpy makes a step. The correlations, one
matrix product, stay with BLAS.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def _best(corr, scale, chosen, s):  # pragma: no cover - compiled
    """The first basis of largest |correlation| / scale, those chosen before step s left out (as
    numpy's argmax, a NaN wins)."""
    best, j = -np.inf, 0
    for b in range(len(corr)):
        v = abs(corr[b]) / scale[b]
        for q in range(s):
            if chosen[q] == b:
                v = -np.inf
        if v != v:
            return b
        if v > best:
            best, j = v, b
    return j


@njit(cache=True, nogil=True, error_model="numpy")
def greedy_rows(correlation, gram, scale, energy, k, out):  # pragma: no cover - compiled
    """out[c] = the relative residual of candidate c's k-term greedy fit, from its correlations
    with every basis (n_candidates, n_bases)."""
    n = correlation.shape[1]
    corr = np.empty(n)
    directions = np.empty((k, n))
    chosen = np.empty(k, np.int64)
    tiny = np.finfo(np.float64).tiny
    for c in range(correlation.shape[0]):
        corr[:] = correlation[c]
        explained = 0.0
        for s in range(k):
            j = _best(corr, scale, chosen, s)
            direction = directions[s]
            direction[:] = gram[j]
            for q in range(s):
                qj = directions[q, j]
                for b in range(n):
                    direction[b] = direction[b] - qj * directions[q, b]
            norm = np.sqrt(max(direction[j], 0.0))
            spanned = norm <= 1e-12 * scale[j]
            if spanned:
                norm = 1.0
            for b in range(n):
                direction[b] /= norm
            step = 0.0 if spanned else corr[j] / norm
            explained += step * step
            for b in range(n):
                corr[b] = corr[b] - step * direction[b]
            chosen[s] = j
        residual = max(energy[c] - explained, 0.0)
        out[c] = np.sqrt(residual / max(energy[c], tiny))
