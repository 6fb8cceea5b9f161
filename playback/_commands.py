"""What the control loop talks to: the device it reads, the interface it asks, the ticks and
commands that pass between them (``playback.ControlLoop`` runs them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from playback._sticks import PadState

if TYPE_CHECKING:
    from playback._record import RerunLog


@runtime_checkable
class InputDevice(Protocol):
    """A source of pad readings: a real gamepad, a stick script, a virtual pad, a recorder around
    any of them.

    ``live`` devices are paced to the wall clock; ``duration_s`` is where a
    script ends (None: until quit, ``--duration`` or Ctrl-C).

    Attributes
    ----------
    live : bool
    duration_s : float or None
    """

    live: bool

    @property
    def duration_s(self) -> float | None: ...

    def connect(self) -> InputDevice: ...

    def read(self, t: float) -> PadState: ...

    def disconnect(self) -> None: ...

    def __enter__(self) -> InputDevice: ...

    def __exit__(self, *exc: object) -> None: ...


@dataclass(frozen=True)
class RobotState:
    """The robot at a tick, as measured in simulation.

    Attributes
    ----------
    time_s : float
    q : ndarray of shape (n_joints,)
        Joint angles, radians.
    hand : ndarray of shape (3,)
        The hand point relative to its home position, robot frame, metres.
    busy : bool
        An executed movement is still under way.
    reachable : ndarray of shape (3,) or None
        Where the last tracked target could be reached (relative to home),
        when it could not be reached exactly; an interface clamps its target
        there so it does not run away beyond the arm's reach.
    """

    time_s: float
    q: np.ndarray
    hand: np.ndarray
    busy: bool = False
    reachable: np.ndarray | None = None


@dataclass(frozen=True)
class Movement:
    """An executed movement as measured: the hand path on the commanded path (after the ease-in).

    Attributes
    ----------
    start_s, end_s : float
    path : ndarray of shape (n, 3)
    """

    start_s: float
    end_s: float
    path: np.ndarray  # (n_steps, 3), relative to home, at the simulation's rate


@dataclass(frozen=True)
class Tick:
    """What an interface is told each tick: the time, the pad, its buttons' rising edges, the robot,
    and the executed movement that finished since the last tick, if one did.

    Attributes
    ----------
    time_s, dt : float
    pad : PadState
    pressed : dict of str to bool
    robot : RobotState
    finished : Movement, optional
    """

    time_s: float
    dt: float
    pad: PadState
    pressed: dict[str, bool]
    robot: RobotState
    finished: Movement | None = None


@dataclass(frozen=True)
class Preview:
    """Show a movement (and the weights behind it) without moving the robot.

    Attributes
    ----------
    path : ndarray of shape (n, 3), optional
    weights : ndarray, optional
    """

    path: np.ndarray | None = None  # (n_samples, 3), relative to home
    weights: np.ndarray | None = None


@dataclass(frozen=True)
class Execute:
    """Run a hand path on the robot: solved by IK, eased in, slowed to the velocity limits,
    executed.

    Attributes
    ----------
    path : ndarray of shape (n, 3)
        Metres from home.
    time_s : ndarray of shape (n,)
    weights : ndarray, optional
    """

    path: np.ndarray  # (n_samples, 3), relative to home
    time_s: np.ndarray  # (n_samples,)
    weights: np.ndarray | None = None


@dataclass(frozen=True)
class Track:
    """Move the hand towards a target this tick (velocity-limited), as direct control does.

    Attributes
    ----------
    target : ndarray of shape (3,)
        Metres from home.
    path : ndarray of shape (n, 3), optional
    weights : ndarray, optional
    """

    target: np.ndarray  # (3,), relative to home
    path: np.ndarray | None = None  # an optional reference to show, e.g. the target being followed
    weights: np.ndarray | None = None


Command = Preview | Execute | Track


class Interface(Protocol):
    """A way of turning pad readings into robot commands; the loop asks it once a tick.

    ``n_weights`` sizes the viewer's weight plot (0: none); ``begin`` logs
    static context (a demonstration, the kept bases) once; ``settings`` is
    recorded in the session MCAP; ``finished`` ends the session (a study
    after its last trial).

    Attributes
    ----------
    name : str
    finished : bool
    n_weights : int
    """

    name: str
    finished: bool

    @property
    def n_weights(self) -> int: ...

    def begin(self, log: RerunLog, home: np.ndarray) -> None: ...

    def step(self, tick: Tick) -> Command: ...

    def settings(self) -> dict[str, Any]: ...
