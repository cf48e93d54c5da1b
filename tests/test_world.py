"""Tests of hocil.world (world files: loading and strict validation)."""

from __future__ import annotations

import copy
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml

from hocil.errors import WorldFileError
from hocil.world import (
    OBSTACLE_TYPES,
    PLANNER_NAMES,
    Obstacle,
    World,
    load_world,
    quaternion_from_rpy,
)

WORLDS_DIR = Path(__file__).resolve().parents[1] / "worlds"
WORLD_FILES = sorted(WORLDS_DIR.glob("*.yaml"))

# A small valid world; every bad file below is derived from it.
SMALL_WORLD = """\
name: small
description: a crate in a small room
robot: mobile_iiwa
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
configurations:
  home: {base_x: -2.0, base_y: 0.5, iiwa_joint_4: -1.0}
obstacles:
  - {name: crate, type: box, size: [0.5, 0.6, 0.7], position: [1.5, 0.0, 0.35]}
  - {name: post, type: cylinder, radius: 0.1, length: 2.0, position: [0.0, 2.0, 1.0]}
  - name: ball
    type: sphere
    radius: 0.2
    position: [0.0, -2.0, 1.0]
    orientation: {rpy: [0.1, 0.2, 0.3]}
start: home
goal: {joints: {base_x: 2.0, base_y: 2.0, iiwa_joint_2: 0.5}}
planner: {name: bi2rrtstar, time_limit: 1.0, seed: 3}
time_parameterization: {velocity_scale: 0.5}
"""


def small_world() -> dict[str, Any]:
    return yaml.safe_load(SMALL_WORLD)


def write(path: Path, data: dict[str, Any] | str) -> Path:
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def unit_quaternion_ok(q: np.ndarray) -> bool:
    return q.shape == (4,) and abs(float(np.linalg.norm(q)) - 1.0) < 1e-9


# ------------------------------------------------------------ bundled worlds
def test_bundled_worlds_exist() -> None:
    names = {p.stem for p in WORLD_FILES}
    assert {"default", "doorway", "empty_room", "four_cubes", "tabletop"} <= names


def check_query(world: World, role: str) -> None:
    query = getattr(world, role)
    assert (query.configuration is None) != (query.target is None), role
    robot = world.robot
    if query.configuration is not None:
        q = query.configuration
        assert q.shape == (robot.n,)
        assert robot.within_limits(q) == []
    else:
        target = query.target
        assert target.position.shape == (3,)
        assert np.all(np.isfinite(target.position))
        if target.quaternion is not None:
            assert unit_quaternion_ok(target.quaternion)


@pytest.mark.parametrize("path", WORLD_FILES, ids=[p.stem for p in WORLD_FILES])
def test_bundled_world_loads(path: Path) -> None:
    world = load_world(path)
    assert world.path == path
    assert world.name == path.stem
    assert world.robot.n >= 7
    check_query(world, "start")
    check_query(world, "goal")
    assert world.planner.name in PLANNER_NAMES
    assert world.planner.time_limit > 0
    assert 0 < world.timing.velocity_scale <= 1
    assert 0 < world.timing.acceleration_scale <= 1

    names = [o.name for o in world.obstacles]
    assert len(names) == len(set(names))
    for ob in world.obstacles:
        assert ob.kind in OBSTACLE_TYPES
        assert ob.position.shape == (3,)
        assert unit_quaternion_ok(ob.quaternion)
        rot = ob.rotation()
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        if ob.kind == "box":
            assert ob.size is not None and ob.size.shape == (3,) and np.all(ob.size > 0)
        if ob.kind in ("sphere", "cylinder", "capsule"):
            assert ob.radius is not None and ob.radius > 0
        if ob.kind in ("cylinder", "capsule"):
            assert ob.length is not None and ob.length > 0
        if ob.kind == "mesh":
            assert ob.mesh_file is not None and ob.mesh_file.is_file()
            assert np.all(ob.scale > 0)

    if world.robot.is_planar:
        assert world.base_bounds is not None
        (x0, x1), (y0, y1) = world.base_bounds
        assert x0 < x1 and y0 < y1
        np.testing.assert_array_equal(world.robot.limits.lower[:2], [x0, y0])
        np.testing.assert_array_equal(world.robot.limits.upper[:2], [x1, y1])
    else:
        assert world.base_bounds is None


