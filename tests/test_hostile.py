"""A hostile corpus across every command and file type: each case is refused with exit 2 and one
line that names the file, option or field, in under a second, with nothing written and no temporary
file left.

The cases are built here (bad option values, output paths that cannot or must not be written, and
files the toolkit reads back, edited as a careful user or an attacker would edit them);
tests/bad_inputs holds the recordings' own corpus.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from tests.conftest import SAMPLES

STICKS = str(SAMPLES / "sticks.csv")
SAMPLE = str(SAMPLES / "spiral_a.csv")


@pytest.fixture(scope="module")
def demo(tmp_path_factory, database):
    """A demo's files, made once: the demonstration, the selection and their database."""
    from pipeline import default_database_path, run_demo

    out = tmp_path_factory.mktemp("hostile-demo")
    run_demo(out)
    return {
        "dir": out,
        "mcap": out / "demonstration.mcap",
        "selection": out / "selection.json",
        "record": json.loads((out / "selection.json").read_text()),
        "db": default_database_path(),
    }


def _wave(n=400, scale="time", step=0.01):
    return "\n".join(f"{i * step:.6g},{1000 + 50 * np.sin(i / 10):.2f},1200,1500" for i in range(n))


def _database_variant(d, name, **changes):
    arrays = dict(np.load(d["db"], allow_pickle=False))
    arrays.update(changes)
    path = d["in"] / name
    np.savez(path, **arrays)
    return str(path)


def _selection_variant(d, name, **changes):
    path = d["in"] / name
    path.write_text(json.dumps(d["record"] | changes))
    return str(path)


def _file(d, name, content):
    path = d["in"] / name
    path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
    return str(path)


def _play(d, selection, *extra):
    return ["play", selection, "--input", STICKS, "--mcap", str(d["out"] / "s.mcap"), *extra]


def _select(d, *extra, demo=None):
    return ["select", str(demo or d["mcap"]), "--out", str(d["out"] / "s.json"), *extra]


def _ingest(d, recording, *extra):
    return ["ingest", str(recording), "--out", str(d["out"] / "o.mcap"), *extra]


def _meta(d, **changes):
    arrays = dict(np.load(d["db"], allow_pickle=False))
    return json.dumps(json.loads(str(arrays["metadata"])) | changes)


