"""Manipulability of a point of the robot and its derivatives (thesis Eqs. 2.38-2.52).

For the translational Jacobian ``J = J_T`` (shape (n, m), n = 3 task
coordinates, m joints) of the tracked point, the manipulability measure of
Eq. (2.38) is::

    mu = sqrt(det(J J^T))

Rate and gradient (Eqs. 2.45-2.50)
----------------------------------
With ``A = J J^T`` and ``d det(A) = det(A) tr(A^-1 dA)``, ``dA = dJ J^T + J dJ^T``
and ``tr(A^-1 J dJ^T) = tr(A^-1 dJ J^T)`` (transpose and cycle, A symmetric)::

    d(mu^2/2)/dt = det(A) tr(J_dot J^T A^-1)                     (2.45)
    mu_dot       = mu tr(J_dot J^T A^-1)                          (2.46)
                 = mu sum_i q_dot_i tr(h_i J^T A^-1),  h_i = dJ/dq_i   (2.47-2.48)
                 = mu sum_i q_dot_i vec(J h_i^T)^T vec(A^-1)      (2.49-2.50)

so ``d mu / dq_i = mu vec(J h_i^T)^T psi`` with ``psi = vec(A^-1)`` (Eq. 2.52's
variable). All three equations check out; ``tests/test_multitask_ramis.py``
compares the gradient with central differences of ``mu`` and ``mu_dot`` with
the finite difference of ``mu`` along a random ``q_dot``.

The diamond operator (Eq. 2.51)
-------------------------------
``J diamond h`` is the (m, n^2) matrix whose row i is
``d_i = vec^T(J h_i^T)``, so that ``mu_dot = mu q_dot^T (J diamond h) psi``.
The thesis writes it as ``[vec^T(h_1^T); ...; vec^T(h_m^T)] (I_n kron J^T)``.
With ``vec(a b c) = (c^T kron a) vec(b)`` (column-major vec),
``vec(J h_i^T) = vec(J h_i^T I_n) = (I_n kron J) vec(h_i^T)``, and transposing
gives ``d_i = vec^T(h_i^T) (I_n kron J^T)``: the Kronecker formula of
Eq. (2.51) is correct as printed (the shapes are (1, mn) (mn, n^2)).
:func:`diamond` uses the direct form ``J h_i^T``; :func:`diamond_kronecker`
evaluates the thesis' formula literally, and the tests check that they agree.

The identity used for the constraint of Eq. (2.52) is
``vec(I_n) = vec(A A^-1 I_n) = (I_n kron A) psi``.

Kinematic Hessian
-----------------
``h_i`` comes from Pinocchio's joint kinematic Hessian. Pinocchio returns it
for joints only, in the WORLD frame (the linear part is the velocity of the
point at the world origin), and with odd strides (``shared/NOTES.md``): after
``H.reshape(-1).reshape(H.shape, order="F")``, ``H[a, j, k] = dJ_W[a, j]/dq_k``.
For a point ``p`` fixed to that joint, ``J_p = J_v - [p]x J_w``, hence::

    dJ_p/dq_k = dJ_v/dq_k - [p]x dJ_w/dq_k - [J_p[:, k]]x J_w

which is what :func:`point_jacobian_hessian` returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hocil.errors import ModelParameterError, SingularJacobianError


def vec(matrix: np.ndarray) -> np.ndarray:
    """Column-major vectorisation ``vec(M)`` (the convention of Eqs. 2.49-2.52)."""
    return np.asarray(matrix).reshape(-1, order="F")


def manipulability(jacobian: np.ndarray) -> float:
    """``mu = sqrt(det(J J^T))`` of Eq. (2.38) for ``J`` of shape (n, m), n <= m.

    A (numerically) rank-deficient ``J`` gives 0.
    """
    det = float(np.linalg.det(jacobian @ jacobian.T))
    return float(np.sqrt(max(det, 0.0)))


def diamond(jacobian: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """``J diamond h`` of Eq. (2.51): row i is ``vec^T(J h_i^T)``.

    Parameters
    ----------
    jacobian : ndarray, shape (n, m)
        ``J``.
    hessian : ndarray, shape (n, m, m)
        ``H[a, j, i] = dJ[a, j]/dq_i``, so ``h_i = H[:, :, i]``.

    Returns
    -------
    ndarray, shape (m, n^2)
    """
    # product[i] = h_i J^T = (J h_i^T)^T, whose row-major flattening is the
    # column-major vec of J h_i^T.
    product = np.matmul(hessian.transpose(2, 0, 1), jacobian.T)
    return product.reshape(hessian.shape[2], -1)


def diamond_kronecker(jacobian: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """Eq. (2.51) evaluated literally: ``[vec^T(h_i^T)]_i (I_n kron J^T)``, shape (m, n^2).

    Slower than :func:`diamond`; it exists to check the thesis' formula.
    """
    n = jacobian.shape[0]
    rows = np.stack([vec(hessian[:, :, i].T) for i in range(hessian.shape[2])])
    return rows @ np.kron(np.eye(n), jacobian.T)


def point_jacobian_hessian(
    model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, linear Jacobian and its derivative for a frame's origin.

    Parameters
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The robot (every joint one coordinate, nq == nv == m).
    frame_id : int
        The frame whose origin is the tracked point.
    q : ndarray, shape (m,)
        Configuration, rad.

    Returns
    -------
    position : ndarray, shape (3,)
        World position of the point, m.
    jacobian : ndarray, shape (3, m)
        ``J_p`` in the world frame (LOCAL_WORLD_ALIGNED), m/rad.
    hessian : ndarray, shape (3, m, m)
        ``H[a, j, k] = dJ_p[a, j]/dq_k``, m/rad^2.
    """
    joint = model.frames[frame_id].parentJoint
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.computeJointKinematicHessians(model, data)
    raw = pin.getJointKinematicHessian(model, data, joint, pin.WORLD)
    # Pinocchio's tensor has Fortran layout behind C strides (NOTES.md).
    H = raw.reshape(-1).reshape(raw.shape, order="F")
    J_world = pin.getJointJacobian(model, data, joint, pin.WORLD)
    position = data.oMf[frame_id].translation.copy()
    J_w = J_world[3:]
    # cross(u, v)[a] = eps[a, b, c] u[b] v[c], as matrix products: numpy's
    # cross and einsum cost tens of microseconds on arrays this small.
    minus_skew_p = _LEVI_CIVITA @ position  # [a, b] = eps[a, b, c] p[c] = -[p]x[a, b]
    jacobian = J_world[:3] + minus_skew_p @ J_w
    m = jacobian.shape[1]
    hessian = H[:3] + (minus_skew_p @ H[3:].reshape(3, -1)).reshape(3, m, m)
    # - [J_p[:, k]]x J_w[:, j] = J_w[:, j] x J_p[:, k] = eps[a, b, c] J_w[b, j] J_p[c, k].
    by_k = (_LEVI_CIVITA.reshape(9, 3) @ jacobian).reshape(3, 3, m).transpose(2, 0, 1)
    hessian += np.matmul(by_k, J_w).transpose(1, 2, 0)
    return position, jacobian, hessian


