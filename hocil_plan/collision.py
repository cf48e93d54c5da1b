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
geometry's bounding radius), so the bound holds for every configuration. If
the clearance of every pair at ``q_a`` exceeds the pair's ``delta`` the whole
segment is free; otherwise the check advances by the fraction of the segment
that the tightest pair's clearance guarantees, and repeats from there with the
pairs not yet proven safe (conservative advancement, as in Schwarzer, Saha &
Latombe, IEEE T-RO 2005, for joint-space segments). This is a certificate,
not a sampled check: unlike checking at a resolution, it cannot miss a thin
obstacle between samples.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from hocil.robot import RobotModel
from hocil.world import Obstacle


def obstacle_geometry(obstacle: Obstacle) -> coal.CollisionGeometry:
    """Coal geometry of an obstacle; meshes come checked from :meth:`Obstacle.mesh`."""
    if obstacle.kind == "box":
        assert obstacle.size is not None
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


def obstacle_placement(obstacle: Obstacle) -> pin.SE3:
    """World placement of an obstacle."""
    return pin.SE3(obstacle.rotation(), np.asarray(obstacle.position, dtype=float))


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
        Threads for :meth:`check_batch`.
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

    Attributes
    ----------
    calls : int
        Number of configurations checked (single and batch), reset with
        :meth:`reset_counter`.
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle],
        num_threads: int = 1,
        margin: float = 0.0,
        allowed_contacts: Collection[tuple[str, str]] = (),
    ) -> None:
        if not margin >= 0.0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.margin = float(margin)
        self.robot = robot
        self.obstacles = list(obstacles)
        self.model = robot.model
        self.data = self.model.createData()
        gm = pin.GeometryModel()
        for geom in robot.collision_model.geometryObjects:
            gm.addGeometryObject(pin.GeometryObject(geom))
        self.n_robot_geoms = len(robot.collision_model.geometryObjects)
        for ob in self.obstacles:
            gm.addGeometryObject(
                pin.GeometryObject(
                    f"obstacle:{ob.name}", 0, 0, obstacle_placement(ob), obstacle_geometry(ob)
                )
            )
        names = [g.name for g in gm.geometryObjects]
        self.geometry_names = names
        pairs: list[tuple[int, int]] = []
        for i in range(self.n_robot_geoms):
            for j in range(i + 1, self.n_robot_geoms):
                if (min(names[i], names[j]), max(names[i], names[j])) not in robot.allowed_pairs:
                    pairs.append((i, j))
        self.n_self_pairs = len(pairs)
        allowed = {(str(link), str(obj)) for link, obj in allowed_contacts}
        robot_geoms = robot.collision_model.geometryObjects
        links = [str(self.model.frames[g.parentFrame].name) for g in robot_geoms]
        self.allowed_contacts = sorted(allowed)
        for i in range(self.n_robot_geoms):
            for j in range(self.n_robot_geoms, len(names)):
                obstacle = self.obstacles[j - self.n_robot_geoms].name
                # A multi-primitive object's parts are named "<object>#<k>".
                if (links[i], obstacle) in allowed or (links[i], obstacle.split("#")[0]) in allowed:
                    continue
                pairs.append((i, j))
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.pairs = pairs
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
        # Per pair: the robot geometry (or geometries) whose motion bound applies;
        # -1 for an obstacle, which does not move.
        self._pair_first = np.array([i for i, _ in pairs], dtype=int)
        self._pair_second = np.array(
            [j if j < self.n_robot_geoms else -1 for _, j in pairs], dtype=int
        )
        self._dist_request = coal.DistanceRequest()
        self._dist_result = coal.DistanceResult()
        self.calls = 0

    @staticmethod
    def _set_margin(geom_data: pin.GeometryData, margin: float) -> None:
        for request in geom_data.collisionRequests:
            request.security_margin = margin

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
        return not pin.computeCollisions(self.model, self.data, self._broadphase, q, True)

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

        Names are geometry names; obstacles appear as ``obstacle:NAME``.
        """
        d = self.pair_distances(q)
        limit = self.margin if margin is None else margin
        return [
            (self.geometry_names[i], self.geometry_names[j])
            for k, (i, j) in enumerate(self.pairs)
            if d[k] < limit or (limit == 0.0 and d[k] <= 0.0)
        ]

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance of every checked pair at ``q``, shape (n_pairs,), m."""
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def min_clearance(self, q: np.ndarray) -> Clearance:
        """Minimum distance over all checked pairs at ``q`` (negative: penetration)."""
        d = self.pair_distances(q)
        k = int(np.argmin(d))
        i, j = self.pairs[k]
        return Clearance(float(d[k]), (self.geometry_names[i], self.geometry_names[j]))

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

    def _distances(self, q: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Distances of the pairs ``active`` (indices into :attr:`pairs`) at ``q``, m."""
        if len(active) > len(self.pairs) // 3:
            return self.pair_distances(q)[active]
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data)
        objs = self.geom_model.geometryObjects
        oMg = self.geom_data.oMg
        out = np.empty(len(active))
        for n, k in enumerate(active):
            i, j = self.pairs[k]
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
        dropped; the others advance ``x`` by the smallest safe fraction.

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
        active = np.arange(len(self.pairs))
        x = q_a
        while True:
            self.calls += 1
            d = self._distances(x, active)
            if np.any(d <= tolerance):
                return False
            delta_g = self.displacement_bounds @ np.abs(q_b - x)
            need = delta_g[self._pair_first[active]] + np.where(
                self._pair_second[active] >= 0,
                delta_g[np.maximum(self._pair_second[active], 0)],
                0.0,
            )
            unsafe = d - tolerance <= need
            if not np.any(unsafe):
                return True
            active, d, need = active[unsafe], d[unsafe], need[unsafe]
            fraction = float(np.min((d - tolerance) / need))
            step = fraction * (q_b - x)
            if float(np.max(np.abs(step))) < min_step:
                return False
            x = x + step

    def certify_path(self, waypoints: np.ndarray, tolerance: float = 0.0) -> tuple[bool, int]:
        """Certify a piecewise-linear path, shape (N, n).

        Returns
        -------
        ok : bool
            True if every segment is certified free.
        first_bad : int
            Index of the first segment that could not be certified, or -1.
        """
        for k in range(len(waypoints) - 1):
            if not self.certify_motion(waypoints[k], waypoints[k + 1], tolerance=tolerance):
                return False, k
        return True, -1


def pairwise_is_valid(
    checker: CollisionChecker, q: np.ndarray, margin: float | None = None
) -> bool:
    """Reference check without the broadphase: every pair through ``coal.collide``.

    Used by the tests and by the independent fine-resolution path check.
    ``margin`` defaults to the checker's safety margin; 0 checks for contact.
    """
    if not checker.in_bounds(q):
        return False
    model, data = checker.model, checker.data
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, checker.geom_model, checker.geom_data)
    req = coal.CollisionRequest()
    req.security_margin = checker.margin if margin is None else float(margin)
    objs = checker.geom_model.geometryObjects
    for i, j in checker.pairs:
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
    return True


def fine_check_path(
    checker: CollisionChecker, waypoints: np.ndarray, resolution: float = 0.005
) -> tuple[bool, int]:
    """Independent check of a piecewise-linear path at a fine resolution.

    Every segment is sampled so that no coordinate moves more than
    ``resolution`` (m or rad) between samples, and each sample is checked for
    contact (margin 0) with :func:`pairwise_is_valid` (no broadphase), so it
    shares no code path with the planner's checker beyond coal itself.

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
