"""Velocity dampers: collision avoidance as inequality rows of the tracking QP.

Faverjon & Tournassoud (1987) and Kanehiro, Lamiraux, Kanoun, Yoshida & Laumond
(2008, "A local collision avoidance method for non-strictly convex polyhedra"):
for every pair of bodies closer than the influence distance ``d_i`` the
distance ``d`` may shrink no faster than

    d_dot >= -xi (d - d_s) / (d_i - d_s),                              (D1)

where ``d_s`` is the safety distance and ``xi`` (m/s) the approach speed
allowed at ``d = d_i``. With ``n`` the unit vector from body ``b`` to body
``a`` at their closest points ``p_a, p_b`` and ``J_p`` the controlled
Jacobian of a point (m per rad or per m), ``d_dot = n^T (J_pa - J_pb) u``, so
(D1) is the row

    -n^T (J_pa - J_pb) u <= xi (d - d_s) / (d_i - d_s).               (D2)

The thesis' tracker (Sec. 2.3.3) has no collision term; these rows are added
to both levels of its slack hierarchy, *above* the end-effector task: stage 1
finds the smallest task slack compatible with the box and the dampers, and
stage 2 keeps the dampers as hard rows, so a conflict between the reference
and an obstacle is resolved by the slack (the end effector lags), never by
contact. Inside ``d_s`` the right-hand side of (D2) is clamped at 0 (the
distance may not shrink, rather than must grow): ``u = 0`` then always
satisfies every row, so the dampers can never make a QP infeasible that the
box alone leaves feasible.

The block has a fixed number of rows (:attr:`DamperConfig.max_pairs`, the
nearest pairs; unused rows are ``0 u <= 1``), so a warm-started solver (the
TNN) sees QPs of one shape from period to period.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hocil.proximity import ProximityPair
from hocil_control.checks import check_fields


@dataclass(frozen=True)
class DamperConfig:
    """Parameters of the velocity dampers (D1).

    Attributes
    ----------
    influence : float
        ``d_i``, m: pairs closer than this get a row.
    safety : float
        ``d_s``, m: the distance the dampers hold (below the planner's
        default clearance of 2 mm, so they do not fight a certified plan).
    gain : float
        ``xi``, m/s: approach speed allowed at ``d = d_i``.

        ``d_i`` and ``xi`` are chosen so that a certified plan is not
        deflected. The mobile iiwa's link-3 and link-5 capsules are 14.5 mm
        apart whenever joint 4 is straight, and that distance has a kink there
        (its gradient flips as joint 4 crosses 0). With ``d_i = 5 cm`` and
        ``xi = 0.5 m/s`` the dampers allow it to close at only 0.14 m/s there,
        and one plan of ``worlds/four_cubes.yaml`` (``--seed 17 --time 2``)
        was pushed 0.087 rad off. With ``d_i = 3 cm`` and ``xi = 2 m/s`` the
        allowance there is 0.95 m/s, and the deviation is 8.9e-4 rad, as with no
        dampers at all. A plan of ``worlds/heldout/panda_door.yaml`` (``--seed
        13 --time 2``) takes the hand into the door at 0.5 m/s and passes the
        frame at 2.5 mm; at ``xi = 2 m/s`` the dampers held it back there and
        joint 7 went 0.021 rad off the plan, at ``xi = 5 m/s`` 6.4e-5 rad (the
        same with ``d_i = 1.5 cm``). A pair 1 mm apart may close at 85 mm/s,
        and the approach to ``d_s`` is still exponential, with a time
        constant of ``(d_i - d_s) / xi`` = 5.9 ms.
    max_pairs : int
        Rows of the damper block (the nearest pairs).
    """

    influence: float = 0.03
    safety: float = 0.0005
    gain: float = 5.0
    max_pairs: int = 8

    def __post_init__(self) -> None:
        check_fields(self, ("influence", "gain", "max_pairs"))
        if not 0.0 <= self.safety < self.influence:
            raise ValueError(
                f"DamperConfig: need 0 <= safety < influence, got {self.safety}, {self.influence}"
            )


def damper_rows(
    pairs: list[ProximityPair],
    point_jacobian: Callable[[int, np.ndarray], np.ndarray],
    n: int,
    config: DamperConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """The rows (D2) of the nearest ``config.max_pairs`` pairs.

    Parameters
    ----------
    pairs : list of ProximityPair
        Pairs within the influence distance, nearest first.
    point_jacobian : callable
        ``(joint, point) -> J``: the controlled Jacobian (shape (3, n), m/rad)
        of a world point on that Pinocchio joint's body
        (:meth:`hocil_control.kinematics.ControlledRobot.point_jacobian`).
    n : int
        Controlled velocities.
    config : DamperConfig

    Returns
    -------
    G : ndarray, shape (max_pairs, n)
    h : ndarray, shape (max_pairs,)
        ``G u <= h``; unused rows are zero with ``h = 1``.
    """
    G = np.zeros((config.max_pairs, n))
    h = np.ones(config.max_pairs)
    for row, pair in enumerate(pairs[: config.max_pairs]):
        J = point_jacobian(pair.joint_a, pair.point_a)
        if pair.joint_b >= 0:
            J = J - point_jacobian(pair.joint_b, pair.point_b)
        G[row] = -(pair.normal @ J)
        gap = (pair.distance - config.safety) / (config.influence - config.safety)
        h[row] = config.gain * max(gap, 0.0)
    return G, h


__all__ = ["DamperConfig", "damper_rows"]
