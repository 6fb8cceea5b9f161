"""Wall-clock columns: one UTC form in every table, a timestamp type that polars, duckdb and pandas
read.

Rows carry the time as ISO 8601 text ending in ``Z`` (JSON-able, as in
``result.json``); tables store it as ``timestamp[us, tz=UTC]``; the CSV twin
keeps the text.
"""

from __future__ import annotations

from datetime import UTC, datetime


def utc_now() -> str:
    """Now, as ``2026-12-17T13:48:35.123456Z``."""
    return _iso(datetime.now(UTC))


def _iso(when: datetime) -> str:
    return when.astimezone(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


def as_utc(value: object) -> datetime | None:
    """A row's time (ISO text with ``Z`` or an offset, or a datetime) as an aware UTC datetime; None
    stays."""
    if value is None or value == "":
        return None
    when = value if isinstance(value, datetime) else datetime.fromisoformat(str(value))
    return (when if when.tzinfo else when.replace(tzinfo=UTC)).astimezone(UTC)


def as_text(value: object) -> object:
    """A datetime read back from a table, as the rows carry it; anything else unchanged."""
    return _iso(value) if isinstance(value, datetime) else value


def timestamp_type():
    """The Arrow type of every time column."""
    import pyarrow as pa

    return pa.timestamp("us", tz="UTC")
