"""A model operator: a seeded, documented model of a person at the gamepad, for studies without
people.

It is an input device: it reads what the screen shows (``StudyDisplay``:
the target, the preview, the last executed path, the hand, the cursor) and
moves the sticks. It never sees the database or the weights. Every
parameter is named in ``OperatorParams`` with its source; they are set
from the literature, not fitted to any result.

Spiral interface, two variants:

* ``PreviewOperator`` (``model:SEED``, the default) does what a person does
  with the paper's interface: before each press it adjusts one stick at a
  time while watching the live preview against the target, keeps a change
  that looks better and undoes one that does not (a compass search, with
  the step halved once no direction helps), paying a fixation and a
  reaction for every adjustment, with a limited number of looks per trial;
* ``SpiralOperator`` (``model-blind:SEED``) never looks at the preview: between
  trials it changes the stick settings by a (1+1) evolution strategy whose
  step adapts by the 1/5 success rule, judging each trial by the executed
  path alone.

Both judge a mismatch between two paths with a Weber fraction and an
acuity floor, and the sticks they set carry signal-dependent motor noise.

Direct interface: a pursuit-tracking controller with a visual-motor delay,
the crossover model's gain for a velocity-controlled element, preview of
the target (it anticipates the target's velocity) and signal-dependent
motor noise, driving the same velocity interface as a person.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from playback._sticks import N_AXES, Device, PadState
from playback._study import StudyDisplay, resample

OPERATOR_SOURCES = {
    "weber_fraction": "visual length and extent discrimination, Weber fraction about 0.03 "
    "(Teghtsoonian 1971, Psychol. Rev. 78:71-80)",
    "acuity_rad": "normal visual acuity, one minute of arc (Snellen's 20/20 standard)",
    "view_distance_m, screen_per_metre": "the viewer's scene on a desktop screen: 0.6 m away, the "
    "robot's workspace shown about 2.5 times life size (an assumption of the setup)",
    "motor_cv": "signal-dependent motor noise, SD proportional to the command (Harris & Wolpert "
    "1998, Nature 394:780); a coefficient of variation of about 0.05 for isometric thumb and "
    "finger forces (Jones, Hamilton & Wolpert 2002, J. Neurophysiol. 88:1533)",
    "reaction_s": "simple visual reaction time, about 0.2-0.3 s (Luce 1986, Response Times)",
    "sigma0, step_up, step_down": "(1+1)-ES with the 1/5 success rule (Rechenberg 1973; Beyer & "
    "Schwefel 2002, Nat. Comput. 1:3-52): step x exp(1/3) on success, x exp(-1/12) on failure; "
    "initial step a third of the half-range, so the optimum lies within m +- 3 sigma "
    "(Hansen 2016, The CMA Evolution Strategy: a tutorial)",
    "delay_s": "visual-motor effective time delay, about 0.2 s (McRuer & Jex 1967, IEEE Trans. "
    "HFE-8:231-249)",
    "crossover_rad_s": "crossover frequency for a velocity (K/s) controlled element, about 4 "
    "rad/s; the operator acts as a gain omega_c / K (McRuer & Jex 1967)",
    "preview": "with the target's path in view the operator anticipates its velocity "
    "(pursuit/precognitive behaviour: Krendel & McRuer 1960, J. Franklin Inst. 269:24-42)",
    "fixation_s": "one fixation to compare the preview with the target, about 0.3 s (scene "
    "perception: Rayner 1998, Psychol. Bull. 124:372-422); each adjustment costs a fixation "
    "and a reaction",
    "looks_per_trial": "adjustments judged before the operator presses execute: 8, about 4.4 s of "
    "setting per trial (an assumption of the set-up: the paper gives no setting time, each "
    "movement takes about a second)",
    "compass search": "one stick at a time, each way, the step halved once no direction helps "
    "(Hooke & Jeeves 1961, J. ACM 8:212-229; Kolda, Lewis & Torczon 2003, SIAM Rev. 45:385-482); "
    "the first step is sigma0, the last one the motor noise can resolve (motor_cv)",
}


@dataclass(frozen=True)
class OperatorParams:
    """The model operator's parameters; ``OPERATOR_SOURCES`` says where each comes from.

    Attributes
    ----------
    weber_fraction, acuity_rad, view_distance_m, screen_per_metre
        Perception.
    motor_cv, reaction_s, delay_s, crossover_rad_s
        Action.
    sigma0, step_up, step_down, fixation_s, looks_per_trial
        The search.
    """

    weber_fraction: float = 0.03
    acuity_rad: float = np.radians(1.0 / 60.0)
    view_distance_m: float = 0.6
    screen_per_metre: float = 2.5
    motor_cv: float = 0.05
    reaction_s: float = 0.25
    sigma0: float = 1.0 / 3.0
    step_up: float = float(np.exp(1.0 / 3.0))
    step_down: float = float(np.exp(-1.0 / 12.0))
    delay_s: float = 0.2
    crossover_rad_s: float = 4.0
    fixation_s: float = 0.3
    looks_per_trial: int = 8

    @property
    def acuity_m(self) -> float:
        """The smallest mismatch seen, in the robot's workspace (metres)."""
        return self.view_distance_m * self.acuity_rad / self.screen_per_metre

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"acuity_m": self.acuity_m}


