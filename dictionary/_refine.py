"""Refining the stored movements towards people's: online dictionary learning (Mairal et al. 2009).

The objective is the selection's, in its units, summed over demonstrations:

    min_D  sum_t ||y_t - D x_t||^2 + lam ||x_t||_1,

alternating, as in the paper's Algorithm 1, a sparse code for one
demonstration at a time (the same lasso the selection solves) with a block
coordinate update of the atoms on the accumulated statistics
A = sum x x^T and B = sum y x^T (Algorithm 2). The atoms are stored
movements, not anonymous features, so the constraint set keeps them so:

* every atom starts at the hand's home position (its first sample is 0);
* no atom grows beyond its original norm (Mairal bounds atoms by 1; here the
  bound is each atom's own, so lambda keeps the paper's units and no atom
  wins the l1 penalty by inflating);
* an atom no demonstration uses (A_jj = 0) is left as it is; unlike
  scikit-learn's implementation, none is ever replaced by a random sample;
* frozen atoms are never updated;
* the statistics start from the stored atoms, A_0 = anchor * I and
  B_0 = anchor * D_0 (Mairal's Sec. 3.4 slows the first iterations so),
  which is the same as adding anchor * ||D - D_0||_F^2 to the objective: one
  demonstration cannot drag an atom all the way to itself, and the more
  demonstrations use an atom the further it may move.

Reachability is the robot's business and is checked by the caller
(pipeline._refine), which solves each refined atom by IK again.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from dictionary._errors import DatabaseError
from dictionary._select import PAPER_LAMBDA, Selector


def _project(atom: np.ndarray, max_norm: float, n_dims: int) -> np.ndarray:
    atom = atom.copy()
    atom[:n_dims] = 0.0  # the first sample: the hand's home position (n_dims 0: nothing pinned)
    norm = np.linalg.norm(atom)
    return atom * (max_norm / norm) if norm > max_norm else atom


def _code(selector: Selector, d: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The lasso's x* for y; 0 for y = 0, which the selection refuses as no movement but a code
    has."""
    return selector.fit(d, y).coef_ if np.any(y) else np.zeros(d.shape[1])


def total_objective(d: np.ndarray, ys: np.ndarray, selector: Selector) -> float:
    """sum_t min_x ||y_t - D x||^2 + lam ||x||_1 over the demonstrations ys (n, n_features), lam the
    selector's.

    Parameters
    ----------
    d : ndarray of shape (3M, N)
    ys : ndarray of shape (n, 3M)
    selector : Selector or SparseSelector

    Returns
    -------
    float
    """
    return float(sum(selector.fit(d, y).selection_.objective for y in ys if np.any(y)))


