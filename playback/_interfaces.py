"""The interfaces that run in the control loop: the paper's spiral modulation and the direct baseline.

An interface only says what to do this tick (``Preview``, ``Execute`` or
``Track``); the loop does the rest. A new interface mode is one more class
with ``name``, ``n_weights``, ``begin``, ``step`` and ``settings``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from playback._loop import Command, Execute, Preview, Tick, Track
from playback._modulate import Mapping, WeightModulator
from playback._record import COLORS, RerunLog

DEFAULT_SPEED_M_S = 0.1
WORKSPACE_M = 0.08  # the direct interface's target stays within this distance of home, along each axis


@dataclass(frozen=True)
class PlaybackScene:
    """What a session needs to know about the selection, all in the robot frame, metres.

    Attributes
    ----------
    time_s : ndarray of shape (n_samples,)
    bases : ndarray of shape (k, n_samples, 3)
        The kept bases' trajectories.
    weights : ndarray of shape (k,)
    rest : ndarray of shape (n_samples, 3)
        D x* without the kept bases' share.
    demonstration, reconstruction : ndarray of shape (n_samples, 3)
    labels : list of str
        The kept bases' names.
    """

    time_s: np.ndarray
    bases: np.ndarray
    weights: np.ndarray
    rest: np.ndarray
    demonstration: np.ndarray
    reconstruction: np.ndarray
    labels: list[str] = field(default_factory=list)


def log_reference(log: RerunLog, scene: PlaybackScene, home: np.ndarray, *, bases: bool = True) -> None:
    """The demonstration, its reconstruction and (optionally) the kept bases at their weights, once."""
    log.static_path("demonstration", home + scene.demonstration, COLORS["demonstration"])
    log.static_path("reconstruction", home + scene.reconstruction, COLORS["reconstruction"])
    if bases:
        for i, (basis, w) in enumerate(zip(scene.bases, scene.weights, strict=True)):
            log.static_path(f"selection/basis_{i}", home + w * basis, (150, 150, 150), 0.0008)


class SpiralInterface:
    """The paper's interface: the sticks modulate the kept weights, x~ = x* + dx; execute plays y~ = D x~.

    Buttons: ``execute`` runs y~; ``reset`` returns the weights to x*;
    ``next``/``previous`` cycle which kept bases the four axes drive.
    """

    name = "spiral"

    def __init__(self, scene: PlaybackScene, mapping: Mapping | None = None):
        self.scene = scene
        self.mapping = mapping or Mapping()
        self.modulator = WeightModulator(scene.bases, scene.weights, scene.rest, self.mapping)

    @classmethod
    def from_scene(cls, scene: PlaybackScene, *, mapping: Mapping | None = None, **_: object) -> SpiralInterface:
        return cls(scene, mapping)

    @property
    def n_weights(self) -> int:
        return len(self.scene.weights)

    def begin(self, log: RerunLog, home: np.ndarray) -> None:
        log_reference(log, self.scene, home)

    def step(self, tick: Tick) -> Command:
        if tick.pressed.get("reset"):
            self.modulator.reset()
        if tick.pressed.get("next") or tick.pressed.get("previous"):
            self.modulator.cycle(1 if tick.pressed.get("next") else -1)
        weights = self.modulator.weights_for(tick.pad.axes, tick.dt)
        preview = self.modulator.trajectory(weights)
        if tick.pressed.get("execute"):
            return Execute(path=preview, time_s=self.scene.time_s, weights=weights)
        return Preview(path=preview, weights=weights)

    def settings(self) -> dict:
        return {"mapping": self.mapping.to_dict()}


def direct_velocity(axes: np.ndarray, gain_m_s: float) -> np.ndarray:
    """Hand velocity (robot frame, m/s) for the four stick axes; NaN axes give none.

    The left stick moves the hand in the frontal plane (stick right: the
    robot's right, -y; stick up: up, +z), the right stick's y moves it
    forward (+x).
    """
    axes = np.nan_to_num(np.clip(np.asarray(axes, dtype=float), -1, 1), nan=0.0)
    return gain_m_s * np.array([axes[3], -axes[0], axes[1]])


class DirectInterface:
    """The baseline the paper compares against (its Fig. 7(B)): the sticks drive the hand's velocity.

    ``speed_m_s`` at full deflection, the target kept within ``workspace_m``
    of home along each axis and, where the arm cannot reach it, where the
    hand can go.
    """

    name = "direct"
    n_weights = 0

    def __init__(self, speed_m_s: float = DEFAULT_SPEED_M_S, scene: PlaybackScene | None = None,
                 workspace_m: float = WORKSPACE_M):
        self.speed_m_s, self.scene, self.workspace_m = speed_m_s, scene, workspace_m
        self.target = np.zeros(3)

    @classmethod
    def from_scene(cls, scene: PlaybackScene, *, speed_m_s: float = DEFAULT_SPEED_M_S,
                   **_: object) -> DirectInterface:
        return cls(speed_m_s, scene)

    def begin(self, log: RerunLog, home: np.ndarray) -> None:
        if self.scene is not None:
            log_reference(log, self.scene, home, bases=False)

    def step(self, tick: Tick) -> Command:
        if tick.robot.reachable is not None:
            self.target = tick.robot.reachable
        moved = self.target + direct_velocity(tick.pad.axes, self.speed_m_s) * tick.dt
        self.target = np.clip(moved, -self.workspace_m, self.workspace_m)
        return Track(target=self.target.copy())

    def settings(self) -> dict:
        return {"gain_m_s": self.speed_m_s, "workspace_m": self.workspace_m}


# A new interface registers itself here; `pipeline play --interface` and the study read this table.
INTERFACES: dict[str, type] = {}


def register_interface(cls: type) -> type:
    """Class decorator: make an interface selectable by its ``name``; it needs ``from_scene(scene, **options)``."""
    INTERFACES[cls.name] = cls  # type: ignore[attr-defined]
    return cls


def make_interface(name: str, scene: PlaybackScene, **options):
    """The registered interface ``name`` for a scene; options it does not take are ignored."""
    from playback._errors import PlaybackError

    if name not in INTERFACES:
        raise PlaybackError(f"no interface {name!r}", field="--interface",
                            hint=f"choose one of {', '.join(sorted(INTERFACES))}")
    return INTERFACES[name].from_scene(scene, **options)  # type: ignore[attr-defined]


register_interface(SpiralInterface)
register_interface(DirectInterface)
