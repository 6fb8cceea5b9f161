"""The robot model: a URDF's joints and fixed transforms, the hand point and rest posture from a
TOML.

A robot is described by two texts: the URDF (links, joints, limits) and a
small TOML naming what a URDF cannot say (the hand point, the joints that
move it, the rest posture). Both travel inside every database built on the
robot, under one hash, so whatever plays, reviews or refines a database uses
the robot that made it.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from dictionary.files import read_text
from playback._errors import PlaybackError

ROBOT_DIR = Path(__file__).with_name("robot")
DEFAULT_DESCRIPTION = ROBOT_DIR / "humanoid.toml"
MOVABLE = ("revolute", "continuous")
KNOWN_TYPES = (*MOVABLE, "fixed", "prismatic", "floating", "planar")


class RobotMetadata(TypedDict):
    """What a database or a session stores of its robot: both texts, their files and hashes."""

    name: str
    description: str
    urdf: str
    description_file: str | None
    urdf_file: str
    urdf_sha256: str
    sha256: str


@dataclass(frozen=True)
class Joint:
    """One URDF joint, with its fixed origin in the parent link's frame.

    ``kind`` is "revolute", "continuous" or "fixed" (a fixed joint is a
    transform between two links: a mount, a flange, a tool frame).

    Attributes
    ----------
    name, parent, child : str
    origin_xyz : ndarray of shape (3,)
    origin_rotation : ndarray of shape (3, 3)
    axis : ndarray of shape (3,)
    lower, upper, velocity, effort : float
    kind : str
    """

    name: str
    parent: str
    child: str
    origin_xyz: np.ndarray  # (3,)
    origin_rotation: np.ndarray  # (3, 3)
    axis: np.ndarray  # (3,), unit, in the child frame
    lower: float
    upper: float
    velocity: float
    effort: float
    kind: str = "revolute"


@dataclass(frozen=True)
class Robot:
    """A robot model: its movable joints in URDF order, its fixed joints, its hand point and its
    rest posture.

    Attributes
    ----------
    joints : tuple of Joint
        Every revolute or continuous joint, in the URDF's order.
    fixed : tuple of Joint
        Every fixed joint (kept as transforms between links).
    end_effector_link : str
        The link that carries the hand point.
    end_effector_offset : ndarray of shape (3,)
        The hand point in that link's frame, metres.
    chain : tuple of str
        The joints that move the hand point, from the root outwards.
    rest : ndarray of shape (n_joints,)
        The rest posture, radians, in the order of ``joints``.
    description : str
        The robot TOML's text; ``urdf_text`` the URDF's.
    """

    name: str
    urdf_path: Path
    joints: tuple[Joint, ...]
    end_effector_link: str
    end_effector_offset: np.ndarray
    chain: tuple[str, ...]
    rest: np.ndarray
    fixed: tuple[Joint, ...] = ()
    description: str = ""
    urdf_text: str = ""
    description_path: Path | None = None

    @functools.cached_property
    def joint_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per movable joint: origin translation (J, 3) and rotation (J, 3, 3), the axis'
        cross-product matrix K and K @ K (J, 3, 3): what every transform of the joints is made of
        (kept once computed)."""
        axes = np.array([j.axis for j in self.joints], dtype=float).reshape(-1, 3)
        k = np.zeros((len(axes), 3, 3))
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axes[:, 2], -axes[:, 1], axes[:, 0]
        return (
            np.array([j.origin_xyz for j in self.joints], dtype=float).reshape(-1, 3),
            np.array([j.origin_rotation for j in self.joints], dtype=float).reshape(-1, 3, 3),
            k,
            k @ k,
        )

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity for j in self.joints])

    @property
    def chain_indices(self) -> np.ndarray:
        """Positions of the chain's joints in ``joints``."""
        names = self.joint_names
        return np.array([names.index(n) for n in self.chain])

    @property
    def root_link(self) -> str:
        """The URDF's root link, the frame the hand point is measured in (the base the simulation
        fixes)."""
        path = self.path_to(self.end_effector_link)
        return path[0].parent if path else self.end_effector_link

    def urdf_sha256(self) -> str:
        return hashlib.sha256(self.urdf_text.encode()).hexdigest()

    def sha256(self) -> str:
        """One hash over both texts: a change to the URDF or to the TOML (hand offset, rest) is a
        new robot."""
        digest = hashlib.sha256()
        for text in (self.description, self.urdf_text):
            digest.update(hashlib.sha256(text.encode()).digest())
        return digest.hexdigest()

    def full_posture(self, chain_q: np.ndarray) -> np.ndarray:
        """Rest posture with the chain's joints replaced, for every sample.

        chain_q : ndarray of shape (n_samples, n_chain) -> (n_samples, n_joints)
        """
        chain_q = np.atleast_2d(chain_q)
        q = np.tile(self.rest, (len(chain_q), 1))
        q[:, self.chain_indices] = chain_q
        return q

    def path_to(self, link: str) -> list[Joint]:
        """Every joint (movable or fixed) from the URDF's root down to ``link``, root first."""
        by_child = {j.child: j for j in (*self.joints, *self.fixed)}
        path = []
        while link in by_child:
            joint = by_child[link]
            path.append(joint)
            link = joint.parent
        return path[::-1]

    def to_metadata(self) -> RobotMetadata:
        """What a database stores of its robot: both texts and their hashes."""
        return {
            "name": self.name,
            "description": self.description,
            "urdf": self.urdf_text,
            "description_file": str(self.description_path) if self.description_path else None,
            "urdf_file": str(self.urdf_path),
            "urdf_sha256": self.urdf_sha256(),
            "sha256": self.sha256(),
        }

    @classmethod
    def from_metadata(cls, meta: dict) -> Robot:
        """The robot a database (or a session) stored with ``to_metadata``; checks its hash."""
        try:
            description, urdf = str(meta["description"]), str(meta["urdf"])
        except (KeyError, TypeError):
            raise PlaybackError(
                "the robot description is incomplete (needs description and urdf)", field="robot"
            ) from None
        path = _urdf_file(meta.get("urdf_file"), urdf)
        robot = robot_from_texts(description, urdf, urdf_path=path, source="the stored robot")
        if meta.get("sha256") not in (None, robot.sha256()):
            raise PlaybackError(
                "the stored robot's texts do not match its sha256",
                field="robot.sha256",
                hint="rebuild the database with 'pipeline database build --robot ROBOT.toml'",
            )
        return robot

    @classmethod
    def from_database(cls, db) -> Robot:
        """The robot that made a MovementDatabase; refuses one whose joints do not match the
        database's."""
        meta = db.metadata.get("robot")
        if isinstance(meta, dict):
            robot = cls.from_metadata(meta)
        # a database from before robots were stored: only the default humanoid, checked by its URDF
        else:
            robot = load_robot()
            if db.metadata.get("robot_sha256") not in (None, robot.urdf_sha256(), robot.sha256()):
                raise PlaybackError(
                    "the database was built on a robot that is not stored in it",
                    field="robot_sha256",
                    hint="rebuild it with 'pipeline database build'",
                )
        if tuple(db.joint_names) != tuple(robot.joint_names):
            raise PlaybackError(
                f"the database's {len(db.joint_names)} joints are not the robot's "
                f"{len(robot.joint_names)}",
                field="joint_names",
                hint="rebuild the database on this robot",
            )
        return robot


