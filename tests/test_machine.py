"""Faults of the machine, not of the input: full disks, size limits, long names, outputs that are
inputs, SIGTERM.

Each ends in one line and a documented exit code, with no temporary file left behind.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SAMPLES
from tests.test_cli import PIPELINE, run

SAMPLE_ARGS = ("--axes=-z,-x,y", "--scale", "0.333")


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def _limited(size: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


def test_a_file_size_limit_is_one_line_and_leaves_nothing(tmp_path):
    done = subprocess.run(
        [
            *PIPELINE,
            "ingest",
            str(SAMPLES / "spiral_a.csv"),
            "--out",
            str(tmp_path / "d.mcap"),
            *SAMPLE_ARGS,
        ],
        capture_output=True,
        text=True,
        preexec_fn=_limited(20_000),
    )
    assert done.returncode == 74, done.stderr
    assert (
        "File too large" in done.stderr
        and "ulimit -f" in done.stderr
        and "Traceback" not in done.stderr
    )
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "d.mcap").exists() and _leftovers(tmp_path) == []


def _mount(folder: Path, args: list[str], what: str) -> Path:
    """``mount ARGS FOLDER``, or skip the test with the reason: mounting needs root and a container
    that lets it (CI's and this machine's do)."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip(f"{what} needs root and mount")
    folder.mkdir(exist_ok=True)
    if subprocess.run(["mount", *args, str(folder)], capture_output=True).returncode != 0:
        pytest.skip(f"this container may not mount {what}")
    return folder


@pytest.fixture
def full_disk(tmp_path):
    """A 64 kB tmpfs: mounting one needs root (CI's container and this machine run the tests as
    root)."""
    folder = _mount(
        tmp_path / "tiny",
        ["-t", "tmpfs", "-o", "size=64k", "tmpfs"],
        "a small tmpfs for a full disk",
    )
    stat = os.statvfs(folder)
    # 8 kB left
    (folder / "filler").write_bytes(b"\0" * max(stat.f_bavail * stat.f_frsize - 8192, 0))
    yield folder
    subprocess.run(["umount", str(folder)], check=False)


def test_a_full_disk_is_one_line_and_leaves_nothing(full_disk):
    done = run("ingest", SAMPLES / "spiral_a.csv", "--out", full_disk / "d.mcap", *SAMPLE_ARGS)
    assert done.returncode == 74, done.stderr
    assert "No space left on device" in done.stderr and "Traceback" not in done.stderr
    assert not (full_disk / "d.mcap").exists() and _leftovers(full_disk) == []
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_name_near_the_limit_is_written(tmp_path):
    """A 250-byte name is legal; its temporary name must fit in 255 bytes too."""
    out = tmp_path / ("d" * 245 + ".mcap")
    done = run("ingest", SAMPLES / "spiral_a.csv", "--out", out, *SAMPLE_ARGS)
    assert done.returncode == 0, done.stderr
    assert out.is_file() and _leftovers(tmp_path) == []


def test_temporary_names_are_unique_and_short():
    from dictionary.files import temporary_path

    path = Path("/x") / ("é" * 200 + ".rrd")  # 401 bytes of UTF-8: cut, never inside a character
    names = {temporary_path(path).name for _ in range(50)}
    assert len(names) == 50 and all(len(os.fsencode(n)) <= 255 for n in names)
    assert all(n.startswith(".é") and n.endswith(".tmp") for n in names)


