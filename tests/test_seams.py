"""Each seam takes a newcomer's module as it is: a reader, a family or an interface, with no other
edits."""

import sys
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from dictionary.plugins import load_plugins


def test_a_module_dropped_in_a_plugin_package_is_found(tmp_path, monkeypatch):
    package = tmp_path / "labplugins"
    package.mkdir()
    (package / "__init__.py").write_text("FOUND = []\n")
    (package / "circles.py").write_text("from labplugins import FOUND\nFOUND.append('circles')\n")
    (package / "_helpers.py").write_text("raise RuntimeError('private modules are not plugins')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import labplugins

    load_plugins("labplugins", labplugins.__path__, "spiralkit.nothing-registered-here")
    assert labplugins.FOUND == ["circles"]
    for name in [n for n in sys.modules if n.startswith("labplugins")]:
        monkeypatch.delitem(sys.modules, name)


def test_a_third_interface_runs_in_the_same_loop(tmp_path, robot):
    """A new mode is one class: here the hand traces a small square, execute-free, in the one
    ControlLoop."""
    from mcap_ros2.reader import read_ros2_messages

    from playback import (
        ControlLoop,
        ScriptedSticks,
        SessionSinks,
        Track,
        make_interface,
        registered_interfaces,
    )
    from playback.interfaces import register_interface, unregister_interface

    @register_interface
    class Square:
        name, n_weights, finished = "square", 0, False

        def __init__(self, side_m):
            self.side_m = side_m

        @classmethod
        def from_scene(cls, scene, *, side_m=0.02, **_):
            return cls(side_m)

        def begin(self, log, home):
            pass

        def step(self, tick):
            corner = int(tick.time_s // 0.5) % 4
            offset = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])[corner] * self.side_m
            return Track(target=np.array([0.0, offset[0], offset[1]]))

        def settings(self):
            return {"side_m": self.side_m}

    try:
        assert "square" in registered_interfaces()
        rows = ["time_s,axis0,axis1,axis2,axis3"] + [f"{i * 0.01:.2f},0,0,0,0" for i in range(200)]
        (tmp_path / "still.csv").write_text("\n".join(rows) + "\n")
        with ScriptedSticks(tmp_path / "still.csv") as pad:
            report = ControlLoop(
                robot,
                make_interface("square", None, side_m=0.03),
                pad,
                SessionSinks(mcap=tmp_path / "s.mcap", rrd=tmp_path / "s.rrd"),
            ).run()
        assert report.interface == "square" and report.settings["side_m"] == 0.03
        assert report.tracked_ticks == 200 and report.max_joint_limit_violation_rad == 0.0
        states = list(read_ros2_messages(str(tmp_path / "s.mcap"), topics=["/joint_states"]))
        assert len(states) == 201 and report.hand_error_p95_m < 0.03
    finally:
        unregister_interface("square")


def test_a_third_family_builds_a_database(robot):
    from dictionary import DatabaseError, family_from_dict, minimum_jerk, register_family
    from dictionary.families import unregister_family
    from pipeline import build_database

    @register_family
    @dataclass(frozen=True)
    class Circles:
        kind: ClassVar[str] = "circle"
        radii_m: tuple[float, ...] = (0.01, 0.02)
        duration_s: float = 1.0

        @property
        def n_bases(self):
            return len(self.radii_m)

        @property
        def duration(self):
            return self.duration_s

        def params(self):
            return [
                {"index": i, "radius_m": r, "group": "circles"} for i, r in enumerate(self.radii_m)
            ]

        def generate(self, n_samples):
            angle = 2 * np.pi * minimum_jerk(np.linspace(0, 1, n_samples))
            out = np.stack(
                [
                    np.stack([np.zeros_like(angle), r * np.sin(angle), r * (1 - np.cos(angle))], 1)
                    for r in self.radii_m
                ]
            )
            return out, np.linspace(0, self.duration_s, n_samples)

        def labels(self):
            return [f"circle r={r * 100:.0f}cm" for r in self.radii_m]

        def to_dict(self):
            return {"kind": self.kind, "radii_m": list(self.radii_m), "duration_s": self.duration_s}

    try:
        family = family_from_dict({"kind": "circle", "radii_m": [0.01, 0.015, 0.02]})
        db = build_database(family, samples=40, robot=robot)
        assert db.n_bases == 3 and db.labels() == ["circle r=1cm", "circle r=2cm", "circle r=2cm"]
        assert db.metadata["family"]["kind"] == "circle" and db.metadata["family_kind"] == "circle"
        with pytest.raises(DatabaseError, match="unknown circle family keys"):
            family_from_dict({"kind": "circle", "sizes_m": [0.01]})
    finally:
        unregister_family("circle")


POSITION_PLUGIN = '''"""Position control: the sticks' deflection is the hand's offset from home."""

import numpy as np

from playback import Track
from playback.interfaces import register_interface


@register_interface
class PositionInterface:
    name = "position"
    trial_kind = "track"
    finished = False
    n_weights = 0

    def __init__(self, reach_m=0.04):
        self.reach_m = reach_m
        self.target = np.zeros(3)

    @classmethod
    def from_scene(cls, scene, *, reach_m=0.04, **_):
        return cls(reach_m)

    def begin(self, log, home):
        pass

    def step(self, tick):
        axes = np.nan_to_num(np.clip(np.asarray(tick.pad.axes, dtype=float), -1, 1))
        self.target = self.reach_m * np.array([axes[3], -axes[0], axes[1]])
        return Track(target=self.target.copy())

    def settings(self):
        return {"reach_m": self.reach_m}
'''


