"""Playback: the robot model, inverse kinematics, input devices, modulation, simulation and
logging."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dictionary.lazy import lazy_attributes

# Names are imported on first use: 'pipeline --help' need not load the solver, the simulator or the
# viewer's SDK.
_WHERE = {
    "DrivenGamepad": "playback._gamepad",
    "FAIR_ORACLE": "playback._oracle",
    "REACTION_ALLOWANCE_S": "playback._oracle",
    "Oracle": "playback._oracle",
    "cursor_time_scale": "playback._oracle",
    "direct_oracle": "playback._oracle",
    "direct_speed_limit": "playback._oracle",
    "direct_window": "playback._oracle",
    "spiral_oracle": "playback._oracle",
    "PreviewOperator": "playback._operator",
    "PreviewState": "playback._operator",
    "Gamepad": "playback._gamepad",
    "direct_velocity": "playback.interfaces.direct",
    "play_direct": "playback._play",
    "ControlLoop": "playback._loop",
    "Command": "playback._commands",
    "DirectInterface": "playback.interfaces.direct",
    "Execute": "playback._commands",
    "ExecutionReport": "playback._session",
    "InputDevice": "playback._commands",
    "Interface": "playback._commands",
    "Preview": "playback._commands",
    "RobotState": "playback._commands",
    "SessionReport": "playback._session",
    "SessionSinks": "playback._session",
    "LimitGuard": "playback._ros2_live",
    "Ros2Link": "playback._ros2_live",
    "Ros2Live": "playback._ros2_live",
    "TRAJECTORY_TOPIC": "ingest.ros2_names",
    "SpiralInterface": "playback.interfaces.spiral",
    "Tick": "playback._commands",
    "Track": "playback._commands",
    "OperatorParams": "playback._operator",
    "PursuitOperator": "playback._operator",
    "SearchState": "playback._operator",
    "SpiralOperator": "playback._operator",
    "OPERATOR_SOURCES": "playback._operator",
    "ExecuteTrials": "playback._study",
    "TrackTrials": "playback._study",
    "study_interface": "playback._study",
    "trial_kind": "playback._study",
    "OracleProblem": "playback._oracle",
    "StudyDisplay": "playback._study",
    "TrialResult": "playback._study",
    "trial_errors": "playback._study",
    "TrialErrors": "playback._study",
    "Movement": "playback._commands",
    "log_reference": "playback._scene",
    "INTERFACES": "playback.interfaces",
    "make_interface": "playback.interfaces",
    "interface_class": "playback.interfaces",
    "register_interface": "playback.interfaces",
    "registered_interfaces": "playback.interfaces",
    "plan_execution": "playback._motion",
    "Mapping": "playback._modulate",
    "RecordingPad": "playback._gamepad",
    "VirtualGamepad": "playback._gamepad",
    "list_gamepads": "playback._gamepad",
    "HandChain": "playback._kinematics",
    "IKResult": "playback._kinematics",
    "Joint": "playback._robot",
    "LOOP_HZ": "playback._loop",
    "PadState": "playback._sticks",
    "PlaybackError": "playback._errors",
    "PlaybackScene": "playback._scene",
    "RerunLog": "playback._record",
    "Robot": "playback._robot",
    "ScriptedSticks": "playback._sticks",
    "Device": "playback._sticks",
    "Simulation": "playback._sim",
    "WeightModulator": "playback._modulate",
    "blueprint": "playback._record",
    "load_robot": "playback._robot",
    "foxglove_layout": "playback._foxglove",
    "play": "playback._play",
    "read_stick_file": "playback._sticks",
}

if TYPE_CHECKING:  # the same names, for type checkers (lazy imports hide them)
    from ingest.ros2_names import TRAJECTORY_TOPIC
    from playback._commands import (
        Command,
        Execute,
        InputDevice,
        Interface,
        Movement,
        Preview,
        RobotState,
        Tick,
        Track,
    )
    from playback._errors import PlaybackError
    from playback._foxglove import foxglove_layout
    from playback._gamepad import (
        DrivenGamepad,
        Gamepad,
        RecordingPad,
        VirtualGamepad,
        list_gamepads,
    )
    from playback._kinematics import HandChain, IKResult
    from playback._loop import LOOP_HZ, ControlLoop
    from playback._modulate import Mapping, WeightModulator
    from playback._motion import plan_execution
    from playback._operator import (
        OPERATOR_SOURCES,
        OperatorParams,
        PreviewOperator,
        PreviewState,
        PursuitOperator,
        SearchState,
        SpiralOperator,
    )
    from playback._oracle import (
        FAIR_ORACLE,
        REACTION_ALLOWANCE_S,
        Oracle,
        OracleProblem,
        cursor_time_scale,
        direct_oracle,
        direct_speed_limit,
        direct_window,
        spiral_oracle,
    )
    from playback._play import play, play_direct
    from playback._record import RerunLog, blueprint
    from playback._robot import Joint, Robot, load_robot
    from playback._ros2_live import LimitGuard, Ros2Link, Ros2Live
    from playback._scene import PlaybackScene, log_reference
    from playback._session import ExecutionReport, SessionReport, SessionSinks
    from playback._sim import Simulation
    from playback._sticks import Device, PadState, ScriptedSticks, read_stick_file
    from playback._study import (
        ExecuteTrials,
        StudyDisplay,
        TrackTrials,
        TrialErrors,
        TrialResult,
        study_interface,
        trial_errors,
        trial_kind,
    )
    from playback.interfaces import (
        INTERFACES,
        interface_class,
        make_interface,
        register_interface,
        registered_interfaces,
    )
    from playback.interfaces.direct import DirectInterface, direct_velocity
    from playback.interfaces.spiral import SpiralInterface


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)

__all__ = [
    "FAIR_ORACLE",
    "REACTION_ALLOWANCE_S",
    "Oracle",
    "cursor_time_scale",
    "direct_oracle",
    "direct_speed_limit",
    "direct_window",
    "spiral_oracle",
    "PreviewOperator",
    "PreviewState",
    "LOOP_HZ",
    "DrivenGamepad",
    "Gamepad",
    "direct_velocity",
    "play_direct",
    "ControlLoop",
    "Command",
    "DirectInterface",
    "Execute",
    "ExecutionReport",
    "InputDevice",
    "Interface",
    "Preview",
    "RobotState",
    "SessionReport",
    "SessionSinks",
    "LimitGuard",
    "Ros2Link",
    "Ros2Live",
    "TRAJECTORY_TOPIC",
    "SpiralInterface",
    "Tick",
    "Track",
    "OperatorParams",
    "PursuitOperator",
    "SearchState",
    "SpiralOperator",
    "OPERATOR_SOURCES",
    "ExecuteTrials",
    "TrackTrials",
    "study_interface",
    "trial_kind",
    "OracleProblem",
    "StudyDisplay",
    "TrialResult",
    "trial_errors",
    "TrialErrors",
    "Movement",
    "log_reference",
    "INTERFACES",
    "make_interface",
    "interface_class",
    "register_interface",
    "registered_interfaces",
    "plan_execution",
    "Mapping",
    "RecordingPad",
    "VirtualGamepad",
    "list_gamepads",
    "HandChain",
    "IKResult",
    "Joint",
    "PadState",
    "PlaybackError",
    "PlaybackScene",
    "RerunLog",
    "Robot",
    "ScriptedSticks",
    "Device",
    "Simulation",
    "WeightModulator",
    "blueprint",
    "load_robot",
    "foxglove_layout",
    "play",
    "read_stick_file",
]