def _urdf_file(path: str | None, text: str) -> Path:
    """A file holding ``text``: the original where it is unchanged (meshes beside it resolve), else
    a copy.

    PyBullet and Rerun load a URDF from a path; a copy is content-addressed,
    so one text is written once.
    """
    if path and Path(path).is_file():
        try:
            if Path(path).read_text() == text:
                return Path(path)
        except (OSError, UnicodeDecodeError):
            pass
    folder = Path(tempfile.gettempdir()) / "spiralkit-robots"
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / f"{hashlib.sha256(text.encode()).hexdigest()[:20]}.urdf"
    if not copy.is_file():
        tmp = copy.with_name(f".{copy.name}.{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, copy)
    return copy


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _floats(text: str | None, default: str, where: str, n: int = 3) -> np.ndarray:
    try:
        values = np.array([float(v) for v in (text or default).split()])
    except ValueError:
        raise PlaybackError(f"{where}: expected {n} numbers, got {text!r}") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise PlaybackError(f"{where}: expected {n} finite numbers, got {text!r}")
    return values


def _limit(limit: ET.Element | None, key: str, default: str, where: str) -> float:
    text = limit.get(key, default) if limit is not None else default
    try:
        value = float(text)
    except ValueError:
        raise PlaybackError(f"{where}: limit {key} must be a number, got {text!r}") from None
    if np.isnan(value) or (key in ("lower", "upper") and not np.isfinite(value)):
        raise PlaybackError(f"{where}: limit {key} must be a finite number, got {text!r}")
    return value


def _link(el: ET.Element, tag: str, where: str) -> str:
    found = el.find(tag)
    if found is None or not found.get("link"):
        raise PlaybackError(f"{where}: no {tag} link specified")
    return str(found.get("link"))


def _joint(el: ET.Element, source: str) -> Joint:
    name = el.get("name")
    if not name:
        raise PlaybackError(f"{source}: a joint has no name")
    where = f"{source}: joint {name}"
    kind = el.get("type", "")
    if kind not in KNOWN_TYPES:
        raise PlaybackError(
            f"{where}: unknown type {kind!r}; expected one of {', '.join(KNOWN_TYPES)}"
        )
    if kind not in (*MOVABLE, "fixed"):
        raise PlaybackError(
            f"{where}: {kind} joints are not supported; use revolute, continuous or fixed"
        )
    origin, limit, axis_el = el.find("origin"), el.find("limit"), el.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else None, "1 0 0", where)
    if kind != "fixed" and np.linalg.norm(axis) == 0:
        raise PlaybackError(f"{where}: the axis is zero")
    unbounded = kind != "revolute" or limit is None
    lower = -np.pi if unbounded else _limit(limit, "lower", "0", where)
    upper = np.pi if unbounded else _limit(limit, "upper", "0", where)
    if kind == "revolute" and not lower < upper:
        raise PlaybackError(f"{where}: limit lower ({lower}) must be below upper ({upper})")
    velocity = _limit(limit, "velocity", "inf", where)
    # a joint that may not move is not one the toolkit can drive
    if kind in MOVABLE and not velocity > 0:
        raise PlaybackError(
            f"{where}: limit velocity must be above 0, got {velocity:g}",
            hint="leave it out for no limit",
        )
    return Joint(
        name=name,
        parent=_link(el, "parent", where),
        child=_link(el, "child", where),
        origin_xyz=_floats(origin.get("xyz") if origin is not None else None, "0 0 0", where),
        origin_rotation=_rpy_matrix(
            _floats(origin.get("rpy") if origin is not None else None, "0 0 0", where)
        ),
        axis=axis / max(np.linalg.norm(axis), 1e-300),
        lower=lower,
        upper=upper,
        velocity=velocity,
        effort=_limit(limit, "effort", "0", where),
        kind=kind,
    )


