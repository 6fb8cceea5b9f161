"""Ingest at scale: an hour at 100 Hz with 40 markers, against a bare pyarrow read of the same file.

    python benchmarks/bench_ingest.py [--minutes 60] [--markers 40] [--keep DIR] [--repeat 3]
    [--json]

The file is a wide Visualeyez-style CSV (360,000 frames x 40 LEDs for an
hour): a hand at rest with noise and occlusions (zeros), drawing one spiral
in the middle. Measured in the same run, each in a fresh process (so both
pay the same cold start: a new process's first touch of hundreds of MB is
part of the cost), interleaved, best of ``--repeat``:

* ``pyarrow_read_s``: ``pyarrow.csv.read_csv`` of the file into float64
  columns, nothing else (the floor: no ingest can be faster than reading);
  pyarrow is imported before the clock starts; ``pyarrow_read_warm_s`` is
  the same read repeated in that process, its memory already touched (a
  floor no fresh process gets, given for comparison: ``ratio_warm``);
* ``ingest_s``: ``pipeline ingest FILE --out DEMO.mcap`` end to end (read,
  clean every marker, centroid, filter, segment, align, resample and write
  the demonstration MCAP with every marker's raw samples around the
  movement), imports of numpy and pyarrow included; ``peak_rss_mb`` is that
  process's peak resident memory;
* ``decoded_mb``: the decoded marker array (frames x markers x 3 float64).

Targets: ratio = ingest_s / pyarrow_read_s within 2, and peak_rss_mb under
4 x decoded_mb.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

RATE_HZ = 100.0


def write_recording(path: Path, minutes: float, markers: int, seed: int = 3) -> None:
    """Write the synthetic CSV in blocks with pyarrow (an hour is ~400 MB of text)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * RATE_HZ)
    offsets = rng.normal(0, 30, (markers, 3))
    spiral_at = n // 2
    path.write_text("Visualeyez VZSoft export\nRate,100.0\nUnits,mm\n")
    names = ["frame", "time (s)"] + [f"LED{m + 1} {a}" for m in range(markers) for a in "XYZ"]
    with open(path, "ab") as handle:
        writer = None
        for a in range(0, n, 50_000):
            b = min(a + 50_000, n)
            frame = np.arange(a, b)
            u = np.clip((frame - spiral_at) / (1.8 * RATE_HZ), 0, 1)
            s = u**3 * (10 - 15 * u + 6 * u * u)
            hand = (
                np.stack(
                    [90 * s * np.cos(4.8 * np.pi * s), 60 * s, 90 * s * np.sin(4.8 * np.pi * s)], 1
                )
                + 1000
            )
            xyz = hand[:, None, :] + offsets + rng.normal(0, 0.35, (b - a, markers, 3))
            xyz[rng.random((b - a, markers)) < 0.01] = 0.0  # occlusions: Visualeyez writes 0, 0, 0
            columns = [pa.array(frame), pa.array(frame / RATE_HZ)]
            columns += [
                pa.array(np.round(xyz[:, m, k], 2)) for m in range(markers) for k in range(3)
            ]
            table = pa.table(columns, names=names)
            if writer is None:
                writer = pacsv.CSVWriter(
                    handle, table.schema, write_options=pacsv.WriteOptions(include_header=True)
                )
            writer.write_table(table)
        writer.close()


BARE_READ = """
import sys, time
import pyarrow as pa
import pyarrow.csv as pacsv
seconds = []
for _ in range(2):
    start = time.perf_counter()
    table = pacsv.read_csv(sys.argv[1], read_options=pacsv.ReadOptions(skip_rows=3),
                           convert_options=pacsv.ConvertOptions(column_types={"frame": pa.int64()}))
    seconds.append(time.perf_counter() - start)
    assert table.num_columns > 2
    del table
print(*seconds, file=sys.stderr)
"""


