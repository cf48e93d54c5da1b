"""MoveIt / MotionBenchMaker import: hand-checked poses, the ACM, malformed files, discovery."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hocil.errors import SceneFileError, SuiteError
from hocil_plan.bench.moveit import load_moveit_problem, load_robot_config
from hocil_plan.bench.problems import discover, load_suite
from hocil_plan.collision import CollisionChecker

DATA = Path(__file__).resolve().parent / "data" / "moveit"
POSES = DATA / "poses"
SIMPLE = DATA / "simple"


def _obstacles_hit(world: Any, q: np.ndarray) -> set[str]:
    checker = CollisionChecker(world.robot, world.obstacles)
    return {
        b.split(":", 1)[1]
        for _, b in checker.colliding_pairs(q, margin=0.0)
        if b.startswith("obstacle:")
    }


def test_round_trip_obstacle_poses_give_the_hand_checked_collisions() -> None:
    world = load_moveit_problem(POSES / "scene0001.yaml", POSES / "request0001.yaml")
    assert world.robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    q = np.array([0, 0, 0, -0.1, 0, 1.5, 0.0])
    np.testing.assert_allclose(world.start.configuration, q)
    # The upright arm alone is free (fingers locked at 0.035 m, SRDF exclusions).
    assert CollisionChecker(world.robot, []).colliding_pairs(q, margin=0.0) == []
    # Orientation order (x, y, z, w), cylinder [height, radius], frames via
    # fixed_frame_transforms and the object pose: each free_*/hit_* pair differs in one.
    assert _obstacles_hit(world, q) == {"hit_cube", "hit_rod", "hit_disc", "hit_framed"}
    by_name = {o.name: o for o in world.obstacles}
    disc = by_name["hit_disc"]
    assert (disc.radius, disc.length) == (0.3, 0.02)
    np.testing.assert_allclose(by_name["hit_framed"].position, [0.0, 0.0, 0.6])
    np.testing.assert_allclose(by_name["free_ball"].position, [0.45, 0.0, 0.4])
    # A quarter turn about z maps the rod's x axis onto y.
    np.testing.assert_allclose(by_name["hit_rod"].rotation() @ [1, 0, 0], [0, 1, 0], atol=1e-7)


def test_acm_pairs_are_excluded_from_self_collision() -> None:
    world = load_moveit_problem(SIMPLE / "scene0001.yaml", SIMPLE / "request0001.yaml")
    assert ("panda_hand_0", "panda_link0_0") in world.robot.allowed_pairs
    # The cached model shared by other problems is not modified.
    other = load_moveit_problem(POSES / "scene0001.yaml", POSES / "request0001.yaml")
    assert ("panda_hand_0", "panda_link0_0") not in other.robot.allowed_pairs


def test_acm_robot_object_entries_are_not_checked(tmp_path: Path) -> None:
    from hocil_plan.pipeline import make_checker

    def allow(scene: dict[str, Any]) -> None:
        # hit_cube touches panda_link2 and panda_link3 at the start (see the
        # round-trip test); allow only link2 <-> hit_cube, and hit_rod with
        # everything through a default entry.
        scene["allowed_collision_matrix"] = {
            "entry_names": ["panda_link2", "hit_cube"],
            "entry_values": [[False, True], [True, False]],
            "default_entry_names": ["hit_rod"],
            "default_entry_values": [True],
        }

    folder = tmp_path / "acm"
    folder.mkdir()
    scene = yaml.safe_load((POSES / "scene0001.yaml").read_text())
    allow(scene)
    (folder / "scene0001.yaml").write_text(yaml.safe_dump(scene))
    shutil.copy(POSES / "request0001.yaml", folder / "request0001.yaml")
    world = load_moveit_problem(folder / "scene0001.yaml", folder / "request0001.yaml")
    assert ("panda_link2", "hit_cube") in world.allowed_contacts
    q = np.array([0, 0, 0, -0.1, 0, 1.5, 0.0])
    pairs = make_checker(world).colliding_pairs(q, margin=0.0)
    assert ("panda_link2_0", "obstacle:hit_cube") not in pairs
    assert ("panda_link3_0", "obstacle:hit_cube") in pairs  # not allowed: still checked
    assert not any(b == "obstacle:hit_rod" for _, b in pairs)
    assert ("panda_link2_0", "obstacle:hit_disc") in pairs


def test_invalid_start_is_reported_and_skipped_not_crashed_on() -> None:
    suite = load_suite(discover([POSES, SIMPLE]))
    assert [p.ref.problem_id for p in suite.problems] == ["simple/0001"]
    (skipped,) = suite.skipped
    assert skipped.ref.problem_id == "poses/0001"
    assert "start" in skipped.reason and "obstacle:hit_cube" in skipped.reason


def _mutated(tmp_path: Path, scene_edit: Any = None, request_edit: Any = None) -> tuple[Path, Path]:
    folder = tmp_path / "bad"
    folder.mkdir()
    scene = yaml.safe_load((SIMPLE / "scene0001.yaml").read_text())
    request = yaml.safe_load((SIMPLE / "request0001.yaml").read_text())
    if scene_edit:
        scene_edit(scene)
    if request_edit:
        request_edit(request)
    (folder / "scene0001.yaml").write_text(yaml.safe_dump(scene))
    (folder / "request0001.yaml").write_text(yaml.safe_dump(request))
    return folder / "scene0001.yaml", folder / "request0001.yaml"


def _box(scene: dict[str, Any]) -> dict[str, Any]:
    return scene["world"]["collision_objects"][1]["primitives"][0]


@pytest.mark.parametrize(
    ("scene_edit", "request_edit", "which", "field", "words"),
    [
        (
            lambda s: _box(s).update(dimensions=[0.1, 0.2]),
            None,
            "scene",
            "world.collision_objects[1].primitives[0].dimensions",
            "3 dimension",
        ),
        (
            lambda s: _box(s).update(type="cone"),
            None,
            "scene",
            "world.collision_objects[1].primitives[0].type",
            "unsupported primitive",
        ),
        (
            lambda s: _box(s).pop("dimensions"),
            None,
            "scene",
            "world.collision_objects[1].primitives[0].dimensions",
            "missing",
        ),
        (
            lambda s: s["world"]["collision_objects"][0]["primitive_poses"][0].update(
                orientation=[0, 0, 0, 0]
            ),
            None,
            "scene",
            "world.collision_objects[0].primitive_poses[0].orientation",
            "zero norm",
        ),
        (
            lambda s: s["world"]["collision_objects"][0].update(header={"frame_id": "panda_hand"}),
            None,
            "scene",
            "world.collision_objects[0].header.frame_id",
            "moves with the robot",
        ),
        (
            lambda s: s["allowed_collision_matrix"]["entry_values"][1].__setitem__(0, False),
            None,
            "scene",
            "allowed_collision_matrix.entry_values[1][0]",
            "must be symmetric",
        ),
        (
            lambda s: s["allowed_collision_matrix"]["entry_values"][1].__setitem__(0, [True]),
            None,
            "scene",
            "allowed_collision_matrix.entry_values[1][0]",
            "true or false",
        ),
        (None, lambda r: r.pop("goal_constraints"), "request", "goal_constraints", "missing"),
        (
            None,
            lambda r: r["goal_constraints"][0]["joint_constraints"][0].update(joint_name="elbow"),
            "request",
            "goal_constraints[0].joint_constraints",
            "not a movable joint",
        ),
        (
            None,
            lambda r: r["start_state"]["joint_state"]["position"].pop(),
            "request",
            "start_state.joint_state.position",
            "9 joint names",
        ),
    ],
)
def test_malformed_scene_gives_a_clear_error(
    tmp_path: Path, scene_edit: Any, request_edit: Any, which: str, field: str, words: str
) -> None:
    scene, request = _mutated(tmp_path, scene_edit, request_edit)
    with pytest.raises(SceneFileError) as info:
        load_moveit_problem(scene, request)
    err = info.value
    assert err.file == str(scene if which == "scene" else request)
    assert err.field == field
    assert words in str(err) and field in str(err) and err.file in str(err)


def test_not_yaml_and_missing_partner_are_reported(tmp_path: Path) -> None:
    folder = tmp_path / "set"
    folder.mkdir()
    shutil.copy(SIMPLE / "scene0001.yaml", folder / "scene0001.yaml")
    shutil.copy(SIMPLE / "request0001.yaml", folder / "request0001.yaml")
    (folder / "scene0002.yaml").write_text("world: [unclosed\n")
    with pytest.raises(SuiteError, match=r"no matching request0002\.yaml"):
        discover([folder])
    (folder / "request0002.yaml").write_text((SIMPLE / "request0001.yaml").read_text())
    refs = discover([folder])
    assert [r.problem_id for r in refs] == ["set/0001", "set/0002"]
    with pytest.raises(SceneFileError, match=r"scene0002\.yaml: top level: not valid YAML"):
        load_suite(refs)


def test_problem_ids_agree_for_a_folder_and_a_single_file() -> None:
    (from_folder,) = discover([SIMPLE])
    (from_file,) = discover([SIMPLE / "request0001.yaml"])
    assert from_folder == from_file


def test_robot_yaml_sets_robot_and_planner_settings(tmp_path: Path) -> None:
    folder = tmp_path / "ur"
    folder.mkdir()
    (folder / "robot.yaml").write_text(
        "urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf\n"
        "srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf\n"
        "planner: {motion_resolution: 0.01, clearance: 0.0}\n"
    )
    for name in ("scene0001.yaml", "request0001.yaml"):
        shutil.copy(SIMPLE / name, folder / name)
    (ref,) = discover([folder])
    assert ref.robot is not None and ref.robot.motion_resolution == 0.01
    suite = load_suite([ref])
    assert suite.problems[0].resolution == 0.01
    (folder / "robot.yaml").write_text("urdf: missing.urdf\n")
    with pytest.raises(SceneFileError, match="urdf"):
        load_robot_config(folder / "robot.yaml")


def test_mesh_objects_from_a_resource_file_and_inline(tmp_path: Path) -> None:
    mug = Path(__file__).resolve().parents[1] / "worlds" / "meshes" / "mug.stl"
    # A tetrahedron of 0.2 m around its placement, inline (shape_msgs/Mesh).
    tetra = {
        "vertices": [[0.1, 0.1, 0.1], [-0.1, -0.1, 0.1], [-0.1, 0.1, -0.1], [0.1, -0.1, -0.1]],
        "triangles": [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    }

    def mesh_object(oid: str, mesh: dict[str, Any], x: float) -> dict[str, Any]:
        return {
            "header": {"frame_id": "world"},
            "id": oid,
            "meshes": [mesh],
            "mesh_poses": [{"position": [x, 0.0, 0.5], "orientation": [0, 0, 0, 1]}],
        }

    scene = yaml.safe_load((POSES / "scene0001.yaml").read_text())
    scene["world"]["collision_objects"] = [
        mesh_object("hit_mug", {"resource": f"file://{mug}", "dimensions": [1.5, 1.5, 1.5]}, 0.0),
        mesh_object("free_mug", {"resource": str(mug)}, 0.6),
        mesh_object("hit_tetra", tetra, 0.05),
        mesh_object("free_tetra", tetra, -0.6),
    ]
    (tmp_path / "scene0001.yaml").write_text(yaml.safe_dump(scene))
    shutil.copy(POSES / "request0001.yaml", tmp_path / "request0001.yaml")
    world = load_moveit_problem(tmp_path / "scene0001.yaml", tmp_path / "request0001.yaml")
    kinds = {o.name: (o.kind, tuple(o.scale)) for o in world.obstacles}
    assert kinds["hit_mug"] == ("mesh", (1.5, 1.5, 1.5)) and kinds["hit_tetra"][0] == "mesh"
    q = np.array([0, 0, 0, -0.1, 0, 1.5, 0.0])
    assert _obstacles_hit(world, q) == {"hit_mug", "hit_tetra"}
    scene["world"]["collision_objects"][2]["meshes"][0]["triangles"][0] = [0, 1, 9]
    (tmp_path / "scene0001.yaml").write_text(yaml.safe_dump(scene))
    with pytest.raises(SceneFileError, match=r"meshes\[0\]\.triangles\[0\]\[2\]': index 9"):
        load_moveit_problem(tmp_path / "scene0001.yaml", tmp_path / "request0001.yaml")


# ------------------------------------------------------- bounded, strictly typed fields (issue 13)
OBJ0 = "world.collision_objects[0]"


def _inline_mesh(scene: dict[str, Any], triangles: list[Any]) -> None:
    scene["world"]["collision_objects"].append(
        {
            "id": "tetra",
            "meshes": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "triangles": triangles}],
            "mesh_poses": [{"position": [2, 0, 0]}],
        }
    )


@pytest.mark.parametrize(
    ("scene_edit", "request_edit", "which", "field", "words"),
    [
        (lambda s: _box(s).update(dimensions=[0.1, 1e5, 0.1]), None, "scene",
         "world.collision_objects[1].primitives[0].dimensions[1]", "at most 10000"),
        (lambda s: _box(s).update(dimensions=[0.1, 0.0, 0.1]), None, "scene",
         "world.collision_objects[1].primitives[0].dimensions[1]", "positive"),
        (lambda s: s["world"]["collision_objects"][0]["primitive_poses"][0].update(
            position=[0.0, 2e4, 0.0]), None, "scene",
         f"{OBJ0}.primitive_poses[0].position[1]", "must be in [-10000, 10000], got 20000"),
        (lambda s: s["world"]["collision_objects"][0]["primitive_poses"][0].update(
            orientation=[0, 0, float("nan"), 1]), None, "scene",
         f"{OBJ0}.primitive_poses[0].orientation[2]", "finite"),
        (lambda s: s["world"]["collision_objects"][0]["primitive_poses"][0].update(
            orientation={"x": 0, "y": 0, "z": 0, "w": "one"}), None, "scene",
         f"{OBJ0}.primitive_poses[0].orientation.w", "expected a number"),
        (lambda s: s.update(world=5), None, "scene", "world", "expected a mapping"),
        (lambda s: s["world"]["collision_objects"][0].update(header=[]), None, "scene",
         f"{OBJ0}.header", "expected a mapping"),
        (lambda s: s["fixed_frame_transforms"][0].update(header="panda_link0"), None, "scene",
         "fixed_frame_transforms[0].header", "expected a mapping"),
        (lambda s: s.update(robot_state="ready"), None, "scene", "robot_state",
         "expected a mapping"),
        (lambda s: s["robot_state"]["joint_state"]["position"].__setitem__(0, 1e300), None,
         "scene", "robot_state.joint_state.position[0]", "must be in"),
        (lambda s: _inline_mesh(s, [[0, 1, float("nan")]]), None, "scene",
         "world.collision_objects[2].meshes[0].triangles[0][2]", "integer index"),
        (lambda s: _inline_mesh(s, [[0, 1, 1e300]]), None, "scene",
         "world.collision_objects[2].meshes[0].triangles[0][2]", "outside"),
        (None, lambda r: r.update(start_state=[1, 2]), "request", "start_state",
         "expected a mapping"),
        (None, lambda r: r.update(group_name=["panda_arm"]), "request", "group_name",
         "expected a string"),
        (None, lambda r: r["goal_constraints"][0]["joint_constraints"][0].update(
            position=float("inf")), "request",
         "goal_constraints[0].joint_constraints[0].position", "finite"),
    ],
)  # fmt: skip
def test_out_of_range_and_mistyped_fields_give_a_clear_error(
    tmp_path: Path, scene_edit: Any, request_edit: Any, which: str, field: str, words: str
) -> None:
    scene, request = _mutated(tmp_path, scene_edit, request_edit)
    with pytest.raises(SceneFileError) as info:
        load_moveit_problem(scene, request)
    err = info.value
    assert err.file == str(scene if which == "scene" else request)
    assert err.field == field, str(err)
    assert words in str(err) and field in str(err) and err.file in str(err)
    assert "np.float64" not in str(err)


@pytest.mark.parametrize(
    ("content", "words"),
    [(b"world: {}\nname: \xe9t\xe9\n", "not UTF-8"), (b"\x1f\x8b\x08\x00rest", "gzip")],
)
def test_binary_or_non_utf8_scene_is_a_scene_file_error(
    tmp_path: Path, content: bytes, words: str
) -> None:
    scene, request = _mutated(tmp_path)
    scene.write_bytes(content)
    with pytest.raises(SceneFileError, match=words) as info:
        load_moveit_problem(scene, request)
    assert info.value.file == str(scene)


PANDA_SRDF = "$EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf"


@pytest.mark.parametrize(
    ("robot_yaml", "field", "words"),
    [
        ("planner: 5\n", "planner", "expected a mapping"),
        ("planner: {clearance: 5.0}\n", "planner.clearance", "must be in [0, 1]"),
        ("planner: {motion_resolution: 0}\n", "planner.motion_resolution", "must be in"),
        ("planner: {motion_resolution: .inf}\n", "planner.motion_resolution", "finite"),
        ("planner: {range: -1}\n", "planner.range", "must be in"),
        ("package_dirs: here\n", "package_dirs", "expected a list"),
        (f"urdf: {'x' * 300}.urdf\n", "urdf", "cannot read"),
        ("urdf: [a.urdf]\n", "urdf", "expected a string"),
    ],
)
def test_malformed_robot_yaml(tmp_path: Path, robot_yaml: str, field: str, words: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(robot_yaml)
    with pytest.raises(SceneFileError) as info:
        load_robot_config(path)
    err = info.value
    assert err.file == str(path) and err.field == field
    assert words in str(err) and str(path) in str(err)


@pytest.mark.parametrize(
    ("urdf", "srdf", "words"),
    [
        (b"\x7fELF\x02\x01\x01", None, "ELF executable"),
        (b"<robot name='x'><link name='a'/><joint name='j'/></robot>", None, "joint[j].type"),
        (None, b"<robot><group_state name='ready'><joint name='panda_joint1' value='abc'/>"
               b"</group_state></robot>", "group_state[ready].joint[panda_joint1].value"),
        (None, b"<robot><disable_collisions link1='panda_link0' link2='gripper'/></robot>",
         "disable_collisions[0].link2: names no link"),
    ],
)  # fmt: skip
def test_malformed_robot_files_behind_robot_yaml(
    tmp_path: Path, urdf: bytes | None, srdf: bytes | None, words: str
) -> None:
    scene, request = _mutated(tmp_path)
    lines = []
    if urdf is not None:
        (tmp_path / "bad.urdf").write_bytes(urdf)
        lines.append("urdf: bad.urdf")
    if srdf is not None:
        (tmp_path / "bad.srdf").write_bytes(srdf)
        lines += ["urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf", "srdf: bad.srdf"]
    (tmp_path / "robot.yaml").write_text("\n".join(lines) + "\n")
    config = load_robot_config(tmp_path / "robot.yaml")
    with pytest.raises(SceneFileError) as info:
        load_moveit_problem(scene, request, config)
    err = info.value
    robot_file = tmp_path / ("bad.urdf" if urdf is not None else "bad.srdf")
    field = "urdf" if urdf is not None else "srdf"  # the robot.yaml key naming the bad file
    assert err.file == str(tmp_path / "robot.yaml") and err.field == field
    assert str(robot_file) in str(err) and words in str(err), str(err)
