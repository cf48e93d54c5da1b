"""Robot models: kinematics (Pinocchio) and collision geometry (coal) for planning.

A :class:`RobotModel` is built either from a built-in name (``mobile_iiwa``) or
from any URDF (+ optional SRDF) with a ``fixed``, ``planar`` (holonomic) or
``differential`` base. A mobile base is modelled, as in thesis Sec. 2.3.2, by
two prismatic joints and one revolute joint ``(base_x, base_y, base_yaw)`` in
front of the URDF's root link, so every configuration coordinate is one real
number and the planning space is a flat ``R^n`` (Eq. 2.80 for the mobile
iiwa). A differential drive's wheel joints become fixed joints of that model
and its geometry is read off the URDF (:mod:`hocil.drive`).

A URDF or SRDF is read through :func:`hocil.fields.read_text` (strict UTF-8,
no binary files) and validated element by element (:func:`check_urdf`,
:func:`check_srdf`) before Pinocchio parses the same text, so a malformed
file raises :class:`~hocil.errors.RobotFileError` naming the file, the
element and the value, never a parser's traceback or a silently dropped
element.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hocil.drive import DriveGeometry, DriveSpec, check_finite, drive_geometry, fix_wheel_joints
from hocil.errors import RobotFileError, RobotModelError, WorldFileError
from hocil.fields import plain, read_text
from hocil.robots import mobile_iiwa

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
BUILTIN_ROBOTS = ("mobile_iiwa",)
BASE_TYPES = ("fixed", "planar", "differential")
#: Base types with the planar joints ``BASE_JOINTS`` in front of the root link.
MOBILE_BASES = ("planar", "differential")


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
        ``"fixed"``, ``"planar"`` (holonomic) or ``"differential"``.
    drive : DriveSpec or None
        The wheels of a ``"differential"`` base (required for it, refused otherwise).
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
    drive: DriveSpec | None = None
    ee_frame: str | None = None
    package_dirs: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class Limits:
    """Per-coordinate kinematic limits, arrays of shape (n,), SI units (m, rad, s)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


# --------------------------------------------------------------------------- reading
#: Largest magnitude of a URDF/SRDF position, angle or joint limit (m or rad).
MAX_COORDINATE = 1.0e4
#: Largest geometry dimension (box side, radius, length), m.
MAX_DIMENSION = 1.0e4
#: Largest mass (kg), inertia (kg m^2), joint speed (m/s or rad/s) and effort (N or N m).
MAX_PHYSICAL = 1.0e9
#: Deepest element nesting of a URDF or SRDF (a URDF needs 5).
MAX_XML_DEPTH = 100
#: Most links, and most joints, of a URDF.
MAX_BODIES = 10_000
#: Joint types of the URDF specification.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: Joint types with exactly one coordinate (the only ones a RobotModel plans in).
SINGLE_COORDINATE_JOINTS = ("revolute", "prismatic")
#: Names the planar base adds; a URDF with ``base: planar`` must not use them.
PLANAR_LINKS = ("hocil_origin", "hocil_base_x", "hocil_base_y")

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")


