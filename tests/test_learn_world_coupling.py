"""A DMP coupled to a world's obstacles by their closest points (``ClosestPointCoupling``).

Straight demonstrations are aimed through boxes, cylinders and spheres
(seeded poses and sizes); the coupled roll-out must keep the safety distance
and still reach the goal, the uncoupled one must hit. The steering term is
Eq. (3.34) at the closest point, the barrier is conservative and vanishes at
rest beyond its band, and a world without obstacles (or with none in reach)
rolls out as without coupling.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from hocil.geometry import ObstacleDistances
from hocil.pipeline import RunConfig, learned_source
from hocil.trajectory import minimum_jerk
from hocil.world import Obstacle, load_world, quaternion_from_rpy
from hocil_control.kinematics import ControlledRobot
from hocil_learn.demos import Demonstration
from hocil_learn.dmp import (
    ClosestPointCoupling,
    ClosestPoints,
    CouplingSum,
    EnhancedDMP,
    ObstacleCoupling,
)
from hocil_learn.source import LearnedSource

WORLDS = Path(__file__).resolve().parents[1] / "worlds"


def _line(a: np.ndarray, b: np.ndarray, duration: float) -> Demonstration:
    t = np.linspace(0.0, duration, 401)
    s, _, _ = minimum_jerk(t / duration)
    return Demonstration(t, a + np.outer(s, b - a))


def _blocking_obstacle(rng: np.random.Generator, k: int, a: np.ndarray, b: np.ndarray) -> Obstacle:
    """A box, cylinder or sphere (by ``k``) near the middle of the segment a-b, randomly posed."""
    centre = 0.5 * (a + b) + rng.uniform(-0.08, 0.08, 3)
    q = quaternion_from_rpy(rng.uniform(-0.5, 0.5, 3))
    kind = ("box", "cylinder", "sphere")[k % 3]
    if kind == "box":
        return Obstacle("block", "box", centre, q, size=rng.uniform(0.2, 0.5, 3))
    if kind == "cylinder":
        return Obstacle(
            "block", "cylinder", centre, q, radius=float(rng.uniform(0.1, 0.25)), length=0.8
        )
    return Obstacle.sphere("block", centre, float(rng.uniform(0.1, 0.25)))


@pytest.mark.parametrize("duration", [4.0, 12.0])
def test_an_obstacle_between_start_and_goal_is_avoided_and_the_goal_reached(
    duration: float,
) -> None:
    """Seeded obstacles across 2 m motions (peak speed ~1 and ~0.3 m/s).

    Measured over these cases: the uncoupled motions run 51-158 mm deep into
    the obstacles; coupled, the clearance is 66-73 mm at 4 s and 82-94 mm at
    12 s (safety distance 50 mm) and the goal error < 1e-12 m after 4 tau.
    Steering alone (``barrier_gain=0``) still enters 4 of the 6 obstacles at
    4 s (up to 106 mm deep) and 2 of 6 at 12 s (module docstring of
    :mod:`hocil_learn.dmp`).
    """
    rng = np.random.default_rng(7)
    for k in range(6):
        a = np.array([0.0, 0.0, 0.8])
        direction = rng.normal(size=3) * [1.0, 1.0, 0.3]
        b = a + 2.0 * direction / np.linalg.norm(direction)
        obstacle = _blocking_obstacle(rng, k, a, b)
        field = ObstacleDistances([obstacle])
        model = EnhancedDMP().fit(_line(a, b, duration))
        free = model.rollout(1e-3, 4 * duration).x
        assert field.clearance(free)[0] < 0.0  # the learned motion goes through it
        coupling = ClosestPointCoupling(field, goal=b)
        model.configure(coupling=coupling)
        roll = model.rollout(1e-3, 4 * duration)
        model.coupling = None
        assert coupling.clearance(roll.x) >= coupling.safety_distance, (k, obstacle.kind)
        assert np.linalg.norm(roll.x[-1] - b) < 5e-3
        assert np.linalg.norm(roll.xd[-1]) < 1e-3


def test_the_steering_term_is_eq_334_at_the_closest_point() -> None:
    """Barrier off: P = w(d) P_3.34(M = closest point), perpendicular to the velocity.

    For a sphere the closest point lies on the line to the centre, so the
    term is the thesis' point-obstacle term of the centre, weighted.
    """
    rng = np.random.default_rng(8)
    box = Obstacle("b", "box", np.zeros(3), quaternion_from_rpy([0.3, -0.2, 0.9]), size=np.ones(3))
    sphere = Obstacle.sphere("s", np.zeros(3), 0.4)
    for obstacle in (box, sphere):
        field = ObstacleDistances([obstacle])
        coupling = ClosestPointCoupling(field, gain=50.0, alpha=2.0, barrier_gain=0.0)
        checked = 0
        for _ in range(200):
            x, v = rng.normal(0, 0.6, 3), rng.normal(0, 1, 3)
            (point, distance, _), *_ = field.nearest(x.tolist()) or [(None, math.inf, -1)]
            if not 0.0 < distance < coupling.influence_distance:
                continue
            p = coupling(x, v)
            w = coupling.weight(distance)
            thesis = ObstacleCoupling(np.array(point), gain=50.0, alpha=2.0)
            np.testing.assert_allclose(p, w * thesis(x, v), rtol=1e-9, atol=1e-12)
            if obstacle.kind == "sphere":
                centre = ObstacleCoupling(np.zeros(3), gain=50.0, alpha=2.0)
                np.testing.assert_allclose(p, w * centre(x, v), rtol=1e-7, atol=1e-12)
            assert abs(p @ v) <= 1e-9 * max(1.0, np.linalg.norm(p) * np.linalg.norm(v))
            checked += 1
        assert checked > 40
        # Farther than the influence distance: nothing.
        far = np.array([coupling.influence_distance + 1.0, 0.0, 0.0])  # box corner: 0.87 m
        assert np.all(coupling(far, np.array([-1.0, 0.1, 0.0])) == 0.0)
    assert coupling.weight(coupling.safety_distance) == 1.0
    assert coupling.weight(coupling.influence_distance) == 0.0


def test_the_barrier_is_a_conservative_outward_push_that_is_zero_at_rest_outside_its_band() -> None:
    field = ObstacleDistances(
        [Obstacle("b", "box", np.zeros(3), np.array([1.0, 0, 0, 0]), size=np.ones(3))]
    )
    coupling = ClosestPointCoupling(field, max_barrier_acceleration=1e9)
    ds, db, eta = coupling.safety_distance, coupling.barrier_edge, coupling.barrier_gain

    def potential(d: float) -> float:
        return 0.5 * eta * ((db - d) / (d - ds)) ** 2 if d < db else 0.0

    for d in np.linspace(ds + 0.002, db + 0.02, 40):
        h = 1e-7
        expected = -(potential(d + h) - potential(d - h)) / (2 * h)
        assert coupling.barrier(float(d)) == pytest.approx(max(expected, 0.0), rel=1e-5, abs=1e-6)
        # At rest (no steering) the coupling is the barrier, straight out of the face.
        x = np.array([0.5 + d, 0.1, -0.2])
        np.testing.assert_allclose(coupling(x, np.zeros(3)), [coupling.barrier(float(d)), 0, 0])
    capped = ClosestPointCoupling(field, max_barrier_acceleration=30.0)
    assert capped.barrier(ds + 1e-4) == 30.0 and capped.barrier(ds - 0.01) == 30.0


def test_a_goal_near_an_obstacle_stays_a_rest_point() -> None:
    """The barrier band of an obstacle near the goal ends at the goal (P(g, 0) = 0)."""
    field = ObstacleDistances([Obstacle.sphere("s", np.zeros(3), 0.3)])
    goal = np.array([0.37, 0.0, 0.0])  # 7 cm from the surface, inside the 10 cm band
    plain = ClosestPointCoupling(field)
    assert np.linalg.norm(plain(goal, np.zeros(3))) > 0.0
    coupling = ClosestPointCoupling(field, goal=goal)
    assert np.all(coupling(goal, np.zeros(3)) == 0.0)
    assert coupling.barrier(0.06, 0) > 0.0  # still a barrier closer in
    assert coupling.goal_conflicts == ()
    inside = ClosestPointCoupling(field, goal=np.array([0.32, 0.0, 0.0]))
    assert inside.goal_conflicts == (0,)
    # Reaches that goal from afar, past the sphere.
    model = EnhancedDMP().fit(_line(np.array([-1.0, 0.05, 0.02]), goal, 6.0))
    model.configure(coupling=coupling)
    roll = model.rollout(1e-3, 24.0)
    assert np.linalg.norm(roll.x[-1] - goal) < 5e-3
    assert coupling.clearance(roll.x) >= coupling.safety_distance


def test_motion_along_a_face_normal_stops_safely_short() -> None:
    """The documented limitation: heading exactly along a face normal is not steered.

    The closest point of a face lies on the normal, so theta = 0 and the
    steering term vanishes (the steering law's unstable equilibrium): only
    round-off (here 6e-14 m in z, grown to 0.1 m by t = 3 s) gets the motion
    off the line, too late to go around, and the barrier holds it in front of
    the face, short of the goal (measured: 1.28 m short after 4 tau, 70 mm
    from the face). What must hold is the safety distance.
    """
    a, b = np.array([0.0, 0.0, 0.5]), np.array([2.0, 0.0, 0.5])
    field = ObstacleDistances(
        [
            Obstacle(
                "b",
                "box",
                np.array([1.0, 0.0, 0.5]),
                np.array([1.0, 0, 0, 0]),
                size=np.full(3, 0.4),
            )
        ]
    )
    model = EnhancedDMP().fit(_line(a, b, 6.0))
    coupling = ClosestPointCoupling(field, goal=b)
    model.configure(coupling=coupling)
    roll = model.rollout(1e-3, 24.0)
    assert coupling.clearance(roll.x) >= coupling.safety_distance


class _Counting:
    """A ClosestPoints double: no obstacles, counts the queries."""

    names: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.calls = 0

    def __len__(self) -> int:
        return 0

    def nearest(self, x, within):  # type: ignore[no-untyped-def]
        self.calls += 1
        return []

    def clearance(self, path):  # type: ignore[no-untyped-def]
        return math.inf, -1, -1


@pytest.fixture(scope="module")
def room():
    world = load_world(WORLDS / "empty_room.yaml")
    robot = ControlledRobot(world.robot)
    q0 = world.start.configuration
    ee = robot.ee_position(robot.initial_state(q0))
    t = np.linspace(0.0, 2.0, 201)
    mj, _, _ = minimum_jerk(t / 2.0)
    model = EnhancedDMP(n_basis=20).fit(Demonstration(t, ee + np.outer(mj, [0.6, 0.2, -0.3])))
    return world, q0, ee, model


def test_a_world_without_obstacles_rolls_out_exactly_as_uncoupled(room) -> None:
    world, q0, ee, model = room
    goal = ee + np.array([0.6, 0.2, -0.3])
    plain = LearnedSource(model, q0, world.robot, goal=goal).trajectory(1e-3)
    assert isinstance(ObstacleDistances([]), ClosestPoints)
    double = _Counting()
    for obstacles in (ObstacleDistances([]), double):
        coupled = LearnedSource(model, q0, world.robot, goal=goal, obstacles=obstacles)
        traj = coupled.trajectory(1e-3)
        np.testing.assert_array_equal(traj.position, plain.position)
        np.testing.assert_array_equal(traj.velocity, plain.velocity)
        assert traj.parameters["world_coupling"] == "no"
    assert double.calls == 0  # not even attached
    # Obstacles out of reach: the coupling is attached but exerts nothing.
    far = ObstacleDistances([Obstacle.sphere("far", ee + np.array([0.0, 0.0, 3.0]), 0.2)])
    traj = LearnedSource(model, q0, world.robot, goal=goal, obstacles=far).trajectory(1e-3)
    assert traj.parameters["world_coupling"] == "yes"
    np.testing.assert_allclose(traj.position, plain.position, atol=1e-9)
    assert traj.parameters["reference_min_clearance_m"] == pytest.approx(
        far.clearance(plain.position)[0], abs=1e-9
    )


def test_the_source_couples_the_world_and_restores_the_model(room, caplog) -> None:
    world, q0, ee, model = room
    goal = ee + np.array([0.6, 0.2, -0.3])
    # A ball on the learned path (a point at 40 % of it, nudged off the line).
    path = LearnedSource(model, q0, world.robot, goal=goal).trajectory(1e-3).position
    centre = path[int(0.4 * len(path))] + np.array([0.0, 0.02, 0.01])
    field = ObstacleDistances([Obstacle.sphere("ball", centre, 0.08)])
    own = ObstacleCoupling(centre + np.full(3, 5.0))  # a model-file coupling, far away
    model.coupling = own
    try:
        with caplog.at_level(logging.WARNING):
            coupled = LearnedSource(model, q0, world.robot, goal=goal, obstacles=field)
            traj = coupled.trajectory(1e-3)
            off = LearnedSource(
                model, q0, world.robot, goal=goal, obstacles=field, world_coupling=False
            ).trajectory(1e-3)
        assert model.coupling is own
        assert traj.parameters["reference_min_clearance_m"] >= 0.05
        assert traj.parameters["safety_distance_m"] == 0.05
        assert np.linalg.norm(traj.position[-1] - goal) < 1e-3
        assert off.parameters["world_coupling"] == "no"
        assert off.parameters["reference_min_clearance_m"] < 0.0
        assert "below the coupling's safety distance" not in caplog.text
    finally:
        model.coupling = None
    with pytest.raises(ValueError, match="influence_distance"):
        LearnedSource(
            model, q0, world.robot, obstacles=field, coupling_options={"influence_distance": 0.01}
        )
    with pytest.raises(TypeError, match="ClosestPoints"):
        LearnedSource(model, q0, world.robot, obstacles=[1, 2])  # type: ignore[arg-type]
    assert isinstance(CouplingSum(own)(np.zeros(3), np.ones(3)), np.ndarray)


def test_learned_source_wires_the_world_obstacles() -> None:
    world = load_world(WORLDS / "default.yaml")
    t = np.linspace(0.0, 1.0, 101)
    model = EnhancedDMP(n_basis=10).fit(Demonstration(t, np.outer(t, [1.0, 1.0, 0.0])))
    source = learned_source(RunConfig(source="dmp", model=model), world)
    assert isinstance(source.obstacles, ObstacleDistances)
    assert source.obstacles.names == tuple(o.name for o in world.obstacles)
    assert source.world_coupling
    off = learned_source(RunConfig(source="dmp", model=model, world_coupling=False), world)
    assert not off.world_coupling
