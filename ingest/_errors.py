"""The error ingestion raises for bad input: the CLI turns it into one line and exit code 2."""

from __future__ import annotations

from pathlib import Path


class IngestError(ValueError):
    """A recording that cannot be read or cleaned.

    The message reads ``FILE:LINE: problem; what to try``, with the line (or
    a field name) where one is known, so a user can go straight to it.
    """

    def __init__(self, path: str | Path, problem: str, *, line: int | None = None, hint: str | None = None):
        self.path = Path(path)
        self.line = line
        self.problem = problem
        self.hint = hint
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}" + (f"; {hint}" if hint else ""))
