"""Start-up: the CPU that `pipeline --version` and `pipeline -h` cost, against `python -c pass`.

    python benchmarks/bench_startup.py [--repeats 10] [--json]

Also a whole first command a user runs on a shipped sample, where start-up is most of the time:
``pipeline ingest samples/spiral_a.csv`` and ``pipeline select`` of its demonstration (the
default database cached, as after the first run).

Each command runs ``--repeats`` times as a child process; its user + system CPU
comes from ``getrusage(RUSAGE_CHILDREN)``, so other load on the machine adds
little. The floor, ``python -c pass``, is measured in the same run and every
figure is also given above it. Targets: ``--version`` <= 0.15 s, ``-h`` <= 0.3 s.
``-h`` is measured with stdout on a pipe (plain help); on a terminal the help is
drawn with rich, which costs about 0.2 s more (reported as ``-h (terminal)``). Each command runs
once before it is measured, with bytecode writing on, as in a user's installation.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

PIPELINE = shutil.which("pipeline", path=str(Path(sys.executable).parent)) or "pipeline"
SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "spiral_a.csv"
COMMANDS = {
    "python -c pass": ([sys.executable, "-c", "pass"], False),
    "pipeline --version": ([PIPELINE, "--version"], False),
    "pipeline -h": ([PIPELINE, "-h"], False),
    "pipeline -h (terminal)": ([PIPELINE, "-h"], True),
}


def _first_commands(folder: Path) -> dict[str, tuple[list[str], bool]]:
    demo = str(folder / "demo.mcap")
    ingest = [PIPELINE, "ingest", str(SAMPLE), "--axes=-z,-x,y", "--scale=0.333", "-o", demo]
    select = [PIPELINE, "select", demo, "-o", str(folder / "SELECTION.json")]
    return {"pipeline ingest (a sample)": (ingest, False), "pipeline select (it)": (select, False)}


# As a user's installation runs: with its bytecode written (pip compiles a wheel's modules; an
# editable checkout writes them on first import), even where this shell sets
# PYTHONDONTWRITEBYTECODE.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _on_a_terminal(argv: list[str]) -> None:
    """Run with stdout on a pseudo-terminal, reading (and dropping) everything it draws."""
    master, slave = pty.openpty()
    child = subprocess.Popen(argv, stdout=slave, stderr=slave, env=ENV)
    os.close(slave)
    try:
        while os.read(master, 65536):
            pass
    except OSError:  # EIO: the child closed its end
        pass
    finally:
        os.close(master)
    child.wait()


def _cpu_s(argv: list[str], terminal: bool) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    if terminal:
        _on_a_terminal(argv)
    else:
        subprocess.run(argv, stdout=subprocess.DEVNULL, check=True, env=ENV)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        commands = COMMANDS | _first_commands(Path(folder))
        for argv, terminal in commands.values():  # once first: bytecode, the database's cache
            _cpu_s(argv, terminal)
        for name, (argv, terminal) in commands.items():
            times = sorted(_cpu_s(argv, terminal) for _ in range(args.repeats))
            results[name] = times[len(times) // 2]
    floor = results["python -c pass"]
    if args.json:
        print(json.dumps({"median_cpu_s": results, "floor_s": floor}, indent=1))
        return
    print(f"{'command':28} {'CPU s':>7} {'above python':>13}")
    for name, cpu in results.items():
        print(f"{name:28} {cpu:7.3f} {cpu - floor:13.3f}")


if __name__ == "__main__":
    main()
