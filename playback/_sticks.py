"""Input devices: a scripted gamepad replayed from a CSV file.

Every device has the same small interface (connect, read, disconnect, and
use as a context manager), so the control loop cannot tell a script from a
real pad.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import numpy as np

from dictionary.files import read_text
from playback._errors import PlaybackError

N_AXES = 4


class Device:
    """What every input device shares: entering connects, leaving disconnects, also when the session
    fails.

    A device overrides ``connect`` (open, read a file; returns itself) and
    ``disconnect`` (close, save) as it needs, and ``read(t)``.

    Attributes
    ----------
    live : bool
        Set by each device: whether the loop runs on the wall clock (a person at a pad) or as fast
        as it can.
    duration_s : float or None
        Set by each device (or a property): how long a script lasts; None for a live device.
    """

    def connect(self) -> Self:
        return self

    def disconnect(self) -> None:
        pass

    def __enter__(self) -> Self:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


@dataclass(frozen=True)
class PadState:
    """One reading: four stick axes in [-1, 1] and named buttons (pressed or not).

    Attributes
    ----------
    time_s : float
    axes : ndarray of shape (4,)
    buttons : dict of str to bool
    connected : bool
    """

    time_s: float
    axes: np.ndarray  # (4,), NaN when the pad gave no reading
    buttons: dict[str, bool] = field(default_factory=dict)
    connected: bool = True


class ScriptedSticks(Device):
    """A gamepad script: columns ``time_s``, ``axis0`` .. ``axis3``, optional ``button_<name>``
    (0/1).

    ``read(t)`` returns the last row at or before time ``start_s + t``, as a
    pad sampled then would: a session resumed part way through a script
    continues where the last one stopped. A recorded session may hold
    ``nan`` axes and a ``connected`` column of 0/1 where the pad was unplugged.

    Parameters
    ----------
    path : str or Path
    start_s : float
    """

    live = False

    def __init__(self, path: str | Path, start_s: float = 0.0):
        self.path = Path(path)
        self.start_s = float(start_s)
        self.time_s = np.empty(0)
        self.axes = np.empty((0, N_AXES))
        self.buttons: dict[str, np.ndarray] = {}
        self.connected = np.empty(0, dtype=bool)

    def connect(self) -> ScriptedSticks:
        self.time_s, self.axes, self.buttons = read_stick_file(self.path)
        self.connected = self.buttons.pop("__connected__", np.ones(len(self.time_s), dtype=bool))
        return self

    @property
    def duration_s(self) -> float:
        """What is left of the script after ``start_s`` (0 if nothing)."""
        return max(float(self.time_s[-1]) - self.start_s, 0.0)

    def read(self, t: float) -> PadState:
        i = max(int(np.searchsorted(self.time_s, self.start_s + t, side="right")) - 1, 0)
        return PadState(
            time_s=t,
            axes=self.axes[i].copy(),
            buttons={name: bool(values[i]) for name, values in self.buttons.items()},
            connected=bool(self.connected[i]),
        )


MAX_SCRIPT_S = 4 * 3600.0  # the longest stick script: a long user-study session


def read_stick_file(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Parse a stick script; raises PlaybackError naming the line and the problem.

    Parameters
    ----------
    path : Path

    Returns
    -------
    (ndarray, ndarray, dict)
        Times (n,) in seconds, axes (n, 4) in [-1, 1] (NaN: no reading), and each button's (n,)
        column.
    """
    # not a pipe, not /dev/zero
    text = read_text(path, "stick file", PlaybackError, encoding="utf-8-sig")
    try:
        rows = list(csv.reader(text.splitlines()))
    except csv.Error as exc:  # a cell of 128 kB or more, a NUL byte
        raise PlaybackError(f"{path}: not a stick CSV ({exc})") from None
    if not rows:
        raise PlaybackError(
            f"{path}: the stick file is empty; it needs time_s,axis0,axis1,axis2,axis3"
        )
    header = [h.strip() for h in rows[0]]
    needed = ["time_s"] + [f"axis{i}" for i in range(N_AXES)]
    missing = [n for n in needed if n not in header]
    if missing:
        raise PlaybackError(
            f"{path}:1: missing column(s) {', '.join(missing)}; the header needs {','.join(needed)}"
        )
    buttons = [h for h in header if h.startswith("button_")] + (
        ["connected"] if "connected" in header else []
    )
    columns = [header.index(n) for n in needed + buttons]
    values = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise PlaybackError(f"{path}:{number}: {len(row)} cells, the header has {len(header)}")
        try:
            values.append([float(row[c]) for c in columns])
        except ValueError:
            raise PlaybackError(f"{path}:{number}: a cell is not a number") from None
    if not values:
        raise PlaybackError(f"{path}: no rows after the header")
    data = np.array(values)
    if not np.all(np.isfinite(data[:, 0])) or np.any(np.diff(data[:, 0]) <= 0):
        raise PlaybackError(f"{path}: time_s must increase from row to row")
    # the loop would run for days: a unit mistake, not a session
    if data[-1, 0] - data[0, 0] > MAX_SCRIPT_S:
        raise PlaybackError(
            f"{path}: time_s spans {data[-1, 0] - data[0, 0]:.3g} s, more than a script's "
            f"{MAX_SCRIPT_S / 3600:.0f} h; time_s is in seconds"
        )
    axes = data[:, 1 : 1 + N_AXES]
    bad = np.flatnonzero(~np.all((np.abs(axes) <= 1.0) | np.isnan(axes), axis=1))
    if bad.size:
        raise PlaybackError(
            f"{path}:{bad[0] + 2}: axis values must lie in [-1, 1] (or be nan: no reading)"
        )
    pressed = {
        ("__connected__" if name == "connected" else name.removeprefix("button_")): data[
            :, 1 + N_AXES + i
        ]
        > 0.5
        for i, name in enumerate(buttons)
    }
    return data[:, 0] - data[0, 0], axes, pressed
