"""How well k stored movements can explain each of many candidate trajectories, at once.

Orthogonal matching pursuit (greedy: add the basis most correlated with the
residual, refit by least squares) is a cheap stand-in for the lasso when the
question is not "which bases" but "which of these 2 000 candidate segments of
a recording looks most like a few stored movements". Everything works on the
Gram matrix, batched over candidates, so no residual of 3 * n_samples values
is ever formed. The refit is Gram-Schmidt's: each chosen basis, made
orthogonal to those before it, is a row q = u^T D / ||u|| over all bases, and
it takes (c_j / ||u||)^2 of the energy, with c the residual's correlations.
No system is solved, so the many candidates cost a few array operations a
step (where a batched solve of 600 small systems took twice as long).
"""

from __future__ import annotations

import numpy as np

from dictionary import compiled


def greedy_residuals(
    d: np.ndarray, ys: np.ndarray, k: int, gram: np.ndarray | None = None
) -> np.ndarray:
    """Relative residual ||y - D_S x|| / ||y|| of a k-term greedy fit, per candidate.

    Parameters
    ----------
    d : ndarray of shape (n_features, n_bases)
    ys : ndarray of shape (n_candidates, n_features)
    k : int
        Bases per fit (at most n_bases).
    gram : ndarray of shape (n_bases, n_bases), optional
        D^T D, when the caller already has it.

    Returns
    -------
    ndarray of shape (n_candidates,), in [0, 1].
    """
    gram = d.T @ d if gram is None else gram
    scale = np.sqrt(np.diag(gram))
    correlation = ys @ d  # the residual's with every basis: (n_candidates, n_bases)
    energy = np.einsum("ij,ij->i", ys, ys)
    rows_kernel = compiled.kernel(_load_kernel)
    if rows_kernel is not None:  # the same arithmetic, compiled (dictionary._greedy_kernel)
        out = np.empty(len(ys))
        plain = [np.ascontiguousarray(a, dtype=float) for a in (correlation, gram, scale, energy)]
        rows_kernel(*plain, min(k, gram.shape[0]), out)
        return out
    with compiled.numpy_time():
        return _steps(correlation, gram, scale, energy, k)


def _load_kernel():
    from dictionary._greedy_kernel import greedy_rows

    return greedy_rows


def _steps(
    correlation: np.ndarray, gram: np.ndarray, scale: np.ndarray, energy: np.ndarray, k: int
) -> np.ndarray:
    """greedy_residuals' steps in numpy, batched over candidates."""
    rows = np.arange(len(correlation))
    explained = np.zeros(len(correlation))
    chosen: list[np.ndarray] = []
    directions: list[np.ndarray] = []  # each chosen basis, orthogonalised, against every basis
    for _ in range(min(k, gram.shape[0])):
        score = np.abs(correlation) / scale
        for j in chosen:  # the residual is orthogonal to them, to rounding: never chosen twice
            score[rows, j] = -np.inf
        j = score.argmax(axis=1)
        direction = gram[j]
        for q in directions:
            direction = direction - q[rows, j][:, None] * q
        norm = np.sqrt(np.maximum(direction[rows, j], 0.0))
        # a basis in the span of those chosen (the residual is then ~0) explains nothing more
        spanned = norm <= 1e-12 * scale[j]
        norm[spanned] = 1.0
        direction /= norm[:, None]
        step = np.where(spanned, 0.0, correlation[rows, j] / norm)
        explained += step * step
        correlation = correlation - step[:, None] * direction
        chosen.append(j)
        directions.append(direction)
    residual = np.maximum(energy - explained, 0.0)
    return np.sqrt(residual / np.maximum(energy, np.finfo(float).tiny))
