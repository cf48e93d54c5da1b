"""Learned models as trajectory sources: start at the end effector, consistent, trackable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hocil.pipeline import RunConfig, demos_from_world, run_trajectory
from hocil.trajectory import minimum_jerk
from hocil.world import load_world
from hocil_control.kinematics import ControlledRobot
from hocil_learn.demos import Demonstration
from hocil_learn.dmp import EnhancedDMP
from hocil_learn.rollout import Rollout, RolloutModel, until_goal
from hocil_learn.source import LearnedSource

WORLD = Path(__file__).resolve().parents[1] / "worlds" / "empty_room.yaml"


@pytest.fixture(scope="module")
def setup():
    world = load_world(WORLD)
    robot = ControlledRobot(world.robot)
    q0 = world.start.configuration
    ee = robot.ee_position(robot.initial_state(q0))
    t = np.linspace(0.0, 1.0, 201)
    mj, _, _ = minimum_jerk(t)
    # A demonstration elsewhere in the room: the source re-targets its start.
    x = np.array([1.0, 1.0, 1.0]) + np.column_stack([0.3 * mj, 0.1 * np.sin(np.pi * mj), -0.2 * mj])
    model = EnhancedDMP(n_basis=20).fit(Demonstration(t, x))
    return world, robot, q0, ee, model


def test_source_starts_at_the_end_effector_and_is_consistent(setup) -> None:
    world, robot, q0, ee, model = setup
    goal = ee + np.array([0.25, 0.15, -0.1])
    traj = LearnedSource(model, q0, robot.robot, goal=goal, name="dmp").trajectory(1e-3)
    np.testing.assert_allclose(traj.position[0], ee, atol=1e-12)
    np.testing.assert_array_equal(traj.initial_configuration, q0)
    np.testing.assert_allclose(traj.t, np.arange(traj.t.shape[0]) * 1e-3)
    assert np.linalg.norm(traj.position[-1] - goal) < 1e-3  # settled within tolerance
    assert np.all(traj.velocity[-100:] == 0.0)  # the hold at rest
    # Velocity consistent with the positions: central differences, O(dt^2).
    fd = (traj.position[2:] - traj.position[:-2]) / 2e-3
    assert np.abs(fd - traj.velocity[1:-1]).max() < 1e-3
    assert traj.source == "dmp" and traj.parameters["settled"] == "yes"
    # A fixed duration gives exactly that many samples and no hold after a cut-off motion.
    fixed = LearnedSource(model, q0, world.robot, goal=goal, duration=0.5).trajectory(1e-3)
    assert fixed.t.shape == (501,)


def test_learned_source_is_tracked(setup) -> None:
    world, robot, q0, ee, model = setup
    source = LearnedSource(model, q0, robot.robot, goal=ee + np.array([0.2, -0.1, -0.15]), hold=0.2)
    traj = source.trajectory(1e-3)
    outcome = run_trajectory(traj, robot, RunConfig(source="planner", solver="reference"), world)
    assert outcome.metrics["tracked"]
    assert outcome.metrics["ee_error_max_m"] < 1e-3
    assert outcome.metrics["executed_collision_free"]


def test_source_validation(setup) -> None:
    _, robot, q0, _, model = setup
    with pytest.raises(ValueError, match="start_configuration"):
        LearnedSource(model, q0[:3], robot.robot)
    with pytest.raises(ValueError, match="goal"):
        LearnedSource(model, q0, robot.robot, goal=np.zeros(2))
    with pytest.raises(TypeError, match="configure"):
        LearnedSource(object(), q0, robot.robot)  # type: ignore[arg-type]
    planar = EnhancedDMP(n_basis=5).fit(
        Demonstration(np.linspace(0, 1, 20), np.zeros((20, 2)) + np.linspace(0, 1, 20)[:, None])
    )
    with pytest.raises(ValueError, match="3-D"):
        LearnedSource(planar, q0, robot.robot).trajectory(1e-3)


def test_demos_from_world(setup) -> None:
    world = setup[0]
    demos = demos_from_world(world, 3, 0.01, np.random.default_rng(0), time_limit=1.0, seed=1)
    assert len(demos) == 3 and all(d.n_dims == 3 for d in demos)
    robot = setup[1]
    ee0 = robot.ee_position(robot.initial_state(world.start.configuration))
    for d in demos:
        np.testing.assert_allclose(d.x[0], ee0, atol=1e-6)
        assert d.duration > 0.5


class _LinearDS:
    """A time-invariant stand-in with the roll-out protocol: x_dot = -2 (x - g)."""

    time_invariant = True
    n_dims_ = 3

    def __init__(self, goal: np.ndarray) -> None:
        self.goal = goal
        self.start = np.zeros(3)

    def configure(self, *, start=None, goal=None) -> None:
        if start is not None:
            self.start = np.asarray(start, dtype=float)
        if goal is not None:
            self.goal = np.asarray(goal, dtype=float)

    def rollout(self, dt: float, duration: float | None = None, *, tol: float | None = None):
        n = round((20.0 if duration is None else duration) / dt)
        t = np.arange(n + 1) * dt
        x = self.goal + np.exp(-2.0 * t)[:, None] * (self.start - self.goal)
        xd = -2.0 * (x - self.goal)
        keep, settled = until_goal(x, self.goal, tol)
        return Rollout(t[:keep], x[:keep], xd[:keep], None, settled)


def test_source_runs_a_dynamical_system_until_it_arrives(setup) -> None:
    _, robot, q0, ee, _ = setup
    goal = ee + np.array([0.1, 0.0, -0.05])
    model = _LinearDS(goal)
    assert isinstance(model, RolloutModel)
    traj = LearnedSource(model, q0, robot.robot, name="ds", hold=0.1).trajectory(1e-3)
    np.testing.assert_allclose(traj.position[0], ee, atol=1e-12)
    assert np.linalg.norm(traj.position[-1] - goal) < 1e-3
    assert traj.parameters["settled"] == "yes"
    assert traj.duration < 10.0  # stopped at the goal, not at max_duration
    assert np.all(traj.velocity[-100:] == 0.0)
