"""Finding the modules that register a reader, a family or an interface: one package to drop them in.

A registry calls ``load_plugins`` once, on first use: every module of its
package is imported (each registers itself), then every entry point of its
group, so another installed package can add one without touching this one.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterable
from importlib.metadata import entry_points

__all__ = ["load_plugins"]


def load_plugins(package: str, path: Iterable[str], group: str, first: tuple[str, ...] = ()) -> None:
    """Import every module of ``package`` (those named in ``first`` first), then the entry points of ``group``."""
    names = sorted(m.name for m in pkgutil.iter_modules(list(path)) if not m.name.startswith("_"))
    for name in sorted(names, key=lambda n: (n not in first, first.index(n) if n in first else 0, n)):
        importlib.import_module(f"{package}.{name}")
    for entry in entry_points(group=group):
        entry.load()
