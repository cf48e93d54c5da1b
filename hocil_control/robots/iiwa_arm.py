"""A fixed-base KUKA LBR iiwa 14 with link inertias, for dynamics (Pinocchio and MuJoCo).

Thesis Sec. 3.2.3 (Fig. 3.14, the 7-DOF KUKA of the fuzzy sliding-mode
controller) and Sec. 2.2 (the same arm carrying a straight surgical tool).

Kinematics
----------
The links, joints, axes, offsets and limits are those of
:func:`hocil.robots.mobile_iiwa.arm_urdf_fragment` (cited there: KUKA's
*LBR iiwa 14 R820 Specification*), mounted on a root link ``iiwa_base`` at
``mount_xyz``. Every link frame has the orientation of the base at the zero
pose (arm straight up); axes A1/A3/A5/A7 are +z, A2/A6 +y, A4 -y.

Inertial parameters
-------------------
:data:`IIWA14_INERTIALS` are the masses, centres of mass and inertia
tensors of the open ``iiwa_stack`` model (IFL-CAMP, ``iiwa_description/
urdf/iiwa14.xacro``; 17.5 kg moving, 22.5 kg with the base casting, where
KUKA states about 30 kg for the robot). They are CAD-level estimates, not an
identification (Stürz et al., 2017, "Parameter identification of the KUKA
LBR iiwa robot including constraints on physical feasibility", IFAC-
PapersOnLine 50(1), identify the real values; they differ by up to tens of
percent, which is the kind of model error the thesis' controller has to
absorb). ``iiwa_stack`` expresses them in its DH-like link frames, which are
rotated with respect to ours; at the zero pose both frames of link i share
the origin, and ``R_i`` (the iiwa_stack frame in ours) is a signed
permutation, so the values below are ``R_i c_i`` and ``R_i I_i R_i^T``
(centre of mass in m, inertia about the centre of mass in kg m^2, in our
link frame). The axis directions of the two models agree, so joint angles
mean the same thing.

Torque limits :data:`IIWA14_TORQUE_LIMITS` are the specification's maximal
torques of the iiwa 14 R820 (320, 320, 176, 176, 110, 40, 40 N m).

Tool and payload
----------------
``tool_length`` (m) adds a straight tool along the flange's z axis (a rod of
``tool_mass`` kg and radius ``tool_radius``, with a collision cylinder); the
tool-centre point ``iiwa_tcp`` sits at its tip (at the flange when the
length is 0). ``payload_mass`` adds a point-like mass (a solid sphere of
``payload_radius``) at ``payload_offset`` in the flange frame: used to make a
plant differ from a controller's nominal model. Pinocchio merges both into
the inertia of joint A7.

MuJoCo
------
:func:`iiwa_arm_mjcf` writes the MJCF from the Pinocchio model of the same
:class:`IiwaArmSpec` with the project's one MJCF generator
(:mod:`hocil_control.mjcf`), so ``mj_fullM``/``qfrc_bias`` equal Pinocchio's
``crba``/``nonLinearEffects`` (``tests/test_sliding_mode.py`` checks it).
The collision capsules of :func:`hocil.robots.mobile_iiwa.capsule_links`
(and the tool cylinder) collide with the obstacles only, never with each
other or the floor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError
from hocil.robots import mobile_iiwa
from hocil.world import Obstacle
from hocil_control.mjcf import MjcfModel, MjcfOptions, MjcfRobot, OpenFloor, build_mjcf_model

__all__ = [
    "IIWA14_INERTIALS",
    "IIWA14_TORQUE_LIMITS",
    "TCP_FRAME",
    "IiwaArm",
    "IiwaArmSpec",
    "LinkInertial",
    "build_iiwa_arm",
    "iiwa_arm_mjcf",
    "iiwa_arm_urdf",
]

#: Name of the tool-centre-point frame.
TCP_FRAME = "iiwa_tcp"
#: Maximal joint torques of the LBR iiwa 14 R820, N m (KUKA specification).
IIWA14_TORQUE_LIMITS = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)


@dataclass(frozen=True)
class LinkInertial:
    """Inertial parameters of one link, in its link frame.

    Attributes
    ----------
    mass : float
        kg.
    com : tuple of 3 float
        Centre of mass, m.
    inertia : tuple of 6 float
        ``(ixx, iyy, izz, ixy, ixz, iyz)`` about the centre of mass, kg m^2.
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]


