"""Small file helpers every room uses: atomic writes, TOML tables, content hashes.

Public so that ingest, playback and pipeline share one implementation
(``from dictionary.files import write_atomic``) instead of reaching into a
private module.
"""

from __future__ import annotations

import functools
import glob
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import orjson

__all__ = [
    "UMASK",
    "TEXT_LIMIT_BYTES",
    "check_output",
    "check_outputs",
    "check_regular",
    "file_sha256",
    "read_text",
    "read_toml",
    "remove_stale_temporaries",
    "temporary_path",
    "write_atomic",
]

# a settings file, a URDF, a stick script or a JSON result: far below this
TEXT_LIMIT_BYTES = 64 << 20
# tables nested deeper than any real settings file (Python's parser recurses per level)
TOML_DEPTH = 64

NAME_MAX_BYTES = 255  # a file name's limit on every file system users write to
# what of the output's own name a temporary name keeps: '.NAME.' + 8 random + '.tmp' fits
_TMP_BYTES = 200


def _short(name: str, limit: int = _TMP_BYTES) -> str:
    """``name`` cut to ``limit`` bytes of UTF-8, never inside a character (bytes that are not UTF-8
    dropped)."""
    return os.fsencode(name)[:limit].decode("utf-8", errors="ignore") or "out"


_STALE = re.compile(r"^\..+\.(\d+)-[0-9a-f]{8}\.tmp$")


def remove_stale_temporaries(folder: str | Path, output: str | Path | None = None) -> list[Path]:
    """Remove the temporary files in ``folder`` (of ``output`` alone, if given) that a killed run of
    the toolkit left: named by :func:`temporary_path` with the id of a process that no longer runs.
    Others' files are never touched."""
    removed = []
    pattern = f".{glob.escape(_short(Path(output).name))}.*.tmp" if output is not None else ".*.tmp"
    for entry in Path(folder).glob(pattern):
        m = _STALE.match(entry.name)
        if m is None or _alive(int(m[1])):
            continue
        entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def temporary_path(path: str | Path) -> Path:
    """A temporary name beside ``path``, unique to this process and call, that fits in 255 bytes:
    ``.NAME.<pid>-<random>.tmp``. Two runs writing the same output never share one."""
    import secrets

    path = Path(path)
    return path.with_name(f".{_short(path.name)}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


UMASK = _umask()  # read once: setting it to read it is not thread-safe


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(binary_file)`` on a temporary file beside ``path``, then rename it into place.

    A reader never sees half a file, and a failure (or Ctrl-C) leaves the
    old file, if any, untouched and no temporary file behind.

    Parameters
    ----------
    path : str or Path
    write : callable(binary file)

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path.parent, path)  # what a killed earlier write of this file left
    # carries this process's id: a later run can tell it was left by a kill
    tmp = temporary_path(path)
    # as readable as any other result
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def check_regular(
    path: str | Path, what: str, error: type[Exception], limit: int | None = None
) -> Path:
    """``path`` if it is a regular file (not a FIFO, a device, a folder) of at most ``limit`` bytes,
    else ``error`` in one line: a pipe that never ends or ``/dev/zero`` is refused before it is
    read."""
    import stat

    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        kind = (
            "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a pipe or a device)"
        )
        raise error(f"{path}: the {what} is {kind}; name a file")
    if limit is not None and info.st_size > limit:
        raise error(
            f"{path}: the {what} is {info.st_size / 2**20:.0f} MB, more than a {what} can be "
            f"({limit >> 20} MB)"
        )
    return path


