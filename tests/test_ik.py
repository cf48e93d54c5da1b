"""Tests of hocil_plan.ik (goal inverse kinematics, thesis Algorithm 1, IKNN step)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hocil.errors import InvalidStateError, UnreachableGoalError
from hocil.robot import RobotModel, RobotSpec, example_robot_data_dir
from hocil.world import EndEffectorTarget, Obstacle
from hocil_plan.collision import CollisionChecker
from hocil_plan.ik import IKResult, IKSettings, solve_ik

SETTINGS = IKSettings()


@pytest.fixture(scope="module")
def iiwa() -> RobotModel:
    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    robot.set_base_bounds((-10, 10), (-6, 6))
    return robot


@pytest.fixture(scope="module")
def checker(iiwa: RobotModel) -> CollisionChecker:
    return CollisionChecker(iiwa, [])


def wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def random_valid(robot: RobotModel, checker: CollisionChecker, rng: np.random.Generator):
    lo, hi = robot.limits.lower.copy(), robot.limits.upper.copy()
    if robot.is_planar:
        lo[:2] = np.maximum(lo[:2], -4.0)
        hi[:2] = np.minimum(hi[:2], 4.0)
    for _ in range(1000):
        q = rng.uniform(lo, hi)
        if checker.is_valid(q):
            return q
    raise AssertionError("no valid random configuration found")


def targets(robot, checker, seed, count, orientation):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = random_valid(robot, checker, rng)
        pose = robot.ee_pose(q)
        quat = wxyz(pose.rotation) if orientation else None
        out.append((q, EndEffectorTarget(np.array(pose.translation), quat)))
    return out


def assert_solution(robot, checker, target, res: IKResult, settings=SETTINGS):
    assert isinstance(res, IKResult)
    assert res.q.shape == (robot.n,)
    assert robot.within_limits(res.q, tol=0.0) == []
    assert checker.is_valid(res.q)
    pose = robot.ee_pose(res.q)  # independent forward kinematics
    pos_err = float(np.linalg.norm(np.array(pose.translation) - target.position))
    assert pos_err <= settings.position_tolerance
    assert res.position_error == pytest.approx(pos_err, abs=1e-12)
    if target.quaternion is not None:
        w, x, y, z = target.quaternion
        r_des = pin.Quaternion(w, x, y, z).toRotationMatrix()
        rot_err = float(np.linalg.norm(pin.log3(pose.rotation.T @ r_des)))
        assert rot_err <= settings.orientation_tolerance
    assert res.restarts >= 1


# ------------------------------------------------------------------ mobile iiwa
@pytest.mark.parametrize("orientation", [False, True])
def test_mobile_iiwa_reachable_targets(iiwa, checker, orientation):
    for i, (_, target) in enumerate(targets(iiwa, checker, 11, 20, orientation)):
        res = solve_ik(iiwa, checker, target, rng=np.random.default_rng(i))
        assert_solution(iiwa, checker, target, res)


@pytest.mark.parametrize("orientation", [False, True])
def test_mobile_iiwa_with_reference_returns_nearest(iiwa, checker, orientation):
    nominal = iiwa.named_configurations["nominal"]
    for i, (q0, target) in enumerate(targets(iiwa, checker, 12, 10, orientation)):
        res = solve_ik(iiwa, checker, target, rng=np.random.default_rng(i), reference=nominal)
        assert_solution(iiwa, checker, target, res)
        # The generating configuration is an exact solution: as the reference it is
        # the first seed, converges at once and is the nearest of all solutions.
        res0 = solve_ik(iiwa, checker, target, rng=np.random.default_rng(i), reference=q0)
        np.testing.assert_allclose(res0.q, q0, atol=1e-12)


class RecordingChecker:
    """Wraps a checker and records every configuration it accepted."""

    def __init__(self, inner: CollisionChecker) -> None:
        self.inner = inner
        self.accepted: list[np.ndarray] = []

    def is_valid(self, q: np.ndarray) -> bool:
        ok = self.inner.is_valid(q)
        if ok:
            self.accepted.append(np.array(q))
        return ok

    def colliding_pairs(self, q: np.ndarray):
        return self.inner.colliding_pairs(q)


@pytest.mark.parametrize("orientation", [False, True])
def test_returns_nearest_of_collected_solutions(iiwa, checker, orientation):
    # The reference is 8 m from the target, too far for its own attempt to converge in
    # 12 iterations (at most 0.5 m per step), so the solutions come from random seeds
    # in no particular order of distance.
    settings = IKSettings(max_iterations=12)
    nearest_not_first = 0
    for i, (_, target) in enumerate(targets(iiwa, checker, 13, 6, orientation)):
        ref = iiwa.named_configurations["nominal"].copy()
        ref[:2] = np.clip(target.position[:2] + np.array([8.0, 0.0]), [-10, -6], [10, 6])
        ref[2] = np.arctan2(target.position[1] - ref[1], target.position[0] - ref[0])
        rec = RecordingChecker(checker)
        res = solve_ik(
            iiwa,
            rec,  # type: ignore[arg-type]
            target,
            rng=np.random.default_rng(i),
            reference=ref,
            settings=settings,
        )
        assert len(rec.accepted) == settings.solutions
        dists = [np.linalg.norm(q - ref) for q in rec.accepted]
        k = int(np.argmin(dists))
        nearest_not_first += k > 0
        np.testing.assert_array_equal(res.q, rec.accepted[k])
        assert_solution(iiwa, checker, target, res)
        # Without a reference the first valid solution is returned at once.
        rec = RecordingChecker(checker)
        res = solve_ik(iiwa, rec, target, rng=np.random.default_rng(i))  # type: ignore[arg-type]
        assert len(rec.accepted) == 1
        np.testing.assert_array_equal(res.q, rec.accepted[0])
    assert nearest_not_first > 0  # the test discriminates "nearest" from "first"


def test_planar_seeds_surround_target(iiwa):
    from hocil_plan.ik import _random_seed, _Solver

    target = np.array([2.0, -1.0, 1.3])
    solver = _Solver(iiwa, target, None, SETTINGS)
    rng = np.random.default_rng(0)
    seeds = np.array([_random_seed(iiwa, solver, rng, SETTINGS) for _ in range(300)])
    assert np.all(seeds >= iiwa.limits.lower) and np.all(seeds <= iiwa.limits.upper)
    offset = target[:2] - seeds[:, :2]
    r = np.hypot(offset[:, 0], offset[:, 1])
    assert np.all(r <= SETTINGS.base_reach + 1e-12)
    assert np.all(r >= 0.2 * SETTINGS.base_reach)
    bearing = np.arctan2(offset[:, 1], offset[:, 0])
    heading_error = np.angle(np.exp(1j * (seeds[:, 2] - bearing)))
    assert np.all(np.abs(heading_error) <= np.pi / 4 + 1e-12)
    assert np.ptp(bearing) > 5.0  # all around the target
    assert np.ptp(seeds[:, 3:], axis=0).min() > 1.0  # arm joints spread over their range


def test_far_target_uses_base_seeds(iiwa, checker):
    # Far from the origin and near the corner of the base bounds.
    target = EndEffectorTarget(np.array([9.3, -5.4, 1.3]), None)
    res = solve_ik(iiwa, checker, target, rng=np.random.default_rng(3))
    assert_solution(iiwa, checker, target, res)
    assert np.hypot(*(res.q[:2] - target.position[:2])) <= SETTINGS.base_reach + 0.5


def test_without_checker(iiwa):
    target = EndEffectorTarget(np.array([0.8, 0.2, 1.4]), None)
    res = solve_ik(iiwa, None, target, rng=np.random.default_rng(0))
    assert np.linalg.norm(iiwa.ee_position(res.q) - target.position) <= SETTINGS.position_tolerance
    assert iiwa.within_limits(res.q, tol=0.0) == []


def test_deterministic(iiwa, checker):
    for orientation in (False, True):
        ((_, target),) = targets(iiwa, checker, 14, 1, orientation)
        ref = iiwa.named_configurations["nominal"]
        a = solve_ik(iiwa, checker, target, rng=np.random.default_rng(42), reference=ref)
        b = solve_ik(iiwa, checker, target, rng=np.random.default_rng(42), reference=ref)
        np.testing.assert_array_equal(a.q, b.q)
        assert (a.restarts, a.iterations) == (b.restarts, b.iterations)
        c = solve_ik(iiwa, checker, target, rng=np.random.default_rng(42))
        d = solve_ik(iiwa, checker, target, rng=np.random.default_rng(42))
        np.testing.assert_array_equal(c.q, d.q)


def test_unreachable_target_reports_reach(iiwa, checker):
    target = EndEffectorTarget(np.array([1.0, 0.5, 5.0]), None)
    settings = IKSettings(max_restarts=40)
    with pytest.raises(UnreachableGoalError, match="reach") as info:
        solve_ik(iiwa, checker, target, rng=np.random.default_rng(0), settings=settings)
    err = info.value
    assert isinstance(err, InvalidStateError)
    assert err.role == "goal"
    assert "collision" not in str(err)
    # Highest end-effector point: 0.8 m mount + 0.36 + 0.42 + 0.4 + 0.126 m = 2.106 m.
    assert "2.89 m" in str(err)


def test_target_inside_obstacle_reports_collision(iiwa):
    p = np.array([1.5, 0.5, 1.2])
    box = Obstacle(
        "block", kind="box", position=p, quaternion=np.array([1.0, 0, 0, 0]), size=np.full(3, 0.3)
    )
    blocked = CollisionChecker(iiwa, [box])
    settings = IKSettings(max_restarts=40)
    target = EndEffectorTarget(p, None)
    with pytest.raises(UnreachableGoalError, match="collision") as info:
        solve_ik(
            iiwa, blocked, target, rng=np.random.default_rng(0), settings=settings, role="start"
        )
    assert "obstacle:block" in str(info.value)
    assert info.value.role == "start"
    # Without the obstacle the same target is fine.
    res = solve_ik(iiwa, CollisionChecker(iiwa, []), target, rng=np.random.default_rng(0))
    assert np.linalg.norm(iiwa.ee_position(res.q) - p) <= SETTINGS.position_tolerance


@pytest.mark.parametrize(
    "target",
    [
        EndEffectorTarget(np.array([np.nan, 0.0, 1.0]), None),
        EndEffectorTarget(np.array([np.inf, 0.0, 1.0]), None),
        EndEffectorTarget(np.array([1.0, 0.0]), None),
        EndEffectorTarget(np.array([1.0, 0.0, 1.0]), np.array([1.0, np.nan, 0.0, 0.0])),
        EndEffectorTarget(np.array([1.0, 0.0, 1.0]), np.zeros(4)),
    ],
)
def test_invalid_target(iiwa, checker, target):
    with pytest.raises(UnreachableGoalError):
        solve_ik(iiwa, checker, target, rng=np.random.default_rng(0))


def test_bad_reference(iiwa, checker):
    target = EndEffectorTarget(np.array([0.8, 0.2, 1.4]), None)
    with pytest.raises(ValueError, match="reference"):
        solve_ik(iiwa, checker, target, rng=np.random.default_rng(0), reference=np.zeros(3))


def test_unnormalised_quaternion_is_normalised(iiwa, checker):
    ((_, target),) = targets(iiwa, checker, 15, 1, True)
    scaled = EndEffectorTarget(target.position, 3.0 * target.quaternion)
    res = solve_ik(iiwa, checker, scaled, rng=np.random.default_rng(0))
    assert_solution(iiwa, checker, target, res)


# ------------------------------------------------------------------------ Panda
@pytest.fixture(scope="module")
def panda() -> RobotModel:
    d = example_robot_data_dir()
    if d is None:
        pytest.skip("example-robot-data is not installed")
    return RobotModel(
        RobotSpec(
            urdf=d / "panda_description/urdf/panda.urdf",
            srdf=d / "panda_description/srdf/panda.srdf",
            base="fixed",
            ee_frame="panda_hand",
            package_dirs=[d.parent.parent],
        )
    )


@pytest.mark.parametrize("orientation", [False, True])
def test_panda_reachable(panda, orientation):
    checker = CollisionChecker(panda, [])
    nominal = panda.named_configurations["nominal"]
    for i, (_, target) in enumerate(targets(panda, checker, 21, 8, orientation)):
        res = solve_ik(panda, checker, target, rng=np.random.default_rng(i), reference=nominal)
        assert_solution(panda, checker, target, res)


def test_panda_fixed_target(panda):
    checker = CollisionChecker(panda, [])
    down = np.array([0.0, 1.0, 0.0, 0.0])  # gripper pointing down: 180 deg about x
    target = EndEffectorTarget(np.array([0.5, 0.1, 0.4]), down)
    res = solve_ik(panda, checker, target, rng=np.random.default_rng(0))
    assert_solution(panda, checker, target, res)
    with pytest.raises(UnreachableGoalError, match="reach"):
        solve_ik(
            panda,
            checker,
            EndEffectorTarget(np.array([2.0, 0.0, 0.5]), None),
            rng=np.random.default_rng(0),
            settings=IKSettings(max_restarts=20),
        )
