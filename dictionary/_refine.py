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

from dataclasses import dataclass, field

import numpy as np

from dictionary._errors import DatabaseError
from dictionary._select import PAPER_LAMBDA, SparseSelector


@dataclass
class RefineResult:
    """What a refinement did.

    Attributes
    ----------
    dictionary : ndarray of shape (n_features, n_bases), the refined D.
    objective : list of float, the summed objective after each pass.
    used : ndarray of bool, atoms some demonstration used.
    """

    dictionary: np.ndarray
    objective: list[float] = field(default_factory=list)
    used: np.ndarray | None = None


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
        self.frozen = tuple(int(i) for i in frozen)
        self.n_dims = n_dims
        self.seed = seed

    def fit(self, d0: np.ndarray, ys: np.ndarray, progress=lambda done, total: None) -> RefineResult:
        """Refine D (n_features, n_bases) on demonstrations ys (n_demos, n_features)."""
        d = np.array(d0, dtype=float)
        ys = np.atleast_2d(np.asarray(ys, dtype=float))
        self._check(d, ys)
        n_bases = d.shape[1]
        max_norm = np.linalg.norm(d, axis=0)
        frozen = np.zeros(n_bases, dtype=bool)
        frozen[list(self.frozen)] = True
        a = self.anchor * np.eye(n_bases)
        b = self.anchor * d.copy()
        unused = np.diag(a).copy()
        selector = SparseSelector(lam=self.lam)
        rng = np.random.default_rng(self.seed)
        result = RefineResult(dictionary=d, objective=[total_objective(d, ys, selector)])
        for n_pass in range(self.n_passes):
            for i in rng.permutation(len(ys)):
                x = selector.fit(d, ys[i]).coef_
                a += np.outer(x, x)
                b += np.outer(ys[i], x)
                d = self._update(d, a, b, frozen | (np.diag(a) <= unused), max_norm)
            result.objective.append(total_objective(d, ys, selector))
            progress(n_pass + 1, self.n_passes)
        result.dictionary = d
        result.used = np.diag(a) > unused
        return result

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
        bad = [i for i in self.frozen if not 0 <= i < d.shape[1]]
        if bad:
            raise DatabaseError(f"frozen atoms {bad} are not in 0..{d.shape[1] - 1}")
