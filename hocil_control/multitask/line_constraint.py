"""A link that must pass through a fixed point: the RCM and OCC constraints.

Both constraints of the thesis have the same geometry. A straight link runs
from point ``a`` to point ``b`` (frames of the robot), and a fixed point ``p``
in the world must stay on the line through them:

* RCM, Eqs. (2.33)–(2.35): the surgical tool from joint ``m-1`` (``a``) to the
  tool tip (``b``) passes through the incision ``p = r_rcm``;
* OCC, Eqs. (2.16)–(2.17): the second-to-last link of the swab robot, from
  ``l_{n-2}`` (``a``) to ``l_{n-1}`` (``b``), passes through the oral cavity
  centre ``p = l_occ``.

The error is Eq. (2.34)/(2.17)::

    E = (p - a) x (b - a) / L,        L = ||b - a||

so ``||E||`` is the distance (m) from ``p`` to the line, and ``E`` is zero
exactly when the link's line passes through ``p``. The thesis divides by the
link length without saying whether it varies; for a rigid link it does not,
but the derivative below is exact either way (it includes ``dL/dt``), so the
same code serves links whose end points are on different bodies.

Time derivative (the Jacobian of Eq. 2.18/2.37), with ``c = b - a``,
``u = (p - a) x c`` and ``J_a``, ``J_b`` the (3, n) linear Jacobians of the end
points in the world frame::

    du/dt = c x a_dot + (p - a) x (b_dot - a_dot)
          = ([c]x J_a + [p - a]x (J_b - J_a)) q_dot
    dL/dt = c^T (J_b - J_a) q_dot / L
    J_E   = (du/dq) / L - u (dL/dq) / L^2

Note that ``E = 0`` also holds when ``p`` lies on the extension of the link
beyond its ends; :attr:`LineConstraintValue.along` (0 at ``a``, 1 at ``b``)
tells the two apart, and scenarios check that it stays inside ``(0, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hocil.errors import ModelParameterError


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross on two 3-vectors costs 60-260 us on this machine (argument
    # handling), up to a fifth of a RAMIS control period; this form costs 4 us.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v]x`` with ``[v]x w = v x w``, shape (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class LineConstraintValue:
    """The constraint at one configuration.

    Attributes
    ----------
    error : ndarray, shape (3,)
        ``E`` of Eq. (2.34)/(2.17), m.
    jacobian : ndarray, shape (3, n)
        ``dE/dq`` (Eq. 2.37/2.18), m per unit of each joint coordinate.
    distance : float
        ``||E||``, the distance from the point to the link's line, m.
    along : float
        Position of the foot of the perpendicular along the link: 0 at ``a``,
        1 at ``b``.
    a, b : ndarray, shape (3,)
        World positions of the link's end points, m.
    """

    error: np.ndarray
    jacobian: np.ndarray
    distance: float
    along: float
    a: np.ndarray
    b: np.ndarray


def point_line_error(
    a: np.ndarray, b: np.ndarray, point: np.ndarray, J_a: np.ndarray, J_b: np.ndarray
) -> LineConstraintValue:
    """Error and Jacobian of "the line through ``a`` and ``b`` passes through ``point``".

    Parameters
    ----------
    a, b : ndarray, shape (3,)
        End points of the link, m.
    point : ndarray, shape (3,)
        The fixed point (RCM or OCC), m.
    J_a, J_b : ndarray, shape (3, n)
        Linear Jacobians of ``a`` and ``b`` in the world frame.

    Raises
    ------
    ModelParameterError
        If ``a`` and ``b`` coincide (the link has no direction).
    """
    c = b - a
    length = float(np.linalg.norm(c))
    if length < 1e-9:
        raise ModelParameterError(f"the constrained link has zero length ({length:.3g} m)")
    r = point - a
    u = _cross(r, c)
    dc = J_b - J_a
    du = skew(c) @ J_a + skew(r) @ dc
    dlength = c @ dc / length
    error = u / length
    jacobian = du / length - np.outer(u, dlength) / length**2
    return LineConstraintValue(
        error=error,
        jacobian=jacobian,
        distance=float(np.linalg.norm(error)),
        along=float(r @ c / length**2),
        a=a,
        b=b,
    )


class LinkThroughPoint:
    """RCM/OCC constraint between two frames of a Pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model
        The robot.
    frame_a, frame_b : str
        Frames at the link's start (``r_{m-1}``, ``l_{n-2}``) and end
        (``r_m``, ``l_{n-1}``).
    point : array_like, shape (3,)
        The fixed point in the world frame, m.

    Raises
    ------
    KeyError
        If a frame does not exist in the model.
    """

    def __init__(self, model: pin.Model, frame_a: str, frame_b: str, point: np.ndarray) -> None:
        for name in (frame_a, frame_b):
            if not model.existFrame(name):
                raise KeyError(f"frame {name!r} is not in the model {model.name!r}")
        self.model = model
        self.data = model.createData()
        self.frame_a = model.getFrameId(frame_a)
        self.frame_b = model.getFrameId(frame_b)
        self.point = np.asarray(point, dtype=float).reshape(3)

    def evaluate(self, q: np.ndarray) -> LineConstraintValue:
        """The constraint at configuration ``q`` (shape (nq,))."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J_a = pin.getFrameJacobian(self.model, self.data, self.frame_a, frame)[:3]
        J_b = pin.getFrameJacobian(self.model, self.data, self.frame_b, frame)[:3]
        a = self.data.oMf[self.frame_a].translation.copy()
        b = self.data.oMf[self.frame_b].translation.copy()
        return point_line_error(a, b, self.point, J_a, J_b)