class OnlineDictionaryLearning(TransformerMixin, BaseEstimator):
    """Mairal et al.'s online dictionary learning, warm-started from stored movements.

    A scikit-learn transformer: ``fit`` learns the atoms, ``partial_fit`` streams
    more demonstrations in, ``transform`` gives each demonstration's sparse code;
    ``get_params``, ``set_params`` and ``clone`` work as for any estimator.

    Parameters
    ----------
    dict_init : ndarray of shape (n_features, n_bases), optional
        The stored movements to start from, one per column (a database's
        ``matrix``). Without it, the first ``n_components`` demonstrations
        are the starting atoms.
    lam : float, default 0.001
        The lasso's lambda, in the paper's units (metres).
    n_passes : int, default 10
        Passes over the demonstrations, each in a fresh random order.
    frozen : sequence of int
        Atoms never updated.
    n_dims : int, default 3
        Values per sample (x, y, z), so the first sample can be pinned at home.
        0 pins nothing (data that are not trajectories).
    anchor : float, default 1.0
        How strongly atoms are held at their stored values, in uses at weight
        1: an atom used once at weight w moves w^2 / (w^2 + anchor) of the way
        towards what would fit that demonstration.
    n_components : int, optional
        Atoms to start from when there is no ``dict_init`` (default: every
        demonstration of the first fit).
    random_state : int, RandomState or Generator, default 0
        Order of the demonstrations; an int gives the same order every time.
    seed : int, optional
        The former name of ``random_state``; taken when given.

    Attributes
    ----------
    dictionary_ : ndarray of shape (n_features, n_bases)
        The refined atoms, one per column.
    components_ : ndarray of shape (n_bases, n_features)
        The same, as rows (scikit-learn's layout).
    objective_ : list of float
        The summed lasso objective before learning and after each pass.
    n_features_in_ : int
        Values per demonstration.
    """

    def __init__(
        self,
        dict_init: np.ndarray | None = None,
        lam: float = PAPER_LAMBDA,
        n_passes: int = 10,
        frozen=(),
        n_dims: int = 3,
        anchor: float = 1.0,
        n_components: int | None = None,
        random_state=0,
        seed: int | None = None,
    ):
        self.dict_init = dict_init
        self.lam = lam
        self.anchor = anchor
        self.n_passes = n_passes
        self.frozen = frozen
        self.n_dims = n_dims
        self.n_components = n_components
        self.random_state = random_state
        self.seed = seed

    def fit(
        self,
        X: np.ndarray,
        y=None,
        *,
        dict_init: np.ndarray | None = None,
        progress=lambda done, total: None,
    ):
        """Learn from demonstrations X (n_demos, n_features): ``n_passes`` passes from scratch.

        ``dict_init`` here overrides the parameter. Returns self, with ``dictionary_``,
        ``objective_`` (before learning and after each pass) and ``used_``.
        """
        for attribute in ("A_", "B_", "dictionary_", "n_steps_", "objective_", "_order_seed"):
            self.__dict__.pop(attribute, None)
        self._check_passes()
        for n_pass in range(self.n_passes):
            self.partial_fit(X, dict_init=dict_init)
            progress(n_pass + 1, self.n_passes)
        return self

    def partial_fit(self, X: np.ndarray, y=None, *, dict_init: np.ndarray | None = None):
        """One pass over X, in a random order, continuing from the statistics A and B of earlier
        calls.

        The first call starts from the initial atoms with A = anchor I and B = anchor D0; later
        calls keep learning (a study can stream its demonstrations in). Returns self.
        """
        ys = self._demonstrations(X, first=not hasattr(self, "dictionary_"))
        if not hasattr(self, "dictionary_"):
            self._start_from(self._initial_atoms(dict_init, ys), ys)
        d: np.ndarray = self.dictionary_
        self._check(d, ys)
        frozen = np.zeros(d.shape[1], dtype=bool)
        frozen[list(self.frozen)] = True
        selector = Selector.lasso(self.lam)
        # a fresh order each pass, reproducibly
        rng = np.random.default_rng([self._order_seed, self.n_steps_])
        for i in rng.permutation(len(ys)):
            x = _code(selector, d, ys[i])
            self.A_ += np.outer(x, x)
            self.B_ += np.outer(ys[i], x)
            d = self._update(
                d, self.A_, self.B_, frozen | (np.diag(self.A_) <= self._start), self._max_norm
            )
            self.n_steps_ += 1
        self.dictionary_: np.ndarray = d
        self.objective_ = [*getattr(self, "objective_", []), total_objective(d, ys, selector)]
        return self

    def transform(self, X: np.ndarray) -> np.ndarray:
        """Each demonstration's sparse code: the lasso's weights x* on the learnt atoms, (n_demos,
        n_bases)."""
        check_is_fitted(self, "dictionary_")
        ys = self._demonstrations(X, first=False)
        selector = Selector.lasso(self.lam)
        return np.array([_code(selector, self.dictionary_, y) for y in ys]).reshape(len(ys), -1)

    def _demonstrations(self, X, first: bool) -> np.ndarray:
        try:
            ys = validate_data(self, X, reset=first, dtype=float, ensure_min_samples=1)
        except ValueError as exc:
            raise DatabaseError(f"demonstrations: {exc}") from None
        return ys

    def _initial_atoms(self, dict_init, ys: np.ndarray) -> np.ndarray:
        given = self.dict_init if dict_init is None else dict_init
        if given is not None:
            return np.array(given, dtype=float)
        n = len(ys) if self.n_components is None else int(self.n_components)
        if not 1 <= n <= len(ys):
            raise DatabaseError(
                f"n_components must be in 1..{len(ys)} (the demonstrations), got {n}"
            )
        return ys[:n].T.copy()

    def _start_from(self, d: np.ndarray, ys: np.ndarray) -> None:
        self._check(d, ys)
        self._order_seed = self._seed()
        self.A_ = self.anchor * np.eye(d.shape[1])
        self.B_ = self.anchor * d.copy()
        self.n_steps_ = 0
        self._start = np.diag(self.A_).copy()
        self._max_norm = np.linalg.norm(d, axis=0)
        self.dictionary_ = d
        if not getattr(self, "objective_", None):
            self.objective_ = [total_objective(d, ys, Selector.lasso(self.lam))]

    def _seed(self) -> int:
        """The int that orders the passes: ``seed`` or ``random_state`` as given, else one drawn
        from it."""
        if self.seed is not None:
            return int(self.seed)
        if isinstance(self.random_state, numbers.Integral):
            return int(self.random_state)
        return (
            int(check_random_state(self.random_state).randint(2**31 - 1))
            if not isinstance(self.random_state, np.random.Generator)
            else int(self.random_state.integers(2**31 - 1))
        )

    @property
    def components_(self) -> np.ndarray:
        """The atoms as rows (n_bases, n_features), as scikit-learn's dictionary learners hold
        them."""
        return self.dictionary_.T

    @property
    def used_(self) -> np.ndarray:
        """Which atoms some demonstration has used (the others stay exactly as stored)."""
        return np.diag(self.A_) > self._start

    def _update(self, d, a, b, frozen, max_norm) -> np.ndarray:
        """One sweep of block coordinate descent over the atoms (Mairal's Algorithm 2)."""
        d = d.copy()  # a new array: the selector caches its problem per dictionary
        for j in range(d.shape[1]):
            if frozen[j]:
                continue  # frozen, or unused so far: left as stored
            u = (b[:, j] - d @ a[:, j]) / a[j, j] + d[:, j]
            d[:, j] = _project(u, max_norm[j], self.n_dims)
        return d

    def _check_passes(self) -> None:
        if not isinstance(self.n_passes, numbers.Integral) or self.n_passes < 1:
            raise DatabaseError(f"passes must be at least 1, got {self.n_passes}")

    def _check(self, d: np.ndarray, ys: np.ndarray) -> None:
        if ys.shape[1] != d.shape[0]:
            raise DatabaseError(
                f"demonstrations have {ys.shape[1]} values, the database {d.shape[0]} per basis"
            )
        if not len(ys):
            raise DatabaseError("refinement needs at least one demonstration")
        if not (np.isfinite(self.anchor) and self.anchor > 0):
            raise DatabaseError(f"anchor must be a positive number, got {self.anchor}")
        bad = [int(i) for i in self.frozen if not 0 <= int(i) < d.shape[1]]
        if bad:
            raise DatabaseError(f"frozen atoms {bad} are not in 0..{d.shape[1] - 1}")
