"""Write the corpus of malformed and hostile recordings that tests/test_bad_inputs.py feeds to
ingest.

Each file is small and deterministic; ``expected.toml`` says what the one
error line must contain. Run from the repository root to rewrite them:

    python tests/bad_inputs/make_bad_inputs.py
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def _wide(
    rows: int = 40,
    *,
    markers: int = 2,
    moving: bool = True,
    header: str | None = None,
    preamble: str = "Rate,100\nUnits,mm\n",
) -> str:
    t = np.arange(rows) * 0.01
    u = np.clip((t - 0.1) / 0.25, 0, 1) if moving else np.zeros_like(t)
    lines = [
        header or "frame,time (s)," + ",".join(f"M{m} {a}" for m in range(markers) for a in "XYZ")
    ]
    for f, ti in enumerate(t):
        cells = [str(f), f"{ti:.4f}"]
        for m in range(markers):
            cells += [
                f"{1000 + 100 * u[f] * np.cos(6 * u[f]) + 10 * m:.3f}",
                f"{1200 + 100 * u[f]:.3f}",
                f"{800 + 50 * np.sin(6 * u[f]) - 10 * m:.3f}",
            ]
        lines.append(",".join(cells))
    return preamble + "\n".join(lines) + "\n"


def _replace_line(text: str, number: int, line: str) -> str:
    lines = text.split("\n")
    lines[number - 1] = line
    return "\n".join(lines)


def _long(rows: list[str]) -> str:
    return "tcm,led,x,y,z,time\n" + "\n".join(rows) + "\n"


def _long_rows(n: int = 30) -> list[str]:
    return [
        f"1,{led},{1000 + f + led},{1100 + 2 * f},{900 + f * f * 0.1},{f * 0.01:.2f}"
        for f in range(n)
        for led in (1, 2)
    ]


def text_files() -> dict[str, str | bytes]:
    good = _wide()
    lines = good.split("\n")
    return {
        "empty.csv": "",
        "whitespace_only.csv": "\n   \n\t\n",
        "no_header.csv": "\n".join(",".join(str(i + j) for j in range(7)) for i in range(30))
        + "\n",
        "no_time_column.csv": _wide().replace("time (s)", "when"),
        "half_triplet.csv": _wide(header="frame,time (s),M0 X,M0 Y,M0 Z,M1 X,M1 Y,M1 W"),
        "non_numeric_cell.csv": _replace_line(
            good, 12, lines[11].replace(lines[11].split(",")[3], "12.5O", 1)
        ),
        "nan_string_typo.csv": _replace_line(good, 15, lines[14].rsplit(",", 1)[0] + ",NaNN"),
        "time_backwards.csv": _replace_line(
            good, 20, "17,0.0100" + lines[19][lines[19].index(",", 3) :]
        ),
        "duplicate_timestamps.csv": _replace_line(
            good,
            21,
            lines[20].split(",", 1)[0]
            + ","
            + lines[19].split(",")[1]
            + lines[20][lines[20].index(",", 3) :],
        ),
        "ragged_row.csv": _replace_line(good, 9, lines[8].rsplit(",", 2)[0]),
        "mixed_delimiters.csv": _replace_line(good, 11, lines[10].replace(",", ";")),
        "truncated.csv": good[: good.index("\n", len(good) // 2) + 12],
        "too_few_frames.csv": _wide(rows=6),
        "marker_never_seen.csv": "\n".join(
            lines[:3] + [",".join(r.split(",")[:5]) + ",0,0,0" for r in lines[3:-1]]
        )
        + "\n",
        "huge_value.csv": _replace_line(
            good, 30, lines[29].replace(lines[29].split(",")[2], "3.2e+38", 1)
        ),
        "infinite_value.csv": _replace_line(
            good, 25, lines[24].replace(lines[24].split(",")[4], "inf", 1)
        ),
        "binary_junk.csv": bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)),
        "latin1_text.csv": good.replace("Units,mm", "Units,mm\nOperator,Müller").encode("latin-1"),
        "unknown_units.csv": _wide(preamble="Rate,100\nUnits,furlongs\n"),
        "mixed_units.csv": _wide(
            header="frame,time (s),M0 X (mm),M0 Y (mm),M0 Z (mm),M1 X (m),M1 Y (m),M1 Z (m)",
            preamble="Rate,100\n",
        ),
        "bad_rate.csv": _wide(preamble="Rate,fast\nUnits,mm\n"),
        "empty_time_cell.csv": _replace_line(good, 18, "15,," + lines[17].split(",", 2)[2]),
        "hand_gone_too_long.csv": _gone(good),
        "hand_never_moves.csv": _wide(moving=False),
        "long_non_numeric_led.csv": _long(
            _long_rows()[:7] + ["1,two,1000,1100,900,0.04"] + _long_rows()[8:]
        ),
        "long_duplicate_sample.csv": _long(
            _long_rows()[:9] + [_long_rows()[8]] + _long_rows()[10:]
        ),
        "long_time_backwards.csv": _long(
            _long_rows()[:20] + ["1,1,1000,1100,900,0.01"] + _long_rows()[21:]
        ),
    }


def _gone(text: str) -> str:
    """Both markers unseen for 0.3 s in the middle: longer than the default --max-gap."""
    lines = text.split("\n")
    for n in range(12, 42):
        if n < len(lines) - 1:
            cells = lines[n].split(",")
            lines[n] = ",".join(cells[:2] + ["0"] * (len(cells) - 2))
    return "\n".join(lines)


def c3d_files() -> dict[str, bytes]:
    import c3d

    writer = c3d.Writer(point_rate=100.0, point_units="mm")
    for f in range(30):
        points = np.zeros((2, 5), dtype=np.float32)
        points[:, :3] = [[f, 1, 2], [3, f, 5]]
        writer.add_frames([(points, np.zeros((0, 0), dtype=np.float32))])
    writer.set_point_labels(["A", "B"])
    buffer = io.BytesIO()
    writer.write(buffer)
    good = bytearray(buffer.getvalue())
    broken = bytearray(good)
    broken[512:1024] = b"\xff" * 512  # the parameter section
    return {"broken_parameters.c3d": bytes(broken), "header_only.c3d": bytes(good[:512])}


def mcap_files() -> dict[str, bytes]:
    from mcap.writer import Writer

    from ingest import IngestOptions, ingest_file, write_demonstration

    out = {}
    demo = ingest_file(
        HERE.parent.parent / "samples" / "spiral_a.csv",
        IngestOptions(axes="-z,-x,y", scale=0.333, align="none"),
    )
    buffer = io.BytesIO()
    write_demonstration_to(buffer, demo, write_demonstration)
    data = buffer.getvalue()
    out["cut_short.mcap"] = data[: len(data) // 3]
    out["magic_then_junk.mcap"] = data[:8] + bytes(
        np.random.default_rng(1).integers(0, 256, 2048, dtype=np.uint8)
    )
    for name, with_messages in (("empty_topic.mcap", False), ("no_marker_topic.mcap", True)):
        buffer = io.BytesIO()
        writer = Writer(buffer)
        writer.start(profile="ros2", library="tests")
        schema = writer.register_schema(
            name="std_msgs/msg/String", encoding="ros2msg", data=b"string data\n"
        )
        channel = writer.register_channel(
            topic="/chatter", message_encoding="cdr", schema_id=schema
        )
        if name == "empty_topic.mcap":
            pose = writer.register_schema(
                name="geometry_msgs/msg/PoseArray", encoding="ros2msg", data=b""
            )
            writer.register_channel(topic="/mocap/markers", message_encoding="cdr", schema_id=pose)
        if with_messages:
            writer.add_message(
                channel, log_time=1, data=b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", publish_time=1
            )
        writer.finish()
        out[name] = buffer.getvalue()
    return out


def write_demonstration_to(buffer, demo, write) -> None:
    """write_demonstration writes files; go through a temporary one."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = write(Path(folder) / "d.mcap", demo)
        buffer.write(path.read_bytes())


def main() -> None:
    files = {**text_files(), **c3d_files(), **mcap_files()}
    for name, content in files.items():
        (HERE / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    print(f"wrote {len(files)} files to {HERE}")


if __name__ == "__main__":
    main()
