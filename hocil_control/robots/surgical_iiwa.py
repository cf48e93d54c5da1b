"""A KUKA LBR iiwa 14 on a fixed base carrying a straight surgical tool (thesis Sec. 2.2).

The thesis' RAMIS experiments (Sec. 2.2.4, Figs. 2.17-2.22) use a 7-DOF KUKA
arm holding a straight laparoscopic tool whose shaft must pass through the
incision, the remote centre of motion (RCM). This module builds that robot.

Arm
---
The arm is the LBR iiwa 14 R820 of :mod:`hocil.robots.mobile_iiwa`
(:func:`~hocil.robots.mobile_iiwa.arm_urdf_fragment`), whose link lengths,
joint ranges and speeds are the published ones (KUKA, *LBR iiwa 7 R800, LBR
iiwa 14 R820 Specification*, 2016, Sec. 4.2 and the "axis data"), mounted on
a fixed base at the world origin (z up). The thesis' experiments use an LWR4+,
whose kinematic structure (seven revolute axes, alternating z/y) is the same;
the iiwa 14 parameters are the ones the repository already cites.

Tool
----
A straight shaft of :attr:`ToolParameters.length` (0.30 m) and radius
:attr:`ToolParameters.radius` (5 mm, a standard 10 mm trocar instrument) is
rigidly attached to the flange along the flange's z axis. Two frames mark the
RCM constraint's link of Eq. (2.33):

* ``tool_base`` at the flange, the thesis' ``r_{m-1}`` ("joint m-1"): it lies
  on the axis of A7, which is collinear with the shaft, so any point of that
  axis gives the same line;
* ``tool_tip`` at the end of the shaft, the thesis' ``r_m``, the point the
  tracking task (T1) controls.

Scene
-----
A patient table (:data:`TABLE_BOX`) and the patient's abdomen
(:data:`PATIENT_BOX`) stand in front of the robot; the incision, the RCM
point :data:`RCM_POINT`, is at the centre of the abdomen's top face, 0.60 m
in front of the robot base and 0.30 m above it. The tool tip works inside the
insufflated abdomen, below the RCM. Collision geometry is primitive only:
capsules for the arm links, a cylinder for the shaft, boxes for the table and
the patient. The shaft is excluded from collision with the patient (it goes
through the incision by design) but not with the table.

Nominal pose
------------
:func:`nominal_configuration` holds the tool vertical through the RCM with
the tip :data:`NOMINAL_DEPTH` (0.08 m) below it, i.e. at
``RCM_POINT - (0, 0, 0.08)``; ``tool_base`` is then 0.22 m above the RCM.
It was found by a Gauss-Newton solve of "tip at that point, ``tool_base``
0.30 m above it" over A2, A4 and A6 (A1 = A3 = A5 = A7 = 0, the arm in the
x-z plane) from a bent-elbow seed and is stored to 17 digits (the RCM error
there is below 1e-12 m; ``tests/test_multitask_ramis.py`` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError
from hocil.robots import mobile_iiwa

#: Frame at the tool's base, on the shaft axis at the flange (``r_{m-1}`` of Eq. 2.33).
TOOL_BASE_FRAME = "tool_base"
#: Frame at the tool tip (``r_m`` of Eq. 2.33), the tracked end-effector point.
TOOL_TIP_FRAME = "tool_tip"
#: Joint names A1..A7.
ARM_JOINTS = mobile_iiwa.ARM_JOINTS

#: The incision (RCM point) in the world frame, m: centre of the abdomen's top face.
RCM_POINT = (0.60, 0.0, 0.30)
#: Depth of the tool tip below the RCM in the nominal pose, m.
NOMINAL_DEPTH = 0.08
#: Patient table: (centre xyz, size xyz), m. Top face at z = 0.10 m.
TABLE_BOX = ((0.80, 0.0, 0.05), (0.70, 0.60, 0.10))
#: Patient's abdomen lying on the table: (centre xyz, size xyz), m. Top face at
#: z = 0.30 m (the RCM's height), so the tip works in a 0.20 m deep cavity.
PATIENT_BOX = ((0.70, 0.0, 0.20), (0.40, 0.40, 0.20))


@dataclass(frozen=True)
class ToolParameters:
    """The straight surgical tool, m.

    Attributes
    ----------
    length : float
        Shaft length from ``tool_base`` (flange) to ``tool_tip``.
    radius : float
        Shaft radius (collision cylinder).
    """

    length: float = 0.30
    radius: float = 0.005

    def __post_init__(self) -> None:
        for name in ("length", "radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise RobotModelError(f"ToolParameters.{name} must be positive, got {value}")
        if self.radius >= self.length:
            raise RobotModelError(
                f"ToolParameters.radius ({self.radius}) must be smaller than length ({self.length})"
            )


TOOL = ToolParameters()


def surgical_iiwa_urdf(tool: ToolParameters = TOOL) -> str:
    """URDF of the fixed-base iiwa 14 with the straight tool on its flange.

    The root link ``base_link`` is the world origin (the robot base on the
    floor, z up); the arm's ``iiwa_link_0`` sits on it.
    """
    length, radius = tool.length, tool.radius
    return f"""<?xml version="1.0"?>
