"""The family of stored spirals: what size, length and rotation mean.

A family in which a parameter only scales or rotates one fixed curve is
nearly degenerate: scaled copies are the same column of D, and a planar
spiral rotated about its own axis spans two dimensions whatever the number of
angles. Each parameter here therefore changes the shape of the movement, not
only its amplitude or orientation about one axis:

* size is the outer radius, at a fixed spacing between turns, so a larger
  spiral also has more turns (a different frequency);
* length is how far the hand travels along the spiral's axis (a conical
  spiral), which, through the arc-length timing below, also changes when the
  hand is where;
* rotation tilts the spiral's axis away from straight ahead, towards one of
  eight azimuths, at tilts that alternate between two values so that the
  eight axes do not lie on one cone (which would span only five dimensions).
  ``rotation="tilt+phase"`` also turns the spiral about its tilted axis by
  the same azimuth, so that it starts to turn from another direction: people
  start their spirals anywhere on the circle, and on off-grid spirals this
  reading halves the lasso's error and the best four bases' error
  (benchmarks/bench_fit.py). ``rotation="phase"`` turns without tilting and
  is nearly degenerate: turned copies of one spiral span three dimensions.

The hand moves along the path as a person's does: its speed follows the
one-third power law of human drawing (speed grows with the cube root of the
radius of curvature, here the distance from the spiral's axis) under a
minimum-jerk envelope that starts and ends at rest.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import product
from typing import Any, ClassVar, TypedDict

import numpy as np

from dictionary._errors import DatabaseError

# Readings of the paper's "rotation angle": the axis tilted towards an azimuth (the default), the
# axis tilted and the spiral turned about it by the same angle, or the start phase alone about a
# straight-ahead axis. benchmarks/bench_fit.py measures them on off-grid spirals.
ROTATIONS = ("tilt", "tilt+phase", "phase")
# The toolkit's default reading, chosen by measurement on held-out generated spirals
# (docs/selection.md). A family written without a rotation (a file, a database's metadata) means
# "tilt", the paper's reading, as it always has.
DEFAULT_ROTATION = "tilt+phase"


@dataclass(frozen=True)
class SpiralFamily:
    """Parameters of the stored spiral family (metres, seconds, degrees).

    The family is the product ``sizes_m × lengths_m × rotations``, in that
    order: basis ``i`` has size ``i // (len(lengths_m) * n_rot)`` and so on.
    It is the ``"spiral"`` kind of ``dictionary.Family``.

    Attributes
    ----------
    sizes_m : tuple of float
        Outer radii, metres; turns are spaced ``turn_spacing_m`` apart.
    lengths_m : tuple of float
        Travel along the spiral's axis, metres (a conical spiral).
    rotation_azimuths_deg, rotation_tilts_deg : tuple of float
        Where each rotation tilts the axis (degrees), one tilt per azimuth.
    turn_spacing_m : float
    duration_s : float
        Every spiral, rest to rest.
    axis, reference : tuple of float
        Straight ahead, and where a spiral starts to turn (robot frame).
    rotation : {"tilt", "tilt+phase", "phase"}
        What a rotation angle turns (the paper's reading: "tilt").
    """

    kind: ClassVar[str] = "spiral"

    sizes_m: tuple[float, ...] = (0.015, 0.0225, 0.03, 0.0375)
    lengths_m: tuple[float, ...] = (0.01, 0.02, 0.03)
    rotation_azimuths_deg: tuple[float, ...] = (0, 45, 90, 135, 180, 225, 270, 315)
    rotation_tilts_deg: tuple[float, ...] = (20, 40, 20, 40, 20, 40, 20, 40)
    turn_spacing_m: float = 0.0125
    duration_s: float = 1.2
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # robot x: straight ahead
    reference: tuple[float, float, float] = (0.0, 0.0, 1.0)  # where a spiral starts to turn: up
    # what a rotation angle turns: "tilt" (the axis), "tilt+phase" or "phase"
    rotation: str = "tilt"

    def __post_init__(self) -> None:
        if len(self.rotation_azimuths_deg) != len(self.rotation_tilts_deg):
            raise DatabaseError(
                "rotation_azimuths_deg and rotation_tilts_deg must have the same length"
            )
        if (
            min(self.sizes_m, default=0) <= 0
            or min(self.lengths_m, default=-1) < 0
            or self.turn_spacing_m <= 0
        ):
            raise DatabaseError("sizes and the turn spacing must be positive, lengths not negative")
        if self.duration_s <= 0:
            raise DatabaseError("duration_s must be positive")
        if self.rotation not in ROTATIONS:
            raise DatabaseError(
                f"rotation must be one of {', '.join(ROTATIONS)}, got {self.rotation!r}"
            )

    @property
    def n_bases(self) -> int:
        return len(self.sizes_m) * len(self.lengths_m) * len(self.rotation_azimuths_deg)

    @property
    def duration(self) -> float:
        return self.duration_s

    def params(self) -> list[dict[str, Any]]:
        """One entry per basis, in column order; ``group`` names its panel in the database plot."""
        rotations = list(
            enumerate(zip(self.rotation_azimuths_deg, self.rotation_tilts_deg, strict=True))
        )
        return [
            {
                "index": i,
                "size_m": s,
                "length_m": length,
                "rotation": r,
                "azimuth_deg": az,
                "tilt_deg": tilt,
                "turns": s / self.turn_spacing_m,
                "group": f"size {s * 100:.2f} cm, length {length * 100:.0f} cm",
            }
            for i, (s, length, (r, (az, tilt))) in enumerate(
                product(self.sizes_m, self.lengths_m, rotations)
            )
        ]

    def generate(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        return generate_family(self, n_samples)

    def labels(self) -> list[str]:
        return [
            f"#{p['index']} r={p['size_m'] * 100:.1f}cm L={p['length_m'] * 100:.0f}cm "
            f"rot{p['rotation']}"
            for p in self.params()
        ]

    def to_dict(self) -> dict[str, Any]:
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        # the default: written as before it had a name, so cache keys stay
        if values["rotation"] == "tilt":
            del values["rotation"]
        return {"kind": self.kind, **values}

    @classmethod
    def from_dict(cls, values: dict) -> SpiralFamily:
        values = {k: v for k, v in values.items() if k != "kind"}
        known = set(cls.__dataclass_fields__)
        unknown = set(values) - known
        if unknown:
            raise DatabaseError(
                f"unknown spiral family keys {sorted(unknown)}; known: {sorted(known)}"
            )
        converted: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in values.items()
        }
        return cls(**converted)


def default_family(paper: bool = False) -> SpiralFamily:
    """The default database's family: 96 spirals read as tilt+phase, or, with ``paper``, the paper's
    (tilt).

    Parameters
    ----------
    paper : bool
        The paper's reading of "rotation" (the axis tilt only) instead of tilt+phase.

    Returns
    -------
    SpiralFamily
        4 sizes x 3 lengths x 8 rotations.
    """
    return SpiralFamily() if paper else SpiralFamily(rotation=DEFAULT_ROTATION)


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile from 0 to 1 over u in [0, 1].

    Parameters
    ----------
    u : ndarray
        Normalised time, 0 to 1.

    Returns
    -------
    ndarray
        The same shape: 10u^3 - 15u^4 + 6u^5.
    """
    return u**3 * (10 - 15 * u + 6 * u * u)


def power_law_progress(local: np.ndarray) -> np.ndarray:
    """Normalised progress along a finely sampled spiral under the one-third power law.

    Time spent on a stretch of path is its length over the local speed, and
    speed grows as the cube root of the radius (clipped near the centre,
    where the power law does not hold). local : ndarray of shape (n, 3),
    axis first -> ndarray of shape (n,), from 0 to 1.
    """
    radius = np.linalg.norm(local[:, 1:], axis=1)
    radius = np.maximum(radius, 0.15 * radius.max())
    step = np.linalg.norm(np.diff(local, axis=0), axis=1) / np.cbrt(
        0.5 * (radius[1:] + radius[:-1])
    )
    progress = np.concatenate([[0.0], np.cumsum(step)])
    return progress / progress[-1]


def _frame(axis: np.ndarray, reference: np.ndarray, azimuth: float, tilt: float) -> np.ndarray:
    """Rows: the tilted spiral axis and two in-plane directions (a right-handed frame)."""
    ref = reference - axis * (reference @ axis)
    ref /= np.linalg.norm(ref)
    side = np.cross(axis, ref)
    # Tilt the axis towards the direction at `azimuth` in the plane (ref, side).
    towards = np.cos(azimuth) * ref + np.sin(azimuth) * side
    tilted = np.cos(tilt) * axis + np.sin(tilt) * towards
    u = ref - tilted * (ref @ tilted)
    if np.linalg.norm(u) < 1e-9:
        u = side - tilted * (side @ tilted)
    u /= np.linalg.norm(u)
    return np.stack([tilted, u, np.cross(tilted, u)])


def _turned(frame: np.ndarray, phase: float) -> np.ndarray:
    """The frame with its two in-plane directions turned by ``phase`` about the axis: the spiral
    starts turning from another direction."""
    u = np.cos(phase) * frame[1] + np.sin(phase) * frame[2]
    return np.stack([frame[0], u, np.cross(frame[0], u)])


def spiral(
    size: float, length: float, frame: np.ndarray, turns: float, n_samples: int
) -> np.ndarray:
    """One conical spiral from its centre outwards, starting at the origin.

    Returns an ndarray of shape (n_samples, 3), metres.
    """
    fine = np.linspace(0.0, 1.0, max(4000, 20 * n_samples))
    angle = 2 * np.pi * turns * fine
    local = np.stack(
        [length * fine, size * fine * np.cos(angle), size * fine * np.sin(angle)], axis=1
    )
    path = local @ frame
    at = np.interp(minimum_jerk(np.linspace(0.0, 1.0, n_samples)), power_law_progress(local), fine)
    return np.stack([np.interp(at, fine, path[:, k]) for k in range(3)], axis=1)


def generate_family(family: SpiralFamily, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """All spirals of a family.

    Returns
    -------
    trajectories : ndarray of shape (n_bases, n_samples, 3)
        Hand displacements from the start, metres.
    time_s : ndarray of shape (n_samples,)
    """
    if n_samples < 10:
        raise DatabaseError(f"samples must be at least 10, got {n_samples}")
    axis = np.asarray(family.axis, dtype=float)
    axis /= np.linalg.norm(axis)
    reference = np.asarray(family.reference, dtype=float)
    out = np.empty((family.n_bases, n_samples, 3))
    for p in family.params():
        azimuth, tilt = np.radians(p["azimuth_deg"]), np.radians(p["tilt_deg"])
        if family.rotation == "phase":
            frame = _turned(_frame(axis, reference, 0.0, 0.0), azimuth)
        elif family.rotation == "tilt+phase":
            frame = _turned(_frame(axis, reference, azimuth, tilt), azimuth)
        else:
            frame = _frame(axis, reference, azimuth, tilt)
        out[p["index"]] = spiral(p["size_m"], p["length_m"], frame, p["turns"], n_samples)
    return out, np.linspace(0.0, family.duration_s, n_samples)


# How well the columns of D can be told apart (the functional form: its keys hold "-" and ".")
Conditioning = TypedDict(
    "Conditioning",
    {"condition_number": float, "rank_1e-3": int, "rank_1e-6": int, "max_column_cosine": float},
)


def family_conditioning(trajectories: np.ndarray) -> Conditioning:
    """Numerical rank and condition number of D with unit-norm columns.

    Parameters
    ----------
    trajectories : ndarray of shape (N, M, 3)

    Returns
    -------
    Conditioning
        ``condition_number``, ``rank_1e-3`` and ``rank_1e-6`` (singular values above that fraction
        of the largest), ``max_column_cosine`` (the two closest columns).
    """
    d = trajectories.reshape(len(trajectories), -1).T
    d = d / np.linalg.norm(d, axis=0)
    s = np.linalg.svd(d, compute_uv=False)
    return {
        "condition_number": float(s[0] / s[-1]),
        "rank_1e-3": int(np.sum(s > 1e-3 * s[0])),
        "rank_1e-6": int(np.sum(s > 1e-6 * s[0])),
        "max_column_cosine": float(np.max(np.abs(d.T @ d - np.eye(d.shape[1])))),
    }


__all__ = ["SpiralFamily", "generate_family", "family_conditioning", "minimum_jerk", "spiral"]
