"""``SparseSelector``: the selection (``dictionary._select.Selector``) as a scikit-learn estimator.

Kept apart so that what does not need scikit-learn's API (the command line)
never imports it: a second of start-up.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from dictionary._errors import DatabaseError
from dictionary._select import Selector, check_lengths


class SparseSelector(RegressorMixin, BaseEstimator, Selector):
    """Select a few stored movements for a demonstration, the scikit-learn way.

    The defaults fit people's own spirals best on held-out generated ones
    (docs/selection.md); ``SparseSelector.paper()`` applies the paper's rules
    (``PAPER_RULES``: the four largest |x*| on the demonstration's timing).

    Parameters
    ----------
    lam : float, default 0.001
        The paper's lambda, in ``||y - D x||^2 + lam ||x||_1`` with metres.
    k : int, default 4
        How many bases to keep (the gamepad's four axes).
    topk : {"best", "magnitude", "refit", "path"}, default "best"
        ``best`` keeps the k bases whose refit error is least over all
        admissible k-subsets (branch and bound, dictionary._bnb);
        ``magnitude`` keeps the k largest |x*| with their lasso weights, as in
        the paper; ``refit`` keeps those k bases but refits their weights by
        least squares; ``path`` keeps the first k bases to enter along the
        lasso path, refit.
    method : {"clarabel", "cvxpy"}, default "clarabel"
        Clarabel's API on a working set of bases (fast), or the Gram form
        compiled in cvxpy; both reach the same certified optimum.
    max_bases : int or None, default None
        Raise lambda (bisection on the path, from ``lam`` to lambda_max) until
        fewer than ``max_bases`` weights are non-zero; ``selection_.lam`` is
        the lambda used.
    warp : {"dp", "none"}, default "dp"
        ``dp`` alternates the code with a monotone time warp of the
        demonstration (dictionary._warp), slopes within [1/warp_slope, warp_slope];
        ``none`` takes the demonstration's timing as it is. A warp needs ``y``
        to be a trajectory (x, y, z per sample); give ``warp="none"`` for
        other regression data.
    warp_slope : float, default 2.0
        The warp's largest speed-up or slow-down.

    Attributes
    ----------
    coef_ : ndarray of shape (n_bases,)
    selected_ : ndarray of shape (k,)
    weights_ : ndarray of shape (k,)
    selection_ : Selection
    """

    def fit(self, d: np.ndarray, y: np.ndarray, warm: np.ndarray | None = None) -> SparseSelector:
        """Solve the lasso for target y of shape (n_features,) against D of shape (n_features,
        n_bases).

        warm : optional basis indices to start the working set with.
        """
        self._check_params()
        if isinstance(d, np.ndarray) and isinstance(y, np.ndarray):  # before scikit-learn's words
            check_lengths(d, y)
        # scikit-learn's own checks (shapes, NaN, y given, a column y) and n_features_in_:
        try:
            d, y = validate_data(self, d, y, y_numeric=True, dtype=float)
        except ValueError as exc:  # still a ValueError for scikit-learn; one line for the CLI
            raise DatabaseError(str(exc).splitlines()[0]) from None
        self._fit(d, y, warm)
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        """D x* for the rows of X (shape (n_features, n_bases) -> (n_features,)); no intercept, as
        in the paper."""
        check_is_fitted(self, "coef_")
        X = validate_data(self, X, reset=False, dtype=float)
        return X @ self.coef_
