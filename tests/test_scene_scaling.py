"""Large scenes: the obstacle tree answers every query as Pinocchio's pair list does."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hocil.fields import paused_gc
from hocil.robot import RobotModel, RobotSpec
from hocil.world import Obstacle, load_world, quaternion_from_rpy
from hocil_plan.bench.runner import independent_check
from hocil_plan.collision import (
    AABB_PAD,
    LARGE_SCENE_OBSTACLES,
    CollisionChecker,
    StaticObstacles,
    fine_check_path,
    pairwise_is_valid,
)
from hocil_plan.pipeline import make_checker

#: Obstacles of the medium scene, and the half-width of the square they fill, m.
COUNT, HALF = 300, 7.0
MARGIN = 0.01


def random_obstacles(rng: np.random.Generator, count: int, half: float) -> list[Obstacle]:
    """Spheres, boxes and cylinders at random positions and orientations."""
    out = []
    for k in range(count):
        position = np.array([*rng.uniform(-half, half, 2), rng.uniform(0.1, 2.0)])
        quat = quaternion_from_rpy(rng.uniform(-np.pi, np.pi, 3))
        if k % 3 == 0:
            out.append(Obstacle.sphere(f"s{k}", position, rng.uniform(0.05, 0.3)))
        elif k % 3 == 1:
            out.append(Obstacle(f"b{k}", "box", position, quat, size=rng.uniform(0.05, 0.6, 3)))
        else:
            out.append(
                Obstacle(
                    f"c{k}",
                    "cylinder",
                    position,
                    quat,
                    radius=rng.uniform(0.03, 0.2),
                    length=rng.uniform(0.1, 1.5),
                )
            )
    return out


@pytest.fixture(scope="module")
def checkers() -> tuple[CollisionChecker, CollisionChecker]:
    """The same medium scene through Pinocchio's pairs and through the obstacle tree."""
    rng = np.random.default_rng(31)
    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    robot.set_base_bounds((-HALF + 1, HALF - 1), (-HALF + 1, HALF - 1))
    obstacles = random_obstacles(rng, COUNT, HALF)
    # A held object in two parts and one more obstacle that links may touch (an ACM).
    obstacles[3] = Obstacle.sphere("held#0", obstacles[3].position, 0.2)
    obstacles[4] = Obstacle.sphere("held#1", obstacles[4].position, 0.2)
    frames = robot.model.frames
    links = [str(frames[g.parentFrame].name) for g in robot.collision_model.geometryObjects]
    contacts = [(links[-1], "held"), (links[0], obstacles[7].name)]
    small, large = (
        CollisionChecker(
            robot, obstacles, margin=MARGIN, allowed_contacts=contacts, large_scene=large
        )
        for large in (False, True)
    )
    return small, large


def configurations(checker: CollisionChecker, count: int, seed: int) -> np.ndarray:
    lo, hi = checker.robot.limits.lower, checker.robot.limits.upper
    return np.random.default_rng(seed).uniform(lo, hi, size=(count, len(lo)))


def fresh_distances(checker: CollisionChecker, q: np.ndarray) -> np.ndarray:
    """Pinocchio's distance of every pair on a fresh GeometryData (no GJK warm start)."""
    geom_data = pin.GeometryData(checker.geom_model)
    pin.computeDistances(checker.model, checker.data, checker.geom_model, geom_data, q)
    return np.array([r.min_distance for r in geom_data.distanceResults])


def test_threshold_and_pairs(checkers: tuple[CollisionChecker, CollisionChecker]) -> None:
    small, large = checkers
    assert not small.large_scene and small.scene is None
    assert large.large_scene and large.scene is not None
    # Only the obstacles some link may touch stay Pinocchio geometries in the large scene.
    assert len(large.scene) == COUNT - 3
    assert len(large.geom_model.geometryObjects) == large.n_robot_geoms + 3
    assert large.geometry_names == small.geometry_names
    assert large.pairs == small.pairs
    assert large.n_pairs == small.n_pairs == len(small.pairs)
    frames = small.model.frames
    links = [str(frames[g.parentFrame].name) for g in small.robot.collision_model.geometryObjects]
    skipped = 2 * links.count(links[-1]) + links.count(links[0])  # the allowed contacts
    assert small.n_pairs == small.n_self_pairs + small.n_robot_geoms * COUNT - skipped
    np.testing.assert_array_equal(large.displacement_bounds, small.displacement_bounds)
    auto = CollisionChecker(small.robot, small.obstacles)
    assert auto.large_scene == (COUNT > LARGE_SCENE_OBSTACLES)
    assert not CollisionChecker(small.robot, small.obstacles[:LARGE_SCENE_OBSTACLES]).large_scene


def test_validity_agrees(checkers: tuple[CollisionChecker, CollisionChecker]) -> None:
    small, large = checkers
    qs = configurations(small, 400, seed=32)
    qs[:10, 0] = 1e3  # out of bounds
    single = np.array([large.is_valid(q) for q in qs])
    np.testing.assert_array_equal(single, [small.is_valid(q) for q in qs])
    np.testing.assert_array_equal(large.check_batch(qs), small.check_batch(qs))
    np.testing.assert_array_equal(large.check_batch(qs), single)
    assert 0.1 < single.mean() < 0.9, single.mean()
    for q, ok in zip(qs[:120], single[:120], strict=True):
        assert pairwise_is_valid(large, q) == ok
        assert pairwise_is_valid(large, q, margin=0.0) == pairwise_is_valid(small, q, margin=0.0)
        assert independent_check(large, q[None]) == independent_check(small, q[None])
    large.reset_counter()
    large.check_batch(qs[:7])
    large.is_valid(qs[0])
    assert large.calls == 8