def bare_read_s(path: Path) -> tuple[float, float]:
    """Seconds of a bare pyarrow read in a fresh process (pyarrow imported before the clock starts),
    and of the same read again in that process, whose memory is then warm."""
    done = subprocess.run(
        [sys.executable, "-c", BARE_READ, str(path)], capture_output=True, text=True, check=True
    )
    cold, warm = done.stderr.strip().splitlines()[-1].split()
    return float(cold), float(warm)


def ingest_in_child(path: Path, out: Path) -> tuple[float, float]:
    """(seconds, peak RSS in MB) of one 'pipeline ingest' in a fresh process."""
    code = (
        "import resource, sys, time\nfrom pipeline.cli import main\nsys.argv = ['pipeline', "
        f"'ingest', {str(path)!r}, '--out', {str(out)!r}, '--axes=x,z,y', '--scale', "
        "'0.333']\nstart = time.perf_counter()\ntry:\n    main()\nexcept SystemExit as exit:\n    "
        "assert not exit.code, exit.code\nprint(time.perf_counter() - start, "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if done.returncode:
        raise SystemExit(f"ingest failed: {done.stderr.strip().splitlines()[-1]}")
    seconds, rss = done.stderr.strip().splitlines()[-1].split()
    return float(seconds), float(rss)


def bench(minutes: float, markers: int, keep: Path | None, repeat: int = 3) -> dict:
    with tempfile.TemporaryDirectory() as scratch:
        path = (keep or Path(scratch)) / f"hour-{minutes:g}min-{markers}markers.csv"
        if not path.is_file():
            print(f"writing {path}", file=sys.stderr)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_recording(path, minutes, markers)
        bare, runs = [], []
        # interleaved, each in a fresh process: both pay the same cold start
        for _ in range(repeat):
            bare.append(bare_read_s(path))
            runs.append(ingest_in_child(path, Path(scratch) / "demo.mcap"))
        bare_s, warm_s, (ingest_s, rss) = (
            min(b[0] for b in bare),
            min(b[1] for b in bare),
            min(runs),
        )
        frames = int(minutes * 60 * RATE_HZ)
        decoded_mb = frames * markers * 3 * 8 / 2**20
        return {
            "frames": frames,
            "markers": markers,
            "file_mb": path.stat().st_size / 2**20,
            "pyarrow_read_s": bare_s,
            "ingest_s": ingest_s,
            "ratio": ingest_s / bare_s,
            "peak_rss_mb": rss,
            "decoded_mb": decoded_mb,
            "rss_over_decoded": rss / decoded_mb,
            "pyarrow_read_warm_s": warm_s,
            "ratio_warm": ingest_s / warm_s,
            "repeat": repeat,
            "pyarrow_read_runs_s": [b[0] for b in bare],
            "ingest_runs_s": [r[0] for r in runs],
            "parent_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--markers", type=int, default=40)
    parser.add_argument(
        "--keep", type=Path, help="write the recording here and reuse it on later runs"
    )
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs of each, interleaved; the best counts"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    r = bench(args.minutes, args.markers, args.keep, max(1, args.repeat))
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(f"{r['frames']} frames x {r['markers']} markers ({r['file_mb']:.0f} MB of CSV)")
    print(
        f"  bare pyarrow read (baseline)  {r['pyarrow_read_s']:6.2f} s   in a fresh process, as "
        "ingest runs"
    )
    print(
        f"  the same read, warm           {r['pyarrow_read_warm_s']:6.2f} s   again in that process"
    )
    print(
        f"  pipeline ingest, end to end   {r['ingest_s']:6.2f} s   ratio {r['ratio']:.2f}x "
        f"({r['ratio_warm']:.2f}x the warm read)"
    )
    print(
        f"  peak memory {r['peak_rss_mb']:.0f} MB = {r['rss_over_decoded']:.1f}x the decoded array "
        f"({r['decoded_mb']:.0f} MB)"
    )


if __name__ == "__main__":
    main()