def perceived_error(
    executed: np.ndarray, target: np.ndarray, params: OperatorParams, rng: np.random.Generator
) -> float:
    """How far apart a person judges two paths: the mean distance, with Weber noise, floored at
    acuity.

    Parameters
    ----------
    executed, target : ndarray of shape (n, 3)
    params : OperatorParams
    rng : numpy.random.Generator

    Returns
    -------
    float
        Metres.
    """
    a, b = resample(executed, len(target)), np.asarray(target, dtype=float)
    true = float(np.mean(np.linalg.norm(a - b, axis=1)))
    seen = true * (1.0 + params.weber_fraction * rng.standard_normal())
    return max(seen, params.acuity_m)


def _noisy(command: np.ndarray, params: OperatorParams, rng: np.random.Generator) -> np.ndarray:
    """Signal-dependent motor noise: SD = cv |command|, per axis; a stick stays within [-1, 1]."""
    return np.clip(
        command + params.motor_cv * np.abs(command) * rng.standard_normal(command.shape), -1.0, 1.0
    )


@dataclass
class SearchState:
    """The (1+1)-ES state the spiral operator carries between trials (saved, so a study can resume).

    Attributes
    ----------
    best : list of float
    best_seen : float, optional
    sigma : float
    trial : int
    """

    best: list[float] = field(default_factory=lambda: [0.0] * N_AXES)
    best_seen: float | None = None
    sigma: float = 1.0 / 3.0
    trial: int = 0


class _ModelDevice(Device):
    """What the model operators are as input devices: nothing to open or close, no wall clock."""

    live = False
    duration_s = None


class SpiralOperator(_ModelDevice):
    """The model operator for spiral trials: a (1+1)-ES over the four stick axes, judged by eye.

    Parameters
    ----------
    display : StudyDisplay
    seed : int
    params : OperatorParams, optional
    state : SearchState, optional
    on_state : callable(SearchState)
    """

    def __init__(
        self,
        display: StudyDisplay,
        seed: int = 0,
        params: OperatorParams | None = None,
        state: SearchState | None = None,
        on_state=lambda state: None,
    ):
        self.display, self.seed, self.on_state = display, seed, on_state
        self.params = params or OperatorParams()
        self.state = state or SearchState(sigma=self.params.sigma0)
        self._seen_results = display.results
        self._proposal: np.ndarray | None = None
        self._sticks = np.zeros(N_AXES)
        self._set_at = 0.0

    def _rng(self, purpose: int) -> np.random.Generator:
        # One stream per trial and purpose: a resumed study draws what an uninterrupted one would.
        return np.random.default_rng([self.seed, self.state.trial, purpose])

    def _judge(self) -> None:
        """A trial was scored: compare what it looked like with the best so far; adapt the step."""
        d = self.display
        assert d.executed is not None and self._proposal is not None
        seen = perceived_error(d.executed, d.target, self.params, self._rng(1))
        s = self.state
        if s.best_seen is None or seen < s.best_seen:
            s.best, s.best_seen = self._proposal.tolist(), seen
            if s.trial > 1:
                s.sigma *= self.params.step_up
        else:
            s.sigma *= self.params.step_down
        self._proposal = None
        self.on_state(s)  # judged: what a resumed study must carry on from

    def _propose(self, t: float) -> None:
        s = self.state
        s.trial += 1
        best = np.asarray(s.best, dtype=float)
        step = s.sigma * self._rng(0).standard_normal(N_AXES) if s.trial > 1 else np.zeros(N_AXES)
        self._proposal = np.clip(best + step, -1.0, 1.0)
        self._sticks = _noisy(self._proposal, self.params, self._rng(2))
        self._set_at = t

    def read(self, t: float) -> PadState:
        d = self.display
        if d.results > self._seen_results:
            self._seen_results = d.results
            self._judge()
        press = False
        if d.phase == "set" and not d.done:
            if self._proposal is None:
                self._propose(t)
            press = t - self._set_at >= self.params.reaction_s  # the sticks are set: execute
        return PadState(time_s=t, axes=self._sticks.copy(), buttons={"execute": press})


