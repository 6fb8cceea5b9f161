"""Fuzz every reader and every file the toolkit reads back: a clean refusal or a result, never a
crash.

    python benchmarks/fuzz.py [--inputs 100000] [--json]

Hypothesis draws the inputs: for each target, mutations of a real seed file
(byte flips, insertions, deletions, truncation, splices of its own pieces)
and, for the text formats, files assembled from the tokens their parsers
look for (headers, numbers, NaN, huge and negative values, quotes,
delimiters, blank and ragged lines). Each input is written to a file and
read the way the CLI reads it. An input passes when it reads or raises the
toolkit's ``InputError`` (the one-line refusal, exit 2); anything else
(another exception, a hang past ``--timeout`` seconds) is a crash, reported
with the input that caused it, shrunk by hypothesis.

Targets: the recording readers (vz-wide, vz-long, c3d, mcap), and the files
read back: the demonstration MCAP, SELECTION.json, the database NPZ, the
mapping TOML, the stick CSV, the batch manifest (CSV) and config (TOML).
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dictionary import InputError, load_database  # noqa: E402
from ingest import read_demonstration, read_recording  # noqa: E402
from pipeline import SelectionFile, discover, run_demo, samples_dir  # noqa: E402
from playback import Mapping, read_stick_file  # noqa: E402

PHOENIX = Path(__file__).resolve().parent.parent.parent / "shared" / "mocap" / "phoenix-visualeyez"
TOKENS = [
    "time",
    "time (s)",
    "time (us)",
    "frame",
    "M1 X",
    "M1 Y",
    "M1 Z",
    "H X",
    "H Y",
    "H Z",
    "tcm",
    "led",
    "x",
    "y",
    "z",
    "good",
    "Rate",
    "Units",
    "mm",
    "m",
    "0",
    "1",
    "-1",
    "0.01",
    "1e9",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "",
    " ",
    '"',
    '"a,b"',
    "12.5O",
    "1:2",
    "\ufeff",
    "\x00",
    "é",
    "9" * 40,
]
SEPARATORS = [",", "\t", ";", ":", " "]


class Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise Timeout()


@st.composite
def mutated(draw, seed: bytes) -> bytes:
    """The seed file with a few edits: flips, insertions, deletions, truncation, a splice of
    itself."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(0, 8))):
        if not data:
            break
        kind = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "splice", "byte"]))
        at = draw(st.integers(0, len(data) - 1))
        if kind == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "byte":
            data[at] = draw(st.integers(0, 255))
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif kind == "delete":
            del data[at : at + draw(st.integers(1, 64))]
        elif kind == "truncate":
            del data[at:]
        else:
            start = draw(st.integers(0, len(data) - 1))
            data[at:at] = data[start : start + draw(st.integers(1, 256))]
    return bytes(data)


@st.composite
def tabular(draw) -> bytes:
    """A CSV-like file built from what the parsers look for."""
    sep = draw(st.sampled_from(SEPARATORS))
    width = draw(st.integers(1, 8))
    cell = st.one_of(
        st.sampled_from(TOKENS), st.floats(allow_nan=True).map(repr), st.text(max_size=6)
    )
    rows = draw(st.lists(st.lists(cell, min_size=0, max_size=width + 2), min_size=0, max_size=30))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    return newline.join(sep.join(r) for r in rows).encode("utf-8", "surrogatepass")


def _json_mutations(record: dict):
    """A real selection with one field replaced by something else a JSON file can hold."""
    value = st.recursive(
        st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=5)),
        lambda inner: (
            st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
        ),
        max_leaves=12,
    )
    return st.tuples(st.sampled_from(sorted(record)), value).map(
        lambda kv: json.dumps(record | {kv[0]: kv[1]}).encode()
    )


REPLACEMENTS = [
    np.zeros(0),
    np.array(["a", "b"]),
    np.full((96, 200, 3), np.nan),
    np.full((2, 2, 3), 1e300),
    np.zeros((96, 1, 3)),
    np.array("[1, 2]"),
    np.array("{"),
    np.array("null"),
    np.ones((2, 2, 2)),
    np.zeros((0, 200, 3)),
    np.array(1e308),
    np.array([np.inf]),
]


def _npz_mutations(arrays: dict):
    """A real database with one array replaced (shape, dtype, values) or its metadata edited: drawn
    as (key, replacement) and written by ``_write_npz``, so no example holds megabytes in memory."""
    return st.tuples(
        st.sampled_from(sorted(arrays)),
        st.one_of(st.integers(0, len(REPLACEMENTS) - 1), st.text(max_size=20)),
    )


def _write_npz(arrays: dict):
    def write(path: Path, change) -> None:
        key, replacement = change
        value = REPLACEMENTS[replacement] if isinstance(replacement, int) else np.array(replacement)
        with open(path, "wb") as handle:
            np.savez(handle, **(arrays | {key: value}))

    return write


