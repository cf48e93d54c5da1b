"""Collision checking: Pinocchio geometry with coal, through the broadphase manager.

:class:`CollisionChecker` answers the planner's questions (is this
configuration valid? this batch?), reports the colliding pairs and the minimum
clearance, and certifies whole motions by conservative advancement.

Conservative advancement (:meth:`CollisionChecker.certify_motion`): along a
straight joint-space segment from ``q_a`` to ``q_b``, no point of a body that
hangs below joints ``J`` can move further than
``delta = sum_{j in J} R_j |q_b[j] - q_a[j]|``, where ``R_j`` bounds the
distance from joint j to any point of that body (1 for a prismatic joint).
``R_j`` comes from the kinematic tree alone (sums of link offsets plus the
geometry's bounding radius), so the bound holds for every configuration. For
a self pair the joints above both bodies are left out: they move the two
rigidly together, which leaves the pair's distance unchanged (a mobile base's
drive would otherwise count twice its travel against every self pair). If
the clearance of every pair at ``q_a`` exceeds the pair's ``delta`` the whole
segment is free; otherwise the check advances by the fraction of the segment
that the tightest pair's clearance guarantees, and repeats from there with the
pairs not yet proven safe (conservative advancement, as in Schwarzer, Saha &
Latombe, IEEE T-RO 2005, for joint-space segments). This is a certificate,
not a sampled check: unlike checking at a resolution, it cannot miss a thin
obstacle between samples.

Large scenes (more than :data:`LARGE_SCENE_OBSTACLES` obstacles): Pinocchio's
``GeometryModel`` keeps a geometries x geometries pair-index matrix that every
``addGeometryObject`` copies into a larger one, so building it is cubic in the
obstacles (500, 1000, 2000 spheres: 0.04, 0.42, 4.3 s; 100,000 would need a
10^10-entry matrix), and its broadphase refits every static obstacle, and
walks every pair, on every check. Above the threshold the checker therefore
keeps only the robot (and the few obstacles named in ``allowed_contacts``) in
Pinocchio, for the self-collision pairs, and holds the other obstacles in
:class:`StaticObstacles`: a coal AABB tree that validity checks query with the
robot's own tree (one C++ call, logarithmic in the obstacles), and their
AABBs in numpy arrays sorted along x, from which distance queries take the
obstacles within a given distance of each robot geometry. Both take time and
memory linear in the obstacles to build. Every query keeps its meaning: the
same pairs, in the same order, and a pair left out of a distance query is
provably farther than the distance that matters (its AABBs are).
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from hocil.geometry import obstacle_geometry
from hocil.proximity import ProximityPair
from hocil.robot import RobotModel
from hocil.world import Obstacle


def obstacle_placement(obstacle: Obstacle) -> pin.SE3:
    """World placement of an obstacle."""
    return pin.SE3(obstacle.rotation(), np.asarray(obstacle.position, dtype=float))


#: Above this many obstacles :class:`CollisionChecker` holds them in
#: :class:`StaticObstacles` instead of one Pinocchio geometry object each (see
#: the module docstring). Measured on the mobile iiwa: with 16 obstacles or
#: fewer Pinocchio's pairs answer ``check_batch`` and ``min_clearance`` faster
#: than the tree; from 32 on the tree is as fast or faster on every query, and
#: at 256 it is 3.6x faster on ``is_valid`` and 10x on ``min_clearance``.
LARGE_SCENE_OBSTACLES = 32
#: Padding of every AABB query, m: a pair whose AABBs are farther apart than the
#: query distance plus this is left out (coal's AABBs are exact for primitives).
AABB_PAD = 1e-9
#: An obstacle wider along x than this many times the median width is kept out
#: of the sorted sweep (a wall or a floor would widen every query's x window).
WIDE_FACTOR = 8.0


class StaticObstacles:
    """Static obstacles in a coal AABB tree and in x-sorted AABB arrays.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The obstacles.
    names_index : sequence of int
        Index of each obstacle in :attr:`CollisionChecker.geometry_names`.
    margin : float
        Safety margin, m: the tree's AABBs are inflated by it, so that a tree
        query passes every pair closer than the margin to the narrow phase.

    Attributes
    ----------
    geometries : list of coal.CollisionGeometry
        The obstacles' shapes, in the given order.
    placements : list of pinocchio.SE3
        Their world placements.
    lower, upper : ndarray, shape (N, 3)
        Their exact world AABBs (not inflated), m.
    tree : coal.DynamicAABBTreeCollisionManager
        The obstacles' collision objects with inflated AABBs.
    """

    def __init__(
        self, obstacles: Sequence[Obstacle], names_index: Sequence[int], margin: float
    ) -> None:
        n = len(obstacles)
        self.names_index = np.asarray(names_index, dtype=int)
        self.geometries: list[coal.CollisionGeometry] = []
        self.placements: list[pin.SE3] = []
        self._objects: list[coal.CollisionObject] = []
        self.lower = np.empty((n, 3))
        self.upper = np.empty((n, 3))
        for k, ob in enumerate(obstacles):
            geometry = obstacle_geometry(ob)
            placement = obstacle_placement(ob)
            obj = coal.CollisionObject(geometry, placement.rotation, placement.translation)
            obj.computeAABB()
            box = obj.getAABB()
            self.lower[k] = box.min_
            self.upper[k] = box.max_
            box.expand(margin + AABB_PAD)
            self.geometries.append(geometry)
            self.placements.append(placement)
            self._objects.append(obj)
        self.tree = coal.DynamicAABBTreeCollisionManager()
        self.tree.registerObjects(self._objects)
        self.tree.setup()
        width = self.upper[:, 0] - self.lower[:, 0]
        wide = width > WIDE_FACTOR * max(float(np.median(width)), 1e-6) if n else width > 0
        self._wide = np.flatnonzero(wide)
        order = np.flatnonzero(~wide)
        order = order[np.argsort(self.lower[order, 0], kind="stable")]
        self._order = order
        self._sorted_lower = np.ascontiguousarray(self.lower[order])
        self._sorted_upper = np.ascontiguousarray(self.upper[order])
        self._sorted_x = self._sorted_lower[:, 0].copy()
        self._max_width = float(width[order].max()) if len(order) else 0.0

    def __len__(self) -> int:
        return len(self.geometries)

    def near(
        self, lower: np.ndarray, upper: np.ndarray, pad: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Obstacles whose AABB comes within ``pad`` of each query box.

        Parameters
        ----------
        lower, upper : ndarray, shape (G, 3)
            Query boxes, m.
        pad : float or ndarray, shape (G,)
            Distance per box, m (:data:`AABB_PAD` is added).

        Returns
        -------
        box, obstacle : ndarray of int
            Every pair (query box, obstacle index) whose AABBs, the query box
            grown by ``pad``, overlap; every obstacle closer than ``pad`` to
            the box is among them. Sorted by box, then obstacle.
        """
        grow = (np.broadcast_to(np.asarray(pad, dtype=float), (len(lower),)) + AABB_PAD)[:, None]
        lo, hi = lower - grow, upper + grow
        a = int(np.searchsorted(self._sorted_x, float(lo[:, 0].min()) - self._max_width, "left"))
        b = int(np.searchsorted(self._sorted_x, float(hi[:, 0].max()), "right"))
        boxes, found = [], []
        for index, low, high in (
            (self._order[a:b], self._sorted_lower[a:b], self._sorted_upper[a:b]),
            (self._wide, self.lower[self._wide], self.upper[self._wide]),
        ):
            if len(index) == 0:
                continue
            hit = np.all((low[None] <= hi[:, None]) & (high[None] >= lo[:, None]), axis=2)
            g, s = np.nonzero(hit)
            boxes.append(g)
            found.append(index[s])
        if not boxes:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        g, k = np.concatenate(boxes), np.concatenate(found)
        order = np.lexsort((k, g))
        return g[order], k[order]


