"""From stick axes to weights and a new movement: x~ = x* + dx, y~ = D x~."""

from __future__ import annotations

import numpy as np

DEFAULT_GAIN = 0.5


class WeightModulator:
    """Absolute mapping: stick i moves kept weight i by ``gain * |x*_i| * axis_i``.

    The change is relative to each weight's own size, so a full deflection
    changes any basis by the same fraction (half, by default) whatever its
    scale; the other bases keep their lasso weights.

    Parameters
    ----------
    bases : ndarray of shape (k, n_samples, 3)
        The kept bases' trajectories.
    weights : ndarray of shape (k,)
        Their weights in x*.
    rest : ndarray of shape (n_samples, 3)
        What the other, unmodulated bases contribute (D x* minus the kept ones).
    """

    def __init__(self, bases: np.ndarray, weights: np.ndarray, rest: np.ndarray, gain: float = DEFAULT_GAIN):
        self.bases = np.asarray(bases, dtype=float)
        self.weights = np.asarray(weights, dtype=float)
        self.rest = np.asarray(rest, dtype=float)
        self.gain = float(gain)

    def weights_for(self, axes: np.ndarray) -> np.ndarray:
        """x~ restricted to the kept bases, shape (k,)."""
        k = len(self.weights)
        axes = np.nan_to_num(np.asarray(axes, dtype=float)[:k], nan=0.0)  # a NaN axis means no change
        return self.weights + self.gain * np.abs(self.weights) * np.clip(axes, -1.0, 1.0)

    def trajectory(self, weights: np.ndarray) -> np.ndarray:
        """y~ of shape (n_samples, 3) for kept-basis weights (k,)."""
        return self.rest + np.tensordot(weights, self.bases, axes=1)