<robot name="surgical_iiwa">
  <link name="base_link"/>
{mobile_iiwa.arm_urdf_fragment("base_link", "0 0 0")}
  <link name="{TOOL_BASE_FRAME}">
    <inertial><origin xyz="0 0 {length / 2:.6f}"/><mass value="0.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0001"/></inertial>
    <collision name="tool_shaft"><origin xyz="0 0 {length / 2:.6f}"/>
      <geometry><cylinder radius="{radius}" length="{length:.6f}"/></geometry></collision>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="iiwa_flange"/><child link="{TOOL_BASE_FRAME}"/><origin xyz="0 0 0"/>
  </joint>
  <link name="{TOOL_TIP_FRAME}"/>
  <joint name="tool_tip_joint" type="fixed">
    <parent link="{TOOL_BASE_FRAME}"/><child link="{TOOL_TIP_FRAME}"/>
    <origin xyz="0 0 {length:.9f}"/>
  </joint>
</robot>
"""


def nominal_configuration() -> np.ndarray:
    """Nominal pose (rad): the tool vertical through :data:`RCM_POINT`, tip 0.08 m below it.

    Only valid for the default :data:`TOOL` (0.30 m shaft).
    """
    return np.array(
        [
            0.0,
            0.5177506744536277,
            0.0,
            -1.2517316603286095,
            0.0,
            1.372110318807556,
            0.0,
        ]
    )


def position_limits() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint position limits (rad), shape (7,) each (iiwa 14 "axis data")."""
    upper = np.radians(np.array(mobile_iiwa.ARM_POSITION_LIMITS_DEG))
    return -upper, upper


def velocity_limits() -> np.ndarray:
    """Maximal joint speeds (rad/s), shape (7,) (iiwa 14 "axis data")."""
    return np.radians(np.array(mobile_iiwa.ARM_VELOCITY_LIMITS_DEG))


class SurgicalIiwa:
    """Kinematic and collision model of the surgical arm and its scene.

    Parameters
    ----------
    tool : ToolParameters
        The shaft.
    rcm_point : array_like, shape (3,)
        The incision, m (the scene's boxes do not move with it).

    Attributes
    ----------
    model : pinocchio.Model
        7-DOF kinematic model (nq = nv = 7).
    collision_model : pinocchio.GeometryModel
        Robot geometry (capsules for the links, a cylinder for the shaft) plus
        the ``table`` and ``patient`` boxes; its collision pairs are robot
        versus scene only (the shaft is not paired with the patient).
    joint_names : tuple of str
        ``iiwa_joint_1`` .. ``iiwa_joint_7``.
    lower, upper, velocity : ndarray, shape (7,)
        Position (rad) and velocity (rad/s) limits.
    rcm_point : ndarray, shape (3,)
        The RCM point, m.
    """

    def __init__(
        self, tool: ToolParameters = TOOL, rcm_point: np.ndarray | tuple[float, ...] = RCM_POINT
    ) -> None:
        import coal

        self.tool = tool
        self.rcm_point = np.asarray(rcm_point, dtype=float).reshape(3)
        self.urdf_xml = surgical_iiwa_urdf(tool)
        try:
            self.model = pin.buildModelFromXML(self.urdf_xml)
            self.collision_model = pin.buildGeomFromUrdfString(
                self.model, self.urdf_xml, pin.GeometryType.COLLISION
            )
        except (RuntimeError, ValueError) as exc:  # pragma: no cover - fixed URDF
            raise RobotModelError(f"Pinocchio could not load the surgical iiwa: {exc}") from exc
        capsules = mobile_iiwa.capsule_links()
        robot_geoms = []
        for index, geom in enumerate(self.collision_model.geometryObjects):
            link = str(self.model.frames[geom.parentFrame].name)
            if link in capsules:
                radius, length = capsules[link]
                geom.geometry = coal.Capsule(radius, length)
            robot_geoms.append((index, link))
        scene: dict[str, int] = {}
        for name, (centre, size) in (("table", TABLE_BOX), ("patient", PATIENT_BOX)):
            obj = pin.GeometryObject(
                name, 0, 0, pin.SE3(np.eye(3), np.array(centre)), coal.Box(*size)
            )
            scene[name] = self.collision_model.addGeometryObject(obj)
        for index, link in robot_geoms:
            for name, scene_index in scene.items():
                if name == "patient" and link == TOOL_BASE_FRAME:
                    continue
                self.collision_model.addCollisionPair(pin.CollisionPair(index, scene_index))
        self.data = self.model.createData()
        self.collision_data = pin.GeometryData(self.collision_model)
        self.joint_names = tuple(str(n) for n in self.model.names[1:])
        self.lower, self.upper = position_limits()
        self.velocity = velocity_limits()
        self.tool_base_id = self.model.getFrameId(TOOL_BASE_FRAME)
        self.tool_tip_id = self.model.getFrameId(TOOL_TIP_FRAME)

    @property
    def n(self) -> int:
        """Number of joints (7)."""
        return int(self.model.nq)

    def tool_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions of ``tool_base`` and ``tool_tip`` (m), shape (3,) each."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return (
            self.data.oMf[self.tool_base_id].translation.copy(),
            self.data.oMf[self.tool_tip_id].translation.copy(),
        )

    def scene_collisions(self, q: np.ndarray) -> list[str]:
        """Names ``"<robot geometry>-<table|patient>"`` of the pairs in contact at ``q``."""
        pin.computeCollisions(
            self.model,
            self.data,
            self.collision_model,
            self.collision_data,
            np.asarray(q, dtype=float),
            False,
        )
        names = []
        geoms = self.collision_model.geometryObjects
        for k, pair in enumerate(self.collision_model.collisionPairs):
            if self.collision_data.collisionResults[k].isCollision():
                names.append(f"{geoms[pair.first].name}-{geoms[pair.second].name}")
        return names

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True if every joint of ``q`` is inside its position limits (with ``tol``, rad)."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))
