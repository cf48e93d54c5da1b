"""Tests of hocil_plan.timing (TOPPRA time parameterisation)."""

from __future__ import annotations

import numpy as np
import pytest
import toppra
import toppra.algorithm

from hocil.errors import HocilError, TimeParameterizationError
from hocil.robot import RobotModel, RobotSpec
from hocil.trajectory import JointTrajectory
from hocil.world import TimingSettings
from hocil_plan.timing import (
    TimingLimits,
    TimingOptions,
    TimingReport,
    limits_from_robot,
    time_parameterize,
)

NAMES10 = tuple(f"j{i}" for i in range(10))


def random_problem(seed: int, n_waypoints: int = 20) -> tuple[np.ndarray, TimingLimits]:
    rng = np.random.default_rng(seed)
    wp = np.cumsum(rng.uniform(-0.6, 0.6, (n_waypoints, 10)), axis=0)
    limits = TimingLimits(rng.uniform(0.5, 2.0, 10), rng.uniform(1.0, 3.0, 10))
    return wp, limits


def dense_times(traj: JointTrajectory, report: TimingReport, factor: int = 20) -> np.ndarray:
    return np.linspace(0.0, traj.duration, factor * report.gridpoints + 1)


# ------------------------------------------------------------------ limits
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_paths_respect_limits_between_gridpoints(seed: int) -> None:
    wp, limits = random_problem(seed)
    traj, report = time_parameterize(wp, limits, NAMES10)
    q, qd, qdd = traj.sample(dense_times(traj, report, 25))
    v_ratio = np.abs(qd) / limits.velocity
    a_ratio = np.abs(qdd) / limits.acceleration
    assert v_ratio.max() <= 1.01
    assert a_ratio.max() <= 1.01
    # Time-optimal: some limit is reached (a slow but valid answer fails here).
    assert max(v_ratio.max(), a_ratio.max()) >= 0.97
    assert report.max_velocity_ratio <= 1.01
    assert report.max_acceleration_ratio <= 1.01
    assert report.max_velocity_ratio == pytest.approx(v_ratio.max(), abs=5e-3)
    assert report.max_acceleration_ratio == pytest.approx(a_ratio.max(), abs=5e-3)
    assert report.dense_samples >= 20 * 600
    # Rest to rest, exact end points.
    np.testing.assert_allclose(q[0], wp[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], wp[-1], atol=1e-9)
    assert np.abs(qd[0]).max() < 1e-9
    assert np.abs(qd[-1]).max() < 1e-6
    # Sampled arrays.
    assert traj.t[0] == 0.0
    assert np.all(np.diff(traj.t) > 0)
    assert traj.t[-1] == pytest.approx(traj.duration)
    assert np.diff(traj.t)[:-1] == pytest.approx(0.01)
    assert traj.q.shape == traj.qd.shape == traj.qdd.shape == (len(traj.t), 10)
    np.testing.assert_allclose(traj.q[0], wp[0], atol=1e-9)
    np.testing.assert_allclose(traj.q[-1], wp[-1], atol=1e-9)
    assert traj.joint_names == NAMES10


def test_sample_matches_toppra_trajectory_and_differentiates() -> None:
    wp, limits = random_problem(5, n_waypoints=8)
    traj, _ = time_parameterize(wp, limits, NAMES10, options=TimingOptions(gridpoints=200))
    assert traj.timed_path is not None
    tp = traj.timed_path.toppra_trajectory
    assert tp is not None
    times = np.linspace(0.0, traj.duration, 501)
    q, qd, qdd = traj.sample(times)
    np.testing.assert_allclose(q, tp(times), atol=1e-12)
    np.testing.assert_allclose(qd, tp(times, 1), atol=1e-12)
    np.testing.assert_allclose(qdd, tp(times, 2), atol=1e-12)
    # qd is the derivative of q (central differences).
    h = 1e-6
    mid = times[1:-1]
    fd = (traj.sample(mid + h)[0] - traj.sample(mid - h)[0]) / (2 * h)
    np.testing.assert_allclose(fd, traj.sample(mid)[1], atol=1e-5)
    # At rest outside [0, T].
    q_out, qd_out, qdd_out = traj.sample(np.array([-1.0, traj.duration + 1.0]))
    np.testing.assert_allclose(q_out, wp[[0, -1]], atol=1e-9)
    assert not qd_out.any() and not qdd_out.any()


