"""No measured joint position ever passes its limit, whatever the weights, gain, speed or sticks, on
both interfaces: a property test over random sessions, measured in PyBullet."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap_ros2.reader import read_ros2_messages

from playback import Mapping, load_robot

SETTINGS = settings(
    max_examples=4,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@pytest.fixture(scope="module")
def demo_selection(tmp_path_factory, database):
    from pipeline import run_demo

    out = tmp_path_factory.mktemp("limits-demo")
    run_demo(out)
    return out / "selection.json"


@st.composite
def stick_scripts(draw):
    """A few seconds of stick values at 50 Hz: held extremes, jumps, noise, and execute presses."""
    n = draw(st.integers(50, 120))
    pieces = draw(
        st.lists(
            st.tuples(
                st.integers(5, 60),
                st.lists(st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0]), min_size=4, max_size=4),
            ),
            min_size=1,
            max_size=8,
        )
    )
    axes = np.concatenate([np.tile(values, (length, 1)) for length, values in pieces])[:n]
    axes = np.resize(axes, (n, 4))
    presses = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=4))
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    for i, row in enumerate(axes):
        rows.append(
            f"{i * 0.02:.2f}," + ",".join(f"{a:.2f}" for a in row) + f",{int(i in presses)}"
        )
    return "\n".join(rows) + "\n"


def _measured_within_limits(mcap, robot) -> None:
    q = np.array(
        [m.ros_msg.position for m in read_ros2_messages(str(mcap), topics=["/joint_states"])]
    )
    assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)


@SETTINGS
@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
@given(
    script=stick_scripts(),
    scale=st.sampled_from([1.0, 10.0, 100.0]),
    gain=st.sampled_from([0.0, 0.5, 5.0, 50.0]),
    clamp=st.sampled_from([0.5, 1.0, 100.0]),
)
def test_the_spiral_interface_never_passes_a_limit(
    tmp_path, demo_selection, database_path, script, scale, gain, clamp
):
    from pipeline import play_selection

    record = json.loads(demo_selection.read_text())
    record["weights"] = [w * scale for w in record["weights"]]
    record["x_star"] = [w * scale for w in record["x_star"]]
    selection = tmp_path / "scaled.json"
    selection.write_text(json.dumps(record))
    sticks = tmp_path / "sticks.csv"
    sticks.write_text(script)
    mcap = tmp_path / "s.mcap"
    report = play_selection(
        selection,
        sticks,
        rrd=None,
        mcap=mcap,
        database=database_path,
        mapping=Mapping(mode="rate", gain=gain, clamp=clamp),
    )
    assert report.max_joint_limit_violation_rad == 0.0
    _measured_within_limits(mcap, load_robot())


@SETTINGS
@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
@given(script=stick_scripts(), speed=st.sampled_from([0.01, 0.1, 1.0, 1e3, 1e9]))
def test_the_direct_interface_never_passes_a_limit(
    tmp_path, demo_selection, database_path, script, speed
):
    from pipeline import play_selection

    sticks = tmp_path / "sticks.csv"
    sticks.write_text(script)
    mcap = tmp_path / "d.mcap"
    report = play_selection(
        demo_selection,
        sticks,
        rrd=None,
        mcap=mcap,
        database=database_path,
        interface="direct",
        speed_m_s=speed,
    )
    assert report.max_joint_limit_violation_rad == 0.0
    # the stop catches a few hundredths at most, and says so
    assert report.limit_stop_depth_rad < 0.05
    _measured_within_limits(mcap, load_robot())
