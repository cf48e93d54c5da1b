"""Learning tasks of the thesis' Sec. 4.6: synthetic demonstrations and costs.

* :class:`BucketTask` (Sec. 4.6.2): reach into a bucket. Straight
  demonstrations from above and beside the bucket cut through its wall, so
  the cloned dynamical system collides; xNES must bend the motion over the
  rim under the cost of Eq. (4.61).
* :class:`ViaPointTask` (Sec. 4.6.3): a planar motion under the force field
  :math:`F_{ext} = [0, 8]^T` N that must pass via-points absent from the
  demonstrations, by learning the dynamical system and its stiffness
  (Eq. 4.62; see :mod:`hocil_learn.stiffness`).

The thesis' demonstrations are kinesthetic recordings that are not
published; these tasks generate comparable ones (minimum-jerk profiles with
seeded noise) so the experiments are reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocil.trajectory import minimum_jerk
from hocil_learn.optimize import Evaluation, Objective
from hocil_learn.policy import DSPolicy, PolicyRollout
from hocil_learn.stiffness import stiffness_cost

__all__ = ["BucketCost", "BucketTask", "ViaPointTask", "min_jerk_demos"]


def min_jerk_demos(
    starts: np.ndarray,
    goal: np.ndarray,
    duration: float,
    n_samples: int,
    rng: np.random.Generator,
    bow: np.ndarray | None = None,
    noise: float = 0.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Minimum-jerk demonstrations from several starts to one goal.

    Parameters
    ----------
    starts : ndarray, shape (M, d)
        m.
    goal : ndarray, shape (d,)
    duration : float
        s.
    n_samples : int
    rng : numpy.random.Generator
        For the noise.
    bow : ndarray, shape (d,), optional
        Lateral bulge added as ``bow * sin(pi s)`` (m) along the path.
    noise : float
        Std of a smooth perturbation (m), vanishing at both ends.

    Returns
    -------
    list of (t (T,), x (T, d))
    """
    t = np.linspace(0.0, duration, n_samples)
    tau = t / duration
    s, _, _ = minimum_jerk(tau)
    out = []
    for x0 in np.atleast_2d(starts):
        x = x0[None] + s[:, None] * (np.asarray(goal) - x0)[None]
        if bow is not None:
            x = x + np.sin(np.pi * s)[:, None] * np.asarray(bow)[None]
        if noise > 0.0:
            amp = noise * rng.standard_normal((2, x.shape[1]))
            x = x + np.sin(np.pi * s)[:, None] * amp[0] + np.sin(2 * np.pi * s)[:, None] * amp[1]
        out.append((t, x))
    return out


@dataclass(frozen=True)
class BucketCost:
    """Per-roll-out terms of Eq. (4.61), each shape (P,)."""

    goal: np.ndarray
    acceleration: np.ndarray
    velocity: np.ndarray
    control: np.ndarray
    total: np.ndarray
    collided: np.ndarray
    path_length: np.ndarray


