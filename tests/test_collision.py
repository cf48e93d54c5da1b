"""Tests of hocil_plan.collision (validity checks, clearance, motion certificates)."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from hocil.robot import RobotModel, RobotSpec
from hocil.world import Obstacle, World, load_world
from hocil_plan.collision import (
    CollisionChecker,
    fine_check_path,
    obstacle_geometry,
    obstacle_placement,
    pairwise_is_valid,
)

WORLDS_DIR = Path(__file__).resolve().parents[1] / "worlds"
#: The mobile base is sampled in this box, around the four cubes (and the origin).
BASE_BOX = 3.0
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def four_cubes() -> tuple[World, CollisionChecker]:
    world = load_world(WORLDS_DIR / "four_cubes.yaml")
    return world, CollisionChecker(world.robot, world.obstacles)


@pytest.fixture(scope="module")
def tabletop() -> tuple[World, CollisionChecker]:
    world = load_world(WORLDS_DIR / "tabletop.yaml")
    return world, CollisionChecker(world.robot, world.obstacles)


@pytest.fixture(scope="module")
def thin_poles() -> CollisionChecker:
    """The mobile iiwa among 2 cm poles and under a 1 cm plate: thin obstacles."""
    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    robot.set_base_bounds((-0.1, 0.1), (-0.1, 0.1))
    obstacles = []
    for k, angle in enumerate(np.linspace(0.0, 2 * np.pi, 8, endpoint=False)):
        radius = 0.8 + 0.3 * (k % 2)
        obstacles.append(
            Obstacle(
                name=f"pole_{k}",
                kind="cylinder",
                position=np.array([radius * np.cos(angle), radius * np.sin(angle), 1.5]),
                quaternion=IDENTITY,
                radius=0.01,
                length=3.0,
            )
        )
    obstacles.append(
        Obstacle(
            name="plate",
            kind="box",
            position=np.array([0.0, 0.0, 2.5]),
            quaternion=IDENTITY,
            size=np.array([3.0, 3.0, 0.01]),
        )
    )
    return CollisionChecker(robot, obstacles)


def sampling_box(checker: CollisionChecker) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = checker.robot.limits.lower.copy(), checker.robot.limits.upper.copy()
    if checker.robot.is_planar:
        lo[:2] = np.maximum(lo[:2], -BASE_BOX)
        hi[:2] = np.minimum(hi[:2], BASE_BOX)
    return lo, hi


def sample(checker: CollisionChecker, rng: np.random.Generator, count: int) -> np.ndarray:
    lo, hi = sampling_box(checker)
    return rng.uniform(lo, hi, size=(count, len(lo)))


def valid_segments(
    checker: CollisionChecker, rng: np.random.Generator, count: int, max_length: float = 0.5
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random segments of Euclidean length up to max_length with valid endpoints."""
    out: list[tuple[np.ndarray, np.ndarray]] = []
    while len(out) < count:
        a = sample(checker, rng, 256)
        d = rng.normal(size=a.shape)
        d *= (rng.uniform(0.0, max_length, len(a)) / np.linalg.norm(d, axis=1))[:, None]
        b = a + d
        ok = checker.check_batch(a) & checker.check_batch(b)
        out += [(a[i], b[i]) for i in np.flatnonzero(ok)]
    return out[:count]


def world_checker(request: pytest.FixtureRequest, name: str) -> CollisionChecker:
    return request.getfixturevalue(name)[1]


# ---------------------------------------------------------------- agreement
# colliding_pairs computes every pair distance (slow with meshes): every k-th sample.
@pytest.mark.parametrize(("name", "pairs_every"), [("four_cubes", 1), ("tabletop", 5)])
def test_checks_agree(name: str, pairs_every: int, request: pytest.FixtureRequest) -> None:
    checker = world_checker(request, name)
    rng = np.random.default_rng(10)
    qs = sample(checker, rng, 1000)
    batch = checker.check_batch(qs)
    assert batch.shape == (len(qs),) and batch.dtype == bool
    robot_names = set(checker.geometry_names[: checker.n_robot_geoms])
    obstacle_names = {f"obstacle:{o.name}" for o in checker.obstacles}
    single = np.zeros(len(qs), dtype=bool)
    for i, q in enumerate(qs):
        assert checker.in_bounds(q)
        single[i] = checker.is_valid(q)
        assert single[i] == pairwise_is_valid(checker, q), i
        assert single[i] == batch[i], i
        if i % pairs_every:
            continue
        pairs = checker.colliding_pairs(q)
        assert (len(pairs) == 0) == single[i], i
        for a, b in pairs:
            assert a in robot_names
            assert b in robot_names or b in obstacle_names
    fraction = single.mean()
    assert 0.1 <= fraction <= 0.9, fraction


