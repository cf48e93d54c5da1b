"""MJCF (MuJoCo) model of a planning world: the same robot, its obstacles and a floor.

The model is generated from the Pinocchio model of the planning robot
(:class:`hocil.robot.RobotModel`), so that joint axes, offsets and limits,
link inertias and collision primitives are the ones the planner used: one
MuJoCo body per Pinocchio joint, placed at ``model.jointPlacements``, carrying
the joint's merged inertia (``model.inertias``) and the collision geometries
attached to it. At equal joint values the end-effector site coincides with
Pinocchio's end-effector frame to rounding (the XML stores every number with
17 significant digits).

Base kinds (see :class:`hocil_control.kinematics.ControlledRobot`)
-----------------------------------------------------------------
``differential`` (``mobile_iiwa``, or a URDF robot with a ``differential`` base)
    The planning model's ``(base_x, base_y, base_yaw)`` joints are replaced by
    a free joint on the chassis body (the URDF's root link, ``base_link`` of
    ``mobile_iiwa``, ``base_footprint`` of TIAGo), whose frame is the planning
    point P_M on the floor (x forward, z up), so the planning coordinates
    ``(x_m, y_m, psi)`` are the chassis frame's position and heading. Two wheel
    bodies hang from the chassis at the frames of the wheel links
    (``DifferentialDrive.wheel_links``: ``(-d, +-b, r)`` from P_M, i.e. on the
    axle through P_0) with hinge joints ``wheel_left``/``wheel_right`` about
    the chassis' +y axis (expressed in the wheel frame, which a URDF may
    rotate), so a positive wheel rate rolls the robot forward, as in
    :meth:`~hocil_control.kinematics.DifferentialDrive.wheel_map`. Each wheel
    keeps the planning cylinder (for obstacle and self contacts) and gets a
    *tyre*: a sphere of the wheel radius, colliding with the floor only, so
    that the wheel touches the floor in a single point under its axle (pure
    rolling, no scrubbing of a line contact when turning). Chassis geometry
    that reaches the floor (within :attr:`MjcfOptions.support_height`: the
    URDF's own casters, TIAGo's four spheres) touches it through a
    frictionless copy (``condim=1``, floor only; the geometry itself keeps
    its obstacle and self contacts); a chassis without any gets generated
    frictionless spherical casters (``mobile_iiwa``) on the chassis' axis of
    symmetry, ahead of and behind the axle. Either keeps the chassis level.
    Collision meshes in formats MuJoCo does not read (TIAGo's COLLADA files)
    are written from the triangles Pinocchio loaded for planning. The arm
    bodies have ``gravcomp="1"``; because MuJoCo applies that
    compensation as an external lift that would also carry the chassis, the
    executor cancels it on the free joint every step (see
    :class:`hocil_control.mujoco_executor.MujocoExecutor`), so the floor
    carries the full weight, as with a real arm whose motors hold it.
``holonomic`` (a URDF robot with ``base: planar``)
    The planning joints ``base_x``, ``base_y`` (slides) and ``base_yaw``
    (hinge) are kept and driven by velocity actuators like the arm; the floor
    is visual only (the base cannot leave the plane).
``fixed``
    The URDF's root link is welded to the world at the origin; the floor is
    visual only and drawn below the lowest obstacle.

Contacts
--------
Collision bitmasks (``contype``/``conaffinity``) separate four classes: the
floor (collides with robot geometry), obstacles (static, collide with robot
geometry), robot geometry (collides with the floor, obstacles and itself) and
support geometry (tyres and casters: floor only). The wheel cylinders do not
touch the floor (their tyres do). Self contacts follow the planning model's
allowed-collision set: a body pair is excluded when any of its geometry pairs
is allowed (MuJoCo excludes per body, and the allowed pairs are the adjacent
ones and those touching in the nominal pose); parent-child pairs are
excluded by MuJoCo itself.

Actuators and tracking
----------------------
Every controlled joint (``ControlledRobot.joint_names``, in that order) has a
``<velocity>`` actuator, force ``kv (u - q_dot)``. The gain is chosen per
joint as ``kv = M_eff / tau`` with the effective inertia ``M_eff`` at the
initial configuration (the diagonal of Pinocchio's joint-space inertia
matrix; for a wheel, ``B^T M_base B`` of the rolling robot plus the wheel's
spin inertia) and a velocity-loop time constant ``tau``: 1 ms for the arm
(:attr:`MjcfOptions.velocity_time_constant`), 10 ms for the wheels
(:attr:`MjcfOptions.wheel_time_constant`). With the ``implicitfast``
integrator the damping-like actuator is integrated implicitly, so such stiff
gains are stable at a 1 ms step; the tracking lag of a ramp-free step command
is then about ``u tau`` in position (measured in ``tests/test_mujoco.py``).

The wheels get the slower loop because the wheel joint speed is measured
relative to the chassis: a 1 ms loop answers every pitch oscillation of the
chassis on its tyres and casters with a wheel torque, whose reaction pitches
the chassis again. The torque then saturates, a tyre slips or leaves the
floor while the robot brakes, and the heading stops following the wheels.
The tyres get the stiffest contacts MuJoCo allows (two time steps) because
the chassis stands on six supports (two tyres, four casters), among which
MuJoCo's stiff contacts share the load out chaotically; with tyres as soft
as the other contacts (5 ms) a driving wheel left the floor for whole
milliseconds while braking from 1 m/s. Over 20 plans of the default world
(``python tools/bench_execution.py --worlds worlds/default.yaml --executors
mujoco``) the EE error max and median were 12.8 and 6.9 mm with the 1 ms
wheel loops (commit a43073a) and are 3.5 and 0.53 mm now; one plan of
``worlds/heldout/iiwa_near_table.yaml`` (``--first-seed 13 --seeds 1``)
reached 26 mm with 10 ms wheel loops and 5 ms tyres (commit 21fc762) and
0.74 mm now. ``tests/test_mujoco.py`` checks that a 1 m/s^2 ramp does not
saturate the wheel torque (it did with the 1 ms loop).

Each wheel is torque-limited by the smaller of
:attr:`MjcfOptions.wheel_torque_limit` and its URDF effort (TIAGo: 6 N m),
and by traction. The arm's velocity loops stand for the joint controllers and
are not force-limited: clamping such stiff loops makes the implicit
integration diverge (the iiwa at half its speed limit from rest, with its
URDF efforts as ``forcerange``: joints 1 and 3 run away within 0.4 s).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from hocil.drive import GEOMETRY_TOLERANCE
from hocil.errors import MjcfConversionError
from hocil.world import Obstacle
from hocil_control.kinematics import WHEEL_JOINTS, ControlledRobot, ControlState, DifferentialDrive

#: Name of the floor geom.
FLOOR_GEOM = "floor"
#: Name of the chassis free joint of a differential-drive robot.
FREE_JOINT = "base_free"
#: Collision bits: floor, obstacles, robot.
_FLOOR_BIT, _OBSTACLE_BIT, _ROBOT_BIT = 1, 2, 4
#: MJCF file names MuJoCo reads itself.
_MUJOCO_MESH_SUFFIXES = (".stl", ".obj")


class Scene(Protocol):
    """What the MJCF needs of a world: its name and its obstacles (a :class:`World` is one)."""

    @property
    def name(self) -> str:
        """Name of the scene (the MJCF model is called ``hocil_<name>``)."""
        ...

    @property
    def obstacles(self) -> Sequence[Obstacle]:
        """Static obstacles."""
        ...


@dataclass(frozen=True)
class OpenFloor:
    """A scene without obstacles: the floor only (the predefined curves' scene)."""

    name: str = "open_floor"
    obstacles: tuple[Obstacle, ...] = ()


@dataclass(frozen=True)
class MjcfOptions:
    """Physical and numerical settings of the generated model.

    The defaults are the measured choices of the module docstring.

    Attributes
    ----------
    velocity_time_constant : float
        Target time constant of the arm's (and a holonomic base's) velocity
        loops, s: ``kv = M_eff / tau``.
    wheel_time_constant : float
        Target time constant of a differential drive's wheel velocity loops, s
        (slower than the arm's; see the module docstring).
    kv : mapping of str to float
        Gains overriding the automatic ones, per controlled joint name,
        N m s/rad (N s/m for a slide).
    armature : float
        Rotor inertia added to every arm joint, kg m^2 (0: the planning model's
        link inertias only).
    wheel_friction : float
        Tyre-floor sliding friction coefficient.
    wheel_torque_limit : float or None
        Torque limit of each wheel actuator, N m; a smaller effort in the
        URDF wins (None: the URDF's effort where it gives one, else unlimited).
    caster_radius : float
        Radius of the caster spheres, m.
    caster_positions : tuple of (float, float)
        Caster positions (forward, left) relative to the axle midpoint P_0, m.
    caster_time_constant : float
        ``solref`` time constant of the caster contacts, s: softer than the
        tyres', a spring-loaded caster.
    tyre_time_constant : float
        ``solref`` time constant of the tyre contacts, s (raised to two time
        steps if smaller): the stiffest MuJoCo allows, so that the chassis'
        rattling on its six supports never lifts a driving wheel (see the
        module docstring).
    support_height : float
        Chassis geometry of a differential drive whose lowest point is at most
        this high above the floor at the start is one of the URDF's casters, m:
        it gets a frictionless support geom like the generated casters, and
        then no caster is generated.
    contact_time_constant : float
        ``solref`` time constant of every other contact, s (raised to two time
        steps if smaller, as MuJoCo requires).
    contact_impedance : tuple of float
        ``solimp`` of all contacts (d0, d_width, width).
    cone : str
        Friction cone, ``"elliptic"`` or ``"pyramidal"``.
    impratio : float
        Ratio of frictional to normal constraint impedance (> 1 reduces creep).
    solver_iterations : int
        Maximal iterations of the Newton constraint solver.
    solver_tolerance : float
        Its tolerance.
    noslip_iterations : int
        Iterations of MuJoCo's no-slip post-processor, which removes the creep
        of soft friction constraints (without it the tyres creep by ~1 % at
        0.8 m/s). 0 disables it.
    chassis_rgba, arm_rgba, obstacle_rgba : tuple of float
        Colours (visual only).
    """

    velocity_time_constant: float = 1.0e-3
    wheel_time_constant: float = 1.0e-2
    kv: Mapping[str, float] = field(default_factory=dict)
    armature: float = 0.0
    wheel_friction: float = 1.0
    wheel_torque_limit: float | None = 15.0
    caster_radius: float = 0.05
    caster_positions: tuple[tuple[float, float], ...] = (
        (0.4, 0.25),
        (0.4, -0.25),
        (-0.4, 0.25),
        (-0.4, -0.25),
    )
    caster_time_constant: float = 0.01
    tyre_time_constant: float = 0.002
    support_height: float = 0.005
    contact_time_constant: float = 0.005
    contact_impedance: tuple[float, float, float] = (0.95, 0.99, 0.001)
    cone: str = "elliptic"
    impratio: float = 10.0
    solver_iterations: int = 50
    noslip_iterations: int = 5
    solver_tolerance: float = 1.0e-10
    chassis_rgba: tuple[float, float, float, float] = (0.35, 0.38, 0.42, 1.0)
    arm_rgba: tuple[float, float, float, float] = (0.95, 0.55, 0.15, 1.0)
    obstacle_rgba: tuple[float, float, float, float] = (0.55, 0.65, 0.8, 1.0)
    actuation: str = "velocity"
    gravity_compensation: bool = True
    joint_dynamics_from_model: bool = False
    self_collisions: bool = True
    mujoco_solver_defaults: bool = False

    @classmethod
    def torque_arm(cls, **overrides: Any) -> MjcfOptions:
        """The settings of a torque-controlled fixed-base arm (the controller's own dynamics).

        ``<motor>`` actuators limited to the model's efforts, no gravity
        compensation (the controller compensates gravity), the Pinocchio
        model's armature and joint damping, geometry that touches obstacles
        only (no self or floor contacts), and MuJoCo's default solver settings.
        """
        settings: dict[str, Any] = {
            "actuation": "torque",
            "gravity_compensation": False,
            "joint_dynamics_from_model": True,
            "self_collisions": False,
            "mujoco_solver_defaults": True,
        }
        settings.update(overrides)
        return cls(**settings)

    def __post_init__(self) -> None:
        positive = {
            "velocity_time_constant": self.velocity_time_constant,
            "wheel_time_constant": self.wheel_time_constant,
            "wheel_friction": self.wheel_friction,
            "caster_radius": self.caster_radius,
            "caster_time_constant": self.caster_time_constant,
            "tyre_time_constant": self.tyre_time_constant,
            "contact_time_constant": self.contact_time_constant,
            "impratio": self.impratio,
            "solver_iterations": self.solver_iterations,
            "solver_tolerance": self.solver_tolerance,
        }
        if self.wheel_torque_limit is not None:
            positive["wheel_torque_limit"] = self.wheel_torque_limit
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MjcfOptions.{name} must be positive and finite, got {value!r}")
        if not (math.isfinite(self.support_height) and self.support_height >= 0):
            raise ValueError(
                f"MjcfOptions.support_height must be >= 0, got {self.support_height!r}"
            )
        if not (math.isfinite(self.armature) and self.armature >= 0):
            raise ValueError(f"MjcfOptions.armature must be >= 0, got {self.armature!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(
                f"MjcfOptions.cone must be 'elliptic' or 'pyramidal', got {self.cone!r}"
            )
        if self.actuation not in ACTUATIONS:
            raise ValueError(
                f"MjcfOptions.actuation must be one of {', '.join(ACTUATIONS)}, "
                f"got {self.actuation!r}"
            )


@dataclass(frozen=True)
class MjcfModel:
    """A generated MJCF model and the names the executor needs.

    Attributes
    ----------
    xml : str
        The MJCF document.
    base_kind : str
        ``"differential"``, ``"holonomic"`` or ``"fixed"``.
    actuated_joints : tuple of str
        MuJoCo joint of each actuator, in ``ControlledRobot.joint_names`` order
        (the actuators carry the same names).
    arm_joints : tuple of str
        MuJoCo joints of the planning coordinates after the base, in order.
    free_joint : str or None
        The chassis free joint (differential drive only).
    ee_site : str
        Site at the end-effector frame.
    robot_geoms : tuple of str
        Planning collision geometries of the robot (Pinocchio names).
    support_geoms : tuple of str
        Tyres and casters, whose floor contacts are expected.
    obstacle_geoms : tuple of str
        One geom per world obstacle, named after it.
    gravcomp_bodies : tuple of str
        Bodies with ``gravcomp="1"``.
    kv : ndarray, shape (n,)
        Actuator gains, N m s/rad or N s/m.
    initial_qpos : ndarray, shape (nq,)
        The ``initial`` keyframe (MuJoCo coordinates).
    ee_body : str
        Body carrying the end-effector site (where a force at the tool acts).
    actuators : tuple of str
        Actuator names, in ``actuated_joints`` order (``tau_<joint>`` for motors).
    """

    xml: str
    base_kind: str
    actuated_joints: tuple[str, ...]
    arm_joints: tuple[str, ...]
    free_joint: str | None
    ee_site: str
    robot_geoms: tuple[str, ...]
    support_geoms: tuple[str, ...]
    obstacle_geoms: tuple[str, ...]
    gravcomp_bodies: tuple[str, ...]
    kv: np.ndarray
    initial_qpos: np.ndarray
    ee_body: str = ""
    actuators: tuple[str, ...] = ()


#: Actuator kinds of the generated model.
ACTUATIONS = ("velocity", "torque")


@dataclass(frozen=True)
class MjcfRobot:
    """A Pinocchio model as the generator converts it, with how it is driven.

    Attributes
    ----------
    model : pinocchio.Model
        Kinematics and inertias (one coordinate per joint).
    geometries : tuple of pinocchio.GeometryObject
        Collision geometry (empty: the model has none in MuJoCo).
    ee_frame_id : int
        Frame of the end-effector site.
    ee_site : str
        Name of that site.
    controlled_joints : tuple of str
        One actuator per name, in this order (wheels, base, arm joints).
    base_kind : str
        ``"differential"``, ``"holonomic"`` or ``"fixed"``.
    drive : DifferentialDrive or None
        Wheel geometry of a differential drive.
    allowed_pairs : frozenset of tuple of str
        Geometry pairs excluded from self contacts.
    """

    model: pin.Model
    geometries: tuple[pin.GeometryObject, ...]
    ee_frame_id: int
    ee_site: str
    controlled_joints: tuple[str, ...]
    base_kind: str = "fixed"
    drive: DifferentialDrive | None = None
    allowed_pairs: frozenset[tuple[str, str]] = frozenset()

    @classmethod
    def of(cls, robot: ControlledRobot) -> MjcfRobot:
        """The planning model of a controlled robot (what the tracking executor runs)."""
        return cls(
            model=robot.robot.model,
            geometries=tuple(robot.robot.collision_model.geometryObjects),
            ee_frame_id=robot.frame_id,
            ee_site=str(robot.robot.ee_frame),
            controlled_joints=tuple(robot.joint_names),
            base_kind=robot.base_kind,
            drive=robot.drive,
            allowed_pairs=frozenset(robot.robot.allowed_pairs),
        )

    @classmethod
    def arm(
        cls,
        model: pin.Model,
        ee_frame_id: int,
        collision_model: pin.GeometryModel | None = None,
    ) -> MjcfRobot:
        """A fixed-base arm, every joint actuated (the torque-controlled iiwa and Panda)."""
        geometries = () if collision_model is None else tuple(collision_model.geometryObjects)
        return cls(
            model=model,
            geometries=geometries,
            ee_frame_id=ee_frame_id,
            ee_site=str(model.frames[ee_frame_id].name),
            controlled_joints=tuple(str(n) for n in model.names[1:]),
        )

    @property
    def n_base(self) -> int:
        """Number of controlled base velocities (wheels or planar joints) first in the order."""
        return {"differential": 2, "holonomic": 3}.get(self.base_kind, 0)

    @property
    def arm_offset(self) -> int:
        """Index of the first arm coordinate in the planning configuration."""
        return 0 if self.base_kind == "fixed" else 3


# ---------------------------------------------------------------- formatting
def _f(value: float) -> str:
    """Shortest round-trip representation of a float."""
    v = float(value)
    if not math.isfinite(v):
        raise MjcfConversionError(f"non-finite number {v} in the model")
    return repr(v + 0.0)  # + 0.0 turns -0.0 into 0.0


def _v(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(_f(v) for v in np.asarray(values, dtype=float).ravel())


def _quat(rotation: np.ndarray) -> str:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(rotation, dtype=float))
    q.normalize()
    return _v([q.w, q.x, q.y, q.z])


def _yaw_quat(psi: float) -> np.ndarray:
    return np.array([math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0)])