@dataclass
class BucketTask:
    r"""Reaching into a bucket (Sec. 4.6.2).

    The bucket is an open cylinder standing on z = 0: axis through
    ``center``, inner radius ``radius``, wall thickness ``wall`` and height
    ``height`` (m). The end-effector is a sphere of radius ``ee_radius``.

    Attributes
    ----------
    center : ndarray, shape (3,)
    radius, height, wall, ee_radius : float
    goal : ndarray, shape (3,)
    alpha : (float, float, float)
        :math:`\alpha_1, \alpha_2, \alpha_3` of Eq. (4.61).
    demo_start, start : ndarray, shape (3,)
        Centre of the demonstrations' starts, and the (undemonstrated) start
        of the learning roll-outs, m.
    goal_weight : float
        Weight on :math:`\phi = \|x_g - x_{t_N}\|^2`. Eq. (4.61) has 1; in SI
        units that makes stopping at the wall (the thesis stops a colliding
        roll-out) cheaper than the longer path over the rim, so the terminal
        term is weighted up.
    collision_penalty : float
        Added to the cost of a roll-out that collided (not in Eq. 4.61):
        without it, stopping low on the outside of the wall is closer to the
        goal, hence cheaper, than stopping at the rim, and the search is led
        away from the opening.
    dt : float
        Euler step, s.
    duration : float
        s.
    """

    center: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.0, 0.0]))
    radius: float = 0.1
    height: float = 0.2
    wall: float = 0.01
    ee_radius: float = 0.01
    goal: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.0, 0.03]))
    alpha: tuple[float, float, float] = (0.00001, 0.1, 0.001)
    goal_weight: float = 100.0
    collision_penalty: float = 1.0
    dt: float = 0.01
    duration: float = 6.0
    demo_start: np.ndarray = field(default_factory=lambda: np.array([0.2, 0.0, 0.35]))
    start: np.ndarray = field(default_factory=lambda: np.array([0.15, 0.10, 0.30]))

    def demos(self, rng: np.random.Generator, n: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
        """``n`` minimum-jerk reaches over the rim from above the bucket's side.

        They start around ``demo_start`` and bulge upwards, so they clear the
        rim; a roll-out of the cloned system from :attr:`start` (lower and to
        the side, not demonstrated) cuts through the wall.
        """
        starts = self.demo_start + rng.uniform(-0.02, 0.02, size=(n, 3))
        return min_jerk_demos(
            starts, self.goal, 2.0, 200, rng, bow=np.array([-0.03, 0.0, 0.12]), noise=0.004
        )

    def in_collision(self, x: np.ndarray) -> np.ndarray:
        """Whether end-effector spheres at x (P, 3) touch the wall or floor of the bucket."""
        rel = x - self.center
        r = np.hypot(rel[:, 0], rel[:, 1])
        z = rel[:, 2]
        wall_hit = (
            np.abs(r - (self.radius + 0.5 * self.wall)) < 0.5 * self.wall + self.ee_radius
        ) & (z < self.height + self.ee_radius)
        floor_hit = (r < self.radius + self.wall) & (z < self.ee_radius * 0.5)
        out: np.ndarray = wall_hit | floor_hit
        return out

    def stop(self, x_prev: np.ndarray, x_new: np.ndarray) -> np.ndarray:
        """Roll-out stop rule for :meth:`DSPolicy.rollout`: collision at the new point."""
        return self.in_collision(x_new)

    def rollout(
        self, policy: DSPolicy, thetas: np.ndarray, start: np.ndarray | None = None
    ) -> PolicyRollout:
        """Roll out a population from ``start`` (default :attr:`start`)."""
        start = self.start if start is None else start
        return policy.rollout(thetas, start, self.dt, self.duration, stop=self.stop, tol=1e-3)

    def cost(self, roll: PolicyRollout) -> BucketCost:
        r"""Eq. (4.61) with :math:`R = I` and the running terms integrated over time.

        .. math::
            \phi = w\|x_g - x_{t_N}\|^2, \quad r = \alpha_1\|\dot x_{t_j} - \dot x_{t_{j-1}}\|
            + \alpha_2\|\dot x_{t_j}\| + \alpha_3\tfrac12\rho^T\rho.
        """
        dt = self.dt
        x, v = roll.x, roll.xd
        goal_term = self.goal_weight * np.sum((x[-1] - self.goal) ** 2, axis=-1)
        acc = np.linalg.norm(np.diff(v, axis=0), axis=-1).sum(axis=0)
        speed = np.linalg.norm(v, axis=-1)
        path = np.linalg.norm(np.diff(x, axis=0), axis=-1).sum(axis=0)
        ctrl = DSPolicy.control_cost(v, 1.0).sum(axis=0) * dt
        a1, a2, a3 = self.alpha
        collided = ~roll.alive[-1]
        total = goal_term + a1 * acc + a2 * speed.sum(axis=0) * dt + a3 * ctrl
        total = total + self.collision_penalty * collided
        return BucketCost(
            goal_term, a1 * acc, a2 * speed.sum(axis=0) * dt, a3 * ctrl, total, collided, path
        )

    def objective(self) -> Objective:
        """Eq. (4.61) of a population from :attr:`start`, an objective of the loop.

        Returns
        -------
        callable
            ``objective(policy, thetas) -> Evaluation`` with the costs' totals,
            the :class:`PolicyRollout` and the :class:`BucketCost`.
        """

        def objective(policy: DSPolicy, thetas: np.ndarray) -> Evaluation:
            roll = self.rollout(policy, thetas)
            terms = self.cost(roll)
            return Evaluation(terms.total, roll, terms)

        return objective


@dataclass
class ViaPointTask:
    """Planar via-point motion under a force field (Sec. 4.6.3).

    Coordinates are the Panda base's horizontal (x, y) plane, m.

    Attributes
    ----------
    start, goal : ndarray, shape (2,)
    bow : ndarray, shape (2,)
        Lateral bulge of the demonstrations, m.
    via_offset : float
        Distance of the via-points from the demonstrated path, m.
    via_fractions : tuple of float
        Where along the demonstrated path (by arc length) the 4 via-points sit.
    force : ndarray, shape (2,)
        :math:`F_{ext}`, N.
    field_band : (float, float) or None
        y-range (m) where the field acts (see :meth:`force_field`).
    dt : float
        s.
    duration : float
        s.
    """

    start: np.ndarray = field(default_factory=lambda: np.array([0.40, -0.20]))
    goal: np.ndarray = field(default_factory=lambda: np.array([0.60, 0.15]))
    bow: np.ndarray = field(default_factory=lambda: np.array([0.06, -0.03]))
    via_offset: float = 0.015
    via_fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8)
    force: np.ndarray = field(default_factory=lambda: np.array([0.0, 8.0]))
    field_band: tuple[float, float] | None = (-0.17, 0.06)
    dt: float = 0.01
    duration: float = 3.0

    def force_field(self, x: np.ndarray) -> np.ndarray:
        """:math:`F_{ext}` at positions x (P, 2), N.

        :attr:`force` inside the band ``field_band`` of y (the middle of the
        motion, not the goal), 0 outside; ``field_band=None`` applies it
        everywhere. The thesis only says "the external force field is set
        as [0, 8]"; a field that ends before the goal is what makes its
        stiffness profile (Fig. 4.14b: up against the disturbance, down near
        the goal) the optimum of Eq. (4.62), whose terminal term would
        otherwise demand the highest stiffness at the goal.
        """
        x = np.atleast_2d(x)
        F = np.broadcast_to(self.force, x.shape).copy()
        if self.field_band is not None:
            inside = (x[:, 1] >= self.field_band[0]) & (x[:, 1] <= self.field_band[1])
            F[~inside] = 0.0
        return F

    def demos(self, rng: np.random.Generator, n: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
        """``n`` bowed minimum-jerk demonstrations from near :attr:`start`."""
        starts = self.start + rng.uniform(-0.01, 0.01, size=(n, 2))
        return min_jerk_demos(starts, self.goal, 2.0, 200, rng, bow=self.bow, noise=0.003)

    def objective(self, plant: Any, via_points: np.ndarray) -> Objective:
        """Eq. (4.62) of a population on ``plant``, an objective of the loop.

        Parameters
        ----------
        plant : PointMassPlant or PandaPlant
            Executes the policy (:mod:`hocil_learn.stiffness`).
        via_points : ndarray, shape (N_via, 2)
            m.

        Returns
        -------
        callable
            ``objective(policy, thetas) -> Evaluation`` with the costs' totals,
            the :class:`hocil_learn.stiffness.PlantRollout` and the
            :class:`hocil_learn.stiffness.CostTerms`.
        """

        def objective(policy: DSPolicy, thetas: np.ndarray) -> Evaluation:
            roll = plant.rollout(policy, thetas, self.start, self.dt, self.duration)
            terms = stiffness_cost(roll, self.goal, via_points)
            return Evaluation(terms.total, roll, terms)

        return objective

    def via_points(self, path: np.ndarray) -> np.ndarray:
        """Via-points offset sideways (to the left of the motion) from ``path`` (T, 2)."""
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        s /= s[-1]
        pts = []
        for f in self.via_fractions:
            i = int(np.searchsorted(s, f))
            i = min(max(i, 1), path.shape[0] - 1)
            tangent = path[i] - path[i - 1]
            tangent /= np.linalg.norm(tangent)
            normal = np.array([-tangent[1], tangent[0]])
            pts.append(path[i] + self.via_offset * normal)
        return np.asarray(pts)
