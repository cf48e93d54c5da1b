"""MoveIt planning scenes and motion plan requests (the MotionBenchMaker format).

MotionBenchMaker publishes each problem as a ``sceneNNNN.yaml`` (a
``moveit_msgs/PlanningScene``) and a ``requestNNNN.yaml`` (a
``moveit_msgs/MotionPlanRequest``). :func:`load_moveit_problem` turns such a
pair into a :class:`~hocil.world.World` for a URDF/SRDF robot, so every
tool that plans a world file plans it too.

What is read
------------
Scene:

* ``world.collision_objects[]``: ``header.frame_id``, ``id``, an optional
  object ``pose`` (newer MoveIt), ``primitives[]`` with ``primitive_poses[]``
  and ``meshes[]`` with ``mesh_poses[]``. Primitives are ``box`` (dimensions
  ``[x, y, z]``), ``sphere`` (``[radius]``) and ``cylinder`` (``[height,
  radius]``, along the local z axis); ``type`` is the name or the
  ``shape_msgs/SolidPrimitive`` code (1 box, 2 sphere, 3 cylinder). A mesh is
  inline (``vertices`` + ``triangles``) or a ``resource`` file (``package://``,
  ``file://``, absolute or relative to the scene) with ``dimensions`` as its
  scale. ``operation`` must be ADD or APPEND (0/2 or the names).
* Poses in either YAML form: ``position: [x, y, z]`` or ``{x:, y:, z:}``, and
  ``orientation: [x, y, z, w]`` or ``{x:, y:, z:, w:}`` (ROS order, w last).
* Frames: ``""``, ``world`` and the robot's root link are the model origin; a
  ``fixed_frame_transforms`` entry or a robot frame that does not move with a
  joint defines another one.
* ``allowed_collision_matrix``: ``entry_names`` with ``entry_values`` (rows
  of booleans, or ``{enabled: [...]}`` entries) and the default entries.
  Allowed robot-robot pairs are excluded from self-collision checking, and
  allowed robot-object pairs become the world's ``allowed_contacts``, which
  the collision checker skips (a default entry allows a link or an object
  with everything).

Request:

* ``start_state.joint_state`` (``name`` and ``position`` lists; the scene's
  ``robot_state`` fills joints the request leaves out);
* ``goal_constraints[0].joint_constraints[]`` (``joint_name``, ``position``;
  tolerances are ignored: the goal is the exact configuration). Further goal
  alternatives are ignored; position and orientation constraints are refused.

The planned joints are those of the goal constraints. Every other movable
joint of the URDF is locked at its start value (or that of the joint it
mimics) by turning it into a fixed joint of a generated URDF, so the Panda of
example-robot-data plans in ``panda_joint1..7`` with its fingers fixed, as
MoveIt's ``panda_arm`` group does.

Generated files (the locked URDF, inline meshes) go to a cache folder keyed by
their content (:func:`cache_dir`), so every process that loads the same
problem reads the same files.

Errors
------
Every file is read through :func:`hocil.fields.read_yaml` (strict UTF-8,
bounded YAML, duplicate keys refused); the URDF and SRDF through
:func:`hocil.robot.read_urdf` and :class:`~hocil.robot.RobotModel`. A
malformed file raises :class:`~hocil.errors.SceneFileError` naming the file
and the field (a malformed URDF or SRDF: naming ``robot.yaml``'s ``urdf``
and, in the message, the robot file and its element). Numbers are finite
and bounded: positions, vertices and joint positions within
:data:`MAX_COORDINATE` (m or rad), dimensions and mesh scales in
``(0, MAX_DIMENSION]``, quaternion components within :data:`MAX_COORDINATE`
with a norm within 1e-3 of 1; an optional section (``world``, ``header``,
``robot_state``, ``planner``, ...) that is present must have the right type
(``null`` means absent). A start or goal outside the joint limits or in
collision is not a format error: the World is built and the caller's
validation reports it.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from copy import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hocil.errors import RobotModelError, SceneFileError
from hocil.fields import FieldReader, plain, read_yaml
from hocil.io import atomic_write
from hocil.robot import RobotModel, RobotSpec, UrdfInfo, example_robot_data_dir, read_urdf
from hocil.world import Obstacle, PlannerSettings, Query, TimingSettings, World

log = logging.getLogger(__name__)

#: Codes of ``shape_msgs/SolidPrimitive.type``.
PRIMITIVE_CODES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone"}
#: Number of dimensions of each supported primitive.
PRIMITIVE_DIMENSIONS = {"box": 3, "sphere": 1, "cylinder": 2}
#: ``moveit_msgs/CollisionObject.operation`` values that add an object.
ADD_OPERATIONS = {0: "add", 2: "append"}
ROOT_FRAMES = ("", "world", "/world")
#: Largest magnitude of a position, vertex coordinate or joint position (m or rad).
MAX_COORDINATE = 1.0e4
#: Largest dimension of a primitive and largest mesh scale (m, or a factor).
MAX_DIMENSION = 1.0e4
#: Bounds of the ``planner`` settings of ``robot.yaml``: (low, high), inclusive.
PLANNER_BOUNDS = {
    "motion_resolution": (1e-6, 10.0),  # rad
    "clearance": (0.0, 1.0),  # m
    "range": (1e-6, 1e4),  # rad
}


def cache_dir() -> Path:
    """Folder of generated files (``$HOCIL_CACHE``, else ``<tmp>/hocil-cache``)."""
    return Path(os.environ.get("HOCIL_CACHE") or Path(tempfile.gettempdir()) / "hocil-cache")


def write_cached(stem: str, suffix: str, content: str) -> Path:
    """Write ``content`` to a content-addressed cache file (atomically) and return its path."""
    digest = hashlib.sha256(content.encode()).hexdigest()[:16]
    path = cache_dir() / f"{stem}-{digest}{suffix}"
    if not path.is_file():
        atomic_write(path, content, fsync=False)
    return path


# --------------------------------------------------------------------------- robot


@dataclass(frozen=True)
class RobotConfig:
    """The robot and planner settings for MoveIt problems (a folder's ``robot.yaml``).

    Attributes
    ----------
    urdf, srdf : str
        Paths; ``$EXAMPLE_ROBOT_DATA`` expands to example-robot-data's
        ``robots`` folder, relative paths are relative to ``robot.yaml``.
    package_dirs : tuple of str
        Folders that resolve ``package://`` URIs (meshes of the URDF and of
        scene objects); example-robot-data's share folder is always added.
    motion_resolution : float
        Edge-check resolution of every planner, rad.
    clearance : float
        Safety margin of the collision checker, m.
    range : float or None
        Planner range (maximal edge length); None keeps the planners' default.
    source : str
        Where the settings came from (for reports).
    """

    urdf: str = "$EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf"
    srdf: str | None = "$EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf"
    package_dirs: tuple[str, ...] = ()
    motion_resolution: float = 0.02
    clearance: float = 0.002
    range: float | None = None
    source: str = "default (Panda of example-robot-data)"

    def resolve(self, path: str) -> Path:
        """Expand ``$EXAMPLE_ROBOT_DATA`` in ``path``."""
        if "$EXAMPLE_ROBOT_DATA" in path:
            erd = example_robot_data_dir()
            if erd is None:
                raise SceneFileError(
                    self.source, "urdf", "needs example-robot-data, which is not installed"
                )
            path = path.replace("$EXAMPLE_ROBOT_DATA", str(erd))
        return Path(path)

    def all_package_dirs(self) -> list[Path]:
        """``package_dirs`` plus example-robot-data's share folder."""
        dirs = [Path(d) for d in self.package_dirs]
        erd = example_robot_data_dir()
        if erd is not None:
            dirs.append(erd.parent.parent)
        return dirs