# iiwa_stack iiwa14.xacro values (mass, origin xyz, diagonal inertia), rotated into our
# link frames by the signed permutations R_i of the module docstring:
# R_2 = [[-1,0,0],[0,0,1],[0,1,0]], R_4 = [[1,0,0],[0,0,-1],[0,1,0]],
# R_5 = diag(-1,-1,1), R_6 = [[-1,0,0],[0,0,1],[0,1,0]], R_1 = R_3 = R_7 = I.
#: Link inertias of link_0..link_7 (link_0 is the fixed base casting).
IIWA14_INERTIALS: tuple[LinkInertial, ...] = (
    LinkInertial(5.0, (-0.1, 0.0, 0.07), (0.05, 0.06, 0.03, 0.0, 0.0, 0.0)),
    LinkInertial(4.0, (0.0, -0.03, 0.12), (0.1, 0.09, 0.02, 0.0, 0.0, 0.0)),
    LinkInertial(4.0, (-0.0003, 0.042, 0.059), (0.05, 0.044, 0.018, 0.0, 0.0, 0.0)),
    LinkInertial(3.0, (0.0, 0.03, 0.13), (0.08, 0.075, 0.01, 0.0, 0.0, 0.0)),
    LinkInertial(2.7, (0.0, -0.034, 0.067), (0.03, 0.029, 0.01, 0.0, 0.0, 0.0)),
    LinkInertial(1.7, (-0.0001, -0.021, 0.076), (0.02, 0.018, 0.005, 0.0, 0.0, 0.0)),
    LinkInertial(1.8, (0.0, 0.0004, 0.0006), (0.005, 0.0047, 0.0036, 0.0, 0.0, 0.0)),
    LinkInertial(0.3, (0.0, 0.0, 0.02), (0.001, 0.001, 0.001, 0.0, 0.0, 0.0)),
)


