"""Sparse selection of stored movements: the paper's lasso, solved with Clarabel.

The objective is the paper's, in its units: ``||y - D x||^2 + lam * ||x||_1``
with y and D in metres. Everything works on the Gram form

    ||y - D x||^2 = ||y||^2 - 2 c^T x + x^T G x,   c = D^T y,   G = D^T D,

so a demonstration enters only through c, and the 3 * n_samples residuals
are never formed. Two formulations, the same conic program:

* ``method="clarabel"`` (default): Clarabel's own API on a working set.
  The lasso is a quadratic program with bounds -t <= x <= t, which
  Clarabel solves directly. Only a working set W of bases enters it. After
  each solve the optimality conditions are checked on every basis; those
  that violate them join W and the program is solved again. The answer is
  the lasso's on all N bases, certified by the full KKT check, but Clarabel
  factors a system of a few dozen variables instead of a few hundred.
  W starts from the lasso's homotopy path (``dictionary._path``), which
  holds the support, where the path's answer is certified and the lasso's
  only one: then one round confirms it and any W would have ended at the
  same point. Elsewhere (bases that are dependent at the boundary, as the
  default database's can be) W is the bases most correlated with the
  demonstration and, on a lambda path, the last support; it grows over two
  or three rounds, and which of the equally good answers Clarabel reaches
  depends on it, so it is kept as it was (where the polished point fails
  the conditions there, ``LassoProblem.vertex`` moves Clarabel's point to
  an answer on independent bases). About 1.4 ms with the compiled walk,
  3 ms with numpy's: ahead of scikit-learn's coordinate descent
  (benchmarks/bench_select.py).
* ``method="cvxpy"``: the same Gram form compiled once per database in cvxpy
  (DPP, with c and lam as parameters) and re-solved by Clarabel: about 50 ms.
  Kept as an independent route to the same optimum.

Clarabel is an interior-point solver: its zeros come out as 1e-10, not 0.
The support is therefore identified from the optimality conditions and the
solution polished on it (the lasso restricted to a known support and signs
is a linear system), so bases outside the support are exactly zero.
"""

from __future__ import annotations

import functools
import inspect
import time
from dataclasses import dataclass, replace
from typing import Any, Self

import clarabel
import numpy as np
import scipy.sparse as sparse

from dictionary._bnb import best_subset
from dictionary._errors import DatabaseError, InputError
from dictionary._path import weights_at
from dictionary._select_options import (  # noqa: F401 - re-exported
    METHODS,
    PAPER_LAMBDA,
    PAPER_RULES,
    SELECT_OPTIONS,
    TOPK,
)
from dictionary._subsets import greedy_support, swap_search
from dictionary._warp import alternate

# The k kept bases reconstruct the demonstration this badly or worse: say so, and what to try.
POOR_FIT = 0.25
NO_FIT = 1.0  # worse than no movement at all
PATH_GRID = 60
BISECTIONS = 40

SOLVER_TOL = 1e-10
WORKING_SET_START = 8
WORKING_SET_ROUNDS = 8
SHARP = 1e-9  # a polished answer is certified when no condition is off by more, times lambda
# Uniqueness: the bases within BOUNDARY lam of |g_i| = lam may hold weight; their Gram matrix's
# smallest eigenvalue over its largest must be at least INDEPENDENT.
BOUNDARY = 1e-6
INDEPENDENT = 1e-8
NULL = 1e-10  # a singular value of G_SS this small, relative to its largest, is a null direction


def check_lengths(d: np.ndarray, y: np.ndarray) -> None:
    """A matrix D and a vector y of different lengths, said as the toolkit says it."""
    if d.ndim == 2 and y.ndim == 1 and len(y) != len(d):
        raise DatabaseError(f"demonstration has {len(y)} values, the database {len(d)} per basis")


