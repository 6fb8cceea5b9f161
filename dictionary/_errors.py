"""Input errors: one structured base for all four rooms, which the CLI turns into one line and exit
code 2."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

# A message names an option as a Python caller passes it, in backticks (`max_gap_s`); the CLI shows
# the flag.
_NAMED = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)`")


def printable(text: str) -> str:
    """A file name or value as one line: control characters (a newline in a file name) escaped.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
        ``text`` with control characters written as escapes, on one line.
    """
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def as_flags(text: str, flags: Mapping[str, str]) -> str:
    """A message as the command line says it: each backticked option that ``flags`` knows, as its
    flag.

    Library messages name options as a Python caller passes them
    (`` `max_gap_s` ``); the CLI maps each to the flag the user typed
    (``--max-gap``, ``-k``). Names ``flags`` does not know are left as they are.

    Parameters
    ----------
    text : str
    flags : mapping of str to str
        Option name (an attribute, e.g. ``max_gap_s``) to its flag.

    Returns
    -------
    str
    """
    return _NAMED.sub(lambda m: flags.get(m.group(1), m.group(0)), text)


class InputError(ValueError):
    """Input the toolkit cannot use, said in one line: ``WHERE: problem; what to try``.

    Parameters
    ----------
    problem : str
        What is wrong. Given alone, it is the whole message (the older form,
        where the caller has already named the file).
    path : str or Path, optional
        The file (or the option, such as ``--scale``) the problem is in.
    line : int, optional
        The 1-based line in that file.
    field : str, optional
        The key, column or element that is wrong.
    hint : str, optional
        What to do about it.
    """

    def __init__(
        self,
        problem: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        field: str | None = None,
        hint: str | None = None,
    ):
        self.path = Path(path) if path is not None else None
        self.problem, self.line, self.field, self.hint = problem, line, field, hint
        where = printable(str(path)) if path is not None else ""
        if line is not None:
            where += f":{line}"
        if field is not None:
            where += f"{': ' if where else ''}{field}"
        text = f"{where}: {problem}" if where else problem
        super().__init__(printable(text + (f"; {hint}" if hint else "")))


class DatabaseError(InputError):
    """A database file, family or selection request that cannot be used, with what to do about it.

    Parameters
    ----------
    problem, path, line, field, hint
        As ``InputError``: what is wrong, where (file, line, field) and what to do.
    """
