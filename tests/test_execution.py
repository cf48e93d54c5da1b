"""Execution stays on what was certified (issue 12): plan following, dampers, time scaling."""

from __future__ import annotations

import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hocil.pipeline import RunConfig, run_trajectory
from hocil.trajectory import TaskTrajectory, minimum_jerk, sample_times
from hocil.world import World, load_world
from hocil_control.dampers import DamperConfig, damper_rows
from hocil_control.kinematics import ControlledRobot
from hocil_control.time_scaling import ReferenceClock, TimeScalingConfig
from hocil_control.tracking_qp import TrackingWeights
from hocil_plan.collision import CollisionChecker

PANDA = """
robot:
  urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
  srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
  base: fixed
  ee_frame: panda_hand
"""
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8, 0.0, 0.0])
Q1 = np.array([1.2, 0.3, -0.4, -1.6, 0.3, 2.3, 0.2, 0.0, 0.0])


def _world(tmp_path: Path, obstacles: str = "obstacles: []") -> World:
    path = tmp_path / "w.yaml"
    body = PANDA + obstacles + "\nstart: {joints: {}}\ngoal: {joints: {}}\n"
    path.write_text(textwrap.dedent(body))
    return load_world(path)


def _move(world: World, duration: float, hold: float = 0.5) -> TaskTrajectory:
    """A minimum-jerk joint move Q0 -> Q1 and its end-effector reference, sampled at 1 ms."""
    robot = world.robot
    q0, q1 = Q0[: robot.n], Q1[: robot.n]
    t = sample_times(duration + hold, 1e-3)
    s, s_dot, _ = minimum_jerk(np.clip(t / duration, 0.0, 1.0))
    q = q0 + np.outer(s, q1 - q0)
    qd = np.outer(s_dot / duration, q1 - q0)
    position = np.array([robot.ee_position(qk) for qk in q])
    velocity = np.array([robot.ee_jacobian(qk)[:3] @ v for qk, v in zip(q, qd, strict=True)])
    return TaskTrajectory(t, position, velocity, q[0].copy(), q, qd, source="planner")


def _run(world: World, trajectory: TaskTrajectory, config: RunConfig) -> dict:
    outcome = run_trajectory(trajectory, ControlledRobot(world.robot), config, world)
    return outcome.metrics


REFERENCE = RunConfig(solver="reference")


def test_plan_following_keeps_the_redundant_joints_on_the_plan(tmp_path: Path) -> None:
    world = _world(tmp_path)
    trajectory = _move(world, 2.0)
    followed = _run(world, trajectory, REFERENCE)
    assert followed["plan_deviation_max"] < 3e-3  # issue 12 target: 0.01
    assert followed["ee_error_max_m"] < 1e-4
    # The thesis' objective (the joint task weighted as c0) lets the infinity
    # norm shave the fastest joint: the same plan drifts much further.
    thesis = replace(
        REFERENCE, tracker=replace(REFERENCE.tracker, weights=TrackingWeights(c_plan=0.5))
    )
    drifted = _run(world, trajectory, thesis)
    assert drifted["plan_deviation_max"] > 5 * followed["plan_deviation_max"]


def test_damper_rows_are_the_distance_derivative(tmp_path: Path) -> None:
    world = load_world(Path(__file__).resolve().parent.parent / "worlds" / "tabletop.yaml")
    checker = CollisionChecker(world.robot, world.obstacles)
    robot = ControlledRobot(world.robot)
    config = DamperConfig(influence=0.3, max_pairs=40)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(20):
        q = world.robot.clip(rng.uniform(world.robot.limits.lower, world.robot.limits.upper))
        pairs = [p for p in checker.near(q, config.influence) if p.distance > 5e-3]
        if not pairs:
            continue
        state = robot.initial_state(q)
        robot.position_and_jacobian(state)  # the joint Jacobians the rows use
        G, _ = damper_rows(
            pairs, lambda j, p, s=state: robot.point_jacobian(s, j, p), robot.n, config
        )
        u = rng.normal(size=robot.n)
        # Central differences with a step well above GJK's tolerance (1e-6 m).
        eps = 1e-4
        ahead = {p.names: p.distance for p in checker.near(q + eps * u, config.influence)}
        behind = {p.names: p.distance for p in checker.near(q - eps * u, config.influence)}
        for row, pair in enumerate(pairs[: config.max_pairs]):
            if pair.names in ahead and pair.names in behind:
                rate = (ahead[pair.names] - behind[pair.names]) / (2 * eps)
                assert -G[row] @ u == pytest.approx(rate, abs=2e-3 * (1 + abs(rate)))
                checked += 1
    assert checked >= 20


def test_dampers_keep_a_reference_through_an_obstacle_out_of_contact(tmp_path: Path) -> None:
    plain = _world(tmp_path)
    trajectory = _move(plain, 2.0)
    middle = trajectory.position[1000]  # the end effector's path passes through this ball
    ball = (
        f"obstacles:\n  - {{name: ball, type: sphere, radius: 0.05, "
        f"position: [{middle[0]:.4f}, {middle[1]:.4f}, {middle[2]:.4f}]}}"
    )
    world = _world(tmp_path, ball)
    without = _run(world, trajectory, replace(REFERENCE, dampers=False))
    assert not without["executed_collision_free"]
    with_dampers = _run(world, trajectory, REFERENCE)
    assert with_dampers["executed_collision_free"]
    assert with_dampers["damper_nearest_distance_m"] >= DamperConfig().safety - 5e-4
    assert with_dampers["executed_min_clearance_m"] > 0.0


