"""The thesis' 9-DOF mobile manipulator: a differential-drive base carrying a KUKA LBR iiwa 14.

Thesis Sec. 2.3.3, Fig. 2.23/2.24, Table 2.4 and Eqs. (2.80)–(2.98).

Planning model
--------------
For planning, the base is "equated to two prismatic joints and one revolute
joint" (thesis Sec. 2.3.2), so the configuration is Eq. (2.80)::

    X = (x_m, y_m, phi, theta_1, ..., theta_7)

``(x_m, y_m)`` is the point P_M where the arm is mounted (Table 2.4) and
``phi`` the heading. P_M lies a distance ``d`` ahead of P_0, the midpoint of
the wheel axle, on the axis of symmetry, which is exactly the point whose
velocity Eq. (2.94) describes. The frame ``base_link`` sits at P_M on the floor,
x forward, z up.

Arm parameters
--------------
The link lengths of the LBR iiwa 14 R820 are the published ones: 0.360 m from
the robot base to axis A2, 0.420 m from A2 to A4, 0.400 m from A4 to A6 and
0.126 m from A6 to the flange (KUKA, *LBR iiwa 7 R800, LBR iiwa 14 R820
Specification*, Spez LBR iiwa V7, 2016, Sec. 4.2 "Dimensions"; they equal the
DH offsets d1, d3, d5, d7 used by e.g. the iiwa_stack model). The joint
ranges and maximal speeds are the specification's "axis data" for the
iiwa 14: ranges ±170, ±120, ±170, ±120, ±170, ±120, ±175 deg and speeds 85,
85, 100, 75, 130, 135, 135 deg/s. The intermediate frame offsets (A1 at
0.1575 m, A3 at 0.2045 m above A2, A5 at 0.1845 m above A4, A7 at 0.081 m
above A6) only place the collision capsules; the axes of A1/A3 and A3/A5
are collinear at the zero pose, so they do not change the kinematics.

Axis directions follow the KUKA convention at the zero pose (arm pointing
straight up): A1, A3, A5, A7 about +z, A2 and A6 about +y, A4 about -y.

Base parameters
---------------
The thesis does not give numbers for r, b and d (Table 2.4 names them only).
We use a base of the size of a KUKA KMR-like platform, documented here and
exported as :data:`BASE_PARAMETERS`: wheel radius r = 0.1 m, half track
b = 0.3 m, mount offset d = 0.25 m, chassis 1.0 x 0.7 x 0.4 m, and the arm
mounted on a 0.3 m pedestal at height 0.8 m, so that the end-effector heights
of the thesis' experiments (1.2 to 1.95 m, Sec. 2.3.5) are in reach.

Collision geometry is primitive only: boxes for the chassis, cylinders for the
wheels, the pedestal and the arm's base casting, capsules for the arm links.
The allowed-collision set
(adjacent bodies and pairs touching in the nominal pose) is computed by
:class:`hocil.robot.RobotModel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BaseParameters:
    """Geometry of the differential-drive base (Table 2.4), in metres.

    Attributes
    ----------
    wheel_radius : float
        r, the wheel radius.
    half_track : float
        b, the distance from each driving wheel to the axis of symmetry.
    mount_offset : float
        d, the distance from the axle midpoint P_0 to the arm mount P_M.
    mount_height : float
        Height of the arm's base flange above the floor.
    """

    wheel_radius: float = 0.10
    half_track: float = 0.30
    mount_offset: float = 0.25
    mount_height: float = 0.80
    chassis_size: tuple[float, float, float] = (1.0, 0.7, 0.4)
    chassis_bottom: float = 0.10


BASE_PARAMETERS = BaseParameters()

#: Joint names of the arm, A1..A7.
ARM_JOINTS = tuple(f"iiwa_joint_{i}" for i in range(1, 8))

#: Position limits of the LBR iiwa 14 R820, rad (specification "axis data").
ARM_POSITION_LIMITS_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
#: Maximal joint speeds of the LBR iiwa 14 R820, rad/s (specification "axis data").
ARM_VELOCITY_LIMITS_DEG = (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0)
#: Joint accelerations are not published by KUKA; this is a conservative choice, rad/s^2.
ARM_ACCELERATION_LIMIT = 2.0

# (axis, offset of this joint from the previous one along z at the zero pose, m).
_ARM_CHAIN = (
    ("0 0 1", 0.1575),
    ("0 1 0", 0.2025),
    ("0 0 1", 0.2045),
    ("0 -1 0", 0.2155),
    ("0 0 1", 0.1845),
    ("0 1 0", 0.2155),
    ("0 0 1", 0.0810),
)
_FLANGE_OFFSET = 0.045
# Capsule radius of link_0..link_7, m (hull radius of the iiwa 14 castings, rounded up).
_LINK_RADII = (0.11, 0.10, 0.09, 0.09, 0.08, 0.08, 0.07, 0.05)

#: Wheel speed limit, rad/s (1.5 m/s at r = 0.1 m).
WHEEL_VELOCITY_LIMIT = 15.0
#: Joints of the left and right driving wheel (fixed joints about +y: the wheels of
#: the planning model do not turn, see :mod:`hocil.drive`).
WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")
#: Limits used for the planar base in planning, m/s, rad/s, m/s^2, rad/s^2.
BASE_LINEAR_VELOCITY = 1.0
BASE_ANGULAR_VELOCITY = 1.0
BASE_LINEAR_ACCELERATION = 1.0
BASE_ANGULAR_ACCELERATION = 1.0


def _capsule_link(name: str, length: float, radius: float) -> str:
    """URDF link with a capsule from z=0 to z=length.

    urdfdom cannot parse ``<capsule>``, so the URDF carries a cylinder of the same
    radius and length, and :func:`capsule_links` tells the model loader to swap
    it for a coal capsule.
    """
    return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 {length / 2:.6f}"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 {length / 2:.6f}"/>
      <geometry><cylinder radius="{radius}" length="{length:.6f}"/></geometry></collision>
  </link>"""


