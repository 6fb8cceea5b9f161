"""The baseline the paper compares against (its Fig. 7(B)): the sticks drive the hand's velocity."""

from __future__ import annotations

from typing import Any

import numpy as np

from playback._commands import Command, Tick, Track
from playback._oracle import Oracle, OracleProblem, direct_oracle
from playback._record import RerunLog
from playback._scene import PlaybackScene, log_reference
from playback.interfaces import register_interface

DEFAULT_SPEED_M_S = 0.1
WORKSPACE_M = 0.08  # the target stays within this distance of home, along each axis


def direct_velocity(axes: np.ndarray, gain_m_s: float) -> np.ndarray:
    """Hand velocity (robot frame, m/s) for the four stick axes; NaN axes give none.

    The left stick moves the hand in the frontal plane (stick right: the
    robot's right, -y; stick up: up, +z), the right stick's y moves it
    forward (+x).

    Parameters
    ----------
    axes : ndarray of shape (4,)
        In [-1, 1].
    gain_m_s : float
        Speed at full deflection.

    Returns
    -------
    ndarray of shape (3,)
    """
    axes = np.nan_to_num(np.clip(np.asarray(axes, dtype=float), -1, 1), nan=0.0)
    return gain_m_s * np.array([axes[3], -axes[0], axes[1]])


@register_interface
class DirectInterface:
    """The baseline the paper compares against (its Fig. 7(B)): the sticks drive the hand's
    velocity.

    ``speed_m_s`` at full deflection, the target kept within ``workspace_m``
    of home along each axis and, where the arm cannot reach it, where the
    hand can go.

    Parameters
    ----------
    speed_m_s : float
    scene : PlaybackScene, optional
        Shown for reference.
    workspace_m : float
        The target's reach from home along each axis, metres.
    """

    name = "direct"
    # a study's trial is a window in which the hand follows a cursor along the target
    trial_kind = "track"
    finished = False
    n_weights = 0

    def __init__(
        self,
        speed_m_s: float = DEFAULT_SPEED_M_S,
        scene: PlaybackScene | None = None,
        workspace_m: float = WORKSPACE_M,
    ):
        self.speed_m_s, self.scene, self.workspace_m = speed_m_s, scene, workspace_m
        self.target = np.zeros(3)

    @classmethod
    def from_scene(
        cls, scene: PlaybackScene, *, speed_m_s: float = DEFAULT_SPEED_M_S, **_: object
    ) -> DirectInterface:
        return cls(speed_m_s, scene)

    @classmethod
    def oracle(cls, problem: OracleProblem) -> Oracle:
        return direct_oracle(
            problem.target, problem.run_s, problem.speed_m_s, WORKSPACE_M, problem.dt
        )

    def begin(self, log: RerunLog, home: np.ndarray) -> None:
        if self.scene is not None:
            log_reference(log, self.scene, home, bases=False)

    def step(self, tick: Tick) -> Command:
        if tick.robot.reachable is not None:
            self.target = tick.robot.reachable
        moved = self.target + direct_velocity(tick.pad.axes, self.speed_m_s) * tick.dt
        self.target = np.clip(moved, -self.workspace_m, self.workspace_m)
        return Track(target=self.target.copy())

    def settings(self) -> dict[str, Any]:
        return {"gain_m_s": self.speed_m_s, "workspace_m": self.workspace_m}
