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

import numpy as np

from dictionary._errors import DatabaseError
from dictionary._select import PAPER_LAMBDA, SparseSelector


def _project(atom: np.ndarray, max_norm: float, n_dims: int) -> np.ndarray:
    atom = atom.copy()
    atom[:n_dims] = 0.0  # the first sample: the hand's home position
    norm = np.linalg.norm(atom)
    return atom * (max_norm / norm) if norm > max_norm else atom


def total_objective(d: np.ndarray, ys: np.ndarray, selector: SparseSelector) -> float:
    """sum_t min_x ||y_t - D x||^2 + lam ||x||_1 over the demonstrations ys (n, n_features), lam the selector's."""
    return float(sum(selector.fit(d, y).selection_.objective for y in ys))


class OnlineDictionaryLearning:
    """Mairal et al.'s online dictionary learning, warm-started from stored movements.

    Parameters
    ----------
    lam : float, default 0.001
        The lasso's lambda, in the paper's units (metres).
    n_passes : int, default 10
        Passes over the demonstrations, each in a fresh random order.
    frozen : sequence of int
        Atoms never updated.
    n_dims : int, default 3
        Values per sample (x, y, z), so the first sample can be pinned at home.
    anchor : float, default 1.0
        How strongly atoms are held at their stored values, in uses at weight
        1: an atom used once at weight w moves w^2 / (w^2 + anchor) of the way
        towards what would fit that demonstration.
    seed : int
        Order of the demonstrations.
    """

    def __init__(self, lam: float = PAPER_LAMBDA, n_passes: int = 10, frozen=(), n_dims: int = 3,
                 anchor: float = 1.0, seed: int = 0):
        self.lam = lam
        self.anchor = anchor
        self.n_passes = n_passes
        self.frozen = frozen
        self.n_dims = n_dims
        self.seed = seed

    def fit(self, ys: np.ndarray, y=None, *, dict_init: np.ndarray, progress=lambda done, total: None):
        """Refine ``dict_init`` (n_features, n_bases) on demonstrations ys (n_demos, n_features): ``n_passes``
        passes from scratch; returns self, with ``dictionary_``, ``objective_`` (after each pass) and ``used_``."""
        for attribute in ("A_", "B_", "dictionary_", "n_steps_"):
            self.__dict__.pop(attribute, None)
        self.objective_: list[float] = []
        for n_pass in range(self.n_passes):
            self.partial_fit(ys, dict_init=dict_init)
            progress(n_pass + 1, self.n_passes)
        return self

    def partial_fit(self, ys: np.ndarray, y=None, *, dict_init: np.ndarray | None = None):
        """One pass over ys, in a random order, continuing from the statistics A and B of earlier calls.

        The first call starts from ``dict_init`` with A = anchor I and B = anchor D0; later calls keep
        learning (a study can stream its demonstrations in). Returns self.
        """
        ys = np.atleast_2d(np.asarray(ys, dtype=float))
        if not hasattr(self, "dictionary_"):
            if dict_init is None:
                raise DatabaseError("the first partial_fit needs dict_init, the stored movements' D")
            d = np.array(dict_init, dtype=float)
            self._check(d, ys)
            self.A_ = self.anchor * np.eye(d.shape[1])
            self.B_ = self.anchor * d.copy()
            self.n_steps_ = 0
            self._start = np.diag(self.A_).copy()
            self._max_norm = np.linalg.norm(d, axis=0)
            self.dictionary_ = d
            if not getattr(self, "objective_", None):
                self.objective_ = [total_objective(d, ys, SparseSelector(lam=self.lam))]
        d = self.dictionary_
        self._check(d, ys)
        frozen = np.zeros(d.shape[1], dtype=bool)
        frozen[list(self.frozen)] = True
        selector = SparseSelector(lam=self.lam)
        rng = np.random.default_rng([self.seed, self.n_steps_])  # a fresh order each pass, reproducibly
        for i in rng.permutation(len(ys)):
            x = selector.fit(d, ys[i]).coef_
            self.A_ += np.outer(x, x)
            self.B_ += np.outer(ys[i], x)
            d = self._update(d, self.A_, self.B_, frozen | (np.diag(self.A_) <= self._start), self._max_norm)
            self.n_steps_ += 1
        self.dictionary_ = d
        self.objective_ = [*getattr(self, "objective_", []), total_objective(d, ys, selector)]
        return self

    @property
    def components_(self) -> np.ndarray:
        """The atoms as rows (n_bases, n_features), as scikit-learn's dictionary learners hold them."""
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

    def _check(self, d: np.ndarray, ys: np.ndarray) -> None:
        if ys.shape[1] != d.shape[0]:
            raise DatabaseError(f"demonstrations have {ys.shape[1]} values, the database {d.shape[0]} per basis")
        if not len(ys):
            raise DatabaseError("refinement needs at least one demonstration")
        if not (np.isfinite(self.anchor) and self.anchor > 0):
            raise DatabaseError(f"anchor must be a positive number, got {self.anchor}")
        if self.n_passes < 1:
            raise DatabaseError(f"passes must be at least 1, got {self.n_passes}")
        bad = [int(i) for i in self.frozen if not 0 <= int(i) < d.shape[1]]
        if bad:
            raise DatabaseError(f"frozen atoms {bad} are not in 0..{d.shape[1] - 1}")
