"""Target-following trials (the paper's Fig. 6 and 7) around any registered interface of the control
loop.

A trial shows a target hand path. An interface's ``trial_kind`` says how it
is scored. An ``execute`` interface (the spiral): the participant sets the
sticks while the preview follows, then presses execute; the robot performs
the movement (about a second) and the trial is scored. A ``track``
interface (the direct baseline): execute opens a window in which the
participant drives the hand along the target, a cursor showing where the
hand should be now; the window opens with a lead-in of a reaction time,
the cursor waiting at the start, then the cursor runs along the target in
its duration times ``time_scale`` and the hand is scored over that run
(``playback._oracle`` chooses both so that a perfect controller can follow
every target). The hand is brought back home between trials; a hand that
does not get home within ``HOME_TIMEOUT_S`` fails that trial, with its
reason, and the study goes on.

What the participant sees is a ``StudyDisplay``: the target, the preview,
the last executed path and its error, the hand and the cursor. A model
operator reads that and nothing else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypedDict

import numpy as np

from playback._commands import Command, Execute, Preview, Tick, Track
from playback._errors import PlaybackError
from playback._oracle import REACTION_ALLOWANCE_S, direct_window
from playback._record import RerunLog
from playback._scene import PlaybackScene
from playback.interfaces import interface_class, make_interface

HOME_TOLERANCE_M = 0.003  # the direct interface's hand counts as home within this distance
HOME_TIMEOUT_S = 5.0  # a hand not home this long after a direct trial fails the next trial
TARGET_COLOR = (250, 200, 30)


def resample(path: np.ndarray, n: int) -> np.ndarray:
    """A path (m, 3) at n samples evenly spread over its samples (its own time, start to end)."""
    path = np.asarray(path, dtype=float)
    old = np.linspace(0.0, 1.0, len(path))
    new = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(new, old, path[:, k]) for k in range(3)], axis=1)


def rms_size(path: np.ndarray) -> float:
    """The path's rms distance from its centroid, metres."""
    return float(np.sqrt(np.mean(np.sum((path - path.mean(axis=0)) ** 2, axis=1))))


class TrialErrors(TypedDict):
    """How far a trial's executed path was from its target (see ``trial_errors``).

    Attributes
    ----------
    error_rms_m : float
        Time-normalised rms distance, metres.
    error_rms_relative : float
        That over the target's rms size.
    error_shape_m : float
        Shape only: the symmetric mean closest-point distance, metres.
    """

    error_rms_m: float
    error_rms_relative: float
    error_shape_m: float


def trial_errors(executed: np.ndarray, target: np.ndarray) -> TrialErrors:
    """How far an executed path is from the target.

    * ``error_rms_m``: time-normalised, both paths resampled to the target's
      samples over their own durations, rms distance between matching samples;
      ``error_rms_relative`` is that over the target's rms size;
    * ``error_shape_m``: shape only, the symmetric mean closest-point distance
      (timing ignored).

    Parameters
    ----------
    executed, target : ndarray of shape (n, 3)
        Metres from home.

    Returns
    -------
    TrialErrors
        Metres, and the relative error as a fraction.
    """
    target = np.asarray(target, dtype=float)
    executed = resample(executed, len(target))
    rms = float(np.sqrt(np.mean(np.sum((executed - target) ** 2, axis=1))))
    dense_e, dense_t = resample(executed, 400), resample(target, 400)
    d = np.linalg.norm(dense_e[:, None, :] - dense_t[None, :, :], axis=2)
    shape = 0.5 * float(d.min(axis=1).mean() + d.min(axis=0).mean())
    return {
        "error_rms_m": rms,
        "error_rms_relative": rms / max(rms_size(target), 1e-12),
        "error_shape_m": shape,
    }