def arm_urdf_fragment(parent: str, mount_xyz: str) -> str:
    """URDF links and joints of the LBR iiwa 14, mounted on ``parent`` at ``mount_xyz``."""
    parts = [
        _capsule_link("iiwa_link_0", _ARM_CHAIN[0][1], _LINK_RADII[0]),
        f"""
  <joint name="iiwa_mount" type="fixed">
    <parent link="{parent}"/><child link="iiwa_link_0"/><origin xyz="{mount_xyz}"/>
  </joint>""",
    ]
    prev = "iiwa_link_0"
    for i, (axis, offset) in enumerate(_ARM_CHAIN):
        link = f"iiwa_link_{i + 1}"
        nxt = _ARM_CHAIN[i + 1][1] if i + 1 < len(_ARM_CHAIN) else _FLANGE_OFFSET
        lim = math.radians(ARM_POSITION_LIMITS_DEG[i])
        vel = math.radians(ARM_VELOCITY_LIMITS_DEG[i])
        parts.append(_capsule_link(link, nxt, _LINK_RADII[i + 1]))
        parts.append(f"""
  <joint name="{ARM_JOINTS[i]}" type="revolute">
    <parent link="{prev}"/><child link="{link}"/>
    <origin xyz="0 0 {offset}"/><axis xyz="{axis}"/>
    <limit lower="{-lim:.9f}" upper="{lim:.9f}" velocity="{vel:.9f}" effort="300"/>
  </joint>""")
        prev = link
    parts.append(f"""
  <link name="iiwa_flange"/>
  <joint name="iiwa_flange_joint" type="fixed">
    <parent link="{prev}"/><child link="iiwa_flange"/><origin xyz="0 0 {_FLANGE_OFFSET}"/>
  </joint>""")
    return "".join(parts)


def capsule_links() -> dict[str, tuple[float, float]]:
    """(radius, length) of each arm link's capsule, m, keyed by link name."""
    lengths = [c[1] for c in _ARM_CHAIN[1:]] + [_FLANGE_OFFSET]
    # link_0, the base casting, stays a cylinder: a capsule's cap would reach A2.
    out: dict[str, tuple[float, float]] = {}
    for i, length in enumerate(lengths):
        out[f"iiwa_link_{i + 1}"] = (_LINK_RADII[i + 1], length)
    return out


def mobile_iiwa_urdf(params: BaseParameters = BASE_PARAMETERS) -> str:
    """Return the URDF of the mobile base with the iiwa 14, without the planar joints.

    The root link is ``base_link`` at P_M on the floor; :class:`RobotModel`
    adds the (x, y, yaw) joints of Eq. (2.80) in front of it.
    """
    r, b, d = params.wheel_radius, params.half_track, params.mount_offset
    lx, ly, lz = params.chassis_size
    chassis_z = params.chassis_bottom + lz / 2
    pedestal_h = params.mount_height - (params.chassis_bottom + lz)
    wheels = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        wheels.append(f"""
  <link name="wheel_{side}">
    <inertial><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin rpy="{math.pi / 2} 0 0"/>
      <geometry><cylinder radius="{r}" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_{side}_joint" type="fixed">
    <parent link="base_link"/><child link="wheel_{side}"/>
    <origin xyz="{-d} {sign * b} {r}"/><axis xyz="0 1 0"/>
  </joint>""")
    return f"""<?xml version="1.0"?>
<robot name="mobile_iiwa">
  <link name="base_link">
    <inertial><origin xyz="{-d} 0 {chassis_z}"/><mass value="60.0"/>
      <inertia ixx="3" ixy="0" ixz="0" iyy="4" iyz="0" izz="5"/></inertial>
    <collision name="chassis"><origin xyz="{-d} 0 {chassis_z}"/>
      <geometry><box size="{lx} {ly} {lz}"/></geometry></collision>
    <collision name="pedestal"><origin xyz="0 0 {params.chassis_bottom + lz + pedestal_h / 2}"/>
      <geometry><cylinder radius="0.13" length="{pedestal_h}"/></geometry></collision>
  </link>{"".join(wheels)}
{arm_urdf_fragment("base_link", f"0 0 {params.mount_height}")}
</robot>
"""


def nominal_configuration() -> np.ndarray:
    """Nominal arm pose (rad), used for the allowed-collision set and as an IK seed.

    A slightly bent elbow keeps the arm away from the A2/A4/A6 singularities.
    """
    return np.array([0.0, 0.4, 0.0, -1.2, 0.0, 0.8, 0.0])