# (case id, arguments from the fixtures, what the one line must say)
CASES = [
    # --- option values, refused before any file is opened (the inputs do not exist) ---
    *[
        (
            f"ingest {flag} {value}",
            lambda d, f=flag, v=value: ["ingest", "nofile.csv", "--out", "o.mcap", f, v],
            flag,
        )
        for flag, value in [
            ("--cutoff", "nan"),
            ("--cutoff", "-1"),
            ("--raw-context", "nan"),
            ("--raw-context", "-1"),
            ("--scale", "nan"),
            ("--scale", "0"),
            ("--scale", "-2"),
            ("--start", "nan"),
            ("--end", "inf"),
            ("--max-speed", "inf"),
            ("--max-gap", "-1"),
            ("--max-gap", "1e9"),
            ("--align-window", "nan"),
            ("--format", "nope"),
            ("--units", "furlongs"),
            ("--axes", "x,y"),
            ("--axes", "x,x,y"),
            ("--axes", "q,x,y"),
            ("--compression", "brotli"),
            ("--timing", "warp"),
            ("--raw", "some"),
            ("--long-gaps", "skip"),
            ("--origin", "end"),
        ]
    ],
    *[
        (
            f"select {flag} {value}",
            lambda d, f=flag, v=value: ["select", "nofile.mcap", "--out", "o.json", f, v],
            flag,
        )
        for flag, value in [
            ("--lambda", "nan"),
            ("--lambda", "inf"),
            ("--lambda", "-1"),
            ("-k", "0"),
            ("-k", "1001"),
            ("--topk", "nope"),
            ("--max-bases", "0"),
            ("--warp", "sometimes"),
            ("--warp-slope", "1"),
            ("--warp-slope", "nan"),
            ("--warp-slope", "11"),
            ("--method", "admm"),
        ]
    ],
    *[
        (
            f"play {flag} {value}",
            lambda d, f=flag, v=value: [
                "play",
                "nofile.json",
                "--input",
                "x.csv",
                "--mcap",
                "o.mcap",
                f,
                v,
            ],
            flag.lstrip("-")[:5],
        )
        for flag, value in [
            ("--speed", "nan"),
            ("--speed", "-1"),
            ("--gain", "nan"),
            ("--gain", "-1"),
            ("--duration", "nan"),
            ("--duration", "-1"),
            ("--foxglove", "70000"),
            ("--timing", "nope"),
            ("--interface", "telepathy"),
            ("--compression", "rar"),
        ]
    ],
    (
        "batch --workers 0",
        lambda d: ["batch", "nofolder", "--out", "o", "--workers", "0"],
        "--workers",
    ),
    (
        "batch --scheduler",
        lambda d: ["batch", "nofolder", "--out", "o", "--scheduler", "notaurl"],
        "scheduler",
    ),
    (
        "refine --passes 0",
        lambda d: ["refine", "nofile.mcap", "--out", "o.npz", "--passes", "0"],
        "--passes",
    ),
    (
        "refine --lambda nan",
        lambda d: ["refine", "nofile.mcap", "--out", "o.npz", "--lambda", "nan"],
        "--lambda",
    ),
    (
        "study --trials 0",
        lambda d: ["study", "nofile.json", "--out", "o", "--trials", "0"],
        "--trials",
    ),
    (
        "figures --operators 0",
        lambda d: ["figures", "--out", "o", "--operators", "0"],
        "--operators",
    ),
    # --- output paths, checked before any work ---
    (
        "ingest onto its input",
        lambda d: [
            "ingest",
            _file(d, "take.csv", Path(SAMPLE).read_bytes()),
            "--out",
            str(d["in"] / "take.csv"),
        ],
        "would overwrite the input",
    ),
    ("ingest into a folder", lambda d: ["ingest", SAMPLE, "--out", str(d["out"])], "is a folder"),
    (
        "ingest under a file",
        lambda d: ["ingest", SAMPLE, "--out", _file(d, "plain", "x") + "/o.mcap"],
        "is a file",
    ),
    (
        "ingest into /proc",
        lambda d: ["ingest", SAMPLE, "--out", "/proc/o.mcap"],
        "cannot write in /proc",
    ),
    (
        "ingest into /sys",
        lambda d: ["ingest", SAMPLE, "--out", "/sys/o.mcap"],
        "cannot write in /sys",
    ),
    (
        "select onto its demonstration",
        lambda d: ["select", str(d["mcap"]), "--out", str(d["mcap"])],
        "would overwrite the input",
    ),
    ("select --plot into /proc", lambda d: _select(d, "--plot", "/proc/p.png"), "--plot"),
    (
        "play --mcap onto the selection",
        lambda d: ["play", str(d["selection"]), "--input", STICKS, "--mcap", str(d["selection"])],
        "would overwrite the input",
    ),
    (
        "play --mcap equal to --csv",
        lambda d: _play(d, str(d["selection"]), "--csv", str(d["out"] / "s.mcap")),
        "--csv: is also --mcap",
    ),
    (
        "refine onto its database",
        lambda d: ["refine", str(d["mcap"]), "--out", str(d["db"]), "--database", str(d["db"])],
        "would overwrite the input",
    ),
    # --- selection files edited by hand ---
    (
        "selection index out of range",
        lambda d: _play(d, _selection_variant(d, "a.json", selected=[0, 200, 1, 2])),
        "selected",
    ),
    (
        "selection index not whole",
        lambda d: _play(d, _selection_variant(d, "b.json", selected=[0, 1.5, 1, 2])),
        "selected",
    ),
    (
        "selection index -1",
        lambda d: _play(d, _selection_variant(d, "c.json", selected=[-1, 1, 2, 3])),
        "selected",
    ),
    (
        "selection index twice",
        lambda d: _play(d, _selection_variant(d, "c2.json", selected=[1, 1, 2, 3])),
        "selected",
    ),
    (
        "selection weights huge",
        lambda d: _play(d, _selection_variant(d, "d.json", weights=[1e300, 1, 1, 1])),
        "weights",
    ),
    (
        "selection weights short",
        lambda d: _play(d, _selection_variant(d, "e.json", weights=[1, 1])),
        "weights",
    ),
    (
        "selection weights text",
        lambda d: _play(d, _selection_variant(d, "e2.json", weights=["a", 1, 1, 1])),
        "weights",
    ),
    (
        "selection weights NaN",
        lambda d: _play(
            d,
            _file(
                d, "f.json", json.dumps(d["record"]).replace('"weights": [', '"weights": [NaN, ')
            ),
        ),
        "weights",
    ),
    (
        "selection demonstration shape",
        lambda d: _play(d, _selection_variant(d, "g.json", demonstration=[[1, 2]])),
        "demonstration",
    ),
    (
        "selection x_star wrong length",
        lambda d: _play(d, _selection_variant(d, "g2.json", x_star=[0.5, 1.0])),
        "in 0..1",
    ),
    (
        "selection schema",
        lambda d: _play(d, _selection_variant(d, "h.json", schema_version=9)),
        "schema_version",
    ),
    (
        "selection not an object",
        lambda d: _play(d, _file(d, "i.json", "[1, 2]")),
        "one JSON object",
    ),
    ("selection not JSON", lambda d: _play(d, _file(d, "j.json", "{")), "not a selection JSON"),
    (
        "selection field missing",
        lambda d: _play(d, _file(d, "k.json", json.dumps({"schema_version": 1}))),
        "missing",
    ),
    (
        "selection database not a path",
        lambda d: _play(d, _selection_variant(d, "l.json", database=5)),
        "database",
    ),
    (
        "selection warp length",
        lambda d: _play(d, _selection_variant(d, "m.json", warp={"demonstration_time_s": [0, 1]})),
        "demonstration_time_s",
    ),
    (
        "selection warp backwards",
        lambda d: _play(
            d,
            _selection_variant(
                d,
                "n.json",
                warp={"demonstration_time_s": list(np.linspace(1, 0, len(d["record"]["time_s"])))},
            ),
        ),
        "demonstration_time_s",
    ),
    (
        "selection warp not an object",
        lambda d: _play(d, _selection_variant(d, "o.json", warp=[1])),
        "warp",
    ),
    (
        "selection keeps_rest text",
        lambda d: _play(d, _selection_variant(d, "p.json", keeps_rest="yes")),
        "keeps_rest",
    ),
    (
        "selection missing file",
        lambda d: _play(d, str(d["in"] / "gone.json")),
        "no such selection file",
    ),
    (
        "timing without a warp",
        lambda d: _play(d, _selection_variant(d, "w.json", warp=None), "--timing", "demonstrated"),
        "--warp dp",
    ),
    (
        "paper on a best selection",
        lambda d: _play(d, str(d["selection"]), "--paper"),
        "select again with --paper",
    ),
    (
        "paper against a typed topk",
        lambda d: _select(d, "--paper", "--topk", "best"),
        "--paper keeps --topk",
    ),
    (
        "paper and demonstrated timing",
        lambda d: _play(d, str(d["selection"]), "--paper", "--timing", "demonstrated"),
        "--paper plays the database's timing",
    ),
    # --- stick scripts and mappings ---
    *[
        (
            f"sticks {what}",
            lambda d, n=name, t=text: [
                "play",
                str(d["selection"]),
                "--input",
                _file(d, n, t),
                "--mcap",
                str(d["out"] / "s.mcap"),
            ],
            expected,
        )
        for what, name, text, expected in [
            ("200 kB cell", "s1.csv", "time_s,axis0\n0," + "9" * 200_000 + "\n", "not a stick CSV"),
            ("missing columns", "s2.csv", "t,axis0\n0,1\n", "missing column"),
            (
                "time to 1e9 s",
                "s3.csv",
                "time_s,axis0,axis1,axis2,axis3\n0,0,0,0,0\n1e9,0,0,0,0\n",
                "spans",
            ),
            (
                "time backwards",
                "s4.csv",
                "time_s,axis0,axis1,axis2,axis3\n1,0,0,0,0\n0,0,0,0,0\n",
                "must increase",
            ),
            (
                "not a number",
                "s5.csv",
                "time_s,axis0,axis1,axis2,axis3\n0,x,0,0,0\n",
                "not a number",
            ),
            ("axis beyond 1", "s6.csv", "time_s,axis0,axis1,axis2,axis3\n0,5,0,0,0\n", "[-1, 1]"),
            ("empty", "s7.csv", "", "empty"),
            ("ragged", "s8.csv", "time_s,axis0,axis1,axis2,axis3\n0,0,0\n", "cells"),
        ]
    ],
    (
        "mapping gain text",
        lambda d: _play(
            d, str(d["selection"]), "--mapping", _file(d, "m1.toml", 'gain = "high"\n')
        ),
        "gain",
    ),
    (
        "mapping unknown key",
        lambda d: _play(d, str(d["selection"]), "--mapping", _file(d, "m2.toml", "gane = 1\n")),
        "unknown mapping key",
    ),
    (
        "mapping gain nan",
        lambda d: _play(d, str(d["selection"]), "--mapping", _file(d, "m3.toml", "gain = nan\n")),
        "gain",
    ),
    (
        "mapping not TOML",
        lambda d: _play(d, str(d["selection"]), "--mapping", _file(d, "m4.toml", "gain = [\n")),
        "not a readable TOML",
    ),
    (
        "mapping mode",
        lambda d: _play(
            d, str(d["selection"]), "--mapping", _file(d, "m5.toml", 'mode = "warp"\n')
        ),
        "mode",
    ),
    (
        "mapping deadzone",
        lambda d: _play(d, str(d["selection"]), "--mapping", _file(d, "m6.toml", "deadzone = 1\n")),
        "deadzone",
    ),
    (
        "mapping gain count",
        lambda d: _play(
            d, str(d["selection"]), "--mapping", _file(d, "m7.toml", "gain = [1, 2]\n")
        ),
        "gain",
    ),
    # --- demonstration files ---
    ("demonstration empty", lambda d: _select(d, demo=_file(d, "e.mcap", b"")), "e.mcap"),
    (
        "demonstration junk MCAP",
        lambda d: _select(d, demo=_file(d, "j.mcap", b"\x89MCAP0\r\njunk")),
        "j.mcap",
    ),
    ("demonstration is a CSV", lambda d: _select(d, demo=SAMPLE), "demonstration"),
    (
        "demonstration cut short",
        lambda d: _select(d, demo=_file(d, "half.mcap", d["mcap"].read_bytes()[:3000])),
        "half.mcap",
    ),
    ("demonstration missing", lambda d: _select(d, demo=d["in"] / "gone.mcap"), "no such file"),
    *[
        (
            f"demonstration {key} edited to {text}",
            lambda d, k=key, t=text: _select(d, demo=_with_metadata(d, k, t)),
            f"demonstration.{key}",
        )
        for key, text in [
            ("quality", "not json"),
            ("quality", "[1, 2]"),
            ("provenance", "{"),
            ("grid_duration_s", '"long"'),
            ("grid_duration_s", "-1"),
            ("grid_duration_s", "1e300"),
        ]
    ],
    (
        "demonstration wrong database",
        lambda d: _select(
            d,
            "--database",
            _database_variant(
                d,
                "short.npz",
                trajectories=np.zeros((96, 50, 3)) + 0.01,
                time_s=np.linspace(0, 1.2, 50),
                joint_trajectories=np.zeros((96, 50, 25)),
            ),
        ),
        "samples",
    ),
    # --- databases edited by hand ---
    (
        "database metadata a list",
        lambda d: _select(
            d, "--database", _database_variant(d, "a.npz", metadata=np.array("[1, 2]"))
        ),
        "metadata",
    ),
    (
        "database metadata a string",
        lambda d: _select(d, "--database", _database_variant(d, "b.npz", metadata=np.array('"x"'))),
        "metadata",
    ),
    (
        "database metadata not JSON",
        lambda d: _select(d, "--database", _database_variant(d, "c.npz", metadata=np.array("{"))),
        "metadata",
    ),
    (
        "database string trajectories",
        lambda d: _select(
            d, "--database", _database_variant(d, "d.npz", trajectories=np.array(["a", "b"]))
        ),
        "trajectories",
    ),
    (
        "database zero bases",
        lambda d: _select(
            d,
            "--database",
            _database_variant(
                d,
                "e.npz",
                trajectories=np.zeros((0, 200, 3)),
                joint_trajectories=np.zeros((0, 200, 25)),
            ),
        ),
        "n_bases",
    ),
    (
        "database one sample",
        lambda d: _select(
            d,
            "--database",
            _database_variant(
                d,
                "f.npz",
                trajectories=np.zeros((96, 1, 3)),
                time_s=np.zeros(1),
                joint_trajectories=np.zeros((96, 1, 25)),
            ),
        ),
        "n_samples",
    ),
    (
        "database huge values",
        lambda d: _select(
            d,
            "--database",
            _database_variant(d, "g.npz", trajectories=np.full((96, 200, 3), 1e200)),
        ),
        "trajectories",
    ),
    (
        "database NaN",
        lambda d: _select(
            d,
            "--database",
            _database_variant(d, "h.npz", trajectories=np.full((96, 200, 3), np.nan)),
        ),
        "NaN",
    ),
    (
        "database schema",
        lambda d: _select(
            d,
            "--database",
            _database_variant(d, "i.npz", metadata=np.array(_meta(d, schema_version=99))),
        ),
        "schema_version",
    ),
    (
        "database plain npy",
        lambda d: _select(
            d,
            "--database",
            _file(
                d,
                "j.npz",
                b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': "
                b"(1099511627776,), }" + b" " * 40 + b"\n",
            ),
        ),
        "j.npz",
    ),
    ("database not a zip", lambda d: _select(d, "--database", _file(d, "k.npz", "hello")), "k.npz"),
    (
        "database no keys",
        lambda d: ["database", "info", _file(d, "l.npz", b"PK\x05\x06" + b"\x00" * 18)],
        "not a movement database",
    ),
    ("database a folder", lambda d: _select(d, "--database", str(d["in"])), "in"),
    (
        "database missing",
        lambda d: _select(d, "--database", str(d["in"] / "gone.npz")),
        "no such file",
    ),
    (
        "family sizes text",
        lambda d: [
            "database",
            "build",
            "--family",
            _file(d, "f1.toml", "[family]\nsizes_m = 'x'\n"),
            "--out",
            str(d["out"] / "f.npz"),
        ],
        "f1.toml",
    ),
    (
        "family rotation",
        lambda d: [
            "database",
            "build",
            "--family",
            _file(d, "f2.toml", "[family]\nrotation = 'x'\n"),
            "--out",
            str(d["out"] / "f.npz"),
        ],
        "rotation",
    ),
    (
        "family negative size",
        lambda d: [
            "database",
            "build",
            "--family",
            _file(d, "f3.toml", "[family]\nsizes_m = [-1]\n"),
            "--out",
            str(d["out"] / "f.npz"),
        ],
        "positive",
    ),
    (
        "family unknown key",
        lambda d: [
            "database",
            "build",
            "--family",
            _file(d, "f4.toml", "[family]\nsize = 1\n"),
            "--out",
            str(d["out"] / "f.npz"),
        ],
        "size",
    ),
    # --- recordings the readers refuse ---
    ("a FIFO", lambda d: _ingest(d, _fifo(d)), "not a regular file"),
    (
        "an MCAP chunk with a flipped byte",
        lambda d: _ingest(d, _flipped(d)),
        "crc validation failed",
    ),
    ("a folder", lambda d: _ingest(d, d["in"]), "folder"),
    (
        "nanoseconds in a seconds column",
        lambda d: _ingest(d, _file(d, "ns.csv", "time,H X,H Y,H Z\n" + _wave(step=1e7))),
        "imply",
    ),
    (
        "seconds under a microsecond header",
        lambda d: _ingest(d, _file(d, "us.csv", "time (us),H X,H Y,H Z\n" + _wave())),
        "imply",
    ),
    (
        "long layout microseconds over seconds",
        lambda d: _ingest(
            d,
            _file(
                d,
                "lus.csv",
                "tcm,led,x,y,z,time (us)\n"
                + "\n".join(
                    f"1,1,{1000 + 50 * np.sin(i / 10):.2f},1200,1500,{i * 0.01:.2f}"
                    for i in range(400)
                ),
            ),
        ),
        "imply",
    ),
    (
        "long layout giant id",
        lambda d: _ingest(
            d,
            _file(
                d,
                "lid.csv",
                "tcm,led,x,y,z,time\n"
                + "\n".join(
                    f"1,{10**30},{1000 + i:.2f},1200,1500,{i * 0.01:.2f}" for i in range(40)
                ),
            ),
        ),
        "out of range",
    ),
    (
        "duplicate labels",
        lambda d: _ingest(
            d,
            _file(
                d,
                "dup.csv",
                "time,H X,H Y,H Z,H X,H Y,H Z\n"
                + "\n".join(f"{i * 0.01:.2f},1000,1200,1500,1001,1200,1500" for i in range(400)),
            ),
        ),
        "appears twice",
    ),
    (
        "a still hand",
        lambda d: _ingest(
            d,
            _file(
                d,
                "still.csv",
                "time,H X,H Y,H Z\n"
                + "\n".join(f"{i * 0.01:.2f},1000,1200,1500" for i in range(500)),
            ),
        ),
        "no movement",
    ),
    ("--topic on a CSV", lambda d: _ingest(d, SAMPLE, "--topic", "/x"), "--topic"),
    ("--marker unknown", lambda d: _ingest(d, SAMPLE, "--marker", "LH9"), "LH9"),
    ("--start after --end", lambda d: _ingest(d, SAMPLE, "--start", "3", "--end", "1"), "--start"),
    # --- batch inputs ---
    (
        "batch missing dataset",
        lambda d: ["batch", str(d["in"] / "nope"), "--out", str(d["out"] / "b")],
        "nope",
    ),
    (
        "manifest path .",
        lambda d: ["batch", _file(d, "m.csv", "path\n.\n"), "--out", str(d["out"] / "b")],
        "does not name a recording",
    ),
    (
        "manifest path /",
        lambda d: ["batch", _file(d, "m2.csv", "path\n/\n"), "--out", str(d["out"] / "b")],
        "does not name a recording",
    ),
    (
        "manifest TOML not tables",
        lambda d: ["batch", _file(d, "m3.toml", "recordings = 5\n"), "--out", str(d["out"] / "b")],
        "[[recording]]",
    ),
    (
        "manifest huge cell",
        lambda d: [
            "batch",
            _file(d, "m4.csv", "path\n" + "x" * 300_000 + "\n"),
            "--out",
            str(d["out"] / "b"),
        ],
        "not a manifest CSV",
    ),
    (
        "manifest no path column",
        lambda d: ["batch", _file(d, "m5.csv", "file\na.csv\n"), "--out", str(d["out"] / "b")],
        "'path' column",
    ),
    (
        "manifest not TOML",
        lambda d: ["batch", _file(d, "m6.toml", "x = [\n"), "--out", str(d["out"] / "b")],
        "not a readable TOML",
    ),
    (
        "manifest bad option",
        lambda d: [
            "batch",
            _file(d, "m7.csv", "path,cutoff\na.csv,fast\n"),
            "--out",
            str(d["out"] / "b"),
        ],
        "cutoff",
    ),
    (
        "config bad value",
        lambda d: [
            "batch",
            str(SAMPLES),
            "--out",
            str(d["out"] / "b"),
            "--config",
            _file(d, "c1.toml", "cutoff = 'fast'\n"),
        ],
        ":1: option 'cutoff'",
    ),
    (
        "config unknown key",
        lambda d: [
            "batch",
            str(SAMPLES),
            "--out",
            str(d["out"] / "b"),
            "--config",
            _file(d, "c2.toml", "cutof = 1\n"),
        ],
        "cutof",
    ),
    (
        "config a table",
        lambda d: [
            "batch",
            str(SAMPLES),
            "--out",
            str(d["out"] / "b"),
            "--config",
            _file(d, "c3.toml", "[x]\ny = 1\n"),
        ],
        "'x'",
    ),
    (
        "manifest path with a NUL byte",
        lambda d: ["batch", _file(d, "nul.csv", "path\n\x00a.csv\n"), "--out", str(d["out"] / "b")],
        "cannot be followed",
    ),
    (
        "long layout header only",
        lambda d: _ingest(d, _file(d, "lh.csv", "tcm,led,x,y,z,time\n")),
        "no rows",
    ),
    (
        "manifest symlink loop",
        lambda d: ["batch", _symlink_loop(d), "--out", str(d["out"] / "b")],
        "cannot be followed",
    ),
    (
        "two recordings, one output folder",
        lambda d: ["batch", _colliding(d), "--out", str(d["out"] / "b")],
        "share the output folder",
    ),
    (
        "refine from a foreign table",
        lambda d: ["refine", "--from-batch", _foreign_table(d), "--out", str(d["out"] / "r.npz")],
        "not a 'pipeline batch' results table",
    ),
    (
        "refine from a foreign folder",
        lambda d: ["refine", "--from-batch", str(d["in"]), "--out", str(d["out"] / "r.npz")],
        "results.parquet",
    ),
    (
        "refine nothing to learn",
        lambda d: ["refine", "--out", str(d["out"] / "r.npz")],
        "demonstration",
    ),
    # --- review, study, gamepad ---
    ("review junk rrd", lambda d: ["review", _file(d, "r.rrd", "junk"), "--summary"], "r.rrd"),
    ("review junk mcap", lambda d: ["review", _file(d, "r.mcap", "junk"), "--summary"], "r.mcap"),
    ("review missing", lambda d: ["review", str(d["in"] / "gone.rrd"), "--summary"], "gone.rrd"),
    (
        "study summarize nothing",
        lambda d: ["study", "summarize", str(d["in"] / "nostudy")],
        "trials.csv",
    ),
    (
        "study bad target",
        lambda d: [
            "study",
            str(d["selection"]),
            "--out",
            str(d["out"] / "st"),
            "--operator",
            "model:1",
            "--target",
            "basis:999",
        ],
        "999",
    ),
    (
        "study bad operator",
        lambda d: [
            "study",
            str(d["selection"]),
            "--out",
            str(d["out"] / "st"),
            "--operator",
            "robot",
        ],
        "--operator",
    ),
]