def _positive_or_zero(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise RobotModelError(f"IiwaArmSpec.{name} must be finite and >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class IiwaArmSpec:
    """What to build: mount, tool, payload and drive parameters.

    Attributes
    ----------
    mount_xyz : tuple of 3 float
        Position of the arm's base flange in the world, m.
    tool_length : float
        Length of a straight tool on the flange, m (0: no tool; the TCP is
        the flange).
    tool_mass : float
        Mass of the tool, kg (a thin rod; 0 allowed).
    tool_radius : float
        Radius of the tool's collision cylinder, m.
    payload_mass : float
        Extra mass on the flange, kg (0: none).
    payload_offset : tuple of 3 float
        Payload centre in the flange frame, m.
    payload_radius : float
        Radius of the solid sphere the payload is modelled as, m.
    armature : float
        Reflected rotor inertia added to every joint, kg m^2 (Pinocchio's
        ``model.armature`` and MuJoCo's ``armature``).
    joint_damping : float
        Viscous joint damping, N m s/rad (MuJoCo ``damping``; stored in
        ``model.damping`` for reference, Pinocchio's dynamics do not use
        it). The default 0.5 is the ``joint_damping`` of iiwa_stack.
    """

    mount_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool_length: float = 0.0
    tool_mass: float = 0.0
    tool_radius: float = 0.01
    payload_mass: float = 0.0
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.05)
    payload_radius: float = 0.04
    armature: float = 0.0
    joint_damping: float = 0.5

    def __post_init__(self) -> None:
        for name in ("tool_length", "tool_mass", "payload_mass", "armature", "joint_damping"):
            _positive_or_zero(getattr(self, name), name)
        for name in ("tool_radius", "payload_radius"):
            if not _positive_or_zero(getattr(self, name), name) > 0:
                raise RobotModelError(f"IiwaArmSpec.{name} must be positive, got 0")
        for name in ("mount_xyz", "payload_offset"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise RobotModelError(
                    f"IiwaArmSpec.{name} must be 3 finite numbers, got {getattr(self, name)!r}"
                )


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(repr(float(v) + 0.0) for v in np.asarray(values, dtype=float).ravel())


def _inertial_element(inertial: LinkInertial) -> ET.Element:
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz=_fmt(inertial.com))
    ET.SubElement(el, "mass", value=repr(float(inertial.mass)))
    ixx, iyy, izz, ixy, ixz, iyz = (repr(float(v)) for v in inertial.inertia)
    ET.SubElement(el, "inertia", ixx=ixx, iyy=iyy, izz=izz, ixy=ixy, ixz=ixz, iyz=iyz)
    return el


def iiwa_arm_urdf(spec: IiwaArmSpec | None = None) -> str:
    """URDF of the fixed-base LBR iiwa 14 with the inertias of :data:`IIWA14_INERTIALS`.

    The kinematics come from :func:`~hocil.robots.mobile_iiwa.arm_urdf_fragment`;
    its placeholder inertias are replaced, and the tool, payload and the
    ``iiwa_tcp`` frame are added as fixed links.

    Parameters
    ----------
    spec : IiwaArmSpec, optional
        Mount, tool and payload (default: bare arm at the origin).

    Returns
    -------
    str
        The URDF document (root link ``iiwa_base``).
    """
    spec = spec or IiwaArmSpec()
    fragment = mobile_iiwa.arm_urdf_fragment("iiwa_base", _fmt(spec.mount_xyz))
    root = ET.fromstring(f'<robot name="iiwa14_arm"><link name="iiwa_base"/>{fragment}</robot>')
    for link in root.findall("link"):
        name = str(link.get("name"))
        if not name.startswith("iiwa_link_"):
            continue
        old = link.find("inertial")
        if old is not None:
            link.remove(old)
        link.insert(0, _inertial_element(IIWA14_INERTIALS[int(name.rsplit("_", 1)[1])]))
    L = spec.tool_length
    if L > 0.0:
        tool = ET.SubElement(root, "link", name="iiwa_tool")
        # A thin rod about its centre: I_xx = I_yy = m L^2 / 12 (+ the radius term).
        m, r = spec.tool_mass, spec.tool_radius
        ixx = m * (3.0 * r * r + L * L) / 12.0
        if m > 0.0:
            tool.append(
                _inertial_element(
                    LinkInertial(m, (0.0, 0.0, L / 2.0), (ixx, ixx, 0.5 * m * r * r, 0.0, 0.0, 0.0))
                )
            )
        col = ET.SubElement(tool, "collision", name="iiwa_tool_collision")
        ET.SubElement(col, "origin", xyz=_fmt([0.0, 0.0, L / 2.0]))
        geo = ET.SubElement(col, "geometry")
        ET.SubElement(geo, "cylinder", radius=repr(float(r)), length=repr(float(L)))
        _fixed_joint(root, "iiwa_tool_joint", "iiwa_flange", "iiwa_tool", (0.0, 0.0, 0.0))
    if spec.payload_mass > 0.0:
        m, r = spec.payload_mass, spec.payload_radius
        i_sphere = 0.4 * m * r * r
        payload = ET.SubElement(root, "link", name="iiwa_payload")
        payload.append(
            _inertial_element(LinkInertial(m, (0.0, 0.0, 0.0), (i_sphere,) * 3 + (0.0,) * 3))
        )
        _fixed_joint(root, "iiwa_payload_joint", "iiwa_flange", "iiwa_payload", spec.payload_offset)
    ET.SubElement(root, "link", name=TCP_FRAME)
    _fixed_joint(root, "iiwa_tcp_joint", "iiwa_flange", TCP_FRAME, (0.0, 0.0, L))
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _fixed_joint(
    root: ET.Element, name: str, parent: str, child: str, xyz: Sequence[float]
) -> None:
    j = ET.SubElement(root, "joint", name=name, type="fixed")
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=_fmt(xyz))


