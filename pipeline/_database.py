"""Building the movement database: the spiral family (dictionary) solved by IK on the robot
(playback)."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np

from dictionary import (
    SCHEMA_VERSION,
    DatabaseError,
    Family,
    MovementDatabase,
    default_family,
    family_conditioning,
    load_database,
)
from pipeline._command_options import DATABASE_OPTIONS
from playback import HandChain, Robot, load_robot

logger = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SAMPLES: int = DATABASE_OPTIONS.default("samples")
MAX_IK_ERROR_M = 5e-4


def cache_dir() -> Path:
    """Where built databases are cached: $SPIRALKIT_CACHE, else ~/.cache/spiralkit (else, where that
    cannot be made, as with HOME=/proc, a folder of this user's in the temporary folder)."""
    given = os.environ.get("SPIRALKIT_CACHE")
    if given:
        folder = Path(given)
        if folder.exists() and not folder.is_dir():
            raise DatabaseError(
                f"SPIRALKIT_CACHE={given} is a file, not a folder",
                hint="point it at a folder, or unset it",
            )
        return folder
    folder = Path.home() / ".cache" / "spiralkit"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
        return folder
    except OSError:
        import tempfile

        fallback = (
            Path(tempfile.gettempdir())
            / f"spiralkit-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"
        )
        logger.warning(
            "cannot cache in %s; caching in %s (set SPIRALKIT_CACHE to choose)", folder, fallback
        )
        return fallback


def _relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def build_database(
    family: Family | None = None, samples: int = DEFAULT_SAMPLES, robot: Robot | None = None
) -> MovementDatabase:
    """Generate the family and solve every movement by IK from the robot's home position.

    Parameters
    ----------
    family : Family, optional
        Default: the toolkit's (96 spirals, tilt+phase; ``dictionary.default_family``).
    samples : int
        Samples per movement (M).
    robot : Robot, optional
        Default: the shipped humanoid.

    Returns
    -------
    MovementDatabase
        N movements: hand paths (N, M, 3) in metres from the hand's home (robot frame), joint
        trajectories (N, M, J) in radians, the family, the robot and the IK errors in its metadata.

    Raises
    ------
    DatabaseError
        When a movement is out of the robot's reach, naming it.
    """
    chosen: Family = family or default_family()
    robot = robot or load_robot()
    trajectories, time_s = chosen.generate(samples)
    chain = HandChain(robot)
    ik = chain.solve_paths(chain.home() + trajectories)
    worst = ik.error.max(axis=1)
    params = chosen.params()
    unreachable = np.flatnonzero(worst > MAX_IK_ERROR_M)
    if unreachable.size:
        i = int(unreachable[0])
        raise DatabaseError(
            f"{unreachable.size} spirals are out of the robot's reach (e.g. basis {i}: "
            f"{params[i]}, IK error {worst[i] * 1e3:.1f} mm); make the family's movements smaller"
        )
    joints = np.stack([robot.full_posture(q) for q in ik.q])
    metadata = {
        "schema_version": SCHEMA_VERSION,
        "params": params,
        "family": chosen.to_dict(),  # with its kind: what reads the database never assumes spirals
        "family_kind": chosen.kind,
        "labels": chosen.labels(),
        "robot_file": _relative(robot.urdf_path),
        # over the URDF and the TOML: the cache key and the check before play
        "robot_sha256": robot.sha256(),
        "robot": robot.to_metadata()
        | {
            "description_file": _relative(robot.description_path)
            if robot.description_path
            else None,
            "urdf_file": _relative(robot.urdf_path),
        },
        "end_effector_link": robot.end_effector_link,
        "end_effector_offset": robot.end_effector_offset.tolist(),
        "home_position_m": chain.home().tolist(),
        "ik_error_m": worst.tolist(),
        "conditioning": family_conditioning(trajectories),
        "frame": "robot torso frame (x forward, y left, z up), origin moved to the hand's home "
        "position",
    }
    return MovementDatabase(
        trajectories=trajectories,
        time_s=time_s,
        joint_trajectories=joints,
        joint_names=tuple(robot.joint_names),
        metadata=metadata,
    )


def default_database_path(
    samples: int = DEFAULT_SAMPLES, robot: Robot | None = None, *, paper: bool = False
) -> Path:
    """The cache file of the default family (or the paper's) on a robot.

    Parameters
    ----------
    samples : int
        Samples per movement.
    robot : Robot, optional
        Default: the shipped humanoid.
    paper : bool
        The paper's family (tilt) instead of the default (tilt+phase).

    Returns
    -------
    Path
        In ``cache_dir()``, named by a hash of the family, the sample count and the robot. The
        robot's hash covers its URDF and its TOML, so editing the hand offset or the rest posture
        builds a new database instead of serving a stale one.
    """
    robot = robot or load_robot()
    key = json.dumps(
        {
            "family": default_family(paper).to_dict(),
            "samples": samples,
            "robot": robot.sha256(),
            "schema": SCHEMA_VERSION,
        },
        sort_keys=True,
    )
    return cache_dir() / f"database-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"


def resolve_database(
    path: str | Path | None, robot: Robot | None = None, *, paper: bool = False
) -> tuple[MovementDatabase, Path]:
    """The database at ``path``, or the default one on ``robot``, built on first use and cached.

    Parameters
    ----------
    path : str or Path, optional
        A database .npz; None for the default.
    robot : Robot, optional
        The default database's robot (default: the shipped humanoid).
    paper : bool
        Without ``path``: the paper's tilt family instead of the toolkit's tilt+phase.

    Returns
    -------
    (MovementDatabase, Path)
        The database and the file it was read from.
    """
    if path is not None:
        return load_database(path), Path(path)
    cached = default_database_path(robot=robot, paper=paper)
    if cached.exists():
        try:
            return load_database(cached), cached
        # the cache is the toolkit's own: a damaged copy is built again
        except DatabaseError as exc:
            logger.warning(
                "the cached database %s is damaged (%s); building it again", cached, exc.problem
            )
    family = default_family(paper)
    logger.info(
        "building the %s database on %s (cached in %s)",
        "paper's" if paper else "default",
        (robot or load_robot()).name,
        cached,
    )
    build_database(family, robot=robot).save(cached)
    return load_database(cached), cached


def robot_frame(db: MovementDatabase) -> tuple[str, np.ndarray]:
    """The database robot's root link and the hand's home in it: where a demonstration's robot_home
    sits."""
    robot = Robot.from_database(db)
    return robot.root_link, HandChain(robot).home()