#: The default robot: MotionBenchMaker's Panda joint names match example-robot-data's.
PANDA = RobotConfig()

_ROBOT_KEYS = ("urdf", "srdf", "package_dirs", "planner")
_ROBOT_PLANNER_KEYS = ("motion_resolution", "clearance", "range")


def load_robot_config(path: str | Path) -> RobotConfig:
    """Read a ``robot.yaml``: ``urdf``, ``srdf``, ``package_dirs``, ``planner`` settings.

    Example::

        urdf: $EXAMPLE_ROBOT_DATA/ur_description/urdf/ur5_robot.urdf
        srdf: $EXAMPLE_ROBOT_DATA/ur_description/srdf/ur5.srdf
        planner: {motion_resolution: 0.02, clearance: 0.0}

    Raises
    ------
    SceneFileError
        On an unknown key, a value of the wrong type, a planner setting
        outside :data:`PLANNER_BOUNDS`, or a URDF/SRDF that does not exist.
    """
    path = Path(path)
    rd = _Fields(path)
    raw = rd.mapping(read_yaml(path, SceneFileError), "", _ROBOT_KEYS)
    folder = path.parent

    def file_path(key: str) -> str:
        text = rd.string(raw[key], key)
        if "$EXAMPLE_ROBOT_DATA" in text or Path(text).is_absolute():
            return text
        return str((folder / text).resolve())

    kwargs: dict[str, Any] = {"source": str(path)}
    if "urdf" in raw:
        kwargs["urdf"] = file_path("urdf")
        kwargs["srdf"] = None
    if "srdf" in raw:
        kwargs["srdf"] = None if raw["srdf"] is None else file_path("srdf")
    if "package_dirs" in raw:
        dirs = raw["package_dirs"]
        if not isinstance(dirs, list):
            raise rd.fail("package_dirs", f"expected a list of folders, got {plain(dirs)}")
        kwargs["package_dirs"] = tuple(
            str((folder / rd.string(d, f"package_dirs[{i}]")).resolve()) for i, d in enumerate(dirs)
        )
    planner = rd.optional(raw, "planner", "", _ROBOT_PLANNER_KEYS)
    for key in _ROBOT_PLANNER_KEYS:
        if key in planner and not (key == "range" and planner[key] is None):
            low, high = PLANNER_BOUNDS[key]
            kwargs[key] = rd.number(planner[key], f"planner.{key}", low=low, high=high)
    config = RobotConfig(**kwargs)
    for key, value in (("urdf", config.urdf), ("srdf", config.srdf)):
        if value is None:
            continue
        file = config.resolve(value)
        try:
            exists = file.is_file()
        except OSError as exc:  # a name too long for the file system, ...
            raise rd.fail(key, f"cannot read {file}: {exc.strerror or exc}") from None
        if not exists:
            raise rd.fail(key, f"file does not exist: {file}")
    return config


