"""A real gamepad through SDL's game-controller API (pygame), SDL's virtual pad for tests, and a
session recorder.

SDL's game-controller layer maps any known pad (Xbox, PlayStation, Switch,
most generic ones) onto one layout, so the sticks and buttons mean the same
on every pad: left stick = axes 0 and 1, right stick = axes 2 and 3 (up and
right positive), A = execute, B = reset, the shoulder buttons cycle which
kept bases the sticks drive, Back/Start = quit.
"""

from __future__ import annotations

import csv
import ctypes
import glob
import io
import os
from pathlib import Path
from typing import TypedDict

import numpy as np

from playback._errors import PlaybackError
from playback._sticks import N_AXES, Device, PadState

BUTTON_NAMES = ("execute", "reset", "next", "previous", "quit")


def _sdl():
    """pygame with its controller module, started without a window or sound."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    try:
        import pygame
        import pygame._sdl2.controller as controller
    except ImportError:
        raise PlaybackError("a gamepad needs pygame: pip install 'spiralkit[gamepad]'") from None
    pygame.display.init()  # the event queue lives in the video subsystem (a dummy one here)
    pygame.joystick.init()
    controller.init()
    return pygame, controller


def _layout(pygame) -> tuple[tuple[int, float], ...]:
    return (
        (pygame.CONTROLLER_AXIS_LEFTX, 1.0),
        (pygame.CONTROLLER_AXIS_LEFTY, -1.0),
        (pygame.CONTROLLER_AXIS_RIGHTX, 1.0),
        (pygame.CONTROLLER_AXIS_RIGHTY, -1.0),
    )


def _buttons(pygame) -> dict[str, int]:
    return {
        "execute": pygame.CONTROLLER_BUTTON_A,
        "reset": pygame.CONTROLLER_BUTTON_B,
        "next": pygame.CONTROLLER_BUTTON_RIGHTSHOULDER,
        "previous": pygame.CONTROLLER_BUTTON_LEFTSHOULDER,
        "quit": pygame.CONTROLLER_BUTTON_BACK,
    }


class GamepadInfo(TypedDict):
    """A game controller SDL sees: its index, its name, and whether SDL maps it as a gamepad."""

    index: int
    name: str
    game_controller: bool


def list_gamepads() -> list[GamepadInfo]:
    """The game controllers SDL sees now.

    Returns
    -------
    list of GamepadInfo
        ``index``, ``name`` and ``game_controller`` (mapped by SDL's database) of each.
    """
    pygame, controller = _sdl()
    pygame.event.pump()
    return [
        {
            "index": i,
            "name": controller.name_forindex(i) or pygame.joystick.Joystick(i).get_name(),
            "game_controller": bool(controller.is_controller(i)),
        }
        for i in range(pygame.joystick.get_count())
    ]


class Gamepad(Device):
    """The first game controller SDL finds (or ``index``), read without blocking; plugging in and
    out is fine.

    A pad that is unplugged reads as not connected, with NaN axes, and the
    control loop holds the robot still until one is back.

    Parameters
    ----------
    index : int, optional
        Which controller SDL lists (default: the first).
    deadline_s : float, optional
        How long to wait for one to appear.
    """

    live = True
    duration_s = None

    def __init__(self, index: int | None = None, deadline_s: float | None = None):
        self.index = index
        self.deadline_s = deadline_s
        self._pad = None
        self.name = ""

    def connect(self) -> Gamepad:
        self._pygame, self._controller = _sdl()
        self._pygame.event.pump()
        if not self._open():
            raise PlaybackError(
                "no gamepad found: plug one in (see 'pipeline gamepad'), or give `input` a stick "
                "script CSV"
            )
        return self

    def _open(self) -> bool:
        count = self._pygame.joystick.get_count()
        candidates = [self.index] if self.index is not None else list(range(count))
        for i in candidates:
            if i is not None and 0 <= i < count and self._controller.is_controller(i):
                self._pad = self._controller.Controller(i)
                self.name = self._controller.name_forindex(i) or "gamepad"
                return True
        self._pad = None
        return False

    def disconnect(self) -> None:
        if self._pad is not None:
            self._pad.quit()
            self._pad = None

    def read(self, t: float) -> PadState:
        pygame = self._pygame
        for event in pygame.event.get(
            (pygame.CONTROLLERDEVICEADDED, pygame.CONTROLLERDEVICEREMOVED)
        ):
            if event.type == pygame.CONTROLLERDEVICEREMOVED or self._pad is None:
                self.disconnect()
                self._open()
        pygame.event.pump()
        if self._pad is None or not self._pad.attached():
            return PadState(
                time_s=t,
                axes=np.full(N_AXES, np.nan),
                buttons=dict.fromkeys(BUTTON_NAMES, False),
                connected=False,
            )
        axes = np.array(
            [sign * self._pad.get_axis(axis) / 32767.0 for axis, sign in _layout(pygame)]
        )
        buttons = {name: bool(self._pad.get_button(b)) for name, b in _buttons(pygame).items()}
        return PadState(time_s=t, axes=np.clip(axes, -1.0, 1.0), buttons=buttons)


class VirtualGamepad:
    """SDL's virtual game controller, driven from code: the real gamepad path, tested without
    hardware.

    Attributes
    ----------
    index : int
        Its SDL joystick index.
    """

    def __init__(self) -> None:
        pygame, _ = _sdl()
        found = glob.glob(
            os.path.join(os.path.dirname(pygame.__file__), "..", "pygame.libs", "libSDL2-2*.so*")
        )
        try:
            self._sdl = ctypes.CDLL(found[0] if found else "libSDL2-2.0.so.0")
        except OSError as exc:
            raise PlaybackError(
                f"SDL's library is not loadable for a virtual pad ({exc})"
            ) from None
        self._sdl.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int] * 4
        self._sdl.SDL_JoystickOpen.restype = ctypes.c_void_p
        self._sdl.SDL_JoystickSetVirtualAxis.argtypes = [
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_int16,
        ]
        self._sdl.SDL_JoystickSetVirtualButton.argtypes = [
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_uint8,
        ]
        self._sdl.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
        self._pygame = pygame
        # a game controller: 6 axes, 15 buttons
        self.index = self._sdl.SDL_JoystickAttachVirtual(1, 6, 15, 0)
        if self.index < 0:
            raise PlaybackError("SDL could not attach a virtual gamepad")
        self._handle = self._sdl.SDL_JoystickOpen(self.index)
        pygame.event.pump()

    def set_axes(self, values) -> None:
        """Sticks as the pad reports them, axes 0-3 in [-1, 1] (up and right positive)."""
        for (axis, sign), v in zip(_layout(self._pygame), values, strict=True):
            self._sdl.SDL_JoystickSetVirtualAxis(
                self._handle, axis, int(np.clip(sign * v, -1, 1) * 32767)
            )
        self._pygame.event.pump()

    def set_button(self, name: str, pressed: bool) -> None:
        self._sdl.SDL_JoystickSetVirtualButton(
            self._handle, _buttons(self._pygame)[name], int(pressed)
        )
        self._pygame.event.pump()

    def detach(self) -> None:
        """Unplug it (the controller reading it sees a disconnect)."""
        if self._handle:
            self._sdl.SDL_JoystickClose(self._handle)
            self._handle = None
            self._sdl.SDL_JoystickDetachVirtual(self.index)
            self._pygame.event.pump()


class RecordingPad(Device):
    """Wraps a pad and writes what it read in the stick-script format, so a live session replays
    exactly.

    Parameters
    ----------
    pad : InputDevice
    path : str or Path
    """

    def __init__(self, pad, path: str | Path):
        self.pad, self.path = pad, Path(path)
        self.rows: list[PadState] = []

    @property
    def live(self) -> bool:
        return self.pad.live

    @property
    def duration_s(
        self,
    ) -> float | None:  # asked once connected: a script knows its length only when read
        return self.pad.duration_s

    def connect(self) -> RecordingPad:
        self.pad.connect()
        return self

    def read(self, t: float) -> PadState:
        state = self.pad.read(t)
        if self.rows and t <= self.rows[-1].time_s:
            self.rows[-1] = state  # read twice at one tick: the script keeps the last
        else:
            self.rows.append(state)
        return state

    def disconnect(self) -> None:
        self.pad.disconnect()
        self.save()

    def save(self) -> Path:
        from dictionary import write_atomic

        names = sorted({name for s in self.rows for name in s.buttons})
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(
            [
                "time_s",
                *(f"axis{i}" for i in range(N_AXES)),
                *(f"button_{n}" for n in names),
                "connected",
            ]
        )
        for s in self.rows:
            axes = ["nan" if not np.isfinite(a) else repr(float(a)) for a in s.axes]
            writer.writerow(
                [
                    repr(float(s.time_s)),
                    *axes,
                    *(int(s.buttons.get(n, False)) for n in names),
                    int(s.connected),
                ]
            )
        write_atomic(self.path, lambda handle: handle.write(text.getvalue().encode()))
        return self.path


class DrivenGamepad(Device):
    """A live session with no one at the pad: each read sets SDL's virtual pad from ``script(t)``
    and then reads it through the real Gamepad code. For tests, benchmarks and demonstrations of the
    live path.

    script : t -> (four axes, execute pressed)

    Parameters
    ----------
    virtual : VirtualGamepad
    script : callable(float)
        The pad's state at a time: axes and buttons.
    """

    live, duration_s = True, None

    def __init__(self, virtual: VirtualGamepad, script):
        self.virtual, self.script, self.pad = virtual, script, Gamepad(index=virtual.index)

    def connect(self) -> DrivenGamepad:
        self.pad.connect()
        return self

    def disconnect(self) -> None:
        self.pad.disconnect()

    def read(self, t: float) -> PadState:
        axes, execute = self.script(t)
        self.virtual.set_axes(axes)
        self.virtual.set_button("execute", execute)
        return self.pad.read(t)
