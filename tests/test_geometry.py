"""Closest points of obstacles to a point (hocil.geometry), checked against dense surface sampling.

Every obstacle type is sampled densely on its surface (independently of coal)
and the nearest sample to each seeded random query point is compared with
:class:`hocil.geometry.ObstacleDistances`: the exact distance can only be
smaller than the nearest sample's, by at most the sampling's covering radius,
and the returned point must lie on the surface at the returned distance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from hocil.geometry import SMALL_SCENE, ObstacleDistances, obstacle_geometry
from hocil.world import Obstacle, quaternion_from_rpy

MESHES = Path(__file__).resolve().parents[1] / "worlds" / "meshes"


def _grid(n: int) -> np.ndarray:
    """(n*n, 2) points of the unit square, corners included."""
    u = np.linspace(0.0, 1.0, n)
    return np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)


def _box_surface(size: np.ndarray, n: int) -> np.ndarray:
    h = 0.5 * size
    out = []
    uv = _grid(n)
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        for sign in (-1.0, 1.0):
            p = np.empty((uv.shape[0], 3))
            p[:, axis] = sign * h[axis]
            p[:, a] = (2 * uv[:, 0] - 1) * h[a]
            p[:, b] = (2 * uv[:, 1] - 1) * h[b]
            out.append(p)
    return np.vstack(out)


def _cylinder_surface(radius: float, length: float, n: int, capsule: bool = False) -> np.ndarray:
    phi = np.linspace(0.0, 2 * np.pi, 4 * n, endpoint=False)
    z = np.linspace(-0.5 * length, 0.5 * length, n)
    side = np.column_stack(
        [
            np.repeat(radius * np.cos(phi)[None], n, 0).ravel(),
            np.repeat(radius * np.sin(phi)[None], n, 0).ravel(),
            np.repeat(z[:, None], 4 * n, 1).ravel(),
        ]
    )
    if capsule:
        cap = _sphere_surface(radius, 8 * n * n)
        lid = np.array([0.0, 0.0, 0.5 * length])
        top = cap[cap[:, 2] >= 0] + lid
        bottom = cap[cap[:, 2] <= 0] - lid
        return np.vstack([side, top, bottom])
    r = np.linspace(0.0, radius, n)
    disc = np.column_stack(
        [
            np.outer(r, np.cos(phi)).ravel(),
            np.outer(r, np.sin(phi)).ravel(),
            np.zeros(r.size * phi.size),
        ]
    )
    lid = np.array([0.0, 0.0, 0.5 * length])
    return np.vstack([side, disc + lid, disc - lid])


def _sphere_surface(radius: float, m: int) -> np.ndarray:
    """Fibonacci sphere, m points."""
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    phi = np.pi * (1 + 5**0.5) * k
    rho = np.sqrt(1 - z**2)
    return radius * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def _mesh_surface(vertices: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    uv = _grid(n)
    uv = uv[uv.sum(axis=1) <= 1.0]
    tri = vertices[faces]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    pts = a[:, None] + uv[None, :, :1] * (b - a)[:, None] + uv[None, :, 1:] * (c - a)[:, None]
    return pts.reshape(-1, 3)


def _surface(obstacle: Obstacle) -> tuple[np.ndarray, float]:
    """World surface samples of an obstacle and their covering radius bound, m."""
    if obstacle.kind == "box":
        assert obstacle.size is not None
        n = 121
        local = _box_surface(obstacle.size, n)
        cover = float(np.linalg.norm(np.sort(obstacle.size)[1:])) / (n - 1)
    elif obstacle.kind in ("cylinder", "capsule"):
        assert obstacle.radius is not None and obstacle.length is not None
        n = 80
        local = _cylinder_surface(obstacle.radius, obstacle.length, n, obstacle.kind == "capsule")
        cover = 2 * max(2 * np.pi * obstacle.radius / (4 * n), obstacle.length / (n - 1))
    elif obstacle.kind == "sphere":
        assert obstacle.radius is not None
        m = 40_000
        local = _sphere_surface(obstacle.radius, m)
        cover = 4 * obstacle.radius / math.sqrt(m)
    else:
        mesh = obstacle.mesh()
        vertices = mesh.scaled(obstacle.scale)
        n = 25
        local = _mesh_surface(vertices, mesh.faces, n)
        edges = vertices[mesh.faces[:, [1, 2, 0]]] - vertices[mesh.faces]
        cover = float(np.linalg.norm(edges, axis=2).max()) / (n - 1)
    return local @ obstacle.rotation().T + obstacle.position, cover


def _obstacles(rng: np.random.Generator) -> list[Obstacle]:
    def pose() -> tuple[np.ndarray, np.ndarray]:
        return rng.uniform(-0.3, 0.3, 3), quaternion_from_rpy(rng.uniform(-np.pi, np.pi, 3))

    p, q = pose()
    box = Obstacle("box", "box", p, q, size=rng.uniform(0.1, 0.6, 3))
    p, q = pose()
    cylinder = Obstacle("cylinder", "cylinder", p, q, radius=0.15, length=0.5)
    p, q = pose()
    capsule = Obstacle("capsule", "capsule", p, q, radius=0.1, length=0.3)
    sphere = Obstacle.sphere("sphere", rng.uniform(-0.3, 0.3, 3), 0.2)
    p, q = pose()
    mug = Obstacle("mug", "mesh", p, q, mesh_file=MESHES / "mug.stl", scale=np.full(3, 3.0))
    p, q = pose()
    ball = Obstacle(
        "ball", "mesh", p, q, mesh_file=MESHES / "ball.obj", scale=np.array([2, 3, 1.0])
    )
    return [box, cylinder, capsule, sphere, mug, ball]


@pytest.mark.parametrize("seed", [0, 1])
def test_closest_points_match_dense_surface_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for obstacle in _obstacles(rng):
        field = ObstacleDistances([obstacle])
        samples, cover = _surface(obstacle)
        tree = cKDTree(samples)
        # Query points all around, some inside (near the centre) and some far.
        queries = obstacle.position + rng.normal(0.0, 0.4, (60, 3))
        queries[:5] = obstacle.position + rng.normal(0.0, 0.01, (5, 3))
        for x in queries:
            points, distances, index = field.closest(x)
            assert index.tolist() == [0]
            point, distance = points[0], float(distances[0])
            brute, _ = tree.query(x)
            # The samples lie on the surface: the exact distance is at most the
            # nearest sample's and at least that minus the covering radius.
            assert abs(distance) <= brute + 1e-6, (obstacle.kind, x, distance, brute)
            assert abs(distance) >= brute - cover, (obstacle.kind, x, distance, brute, cover)
            # The point is on the surface, at that distance from x.
            assert tree.query(point)[0] <= cover
            assert np.linalg.norm(point - x) == pytest.approx(abs(distance), abs=1e-6)
            if obstacle.kind != "mesh" and distance < 0:
                # Inside a primitive: the distance is signed; the surface is outside x.
                assert brute > 0


def test_primitive_closed_forms_agree_with_coal_outside() -> None:
    """Outside a box, cylinder, sphere or capsule the closed forms are coal's distance and point."""
    rng = np.random.default_rng(2)
    for _ in range(3):
        primitives = [o for o in _obstacles(rng) if o.kind != "mesh"]
        field = ObstacleDistances(primitives)
        for i, obstacle in enumerate(primitives):
            for x in obstacle.position + rng.normal(0.0, 0.5, (100, 3)):
                ((point, distance, _),) = field.nearest(x.tolist(), math.inf)[i : i + 1]
                if distance <= 1e-3:
                    continue  # inside: coal's EPA is not the reference (module docstring)
                coal_point, coal_distance = field.coal_distance(i, x)
                assert distance == pytest.approx(coal_distance, abs=1e-6), obstacle.kind
                np.testing.assert_allclose(point, coal_point, atol=1e-5)