def _floats(text: str | None, default: Sequence[float]) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.array(default, dtype=float)


def lock_joints(urdf_xml: str, values: Mapping[str, float], urdf_dir: Path) -> str:
    """Turn the movable joints named in ``values`` into fixed joints at those positions.

    The joint's motion is folded into its origin: ``origin * Trans(axis * q)``
    for a prismatic joint, ``origin * Rot(axis, q)`` for a revolute one.
    Relative mesh file names are made absolute, because the generated URDF
    lives elsewhere.
    """
    root = ET.fromstring(urdf_xml)
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        if name not in values:
            continue
        kind = joint.get("type")
        q = float(values[name])
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz = _floats(origin.get("xyz"), (0.0, 0.0, 0.0))
        rpy = _floats(origin.get("rpy"), (0.0, 0.0, 0.0))
        axis_el = joint.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0))
        axis = axis / np.linalg.norm(axis)
        rot = pin.rpy.rpyToMatrix(*rpy)
        if kind == "prismatic":
            xyz = xyz + rot @ (axis * q)
        else:
            rot = rot @ pin.AngleAxis(q, axis).matrix()
            rpy = pin.rpy.matrixToRpy(rot)
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        origin.set("rpy", " ".join(repr(float(v)) for v in rpy))
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for el in joint.findall(tag):
                joint.remove(el)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename and "://" not in filename and not Path(filename).is_absolute():
            mesh.set("filename", str((urdf_dir / filename).resolve()))
    return ET.tostring(root, encoding="unicode")


@dataclass
class _RobotCache:
    models: dict[tuple[str, str, tuple[tuple[str, float], ...]], RobotModel] = field(
        default_factory=dict
    )


_ROBOTS = _RobotCache()


def _movable_joints(info: UrdfInfo) -> dict[str, ET.Element]:
    return {
        j.get("name", ""): j
        for j in info.root.findall("joint")
        if j.get("type") in ("revolute", "prismatic", "continuous")
    }


def robot_for(
    config: RobotConfig, planned: Sequence[str], state: Mapping[str, float], where: str
) -> RobotModel:
    """The robot of ``config`` with every joint but ``planned`` locked at ``state``.

    Models are cached per (URDF, SRDF, locked values): problems of one
    dataset share one model. Callers that modify ``allowed_pairs`` must copy it.

    Raises
    ------
    SceneFileError
        If a planned joint is not a movable joint of the URDF (``where`` names
        the field), or the URDF or SRDF is missing or malformed (naming
        ``config.source``'s ``urdf`` and, in the message, the robot file).
    """
    urdf = config.resolve(config.urdf)
    srdf = config.resolve(config.srdf) if config.srdf is not None else None
    try:
        urdf_xml, info = read_urdf(urdf)
    except RobotModelError as exc:
        raise SceneFileError(config.source, "urdf", str(exc)) from exc
    movable = _movable_joints(info)
    for name in planned:
        if name not in movable:
            raise SceneFileError(
                where,
                "goal_constraints[0].joint_constraints",
                f"joint '{name}' is not a movable joint of {urdf.name} "
                f"(movable: {', '.join(movable)})",
            )
    locked: dict[str, float] = {}
    for name, joint in movable.items():
        if name in planned:
            continue
        mimic = joint.find("mimic")
        if name in state:
            value = float(state[name])
        elif mimic is not None and mimic.get("joint") in state:  # numbers checked by read_urdf
            value = float(mimic.get("multiplier", "1")) * float(state[mimic.get("joint", "")])
            value += float(mimic.get("offset", "0"))
        else:
            limit = joint.find("limit")
            lo = float(limit.get("lower", "0")) if limit is not None else 0.0
            hi = float(limit.get("upper", "0")) if limit is not None else 0.0
            value = min(max(0.0, lo), hi) if hi >= lo else 0.0
        locked[name] = value
    key = (str(urdf), str(srdf), tuple(sorted(locked.items())))
    model = _ROBOTS.models.get(key)
    if model is None:
        text = lock_joints(urdf_xml, locked, urdf.parent) if locked else urdf_xml
        generated = write_cached(urdf.stem, ".urdf", text) if locked else urdf
        spec = RobotSpec(
            urdf=generated,
            srdf=srdf,
            base="fixed",
            package_dirs=[urdf.parent, *config.all_package_dirs()],
        )
        try:
            model = RobotModel(spec)
        except RobotModelError as exc:
            # The URDF was read above, so a fault here is the SRDF's unless the
            # error names the URDF (a collision mesh that coal cannot use).
            in_srdf = srdf is not None and str(srdf) == getattr(exc, "file", None)
            raise SceneFileError(config.source, "srdf" if in_srdf else "urdf", str(exc)) from exc
        _ROBOTS.models[key] = model
    return model


