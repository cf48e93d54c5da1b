"""Closest points of a world's obstacles to a point, and the clearance of a path (coal).

The one coal geometry of each obstacle type (:func:`obstacle_geometry`, which
the planner's collision checker uses too) and a small query object,
:class:`ObstacleDistances`, that any package can use: the obstacle coupling
of a learned DMP (:mod:`hocil_learn.dmp`, wired by :mod:`hocil.pipeline`)
and the clearance of a task-space reference.

Distances and nearest points:

* boxes, cylinders, spheres and capsules: exact closed forms in the shape's
  frame, **signed**: a point inside gets the negative depth and the nearest
  point on the surface. (coal's signed distance inside a cylinder, by EPA, is
  wrong: for a point on the axis near a cap it reports the radius as the
  depth and the query point itself as the nearest point; outside, the closed
  forms agree with ``coal.distance``, which the tests check, and are several
  times faster from Python);
* meshes: ``coal.distance`` between a point (a sphere of radius 0) and the
  BVH of the triangle soup of :meth:`hocil.world.Obstacle.mesh`, the
  **unsigned** distance to the nearest triangle. A point inside a closed
  mesh reports its (positive) distance to the surface; a soup has no inside.

A coarse phase keeps queries cheap in large scenes: the world axis-aligned
bounding box of each obstacle (coal's local AABB, rotated) bounds its
distance from below, so obstacles whose box is farther than the query's
``within`` are not asked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import coal
import numpy as np

from hocil.world import Obstacle

__all__ = ["SMALL_SCENE", "ObstacleDistances", "obstacle_geometry"]

#: Up to this many obstacles the coarse phase of a point query runs on plain
#: floats; above it, on numpy arrays (per-call overhead against per-obstacle cost).
SMALL_SCENE = 32


def obstacle_geometry(obstacle: Obstacle) -> coal.CollisionGeometry:
    """Coal geometry of an obstacle in its own frame (meshes: checked by :meth:`Obstacle.mesh`).

    Raises
    ------
    ValueError
        For an unknown obstacle kind.
    """
    if obstacle.kind == "box":
        assert obstacle.size is not None  # the world parser requires it
        return coal.Box(*map(float, obstacle.size))
    if obstacle.kind == "sphere":
        return coal.Sphere(float(obstacle.radius))  # type: ignore[arg-type]
    if obstacle.kind == "cylinder":
        return coal.Cylinder(float(obstacle.radius), float(obstacle.length))  # type: ignore[arg-type]
    if obstacle.kind == "capsule":
        return coal.Capsule(float(obstacle.radius), float(obstacle.length))  # type: ignore[arg-type]
    if obstacle.kind == "mesh":
        mesh = obstacle.mesh()
        vertices, faces = mesh.scaled(obstacle.scale), mesh.faces
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(faces), len(vertices))
        bvh.addVertices(vertices)
        bvh.addTriangles(faces)
        bvh.endModel()
        return bvh
    raise ValueError(f"unknown obstacle kind {obstacle.kind!r}")


def _box_point(p: list[float], half: list[float]) -> tuple[list[float], float]:
    """Nearest surface point of a centred box (half extents ``half``) to ``p``, signed distance."""
    q = [min(max(p[k], -half[k]), half[k]) for k in range(3)]
    gap = [p[k] - q[k] for k in range(3)]
    outside = gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]
    if outside > 0.0:
        return q, math.sqrt(outside)
    # Inside: the nearest face is the one of least depth.
    depth = [half[k] - abs(p[k]) for k in range(3)]
    a = min(range(3), key=depth.__getitem__)
    q = list(p)
    q[a] = half[a] if p[a] >= 0.0 else -half[a]
    return q, -depth[a]


def _sphere_point(p: list[float], radius: float) -> tuple[list[float], float]:
    """Nearest surface point of a centred sphere to ``p``, signed distance."""
    r = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    if r == 0.0:
        return [radius, 0.0, 0.0], -radius  # the centre: every surface point is nearest
    return [v * radius / r for v in p], r - radius


def _cylinder_point(p: list[float], radius: float, half: float) -> tuple[list[float], float]:
    """Nearest surface point of a centred cylinder (axis z, half-length ``half``), signed."""
    rho = math.hypot(p[0], p[1])
    ux, uy = (p[0] / rho, p[1] / rho) if rho > 0.0 else (1.0, 0.0)
    if rho <= radius and abs(p[2]) <= half:
        side, cap = radius - rho, half - abs(p[2])
        if side < cap:
            return [ux * radius, uy * radius, p[2]], -side
        return [p[0], p[1], half if p[2] >= 0.0 else -half], -cap
    ring = min(rho, radius)
    q = [ux * ring, uy * ring, min(max(p[2], -half), half)]
    return q, math.sqrt(sum((p[k] - q[k]) ** 2 for k in range(3)))


def _capsule_point(p: list[float], radius: float, half: float) -> tuple[list[float], float]:
    """Nearest surface point of a centred capsule (segment on z of half-length ``half``), signed."""
    z = min(max(p[2], -half), half)
    v = [p[0], p[1], p[2] - z]
    r = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if r == 0.0:
        return [radius, 0.0, z], -radius
    return [v[0] * radius / r, v[1] * radius / r, z + v[2] * radius / r], r - radius


class ObstacleDistances:
    """Closest points of a set of obstacles to query points (world frame, m).

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The obstacles (a world's ``obstacles``); may be empty.

    Attributes
    ----------
    names : tuple of str
        Obstacle names, in order.
    lower, upper : ndarray, shape (O, 3)
        World axis-aligned bounding boxes, m.

    Examples
    --------
    >>> from hocil.world import Obstacle
    >>> field = ObstacleDistances([Obstacle.sphere("ball", [1.0, 0.0, 0.0], 0.5)])
    >>> points, distances, index = field.closest(np.zeros(3))
    >>> points.round(6).tolist(), distances.round(6).tolist()
    ([[0.5, 0.0, 0.0]], [0.5])
    """

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = tuple(obstacles)
        self.names = tuple(o.name for o in self.obstacles)
        self._geometries = [obstacle_geometry(o) for o in self.obstacles]
        self._placements = []
        lower, upper = [], []
        for obstacle, geometry in zip(self.obstacles, self._geometries, strict=True):
            rotation = obstacle.rotation()
            position = np.asarray(obstacle.position, dtype=float)
            self._placements.append(coal.Transform3s(rotation, position))
            geometry.computeLocalAABB()
            lo = np.asarray(geometry.aabb_local.min_, dtype=float)
            hi = np.asarray(geometry.aabb_local.max_, dtype=float)
            centre = rotation @ (0.5 * (lo + hi)) + position
            half = np.abs(rotation) @ (0.5 * (hi - lo))
            lower.append(centre - half)
            upper.append(centre + half)
        self.lower = np.array(lower, dtype=float).reshape(-1, 3)
        self.upper = np.array(upper, dtype=float).reshape(-1, 3)
        self._boxes = list(zip(self.lower.tolist(), self.upper.tolist(), strict=True))
        # Plain-float frames and closed-form shape parameters (meshes: None, coal).
        self._frames = [(o.rotation().tolist(), [float(v) for v in o.position]) for o in obstacles]
        self._shapes: list[tuple[str, Any] | None] = []
        for o in self.obstacles:
            if o.kind == "box":
                assert o.size is not None
                self._shapes.append(("box", [0.5 * float(v) for v in o.size]))
            elif o.kind == "sphere":
                self._shapes.append(("sphere", float(o.radius)))  # type: ignore[arg-type]
            elif o.kind in ("cylinder", "capsule"):
                radius, half = float(o.radius), 0.5 * float(o.length)  # type: ignore[arg-type]
                self._shapes.append((o.kind, (radius, half)))
            else:
                self._shapes.append(None)
        # One reusable point, transform, request and result (queries allocate nothing).
        self._point = coal.Sphere(0.0)
        self._at = coal.Transform3s()
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()

    def __len__(self) -> int:
        return len(self.obstacles)

    def _query(self, i: int, x: list[float]) -> tuple[list[float], float]:
        """Nearest point of obstacle ``i`` to ``x`` (world, m) and the signed distance.

        A mesh is asked through coal at the point placed in ``self._at``
        (the caller places ``x`` there).
        """
        shape = self._shapes[i]
        if shape is None:
            self._result.clear()
            distance = coal.distance(
                self._point, self._at, self._geometries[i], self._placements[i], self._request,
                self._result,
            )  # fmt: skip
            return self._result.getNearestPoint2().tolist(), float(distance)
        (r0, r1, r2), t = self._frames[i]
        d0, d1, d2 = x[0] - t[0], x[1] - t[1], x[2] - t[2]
        local = [  # R^T (x - t)
            r0[0] * d0 + r1[0] * d1 + r2[0] * d2,
            r0[1] * d0 + r1[1] * d1 + r2[1] * d2,
            r0[2] * d0 + r1[2] * d1 + r2[2] * d2,
        ]
        kind, size = shape
        if kind == "box":
            q, distance = _box_point(local, size)
        elif kind == "sphere":
            q, distance = _sphere_point(local, size)
        elif kind == "cylinder":
            q, distance = _cylinder_point(local, *size)
        else:
            q, distance = _capsule_point(local, *size)
        point = [  # R q + t
            r0[0] * q[0] + r0[1] * q[1] + r0[2] * q[2] + t[0],
            r1[0] * q[0] + r1[1] * q[1] + r1[2] * q[2] + t[1],
            r2[0] * q[0] + r2[1] * q[1] + r2[2] * q[2] + t[2],
        ]
        return point, distance

    def coal_distance(self, i: int, x: np.ndarray) -> tuple[np.ndarray, float]:
        """``coal.distance`` from the point ``x`` (3,) to obstacle ``i``: nearest point, distance.

        The reference the closed forms are checked against (outside the shapes).
        """
        at = coal.Transform3s()
        at.setTranslation(np.asarray(x, dtype=float))
        result = coal.DistanceResult()
        distance = coal.distance(
            self._point, at, self._geometries[i], self._placements[i], self._request, result
        )
        return np.array(result.getNearestPoint2(), dtype=float), float(distance)

    def box_distances(self, x: np.ndarray) -> np.ndarray:
        """Distances of ``x`` (3,) to each obstacle's bounding box (0 inside), shape (O,), m.

        A lower bound of each obstacle's distance.
        """
        gap = np.maximum(self.lower - x, 0.0) + np.maximum(x - self.upper, 0.0)
        return np.sqrt(np.einsum("oi,oi->o", gap, gap))

    def _candidates(self, x: list[float], within: float) -> list[int]:
        """Obstacles whose bounding box is closer than ``within`` to ``x``."""
        if not math.isfinite(within):
            return list(range(len(self)))
        if len(self) > SMALL_SCENE:
            return np.flatnonzero(self.box_distances(np.array(x)) < within).tolist()
        # A few obstacles: plain floats beat numpy's per-call overhead on (O, 3) arrays.
        limit = within * within
        x0, x1, x2 = x
        out = []
        for i, (lo, hi) in enumerate(self._boxes):
            g0 = lo[0] - x0 if x0 < lo[0] else (x0 - hi[0] if x0 > hi[0] else 0.0)
            g1 = lo[1] - x1 if x1 < lo[1] else (x1 - hi[1] if x1 > hi[1] else 0.0)
            g2 = lo[2] - x2 if x2 < lo[2] else (x2 - hi[2] if x2 > hi[2] else 0.0)
            if g0 * g0 + g1 * g1 + g2 * g2 < limit:
                out.append(i)
        return out

    def nearest(
        self, x: Sequence[float], within: float = math.inf
    ) -> list[tuple[list[float], float, int]]:
        """``(point, distance, index)`` of every obstacle closer than ``within`` to ``x``.

        The plain-float form of :meth:`closest` (the obstacle coupling of a
        DMP calls it at every integration step): ``point`` is a list of 3
        floats (m), ``distance`` as in :meth:`closest`.
        """
        xs = [float(v) for v in x]
        if len(xs) != 3 or not all(math.isfinite(v) for v in xs):
            raise ValueError(f"query point must be 3 finite numbers, got {xs}")
        candidates = self._candidates(xs, within)
        if not candidates:
            return []
        placed = False
        out = []
        for i in candidates:
            if not placed and self._shapes[i] is None:
                self._at.setTranslation(np.array(xs))
                placed = True
            point, distance = self._query(i, xs)
            if distance < within:
                out.append((point, distance, i))
        return out

    def closest(
        self, x: np.ndarray, within: float = math.inf
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest obstacle points to ``x``, for every obstacle closer than ``within``.

        Parameters
        ----------
        x : ndarray, shape (3,)
            Query point, m (world frame).
        within : float
            Only obstacles at a distance below this are returned, m
            (default: all).

        Returns
        -------
        points : ndarray, shape (m, 3)
            The nearest point of each returned obstacle, m (on its surface).
        distances : ndarray, shape (m,)
            Distances from ``x``, m: signed for primitives (negative inside),
            unsigned for meshes (module docstring).
        index : ndarray of int, shape (m,)
            Which obstacles (positions in :attr:`obstacles`).
        """
        found = self.nearest(np.asarray(x, dtype=float).reshape(-1).tolist(), within)
        return (
            np.array([p for p, _, _ in found], dtype=float).reshape(-1, 3),
            np.array([d for _, d, _ in found], dtype=float),
            np.array([i for _, _, i in found], dtype=int),
        )

    def clearance(self, path: np.ndarray) -> tuple[float, int, int]:
        """Smallest distance from the points of ``path`` to any obstacle.

        Exact (coal) at every point of the path; the bounding boxes only
        skip points that cannot beat the best distance found so far.

        Parameters
        ----------
        path : ndarray, shape (K, 3)
            Points, m.

        Returns
        -------
        distance : float
            The smallest distance, m (``inf`` without obstacles; signed as in
            :meth:`closest`).
        k : int
            The path index where it occurs (-1 without obstacles).
        obstacle : int
            Which obstacle (-1 without obstacles).
        """
        pts = np.asarray(path, dtype=float).reshape(-1, 3)
        if not np.isfinite(pts).all():
            raise ValueError("path points must be finite")
        best, best_k, best_i = math.inf, -1, -1
        for i in range(len(self)):
            gap = np.maximum(self.lower[i] - pts, 0.0) + np.maximum(pts - self.upper[i], 0.0)
            bound = np.sqrt(np.einsum("ki,ki->k", gap, gap))
            for k in np.argsort(bound, kind="stable").tolist():
                if bound[k] > 0.0 and bound[k] >= best:
                    # Sorted: no later point of this obstacle can be closer. (A point
                    # in the box, bound 0, can be inside the shape: always asked.)
                    break
                if self._shapes[i] is None:
                    self._at.setTranslation(pts[k])
                _, distance = self._query(i, pts[k].tolist())
                if distance < best:
                    best, best_k, best_i = distance, k, i
        return best, best_k, best_i
