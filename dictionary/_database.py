"""The movement database: stored hand spirals with their joint trajectories, as a plain NPZ."""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dictionary._errors import DatabaseError
from dictionary.files import write_atomic

SCHEMA_VERSION = 2  # 2: the robot's description travels in the metadata
SUPPORTED_VERSIONS = (1, 2)
REQUIRED_KEYS = ("trajectories", "time_s", "joint_trajectories", "joint_names", "metadata")


MAX_MAGNITUDE = {
    "trajectories": 100.0,
    "time_s": 1e6,
    "joint_trajectories": 1e3,
}  # m, s, rad: beyond is an edit


def _check_array(name: str, value, ndim: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DatabaseError(f"{name} must be numbers, got {np.asarray(value).dtype}") from None
    if array.ndim != ndim:
        raise DatabaseError(f"{name} must have {ndim} dimensions, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise DatabaseError(f"{name} holds NaN or infinite values")
    if np.abs(array).max(initial=0.0) > MAX_MAGNITUDE.get(name, np.inf):
        raise DatabaseError(
            f"{name} holds values up to {np.abs(array).max():.3g}, beyond {MAX_MAGNITUDE[name]:g}: "
            "not a database the toolkit wrote"
        )
    return array


@dataclass(frozen=True)
class MovementDatabase:
    """Stored hand movements: column i of D is basis i.

    Attributes
    ----------
    trajectories : ndarray of shape (n_bases, n_samples, 3)
        Hand displacement from the home position, robot frame, metres.
    time_s : ndarray of shape (n_samples,)
    joint_trajectories : ndarray of shape (n_bases, n_samples, n_joints)
        The robot's joint angles that realise each trajectory, radians.
    joint_names : tuple of str, length n_joints
    metadata : dict
        JSON-serialisable provenance: family parameters, robot, IK errors.
    """

    trajectories: np.ndarray
    time_s: np.ndarray
    joint_trajectories: np.ndarray
    joint_names: tuple[str, ...]
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        traj = _check_array("trajectories", self.trajectories, 3)
        time_s = _check_array("time_s", self.time_s, 1)
        joints = _check_array("joint_trajectories", self.joint_trajectories, 3)
        if traj.shape[2] != 3 or traj.shape[0] < 1 or traj.shape[1] < 2:
            raise DatabaseError(
                f"trajectories must be (n_bases >= 1, n_samples >= 2, 3), got {traj.shape}"
            )
        if len(time_s) != traj.shape[1] or joints.shape[:2] != traj.shape[:2]:
            raise DatabaseError(
                f"shapes disagree: trajectories {traj.shape}, time_s {time_s.shape}, "
                f"joint_trajectories {joints.shape}"
            )
        if joints.shape[2] != len(self.joint_names):
            raise DatabaseError(f"{len(self.joint_names)} joint names for {joints.shape[2]} joints")
        object.__setattr__(self, "trajectories", traj)
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "joint_trajectories", joints)
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))

    @property
    def n_bases(self) -> int:
        return self.trajectories.shape[0]

    @property
    def n_samples(self) -> int:
        return self.trajectories.shape[1]

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def matrix(self) -> np.ndarray:
        """D of shape (3 * n_samples, n_bases): each column a flattened trajectory (x0, y0, z0, x1,
        ...)."""
        return self.trajectories.reshape(self.n_bases, -1).T

    def labels(self) -> list[str]:
        """A short readable name per basis: the family's own, stored when the database was built."""
        stored = self.metadata.get("labels")
        if isinstance(stored, list) and len(stored) == self.n_bases:
            return [str(label) for label in stored]
        params = self.metadata.get("params") or []  # a database from before labels were stored
        if len(params) != self.n_bases:
            return [f"basis {i}" for i in range(self.n_bases)]
        return [
            f"#{p['index']} r={p['size_m'] * 100:.1f}cm L={p['length_m'] * 100:.0f}cm "
            f"rot{p['rotation']}"
            if isinstance(p, dict) and {"index", "size_m", "length_m", "rotation"} <= set(p)
            else f"basis {i}"
            for i, p in enumerate(params)
        ]

    def save(self, path: str | Path) -> Path:
        """Write the database as an NPZ, atomically (a reader never sees half a file)."""
        path = Path(path)
        arrays: dict[str, Any] = {
            "trajectories": self.trajectories,
            "time_s": self.time_s,
            "joint_trajectories": self.joint_trajectories,
            "joint_names": np.array(self.joint_names, dtype=str),
            "metadata": np.array(json.dumps(self.metadata, sort_keys=True)),
        }
        # built in memory (a few MB): a full disk then fails in one write, not in the zip
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        write_atomic(path, lambda handle: handle.write(buffer.getbuffer()))
        return path


def load_database(path: str | Path) -> MovementDatabase:
    """Read a database NPZ; never unpickles. Raises DatabaseError naming the file and the problem.

    Parameters
    ----------
    path : str or Path
        A database .npz (schema 1 or 2).

    Returns
    -------
    MovementDatabase
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in REQUIRED_KEYS if k not in npz.files]
            if missing:
                raise DatabaseError(
                    f"{path}: not a movement database (missing {', '.join(missing)})"
                )
            arrays: dict[str, Any] = {k: npz[k] for k in REQUIRED_KEYS}
    except FileNotFoundError:
        raise DatabaseError(
            f"{path}: no such file; build one with 'pipeline database build --out {path}'"
        ) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        if isinstance(exc, DatabaseError):
            raise
        raise DatabaseError(f"{path}: not a readable NPZ database ({exc})") from None
    try:
        metadata = json.loads(str(arrays["metadata"]))
    except json.JSONDecodeError as exc:
        raise DatabaseError(f"{path}: field metadata is not JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise DatabaseError(
            f"{path}: field metadata must be a JSON object, not {type(metadata).__name__}"
        )
    version = metadata.get("schema_version")
    if version not in SUPPORTED_VERSIONS:
        raise DatabaseError(
            f"{path}: schema_version {version!r} is not supported (expected {SCHEMA_VERSION})"
        )
    names = arrays["joint_names"]
    if names.ndim != 1 or names.dtype.kind not in "US":
        raise DatabaseError(
            f"{path}: field joint_names must be a list of names, got {names.dtype} of shape "
            f"{names.shape}"
        )
    try:
        return MovementDatabase(
            trajectories=arrays["trajectories"],
            time_s=arrays["time_s"],
            joint_trajectories=arrays["joint_trajectories"],
            joint_names=tuple(arrays["joint_names"].tolist()),
            metadata=metadata,
        )
    except DatabaseError as exc:
        raise DatabaseError(f"{path}: {exc}") from None