def _copy_mcap(source: Path, dest: Path, *, statistics: bool = True, edit=None) -> Path:
    """Rewrite an MCAP message by message, as another tool would: with or without the statistics
    record, its metadata passed through ``edit`` (a dict -> dict), or dropped when ``edit`` is
    None."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(source, "rb") as reading, open(dest, "wb") as handle:
        reader = make_reader(reading)
        writer = Writer(handle, use_statistics=statistics)
        writer.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
        for record in reader.iter_metadata() if edit is not None else ():
            writer.add_metadata(record.name, edit(dict(record.metadata)))
        writer.finish()
    return dest


def _with_metadata(d, key: str, text: str) -> str:
    """The demonstration, its metadata field ``key`` replaced by ``text``: as an editor would leave
    it."""
    path = d["in"] / f"edited-{key}-{abs(hash(text))}.mcap"
    return str(_copy_mcap(d["mcap"], path, edit=lambda metadata: metadata | {key: text}))


def _symlink_loop(d) -> str:
    (d["in"] / "loop").symlink_to("loop")
    return _file(d, "loop.csv", "path\nloop\n")


def _colliding(d) -> str:
    folder = d["in"] / "data" / "a"
    folder.mkdir(parents=True)
    (folder / "b.csv").write_bytes(Path(SAMPLE).read_bytes())
    (folder / "b.tsv").write_bytes(Path(SAMPLE).read_bytes())
    return str(d["in"] / "data")


def _foreign_table(d) -> str:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (d["in"] / "foreign").mkdir()
    pq.write_table(pa.table({"x": [1, 2]}), d["in"] / "foreign" / "results.parquet")
    return str(d["in"] / "foreign")


def _flipped(d) -> str:
    data = bytearray(d["mcap"].read_bytes())
    data[len(data) // 2] ^= 0xFF
    return _file(d, "flipped.mcap", bytes(data))


def test_an_mcap_without_statistics_is_read(demo, tmp_path):
    """The specification makes the statistics record optional: topics are then counted by
    reading."""
    from ingest import list_topics, read_recording

    copy = _copy_mcap(demo["mcap"], tmp_path / "nostats.mcap", statistics=False)
    topics = {t["topic"]: t["messages"] for t in list_topics(copy)}
    assert topics["/mocap/markers"] > 100 and topics["/demonstration/hand"] == 1
    assert read_recording(copy).n_frames == topics["/mocap/markers"]


def _fifo(d) -> str:
    path = d["in"] / "fifo.csv"
    if not path.exists():
        os.mkfifo(path)
    return str(path)


def test_the_corpus_covers_every_command_and_is_large(demo, tmp_path):
    d = dict(demo, **{"in": tmp_path / "in", "out": tmp_path / "out"})
    d["in"].mkdir()
    commands = {build(d)[0] for _, build, _ in CASES}
    assert {
        "ingest",
        "select",
        "play",
        "batch",
        "refine",
        "study",
        "figures",
        "review",
        "database",
    } <= commands
    assert len(CASES) >= 100 and len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(("case", "build", "expected"), CASES, ids=[c[0] for c in CASES])
def test_hostile_input_is_refused_in_one_line(
    case, build, expected, demo, tmp_path, monkeypatch, capsys
):
    d = dict(demo, **{"in": tmp_path / "in", "out": tmp_path / "out"})
    d["in"].mkdir()
    d["out"].mkdir()
    args = [str(a) for a in build(d)]
    inputs = {p: p.read_bytes() for p in d["in"].iterdir() if p.is_file()}
    monkeypatch.setattr(sys, "argv", ["pipeline", *args])
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main()
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert exit_info.value.code == 2, captured.err
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in captured.err, (
        captured.err
    )
    assert expected in lines[0], lines[0]
    assert captured.out == ""
    assert not list(d["out"].iterdir())  # nothing written
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]  # no temporary file left
    assert all(p.read_bytes() == content for p, content in inputs.items())  # no input touched
    assert not (demo["dir"] / "s.json").exists()