class PursuitOperator(_ModelDevice):
    """The model operator for direct trials: a delayed crossover-model pursuit controller with
    preview.

    Parameters
    ----------
    display : StudyDisplay
    speed_m_s : float
        The direct interface's speed at full deflection.
    seed : int
    params : OperatorParams, optional
    """

    def __init__(
        self,
        display: StudyDisplay,
        speed_m_s: float,
        seed: int = 0,
        params: OperatorParams | None = None,
    ):
        self.display, self.speed_m_s, self.seed = display, speed_m_s, seed
        self.params = params or OperatorParams()
        self._seen: deque[tuple[float, np.ndarray]] = deque()
        self._ready_since: float | None = None
        self._rng = np.random.default_rng([seed, 7])

    def _delayed_hand(self, t: float) -> np.ndarray:
        """Where the hand was delay_s ago: what the operator has seen by now."""
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.params.delay_s:
            self._seen.popleft()
        return self._seen[0][1]

    def _target_at(self, elapsed: float) -> tuple[np.ndarray, np.ndarray]:
        """The target's point and velocity at ``elapsed`` seconds into the window."""
        d = self.display
        span = max(d.cursor_s, 1e-9)  # the cursor's run along the target
        u = np.clip(elapsed / span, 0.0, 1.0)
        grid = np.linspace(0.0, span, len(d.target))
        point = np.array([np.interp(u * span, grid, d.target[:, k]) for k in range(3)])
        velocity = np.gradient(d.target, grid, axis=0)
        return point, np.array([np.interp(u * span, grid, velocity[:, k]) for k in range(3)])

    def read(self, t: float) -> PadState:
        d = self.display
        self._seen.append((t, np.asarray(d.hand, dtype=float).copy()))
        if d.phase == "ready":
            home = np.linalg.norm(self._delayed_hand(t)) < 0.002
            self._ready_since = (
                (self._ready_since if self._ready_since is not None else t) if home else None
            )
            press = (
                self._ready_since is not None and t - self._ready_since >= self.params.reaction_s
            )
            return PadState(
                time_s=t, axes=np.zeros(N_AXES), buttons={"execute": bool(press and not d.done)}
            )
        self._ready_since = None
        elapsed = t - d.window_start_s  # negative during the lead-in: the cursor waits at the start
        seen_target, _ = self._target_at(elapsed - self.params.delay_s)
        _, ahead_velocity = self._target_at(elapsed)  # preview: the path ahead is in view
        if elapsed < 0 or elapsed > d.cursor_s:
            ahead_velocity = np.zeros(3)
        # Crossover model for a K/s element: a gain omega_c / K on the (delayed) error, plus the
        # previewed velocity.
        velocity = (
            self.params.crossover_rad_s * (seen_target - self._delayed_hand(t)) + ahead_velocity
        )
        # the direct mapping
        sticks = np.array([-velocity[1], velocity[2], 0.0, velocity[0]]) / self.speed_m_s
        return PadState(
            time_s=t,
            axes=_noisy(np.clip(sticks, -1.0, 1.0), self.params, self._rng),
            buttons={"execute": False},
        )


@dataclass
class PreviewState:
    """The compass search the preview operator carries between trials (saved, so a study can
    resume).

    Attributes
    ----------
    sticks : list of float
        The four axes' settings.
    step : float
        The compass search's step.
    axis, sign : int, float
        Where the search moves next.
    failures, trial : int
    """

    sticks: list[float] = field(default_factory=lambda: [0.0] * N_AXES)
    step: float = 1.0 / 3.0
    axis: int = 0  # the next axis to try
    sign: float = 1.0  # the direction to try it in first
    failures: int = 0  # directions tried in a row without a better preview
    trial: int = 0