def read_text(path: str | Path, what: str, error: type[Exception], encoding: str = "utf-8") -> str:
    """A settings-sized text file, checked by :func:`check_regular` first; ``error`` in one line
    otherwise."""
    path = check_regular(path, what, error, TEXT_LIMIT_BYTES)
    try:
        with open(path, "rb") as handle:
            # bounded even if the file grows while it is read
            data = handle.read(TEXT_LIMIT_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > TEXT_LIMIT_BYTES:
        raise error(f"{path}: the {what} grew past {TEXT_LIMIT_BYTES >> 20} MB while it was read")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(f"{path}: the {what} is not {encoding} text (byte {exc.start})") from None


def _toml_depth(text: str) -> int:
    """How deep brackets and braces nest outside strings: a bound checked before tomllib
    recurses."""
    depth = deepest = 0
    quote = None
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
        elif ch == "\n" and depth <= 0:
            depth = 0
    return deepest


def read_toml(path: str | Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """A TOML file's table, or ``error`` with one line naming the file (and line) when it is
    missing, not a regular file, too large, nested deeper than TOML_DEPTH, or not TOML.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for the message ("config file", "mapping file", ...).
    error : type
        The exception to raise (an ``InputError``).

    Returns
    -------
    dict
    """
    import tomllib

    text = read_text(path, what, error)
    if _toml_depth(text) > TOML_DEPTH:
        raise error(f"{path}: the {what} nests deeper than {TOML_DEPTH} levels")
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise error(f"{path}: not a readable TOML {what} ({exc})") from None


@functools.lru_cache(maxsize=256)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str:
    """The file's SHA-256, remembered while its size and modification time stay the same.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    stat = os.stat(path)
    return _sha256(str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)


def check_output(path: str | Path, *inputs: str | Path | None, what: str = "`out`") -> Path:
    """``path`` as an output, before any work: not a folder, not one of the inputs (by file or by
    name).

    Raises InputError naming the option, so a recording is never overwritten by its own conversion.
    """
    from dictionary._errors import InputError

    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder; name a file to write", path=path, field=what)
    for source in inputs:
        if source is None:
            continue
        source = Path(source)
        same = path.resolve() == source.resolve()
        if not same and path.exists() and source.exists():
            same = os.path.samefile(path, source)
        if same:
            raise InputError(
                f"would overwrite the input {source}",
                path=path,
                field=what,
                hint="write to another file",
            )
    _check_writable(path, what)
    return path


def check_outputs(
    outputs: dict[str, str | Path | None], inputs: tuple[str | Path | None, ...] = ()
) -> None:
    """Every output of a command, before any work: each one a file to write (not ``-``, not a
    folder), none of them an input, and no two of them the same file. ``outputs`` maps each option
    (``--out``) to its path.

    Raises InputError naming the option, so no command overwrites what it reads or writes twice."""
    from dictionary._errors import InputError

    given = [(option, Path(path)) for option, path in outputs.items() if path is not None]
    for option, path in given:
        if str(path) == "-":
            raise InputError(
                "writing to standard output is not supported here",
                path=path,
                field=option,
                hint="name a file",
            )
        check_output(path, *inputs, what=option)
    for i, (option, path) in enumerate(given):
        for other, other_path in given[:i]:
            if _same(path, other_path):
                raise InputError(
                    f"is also {other}", path=path, field=option, hint="name two different files"
                )


def _same(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    return a.exists() and b.exists() and os.path.samefile(a, b)


def _check_writable(path: Path, what: str) -> None:
    """The nearest existing folder above ``path`` must be a folder we can create a file in (tried,
    not guessed: root passes every permission check, and /proc or /sys refuse files whatever the
    mode bits say)."""
    from dictionary._errors import InputError

    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(
            f"{folder} is a file, not a folder", path=path, field=what, hint="choose another place"
        )
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(
            f"cannot write in {folder} ({exc.strerror or exc})",
            path=path,
            field=what,
            hint="choose a folder you can write to",
        ) from None


def write_json(path: str | Path, record: Mapping[str, Any]) -> Path:
    """A record (a selection, a report) as JSON, atomically; a relative ``database`` is written
    relative to the file's own folder, so a folder moved whole still finds it.

    Parameters
    ----------
    path : str or Path
    record : mapping of str
        Plain JSON types (a dict or a typed record of one); NaN and infinity are refused.

    Returns
    -------
    Path
    """
    database = record.get("database")
    if isinstance(database, str) and not Path(database).is_absolute() and Path(database).exists():
        record = {
            **record,
            "database": os.path.relpath(Path(database).resolve(), Path(path).resolve().parent),
        }
    text = readable_json(record) + "\n"
    write_atomic(Path(path), lambda handle: handle.write(text.encode()))
    return Path(path)


def readable_json(value, depth: int = 0) -> str:
    """JSON with a line per key of the first two levels and each value on one line: readable, and
    each value written in one call of a compiled encoder (``indent`` makes json fall back to
    Python: ten times slower on a selection)."""
    if isinstance(value, Mapping) and value and depth < 2:
        pad = " " * (depth + 1)
        items = ",\n".join(
            f"{pad}{json.dumps(str(k))}: {readable_json(v, depth + 1)}" for k, v in value.items()
        )
        return "{\n" + items + "\n" + " " * depth + "}"
    return _one_line(value)


def _one_line(value) -> str:
    """``json.dumps(value, allow_nan=False)``'s value, by orjson where it gives the same: 25 times
    faster on a selection's arrays (it formats floats in compiled code; numbers below 1e-4 come out
    as 1.5e-7 where json writes 1.5e-07, the same double).

    orjson writes NaN and infinity as null, UTF-8 where json escapes to ASCII, and refuses what
    json takes (integers past 64 bits, keys that are not strings, numpy scalars): any of those,
    and json writes the value itself, refusals included."""
    try:
        text = orjson.dumps(value).decode()
    except (TypeError, orjson.JSONEncodeError):
        return json.dumps(value, allow_nan=False)
    if "null" in text or not text.isascii():
        return json.dumps(value, allow_nan=False)
    return text
