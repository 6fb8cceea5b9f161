"""The planning worker of a live session: a process of its own, spoken to in plain arrays over
pipes.

``python -m playback._planner`` reads from stdin and answers on stdout,
every message a length (8 bytes, little-endian) and an ``.npz`` archive:

* first the robot: ``robot`` holds the JSON of ``Robot.to_metadata()``,
  answered with ``ready`` once the worker has loaded it;
* then requests: ``q_now``, ``path``, ``time_s``, ``time_step`` (and
  ``weights``), each answered with the ``PlannedMotion`` of
  ``plan_motion``'s arrays, its ``info`` as JSON, or an ``error`` line.

Arrays only, loaded with ``allow_pickle=False``: nothing that can run code
crosses the pipe. Unlike a multiprocessing pool, the worker never imports
the user's ``__main__``, so a script that starts a live session needs no
``if __name__ == "__main__"`` guard.
"""

from __future__ import annotations

import contextlib
import io
import json
import queue
import struct
import subprocess
import sys
import threading

import numpy as np

from playback._errors import PlaybackError

_LENGTH = struct.Struct("<Q")


def write_message(stream, arrays: dict[str, np.ndarray]) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    data = buffer.getvalue()
    stream.write(_LENGTH.pack(len(data)) + data)
    stream.flush()


def read_message(stream) -> dict[str, np.ndarray] | None:
    """The next message, or None at the end of the stream."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    data = stream.read(_LENGTH.unpack(head)[0])
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


READY_TIMEOUT_S = 60.0
PLAN_ARRAYS = ("path", "time_s", "times", "postures", "steps", "targets", "velocities")


class PlannerProcess:
    """The parent's side: start the worker, send requests, collect answers on a reader thread."""

    def __init__(self, robot) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "playback._planner"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        self.answers: queue.Queue = queue.Queue()
        self._reader = threading.Thread(target=self._read, name="planner-reader", daemon=True)
        self._reader.start()
        assert self.process.stdin is not None
        write_message(self.process.stdin, {"robot": np.array(json.dumps(robot.to_metadata()))})
        self.ready = False

    def wait_ready(self) -> None:
        """Block until the worker has loaded the robot (call before the first tick: the first plan
        then does not wait for the worker's imports)."""
        if self.ready:
            return
        try:
            answer = self.answers.get(timeout=READY_TIMEOUT_S)
        except queue.Empty:
            answer = None
        if answer is None or "ready" not in answer:
            self.close()
            raise PlaybackError("the planning worker did not start", hint="see the messages above")
        self.ready = True

    def _read(self) -> None:
        assert self.process.stdout is not None
        while (message := read_message(self.process.stdout)) is not None:
            self.answers.put(message)
        self.answers.put(None)  # the worker is gone

    def submit(self, q_now, path, time_s, time_step: float, weights) -> None:
        assert self.process.stdin is not None
        arrays = {
            "q_now": np.asarray(q_now, dtype=float),
            "path": np.asarray(path, dtype=float),
            "time_s": np.asarray(time_s, dtype=float),
            "time_step": np.array(time_step),
        }
        if weights is not None:
            arrays["weights"] = np.asarray(weights, dtype=float)
        write_message(self.process.stdin, arrays)

    def poll(self):
        """The next answer as a PlannedMotion, or None if none has come yet."""
        from playback._motion import PlannedMotion

        self.wait_ready()
        try:
            message = self.answers.get_nowait()
        except queue.Empty:
            return None
        if message is None:
            raise PlaybackError("the planning worker stopped", hint="see the messages above")
        if "error" in message:
            raise PlaybackError(f"planning failed: {message['error']}")
        return PlannedMotion(
            *(message[name] for name in PLAN_ARRAYS),
            info=json.loads(str(message["info"])),
            weights=message.get("weights"),
        )

    def close(self) -> None:
        if self.process.stdin is not None and not self.process.stdin.closed:
            with contextlib.suppress(OSError):  # the worker ends at the end of its input
                self.process.stdin.close()
        try:
            self.process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def serve(stdin, stdout) -> None:
    """The worker's side: the robot, then one plan per request until the input ends."""
    from playback._kinematics import HandChain
    from playback._motion import plan_motion
    from playback._robot import Robot

    first = read_message(stdin)
    if first is None:
        return
    robot = Robot.from_metadata(json.loads(str(first["robot"])))
    chain = HandChain(robot)
    write_message(stdout, {"ready": np.array(1)})
    while (request := read_message(stdin)) is not None:
        try:
            plan = plan_motion(
                robot,
                chain,
                request["q_now"],
                request["path"],
                request["time_s"],
                float(request["time_step"]),
                request.get("weights"),
            )
        except Exception as exc:  # said back to the session, which stops with it
            write_message(stdout, {"error": np.array(f"{type(exc).__name__}: {exc}")})
            continue
        answer = {name: getattr(plan, name) for name in PLAN_ARRAYS} | {
            "info": np.array(json.dumps(plan.info))
        }
        if plan.weights is not None:
            answer["weights"] = np.asarray(plan.weights, dtype=float)
        write_message(stdout, answer)


if __name__ == "__main__":
    import os
    import signal

    # Ctrl-C on a terminal reaches the whole process group: the session handles it, and this worker
    # ends when the session closes its input.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the protocol's own stream; anything printed goes to stderr
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    serve(sys.stdin.buffer, answers)
