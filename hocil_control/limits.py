"""Joint position and velocity limits merged into one velocity bound, Eqs. (2.99)–(2.100)."""

from __future__ import annotations

import numpy as np

from hocil.errors import ControlConfigError
from hocil_control.qp import VelocityBounds


def merged_velocity_bounds(
    position: np.ndarray,
    position_lower: np.ndarray,
    position_upper: np.ndarray,
    velocity_limit: np.ndarray,
    beta: float,
) -> VelocityBounds:
    """Bounds on the joint velocities that respect both kinds of limit (Eq. 2.100).

    ``max(-v_max, beta (q_min - q)) <= q_dot <= min(v_max, beta (q_max - q))``.

    The position terms are clipped to ``[-v_max, v_max]`` so the box is never
    empty, even for a joint that starts outside its range: such a joint is
    then allowed (and, by the bound on the other side, pushed) to move back at
    up to its full speed. Joints with infinite position limits (the wheels)
    get their velocity limit only.

    Parameters
    ----------
    position : ndarray, shape (n,)
        Current joint positions, rad.
    position_lower, position_upper : ndarray, shape (n,)
        Position limits, rad (``-inf``/``inf`` for none).
    velocity_limit : ndarray, shape (n,)
        Symmetric velocity limits ``v_max > 0``, rad/s.
    beta : float
        Gain of the position term, 1/s. ``beta * dt <= 1`` guarantees that one
        control period of length ``dt`` cannot step over a position limit.

    Returns
    -------
    VelocityBounds
        Lower and upper bounds, shape (n,) each, with ``lower <= upper``.
    """
    if not beta > 0.0:
        raise ControlConfigError(f"beta must be positive, got {beta}")
    vmax = np.asarray(velocity_limit, dtype=float)
    # An infinite limit gives an infinite term (q is finite), which the clip
    # below turns into the velocity limit.
    to_lower = beta * (position_lower - position)
    to_upper = beta * (position_upper - position)
    lower = np.minimum(np.maximum(to_lower, -vmax), vmax)
    upper = np.maximum(np.minimum(to_upper, vmax), lower)
    return VelocityBounds(lower, upper)