def _pose_attrs(placement: pin.SE3) -> dict[str, str]:
    attrs = {"pos": _v(placement.translation)}
    if not np.allclose(placement.rotation, np.eye(3), rtol=0.0, atol=0.0):
        attrs["quat"] = _quat(placement.rotation)
    return attrs


def _rgba(c: Sequence[float]) -> str:
    return _v(c)


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    """Append a child element with string attributes."""
    return ET.SubElement(parent, tag, attrs)


# ------------------------------------------------------------------ geometry
class _Assets:
    """Mesh assets, deduplicated by (file, scale)."""

    def __init__(self, element: ET.Element) -> None:
        self.element = element
        self.names: dict[tuple[str, tuple[float, ...]], str] = {}

    def mesh(self, path: Path, scale: np.ndarray, hint: str, loaded: object | None = None) -> str:
        """The asset of mesh file ``path`` at ``scale``.

        ``loaded`` is the coal BVH that Pinocchio loaded from the file
        (vertices scaled): a format MuJoCo does not read (COLLADA, say) is
        written from its triangles, which are the planning model's.
        """
        key = (str(path), tuple(float(s) for s in scale))
        if key in self.names:
            return self.names[key]
        name = f"mesh_{len(self.names)}_{hint}"
        if not path.is_file():
            raise MjcfConversionError(f"mesh file of '{hint}' not found: {path}")
        if path.suffix.lower() in _MUJOCO_MESH_SUFFIXES:
            _sub(self.element, "mesh", name=name, file=str(path), scale=_v(scale))
        elif loaded is not None and getattr(loaded, "num_tris", 0) > 0:
            bvh: Any = loaded
            faces = [bvh.tri_indices(k) for k in range(bvh.num_tris)]
            _sub(
                self.element,
                "mesh",
                name=name,
                vertex=_v(np.asarray(bvh.vertices(), dtype=float)),
                face=" ".join(f"{t[0]} {t[1]} {t[2]}" for t in faces),
            )
        else:
            # MuJoCo reads STL/OBJ/MSH only; other formats (e.g. COLLADA) go through trimesh.
            import trimesh

            try:
                tm: trimesh.Trimesh = trimesh.load(str(path), force="mesh")  # type: ignore[assignment]
            except Exception as exc:  # trimesh raises many types
                raise MjcfConversionError(f"cannot load mesh {path} of '{hint}': {exc}") from exc
            vertices = np.asarray(tm.vertices, dtype=float) * scale
            _sub(
                self.element,
                "mesh",
                name=name,
                vertex=_v(vertices),
                face=" ".join(str(int(i)) for i in np.asarray(tm.faces).ravel()),
            )
        self.names[key] = name
        return name


