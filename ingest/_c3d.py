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


def read_c3d(path: str | Path, *, units: str | None = None) -> Recording:
    """Read a C3D file's 3-D points into a Recording."""
    import c3d

    path = Path(path)
    read_head(path, 512)  # the same one-line errors as every reader for a missing, empty or folder path
    caught: list[str] = []
    frames, valid = [], []
    with open(path, "rb") as handle, warnings.catch_warnings(record=True) as log:
        warnings.simplefilter("always")
        try:
            reader = c3d.Reader(handle)
            rate = float(reader.point_rate)
            n_points = int(reader.point_used)
            for _, points, _ in reader.read_frames(copy=False):
                frames.append(np.array(points[:, :3], dtype=float))
                valid.append(points[:, 3] >= 0)
        except Exception as exc:  # the c3d package fails on damaged files in many unrelated ways
            if len(frames) < MIN_FRAMES:
                raise IngestError(path, f"not a readable C3D file ({type(exc).__name__}: {exc})"[:300],
                                  hint=HINT) from None
            caught.append(f"stopped after frame {len(frames)}: {exc}")
        labels, file_units = _labels(reader, n_points), _units(reader)  # reading these warns too
        caught += [str(w.message).split("\n")[0][:200] for w in log]
    if len(frames) < MIN_FRAMES:
        raise IngestError(path, f"only {len(frames)} frames; at least {MIN_FRAMES} are needed", hint=HINT)
    if not (np.isfinite(rate) and rate > 0) or n_points < 1:
        raise IngestError(path, f"the C3D header says rate {rate} Hz and {n_points} points", hint=HINT)
    positions = np.stack(frames)
    positions[~np.stack(valid)] = np.nan
    zeros_to_nan(positions)
    return Recording(
        time_s=np.arange(len(frames)) / rate, positions=positions, labels=tuple(labels),
        units=units or file_units, rate_hz=rate, source=path,
        metadata={"format": "c3d", "first_frame": int(getattr(reader, "first_frame", 1)),
                  "reader_warnings": sorted(set(caught))},
    )
