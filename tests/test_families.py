"""A second movement family through the whole toolkit: build, plot, select and play
figure-eights."""

import json

import numpy as np
import pytest

from dictionary import FAMILIES, DatabaseError, FigureEights, SpiralFamily, family_from_dict
from tests.test_align import _recording_of
from tests.test_cli import run


def test_families_come_from_the_registry():
    assert {"spiral", "figure_eight"} <= set(FAMILIES)
    assert isinstance(family_from_dict({}), SpiralFamily)
    eights = family_from_dict({"kind": "figure_eight", "widths_m": [0.02, 0.03]})
    assert isinstance(eights, FigureEights) and eights.n_bases == 16
    assert family_from_dict(eights.to_dict()) == eights  # to_dict / from_dict round trip
    with pytest.raises(DatabaseError, match="unknown family kind 'circle'.*figure_eight"):
        family_from_dict({"kind": "circle"})
    trajectories, time_s = eights.generate(100)
    assert trajectories.shape == (16, 100, 3) and np.allclose(trajectories[:, 0], 0.0)
    # a figure-eight comes back to its start
    assert np.allclose(trajectories[:, -1], 0.0, atol=1e-12)


def _write_csv(path, t, positions_mm):
    """A Visualeyez-style wide CSV of one LED, lab frame (+Y up, the person facing -Z)."""
    rows = ["frame,time (s),LED1 X,LED1 Y,LED1 Z"]
    rows += [
        f"{i},{ti:.4f},{x:.3f},{y:.3f},{z:.3f}"
        for i, (ti, (x, y, z)) in enumerate(zip(t, positions_mm, strict=True))
    ]
    path.write_text("\n".join(rows) + "\n")


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_figure_eights_build_plot_select_and_play(tmp_path):
    (tmp_path / "eights.toml").write_text(
        '[family]\nkind = "figure_eight"\nwidths_m = [0.02, 0.03, 0.04]\n'
    )
    db = tmp_path / "eights.npz"
    built = run("database", "build", "--family", tmp_path / "eights.toml", "--out", db, "--json")
    assert built.returncode == 0, built.stderr
    info = json.loads(run("database", "info", db, "--json").stdout)
    assert info["family"]["kind"] == "figure_eight" and info["n_bases"] == 24
    assert run("database", "plot", db, "--out", tmp_path / "db.png").returncode == 0
    assert (tmp_path / "db.png").stat().st_size > 10_000
    from dictionary import load_database

    stored = load_database(db)
    robot_path = stored.trajectories[13] * 3.0  # a person's figure-eight, three times the robot's
    t, path = _recording_of(robot_path, start_s=1.0, duration_s=1.4)
    lab = np.stack([-path[:, 1], path[:, 2], -path[:, 0]], axis=1) * 1e3 + [400.0, 1200.0, 900.0]
    _write_csv(tmp_path / "eight.csv", t, lab)
    assert (
        run(
            "ingest",
            tmp_path / "eight.csv",
            "--axes=-z,-x,y",
            "--scale",
            "0.333",
            "--database",
            db,
            "--out",
            tmp_path / "d.mcap",
        ).returncode
        == 0
    )
    selected = run(
        "select", tmp_path / "d.mcap", "--database", db, "--out", tmp_path / "s.json", "--json"
    )
    assert selected.returncode == 0, selected.stderr
    sel = json.loads(selected.stdout)
    assert 13 in sel["selected"] and sel["relative_error"] < 0.1
    assert sel["selected_labels"][sel["selected"].index(13)].startswith("#13 8 w=")
    played = run(
        "play",
        tmp_path / "s.json",
        "--input",
        tmp_path.parent / "none.csv",
        "--mcap",
        tmp_path / "p.mcap",
    )
    assert played.returncode == 2  # a missing stick file: one line
    from tests.conftest import SAMPLES

    played = run(
        "play",
        tmp_path / "s.json",
        "--input",
        SAMPLES / "sticks.csv",
        "--mcap",
        tmp_path / "p.mcap",
        "--rrd",
        tmp_path / "p.rrd",
        "--json",
    )
    assert played.returncode == 0, played.stderr
    report = json.loads(played.stdout)
    assert len(report["executions"]) >= 1 and report["max_joint_limit_violation_rad"] == 0.0
    assert report["hand_error_p95_m"] < 2e-3
