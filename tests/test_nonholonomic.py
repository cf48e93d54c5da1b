"""Differential-drive conversion: the nonholonomic constraint, waypoints, collisions, limits,
fallbacks (reverse driving, subdivision, blocked edges) and the pipeline integration."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

import hocil_plan.pipeline as pipeline
from hocil.cli import EXIT_TIMING, main
from hocil.errors import NonholonomicConversionError, TimeParameterizationError
from hocil.robot import RobotModel, RobotSpec, example_robot_data_dir
from hocil.robots.mobile_iiwa import BASE_PARAMETERS, WHEEL_VELOCITY_LIMIT
from hocil.world import Obstacle, TimingSettings, load_world
from hocil_plan.collision import CollisionChecker, fine_check_path
from hocil_plan.nonholonomic import (
    ARM,
    DRIVE,
    TURN,
    DriveConfig,
    DriveMotionValidator,
    DrivePath,
    DriveStatus,
    axle_midpoint,
    convert_to_drive,
    dense_times,
    lateral_velocity,
    nonholonomic_violation,
    wheel_rates,
)
from hocil_plan.planning import PlanStatus, refinement_motion_check
from hocil_plan.shortcut import path_length, perturb_path
from hocil_plan.timing import (
    PiecewiseTrajectory,
    TimingLimits,
    limits_from_robot,
    time_parameterize_segments,
)

ROOT = Path(__file__).resolve().parents[1]
D = BASE_PARAMETERS.mount_offset
#: Largest |lateral velocity of P_0| accepted, m/s (chords of 0.05 rad give ~5e-5).
LATERAL_TOL = 2e-4
#: Largest distance (m and rad mixed) of a planned waypoint from the 1 ms samples.
WAYPOINT_TOL = 2e-3


# ------------------------------------------------------------------ helpers
@pytest.fixture(scope="module")
def robot() -> RobotModel:
    model = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    model.set_base_bounds((-5.0, 5.0), (-5.0, 5.0))
    return model


@pytest.fixture(scope="module")
def limits(robot: RobotModel) -> TimingLimits:
    return limits_from_robot(robot, TimingSettings())


def post(x: float, y: float, radius: float = 0.04) -> Obstacle:
    """A 0.6 m high cylinder: below the arm, at the height of the chassis."""
    return Obstacle(
        "post",
        "cylinder",
        np.array([x, y, 0.3]),
        np.array([1.0, 0.0, 0.0, 0.0]),
        radius=radius,
        length=0.6,
    )


def wall(y: float) -> Obstacle:
    return Obstacle(
        f"wall_{y:+.2f}",
        "box",
        np.array([0.0, y, 0.3]),
        np.array([1.0, 0.0, 0.0, 0.0]),
        size=np.array([6.0, 0.1, 0.6]),
    )


def pose(robot: RobotModel, p0: tuple[float, float], psi: float) -> np.ndarray:
    """Nominal configuration with axle midpoint ``p0`` (m) and heading ``psi`` (rad)."""
    q = robot.named_configurations["nominal"].copy()
    q[0], q[1], q[2] = p0[0] + D * math.cos(psi), p0[1] + D * math.sin(psi), psi
    return q


def check_drive(
    path: np.ndarray,
    drive: DrivePath,
    traj: PiecewiseTrajectory,
    checker: CollisionChecker,
    limits: TimingLimits,
    fine_resolution: float = 0.005,
) -> None:
    """Every property a converted, timed differential-drive path must have.

    ``fine_resolution`` (m or rad) is the step of the independent pairwise
    collision check of the drive waypoints; the trajectory's 10 ms samples
    are checked at twice that step.
    """
    assert drive.ok and drive.segments and len(drive.kinds) == len(drive.segments)
    robot = checker.robot
    cfg = DriveConfig()
    # Segments join exactly and have the geometry of their kind.
    for k, (kind, seg) in enumerate(zip(drive.kinds, drive.segments, strict=True)):
        assert kind in (TURN, DRIVE, ARM) and len(seg) >= 2
        if k:
            assert np.array_equal(seg[0], drive.segments[k - 1][-1])
        p0 = axle_midpoint(seg, D)
        if kind == TURN:
            assert np.abs(p0 - p0[0]).max() <= cfg.drive_tolerance + 1e-12
            assert np.abs(np.diff(seg[:, 2])).max() <= cfg.max_turn_step + 1e-12
        elif kind == DRIVE:
            assert np.abs(seg[:, 2] - seg[0, 2]).max() <= 2 * cfg.heading_tolerance
            move = p0[-1] - p0[0]
            lateral = -move[0] * math.sin(seg[0, 2]) + move[1] * math.cos(seg[0, 2])
            assert abs(lateral) < 1e-9
        else:
            assert np.abs(p0 - p0[0]).max() <= cfg.drive_tolerance + 1e-12
    wp = drive.waypoints
    assert np.all(wp[:, 2] >= robot.limits.lower[2]) and np.all(wp[:, 2] <= robot.limits.upper[2])
    # Starts and ends at the planned start and goal, at rest.
    q, qd, qdd = traj.sample(np.array([0.0, traj.duration]))
    np.testing.assert_allclose(q[0], path[0], atol=1e-9)
    np.testing.assert_allclose(q[1], path[-1], atol=1e-9)
    assert np.abs(qd).max() < 1e-6
    # Densely sampled: the nonholonomic constraint and the limits hold.
    t = dense_times(traj, 1e-3)
    q, qd, qdd = traj.sample(t)
    assert np.abs(lateral_velocity(q, qd, D)).max() <= LATERAL_TOL
    assert nonholonomic_violation(traj, D) <= LATERAL_TOL
    assert np.all(np.abs(qd) <= limits.velocity * 1.01 + 1e-9)
    assert np.all(np.abs(qdd) <= limits.acceleration * 1.01 + 1e-9)
    assert limits.base_linear_velocity is not None
    assert np.hypot(qd[:, 0], qd[:, 1]).max() <= limits.base_linear_velocity * 1.01 + 1e-9
    assert np.abs(wheel_rates(q, qd, BASE_PARAMETERS)).max() <= WHEEL_VELOCITY_LIMIT
    # Passes through every planned waypoint: P_0, heading and arm.
    p0 = axle_midpoint(q, D)
    for w in path:
        gap = (
            np.linalg.norm(p0 - axle_midpoint(w, D), axis=1)
            + np.abs(q[:, 2] - w[2])
            + np.abs(q[:, 3:] - w[3:]).max(axis=1)
        )
        assert gap.min() <= WAYPOINT_TOL
    # Collision-free under the independent pairwise check, waypoints and samples.
    assert fine_check_path(checker, wp, resolution=fine_resolution)[0]
    assert fine_check_path(checker, traj.q, resolution=2 * fine_resolution)[0]


# ----------------------------------------------------- random edges, empty room
def random_configuration(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    q = robot.named_configurations["nominal"].copy()
    q[0:2] = rng.uniform(-2.0, 2.0, 2)
    q[2] = rng.uniform(-math.pi, math.pi)
    q[3:] += rng.uniform(-0.5, 0.5, 7)
    return q


def random_chain(
    robot: RobotModel, checker: CollisionChecker, count: int, rng: np.random.Generator
) -> np.ndarray:
    """``count + 1`` waypoints whose straight edges are certified, away from the bounds.

    A quarter of the edges keep P_0 fixed (pure turns in place).
    """
    path = [random_configuration(robot, rng)]
    while not checker.is_valid(path[0]):
        path[0] = random_configuration(robot, rng)
    while len(path) <= count:
        b = random_configuration(robot, rng)
        if rng.random() < 0.25:
            b[0:2] = axle_midpoint(path[-1], D) + D * np.array([math.cos(b[2]), math.sin(b[2])])
        if checker.is_valid(b) and checker.certify_path(np.array([path[-1], b]))[0]:
            path.append(b)
    return np.array(path)


def test_random_edges_in_an_empty_room(robot: RobotModel, limits: TimingLimits) -> None:
    checker = CollisionChecker(robot, [], margin=0.002)
    rng = np.random.default_rng(5)
    kinds: set[str] = set()
    for _ in range(6):
        path = random_chain(robot, checker, 1, rng)
        drive = convert_to_drive(path, checker)
        assert drive.subdivided_edges == 0  # nothing to avoid: the first variant certifies
        traj, report = time_parameterize_segments(
            drive.segments, limits, robot.joint_names, is_valid_batch=checker.check_batch
        )
        assert report.max_velocity_ratio <= 1.01 and report.max_acceleration_ratio <= 1.01
        check_drive(path, drive, traj, checker, limits, fine_resolution=0.02)
        kinds.update(drive.kinds)
    assert kinds == {TURN, DRIVE}


def test_multi_edge_path_merges_and_keeps_every_waypoint(
    robot: RobotModel, limits: TimingLimits
) -> None:
    checker = CollisionChecker(robot, [], margin=0.002)
    path = random_chain(robot, checker, 5, np.random.default_rng(11))
    drive = convert_to_drive(path, checker)
    for w in path:
        assert np.any(np.all(drive.waypoints == w, axis=1))
    assert len(drive.segments) < 3 * (len(path) - 1)  # some turns were merged

    def sense(kind: str, seg: np.ndarray) -> float:
        if kind == TURN:
            return float(np.sign(seg[-1, 2] - seg[0, 2]))
        move = axle_midpoint(seg[-1], D) - axle_midpoint(seg[0], D)
        return float(np.sign(move @ np.array([math.cos(seg[0, 2]), math.sin(seg[0, 2])])))

    for k in range(1, len(drive.kinds)):
        # Merged: two neighbours of one kind always differ in sense (a stop).
        if drive.kinds[k] == drive.kinds[k - 1]:
            kind = drive.kinds[k]
            assert sense(kind, drive.segments[k - 1]) != sense(kind, drive.segments[k])
    traj, _ = time_parameterize_segments(drive.segments, limits, robot.joint_names)
    check_drive(path, drive, traj, checker, limits, fine_resolution=0.02)


def test_turn_across_pi_stays_in_the_yaw_range(robot: RobotModel, limits: TimingLimits) -> None:
    """The shortest turn would cross +-pi; the output stays continuous and in range."""
    checker = CollisionChecker(robot, [], margin=0.002)
    a = pose(robot, (0.0, 0.0), 3.0)
    b = pose(robot, (1.0 * math.cos(-3.0), 1.0 * math.sin(-3.0)), -3.0)
    drive = convert_to_drive(np.array([a, b]), checker)
    psi = drive.waypoints[:, 2]
    assert np.all(np.abs(psi) <= math.pi + 1e-12)
    assert np.abs(np.diff(psi)).max() <= DriveConfig().max_turn_step + 1e-12
    traj, _ = time_parameterize_segments(drive.segments, limits, robot.joint_names)
    check_drive(np.array([a, b]), drive, traj, checker, limits, fine_resolution=0.02)


# ------------------------------------------------------------ fallbacks
def test_reverse_driving_when_the_forward_turn_collides(
    robot: RobotModel, limits: TimingLimits
) -> None:
    checker = CollisionChecker(robot, [post(-0.543, -0.424)], margin=0.002)
    a = pose(robot, (0.0, 0.0), 0.0)
    b = robot.named_configurations["nominal"].copy()
    b[0:3] = (-0.5295, 0.4958, 0.5455)
    path = np.array([a, b])
    assert checker.certify_path(path)[0]  # the holonomic edge is free
    drive = convert_to_drive(path, checker, DriveConfig(max_depth=0))
    assert drive.ok and drive.reversed_edges == 1
    seg = drive.segments[drive.kinds.index(DRIVE)]
    move = axle_midpoint(seg[-1], D) - axle_midpoint(seg[0], D)
    assert move @ np.array([math.cos(seg[0, 2]), math.sin(seg[0, 2])]) < 0  # backwards
    traj, _ = time_parameterize_segments(drive.segments, limits, robot.joint_names)
    check_drive(path, drive, traj, checker, limits)


def test_subdivision_when_both_directions_collide(robot: RobotModel, limits: TimingLimits) -> None:
    checker = CollisionChecker(robot, [post(-0.344, -0.521)], margin=0.002)
    a = pose(robot, (0.0, 0.0), 0.0)
    b = robot.named_configurations["nominal"].copy()
    b[0:3] = (0.1384, 1.2424, 0.5492)
    path = np.array([a, b])
    assert checker.certify_path(path)[0]
    direct = convert_to_drive(path, checker, DriveConfig(max_depth=0))
    assert direct.status is DriveStatus.BLOCKED and direct.failed_edge == 0
    drive = convert_to_drive(path, checker)
    assert drive.ok and drive.subdivided_edges >= 1
    traj, _ = time_parameterize_segments(
        drive.segments, limits, robot.joint_names, is_valid_batch=checker.check_batch
    )
    check_drive(path, drive, traj, checker, limits)


def test_blocked_turn_between_two_walls_is_reported(robot: RobotModel) -> None:
    """Sideways in a corridor: free for a holonomic base, impossible for the drive."""
    checker = CollisionChecker(robot, [wall(-0.44), wall(0.44)], margin=0.002)
    a = pose(robot, (0.0, -0.02), 0.0)
    b = pose(robot, (0.0, 0.02), 0.0)
    path = np.array([a, b])
    assert checker.certify_path(path)[0]
    drive = convert_to_drive(path, checker)
    assert not drive.ok and drive.status is DriveStatus.BLOCKED
    assert drive.failed_edge == 0 and drive.segments == []
    assert "turn in place" in drive.message and "edge 0" in drive.message
    assert drive.subdivided_edges >= DriveConfig().max_depth
    with pytest.raises(NonholonomicConversionError) as info:
        drive.require()
    assert info.value.edge == 0
    # The planner's drive check rejects the edge too, in both directions.
    validator = DriveMotionValidator(checker, 0.02)
    assert not validator(a, b) and not validator(b, a)


# ------------------------------------------------------- planner's drive check
def test_drive_motion_check_is_symmetric_and_matches_the_conversion(robot: RobotModel) -> None:
    checker = CollisionChecker(robot, [post(0.6, 0.3, 0.15), post(-0.4, 0.9, 0.2)], margin=0.002)
    validator = DriveMotionValidator(checker, 0.02)
    rng = np.random.default_rng(2)
    nominal = robot.named_configurations["nominal"]
    agree = 0
    for _ in range(40):
        a, b = nominal.copy(), nominal.copy()
        a[0:3] = (*rng.uniform(-1.5, 1.5, 2), rng.uniform(-3.0, 3.0))
        b[0:3] = (*rng.uniform(-1.5, 1.5, 2), rng.uniform(-3.0, 3.0))
        if not (checker.is_valid(a) and checker.is_valid(b)):
            continue
        states = validator.motion_states(a, b)
        assert np.array_equal(states[-1], b)
        steps = np.linalg.norm(np.diff(np.vstack([a, states]), axis=0), axis=1)
        assert steps.max() <= 0.02 + 1e-9
        ok = validator(a, b)
        assert ok == validator(b, a)
        if validator.certify(a, b):
            assert ok  # a certified first variant passes the discrete check
            agree += 1
    assert agree >= 3


def test_waypoint_refinement_keeps_a_path_drivable(robot: RobotModel, limits: TimingLimits) -> None:
    """BI²RRT*'s hill climbing under its drive check: shorter, still drivable and certified."""
    checker = CollisionChecker(robot, [post(0.0, 0.0, 0.3)], margin=0.002)
    coarse = DriveMotionValidator(checker, 0.02)
    fine = refinement_motion_check(checker, 0.02, DriveConfig())
    # A detour well clear of the post, which the climbing pulls in towards it.
    path = np.array(
        [pose(robot, (-1.6, 0.0), 0.0), pose(robot, (0.0, 1.4), 0.0), pose(robot, (1.6, 0.0), 0.0)]
    )
    assert all(coarse(a, b) for a, b in itertools.pairwise(path))
    better = perturb_path(
        path, lambda a, b: coarse(a, b) and fine(a, b), np.random.default_rng(0), moves=300
    )
    assert path_length(better) < path_length(path) - 0.1
    assert np.array_equal(better[[0, -1]], path[[0, -1]])
    assert all(fine(a, b) for a, b in itertools.pairwise(better))
    drive = convert_to_drive(better, checker)
    traj, _ = time_parameterize_segments(drive.segments, limits, robot.joint_names)
    check_drive(better, drive, traj, checker, limits)