def test_bundled_worlds_have_obstacles_except_empty_room() -> None:
    for path in WORLD_FILES:
        world = load_world(path)
        if path.stem == "empty_room":
            assert world.obstacles == []
        else:
            assert len(world.obstacles) > 0, path


# ------------------------------------------------------------- small world
def test_small_world_values(tmp_path: Path) -> None:
    world = load_world(write(tmp_path / "small.yaml", SMALL_WORLD))
    robot = world.robot
    nominal = robot.named_configurations["nominal"]
    start = nominal.copy()
    start[[0, 1, robot.joint_names.index("iiwa_joint_4")]] = [-2.0, 0.5, -1.0]
    np.testing.assert_array_equal(world.start.configuration, start)
    assert world.start.label == "home"
    goal = nominal.copy()
    goal[[0, 1, robot.joint_names.index("iiwa_joint_2")]] = [2.0, 2.0, 0.5]
    np.testing.assert_array_equal(world.goal.configuration, goal)
    assert world.base_bounds == ((-3.0, 3.0), (-3.0, 3.0))
    assert [o.name for o in world.obstacles] == ["crate", "post", "ball"]
    np.testing.assert_array_equal(world.obstacles[0].size, [0.5, 0.6, 0.7])
    np.testing.assert_allclose(
        world.obstacles[2].rotation(), pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), atol=1e-12
    )
    assert world.planner.seed == 3
    assert world.planner.time_limit == 1.0
    assert world.timing.velocity_scale == 0.5