@pytest.mark.parametrize("name", ["four_cubes", "tabletop"])
def test_out_of_bounds_is_invalid(name: str, request: pytest.FixtureRequest) -> None:
    checker = world_checker(request, name)
    rng = np.random.default_rng(11)
    lo, hi = checker.robot.limits.lower, checker.robot.limits.upper
    qs = sample(checker, rng, 50)
    for i, q in enumerate(qs):
        j = i % len(q)
        q[j] = hi[j] + 1e-6 if i % 2 else lo[j] - 1e-6
    assert not any(checker.is_valid(q) for q in qs)
    assert not any(pairwise_is_valid(checker, q) for q in qs)
    assert not checker.check_batch(qs).any()
    assert not checker.certify_motion(qs[0], qs[0])


def test_pair_distances_match_coal(
    four_cubes: tuple[World, CollisionChecker], tabletop: tuple[World, CollisionChecker]
) -> None:
    # The k-th distance belongs to the k-th pair (the certificate relies on it).
    rng = np.random.default_rng(12)
    for checker, count in ((four_cubes[1], 30), (tabletop[1], 8)):
        objs = checker.geom_model.geometryObjects
        found = 0
        for q in sample(checker, rng, 200):
            if not checker.is_valid(q):
                continue
            d = checker.pair_distances(q)
            assert d.shape == (len(checker.pairs),)
            pin.updateGeometryPlacements(
                checker.model, checker.data, checker.geom_model, checker.geom_data, q
            )
            for k, (i, j) in enumerate(checker.pairs):
                res = coal.DistanceResult()
                ref = coal.distance(
                    objs[i].geometry,
                    checker.geom_data.oMg[i],
                    objs[j].geometry,
                    checker.geom_data.oMg[j],
                    coal.DistanceRequest(),
                    res,
                )
                # GJK's tolerance (and its warm start) allow ~1e-6 m differences.
                assert d[k] == pytest.approx(ref, abs=1e-5), (k, i, j)
            found += 1
            if found == count:
                break
        assert found == count


def test_obstacle_placement_and_geometry(four_cubes: tuple[World, CollisionChecker]) -> None:
    world, checker = four_cubes
    for k, ob in enumerate(world.obstacles):
        g = checker.geom_model.geometryObjects[checker.n_robot_geoms + k]
        assert g.name == f"obstacle:{ob.name}"
        np.testing.assert_array_equal(obstacle_placement(ob).translation, ob.position)
        geom = obstacle_geometry(ob)
        assert isinstance(geom, coal.Box)
        np.testing.assert_allclose(2 * np.asarray(geom.halfSide), ob.size)


def test_safety_margin(four_cubes: tuple[World, CollisionChecker]) -> None:
    world, plain = four_cubes
    margin = 0.01
    checker = CollisionChecker(world.robot, world.obstacles, margin=margin)
    rng = np.random.default_rng(19)
    qs = sample(checker, rng, 400)
    batch = checker.check_batch(qs)
    plain_batch = plain.check_batch(qs)
    assert 0 < batch.sum() < plain_batch.sum()
    assert not np.any(batch & ~plain_batch)
    for i, q in enumerate(qs):
        valid = checker.is_valid(q)
        assert valid == batch[i] == pairwise_is_valid(checker, q), i
        assert plain_batch[i] == pairwise_is_valid(checker, q, margin=0.0), i
        assert (checker.colliding_pairs(q) == []) == valid, i
        assert (checker.colliding_pairs(q, margin=0.0) == []) == plain_batch[i], i
        d = checker.min_clearance(q).distance
        if abs(d - margin) > 1e-6:
            assert valid == (d > margin), (i, d)
    # Certificates and the fine check use true distances, not the margin.
    close = [q for q, ok, ok0 in zip(qs, batch, plain_batch, strict=True) if ok0 and not ok]
    assert close
    assert checker.certify_motion(close[0], close[0])
    assert fine_check_path(checker, np.array([close[0], close[0]]))[0]
    with pytest.raises(ValueError, match="margin"):
        CollisionChecker(world.robot, world.obstacles, margin=-0.1)