# ------------------------------------------------------- piecewise trajectory
def test_piecewise_trajectory_interface(robot: RobotModel, limits: TimingLimits) -> None:
    checker = CollisionChecker(robot, [], margin=0.002)
    path = random_chain(robot, checker, 2, np.random.default_rng(3))
    drive = convert_to_drive(path, checker)
    traj, _ = time_parameterize_segments(drive.segments, limits, robot.joint_names)
    assert isinstance(traj, PiecewiseTrajectory) and len(traj.pieces) == len(drive.segments)
    assert traj.t[0] == 0.0 and np.all(np.diff(traj.t) > 0)
    assert traj.t[-1] == pytest.approx(traj.duration)
    assert traj.duration == pytest.approx(sum(p.duration for p in traj.pieces))
    q, qd, _ = traj.sample(traj.t)
    np.testing.assert_allclose(q, traj.q)
    np.testing.assert_allclose(qd, traj.qd)
    # At rest outside [0, T] and at every piece boundary, continuous across it.
    q_out, qd_out, _ = traj.sample(np.array([-1.0, traj.duration + 1.0]))
    np.testing.assert_allclose(q_out, [path[0], path[-1]], atol=1e-9)
    assert np.abs(qd_out).max() == 0.0
    for t0 in traj.start_times[1:]:
        q_b, qd_b, _ = traj.sample(np.array([t0 - 1e-9, t0, t0 + 1e-9]))
        assert np.abs(q_b - q_b[1]).max() < 1e-6 and np.abs(qd_b).max() < 1e-6