def _check_no_loop(joints: list[Joint], source: str) -> None:
    """A URDF is a tree: walking from any link to its parent must reach the root, never come round
    again."""
    parent_of = {j.child: j.parent for j in joints}
    for start in parent_of:
        seen, link = {start}, start
        while link in parent_of:
            link = parent_of[link]
            if link in seen:
                raise PlaybackError(
                    f"{source}: the joints form a loop through link {link}",
                    hint="a URDF is a tree: each link has one parent, and none is its own ancestor",
                )
            seen.add(link)


def read_urdf_text(
    text: str, source: str = "URDF"
) -> tuple[str, tuple[Joint, ...], tuple[Joint, ...]]:
    """(robot name, movable joints, fixed joints) of a URDF, in file order; PlaybackError names the
    element."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise PlaybackError(f"{source}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise PlaybackError(f"{source}: the root element is <{root.tag}>, not <robot>")
    joints = [_joint(el, source) for el in root.iter("joint")]
    children = [j.child for j in joints]
    twice = sorted({c for c in children if children.count(c) > 1})
    if twice:
        raise PlaybackError(f"{source}: link {twice[0]} is the child of more than one joint")
    _check_no_loop(joints, source)
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise PlaybackError(
            f"{source}: joint {sorted({n for n in names if names.count(n) > 1})[0]} appears twice"
        )
    movable = tuple(j for j in joints if j.kind in MOVABLE)
    return root.get("name", "robot"), movable, tuple(j for j in joints if j.kind == "fixed")


def read_urdf_joints(path: Path) -> tuple[str, tuple[Joint, ...]]:
    """Movable joints of a URDF file, in file order; raises PlaybackError on a bad file."""
    text = read_text(path, "URDF", PlaybackError)
    name, joints, _ = read_urdf_text(text, str(path))
    return name, joints


def _table(spec: dict, key: str, source: str) -> dict[str, Any]:
    value = spec.get(key)
    if not isinstance(value, dict):
        raise PlaybackError(
            f"{source}: no [{key}] table", hint="see playback/robot/humanoid.toml for the layout"
        )
    return value


def _end_effector(
    spec: dict, source: str, names: list[str]
) -> tuple[str, np.ndarray, tuple[str, ...]]:
    ee = _table(spec, "end_effector", source)
    link, offset, chain = ee.get("link"), ee.get("offset_m", [0.0, 0.0, 0.0]), ee.get("chain")
    if not isinstance(link, str) or not link:
        raise PlaybackError(f"{source}: end_effector.link must name a link")
    if not (
        isinstance(offset, list)
        and len(offset) == 3
        and all(isinstance(v, int | float) and np.isfinite(v) for v in offset)
    ):
        raise PlaybackError(
            f"{source}: end_effector.offset_m must be three numbers (metres), got {offset!r}"
        )
    if not (isinstance(chain, list) and chain and all(isinstance(n, str) for n in chain)):
        raise PlaybackError(f"{source}: end_effector.chain must list the joints that move the hand")
    unknown = [n for n in chain if n not in names]
    if unknown:
        raise PlaybackError(
            f"{source}: end_effector.chain names unknown joints {unknown}",
            hint=f"movable joints: {', '.join(names[:12])}",
        )
    return link, np.asarray(offset, dtype=float), tuple(chain)


def _rest(spec: dict, source: str, joints: tuple[Joint, ...]) -> np.ndarray:
    names = [j.name for j in joints]
    rest = np.zeros(len(joints))
    values = spec.get("rest", {})
    if not isinstance(values, dict):
        raise PlaybackError(f"{source}: [rest] must be a table of joint = radians")
    for joint_name, value in values.items():
        if joint_name not in names:
            raise PlaybackError(f"{source}: rest posture names unknown joint {joint_name!r}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
            raise PlaybackError(
                f"{source}: rest.{joint_name} must be a number (radians), got {value!r}"
            )
        rest[names.index(joint_name)] = value
    return np.clip(rest, [j.lower for j in joints], [j.upper for j in joints])


MESH_LIMIT_BYTES = 256 << 20  # a robot's mesh: far below this


def _check_meshes(urdf: str, urdf_path: Path) -> None:
    """Every mesh file a URDF names (relative to it, or absolute) is a regular file of sane size:
    PyBullet and the viewer would read a pipe forever, or /dev/zero until memory runs out.
    ``package://`` meshes are left to the tools that resolve them."""
    from dictionary.files import check_regular

    root = ET.fromstring(urdf)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if not name or "://" in name:
            continue
        path = Path(name) if Path(name).is_absolute() else urdf_path.parent / name
        if path.exists():  # a missing mesh: the robot still moves, only its picture is lost
            check_regular(path, "mesh", PlaybackError, MESH_LIMIT_BYTES)


