"""The best k stored movements for a demonstration: subset search on the Gram matrix.

The gamepad drives k weights, so what matters to a user is how well k bases
refit by least squares reconstruct the demonstration. For a support S the
refit error is ``||y||^2 - c_S^T G_SS^{-1} c_S`` (c = D^T y, G = D^T D), so
the search never forms a residual of 3 * n_samples values.

``exact_best`` enumerates every (k-2)-subset T and scores every pair {i, j}
added to it at once, in closed form: with T projected out of the Gram
matrix (R) and of the correlations (r), the pair explains

    (r_i^2 R_jj - 2 r_i r_j R_ij + r_j^2 R_ii) / (R_ii R_jj - R_ij^2)

more. So C(N, k-2) small solves and one N x N array each cover all C(N, k)
subsets: C(96, 2) = 4 560 pairs for k = 4, under a second in numpy. It is
the reference the branch and bound of ``dictionary._bnb`` (which scores each
subset once and proves its answer in a tenth of the time) is tested against.

``swap_search`` is the local search: start from the best of the lasso's
support, the greedy (orthogonal matching pursuit) fit and the lasso path's
first k bases, then swap one basis at a time for the best replacement (the
same extension formula, over k x N candidates) until no swap improves. The
result is a 1-swap local optimum, flagged ``exact=False``; it is the branch
and bound's first incumbent, and the answer where the tree is too wide.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations, islice

import numpy as np

PAIR_BATCH = 64  # (k-2)-subsets scored at once: 64 N x N arrays
# A subset is admissible only if each basis keeps this share of its (unit) energy outside the span
# of the others: sin^2 of its angle to them, here 10 % of the norm (5.7 degrees). Nearly parallel
# spirals otherwise fit by cancelling each other with weights of +30 and -15, which no one could
# steer with a stick.
DEGENERATE = 0.01


@dataclass(frozen=True)
class SubsetFit:
    """k bases and their least-squares weights.

    Attributes
    ----------
    support : ndarray of shape (k,)
        Basis indices, largest |weight| first.
    weights : ndarray of shape (k,)
    relative_error : float
        ||y - D_S w|| / ||y||.
    exact : bool
        True when the support is the proven optimum over all k-subsets.
    candidates : int
        Subsets evaluated.
    """

    support: np.ndarray
    weights: np.ndarray
    relative_error: float
    exact: bool
    candidates: int


def _normalised(gram: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    scale = np.sqrt(np.maximum(np.diag(gram), np.finfo(float).tiny))
    return gram / np.outer(scale, scale), c / scale, scale


def _extend(gn: np.ndarray, cn: np.ndarray, bases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row T of ``bases`` (B, m): the energy T explains plus the best single addition, and
    which.

    Returns (explained of shape (B,), the best j per row of shape (B,)); -inf where T is degenerate.
    """
    if bases.shape[1] == 0:
        gains = cn**2
        best = int(np.argmax(gains))
        return np.array([gains[best]]), np.array([best])
    g_tt = gn[bases[:, :, None], bases[:, None, :]]  # (B, m, m)
    c_t = cn[bases]  # (B, m)
    try:
        chol = np.linalg.cholesky(g_tt)
        ok = np.ones(len(bases), dtype=bool)
    except np.linalg.LinAlgError:  # some subset is singular: take them one by one
        chol, ok = _cholesky_each(g_tt)
    pivots = np.diagonal(chol, axis1=1, axis2=2)
    ok &= np.all(pivots**2 > DEGENERATE, axis=1)
    g_tj = gn[bases]  # (B, m, n)
    # Solve L z = c_T and L V = G_Tj: the parts of y and of each j in T's orthonormal basis.
    z = np.linalg.solve(chol, c_t[..., None])[..., 0]  # (B, m)
    v = np.linalg.solve(chol, g_tj)  # (B, m, n)
    base = np.einsum("bm,bm->b", z, z)
    residual_corr = cn[None, :] - np.einsum("bm,bmn->bn", z, v)
    residual_norm = 1.0 - np.einsum("bmn,bmn->bn", v, v)
    gains = np.where(
        residual_norm > DEGENERATE,
        residual_corr**2 / np.maximum(residual_norm, DEGENERATE),
        -np.inf,
    )
    gains[np.arange(len(bases))[:, None], bases] = -np.inf
    best = np.argmax(gains, axis=1)
    explained = base + gains[np.arange(len(bases)), best]
    explained[~ok] = -np.inf
    return explained, best


