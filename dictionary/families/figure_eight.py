"""Figure-eights: a second family, to show that nothing downstream assumes spirals."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import product
from typing import Any, ClassVar

import numpy as np

from dictionary._errors import DatabaseError
from dictionary._spirals import _frame, minimum_jerk
from dictionary.families import register_family


@register_family
@dataclass(frozen=True)
class FigureEights:
    """Figure-eights (a lemniscate of Gerono) in a plane facing forward: widths x aspects x in-plane
    angles.

    The hand starts at the crossing point and traces both lobes, under a
    minimum-jerk envelope, in ``duration_s``; ``tilt_deg`` turns the plane's
    normal away from straight ahead, and ``depth_m`` makes each lobe bulge
    forward so the figure is not flat.

    Attributes
    ----------
    widths_m : tuple of float
        Lobe-to-lobe widths, metres.
    aspects : tuple of float
        Height over width.
    angles_deg : tuple of float
        In-plane angles, degrees.
    """

    kind: ClassVar[str] = "figure_eight"
    widths_m: tuple[float, ...] = (0.02, 0.03, 0.04)
    aspects: tuple[float, ...] = (0.5, 1.0)
    angles_deg: tuple[float, ...] = (0, 45, 90, 135)
    tilt_deg: float = 20.0
    depth_m: float = 0.01
    duration_s: float = 1.2
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    reference: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if (
            min(self.widths_m, default=0) <= 0
            or min(self.aspects, default=0) <= 0
            or not self.angles_deg
        ):
            raise DatabaseError("widths_m and aspects must be positive, and angles_deg not empty")
        if self.duration_s <= 0:
            raise DatabaseError("duration_s must be positive")

    @property
    def n_bases(self) -> int:
        return len(self.widths_m) * len(self.aspects) * len(self.angles_deg)

    @property
    def duration(self) -> float:
        return self.duration_s

    def params(self) -> list[dict[str, Any]]:
        return [
            {
                "index": i,
                "width_m": w,
                "aspect": a,
                "angle_deg": g,
                "group": f"width {w * 100:.1f} cm, aspect {a:g}",
            }
            for i, (w, a, g) in enumerate(product(self.widths_m, self.aspects, self.angles_deg))
        ]

    def generate(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        if n_samples < 10:
            raise DatabaseError(f"samples must be at least 10, got {n_samples}")
        axis = np.asarray(self.axis, dtype=float) / np.linalg.norm(self.axis)
        frame = _frame(
            axis, np.asarray(self.reference, dtype=float), 0.0, np.radians(self.tilt_deg)
        )
        theta = 2 * np.pi * minimum_jerk(np.linspace(0.0, 1.0, n_samples))
        out = np.empty((self.n_bases, n_samples, 3))
        for p in self.params():
            g = np.radians(p["angle_deg"])
            across, up = (
                p["width_m"] * np.sin(theta),
                p["width_m"] * p["aspect"] * np.sin(theta) * np.cos(theta),
            )
            local = np.stack(
                [
                    self.depth_m * np.sin(theta) ** 2,
                    np.cos(g) * across - np.sin(g) * up,
                    np.sin(g) * across + np.cos(g) * up,
                ],
                axis=1,
            )
            out[p["index"]] = local @ frame
        return out, np.linspace(0.0, self.duration_s, n_samples)

    def labels(self) -> list[str]:
        return [
            f"#{p['index']} 8 w={p['width_m'] * 100:.1f}cm a={p['aspect']:g} {p['angle_deg']:g}deg"
            for p in self.params()
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            **{k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()},
        }