# ------------------------------------------------------------------ counter
def test_calls_counts_single_and_batch(four_cubes: tuple[World, CollisionChecker]) -> None:
    _, checker = four_cubes
    rng = np.random.default_rng(13)
    qs = sample(checker, rng, 17)
    checker.reset_counter()
    assert checker.calls == 0
    for q in qs[:5]:
        checker.is_valid(q)
    assert checker.calls == 5
    checker.check_batch(qs)
    assert checker.calls == 5 + 17
    checker.check_batch(qs[:0])
    assert checker.calls == 5 + 17
    out_of_bounds = qs[0].copy()
    out_of_bounds[0] = 1e3
    checker.is_valid(out_of_bounds)
    assert checker.calls == 5 + 17 + 1
    checker.reset_counter()
    assert checker.calls == 0


# ---------------------------------------------------------------- clearance
@pytest.mark.parametrize(("name", "count"), [("four_cubes", 1000), ("tabletop", 150)])
def test_min_clearance_sign(name: str, count: int, request: pytest.FixtureRequest) -> None:
    checker = world_checker(request, name)
    rng = np.random.default_rng(14)
    band = 1e-6
    valid = checker.check_batch(qs := sample(checker, rng, count))
    assert 0 < valid.sum() < count
    pair_names = [(checker.geometry_names[i], checker.geometry_names[j]) for i, j in checker.pairs]
    for q, ok in zip(qs, valid, strict=True):
        c = checker.min_clearance(q)
        assert c.pair in pair_names
        if ok:
            assert c.distance > -band
        else:
            assert c.distance <= band


# ------------------------------------------------------- motion certificate
@pytest.mark.parametrize(("name", "count"), [("four_cubes", 100), ("tabletop", 30)])
def test_certify_motion_is_sound(name: str, count: int, request: pytest.FixtureRequest) -> None:
    checker = world_checker(request, name)
    rng = np.random.default_rng(15)
    certified = 0
    for a, b in valid_segments(checker, rng, count):
        if checker.certify_motion(a, b):
            certified += 1
            ok, bad = fine_check_path(checker, np.array([a, b]), resolution=0.002)
            assert ok and bad == -1
    assert certified > 0.2 * count


def through_thin_obstacles(
    checker: CollisionChecker, rng: np.random.Generator, count: int
) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[tuple[np.ndarray, np.ndarray]]]:
    """Segments with valid endpoints that cross (first list) or miss (second) an obstacle."""
    through: list[tuple[np.ndarray, np.ndarray]] = []
    free: list[tuple[np.ndarray, np.ndarray]] = []
    lo, hi = sampling_box(checker)
    while len(through) < count:
        a = sample(checker, rng, 64)
        d = rng.normal(size=a.shape)
        d *= (rng.uniform(0.1, 0.5, len(a)) / np.linalg.norm(d, axis=1))[:, None]
        b = a + d
        ok = checker.check_batch(a) & checker.check_batch(b)
        ok &= np.all((b >= lo) & (b <= hi), axis=1)
        for i in np.flatnonzero(ok):
            steps = int(np.ceil(np.abs(d[i]).max() / 0.002))
            path = a[i] + np.linspace(0.0, 1.0, steps + 1)[:, None] * d[i]
            (free if checker.check_batch(path).all() else through).append((a[i], b[i]))
    return through[:count], free


def test_certify_motion_never_crosses_thin_obstacles(thin_poles: CollisionChecker) -> None:
    checker = thin_poles
    rng = np.random.default_rng(16)
    through, free = through_thin_obstacles(checker, rng, 30)
    for a, b in through:
        assert checker.is_valid(a) and checker.is_valid(b)
        assert not checker.certify_motion(a, b)
        assert not checker.certify_path(np.array([b, a, b]))[0]
    certified = sum(checker.certify_motion(a, b) for a, b in free[:40])
    assert certified > 0.2 * 40


def test_certify_motion_endpoints(four_cubes: tuple[World, CollisionChecker]) -> None:
    _, checker = four_cubes
    rng = np.random.default_rng(17)
    qs = sample(checker, rng, 400)
    valid = checker.check_batch(qs)
    good, bad = qs[valid][0], qs[~valid][0]
    assert checker.certify_motion(good, good)
    assert not checker.certify_motion(good, bad)
    assert not checker.certify_motion(bad, good)
    # A path is certified segment by segment, and the first bad segment is reported.
    a, b = valid_segments(checker, rng, 1, max_length=0.01)[0]
    assert checker.certify_path(np.array([a, b, a])) == (True, -1)
    assert checker.certify_path(np.array([a, b, bad])) == (False, 1)
    # A required clearance larger than the actual one cannot be certified.
    clearance = checker.min_clearance(a).distance
    assert not checker.certify_motion(a, a, tolerance=clearance + 1e-3)