def robot_from_texts(
    description: str,
    urdf: str,
    *,
    urdf_path: Path,
    source: str = "robot description",
    description_path: Path | None = None,
) -> Robot:
    """A Robot from its TOML and URDF texts; PlaybackError names the file and the element that is
    wrong."""
    try:
        spec = tomllib.loads(description)
    except tomllib.TOMLDecodeError as exc:
        raise PlaybackError(f"{source}: not valid TOML ({exc})") from None
    name, joints, fixed = read_urdf_text(urdf, str(urdf_path))
    _check_meshes(urdf, urdf_path)
    link, offset, chain = _end_effector(spec, source, [j.name for j in joints])
    if link not in {j.child for j in (*joints, *fixed)}:
        raise PlaybackError(
            f"{source}: end_effector.link {link!r} is not a child link of any joint in the URDF"
        )
    robot = Robot(
        name=name,
        urdf_path=urdf_path,
        joints=joints,
        fixed=fixed,
        end_effector_link=link,
        end_effector_offset=offset,
        chain=chain,
        rest=_rest(spec, source, joints),
        description=description,
        urdf_text=urdf,
        description_path=description_path,
    )
    on_path = [j.name for j in robot.path_to(link)]
    off = [n for n in chain if n not in on_path]
    if off:
        raise PlaybackError(
            f"{source}: chain joint {off[0]} does not move link {link}",
            hint="list the joints between the root and the hand, root first",
        )
    if [n for n in on_path if n in chain] != list(chain):
        raise PlaybackError(
            f"{source}: end_effector.chain must run from the root outwards: "
            f"{', '.join(n for n in on_path if n in chain)}"
        )
    return robot


def load_robot(description: str | Path | None = None) -> Robot:
    """Load a robot from its description TOML (default: the shipped 25-joint humanoid).

    Parameters
    ----------
    description : str or Path, optional

    Returns
    -------
    Robot
    """
    path = Path(description) if description is not None else DEFAULT_DESCRIPTION
    text = read_text(path, "robot description", PlaybackError)
    try:
        urdf_name = tomllib.loads(text).get("urdf")
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise PlaybackError(f"{path}: not valid TOML ({exc})") from None
    if not isinstance(urdf_name, str) or not urdf_name:
        raise PlaybackError(f"{path}: urdf must name the robot's URDF file (relative to this file)")
    urdf_path = (path.parent / urdf_name).resolve()
    urdf = read_text(urdf_path, "URDF", PlaybackError)
    return robot_from_texts(
        text, urdf, urdf_path=urdf_path, source=str(path), description_path=path.resolve()
    )
