"""Tests of hocil.robot (kinematic and collision models)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hocil.errors import RobotModelError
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
