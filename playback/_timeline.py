"""What a control-loop session recorded, tick by tick, and what follows from it alone: every hand
error, the gaps between ticks, each movement's commanded trajectory and measured hand path."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from playback._session import ExecutionReport


class TickGaps(NamedTuple):
    """The longest and the 99th-percentile wall-clock gap between ticks, ms, and the stalls (gaps of
    more than STALL_PERIODS ticks); None for a session that is not paced."""

    max_ms: float | None = None
    p99_ms: float | None = None
    stalls: int | None = None


class Timeline:
    """The robot sampled at every tick time, and what each tick read and chose."""

    def __init__(self) -> None:
        self.robot_t: list[float] = []
        self.robot_q: list[np.ndarray] = []
        self.robot_hand: list[np.ndarray] = []  # root frame
        self.ticks: list[float] = []
        self.axes: list[np.ndarray] = []
        self.buttons: list[dict[str, bool]] = []
        self.weights: list[np.ndarray] = []
        self.latency_s: list[float] = []
        self.trajectories: list[dict] = []  # commanded, per movement: start_s, time_s, positions
        # measured: end, path from home, step
        self.hand_paths: list[tuple[float, np.ndarray, float]] = []
        self.hand_errors: list[np.ndarray] = []
        self.executions: list[ExecutionReport] = []
        self.track_t: list[float] = []
        self.track_q: list[np.ndarray] = []
        self.track_targets: list[np.ndarray] = []
        self.track_hand: list[np.ndarray] = []
        self.violation = 0.0
        self.stops, self.stop_depth_rad = 0, 0.0
        self.held = 0  # ticks the device was away or gave NaN
        self.samples = 0  # hand-path samples executed
        self.wall: list[float] = []  # when each tick began, on the wall clock (perf_counter)
        self.late_ticks = 0  # ticks a movement waited for the rest of its plan

    def add_robot(self, t: float, q: np.ndarray, hand: np.ndarray) -> None:
        self.robot_t.append(t)
        self.robot_q.append(q)
        self.robot_hand.append(hand)

    def button_columns(self) -> dict[str, np.ndarray]:
        # every button, first seen first
        names = dict.fromkeys(name for row in self.buttons for name in row)
        return {
            n: np.array([row.get(n, False) for row in self.buttons], dtype=np.int32) for n in names
        }

    def hand_errors_all(self) -> np.ndarray:
        """Every hand error the session scored, metres: each execution's and the tracked
        window's (one zero for a session that moved nothing)."""
        errors = list(self.hand_errors)
        if self.track_t:
            errors.append(
                np.linalg.norm(np.array(self.track_hand) - np.array(self.track_targets), axis=1)
            )
        return np.concatenate(errors) if errors else np.zeros(1)

    def gaps(self, dt: float, stall_periods: float) -> TickGaps:
        """The wall-clock gaps between ticks (none for fewer than two)."""
        if len(self.wall) < 2:
            return TickGaps()
        gaps = np.diff(self.wall)
        return TickGaps(
            float(gaps.max() * 1e3),
            float(np.percentile(gaps, 99) * 1e3),
            int(np.sum(gaps > stall_periods * dt)),
        )

    def movements(
        self, dt: float, home: np.ndarray
    ) -> tuple[list[dict], list[tuple[float, np.ndarray, float]]]:
        """The commanded trajectories and measured hand paths of every movement, the tracked window
        as one more (its hand path relative to ``home``)."""
        trajectories, hand_paths = list(self.trajectories), list(self.hand_paths)
        if self.track_t:
            start = self.track_t[0] - dt
            trajectories.append(
                {
                    "start_s": start,
                    "time_s": np.array(self.track_t) - start,
                    "positions": np.array(self.track_q),
                }
            )
            hand_paths.append((self.track_t[-1], np.array(self.track_hand) - home, dt))
        return trajectories, hand_paths