# --------------------------------------------------------------------------- fields


class _Fields:
    """Typed field access that names the file and the dotted field in every error."""

    def __init__(self, file: Path) -> None:
        self.file = str(file)
        self._world_fields = FieldReader(file, SceneFileError)

    def fail(self, path: str, reason: str) -> SceneFileError:
        return SceneFileError(self.file, path, reason)

    def mapping(
        self, value: Any, path: str, allowed: Sequence[str] | None = None
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(path, f"expected a mapping, got {_kind(value)}")
        if allowed is not None:
            unknown = [k for k in value if k not in allowed]
            if unknown:
                raise self.fail(
                    _join(path, str(unknown[0])), f"unknown key; allowed: {', '.join(allowed)}"
                )
        return value

    def optional(
        self, m: Mapping[str, Any], key: str, path: str, allowed: Sequence[str] | None = None
    ) -> Mapping[str, Any]:
        """The optional mapping ``m[key]``: empty when absent or null, an error if not a mapping."""
        value = m.get(key)
        if value is None:
            return {}
        return self.mapping(value, _join(path, key), allowed)

    def require(self, m: Mapping[str, Any], key: str, path: str) -> Any:
        if key not in m or m[key] is None:
            raise self.fail(_join(path, key), "missing required field")
        return m[key]

    def mappings(self, value: Any, path: str) -> Iterator[tuple[str, Mapping[str, Any]]]:
        """``(item path, item)`` of a list of mappings (``None``: an empty list)."""
        for i, item in enumerate(self.sequence(value, path)):
            yield f"{path}[{i}]", self.mapping(item, f"{path}[{i}]")

    def required_string(self, m: Mapping[str, Any], key: str, path: str) -> str:
        """The string ``m[key]`` (required) of the mapping at ``path``."""
        return self.string(self.require(m, key, path), _join(path, key))

    def sequence(self, value: Any, path: str) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.fail(path, f"expected a list, got {_kind(value)}")
        return value

    def number(
        self,
        value: Any,
        path: str,
        positive: bool = False,
        nonneg: bool = False,
        low: float | None = -MAX_COORDINATE,
        high: float | None = MAX_COORDINATE,
    ) -> float:
        """A finite number within ``[low, high]`` (default :data:`MAX_COORDINATE`)."""
        return self._world_fields.number(
            value, path, positive=positive, nonneg=nonneg, low=low, high=high
        )

    def dimension(self, value: Any, path: str) -> float:
        """A size or scale in ``(0, MAX_DIMENSION]``."""
        v = self.number(value, path, positive=True, low=None, high=None)
        if v > MAX_DIMENSION:
            raise self.fail(path, f"must be at most {MAX_DIMENSION:g}, got {v:g}")
        return v

    def string(self, value: Any, path: str, max_length: int = 4096) -> str:
        """A string (may be empty: a frame ``""`` is the root) of at most ``max_length``."""
        if not isinstance(value, str):
            raise self.fail(path, f"expected a string, got {plain(value)}")
        if len(value) > max_length:
            raise self.fail(path, f"is {len(value)} characters long (at most {max_length})")
        return value

    def boolean(self, value: Any, path: str) -> bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise self.fail(path, f"expected true or false, got {plain(value)}")

    def vector(self, value: Any, path: str, keys: Sequence[str]) -> np.ndarray:
        """A list ``[a, b, ...]`` or a mapping ``{keys[0]: a, ...}``."""
        if isinstance(value, Mapping):
            return np.array([self.number(value.get(k), f"{path}.{k}") for k in keys])
        if isinstance(value, list) and len(value) == len(keys):
            return np.array([self.number(v, f"{path}[{i}]") for i, v in enumerate(value)])
        raise self.fail(
            path, f"expected [{', '.join(keys)}] or a mapping of them, got {plain(value)}"
        )

    def pose(self, value: Any, path: str) -> pin.SE3:
        """A ``geometry_msgs/Pose``; quaternions are (x, y, z, w)."""
        m = self.mapping(value, path)
        position = (
            self.vector(m["position"], f"{path}.position", ("x", "y", "z"))
            if m.get("position") is not None
            else np.zeros(3)
        )
        rotation = np.eye(3)
        if m.get("orientation") is not None:
            x, y, z, w = self.vector(m["orientation"], f"{path}.orientation", ("x", "y", "z", "w"))
            norm = math.sqrt(x * x + y * y + z * z + w * w)
            if norm < 1e-9:
                raise self.fail(f"{path}.orientation", "quaternion has zero norm")
            if abs(norm - 1.0) > 1e-3:
                raise self.fail(f"{path}.orientation", f"must have unit norm, has {norm:.6g}")
            rotation = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).matrix()
        return pin.SE3(rotation, position)

    def transform(self, value: Any, path: str) -> pin.SE3:
        """A ``geometry_msgs/Transform`` (translation, rotation)."""
        m = self.mapping(value, path)
        return self.pose({"position": m.get("translation"), "orientation": m.get("rotation")}, path)

    def joint_state(self, value: Any, path: str) -> dict[str, float]:
        m = self.mapping(value, path)
        names = self.sequence(m.get("name"), f"{path}.name")
        positions = self.sequence(m.get("position"), f"{path}.position")
        if len(names) != len(positions):
            raise self.fail(
                f"{path}.position",
                f"has {len(positions)} values for {len(names)} joint names",
            )
        return {
            self.string(n, f"{path}.name[{i}]"): self.number(p, f"{path}.position[{i}]")
            for i, (n, p) in enumerate(zip(names, positions, strict=True))
        }


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(value: Any) -> str:
    """What a wrongly typed value is, for messages."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, (bool, int, float, str)):
        return f"{type(value).__name__} {plain(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    return type(value).__name__


# --------------------------------------------------------------------------- scene


@dataclass
class MoveItScene:
    """The parts of a planning scene that planning needs.

    Attributes
    ----------
    obstacles : list of Obstacle
        World-frame obstacles (the robot's root frame).
    allowed : list of tuple of str
        Allowed-collision pairs (names of links or objects).
    robot_state : dict of str to float
        The scene's ``robot_state.joint_state``.
    notes : list of str
        Things that were read but not applied.
    """

    obstacles: list[Obstacle]
    allowed: list[tuple[str, str]]
    robot_state: dict[str, float]
    notes: list[str]


def _frames(rd: _Fields, raw: Mapping[str, Any], robot: RobotModel) -> dict[str, pin.SE3]:
    """Known frames: the model origin, fixed robot frames, and ``fixed_frame_transforms``."""
    frames: dict[str, pin.SE3] = {name: pin.SE3.Identity() for name in ROOT_FRAMES}
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    for fid, frame in enumerate(model.frames):
        # Only frames that no joint moves have a pose independent of the state.
        if frame.parentJoint == 0:
            frames[str(frame.name)] = data.oMf[fid].copy()
    pending: list[tuple[str, str, str, pin.SE3]] = []
    for path, m in rd.mappings(raw.get("fixed_frame_transforms"), "fixed_frame_transforms"):
        header = rd.optional(m, "header", path)
        parent = rd.string(header.get("frame_id", "world"), f"{path}.header.frame_id")
        child = rd.required_string(m, "child_frame_id", path)
        # Validated even when it is skipped below: a malformed entry is an error either way.
        tf = rd.transform(rd.require(m, "transform", path), f"{path}.transform")
        if child == parent or child in frames:
            continue
        pending.append((path, parent, child, tf))
    # Resolve chains of transforms in any order.
    while pending:
        left = [p for p in pending if p[1] not in frames]
        for _, parent, child, tf in pending:
            if parent in frames:
                frames[child] = frames[parent] * tf
        if len(left) == len(pending):
            path, parent, _, _ = left[0]
            raise rd.fail(f"{path}.header.frame_id", f"unknown frame '{parent}'")
        pending = left
    return frames


def _obstacle_from_primitive(
    rd: _Fields, prim: Any, pose: pin.SE3, name: str, path: str
) -> Obstacle:
    m = rd.mapping(prim, path)
    kind_raw = rd.require(m, "type", path)
    if isinstance(kind_raw, int) and not isinstance(kind_raw, bool):
        kind = PRIMITIVE_CODES.get(kind_raw, str(kind_raw))
    else:
        kind = rd.string(kind_raw, f"{path}.type").lower()
    if kind not in PRIMITIVE_DIMENSIONS:
        raise rd.fail(
            f"{path}.type",
            f"unsupported primitive '{kind_raw}'; use box, sphere or cylinder",
        )
    dims_raw = rd.sequence(rd.require(m, "dimensions", path), f"{path}.dimensions")
    need = PRIMITIVE_DIMENSIONS[kind]
    if len(dims_raw) < need:
        raise rd.fail(
            f"{path}.dimensions",
            f"a {kind} needs {need} dimension(s)"
            + (" [height, radius]" if kind == "cylinder" else ""),
        )
    dims = [rd.dimension(d, f"{path}.dimensions[{i}]") for i, d in enumerate(dims_raw[:need])]
    position, quaternion = _placement(pose)
    if kind == "box":
        return Obstacle(name, "box", position, quaternion, size=np.array(dims))
    if kind == "sphere":
        return Obstacle(name, "sphere", position, quaternion, radius=dims[0])
    # shape_msgs/SolidPrimitive: CYLINDER_HEIGHT = 0, CYLINDER_RADIUS = 1.
    return Obstacle(name, "cylinder", position, quaternion, radius=dims[1], length=dims[0])


def _placement(pose: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    """Position and (w, x, y, z) quaternion of a placement."""
    q = pin.Quaternion(pose.rotation)
    q.normalize()
    return np.array(pose.translation, dtype=float), np.array([q.w, q.x, q.y, q.z])


def _resolve_resource(
    rd: _Fields, uri: str, path: str, folder: Path, package_dirs: Sequence[Path]
) -> Path:
    if uri.startswith("package://"):
        rest = uri[len("package://") :]
        for base in package_dirs:
            candidate = base / rest
            if candidate.is_file():
                return candidate
        raise rd.fail(path, f"cannot resolve '{uri}' in the package folders")
    if uri.startswith("file://"):
        candidate = Path(uri[len("file://") :])
    else:
        candidate = Path(uri) if Path(uri).is_absolute() else folder / uri
    if not candidate.is_file():
        raise rd.fail(path, f"mesh file does not exist: {candidate}")
    return candidate


def _obstacle_from_mesh(
    rd: _Fields,
    mesh: Any,
    pose: pin.SE3,
    name: str,
    path: str,
    folder: Path,
    package_dirs: Sequence[Path],
) -> Obstacle:
    m = rd.mapping(mesh, path)
    position, quaternion = _placement(pose)
    if m.get("resource") is not None:
        uri = rd.string(m["resource"], f"{path}.resource")
        file = _resolve_resource(rd, uri, f"{path}.resource", folder, package_dirs)
        scale = np.ones(3)
        if m.get("dimensions") is not None:
            scale = rd.vector(m["dimensions"], f"{path}.dimensions", ("x", "y", "z"))
            bad = [i for i, v in enumerate(scale) if not 0.0 < v <= MAX_DIMENSION]
            if bad:
                raise rd.fail(
                    f"{path}.dimensions",
                    f"a scale must be in (0, {MAX_DIMENSION:g}], got {plain(scale)}",
                )
        return Obstacle(name, "mesh", position, quaternion, mesh_file=file, scale=scale)
    vertices_raw = rd.sequence(rd.require(m, "vertices", path), f"{path}.vertices")
    triangles_raw = rd.sequence(rd.require(m, "triangles", path), f"{path}.triangles")
    vertices = np.array(
        [rd.vector(v, f"{path}.vertices[{i}]", ("x", "y", "z")) for i, v in enumerate(vertices_raw)]
    )
    faces = []
    for i, tri in enumerate(triangles_raw):
        tpath = f"{path}.triangles[{i}]"
        idx = tri.get("vertex_indices") if isinstance(tri, Mapping) else tri
        if not isinstance(idx, list) or len(idx) != 3:
            raise rd.fail(tpath, f"expected three vertex indices, got {plain(tri)}")
        face = []
        for k, v in enumerate(idx):
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or int(v) != v
            ):
                raise rd.fail(f"{tpath}[{k}]", f"expected an integer index, got {plain(v)}")
            if not 0 <= int(v) < len(vertices):
                raise rd.fail(f"{tpath}[{k}]", f"index {v} outside 0..{len(vertices) - 1}")
            face.append(int(v))
        faces.append(face)
    if len(vertices) < 3 or not faces:
        raise rd.fail(path, "a mesh needs at least three vertices and one triangle")
    # The checker loads meshes from files; an inline mesh becomes a cached OBJ.
    text = "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in vertices)
    text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    file = write_cached("mesh", ".obj", text)
    return Obstacle(name, "mesh", position, quaternion, mesh_file=file)


def _allowed_pairs(rd: _Fields, raw: Any) -> list[tuple[str, str]]:
    if raw is None:
        return []
    m = rd.mapping(raw, "allowed_collision_matrix")
    names = [
        rd.string(n, f"allowed_collision_matrix.entry_names[{i}]")
        for i, n in enumerate(
            rd.sequence(m.get("entry_names"), "allowed_collision_matrix.entry_names")
        )
    ]
    rows = rd.sequence(m.get("entry_values"), "allowed_collision_matrix.entry_values")
    if len(rows) != len(names):
        raise rd.fail(
            "allowed_collision_matrix.entry_values",
            f"has {len(rows)} rows for {len(names)} entry names",
        )
    # The whole matrix is read: MoveIt's ACM is symmetric, and a lower triangle
    # that disagrees with the upper one is a broken file, not a detail to skip.
    matrix: list[list[bool]] = []
    for i, row in enumerate(rows):
        path = f"allowed_collision_matrix.entry_values[{i}]"
        values = row.get("enabled") if isinstance(row, Mapping) else row
        values = rd.sequence(values, path)
        if len(values) != len(names):
            raise rd.fail(path, f"has {len(values)} values for {len(names)} entry names")
        matrix.append([rd.boolean(v, f"{path}[{j}]") for j, v in enumerate(values)])
    pairs: list[tuple[str, str]] = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if matrix[i][j] != matrix[j][i]:
                raise rd.fail(
                    f"allowed_collision_matrix.entry_values[{j}][{i}]",
                    f"is {str(matrix[j][i]).lower()} but [{i}][{j}] is "
                    f"{str(matrix[i][j]).lower()}: the matrix must be symmetric",
                )
            if matrix[i][j]:
                pairs.append((names[i], names[j]))
    defaults = [
        rd.string(n, f"allowed_collision_matrix.default_entry_names[{i}]")
        for i, n in enumerate(
            rd.sequence(
                m.get("default_entry_names"), "allowed_collision_matrix.default_entry_names"
            )
        )
    ]
    default_values = rd.sequence(
        m.get("default_entry_values"), "allowed_collision_matrix.default_entry_values"
    )
    if len(default_values) != len(defaults):
        raise rd.fail(
            "allowed_collision_matrix.default_entry_values",
            f"has {len(default_values)} values for {len(defaults)} names",
        )
    for i, (name, value) in enumerate(zip(defaults, default_values, strict=True)):
        if rd.boolean(value, f"allowed_collision_matrix.default_entry_values[{i}]"):
            pairs.append((name, "*"))
    return pairs


def parse_scene(path: Path, robot: RobotModel, package_dirs: Sequence[Path] = ()) -> MoveItScene:
    """Read a planning scene YAML for ``robot`` (see the module docstring)."""
    rd = _Fields(path)
    raw = rd.mapping(read_yaml(path, SceneFileError), "")
    frames = _frames(rd, raw, robot)
    world = rd.optional(raw, "world", "")
    if world.get("octomap"):
        raise rd.fail("world.octomap", "octomaps are not supported")
    obstacles: list[Obstacle] = []
    names: set[str] = set()
    notes: list[str] = []
    for opath, obj in rd.mappings(world.get("collision_objects"), "world.collision_objects"):
        oid = rd.required_string(obj, "id", opath)
        if oid in names:
            raise rd.fail(f"{opath}.id", f"duplicate object id '{oid}'")
        names.add(oid)
        op = obj.get("operation", 0)
        op_name = ADD_OPERATIONS.get(op, op) if isinstance(op, int) else str(op).lower()
        if op_name not in ADD_OPERATIONS.values():
            raise rd.fail(
                f"{opath}.operation", f"only ADD and APPEND are supported, got {plain(op)}"
            )
        header = rd.optional(obj, "header", opath)
        frame_id = rd.string(header.get("frame_id", "world"), f"{opath}.header.frame_id")
        if frame_id not in frames:
            raise rd.fail(
                f"{opath}.header.frame_id",
                f"unknown frame '{frame_id}' (a frame that moves with the robot, or not defined "
                "by fixed_frame_transforms; attached objects are not supported)",
            )
        base = frames[frame_id]
        if obj.get("pose") is not None:
            base = base * rd.pose(obj["pose"], f"{opath}.pose")
        if obj.get("planes"):
            raise rd.fail(f"{opath}.planes", "planes are not supported")
        shapes: list[tuple[str, Any, Any, str]] = []
        for kind, poses in (("primitives", "primitive_poses"), ("meshes", "mesh_poses")):
            items = rd.sequence(obj.get(kind), f"{opath}.{kind}")
            pose_list = rd.sequence(obj.get(poses), f"{opath}.{poses}")
            if len(pose_list) != len(items):
                raise rd.fail(
                    f"{opath}.{poses}", f"has {len(pose_list)} poses for {len(items)} {kind}"
                )
            shapes += [
                (kind, item, pose, f"{opath}.{kind}[{k}]")
                for k, (item, pose) in enumerate(zip(items, pose_list, strict=True))
            ]
        if not shapes:
            raise rd.fail(opath, "object has no primitives or meshes")
        for k, (kind, item, pose_raw, spath) in enumerate(shapes):
            pose = base * rd.pose(
                pose_raw,
                spath.replace("primitives[", "primitive_poses[").replace("meshes[", "mesh_poses["),
            )
            name = oid if len(shapes) == 1 else f"{oid}#{k}"
            if kind == "primitives":
                obstacles.append(_obstacle_from_primitive(rd, item, pose, name, spath))
            else:
                obstacles.append(
                    _obstacle_from_mesh(rd, item, pose, name, spath, path.parent, package_dirs)
                )
    allowed = _allowed_pairs(rd, raw.get("allowed_collision_matrix"))
    state_raw = rd.optional(raw, "robot_state", "")
    robot_state = (
        rd.joint_state(state_raw["joint_state"], "robot_state.joint_state")
        if state_raw.get("joint_state") is not None
        else {}
    )
    if raw.get("link_padding") or raw.get("link_scale"):
        notes.append("link_padding/link_scale ignored")
    return MoveItScene(obstacles, allowed, robot_state, notes)


@dataclass
class MoveItRequest:
    """Start state and joint goal of a motion plan request."""

    start: dict[str, float]
    goal: dict[str, float]
    group: str


def parse_request(path: Path) -> MoveItRequest:
    """Read a motion plan request YAML (see the module docstring)."""
    rd = _Fields(path)
    raw = rd.mapping(read_yaml(path, SceneFileError), "")
    start_state = rd.mapping(rd.require(raw, "start_state", ""), "start_state")
    start = (
        rd.joint_state(start_state["joint_state"], "start_state.joint_state")
        if start_state.get("joint_state") is not None
        else {}
    )
    goals = rd.sequence(rd.require(raw, "goal_constraints", ""), "goal_constraints")
    if not goals:
        raise rd.fail("goal_constraints", "no goal constraints")
    goal_raw = rd.mapping(goals[0], "goal_constraints[0]")
    for key in ("position_constraints", "orientation_constraints", "visibility_constraints"):
        if goal_raw.get(key):
            raise rd.fail(
                f"goal_constraints[0].{key}", "only joint_constraints goals are supported"
            )
    constraints = rd.sequence(
        rd.require(goal_raw, "joint_constraints", "goal_constraints[0]"),
        "goal_constraints[0].joint_constraints",
    )
    if not constraints:
        raise rd.fail("goal_constraints[0].joint_constraints", "no joint constraints")
    goal: dict[str, float] = {}
    for cpath, cm in rd.mappings(constraints, "goal_constraints[0].joint_constraints"):
        name = rd.required_string(cm, "joint_name", cpath)
        if name in goal:
            raise rd.fail(f"{cpath}.joint_name", f"joint '{name}' is constrained twice")
        goal[name] = rd.number(rd.require(cm, "position", cpath), f"{cpath}.position")
    group = rd.string(raw["group_name"], "group_name") if raw.get("group_name") is not None else ""
    return MoveItRequest(start, goal, group)


def _with_allowed(
    robot: RobotModel, allowed: Sequence[tuple[str, str]], obstacle_names: set[str]
) -> tuple[RobotModel, list[tuple[str, str]], list[str]]:
    """Apply the ACM: robot pairs join the self-collision exclusions of a copy of ``robot``.

    Returns
    -------
    robot : RobotModel
        ``robot`` itself, or a shallow copy with the extra allowed link pairs.
    contacts : list of (str, str)
        ``(robot link, obstacle)`` pairs the checker must skip
        (:class:`~hocil_plan.collision.CollisionChecker`'s ``allowed_contacts``).
    notes : list of str
        ACM entries that name neither a robot link nor an obstacle.
    """
    links: dict[str, list[str]] = {}
    for geom in robot.collision_model.geometryObjects:
        links.setdefault(str(robot.model.frames[geom.parentFrame].name), []).append(geom.name)
    extra: set[tuple[str, str]] = set()
    contacts: set[tuple[str, str]] = set()
    notes: list[str] = []
    for a, b in allowed:
        partners = sorted((set(links) | obstacle_names) - {a}) if b == "*" else [b]
        for p in partners:
            if a in links and p in links:
                for ga in links[a]:
                    for gb in links[p]:
                        extra.add((ga, gb) if ga <= gb else (gb, ga))
            elif a in links and p in obstacle_names:
                contacts.add((a, p))
            elif p in links and a in obstacle_names:
                contacts.add((p, a))
            elif b != "*" and not (a in obstacle_names and p in obstacle_names):
                notes.append(f"ACM entry '{a}' <-> '{p}' names no robot link; ignored")
    clone = robot
    if extra:
        clone = copy(robot)
        clone.allowed_pairs = set(robot.allowed_pairs) | extra
    return clone, sorted(contacts), notes


def load_moveit_problem(
    scene_path: str | Path,
    request_path: str | Path,
    config: RobotConfig = PANDA,
    name: str | None = None,
) -> World:
    """Load a MotionBenchMaker scene + request pair as a :class:`~hocil.world.World`.

    Parameters
    ----------
    scene_path, request_path : str or Path
        ``sceneNNNN.yaml`` and ``requestNNNN.yaml``.
    config : RobotConfig
        Robot and planner settings (default: the Panda of example-robot-data).
    name : str, optional
        Name of the world (default: the scene's stem).

    Returns
    -------
    World
        Start and goal as configurations of the planned joints (in the
        robot's joint order); the world's ``description`` lists notes on what
        was ignored.

    Raises
    ------
    SceneFileError
        If a file is missing or malformed (naming the file and the field).
    """
    scene_path, request_path = Path(scene_path), Path(request_path)
    request = parse_request(request_path)
    # Parse the scene's robot state without the robot first: locked joints need it.
    scene_raw = read_yaml(scene_path, SceneFileError)
    rd = _Fields(scene_path)
    state: dict[str, float] = {}
    js = rd.optional(rd.mapping(scene_raw, ""), "robot_state", "").get("joint_state")
    if js is not None:
        state = rd.joint_state(js, "robot_state.joint_state")
    state.update(request.start)
    robot = robot_for(config, list(request.goal), state, str(request_path))
    scene = parse_scene(scene_path, robot, config.all_package_dirs())
    robot, contacts, acm_notes = _with_allowed(
        robot, scene.allowed, {o.name.split("#")[0] for o in scene.obstacles}
    )
    start = np.zeros(robot.n)
    goal = np.zeros(robot.n)
    for i, joint in enumerate(robot.joint_names):
        if joint not in state:
            raise SceneFileError(
                str(request_path),
                "start_state.joint_state.name",
                f"no start position for planned joint '{joint}'",
            )
        start[i] = state[joint]
        goal[i] = request.goal[joint]
    planner = PlannerSettings(
        motion_resolution=config.motion_resolution,
        clearance=config.clearance,
        range=config.range,
    )
    notes = scene.notes + acm_notes
    return World(
        path=scene_path,
        name=name or scene_path.stem,
        description="; ".join(notes),
        robot=robot,
        obstacles=scene.obstacles,
        start=Query(configuration=start, label="start_state"),
        goal=Query(configuration=goal, label="goal_constraints[0]"),
        planner=planner,
        timing=TimingSettings(),
        base_bounds=None,
        allowed_contacts=tuple(contacts),
    )
