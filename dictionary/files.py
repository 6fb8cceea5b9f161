"""Small file helpers every room uses: atomic writes, TOML tables, content hashes.

Public so that ingest, playback and pipeline share one implementation
(``from dictionary.files import write_atomic``) instead of reaching into a
private module.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

__all__ = ["UMASK", "check_output", "check_outputs", "file_sha256", "read_toml", "temporary_path", "write_atomic"]

NAME_MAX_BYTES = 255  # a file name's limit on every file system users write to
_TMP_BYTES = 200  # what of the output's own name a temporary name keeps: '.NAME.' + 8 random + '.tmp' fits


def _short(name: str, limit: int = _TMP_BYTES) -> str:
    """``name`` cut to ``limit`` bytes of UTF-8, never inside a character (bytes that are not UTF-8 dropped)."""
    return os.fsencode(name)[:limit].decode("utf-8", errors="ignore") or "out"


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
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{_short(path.name)}.", suffix=".tmp", dir=path.parent)
    if hasattr(os, "fchmod"):  # mkstemp makes it private (0600); a result file is as readable as any other
        os.fchmod(fd, 0o666 & ~UMASK)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_toml(path: str | Path, what: str, error: type[Exception]) -> dict:
    """A TOML file's table, or ``error`` with one line naming the file (and line) when it is missing or unreadable.

    what : what the file is, for the message ("config file", "mapping file", ...).
    """
    import tomllib

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{path}: not a readable TOML {what} ({exc})") from None


@functools.lru_cache(maxsize=256)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str:
    """The file's SHA-256, remembered while its size and modification time stay the same."""
    stat = os.stat(path)
    return _sha256(str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)


def check_output(path: str | Path, *inputs: str | Path | None, what: str = "--out") -> Path:
    """``path`` as an output, before any work: not a folder, not one of the inputs (by file or by name).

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
            raise InputError(f"would overwrite the input {source}", path=path, field=what,
                             hint="write to another file")
    _check_writable(path, what)
    return path


def check_outputs(outputs: dict[str, str | Path | None], inputs: tuple[str | Path | None, ...] = ()) -> None:
    """Every output of a command, before any work: each one a file to write (not ``-``, not a folder), none of
    them an input, and no two of them the same file. ``outputs`` maps each option (``--out``) to its path.

    Raises InputError naming the option, so no command overwrites what it reads or writes twice."""
    from dictionary._errors import InputError

    given = [(option, Path(path)) for option, path in outputs.items() if path is not None]
    for option, path in given:
        if str(path) == "-":
            raise InputError("writing to standard output is not supported here", path=path, field=option,
                             hint="name a file")
        check_output(path, *inputs, what=option)
    for i, (option, path) in enumerate(given):
        for other, other_path in given[:i]:
            if _same(path, other_path):
                raise InputError(f"is also {other}", path=path, field=option, hint="name two different files")


def _same(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    return a.exists() and b.exists() and os.path.samefile(a, b)


def _check_writable(path: Path, what: str) -> None:
    """The nearest existing folder above ``path`` must be a folder we can create a file in (tried, not guessed:
    root passes every permission check, and /proc or /sys refuse files whatever the mode bits say)."""
    from dictionary._errors import InputError

    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{folder} is a file, not a folder", path=path, field=what, hint="choose another place")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write in {folder} ({exc.strerror or exc})", path=path, field=what,
                         hint="choose a folder you can write to") from None