def _plain_arrays(d, y) -> tuple[np.ndarray, np.ndarray]:
    """D and y as float arrays of matching, finite shapes, else one line (``DatabaseError``)."""
    d, y = np.asarray(d), np.asarray(y)
    if d.ndim != 2 or y.ndim != 1:
        raise DatabaseError(
            f"the database must be a matrix and the demonstration a vector; got {d.ndim} and "
            f"{y.ndim} dimensions"
        )
    check_lengths(d, y)
    if not (np.issubdtype(d.dtype, np.number) and np.issubdtype(y.dtype, np.number)):
        raise DatabaseError("the database and the demonstration must be numbers")
    d, y = d.astype(float, copy=False), y.astype(float, copy=False)
    if not (np.isfinite(d).all() and np.isfinite(y).all()):
        raise DatabaseError("the database or the demonstration holds NaN or infinity")
    return d, y


def lasso_objective(d: np.ndarray, y: np.ndarray, x: np.ndarray, lam: float) -> float:
    """The paper's objective, ||y - D x||^2 + lam ||x||_1.

    Parameters
    ----------
    d : ndarray of shape (3M, N)
    y : ndarray of shape (3M,)
        Metres.
    x : ndarray of shape (N,)
    lam : float

    Returns
    -------
    float
    """
    r = y - d @ x
    return float(r @ r + lam * np.abs(x).sum())


def kkt_violation(gram: np.ndarray, c: np.ndarray, x: np.ndarray, lam: float) -> float:
    """How far x is from the lasso's optimality conditions (0 at the optimum).

    With g = 2 (G x - c), the gradient of the squared error, x is optimal when
    g_i = -lam sign(x_i) where x_i != 0 and |g_i| <= lam where x_i == 0. The
    value is the largest violation, in the objective's units per unit weight.

    Parameters
    ----------
    gram : ndarray of shape (N, N)
        D^T D.
    c : ndarray of shape (N,)
        D^T y.
    x : ndarray of shape (N,)
    lam : float

    Returns
    -------
    float
    """
    g = 2.0 * (gram @ x - c)
    active = x != 0
    on = np.abs(g[active] + lam * np.sign(x[active]))
    off = np.maximum(np.abs(g[~active]) - lam, 0.0)
    return float(max(on.max(initial=0.0), off.max(initial=0.0)))


def _upper_hessian(gram: np.ndarray) -> sparse.csc_matrix:
    """The upper triangle of blkdiag(2 G, 0) in CSC, built directly (scipy's block helpers cost more
    than the solve)."""
    n = len(gram)
    rows, cols, indptr = _upper_layout(n)
    return sparse.csc_matrix((2.0 * gram[rows, cols], rows, indptr), shape=(2 * n, 2 * n))


