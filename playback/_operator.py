"""A model operator: a seeded, documented model of a person at the gamepad, for studies without people.

It is an input device: it reads what the screen shows (``StudyDisplay``:
the target, the preview, the last executed path, the hand, the cursor) and
moves the sticks. It never sees the database or the weights. Every
parameter is named in ``OperatorParams`` with its source; they are set
from the literature, not fitted to any result.

Spiral interface: between trials it changes the stick settings by a (1+1)
evolution strategy whose step adapts by the 1/5 success rule; it judges a
trial by the mismatch it sees between the executed path and the target,
with a Weber fraction and an acuity floor; the sticks it sets carry
signal-dependent motor noise.

Direct interface: a pursuit-tracking controller with a visual-motor delay,
the crossover model's gain for a velocity-controlled element, preview of
the target (it anticipates the target's velocity) and signal-dependent
motor noise, driving the same velocity interface as a person.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

from playback._sticks import N_AXES, PadState
from playback._study import StudyDisplay, resample

OPERATOR_SOURCES = {
    "weber_fraction": "visual length and extent discrimination, Weber fraction about 0.03 "
                      "(Teghtsoonian 1971, Psychol. Rev. 78:71-80)",
    "acuity_rad": "normal visual acuity, one minute of arc (Snellen's 20/20 standard)",
    "view_distance_m, screen_per_metre": "the viewer's scene on a desktop screen: 0.6 m away, the robot's "
                                          "workspace shown about 2.5 times life size (an assumption of the setup)",
    "motor_cv": "signal-dependent motor noise, SD proportional to the command (Harris & Wolpert 1998, "
                "Nature 394:780); a coefficient of variation of about 0.05 for isometric thumb and finger "
                "forces (Jones, Hamilton & Wolpert 2002, J. Neurophysiol. 88:1533)",
    "reaction_s": "simple visual reaction time, about 0.2-0.3 s (Luce 1986, Response Times)",
    "sigma0, step_up, step_down": "(1+1)-ES with the 1/5 success rule (Rechenberg 1973; Beyer & Schwefel 2002, "
                                  "Nat. Comput. 1:3-52): step x exp(1/3) on success, x exp(-1/12) on failure; "
                                  "initial step a third of the half-range, so the optimum lies within m +- 3 sigma "
                                  "(Hansen 2016, The CMA Evolution Strategy: a tutorial)",
    "delay_s": "visual-motor effective time delay, about 0.2 s (McRuer & Jex 1967, IEEE Trans. HFE-8:231-249)",
    "crossover_rad_s": "crossover frequency for a velocity (K/s) controlled element, about 4 rad/s; the operator "
                       "acts as a gain omega_c / K (McRuer & Jex 1967)",
    "preview": "with the target's path in view the operator anticipates its velocity (pursuit/precognitive "
               "behaviour: Krendel & McRuer 1960, J. Franklin Inst. 269:24-42)",
}


@dataclass(frozen=True)
class OperatorParams:
    """The model operator's parameters; ``OPERATOR_SOURCES`` says where each comes from."""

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

    @property
    def acuity_m(self) -> float:
        """The smallest mismatch seen, in the robot's workspace (metres)."""
        return self.view_distance_m * self.acuity_rad / self.screen_per_metre

    def to_dict(self) -> dict:
        return asdict(self) | {"acuity_m": self.acuity_m}


def perceived_error(executed: np.ndarray, target: np.ndarray, params: OperatorParams,
                    rng: np.random.Generator) -> float:
    """How far apart a person judges two paths: the mean distance, with Weber noise, floored at acuity."""
    a, b = resample(executed, len(target)), np.asarray(target, dtype=float)
    true = float(np.mean(np.linalg.norm(a - b, axis=1)))
    seen = true * (1.0 + params.weber_fraction * rng.standard_normal())
    return max(seen, params.acuity_m)


def _noisy(command: np.ndarray, params: OperatorParams, rng: np.random.Generator) -> np.ndarray:
    """Signal-dependent motor noise: SD = cv |command|, per axis; a stick stays within [-1, 1]."""
    return np.clip(command + params.motor_cv * np.abs(command) * rng.standard_normal(command.shape), -1.0, 1.0)


@dataclass
class SearchState:
    """The (1+1)-ES state the spiral operator carries between trials (saved, so a study can resume)."""

    best: list[float] = field(default_factory=lambda: [0.0] * N_AXES)
    best_seen: float | None = None
    sigma: float = 1.0 / 3.0
    trial: int = 0


class _ModelDevice:
    """What both model operators are as input devices: nothing to open or close, no wall clock."""

    live = False
    duration_s = None

    def connect(self):
        return self

    def disconnect(self) -> None:
        pass

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


class SpiralOperator(_ModelDevice):
    """The model operator for spiral trials: a (1+1)-ES over the four stick axes, judged by eye."""

    def __init__(self, display: StudyDisplay, seed: int = 0, params: OperatorParams | None = None,
                 state: SearchState | None = None, on_state=lambda state: None):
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
    """The model operator for direct trials: a delayed crossover-model pursuit controller with preview."""

    def __init__(self, display: StudyDisplay, speed_m_s: float, seed: int = 0, params: OperatorParams | None = None):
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
        u = np.clip(elapsed / max(d.window_s, 1e-9), 0.0, 1.0)
        grid = np.linspace(0.0, d.window_s, len(d.target))
        point = np.array([np.interp(u * d.window_s, grid, d.target[:, k]) for k in range(3)])
        velocity = np.gradient(d.target, grid, axis=0)
        return point, np.array([np.interp(u * d.window_s, grid, velocity[:, k]) for k in range(3)])

    def read(self, t: float) -> PadState:
        d = self.display
        self._seen.append((t, np.asarray(d.hand, dtype=float).copy()))
        if d.phase == "ready":
            home = np.linalg.norm(self._delayed_hand(t)) < 0.002
            self._ready_since = (self._ready_since if self._ready_since is not None else t) if home else None
            press = self._ready_since is not None and t - self._ready_since >= self.params.reaction_s
            return PadState(time_s=t, axes=np.zeros(N_AXES), buttons={"execute": bool(press and not d.done)})
        self._ready_since = None
        elapsed = t - d.window_start_s
        seen_target, _ = self._target_at(elapsed - self.params.delay_s)
        _, ahead_velocity = self._target_at(elapsed)  # preview: the path ahead is in view
        # Crossover model for a K/s element: a gain omega_c / K on the (delayed) error, plus the previewed velocity.
        velocity = self.params.crossover_rad_s * (seen_target - self._delayed_hand(t)) + ahead_velocity
        sticks = np.array([-velocity[1], velocity[2], 0.0, velocity[0]]) / self.speed_m_s  # the direct mapping
        return PadState(time_s=t, axes=_noisy(np.clip(sticks, -1.0, 1.0), self.params, self._rng),
                        buttons={"execute": False})