def test_time_scaling_slows_a_reference_the_joints_cannot_follow(tmp_path: Path) -> None:
    world = _world(tmp_path)
    fast = _move(world, 0.6)  # joint 1 would need 3.75 rad/s (its limit: 2.175)
    scaled = _run(world, fast, REFERENCE)
    assert scaled["time_scaling_min"] < 0.9
    assert scaled["extra_duration_s"] > 0.1
    assert scaled["reference_completed"]
    assert scaled["ee_error_final_m"] < 1e-4
    unscaled = _run(world, fast, replace(REFERENCE, time_scaling=None))
    assert unscaled["time_scaling_min"] == 1.0 and unscaled["extra_duration_s"] == 0.0
    assert scaled["plan_deviation_max"] < 0.5 * unscaled["plan_deviation_max"]


def test_reference_clock_at_full_rate_hands_out_the_samples_themselves(tmp_path: Path) -> None:
    trajectory = _move(_world(tmp_path), 0.5, hold=0.0)
    clock = ReferenceClock(trajectory, TimeScalingConfig(), joints=True)
    assert trajectory.q is not None
    for k in range(trajectory.t.shape[0]):
        sample = clock.sample()
        assert np.array_equal(sample.position, trajectory.position[k])
        assert sample.joints is not None and np.array_equal(sample.joints[0], trajectory.q[k])
        assert clock.finished == (k == trajectory.t.shape[0] - 1)
        clock.advance(0.0)
    assert clock.rate_min == 1.0


def test_reference_clock_slows_under_slack_and_recovers(tmp_path: Path) -> None:
    trajectory = _move(_world(tmp_path), 2.0)
    config = TimeScalingConfig()
    clock = ReferenceClock(trajectory, config, joints=False)
    for _ in range(100):
        clock.sample()
        clock.advance(1.0)
    assert clock.rate == pytest.approx(max(config.minimum, np.exp(-config.slow_down * 0.1)))
    tau = clock.tau
    for _ in range(100):
        clock.sample()
        clock.advance(0.0)
    assert clock.tau > tau and clock.rate == pytest.approx(min(1.0, clock.rate_min + 0.1))


def test_a_differential_drive_follows_a_reverse_drive_heading_and_all(tmp_path: Path) -> None:
    """Steering P_M alone turns the base round in reverse; the pose law keeps the heading."""
    path = tmp_path / "room.yaml"
    body = "robot: mobile_iiwa\nbounds: {x: [-5, 5], y: [-5, 5]}\nobstacles: []\n"
    path.write_text(body + "start: {joints: {}}\ngoal: {joints: {}}\n")
    world = load_world(path)
    robot = world.robot
    q0 = robot.named_configurations["nominal"].copy()
    q1 = q0.copy()
    q1[0] -= 1.5  # 1.5 m straight back along the heading
    t = sample_times(4.0, 1e-3)
    s, s_dot, _ = minimum_jerk(np.clip(t / 3.5, 0.0, 1.0))
    q = q0 + np.outer(s, q1 - q0)
    qd = np.outer(s_dot / 3.5, q1 - q0)
    position = np.array([robot.ee_position(qk) for qk in q])
    velocity = np.array([robot.ee_jacobian(qk)[:3] @ v for qk, v in zip(q, qd, strict=True)])
    trajectory = TaskTrajectory(t, position, velocity, q[0].copy(), q, qd, source="planner")
    start = trajectory.initial_configuration.copy()
    start[2] += 0.02  # a small heading error to recover from
    trajectory = replace(trajectory, initial_configuration=start)
    outcome = run_trajectory(
        trajectory, ControlledRobot(robot), replace(REFERENCE, dampers=False), world
    )
    assert outcome.metrics["tracked"]
    log = outcome.log
    assert log.configuration_reference is not None
    heading_error = np.abs(log.configuration[:, 2] - log.configuration_reference[:, 2])
    assert heading_error[0] == pytest.approx(0.02)
    assert heading_error.max() < 0.1  # it never turns round (steering P_M alone: pi)
    assert heading_error[-1] < 1e-3  # and the initial error is gone
    assert float(np.abs(log.configuration[-1] - q1).max()) < 2e-3


HELD_OUT = sorted(
    [
        *(Path(__file__).resolve().parent.parent / "worlds" / "heldout").glob("*.yaml"),
        *(Path(__file__).resolve().parent.parent / "benchmarks" / "tiago").glob("*.yaml"),
    ]
)


@pytest.mark.parametrize("path", HELD_OUT, ids=[p.stem for p in HELD_OUT])
def test_the_held_out_worlds_load_with_valid_start_configurations(path: Path) -> None:
    world = load_world(path)
    checker = CollisionChecker(world.robot, world.obstacles)
    if world.start.configuration is not None:
        assert checker.is_valid(np.asarray(world.start.configuration))