def test_distances_and_pairs_agree(checkers: tuple[CollisionChecker, CollisionChecker]) -> None:
    small, large = checkers
    names = small.geometry_names
    hits = 0
    for q in configurations(small, 40, seed=33):
        reference = fresh_distances(small, q)
        # The same pairs in the same order, to the last bit of a fresh coal query.
        np.testing.assert_allclose(large.pair_distances(q), reference, rtol=0, atol=1e-9)
        # Pinocchio warm-starts GJK from each pair's previous query: equal within GJK's tolerance.
        np.testing.assert_allclose(small.pair_distances(q), reference, rtol=0, atol=1e-4)
        k = int(np.argmin(reference))
        clearance = large.min_clearance(q)
        assert clearance.distance == pytest.approx(reference[k], abs=1e-9)
        assert clearance.pair == (names[small.pairs[k][0]], names[small.pairs[k][1]])
        assert small.min_clearance(q).pair == clearance.pair
        for margin in (None, 0.0, 0.05, 0.5):
            pairs = large.colliding_pairs(q, margin=margin)
            assert pairs == small.colliding_pairs(q, margin=margin)
            limit = MARGIN if margin is None else margin
            expected = [
                (names[i], names[j])
                for (i, j), d in zip(small.pairs, reference, strict=True)
                if d < limit or (limit == 0.0 and d <= 0.0)
            ]
            assert pairs == expected
            hits += len(pairs)
    assert hits > 0


def test_certificates_agree(checkers: tuple[CollisionChecker, CollisionChecker]) -> None:
    small, large = checkers
    rng = np.random.default_rng(34)
    qs = configurations(small, 300, seed=35)
    starts = qs[large.check_batch(qs)][:30]
    segments: dict[bool, list[np.ndarray]] = {True: [], False: []}
    for a in starts:
        b = np.clip(
            a + rng.normal(size=a.size) * 0.1, large.robot.limits.lower, large.robot.limits.upper
        )
        ok = large.certify_motion(a, b)
        assert ok == small.certify_motion(a, b)
        segments[ok].append(np.array([a, b]))
        if ok:
            assert fine_check_path(large, segments[ok][-1], resolution=0.01)[0]
            assert large.certify_motion(a, b, tolerance=0.02) == small.certify_motion(
                a, b, tolerance=0.02
            )
    assert len(segments[True]) > 5 and len(segments[False]) > 0
    good, bad = segments[True][0], segments[False][0]
    for path, expected in (
        (np.vstack([good, good[:1]]), (True, -1)),
        (np.vstack([bad[:1], bad]), (False, 1)),
    ):
        assert large.certify_path(path) == small.certify_path(path) == expected


def test_near_finds_every_close_obstacle() -> None:
    rng = np.random.default_rng(36)
    obstacles = random_obstacles(rng, 500, 20.0)
    # Walls much wider than the rest, kept out of the sorted sweep.
    for k in range(3):
        obstacles.append(
            Obstacle(
                f"wall{k}",
                "box",
                np.array([0.0, 6.0 * k, 1.0]),
                np.array([1.0, 0, 0, 0]),
                size=np.array([40.0, 0.2, 2.0]),
            )
        )
    scene = StaticObstacles(obstacles, np.arange(len(obstacles)), margin=0.0)
    for _ in range(50):
        centre = rng.uniform(-22.0, 22.0, size=(4, 3))
        half = rng.uniform(0.0, 1.0, size=(4, 3))
        pad = rng.uniform(0.0, 2.0, size=4)
        lower, upper = centre - half, centre + half
        box, found = scene.near(lower, upper, pad)
        gap = np.maximum(
            np.maximum(scene.lower[None] - upper[:, None], lower[:, None] - scene.upper[None]), 0.0
        )
        expected = np.argwhere(np.all(gap <= (pad + AABB_PAD)[:, None, None], axis=2))
        np.testing.assert_array_equal(np.column_stack([box, found]), expected)


def test_a_large_world_file_loads_into_a_large_scene_checker(tmp_path: Path) -> None:
    rng = np.random.default_rng(37)
    lines = ["robot: mobile_iiwa", "bounds: {x: [-30, 30], y: [-30, 30]}", "obstacles:"]
    for k in range(1500):
        x, y = rng.uniform(3.0, 30.0) * np.array([1.0, -1.0])[k % 2], rng.uniform(-30, 30)
        lines.append(f"  - {{name: s{k}, type: sphere, radius: 0.3, position: [{x}, {y}, 1.0]}}")
    lines += ["start: nominal", "goal: {joints: {base_x: 1.0}}"]
    path = tmp_path / "many.yaml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    world = load_world(path)
    assert len(world.obstacles) == 1500
    assert gc.isenabled()
    checker = make_checker(world)
    assert checker.large_scene
    assert world.start.configuration is not None
    assert checker.is_valid(world.start.configuration)
    q = world.start.configuration.copy()
    q[:2] = world.obstacles[0].position[:2]
    assert not checker.is_valid(q)
    assert {b for _, b in checker.colliding_pairs(q)} == {"obstacle:s0"}


def test_paused_gc_restores_the_collector() -> None:
    assert gc.isenabled()
    with paused_gc():
        assert not gc.isenabled()
        with paused_gc():
            assert not gc.isenabled()
        assert not gc.isenabled()
    assert gc.isenabled()
    with pytest.raises(ValueError), paused_gc():
        raise ValueError
    assert gc.isenabled()