def _cholesky_each(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each matrix's Cholesky factor (LAPACK's, matrix by matrix, in one call), and whether it is
    positive definite (a failed one gets the identity)."""
    try:
        return np.linalg.cholesky(g), np.ones(len(g), dtype=bool)
    except np.linalg.LinAlgError:  # one or more fail: find which, one at a time
        pass
    out = np.zeros_like(g)
    ok = np.ones(len(g), dtype=bool)
    for i, block in enumerate(g):
        try:
            out[i] = np.linalg.cholesky(block)
        except np.linalg.LinAlgError:
            out[i] = np.eye(len(block))
            ok[i] = False
    return out, ok


def _fit(
    gram: np.ndarray, c: np.ndarray, energy: float, support, exact: bool, candidates: int
) -> SubsetFit:
    support = np.asarray(sorted(int(i) for i in support), dtype=int)
    weights = np.linalg.lstsq(gram[np.ix_(support, support)], c[support], rcond=None)[0]
    residual = max(energy - float(c[support] @ weights), 0.0)
    order = np.argsort(-np.abs(weights), kind="stable")
    return SubsetFit(
        support=support[order],
        weights=weights[order],
        relative_error=float(np.sqrt(residual / energy)),
        exact=exact,
        candidates=candidates,
    )


def exact_best(gram: np.ndarray, c: np.ndarray, energy: float, k: int) -> SubsetFit:
    """The k-subset with the least refit error: every (k-2)-subset T, and the best pair to add, in
    closed form.

    With T projected out (R = G - G_:T G_TT^-1 G_T:, r = c - G_:T G_TT^-1 c_T), the pair {i, j}
    explains (r_i^2 R_jj - 2 r_i r_j R_ij + r_j^2 R_ii) / (R_ii R_jj - R_ij^2) more; that is one N x
    N array per T.

    Parameters
    ----------
    gram : ndarray of shape (N, N)
    c : ndarray of shape (N,)
    energy : float
        y^T y.
    k : int

    Returns
    -------
    SubsetFit
        ``exact=False`` only when no k-subset is admissible (the k most correlated bases are kept).
    """
    n = len(c)
    k = min(k, n)
    gn, cn, _ = _normalised(gram, c)
    if k == 1:
        return _fit(gram, c, energy, [int(np.argmax(cn**2))], True, n)
    best_value, best_support, evaluated = -np.inf, None, 0
    combos = combinations(range(n), k - 2)
    upper = np.triu(np.ones((n, n), dtype=bool), 1)
    while len(block := np.array(list(islice(combos, PAIR_BATCH)), dtype=int)):
        block = block.reshape(len(block), k - 2)
        rr, r, explained = _projected(gn, cn, block)  # (B, n, n), (B, n), (B,)
        diag = np.diagonal(rr, axis1=1, axis2=2)  # (B, n)
        det = diag[:, :, None] * diag[:, None, :] - rr**2
        num = (
            r[:, :, None] ** 2 * diag[:, None, :]
            - 2 * r[:, :, None] * r[:, None, :] * rr
            + r[:, None, :] ** 2 * diag[:, :, None]
        )
        valid = (
            upper[None]
            & (det > DEGENERATE)
            & (diag[:, :, None] > DEGENERATE)
            & (diag[:, None, :] > DEGENERATE)
            & _admissible(gn, block)[:, None, None]
        )
        gain = np.where(valid, num / np.where(valid, det, 1.0), -np.inf)
        flat = gain.reshape(len(block), -1)
        best = np.argmax(flat, axis=1)
        value = flat[np.arange(len(block)), best] + explained
        evaluated += len(block) * n * (n - 1) // 2
        b = int(np.argmax(value))
        if value[b] > best_value:
            best_value, best_support = value[b], [*block[b], *divmod(int(best[b]), n)]
    # no admissible pair anywhere (collinear or zero columns): the k most correlated
    if best_support is None:
        return _fit(gram, c, energy, np.argsort(-np.abs(cn), kind="stable")[:k], False, evaluated)
    return _fit(gram, c, energy, best_support, True, evaluated)


def _projected(
    gn: np.ndarray, cn: np.ndarray, block: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row's subset T: the Gram matrix and correlations of every basis with T projected out, and
    the energy T explains (c_T^T G_TT^-1 c_T), from one solve of G_TT against [G_T:, c_T]."""
    if block.shape[1] == 0:
        return gn[None], cn[None], np.zeros(len(block))
    g_tt = gn[block[:, :, None], block[:, None, :]]
    g_tn, c_t = gn[block], cn[block]  # (B, m, n), (B, m)
    solved = np.linalg.solve(
        g_tt + np.eye(block.shape[1]) * 1e-14, np.concatenate([g_tn, c_t[..., None]], axis=2)
    )
    to_bases, to_y = solved[..., :-1], solved[..., -1]  # G_TT^-1 G_T:, G_TT^-1 c_T
    rr = gn[None] - np.einsum("bmi,bmj->bij", g_tn, to_bases)
    r = cn[None] - np.einsum("bmi,bm->bi", to_bases, c_t)
    return rr, r, np.einsum("bm,bm->b", c_t, to_y)


