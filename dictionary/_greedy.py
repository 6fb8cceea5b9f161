"""How well k stored movements can explain each of many candidate trajectories, at once.

Orthogonal matching pursuit (greedy: add the basis most correlated with the
residual, refit by least squares) is a cheap stand-in for the lasso when the
question is not "which bases" but "which of these 2 000 candidate segments of
a recording looks most like a few stored movements". Everything works on the
Gram matrix, batched over candidates, so no residual of 3 * n_samples values
is ever formed: with x the least-squares weights on a support S,
||y - D_S x||^2 = ||y||^2 - c_S^T x, where c = D^T y.
"""

from __future__ import annotations

import numpy as np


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
    c = ys @ d  # (n_candidates, n_bases)
    energy = np.einsum("ij,ij->i", ys, ys)
    rows = np.arange(len(ys))
    support = np.empty((len(ys), 0), dtype=int)
    x = np.empty((len(ys), 0))
    correlation = c
    for _ in range(min(k, d.shape[1])):
        score = np.abs(correlation) / scale
        score[rows[:, None], support] = -np.inf
        support = np.concatenate([support, score.argmax(axis=1)[:, None]], axis=1)
        sub = gram[support[:, :, None], support[:, None, :]]
        target = np.take_along_axis(c, support, axis=1)
        x = np.linalg.solve(sub, target[..., None])[..., 0]
        correlation = c - np.einsum("isj,ij->is", gram[:, support].transpose(1, 0, 2), x)
    explained = np.einsum("ij,ij->i", np.take_along_axis(c, support, axis=1), x)
    residual = np.maximum(energy - explained, 0.0)
    return np.sqrt(residual / np.maximum(energy, np.finfo(float).tiny))