@pytest.mark.parametrize("name", ["four_cubes", "tabletop"])
def test_displacement_bounds(name: str, request: pytest.FixtureRequest) -> None:
    checker = world_checker(request, name)
    rng = np.random.default_rng(18)
    objs = checker.geom_model.geometryObjects
    n_g = checker.n_robot_geoms
    A = checker.displacement_bounds
    assert A.shape == (n_g, checker.model.nq)
    assert np.all(A >= 0) and np.all(np.isfinite(A))
    # Local points of each geometry: its origin and its local AABB's corners.
    local_points = []
    for g in range(n_g):
        box = objs[g].geometry.aabb_local
        lo, hi = np.asarray(box.min_), np.asarray(box.max_)
        corners = np.array([[(lo, hi)[(k >> i) & 1][i] for i in range(3)] for k in range(8)])
        local_points.append(np.vstack([np.zeros(3), corners]))

    def world_points(q: np.ndarray) -> list[np.ndarray]:
        pin.updateGeometryPlacements(
            checker.model, checker.data, checker.geom_model, checker.geom_data, q
        )
        out = []
        for g in range(n_g):
            m = checker.geom_data.oMg[g]
            out.append(local_points[g] @ np.asarray(m.rotation).T + np.asarray(m.translation))
        return out

    lo, hi = sampling_box(checker)
    for k in range(300):
        q = rng.uniform(lo, hi)
        scale = (1e-4, 1e-2, 0.3)[k % 3]
        dq = rng.normal(size=q.shape) * scale
        bound = A @ np.abs(dq)
        for g, (p0, p1) in enumerate(zip(world_points(q), world_points(q + dq), strict=True)):
            moved = np.linalg.norm(p1 - p0, axis=1)
            assert moved[0] <= bound[g] + 1e-9, (g, moved[0], bound[g])
            assert np.all(moved <= bound[g] + 1e-9), (g, moved.max(), bound[g])


# ------------------------------------------------------------ start in cube
def test_configuration_inside_a_cube(four_cubes: tuple[World, CollisionChecker]) -> None:
    world, checker = four_cubes
    q = world.robot.named_configurations["nominal"].copy()
    q[:2] = [1.1, 1.1]  # the centre of cube_ne
    assert not checker.is_valid(q)
    assert not pairwise_is_valid(checker, q)
    assert not checker.check_batch(q[None])[0]
    pairs = checker.colliding_pairs(q)
    assert ("base_link_0", "obstacle:cube_ne") in pairs  # the chassis box
    hit = {b for _, b in pairs if b.startswith("obstacle:")}
    assert hit == {"obstacle:cube_ne"}
    clearance = checker.min_clearance(q)
    assert clearance.distance < 0
    assert clearance.pair[1] == "obstacle:cube_ne"

    # In the 0.2 m gap between the cubes, the 1.0 x 0.7 m chassis overlaps all four.
    q[:2] = [0.0, 0.0]
    hit = {b for _, b in checker.colliding_pairs(q) if b.startswith("obstacle:")}
    assert hit == {f"obstacle:cube_{c}" for c in ("nw", "ne", "sw", "se")}

    # Far from the cubes the same arm pose is free.
    q[:2] = [-6.0, 4.0]
    assert checker.is_valid(q)
    assert checker.colliding_pairs(q) == []


# ------------------------------------------- pair bounds and carried clearance
def test_pair_bounds_bound_every_pair_distance_change(
    four_cubes: tuple[World, CollisionChecker],
) -> None:
    _, checker = four_cubes
    rng = np.random.default_rng(19)
    P = checker._pair_bounds
    n_self = checker.n_self_pairs
    assert P.shape == (len(checker.pairs), checker.model.nq)
    # A common ancestor (the planar base) does not move a self pair's bodies apart.
    assert np.all(P[:n_self, :3] == 0.0) and np.all(P[n_self:, :3] > 0.0)
    lo, hi = sampling_box(checker)
    for k in range(60):
        q = rng.uniform(lo, hi)
        dq = rng.normal(size=q.shape) * (1e-3, 0.05, 0.3)[k % 3]
        change = np.abs(checker.pair_distances(q + dq) - checker.pair_distances(q))
        assert np.all(change <= P @ np.abs(dq) + 1e-6)  # GJK's tolerance
        base = np.zeros_like(dq)
        base[:3] = dq[:3]
        moved = checker.pair_distances(q + base) - checker.pair_distances(q)
        np.testing.assert_allclose(moved[:n_self], 0.0, atol=1e-5)


