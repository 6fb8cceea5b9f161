"""Playback: the robot model, inverse kinematics, input devices, modulation, simulation and logging."""

from __future__ import annotations

from dictionary._lazy import lazy_attributes

# Names are imported on first use: 'pipeline --help' need not load the solver, the
# simulator or the viewer's SDK.
_WHERE = {
    "DEFAULT_DESCRIPTION": "playback._robot",
    "DEFAULT_GAIN": "playback._modulate",
    "Execution": "playback._sim",
    "DrivenGamepad": "playback._gamepad",
    "Gamepad": "playback._gamepad",
    "direct_velocity": "playback._direct",
    "play_direct": "playback._direct",
    "Mapping": "playback._modulate",
    "RecordingPad": "playback._gamepad",
    "VirtualGamepad": "playback._gamepad",
    "list_gamepads": "playback._gamepad",
    "write_trajectory_csv": "playback._record",
    "HandChain": "playback._kinematics",
    "IKResult": "playback._kinematics",
    "Joint": "playback._robot",
    "LOOP_HZ": "playback._play",
    "PadState": "playback._sticks",
    "PlaybackError": "playback._errors",
    "PlaybackScene": "playback._play",
    "RerunLog": "playback._record",
    "Robot": "playback._robot",
    "ScriptedSticks": "playback._sticks",
    "Simulation": "playback._sim",
    "WeightModulator": "playback._modulate",
    "blueprint": "playback._record",
    "load_robot": "playback._robot",
    "play": "playback._play",
    "read_stick_file": "playback._sticks",
    "stdout_to_stderr": "playback._sim",
    "write_joint_states": "playback._record",
}


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)

__all__ = [
    "DEFAULT_DESCRIPTION",
    "DEFAULT_GAIN",
    "LOOP_HZ",
    "Execution",
    "DrivenGamepad",
    "Gamepad",
    "direct_velocity",
    "play_direct",
    "Mapping",
    "RecordingPad",
    "VirtualGamepad",
    "list_gamepads",
    "write_trajectory_csv",
    "HandChain",
    "IKResult",
    "Joint",
    "PadState",
    "PlaybackError",
    "PlaybackScene",
    "RerunLog",
    "Robot",
    "ScriptedSticks",
    "Simulation",
    "WeightModulator",
    "blueprint",
    "load_robot",
    "play",
    "read_stick_file",
    "stdout_to_stderr",
    "write_joint_states",
]
