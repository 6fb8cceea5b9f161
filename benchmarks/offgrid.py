"""Human-like spirals drawn off the database's grid, as a motion-capture system would record them.

This generator shares nothing with the database's (dictionary._spirals) but
the broad ranges of the paper's family, scaled to a person (about three times
the 58 cm humanoid's). Every shape and timing parameter is drawn per
demonstration:

* outer radius 45-115 mm, turns 1.0-3.3 (not tied to the radius), travel
  along the axis 0-100 mm, the axis tilted 0-45 degrees from straight ahead
  towards any azimuth, a start phase anywhere on the circle;
* a radius that grows as (angle)^p with p in 0.8-1.25 (not Archimedean), a
  slow wobble of up to 8 % and an ellipse of aspect 0.85-1 at any
  orientation, as hand-drawn circles are;
* timing: a minimum-jerk envelope over 1.2-3 s on a speed law
  v ~ (radius)^beta with beta in 0-0.4 (the database uses 1/3), then a smooth
  monotone time warp of up to 10 % of the movement;
* 0.6-1.2 s of stillness either side, 0.3 mm marker noise, 100 Hz, in a lab
  frame (+Y up, the person facing -Z: ``--axes=-z,-x,y``), millimetres.

A *person* fixes the drawing style (p, beta, ellipse, wobble, preferred tilt
direction) and varies the rest, so refinement can learn from some of one
person's spirals and be scored on others. Same direction of turning as the
database: a mirror-image spiral is another family.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ingest import Recording

RATE_HZ = 100.0
SCALE = 0.333  # the person's size over the humanoid's, as ingested (--scale 0.333)
AXES = "-z,-x,y"


@dataclass(frozen=True)
class Style:
    """How one person draws: the parameters that stay with them from spiral to spiral."""

    growth: float  # radius ~ angle^growth
    beta: float  # speed ~ radius^beta
    aspect: float  # ellipse minor / major
    ellipse_deg: float
    wobble: float
    tilt_azimuth_deg: float | None  # a preferred tilt direction, or None for any

    @classmethod
    def random(cls, rng: np.random.Generator) -> Style:
        return cls(
            growth=rng.uniform(0.8, 1.25),
            beta=rng.uniform(0.0, 0.4),
            aspect=rng.uniform(0.85, 1.0),
            ellipse_deg=rng.uniform(0, 180),
            wobble=rng.uniform(0.0, 0.08),
            tilt_azimuth_deg=rng.uniform(0, 360),
        )


def _axis_frame(tilt: float, azimuth: float) -> np.ndarray:
    """Rows: the spiral's axis (from straight ahead, robot x, tilted) and two in-plane
    directions."""
    forward, up, left = np.eye(3)[0], np.eye(3)[2], np.eye(3)[1]
    towards = np.cos(azimuth) * up + np.sin(azimuth) * left
    axis = np.cos(tilt) * forward + np.sin(tilt) * towards
    u = up - axis * (up @ axis)
    u /= np.linalg.norm(u)
    return np.stack([axis, u, np.cross(axis, u)])


def _shape(rng, style: Style, n: int = 4000) -> np.ndarray:
    """The path (n, 3) in metres, robot frame, person scale, from its centre outwards."""
    radius, turns, travel = rng.uniform(0.045, 0.115), rng.uniform(1.0, 3.3), rng.uniform(0.0, 0.10)
    tilt = np.radians(rng.uniform(0, 45))
    azimuth = np.radians(
        style.tilt_azimuth_deg + rng.normal(0, 30)
        if style.tilt_azimuth_deg is not None
        else rng.uniform(0, 360)
    )
    phase = rng.uniform(0, 2 * np.pi)
    f = np.linspace(0, 1, n)
    angle = 2 * np.pi * turns * f
    wobble = 1 + style.wobble * np.sin(rng.uniform(0.5, 2.0) * angle + rng.uniform(0, 2 * np.pi))
    r = radius * f**style.growth * wobble
    a, b = r * np.cos(angle + phase), r * np.sin(angle + phase)
    e = np.radians(style.ellipse_deg)  # squash along direction e
    along = a * np.cos(e) + b * np.sin(e)
    across = -a * np.sin(e) + b * np.cos(e)
    along *= style.aspect
    a, b = along * np.cos(e) - across * np.sin(e), along * np.sin(e) + across * np.cos(e)
    local = np.stack([travel * f, a, b], axis=1)
    return local @ _axis_frame(tilt, azimuth)


def _timing(rng, style: Style, path: np.ndarray, n_frames: int) -> np.ndarray:
    """Where along ``path`` (fractional index) the hand is at each of n_frames evenly spaced
    times."""
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    radius = np.linalg.norm(path - path[0], axis=1)[1:]
    radius = np.maximum(radius, 0.15 * radius.max())
    progress = np.concatenate([[0], np.cumsum(step / radius**style.beta)])
    progress /= progress[-1]
    u = np.linspace(0, 1, n_frames)
    amplitude = rng.uniform(-0.1, 0.1)  # a smooth monotone warp of the envelope's clock
    warped = u + amplitude * np.sin(np.pi * u) ** 2 * np.sin(
        2 * np.pi * u + rng.uniform(0, np.pi)
    ) / (2 * np.pi)
    warped = np.maximum.accumulate(np.clip(warped, 0, 1))
    envelope = warped**3 * (10 - 15 * warped + 6 * warped**2)
    return np.interp(envelope, progress, np.arange(len(path)))


def demonstration(seed: int, style: Style | None = None) -> Recording:
    """One recorded spiral: a Recording in the lab frame, millimetres, one marker ("hand")."""
    rng = np.random.default_rng(seed)
    style = style or Style.random(rng)
    path = _shape(rng, style)
    duration = rng.uniform(1.2, 3.0)
    at = _timing(rng, style, path, int(round(duration * RATE_HZ)) + 1)
    moving = np.stack([np.interp(at, np.arange(len(path)), path[:, k]) for k in range(3)], axis=1)
    before, after = (int(rng.uniform(0.6, 1.2) * RATE_HZ) for _ in range(2))
    robot = np.concatenate(
        [np.repeat(moving[:1], before, 0), moving, np.repeat(moving[-1:], after, 0)]
    )
    # robot x,y,z = lab -z,-x,y
    lab = np.stack([-robot[:, 1], robot[:, 2], -robot[:, 0]], axis=1) * 1e3
    lab += rng.uniform([800, 1000, 1200], [1200, 1400, 1600]) + rng.normal(0, 0.3, lab.shape)
    t = np.arange(len(lab)) / RATE_HZ
    return Recording(
        time_s=t,
        positions=lab[:, None, :],
        labels=("hand",),
        units="mm",
        rate_hz=RATE_HZ,
        source=Path(f"offgrid-{seed}.csv"),
    )


def people(n_people: int, per_person: int, seed: int) -> list[list[Recording]]:
    """n_people persons, each with their own style, ``per_person`` spirals each."""
    rng = np.random.default_rng(seed)
    out = []
    for p in range(n_people):
        style = Style.random(rng)
        out.append([demonstration(seed * 1000 + p * 100 + i, style) for i in range(per_person)])
    return out
