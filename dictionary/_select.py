"""Sparse selection of stored movements: the paper's lasso, solved with cvxpy and Clarabel.

The objective is the paper's, in its units: ``||y - D x||^2 + lam * ||x||_1``
with y and D in metres. It is compiled once per database on the Gram form

    ||y - D x||^2 = ||y||^2 - 2 c^T x + ||F x||^2,   c = D^T y,   F^T F = D^T D,

with ``c`` and ``lam`` as cvxpy parameters, so a new demonstration or a new
lambda re-solves the same compiled cone program (DPP) instead of rebuilding
a problem with 3 * n_samples residuals. ``F`` is the thin factor from an SVD
of D, with one row per numerically independent direction.

Clarabel is an interior-point solver: its zeros come out as 1e-10, not 0.
The support is therefore identified from the optimality conditions and the
solution polished on it (the lasso restricted to a known support and signs
is a linear system), so bases outside the support are exactly zero.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from dictionary._errors import DatabaseError

PAPER_LAMBDA = 0.001


def lasso_objective(d: np.ndarray, y: np.ndarray, x: np.ndarray, lam: float) -> float:
    """The paper's objective, ||y - D x||^2 + lam ||x||_1."""
    r = y - d @ x
    return float(r @ r + lam * np.abs(x).sum())


def kkt_violation(gram: np.ndarray, c: np.ndarray, x: np.ndarray, lam: float) -> float:
    """How far x is from the lasso's optimality conditions (0 at the optimum).

    With g = 2 (G x - c), the gradient of the squared error, x is optimal when
    g_i = -lam sign(x_i) where x_i != 0 and |g_i| <= lam where x_i == 0. The
    value is the largest violation, in the objective's units per unit weight.
    """
    g = 2.0 * (gram @ x - c)
    active = x != 0
    on = np.abs(g[active] + lam * np.sign(x[active]))
    off = np.maximum(np.abs(g[~active]) - lam, 0.0)
    return float(max(on.max(initial=0.0), off.max(initial=0.0)))


class LassoProblem:
    """The lasso for one dictionary, compiled once and re-solved per demonstration.

    Parameters
    ----------
    d : ndarray of shape (n_features, n_bases)
        The dictionary D, one basis per column.
    """

    def __init__(self, d: np.ndarray):
        d = np.asarray(d, dtype=float)
        if d.ndim != 2 or not np.all(np.isfinite(d)):
            raise DatabaseError(f"dictionary must be a finite 2-D array, got shape {d.shape}")
        self.d = d
        self.gram = d.T @ d
        _, s, vt = np.linalg.svd(d, full_matrices=False)
        keep = s > s[0] * 1e-10
        factor = s[keep, None] * vt[keep]
        n = d.shape[1]
        self._x = cp.Variable(n)
        self._c = cp.Parameter(n)
        self._lam = cp.Parameter(nonneg=True)
        objective = cp.sum_squares(factor @ self._x) - 2 * self._c @ self._x + self._lam * cp.norm1(self._x)
        self._problem = cp.Problem(cp.Minimize(objective))
        assert self._problem.is_dpp()

    def solve(self, y: np.ndarray, lam: float) -> tuple[np.ndarray, float]:
        """Raw solver output for one target: (x of shape (n_bases,), seconds in solve)."""
        self._c.value = self.d.T @ y
        self._lam.value = lam
        start = time.perf_counter()
        try:
            self._problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        except cp.error.SolverError as exc:
            raise DatabaseError(f"the lasso solver failed ({exc})") from None
        seconds = time.perf_counter() - start
        if self._x.value is None or self._problem.status not in ("optimal", "optimal_inaccurate"):
            raise DatabaseError(f"the lasso solver stopped with status {self._problem.status}")
        return np.asarray(self._x.value, dtype=float), seconds

    def polish(self, x: np.ndarray, c: np.ndarray, lam: float) -> np.ndarray:
        """Exact zeros off the support and the exact optimum on it, where the conditions confirm it."""
        g = 2.0 * (self.gram @ x - c)
        scale = max(np.abs(x).max(initial=0.0), 1e-300)
        # A basis is in the support when its weight is clearly not a solver
        # residue and its gradient sits on the boundary |g_i| = lam.
        support = (np.abs(x) > 1e-7 * scale) & (np.abs(np.abs(g) - lam) < 1e-3 * max(lam, 1e-12) + 1e-9)
        if not support.any():
            return np.zeros_like(x)
        signs = np.sign(x[support])
        g_ss = self.gram[np.ix_(support, support)]
        try:
            x_s = np.linalg.solve(g_ss, c[support] - lam * signs / 2.0)
        except np.linalg.LinAlgError:
            x_s, *_ = np.linalg.lstsq(g_ss, c[support] - lam * signs / 2.0, rcond=None)
        polished = np.zeros_like(x)
        polished[support] = x_s
        # Keep the polished point only where it is the better certified one.
        if np.any(np.sign(x_s) != signs) or (
            kkt_violation(self.gram, c, polished, lam) > kkt_violation(self.gram, c, np.where(support, x, 0.0), lam)
        ):
            return np.where(support, x, 0.0)
        return polished