def test_within_returns_exactly_the_obstacles_closer_than_it() -> None:
    rng = np.random.default_rng(3)
    obstacles = []
    for k in range(12):
        o = _obstacles(rng)[k % 6]
        obstacles.append(
            Obstacle(
                f"{o.name}{k}",
                o.kind,
                o.position + rng.uniform(-2, 2, 3),
                o.quaternion,
                o.size,
                o.radius,
                o.length,
                o.mesh_file,
                o.scale,
            )
        )
    field = ObstacleDistances(obstacles)
    for _ in range(40):
        x = rng.uniform(-2.5, 2.5, 3)
        _, all_d, all_i = field.closest(x)
        assert all_i.tolist() == list(range(len(obstacles)))
        within = float(rng.uniform(0.2, 2.0))
        points, d, index = field.closest(x, within)
        np.testing.assert_array_equal(index, np.flatnonzero(all_d < within))
        np.testing.assert_allclose(d, all_d[index], atol=1e-12)
        # The bounding boxes bound the distances from below.
        assert np.all(field.box_distances(x) <= np.maximum(all_d, 0.0) + 1e-9)
        near = field.nearest(x.tolist(), within)
        assert [i for _, _, i in near] == index.tolist()
        np.testing.assert_array_equal(np.reshape([p for p, _, _ in near], (-1, 3)), points)


def test_large_scenes_take_the_array_coarse_phase_and_agree() -> None:
    rng = np.random.default_rng(4)
    n = SMALL_SCENE + 8
    spheres = [Obstacle.sphere(f"s{k}", rng.uniform(-3, 3, 3), 0.1) for k in range(n)]
    big, small = ObstacleDistances(spheres), ObstacleDistances(spheres[:SMALL_SCENE])
    for _ in range(20):
        x = rng.uniform(-3, 3, 3)
        found = {i: d for _, d, i in big.nearest(x.tolist(), 1.0)}
        centres = np.array([s.position for s in spheres])
        expected = np.linalg.norm(centres - x, axis=1) - 0.1
        assert sorted(found) == np.flatnonzero(expected < 1.0).tolist()
        for i, d in found.items():
            assert d == pytest.approx(expected[i], abs=1e-9)
        assert {i for _, _, i in small.nearest(x.tolist(), 1.0)} == {
            i for i in found if i < SMALL_SCENE
        }


def test_clearance_is_the_smallest_pointwise_distance() -> None:
    rng = np.random.default_rng(5)
    obstacles = _obstacles(rng)
    field = ObstacleDistances(obstacles)
    walk = np.cumsum(rng.normal(0, 0.05, (300, 3)), axis=0) + np.array([-1.0, 0.0, 0.0])
    for path in (
        walk,
        np.linspace(-1.0, 1.0, 301)[:, None] * [1.0, 0.2, 0.1] + obstacles[0].position,
    ):
        distance, k, i = field.clearance(path)
        every = np.array([field.closest(x)[1] for x in path])  # (K, O)
        assert distance == pytest.approx(float(every.min()), abs=1e-12)
        assert every[k, i] == pytest.approx(distance, abs=1e-12)
    assert distance < -0.04  # the straight path runs through the box centre, deep inside
    empty = ObstacleDistances([])
    assert empty.clearance(path) == (math.inf, -1, -1)
    assert empty.nearest([0.0, 0.0, 0.0]) == [] and len(empty) == 0
    with pytest.raises(ValueError, match="finite"):
        field.nearest([0.0, math.nan, 0.0])


def test_the_planner_uses_the_same_geometry() -> None:
    from hocil_plan import collision

    assert collision.obstacle_geometry is obstacle_geometry
