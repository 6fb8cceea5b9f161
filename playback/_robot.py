"""The robot model: joints and limits read from a URDF, and the hand's kinematic chain."""

from __future__ import annotations

import hashlib
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from playback._errors import PlaybackError

ROBOT_DIR = Path(__file__).with_name("robot")
DEFAULT_DESCRIPTION = ROBOT_DIR / "humanoid.toml"


@dataclass(frozen=True)
class Joint:
    """One revolute joint of a URDF, with its fixed origin in the parent link's frame."""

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


@dataclass(frozen=True)
class Robot:
    """A robot model: its joints in URDF order, its hand point and its rest posture.

    Attributes
    ----------
    joints : tuple of Joint
        Every revolute joint, in the URDF's order.
    end_effector_link : str
        The link that carries the hand point.
    end_effector_offset : ndarray of shape (3,)
        The hand point in that link's frame, metres.
    chain : tuple of str
        The joints that move the hand point, from the root outwards.
    rest : ndarray of shape (n_joints,)
        The rest posture, radians, in the order of ``joints``.
    """

    name: str
    urdf_path: Path
    joints: tuple[Joint, ...]
    end_effector_link: str
    end_effector_offset: np.ndarray
    chain: tuple[str, ...]
    rest: np.ndarray
    torso_height_m: float = 0.0
    root_link: str = field(default="torso")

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

    def sha256(self) -> str:
        return hashlib.sha256(self.urdf_path.read_bytes()).hexdigest()

    def full_posture(self, chain_q: np.ndarray) -> np.ndarray:
        """Rest posture with the chain's joints replaced, for every sample.

        chain_q : ndarray of shape (n_samples, n_chain) -> (n_samples, n_joints)
        """
        chain_q = np.atleast_2d(chain_q)
        q = np.tile(self.rest, (len(chain_q), 1))
        q[:, self.chain_indices] = chain_q
        return q


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text: str | None, default: str, where: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in (text or default).split()])
    except ValueError:
        raise PlaybackError(f"{where}: expected numbers, got {text!r}") from None


def read_urdf_joints(path: Path) -> tuple[str, tuple[Joint, ...]]:
    """Revolute joints of a URDF file, in file order; raises PlaybackError on a bad file."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise PlaybackError(f"{path}: cannot read the URDF ({exc})") from None
    joints = []
    for el in root.iter("joint"):
        if el.get("type") not in ("revolute", "continuous"):
            continue
        name = el.get("name", "?")
        where = f"{path}: joint {name}"
        origin = el.find("origin")
        limit = el.find("limit")
        axis = _floats(el.find("axis").get("xyz") if el.find("axis") is not None else None, "1 0 0", where)
        unbounded = el.get("type") == "continuous" or limit is None
        joints.append(Joint(
            name=name,
            parent=el.find("parent").get("link"),
            child=el.find("child").get("link"),
            origin_xyz=_floats(origin.get("xyz") if origin is not None else None, "0 0 0", where),
            origin_rotation=_rpy_matrix(_floats(origin.get("rpy") if origin is not None else None, "0 0 0", where)),
            axis=axis / np.linalg.norm(axis),
            lower=-np.pi if unbounded else float(limit.get("lower", "0")),
            upper=np.pi if unbounded else float(limit.get("upper", "0")),
            velocity=float(limit.get("velocity", "inf")) if limit is not None else np.inf,
            effort=float(limit.get("effort", "0")) if limit is not None else 0.0,
        ))
    return root.get("name", path.stem), tuple(joints)


def load_robot(description: str | Path | None = None) -> Robot:
    """Load a robot from its description TOML (default: the shipped 25-joint humanoid)."""
    path = Path(description) if description is not None else DEFAULT_DESCRIPTION
    try:
        spec = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise PlaybackError(f"{path}: cannot read the robot description ({exc})") from None
    urdf_path = (path.parent / spec["urdf"]).resolve()
    name, joints = read_urdf_joints(urdf_path)
    names = [j.name for j in joints]
    rest = np.zeros(len(joints))
    for joint_name, value in spec.get("rest", {}).items():
        if joint_name not in names:
            raise PlaybackError(f"{path}: rest posture names unknown joint {joint_name!r}")
        rest[names.index(joint_name)] = value
    ee = spec["end_effector"]
    unknown = [n for n in ee["chain"] if n not in names]
    if unknown:
        raise PlaybackError(f"{path}: chain names unknown joints {unknown}")
    robot = Robot(
        name=name,
        urdf_path=urdf_path,
        joints=joints,
        end_effector_link=ee["link"],
        end_effector_offset=np.asarray(ee["offset_m"], dtype=float),
        chain=tuple(ee["chain"]),
        rest=np.clip(rest, [j.lower for j in joints], [j.upper for j in joints]),
        torso_height_m=float(spec.get("torso_height_m", 0.0)),
    )
    return robot