@dataclass(frozen=True)
class Clearance:
    """Minimum distance between any checked pair, m, and the pair that attains it."""

    distance: float
    pair: tuple[str, str]


class CollisionChecker:
    """Self- and environment-collision checker of one robot in one world.

    Parameters
    ----------
    robot : RobotModel
        The robot; its allowed-collision set is respected.
    obstacles : sequence of Obstacle
        Static obstacles, attached to the world.
    num_threads : int
        Threads for :meth:`check_batch` (a large scene checks on one thread).
    margin : float
        Safety margin, m: :meth:`is_valid` and :meth:`check_batch` report a
        collision when two bodies come closer than this (coal's
        ``security_margin``, honoured by the broadphase and the batch pool).
        A margin keeps checked states away from grazing contact, so the
        conservative-advancement certificate of the motion between them
        succeeds. :meth:`colliding_pairs`, :meth:`pair_distances` and the
        certificates use true distances.
    allowed_contacts : collection of (str, str)
        ``(robot link, obstacle)`` pairs that are never checked, e.g. the
        hand and the object it holds (a MoveIt allowed-collision matrix).
        An obstacle matches by its name or, for the parts of a
        multi-primitive object named ``"<object>#<k>"``, by ``<object>``.
    large_scene : bool or None
        Hold the obstacles in :class:`StaticObstacles` (True) or as one
        Pinocchio geometry object each (False); None (the default) chooses
        the first above :data:`LARGE_SCENE_OBSTACLES` obstacles. Both answer
        every query alike (see the module docstring).

    Attributes
    ----------
    calls : int
        Number of configurations checked (single and batch), reset with
        :meth:`reset_counter`.
    geometry_names : list of str
        The robot's geometries, then ``obstacle:NAME`` for every obstacle in
        order; :attr:`pairs` index into it.
    geom_model, geom_data : pinocchio.GeometryModel, pinocchio.GeometryData
        The Pinocchio geometry: the robot's geometries first, then every
        obstacle, or in a large scene only the obstacles named in
        ``allowed_contacts``.
    scene : StaticObstacles or None
        The other obstacles of a large scene.
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle],
        num_threads: int = 1,
        margin: float = 0.0,
        allowed_contacts: Collection[tuple[str, str]] = (),
        large_scene: bool | None = None,
    ) -> None:
        if not margin >= 0.0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.margin = float(margin)
        self.robot = robot
        self.obstacles = list(obstacles)
        self.model = robot.model
        self.data = self.model.createData()
        if large_scene is None:
            large_scene = len(self.obstacles) > LARGE_SCENE_OBSTACLES
        self.large_scene = bool(large_scene)
        robot_geoms = robot.collision_model.geometryObjects
        n_robot = self.n_robot_geoms = len(robot_geoms)
        names = [str(g.name) for g in robot_geoms] + [
            f"obstacle:{ob.name}" for ob in self.obstacles
        ]
        self.geometry_names = names
        pairs: list[tuple[int, int]] = []
        for i in range(n_robot):
            for j in range(i + 1, n_robot):
                if (min(names[i], names[j]), max(names[i], names[j])) not in robot.allowed_pairs:
                    pairs.append((i, j))
        self.n_self_pairs = len(pairs)
        allowed = {(str(link), str(obj)) for link, obj in allowed_contacts}
        links = [str(self.model.frames[g.parentFrame].name) for g in robot_geoms]
        self.allowed_contacts = sorted(allowed)
        allowed_objects = {obj for _, obj in allowed}
        # Obstacles that some link may touch; a multi-primitive object's parts are "<object>#<k>".
        touchable = [
            k
            for k, ob in enumerate(self.obstacles)
            if ob.name in allowed_objects or ob.name.split("#")[0] in allowed_objects
        ]
        #: (robot geometry, geometry_names index) pairs that are never checked.
        self._skipped = {
            (i, n_robot + k)
            for k in touchable
            for i in range(n_robot)
            if (links[i], self.obstacles[k].name) in allowed
            or (links[i], self.obstacles[k].name.split("#")[0]) in allowed
        }
        # The obstacles held by Pinocchio, as indices into self.obstacles.
        in_pinocchio = touchable if self.large_scene else list(range(len(self.obstacles)))
        gm = pin.GeometryModel()
        for geom in robot_geoms:
            gm.addGeometryObject(pin.GeometryObject(geom))
        for k in in_pinocchio:
            ob = self.obstacles[k]
            gm.addGeometryObject(
                pin.GeometryObject(
                    f"obstacle:{ob.name}", 0, 0, obstacle_placement(ob), obstacle_geometry(ob)
                )
            )
        #: geometry_names index of each geometry of geom_model.
        self._names_of = list(range(n_robot)) + [n_robot + k for k in in_pinocchio]
        for i in range(n_robot):
            for slot, k in enumerate(in_pinocchio):
                if (i, n_robot + k) not in self._skipped:
                    pairs.append((i, n_robot + slot))
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        #: The pairs of geom_model, as indices into its geometries.
        self._gm_pairs = pairs
        self._pair_index = np.array(pairs, dtype=np.intp).reshape(-1, 2)
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        self._set_margin(self.geom_data, self.margin)
        self._broadphase = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            self.model, gm, self.geom_data
        )
        self.num_threads = max(1, int(num_threads))
        self._pool: pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager | None = None
        self._lower = robot.limits.lower
        self._upper = robot.limits.upper
        self.displacement_bounds = self._motion_bound_matrix()
        # Local AABBs (centre, half extents) of every geometry of geom_model, robot first.
        self._local_center, self._local_half = _local_boxes(gm)
        # Per pair: the robot geometry (or geometries) whose motion bound applies;
        # -1 for an obstacle, which does not move.
        self._pair_first = np.array([i for i, _ in pairs], dtype=int)
        self._pair_second = np.array([j if j < n_robot else -1 for _, j in pairs], dtype=int)
        self._pair_bounds = self._pair_bound_matrix()
        self._dist_request = coal.DistanceRequest()
        self._dist_result = coal.DistanceResult()
        self.scene: StaticObstacles | None = None
        if self.large_scene:
            kept = set(touchable)
            self._build_scene([k for k in range(len(self.obstacles)) if k not in kept])
        self.calls = 0

    def _build_scene(self, held: list[int]) -> None:
        """Hold the obstacles ``held`` (indices into :attr:`obstacles`) in :attr:`scene`."""
        n_robot = self.n_robot_geoms
        self.scene = StaticObstacles(
            [self.obstacles[k] for k in held], [n_robot + k for k in held], self.margin
        )
        # Pinocchio warm-starts GJK from a pair's previous query, so its distances depend on
        # the history within GJK's tolerance; a large scene's come from fresh queries, as its
        # obstacle pairs' (and as the pairs of a fresh GeometryData).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for request in self.geom_data.distanceRequests:
                request.enable_cached_gjk_guess = False
        objs = self.geom_model.geometryObjects
        self._robot_geometries = [objs[g].geometry for g in range(n_robot)]
        boxes = [g.aabb_local for g in self._robot_geometries]  # computed by _motion_bound_matrix
        # The robot's collision objects, placed by the broadphase on every check, in a tree of
        # their own that the scene's tree is queried with. Pinocchio deactivates degenerate ones.
        collision_objects = self._broadphase.getCollisionObjects()
        self._robot_tree = coal.DynamicAABBTreeCollisionManager()
        for g in range(n_robot):
            if boxes[g].volume() > 0.0:
                self._robot_tree.registerObject(collision_objects[g])
        self._robot_tree.setup()
        self._callback = coal.CollisionCallBackDefault()
        request = coal.CollisionRequest(coal.NO_REQUEST, 1)
        request.security_margin = self.margin
        request.distance_upper_bound = self.margin + 1e-6  # as Pinocchio's pairs
        self._callback.data.request = request
        self._callback_data = self._callback.data
        self._callback_result = self._callback_data.result

    @staticmethod
    def _set_margin(geom_data: pin.GeometryData, margin: float) -> None:
        for request in geom_data.collisionRequests:
            request.security_margin = margin

    @cached_property
    def pairs(self) -> list[tuple[int, int]]:
        """Every checked pair, as indices into :attr:`geometry_names`.

        The robot's self-collision pairs first, then (robot geometry,
        obstacle) for every robot geometry and every obstacle in order, less
        the allowed contacts. :meth:`pair_distances` follows this order.
        """
        if self.scene is None:
            return self._gm_pairs
        n_robot = self.n_robot_geoms
        return self._gm_pairs[: self.n_self_pairs] + [
            (i, j)
            for i in range(n_robot)
            for j in range(n_robot, len(self.geometry_names))
            if (i, j) not in self._skipped
        ]

    @property
    def n_pairs(self) -> int:
        """Number of checked pairs (``len(pairs)``, without listing them)."""
        n_robot, n_obstacles = self.n_robot_geoms, len(self.obstacles)
        return self.n_self_pairs + n_robot * n_obstacles - len(self._skipped)

    # ---------------------------------------------------------------- checks
    def reset_counter(self) -> None:
        """Set :attr:`calls` to zero."""
        self.calls = 0

    def in_bounds(self, q: np.ndarray) -> bool:
        """True if ``q`` is within the position limits."""
        return bool(np.all(q >= self._lower) and np.all(q <= self._upper))

    def is_valid(self, q: np.ndarray) -> bool:
        """True if ``q`` (shape (n,)) is within limits and collision-free."""
        self.calls += 1
        if not self.in_bounds(q):
            return False
        if self.scene is None:
            return not pin.computeCollisions(self.model, self.data, self._broadphase, q, True)
        return self._scene_free(q)

    def _scene_free(self, q: np.ndarray) -> bool:
        """Large scene: no pair closer than the margin at ``q`` (limits not checked)."""
        if pin.computeCollisions(self.model, self.data, self._broadphase, q, True):
            return False
        # The broadphase has placed the robot's collision objects; refit their tree.
        self._robot_tree.update()
        self._callback_result.clear()
        self._callback_data.done = False
        self.scene.tree.collide(self._robot_tree, self._callback)  # type: ignore[union-attr]
        return not self._callback_result.isCollision()

    def check_batch(self, qs: np.ndarray) -> np.ndarray:
        """Validity of many configurations.

        Parameters
        ----------
        qs : ndarray, shape (N, n)

        Returns
        -------
        ndarray of bool, shape (N,)
            True where the configuration is within limits and collision-free.
        """
        qs = np.asarray(qs, dtype=float)
        self.calls += len(qs)
        if len(qs) == 0:
            return np.zeros(0, dtype=bool)
        ok = np.all((qs >= self._lower) & (qs <= self._upper), axis=1)
        if self.scene is not None:
            return np.array(
                [bool(o) and self._scene_free(q) for q, o in zip(qs, ok, strict=True)], dtype=bool
            )
        if self._pool is None:
            self._pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
                self.model, self.geom_model, self.num_threads
            )
            for geom_data in self._pool.getGeometryDatas():
                self._set_margin(geom_data, self.margin)
        hits = pin.computeCollisionsInParallel(
            self.num_threads, self._pool, np.asfortranarray(qs.T), True, False
        )
        return ok & ~np.asarray(hits, dtype=bool)

    def colliding_pairs(self, q: np.ndarray, margin: float | None = None) -> list[tuple[str, str]]:
        """Pairs closer than ``margin`` (default: the checker's) at ``q``.

        Names are geometry names; obstacles appear as ``obstacle:NAME``. The
        pairs come in the order of :attr:`pairs`.
        """
        limit = self.margin if margin is None else margin

        def close(d: float) -> bool:
            return bool(d < limit or (limit == 0.0 and d <= 0.0))

        names = self.geometry_names
        d = self._gm_distances(q)
        if self.scene is None:
            return [(names[i], names[j]) for k, (i, j) in enumerate(self._gm_pairs) if close(d[k])]
        found = [
            (self._pair_key(k, i, j), i, j)
            for k, (i, j) in enumerate(self._gm_names_pairs())
            if close(d[k])
        ]
        near_g, near_j, near_d = self._scene_pairs_near(max(limit, 0.0))
        found += [
            (self._pair_key(-1, a, b), a, b)
            for a, b, e in zip(near_g.tolist(), near_j.tolist(), near_d, strict=True)
            if close(e)
        ]
        return [(names[i], names[j]) for _, i, j in sorted(found)]

    def _gm_names_pairs(self) -> list[tuple[int, int]]:
        """The pairs of geom_model, as indices into :attr:`geometry_names`."""
        return [(self._names_of[i], self._names_of[j]) for i, j in self._gm_pairs]

    def _pair_key(self, k: int, i: int, j: int) -> tuple[int, int, int]:
        """Sort key of a pair in the order of :attr:`pairs` (``k``: its geom_model index)."""
        return (0, k, 0) if j < self.n_robot_geoms else (1, i, j)

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance of every checked pair at ``q``, shape (n_pairs,), m.

        In a large scene this computes every (robot geometry, obstacle)
        distance, in time linear in the obstacles; :meth:`min_clearance` and
        :meth:`colliding_pairs` only compute the pairs near the robot.
        """
        d = self._gm_distances(q)
        if self.scene is None:
            return d
        n_robot, n_obstacles = self.n_robot_geoms, len(self.obstacles)
        table = np.full((n_robot, n_obstacles), np.nan)
        for k, (i, j) in enumerate(self._gm_names_pairs()):
            if j >= n_robot:
                table[i, j - n_robot] = d[k]
        g = np.repeat(np.arange(n_robot), len(self.scene))
        held = np.tile(np.arange(len(self.scene)), n_robot)
        table[g, self.scene.names_index[held] - n_robot] = self._scene_distances(g, held)
        keep = np.ones((n_robot, n_obstacles), dtype=bool)
        for i, j in self._skipped:
            keep[i, j - n_robot] = False
        return np.concatenate([d[: self.n_self_pairs], table[keep]])

    def _gm_distances(self, q: np.ndarray) -> np.ndarray:
        """Distance of every pair of geom_model at ``q`` (places its geometries), m."""
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def min_clearance(self, q: np.ndarray) -> Clearance:
        """Minimum distance over all checked pairs at ``q`` (negative: penetration)."""
        d = self._gm_distances(q)
        names = self.geometry_names
        if self.scene is None:
            k = int(np.argmin(d))
            i, j = self._gm_pairs[k]
            return Clearance(float(d[k]), (names[i], names[j]))
        best = float(np.min(d)) if len(d) else np.inf
        # Widen the query until it holds the nearest obstacle pair, or every pair that could
        # beat the robot's own nearest pair: a pair left out is farther than the radius.
        radius = max(best, 0.0) if np.isfinite(best) else 0.1
        for _ in range(64):
            near_g, near_j, near_d = self._scene_pairs_near(radius)
            nearest = float(np.min(near_d)) if len(near_d) else np.inf
            if nearest <= radius or radius >= best:
                break
            radius = nearest if len(near_d) else 4.0 * radius
        low = min(best, nearest)
        ties = [(self._pair_key(k, i, b), i, b) for k, (i, b) in enumerate(self._gm_names_pairs())]
        candidates = [t for t, e in zip(ties, d, strict=True) if e == low]
        candidates += [
            (self._pair_key(-1, a, b), a, b)
            for a, b, e in zip(near_g.tolist(), near_j.tolist(), near_d, strict=True)
            if e == low
        ]
        if not candidates:  # NaN distances (a NaN configuration)
            return Clearance(float("nan"), (names[0], names[-1]))
        _, i, b = min(candidates)
        return Clearance(float(low), (names[i], names[b]))

    # ------------------------------------------------------ proximity (dampers)
    def near(self, q: np.ndarray, influence: float) -> list[ProximityPair]:
        """Every checked pair closer than ``influence`` at ``q``, with closest points.

        The :class:`hocil.proximity.ProximitySensor` of the controller's
        velocity dampers. Self pairs and robot-obstacle pairs are the ones
        :meth:`is_valid` checks (allowed pairs and contacts excluded); in a
        large scene only obstacles whose boxes come within ``influence`` are
        queried.

        Parameters
        ----------
        q : ndarray, shape (n_q,)
            Configuration.
        influence : float
            Influence distance, m.

        Returns
        -------
        list of ProximityPair
            Nearest first; ``a`` is a robot body, ``b`` another robot body or
            an obstacle (``joint_b = -1``).
        """
        objects = self.geom_model.geometryObjects
        found: list[ProximityPair] = []
        # Only the pairs whose world AABBs come within ``influence`` can be
        # closer than it; the exact (GJK or BVH) query is paid for those alone,
        # which is what makes the dampers affordable on mesh robots (TIAGo:
        # 18 ms per control period for all pairs).
        for k in self._pairs_within(q, influence).tolist():
            result = pin.computeDistance(self.geom_model, self.geom_data, k)
            if result.min_distance < influence:
                i, j = self._gm_pairs[k]
                found.append(self._pair(result, i, j, objects))
        if self.scene is not None:
            geometry, held = self.scene.near(*self._robot_boxes(), influence)
            for g, h in zip(geometry.tolist(), held.tolist(), strict=True):
                result = coal.DistanceResult()
                coal.distance(
                    self._robot_geometries[g],
                    self.geom_data.oMg[g],
                    self.scene.geometries[h],
                    self.scene.placements[h],
                    self._dist_request,
                    result,
                )
                if result.min_distance < influence:
                    name = self.geometry_names[int(self.scene.names_index[h])]
                    found.append(self._pair(result, g, -1, objects, name))
        found.sort(key=lambda pair: pair.distance)
        return found

    def _pairs_within(self, q: np.ndarray, pad: float) -> np.ndarray:
        """Indices of the geom_model pairs whose world AABBs are within ``pad`` at ``q``.

        Places every geometry at ``q`` (forward kinematics included). The gap
        between two boxes is a lower bound of the distance between what they
        hold, so no pair closer than ``pad`` is left out.
        """
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
        centre, half = self._world_boxes(self.geom_data.oMg, len(self._local_center))
        a, b = self._pair_index[:, 0], self._pair_index[:, 1]
        gap = np.maximum(np.abs(centre[a] - centre[b]) - half[a] - half[b], 0.0)
        return np.flatnonzero(np.einsum("pi,pi->p", gap, gap) < pad * pad)

    def _pair(
        self,
        result: coal.DistanceResult,
        i: int,
        j: int,
        objects: Any,
        obstacle_name: str = "",
    ) -> ProximityPair:
        """A :class:`ProximityPair` from coal's result for geometries ``i`` (robot) and ``j``."""
        point_a = np.array(result.getNearestPoint1(), dtype=float)
        point_b = np.array(result.getNearestPoint2(), dtype=float)
        gap = point_a - point_b
        length = float(np.linalg.norm(gap))
        if result.min_distance > 0.0 and length > 0.0:
            normal = gap / length  # coal leaves the normal of a mesh (BVH) pair at zero
        else:
            # In contact the witness points coincide; coal's normal points from
            # the first object to the second, ours from b to a.
            normal = -np.asarray(result.normal, dtype=float)
            size = float(np.linalg.norm(normal))
            normal = normal / size if size > 0.0 else normal
        robot_b = 0 <= j < self.n_robot_geoms
        name_b = (
            obstacle_name
            if j < 0
            else str(objects[j].name)
            if robot_b
            else self.geometry_names[self._names_of[j]]
        )
        return ProximityPair(
            distance=float(result.min_distance),
            joint_a=int(objects[i].parentJoint),
            point_a=point_a,
            joint_b=int(objects[j].parentJoint) if robot_b else -1,
            point_b=point_b,
            normal=normal,
            names=(str(objects[i].name), name_b),
        )

    def min_clearance_along(self, samples: np.ndarray) -> tuple[Clearance, int]:
        """The smallest :meth:`min_clearance` over configurations ``samples``, shape (K, n).

        Exact, but a pair is queried at a sample only if its distance bound
        there (its last queried distance less its motion bound since, see
        :meth:`certify_path`) is below the smallest distance found so far; a
        pair left out cannot be the nearest. (With a large scene every sample
        is queried in full.)

        Returns
        -------
        clearance : Clearance
            The nearest pair over all samples.
        index : int
            The sample where it is.

        Raises
        ------
        ValueError
            If ``samples`` is empty.
        """
        q = np.atleast_2d(np.asarray(samples, dtype=float))
        if len(q) == 0:
            raise ValueError("min_clearance_along needs at least one configuration")
        if self.scene is not None:
            found = [self.min_clearance(x) for x in q]
            k = min(range(len(found)), key=lambda i: found[i].distance)
            return found[k], k
        names = self.geometry_names
        bound = self._gm_distances(q[0])
        pair = int(np.argmin(bound))
        best, where = float(bound[pair]), 0
        for k in range(1, len(q)):
            bound -= self._pair_bounds @ np.abs(q[k] - q[k - 1])
            queried = np.flatnonzero(~(bound >= best))  # NaN bounds are queried too
            if not len(queried):
                continue
            d = self._distances(q[k], queried)
            bound[queried] = d
            m = int(np.argmin(d))
            if d[m] < best:
                best, pair, where = float(d[m]), int(queried[m]), k
        i, j = self._gm_pairs[pair]
        return Clearance(best, (names[i], names[j])), where

    # ------------------------------------------------------ large-scene queries
    def _robot_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """World AABBs of the robot's geometries as placed in geom_data, shape (G, 3) each."""
        centre, half = self._world_boxes(self.geom_data.oMg, self.n_robot_geoms)
        return centre - half, centre + half

    def _world_boxes(self, oMg: Any, count: int) -> tuple[np.ndarray, np.ndarray]:
        """World AABBs (centre, half extents) of the first ``count`` geometries placed at ``oMg``.

        The robot's geometries come first in geom_model, so ``n_robot_geoms``
        gives the robot's boxes. Shape (count, 3) each, m.
        """
        rotation = np.array([oMg[g].rotation for g in range(count)]).reshape(-1, 3, 3)
        translation = np.array([oMg[g].translation for g in range(count)]).reshape(-1, 3)
        centre = np.einsum("gij,gj->gi", rotation, self._local_center[:count]) + translation
        half = np.einsum("gij,gj->gi", np.abs(rotation), self._local_half[:count])
        return centre, half

    def _scene_distances(self, geometry: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Distances between robot geometries and scene obstacles (pairwise arrays), m."""
        scene = self.scene
        assert scene is not None
        oMg = self.geom_data.oMg
        robot = self._robot_geometries
        out = np.empty(len(geometry))
        for n, (g, k) in enumerate(zip(geometry.tolist(), held.tolist(), strict=True)):
            self._dist_result.clear()
            out[n] = coal.distance(
                robot[g],
                oMg[g],
                scene.geometries[k],
                scene.placements[k],
                self._dist_request,
                self._dist_result,
            )
        return out

    def _scene_pairs_near(self, pad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scene pairs whose AABBs are within ``pad`` at the current placements.

        Returns the robot geometry, the obstacle's :attr:`geometry_names`
        index and the distance of each; every pair closer than ``pad`` is
        among them.
        """
        assert self.scene is not None
        g, held = self.scene.near(*self._robot_boxes(), pad)
        return g, self.scene.names_index[held], self._scene_distances(g, held)

    # --------------------------------------------------- motion certificate
    def _motion_bound_matrix(self) -> np.ndarray:
        """A[g, j] bounds the displacement of robot geometry g per unit of joint j motion."""
        model = self.model
        n = model.nq
        A = np.zeros((self.n_robot_geoms, n))
        for g, geom in enumerate(self.geom_model.geometryObjects[: self.n_robot_geoms]):
            geom.geometry.computeLocalAABB()
            # aabb_radius is the half-diagonal about the AABB centre, not the origin.
            reach = (
                float(np.linalg.norm(geom.placement.translation))
                + float(np.linalg.norm(geom.geometry.aabb_center))
                + float(geom.geometry.aabb_radius)
            )
            joint = geom.parentJoint
            while joint > 0:
                # Here ``reach`` bounds the distance from this joint's origin to any point of g.
                idx = model.joints[joint].idx_q
                shortname = model.joints[joint].shortname()
                lever = float(np.linalg.norm(model.jointPlacements[joint].translation))
                if "Prismatic" in shortname or shortname.startswith("JointModelP"):
                    A[g, idx] = 1.0
                    # The joint's travel moves everything below it away from its parent.
                    lever += max(abs(self._lower[idx]), abs(self._upper[idx]))
                else:
                    A[g, idx] = reach
                reach += lever
                joint = model.parents[joint]
        return A

    def _pair_bound_matrix(self) -> np.ndarray:
        """P[p, j] bounds the change of the distance of geom_model pair p per unit of joint j.

        An obstacle pair: its robot geometry's row of :attr:`displacement_bounds`.
        A self pair: the sum of both geometries' rows less the joints above
        both (a common ancestor moves the two bodies rigidly together, which
        leaves their distance unchanged), so a mobile base's drive or turn
        does not slow the certificate of the arm's self pairs down.
        """
        model, A = self.model, self.displacement_bounds
        objs = self.geom_model.geometryObjects

        def above(g: int) -> set[int]:
            joint, out = int(objs[g].parentJoint), set()
            while joint > 0:
                out.add(model.joints[joint].idx_q)
                joint = int(model.parents[joint])
            return out

        P = np.zeros((len(self._gm_pairs), A.shape[1]))
        for p, (i, j) in enumerate(self._gm_pairs):
            if j >= self.n_robot_geoms:
                P[p] = A[i]
                continue
            shared = sorted(above(i) & above(j))
            P[p] = A[i] + A[j]
            P[p, shared] = 0.0
        return P

    def _distances(self, q: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Distances of the geom_model pairs ``active`` at ``q`` (places its geometries), m."""
        if len(active) > len(self._gm_pairs) // 3:
            return self._gm_distances(q)[active]
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data)
        objs = self.geom_model.geometryObjects
        oMg = self.geom_data.oMg
        out = np.empty(len(active))
        for n, k in enumerate(active):
            i, j = self._gm_pairs[k]
            self._dist_result.clear()
            out[n] = coal.distance(
                objs[i].geometry,
                oMg[i],
                objs[j].geometry,
                oMg[j],
                self._dist_request,
                self._dist_result,
            )
        return out

    def certify_motion(
        self, q_a: np.ndarray, q_b: np.ndarray, min_step: float = 1e-5, tolerance: float = 0.0
    ) -> bool:
        """Certify that the straight segment ``q_a -> q_b`` is collision-free.

        Conservative advancement (see the module docstring): from the current
        point ``x``, a pair with clearance ``d`` above ``tolerance`` and motion
        bound ``need`` over the rest of the segment is safe for the fraction
        ``(d - tolerance) / need`` of it. Pairs safe for the whole rest are
        dropped; the others advance ``x`` by the smallest safe fraction. In a
        large scene the obstacle pairs start as those whose AABBs are within
        ``tolerance + need`` (the others are safe for the whole segment).

        Parameters
        ----------
        q_a, q_b : ndarray, shape (n,)
        min_step : float
            If the safe step (max-norm, rad or m) falls below this, the
            segment is reported as colliding (the bodies touch or nearly so).
        tolerance : float
            Required clearance, m.

        Returns
        -------
        bool
            True if the whole segment is certified free and within limits.
        """
        q_a = np.asarray(q_a, dtype=float)
        q_b = np.asarray(q_b, dtype=float)
        if not (self.in_bounds(q_a) and self.in_bounds(q_b)):
            return False
        active = np.arange(len(self._gm_pairs))
        # Large scene: the active obstacle pairs (robot geometry, scene obstacle index).
        near_g = near_k = np.zeros(0, dtype=int)
        x = q_a
        first = True
        while True:
            self.calls += 1
            d = self._distances(x, active)
            delta_g = self.displacement_bounds @ np.abs(q_b - x)
            if self.scene is not None:
                if first:
                    near_g, near_k = self.scene.near(*self._robot_boxes(), tolerance + delta_g)
                d_scene = self._scene_distances(near_g, near_k)
                if np.any(d_scene <= tolerance):
                    return False
            first = False
            if np.any(d <= tolerance):
                return False
            need = self._pair_bounds[active] @ np.abs(q_b - x)
            unsafe = d - tolerance <= need
            if self.scene is not None:
                need_scene = delta_g[near_g]
                unsafe_scene = d_scene - tolerance <= need_scene
                if not (np.any(unsafe) or np.any(unsafe_scene)):
                    return True
                near_g, near_k = near_g[unsafe_scene], near_k[unsafe_scene]
                d_scene, need_scene = d_scene[unsafe_scene], need_scene[unsafe_scene]
            elif not np.any(unsafe):
                return True
            active, d, need = active[unsafe], d[unsafe], need[unsafe]
            fraction = float(np.min((d - tolerance) / need)) if len(d) else np.inf
            if self.scene is not None and len(d_scene):
                fraction = min(fraction, float(np.min((d_scene - tolerance) / need_scene)))
            step = fraction * (q_b - x)
            if float(np.max(np.abs(step))) < min_step:
                return False
            x = x + step

    def _advance(
        self,
        q_a: np.ndarray,
        q_b: np.ndarray,
        active: np.ndarray,
        tolerance: float,
        min_step: float = 1e-5,
    ) -> np.ndarray | None:
        """Conservative advancement of the geom_model pairs ``active`` along ``q_a -> q_b``.

        As :meth:`certify_motion` without a large scene, but returning, per
        pair of ``active``, a lower bound of its clearance at ``q_b`` less
        ``tolerance`` (m, > 0), or None if the segment is not certified.
        """
        slack = np.empty(len(active))
        index = np.arange(len(active))
        x = q_a
        while True:
            self.calls += 1
            d = self._distances(x, active)
            if np.any(d <= tolerance):
                return None
            need = self._pair_bounds[active] @ np.abs(q_b - x)
            safe = d - tolerance > need
            slack[index[safe]] = (d - tolerance - need)[safe]
            if np.all(safe):
                return slack
            active, index, d, need = active[~safe], index[~safe], d[~safe], need[~safe]
            step = float(np.min((d - tolerance) / need)) * (q_b - x)
            if float(np.max(np.abs(step))) < min_step:
                return None
            x = x + step

    def certify_path(self, waypoints: np.ndarray, tolerance: float = 0.0) -> tuple[bool, int]:
        """Certify a piecewise-linear path, shape (N, n).

        Each segment is certified by conservative advancement (as
        :meth:`certify_motion`), but a pair's clearance is carried from one
        waypoint to the next: a pair whose clearance bound at a waypoint
        exceeds ``tolerance`` by more than its motion bound over the next
        segment is safe on it without a distance query, and its bound at the
        segment's end is that much smaller. Only the pairs whose bound runs
        out are queried again, so a densely sampled trajectory costs about
        one query per pair and per clearance used up, not per sample. (With a
        large scene every segment is certified on its own.)

        Returns
        -------
        ok : bool
            True if every segment is certified free.
        first_bad : int
            Index of the first segment that could not be certified, or -1.
        """
        wp = np.asarray(waypoints, dtype=float)
        if self.scene is not None:
            for k in range(len(wp) - 1):
                if not self.certify_motion(wp[k], wp[k + 1], tolerance=tolerance):
                    return False, k
            return True, -1
        slack: np.ndarray | None = None
        for k in range(len(wp) - 1):
            a, b = wp[k], wp[k + 1]
            if not (self.in_bounds(a) and self.in_bounds(b)):
                return False, k
            if slack is None:
                slack = self._advance(a, b, np.arange(len(self._gm_pairs)), tolerance)
                if slack is None:
                    return False, k
                continue
            need = self._pair_bounds @ np.abs(b - a)
            carried = slack > need
            slack[carried] -= need[carried]
            queried = np.flatnonzero(~carried)
            if len(queried):
                fresh = self._advance(a, b, queried, tolerance)
                if fresh is None:
                    return False, k
                slack[queried] = fresh
        return True, -1


def scene_is_free(
    checker: CollisionChecker, oMg: Sequence[pin.SE3], margin: float | None = None
) -> bool:
    """True if no robot geometry placed at ``oMg`` comes within ``margin`` of a scene obstacle.

    Pair by pair through ``coal.collide``, for the obstacles of
    :attr:`CollisionChecker.scene` whose AABBs are within ``margin`` of the
    geometry's (not through the scene's tree). True without a scene.
    """
    scene = checker.scene
    if scene is None:
        return True
    req = coal.CollisionRequest()
    req.security_margin = checker.margin if margin is None else float(margin)
    centre, half = checker._world_boxes(oMg, checker.n_robot_geoms)
    g, held = scene.near(centre - half, centre + half, max(req.security_margin, 0.0))
    objs = checker.geom_model.geometryObjects
    for a, k in zip(g.tolist(), held.tolist(), strict=True):
        res = coal.CollisionResult()
        if coal.collide(
            objs[a].geometry, oMg[a], scene.geometries[k], scene.placements[k], req, res
        ):
            return False
    return True


def _local_boxes(geom_model: pin.GeometryModel) -> tuple[np.ndarray, np.ndarray]:
    """Local AABB centres and half extents of every geometry of ``geom_model``, shape (G, 3)."""
    lo, hi = [], []
    for obj in geom_model.geometryObjects:
        obj.geometry.computeLocalAABB()
        box = obj.geometry.aabb_local
        lo.append(np.asarray(box.min_, dtype=float))
        hi.append(np.asarray(box.max_, dtype=float))
    low, high = np.array(lo).reshape(-1, 3), np.array(hi).reshape(-1, 3)
    return 0.5 * (low + high), 0.5 * (high - low)


def pairwise_is_valid(
    checker: CollisionChecker, q: np.ndarray, margin: float | None = None
) -> bool:
    """Reference check without the broadphase: every pair through ``coal.collide``.

    Used by the tests and by the independent fine-resolution path check.
    ``margin`` defaults to the checker's safety margin; 0 checks for contact.
    In a large scene the obstacle pairs are those of :func:`scene_is_free`.
    """
    if not checker.in_bounds(q):
        return False
    model, data = checker.model, checker.data
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, checker.geom_model, checker.geom_data)
    req = coal.CollisionRequest()
    req.security_margin = checker.margin if margin is None else float(margin)
    objs = checker.geom_model.geometryObjects
    for i, j in checker._gm_pairs:
        res = coal.CollisionResult()
        if coal.collide(
            objs[i].geometry,
            checker.geom_data.oMg[i],
            objs[j].geometry,
            checker.geom_data.oMg[j],
            req,
            res,
        ):
            return False
    return scene_is_free(checker, checker.geom_data.oMg, req.security_margin)


def fine_check_path(
    checker: CollisionChecker, waypoints: np.ndarray, resolution: float = 0.005
) -> tuple[bool, int]:
    """Independent check of a piecewise-linear path at a fine resolution.

    Every segment is sampled so that no coordinate moves more than
    ``resolution`` (m or rad) between samples, and each sample is checked for
    contact (margin 0) with :func:`pairwise_is_valid` (no broadphase; in a
    large scene the obstacles near each geometry by their AABBs), so it shares
    no code path with the planner's checker beyond coal itself.

    Returns
    -------
    ok : bool
    first_bad : int
        Index of the first colliding segment, or -1.
    """
    waypoints = np.asarray(waypoints, dtype=float)
    for k in range(len(waypoints) - 1):
        a, b = waypoints[k], waypoints[k + 1]
        steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        for t in np.linspace(0.0, 1.0, steps + 1):
            if not pairwise_is_valid(checker, a + t * (b - a), margin=0.0):
                return False, k
    return True, -1
