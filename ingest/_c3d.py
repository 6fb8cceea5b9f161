"""C3D files, including Phoenix Visualeyez's own malformed exports.

Phoenix's exports break the standard in ways that crash strict readers: a
POINT:DATA_START of 0, empty descriptions, ANALOG:OFFSET stored as float,
no FORCE_PLATFORMS:USED, and a last frame the file does not hold. The
pure-Python ``c3d`` package reads them with warnings; those warnings are
kept in the recording's metadata instead of being printed. A point whose
residual is negative is invalid (the C3D convention) and so is one at
exactly 0, 0, 0 (Visualeyez's convention); both become NaN.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ingest._csv import read_head
from ingest._errors import IngestError
from ingest._types import UNIT_TO_M, Recording, zeros_to_nan

MIN_FRAMES = 10
HINT = "re-export the take as C3D, or as Visualeyez-style CSV"


def _units(reader) -> str:
    try:
        units = reader.get("POINT:UNITS").string_value.strip().lower()
    except (AttributeError, KeyError, UnicodeDecodeError):
        return "mm"
    return units if units in UNIT_TO_M else "mm"


def _labels(reader, n: int) -> list[str]:
    try:
        labels = [str(label).strip() for label in reader.point_labels]
    except (AttributeError, KeyError, UnicodeDecodeError):
        labels = []
    labels = labels[:n] + [f"marker{i + 1}" for i in range(len(labels), n)]
    seen: dict[str, int] = {}
    out = []
    for label in labels:  # C3D allows repeated labels; a Recording does not
        label = label or "marker"
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    return out


def read_c3d(path: str | Path, *, units: str | None = None, one_read: bool = True) -> Recording:
    """Read a C3D file's 3-D points into a Recording.

    The points of every frame are decoded at once, as the ``c3d`` package
    decodes them frame by frame (an hour at 100 Hz is 360,000 frames); with
    ``one_read=False``, or for DEC floats, its own frame loop does it.
    """
    import c3d

    path = Path(path)
    # the same one-line errors as every reader for a missing, empty or folder path
    read_head(path, 512)
    caught: list[str] = []
    with open(path, "rb") as handle, warnings.catch_warnings(record=True) as log:
        warnings.simplefilter("always")
        try:
            reader = c3d.Reader(handle)
            rate = float(reader.point_rate)
            n_points = int(reader.point_used)
        except Exception as exc:  # the c3d package fails on damaged files in many unrelated ways
            raise IngestError(
                path, f"not a readable C3D file ({type(exc).__name__}: {exc})"[:300], hint=HINT
            ) from None
        try:
            read = _all_frames(reader, handle, path) if one_read else None
        # a header too odd to decode at once: the package's own loop reads, or refuses, it
        except Exception:
            read = None
        positions, valid = read if read is not None else _frame_by_frame(reader, path, caught)
        labels, file_units = _labels(reader, n_points), _units(reader)  # reading these warns too
        caught += [str(w.message).split("\n")[0][:200] for w in log]
    if len(positions) < MIN_FRAMES:
        raise IngestError(
            path, f"only {len(positions)} frames; at least {MIN_FRAMES} are needed", hint=HINT
        )
    if not (np.isfinite(rate) and rate > 0) or n_points < 1:
        raise IngestError(
            path, f"the C3D header says rate {rate} Hz and {n_points} points", hint=HINT
        )
    positions[~valid] = np.nan
    zeros_to_nan(positions)
    return Recording(
        time_s=np.arange(len(positions)) / rate,
        positions=positions,
        labels=tuple(labels),
        units=units or file_units,
        rate_hz=rate,
        source=path,
        metadata={
            "format": "c3d",
            "first_frame": int(getattr(reader, "first_frame", 1)),
            "reader_warnings": sorted(set(caught)),
        },
    )


def _frame_by_frame(reader, path: Path, caught: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(positions, valid) from the c3d package's frame loop; a damaged frame ends the recording
    there."""
    frames, valid = [], []
    try:
        for _, points, _ in reader.read_frames(copy=False):
            frames.append(np.array(points[:, :3], dtype=float))
            valid.append(points[:, 3] >= 0)
    except Exception as exc:  # the c3d package fails on damaged files in many unrelated ways
        if len(frames) < MIN_FRAMES:
            raise IngestError(
                path, f"not a readable C3D file ({type(exc).__name__}: {exc})"[:300], hint=HINT
            ) from None
        caught.append(f"stopped after frame {len(frames)}: {exc}")
    if not frames:
        return np.zeros((0, int(reader.point_used), 3)), np.zeros(
            (0, int(reader.point_used)), dtype=bool
        )
    return np.stack(frames), np.stack(valid)


def _all_frames(reader, handle, path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(positions, valid) of every frame the file holds, in one read, decoded as Reader.read_frames
    decodes each frame (same warnings too); None for DEC floats, which that loop converts word by
    word."""
    order = {"INTEL": "<", "MIPS": ">"}.get(reader.proc_type)
    scale = float(reader.point_scale)
    if order is None or not np.isfinite(scale):
        return None
    is_float, n_points = scale < 0, int(reader.point_used)
    word = np.dtype(order + ("f4" if is_float else "i2"))
    point_bytes = 4 * n_points * word.itemsize
    frame_bytes = point_bytes + int(reader.analog_used) * int(reader.analog_per_frame) * (
        4 if is_float else 2
    )
    start, size = (int(reader.header.data_block) - 1) * 512, path.stat().st_size
    wanted = max(0, int(reader.last_frame) - int(reader.first_frame) + 1)
    held = min(wanted, max(0, size - start) // frame_bytes) if frame_bytes else 0
    handle.seek(start)
    data = handle.read(held * frame_bytes)
    words = np.ndarray(
        (held, n_points, 4),
        dtype=word,
        buffer=data,
        strides=(frame_bytes, 4 * word.itemsize, word.itemsize),
    )  # past each frame's analog words
    if is_float:  # float32 to float64 is exact: as the loop's float32 buffer, then float64
        xyz, last = words[..., :3].astype(np.float64), words[..., 3].astype(np.int32)
    else:  # scaled in float64, rounded to the loop's float32 buffer
        xyz, last = (
            (words[..., :3] * abs(scale)).astype(np.float32).astype(np.float64),
            words[..., 3],
        )
    finite = np.isfinite(xyz).all(axis=-1)  # the residual, a byte times a finite scale, always is
    if not finite.all():
        xyz[~finite] = 0.0
    if held < wanted:
        warnings.warn(
            f"reached end of file (EOF) while reading POINT data at frame index {held}",
            stacklevel=2,
        )
    elif size - (start + held * frame_bytes) >= 512:
        warnings.warn(
            f"incomplete reading of data blocks. {size - (start + held * frame_bytes)} bytes "
            "remained after all datablocks were read!",
            stacklevel=2,
        )
    return xyz, (last >= 0) & finite
