"""Differential-drive bases of URDF robots: their declaration, checked against the URDF.

Thesis Sec. 2.3.3, Eqs. (2.85)-(2.95). A differential-drive robot is planned,
like every mobile base, with the planar joints ``(base_x, base_y, base_yaw)``
of Eq. (2.80) in front of the URDF's root link (the planning point P_M is that
link's origin, on the floor, x forward); its two driving wheels are what moves
the base, so they are not planning coordinates: their joints (``continuous``
or ``revolute`` in the URDF) become fixed joints of the kinematic model, and
every coordinate stays one real number (nq == nv).

The drive's geometry is read off the URDF (:func:`drive_geometry`) and every
number a world file gives is checked against it, because the kinematics of
the tracker (Eq. 2.95), the conversion of plans into turns and drives and the
MuJoCo model, which places the wheels at the URDF's joints, must agree:

* each wheel joint is rigidly attached to the root link (only fixed joints
  between them) and turns about the root link's y axis (the heading is its
  x axis);
* the left wheel (``wheel_joints[0]``) is at ``+y``, the right one at ``-y``,
  symmetric about the x axis (P_M lies on the axis of symmetry, Eq. 2.94),
  and both are on one axle (equal x and height);
* the wheel radius r is the given one or that of the wheel link's collision
  cylinder (coaxial with the wheel), equal for both wheels, and the wheel
  centres are at height r: the root link's origin is on the floor;
* the half track b is half the distance between the wheel joints, and the
  mount offset d (P_M is d ahead of the axle midpoint P_0) is minus the
  axle's x in the root link's frame.

A given ``half_track``, ``mount_offset`` or ``wheel_radius`` must agree with
the URDF within :data:`GEOMETRY_TOLERANCE`; it is then the value the
kinematics use.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError
from hocil.fields import plain

#: Joint types a wheel may have in the URDF (``fixed`` too for the built-in robot).
WHEEL_JOINT_TYPES = ("continuous", "revolute")
#: Largest disagreement between a given and a URDF-derived drive length, m.
GEOMETRY_TOLERANCE = 1.0e-3
#: Largest component of a wheel axis off the root link's y axis (unit vector).
AXIS_TOLERANCE = 1.0e-3
#: Wheel speed limit without a URDF ``<limit velocity>``, rad/s.
DEFAULT_WHEEL_VELOCITY = 10.0
#: Base speed limits without a given one: these, capped at DEFAULT_WHEEL_SHARE of
#: what the wheel limit allows (the tracker's feedback needs the rest), m/s, rad/s.
DEFAULT_LINEAR_VELOCITY = 1.0
DEFAULT_ANGULAR_VELOCITY = 1.0
DEFAULT_WHEEL_SHARE = 0.8
#: Base acceleration limits without a given one, m/s^2 and rad/s^2.
DEFAULT_LINEAR_ACCELERATION = 1.0
DEFAULT_ANGULAR_ACCELERATION = 1.0
#: Range of each number of a differential ``robot.base`` (world files, worlds/README.md).
DRIVE_RANGES: dict[str, tuple[float, float]] = {
    "wheel_radius": (1e-3, 10.0),
    "half_track": (1e-3, 10.0),
    "mount_offset": (-10.0, 10.0),
    "wheel_velocity": (1e-3, 1e4),
    "linear_velocity": (1e-3, 1e2),
    "angular_velocity": (1e-3, 1e2),
    "linear_acceleration": (1e-3, 1e3),
    "angular_acceleration": (1e-3, 1e3),
}


@dataclass(frozen=True)
class DriveSpec:
    """The declaration of a differential-drive base (``robot.base`` of a world file).

    Attributes
    ----------
    wheel_joints : tuple of str
        URDF joints of the left and the right driving wheel, in that order.
    wheel_radius, half_track, mount_offset : float or None
        r, b and d (Table 2.4), m; None: from the URDF.
    wheel_velocity : float or None
        Wheel speed limit, rad/s; None: the wheel joints' URDF limit, else
        :data:`DEFAULT_WHEEL_VELOCITY`.
    linear_velocity, angular_velocity : float or None
        Base speed limits (``|v|`` of P_M, ``|psi_dot|``), m/s and rad/s; None:
        :data:`DEFAULT_LINEAR_VELOCITY` / :data:`DEFAULT_ANGULAR_VELOCITY`
        capped at :data:`DEFAULT_WHEEL_SHARE` of the wheel-limited ones.
    linear_acceleration, angular_acceleration : float or None
        Base acceleration limits, m/s^2 and rad/s^2.
    """

    wheel_joints: tuple[str, str]
    wheel_radius: float | None = None
    half_track: float | None = None
    mount_offset: float | None = None
    wheel_velocity: float | None = None
    linear_velocity: float | None = None
    angular_velocity: float | None = None
    linear_acceleration: float | None = None
    angular_acceleration: float | None = None


@dataclass(frozen=True)
class DriveGeometry:
    """A differential-drive base as the kinematics use it (Table 2.4, Eqs. 2.91-2.95).

    Attributes
    ----------
    wheel_radius : float
        r, m.
    half_track : float
        b, the distance from each driving wheel to the axis of symmetry, m.
    mount_offset : float
        d, the distance from the axle midpoint P_0 ahead to P_M, m.
    wheel_velocity_limit : float
        Largest wheel speed, rad/s.
    wheel_joints : tuple of str
        URDF joints of the left and right wheel (fixed in the kinematic model).
    wheel_links : tuple of str
        Their child links (frames of the kinematic model).
    wheel_effort_limit : float or None
        The wheels' URDF ``<limit effort>`` (the smaller one), N m; None
        without one. The MuJoCo model limits the wheel torques to it.
    linear_velocity, angular_velocity : float
        Base speed limits of planning, m/s and rad/s.
    linear_acceleration, angular_acceleration : float
        Base acceleration limits of planning, m/s^2 and rad/s^2.
    """

    wheel_radius: float
    half_track: float
    mount_offset: float
    wheel_velocity_limit: float
    wheel_joints: tuple[str, str]
    wheel_links: tuple[str, str]
    wheel_effort_limit: float | None = None
    linear_velocity: float = DEFAULT_LINEAR_VELOCITY
    angular_velocity: float = DEFAULT_ANGULAR_VELOCITY
    linear_acceleration: float = DEFAULT_LINEAR_ACCELERATION
    angular_acceleration: float = DEFAULT_ANGULAR_ACCELERATION


def _fail(field: str, reason: str) -> RobotModelError:
    """A refusal of the declaration's ``field`` (the world reader names ``robot.<field>``)."""
    return RobotModelError(f"base.{field}: {reason}", field=f"base.{field}", reason=reason)