class _Xml:
    """Validated reading of one URDF or SRDF: every error names the file and the element."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, where: str, reason: str) -> RobotFileError:
        return RobotFileError(self.file, where, reason)

    def name(self, el: ET.Element, where: str, attr: str = "name") -> str:
        """The required, non-empty attribute ``attr`` of ``el``."""
        value = el.get(attr)
        if value is None:
            raise self.fail(f"{where}.{attr}", "missing required attribute")
        if not value.strip():
            raise self.fail(f"{where}.{attr}", "must not be empty")
        return value

    def numbers(
        self,
        el: ET.Element | None,
        attr: str,
        where: str,
        count: int,
        default: Sequence[float] | None = None,
        *,
        positive: bool = False,
        nonneg: bool = False,
        bound: float = MAX_COORDINATE,
    ) -> list[float]:
        """``count`` finite numbers in ``[-bound, bound]`` from attribute ``attr`` of ``el``."""
        text = el.get(attr) if el is not None else None
        path = f"{where}.{attr}"
        if text is None:
            if default is None:
                raise self.fail(path, "missing required attribute")
            return list(default)
        tokens = text.split()
        if len(tokens) != count:
            what = "a number" if count == 1 else f"{count} numbers"
            raise self.fail(path, f"expected {what}, got {plain(text)}{_xacro_hint(text)}")
        values = []
        for token in tokens:
            if not _NUMBER.match(token):
                try:
                    value = float(token)
                except ValueError:
                    raise self.fail(
                        path, f"{plain(token)} is not a number{_xacro_hint(text)}"
                    ) from None
                if not math.isfinite(value):
                    raise self.fail(path, f"must be finite, got {plain(text)}")
                raise self.fail(path, f"{plain(token)} is not a plain decimal number")
            value = float(token)
            if not math.isfinite(value) or abs(value) > bound:
                raise self.fail(path, f"must be in [-{bound:g}, {bound:g}], got {token}")
            if positive and value <= 0:
                raise self.fail(path, f"must be positive, got {plain(text)}")
            if nonneg and value < 0:
                raise self.fail(path, f"must be non-negative, got {plain(text)}")
            values.append(value)
        return values

    def one(self, parent: ET.Element, tag: str, where: str, required: bool) -> ET.Element | None:
        """The single child ``<tag>`` of ``parent`` (None if absent and not required)."""
        found = parent.findall(tag)
        if len(found) > 1:
            raise self.fail(f"{where}.{tag}", f"given {len(found)} times; at most once")
        if not found:
            if required:
                raise self.fail(f"{where}.{tag}", "missing required element")
            return None
        return found[0]

    def parse(self, text: str, kind: str) -> ET.Element:
        """The ``<robot>`` root element of ``text`` (well-formed, bounded nesting)."""
        if not text.strip():
            raise self.fail("", f"the {kind} file is empty")
        if "<!ENTITY" in text:
            raise self.fail("", f"XML entity declarations are not allowed in a {kind}")
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            line, column = exc.position
            problem = str(exc).split(":")[0]
            raise self.fail(
                f"line {line}, column {column + 1}", f"not valid XML: {problem}"
            ) from None
        if root.tag != "robot":
            raise self.fail("", f"the root element is {_tag(root)}, expected <robot>")
        stack = [(root, 1)]
        while stack:
            el, depth = stack.pop()
            if depth > MAX_XML_DEPTH:
                raise self.fail(_tag(el), f"nested {depth} levels deep (at most {MAX_XML_DEPTH})")
            stack.extend((child, depth + 1) for child in el)
        return root


def _tag(el: ET.Element) -> str:
    """``<tag>`` of an element, for messages."""
    text = str(el.tag)
    return f"<{text if len(text) <= 40 else text[:35] + ' ...'}>"


def _xacro_hint(text: str) -> str:
    return (
        " (an unexpanded xacro expression? run xacro first)" if "${" in text or "$(" in text else ""
    )


@dataclass
class UrdfInfo:
    """A validated URDF (:func:`check_urdf`).

    Attributes
    ----------
    root : xml.etree.ElementTree.Element
        The ``<robot>`` element.
    links : list of str
        Link names, in file order.
    joints : dict of str to str
        Joint name -> joint type, in file order.
    root_link : str
        The one link that is no joint's child.
    meshes : dict of str to str
        Collision mesh file name -> the field that names it.
    """

    root: ET.Element
    links: list[str]
    joints: dict[str, str]
    root_link: str
    meshes: dict[str, str] = field(default_factory=dict)


def check_urdf(text: str, file: str) -> UrdfInfo:
    """Validate a URDF's text; every problem raises :class:`RobotFileError` naming the element.

    Checked: well-formed XML with a ``<robot name>`` root; every link and
    joint named, names unique (at most :data:`MAX_BODIES` of each); joint
    types of the URDF specification; exactly one ``<parent>`` and
    ``<child>`` per joint, naming existing links, one parent joint per link,
    a single root link and a tree (no cycle); ``origin`` (``xyz``, ``rpy``
    within :data:`MAX_COORDINATE`), non-zero ``axis``; a ``limit`` with
    ``lower <= upper`` (within :data:`MAX_COORDINATE`), ``effort`` and
    ``velocity`` (non-negative, within :data:`MAX_PHYSICAL`) for revolute
    and prismatic joints; ``mimic``, ``dynamics``,
    ``calibration`` and ``safety_controller`` numbers; ``inertial`` (mass
    >= 0 and the six inertia values); every ``visual`` and ``collision``
    with exactly one ``box`` (``size`` > 0), ``cylinder`` (``radius``,
    ``length`` > 0), ``sphere`` (``radius`` > 0) or ``mesh`` (``filename``;
    ``scale`` non-zero), dimensions within :data:`MAX_DIMENSION`. Numbers are
    plain decimals (no ``nan``, ``inf`` or unexpanded ``${...}``).

    Parameters
    ----------
    text : str
        The URDF.
    file : str
        Its path (for messages).

    Returns
    -------
    UrdfInfo
    """
    rd = _Xml(file)
    root = rd.parse(text, "URDF")
    rd.name(root, "robot")
    links: list[str] = []
    meshes: dict[str, str] = {}
    link_elements = root.findall("link")
    joint_elements = root.findall("joint")
    for tag, items in (("link", link_elements), ("joint", joint_elements)):
        if len(items) > MAX_BODIES:
            raise rd.fail("", f"has {len(items)} {tag}s (at most {MAX_BODIES})")
    if not link_elements:
        raise rd.fail("", "the URDF has no <link>")
    for i, lk in enumerate(link_elements):
        name = rd.name(lk, f"link[{i}]")
        if name in links:
            raise rd.fail(f"link[{name}]", "link name given twice")
        links.append(name)
        _check_link(rd, lk, f"link[{name}]", meshes)
    link_set = set(links)
    joints: dict[str, str] = {}
    parent_of: dict[str, str] = {}  # child link -> joint
    children: dict[str, list[str]] = {}
    for i, j in enumerate(joint_elements):
        name = rd.name(j, f"joint[{i}]")
        where = f"joint[{name}]"
        if name in joints:
            raise rd.fail(where, "joint name given twice")
        kind = rd.name(j, where, "type")
        if kind not in JOINT_TYPES:
            raise rd.fail(
                f"{where}.type",
                f"unknown joint type {plain(kind)}; known: {', '.join(JOINT_TYPES)}",
            )
        joints[name] = kind
        ends = []
        for tag in ("parent", "child"):
            el = rd.one(j, tag, where, required=True)
            assert el is not None
            link = rd.name(el, f"{where}.{tag}", "link")
            if link not in link_set:
                raise rd.fail(f"{where}.{tag}.link", f"names no link of the URDF: {plain(link)}")
            ends.append(link)
        parent, child = ends
        if parent == child:
            raise rd.fail(
                f"{where}.child.link", f"the joint connects link {plain(child)} to itself"
            )
        if child in parent_of:
            raise rd.fail(
                f"{where}.child.link",
                f"link {plain(child)} is already the child of joint {plain(parent_of[child])}",
            )
        parent_of[child] = name
        children.setdefault(parent, []).append(child)
        _check_joint(rd, j, where, kind)
    roots = [lk for lk in links if lk not in parent_of]
    if len(roots) != 1:
        shown = ", ".join(roots[:6]) + (", ..." if len(roots) > 6 else "")
        raise rd.fail(
            "",
            f"a URDF needs exactly one root link (a link that is no joint's child); "
            f"found {len(roots)}{': ' + shown if roots else ' (the joints form a cycle)'}",
        )
    reached = {roots[0]}
    pending = [roots[0]]
    while pending:
        for child in children.get(pending.pop(), []):
            if child not in reached:
                reached.add(child)
                pending.append(child)
    if len(reached) != len(links):
        lost = next(lk for lk in links if lk not in reached)
        raise rd.fail(
            f"joint[{parent_of[lost]}]",
            f"link {plain(lost)} is not connected to the root link {plain(roots[0])} "
            "(the joints form a cycle)",
        )
    return UrdfInfo(root, links, joints, roots[0], meshes)


def _check_origin(rd: _Xml, parent: ET.Element, where: str) -> None:
    origin = rd.one(parent, "origin", where, required=False)
    rd.numbers(origin, "xyz", f"{where}.origin", 3, (0.0, 0.0, 0.0))
    rd.numbers(origin, "rpy", f"{where}.origin", 3, (0.0, 0.0, 0.0))


def _check_link(rd: _Xml, lk: ET.Element, where: str, meshes: dict[str, str]) -> None:
    inertial = rd.one(lk, "inertial", where, required=False)
    if inertial is not None:
        w = f"{where}.inertial"
        _check_origin(rd, inertial, w)
        mass = rd.one(inertial, "mass", w, required=True)
        rd.numbers(mass, "value", f"{w}.mass", 1, nonneg=True, bound=MAX_PHYSICAL)
        inertia = rd.one(inertial, "inertia", w, required=True)
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            rd.numbers(inertia, key, f"{w}.inertia", 1, bound=MAX_PHYSICAL)
    for tag in ("visual", "collision"):
        for k, item in enumerate(lk.findall(tag)):
            w = f"{where}.{tag}[{k}]"
            _check_origin(rd, item, w)
            geometry = rd.one(item, "geometry", w, required=True)
            assert geometry is not None
            shapes = [g for g in geometry if isinstance(g.tag, str)]
            if len(shapes) != 1 or shapes[0].tag not in ("box", "cylinder", "sphere", "mesh"):
                got = ", ".join(_tag(g) for g in shapes) or "nothing"
                raise rd.fail(
                    f"{w}.geometry", f"needs one of <box>, <cylinder>, <sphere>, <mesh>; got {got}"
                )
            shape = shapes[0]
            g = f"{w}.geometry.{shape.tag}"
            dims = {"box": (("size", 3),), "cylinder": (("radius", 1), ("length", 1))}.get(
                shape.tag, (("radius", 1),) if shape.tag == "sphere" else ()
            )
            for attr, count in dims:
                rd.numbers(shape, attr, g, count, positive=True, bound=MAX_DIMENSION)
            if shape.tag == "mesh":
                filename = rd.name(shape, g, "filename")
                scale = rd.numbers(shape, "scale", g, 3, (1.0, 1.0, 1.0), bound=MAX_DIMENSION)
                if any(v == 0.0 for v in scale):
                    raise rd.fail(f"{g}.scale", f"must be non-zero, got {plain(scale)}")
                if tag == "collision":
                    meshes.setdefault(filename, f"{g}.filename")
            material = item.find("material")
            color = material.find("color") if material is not None else None
            if color is not None:
                rd.numbers(color, "rgba", f"{w}.material.color", 4, (1.0, 1.0, 1.0, 1.0))


def _check_joint(rd: _Xml, j: ET.Element, where: str, kind: str) -> None:
    _check_origin(rd, j, where)
    axis = rd.one(j, "axis", where, required=False)
    xyz = rd.numbers(axis, "xyz", f"{where}.axis", 3, (1.0, 0.0, 0.0))
    if kind in ("revolute", "continuous", "prismatic") and not any(xyz):
        raise rd.fail(f"{where}.axis.xyz", "must not be the zero vector")
    limit = rd.one(j, "limit", where, required=kind in SINGLE_COORDINATE_JOINTS)
    if limit is not None:
        w = f"{where}.limit"
        (lower,) = rd.numbers(limit, "lower", w, 1, (0.0,))
        (upper,) = rd.numbers(limit, "upper", w, 1, (0.0,))
        if kind in SINGLE_COORDINATE_JOINTS and lower > upper:
            raise rd.fail(f"{w}.upper", f"must be >= lower ({lower:g}), got {upper:g}")
        for attr in ("effort", "velocity"):  # required by the URDF parser for every joint type
            rd.numbers(limit, attr, w, 1, nonneg=True, bound=MAX_PHYSICAL)
    for tag, attrs in (
        ("mimic", ("multiplier", "offset")),
        ("dynamics", ("damping", "friction")),
        ("calibration", ("rising", "falling")),
        ("safety_controller", ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity")),
    ):
        el = rd.one(j, tag, where, required=False)
        for attr in attrs:
            rd.numbers(el, attr, f"{where}.{tag}", 1, (0.0,), bound=MAX_PHYSICAL)


def read_urdf(path: str | Path) -> tuple[str, UrdfInfo]:
    """Read a URDF file through :func:`hocil.fields.read_text` and :func:`check_urdf`.

    Returns
    -------
    text : str
        The file's text.
    info : UrdfInfo
        The validated URDF.

    Raises
    ------
    RobotFileError
        Naming the file and the element: a missing, unreadable, binary or
        non-UTF-8 file, or anything :func:`check_urdf` refuses.
    """
    text = _read_robot_file(path)
    return text, check_urdf(text, str(path))


def _read_robot_file(path: str | Path) -> str:
    try:
        return read_text(path)
    except WorldFileError as exc:  # read_text's errors, as the robot's
        raise RobotFileError(str(path), "", exc.reason) from None


def _inject_planar_base(info: UrdfInfo, file: str) -> str:
    """Insert the (base_x, base_y, base_yaw) joints in front of the URDF's root link."""
    root = info.root
    clash = [n for n in PLANAR_LINKS if n in info.links] + [
        j for j in BASE_JOINTS if j in info.joints
    ]
    if clash:
        raise RobotFileError(
            file, "", f"{plain(clash[0])} is a name the planar base adds; rename it in the URDF"
        )
    robot_root = info.root_link
    if robot_root == "world":
        # A URDF already anchored to "world" through a fixed joint: mount under its child.
        fixed = [
            j
            for j in root.findall("joint")
            if j.find("parent").get("link") == "world"  # type: ignore[union-attr]
        ]
        if len(fixed) != 1 or fixed[0].get("type") != "fixed":
            raise RobotFileError(
                file,
                "link[world]",
                "a planar base needs a URDF whose root is a single body "
                "(or one fixed joint from 'world' to it)",
            )
        robot_root = str(fixed[0].find("child").get("link"))  # type: ignore[union-attr]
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
    for name in PLANAR_LINKS:
        ET.SubElement(root, "link", name=name)
    for name, jtype, axis, parent, child, lo, hi in chain:
        j = ET.SubElement(root, "joint", name=name, type=jtype)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=str(child))
        ET.SubElement(j, "axis", xyz=axis)
        ET.SubElement(j, "limit", lower=str(lo), upper=str(hi), velocity="1", effort="1")
    return ET.tostring(root, encoding="unicode")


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
        How the base can move: ``"differential"`` (``mobile_iiwa``, or a URDF
        robot with a ``differential`` base: a differential drive whose point
        P_0 moves only along the heading, thesis Eqs. 2.91-2.95),
        ``"holonomic"`` (a URDF robot with ``base: planar``) or ``"fixed"``.
    drive : DriveGeometry or None
        Geometry of a differential-drive base (wheel radius, half track,
        mount offset d, wheel joints and speed limit), None otherwise.
    allowed_pairs : set of tuple of str
        Geometry pairs excluded from self-collision checking.
    named_configurations : dict of str to ndarray
        Named states (``zero``, ``nominal`` and those of the SRDF).
    ee_frame : str
        End-effector frame name.

    Raises
    ------
    RobotModelError
        On every failure: :class:`~hocil.errors.RobotFileError` (naming the
        file and the element) for a URDF or SRDF that cannot be read or that
        :func:`check_urdf` / :func:`check_srdf` refuse, a mesh that cannot be
        loaded, a joint with more than one coordinate or without a positive
        velocity limit, no movable joint; a plain ``RobotModelError`` for an
        unknown built-in name or base type or a missing end-effector frame,
        and one whose ``field`` is ``base.<field>`` for a differential drive
        the URDF does not fit (:func:`hocil.drive.drive_geometry`).
    """

    def __init__(self, spec: RobotSpec) -> None:
        source = (
            f"<built-in {spec.builtin}>"
            if spec.builtin is not None
            else str(spec.urdf)
            if spec.urdf is not None
            else "robot"
        )
        try:
            self._build(spec)
        except RobotModelError:
            raise
        except (RuntimeError, ValueError, ArithmeticError, LookupError, OSError) as exc:
            # Pinocchio or coal refused something the checks let through.
            raise RobotFileError(
                source, "", f"cannot build the robot model ({type(exc).__name__}: {exc})"
            ) from exc

    def _build(self, spec: RobotSpec) -> None:
        """The body of :meth:`__init__`; every refusal is a :class:`RobotModelError`."""
        self.spec = spec
        self._srdf_pairs: set[tuple[str, str]] | None = None
        srdf_states: dict[str, np.ndarray] = {}
        if spec.builtin is not None:
            if spec.builtin not in BUILTIN_ROBOTS:
                raise RobotModelError(
                    f"unknown built-in robot '{spec.builtin}'; known: {', '.join(BUILTIN_ROBOTS)}"
                )
            self.name = spec.builtin
            file = f"<built-in {spec.builtin}>"
            urdf_xml = mobile_iiwa.mobile_iiwa_urdf()
            info = check_urdf(urdf_xml, file)
            is_planar = True
            ee_default = "iiwa_flange"
            package_dirs: list[str] = []
            # The built-in's wheel joints are fixed already; its geometry goes
            # through the same derivation and checks as a URDF robot's.
            drive_spec: DriveSpec | None = DriveSpec(
                mobile_iiwa.WHEEL_JOINTS, wheel_velocity=mobile_iiwa.WHEEL_VELOCITY_LIMIT
            )
        else:
            if spec.urdf is None:
                raise RobotModelError("a robot needs a built-in name or a URDF path")
            if spec.base not in BASE_TYPES:
                raise RobotModelError(
                    f"unknown base type {plain(spec.base)}; use {', '.join(BASE_TYPES)}"
                )
            if (spec.base == "differential") != (spec.drive is not None):
                raise RobotModelError(
                    "a differential base needs its drive (the wheel joints), and only it takes one"
                )
            urdf_path = Path(spec.urdf)
            file = str(urdf_path)
            urdf_xml, info = read_urdf(urdf_path)
            is_planar = spec.base in MOBILE_BASES
            self.name = urdf_path.stem
            ee_default = None
            package_dirs = [str(p) for p in spec.package_dirs]
            package_dirs.append(str(urdf_path.parent))
            drive_spec = spec.drive
        wheels = None
        if drive_spec is not None:
            check_finite(drive_spec)
            # The wheels move the base; in the planning model they are fixed.
            wheels = fix_wheel_joints(
                info.root, info.joints, drive_spec, file, allow_fixed=spec.builtin is not None
            )
        if is_planar:
            urdf_xml = _inject_planar_base(info, file)
        multi = [
            (n, k) for n, k in info.joints.items() if k in ("continuous", "floating", "planar")
        ]
        if multi and drive_spec is not None and multi[0][1] == "continuous":
            reason = (
                f"joint {plain(multi[0][0])} of {file} is continuous but not one of the "
                "wheel_joints (other continuous joints are not supported)"
            )
            raise RobotModelError(
                f"base.wheel_joints: {reason}", field="base.wheel_joints", reason=reason
            )
        if multi:
            name, kind = multi[0]
            hint = (
                "a driving wheel's joint is declared in the base's wheel_joints"
                if kind == "continuous"
                else "a mobile base is declared with base: planar or differential"
            )
            raise RobotFileError(
                file,
                f"joint[{name}].type",
                f"{kind} joints are not supported (they have more than one coordinate in "
                f"Pinocchio); use revolute/prismatic joints ({hint})",
            )
        self.urdf_xml = urdf_xml
        self.is_planar = is_planar
        try:
            self.model = pin.buildModelFromXML(urdf_xml)
        except (RuntimeError, ValueError) as exc:
            raise RobotFileError(file, "", f"Pinocchio could not load the URDF: {exc}") from exc
        try:
            self.collision_model = pin.buildGeomFromUrdfString(
                self.model, urdf_xml, pin.GeometryType.COLLISION, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError) as exc:
            raise _mesh_error(file, info, str(exc)) from exc
        _check_collision_meshes(file, info, self.collision_model)
        # The planner treats every mobile base as holonomic (x, y, yaw joints);
        # the pipeline needs to know which bases cannot move sideways.
        self.drive: DriveGeometry | None = None
        if wheels is not None and drive_spec is not None:
            self.drive = drive_geometry(self.model, self.collision_model, wheels, drive_spec, file)
        self.base_motion = (
            "differential" if self.drive is not None else "holonomic" if is_planar else "fixed"
        )
        if spec.builtin == "mobile_iiwa":
            self._swap_in_capsules(mobile_iiwa.capsule_links())
        if self.model.nq != self.model.nv:
            raise RobotFileError(
                file,
                "",
                "joints with more than one coordinate (continuous, floating, planar in the "
                "URDF) are not supported; use revolute/prismatic joints and base: planar",
            )
        if self.model.nq == 0:
            raise RobotFileError(file, "", "the URDF has no movable (revolute or prismatic) joint")
        self.data = self.model.createData()
        self.joint_names = tuple(self.model.names[1:])
        if is_planar and self.joint_names[:3] != BASE_JOINTS:
            raise RobotModelError("internal error: planar joints are not first in the model")
        self.n = self.model.nq
        if spec.ee_frame is not None and (not isinstance(spec.ee_frame, str) or not spec.ee_frame):
            raise RobotModelError(
                f"the end-effector frame must be a frame name, got {plain(spec.ee_frame)}"
            )
        self.ee_frame = spec.ee_frame or ee_default or self.model.frames[-1].name
        if not self.model.existFrame(self.ee_frame):
            raise RobotModelError(
                f"end-effector frame '{self.ee_frame}' is not in the URDF "
                f"(frames: {', '.join(f.name for f in self.model.frames[:12])}, ...)"
            )
        self.ee_frame_id = self.model.getFrameId(self.ee_frame)
        self.limits = self._default_limits(file)
        self.named_configurations: dict[str, np.ndarray] = {
            "zero": np.zeros(self.n),
        }
        if spec.builtin == "mobile_iiwa":
            q = np.zeros(self.n)
            q[3:] = mobile_iiwa.nominal_configuration()
            self.named_configurations["nominal"] = q
        if spec.srdf is not None:
            srdf_states, self._srdf_pairs = self._read_srdf(Path(spec.srdf), info)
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
    def _default_limits(self, file: str) -> Limits:
        lower = np.array(self.model.lowerPositionLimit, dtype=float)
        upper = np.array(self.model.upperPositionLimit, dtype=float)
        vel = np.array(self.model.velocityLimit, dtype=float)
        acc = np.full(self.n, mobile_iiwa.ARM_ACCELERATION_LIMIT)
        if self.drive is not None:
            vel[:2] = self.drive.linear_velocity
            vel[2] = self.drive.angular_velocity
            acc[:2] = self.drive.linear_acceleration
            acc[2] = self.drive.angular_acceleration
        elif self.is_planar:
            vel[:2] = mobile_iiwa.BASE_LINEAR_VELOCITY
            vel[2] = mobile_iiwa.BASE_ANGULAR_VELOCITY
            acc[:2] = mobile_iiwa.BASE_LINEAR_ACCELERATION
            acc[2] = mobile_iiwa.BASE_ANGULAR_ACCELERATION
        bad = [i for i in range(self.n) if not vel[i] > 0]
        if bad:
            names = [str(self.model.names[i + 1]) for i in bad]
            raise RobotFileError(
                file,
                f"joint[{names[0]}].limit.velocity",
                f"must be positive for a movable joint, got {plain(float(vel[bad[0]]))}"
                + (f" (also: {', '.join(names[1:])})" if len(names) > 1 else ""),
            )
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
    def _read_srdf(
        self, srdf: Path, info: UrdfInfo
    ) -> tuple[dict[str, np.ndarray], set[tuple[str, str]]]:
        """Named states and disabled collision pairs of an SRDF (:func:`check_srdf`)."""
        return check_srdf(_read_robot_file(srdf), str(srdf), info, self.joint_names)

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


def check_srdf(
    text: str, file: str, info: UrdfInfo, coordinates: Sequence[str]
) -> tuple[dict[str, np.ndarray], set[tuple[str, str]]]:
    """The named states and disabled collision pairs of an SRDF, validated against its URDF.

    Read: every ``<group_state name>`` (its ``<joint name value>``
    entries) and every ``<disable_collisions link1 link2>``; the other
    elements are ignored. A state's joint must be a joint of the URDF or a
    ``<virtual_joint>`` of the SRDF or ``root_joint`` (Pinocchio's name of a
    floating base; skipped, as is a joint that is not a
    configuration coordinate: fixed or locked) and its value a plain number
    within :data:`MAX_COORDINATE`; a pair's links must be links of the URDF.
    Coordinates a state leaves out are 0.

    Parameters
    ----------
    text : str
        The SRDF.
    file : str
        Its path (for messages).
    info : UrdfInfo
        The validated URDF it describes.
    coordinates : sequence of str
        The model's configuration coordinates, in order.

    Returns
    -------
    states : dict of str to ndarray
        State name -> configuration, shape (n,).
    pairs : set of tuple of str
        Sorted link pairs.

    Raises
    ------
    RobotFileError
        Naming the file and the element.
    """
    rd = _Xml(file)
    root = rd.parse(text, "SRDF")
    links = set(info.links)
    pairs: set[tuple[str, str]] = set()
    for i, el in enumerate(root.findall("disable_collisions")):
        where = f"disable_collisions[{i}]"
        a, b = (rd.name(el, where, attr) for attr in ("link1", "link2"))
        for attr, link in (("link1", a), ("link2", b)):
            if link not in links:
                raise rd.fail(f"{where}.{attr}", f"names no link of the URDF: {plain(link)}")
        pairs.add((a, b) if a <= b else (b, a))
    index = {name: i for i, name in enumerate(coordinates)}
    # Pinocchio names a floating base "root_joint"; SRDFs written for it list it.
    virtual = {el.get("name") for el in root.findall("virtual_joint")} | {"root_joint"}
    states: dict[str, np.ndarray] = {}
    for i, gs in enumerate(root.findall("group_state")):
        state = rd.name(gs, f"group_state[{i}]")
        where = f"group_state[{state}]"
        q = np.zeros(len(coordinates))
        for k, js in enumerate(gs.findall("joint")):
            name = rd.name(js, f"{where}.joint[{k}]")
            jwhere = f"{where}.joint[{name}]"
            if name in virtual:
                continue
            if name not in info.joints:
                raise rd.fail(f"{jwhere}.name", f"names no joint of the URDF: {plain(name)}")
            if name in index:
                (q[index[name]],) = rd.numbers(js, "value", jwhere, 1)
            else:  # a fixed or locked joint: its value must still be numbers
                count = len((js.get("value") or "0").split())
                rd.numbers(js, "value", jwhere, count, (0.0,))
        states[state] = q
    return states, pairs


def _check_collision_meshes(file: str, info: UrdfInfo, collision_model: pin.GeometryModel) -> None:
    """Refuse collision meshes coal loaded but cannot use: no triangles, NaN or huge vertices.

    Pinocchio loads them through coal's loader (any format assimp reads), so the
    check is on the loaded BVH rather than on the file (:mod:`hocil.meshes` reads STL/OBJ).
    """
    for geom in collision_model.geometryObjects:
        shape = geom.geometry
        if not geom.meshPath or not hasattr(shape, "vertices"):
            continue  # a primitive
        problem = ""
        if getattr(shape, "num_tris", 1) == 0:
            problem = "has no triangles"
        else:
            vertices = np.asarray(shape.vertices(), dtype=float)
            scaled = vertices * np.asarray(geom.meshScale, dtype=float)
            if vertices.size == 0:
                problem = "has no vertices"
            elif not np.isfinite(scaled).all():
                problem = "has vertices that are NaN or infinite"
            elif float(np.abs(scaled).max()) > MAX_COORDINATE:
                problem = f"has vertices beyond {MAX_COORDINATE:g} m once scaled"
        if problem:
            raise _mesh_error(file, info, f"{geom.meshPath} {problem}")


def _mesh_error(file: str, info: UrdfInfo, message: str) -> RobotFileError:
    """A mesh-loading failure of Pinocchio or coal, naming the mesh's field when it can."""
    text = " ".join(message.split())
    if "message:" in text:  # coal: "From file: ... message: Could not load resource X ..."
        text = text.split("message:", 1)[1].strip()
    field_name = ""
    for filename, where in info.meshes.items():
        if filename in message or Path(filename).name in message:
            field_name = where
            break
    return RobotFileError(file, field_name, f"cannot load a collision mesh: {text}")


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