@pytest.fixture(scope="module")
def demo(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("demo")
    assert run("demo", "--out", out).returncode == 0
    return out


@pytest.mark.parametrize("case", ["csv", "record", "database", "mapping", "stdout", "twice"])
def test_play_never_writes_over_what_it_reads_or_writes(demo, tmp_path, database_path, case):
    sticks = tmp_path / "st.csv"
    shutil.copy(SAMPLES / "sticks.csv", sticks)
    mapping = tmp_path / "m.toml"
    mapping.write_text("gain = 0.5\n")
    db = tmp_path / "db.npz"
    shutil.copy(database_path, db)
    base = ["play", demo / "selection.json", "--input", sticks, "--mcap", tmp_path / "s.mcap"]
    extra, victim, option = {
        "csv": (["--csv", sticks], sticks, "--csv"),
        "record": (["--record", sticks], sticks, "--record"),
        "database": (["--database", db, "--rrd", db], db, "--rrd"),
        "mapping": (["--mapping", mapping, "--rrd", mapping], mapping, "--rrd"),
        "stdout": (["--csv", "-"], None, "--csv"),
        "twice": (["--rrd", tmp_path / "s.mcap"], None, "--rrd"),
    }[case]
    before = victim.read_bytes() if victim else None
    done = run(*base, *extra)
    assert done.returncode == 2 and option in done.stderr and "Traceback" not in done.stderr, (
        done.stderr
    )
    if victim is not None:
        assert victim.read_bytes() == before


def test_select_and_refine_never_write_over_their_inputs_or_each_other(demo, tmp_path):
    out = tmp_path / "s.json"
    done = run("select", demo / "demonstration.mcap", "--out", out, "--plot", out)
    assert done.returncode == 2 and "--plot" in done.stderr and "is also --out" in done.stderr
    held = tmp_path / "h.mcap"
    shutil.copy(demo / "demonstration.mcap", held)
    before = held.read_bytes()
    done = run("refine", demo / "demonstration.mcap", "--held-out", held, "--out", held)
    assert (
        done.returncode == 2
        and "would overwrite the input" in done.stderr
        and held.read_bytes() == before
    )
    done = run(
        "refine",
        demo / "demonstration.mcap",
        "--out",
        tmp_path / "r.npz",
        "--plot",
        tmp_path / "r.npz",
    )
    assert (
        done.returncode == 2
        and "is also --out" in done.stderr
        and not (tmp_path / "r.npz").exists()
    )


STOPPED_IN_A_CALLBACK = """
import os, signal, sys, time, weakref
from pipeline.cli import Terminated, _install_signal_handlers
_install_signal_handlers()
signum = getattr(signal, sys.argv[1])
class Thing:
    pass
thing = Thing()
ref = weakref.ref(thing, lambda _: os.kill(os.getpid(), signum))
try:
    del thing  # the signal lands in the weakref callback, where Python cannot raise
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        pass
    print("went on")
except KeyboardInterrupt as stop:
    print(type(stop).__name__)
"""


@pytest.mark.parametrize(
    ("sig", "stop"), [("SIGTERM", "Terminated"), ("SIGINT", "KeyboardInterrupt")]
)
def test_a_signal_in_a_callback_still_stops_the_command(sig, stop):
    """A signal landing in a weakref callback or ``__del__`` (an import's lock cleanup, once in a
    while) is raised again in the command's own code, not printed as ignored."""
    done = subprocess.run(
        [sys.executable, "-c", STOPPED_IN_A_CALLBACK, sig], capture_output=True, text=True
    )
    assert done.stdout.strip() == stop, done.stderr
    assert "Exception ignored" not in done.stderr and done.returncode == 0


STOPPED_IN_AN_ARROW_READ = """
import os, signal, sys
from pipeline.cli import _install_signal_handlers
_install_signal_handlers()
import pyarrow.lib
if sys.argv[2] == "pyarrow's":
    pyarrow.lib.enable_signal_handlers(True)  # what a command turns off as pyarrow loads
where = "lost"
try:
    with pyarrow.lib.SignalStopHandler():  # what pyarrow.csv.read_csv enters while it reads
        try:
            os.kill(os.getpid(), getattr(signal, sys.argv[1]))
            for _ in range(1000):
                pass
        except KeyboardInterrupt:
            where = "raised"
except KeyboardInterrupt:
    where = "late"
print(where)
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_during_a_pyarrow_read_is_python_s_to_raise(sig):
    """pyarrow's own handlers, swapped in while it reads a CSV, can lose a signal (a batch then ran
    to its end after Ctrl-C): a command leaves signals to Python's handlers, which raise at once."""

    def where(mode):
        done = subprocess.run(
            [sys.executable, "-c", STOPPED_IN_AN_ARROW_READ, sig, mode],
            capture_output=True,
            text=True,
        )
        return done.stdout.strip() or done.stderr

    assert where("python's") == "raised"
    assert where("pyarrow's") in ("late", "lost")