@dataclass
class StudyDisplay:
    """What the screen shows during a study: the only thing a participant, or the model operator,
    sees.

    Paths are relative to the hand's home, robot frame, metres.

    Attributes
    ----------
    target : ndarray of shape (n, 3)
    target_time_s : ndarray of shape (n,)
    interface : str
    n_trials, trial : int
    phase : str
    preview, executed, cursor : ndarray, optional
    """

    target: np.ndarray
    target_time_s: np.ndarray
    interface: str
    n_trials: int
    trial: int = 1
    phase: str = "set"  # spiral: "set" then "moving"; direct: "ready" then "window"
    preview: np.ndarray | None = None
    executed: np.ndarray | None = None  # the last trial's measured hand path
    last_error: float | None = None  # relative rms error of the last trial
    best_error: float | None = None
    hand: np.ndarray = field(default_factory=lambda: np.zeros(3))
    time_s: float = 0.0
    cursor: np.ndarray | None = None  # direct: where the hand should be now
    window_start_s: float = 0.0  # direct: when the cursor starts to run (the lead-in ends)
    window_s: float = 0.0  # direct: how long the window stays open, lead-in and run
    cursor_s: float = 0.0  # direct: how long the cursor takes along the target (the scored run)
    results: int = 0  # trials scored so far (a new executed path appears when this grows)

    @property
    def done(self) -> bool:
        return self.trial > self.n_trials

    def status(self) -> str:
        last = f"{self.last_error:.1%}" if self.last_error is not None else "-"
        best = f"{self.best_error:.1%}" if self.best_error is not None else "-"
        trial = min(self.trial, self.n_trials)
        return f"trial {trial} of {self.n_trials}: last error {last}, best {best}"


@dataclass(frozen=True)
class TrialResult:
    """One scored trial; a ``failed`` one has NaN errors and says why in ``reason``.

    Attributes
    ----------
    trial : int
    start_s, end_s : float
    errors : TrialErrors
    executed : ndarray of shape (n, 3)
    weights : list of float, optional
    sticks : list of float
    status : {"ok", "failed"}
    reason : str
    """

    trial: int
    start_s: float
    end_s: float
    errors: TrialErrors
    executed: np.ndarray
    weights: list[float] | None
    sticks: list[float]
    status: str = "ok"
    reason: str = ""

    @classmethod
    def failed(cls, trial: int, time_s: float, reason: str) -> TrialResult:
        nan = float("nan")
        errors: TrialErrors = {"error_rms_m": nan, "error_rms_relative": nan, "error_shape_m": nan}
        return cls(trial, time_s, time_s, errors, np.zeros((0, 3)), None, [], "failed", reason)


def _log_target(log: RerunLog, display: StudyDisplay, home: np.ndarray) -> None:
    log.static_path("study/target", home + display.target, TARGET_COLOR, 0.002)


class _Trials:
    """What both trial interfaces share: the display, scoring, and the end of the study."""

    finished = False

    def __init__(self, display: StudyDisplay, on_trial: Callable[[TrialResult], None]):
        self.display, self.on_trial = display, on_trial
        self.finished = display.done

    def _score(self, trial_start: float, end: float, executed: np.ndarray, weights, sticks) -> None:
        d = self.display
        errors = trial_errors(executed, d.target)
        result = TrialResult(
            trial=d.trial,
            start_s=trial_start,
            end_s=end,
            errors=errors,
            executed=executed,
            weights=weights,
            sticks=sticks,
        )
        d.executed, d.last_error = executed, errors["error_rms_relative"]
        d.best_error = (
            errors["error_rms_relative"]
            if d.best_error is None
            else min(d.best_error, d.last_error)
        )
        self._next(result)

    def _fail(self, time_s: float, reason: str) -> None:
        self._next(TrialResult.failed(self.display.trial, time_s, reason))

    def _next(self, result: TrialResult) -> None:
        d = self.display
        d.results += 1
        self.on_trial(result)
        d.trial += 1
        self.finished = d.done