_LEVI_CIVITA = np.zeros((3, 3, 3))
for _a, _b, _c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_a, _b, _c] = 1.0
    _LEVI_CIVITA[_a, _c, _b] = -1.0


@dataclass
class ManipulabilityValue:
    """Manipulability quantities at one configuration (Eqs. 2.38-2.52).

    Attributes
    ----------
    mu : float
        ``sqrt(det(J J^T))``, m^n.
    position : ndarray, shape (n,)
        The tracked point, m.
    jacobian : ndarray, shape (n, m)
        ``J_T``, m/rad.
    hessian : ndarray, shape (n, m, m)
        ``H[:, :, i] = h_i = dJ_T/dq_i``.
    gram : ndarray, shape (n, n)
        ``J J^T``.
    psi : ndarray, shape (n^2,)
        ``vec((J J^T)^-1)`` of Eq. (2.52).
    diamond : ndarray, shape (m, n^2)
        ``J diamond h`` of Eq. (2.51).
    kron : ndarray, shape (n^2, n^2)
        ``I_n kron J J^T``, so that ``kron psi = vec(I_n)``.
    gradient : ndarray, shape (m,)
        ``d mu / dq = mu (J diamond h) psi``.
    """

    mu: float
    position: np.ndarray
    jacobian: np.ndarray
    hessian: np.ndarray
    gram: np.ndarray
    psi: np.ndarray
    diamond: np.ndarray
    kron: np.ndarray
    gradient: np.ndarray

    def rate(self, q_dot: np.ndarray) -> float:
        """``mu_dot = mu q_dot^T (J diamond h) psi`` of Eq. (2.50), for ``q_dot`` (m,) rad/s."""
        return float(self.gradient @ q_dot)


def manipulability_from(
    position: np.ndarray, jacobian: np.ndarray, hessian: np.ndarray
) -> ManipulabilityValue:
    """All the quantities of :class:`ManipulabilityValue` from ``J`` and its Hessian.

    Raises
    ------
    SingularJacobianError
        If ``J J^T`` is singular (``mu`` is 0 and ``psi`` undefined).
    """
    n = jacobian.shape[0]
    gram = jacobian @ jacobian.T
    det = float(np.linalg.det(gram))
    if not det > 0.0:
        raise SingularJacobianError(
            f"J J^T is singular (det = {det:.3g}); the manipulability is zero"
        )
    psi = vec(np.linalg.inv(gram))
    d = diamond(jacobian, hessian)
    mu = float(np.sqrt(det))
    kron = np.zeros((n * n, n * n))
    for block in range(n):
        kron[block * n : (block + 1) * n, block * n : (block + 1) * n] = gram
    return ManipulabilityValue(
        mu=mu,
        position=position,
        jacobian=jacobian,
        hessian=hessian,
        gram=gram,
        psi=psi,
        diamond=d,
        kron=kron,
        gradient=mu * (d @ psi),
    )


class PointManipulability:
    """Manipulability of the translational Jacobian of one frame (the tool tip).

    Parameters
    ----------
    model : pinocchio.Model
        The robot (nq == nv).
    frame : str
        The tracked frame.

    Raises
    ------
    KeyError
        If the frame does not exist.
    ModelParameterError
        If the model has joints with more than one coordinate.
    """

    def __init__(self, model: pin.Model, frame: str) -> None:
        if not model.existFrame(frame):
            raise KeyError(f"frame {frame!r} is not in the model {model.name!r}")
        if model.nq != model.nv:
            raise ModelParameterError(f"model {model.name!r} has nq={model.nq} != nv={model.nv}")
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)

    def mu(self, q: np.ndarray) -> float:
        """``mu`` at ``q`` (shape (m,)), without the derivatives."""
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )[:3]
        return manipulability(J)

    def evaluate(self, q: np.ndarray) -> ManipulabilityValue:
        """All manipulability quantities at ``q`` (shape (m,))."""
        position, J, H = point_jacobian_hessian(
            self.model, self.data, self.frame_id, np.asarray(q, dtype=float)
        )
        return manipulability_from(position, J, H)
