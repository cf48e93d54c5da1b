"""World files: YAML descriptions of a robot, its obstacles, a query and settings.

The schema is documented in ``worlds/README.md``. Validation is strict: an
unknown key, a missing key, a wrong type, a negative size, an unknown planner,
a missing mesh file or a configuration outside the joint limits raises
:class:`~hocil.errors.WorldFileError` naming the file and the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil.drive import DRIVE_RANGES, DriveSpec
from hocil.errors import RobotFileError, RobotModelError
from hocil.fields import FieldReader, describe, paused_gc, plain, read_yaml
from hocil.meshes import Mesh, load_mesh
from hocil.robot import (
    BASE_TYPES,
    BUILTIN_ROBOTS,
    RobotModel,
    RobotSpec,
    example_robot_data_dir,
)

OBSTACLE_TYPES = ("box", "cylinder", "sphere", "capsule", "mesh")

# The ranges every number of a world file is checked against at load time, so
# that every later stage (coal, OMPL, TOPPRA, the IK sampler) can afford the
# value. They are stated in worlds/README.md (tests/test_world.py checks that).
#: Largest coordinate of a position or bound, m.
MAX_COORDINATE = 1e4
#: Range of an obstacle's size, radius or length, m.
DIMENSION_RANGE = (1e-6, 1e4)
#: Range of a mesh's scale factors.
MESH_SCALE_RANGE = (1e-6, 1e6)
#: Largest magnitude of a roll, pitch or yaw angle, rad.
MAX_ANGLE = 1e3
#: Largest magnitude of a joint value, rad or m (unbounded joints included).
MAX_JOINT_VALUE = 1e4
#: Range of each planner setting (``planner`` section).
PLANNER_RANGES: dict[str, tuple[float, float]] = {
    "time_limit": (1e-3, 1e5),
    "range": (1e-6, 1e4),
    "goal_bias": (0.0, 1.0),
    "rewire_factor": (1.0, 10.0),
    "motion_resolution": (1e-4, 1.0),
    "clearance": (0.0, 1.0),
    "seed": (0, 2**32 - 1),
    "max_iterations": (1, 10**9),
}
#: Range of each time-parameterisation setting (``time_parameterization`` section).
TIMING_RANGES: dict[str, tuple[float, float]] = {
    "velocity_scale": (1e-3, 1.0),
    "acceleration_scale": (1e-3, 1.0),
    "base_linear_velocity": (1e-3, 1e2),
    "base_angular_velocity": (1e-3, 1e2),
    "base_linear_acceleration": (1e-3, 1e3),
    "base_angular_acceleration": (1e-3, 1e3),
    "joint_acceleration": (1e-3, 1e4),
    "gridpoints": (20, 10_000),
}
#: Planner names accepted in world files and on the command line: the names of
#: ``hocil_plan.planning.PLANNERS``, which the core cannot import (tests/test_world.py).
PLANNER_NAMES = ("bi2rrtstar", "rrtconnect", "rrtstar", "informedrrtstar", "bitstar", "aorrtc")


def quaternion_from_rpy(rpy: Sequence[float]) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of fixed-axis roll, pitch, yaw (rad), R = Rz Ry Rx."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


@dataclass(frozen=True)
class Obstacle:
    """One static obstacle.

    Attributes
    ----------
    name : str
        Unique name, used in collision reports.
    kind : str
        One of :data:`OBSTACLE_TYPES`.
    position : ndarray, shape (3,)
        Position of the shape's centre in the world frame, m.
    quaternion : ndarray, shape (4,)
        Orientation (w, x, y, z).
    size : ndarray, shape (3,) or None
        Box full extents, m.
    radius, length : float or None
        Cylinder/sphere/capsule radius and the length along local z, m
        (for a capsule, the length of its cylindrical part).
    mesh_file : Path or None
        STL/OBJ file of a mesh obstacle.
    scale : ndarray, shape (3,)
        Mesh scale factors.
    """

    name: str
    kind: str
    position: np.ndarray
    quaternion: np.ndarray
    size: np.ndarray | None = None
    radius: float | None = None
    length: float | None = None
    mesh_file: Path | None = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))

    @classmethod
    def sphere(cls, name: str, center: Sequence[float], radius: float) -> Obstacle:
        """A sphere of ``radius`` (m) at ``center`` (m, shape (3,))."""
        c = np.asarray(center, dtype=float).reshape(-1)
        r = float(radius)
        if c.shape != (3,) or not np.isfinite(c).all() or not (math.isfinite(r) and r > 0):
            raise ValueError(f"sphere obstacle {name!r}: need a finite 3-D centre and radius > 0")
        return cls(name, "sphere", c, np.array([1.0, 0.0, 0.0, 0.0]), radius=r)

    def mesh(self) -> Mesh:
        """The checked triangle mesh of a mesh obstacle (unscaled; cached by file).

        Raises
        ------
        ValueError
            The obstacle is not a mesh.
        WorldFileError
            The mesh file is not a usable triangle mesh (see :func:`hocil.meshes.load_mesh`).
        """
        if self.mesh_file is None:
            raise ValueError(f"obstacle {self.name!r} ({self.kind}) has no mesh file")
        return load_mesh(self.mesh_file, self.scale, field=self.name)

    def rotation(self) -> np.ndarray:
        """Rotation matrix, shape (3, 3)."""
        w, x, y, z = self.quaternion
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )


@dataclass(frozen=True)
class EndEffectorTarget:
    """An end-effector goal: a position (m, world frame) and an optional orientation."""

    position: np.ndarray
    quaternion: np.ndarray | None = None


@dataclass(frozen=True)
class Query:
    """A start or goal: either a configuration, shape (n,), or an end-effector target."""

    configuration: np.ndarray | None = None
    target: EndEffectorTarget | None = None
    label: str = ""


@dataclass
class PlannerSettings:
    """Planner settings (``planner`` section).

    Attributes
    ----------
    name : str
        One of :data:`PLANNER_NAMES`.
    time_limit : float
        Planning time budget, s.
    seed : int
        Seed of every random draw of the planner and the IK.
    range : float or None
        Maximal edge length u of NewNode (Algorithm 1), in configuration units;
        None lets the planner choose (a fifth of the space's extent, as OMPL).
    goal_bias : float
        Probability of sampling the other tree's root.
    rewire_factor : float
        Scales the asymptotically optimal rewiring radius (>= 1 keeps the guarantee).
    motion_resolution : float
        Edge-check resolution, in configuration units (m or rad) per check.
    simplify : bool
        Shortcut the path before time parameterisation.
    clearance : float
        Safety margin of every collision check, m (see
        :class:`hocil_plan.collision.CollisionChecker`).
    max_iterations : int or None
        BI²RRT* only: iteration cap that makes runs deterministic for a seed.
    """

    name: str = "bi2rrtstar"
    time_limit: float = 5.0
    seed: int = 0
    range: float | None = None
    goal_bias: float = 0.05
    rewire_factor: float = 1.1
    motion_resolution: float = 0.02
    simplify: bool = True
    clearance: float = 0.002
    max_iterations: int | None = None


@dataclass
class TimingSettings:
    """Time-parameterisation settings (``time_parameterization`` section).

    Attributes
    ----------
    velocity_scale, acceleration_scale : float
        Fractions (0, 1] of the robot's limits used by TOPPRA.
    base_linear_velocity, base_angular_velocity : float
        Planar base speed limits, m/s and rad/s (``|v_xy|`` is bounded as a norm).
    base_linear_acceleration, base_angular_acceleration : float
        Planar base acceleration limits per axis, m/s^2 and rad/s^2.
    joint_acceleration : float or None
        Acceleration limit of every non-base joint, rad/s^2 (None: the model's).
    gridpoints : int
        TOPPRA gridpoints (limits hold exactly only at gridpoints, see NOTES).
    """

    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    base_linear_velocity: float | None = None
    base_angular_velocity: float | None = None
    base_linear_acceleration: float | None = None
    base_angular_acceleration: float | None = None
    joint_acceleration: float | None = None
    gridpoints: int = 600


@dataclass
class World:
    """A loaded, validated world file."""

    path: Path
    name: str
    description: str
    robot: RobotModel
    obstacles: list[Obstacle]
    start: Query
    goal: Query
    planner: PlannerSettings
    timing: TimingSettings
    base_bounds: tuple[tuple[float, float], tuple[float, float]] | None
    #: ``(robot link, obstacle)`` pairs that may touch (MoveIt scenes' ACM).
    allowed_contacts: tuple[tuple[str, str], ...] = ()


def load_world(path: str | Path) -> World:
    """Load and validate a world file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    World
        The validated world, with its robot model built and its base bounded.

    Raises
    ------
    WorldFileError
        If the file is missing, not YAML, or any field is invalid.
    """
    path = Path(path)
    rd = FieldReader(path)
    raw = read_yaml(path)
    top = rd.mapping(
        raw,
        "",
        (
            "name",
            "description",
            "robot",
            "bounds",
            "configurations",
            "obstacles",
            "start",
            "goal",
            "planner",
            "time_parameterization",
        ),
    )
    name = rd.string(top.get("name", path.stem), "name", max_length=256)
    description = top.get("description", "")
    if not isinstance(description, str):
        raise rd.fail("description", f"expected text, got {describe(description)}")
    robot = _parse_robot(rd, rd.require(top, "robot", ""), path.parent)

    bounds = None
    if robot.is_planar:
        b = rd.mapping(rd.require(top, "bounds", ""), "bounds", ("x", "y"))
        bx, by = (
            rd.vector(
                rd.require(b, key, "bounds"),
                f"bounds.{key}",
                2,
                low=-MAX_COORDINATE,
                high=MAX_COORDINATE,
            )
            for key in ("x", "y")
        )
        for key, v in (("x", bx), ("y", by)):
            if not v[0] < v[1]:
                raise rd.fail(f"bounds.{key}", f"lower bound must be below upper, got {plain(v)}")
        bounds = ((float(bx[0]), float(bx[1])), (float(by[0]), float(by[1])))
        robot.set_base_bounds(bounds[0], bounds[1])
    elif "bounds" in top:
        raise rd.fail("bounds", "only a planar base takes bounds")

    named = dict(robot.named_configurations)
    configurations = top.get("configurations")
    if configurations is None:
        configurations = {}
    if not isinstance(configurations, Mapping):
        raise rd.fail(
            "configurations",
            f"expected a mapping of name -> configuration, got {describe(configurations)}",
        )
    for cname, cval in configurations.items():
        named[str(cname)] = _parse_configuration(rd, cval, f"configurations.{cname}", robot)

    obstacles_raw = top.get("obstacles", [])
    if obstacles_raw is None:
        obstacles_raw = []
    if not isinstance(obstacles_raw, list):
        raise rd.fail("obstacles", f"expected a list, got {describe(obstacles_raw)}")
    with paused_gc():  # a large scene's Obstacles (see hocil.fields.paused_gc)
        obstacles = [
            _parse_obstacle(rd, o, f"obstacles[{i}]", path.parent)
            for i, o in enumerate(obstacles_raw)
        ]
    seen: set[str] = set()
    for i, o in enumerate(obstacles):
        if o.name in seen:
            raise rd.fail(f"obstacles[{i}].name", f"duplicate obstacle name '{o.name}'")
        seen.add(o.name)

    start = _parse_query(rd, rd.require(top, "start", ""), "start", robot, named)
    goal = _parse_query(rd, rd.require(top, "goal", ""), "goal", robot, named)
    planner = _parse_planner(rd, top)
    timing = _parse_timing(rd, top)
    return World(path, name, description, robot, obstacles, start, goal, planner, timing, bounds)


def _parse_robot(rd: FieldReader, value: Any, folder: Path) -> RobotModel:
    if isinstance(value, str):
        value = {"builtin": value}
    m = rd.mapping(value, "robot", ("builtin", "urdf", "srdf", "base", "ee_frame", "package_dirs"))
    if ("builtin" in m) == ("urdf" in m):
        raise rd.fail("robot", "give exactly one of 'builtin' or 'urdf'")
    spec = RobotSpec()
    if "builtin" in m:
        spec.builtin = rd.string(m["builtin"], "robot.builtin")
        if spec.builtin not in BUILTIN_ROBOTS:
            raise rd.fail(
                "robot.builtin",
                f"unknown robot '{spec.builtin}'; known: {', '.join(BUILTIN_ROBOTS)}",
            )
        if "srdf" in m or "base" in m:
            raise rd.fail("robot", "a built-in robot takes no srdf or base")
    else:
        spec.urdf = _resolve_file(rd, m["urdf"], "robot.urdf", folder)
        if "srdf" in m:
            spec.srdf = _resolve_file(rd, m["srdf"], "robot.srdf", folder)
        spec.base, spec.drive = _parse_base(rd, m.get("base", "fixed"))
        dirs = m.get("package_dirs", [])
        if not isinstance(dirs, list):
            raise rd.fail("robot.package_dirs", "expected a list of folders")
        spec.package_dirs = [
            Path(_expand(rd.string(d, f"robot.package_dirs[{i}]"), folder))
            for i, d in enumerate(dirs)
        ]
        erd = example_robot_data_dir()
        if erd is not None:
            spec.package_dirs.append(erd.parent.parent)
    if "ee_frame" in m:
        spec.ee_frame = rd.string(m["ee_frame"], "robot.ee_frame")
    try:
        return RobotModel(spec)
    except RobotModelError as exc:
        if not isinstance(exc, RobotFileError) and exc.field and exc.field.startswith("base."):
            # A differential base's declaration disagrees with its URDF (hocil.drive).
            raise rd.fail(f"robot.{exc.field}", exc.reason) from exc
        where = "robot.ee_frame" if "end-effector frame" in str(exc) else "robot"
        raise rd.fail(where, str(exc)) from exc


#: Keys of a differential ``robot.base`` mapping besides ``type``.
DRIVE_KEYS = ("wheel_joints", *DRIVE_RANGES)


def _parse_base(rd: FieldReader, value: Any) -> tuple[str, DriveSpec | None]:
    """``robot.base``: a base type, or a mapping ``{type: differential, wheel_joints: ...}``."""
    if not isinstance(value, Mapping):
        kind = rd.string(value, "robot.base")
        if kind not in BASE_TYPES:
            raise rd.fail("robot.base", f"unknown base type '{kind}'; use {', '.join(BASE_TYPES)}")
        if kind == "differential":
            raise rd.fail(
                "robot.base",
                "a differential base is a mapping: {type: differential, wheel_joints: "
                "[LEFT_JOINT, RIGHT_JOINT], ...} (see worlds/README.md)",
            )
        return kind, None
    m = rd.mapping(value, "robot.base", ("type", *DRIVE_KEYS))
    kind = rd.choice(
        rd.require(m, "type", "robot.base"), "robot.base.type", BASE_TYPES, "base type"
    )
    if kind != "differential":
        extra = [k for k in DRIVE_KEYS if k in m]
        if extra:
            raise rd.fail(f"robot.base.{extra[0]}", f"only a differential base takes {extra[0]}")
        return kind, None
    joints = rd.require(m, "wheel_joints", "robot.base")
    if not isinstance(joints, list) or len(joints) != 2:
        raise rd.fail(
            "robot.base.wheel_joints",
            f"expected the left and the right wheel joint, [LEFT, RIGHT], got {plain(joints)}",
        )
    names = [rd.string(j, f"robot.base.wheel_joints[{i}]", 256) for i, j in enumerate(joints)]
    if names[0] == names[1]:
        raise rd.fail(
            "robot.base.wheel_joints[1]", f"names the left wheel's joint '{names[0]}' again"
        )
    numbers = {
        key: rd.number(m[key], f"robot.base.{key}", low=low, high=high)
        for key, (low, high) in DRIVE_RANGES.items()
        if key in m
    }
    return kind, DriveSpec((names[0], names[1]), **numbers)


def _expand(text: str, folder: Path) -> str:
    """Expand ``$EXAMPLE_ROBOT_DATA`` and make relative paths relative to the world file."""
    if "$EXAMPLE_ROBOT_DATA" in text:
        erd = example_robot_data_dir()
        if erd is None:
            return text
        text = text.replace("$EXAMPLE_ROBOT_DATA", str(erd))
    p = Path(text)
    return str(p if p.is_absolute() else (folder / p))


def _resolve_file(rd: FieldReader, value: Any, path: str, folder: Path) -> Path:
    text = rd.string(value, path)
    if "$EXAMPLE_ROBOT_DATA" in text and example_robot_data_dir() is None:
        raise rd.fail(
            path, "uses $EXAMPLE_ROBOT_DATA but the example-robot-data package is not installed"
        )
    p = Path(_expand(text, folder))
    try:
        if p.is_dir():
            raise rd.fail(path, f"is a directory, not a file: {p}")
        if not p.is_file():
            raise rd.fail(path, f"file does not exist: {p}")
    except OSError as exc:  # e.g. a path component longer than the file system allows
        raise rd.fail(path, f"cannot use the path {plain(text)}: {exc.strerror or exc}") from None
    return p


def _parse_orientation(rd: FieldReader, value: Any, path: str) -> np.ndarray:
    m = rd.mapping(value, path, ("rpy", "quaternion"))
    if len(m) != 1:
        raise rd.fail(path, "give exactly one of 'rpy' (rad) or 'quaternion' (w, x, y, z)")
    if "rpy" in m:
        rpy = rd.vector(m["rpy"], f"{path}.rpy", 3, low=-MAX_ANGLE, high=MAX_ANGLE)
        return quaternion_from_rpy(rpy.tolist())
    q = rd.vector(m["quaternion"], f"{path}.quaternion", 4, low=-2.0, high=2.0)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise rd.fail(f"{path}.quaternion", f"must have unit norm, has norm {norm:.6g}")
    return q / norm


def _parse_obstacle(rd: FieldReader, value: Any, path: str, folder: Path) -> Obstacle:
    m = rd.mapping(
        value,
        path,
        ("name", "type", "size", "radius", "length", "file", "scale", "position", "orientation"),
    )
    name = rd.string(rd.require(m, "name", path), f"{path}.name", max_length=256)
    kind = rd.string(rd.require(m, "type", path), f"{path}.type")
    if kind not in OBSTACLE_TYPES:
        raise rd.fail(
            f"{path}.type",
            f"unknown obstacle type '{kind}'; use one of {', '.join(OBSTACLE_TYPES)}",
        )
    needed = {
        "box": ("size",),
        "cylinder": ("radius", "length"),
        "capsule": ("radius", "length"),
        "sphere": ("radius",),
        "mesh": ("file",),
    }[kind]
    optional = ("scale",) if kind == "mesh" else ()
    for key in ("size", "radius", "length", "file", "scale"):
        if key in m and key not in needed + optional:
            raise rd.fail(f"{path}.{key}", f"not a property of a {kind}")
    position = rd.vector(
        rd.require(m, "position", path),
        f"{path}.position",
        3,
        low=-MAX_COORDINATE,
        high=MAX_COORDINATE,
    )
    quat = (
        _parse_orientation(rd, m["orientation"], f"{path}.orientation")
        if "orientation" in m
        else np.array([1.0, 0.0, 0.0, 0.0])
    )
    low, high = DIMENSION_RANGE
    kwargs: dict[str, Any] = {}
    if kind == "box":
        kwargs["size"] = rd.vector(
            rd.require(m, "size", path), f"{path}.size", 3, low=low, high=high
        )
    for key in ("radius", "length"):
        if key in needed:
            kwargs[key] = rd.number(rd.require(m, key, path), f"{path}.{key}", low=low, high=high)
    if kind == "mesh":
        mesh_file = _resolve_file(rd, rd.require(m, "file", path), f"{path}.file", folder)
        slow, shigh = MESH_SCALE_RANGE
        scale = m.get("scale", 1.0)
        if isinstance(scale, list):
            kwargs["scale"] = rd.vector(scale, f"{path}.scale", 3, low=slow, high=shigh)
        else:
            kwargs["scale"] = np.full(3, rd.number(scale, f"{path}.scale", low=slow, high=shigh))
        # Load and check the mesh now, so a corrupt file is a world-file error.
        load_mesh(mesh_file, kwargs["scale"], file=rd.file, field=f"{path}.file")
        kwargs["mesh_file"] = mesh_file
    return Obstacle(name=name, kind=kind, position=position, quaternion=quat, **kwargs)


def _parse_configuration(rd: FieldReader, value: Any, path: str, robot: RobotModel) -> np.ndarray:
    """A configuration: a list of n numbers, or a mapping joint -> value over ``nominal``."""
    big = MAX_JOINT_VALUE
    if isinstance(value, list):
        q = rd.vector(value, path, robot.n, low=-big, high=big)
    else:
        m = rd.mapping(value, path, robot.joint_names)
        q = robot.named_configurations["nominal"].copy()
        for jname, jval in m.items():
            q[robot.joint_names.index(jname)] = rd.number(
                jval, f"{path}.{jname}", low=-big, high=big
            )
    for i, jname in enumerate(robot.joint_names):
        lo, hi = robot.limits.lower[i], robot.limits.upper[i]
        if not lo - 1e-9 <= q[i] <= hi + 1e-9:
            field_path = f"{path}.{jname}" if not isinstance(value, list) else f"{path}[{i}]"
            raise rd.fail(
                field_path, f"{jname} = {q[i]:.6g} is outside the joint limits [{lo:.6g}, {hi:.6g}]"
            )
    return q


def _parse_query(
    rd: FieldReader, value: Any, path: str, robot: RobotModel, named: Mapping[str, np.ndarray]
) -> Query:
    if isinstance(value, str):
        value = {"configuration": value}
    m = rd.mapping(value, path, ("configuration", "joints", "ee_position", "ee_orientation"))
    kinds = [k for k in ("configuration", "joints", "ee_position") if k in m]
    if len(kinds) != 1:
        raise rd.fail(
            path, "give exactly one of 'configuration' (a name), 'joints' or 'ee_position'"
        )
    if "ee_orientation" in m and "ee_position" not in m:
        raise rd.fail(f"{path}.ee_orientation", "only valid together with ee_position")
    if "configuration" in m:
        cname = rd.string(m["configuration"], f"{path}.configuration")
        if cname not in named:
            raise rd.fail(
                f"{path}.configuration",
                f"unknown configuration '{cname}'; known: {', '.join(sorted(named))}",
            )
        q = named[cname]
        bad = robot.within_limits(q)
        if bad:
            raise rd.fail(
                f"{path}.configuration", f"'{cname}' is outside the joint limits: {bad[0]}"
            )
        return Query(configuration=q.copy(), label=cname)
    if "joints" in m:
        return Query(
            configuration=_parse_configuration(rd, m["joints"], f"{path}.joints", robot),
            label="joints",
        )
    pos = rd.vector(
        m["ee_position"], f"{path}.ee_position", 3, low=-MAX_COORDINATE, high=MAX_COORDINATE
    )
    quat = (
        _parse_orientation(rd, m["ee_orientation"], f"{path}.ee_orientation")
        if "ee_orientation" in m
        else None
    )
    return Query(target=EndEffectorTarget(pos, quat), label="ee_position")


def _parse_planner(rd: FieldReader, top: Mapping[str, Any]) -> PlannerSettings:
    m = rd.section(
        top,
        "planner",
        "",
        (
            "name",
            "time_limit",
            "seed",
            "range",
            "goal_bias",
            "rewire_factor",
            "motion_resolution",
            "simplify",
            "clearance",
            "max_iterations",
        ),
    )
    s = PlannerSettings()
    for key, value in m.items():
        fpath = f"planner.{key}"
        if key == "name":
            s.name = rd.string(value, fpath).lower()
            if s.name not in PLANNER_NAMES:
                raise rd.fail(
                    fpath, f"unknown planner {plain(value)}; known: {', '.join(PLANNER_NAMES)}"
                )
        elif key == "simplify":
            s.simplify = rd.boolean(value, fpath)
        elif key in ("seed", "max_iterations"):
            lo, hi = PLANNER_RANGES[key]
            setattr(s, key, rd.integer(value, fpath, minimum=int(lo), maximum=int(hi)))
        else:
            lo, hi = PLANNER_RANGES[key]
            setattr(s, key, rd.number(value, fpath, low=lo, high=hi))
    return s


def _parse_timing(rd: FieldReader, top: Mapping[str, Any]) -> TimingSettings:
    m = rd.section(top, "time_parameterization", "", tuple(TIMING_RANGES))
    t = TimingSettings()
    for key, value in m.items():
        fpath = f"time_parameterization.{key}"
        lo, hi = TIMING_RANGES[key]
        if key == "gridpoints":
            t.gridpoints = rd.integer(value, fpath, minimum=int(lo), maximum=int(hi))
        else:
            v = rd.number(value, fpath, positive=True)
            if not lo <= v <= hi:
                what = "is a fraction of the limit in" if key.endswith("_scale") else "must be in"
                raise rd.fail(fpath, f"{what} [{lo:g}, {hi:g}], got {v:g}")
            setattr(t, key, v)
    return t


# --------------------------------------------------------------------------- footprints
#: Number of points of a circle or the rim of a cylinder's end cap in a footprint.
CIRCLE_POINTS = 72


def _circle(center: np.ndarray, radius: float) -> np.ndarray:
    """Points of a circle in the x-y plane, shape (CIRCLE_POINTS, 2), m."""
    a = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS, endpoint=False)
    return np.asarray(center, dtype=float)[:2] + radius * np.column_stack((np.cos(a), np.sin(a)))


def _hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull of planar points, counter-clockwise, shape (M, 2).

    A degenerate set (all points on a line, e.g. a flat mesh seen edge-on)
    gives its two extreme points (M = 2); a single point gives M = 1.
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if len(pts) == 0:
        return pts
    centred = pts - pts.mean(axis=0)
    if len(pts) >= 3 and np.linalg.matrix_rank(centred, tol=1e-12) == 2:
        try:
            hull = ConvexHull(pts)
        except QhullError:
            pass
        else:
            return np.asarray(pts[hull.vertices])
    # Degenerate: project on the principal direction, keep the extremes.
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    s = centred @ vt[0]
    extremes = pts[[int(np.argmin(s)), int(np.argmax(s))]]
    return np.unique(extremes, axis=0)


def _required(obstacle: Obstacle, field: str) -> float:
    value = getattr(obstacle, field)
    if value is None:
        raise ValueError(f"obstacle {obstacle.name!r} ({obstacle.kind}) has no {field}")
    return float(value)


def _mesh_vertices(obstacle: Obstacle) -> np.ndarray:
    """World-frame vertices of a mesh obstacle, shape (V, 3), m."""
    local = obstacle.mesh().scaled(obstacle.scale)
    world = local @ obstacle.rotation().T + np.asarray(obstacle.position, dtype=np.float64)
    return np.asarray(world)


def obstacle_footprint(obstacle: Obstacle) -> np.ndarray:
    """Outline of an obstacle's projection on the x-y plane.

    Parameters
    ----------
    obstacle : Obstacle
        Any kind of :data:`~hocil.world.OBSTACLE_TYPES`. Mesh files are
        loaded with trimesh and scaled (in the mesh frame) by ``obstacle.scale``.

    Returns
    -------
    ndarray, shape (M, 2)
        Vertices of the convex outline in the world frame, m, counter-clockwise
        for M >= 3. The projection of every kind is convex, so this is exact
        for boxes and meshes and exact up to the circle sampling
        (:data:`CIRCLE_POINTS`) for the round kinds: a box gives the hull of
        its 8 projected corners, a cylinder with a vertical axis a circle and
        otherwise the hull of the rims of its two end caps, a sphere a circle,
        a capsule the hull of two circles of its radius centred on the
        projected ends of its axis segment, a mesh the hull of its vertices.
        A mesh that projects on a segment gives M = 2.

    Raises
    ------
    ValueError
        Unknown kind, or a dimension the kind needs is missing.
    """
    p = np.asarray(obstacle.position, dtype=float)
    kind = obstacle.kind
    if kind == "box":
        if obstacle.size is None:
            raise ValueError(f"obstacle {obstacle.name!r} (box) has no size")
        half = 0.5 * np.asarray(obstacle.size, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        corners = p + (signs * half) @ obstacle.rotation().T
        return _hull_2d(corners[:, :2])
    if kind == "sphere":
        return _circle(p, _required(obstacle, "radius"))
    if kind in ("cylinder", "capsule"):
        r = _required(obstacle, "radius")
        length = _required(obstacle, "length")
        rot = obstacle.rotation()
        axis = rot[:, 2]
        ends = np.array([p - 0.5 * length * axis, p + 0.5 * length * axis])
        if kind == "capsule":
            return _hull_2d(np.vstack([_circle(e, r) for e in ends]))
        if abs(axis[2]) > 1.0 - 1e-9:
            return _circle(p, r)
        a = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS, endpoint=False)
        rim = r * (np.outer(np.cos(a), rot[:, 0]) + np.outer(np.sin(a), rot[:, 1]))
        return _hull_2d(np.vstack([e + rim for e in ends])[:, :2])
    if kind == "mesh":
        return _hull_2d(_mesh_vertices(obstacle)[:, :2])
    raise ValueError(f"obstacle {obstacle.name!r}: unknown kind {kind!r}")
