"""A corpus of malformed and hostile recordings: each gets exit code 2 and one clear line, fast, and
no output."""

import sys
import tomllib
from pathlib import Path

import pytest

from pipeline.cli import main

CORPUS = Path(__file__).parent / "bad_inputs"
EXPECTED = tomllib.loads((CORPUS / "expected.toml").read_text())


def test_the_corpus_is_complete():
    files = {p.name for p in CORPUS.iterdir() if p.suffix not in (".py", ".toml")}
    assert files == set(EXPECTED) and len(files) >= 25
    assert {p.suffix for p in CORPUS.iterdir()} >= {".csv", ".c3d", ".mcap"}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_input_fails_with_one_line(name, tmp_path, monkeypatch, capsys, database_path):
    out = tmp_path / "out.mcap"
    monkeypatch.setattr(
        sys, "argv", ["pipeline", "ingest", str(CORPUS / name), "--out", str(out), "--axes=-z,-x,y"]
    )
    with pytest.raises(SystemExit) as exit_info:
        main()
    captured = capsys.readouterr()
    assert exit_info.value.code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert lines[0].startswith(f"error: {CORPUS / name}")
    assert EXPECTED[name] in lines[0]
    assert captured.out == ""
    assert not list(tmp_path.iterdir())  # no output, not even a temporary file
