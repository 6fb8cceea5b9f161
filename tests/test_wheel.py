"""The package as users get it: a wheel, installed in a fresh environment outside the repository."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _source_copy(target: Path) -> Path:
    """The checkout's files as git knows them (a build writes build/ and egg-info beside its
    source)."""
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    for name in listed:
        source = REPO / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


@pytest.mark.slow
def test_a_wheel_installed_outside_the_repository_runs_the_demo(tmp_path):
    source = _source_copy(tmp_path / "source")
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "-q",
            "-w",
            str(tmp_path / "dist"),
            str(source),
        ],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stderr
    wheel = next((tmp_path / "dist").glob("spiralkit-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    # The dependencies come from the test environment (a path, so its editable install is not
    # active); the toolkit itself only from the wheel.
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    installed = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "-q", str(wheel)],
        capture_output=True,
        text=True,
    )
    assert installed.returncode == 0, installed.stderr
    away = tmp_path / "elsewhere"
    away.mkdir()
    env = os.environ | {"SPIRALKIT_CACHE": str(tmp_path / "cache")}
    where = subprocess.run(
        [str(python), "-c", "import pipeline, playback; print(pipeline.__file__)"],
        cwd=away,
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout
    assert where.startswith(site), where  # not the checkout
    demo = subprocess.run(
        [str(venv / "bin" / "pipeline"), "demo", "--out", "out", "--json"],
        cwd=away,
        capture_output=True,
        text=True,
        env=env,
    )
    assert demo.returncode == 0, demo.stderr
    result = json.loads(demo.stdout)
    assert result["selected"][0] == 56 and (away / "out" / "playback.rrd").is_file()
    assert result["max_joint_limit_violation_rad"] == 0.0
    layout = subprocess.run(
        [
            str(python),
            "-c",
            "import json, playback; "
            "print(sorted(json.loads(playback.foxglove_layout().read_text())['configById']))",
        ],
        cwd=away,
        capture_output=True,
        text=True,
        env=env,
    )
    # the package data shipped
    assert layout.returncode == 0 and "3D!scene" in layout.stdout, layout.stderr