def _coal_geom_attrs(
    geometry: object, mesh_path: str, mesh_scale: np.ndarray, name: str, assets: _Assets
) -> dict[str, str]:
    """MJCF ``type``/``size`` (or ``mesh``) attributes of a coal collision geometry."""
    kind = type(geometry).__name__
    g = geometry
    if kind == "Box":
        return {"type": "box", "size": _v(np.asarray(g.halfSide))}  # type: ignore[attr-defined]
    if kind == "Sphere":
        return {"type": "sphere", "size": _f(g.radius)}  # type: ignore[attr-defined]
    if kind == "Cylinder":
        return {"type": "cylinder", "size": _v([g.radius, g.halfLength])}  # type: ignore[attr-defined]
    if kind == "Capsule":
        return {"type": "capsule", "size": _v([g.radius, g.halfLength])}  # type: ignore[attr-defined]
    if kind == "Ellipsoid":
        return {"type": "ellipsoid", "size": _v(np.asarray(g.radii))}  # type: ignore[attr-defined]
    if kind.startswith(("BVHModel", "Convex")):
        if not mesh_path:
            raise MjcfConversionError(f"mesh geometry '{name}' has no mesh file")
        loaded = geometry if kind.startswith("BVHModel") else None
        mesh = assets.mesh(Path(mesh_path), np.asarray(mesh_scale, dtype=float), name, loaded)
        return {"type": "mesh", "mesh": mesh}
    raise MjcfConversionError(
        f"collision geometry '{name}' is a coal {kind}, which has no MuJoCo equivalent "
        "(supported: box, sphere, cylinder, capsule, ellipsoid, mesh)"
    )


