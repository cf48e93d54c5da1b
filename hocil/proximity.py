"""Near pairs of bodies: the contract between a collision checker and a controller.

A :class:`ProximitySensor` answers "which robot bodies are within ``influence``
metres of an obstacle or of another robot body, and where are their closest
points" for one configuration. The planning package's collision checker
implements it (:meth:`hocil_plan.collision.CollisionChecker.proximity`, with
coal's distance queries); the control package's velocity dampers
(:mod:`hocil_control.dampers`) consume it. Neither imports the other: the
composition root (:mod:`hocil.pipeline`) hands the one to the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class ProximityPair:
    """Two bodies closer than the influence distance, with their closest points.

    Attributes
    ----------
    distance : float
        Signed distance, m (negative: penetration depth).
    joint_a : int
        Pinocchio joint (of the robot's kinematic model) that carries body ``a``.
    point_a : ndarray, shape (3,)
        Closest point of ``a``, world frame, m.
    joint_b : int
        Joint carrying body ``b``, or ``-1`` for a static obstacle.
    point_b : ndarray, shape (3,)
        Closest point of ``b``, world frame, m.
    normal : ndarray, shape (3,)
        Unit vector from ``b`` towards ``a``: ``d_dot = normal . (v_a - v_b)``.
    names : tuple of str
        The two geometries' names (for reports).
    """

    distance: float
    joint_a: int
    point_a: np.ndarray
    joint_b: int
    point_b: np.ndarray
    normal: np.ndarray
    names: tuple[str, str]


class ProximitySensor(Protocol):
    """``near(q, influence)``: every checked pair closer than ``influence`` at ``q``."""

    def near(self, q: np.ndarray, influence: float) -> list[ProximityPair]:
        """The pairs within ``influence`` m at configuration ``q`` (shape (n_q,)), nearest first."""
        ...


__all__ = ["ProximityPair", "ProximitySensor"]
