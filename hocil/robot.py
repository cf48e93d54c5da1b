"""Robot models: kinematics (Pinocchio) and collision geometry (coal) for planning.

A :class:`RobotModel` is built either from a built-in name (``mobile_iiwa``) or
from any URDF (+ optional SRDF) with a ``fixed`` or ``planar`` base. A planar
base is modelled, as in thesis Sec. 2.3.2, by two prismatic joints and one
revolute joint ``(base_x, base_y, base_yaw)`` in front of the URDF's root link,
so every configuration coordinate is one real number and the planning space
is a flat ``R^n`` (Eq. 2.80 for the mobile iiwa).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError
from hocil.robots import mobile_iiwa

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
BUILTIN_ROBOTS = ("mobile_iiwa",)
BASE_TYPES = ("fixed", "planar")


@dataclass
class RobotSpec:
    """How to build a robot; this is the ``robot`` section of a world file.

    Attributes
    ----------
    builtin : str or None
        Name of a built-in robot (see :data:`BUILTIN_ROBOTS`).
    urdf, srdf : Path or None
        URDF file and optional SRDF (allowed-collision set, named states).
    base : str
        ``"fixed"`` or ``"planar"``.
    ee_frame : str or None
        End-effector frame; defaults to the built-in robot's flange, or the
        last frame of the URDF.
    package_dirs : list of Path
        Folders that resolve ``package://`` mesh URIs.
    """

    builtin: str | None = None
    urdf: Path | None = None
    srdf: Path | None = None
    base: str = "fixed"
    ee_frame: str | None = None
    package_dirs: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class Limits:
    """Per-coordinate kinematic limits, arrays of shape (n,), SI units (m, rad, s)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _inject_planar_base(urdf_xml: str, root_name_hint: str | None = None) -> str:
    """Insert the (base_x, base_y, base_yaw) joints in front of the URDF's root link."""
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise RobotModelError(f"URDF is not valid XML: {exc}") from exc
    links = [lk.get("name") for lk in root.findall("link")]
    children = {j.find("child").get("link") for j in root.findall("joint")}  # type: ignore[union-attr]
    roots = [lk for lk in links if lk not in children]
    if len(roots) != 1:
        raise RobotModelError(f"URDF must have exactly one root link, found {roots}")
    robot_root = roots[0]
    if robot_root == "world":
        # A URDF already anchored to "world" through a fixed joint: mount under its child.
        fixed = [j for j in root.findall("joint") if j.find("parent").get("link") == "world"]  # type: ignore[union-attr]
        if len(fixed) != 1 or fixed[0].get("type") != "fixed":
            raise RobotModelError("a planar base needs a URDF whose root is a single body")
        robot_root = fixed[0].find("child").get("link")  # type: ignore[union-attr]
        root.remove(fixed[0])
        for lk in root.findall("link"):
            if lk.get("name") == "world":
                root.remove(lk)
    big = 1.0e3
    chain = [
        ("base_x", "prismatic", "1 0 0", "hocil_origin", "hocil_base_x", -big, big),
        ("base_y", "prismatic", "0 1 0", "hocil_base_x", "hocil_base_y", -big, big),
        ("base_yaw", "revolute", "0 0 1", "hocil_base_y", robot_root, -math.pi, math.pi),
    ]
    for name in ("hocil_origin", "hocil_base_x", "hocil_base_y"):
        ET.SubElement(root, "link", name=name)
    for name, jtype, axis, parent, child, lo, hi in chain:
        j = ET.SubElement(root, "joint", name=name, type=jtype)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=str(child))
        ET.SubElement(j, "axis", xyz=axis)
        ET.SubElement(j, "limit", lower=str(lo), upper=str(hi), velocity="1", effort="1")
    return ET.tostring(root, encoding="unicode")


