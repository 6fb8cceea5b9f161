"""Package attributes imported on first use (PEP 562), so a command loads only what it needs."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_attributes(package: dict, where: dict[str, str]) -> tuple[Callable, Callable]:
    """``__getattr__`` and ``__dir__`` for a package whose names live in the submodules ``where``
    names.

    package : the package's ``globals()``; a name, once imported, is stored there.
    """

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package['__name__']!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where[name]), name)
        package[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(where)

    return __getattr__, __dir__
