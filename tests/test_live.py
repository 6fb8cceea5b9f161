"""The streaming loop's parts: the ease-in planned in a tick, the planning worker, and what they
promise."""

import io
import time

import numpy as np
import pytest


@pytest.fixture(scope="module")
def movement(robot):
    from playback import HandChain

    chain = HandChain(robot)
    t = np.linspace(0.0, 1.2, 200)
    path = chain.home() + 0.02 * np.stack([np.sin(4 * t), 1 - np.cos(4 * t), 0.5 * t], axis=1)
    return chain, path, t


def _answer(worker):
    """The worker's next answer, waiting a minute at most (the machine may be busy)."""
    for _ in range(6000):
        answer = worker.poll()
        if answer is not None:
            return answer
        time.sleep(0.01)
    raise AssertionError("no answer from the planning worker")


def test_the_ease_in_is_the_start_of_the_whole_plan_to_the_bit(robot, movement):
    from playback._motion import plan_ease_in, plan_motion

    chain, path, t = movement
    q_now = robot.rest + 0.05
    whole = plan_motion(robot, chain, q_now, path, t, 0.001)
    ease = plan_ease_in(robot, chain, q_now, path[0], 0.001)
    n = len(ease.steps)
    assert 0.35 < ease.steps[-1] < whole.info["ease_s"]  # nearly all of the ease, none of the path
    assert np.array_equal(ease.targets, whole.targets[:n]) and np.array_equal(
        ease.velocities, whole.velocities[:n]
    )


def test_the_planning_worker_gives_the_plan_made_in_process(robot, movement):
    from playback._motion import plan_motion
    from playback._planner import PlannerProcess

    chain, path, t = movement
    worker = PlannerProcess(robot)
    try:
        worker.submit(robot.rest, path, t, 0.001, np.array([0.5, 0.25]))
        answer = _answer(worker)
    finally:
        worker.close()
    here = plan_motion(robot, chain, robot.rest, path, t, 0.001)
    for name in ("times", "postures", "steps", "targets", "velocities"):
        assert np.array_equal(getattr(answer, name), getattr(here, name)), name
    assert answer.info == here.info and answer.weights.tolist() == [
        0.5,
        0.25,
    ]  # JSON keeps every float
    assert worker.process.returncode == 0  # it ended with its input


def test_the_worker_protocol_carries_arrays_only():
    """Nothing that can run code crosses the pipe: an object array is refused when read."""
    from playback._planner import read_message, write_message

    stream = io.BytesIO()
    write_message(stream, {"q": np.arange(3.0)})
    stream.seek(0)
    assert read_message(stream)["q"].tolist() == [0.0, 1.0, 2.0] and read_message(stream) is None
    buffer = io.BytesIO()
    np.savez(buffer, thing=np.array([{"a": 1}], dtype=object))
    data = buffer.getvalue()
    stream = io.BytesIO(len(data).to_bytes(8, "little") + data)
    with pytest.raises(ValueError, match="pickle"):
        read_message(stream)


def test_a_worker_that_fails_is_one_line(robot, movement):
    from playback import PlaybackError
    from playback._planner import PlannerProcess

    chain, path, t = movement
    worker = PlannerProcess(robot)
    try:
        worker.submit(robot.rest[:3], path, t, 0.001, None)  # a posture of the wrong size
        with pytest.raises(PlaybackError, match="^planning failed:"):
            _answer(worker)
    finally:
        worker.close()
