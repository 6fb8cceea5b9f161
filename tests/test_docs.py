"""The Python API is documented where users call it: numpydoc sections with shapes and units."""

from __future__ import annotations

import importlib
import inspect

import pytest

SECTIONS = ("Parameters\n", "Attributes\n", "Returns\n")


def _undocumented(package: str) -> list[str]:
    module = importlib.import_module(package)
    missing = []
    for name in module.__all__:
        obj = getattr(module, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)) or name == "main":
            continue
        if not any(section in (inspect.getdoc(obj) or "") for section in SECTIONS):
            missing.append(name)
    return missing


@pytest.mark.parametrize("package", ["pipeline", "dictionary", "ingest", "playback"])
def test_every_function_and_class_a_package_exports_has_numpydoc_sections(package):
    assert _undocumented(package) == []


@pytest.mark.parametrize("package", ["pipeline", "dictionary", "ingest", "playback"])
def test_every_name_a_package_exports_can_be_imported(package):
    """The packages load names on first use: a name whose module moved would fail only when called."""
    module = importlib.import_module(package)
    broken = []
    for name in module.__all__:
        try:
            getattr(module, name)
        except (AttributeError, ImportError) as exc:
            broken.append(f"{name}: {exc}")
    assert broken == []