def _check_urdf_links_unique(urdf_xml: str) -> None:
    root = ET.fromstring(urdf_xml)
    names = [lk.get("name") for lk in root.findall("link")]
    if len(names) != len(set(names)):
        raise RobotModelError("URDF has duplicate link names")


class RobotModel:
    """Kinematic and collision model of one robot.

    Attributes
    ----------
    name : str
        Robot name.
    model : pinocchio.Model
        Kinematic model; every joint has one coordinate (nq == nv).
    collision_model : pinocchio.GeometryModel
        Robot collision geometry only (obstacles are added by the checker).
    joint_names : tuple of str
        Names of the configuration coordinates, in order, shape (n,).
    limits : Limits
        Position, velocity and acceleration limits, shape (n,) each.
    is_planar : bool
        True if the first three coordinates are ``(base_x, base_y, base_yaw)``.
    base_motion : str
        How the base can move: ``"differential"`` (``mobile_iiwa``: a
        differential drive whose point P_0 moves only along the heading,
        thesis Eqs. 2.91-2.95), ``"holonomic"`` (a URDF robot with
        ``base: planar``) or ``"fixed"``.
    drive : BaseParameters or None
        Geometry of a differential-drive base (wheel radius, half track,
        mount offset d), None otherwise.
    allowed_pairs : set of tuple of str
        Geometry pairs excluded from self-collision checking.
    named_configurations : dict of str to ndarray
        Named states (``zero``, ``nominal`` and those of the SRDF).
    ee_frame : str
        End-effector frame name.
    """

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self._srdf_pairs: set[tuple[str, str]] | None = None
        srdf_states: dict[str, np.ndarray] = {}
        if spec.builtin is not None:
            if spec.builtin not in BUILTIN_ROBOTS:
                raise RobotModelError(
                    f"unknown built-in robot '{spec.builtin}'; known: {', '.join(BUILTIN_ROBOTS)}"
                )
            self.name = spec.builtin
            urdf_xml = mobile_iiwa.mobile_iiwa_urdf()
            is_planar = True
            ee_default = "iiwa_flange"
            package_dirs: list[str] = []
        else:
            if spec.urdf is None:
                raise RobotModelError("a robot needs a built-in name or a URDF path")
            if not spec.urdf.is_file():
                raise RobotModelError(f"URDF file not found: {spec.urdf}")
            urdf_xml = spec.urdf.read_text()
            if spec.base not in BASE_TYPES:
                raise RobotModelError(f"unknown base type '{spec.base}'; use fixed or planar")
            is_planar = spec.base == "planar"
            self.name = spec.urdf.stem
            ee_default = None
            package_dirs = [str(p) for p in spec.package_dirs]
            package_dirs.append(str(spec.urdf.parent))
        if is_planar:
            urdf_xml = _inject_planar_base(urdf_xml)
        _check_urdf_links_unique(urdf_xml)
        self.urdf_xml = urdf_xml
        self.is_planar = is_planar
        # The planner treats every planar base as holonomic (x, y, yaw joints);
        # the pipeline needs to know which bases cannot move sideways.
        self.drive: mobile_iiwa.BaseParameters | None = (
            mobile_iiwa.BASE_PARAMETERS if spec.builtin == "mobile_iiwa" else None
        )
        self.base_motion = (
            "differential" if self.drive is not None else "holonomic" if is_planar else "fixed"
        )
        try:
            self.model = pin.buildModelFromXML(urdf_xml)
            self.collision_model = pin.buildGeomFromUrdfString(
                self.model, urdf_xml, pin.GeometryType.COLLISION, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(f"Pinocchio could not load the URDF: {exc}") from exc
        if spec.builtin == "mobile_iiwa":
            self._swap_in_capsules(mobile_iiwa.capsule_links())
        if self.model.nq != self.model.nv:
            raise RobotModelError(
                "joints with more than one coordinate (continuous, floating, planar in the "
                "URDF) are not supported; use revolute/prismatic joints and base: planar"
            )
        self.data = self.model.createData()
        self.joint_names = tuple(self.model.names[1:])
        if is_planar and self.joint_names[:3] != BASE_JOINTS:
            raise RobotModelError("internal error: planar joints are not first in the model")
        self.n = self.model.nq
        self.ee_frame = spec.ee_frame or ee_default or self.model.frames[-1].name
        if not self.model.existFrame(self.ee_frame):
            raise RobotModelError(
                f"end-effector frame '{self.ee_frame}' is not in the URDF "
                f"(frames: {', '.join(f.name for f in self.model.frames[:12])}, ...)"
            )
        self.ee_frame_id = self.model.getFrameId(self.ee_frame)
        self.limits = self._default_limits()
        self.named_configurations: dict[str, np.ndarray] = {
            "zero": np.zeros(self.n),
        }
        if spec.builtin == "mobile_iiwa":
            q = np.zeros(self.n)
            q[3:] = mobile_iiwa.nominal_configuration()
            self.named_configurations["nominal"] = q
        if spec.srdf is not None:
            if not spec.srdf.is_file():
                raise RobotModelError(f"SRDF file not found: {spec.srdf}")
            srdf_states, self._srdf_pairs = self._read_srdf(spec.srdf)
            self.named_configurations.update(srdf_states)
        if "nominal" not in self.named_configurations:
            self.named_configurations["nominal"] = next(
                iter(srdf_states.values()), self.clip(np.zeros(self.n))
            )
        self.robot_geometry_names = tuple(g.name for g in self.collision_model.geometryObjects)
        self.allowed_pairs = self._allowed_pairs()

    def _swap_in_capsules(self, capsules: dict[str, tuple[float, float]]) -> None:
        import coal

        for geom in self.collision_model.geometryObjects:
            link = str(self.model.frames[geom.parentFrame].name)
            if link in capsules:
                radius, length = capsules[link]
                geom.geometry = coal.Capsule(radius, length)

    # ------------------------------------------------------------------ limits
    def _default_limits(self) -> Limits:
        lower = np.array(self.model.lowerPositionLimit, dtype=float)
        upper = np.array(self.model.upperPositionLimit, dtype=float)
        vel = np.array(self.model.velocityLimit, dtype=float)
        acc = np.full(self.n, mobile_iiwa.ARM_ACCELERATION_LIMIT)
        if self.is_planar:
            vel[:2] = mobile_iiwa.BASE_LINEAR_VELOCITY
            vel[2] = mobile_iiwa.BASE_ANGULAR_VELOCITY
            acc[:2] = mobile_iiwa.BASE_LINEAR_ACCELERATION
            acc[2] = mobile_iiwa.BASE_ANGULAR_ACCELERATION
        bad = [self.model.names[i + 1] for i in range(self.n) if not vel[i] > 0]
        if bad:
            raise RobotModelError(f"joints without a positive velocity limit: {', '.join(bad)}")
        return Limits(lower, upper, vel, acc)

    def set_base_bounds(self, x: Sequence[float], y: Sequence[float]) -> None:
        """Bound the planar base position to the box ``x × y`` (m)."""
        if not self.is_planar:
            raise RobotModelError("set_base_bounds needs a planar base")
        lo, hi = self.limits.lower.copy(), self.limits.upper.copy()
        lo[0], hi[0] = x
        lo[1], hi[1] = y
        self.limits = Limits(lo, hi, self.limits.velocity, self.limits.acceleration)
        self.model.lowerPositionLimit = lo
        self.model.upperPositionLimit = hi

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> list[str]:
        """Names of the coordinates of ``q`` outside the position limits."""
        lo, hi = self.limits.lower, self.limits.upper
        return [
            f"{self.joint_names[i]}={q[i]:.4g} not in [{lo[i]:.4g}, {hi[i]:.4g}]"
            for i in range(self.n)
            if not (lo[i] - tol <= q[i] <= hi[i] + tol)
        ]

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clip ``q`` to the position limits."""
        return np.clip(q, self.limits.lower, self.limits.upper)

    # ----------------------------------------------------------- kinematics
    def ee_pose(self, q: np.ndarray) -> pin.SE3:
        """World pose of the end-effector frame at configuration ``q`` (shape (n,))."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.ee_frame_id].copy()

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """World position of the end-effector, shape (3,), m."""
        return np.array(self.ee_pose(q).translation)

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """End-effector Jacobian in LOCAL_WORLD_ALIGNED, shape (6, n)."""
        q = np.asarray(q, dtype=float)
        return np.array(
            pin.computeFrameJacobian(
                self.model, self.data, q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED
            )
        )

    def base_position(self, q: np.ndarray) -> np.ndarray:
        """Planar base position (x, y), or the fixed base origin's (x, y)."""
        if self.is_planar:
            return np.asarray(q[:2], dtype=float)
        return np.zeros(2)

    # ------------------------------------------------------------ collisions
    def _read_srdf(self, srdf: Path) -> tuple[dict[str, np.ndarray], set[tuple[str, str]]]:
        try:
            root = ET.parse(srdf).getroot()
        except ET.ParseError as exc:
            raise RobotModelError(f"SRDF {srdf} is not valid XML: {exc}") from exc
        link_pairs = {
            tuple(sorted((e.get("link1", ""), e.get("link2", ""))))
            for e in root.findall("disable_collisions")
        }
        states: dict[str, np.ndarray] = {}
        for gs in root.findall("group_state"):
            q = self.named_configurations.get("zero", np.zeros(self.n)).copy()
            for js in gs.findall("joint"):
                name = js.get("name")
                if name in self.joint_names:
                    q[self.joint_names.index(name)] = float(js.get("value", "0"))
            states[gs.get("name", "unnamed")] = q
        return states, link_pairs  # type: ignore[return-value]

    def _geometry_link(self, geom: pin.GeometryObject) -> str:
        return str(self.model.frames[geom.parentFrame].name)

    def _allowed_pairs(self) -> set[tuple[str, str]]:
        """Pairs excluded from self-collision checking.

        Adjacent bodies (same joint, or parent and child joints) always; then the
        SRDF's ``disable_collisions`` if an SRDF is given, otherwise every pair
        that touches in the nominal configuration.
        """
        geoms = list(self.collision_model.geometryObjects)
        parents = self.model.parents
        allowed: set[tuple[str, str]] = set()
        for i, ga in enumerate(geoms):
            for gb in geoms[i + 1 :]:
                ja, jb = ga.parentJoint, gb.parentJoint
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    allowed.add(_pair(ga.name, gb.name))
                elif self._srdf_pairs is not None:
                    links = tuple(sorted((self._geometry_link(ga), self._geometry_link(gb))))
                    if links in self._srdf_pairs:
                        allowed.add(_pair(ga.name, gb.name))
        if self._srdf_pairs is None:
            import coal

            q = self.named_configurations["nominal"]
            gdata = pin.GeometryData(self.collision_model)
            pin.updateGeometryPlacements(self.model, self.data, self.collision_model, gdata, q)
            req, res = coal.CollisionRequest(), coal.CollisionResult()
            for i, ga in enumerate(geoms):
                for j in range(i + 1, len(geoms)):
                    gb = geoms[j]
                    if _pair(ga.name, gb.name) in allowed:
                        continue
                    res.clear()
                    if coal.collide(ga.geometry, gdata.oMg[i], gb.geometry, gdata.oMg[j], req, res):
                        allowed.add(_pair(ga.name, gb.name))
        return allowed


def _pair(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


def example_robot_data_dir() -> Path | None:
    """The ``robots`` folder of the example-robot-data package, if installed."""
    import sysconfig

    candidates = [Path(sysconfig.get_paths()["purelib"])]
    candidates += [Path(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    for base in candidates:
        d = base / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    return None