def _obstacle_attrs(ob: Obstacle, assets: _Assets) -> dict[str, str]:
    if ob.kind == "box":
        assert ob.size is not None
        return {"type": "box", "size": _v(0.5 * np.asarray(ob.size))}
    if ob.kind == "sphere":
        return {"type": "sphere", "size": _f(float(ob.radius))}  # type: ignore[arg-type]
    if ob.kind in ("cylinder", "capsule"):
        return {"type": ob.kind, "size": _v([float(ob.radius), 0.5 * float(ob.length)])}  # type: ignore[arg-type]
    if ob.kind == "mesh":
        assert ob.mesh_file is not None
        return {"type": "mesh", "mesh": assets.mesh(Path(ob.mesh_file), ob.scale, ob.name)}
    raise MjcfConversionError(f"obstacle '{ob.name}' has unknown type '{ob.kind}'")


def _lowest_point(geom: pin.GeometryObject, placement: pin.SE3) -> float:
    """Lowest z of a collision geometry placed at ``placement``, m (its AABB's for a mesh)."""
    shape = geom.geometry
    if type(shape).__name__ == "Sphere":
        return float(placement.translation[2]) - float(shape.radius)
    shape.computeLocalAABB()
    box = shape.aabb_local
    lo, hi = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return float(np.min(corners @ np.asarray(placement.rotation)[2] + placement.translation[2]))


def _obstacle_bottom(ob: Obstacle) -> float:
    """Lowest z of an obstacle, m (for placing a visual floor under it)."""
    R = ob.rotation()
    z = float(ob.position[2])
    if ob.kind == "box":
        assert ob.size is not None
        return z - float(np.abs(R[2]) @ (0.5 * np.asarray(ob.size)))
    if ob.kind == "sphere":
        return z - float(ob.radius)  # type: ignore[arg-type]
    if ob.kind in ("cylinder", "capsule"):
        r, h = float(ob.radius), 0.5 * float(ob.length)  # type: ignore[arg-type]
        extra = r if ob.kind == "capsule" else r * math.sqrt(max(0.0, 1.0 - R[2, 2] ** 2))
        return z - abs(R[2, 2]) * h - extra
    verts = ob.mesh().scaled(ob.scale) @ R.T
    return z + float(verts[:, 2].min())


