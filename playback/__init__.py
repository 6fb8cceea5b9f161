"""Playback: the robot model, inverse kinematics, input devices, modulation, simulation and logging."""

from playback._errors import PlaybackError
from playback._kinematics import HandChain, IKResult
from playback._modulate import DEFAULT_GAIN, WeightModulator
from playback._play import LOOP_HZ, PlaybackScene, play
from playback._record import RerunLog, blueprint, write_joint_states
from playback._robot import DEFAULT_DESCRIPTION, Joint, Robot, load_robot
from playback._sim import Execution, Simulation, stdout_to_stderr
from playback._sticks import PadState, ScriptedSticks, read_stick_file

__all__ = [
    "DEFAULT_DESCRIPTION",
    "DEFAULT_GAIN",
    "LOOP_HZ",
    "Execution",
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