def test_segments_must_join(robot: RobotModel, limits: TimingLimits) -> None:
    a = robot.named_configurations["nominal"]
    b = a.copy()
    b[0] += 1.0
    c = b.copy()
    c[0] += 0.5
    with pytest.raises(TimeParameterizationError, match="segment 1 starts"):
        time_parameterize_segments(
            [np.array([a, b]), np.array([c, c + 0.1])], limits, robot.joint_names
        )
    with pytest.raises(TimeParameterizationError, match="no segments"):
        time_parameterize_segments([], limits, robot.joint_names)


@pytest.mark.parametrize(
    "kwargs", [{"max_turn_step": 0.0}, {"mount_offset": float("nan")}, {"max_depth": -1}]
)
def test_config_is_validated(kwargs: dict[str, float]) -> None:
    with pytest.raises(NonholonomicConversionError):
        DriveConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_input(robot: RobotModel) -> None:
    checker = CollisionChecker(robot, [], margin=0.002)
    with pytest.raises(NonholonomicConversionError, match="shape"):
        convert_to_drive(np.zeros((3, 4)), checker)
    bad = np.array([robot.named_configurations["nominal"]] * 2)
    bad[1, 0] = np.nan
    with pytest.raises(NonholonomicConversionError, match="not finite"):
        convert_to_drive(bad, checker)
    erd = example_robot_data_dir()
    if erd is None:
        pytest.skip("example-robot-data not installed")
    urdf = erd / "panda_description" / "urdf" / "panda.urdf"
    for base, motion in (("planar", "holonomic"), ("fixed", "fixed")):
        panda = RobotModel(RobotSpec(urdf=urdf, base=base, package_dirs=[erd.parent.parent]))
        assert panda.base_motion == motion and panda.drive is None
    fixed = CollisionChecker(panda, [])
    with pytest.raises(NonholonomicConversionError, match="no planar base"):
        convert_to_drive(np.zeros((2, panda.n)), fixed)


