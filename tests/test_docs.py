"""The Python API is documented where users call it: numpydoc sections with shapes and units."""

from __future__ import annotations

import importlib
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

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
    """The packages load names on first use: a name whose module moved would fail only when
    called."""
    module = importlib.import_module(package)
    broken = []
    for name in module.__all__:
        try:
            getattr(module, name)
        except (AttributeError, ImportError) as exc:
            broken.append(f"{name}: {exc}")
    assert broken == []


def _type_checking_imports(source: str) -> dict[str, str]:
    """name -> module of the imports under a package's ``if TYPE_CHECKING:``."""
    import ast

    found = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for child in node.body:
                if isinstance(child, ast.ImportFrom):
                    found |= {alias.name: child.module for alias in child.names}
    return found


@pytest.mark.parametrize("package", ["pipeline", "dictionary", "ingest", "playback"])
def test_a_type_checker_sees_every_lazily_loaded_name_from_its_module(package):
    """Names loaded on first use are invisible to mypy (they would all be Any) unless the package
    also imports them for type checkers; the two lists must be the same."""
    module = importlib.import_module(package)
    source = Path(module.__file__).read_text()
    assert _type_checking_imports(source) == module._WHERE


ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(
    r"(?:<!-- not runnable here: (?P<why>[^>]*?) "
    r"-->\n)?```(?:sh|bash|shell|console)\n(?P<body>.*?)```",
    re.S,
)


def _shell_blocks() -> dict[str, list[tuple[str | None, str]]]:
    """Each docs page's (and the README's) shell blocks: (why it cannot run here, or None; its
    text)."""
    pages = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    found = {
        str(p.relative_to(ROOT)): [(m["why"], m["body"]) for m in BLOCK.finditer(p.read_text())]
        for p in pages
    }
    return {page: blocks for page, blocks in found.items() if blocks}


def test_every_shell_block_runs_or_says_why_not():
    blocks = _shell_blocks()
    assert len(blocks) >= 10  # the pattern still finds the pages' blocks
    for page, found in blocks.items():
        for why, body in found:
            assert why is None or len(why.strip()) > 5, (page, body)
    runnable = [page for page, found in blocks.items() if any(why is None for why, _ in found)]
    assert {"docs/robot.md", "docs/selection.md", "docs/studies.md", "docs/viewing.md"} <= set(
        runnable
    )


# about 2 minutes: the runnable blocks, each page's in order, as a user types them
@pytest.mark.slow
@pytest.mark.parametrize(
    "page", [p for p, found in _shell_blocks().items() if any(w is None for w, _ in found)]
)
def test_a_pages_runnable_shell_blocks_run(tmp_path, page):
    env = os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for name in ("samples", "playback"):  # the inputs the pages name, as in a checkout
        (tmp_path / name).symlink_to(ROOT / name)
    for why, body in _shell_blocks()[page]:
        if why is None:
            done = subprocess.run(
                ["bash", "-euo", "pipefail", "-c", body],
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
            )
            assert done.returncode == 0, (page, body, done.stderr[-2000:])
