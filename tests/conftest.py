"""Shared fixtures: the default database is built once per session into a temporary cache."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SAMPLES = REPO / "samples"
SHARED_MOCAP = REPO.parent / "shared" / "mocap" / "phoenix-visualeyez"
SAMPLE_OPTIONS = {"axes": "-z,-x,y", "scale": 0.333}


@pytest.fixture(scope="session", autouse=True)
def _cache(tmp_path_factory):
    os.environ["SPIRALKIT_CACHE"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session")
def robot():
    from playback import load_robot

    return load_robot()


@pytest.fixture(scope="session")
def database():
    from pipeline import resolve_database

    db, _ = resolve_database(None)
    return db


@pytest.fixture(scope="session")
def database_path(database):
    from pipeline import default_database_path

    return default_database_path()


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
