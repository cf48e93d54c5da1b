"""Tests of hocil.robot (kinematic and collision models)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from hocil.errors import RobotFileError, RobotModelError
from hocil.robot import BASE_JOINTS, RobotModel, RobotSpec, example_robot_data_dir
from hocil.robots.mobile_iiwa import BASE_PARAMETERS
from hocil_plan.collision import CollisionChecker

ARM_LIMITS_DEG = np.array([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
ARM_SPEEDS_DEG = np.array([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
FLANGE_HEIGHT = BASE_PARAMETERS.mount_height + 0.36 + 0.42 + 0.40 + 0.126


def panda_spec(base: str = "fixed", **kwargs: object) -> RobotSpec:
    d = example_robot_data_dir()
    assert d is not None, "example-robot-data is a dependency"
    return RobotSpec(
        urdf=d / "panda_description/urdf/panda.urdf",
        srdf=d / "panda_description/srdf/panda.srdf",
        base=base,
        ee_frame="panda_hand",
        package_dirs=[d.parent.parent],
        **kwargs,  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module")
def iiwa() -> RobotModel:
    return RobotModel(RobotSpec(builtin="mobile_iiwa"))


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel(panda_spec("fixed"))


@pytest.fixture(scope="module")
def panda_planar() -> RobotModel:
    return RobotModel(panda_spec("planar"))


def random_q(robot: RobotModel, rng: np.random.Generator, base_box: float = 5.0) -> np.ndarray:
    lo, hi = robot.limits.lower.copy(), robot.limits.upper.copy()
    if robot.is_planar:
        lo[:2] = np.maximum(lo[:2], -base_box)
        hi[:2] = np.minimum(hi[:2], base_box)
    return rng.uniform(lo, hi)


def base_se3(x: float, y: float, yaw: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, 0.0]))


# -------------------------------------------------------------- mobile iiwa
def test_mobile_iiwa_coordinates(iiwa: RobotModel) -> None:
    assert iiwa.n == 10
    assert iiwa.joint_names == (
        "base_x",
        "base_y",
        "base_yaw",
        *(f"iiwa_joint_{i}" for i in range(1, 8)),
    )
    assert iiwa.joint_names[:3] == BASE_JOINTS
    assert iiwa.is_planar
    assert iiwa.model.nq == iiwa.model.nv == 10
    assert iiwa.ee_frame == "iiwa_flange"


def test_mobile_iiwa_arm_limits_are_kuka_iiwa14(iiwa: RobotModel) -> None:
    lim = np.deg2rad(ARM_LIMITS_DEG)
    np.testing.assert_allclose(iiwa.limits.lower[3:], -lim, atol=1e-8)
    np.testing.assert_allclose(iiwa.limits.upper[3:], lim, atol=1e-8)
    np.testing.assert_allclose(iiwa.limits.velocity[3:], np.deg2rad(ARM_SPEEDS_DEG), atol=1e-8)
    assert np.all(iiwa.limits.acceleration > 0)
    assert np.all(iiwa.limits.velocity > 0)
    # The base yaw is a revolute joint limited to one turn.
    assert iiwa.limits.lower[2] == pytest.approx(-np.pi)
    assert iiwa.limits.upper[2] == pytest.approx(np.pi)


def test_mobile_iiwa_flange_above_base_at_zero(iiwa: RobotModel) -> None:
    rng = np.random.default_rng(0)
    for k in range(20):
        q = np.zeros(iiwa.n)
        if k:
            q[:3] = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        pose = iiwa.ee_pose(q)
        np.testing.assert_allclose(pose.translation, [q[0], q[1], FLANGE_HEIGHT], atol=1e-9)
        # The flange z axis points straight up.
        np.testing.assert_allclose(pose.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(iiwa.ee_position(q), pose.translation, atol=0)
    assert FLANGE_HEIGHT == pytest.approx(2.106)


@pytest.mark.parametrize("robot_name", ["iiwa", "panda_planar"])
def test_base_moves_end_effector_rigidly(robot_name: str, request: pytest.FixtureRequest) -> None:
    robot: RobotModel = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = random_q(robot, rng)
        q2 = q.copy()
        q2[:3] = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        b1, b2 = base_se3(*q[:3]), base_se3(*q2[:3])
        ee1, ee2 = robot.ee_pose(q), robot.ee_pose(q2)
        # The pose relative to the base does not depend on the base coordinates ...
        rel1, rel2 = b1.inverse() * ee1, b2.inverse() * ee2
        np.testing.assert_allclose(rel1.homogeneous, rel2.homogeneous, atol=1e-9)
        # ... so moving the base moves the flange by the same rigid motion.
        moved = b2 * b1.inverse() * ee1
        np.testing.assert_allclose(moved.homogeneous, ee2.homogeneous, atol=1e-9)
        # The base position is the (x, y) coordinates.
        np.testing.assert_array_equal(robot.base_position(q2), q2[:2])


def test_mobile_iiwa_nominal_is_collision_free(iiwa: RobotModel) -> None:
    checker = CollisionChecker(iiwa, [])
    nominal = iiwa.named_configurations["nominal"]
    assert nominal.shape == (10,)
    np.testing.assert_array_equal(nominal[:3], 0.0)
    assert iiwa.within_limits(nominal) == []
    assert checker.is_valid(nominal)
    assert checker.colliding_pairs(nominal) == []
    assert checker.min_clearance(nominal).distance > 0


def test_mobile_iiwa_self_collision_is_detected(iiwa: RobotModel) -> None:
    # The arm folded down onto the chassis collides with it (and the pair is not allowed).
    checker = CollisionChecker(iiwa, [])
    q = np.zeros(iiwa.n)
    q[iiwa.joint_names.index("iiwa_joint_2")] = 2.0
    q[iiwa.joint_names.index("iiwa_joint_4")] = -2.0
    assert not checker.is_valid(q)
    assert checker.colliding_pairs(q) != []


def test_set_base_bounds(iiwa: RobotModel) -> None:
    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    robot.set_base_bounds((-2.0, 3.0), (-1.0, 4.0))
    np.testing.assert_array_equal(robot.limits.lower[:2], [-2.0, -1.0])
    np.testing.assert_array_equal(robot.limits.upper[:2], [3.0, 4.0])
    np.testing.assert_array_equal(robot.limits.lower[2:], iiwa.limits.lower[2:])
    q = robot.named_configurations["nominal"].copy()
    q[0] = 3.5
    assert robot.within_limits(q) != [] and "base_x" in robot.within_limits(q)[0]
    np.testing.assert_array_equal(robot.clip(q)[0], 3.0)
    with pytest.raises(RobotModelError):
        RobotModel(panda_spec("fixed")).set_base_bounds((0, 1), (0, 1))


# ----------------------------------------------------------------- Jacobian
def rotation_log_difference(r_plus: np.ndarray, r_minus: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking r_minus to r_plus."""
    return np.array(pin.log3(r_plus @ r_minus.T))


