"""From stick axes to weights and a new movement: x~ = x* + dx, y~ = D x~, by a documented
mapping."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dictionary import read_toml
from playback._errors import PlaybackError

DEFAULT_GAIN = 0.5
MODES = ("absolute", "rate")


@dataclass(frozen=True)
class Mapping:
    """How the four stick axes move the kept weights.

    Attributes
    ----------
    mode : "absolute" or "rate"
        absolute: dx_i = gain_i * |x*_i| * axis_i (let go and the weight
        springs back to x*_i); rate: the weights integrate the axes,
        d x~_i / dt = gain_i * |x*_i| * axis_i per second (let go and it stays).
    gain : float or four floats
        Relative to each weight's own size, so a full deflection changes any
        basis by the same fraction whatever its scale.
    deadzone : float
        Axis values within it read as 0 (worn sticks do not rest at 0); the
        rest of the range is stretched so a full deflection still reads 1.
    clamp : float
        x~_i stays within x*_i +- clamp * |x*_i|: a safe range around what the
        demonstration asked for.
    """

    mode: str = "absolute"
    gain: float | tuple[float, ...] = DEFAULT_GAIN
    deadzone: float = 0.05
    clamp: float = 1.0

    def __post_init__(self) -> None:
        gains = np.atleast_1d(np.asarray(self.gain, dtype=float))
        if self.mode not in MODES:
            raise PlaybackError(
                f"mapping mode must be one of {', '.join(MODES)}, not {self.mode!r}"
            )
        if gains.size not in (1, 4) or not np.all(np.isfinite(gains)):
            raise PlaybackError(f"mapping gain must be one number or four, got {self.gain!r}")
        if not 0 <= self.deadzone < 1 or not (np.isfinite(self.clamp) and self.clamp >= 0):
            raise PlaybackError("mapping deadzone must be in [0, 1) and clamp >= 0")

    def gains(self, k: int) -> np.ndarray:
        return np.resize(np.atleast_1d(np.asarray(self.gain, dtype=float)), k)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["gain"] = list(self.gain) if isinstance(self.gain, tuple | list) else self.gain
        return d

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> Mapping:
        """A mapping from a TOML file such as: mode = "rate", gain = [0.5, 0.5, 0.3, 0.3], deadzone
        = 0.08."""
        values = read_toml(path, "mapping file", PlaybackError)
        unknown = set(values) - set(cls.__dataclass_fields__)
        if unknown:
            raise PlaybackError(
                f"{path}: unknown mapping key(s) {sorted(unknown)}; known: mode, gain, deadzone, "
                "clamp"
            )
        if isinstance(values.get("gain"), list):
            values["gain"] = tuple(values["gain"])
        for key, value in values.items():  # the types first: a string gain is a typo, not a bug
            numeric = key != "mode" and all(
                isinstance(v, int | float) and not isinstance(v, bool)
                for v in (value if isinstance(value, tuple) else (value,))
            )
            if (key == "mode" and not isinstance(value, str)) or (key != "mode" and not numeric):
                raise PlaybackError(
                    f"{path}: {key} = {value!r} is not {'a word' if key == 'mode' else 'a number'}"
                )
        try:
            return cls(**(values | {k: v for k, v in overrides.items() if v is not None}))
        except (TypeError, ValueError) as exc:
            raise PlaybackError(f"{path}: {exc}") from None


def deadzone(axes: np.ndarray, width: float) -> np.ndarray:
    """Axis values with a dead zone around 0, rescaled so +-1 stays +-1."""
    magnitude = np.maximum(np.abs(axes) - width, 0.0) / (1.0 - width)
    return np.sign(axes) * magnitude


@dataclass
class WeightModulator:
    """The kept bases, their lasso weights, and the current x~ under a mapping.

    Parameters
    ----------
    bases : ndarray of shape (k, n_samples, 3)
        The kept bases' trajectories.
    weights : ndarray of shape (k,)
        Their weights in x*.
    rest : ndarray of shape (n_samples, 3)
        What the other, unmodulated bases contribute (D x* minus the kept ones).
    mapping : Mapping
    """

    bases: np.ndarray
    weights: np.ndarray
    rest: np.ndarray
    mapping: Mapping = field(default_factory=Mapping)
    # which kept bases the four axes drive: offset .. offset + 3 (cycled by the pad)
    offset: int = 0

    def __post_init__(self) -> None:
        self.bases = np.asarray(self.bases, dtype=float)
        self.weights = np.asarray(self.weights, dtype=float)
        self.rest = np.asarray(self.rest, dtype=float)
        self.current = self.weights.copy()

    def driven(self) -> np.ndarray:
        """Indices (into the kept bases) that axes 0..3 drive now."""
        k = len(self.weights)
        return (self.offset + np.arange(min(4, k))) % k

    def cycle(self, step: int) -> None:
        self.offset = (self.offset + step) % max(len(self.weights), 1)

    def reset(self) -> None:
        self.current = self.weights.copy()

    def weights_for(self, axes: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """x~ restricted to the kept bases, shape (k,), after reading ``axes`` (NaN: no change)."""
        axes = np.asarray(axes, dtype=float)[: len(self.driven())]
        if not np.all(np.isfinite(axes)):
            return self.current.copy()  # no reading: hold
        move = deadzone(np.clip(axes, -1.0, 1.0), self.mapping.deadzone)
        index = self.driven()
        scale = self.mapping.gains(len(self.weights))[index] * np.abs(self.weights[index])
        if self.mapping.mode == "absolute":
            self.current = self.weights.copy() if len(self.weights) <= 4 else self.current.copy()
            self.current[index] = self.weights[index] + scale * move
        else:
            self.current[index] = self.current[index] + scale * move * dt
        limit = self.mapping.clamp * np.abs(self.weights)
        self.current = np.clip(self.current, self.weights - limit, self.weights + limit)
        return self.current.copy()

    def trajectory(self, weights: np.ndarray) -> np.ndarray:
        """y~ of shape (n_samples, 3) for kept-basis weights (k,)."""
        return self.rest + np.tensordot(weights, self.bases, axes=1)