@dataclass(frozen=True)
class Selection:
    """What the lasso chose for one demonstration.

    Attributes
    ----------
    x_star : ndarray of shape (n_bases,)
        The lasso solution, exactly zero off its support.
    selected : ndarray of shape (k,)
        Indices of the kept bases, largest |weight| first.
    weights : ndarray of shape (k,)
        Their weights: x_star's (paper) or a least-squares refit.
    """

    x_star: np.ndarray
    selected: np.ndarray
    weights: np.ndarray
    lam: float
    nnz: int
    objective: float
    relative_error: float
    relative_error_topk: float
    kkt_violation: float
    solve_ms: float
    topk: str
    reconstruction: np.ndarray  # (n_features,) = D x_star
    reconstruction_topk: np.ndarray  # (n_features,) = D[:, selected] weights


class SparseSelector:
    """Select a few stored movements for a demonstration, the scikit-learn way.

    Parameters
    ----------
    lam : float, default 0.001
        The paper's lambda, in ``||y - D x||^2 + lam ||x||_1`` with metres.
    k : int, default 4
        How many bases to keep (the gamepad's four axes).
    topk : {"magnitude", "refit"}, default "magnitude"
        ``magnitude`` keeps the k largest |x*| with their lasso weights, as in
        the paper; ``refit`` keeps the same k bases but refits their weights
        by least squares, so the sticks start from the best k-basis fit (a
        departure from the paper).

    Attributes
    ----------
    coef_ : ndarray of shape (n_bases,)
    selected_ : ndarray of shape (k,)
    weights_ : ndarray of shape (k,)
    selection_ : Selection
    """

    def __init__(self, lam: float = PAPER_LAMBDA, k: int = 4, topk: str = "magnitude"):
        self.lam = lam
        self.k = k
        self.topk = topk
        self._problem: LassoProblem | None = None

    def _check_params(self) -> None:
        if not (np.isfinite(self.lam) and self.lam >= 0):
            raise DatabaseError(f"lambda must be a finite number >= 0, got {self.lam}")
        if int(self.k) < 1:
            raise DatabaseError(f"k must be at least 1, got {self.k}")
        if self.topk not in ("magnitude", "refit"):
            raise DatabaseError(f"topk must be 'magnitude' or 'refit', got {self.topk!r}")

    def problem_for(self, d: np.ndarray) -> LassoProblem:
        """The compiled problem for D, reused while D is the same array."""
        if self._problem is None or self._problem.d.shape != d.shape or not np.array_equal(self._problem.d, d):
            self._problem = LassoProblem(d)
        return self._problem

    def fit(self, d: np.ndarray, y: np.ndarray) -> SparseSelector:
        """Solve the lasso for target y of shape (n_features,) against D of shape (n_features, n_bases)."""
        self._check_params()
        d = np.asarray(d, dtype=float)
        y = np.asarray(y, dtype=float).ravel()
        if y.shape[0] != d.shape[0]:
            raise DatabaseError(f"demonstration has {y.shape[0]} values, the database {d.shape[0]} per basis")
        if not np.all(np.isfinite(y)) or not np.any(y):
            raise DatabaseError("demonstration is empty or not finite")
        problem = self.problem_for(d)
        c = d.T @ y
        raw, seconds = problem.solve(y, self.lam)
        x = problem.polish(raw, c, self.lam)
        self.selection_ = self._summarise(problem, y, c, x, seconds)
        self.coef_ = self.selection_.x_star
        self.selected_ = self.selection_.selected
        self.weights_ = self.selection_.weights
        return self

    def _summarise(self, problem: LassoProblem, y: np.ndarray, c: np.ndarray, x: np.ndarray, seconds: float):
        order = np.argsort(-np.abs(x), kind="stable")
        nnz = int(np.count_nonzero(x))
        selected = order[: min(int(self.k), nnz)]
        d_sel = problem.d[:, selected]
        if self.topk == "refit" and len(selected):
            weights, *_ = np.linalg.lstsq(d_sel, y, rcond=None)
        else:
            weights = x[selected]
        norm_y = float(np.linalg.norm(y))
        recon = problem.d @ x
        recon_k = d_sel @ weights
        return Selection(
            x_star=x, selected=selected, weights=np.asarray(weights, dtype=float), lam=float(self.lam), nnz=nnz,
            objective=lasso_objective(problem.d, y, x, self.lam),
            relative_error=float(np.linalg.norm(y - recon) / norm_y),
            relative_error_topk=float(np.linalg.norm(y - recon_k) / norm_y),
            kkt_violation=kkt_violation(problem.gram, c, x, self.lam),
            solve_ms=seconds * 1e3, topk=self.topk, reconstruction=recon, reconstruction_topk=recon_k,
        )

    def lambda_path(self, d: np.ndarray, y: np.ndarray, lambdas: np.ndarray) -> list[Selection]:
        """Fit once per lambda on the same compiled problem; the estimator ends fitted at the last one."""
        original, out = self.lam, []
        try:
            for lam in lambdas:
                self.lam = float(lam)
                out.append(self.fit(d, y).selection_)
        finally:
            self.lam = original
        return out