class ExecuteTrials(_Trials):
    """Trials of an interface that executes movements (``trial_kind = "execute"``, as the spiral's).

    Set the sticks against the preview, execute, be scored on the executed
    movement; the sticks carry over to the next trial.

    Parameters
    ----------
    inner : Interface
        The registered interface, made for the study's scene.
    display : StudyDisplay
    on_trial : callable(TrialResult)
    """

    def __init__(self, inner, display: StudyDisplay, on_trial: Callable[[TrialResult], None]):
        super().__init__(display, on_trial)
        self.inner = inner
        self.name = f"study-{inner.name}"
        self._pending: tuple[float, list[float], list[float]] | None = None

    @property
    def n_weights(self) -> int:
        return self.inner.n_weights

    def begin(self, log: RerunLog, home: np.ndarray) -> None:
        self.inner.begin(log, home)
        _log_target(log, self.display, home)

    def step(self, tick: Tick) -> Command:
        d = self.display
        d.time_s, d.hand = tick.time_s, tick.robot.hand
        if tick.finished is not None and self._pending is not None:
            start, weights, sticks = self._pending
            self._pending = None
            self._score(start, tick.finished.end_s, tick.finished.path, weights, sticks)
            d.phase = "set"
        command = self.inner.step(tick)
        d.preview = command.path
        if isinstance(command, Execute):
            if d.phase != "set" or tick.robot.busy or self.finished:
                return Preview(command.path, command.weights)
            d.phase = "moving"
            weights = np.asarray(command.weights, dtype=float).tolist()
            self._pending = (
                tick.time_s,
                weights,
                np.nan_to_num(np.asarray(tick.pad.axes, float)).tolist(),
            )
        return command

    def settings(self) -> dict[str, Any]:
        return {"study": self.inner.name, "trials": self.display.n_trials, **self.inner.settings()}


class TrackTrials(_Trials):
    """Trials of an interface that drives the hand (``trial_kind = "track"``, as the direct
    baseline).

    The hand returns home; execute opens the window: a lead-in of
    ``reaction_s`` with the cursor at the target's start, then the cursor's
    run along the target in its duration times ``time_scale``, over which
    the hand is scored. The interface keeps its hand target in ``target``
    (metres from home), which the trials reset between windows.

    Parameters
    ----------
    inner : Interface
        The registered interface, made for the study's scene.
    display : StudyDisplay
    on_trial : callable(TrialResult)
    time_scale : float
    reaction_s, home_timeout_s : float
        Seconds.
    """

    def __init__(
        self,
        inner,
        display: StudyDisplay,
        on_trial: Callable[[TrialResult], None],
        time_scale: float = 1.0,
        reaction_s: float = REACTION_ALLOWANCE_S,
        home_timeout_s: float = HOME_TIMEOUT_S,
    ):
        super().__init__(display, on_trial)
        self.inner, self.name = inner, f"study-{inner.name}"
        self.time_scale, self.reaction_s, self.home_timeout_s = (
            time_scale,
            reaction_s,
            home_timeout_s,
        )
        self.n_weights = inner.n_weights
        self._path: list[np.ndarray] = []
        self._axes: list[list[float]] = []
        self._log: RerunLog | None = None
        self._home = np.zeros(3)
        self._ready_since: float | None = None
        self._ticks = 0
        display.phase = "ready"
        duration = float(display.target_time_s[-1] - display.target_time_s[0])
        display.cursor_s, display.window_s = direct_window(duration, time_scale, reaction_s)

    def begin(self, log: RerunLog, home: np.ndarray) -> None:
        self.inner.begin(log, home)
        _log_target(log, self.display, home)
        self._log, self._home = log, home

    def step(self, tick: Tick) -> Command:
        d = self.display
        d.time_s, d.hand = tick.time_s, tick.robot.hand
        if d.phase == "ready":
            waiting = self._ready(tick)
            if waiting is not None:
                return waiting
        elapsed = tick.time_s - d.window_start_s  # negative during the lead-in
        d.cursor = _at(d.target, np.clip(elapsed / max(d.cursor_s, 1e-9), 0.0, 1.0))
        if self._log is not None and self._ticks % 5 == 0:  # the cursor at 20 Hz
            self._log.point_at(
                "study/cursor", tick.time_s, self._home + d.cursor, TARGET_COLOR, 0.004
            )
        self._ticks += 1
        command = self.inner.step(tick)
        if elapsed < -1e-9:
            return command
        self._path.append(tick.robot.hand.copy())
        self._axes.append(np.nan_to_num(np.asarray(tick.pad.axes, float)).tolist())
        if elapsed >= d.cursor_s:
            d.phase, self._ready_since = "ready", None
            self._score(d.window_start_s, tick.time_s, np.array(self._path), None, self._axes[-1])
            return Track(target=np.zeros(3))
        return command

    def _ready(self, tick: Tick) -> Command | None:
        """Between trials: bring the hand home; execute there opens the window (None: it opened this
        tick); a hand away from home for too long fails the trial."""
        d = self.display
        self._ready_since = tick.time_s if self._ready_since is None else self._ready_since
        away = float(np.linalg.norm(tick.robot.hand))
        if tick.pressed.get("execute") and away < HOME_TOLERANCE_M and not self.finished:
            d.phase, d.window_start_s = "window", tick.time_s + self.reaction_s
            self.inner.target = tick.robot.hand.copy()
            self._path, self._axes, self._ticks = [], [], 0
            return None
        if (
            away >= HOME_TOLERANCE_M
            and tick.time_s - self._ready_since > self.home_timeout_s
            and not self.finished
        ):
            self._ready_since = None
            self._fail(
                tick.time_s,
                f"the hand did not return home within {self.home_timeout_s:g} s "
                f"({away * 1e3:.1f} mm away)",
            )
        self.inner.target = np.zeros(3)
        return Track(target=np.zeros(3))  # back home, waiting for execute

    def settings(self) -> dict[str, Any]:
        return {
            "study": self.inner.name,
            "trials": self.display.n_trials,
            "time_scale": self.time_scale,
            "lead_in_s": self.reaction_s,
            "cursor_s": self.display.cursor_s,
            "window_s": self.display.window_s,
            **self.inner.settings(),
        }


