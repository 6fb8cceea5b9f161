"""The paper's interface: the sticks modulate the kept weights, execute plays the modulated
movement."""

from __future__ import annotations

from typing import Any

import numpy as np

from playback._commands import Command, Execute, Preview, Tick
from playback._modulate import Mapping, WeightModulator
from playback._oracle import Oracle, OracleProblem, spiral_oracle
from playback._record import RerunLog
from playback._scene import PlaybackScene, log_reference
from playback.interfaces import register_interface


@register_interface
class SpiralInterface:
    """The paper's interface: the sticks modulate the kept weights, x~ = x* + dx; execute plays y~ =
    D x~.

    Buttons: ``execute`` runs y~; ``reset`` returns the weights to x*;
    ``next``/``previous`` cycle which kept bases the four axes drive.

    Parameters
    ----------
    scene : PlaybackScene
    mapping : Mapping, optional
    """

    name = "spiral"
    trial_kind = "execute"  # a study's trial is one executed movement
    finished = False

    def __init__(self, scene: PlaybackScene, mapping: Mapping | None = None):
        self.scene = scene
        self.mapping = mapping or Mapping()
        self.modulator = WeightModulator(scene.bases, scene.weights, scene.rest, self.mapping)

    @classmethod
    def from_scene(
        cls, scene: PlaybackScene, *, mapping: Mapping | None = None, **_: object
    ) -> SpiralInterface:
        return cls(scene, mapping)

    @classmethod
    def oracle(cls, problem: OracleProblem) -> Oracle:
        return spiral_oracle(problem.scene, problem.mapping, problem.target)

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

    def settings(self) -> dict[str, Any]:
        return {"mapping": self.mapping.to_dict()}
