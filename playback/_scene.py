"""The scene a session plays: the kept bases, their weights and the demonstration, in the robot
frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from playback._record import COLORS, RerunLog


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


def log_reference(
    log: RerunLog, scene: PlaybackScene, home: np.ndarray, *, bases: bool = True
) -> None:
    """The demonstration, its reconstruction and (optionally) the kept bases at their weights, once.

    Parameters
    ----------
    log : RerunLog
    scene : PlaybackScene
    home : ndarray of shape (3,)
    bases : bool
    """
    log.static_path("demonstration", home + scene.demonstration, COLORS["demonstration"])
    log.static_path("reconstruction", home + scene.reconstruction, COLORS["reconstruction"])
    if bases:
        for i, (basis, w) in enumerate(zip(scene.bases, scene.weights, strict=True)):
            log.static_path(f"selection/basis_{i}", home + w * basis, (150, 150, 150), 0.0008)
