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


@pytest.fixture(scope="session")
def paper_database():
    """The paper's database (its tilt family), for what the paper claims of it."""
    from pipeline import resolve_database

    db, _ = resolve_database(None, paper=True)
    return db


@pytest.fixture(scope="session")
def paper_database_path(paper_database):
    from pipeline import default_database_path

    return default_database_path(paper=True)


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def assert_utc_times(parquet, column: str) -> None:
    """A time column reads as a UTC timestamp in pyarrow, polars and duckdb, and its CSV twin parses
    too."""
    from datetime import UTC, datetime, timedelta

    import duckdb
    import polars as pl
    import pyarrow as pa
    import pyarrow.parquet as pq

    assert pq.read_schema(parquet).field(column).type == pa.timestamp("us", tz="UTC")
    frame = pl.read_parquet(parquet)
    assert frame.schema[column] == pl.Datetime("us", "UTC")
    now = datetime.now(UTC)
    assert all(now - timedelta(hours=1) < t <= now for t in frame[column].drop_nulls())
    ((kind,),) = duckdb.sql(
        f"select typeof({column}) from read_parquet('{parquet}') limit 1"
    ).fetchall()
    assert kind == "TIMESTAMP WITH TIME ZONE"
    text = pl.read_csv(parquet.with_suffix(".csv"), infer_schema=False)[column]
    parsed = text.str.to_datetime(time_zone="UTC")
    assert parsed.drop_nulls().to_list() == frame[column].drop_nulls().to_list()