# -------------------------------------------------------------- joint types
def _joint_attrs(model: pin.Model, j: int) -> dict[str, str]:
    """MJCF ``type``/``axis`` of Pinocchio joint ``j`` (one-dimensional joints only)."""
    short = model.joints[j].shortname()
    axes = {"X": "1 0 0", "Y": "0 1 0", "Z": "0 0 1"}
    if short.startswith("JointModelR") and short[-1] in axes and len(short) == 12:
        return {"type": "hinge", "axis": axes[short[-1]]}
    if short.startswith("JointModelP") and short[-1] in axes and len(short) == 12:
        return {"type": "slide", "axis": axes[short[-1]]}
    if short == "JointModelRevoluteUnaligned":
        return {"type": "hinge", "axis": _v(model.joints[j].extract().axis)}
    if short == "JointModelPrismaticUnaligned":
        return {"type": "slide", "axis": _v(model.joints[j].extract().axis)}
    raise MjcfConversionError(
        f"joint '{model.names[j]}' is a Pinocchio {short}; only revolute and prismatic "
        "joints (one coordinate each) can be converted"
    )


def _inertial(parent: ET.Element, inertia: pin.Inertia) -> None:
    mass = float(inertia.mass)
    if mass <= 1e-9:
        # A massless body on a joint (e.g. the planar base's intermediate links):
        # MuJoCo needs a positive mass; 1 g and 1e-6 kg m^2 do not change the dynamics.
        _sub(parent, "inertial", pos="0 0 0", mass="0.001", diaginertia="1e-06 1e-06 1e-06")
        return
    rot = np.asarray(inertia.inertia, dtype=float)
    rot = 0.5 * (rot + rot.T)
    # MuJoCo rejects moving bodies without rotational inertia (e.g. URDF point masses).
    rot += max(0.0, 1e-9 - float(np.linalg.eigvalsh(rot)[0])) * np.eye(3)
    _sub(
        parent,
        "inertial",
        pos=_v(inertia.lever),
        mass=_f(mass),
        fullinertia=_v([rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2]]),
    )