def _admissible(gn: np.ndarray, block: np.ndarray) -> np.ndarray:
    """Per row: every basis of the subset keeps DEGENERATE of its energy outside the others'
    span."""
    m = block.shape[1]
    if m < 2:
        return np.ones(len(block), dtype=bool)
    if m == 2:  # 1 - cos^2 of the pair's angle
        return 1.0 - gn[block[:, 0], block[:, 1]] ** 2 > DEGENERATE
    chol, ok = _cholesky_each(gn[block[:, :, None], block[:, None, :]])
    return ok & np.all(np.diagonal(chol, axis1=1, axis2=2) ** 2 > DEGENERATE, axis=1)


def swap_search(
    gram: np.ndarray, c: np.ndarray, energy: float, starts: list, max_rounds: int = 100
) -> SubsetFit:
    """A 1-swap local optimum from the best of ``starts`` (each a k-subset): remove one basis, add
    the best replacement, keep the best such swap while it explains more; every start is followed.

    Parameters
    ----------
    gram : ndarray of shape (N, N)
    c : ndarray of shape (N,)
    energy : float
    starts : list of k-subsets
    max_rounds : int

    Returns
    -------
    SubsetFit
        ``exact=False``.
    """
    gn, cn, _ = _normalised(gram, c)
    best_value, best_support, evaluated = -np.inf, None, 0
    for start in starts:
        support = list(dict.fromkeys(int(i) for i in start))
        value = -np.inf
        for _ in range(max_rounds):
            drops = np.array([[s for s in support if s != out] for out in support], dtype=int)
            explained, extra = _extend(gn, cn, drops)
            evaluated += len(drops) * len(cn)
            i = int(np.argmax(explained))
            if explained[i] <= value * (1 + 1e-12) + 1e-15:
                break
            value, support = explained[i], [*drops[i], int(extra[i])]
        if value > best_value:
            best_value, best_support = value, support
    assert best_support is not None
    return _fit(gram, c, energy, best_support, False, evaluated)


def greedy_support(gram: np.ndarray, c: np.ndarray, k: int) -> list[int]:
    """Orthogonal matching pursuit's k bases (each step: the best single addition, refit).

    Parameters
    ----------
    gram : ndarray of shape (N, N)
    c : ndarray of shape (N,)
    k : int

    Returns
    -------
    list of int
    """
    gn, cn, _ = _normalised(gram, c)
    support: list[int] = []
    for _ in range(min(k, len(c))):
        _, extra = _extend(gn, cn, np.array([support], dtype=int))
        support.append(int(extra[0]))
    return support