@pytest.mark.parametrize("robot_name", ["iiwa", "panda", "panda_planar"])
def test_ee_jacobian_matches_finite_differences(
    robot_name: str, request: pytest.FixtureRequest
) -> None:
    robot: RobotModel = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(25):
        q = random_q(robot, rng)
        jac = robot.ee_jacobian(q)
        assert jac.shape == (6, robot.n)
        fd_lin = np.zeros((3, robot.n))
        fd_ang = np.zeros((3, robot.n))
        for j in range(robot.n):
            e = np.zeros(robot.n)
            e[j] = h
            fd_lin[:, j] = (robot.ee_position(q + e) - robot.ee_position(q - e)) / (2 * h)
            r_plus, r_minus = robot.ee_pose(q + e).rotation, robot.ee_pose(q - e).rotation
            fd_ang[:, j] = rotation_log_difference(r_plus, r_minus) / (2 * h)
        np.testing.assert_allclose(jac[:3], fd_lin, atol=1e-6)
        np.testing.assert_allclose(jac[3:], fd_ang, atol=1e-6)


# -------------------------------------------------------------------- Panda
def test_panda_fixed(panda: RobotModel) -> None:
    assert panda.n == 9
    assert not panda.is_planar
    assert panda.joint_names[:7] == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.ee_frame == "panda_hand"
    assert panda.model.frames[panda.ee_frame_id].name == "panda_hand"
    np.testing.assert_array_equal(panda.base_position(np.zeros(9)), [0.0, 0.0])