def test_sigterm_ends_a_database_build_with_143(tmp_path):
    build = subprocess.Popen(
        [*PIPELINE, "database", "build", "--out", str(tmp_path / "db.npz"), "--samples", "5000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ | {"SPIRALKIT_CACHE": str(tmp_path / "cache")},
    )
    time.sleep(4.0)  # well into the build (about 17 s at 5000 samples, nothing cached)
    build.send_signal(signal.SIGTERM)
    _, stderr = build.communicate(timeout=60)
    assert build.returncode == 143, stderr
    assert stderr.strip().splitlines()[-1] == "terminated" and "Traceback" not in stderr
    assert not (tmp_path / "db.npz").exists() and _leftovers(tmp_path) == []


def test_a_demo_stopped_in_its_play_step_exits_143(tmp_path):
    """Stopped while it plays: the play's files are whole, but the demo says it did not finish."""
    demo = subprocess.Popen(
        [*PIPELINE, "demo", "--out", str(tmp_path / "demo")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(600):  # the play step starts once the selection is written
        if (tmp_path / "demo" / "selection.png").exists():
            break
        time.sleep(0.05)
    time.sleep(0.3)
    demo.send_signal(signal.SIGTERM)
    stdout, stderr = demo.communicate(timeout=60)
    assert demo.returncode == 143, stderr
    assert "terminated" in stderr and "played" not in stderr and stdout == ""


def _not_a_file(tmp_path: Path, kind: str) -> Path:
    if kind == "fifo":
        path = tmp_path / "pipe"
        os.mkfifo(path)
        return path
    return Path("/dev/zero")


NOT_FILE_COMMANDS = ("sticks", "mapping", "family", "robot", "config", "target")

# Every case in one child process (the CLI in process there, as tests.test_cli.run calls it): a
# FIFO would hang a reader that does not check, and /dev/zero fill its memory, so none runs in the
# test's own process; one child instead of twelve saves half a minute of interpreter start-ups.
_EVERY_CASE = """
import json, sys
from tests.test_cli import run
done = {name: run(*args) for name, args in json.loads(sys.argv[1]).items()}
print(json.dumps({name: [d.returncode, d.stderr] for name, d in done.items()}))
"""


@pytest.fixture(scope="module")
def not_a_file(demo, tmp_path_factory):
    """Each command given a FIFO and /dev/zero where it reads a file: {(command, kind): (code,
    stderr)}."""
    cases = {}
    for kind in ("fifo", "zero"):
        tmp = tmp_path_factory.mktemp(f"not-a-file-{kind}")
        path = _not_a_file(tmp, kind)
        sel, sticks = demo / "selection.json", SAMPLES / "sticks.csv"
        args = {
            "sticks": ["play", sel, "--input", path, "--mcap", tmp / "s.mcap"],
            "mapping": [
                "play",
                sel,
                "--input",
                sticks,
                "--mcap",
                tmp / "s.mcap",
                "--mapping",
                path,
            ],
            "family": ["database", "build", "--out", tmp / "db.npz", "--family", path],
            "robot": ["database", "build", "--out", tmp / "db.npz", "--robot", path],
            "config": ["batch", SAMPLES, "--out", tmp / "b", "--config", path],
            "target": [
                "study",
                sel,
                "--interface",
                "spiral",
                "--operator",
                "model",
                "--target",
                path,
                "--trials",
                "1",
                "--out",
                tmp / "st",
            ],
        }
        cases |= {
            f"{command} {kind}": [str(a) for a in args[command]] for command in NOT_FILE_COMMANDS
        }
    done = subprocess.run(
        [sys.executable, "-c", _EVERY_CASE, json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parent.parent,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kind", ["fifo", "zero"])
@pytest.mark.parametrize("command", NOT_FILE_COMMANDS)
def test_a_pipe_or_a_device_is_refused_not_read(not_a_file, kind, command):
    """A FIFO would hang a reader, /dev/zero fill memory: both are refused before a byte is read."""
    code, stderr = not_a_file[f"{command} {kind}"]
    assert code == 2, stderr
    assert "not a regular file" in stderr and "Traceback" not in stderr
    assert len(stderr.strip().splitlines()) == 1


def test_a_toml_nested_fifty_thousand_deep_is_one_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    done = run("database", "build", "--out", tmp_path / "db.npz", "--family", deep)
    assert done.returncode == 2 and "nests deeper than 64 levels" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["refine", "{demo}/demonstration.mcap", "--out", "{tmp}/r.npz", "--seed", "-1"], "--seed"),
        (
            [
                "study",
                "{demo}/selection.json",
                "--interface",
                "spiral",
                "--operator",
                "model:-1",
                "--target",
                "modulated:3",
                "--trials",
                "1",
                "--out",
                "{tmp}/st",
            ],
            "--operator: 'model:-1'",
        ),
        (
            [
                "study",
                "{demo}/selection.json",
                "--interface",
                "spiral",
                "--operator",
                "model",
                "--target",
                "modulated:-1",
                "--trials",
                "1",
                "--out",
                "{tmp}/st",
            ],
            "--target: 'modulated:-1': SEED must be 0 or more",
        ),
    ],
)
def test_negative_seeds_are_one_line(demo, tmp_path, args, message):
    done = run(*(a.format(demo=demo, tmp=tmp_path) for a in args))
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, (
        done.stderr
    )


def test_a_cache_that_is_a_file_is_one_line_before_any_build(tmp_path):
    cache = tmp_path / "cache"
    cache.write_text("")
    done = run("demo", "--out", tmp_path / "d", env={"SPIRALKIT_CACHE": str(cache)})
    assert done.returncode == 2 and "SPIRALKIT_CACHE" in done.stderr and "is a file" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_a_damaged_cache_is_rebuilt_and_an_unwritable_home_falls_back(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    assert (
        run("demo", "--out", tmp_path / "d1", env={"SPIRALKIT_CACHE": str(cache)}).returncode == 0
    )
    (stored,) = cache.glob("*.npz")
    # cut short, as a full disk or a kill would leave it
    stored.write_bytes(stored.read_bytes()[:1000])
    done = run("demo", "--out", tmp_path / "d2", env={"SPIRALKIT_CACHE": str(cache)})
    assert (
        done.returncode == 0 and "is damaged" in done.stderr and "building it again" in done.stderr
    )
    env = {k: v for k, v in os.environ.items() if k != "SPIRALKIT_CACHE"} | {"HOME": "/proc"}
    done = subprocess.run(
        [*PIPELINE, "demo", "--out", str(tmp_path / "d3")], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0 and "cannot cache in /proc" in done.stderr, done.stderr


def _processes_mentioning(text: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


@pytest.mark.slow
def test_sigterm_stops_the_figures_workers_at_once(tmp_path):
    """Two workers with a queue of studies: after SIGTERM the command exits 143 within seconds, and
    no worker is left running its queue."""
    out = tmp_path / "figs"
    figures = subprocess.Popen(
        [
            *PIPELINE,
            "figures",
            "--out",
            str(out),
            "--operators",
            "3",
            "--trials",
            "30",
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(1200):  # until the studies are under way
        if list(out.glob("*/operator-*/study.json")):
            break
        time.sleep(0.05)
    figures.send_signal(signal.SIGTERM)
    # without the stop it runs the whole queue (minutes)
    _, stderr = figures.communicate(timeout=60)
    assert figures.returncode == 143 and "terminated" in stderr, stderr
    time.sleep(0.5)
    assert _processes_mentioning(str(out)) == []


def _robot_files(tmp_path: Path, joints: str) -> Path:
    (tmp_path / "r.urdf").write_text(
        f'<robot name="r"><link name="a"/><link name="b"/>{joints}</robot>'
    )
    (tmp_path / "r.toml").write_text(
        'urdf = "r.urdf"\n[end_effector]\nlink = "b"\nchain = ["j1"]\n'
    )
    return tmp_path / "r.toml"


def _joint(name: str, parent: str, child: str, velocity: str = "1") -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<limit lower="-1" upper="1" velocity="{velocity}"/></joint>'
    )


@pytest.mark.parametrize(
    "joints, message",
    [
        (_joint("j1", "a", "b") + _joint("j2", "b", "a"), "the joints form a loop through link"),
        (_joint("j1", "a", "b", "nan"), "limit velocity must be a finite number"),
        (_joint("j1", "a", "b", "0"), "limit velocity must be above 0"),
        (_joint("j1", "a", "b", "-2"), "limit velocity must be above 0"),
    ],
)
def test_a_robot_that_cannot_be_driven_is_one_line(tmp_path, joints, message):
    done = subprocess.run(
        [
            *PIPELINE,
            "database",
            "build",
            "--out",
            str(tmp_path / "db.npz"),
            "--robot",
            str(_robot_files(tmp_path, joints)),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, (
        done.stderr
    )


def test_a_family_with_a_nan_size_is_one_line(tmp_path):
    family = tmp_path / "f.toml"
    family.write_text("[family]\nsizes_m = [0.02, nan]\n")
    done = run("database", "build", "--out", tmp_path / "db.npz", "--family", family)
    assert done.returncode == 2 and "sizes_m: nan is not a finite number" in done.stderr, (
        done.stderr
    )


def test_a_selection_finds_its_database_beside_it_and_warns_of_another(
    tmp_path, database_path, demo
):
    """The database path is written relative to the selection's folder, so a moved folder still
    plays; a --database other than the one selected with is named in a warning."""
    from dictionary import load_database

    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copy(database_path, folder / "db.npz")
    done = run(
        "select",
        demo / "demonstration.mcap",
        "--database",
        "study/db.npz",
        "--out",
        "study/sel.json",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads((folder / "sel.json").read_text())["database"] == "db.npz"
    moved = shutil.move(folder, tmp_path / "elsewhere")
    done = run(
        "play",
        Path(moved) / "sel.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "s.mcap",
        cwd="/",
    )
    assert done.returncode == 0, done.stderr
    other = load_database(database_path)
    other.metadata["note"] = "edited"
    other.save(tmp_path / "other.npz")
    done = run(
        "play",
        Path(moved) / "sel.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "t.mcap",
        "--database",
        tmp_path / "other.npz",
    )
    assert done.returncode == 0 and "is not the database the selection was made with" in done.stderr


def test_a_movement_far_from_the_database_timing_is_warned_of():
    from ingest import IngestOptions, ingest_file

    options = dict(axes="-z,-x,y", scale=0.333)
    demo = ingest_file(
        SAMPLES / "spiral_a.csv", IngestOptions(**options, n_samples=200, duration_s=1200.0)
    )
    assert any(
        "plays 659x slower" in w or ("x slower" in w and "1200 s" in w)
        for w in demo.quality["warnings"]
    )
    usual = ingest_file(
        SAMPLES / "spiral_a.csv", IngestOptions(**options, n_samples=200, duration_s=1.2)
    )
    assert not any("database's spirals" in w for w in usual.quality["warnings"])


def test_a_nan_hand_offset_is_one_line(tmp_path):
    robot = _robot_files(tmp_path, _joint("j1", "a", "b"))
    robot.write_text(
        robot.read_text().replace('chain = ["j1"]', 'chain = ["j1"]\noffset_m = [0.0, nan, 0.0]')
    )
    done = run("database", "build", "--out", tmp_path / "db.npz", "--robot", robot)
    assert done.returncode == 2 and "offset_m must be three numbers" in done.stderr, done.stderr


def test_a_study_whose_target_or_script_changed_is_not_resumed(demo, tmp_path):
    def study(out, target, operator="model", trials=1):
        return run(
            "study",
            demo / "selection.json",
            "--interface",
            "spiral",
            "--operator",
            operator,
            "--target",
            target,
            "--trials",
            trials,
            "--out",
            out,
        )

    assert study(tmp_path / "a", "modulated:3").returncode == 0
    target = tmp_path / "target.json"
    shutil.copy(tmp_path / "a" / "target.json", target)
    first = study(tmp_path / "b", target)
    assert first.returncode == 0, first.stderr
    record = json.loads(target.read_text())
    record["path"] = (np.asarray(record["path"]) * 1.1).tolist()
    target.write_text(json.dumps(record))
    again = study(tmp_path / "b", target, trials=2)
    assert (
        again.returncode == 2
        and "the target" in again.stderr
        and "changed since this study began" in again.stderr
    )
    sticks = tmp_path / "st.csv"
    shutil.copy(SAMPLES / "sticks.csv", sticks)
    assert study(tmp_path / "c", "modulated:3", operator=sticks).returncode == 0
    sticks.write_text(sticks.read_text().replace("0.5", "0.4"))
    again = study(tmp_path / "c", "modulated:3", operator=sticks, trials=2)
    assert again.returncode == 2 and "the operator script changed" in again.stderr, again.stderr


def _errors(folder: Path) -> list[float]:
    import csv

    with open(folder / "trials.csv", newline="") as handle:
        return [float(r["error_rms_relative"]) for r in csv.DictReader(handle)]


@pytest.mark.slow  # a study killed and resumed, about 15 s: make test-slow (CI runs it)
def test_a_study_killed_mid_session_redoes_the_lost_session_and_ends_as_an_unbroken_one(
    demo, tmp_path
):
    """SIGKILL once a trial is in trials.csv: that session never wrote its recording. The rerun runs
    its trials again from the state the session began with, and the study ends as one never
    killed."""
    args = [
        "study",
        str(demo / "selection.json"),
        "--interface",
        "spiral",
        "--operator",
        "model:2",
        "--target",
        "modulated:4",
        "--trials",
        "3",
    ]
    killed = tmp_path / "killed"
    study = subprocess.Popen(
        [*PIPELINE, *args, "--out", str(killed)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    for _ in range(2400):
        if (killed / "trials.csv").is_file() and len(_errors(killed)) >= 1:
            break
        time.sleep(0.05)
    study.kill()
    study.wait()
    assert not (killed / "session-1.mcap").exists() and len(_errors(killed)) >= 1
    left = [p.name for p in killed.glob(".*.tmp")]  # the killed session's .rrd, half-written
    again = run(*args, "--out", killed)
    assert again.returncode == 0 and "recording is missing" in again.stderr, again.stderr
    whole = run(*args, "--out", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    assert _errors(killed) == _errors(tmp_path / "whole")
    assert (killed / "session-1.mcap").is_file()  # the lost session, redone under its own number
    assert left and not list(killed.glob(".*.tmp"))  # and what the kill left is gone


def test_a_killed_write_leaves_nothing_the_next_one_does_not_remove(tmp_path):
    """Temporary names carry their process's id: the next write of the same file removes what a dead
    process left, and leaves a live process's (a concurrent writer) and anyone else's alone."""
    from dictionary.files import temporary_path, write_atomic

    out = tmp_path / "result.json"
    child = subprocess.Popen(["sleep", "30"])
    try:
        stale = tmp_path / f".result.json.{_ended_pid()}-0123abcd.tmp"
        stale.write_text("half")
        busy = temporary_path(out).with_name(f".result.json.{child.pid}-89abcdef.tmp")
        busy.write_text("being written")
        theirs = tmp_path / ".result.json.someone-elses.tmp"
        theirs.write_text("not ours")
        write_atomic(out, lambda handle: handle.write(b"{}"))
        assert not stale.exists() and busy.exists() and theirs.exists() and out.read_text() == "{}"
    finally:
        child.kill()
        child.wait()


def _ended_pid() -> int:
    process = subprocess.Popen(["true"])
    process.wait()
    return process.pid


def test_a_batch_over_a_file_name_that_is_not_utf8_writes_its_tables(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(SAMPLES / "spiral_a.csv", data / "spiral_a.csv")
    # Latin-1 from an old export
    shutil.copy(SAMPLES / "spiral_b.csv", os.fsencode(data) + b"/\xffb.csv")
    (data / "pipeline.toml").write_text('axes = "-z,-x,y"\nscale = 0.333\n')
    done = run("batch", data, "--out", tmp_path / "out", "--json")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert sorted(r["path"] for r in table) == ["\\xffb.csv", "spiral_a.csv"]
    assert (
        all(r["status"] == "ok" for r in table)
        and (tmp_path / "out" / "\\xffb" / "selection.json").is_file()
    )


def test_a_movement_mostly_out_of_reach_is_warned_of():
    from pipeline.cli import _play_warnings
    from playback import ExecutionReport

    def execution(unreachable: int) -> ExecutionReport:
        return ExecutionReport(
            start_s=0.0,
            duration_s=1.2,
            hand_error_p95_m=0.0,
            time_scale=1.0,
            ease_s=0.4,
            ik_error_max_m=0.03,
            unreachable_samples=unreachable,
            ik_error_m=[0.0] * 200,
        )

    class Report:
        executions = (execution(179), execution(3))

    (warning,) = _play_warnings(Report())
    assert warning.startswith("movement 1: 179 of 200 samples were out of the robot's reach")


def test_a_held_out_demonstration_learned_from_is_one_line(demo, tmp_path):
    copy = tmp_path / "h.mcap"
    shutil.copy(demo / "demonstration.mcap", copy)
    done = run(
        "refine", demo / "demonstration.mcap", "--held-out", copy, "--out", tmp_path / "r.npz"
    )
    assert done.returncode == 2 and "--held-out: is also learned from" in done.stderr, done.stderr


@pytest.mark.parametrize(
    "change, message",
    [
        ({"time_s": [0.0, 5e5, 1e6]}, "time_s spans 1e+06 s"),
        ({"time_s": [0.0, 1.0, 1.0]}, "time_s increasing"),
        ({"path": [[0, 0, 0], [300, 0, 0], [0, 0, 0]]}, "path reaches 300 m"),
    ],
)
def test_a_target_that_is_no_hand_movement_is_one_line(demo, tmp_path, change, message):
    target = tmp_path / "t.json"
    target.write_text(
        json.dumps(
            {"path": [[0, 0, 0], [0.01, 0, 0], [0.02, 0.01, 0]], "time_s": [0, 0.5, 1.0]} | change
        )
    )
    done = run(
        "study",
        demo / "selection.json",
        "--interface",
        "direct",
        "--operator",
        "model",
        "--target",
        target,
        "--trials",
        "1",
        "--out",
        tmp_path / "st",
    )
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, (
        done.stderr
    )


def test_a_mesh_that_is_a_device_is_one_line(tmp_path):
    mesh = '<visual><geometry><mesh filename="/dev/zero"/></geometry></visual>'
    robot = _robot_files(tmp_path, _joint("j1", "a", "b"))
    urdf = tmp_path / "r.urdf"
    urdf.write_text(urdf.read_text().replace('<link name="b"/>', f'<link name="b">{mesh}</link>'))
    done = subprocess.run(
        [*PIPELINE, "database", "build", "--out", str(tmp_path / "db.npz"), "--robot", str(robot)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "/dev/zero: the mesh is not a regular file" in done.stderr, (
        done.stderr
    )


def test_sigterm_stops_a_two_worker_batch_in_seconds_with_its_tables(tmp_path):
    from tests.test_batch import _dataset

    data = _dataset(tmp_path / "data", copies=20)
    out = tmp_path / "out"
    batch = subprocess.Popen(
        [*PIPELINE, "batch", str(data), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(1200):  # until some results are in
        if len(list(out.glob("*/*/result.json"))) >= 3:
            break
        time.sleep(0.05)
    batch.send_signal(signal.SIGTERM)
    _, stderr = batch.communicate(timeout=60)  # what runs finishes its files; no more start
    assert batch.returncode == 143 and "terminated" in stderr, stderr
    assert (out / "results.parquet").is_file() and len(list(out.glob("*/*/result.json"))) < 60
    assert not list(out.rglob(".*.tmp"))


def _sweep_commands(demo: Path, tmp: Path) -> dict[str, tuple[list, str]]:
    """Each command with the output whose bytes a rerun must reproduce."""
    return {
        "ingest": (
            ["ingest", SAMPLES / "spiral_b.csv", "--out", tmp / "d.mcap", *SAMPLE_ARGS],
            "d.mcap",
        ),
        "select": (["select", demo / "demonstration.mcap", "--out", tmp / "s.json"], "s.json"),
        "play": (
            [
                "play",
                demo / "selection.json",
                "--input",
                SAMPLES / "sticks.csv",
                "--mcap",
                tmp / "p.mcap",
            ],
            "p.mcap",
        ),
        "refine": (
            ["refine", demo / "demonstration.mcap", "--out", tmp / "r.npz", "--passes", "3"],
            "r.npz",
        ),
    }


def _comparable(path: Path) -> bytes:
    """A file's bytes, less the fields that differ from run to run by design (a solver's
    timings)."""
    if path.suffix == ".json":
        record = json.loads(path.read_text())
        for key in ("solve_ms", "lambda_path_ms", "created"):
            record.pop(key, None)
        return json.dumps(record, sort_keys=True).encode()
    if path.suffix == ".npz":  # the arrays (a zip's entries carry the time they were written)
        with np.load(path, allow_pickle=False) as arrays:
            return repr({k: arrays[k].tobytes() for k in sorted(arrays.files)}).encode()
    from mcap.reader import make_reader

    # the messages; the metadata names the output's own path, which differs
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        return repr([(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]).encode()


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
@pytest.mark.parametrize("command", ["ingest", "select", "play", "refine"])
def test_a_signal_at_any_point_then_a_rerun_gives_the_same_file(demo, tmp_path, sig, command):
    """Stopped at several points (during start-up, reading, work, writing): the exit is the
    documented one, nothing half-written is left, and the same command run again writes the very
    file an unbroken run does."""
    whole = tmp_path / "whole"
    whole.mkdir()
    args, name = _sweep_commands(demo, whole)[command]
    assert run(*args).returncode == 0
    expected = _comparable(whole / name)
    for n, delay in enumerate((0.8, 1.6, 2.4, 3.2)):
        folder = tmp_path / f"cut{n}"
        folder.mkdir()
        args, name = _sweep_commands(demo, folder)[command]
        process = subprocess.Popen(
            [*PIPELINE, *map(str, args)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(delay)
        process.send_signal(sig)
        _, stderr = process.communicate(timeout=60)
        # 130 or 143 from the toolkit; killed by the signal itself before its handler is in place
        # (the shell shows 130 or 143 for that too); or done already
        assert process.returncode in {0, 130 if sig == signal.SIGINT else 143, -sig}, stderr
        assert "Traceback" not in stderr
        if sig != signal.SIGKILL:
            assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
        again = run(*args)
        assert again.returncode == 0, again.stderr
        assert _comparable(folder / name) == expected, (command, sig, delay)
        # a kill's leftovers, cleared too
        assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


@pytest.fixture
def read_only(tmp_path):
    """A folder bound read-only onto itself (needs root and mount, as the full-disk cases)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    (folder / "old.mcap").write_bytes(b"kept")
    _mount(folder, ["--bind", "-o", "ro", str(folder)], "a read-only bind")
    yield folder
    subprocess.run(["umount", str(folder)], check=False)


def test_a_read_only_folder_is_one_line_before_any_work(read_only, demo):
    for args in (
        ["ingest", SAMPLES / "spiral_a.csv", "--out", read_only / "d.mcap", *SAMPLE_ARGS],
        [
            "play",
            demo / "selection.json",
            "--input",
            SAMPLES / "sticks.csv",
            "--mcap",
            read_only / "s.mcap",
        ],
        ["batch", SAMPLES, "--out", read_only / "b"],
    ):
        done = run(*args)
        # refused by the outputs' check before any work (2), or by the machine-fault boundary (74)
        assert done.returncode in (2, 74) and "Read-only file system" in done.stderr, (
            args,
            done.stderr,
        )
        assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in read_only.iterdir()) == ["old.mcap"]