# ------------------------------------------------------------------- builder
class _Builder:
    def __init__(
        self,
        world: Scene,
        robot: MjcfRobot,
        q0: np.ndarray,
        wheels0: np.ndarray,
        timestep: float,
        options: MjcfOptions,
    ) -> None:
        self.world = world
        self.robot = robot
        self.timestep = timestep
        self.opt = options
        self.model: pin.Model = robot.model
        self.geoms = list(robot.geometries)
        self.kind = robot.base_kind
        # MuJoCo joints in qpos order with their initial values.
        self.qpos: list[float] = []
        self.joint_order: list[str] = []
        self.gravcomp_bodies: list[str] = []
        self.robot_geoms: list[str] = []
        self.support_geoms: list[str] = []
        self.body_of_geom: dict[str, str] = {}
        self.children: dict[int, list[int]] = {j: [] for j in range(self.model.njoints)}
        for j in range(1, self.model.njoints):
            self.children[self.model.parents[j]].append(j)
        self.q0 = np.asarray(q0, dtype=float)
        self.wheels0 = np.asarray(wheels0, dtype=float)
        if self.q0.shape != (self.model.nq,):
            raise MjcfConversionError(
                f"initial configuration has shape {self.q0.shape}, expected ({self.model.nq},)"
            )
        self.ee_body = ""
        # Controlled wheel name (the MuJoCo hinge) -> the wheel link's frame.
        self.wheel_frames: dict[str, int] = {}
        if self.kind == "differential":
            assert robot.drive is not None
            for name, link in zip(WHEEL_JOINTS, robot.drive.wheel_links, strict=True):
                if not self.model.existFrame(link):
                    raise MjcfConversionError(
                        f"a differential drive needs a link '{link}' in the URDF (the wheel)"
                    )
                self.wheel_frames[name] = self.model.getFrameId(link)
        self.supports: list[int] = []

    # ------------------------------------------------------------ helpers
    def body_name(self, j: int) -> str:
        """The URDF link of joint ``j`` (its first BODY frame)."""
        for f in self.model.frames:
            if f.parentJoint == j and f.type == pin.FrameType.BODY:
                return str(f.name)
        return f"{self.model.names[j]}_body"

    def _geom_el(
        self, body: ET.Element, body_name: str, gi: int, placement: pin.SE3, rgba: Sequence[float]
    ) -> None:
        g = self.geoms[gi]
        attrs = _coal_geom_attrs(g.geometry, g.meshPath, g.meshScale, g.name, self.assets)
        attrs.update(_pose_attrs(placement))
        # Wheels and the URDF's own supports touch the floor through their support geoms.
        is_wheel = self.kind == "differential" and g.parentFrame in self.wheel_frames.values()
        conaffinity = _OBSTACLE_BIT
        if self.opt.self_collisions:
            conaffinity |= _ROBOT_BIT
            if not is_wheel and gi not in self.supports and self.kind == "differential":
                conaffinity |= _FLOOR_BIT
        _sub(
            body,
            "geom",
            name=g.name,
            contype=str(_ROBOT_BIT),
            conaffinity=str(conaffinity),
            rgba=_rgba(rgba),
            group="2",
            **attrs,
        )
        self.robot_geoms.append(g.name)
        self.body_of_geom[g.name] = body_name

    def _hinge_or_slide(self, body: ET.Element, j: int, limited: bool) -> None:
        name = str(self.model.names[j])
        attrs = _joint_attrs(self.model, j)
        iq = self.model.joints[j].idx_q
        if limited:
            lo, hi = self.model.lowerPositionLimit[iq], self.model.upperPositionLimit[iq]
            if math.isfinite(lo) and math.isfinite(hi) and lo < hi:
                attrs["range"] = _v([lo, hi])
        iv = self.model.joints[j].idx_v
        if self.opt.joint_dynamics_from_model:
            attrs["armature"] = _f(self.model.armature[iv])
            attrs["damping"] = _f(self.model.damping[iv])
        elif self.opt.armature > 0 and limited:
            attrs["armature"] = _f(self.opt.armature)
        _sub(body, "joint", name=name, **attrs)
        self.joint_order.append(name)
        self.qpos.append(float(self.q0[iq]))

    def _joint_body(
        self, parent: ET.Element, j: int, *, limited: bool, gravcomp: bool, rgba: Sequence[float]
    ) -> ET.Element:
        """The body of Pinocchio joint ``j``: its joint, inertia, geometry and the EE site."""
        name = self.body_name(j)
        attrs = {"gravcomp": "1"} if gravcomp else {}
        if gravcomp:
            self.gravcomp_bodies.append(name)
        body = _sub(
            parent, "body", name=name, **attrs, **_pose_attrs(self.model.jointPlacements[j])
        )
        self._hinge_or_slide(body, j, limited=limited)
        _inertial(body, self.model.inertias[j])
        for gi, g in enumerate(self.geoms):
            if g.parentJoint == j:
                self._geom_el(body, name, gi, g.placement, rgba)
        self.ee_site_el(body, j)
        return body

    def emit_arm_body(self, parent: ET.Element, j: int) -> None:
        """Body of Pinocchio joint ``j`` and its subtree (arm bodies: gravity-compensated)."""
        gravcomp = self.opt.gravity_compensation
        body = self._joint_body(parent, j, limited=True, gravcomp=gravcomp, rgba=self.opt.arm_rgba)
        for c in self.children[j]:
            self.emit_arm_body(body, c)

    def ee_site_el(self, body: ET.Element, j: int) -> None:
        frame = self.model.frames[self.robot.ee_frame_id]
        if frame.parentJoint == j:
            self.ee_body = body.get("name", "world")
            _sub(
                body,
                "site",
                name=self.ee_site,
                size="0.02",
                rgba="1 0 0 1",
                group="3",
                **_pose_attrs(frame.placement),
            )

    def wheel_axis(self, wname: str) -> np.ndarray:
        """The chassis' +y axis in the frame of wheel ``wname``, shape (3,)."""
        rotation = np.asarray(self.model.frames[self.wheel_frames[wname]].placement.rotation)
        return rotation.T @ np.array([0.0, 1.0, 0.0])

    # ------------------------------------------------------- robot kinds
    def emit_differential(self, world: ET.Element) -> None:
        model = self.model
        base_names = ("base_x", "base_y", "base_yaw")
        if tuple(model.names[1:4]) != base_names:
            raise MjcfConversionError("a differential drive needs the planar base joints first")
        j_base = 3
        drive = self.robot.drive
        assert drive is not None
        x, y, psi = (float(v) for v in self.q0[:3])
        name = self.body_name(j_base)
        chassis = _sub(world, "body", name=name, pos=_v([x, y, 0.0]), quat=_v(_yaw_quat(psi)))
        _sub(chassis, "freejoint", name=FREE_JOINT)
        self.joint_order.append(FREE_JOINT)
        self.qpos.extend([x, y, 0.0, *_yaw_quat(psi)])
        # Chassis inertia: the merged inertia of the base joint without the wheels.
        inertia = model.inertias[j_base].copy()
        wheel_inertias: dict[str, pin.Inertia] = {}
        for wname, fid in self.wheel_frames.items():
            frame = model.frames[fid]
            if frame.parentJoint != j_base:
                raise MjcfConversionError(f"wheel link '{wname}' must be fixed to the base link")
            local = frame.inertia.copy()
            prev = model.frames[frame.previousFrame]
            if prev.type == pin.FrameType.FIXED_JOINT:
                local = local + frame.placement.actInv(prev.placement.act(prev.inertia))
            wheel_inertias[wname] = local
            inertia = inertia - frame.placement.act(local)
        _inertial(chassis, inertia)
        chassis_geoms = [
            gi
            for gi, g in enumerate(self.geoms)
            if g.parentJoint == j_base and g.parentFrame not in self.wheel_frames.values()
        ]
        # The URDF's own casters (chassis geometry that reaches the floor) carry the
        # chassis where it has them; otherwise generated ones do.
        self.supports = [
            gi
            for gi in chassis_geoms
            if _lowest_point(self.geoms[gi], self.geoms[gi].placement) <= self.opt.support_height
        ]
        for gi in chassis_geoms:
            self._geom_el(chassis, name, gi, self.geoms[gi].placement, self.opt.chassis_rgba)
        caster_solref = self.solref(self.opt.caster_time_constant)
        # Supports and casters touch only the floor, frictionless (condim 1).
        support_contact = {
            "contype": "0",
            "conaffinity": str(_FLOOR_BIT),
            "condim": "1",
            "priority": "1",
            "solref": caster_solref,
            "rgba": "0.1 0.1 0.1 1",
        }
        for gi in self.supports:
            g = self.geoms[gi]
            sname = f"{g.name}_support"
            _sub(
                chassis,
                "geom",
                name=sname,
                group="4",
                **support_contact,
                **_coal_geom_attrs(g.geometry, g.meshPath, g.meshScale, sname, self.assets),
                **_pose_attrs(g.placement),
            )
            self.support_geoms.append(sname)
        # Casters: frictionless spheres touching the floor, on the axis of symmetry.
        rc = self.opt.caster_radius
        x0 = -drive.mount_offset
        for k, (cx, cy) in enumerate(() if self.supports else self.opt.caster_positions):
            cname = f"caster_{k}"
            _sub(
                chassis,
                "geom",
                name=cname,
                type="sphere",
                size=_f(rc),
                pos=_v([x0 + cx, cy, rc]),
                group="2",
                **support_contact,
            )
            self.support_geoms.append(cname)
        # Wheels.
        r, b, d = drive.wheel_radius, drive.half_track, drive.mount_offset
        for k, wname in enumerate(WHEEL_JOINTS):
            frame = model.frames[self.wheel_frames[wname]]
            expected = np.array([-d, b if k == 0 else -b, r])
            if not np.allclose(frame.placement.translation, expected, atol=GEOMETRY_TOLERANCE):
                raise MjcfConversionError(
                    f"wheel link '{frame.name}' is at {frame.placement.translation}, but the "
                    f"drive parameters (r={r}, b={b}, d={d}) put it at {expected}"
                )
            wbody = _sub(chassis, "body", name=f"{wname}_link", **_pose_attrs(frame.placement))
            # The hinge turns about the chassis' y axis, whatever the wheel frame's orientation.
            _sub(wbody, "joint", name=wname, type="hinge", axis=_v(self.wheel_axis(wname)))
            self.joint_order.append(wname)
            self.qpos.append(float(self.wheels0[k]) if self.wheels0.size else 0.0)
            _inertial(wbody, wheel_inertias[wname])
            for gi, g in enumerate(self.geoms):
                if g.parentFrame == self.wheel_frames[wname]:
                    self._geom_el(
                        wbody,
                        f"{wname}_link",
                        gi,
                        frame.placement.actInv(g.placement),
                        (0.1,) * 3 + (1,),
                    )
            tyre = f"{wname}_tyre"
            _sub(
                wbody,
                "geom",
                name=tyre,
                type="sphere",
                size=_f(r),
                contype="0",
                conaffinity=str(_FLOOR_BIT),
                condim="3",
                priority="1",
                friction=_v([self.opt.wheel_friction, 0.005, 0.0001]),
                solref=self.solref(self.opt.tyre_time_constant),
                rgba="0.1 0.1 0.1 0.3",
                group="4",
            )
            self.support_geoms.append(tyre)
        self.ee_site_el(chassis, j_base)
        for c in self.children[j_base]:
            self.emit_arm_body(chassis, c)

    def emit_holonomic_or_fixed(self, world: ET.Element) -> None:
        """A fixed or holonomic robot under a static root body (the URDF's root link).

        The root link gets its own static body, not the worldbody, so that the
        self-collision exclusions of its geometry do not exclude the obstacles.
        """
        candidates = [
            str(f.name)
            for f in self.model.frames
            if f.parentJoint == 0 and f.type == pin.FrameType.BODY and f.name != "world"
        ]
        name = candidates[0] if candidates else "robot_root"
        root = _sub(world, "body", name=name)
        for gi, g in enumerate(self.geoms):
            if g.parentJoint == 0:
                self._geom_el(root, name, gi, g.placement, self.opt.arm_rgba)
        self.ee_site_el(root, 0)
        for c in self.children[0]:
            if self.kind == "holonomic":
                self.emit_base_chain(root, c)
            else:
                self.emit_arm_body(root, c)

    def emit_base_chain(self, parent: ET.Element, j: int) -> None:
        """A holonomic base's ``base_x``/``base_y``/``base_yaw`` bodies (no limits)."""
        body = self._joint_body(
            parent, j, limited=False, gravcomp=False, rgba=self.opt.chassis_rgba
        )
        for c in self.children[j]:
            if self.model.names[j] == "base_yaw":
                self.emit_arm_body(body, c)
            else:
                self.emit_base_chain(body, c)

    # -------------------------------------------------------------- gains
    def gains(self) -> np.ndarray:
        """Velocity gains ``kv = M_eff / tau`` of the controlled joints, shape (n,)."""
        model, robot = self.model, self.robot
        tau = self.opt.velocity_time_constant
        data = model.createData()
        M = np.array(pin.crba(model, data, self.q0))
        M = np.triu(M) + np.triu(M, 1).T
        names = robot.controlled_joints
        arm_v = [model.joints[model.getJointId(n)].idx_v for n in names[robot.n_base :]]
        m_eff = list(np.diag(M)[arm_v] + self.opt.armature)
        if self.kind == "differential":
            assert robot.drive is not None
            B = robot.drive.wheel_map(float(self.q0[2]))
            Mw = B.T @ M[:3, :3] @ B
            spin = []
            for wname in WHEEL_JOINTS:
                frame = model.frames[self.wheel_frames[wname]]
                inertia = frame.inertia
                prev = model.frames[frame.previousFrame]
                if prev.type == pin.FrameType.FIXED_JOINT:
                    inertia = inertia + frame.placement.actInv(prev.placement.act(prev.inertia))
                axis = self.wheel_axis(wname)
                spin.append(float(axis @ np.asarray(inertia.inertia) @ axis))
            m_eff = [Mw[0, 0] + spin[0], Mw[1, 1] + spin[1], *m_eff]
        elif self.kind == "holonomic":
            m_eff = list(np.diag(M)[:3]) + m_eff
        kv = np.array(m_eff) / tau
        if self.kind == "differential":
            kv[:2] = np.array(m_eff[:2]) / self.opt.wheel_time_constant
        for jname, value in self.opt.kv.items():
            if jname not in names:
                raise MjcfConversionError(
                    f"kv given for '{jname}', which is not a controlled joint ({', '.join(names)})"
                )
            if not value > 0:
                raise MjcfConversionError(f"kv of '{jname}' must be positive, got {value}")
            kv[names.index(jname)] = float(value)
        return kv

    def solref(self, time_constant: float) -> str:
        """A critically damped contact ``solref`` of ``time_constant`` s, raised to two steps.

        MuJoCo needs a contact's time constant to be at least twice the time
        step for the constraint to be stable.
        """
        return _v([max(time_constant, 2.0 * self.timestep), 1.0])

    def wheel_torque_limit(self) -> float | None:
        """Torque limit of each wheel actuator, N m, or None (unlimited).

        The smaller of :attr:`MjcfOptions.wheel_torque_limit` and the wheels'
        URDF effort (:attr:`~hocil_control.kinematics.DifferentialDrive.wheel_effort_limit`).
        """
        limits = [self.opt.wheel_torque_limit]
        if self.robot.drive is not None:
            limits.append(self.robot.drive.wheel_effort_limit)
        given = [v for v in limits if v is not None]
        return min(given) if given else None

    # --------------------------------------------------------------- build
    def check_names(self) -> None:
        """Geometry names must be unique across robot, obstacles, floor, tyres and casters."""
        names = [g.name for g in self.geoms] + [o.name for o in self.world.obstacles]
        reserved = {FLOOR_GEOM, *(f"caster_{k}" for k in range(len(self.opt.caster_positions)))}
        reserved |= {f"{w}_tyre" for w in WHEEL_JOINTS}
        if self.kind == "differential":  # support geoms may be made for any chassis geometry
            reserved |= {f"{g.name}_support" for g in self.geoms}
        clash = sorted({n for n in names if names.count(n) > 1 or n in reserved})
        if clash:
            raise MjcfConversionError(
                f"geometry names must be unique across robot, obstacles and the floor/tyres/"
                f"casters of the MuJoCo model; clashing: {', '.join(clash)}"
            )

    def emit_header(self, root: ET.Element) -> None:
        """Compiler, options (integrator, constraint solver), contact defaults, assets."""
        opt = self.opt
        _sub(
            root,
            "compiler",
            angle="radian",
            autolimits="true",
            balanceinertia="true",
            inertiafromgeom="false",
        )
        solver = (
            {}
            if opt.mujoco_solver_defaults
            else {
                "cone": opt.cone,
                "impratio": _f(opt.impratio),
                "solver": "Newton",
                "iterations": str(int(opt.solver_iterations)),
                "noslip_iterations": str(int(opt.noslip_iterations)),
                "tolerance": _f(opt.solver_tolerance),
            }
        )
        option = _sub(
            root, "option", timestep=_f(self.timestep), integrator="implicitfast", **solver
        )
        # No silent reset on divergence: the executor detects and reports it.
        _sub(option, "flag", autoreset="disable")
        default = _sub(root, "default")
        if not opt.mujoco_solver_defaults:
            _sub(
                default,
                "geom",
                solref=self.solref(opt.contact_time_constant),
                solimp=_v(opt.contact_impedance),
                margin="0",
            )
        visual = _sub(root, "visual")
        _sub(visual, "headlight", ambient="0.4 0.4 0.4", diffuse="0.6 0.6 0.6")
        asset = _sub(root, "asset")
        _sub(
            asset,
            "texture",
            name="grid",
            type="2d",
            builtin="checker",
            width="512",
            height="512",
            rgb1="0.82 0.82 0.8",
            rgb2="0.72 0.72 0.7",
        )
        _sub(asset, "material", name="grid", texture="grid", texrepeat="1 1", texuniform="true")
        self.assets = _Assets(asset)

    def emit_scene(self, wb: ET.Element) -> None:
        """Light, floor (colliding for a differential drive, visual otherwise) and obstacles."""
        world = self.world
        _sub(wb, "light", directional="true", pos="0 0 10", dir="0 0 -1")
        floor_z = 0.0
        if self.kind != "differential" and world.obstacles:
            floor_z = min(0.0, *(_obstacle_bottom(o) for o in world.obstacles))
        floor_bits = _FLOOR_BIT if self.kind == "differential" else 0
        _sub(
            wb,
            "geom",
            name=FLOOR_GEOM,
            type="plane",
            size="0 0 0.05",
            pos=_v([0.0, 0.0, floor_z]),
            material="grid",
            contype=str(floor_bits),
            conaffinity="0",
            condim="3",
            friction="1 0.005 0.0001",
        )
        for ob in world.obstacles:
            attrs = _obstacle_attrs(ob, self.assets)
            _sub(
                wb,
                "geom",
                name=ob.name,
                pos=_v(ob.position),
                quat=_v(ob.quaternion),
                contype=str(_OBSTACLE_BIT),
                conaffinity="0",
                rgba=_rgba(self.opt.obstacle_rgba),
                group="1",
                **attrs,
            )

    def emit_exclusions(self, root: ET.Element) -> None:
        """Self-collision exclusions from the planning model's allowed pairs (per body)."""
        contact = _sub(root, "contact")
        excluded: set[tuple[str, str]] = set()
        for a, b in sorted(self.robot.allowed_pairs):
            ba, bb = self.body_of_geom.get(a), self.body_of_geom.get(b)
            if ba is None or bb is None or ba == bb:
                continue
            pair = (min(ba, bb), max(ba, bb))
            if pair not in excluded:
                excluded.add(pair)
                _sub(contact, "exclude", body1=pair[0], body2=pair[1])

    def emit_actuators(self, root: ET.Element) -> tuple[ET.Element, np.ndarray]:
        """One actuator per controlled joint, in order; returns them and the velocity gains."""
        opt, robot = self.opt, self.robot
        actuator = _sub(root, "actuator")
        if opt.actuation == "velocity":
            kv = self.gains()
            for i, jname in enumerate(robot.controlled_joints):
                attrs = {"name": jname, "joint": jname, "kv": _f(kv[i])}
                limit = self.wheel_torque_limit() if self.kind == "differential" else None
                if i < 2 and limit is not None:
                    attrs["forcerange"] = _v([-limit, limit])
                _sub(actuator, "velocity", **attrs)
            return actuator, kv
        for jname in robot.controlled_joints:
            iv = self.model.joints[self.model.getJointId(jname)].idx_v
            effort = float(self.model.effortLimit[iv])
            _sub(
                actuator, "motor", name=f"tau_{jname}", joint=jname, ctrlrange=_v([-effort, effort])
            )
        return actuator, np.zeros(len(robot.controlled_joints))

    def build(self) -> MjcfModel:
        robot, world = self.robot, self.world
        if not (math.isfinite(self.timestep) and self.timestep > 0):
            raise MjcfConversionError(f"timestep must be positive and finite, got {self.timestep}")
        self.ee_site = robot.ee_site
        self.check_names()
        root = ET.Element("mujoco", model=f"hocil_{world.name}")
        self.emit_header(root)
        wb = _sub(root, "worldbody")
        self.emit_scene(wb)
        if self.kind == "differential":
            self.emit_differential(wb)
        else:
            self.emit_holonomic_or_fixed(wb)
        self.emit_exclusions(root)
        actuator, kv = self.emit_actuators(root)
        keyframe = _sub(root, "keyframe")
        _sub(keyframe, "key", name="initial", qpos=_v(self.qpos))
        ET.indent(root)
        return MjcfModel(
            xml=ET.tostring(root, encoding="unicode"),
            base_kind=self.kind,
            actuated_joints=tuple(robot.controlled_joints),
            arm_joints=tuple(str(n) for n in self.model.names[1 + robot.arm_offset :]),
            free_joint=FREE_JOINT if self.kind == "differential" else None,
            ee_site=self.ee_site,
            robot_geoms=tuple(self.robot_geoms),
            support_geoms=tuple(self.support_geoms),
            obstacle_geoms=tuple(o.name for o in world.obstacles),
            gravcomp_bodies=tuple(self.gravcomp_bodies),
            kv=kv,
            initial_qpos=np.array(self.qpos),
            ee_body=self.ee_body,
            actuators=tuple(el.get("name", "") for el in actuator),
        )


