"""The CLI reference, written from the CLI itself at every build: `pipeline ... --help` for each
command.

The page docs/cli.md holds a marker; this hook replaces it with each command's
help as the installed `pipeline` prints it on a pipe (plain text, 100
columns), so the reference cannot drift from the code.
"""

from __future__ import annotations

import os
import subprocess
import sys

MARKER = "<!-- cli-reference -->"


def _commands() -> list[list[str]]:
    """Every command path, depth first: [], ["database"], ["database", "build"], ..."""
    import typer

    from pipeline.cli import app

    out: list[list[str]] = []

    def walk(command, path: list[str]) -> None:
        out.append(path)
        # A group's subcommands, in the order they were added (typer may bundle its own click).
        for name, sub in (getattr(command, "commands", None) or {}).items():
            walk(sub, [*path, name])

    walk(typer.main.get_command(app), [])
    return out


def _help(path: list[str]) -> str:
    env = {**os.environ, "COLUMNS": "100", "NO_COLOR": "1", "TERM": "dumb"}
    run = subprocess.run(
        [sys.executable, "-m", "pipeline", *path, "--help"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return run.stdout.rstrip()


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001 - mkdocs'
    if MARKER not in markdown:
        return markdown
    parts = []
    for path in _commands():
        title = " ".join(["pipeline", *path])
        parts.append(f"## `{title}`\n\n```text\n{_help(path)}\n```\n")
    return markdown.replace(MARKER, "\n".join(parts))
