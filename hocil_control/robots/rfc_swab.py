"""The 9-DOF rigid-flexible coupling (RFC) OP-swab sampling robot (thesis Sec. 2.1.2, Fig. 2.6).

A UR5 arm carries a self-developed 3-DOF manipulator: a linear stage
(prismatic joint), a servo (revolute joint) and the micro-pneumatic actuator
(MPA) holding the swab. The configuration is::

    q = (q_1..q_6, s, alpha, P)

the six UR5 joints (rad), the stage travel ``s`` (m), the servo angle
``alpha`` (rad) and the MPA pressure ``P`` (kPa). The MPA bends by
pressure, which is not a rigid joint, so the Pinocchio model built here has
the first eight coordinates only; its tip follows from
:mod:`hocil_control.multitask.mpa` and is composed with this model in
:mod:`hocil_control.multitask.op_swab`.

Arm
---
The UR5 is the ``ur5_joint_limited_robot.urdf`` of example-robot-data
(``ur_description``; the Universal Robots kinematics with joint ranges of
±pi and speeds of 3.15/3.2 rad/s). Its mesh geometry is replaced by
primitive capsules around each link (radii from the UR5's published link
diameters, rounded up).

Tool (our dimensions: the thesis gives none)
--------------------------------------------
All parts lie on one axis, the *tool axis*, which is the UR5 ``ee_link``'s
``x`` axis (the flange normal). The frame ``swab_mount`` sits on the flange
with ``z`` along the tool axis.

======================  ==================================================
``swab_mount``          adapter and stage rail housing, from the flange to
                        ``mount_length + stage_stroke`` = 0.11 m along the
                        axis (a 40 x 40 mm box)
``swab_stage_joint``    prismatic along the tool axis, stroke [0, 80] mm,
                        0.1 m/s (a miniature linear motor stage);
                        at ``s = 0`` the carriage is ``mount_length`` =
                        30 mm from the flange
``swab_servo_joint``    revolute about the tool axis, ±150 deg, 3 rad/s
                        (a hobby-class servo: about 60 deg per 0.2 s under
                        load); it turns the MPA's bending plane, so the
                        one-sided MPA can bend towards either tonsil. The
                        servo body is ``servo_offset`` = 45 mm long
``swab_rod``            link L_{n-1} of Eq. (2.16): a rigid rod of
                        ``rod_length`` = 150 mm and 8 mm diameter from the
                        servo output (frame ``swab_servo``, the point
                        ``l_{n-2}``) to the MPA base (frame ``mpa_base``,
                        the point ``l_{n-1}``). The OCC constraint keeps
                        this rod's line through the mouth
``mpa``                 link L_n: 80 mm long, 7.5 mm diameter (Sec. 2.1.1);
                        its collision capsule is its straight rest shape
======================  ==================================================

``mpa_base`` has ``z`` along the tool axis and ``x`` pointing to the side the
MPA bends to, the frame of :class:`hocil_control.multitask.mpa.MPATip`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError

#: The UR5 URDF inside example-robot-data's ``robots`` folder.
UR5_URDF = Path("ur_description") / "urdf" / "ur5_joint_limited_robot.urdf"
#: Joint names of the UR5, in order.
UR5_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: The two rigid joints of the self-developed manipulator.
TOOL_JOINTS = ("swab_stage_joint", "swab_servo_joint")
#: Name of the MPA's pressure coordinate (not a Pinocchio joint).
PRESSURE_JOINT = "mpa_pressure"
#: All nine coordinates of the RFC robot, Fig. 2.6.
JOINT_NAMES = (*UR5_JOINTS, *TOOL_JOINTS, PRESSURE_JOINT)
#: Frame at the start of link L_{n-1} (``l_{n-2}``, the servo output).
ROD_START_FRAME = "swab_servo"
#: Frame at the end of link L_{n-1} (``l_{n-1}``, the MPA base).
MPA_BASE_FRAME = "mpa_base"

# (link, radius, segment start, segment end) of the UR5's capsules, in the link
# frames of the URDF, m. The segments follow the link axes between joint axes.
_UR5_CAPSULES = (
    ("base_link", 0.075, (0.0, 0.0, 0.0), (0.0, 0.0, 0.06)),
    ("shoulder_link", 0.06, (0.0, 0.0, -0.05), (0.0, 0.0, 0.05)),
    ("shoulder_link", 0.06, (0.0, 0.0, 0.0), (0.0, 0.11, 0.0)),
    ("upper_arm_link", 0.055, (0.0, 0.0, 0.0), (0.0, 0.0, 0.425)),
    ("forearm_link", 0.045, (0.0, 0.0, 0.0), (0.0, 0.0, 0.392)),
    ("wrist_1_link", 0.04, (0.0, 0.0, 0.0), (0.0, 0.09, 0.0)),
    ("wrist_2_link", 0.04, (0.0, 0.0, 0.0), (0.0, 0.0, 0.09)),
    ("wrist_3_link", 0.04, (0.0, 0.0, 0.0), (0.0, 0.07, 0.0)),
)


#: Seed configuration (rad; stage 40 mm, servo 0): shoulder pan 0, upper arm
#: raised, elbow bent, ``q_2 + q_3 + q_4 = -pi`` so that the tool axis is
#: horizontal along world +x, every joint at least 0.6 rad from its limits.
#: The MPA base is then at (0.534, 0.109, 0.807) m and bends towards -z.
NOMINAL_CONFIGURATION = np.array([0.0, -1.9, 1.3, -math.pi + 0.6, -math.pi / 2, 0.0, 0.04, 0.0])


@dataclass(frozen=True)
class RfcSwabParameters:
    """Dimensions and limits of the self-developed 3-DOF part, SI units (m, rad, s).

    The thesis gives none of these; the values are ours (module docstring).

    Attributes
    ----------
    mount_length : float
        Flange to the carriage at ``s = 0``, along the tool axis.
    stage_stroke : float
        Stage travel: ``s`` in ``[0, stage_stroke]``.
    stage_velocity : float
        Stage speed limit, m/s.
    servo_offset : float
        Carriage to the servo output (start of the rod).
    servo_range : float
        Servo angle limit: ``alpha`` in ``[-servo_range, servo_range]``, rad.
    servo_velocity : float
        Servo speed limit, rad/s.
    rod_length : float
        Length ``L`` of link L_{n-1}, servo output to MPA base.
    rod_radius : float
        Rod radius (collision capsule).
    mpa_length : float
        MPA length ``l_f`` (its rest-shape collision capsule).
    mpa_radius : float
        MPA radius (7.5 mm diameter).
    """

    mount_length: float = 0.030
    stage_stroke: float = 0.080
    stage_velocity: float = 0.10
    servo_offset: float = 0.045
    servo_range: float = math.radians(150.0)
    servo_velocity: float = 3.0
    rod_length: float = 0.150
    rod_radius: float = 0.004
    mpa_length: float = 0.080
    mpa_radius: float = 0.00375

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise RobotModelError(
                    f"RfcSwabParameters.{name} must be a finite positive number, got {value!r}"
                )


@dataclass
class RfcSwabRobot:
    """Pinocchio model of the rigid part (UR5, stage, servo) of the RFC robot.

    Attributes
    ----------
    model : pinocchio.Model
        Kinematic model with the eight rigid coordinates ``(q_1..q_6, s, alpha)``.
    collision_model : pinocchio.GeometryModel
        Primitive collision geometry (capsules and boxes), with the
        self-collision pairs that are not allowed (``allowed_pairs``) active.
    params : RfcSwabParameters
        The tool's dimensions.
    lower, upper, velocity : ndarray, shape (8,)
        Position limits (rad, m) and speed limits (rad/s, m/s) of the rigid
        coordinates.
    joint_names : tuple of str
        The eight rigid joints, in model order.
    allowed_pairs : set of tuple of str
        Geometry pairs excluded from self-collision checking (adjacent bodies,
        the UR5 SRDF's pairs, and pairs touching at ``nominal``).
    nominal : ndarray, shape (8,)
        A configuration with the tool axis horizontal along world ``+x``,
        away from singularities, used as the seed of the scenario's IK.
    """

    model: pin.Model
    collision_model: pin.GeometryModel
    params: RfcSwabParameters
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    joint_names: tuple[str, ...]
    allowed_pairs: set[tuple[str, str]] = field(default_factory=set)
    nominal: np.ndarray = field(default_factory=lambda: NOMINAL_CONFIGURATION.copy())

    def self_collisions(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Colliding geometry pairs at the rigid configuration ``q`` (shape (8,))."""
        data = self.model.createData()
        gdata = pin.GeometryData(self.collision_model)
        pin.computeCollisions(
            self.model, data, self.collision_model, gdata, np.asarray(q, float), False
        )
        hits = []
        for k, pair in enumerate(self.collision_model.collisionPairs):
            if gdata.collisionResults[k].isCollision():
                a = self.collision_model.geometryObjects[pair.first].name
                b = self.collision_model.geometryObjects[pair.second].name
                hits.append((a, b))
        return hits


def ur5_urdf_path() -> Path:
    """Path of the UR5 URDF in example-robot-data.

    Raises
    ------
    RobotModelError
        If example-robot-data is not installed.
    """
    from hocil.robot import example_robot_data_dir

    root = example_robot_data_dir()
    if root is None or not (root / UR5_URDF).is_file():
        raise RobotModelError(
            "the RFC swab robot needs the UR5 of example-robot-data "
            f"({UR5_URDF}); install it with `pip install example-robot-data`"
        )
    return root / UR5_URDF


def rfc_swab_urdf(params: RfcSwabParameters | None = None) -> str:
    """URDF of the UR5 plus stage, servo, rod and MPA frames (no geometry).

    The UR5's meshes, Gazebo and transmission tags are dropped; collision
    geometry is added by :func:`build_rfc_swab` as primitives.
    """
    p = params or RfcSwabParameters()
    root = ET.fromstring(ur5_urdf_path().read_text())
    for tag in ("gazebo", "transmission"):
        for element in root.findall(tag):
            root.remove(element)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    tool = f"""<robot>
  <link name="swab_mount"/>
  <joint name="swab_mount_joint" type="fixed">
    <parent link="ee_link"/><child link="swab_mount"/>
    <origin rpy="0 {math.pi / 2:.12f} 0" xyz="0 0 0"/>
  </joint>
  <link name="swab_stage">
    <inertial><mass value="0.2"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="swab_stage_joint" type="prismatic">
    <parent link="swab_mount"/><child link="swab_stage"/>
    <origin xyz="0 0 {p.mount_length}"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{p.stage_stroke}" velocity="{p.stage_velocity}" effort="20"/>
  </joint>
  <link name="swab_servo">
    <inertial><mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="swab_servo_joint" type="revolute">
    <parent link="swab_stage"/><child link="swab_servo"/>
    <origin xyz="0 0 {p.servo_offset}"/><axis xyz="0 0 1"/>
    <limit lower="{-p.servo_range:.12f}" upper="{p.servo_range:.12f}"
           velocity="{p.servo_velocity}" effort="2"/>
  </joint>
  <link name="mpa_base"/>
  <joint name="mpa_base_joint" type="fixed">
    <parent link="swab_servo"/><child link="mpa_base"/>
    <origin xyz="0 0 {p.rod_length}"/>
  </joint>
</robot>"""
    for element in ET.fromstring(tool):
        root.append(element)
    root.set("name", "rfc_swab")
    return ET.tostring(root, encoding="unicode")


def _segment_placement(a: np.ndarray, b: np.ndarray) -> tuple[pin.SE3, float]:
    """Placement of a z-aligned, origin-centred shape spanning ``a``–``b``, and its length."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    return pin.SE3(rotation, 0.5 * (a + b)), length


def _add(
    geom: pin.GeometryModel, model: pin.Model, name: str, frame: str, shape, placement: pin.SE3
) -> None:
    fid = model.getFrameId(frame)
    f = model.frames[fid]
    geom.addGeometryObject(
        pin.GeometryObject(name, f.parentJoint, fid, f.placement * placement, shape)
    )


def _collision_model(model: pin.Model, p: RfcSwabParameters) -> pin.GeometryModel:
    import coal

    geom = pin.GeometryModel()
    for k, (link, radius, a, b) in enumerate(_UR5_CAPSULES):
        placement, length = _segment_placement(np.array(a), np.array(b))
        _add(geom, model, f"{link}_{k}", link, coal.Capsule(radius, length), placement)
    housing = p.mount_length + p.stage_stroke
    # The rail housing sits beside the tool axis so the carriage can pass the flange.
    _add(
        geom,
        model,
        "swab_rail",
        "swab_mount",
        coal.Box(0.03, 0.04, housing),
        pin.SE3(np.eye(3), np.array([-0.035, 0.0, 0.5 * housing])),
    )
    _add(
        geom,
        model,
        "swab_carriage",
        "swab_stage",
        coal.Box(0.04, 0.04, p.servo_offset),
        pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * p.servo_offset])),
    )
    _add(
        geom,
        model,
        "swab_rod",
        "swab_servo",
        coal.Capsule(p.rod_radius, p.rod_length),
        pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * p.rod_length])),
    )
    _add(
        geom,
        model,
        "mpa",
        "mpa_base",
        coal.Capsule(p.mpa_radius, p.mpa_length),
        pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * p.mpa_length])),
    )
    return geom


def _ur5_srdf_pairs() -> set[tuple[str, str]]:
    srdf = ur5_urdf_path().parents[1] / "srdf" / "ur5.srdf"
    if not srdf.is_file():
        return set()
    root = ET.parse(srdf).getroot()
    pairs: set[tuple[str, str]] = set()
    for element in root.findall("disable_collisions"):
        a, b = element.get("link1", ""), element.get("link2", "")
        pairs.add((a, b) if a <= b else (b, a))
    return pairs


def _activate_pairs(
    model: pin.Model, geom: pin.GeometryModel, nominal: np.ndarray
) -> set[tuple[str, str]]:
    """Add every self-collision pair except adjacent, SRDF-disabled and nominally touching ones."""
    import coal

    srdf = _ur5_srdf_pairs()
    objects = list(geom.geometryObjects)
    parents = model.parents
    data = model.createData()
    gdata = pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata, nominal)
    allowed: set[tuple[str, str]] = set()
    request = coal.CollisionRequest()
    for i, ga in enumerate(objects):
        for j in range(i + 1, len(objects)):
            gb = objects[j]
            pair = (ga.name, gb.name) if ga.name <= gb.name else (gb.name, ga.name)
            ja, jb = ga.parentJoint, gb.parentJoint
            la = str(model.frames[ga.parentFrame].name)
            lb = str(model.frames[gb.parentFrame].name)
            links = (la, lb) if la <= lb else (lb, la)
            # The tool joints are collinear: the rod cannot reach the flange
            # or the carriage, whatever the stage and servo do.
            tool = {ja, jb} <= {model.getJointId(j) for j in (*TOOL_JOINTS, UR5_JOINTS[-1])}
            adjacent = ja == jb or parents[ja] == jb or parents[jb] == ja
            if adjacent or tool or links in srdf:
                allowed.add(pair)
                continue
            result = coal.CollisionResult()
            if coal.collide(ga.geometry, gdata.oMg[i], gb.geometry, gdata.oMg[j], request, result):
                allowed.add(pair)
                continue
            geom.addCollisionPair(pin.CollisionPair(i, j))
    return allowed


def build_rfc_swab(params: RfcSwabParameters | None = None) -> RfcSwabRobot:
    """Build the rigid part of the RFC robot (UR5 + stage + servo) with collision geometry.

    Parameters
    ----------
    params : RfcSwabParameters, optional
        Tool dimensions (the documented defaults).

    Returns
    -------
    RfcSwabRobot
        Model with ``nq = nv = 8``.

    Raises
    ------
    RobotModelError
        If example-robot-data is missing or the URDF cannot be loaded.
    """
    p = params or RfcSwabParameters()
    urdf = rfc_swab_urdf(p)
    try:
        model = pin.buildModelFromXML(urdf)
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(f"Pinocchio could not load the RFC swab URDF: {exc}") from exc
    names = tuple(model.names[1:])
    if names != (*UR5_JOINTS, *TOOL_JOINTS):
        raise RobotModelError(f"unexpected joint order in the RFC swab model: {names}")
    geom = _collision_model(model, p)
    nominal = NOMINAL_CONFIGURATION.copy()
    allowed = _activate_pairs(model, geom, nominal)
    return RfcSwabRobot(
        model=model,
        collision_model=geom,
        params=p,
        lower=np.array(model.lowerPositionLimit, dtype=float),
        upper=np.array(model.upperPositionLimit, dtype=float),
        velocity=np.array(model.velocityLimit, dtype=float),
        joint_names=names,
        allowed_pairs=allowed,
        nominal=nominal,
    )