class PreviewOperator(_ModelDevice):
    """The model operator for spiral trials as a person plays them: adjust, watch the preview,
    execute.

    Each trial starts from the sticks it ended the last one with. An
    adjustment moves one axis by the current step (motor noise on the new
    setting); a fixation and a reaction later the operator compares the
    preview with the target as it sees them. A better-looking preview is
    kept, and that direction tried again; a worse one is undone and the next
    direction tried. Once every direction of every axis failed at a step,
    the step halves. After ``looks_per_trial`` adjustments, or once the step
    is below what the hand can set, it presses execute.

    Parameters
    ----------
    display : StudyDisplay
        What the operator sees.
    seed : int
    params : OperatorParams, optional
    state : PreviewState, optional
        The search resumed from a saved study.
    on_state : callable(PreviewState)
        Told the state after each trial, to save it.
    """

    def __init__(
        self,
        display: StudyDisplay,
        seed: int = 0,
        params: OperatorParams | None = None,
        state: PreviewState | None = None,
        on_state=lambda state: None,
    ):
        self.display, self.seed, self.on_state = display, seed, on_state
        self.params = params or OperatorParams()
        self.state = state or PreviewState(step=self.params.sigma0)
        self._seen_results = display.results
        self._sticks = np.asarray(self.state.sticks, dtype=float)
        self._trying: np.ndarray | None = None  # the setting under test
        self._seen: float | None = None  # how far the kept setting's preview looks from the target
        self._looks = 0
        self._next_at: float | None = None  # when the operator acts next
        self._started = False

    @property
    def _look_s(self) -> float:
        return self.params.fixation_s + self.params.reaction_s

    def _rng(self, purpose: int) -> np.random.Generator:
        # One stream per trial, look and purpose: a resumed study draws what an uninterrupted one
        # would.
        return np.random.default_rng([self.seed, self.state.trial, self._looks, purpose])

    def _see(self) -> float:
        d = self.display
        assert d.preview is not None
        return perceived_error(d.preview, d.target, self.params, self._rng(1))

    def _adjust(self) -> None:
        """Try the current axis in the current direction."""
        s = self.state
        intended = np.asarray(s.sticks, dtype=float).copy()
        intended[s.axis] = np.clip(intended[s.axis] + s.sign * s.step, -1.0, 1.0)
        self._trying = _noisy(intended, self.params, self._rng(2))
        self._sticks = self._trying

    def _judge(self) -> None:
        """The preview of the setting under test is in view: keep it, or undo it and turn."""
        s = self.state
        seen = self._see()
        assert self._seen is not None and self._trying is not None
        self._looks += 1
        if seen < self._seen:
            s.sticks, self._seen, s.failures = self._trying.tolist(), seen, 0
        else:
            self._sticks = np.asarray(s.sticks, dtype=float)  # undo: back where it was
            s.failures += 1
            s.sign = -s.sign
            if s.sign > 0:  # both ways of this axis failed: the next axis
                s.axis = (s.axis + 1) % N_AXES
            if s.failures >= 2 * N_AXES:  # no direction helps: a finer step
                s.step, s.failures = s.step / 2.0, 0
        self._trying = None

    def _settled(self) -> bool:
        small = self.params.motor_cv * max(float(np.abs(self.state.sticks).max()), 0.1)
        return self._looks >= self.params.looks_per_trial or self.state.step < small

    def _new_trial(self) -> None:
        self.state.trial += 1
        self._looks, self._seen, self._trying, self._next_at = 0, None, None, None
        self._started = True

    def read(self, t: float) -> PadState:
        d = self.display
        if d.results > self._seen_results:  # the last trial was scored: the next one begins
            self._seen_results = d.results
            self.on_state(self.state)
            self._started = False
        press = False
        if d.phase == "set" and not d.done:
            if not self._started:
                self._new_trial()
            press = self._act(t)
        return PadState(time_s=t, axes=self._sticks.copy(), buttons={"execute": press})

    def _act(self, t: float) -> bool:
        """One step of setting the sticks; True when they are set and execute is pressed."""
        if self._next_at is None:
            self._next_at = t + self._look_s  # look at the preview as the trial opens
            return False
        if t < self._next_at or self.display.preview is None:
            return False
        if self._seen is None:
            self._seen = self._see()
        elif self._trying is not None:
            self._judge()
        if self._settled():
            return True
        self._adjust()
        self._next_at = t + self._look_s
        return False