TRIAL_KINDS = {"execute": ExecuteTrials, "track": TrackTrials}


def trial_kind(name: str) -> str:
    """How a study scores the registered interface ``name``: "execute" or "track" (its
    ``trial_kind``).

    Parameters
    ----------
    name : str

    Returns
    -------
    str
    """
    kind = getattr(interface_class(name), "trial_kind", "execute")
    if kind not in TRIAL_KINDS:
        raise PlaybackError(
            f"interface {name!r} has trial_kind {kind!r}",
            field="trial_kind",
            hint=f"a study scores {' or '.join(TRIAL_KINDS)} trials",
        )
    return kind


def study_interface(
    name: str,
    scene: PlaybackScene,
    display: StudyDisplay,
    on_trial: Callable[[TrialResult], None],
    *,
    time_scale: float = 1.0,
    **options: object,
) -> ExecuteTrials | TrackTrials:
    """A study's trials on the registered interface ``name``, scored as its ``trial_kind`` says.

    Parameters
    ----------
    name : str
    scene : PlaybackScene
    display : StudyDisplay
    on_trial : callable(TrialResult)
    time_scale : float
        A tracking interface's cursor: the target's duration times this.
    **options
        The interface's own (``mapping``, ``speed_m_s``, ...); those it does not take are ignored.

    Returns
    -------
    ExecuteTrials or TrackTrials
    """
    kind = trial_kind(name)
    inner = make_interface(name, scene, **options)
    if kind == "track":
        return TrackTrials(inner, display, on_trial, time_scale)
    return ExecuteTrials(inner, display, on_trial)


def _at(path: np.ndarray, u: float) -> np.ndarray:
    """The point a fraction u (0..1) of the way along a path's samples."""
    grid = np.linspace(0.0, 1.0, len(path))
    return np.array([np.interp(u, grid, path[:, k]) for k in range(3)])
