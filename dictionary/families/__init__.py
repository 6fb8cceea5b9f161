"""Movement families behind one Protocol and a registry: spirals (the paper's), figure-eights, and
yours.

A family knows its parameters, makes its movements (hand displacements from
the home position, robot frame, metres) and names them. A database stores
the family's ``kind`` and values, so what reads a database (labels, plots,
rebuilds) never assumes spirals. A new family is one module in this package
(or an entry point of the ``spiralkit.families`` group): a frozen dataclass
with the methods below, registered with ``@register_family``.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from dictionary._errors import DatabaseError
from dictionary.plugins import Registry


@runtime_checkable
class Family(Protocol):
    """What the toolkit needs of a family of stored movements.

    Attributes
    ----------
    kind : str
        The name a family TOML and a database's metadata give it.
    n_bases : int
    duration : float
        Seconds, rest to rest.
    """

    kind: ClassVar[str]

    @property
    def n_bases(self) -> int: ...

    @property
    def duration(self) -> float: ...

    def params(self) -> list[dict[str, Any]]:
        """One JSON-able entry per basis, in column order; ``group`` names the plot panel it is
        drawn in."""
        ...

    def generate(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """(trajectories of shape (n_bases, n_samples, 3), time_s of shape (n_samples,))."""
        ...

    def labels(self) -> list[str]: ...

    def to_dict(self) -> dict[str, Any]: ...


_REGISTRY: Registry[type] = Registry(
    __name__,
    __path__,
    "spiralkit.families",
    key=lambda cls: cls.kind,  # type: ignore[attr-defined]
    first=("spiral",),
)


def registered_families() -> dict[str, type]:
    """Every registered family class by kind (the package's modules are imported on first use).

    Returns
    -------
    dict of str to type
    """
    return _REGISTRY.items()


def __getattr__(name: str):
    if name == "FAMILIES":
        return registered_families()
    raise AttributeError(name)


def register_family(cls: type) -> type:
    """Class decorator: a family readable from ``kind = "..."`` in a family TOML and a database's
    metadata.

    Parameters
    ----------
    cls : type
        A frozen dataclass with the methods of ``Family`` and a ``kind``.

    Returns
    -------
    type
        ``cls``, registered.
    """
    return _REGISTRY.register(cls)


def unregister_family(name: str) -> None:
    """Remove the family registered as ``name``, if any (a test's or a session's own).

    Parameters
    ----------
    name : str
    """
    _REGISTRY.unregister(name)


def family_from_dict(values: dict) -> Family:
    """The family a dict describes (its ``kind``, default "spiral", and its values).

    Parameters
    ----------
    values : dict
        ``kind`` (default "spiral") and the family's values, as a TOML's [family] table holds them.

    Returns
    -------
    Family

    Raises
    ------
    DatabaseError
        An unknown kind or key, a value that is not a finite number, values the family refuses.
    """
    values = dict(values)
    kind = values.pop("kind", "spiral")
    known_kinds = registered_families()
    if kind not in known_kinds:
        raise DatabaseError(
            f"unknown family kind {kind!r}",
            field="kind",
            hint=f"known kinds: {', '.join(sorted(known_kinds))}",
        )
    cls = known_kinds[kind]
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise DatabaseError(
            f"unknown {kind} family keys {sorted(unknown)}", hint=f"known: {sorted(known)}"
        )
    for (
        key,
        value,
    ) in values.items():  # TOML allows nan and inf, which no family's geometry survives
        for item in value if isinstance(value, list | tuple) else [value]:
            if isinstance(item, float) and not math.isfinite(item):
                raise DatabaseError(
                    f"{item} is not a finite number",
                    field=key,
                    hint="give sizes, lengths and angles as plain numbers",
                )
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    except (TypeError, ValueError) as exc:
        if isinstance(exc, DatabaseError):
            raise
        raise DatabaseError(f"bad {kind} family values ({exc})") from None


__all__ = [
    "Family",
    "family_from_dict",
    "register_family",
    "registered_families",
    "unregister_family",
]