def targets(seed_dir: Path) -> dict:
    """name -> (strategy for the file's bytes, suffix, how the toolkit reads it[, how to write a
    drawn value])."""
    csv_seed = (samples_dir() / "spiral_a.csv").read_bytes()[:6000]
    long_seed = b"tcm,led,x,y,z,time\n" + b"\n".join(
        f"1,{led},{1000 + i:.1f},1200,1500,{i * 0.01:.2f}".encode()
        for i in range(60)
        for led in (1, 2)
    )
    demo = (seed_dir / "demonstration.mcap").read_bytes()
    record = json.loads((seed_dir / "selection.json").read_text())
    from pipeline import default_database_path

    arrays = dict(np.load(default_database_path(), allow_pickle=False))
    c3d_seeds = sorted(PHOENIX.glob("*.c3d"))
    c3d_seed = c3d_seeds[0].read_bytes()[:20000] if c3d_seeds else None
    out = {
        "vz-wide": (
            st.one_of(mutated(csv_seed), tabular()),
            ".csv",
            lambda p: read_recording(p, format="vz-wide"),
        ),
        "vz-long": (
            st.one_of(mutated(long_seed), tabular()),
            ".csv",
            lambda p: read_recording(p, format="vz-long"),
        ),
        "mcap": (mutated(demo), ".mcap", lambda p: read_recording(p, format="mcap")),
        "demonstration": (mutated(demo), ".mcap", read_demonstration),
        "selection": (
            st.one_of(_json_mutations(record), mutated(json.dumps(record).encode()[:4000])),
            ".json",
            SelectionFile.load,
        ),
        "database": (_npz_mutations(arrays), ".npz", load_database, _write_npz(arrays)),
        "mapping": (
            st.one_of(
                tabular(), mutated(b'mode = "rate"\ngain = [0.5, 0.5, 0.3, 0.3]\ndeadzone = 0.08\n')
            ),
            ".toml",
            Mapping.from_toml,
        ),
        "sticks": (
            st.one_of(tabular(), mutated((samples_dir() / "sticks.csv").read_bytes()[:3000])),
            ".csv",
            read_stick_file,
        ),
        "manifest": (
            st.one_of(
                tabular(), mutated(b'path,participant,axes,scale\na.csv,p1,"-z,-x,y",0.333\n')
            ),
            ".csv",
            lambda p: discover(p),
        ),
        "config": (
            mutated(b'axes = "-z,-x,y"\nscale = 0.333\ncutoff = 8.0\ntopk = "best"\n'),
            ".toml",
            lambda p: discover(samples_dir(), config=p),
        ),
    }
    if c3d_seed is not None:
        out["c3d"] = (mutated(c3d_seed), ".c3d", lambda p: read_recording(p, format="c3d"))
    return out


def fuzz(name: str, spec: tuple, n: int, timeout_s: float, folder: Path) -> dict:
    strategy, suffix, read = spec[:3]
    write = spec[3] if len(spec) > 3 else (lambda path, data: path.write_bytes(data))
    crashes: dict[str, dict] = {}
    counted = {"inputs": 0, "read": 0, "refused": 0}
    path = folder / f"input{suffix}"

    @settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=False,
        suppress_health_check=list(HealthCheck),
        phases=["generate"],
    )
    @given(strategy)
    def run(data) -> None:
        counted["inputs"] += 1
        write(path, data)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
        try:
            read(path)
            counted["read"] += 1
        except InputError:
            counted["refused"] += 1
        except (
            Exception,
            MemoryError,
        ) as exc:  # a crash: keep the first input per place it happened
            where = traceback.extract_tb(exc.__traceback__)[-1]
            key = f"{type(exc).__name__} at {Path(where.filename).name}:{where.lineno}"
            shown = data[:300].decode("latin-1") if isinstance(data, bytes) else repr(data)[:300]
            crashes.setdefault(
                key, {"error": f"{type(exc).__name__}: {str(exc)[:200]}", "input": shown}
            )
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)

    run()
    return {"target": name, **counted, "crashes": crashes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--inputs", type=int, default=100_000, help="inputs in all, shared among the targets"
    )
    parser.add_argument(
        "--timeout", type=float, default=10.0, help="seconds before an input counts as a hang"
    )
    parser.add_argument("--memory-gb", type=int, default=6, help="address space an input may take")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    signal.signal(signal.SIGALRM, _alarm)
    # An input that makes a reader allocate without bound raises MemoryError here (a crash, with
    # its input) instead of bringing in the OOM killer.
    resource.setrlimit(resource.RLIMIT_AS, (args.memory_gb << 30, resource.RLIM_INFINITY))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        run_demo(folder / "demo")
        chosen = targets(folder / "demo")
        per_target = max(1, -(-args.inputs // len(chosen)))  # at least --inputs in all
        start = time.perf_counter()
        results = [
            fuzz(name, spec, per_target, args.timeout, folder) for name, spec in chosen.items()
        ]
    report = {
        "inputs": sum(r["inputs"] for r in results),
        "seconds": time.perf_counter() - start,
        "crashes": sum(len(r["crashes"]) for r in results),
        "targets": results,
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print(
        f"{report['inputs']} inputs in {report['seconds']:.0f} s, {report['crashes']} distinct "
        "crash(es)"
    )
    for r in results:
        print(
            f"  {r['target']:14} {r['inputs']:7} inputs: {r['read']:6} read, {r['refused']:6} "
            f"refused, {len(r['crashes'])} crash(es)"
        )
        for key, crash in r["crashes"].items():
            print(f"    {key}: {crash['error']}\n      input: {crash['input'][:120]!r}")


if __name__ == "__main__":
    main()
