"""Finding the modules that register a reader, a family or an interface: one registry type serves
all three.

A ``Registry`` imports its plugins once, on first use: every module of its
package (each registers itself), then every entry point of its group, so
another installed package can add one without touching this one.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable
from importlib.metadata import entry_points
from typing import Generic, TypeVar

__all__ = ["Registry", "load_plugins"]

T = TypeVar("T")


def load_plugins(
    package: str, path: Iterable[str], group: str, first: tuple[str, ...] = ()
) -> None:
    """Import every module of ``package`` (those named in ``first`` first), then the entry points of
    ``group``.

    Parameters
    ----------
    package : str
        The package's dotted name.
    path : iterable of str
        Its ``__path__``.
    group : str
        The entry-point group other distributions register in.
    first : tuple of str
        Modules imported before the rest, in this order (detection order, defaults).
    """
    names = sorted(m.name for m in pkgutil.iter_modules(list(path)) if not m.name.startswith("_"))
    for name in sorted(
        names, key=lambda n: (n not in first, first.index(n) if n in first else 0, n)
    ):
        importlib.import_module(f"{package}.{name}")
    for entry in entry_points(group=group):
        entry.load()


class Registry(Generic[T]):
    """Named items (readers, family classes, interface classes), filled by the plugins of one
    package.

    Parameters
    ----------
    package : str
        The package whose modules register items, e.g. "playback.interfaces".
    path : iterable of str
        That package's ``__path__``.
    group : str
        The entry-point group, e.g. "spiralkit.interfaces".
    key : callable (item) -> str
        An item's name.
    first : tuple of str
        Modules imported first (see ``load_plugins``); their items also come first, in this order,
        however the modules happened to be imported (detection order and help listings stay the
        same).
    origin : callable (item) -> str
        The module an item comes from (default: its ``__module__``).
    """

    def __init__(
        self,
        package: str,
        path: Iterable[str],
        group: str,
        key: Callable[[T], str],
        first: tuple[str, ...] = (),
        origin: Callable[[T], str] | None = None,
    ):
        self._package, self._path, self._group = package, list(path), group
        self._key, self._first = key, first
        self._origin = origin or (lambda item: getattr(item, "__module__", ""))
        self._items: dict[str, T] = {}
        self._loaded = False

    def register(self, item: T) -> T:
        """Add ``item`` under its name; registering a name again replaces it (a lab's may override
        ours).

        Parameters
        ----------
        item : T

        Returns
        -------
        T
            ``item``, so that this serves as a decorator.
        """
        self._items[self._key(item)] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove ``name`` if it is registered.

        Parameters
        ----------
        name : str
        """
        self._items.pop(name, None)

    def items(self) -> dict[str, T]:
        """Every registered item by name, in registration order (the plugins are imported on first
        use).

        Returns
        -------
        dict of str to T
        """
        if not self._loaded:
            self._loaded = True  # before importing: a plugin registering itself must not recurse
            load_plugins(self._package, self._path, self._group, self._first)
        ours = [f"{self._package}.{name}" for name in self._first]
        rank = {
            name: ours.index(self._origin(item)) if self._origin(item) in ours else len(ours)
            for name, item in self._items.items()
        }
        # stable
        return {name: self._items[name] for name in sorted(self._items, key=rank.__getitem__)}