def test_mesh_obstacle_relative_to_world_file(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    shutil.copy(WORLDS_DIR / "meshes" / "mug.stl", tmp_path / "meshes" / "mug.stl")
    data = small_world()
    data["obstacles"].append(
        {
            "name": "mug",
            "type": "mesh",
            "file": "meshes/mug.stl",
            "scale": [1.0, 2.0, 0.5],
            "position": [1.0, 1.0, 0.5],
        }
    )
    world = load_world(write(tmp_path / "w.yaml", data))
    mug = world.obstacles[-1]
    assert mug.mesh_file == tmp_path / "meshes" / "mug.stl"
    np.testing.assert_array_equal(mug.scale, [1.0, 2.0, 0.5])


# --------------------------------------------------------------- bad files
Mutation = Callable[[dict[str, Any]], dict[str, Any] | str]


def _set(path: tuple[Any, ...], value: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> dict[str, Any]:
        target = d
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
        return d

    return mutate


def _at(path: tuple[Any, ...], value: Any) -> tuple[Mutation, str]:
    """Set the value at ``path``; the error must name that path as its field."""
    field = ""
    for key in path:
        field += f"[{key}]" if isinstance(key, int) else (f".{key}" if field else key)
    return _set(path, value), field


def _delete(key: str) -> Mutation:
    def mutate(d: dict[str, Any]) -> dict[str, Any]:
        del d[key]
        return d

    return mutate


def _duplicate_obstacle(d: dict[str, Any]) -> dict[str, Any]:
    d["obstacles"].append(copy.deepcopy(d["obstacles"][0]))
    return d


def _invalid_yaml(d: dict[str, Any]) -> str:
    return SMALL_WORLD.replace("bounds: {x: [-3.0, 3.0]", "bounds: {x: [-3.0, 3.0")


def _missing_mesh(d: dict[str, Any]) -> dict[str, Any]:
    d["obstacles"][0] = {
        "name": "mug",
        "type": "mesh",
        "file": "meshes/no_such_mug.stl",
        "position": [1, 1, 0],
    }
    return d


# (id, mutation, field, substring of the reason); _at gives the mutation and its field
BAD_FILES: list[Any] = [
    ("missing_robot", _delete("robot"), "robot", "missing required key"),
    ("missing_start", _delete("start"), "start", "missing required key"),
    ("missing_goal", _delete("goal"), "goal", "missing required key"),
    ("missing_bounds", _delete("bounds"), "bounds", "missing required key"),
    ("negative_box_size", *_at(("obstacles", 0, "size", 1), -0.6), "must be positive"),
    ("zero_radius", *_at(("obstacles", 1, "radius"), 0.0), "must be positive"),
    ("unknown_planner", *_at(("planner", "name"), "dijkstra"), "unknown planner 'dijkstra'"),
    ("missing_mesh", _missing_mesh, "obstacles[0].file", "file does not exist"),
    (
        "goal_outside_limits",
        _set(("goal",), {"joints": {"iiwa_joint_2": 3.0}}),
        "goal.joints.iiwa_joint_2",
        "outside the joint limits",
    ),
    (
        "goal_list_outside_limits",
        _set(("goal",), {"joints": [0.0] * 6 + [2.5] + [0.0] * 3}),
        "goal.joints[6]",
        "outside the joint limits",
    ),
    (
        "named_config_outside_bounds",
        _set(("configurations", "home", "base_x"), 3.5),
        "configurations.home.base_x",
        "outside the joint limits",
    ),
    (
        "unknown_joint",
        _set(("goal",), {"joints": {"iiwa_joint_8": 0.0}}),
        "goal.joints.iiwa_joint_8",
        "unknown key",
    ),
    ("unknown_top_level_key", *_at(("colour",), "red"), "unknown key"),
    ("unknown_obstacle_key", *_at(("obstacles", 0, "colour"), "red"), "unknown key"),
    (
        "unknown_obstacle_type",
        _set(("obstacles", 0, "type"), "pyramid"),
        "obstacles[0].type",
        "unknown obstacle type 'pyramid'",
    ),
    ("property_of_other_type", *_at(("obstacles", 0, "radius"), 0.3), "not a property of a box"),
    ("string_for_number", *_at(("planner", "time_limit"), "fast"), "expected a number"),
    ("bool_for_number", *_at(("obstacles", 0, "position", 2), True), "expected a number"),
    (
        "short_vector",
        _set(("obstacles", 0, "position"), [1.0, 2.0]),
        "obstacles[0].position",
        "expected a list of 3 numbers",
    ),
    ("invalid_yaml", _invalid_yaml, "", "not valid YAML"),
    (
        "non_unit_quaternion",
        _set(("obstacles", 2, "orientation"), {"quaternion": [1, 1, 0, 0]}),
        "obstacles[2].orientation.quaternion",
        "unit norm",
    ),
    (
        "duplicate_obstacle_names",
        _duplicate_obstacle,
        "obstacles[3].name",
        "duplicate obstacle name 'crate'",
    ),
    ("bounds_reversed", *_at(("bounds", "x"), [3.0, -3.0]), "lower bound must be below upper"),
    ("bounds_empty", *_at(("bounds", "y"), [1.0, 1.0]), "lower bound must be below upper"),
    (
        "unknown_named_configuration",
        _set(("start",), "nowhere"),
        "start.configuration",
        "unknown configuration 'nowhere'",
    ),
    ("unknown_builtin_robot", _set(("robot",), "r2d2"), "robot.builtin", "unknown robot 'r2d2'"),
    (
        "bad_ee_frame",
        _set(("robot",), {"builtin": "mobile_iiwa", "ee_frame": "nope"}),
        "robot.ee_frame",
        "end-effector frame 'nope'",
    ),
    (
        "unknown_base_type",
        _set(
            ("robot",),
            {"urdf": "$EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf", "base": "floating"},
        ),
        "robot.base",
        "unknown base type 'floating'",
    ),
    (
        "missing_urdf",
        _set(("robot",), {"urdf": "no_such_robot.urdf"}),
        "robot.urdf",
        "file does not exist",
    ),
    ("negative_clearance", *_at(("planner", "clearance"), -0.01), "must be non-negative"),
    (
        "velocity_scale_above_one",
        _set(("time_parameterization", "velocity_scale"), 1.5),
        "time_parameterization.velocity_scale",
        "fraction",
    ),
    ("negative_seed", *_at(("planner", "seed"), -1), "must be >= 0"),
    (
        "two_goal_kinds",
        _set(("goal", "ee_position"), [1.0, 1.0, 1.0]),
        "goal",
        "give exactly one of",
    ),
    ("configurations_not_a_mapping", *_at(("configurations",), [1, 2]), "expected a mapping"),
]


def _case_id(case: Any) -> str:
    return case.values[0] if hasattr(case, "values") else case[0]


@pytest.mark.parametrize(
    ("case", "mutate", "field", "reason"), BAD_FILES, ids=[_case_id(c) for c in BAD_FILES]
)
def test_bad_world_file(
    tmp_path: Path, case: str, mutate: Mutation, field: str, reason: str
) -> None:
    path = write(tmp_path / f"{case}.yaml", mutate(small_world()))
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    err = info.value
    message = str(err)
    assert err.file == str(path)
    assert err.field == field
    assert reason in err.reason
    assert str(path) in message
    assert reason in message
    if field:
        assert f"'{field}'" in message
    else:
        assert "top level" in message


def test_missing_world_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "missing.yaml"
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    assert info.value.file == str(path)
    assert info.value.field == ""
    assert str(path) in str(info.value)
    assert "file not found" in str(info.value)


def test_small_world_is_valid(tmp_path: Path) -> None:
    # The bad files above fail because of their mutation, not because of the base text.
    load_world(write(tmp_path / "small.yaml", SMALL_WORLD))
    load_world(write(tmp_path / "dumped.yaml", small_world()))


# ------------------------------------------------------------- orientation
def test_quaternion_from_rpy_matches_pinocchio() -> None:
    rng = np.random.default_rng(11)
    rpys = np.concatenate(
        [
            rng.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi], (200, 3)),
            rng.uniform(-2 * np.pi, 2 * np.pi, (100, 3)),
            np.array([[0, 0, 0], [np.pi, 0, 0], [0, np.pi / 2, 0], [0, -np.pi / 2, 0.3]]),
        ]
    )
    for rpy in rpys:
        quat = quaternion_from_rpy(rpy)
        assert unit_quaternion_ok(quat)
        expected = pin.rpy.rpyToMatrix(*rpy)
        ob = Obstacle(name="o", kind="sphere", position=np.zeros(3), quaternion=quat, radius=1.0)
        np.testing.assert_allclose(ob.rotation(), expected, atol=1e-12)
        w, x, y, z = quat
        np.testing.assert_allclose(pin.Quaternion(w, x, y, z).matrix(), expected, atol=1e-12)


def test_quaternion_orientation_is_normalised(tmp_path: Path) -> None:
    data = small_world()
    raw = [0.7071, 0.0, 0.0, 0.7072]
    data["obstacles"][2]["orientation"] = {"quaternion": raw}
    ob = load_world(write(tmp_path / "w.yaml", data)).obstacles[2]
    assert unit_quaternion_ok(ob.quaternion)
    np.testing.assert_allclose(ob.quaternion, np.array(raw) / np.linalg.norm(raw))
    np.testing.assert_allclose(ob.rotation(), pin.rpy.rpyToMatrix(0, 0, np.pi / 2), atol=2e-4)


def test_planner_names_are_the_registry_names() -> None:
    """The world-file vocabulary (the core cannot import hocil_plan) is the planner registry."""
    from hocil_plan.planning import PLANNERS

    assert PLANNER_NAMES == PLANNERS.names()