def test_few_gridpoints_margin_search_keeps_limits() -> None:
    # At 40 gridpoints toppra alone overshoots by several percent between gridpoints.
    wp, limits = random_problem(3)
    traj, report = time_parameterize(wp, limits, NAMES10, options=TimingOptions(gridpoints=40))
    _, qd, qdd = traj.sample(np.linspace(0.0, traj.duration, 40 * report.gridpoints))
    assert np.max(np.abs(qd) / limits.velocity) <= 1.01
    assert np.max(np.abs(qdd) / limits.acceleration) <= 1.01
    assert report.toppra_runs >= 2
    assert min(report.velocity_margin, report.acceleration_margin) < 0.99


def test_duplicate_waypoints_removed_and_zero_length_path_stays_put() -> None:
    wp, limits = random_problem(4, n_waypoints=5)
    doubled = np.repeat(wp, 2, axis=0)
    traj_a, _ = time_parameterize(wp, limits, NAMES10)
    traj_b, _ = time_parameterize(doubled, limits, NAMES10)
    assert traj_b.duration == pytest.approx(traj_a.duration, rel=1e-9)

    still = np.repeat(wp[:1], 3, axis=0)
    traj, report = time_parameterize(still, limits, NAMES10)
    assert traj.duration == 0.0
    assert traj.t.shape == (1,)
    np.testing.assert_array_equal(traj.q, wp[:1])
    assert not traj.qd.any()
    q, qd, _ = traj.sample(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(q, wp[[0, 0]])
    assert not qd.any()
    assert report.refinements == 0


# -------------------------------------------------------------- planar base
def planar_waypoints() -> np.ndarray:
    wp = np.zeros((5, 10))
    wp[:, 0] = [0.0, 2.0, 2.0, 5.0, 6.0]
    wp[:, 1] = [0.0, 2.0, 4.0, 1.0, 1.0]
    wp[:, 2] = [0.0, 0.2, 0.4, 0.1, 0.1]
    wp[:, 3] = [0.0, 0.3, 0.1, 0.2, 0.5]
    return wp


def test_planar_base_speed_norm_is_bounded() -> None:
    wp = planar_waypoints()
    vel = np.ones(10)
    acc = np.full(10, 2.0)
    bounded = TimingLimits(vel, acc, planar_base=True, base_linear_velocity=1.0)
    traj, report = time_parameterize(wp, bounded, NAMES10)
    _, qd, qdd = traj.sample(dense_times(traj, report))
    speed = np.hypot(qd[:, 0], qd[:, 1])
    assert speed.max() <= 1.01
    assert speed.max() >= 0.97  # the bound is reached on the long straight segments
    assert np.max(np.abs(qd) / vel) <= 1.01
    assert np.max(np.abs(qdd) / acc) <= 1.01
    assert report.max_velocity_ratio <= 1.01
    # Enforced exactly by the constraint, not by shrinking every limit afterwards.
    assert report.velocity_margin >= 0.98

    # Per-axis limits alone allow sqrt(2) more on the diagonal segment.
    per_axis = TimingLimits(vel, acc, planar_base=True, base_linear_velocity=None)
    traj_free, report_free = time_parameterize(wp, per_axis, NAMES10)
    _, qd_free, _ = traj_free.sample(dense_times(traj_free, report_free))
    assert np.hypot(qd_free[:, 0], qd_free[:, 1]).max() > 1.3
    assert traj_free.duration < traj.duration


# ---------------------------------------------------------- spline refinement
CORRIDOR = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
HALF_WIDTH = 0.02


def corridor_distance(p: np.ndarray) -> np.ndarray:
    d_first = np.hypot(p[:, 0] - np.clip(p[:, 0], 0.0, 1.0), p[:, 1])
    d_second = np.hypot(p[:, 0] - 1.0, p[:, 1] - np.clip(p[:, 1], 0.0, 1.0))
    return np.minimum(d_first, d_second)


def in_corridor(qs: np.ndarray) -> np.ndarray:
    return corridor_distance(np.asarray(qs)) <= HALF_WIDTH


def test_naive_spline_leaves_corridor() -> None:
    path = toppra.SplineInterpolator([0.0, 1.0, 2.0], CORRIDOR, bc_type="clamped")
    assert not in_corridor(path(np.linspace(0.0, 2.0, 2001))).all()


def test_refinement_keeps_spline_in_corridor() -> None:
    limits = TimingLimits(np.ones(2), np.ones(2))
    traj, report = time_parameterize(CORRIDOR, limits, ("x", "y"), is_valid_batch=in_corridor)
    assert report.refinements >= 1
    q, _, _ = traj.sample(np.linspace(0.0, traj.duration, 50_000))
    assert in_corridor(q).all()
    assert in_corridor(traj.q).all()
    np.testing.assert_allclose(q[-1], CORRIDOR[-1], atol=1e-9)

    # Without refinement the same corridor is refused, naming s and the count.
    with pytest.raises(TimeParameterizationError, match=r"s=.*after 0 refinements"):
        time_parameterize(
            CORRIDOR,
            limits,
            ("x", "y"),
            is_valid_batch=in_corridor,
            options=TimingOptions(max_refinements=0),
        )


def test_invalid_input_waypoint_is_reported() -> None:
    limits = TimingLimits(np.ones(2), np.ones(2))
    bad = CORRIDOR.copy()
    bad[1, 1] = -0.5
    with pytest.raises(TimeParameterizationError, match="waypoint 1"):
        time_parameterize(bad, limits, ("x", "y"), is_valid_batch=in_corridor)


def test_collision_checker_integration() -> None:
    from hocil_plan.collision import CollisionChecker

    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    checker = CollisionChecker(robot, [])
    q0 = robot.named_configurations["nominal"]
    q1 = q0.copy()
    q1[:3] = [0.5, -0.3, 0.4]
    q1[4] += 0.3
    wp = np.stack([q0, 0.5 * (q0 + q1), q1])
    limits = limits_from_robot(robot, TimingSettings())
    traj, report = time_parameterize(
        wp, limits, robot.joint_names, is_valid_batch=checker.check_batch
    )
    assert checker.check_batch(traj.q).all()
    assert report.max_velocity_ratio <= 1.01
    assert report.max_acceleration_ratio <= 1.01


# --------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("waypoints", "names", "match"),
    [
        (np.array([[0.0, 0.0], [np.nan, 1.0]]), ("a", "b"), "non-finite"),
        (np.array([[0.0, 0.0], [1.0, np.inf]]), ("a", "b"), "non-finite"),
        (np.zeros(4), ("a", "b"), "2-D"),
        (np.zeros((2, 2, 2)), ("a", "b"), "2-D"),
        (np.zeros((3, 3)), ("a", "b"), "3 coordinates"),
        (np.zeros((1, 2)), ("a", "b"), "at least 2 waypoints"),
        ([["a", "b"], ["c", "d"]], ("a", "b"), "numeric"),
    ],
)
def test_bad_waypoints_raise(waypoints: object, names: tuple[str, ...], match: str) -> None:
    limits = TimingLimits(np.ones(2), np.ones(2))
    with pytest.raises(TimeParameterizationError, match=match):
        time_parameterize(waypoints, limits, names)  # type: ignore[arg-type]