@dataclass(frozen=True)
class WheelJoint:
    """A wheel joint as the URDF declares it, read before it is made fixed.

    Attributes
    ----------
    name, child : str
        The joint and its child link.
    axis : ndarray, shape (3,)
        Unit axis in the joint frame.
    velocity : float or None
        ``<limit velocity>``, rad/s.
    effort : float or None
        ``<limit effort>``, N m (the wheel motor's torque limit).
    """

    name: str
    child: str
    axis: np.ndarray
    velocity: float | None
    effort: float | None = None


def fix_wheel_joints(
    root: ET.Element, joints: dict[str, str], spec: DriveSpec, file: str, *, allow_fixed: bool
) -> tuple[WheelJoint, WheelJoint]:
    """Check the declared wheel joints and make them fixed joints of the URDF tree ``root``.

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The validated URDF (:func:`hocil.robot.check_urdf`); changed in place.
    joints : dict of str to str
        Joint name -> type; the wheels' entries become ``"fixed"``.
    spec : DriveSpec
    file : str
        The URDF (for messages).
    allow_fixed : bool
        Accept wheel joints that are already fixed (the built-in robot's URDF).

    Returns
    -------
    tuple of WheelJoint
        The left and the right wheel.

    Raises
    ------
    RobotModelError
        Naming ``base.wheel_joints[i]``: not a joint of the URDF, the same
        joint twice, or a joint type that cannot be a wheel.
    """
    if len(spec.wheel_joints) != 2:
        raise _fail(
            "wheel_joints",
            f"needs the left and the right wheel joint, got {plain(spec.wheel_joints)}",
        )
    if spec.wheel_joints[0] == spec.wheel_joints[1]:
        raise _fail(
            "wheel_joints[1]", f"names the left wheel's joint {plain(spec.wheel_joints[0])} again"
        )
    elements = {el.get("name"): el for el in root.findall("joint")}
    kinds = WHEEL_JOINT_TYPES + (("fixed",) if allow_fixed else ())
    out = []
    for i, name in enumerate(spec.wheel_joints):
        field = f"wheel_joints[{i}]"
        if name not in joints:
            shown = [j for j, k in joints.items() if k in WHEEL_JOINT_TYPES][:8]
            raise _fail(
                field,
                f"{plain(name)} is not a joint of {file}"
                + (f" (its continuous/revolute joints: {', '.join(shown)})" if shown else ""),
            )
        if joints[name] not in kinds:
            raise _fail(
                field,
                f"joint {plain(name)} of {file} is {joints[name]}; a wheel joint is "
                f"{' or '.join(WHEEL_JOINT_TYPES)}",
            )
        el = elements[name]
        axis_el = el.find("axis")
        xyz = axis_el.get("xyz") if axis_el is not None else None
        axis = np.array([float(v) for v in (xyz or "1 0 0").split()])  # URDF default: x
        limit = el.find("limit")
        velocity = float(limit.get("velocity", "0")) if limit is not None else 0.0
        effort = float(limit.get("effort", "0")) if limit is not None else 0.0
        child = el.find("child")
        assert child is not None  # check_urdf requires it
        out.append(
            WheelJoint(
                name,
                str(child.get("link")),
                axis / np.linalg.norm(axis),
                velocity if velocity > 0 else None,
                effort if 0 < effort < math.inf else None,
            )
        )
        el.set("type", "fixed")
        joints[name] = "fixed"
    return out[0], out[1]


