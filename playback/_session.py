"""What a control-loop session reports and where it is logged."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NotRequired, TypedDict

if TYPE_CHECKING:
    from playback._ros2_live import Ros2Link


class RobotTracking(TypedDict):
    """How a real robot (``play --ros2``) followed: its feedback, holds and limited commands, and
    how far its reported postures, and its hand, were from the commanded ones."""

    feedback_samples: int
    robot_holds: int
    limited_commands: int
    tracking_error_rad_p95: NotRequired[float]
    tracking_error_rad_max: NotRequired[float]
    hand_tracking_error_m_p95: NotRequired[float]
    hand_tracking_error_m_max: NotRequired[float]


@dataclass(frozen=True)
class ExecutionReport:
    """One executed movement: when, how it was timed, how well the robot followed it.

    Attributes
    ----------
    start_s, duration_s : float
    hand_error_p95_m : float
        Executed against commanded hand path.
    time_scale : float
        How much the path was slowed to respect the velocity limits.
    ease_s : float
    ik_error_max_m : float
    unreachable_samples : int
    ik_error_m : list of float
    clipped_samples : int
    """

    start_s: float
    duration_s: float
    hand_error_p95_m: float
    time_scale: float
    ease_s: float
    ik_error_max_m: float
    unreachable_samples: int
    ik_error_m: list[float]
    clipped_samples: int = 0  # samples of the path held inside the limits' margin


@dataclass(frozen=True)
class SessionReport:
    """What a session did; ``to_dict()`` gives the JSON that ``pipeline play --json`` prints.

    Attributes
    ----------
    interface : str
    ticks, held_ticks, samples, tracked_ticks : int
    executions : tuple of ExecutionReport
    interrupted : bool
    loop_hz, latency_ms_p95 : float
    hand_error_p95_m, hand_error_max_m : float
        Metres.
    max_joint_limit_violation_rad : float
    settings, files : dict
    """

    interface: str
    ticks: int
    held_ticks: int
    samples: int
    executions: tuple[ExecutionReport, ...]
    tracked_ticks: int
    interrupted: bool
    loop_hz: float
    latency_ms_p95: float
    hand_error_p95_m: float
    hand_error_max_m: float
    max_joint_limit_violation_rad: float
    settings: dict = field(default_factory=dict)
    files: dict[str, str | None] = field(default_factory=dict)
    # joint-steps that met a hard stop: the physics would have carried them past a limit
    limit_stops: int = 0
    limit_stop_depth_rad: float = 0.0  # how far past, at most, before the stop
    # paced sessions only (None for a script run as fast as it can): the wall-clock gaps between
    # ticks
    tick_gap_ms_max: float | None = None
    tick_gap_ms_p99: float | None = None
    # ticks more than playback._loop.STALL_PERIODS periods after the one before
    stalls: int | None = None
    late_plan_ticks: int = 0  # ticks a live movement held still, waiting for the rest of its plan
    # with --ros2: the real robot's feedback, tracking error, stops (Ros2Live.tracking)
    robot: RobotTracking | None = None

    @property
    def n_executions(self) -> int:
        """Executed movements; a tracking session counts as one."""
        return len(self.executions) + (1 if self.tracked_ticks else 0)

    def summary(self) -> dict[str, Any]:
        """The figures without per-execution detail (stored as the MCAP's ``report`` metadata)."""
        out = {
            k: v for k, v in asdict(self).items() if k not in ("executions", "settings", "files")
        }
        return out | {"executions": self.n_executions}

    def to_dict(self) -> dict[str, Any]:
        return self.summary() | {
            "execution_details": [asdict(e) for e in self.executions],
            "settings": self.settings,
            **self.files,
        }


@dataclass(frozen=True)
class SessionSinks:
    """Where a session is logged: an .rrd file, a gRPC server (``serve``), a viewer URL, the MCAP, a
    CSV.

    Attributes
    ----------
    mcap : str or Path
    rrd : str or Path, optional
    serve : bool
    connect : str, optional
    csv : str or Path, optional
    foxglove : int, optional
    ros2 : Ros2Link, optional
    compression : {"lz4", "zstd", "none"}
    """

    mcap: str | Path
    rrd: str | Path | None = None
    serve: bool = False
    connect: str | None = None
    csv: str | Path | None = None
    foxglove: int | None = None  # a port: the session live over the Foxglove WebSocket protocol
    # a ROS 2 graph over Zenoh: the session's topics, and the robot commanded
    ros2: Ros2Link | None = None
    compression: str = "lz4"  # of the session MCAP's chunks: lz4, zstd or none