def build_mjcf_model(
    world: Scene,
    robot: ControlledRobot | MjcfRobot,
    initial: ControlState | np.ndarray,
    timestep: float = 1e-3,
    options: MjcfOptions | None = None,
) -> MjcfModel:
    """Generate the MJCF model of ``world`` with ``robot`` at ``initial``.

    The one generator of every MuJoCo model of the project: the tracking
    executor's mobile, planar and fixed robots (velocity actuators), and the
    torque-controlled fixed-base arms of the sliding-mode and impedance
    experiments (:meth:`MjcfOptions.torque_arm`, :meth:`MjcfRobot.arm`).

    Parameters
    ----------
    world : Scene
        The loaded world (its obstacles become static geoms named after them).
    robot : ControlledRobot or MjcfRobot
        The controlled robot (its planning model ``robot.robot`` is converted),
        or any Pinocchio model with how it is driven.
    initial : ControlState or ndarray, shape (nq,)
        Initial state: base pose ``q[0:3]`` for planar robots, arm joints, wheel
        angles. It is the model's ``initial`` keyframe (and, for a differential
        drive, the chassis body's pose).
    timestep : float
        Simulation step, s.
    options : MjcfOptions, optional
        Physical and numerical settings.

    Returns
    -------
    MjcfModel
        The XML and the names of its parts.

    Raises
    ------
    MjcfConversionError
        If a joint, geometry or name cannot be expressed in MJCF.
    """
    spec = robot if isinstance(robot, MjcfRobot) else MjcfRobot.of(robot)
    if isinstance(initial, ControlState):
        q0, wheels0 = initial.q, initial.wheels
    else:
        q0, wheels0 = np.asarray(initial, dtype=float), np.zeros(0)
    return _Builder(world, spec, q0, wheels0, timestep, options or MjcfOptions()).build()