def test_panda_planar(panda: RobotModel, panda_planar: RobotModel) -> None:
    assert panda_planar.n == 12
    assert panda_planar.is_planar
    assert panda_planar.joint_names[:3] == ("base_x", "base_y", "base_yaw")
    assert panda_planar.joint_names[3:] == panda.joint_names
    np.testing.assert_array_equal(panda_planar.limits.lower[3:], panda.limits.lower)
    np.testing.assert_array_equal(panda_planar.limits.upper[3:], panda.limits.upper)
    # With the base at the origin, the planar and fixed models agree.
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = random_q(panda, rng)
        qp = np.concatenate([np.zeros(3), q])
        np.testing.assert_allclose(
            panda_planar.ee_pose(qp).homogeneous, panda.ee_pose(q).homogeneous, atol=1e-12
        )


@pytest.mark.parametrize("robot_name", ["panda", "panda_planar"])
def test_panda_srdf(robot_name: str, request: pytest.FixtureRequest) -> None:
    robot: RobotModel = request.getfixturevalue(robot_name)
    assert "default" in robot.named_configurations
    default = robot.named_configurations["default"]
    assert default.shape == (robot.n,)
    assert default[robot.joint_names.index("panda_joint4")] == pytest.approx(-2.35619)
    assert default[robot.joint_names.index("panda_joint6")] == pytest.approx(1.5707)
    assert robot.within_limits(default) == []
    # The SRDF's "Never" pairs are allowed (as are adjacent links) ...
    assert len(robot.allowed_pairs) > 0
    assert ("panda_hand_0", "panda_link3_0") in robot.allowed_pairs
    assert ("panda_link0_0", "panda_link1_0") in robot.allowed_pairs
    names = set(robot.robot_geometry_names)
    for a, b in robot.allowed_pairs:
        assert a < b and a in names and b in names
    # ... and the default state is collision-free.
    checker = CollisionChecker(robot, [])
    assert checker.is_valid(default)
    assert checker.colliding_pairs(default) == []
    # Some pairs are still checked.
    assert checker.n_self_pairs > 0


# ------------------------------------------------------------------- errors
def test_unknown_builtin() -> None:
    with pytest.raises(RobotModelError, match=r"unknown built-in robot 'r2d2'.*mobile_iiwa"):
        RobotModel(RobotSpec(builtin="r2d2"))