def random_dense_paths(
    checker: CollisionChecker, rng: np.random.Generator, count: int, chords: int = 40
) -> list[np.ndarray]:
    """Valid-ended segments of up to 1.5 (configuration units), cut into ``chords`` chords."""
    out = []
    for a, b in valid_segments(checker, rng, count, max_length=1.5):
        out.append(a + np.linspace(0.0, 1.0, chords + 1)[:, None] * (b - a))
    return out


def test_certify_path_carries_clearance_and_agrees_chord_by_chord(
    four_cubes: tuple[World, CollisionChecker], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, checker = four_cubes
    rng = np.random.default_rng(20)
    queried = [0]
    distances = checker._distances

    def counted(q: np.ndarray, active: np.ndarray) -> np.ndarray:
        queried[0] += len(active)
        return distances(q, active)

    monkeypatch.setattr(checker, "_distances", counted)
    verdicts = []
    carried_pairs = chord_pairs = 0
    for path in random_dense_paths(checker, rng, 30):
        queried[0] = 0
        carried = checker.certify_path(path)
        carried_pairs += queried[0]
        queried[0] = 0
        by_chord = next(
            (
                (False, k)
                for k in range(len(path) - 1)
                if not checker.certify_motion(*path[k : k + 2])
            ),
            (True, -1),
        )
        chord_pairs += queried[0]
        assert carried == by_chord
        if carried[0]:
            assert fine_check_path(checker, path, resolution=0.005)[0]
        verdicts.append(carried[0])
    assert 0 < sum(verdicts) < len(verdicts)  # some paths collide, some do not
    # Pair distance queries: the carried bounds save most of them.
    assert carried_pairs < 0.5 * chord_pairs


def test_min_clearance_along_is_the_smallest_clearance(
    four_cubes: tuple[World, CollisionChecker],
) -> None:
    _, checker = four_cubes
    rng = np.random.default_rng(21)
    for path in random_dense_paths(checker, rng, 8, chords=60):
        found, k = checker.min_clearance_along(path)
        each = [checker.min_clearance(q) for q in path]
        best = min(range(len(each)), key=lambda i: each[i].distance)
        assert found.distance == pytest.approx(each[best].distance, abs=1e-9)
        assert each[k].distance == pytest.approx(found.distance, abs=1e-9)
    with pytest.raises(ValueError):
        checker.min_clearance_along(np.zeros((0, checker.model.nq)))


# ------------------------------------------------------------ proximity
@pytest.mark.parametrize(("name", "count"), [("four_cubes", 60), ("tabletop", 30)])
def test_near_finds_exactly_the_pairs_within_the_influence_distance(
    name: str, count: int, request: pytest.FixtureRequest
) -> None:
    """The AABB culling of ``near`` leaves out no pair that every pair's exact distance keeps."""
    checker = world_checker(request, name)
    rng = np.random.default_rng(7)
    influence = 0.05
    found_any = 0
    for q in sample(checker, rng, count):
        pin.computeDistances(checker.model, checker.data, checker.geom_model, checker.geom_data, q)
        exact = {
            k: r.min_distance
            for k, r in enumerate(checker.geom_data.distanceResults)
            if r.min_distance < influence
        }
        objects = checker.geom_model.geometryObjects
        results = checker.geom_data.distanceResults
        expected = {}
        for k in exact:
            i, j = checker._gm_pairs[k]
            pair = checker._pair(results[k], i, j, objects)
            expected[pair.names] = pair.distance
        near = checker.near(q, influence)
        got = {p.names: p.distance for p in near}
        assert got.keys() == expected.keys()
        for names, d in expected.items():
            # EPA's penetration depths agree to its tolerance only.
            assert got[names] == pytest.approx(d, abs=1e-5)
        assert [p.distance for p in near] == sorted(p.distance for p in near)
        found_any += len(near)
    assert found_any > 0  # the samples do come close to something