def _installed_plugin(root):
    """A distribution on PYTHONPATH that registers one interface through an entry point, as pip
    would."""
    (root / "labinterfaces").mkdir(parents=True)
    (root / "labinterfaces" / "__init__.py").write_text("")
    (root / "labinterfaces" / "position.py").write_text(POSITION_PLUGIN)
    info = root / "labinterfaces-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: labinterfaces\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[spiralkit.interfaces]\nposition = labinterfaces.position\n"
    )
    return {"PYTHONPATH": str(root)}


@pytest.mark.slow  # about 40 s: five commands in their own processes
def test_an_installed_interface_is_played_studied_planned_and_drawn(tmp_path):
    """A lab's interface, installed beside the toolkit and edited nowhere else, shows in every
    --help and runs in play, study run, study plan and figures."""
    import json

    from tests.conftest import SAMPLES
    from tests.test_cli import run

    env = _installed_plugin(tmp_path / "site")
    for command in (["play"], ["study", "run"], ["figures"]):
        shown = run(*command, "--help", env=env | {"COLUMNS": "200"})
        assert "position" in shown.stdout, shown.stdout
    demo = run("demo", "--out", tmp_path / "demo", env=env)
    assert demo.returncode == 0, demo.stderr
    selection = tmp_path / "demo" / "selection.json"
    played = run(
        "play",
        selection,
        "-i",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "p.mcap",
        "--interface",
        "position",
        "--json",
        env=env,
    )
    assert played.returncode == 0, played.stderr
    assert json.loads(played.stdout)["settings"]["reach_m"] == 0.04

    studied = run(
        "study",
        selection,
        "--interface",
        "position",
        "--operator",
        "model:1",
        "--target",
        "modulated:1",
        "--trials",
        "2",
        "--out",
        tmp_path / "study",
        "--json",
        env=env,
    )
    assert studied.returncode == 0, studied.stderr
    summary = json.loads(studied.stdout)
    assert summary["trials"] == 2 and summary["oracles"]["position"] is None  # it brings no oracle
    assert summary["oracles"]["direct"] <= 0.05 and summary["interface"] == "position"

    plan = run(
        "study",
        "plan",
        selection,
        "--participants",
        "3",
        "--interfaces",
        "spiral,position,direct",
        "--out",
        tmp_path / "plan.json",
        env=env,
    )
    assert plan.returncode == 0, plan.stderr
    assert json.loads((tmp_path / "plan.json").read_text())["interfaces"] == [
        "spiral",
        "position",
        "direct",
    ]

    drawn = run(
        "figures",
        "--out",
        tmp_path / "fig",
        "--operators",
        "1",
        "--trials",
        "2",
        "--interface",
        "position",
        "--json",
        env=env,
    )
    assert drawn.returncode == 0, drawn.stderr
    numbers = json.loads(drawn.stdout)
    assert "position" in numbers["fig6"] and "position_trial_2" in numbers["fig7"]
    assert numbers["learning"]["position"]["per_seed"][0]["oracle"] is None


def test_an_unknown_interface_is_refused_with_the_registered_ones(tmp_path):
    from tests.test_cli import run

    done = run(
        "study",
        tmp_path / "s.json",
        "--interface",
        "nope",
        "--operator",
        "model",
        "--target",
        "basis:0",
        "--out",
        tmp_path / "o",
    )
    assert done.returncode == 2 and "'nope' is not one of 'spiral', 'direct'" in done.stderr
    assert "'counterbalanced'" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    planned = run(
        "study",
        "plan",
        tmp_path / "s.json",
        "--participants",
        "2",
        "--interfaces",
        "spiral,nope",
        "--out",
        tmp_path / "plan.json",
    )
    assert planned.returncode == 2 and "no interface 'nope'" in planned.stderr, planned.stderr


def test_a_study_refuses_an_interface_it_cannot_score():
    from playback import PlaybackError, trial_kind
    from playback.interfaces import register_interface, unregister_interface

    @register_interface
    class Odd:
        name, trial_kind, n_weights = "odd", "dance", 0

    try:
        assert trial_kind("spiral") == "execute" and trial_kind("direct") == "track"
        with pytest.raises(PlaybackError, match="has trial_kind 'dance'"):
            trial_kind("odd")
    finally:
        unregister_interface("odd")


def test_a_registry_lists_its_built_ins_first_however_they_were_imported():
    import subprocess
    import sys

    code = (
        "import ingest.formats.vz_wide, playback.interfaces.direct\nfrom ingest.formats import "
        "readers\nfrom playback import registered_interfaces\nprint(list(readers())[:4], "
        "list(registered_interfaces())[:2])"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "['mcap', 'c3d', 'vz-long', 'vz-wide'] ['spiral', 'direct']"