def test_bad_limits_raise() -> None:
    wp = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(TimeParameterizationError, match="velocity"):
        time_parameterize(wp, TimingLimits(np.array([1.0, 0.0]), np.ones(2)), ("a", "b"))
    with pytest.raises(TimeParameterizationError, match="shape"):
        time_parameterize(wp, TimingLimits(np.ones(3), np.ones(3)), ("a", "b"))
    with pytest.raises(TimeParameterizationError, match="planar"):
        time_parameterize(wp, TimingLimits(np.ones(2), np.ones(2), True, 1.0), ("a", "b"))


def test_toppra_failure_is_raised_with_return_code(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_trajectory", lambda self, a, b: None)
    wp = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(TimeParameterizationError, match=r"TOPPRA failed.*ErrUnknown") as info:
        time_parameterize(wp, TimingLimits(np.ones(2), np.ones(2)), ("a", "b"))
    assert isinstance(info.value, HocilError)


# ------------------------------------------------------------ robot limits
def test_limits_from_robot_applies_scales_and_overrides() -> None:
    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    nominal = limits_from_robot(robot, TimingSettings())
    np.testing.assert_allclose(nominal.velocity, robot.limits.velocity)
    np.testing.assert_allclose(nominal.acceleration, robot.limits.acceleration)
    assert nominal.planar_base
    assert nominal.base_linear_velocity == pytest.approx(robot.limits.velocity[0])

    settings = TimingSettings(
        velocity_scale=0.5,
        acceleration_scale=0.8,
        base_linear_velocity=0.6,
        base_angular_velocity=0.7,
        base_linear_acceleration=0.9,
        base_angular_acceleration=1.1,
        joint_acceleration=3.0,
    )
    lim = limits_from_robot(robot, settings)
    np.testing.assert_allclose(lim.velocity[:3], 0.5 * np.array([0.6, 0.6, 0.7]))
    np.testing.assert_allclose(lim.velocity[3:], 0.5 * robot.limits.velocity[3:])
    np.testing.assert_allclose(lim.acceleration[:3], 0.8 * np.array([0.9, 0.9, 1.1]))
    np.testing.assert_allclose(lim.acceleration[3:], 0.8 * 3.0)
    assert lim.base_linear_velocity == pytest.approx(0.3)
    assert lim.planar_base
    # The robot's own limits are untouched.
    np.testing.assert_allclose(robot.limits.velocity, nominal.velocity)


# ------------------------------------------- the spline of a path within the margin
def test_a_path_inside_the_planner_margin_is_timed_against_its_own_clearance() -> None:
    """An edge that passes within the planner's margin (but not into contact) still times.

    The spline converges to the path, so it can never keep a margin the path
    does not keep: it is held to half the path's own clearance there, and the
    timed trajectory stays collision-free.
    """
    from pathlib import Path

    from hocil.world import load_world
    from hocil_plan.collision import CollisionChecker
    from hocil_plan.pipeline import _PlanRun

    world = load_world(Path(__file__).resolve().parent.parent / "worlds" / "tabletop.yaml")
    run = _PlanRun(world, "bi2rrtstar", 1.0, 0)
    margin = run.checker.margin
    assert margin > 0
    free = CollisionChecker(world.robot, world.obstacles, margin=0.0)
    # Turning joint 2 from the start swings the hand into box_a (at about
    # 0.7 rad); bisection finds a configuration 40-60 % of the margin from it.
    a = np.asarray(world.start.configuration, dtype=float)
    b = a.copy()
    b[1] += 0.7
    assert not free.is_valid(b)
    near = None
    for _ in range(60):
        m = 0.5 * (a + b)
        d = free.min_clearance(m).distance
        if 0.4 * margin < d < 0.6 * margin:
            near = m
            break
        a, b = (m, b) if d > 0.5 * margin else (a, m)
    assert near is not None
    a = np.asarray(world.start.configuration, dtype=float)
    path = np.array([a, near])
    assert not run.checker.check_batch(path[1:])[0]  # inside the margin
    valid, held_to = run.spline_validity(path)
    assert 0.0 < held_to <= 0.5 * free.min_clearance(near).distance + 1e-9
    assert valid(path[1:])[0]
    names = world.robot.joint_names
    trajectory, _ = time_parameterize(path, run.limits, names, is_valid_batch=valid)
    assert np.all(free.check_batch(trajectory.q))
    # The planner's own margin cannot be kept at the path's end.
    with pytest.raises(TimeParameterizationError, match="invalid"):
        time_parameterize(path, run.limits, names, is_valid_batch=run.checker.check_batch)