def test_missing_urdf(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.urdf"
    with pytest.raises(RobotModelError) as info:
        RobotModel(RobotSpec(urdf=path))
    assert "not found" in str(info.value)
    assert str(path) in str(info.value)


def test_missing_srdf(tmp_path: Path) -> None:
    spec = panda_spec("fixed")
    spec.srdf = tmp_path / "nowhere.srdf"
    with pytest.raises(RobotModelError) as info:
        RobotModel(spec)
    assert str(spec.srdf) in str(info.value)


def test_bad_ee_frame() -> None:
    spec = panda_spec("fixed")
    spec.ee_frame = "no_such_frame"
    with pytest.raises(RobotModelError) as info:
        RobotModel(spec)
    message = str(info.value)
    assert "no_such_frame" in message
    assert "end-effector frame" in message
    assert "panda_link0" in message  # lists some frames that do exist


def test_bad_base_type() -> None:
    with pytest.raises(RobotModelError, match="floating"):
        RobotModel(panda_spec("floating"))


def test_invalid_urdf_xml(tmp_path: Path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='broken'><link name='a'></robot>")
    with pytest.raises(RobotModelError, match="not valid XML"):
        RobotModel(RobotSpec(urdf=path, base="planar"))


def test_no_builtin_and_no_urdf() -> None:
    with pytest.raises(RobotModelError, match="built-in name or a URDF"):
        RobotModel(RobotSpec())


# ------------------------------------------------- malformed URDF and SRDF (issue 13)
ARM_URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base">
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.3"/>
      <geometry><cylinder radius="0.05" length="0.4"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="10"/>
  </joint>
</robot>
"""
ARM_SRDF = """<?xml version="1.0"?>
<robot name="arm">
  <virtual_joint name="fixed_base" type="fixed" parent_frame="world" child_link="base"/>
  <group_state name="ready" group="arm">
    <joint name="shoulder" value="0.5"/>
    <joint name="fixed_base" value="0"/>
  </group_state>
  <disable_collisions link1="base" link2="upper" reason="Adjacent"/>
</robot>
"""
_JOINT = ARM_URDF[ARM_URDF.index("  <joint") : ARM_URDF.index("</robot>")]


def _urdf_error(path: Path, base: str = "fixed") -> RobotFileError:
    with pytest.raises(RobotFileError) as info:
        RobotModel(RobotSpec(urdf=path, base=base))
    return info.value


def _check_message(err: RobotFileError, path: Path, field: str, words: str) -> None:
    message = str(err)
    assert isinstance(err, RobotModelError)
    assert err.file == str(path) and str(path) in message
    assert field in (err.field or "") and field in message, (field, message)
    assert words in message, (words, message)
    assert "np.float64" not in message and "Traceback" not in message


def test_the_small_arm_loads(tmp_path: Path) -> None:
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    (tmp_path / "arm.srdf").write_text(ARM_SRDF)
    robot = RobotModel(RobotSpec(urdf=tmp_path / "arm.urdf", srdf=tmp_path / "arm.srdf"))
    assert robot.joint_names == ("shoulder",)
    assert robot.named_configurations["ready"].tolist() == [0.5]
    planar = RobotModel(RobotSpec(urdf=tmp_path / "arm.urdf", base="planar"))
    assert planar.joint_names == (*BASE_JOINTS, "shoulder")


J = "joint[shoulder]"
BOX = "link[base].collision[0].geometry"
_MIRROR = '<parent link="upper"/><child link="base"/>'
_CYCLE = "".join(
    _JOINT.replace('"shoulder"', f'"{a}{b}"').replace(
        '<parent link="base"/><child link="upper"/>', f'<parent link="{a}"/><child link="{b}"/>'
    )
    for a, b in (("p", "q"), ("q", "p"))
)


def _u(old: str, new: str) -> str:
    """The small arm with ``old`` replaced by ``new``."""
    assert old in ARM_URDF
    return ARM_URDF.replace(old, new)


def _joint(name: str, ends: str | None = None) -> str:
    """The small arm with a copy of its joint, renamed (and re-connected)."""
    extra = _JOINT.replace('"shoulder"', f'"{name}"')
    if ends is not None:
        extra = extra.replace('<parent link="base"/><child link="upper"/>', ends)
    return _u("</robot>", extra + "</robot>")


_BAD_URDFS: list[tuple[str | bytes, str, str]] = [
    ("", "", "the URDF file is empty"),
    ("  \n\t\n", "", "the URDF file is empty"),
    (b"<robot name='arm'>\xff\xfe</robot>", "", "not UTF-8"),
    (b"\x00\x01\x02garbage\x00", "", "binary"),
    (b"\x89PNG\r\n\x1a\n" + bytes(40), "", "PNG"),
    (b"\xff\xfe<\x00r\x00", "", "UTF-16"),
    (ARM_URDF[:200], "line ", "not valid XML"),
    ("<robot name='a'><link name='a'></robot>", "line 1, column", "mismatched tag"),
    ("<model name='arm'/>", "", "expected <robot>"),
    (_u('name="arm"', ""), "robot.name", "missing"),
    ("<robot name='arm'/>", "", "no <link>"),
    (_u('<link name="upper">', '<link name="base">'), "link[base]", "twice"),
    (_u('<link name="upper">', "<link>"), "link[1].name", "missing"),
    (_u('<child link="upper"/>', ""), f"{J}.child", "missing"),
    (_u('<parent link="base"/>', "<parent/>"), f"{J}.parent.link", "missing"),
    (_u('<child link="upper"/>', '<child link="arm"/>'), f"{J}.child.link", "names no link"),
    (_u('<parent link="base"/>', '<parent link="x"/>'), f"{J}.parent.link", "names no link"),
    (_u('<parent link="base"/>', '<parent link="upper"/>'), f"{J}.child.link", "to itself"),
    (_joint("shoulder"), J, "joint name given twice"),
    (_joint("elbow"), "joint[elbow].child.link", "already the child"),
    (_u("</robot>", '<link name="tool"/></robot>'), "", "exactly one root link"),
    (_joint("back", _MIRROR), "", "the joints form a cycle"),
    (
        _u("</robot>", f'<link name="p"/><link name="q"/>{_CYCLE}</robot>'),
        "joint[",
        "not connected",
    ),
    (_u('type="revolute"', 'type="wobbly"'), f"{J}.type", "unknown joint type"),
    (_u('type="revolute"', 'type="continuous"'), f"{J}.type", "not supported"),
    (_u('<limit lower="-1" upper="1" velocity="1" effort="10"/>', ""), f"{J}.limit", "missing"),
    (_u('lower="-1"', 'lower="abc"'), f"{J}.limit.lower", "'abc' is not a number"),
    (_u('lower="-1"', 'lower="nan"'), f"{J}.limit.lower", "finite"),
    (_u('lower="-1"', 'lower="-1e400"'), f"{J}.limit.lower", "must be in"),
    (_u('upper="1"', 'upper="-2"'), f"{J}.limit.upper", ">= lower"),
    (_u('velocity="1"', 'velocity="0"'), f"{J}.limit.velocity", "positive"),
    (_u('velocity="1"', ""), f"{J}.limit.velocity", "missing"),
    (_u('effort="10"', 'effort="-10"'), f"{J}.limit.effort", "non-negative"),
    (_u('xyz="0 0 0.1"', 'xyz="0 0.1"'), f"{J}.origin.xyz", "3 numbers"),
    (_u('xyz="0 0 0.1"', 'xyz="0 0 1e5"'), f"{J}.origin.xyz", "[-10000, 10000]"),
    (_u('rpy="0 0 0"', 'rpy="${pi/2} 0 0"'), f"{J}.origin.rpy", "xacro"),
    (_u('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'), f"{J}.axis.xyz", "zero vector"),
    (_u('<mass value="1.0"/>', '<mass value="-1"/>'), "link[upper].inertial.mass", "non-negative"),
    (_u('<mass value="1.0"/>', ""), "link[upper].inertial.mass", "missing"),
    (_u('ixx="0.01"', 'ixx="inf"'), "link[upper].inertial.inertia.ixx", "finite"),
    (_u('size="0.1 0.1 0.1"', 'size="0.1 -0.1 0.1"'), f"{BOX}.box.size", "positive"),
    (_u('size="0.1 0.1 0.1"', 'size="0.1 x 0.1"'), f"{BOX}.box.size", "not a number"),
    (_u('radius="0.05"', 'radius="NaN"'), "geometry.cylinder.radius", "finite"),
    (_u('<box size="0.1 0.1 0.1"/>', ""), BOX, "got nothing"),
    (_u('<box size="0.1 0.1 0.1"/>', "<capsule/>"), BOX, "<capsule>"),
    (_u('<geometry><box size="0.1 0.1 0.1"/></geometry>', ""), BOX, "missing"),
    (_u('<box size="0.1 0.1 0.1"/>', '<mesh filename="none.stl"/>'), f"{BOX}.mesh", "mesh"),
    (_u('<box size="0.1 0.1 0.1"/>', '<mesh filename="garbage.stl"/>'), f"{BOX}.mesh", "mesh"),
    (_u('<box size="0.1 0.1 0.1"/>', '<mesh filename="m.stl" scale="1 0 1"/>'), BOX, "non-zero"),
    ('<!DOCTYPE r [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;">]><robot name="r"/>', "", "entity"),
    ("<robot name='r'>" + "<x>" * 200 + "</x>" * 200 + "<link name='a'/></robot>", "<x>", "nested"),
]


def _cases(cases: list[tuple[str | bytes, str, str]]) -> list[Any]:
    return [pytest.param(*c, id=f"{i:02d}-{c[1] or c[2]}") for i, c in enumerate(cases)]


@pytest.mark.parametrize(("content", "field", "words"), _cases(_BAD_URDFS))
def test_malformed_urdf_is_a_robot_file_error(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], content: str | bytes, field: str, words: str
) -> None:
    path = tmp_path / "arm.urdf"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    (tmp_path / "garbage.stl").write_bytes(b"garbage\x00\x01\x02" * 10)
    capfd.readouterr()
    _check_message(_urdf_error(path), path, field, words)
    # Refused before Pinocchio's parser, which would print its own errors.
    assert "Error:" not in capfd.readouterr().err


def test_malformed_urdf_with_a_planar_base(tmp_path: Path) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(
        ARM_URDF.replace('name="upper"', 'name="hocil_origin"').replace(
            'link="upper"', 'link="hocil_origin"'
        )
    )
    _check_message(_urdf_error(path, "planar"), path, "", "a name the planar base adds")
    path.write_text(ARM_URDF.replace('type="revolute"', 'type="fixed"'))
    _check_message(_urdf_error(path), path, "", "no movable")


@pytest.mark.parametrize("kind", ["directory", "long name", "missing"])
def test_unreadable_urdf_paths(tmp_path: Path, kind: str) -> None:
    path = {
        "directory": tmp_path,
        "long name": tmp_path / ("x" * 300 + ".urdf"),
        "missing": tmp_path / "nowhere.urdf",
    }[kind]
    words = {"directory": "directory", "long name": "cannot read", "missing": "not found"}[kind]
    _check_message(_urdf_error(path), path, "", words)


S = "group_state[ready].joint[shoulder]"


def _s(old: str, new: str) -> str:
    """The small arm's SRDF with ``old`` replaced by ``new``."""
    assert old in ARM_SRDF
    return ARM_SRDF.replace(old, new)


_BAD_SRDFS: list[tuple[str | bytes, str, str]] = [
    ("", "", "the SRDF file is empty"),
    (b"<robot>\xc3\x28</robot>", "", "not UTF-8"),
    ("<robot><group_state", "line 1", "not valid XML"),
    (_s('value="0.5"', 'value="abc"'), f"{S}.value", "'abc' is not a number"),
    (_s('value="0.5"', 'value="inf"'), f"{S}.value", "finite"),
    (_s('value="0.5"', 'value="0.5 1"'), f"{S}.value", "expected a number"),
    (_s('value="0.5"', ""), f"{S}.value", "missing"),
    (_s('<joint name="shoulder"', '<joint name="elbow"'), "joint[elbow].name", "names no joint"),
    (_s('name="ready" ', ""), "group_state[0].name", "missing"),
    (_s('link2="upper"', 'link2="gripper"'), "disable_collisions[0].link2", "names no link"),
    (_s('link1="base" ', ""), "disable_collisions[0].link1", "missing"),
]


@pytest.mark.parametrize(("content", "field", "words"), _cases(_BAD_SRDFS))
def test_malformed_srdf_is_a_robot_file_error(
    tmp_path: Path, content: str | bytes, field: str, words: str
) -> None:
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    path = tmp_path / "arm.srdf"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(RobotFileError) as info:
        RobotModel(RobotSpec(urdf=tmp_path / "arm.urdf", srdf=path))
    _check_message(info.value, path, field, words)


def test_srdf_directory_is_a_robot_file_error(tmp_path: Path) -> None:
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    with pytest.raises(RobotFileError) as info:
        RobotModel(RobotSpec(urdf=tmp_path / "arm.urdf", srdf=tmp_path))
    _check_message(info.value, tmp_path, "", "directory")
