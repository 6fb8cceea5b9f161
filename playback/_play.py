"""Playing an interface: the two ready-made sessions, each one ControlLoop run."""

from __future__ import annotations

from pathlib import Path

from playback._commands import InputDevice
from playback._loop import ControlLoop
from playback._modulate import Mapping
from playback._robot import Robot
from playback._scene import PlaybackScene
from playback._session import SessionReport, SessionSinks
from playback.interfaces.direct import DEFAULT_SPEED_M_S, DirectInterface
from playback.interfaces.spiral import SpiralInterface


def play(
    robot: Robot,
    scene: PlaybackScene,
    pad: InputDevice,
    *,
    rrd: str | Path | None,
    mcap: str | Path,
    mapping: Mapping | None = None,
    serve: bool = False,
    connect: str | None = None,
    csv: str | Path | None = None,
    duration_s: float | None = None,
    settings: dict | None = None,
) -> SessionReport:
    """The paper's interface: the pad modulates the kept weights, execute runs y~ on the humanoid.

    A live pad runs until its quit button, ``duration_s``, or Ctrl-C;
    whichever ends it, every file is completed and closed.

    Parameters
    ----------
    robot : Robot
    scene : PlaybackScene
    pad : InputDevice
    rrd, mcap : str or Path
    mapping : Mapping, optional
    serve, connect, csv, duration_s, settings
        As ``pipeline.play_selection``.

    Returns
    -------
    SessionReport
    """
    sinks = SessionSinks(mcap=mcap, rrd=rrd, serve=serve, connect=connect, csv=csv)
    return ControlLoop(
        robot, SpiralInterface(scene, mapping), pad, sinks, duration_s=duration_s, settings=settings
    ).run()


def play_direct(
    robot: Robot,
    pad: InputDevice,
    *,
    rrd: str | Path | None,
    mcap: str | Path,
    gain_m_s: float = DEFAULT_SPEED_M_S,
    duration_s: float | None = None,
    serve: bool = False,
    connect: str | None = None,
    csv: str | Path | None = None,
    settings: dict | None = None,
    scene: PlaybackScene | None = None,
) -> SessionReport:
    """The baseline: the sticks drive the hand's velocity directly (``scene`` is shown for
    reference).

    Parameters
    ----------
    robot : Robot
    pad : InputDevice
    rrd, mcap : str or Path
    gain_m_s : float
        Hand speed at full deflection, m/s.
    duration_s : float, optional
    serve, connect, csv, settings
        As ``play``.
    scene : PlaybackScene, optional

    Returns
    -------
    SessionReport
    """
    sinks = SessionSinks(mcap=mcap, rrd=rrd, serve=serve, connect=connect, csv=csv)
    return ControlLoop(
        robot,
        DirectInterface(gain_m_s, scene),
        pad,
        sinks,
        duration_s=duration_s,
        settings=settings,
    ).run()
