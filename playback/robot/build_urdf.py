"""Write ``humanoid.urdf``: a 25-joint, 0.58 m humanoid in a NAO-like layout.

The URDF is a source file kept in the repository; this script is how it is
edited. Change a number here, run ``python -m playback.robot.build_urdf``, and
commit both. ``tests/playback/test_robot.py`` checks they agree.

Frames follow REP 103: x forward, y left, z up, metres, radians. Every link
is a primitive shape (box, cylinder or sphere) with a mass and the inertia of
that solid, so the model needs no mesh files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

URDF_PATH = Path(__file__).with_name("humanoid.urdf")


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    shape: str  # "box", "cylinder" or "sphere"
    size: tuple[float, ...]  # box (x, y, z); cylinder (radius, length); sphere (radius,)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # geometry centre in the link frame
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # geometry orientation
    color: str = "grey"


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float  # rad/s
    effort: float  # N m


X_ALONG = (0.0, math.pi / 2, 0.0)  # turns a cylinder's z axis onto x
HALF = math.sqrt(0.5)

LINKS = [
    Link("torso", 1.05, "box", (0.075, 0.12, 0.18), (0.0, 0.0, 0.02), color="white"),
    Link("neck", 0.07, "cylinder", (0.015, 0.02), (0.0, 0.0, 0.01)),
    Link("head", 0.60, "sphere", (0.05,), (0.0, 0.0, 0.05), color="white"),
    # Arms: upper arm and forearm lie along their link's x axis.
    *[
        link
        for side in "LR"
        for link in (
            Link(f"{side}Shoulder", 0.07, "sphere", (0.02,)),
            Link(f"{side}Bicep", 0.16, "cylinder", (0.018, 0.09), (0.05, 0.0, 0.0), X_ALONG),
            Link(f"{side}Elbow", 0.06, "sphere", (0.016,)),
            Link(f"{side}ForeArm", 0.08, "cylinder", (0.015, 0.05), (0.028, 0.0, 0.0), X_ALONG),
            Link(f"{side}Wrist", 0.10, "box", (0.05, 0.02, 0.035), (0.03, 0.0, 0.005)),
            Link(f"{side}Finger", 0.02, "box", (0.03, 0.01, 0.012), (0.015, 0.0, -0.006)),
        )
    ],
    # Legs: thigh and tibia hang along -z.
    *[
        link
        for side in "LR"
        for link in (
            *([Link("LPelvis", 0.07, "sphere", (0.015,))] if side == "L" else []),
            Link(f"{side}Hip", 0.14, "sphere", (0.02,)),
            Link(f"{side}Thigh", 0.39, "cylinder", (0.025, 0.09), (0.0, 0.0, -0.05)),
            Link(f"{side}Tibia", 0.30, "cylinder", (0.022, 0.095), (0.0, 0.0, -0.05)),
            Link(f"{side}Ankle", 0.13, "sphere", (0.018,)),
            Link(
                f"{side}Foot", 0.16, "box", (0.16, 0.08, 0.02), (0.02, 0.0, -0.035), color="white"
            ),
        )
    ],
]


def _arm(side: str) -> list[Joint]:
    s = 1.0 if side == "L" else -1.0
    roll = (-0.3142, 1.3265) if side == "L" else (-1.3265, 0.3142)
    elbow = (-1.5446, -0.0349) if side == "L" else (0.0349, 1.5446)
    return [
        Joint(
            f"{side}ShoulderPitch",
            "torso",
            f"{side}Shoulder",
            (0.0, s * 0.098, 0.10),
            (0, 1, 0),
            -2.0857,
            2.0857,
            8.27,
            1.3,
        ),
        Joint(
            f"{side}ShoulderRoll",
            f"{side}Shoulder",
            f"{side}Bicep",
            (0.0, 0.0, 0.0),
            (0, 0, 1),
            *roll,
            7.19,
            1.3,
        ),
        Joint(
            f"{side}ElbowYaw",
            f"{side}Bicep",
            f"{side}Elbow",
            (0.105, s * 0.015, 0.0),
            (1, 0, 0),
            -2.0857,
            2.0857,
            8.27,
            1.3,
        ),
        Joint(
            f"{side}ElbowRoll",
            f"{side}Elbow",
            f"{side}ForeArm",
            (0.0, 0.0, 0.0),
            (0, 0, 1),
            *elbow,
            7.19,
            1.3,
        ),
        Joint(
            f"{side}WristYaw",
            f"{side}ForeArm",
            f"{side}Wrist",
            (0.05595, 0.0, 0.0),
            (1, 0, 0),
            -1.8238,
            1.8238,
            24.6,
            0.4,
        ),
        Joint(
            f"{side}Hand",
            f"{side}Wrist",
            f"{side}Finger",
            (0.06, 0.0, 0.0),
            (0, 1, 0),
            0.0,
            1.0,
            8.33,
            0.3,
        ),
    ]


def _leg(side: str) -> list[Joint]:
    hip_roll = (-0.3794, 0.7904) if side == "L" else (-0.7904, 0.3794)
    ankle_roll = (-0.3978, 0.7690) if side == "L" else (-0.7689, 0.3886)
    joints = []
    if side == "L":
        # NAO's two hip yaw-pitch joints are driven by one motor: the model has the left one only.
        joints.append(
            Joint(
                "LHipYawPitch",
                "torso",
                "LPelvis",
                (0.0, 0.05, -0.085),
                (0, HALF, -HALF),
                -1.1453,
                0.7408,
                4.16,
                3.3,
            )
        )
        hip_parent, hip_xyz = "LPelvis", (0.0, 0.0, 0.0)
    else:
        hip_parent, hip_xyz = "torso", (0.0, -0.05, -0.085)
    return joints + [
        Joint(f"{side}HipRoll", hip_parent, f"{side}Hip", hip_xyz, (1, 0, 0), *hip_roll, 4.16, 3.3),
        Joint(
            f"{side}HipPitch",
            f"{side}Hip",
            f"{side}Thigh",
            (0.0, 0.0, 0.0),
            (0, 1, 0),
            -1.5358,
            0.4840,
            6.40,
            3.0,
        ),
        Joint(
            f"{side}KneePitch",
            f"{side}Thigh",
            f"{side}Tibia",
            (0.0, 0.0, -0.10),
            (0, 1, 0),
            -0.0923,
            2.1125,
            6.40,
            3.0,
        ),
        Joint(
            f"{side}AnklePitch",
            f"{side}Tibia",
            f"{side}Ankle",
            (0.0, 0.0, -0.1029),
            (0, 1, 0),
            -1.1895,
            0.9227,
            6.40,
            3.0,
        ),
        Joint(
            f"{side}AnkleRoll",
            f"{side}Ankle",
            f"{side}Foot",
            (0.0, 0.0, 0.0),
            (1, 0, 0),
            *ankle_roll,
            4.16,
            3.3,
        ),
    ]


JOINTS = [
    Joint("HeadYaw", "torso", "neck", (0.0, 0.0, 0.1265), (0, 0, 1), -2.0857, 2.0857, 8.27, 0.4),
    Joint("HeadPitch", "neck", "head", (0.0, 0.0, 0.02), (0, 1, 0), -0.6720, 0.5149, 7.19, 0.4),
    *_arm("L"),
    *_arm("R"),
    *_leg("L"),
    *_leg("R"),
]

COLORS = {"grey": "0.55 0.57 0.6 1", "white": "0.92 0.92 0.94 1"}


def _inertia(link: Link) -> tuple[float, float, float]:
    """Principal moments of the solid about its centre, in its own axes."""
    m = link.mass
    if link.shape == "box":
        x, y, z = link.size
        return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
    if link.shape == "cylinder":
        r, h = link.size
        side = m * (3 * r * r + h * h) / 12
        if link.rpy == X_ALONG:  # the cylinder's axis is the link's x
            return (m * r * r / 2, side, side)
        return (side, side, m * r * r / 2)
    (r,) = link.size
    i = 2 * m * r * r / 5
    return (i, i, i)


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _geometry(link: Link) -> str:
    if link.shape == "box":
        return f'<box size="{_fmt(link.size)}"/>'
    if link.shape == "cylinder":
        r, h = link.size
        return f'<cylinder radius="{r:.6g}" length="{h:.6g}"/>'
    return f'<sphere radius="{link.size[0]:.6g}"/>'


def _link_xml(link: Link) -> str:
    ixx, iyy, izz = _inertia(link)
    origin = f'<origin xyz="{_fmt(link.offset)}" rpy="{_fmt(link.rpy)}"/>'
    geometry = _geometry(link)
    return f"""  <link name="{link.name}">
    <inertial>
      <origin xyz="{_fmt(link.offset)}" rpy="0 0 0"/>
      <mass value="{link.mass:.6g}"/>
      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>
    </inertial>
    <visual>
      {origin}
      <geometry>{geometry}</geometry>
      <material name="{link.color}"/>
    </visual>
    <collision>
      {origin}
      <geometry>{geometry}</geometry>
    </collision>
  </link>"""


def _joint_xml(joint: Joint) -> str:
    return f"""  <joint name="{joint.name}" type="revolute">
    <parent link="{joint.parent}"/>
    <child link="{joint.child}"/>
    <origin xyz="{_fmt(joint.xyz)}" rpy="0 0 0"/>
    <axis xyz="{_fmt(joint.axis)}"/>
    <limit lower="{joint.lower:.6g}" upper="{joint.upper:.6g}"
           velocity="{joint.velocity:.6g}" effort="{joint.effort:.6g}"/>
    <dynamics damping="0.05" friction="0.0"/>
  </joint>"""


def render() -> str:
    """The URDF text, deterministic."""
    materials = "\n".join(
        f'  <material name="{name}"><color rgba="{rgba}"/></material>'
        for name, rgba in COLORS.items()
    )
    body = "\n".join([_link_xml(link) for link in LINKS] + [_joint_xml(j) for j in JOINTS])
    header = "<!-- Generated by playback/robot/build_urdf.py: edit that file, not this one. -->"
    robot = f'<robot name="humanoid25">\n{materials}\n{body}\n</robot>\n'
    return f'<?xml version="1.0"?>\n{header}\n{robot}'


def main() -> None:
    URDF_PATH.write_text(render())
    print(f"wrote {URDF_PATH} ({len(JOINTS)} joints, {sum(link.mass for link in LINKS):.2f} kg)")


if __name__ == "__main__":
    main()
