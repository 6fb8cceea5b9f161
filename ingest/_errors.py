"""The error ingestion raises for bad input: the CLI turns it into one line and exit code 2."""

from __future__ import annotations

from pathlib import Path

from dictionary import InputError


class IngestError(InputError):
    """A recording that cannot be read or cleaned.

    The message reads ``FILE:LINE: problem; what to try``, with the line (or
    a field name) where one is known, so a user can go straight to it.

    Parameters
    ----------
    path : str or Path
        The recording.
    problem : str
    line : int, optional
    hint : str, optional
    field : str, optional
    """

    def __init__(
        self,
        path: str | Path,
        problem: str,
        *,
        line: int | None = None,
        hint: str | None = None,
        field: str | None = None,
    ):
        super().__init__(problem, path=path, line=line, hint=hint, field=field)