@functools.lru_cache(maxsize=128)
def _upper_layout(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where an n x n upper triangle's entries go in CSC (rows, their columns, column starts): the
    same for every working set of n bases, so laid out once."""
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))  # column-major, as CSC stores it
    rows, cols = rows[order], cols[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n)), np.full(n, len(rows))])
    for array in (rows, cols, indptr):
        array.flags.writeable = False  # shared by every call
    return rows, cols, indptr


@functools.lru_cache(maxsize=128)
def _bounds(n: int) -> sparse.csc_matrix:
    """A in A [x; t] + s = 0, s >= 0: the rows x - t <= 0 and -x - t <= 0."""
    j = np.arange(n)
    rows = np.concatenate([np.stack([j, j + n], axis=1), np.stack([j, j + n], axis=1)]).ravel()
    data = np.concatenate([np.tile([1.0, -1.0], n), np.tile([-1.0, -1.0], n)])
    return sparse.csc_matrix((data, rows, np.arange(0, 4 * n + 1, 2)), shape=(2 * n, 2 * n))


def clarabel_lasso(
    gram: np.ndarray, c: np.ndarray, lam: float, tol: float = SOLVER_TOL
) -> np.ndarray:
    """The lasso min x^T G x - 2 c^T x + lam ||x||_1 by Clarabel, as a QP with bounds -t <= x <= t.

    (The split x = x+ - x- is the other textbook form; it doubles the dense
    Hessian and took twice as long.)
    """
    n = len(c)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    solver = clarabel.DefaultSolver(
        _upper_hessian(gram),
        np.concatenate([-2.0 * c, np.full(n, lam)]),
        _bounds(n),
        np.zeros(2 * n),
        [clarabel.NonnegativeConeT(2 * n)],
        settings,
    )
    solution = solver.solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):
        raise DatabaseError(f"the lasso solver stopped with status {solution.status}")
    return np.asarray(solution.x)[:n]


class LassoProblem:
    """The lasso for one dictionary, set up once and re-solved per demonstration.

    Parameters
    ----------
    d : ndarray of shape (n_features, n_bases)
        The dictionary D, one basis per column.
    method : {"clarabel", "cvxpy"}
        Clarabel's API on a working set (fast), or the compiled cvxpy form.
    """

    def __init__(self, d: np.ndarray, method: str = "clarabel"):
        d = np.array(d, dtype=float)  # a copy: the Gram matrix must stay in step with it
        if d.ndim != 2 or not np.all(np.isfinite(d)):
            raise DatabaseError(f"dictionary must be a finite 2-D array, got shape {d.shape}")
        if method not in METHODS:
            raise DatabaseError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.d = d
        self.method = method
        self.gram = d.T @ d
        self._norms = np.sqrt(np.maximum(np.diag(self.gram), np.finfo(float).tiny))
        self._compiled: tuple | None = None
        self.rounds = 0  # working-set rounds of the last solve

    def _compile(self) -> tuple:
        import cvxpy as cp  # a second to import: only for the cvxpy method

        _, s, vt = np.linalg.svd(self.d, full_matrices=False)
        keep = s > s[0] * 1e-10
        factor = s[keep, None] * vt[keep]
        n = self.d.shape[1]
        x, c, lam = cp.Variable(n), cp.Parameter(n), cp.Parameter(nonneg=True)
        objective = cp.sum_squares(factor @ x) - 2 * c @ x + lam * cp.norm1(x)
        problem = cp.Problem(cp.Minimize(objective))
        assert problem.is_dpp()
        return problem, x, c, lam

    def solve(
        self, y: np.ndarray, lam: float, warm: np.ndarray | None = None
    ) -> tuple[np.ndarray, float]:
        """Raw solver output for one target: (x of shape (n_bases,), seconds in solve).

        warm : optional indices to start the working set with (e.g. the support at a nearby lambda).
        """
        c = self.d.T @ y
        start = time.perf_counter()
        if lam >= 2.0 * np.abs(c).max():
            # At or above lambda_max the lasso's answer is exactly zero: no solver residue to
            # polish.
            self.rounds = 0
            return np.zeros_like(c), time.perf_counter() - start
        x = (
            self._solve_cvxpy(c, lam)
            if self.method == "cvxpy"
            else self._solve_working_set(c, lam, warm)
        )
        return x, time.perf_counter() - start

    def _solve_cvxpy(self, c: np.ndarray, lam: float) -> np.ndarray:
        import cvxpy as cp

        if self._compiled is None:
            self._compiled = self._compile()
        problem, x, c_param, lam_param = self._compiled
        c_param.value, lam_param.value = c, lam
        try:
            problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        except cp.error.SolverError as exc:
            raise DatabaseError(f"the lasso solver failed ({exc})") from None
        if x.value is None or problem.status not in ("optimal", "optimal_inaccurate"):
            raise DatabaseError(f"the lasso solver stopped with status {problem.status}")
        self.rounds = 1
        return np.asarray(x.value, dtype=float)

    def _solve_working_set(self, c: np.ndarray, lam: float, warm: np.ndarray | None) -> np.ndarray:
        n = len(c)
        ranked = np.argsort(-np.abs(c) / self._norms, kind="stable")[:WORKING_SET_START]
        members = np.zeros(n, dtype=bool)
        members[ranked] = True
        if warm is not None:
            members[np.asarray(warm, dtype=int)] = True
        x = np.zeros(n)
        for self.rounds in range(1, WORKING_SET_ROUNDS + 1):
            w = np.flatnonzero(members)
            x = np.zeros(n)
            x[w] = clarabel_lasso(self.gram[np.ix_(w, w)], c[w], lam)
            # Bases outside W whose gradient breaks |g_i| <= lam would enter the support.
            g = 2.0 * (self.gram @ x - c)
            violators = ~members & (np.abs(g) > lam * (1 + 1e-9) + 1e-12)
            if not violators.any():
                return x
            if self.rounds == WORKING_SET_ROUNDS - 1:
                violators[:] = True  # last round: all bases, so the answer is the full lasso's
            members |= violators
        return x

    def walk(self, c: np.ndarray, lam: float) -> np.ndarray | None:
        """The lasso's answer by its homotopy path (``dictionary._path``), polished, or None."""
        x = weights_at(self.gram, c, lam)
        return None if x is None else self.polish(x, c, lam)

    def unique(self, x: np.ndarray, c: np.ndarray, lam: float) -> bool:
        """Whether x is certified (KKT within SHARP lam) and the lasso's only answer.

        Every answer is zero off the bases at the boundary |g_i| = lam; where those are linearly
        independent the answer is unique (Tibshirani 2013, lemma 2). Then every exact method finds
        this x, whatever its path.
        """
        if kkt_violation(self.gram, c, x, lam) > SHARP * lam:
            return False
        g = 2.0 * (self.gram @ x - c)
        boundary = np.flatnonzero(np.abs(g) >= lam * (1.0 - BOUNDARY))
        if len(boundary) == 0:
            return True
        eig = np.linalg.eigvalsh(self.gram[np.ix_(boundary, boundary)])
        return bool(eig[0] > INDEPENDENT * eig[-1])

    def vertex(self, x: np.ndarray, c: np.ndarray, lam: float) -> np.ndarray | None:
        """An answer on independent bases, from a point near the lasso's optimal face (Clarabel's
        raw x), polished; None where none is found.

        Where the support's bases are dependent, the answers form a face: x_S + t d is as good for
        every null direction d of G_SS, while no weight changes sign. Moving along one to the
        nearest zero drops a basis and loses nothing; repeated until the rest are independent,
        it ends on a vertex, where the polished system has one solution. A basis whose weight
        then comes out with the wrong sign was residue, as in ``polish``: it is dropped and the
        walk along the face begins again. The steps depend on x alone, so the same x always
        gives the same vertex.
        """
        index = np.flatnonzero(self._support(x, c, lam))
        signs, w = np.sign(x[index]), x[index]
        for _ in range(8):
            index, signs, w = self._to_vertex(index, signs, w, c, lam)
            out = np.zeros_like(x)
            if not len(index):
                return out
            out[index] = np.linalg.solve(
                self.gram[np.ix_(index, index)], c[index] - lam * signs / 2
            )
            right = np.sign(out[index]) == signs
            if right.all():
                return out
            index, signs, w = index[right], signs[right], w[right]
        return None

    def _to_vertex(
        self, index: np.ndarray, signs: np.ndarray, w: np.ndarray, c: np.ndarray, lam: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Along the null directions of G_SS, each to the nearest zero weight, until the bases
        left are independent: (index, signs, w) there."""
        while len(index):
            g_ss = self.gram[np.ix_(index, index)]
            rhs = c[index] - lam * signs / 2.0
            _, sv, vt = np.linalg.svd(g_ss)
            rank = int(np.sum(sv > sv[0] * NULL))
            # The point of the face's plane G_SS w = rhs nearest w.
            w = w + np.linalg.pinv(g_ss, rcond=NULL, hermitian=True) @ (rhs - g_ss @ w)
            if rank == len(index):
                break
            d = vt[rank]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(np.abs(d) > NULL, -w / d, np.inf)
            drop = int(np.argmin(np.abs(t)))
            keep = np.arange(len(index)) != drop
            index, signs, w = index[keep], signs[keep], (w + t[drop] * d)[keep]
        return index, signs, w

    def _support(self, x: np.ndarray, c: np.ndarray, lam: float) -> np.ndarray:
        """The bases whose weight is clearly not a solver residue and whose gradient sits on the
        boundary |g_i| = lam."""
        g = 2.0 * (self.gram @ x - c)
        scale = max(np.abs(x).max(initial=0.0), 1e-300)
        return (np.abs(x) > 1e-7 * scale) & (
            np.abs(np.abs(g) - lam) < 1e-3 * max(lam, 1e-12) + 1e-9
        )

    def polish(self, x: np.ndarray, c: np.ndarray, lam: float) -> np.ndarray:
        """Exact zeros off the support and the exact optimum on it, where the conditions confirm it.

        On a known support S with signs s the lasso's optimum solves
        G_SS x_S = c_S - lam s / 2. A basis whose weight is solver residue
        but whose gradient sits on the boundary may be taken into S; its
        weight then comes out with the wrong sign, so it is dropped and the
        system solved again.
        """
        support = self._support(x, c, lam)
        truncated = np.where(support, x, 0.0)
        signs = np.sign(x)
        for _ in range(8):
            if not support.any():
                return np.zeros_like(x)
            index = np.flatnonzero(support)
            g_ss = self.gram[np.ix_(index, index)]
            rhs = c[index] - lam * signs[index] / 2.0
            try:
                x_s = np.linalg.solve(g_ss, rhs)
            except np.linalg.LinAlgError:
                x_s, *_ = np.linalg.lstsq(g_ss, rhs, rcond=None)
            flipped = np.sign(x_s) != signs[index]
            if not flipped.any():
                break
            support[index[flipped]] = False
        polished = np.zeros_like(x)
        polished[index] = x_s
        # Keep the polished point only where it is the better certified one.
        if flipped.any() or kkt_violation(self.gram, c, polished, lam) > kkt_violation(
            self.gram, c, truncated, lam
        ):
            return truncated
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
    lambda_requested: float | None = None  # the lambda asked for, when --max-bases raised it
    exact: bool | None = None  # topk "best": the support is the proven optimum over all k-subsets
    # the demonstration as coded (warped, with a warp), (n_features,)
    target: np.ndarray | None = None
    warp: np.ndarray | None = None  # (n_samples,) demonstration sample for each database sample

    @property
    def keeps_rest(self) -> bool:
        """The paper's rule keeps the rest of x* under the sticks; the refit rules are the k bases
        alone."""
        return self.topk == "magnitude"

    @property
    def warnings(self) -> list[str]:
        """What a user should know about this fit, each with what to try."""
        error = self.relative_error_topk
        if error <= POOR_FIT:
            return []
        # the paper's rule: the defaults are what fits people's spirals better
        if self.topk == "magnitude":
            tries = (
                "the defaults fit people's own spirals better: select without `paper` (`topk` "
                "best, `warp` dp, on the tilt+phase database)"
            )
        else:
            tries = (
                "try "
                + ("`warp` dp, " if self.warp is None else "")
                + ("`max_bases` 10, 'pipeline refine', or another family")
            )
        if error > NO_FIT:
            return [
                f"the {len(self.selected)} kept bases reconstruct the demonstration worse than no "
                f"movement at all (error {error:.0%}); {tries}"
            ]
        return [
            f"the {len(self.selected)} kept bases reconstruct the demonstration poorly (error "
            f"{error:.0%}, above {POOR_FIT:.0%}); {tries}"
        ]


class Selector:
    """The selection rules and their fit, without importing scikit-learn: what the command line runs
    (scikit-learn's import costs a command about a second). ``SparseSelector`` is this and
    scikit-learn's estimator API (its input checks, ``get_params``, ``clone``, ``predict``,
    ``score``); the parameters, attributes and results are the same.

    ``fit`` takes float arrays, D of shape (n_features, n_bases) and y of shape (n_features,), and
    refuses anything else in one line (``DatabaseError``).

    Parameters
    ----------
    lam, k, topk, method, max_bases, warp, warp_slope
        As ``SparseSelector``'s.

    Attributes
    ----------
    coef_, selected_, weights_, selection_
        As ``SparseSelector``'s.
    """

    def __init__(
        self,
        lam: float = SELECT_OPTIONS.default("lambda"),
        k: int = SELECT_OPTIONS.default("k"),
        topk: str = SELECT_OPTIONS.default("topk"),
        method: str = SELECT_OPTIONS.default("method"),
        max_bases: int | None = SELECT_OPTIONS.default("max_bases"),
        warp: str = SELECT_OPTIONS.default("warp"),
        warp_slope: float = SELECT_OPTIONS.default("warp_slope"),
    ):  # the defaults: the option table's
        self.lam = lam
        self.k = k
        self.topk = topk
        self.method = method
        self.max_bases = max_bases
        self.warp = warp
        self.warp_slope = warp_slope

    @classmethod
    def paper(cls, **params: Any) -> Self:
        """The paper's selector: its lambda and k, the four largest |x*|, the demonstration's
        timing."""
        return cls(**(PAPER_RULES | params))

    @classmethod
    def lasso(cls, lam: float = PAPER_LAMBDA) -> Self:
        """The lasso's code alone, on the demonstration's timing, with no subset search: what
        refinement and objectives need (``coef_`` is x*)."""
        return cls(lam=lam, topk="magnitude", warp="none")

    def replaced(self, **changes: Any) -> Self:
        """A new selector of the same class with these rules changed (scikit-learn's ``clone`` and
        ``set_params``, without scikit-learn)."""
        names = list(inspect.signature(type(self).__init__).parameters)[1:]  # after self
        return type(self)(**({name: getattr(self, name) for name in names} | changes))

    def _check_params(self) -> None:
        try:
            SELECT_OPTIONS.check_fields(self)
        except InputError as exc:
            raise DatabaseError(str(exc)) from None

    def problem_for(self, d: np.ndarray) -> LassoProblem:
        """The compiled problem for D, reused while D is the same array."""
        # compiled on first use, not in __init__
        p: LassoProblem | None = getattr(self, "_problem", None)
        if (
            p is None
            or p.method != self.method
            or p.d.shape != d.shape
            or not np.array_equal(p.d, d)
        ):
            p = self._problem = LassoProblem(d, self.method)
        return p

    def fit(self, d: np.ndarray, y: np.ndarray, warm: np.ndarray | None = None) -> Self:
        """Solve the lasso for target y of shape (n_features,) against D of shape (n_features,
        n_bases).

        warm : optional basis indices to start the working set with.
        """
        self._check_params()
        d, y = _plain_arrays(d, y)
        return self._fit(d, y, warm)

    def keep(self, d: np.ndarray, y: np.ndarray, x_star: np.ndarray, lam: float) -> Selection:
        """The bases this selector's rule keeps of a lasso solution already found, without solving
        again: ``fit``'s selection when ``x_star`` is the lasso's answer for y at ``lam`` (as
        another selector's ``selection_.x_star`` is, at the same lambda). The time warp is not
        applied.

        Parameters
        ----------
        d : ndarray of shape (n_features, n_bases)
        y : ndarray of shape (n_features,)
        x_star : ndarray of shape (n_bases,)
        lam : float

        Returns
        -------
        Selection
        """
        self._check_params()
        d, y = _plain_arrays(d, y)
        problem = self.problem_for(d)
        self._last_support: np.ndarray | tuple = ()
        x = np.asarray(x_star, dtype=float)
        return self._summarise(problem, y, problem.d.T @ y, x, float(lam), 0.0)

    def _fit(self, d: np.ndarray, y: np.ndarray, warm: np.ndarray | None) -> Self:
        """``fit`` on checked arrays."""
        if not np.any(y):
            raise DatabaseError("demonstration is empty: every value is 0")
        problem = self.problem_for(d)
        start = time.perf_counter()
        self._last_support = ()  # carried between a warp's rounds, never between fits
        if self.warp == "dp":
            if len(y) % 3:
                raise DatabaseError(
                    f"a warp needs x, y, z per sample; the demonstration has {len(y)} values"
                )

            def code(target: np.ndarray):
                # While warping, "best" is a swap search from the last support (milliseconds);
                # exact at the end.
                sel = self._select(problem, target.ravel(), warm, start, local=True)
                return sel, sel.reconstruction_topk.reshape(-1, 3), sel.relative_error_topk

            _, warp, warped = alternate(code, y.reshape(-1, 3), max_slope=float(self.warp_slope))
            selection = replace(
                self._select(problem, warped.ravel(), warm, start),
                warp=warp,
                solve_ms=(time.perf_counter() - start) * 1e3,
            )
        else:
            selection = self._select(problem, y, warm, start)
        self.selection_ = selection
        self.coef_ = self.selection_.x_star
        self.selected_ = self.selection_.selected
        self.weights_ = self.selection_.weights
        return self

    def _select(
        self,
        problem: LassoProblem,
        y: np.ndarray,
        warm: np.ndarray | None,
        start: float,
        local: bool = False,
    ) -> Selection:
        c = problem.d.T @ y
        lam, x = self._lasso(problem, y, c, warm)
        return self._summarise(problem, y, c, x, lam, time.perf_counter() - start, local)

    def _solve(
        self,
        problem: LassoProblem,
        y: np.ndarray,
        c: np.ndarray,
        lam: float,
        warm: np.ndarray | None,
    ) -> np.ndarray:
        walked = problem.walk(c, lam) if problem.method == "clarabel" else None
        if walked is not None and problem.unique(walked, c, lam):
            # The lasso has one answer here, so any working set ends at it: Clarabel's starts from
            # the path's support and confirms it in one round instead of growing over three.
            warm = np.flatnonzero(walked)
        else:
            # Which of the equally good answers Clarabel reaches depends on the set: grown as
            # before, and the path's answer is not used.
            walked = None
        raw, _ = problem.solve(y, lam, warm)
        x = problem.polish(raw, c, lam)
        if (off := kkt_violation(problem.gram, c, x, lam)) <= SHARP * lam:
            return x
        # Clarabel's residue blurred the support (the polished point fails the conditions): the
        # path's answer where it is the only one (the same bits as Clarabel's on the right
        # support), else the vertex of the face of answers that Clarabel's point leads to.
        sharper = walked if walked is not None else problem.vertex(raw, c, lam)
        if sharper is not None and kkt_violation(problem.gram, c, sharper, lam) < off:
            return sharper
        return x

    def _lasso(
        self, problem: LassoProblem, y: np.ndarray, c: np.ndarray, warm: np.ndarray | None
    ) -> tuple[float, np.ndarray]:
        """(lambda, x*): at ``lam``, or, with ``max_bases``, at the smallest lambda found with fewer
        non-zero.

        The support size is not monotone in lambda, so the bisection keeps as its upper end a lambda
        whose solution it has checked: the bound always holds, whatever the path does in between.
        """
        x = self._solve(problem, y, c, self.lam, warm)
        if self.max_bases is None or np.count_nonzero(x) < self.max_bases:
            return float(self.lam), x
        top = 2.0 * float(np.abs(c).max())  # lambda_max: x* = 0
        _, _, high, x_high = self._bisect(
            problem,
            y,
            c,
            self.max_bases,
            max(float(self.lam), top * 1e-9),
            x,
            top,
            np.zeros_like(c),
        )
        return high, x_high

    def _path_support(
        self, problem: LassoProblem, y: np.ndarray, c: np.ndarray, k: int
    ) -> np.ndarray:
        """The first k bases to enter the lasso path (from lambda_max down), ties broken by
        |weight|."""
        top = 2.0 * float(np.abs(c).max())
        previous, x_previous = top, np.zeros_like(c)
        x = x_previous
        for lam in np.geomspace(top, top * 1e-6, PATH_GRID)[1:]:
            x = self._solve(problem, y, c, lam, np.flatnonzero(x_previous))
            if np.count_nonzero(x) >= k:
                # Where several bases enter between grid points: the largest lambda with k or more.
                _, x, _, _ = self._bisect(
                    problem, y, c, k, lam, x, previous, x_previous, stop_at_n=True
                )
                break
            previous, x_previous = lam, x
        return np.argsort(-np.abs(x), kind="stable")[: min(k, np.count_nonzero(x))]

    def _bisect(
        self,
        problem: LassoProblem,
        y: np.ndarray,
        c: np.ndarray,
        n: int,
        low: float,
        x_low: np.ndarray,
        high: float,
        x_high: np.ndarray,
        stop_at_n: bool = False,
    ) -> tuple[float, np.ndarray, float, np.ndarray]:
        """Bisect lambda in log between ``low`` (n or more non-zero weights) and ``high`` (fewer),
        to a part in a thousand (or, ``stop_at_n``, until ``low`` holds exactly n). The support size
        is not monotone in lambda, so both ends stay lambdas whose solutions were checked: (low,
        x_low, high, x_high)."""
        for _ in range(BISECTIONS):
            if high / low < 1.001 or (stop_at_n and np.count_nonzero(x_low) == n):
                break
            mid = float(np.sqrt(low * high))
            x_mid = self._solve(
                problem,
                y,
                c,
                mid,
                np.flatnonzero(x_high) if x_high.any() else np.flatnonzero(x_low),
            )
            if np.count_nonzero(x_mid) < n:
                high, x_high = mid, x_mid
            else:
                low, x_low = mid, x_mid
        return low, x_low, high, x_high

    def _kept(
        self,
        problem: LassoProblem,
        y: np.ndarray,
        c: np.ndarray,
        x: np.ndarray,
        local: bool = False,
    ):
        """(selected, weights, exact) by the topk rule (``local``: "best" by swap search only)."""
        k = int(self.k)
        order = np.argsort(-np.abs(x), kind="stable")
        selected = order[: min(k, int(np.count_nonzero(x)))]
        if self.topk == "magnitude":
            return selected, x[selected], None
        if self.topk == "best":
            starts = [list(s) for s in (selected, self._last_support) if len(s) == k]
            fit = (
                swap_search(
                    problem.gram, c, float(y @ y), [greedy_support(problem.gram, c, k), *starts]
                )
                if local
                else best_subset(problem.gram, c, float(y @ y), k, starts=starts)
            )
            self._last_support = fit.support
            return fit.support, fit.weights, fit.exact
        if self.topk == "path":
            selected = self._path_support(problem, y, c, k)
        if not len(selected):
            return selected, np.zeros(0), None
        weights, *_ = np.linalg.lstsq(problem.d[:, selected], y, rcond=None)
        if self.topk == "refit":  # the paper's bases, in the paper's order
            return selected, weights, None
        order = np.argsort(-np.abs(weights), kind="stable")
        return selected[order], weights[order], None

    def _summarise(
        self,
        problem: LassoProblem,
        y: np.ndarray,
        c: np.ndarray,
        x: np.ndarray,
        lam: float,
        seconds: float,
        local: bool = False,
    ) -> Selection:
        selected, weights, exact = self._kept(problem, y, c, x, local)
        norm_y = float(np.linalg.norm(y))
        recon = problem.d @ x
        recon_k = problem.d[:, selected] @ weights
        return Selection(
            x_star=x,
            selected=np.asarray(selected, dtype=int),
            weights=np.asarray(weights, dtype=float),
            lam=lam,
            nnz=int(np.count_nonzero(x)),
            objective=lasso_objective(problem.d, y, x, lam),
            relative_error=float(np.linalg.norm(y - recon) / norm_y),
            relative_error_topk=float(np.linalg.norm(y - recon_k) / norm_y),
            kkt_violation=kkt_violation(problem.gram, c, x, lam),
            solve_ms=seconds * 1e3,
            topk=self.topk,
            reconstruction=recon,
            reconstruction_topk=recon_k,
            lambda_requested=float(self.lam) if lam != self.lam else None,
            exact=exact,
            target=y,
        )

    def lambda_path(self, d: np.ndarray, y: np.ndarray, lambdas: np.ndarray) -> list[Selection]:
        """Fit once per lambda on the same compiled problem; the estimator ends fitted at the last
        one."""
        original, out, warm = self.lam, [], None
        try:
            for lam in lambdas:
                self.lam = float(lam)
                out.append(self.fit(d, y, warm).selection_)
                warm = np.flatnonzero(out[-1].x_star)
        finally:
            self.lam = original
        return out