# ------------------------------------------------------- planned world paths
@pytest.fixture(scope="module", params=["default", "doorway"])
def planned(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    world = load_world(ROOT / "worlds" / f"{request.param}.yaml")
    world.planner.max_iterations = 300
    return pipeline.plan_world(world, time_limit=10.0)


def test_planned_world_paths(planned) -> None:  # type: ignore[no-untyped-def]
    outcome = planned
    assert outcome.solved and outcome.drive is not None
    m = outcome.metrics
    assert m["base_motion"] == "differential" and m["certified_collision_free"] is True
    assert m["path_fine_check_ok"] is True and m["path_certified"] is True
    assert m["drive_segments"] == len(outcome.drive.segments) >= 3
    assert m["nonholonomic_violation_max_m_s"] <= LATERAL_TOL
    assert m["path_cost"]["drive"] > 0 and m["path_cost"]["shortcut"] > 0
    assert m["duration_s"] == pytest.approx(outcome.trajectory.duration)
    limits = limits_from_robot(outcome.world.robot, outcome.world.timing)
    check_drive(outcome.path, outcome.drive, outcome.trajectory, outcome.checker, limits)


def test_not_drivable_is_a_status(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    blocked = DrivePath([], [], status=DriveStatus.BLOCKED, message="blocked here", failed_edge=0)
    monkeypatch.setattr(pipeline, "convert_to_drive", lambda *args, **kwargs: blocked)
    world = load_world(ROOT / "worlds" / "empty_room.yaml")
    world.planner.max_iterations = 50
    outcome = pipeline.plan_world(world)
    assert outcome.status is PlanStatus.NOT_DRIVABLE and not outcome.solved
    assert outcome.metrics["status"] == "not drivable"
    assert outcome.metrics["nonholonomic_error"] == "blocked here"
    out = tmp_path / "out"
    args = ["plan", str(world.path), "--out", str(out), "--iterations", "50", "--no-plot"]
    assert main(args) == EXIT_TIMING
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["solved"] is False and metrics["status"] == "not drivable"