@dataclass
class IiwaArm:
    """The Pinocchio model of a fixed-base iiwa 14 and what the controllers need of it.

    Attributes
    ----------
    spec : IiwaArmSpec
        What it was built from.
    urdf : str
        Its URDF.
    model : pinocchio.Model
        Dynamic model, nq = nv = 7, with ``armature`` and ``damping`` set
        from the spec and ``effortLimit`` = :data:`IIWA14_TORQUE_LIMITS`.
    collision_model : pinocchio.GeometryModel
        Capsules for the links (cylinders in the URDF, swapped as in
        :class:`hocil.robot.RobotModel`), a cylinder for the tool.
    tcp_frame_id : int
        Frame id of ``iiwa_tcp``.
    joint_names : tuple of str
        ``iiwa_joint_1`` .. ``iiwa_joint_7``.
    torque_limits : ndarray, shape (7,)
        N m.
    """

    spec: IiwaArmSpec
    urdf: str
    model: pin.Model
    collision_model: pin.GeometryModel
    tcp_frame_id: int
    joint_names: tuple[str, ...] = field(default=mobile_iiwa.ARM_JOINTS)
    torque_limits: np.ndarray = field(default_factory=lambda: np.array(IIWA14_TORQUE_LIMITS))

    def tcp_position(self, q: np.ndarray) -> np.ndarray:
        """TCP position, m, shape (3,), at joint angles ``q`` (rad, shape (7,))."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return np.array(data.oMf[self.tcp_frame_id].translation)


def build_iiwa_arm(spec: IiwaArmSpec | None = None) -> IiwaArm:
    """Build the Pinocchio model (and collision capsules) of a fixed-base iiwa 14.

    Parameters
    ----------
    spec : IiwaArmSpec, optional
        Mount, tool, payload, armature and damping.

    Returns
    -------
    IiwaArm
    """
    import coal

    spec = spec or IiwaArmSpec()
    urdf = iiwa_arm_urdf(spec)
    model = pin.buildModelFromXML(urdf)
    geom = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION)
    capsules = mobile_iiwa.capsule_links()
    for g in geom.geometryObjects:
        link = str(model.frames[g.parentFrame].name)
        if link in capsules:
            radius, length = capsules[link]
            g.geometry = coal.Capsule(radius, length)
    if model.nq != 7 or tuple(model.names[1:]) != mobile_iiwa.ARM_JOINTS:
        raise RobotModelError(f"internal error: unexpected joints {tuple(model.names[1:])}")
    model.armature[:] = spec.armature
    model.damping[:] = spec.joint_damping
    model.effortLimit[:] = np.array(IIWA14_TORQUE_LIMITS)
    return IiwaArm(
        spec=spec,
        urdf=urdf,
        model=model,
        collision_model=geom,
        tcp_frame_id=model.getFrameId(TCP_FRAME),
    )


# ------------------------------------------------------------------- MuJoCo
def iiwa_arm_mjcf(
    arm: IiwaArm,
    *,
    timestep: float = 1e-3,
    obstacles: Sequence[Obstacle] = (),
    initial_q: np.ndarray | None = None,
) -> MjcfModel:
    """MJCF of a torque-controlled fixed-base iiwa 14, from its Pinocchio model.

    Written by the project's one generator (:func:`hocil_control.mjcf.build_mjcf_model`
    with :meth:`~hocil_control.mjcf.MjcfOptions.torque_arm`): one body per
    joint at ``model.jointPlacements`` with the merged inertia, hinge joints
    with the position limits, ``model.armature`` and the spec's viscous
    damping, ``<motor>`` actuators limited to the torque limits, gravity on,
    so that ``mj_fullM``/``qfrc_bias`` equal Pinocchio's
    ``crba``/``nonLinearEffects``. The arm's capsules touch the obstacles
    only, never each other or the (visual) floor.

    Parameters
    ----------
    arm : IiwaArm
        The arm (the plant: its payload and tool are included).
    timestep : float
        Simulation step, s (> 0). The integrator is ``implicitfast``, which
        integrates the joint damping implicitly.
    obstacles : sequence of Obstacle
        Static obstacles that collide with the arm geoms.
    initial_q : ndarray, shape (7,), optional
        Joint angles of the ``initial`` keyframe, rad (default 0).

    Returns
    -------
    MjcfModel
        ``ee_site`` is :data:`TCP_FRAME`, ``ee_body`` the link carrying it.

    Raises
    ------
    MjcfConversionError
        On a non-positive timestep, a bad obstacle or a duplicate name.
    """
    q0 = np.zeros(arm.model.nq) if initial_q is None else np.asarray(initial_q, dtype=float)
    robot = MjcfRobot.arm(arm.model, arm.tcp_frame_id, arm.collision_model)
    scene = OpenFloor("iiwa14_arm", tuple(obstacles))
    return build_mjcf_model(scene, robot, q0, timestep, MjcfOptions.torque_arm())