def _wheel_cylinder(
    model: pin.Model, collision_model: pin.GeometryModel, link: str
) -> list[tuple[float, np.ndarray]]:
    """(radius, axis in the parent joint's frame) of each collision cylinder of ``link``."""
    fid = model.getFrameId(link)
    found = []
    for geom in collision_model.geometryObjects:
        if geom.parentFrame == fid and type(geom.geometry).__name__ == "Cylinder":
            found.append((float(geom.geometry.radius), np.asarray(geom.placement.rotation)[:, 2]))
    return found


def drive_geometry(
    model: pin.Model,
    collision_model: pin.GeometryModel,
    wheels: Sequence[WheelJoint],
    spec: DriveSpec,
    file: str,
) -> DriveGeometry:
    """The drive geometry of a planar-base model whose wheel joints are fixed, checked.

    Parameters
    ----------
    model : pinocchio.Model
        The kinematic model, planar joints ``(base_x, base_y, base_yaw)`` first;
        the root link hangs from ``base_yaw`` (joint 3).
    collision_model : pinocchio.GeometryModel
        Its collision geometry (the wheel cylinders).
    wheels : sequence of WheelJoint
        Left and right wheel (:func:`fix_wheel_joints`).
    spec : DriveSpec
    file : str
        The URDF (for messages).

    Returns
    -------
    DriveGeometry

    Raises
    ------
    RobotModelError
        Naming the field of the declaration (``base.wheel_joints[i]``,
        ``base.wheel_radius``, ``base.half_track``, ``base.mount_offset``) and
        the joint, for every check of the module docstring.
    """
    base_yaw = model.getJointId("base_yaw")
    position, axis_root = [], []
    for i, wheel in enumerate(wheels):
        field = f"wheel_joints[{i}]"
        frame = model.frames[model.getFrameId(wheel.name)]
        if frame.parentJoint != base_yaw:
            mover = str(model.names[frame.parentJoint])
            raise _fail(
                field,
                f"wheel joint {plain(wheel.name)} of {file} is moved by joint {plain(mover)}; "
                "a driving wheel must be rigidly attached to the root link",
            )
        rotation = np.asarray(frame.placement.rotation)
        a = rotation @ wheel.axis
        if abs(a[0]) > AXIS_TOLERANCE or abs(a[2]) > AXIS_TOLERANCE:
            raise _fail(
                field,
                f"wheel joint {plain(wheel.name)} of {file} turns about "
                f"({a[0]:.4g}, {a[1]:.4g}, {a[2]:.4g}) in the root link's frame; a "
                "differential drive's wheels turn about its y axis (the heading is its x axis)",
            )
        position.append(np.asarray(frame.placement.translation, dtype=float))
        axis_root.append(a)
    left, right = position
    for i, (p, side, sign) in enumerate(((left, "left", 1.0), (right, "right", -1.0))):
        if not sign * p[1] > 0:
            raise _fail(
                f"wheel_joints[{i}]",
                f"the {side} wheel's joint {plain(wheels[i].name)} is at y = {p[1]:.4g} m in the "
                f"root link's frame; wheel_joints lists the left (+y) wheel first",
            )
    for k, what in ((0, "x"), (2, "height")):
        if abs(left[k] - right[k]) > GEOMETRY_TOLERANCE:
            raise _fail(
                "wheel_joints",
                f"the wheels {plain(wheels[0].name)} and {plain(wheels[1].name)} are not on one "
                f"axle: {what} {left[k]:.4g} m and {right[k]:.4g} m",
            )
    if abs(left[1] + right[1]) > GEOMETRY_TOLERANCE:
        raise _fail(
            "wheel_joints",
            f"the wheels {plain(wheels[0].name)} (y = {left[1]:.4g} m) and "
            f"{plain(wheels[1].name)} (y = {right[1]:.4g} m) are not symmetric about the root "
            "link's x axis, on which the planning point P_M lies (Eq. 2.94)",
        )
    half_track = 0.5 * float(left[1] - right[1])
    mount_offset = -0.5 * float(left[0] + right[0]) + 0.0  # no -0.0
    height = 0.5 * float(left[2] + right[2])
    radius = spec.wheel_radius
    if radius is None:
        radii = []
        for i, wheel in enumerate(wheels):
            cylinders = [
                r
                for r, ax in _wheel_cylinder(model, collision_model, wheel.child)
                if abs(abs(float(ax @ axis_root[i])) - 1.0) <= AXIS_TOLERANCE
            ]
            if not cylinders:
                raise _fail(
                    "wheel_radius",
                    f"not given, and the wheel link {plain(wheel.child)} of {file} has no "
                    "collision cylinder about the wheel axis to take it from",
                )
            radii.append(max(cylinders))
        if abs(radii[0] - radii[1]) > GEOMETRY_TOLERANCE:
            raise _fail(
                "wheel_radius",
                f"not given, and the wheel cylinders of {plain(wheels[0].child)} and "
                f"{plain(wheels[1].child)} differ: {radii[0]:.4g} m and {radii[1]:.4g} m",
            )
        radius = 0.5 * (radii[0] + radii[1])
    if abs(height - radius) > GEOMETRY_TOLERANCE:
        raise _fail(
            "wheel_radius",
            f"the wheel centres ({plain(wheels[0].name)}, {plain(wheels[1].name)}) are "
            f"{height:.4g} m above the root link's origin, but the wheel radius is "
            f"{radius:.4g} m: the root link's origin must be on the floor (e.g. a "
            "base_footprint link), where the wheels touch it",
        )
    for name, given, derived in (
        ("half_track", spec.half_track, half_track),
        ("mount_offset", spec.mount_offset, mount_offset),
    ):
        if given is not None and abs(given - derived) > GEOMETRY_TOLERANCE:
            raise _fail(
                name,
                f"{given:g} m disagrees with the wheel joints of {file}, which give "
                f"{derived:.6g} m (tolerance {GEOMETRY_TOLERANCE:g} m)",
            )
    b = half_track if spec.half_track is None else float(spec.half_track)
    d = mount_offset if spec.mount_offset is None else float(spec.mount_offset)
    wheel_velocity = spec.wheel_velocity
    if wheel_velocity is None:
        limits = [w.velocity for w in wheels if w.velocity is not None]
        wheel_velocity = min(limits) if limits else DEFAULT_WHEEL_VELOCITY
    reach = DEFAULT_WHEEL_SHARE * radius * wheel_velocity
    efforts = [w.effort for w in wheels if w.effort is not None]
    return DriveGeometry(
        wheel_radius=float(radius),
        half_track=b,
        mount_offset=d,
        wheel_velocity_limit=float(wheel_velocity),
        wheel_joints=(wheels[0].name, wheels[1].name),
        wheel_links=(wheels[0].child, wheels[1].child),
        wheel_effort_limit=min(efforts) if efforts else None,
        linear_velocity=_given(spec.linear_velocity, min(DEFAULT_LINEAR_VELOCITY, reach)),
        angular_velocity=_given(spec.angular_velocity, min(DEFAULT_ANGULAR_VELOCITY, reach / b)),
        linear_acceleration=_given(spec.linear_acceleration, DEFAULT_LINEAR_ACCELERATION),
        angular_acceleration=_given(spec.angular_acceleration, DEFAULT_ANGULAR_ACCELERATION),
    )


def _given(value: float | None, default: float) -> float:
    return float(default if value is None else value)


def check_finite(spec: DriveSpec) -> None:
    """Refuse non-finite or non-positive numbers of a declaration built in code (not a world)."""
    for name in DRIVE_RANGES:
        value = getattr(spec, name)
        if value is None:
            continue
        low, high = DRIVE_RANGES[name]
        if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
            raise _fail(name, f"must be in [{low:g}, {high:g}], got {plain(value)}")
