r"""Fuzzy adaptive sliding-mode control of a redundant arm in Cartesian space, thesis Sec. 3.2.3.

The building blocks of Eqs. (3.36)-(3.65), corrected where the printed
equations are inconsistent (each correction is stated where it is made):

* :func:`cartesian_dynamics` — the task-space model of Eq. (3.39) from
  Pinocchio (CRBA, ``nonLinearEffects``, the frame Jacobian and its time
  variation) for a *redundant* arm;
* :class:`FuzzyBasis` and :class:`FuzzyApproximator` — the fuzzy logic
  system of Eqs. (3.48)-(3.53) with Gaussian memberships, the normalised
  basis ``S(Z)``, the adaptive law of Eq. (3.55) (corrected) and the
  projection onto ``||Theta|| <= M_Theta`` of Eq. (3.52);
* :class:`FuzzySlidingModeController` — the sliding surface of Eq. (3.60)
  and the control law of Eqs. (3.63)/(3.65) with a boundary layer, mapped
  to joint torques with a null-space posture term;
* :class:`CartesianPDController` — the plain baseline (Cartesian PD plus
  gravity compensation) the scenario compares against.

Cartesian dynamics of a redundant arm (Eqs. 3.36-3.39, corrected)
-----------------------------------------------------------------
The joint-space model is Eq. (3.36), ``B(q) q_ddot + C q_dot + G = tau + tau_e``
(``h = C q_dot + G`` is Pinocchio's ``nonLinearEffects``). The task is the TCP
position, ``X in R^3`` (the thesis tracks X-Y-Z, Fig. 3.15), ``X_dot = J q_dot``
with ``J`` 3 x 7 (Eq. 3.37), so ``J^{-1}`` of Eqs. (3.38)/(3.39) does not
exist. We use the dynamically consistent generalised inverse
``J_bar = B^{-1} J^T B_x``, for which ``J^{-T} B J^{-1}`` becomes::

    B_x = (J B^{-1} J^T)^{-1}                       (3 x 3, kg)
    H_x = B_x (J B^{-1} h - J_dot q_dot)            (3,, N)
    F_e = J_bar^T tau_e                             (3,, N)

which reduce to the printed ``J^{-T} B J^{-1}`` and
``J^{-T}[C J^{-1} X_dot + G - B J^{-1} J_dot J^{-1} X_dot]`` when ``J`` is
square. With ``tau = J^T F + N^T tau_0`` and the null-space projector
``N^T = I - J^T J_bar^T`` (``J B^{-1} N^T = 0``), the TCP obeys
Eq. (3.39), ``B_x X_ddot + H_x - F_e = F``, whatever ``tau_0`` is. An
external force ``F_ext`` at the TCP gives ``tau_e = J^T F_ext`` and
``F_e = F_ext``.

Control law (Eqs. 3.58-3.65, corrected)
---------------------------------------
With ``e = X - X_d`` and the sliding variable ``S = e_dot + alpha e``
(Eq. 3.60; ``alpha = diag(alpha_i) > 0``, 1/s), the force is::

    F = H_x + B_x (X_ddot_d - alpha e_dot - K sat(S / phi) - h_hat)    (bracket in m/s^2)

* Eq. (3.63) writes the switching term as ``-sgn(S)`` and then calls its
  gain ``alpha = diag{k_i}``, reusing the surface's symbol; Eq. (3.65)
  drops the gain altogether. The consistent term is ``-K sgn(S)`` with
  ``K = diag(k_i)`` (m/s^2), which is what Eq. (3.64) uses.
* ``sgn`` is replaced by the saturation ``sat(S_i / phi_i)`` (boundary
  layer of width ``phi_i``, m/s) to avoid chattering; ``phi = 0`` gives
  the printed ``sgn``.
* ``h_hat = Theta^T S(Z)`` is the fuzzy estimate of the lumped uncertainty
  in acceleration units (below). Eqs. (3.56)/(3.57) add it as a force
  ``F_h = -J^T Theta S(Z)``, which is a joint torque, not a force; here it
  enters the commanded acceleration, so the adaptive law needs no model
  inverse.

The closed loop is ``S_dot = -K sat(S / phi) + h - h_hat`` with the lumped
uncertainty ``h = B_x^{-1} F_e + (model error)`` (m/s^2); with an exact
model ``h = B_x^{-1} F_e``, the ``g(z_1) delta`` of Eq. (3.59).

*Switching gain.* Eq. (3.64) bounds ``S^T B_x^{-1} delta`` by
``sum |S_i| alpha_B xi_i``, which does not follow from ``||B_x^{-1}|| <=
alpha_B`` and ``|delta_i| <= xi_i`` (the matrix mixes the axes). Correctly,
``|(B_x^{-1} delta)_i| <= alpha_B ||xi||_2``, so the condition is
``k_i > alpha_B ||xi||_2`` without compensation, and ``k_i > sup |h_i -
h_hat_i|`` in general. The scenario reports both sides.

*Boundary layer and steady-state error.* Outside the layer, with ``k_i >
r_i = sup |h_i - h_hat_i|``, ``d|S_i|/dt <= -(k_i - r_i)``: the layer is
reached in finite time and never left. Inside it, ``S_i`` obeys
``S_i_dot = -(k_i / phi_i) S_i + (h_i - h_hat_i)``, so ultimately
``|S_i| <= phi_i r_i / k_i < phi_i``, and ``e_i_dot = -alpha_i e_i + S_i``
gives the steady-state bound ``|e_i| <= phi_i r_i / (k_i alpha_i) <
phi_i / alpha_i`` (:meth:`SlidingModeGains.error_bound`). The fuzzy term
shrinks ``r_i``; that is where it reduces the error.

Fuzzy approximation and adaptive law (Eqs. 3.48-3.55, corrected)
-----------------------------------------------------------------
Rule ``l`` (Eq. 3.48) has a centre ``c_l in R^n`` and the product of
Gaussian memberships ``prod_j exp(-(Z_j - c_lj)^2 / (2 sigma_j^2))``
(Eq. 3.49); the basis ``S_l(Z)`` is that product normalised over the rules,
so ``sum_l S_l = 1`` and ``h_hat = Theta^T S(Z)``, ``Theta in R^{p x 3}``.
The input is ``Z = (e, e_dot) in R^6`` (m, m/s), the Cartesian error and
its rate; the rules are the grid of the per-input centres
(:meth:`FuzzyBasis.grid`).

Eq. (3.55), ``Theta_dot = lambda E varpi S(Z)``, multiplies an n x n gain,
the 3-vector position error and "the last column of a symmetric positive
definite matrix" (``varpi in R^2``): the dimensions do not match, and the
``E^T P b`` term of the state-space design it comes from is what the
sliding variable already is. With the Lyapunov function

``V = 1/2 S^T S + 1/2 tr(Theta_tilde^T Theta_tilde) / gamma``,
``Theta_tilde = Theta - Theta*`` (Eq. 3.61 plus the parameter error),

and ``h = Theta*^T S(Z) + eps`` (Eq. 3.53),
``V_dot = -S^T K sat(S / phi) + S^T eps - S(Z)^T Theta_tilde S
+ tr(Theta_tilde^T Theta_dot) / gamma``, so the adaptive law

``Theta_dot = gamma S(Z) S^T``    (p x 3; gamma > 0, 1/m)

cancels the parameter term and leaves ``V_dot = -S^T K sat(S / phi) + S^T
eps``, negative outside the layer when ``k_i > eps_i^+`` (Eq. 3.54). It is
integrated by an Euler step followed by the Euclidean projection onto the
ball ``||Theta||_F <= M_Theta`` of Eq. (3.52) (rescaling when outside);
the ball is convex and contains ``Theta*`` when ``M_Theta >= ||Theta*||``, so
the projection never increases ``||Theta_tilde||`` and the argument
survives, while ``Theta`` stays bounded although the law adapts inside the
boundary layer (no dead zone).

*Adaptation inside the boundary layer only* (our addition). The law runs
only while ``|S_i| <= phi_i`` on every axis, and ``Z`` is clipped to the
box spanned by the rule centres (:meth:`FuzzyBasis.__call__`). Near
``Z = 0`` the normalised basis is nearly constant, so the fuzzy term acts
as an integral action on ``S`` of rate ``gamma ||S(Z)||^2`` (1/s^2): that is
how it removes a slowly varying disturbance that is not a function of
``Z``. During a reaching phase (``S`` outside the layer, e.g. after an
initial offset) that integral would wind up by ``gamma ||S(Z)||^2`` times
the integral of ``S``, of the order of the initial error, and throw ``S``
back out of the layer (with the scenario's gains a 20 mm start offset
does, without the two measures here). Freezing
``Theta`` outside the layer is the usual conditional-integration
anti-windup; there the proof of reaching only needs ``k_i > sup |h_i -
h_hat_i|`` with ``h_hat`` frozen and bounded by ``M_Theta ||S(Z)||``.
Without the clipping an input far from every centre would make the
basis one-hot, ``||S(Z)||^2 = 1``, and multiply the integral rate by
``1 / ||S(0)||^2`` (680 for the scenario's 729 rules; with the clipping the
rate varies by a factor 1.7 at most over the box).

Torque map and null space
-------------------------
``tau = J^T F + N^T (h + tau_0)`` with
``tau_0 = -K_n (q - q_rest) - D_n q_dot`` (posture stiffness N m/rad and
damping N m s/rad). ``J^T H_x`` compensates only the part of ``h`` that
``J^T`` reaches (``J^T J_bar^T h``); ``N^T h`` adds the rest, so the four
null-space degrees of freedom of the 7-DOF arm do not fall under gravity,
and the posture term damps their motion without disturbing the TCP
(``J B^{-1} N^T = 0``). Orientation is not controlled (the thesis' task is
the position).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hocil.errors import ModelParameterError, SingularJacobianError

__all__ = [
    "CartesianPDController",
    "CartesianState",
    "ControlOutput",
    "FuzzyApproximator",
    "FuzzyBasis",
    "FuzzySlidingModeController",
    "NullSpacePosture",
    "SlidingModeGains",
    "cartesian_dynamics",
    "project_to_ball",
    "saturation",
]


def _vec3(
    value: float | Sequence[float] | np.ndarray, name: str, *, allow_zero: bool
) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.isfinite(arr).all() or (arr < 0).any() or (not allow_zero and (arr == 0).any()):
        need = ">= 0" if allow_zero else "> 0"
        raise ModelParameterError(f"{name} must be finite and {need} per axis, got {value!r}")
    return arr


# --------------------------------------------------------------- dynamics
@dataclass
class CartesianState:
    """Task-space model terms of Eq. (3.39) at one state, for the TCP position.

    Attributes
    ----------
    x, xd : ndarray, shape (3,)
        TCP position (m) and velocity (m/s).
    J : ndarray, shape (3, n)
        Position Jacobian (world-aligned), m/rad.
    Jdot_qd : ndarray, shape (3,)
        ``J_dot q_dot``, m/s^2.
    B : ndarray, shape (n, n)
        Joint-space inertia (CRBA), kg m^2.
    h : ndarray, shape (n,)
        ``C q_dot + G`` (``nonLinearEffects``), N m.
    Bx : ndarray, shape (3, 3)
        ``(J B^{-1} J^T)^{-1}``, kg.
    Hx : ndarray, shape (3,)
        ``B_x (J B^{-1} h - J_dot q_dot)``, N.
    Jbar : ndarray, shape (n, 3)
        Dynamically consistent inverse ``B^{-1} J^T B_x``.
    """

    x: np.ndarray
    xd: np.ndarray
    J: np.ndarray
    Jdot_qd: np.ndarray
    B: np.ndarray
    h: np.ndarray
    Bx: np.ndarray
    Hx: np.ndarray
    Jbar: np.ndarray

    def null_space_torque(self, tau0: np.ndarray) -> np.ndarray:
        """``N^T tau0 = tau0 - J^T J_bar^T tau0``, N m, shape (n,): no effect on the TCP."""
        return np.asarray(tau0 - self.J.T @ (self.Jbar.T @ tau0))


@functools.lru_cache(maxsize=8)
def _lower_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.tril_indices(n, -1)
    return rows, cols


def _inverse_spd3(a: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric 3 x 3 matrix by its adjugate; raises if not positive definite.

    Closed form on Python floats: numpy.linalg costs ~10 us per call on these
    sizes, more than all the Pinocchio calls of a control step together.
    """
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a.tolist()
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    # Sylvester's criterion: all leading principal minors positive.
    if not (a00 > 0.0 and a00 * a11 - a01 * a01 > 0.0 and det > 1e-12 * (a00 * a11 * a22)):
        raise SingularJacobianError(
            "J B^-1 J^T is not positive definite: the TCP Jacobian is singular"
        )
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]) / det


def cartesian_dynamics(
    model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray, v: np.ndarray
) -> CartesianState:
    """Task-space inertia and bias of the frame's origin, Eq. (3.39) for a redundant arm.

    See the module docstring for the formulas (``J^{-1}`` of the thesis
    replaced by the dynamically consistent inverse).

    Parameters
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The controller's model (``data`` is overwritten).
    frame_id : int
        Frame whose origin is the task point (the TCP).
    q, v : ndarray, shape (n,)
        Joint angles (rad) and rates (rad/s).

    Returns
    -------
    CartesianState

    Raises
    ------
    SingularJacobianError
        If ``J B^{-1} J^T`` is not positive definite (a kinematic singularity:
        its determinant below 1e-12 times the product of its diagonal).
    """
    lower = _lower_indices(model.nv)
    B = np.array(pin.crba(model, data, q))
    # CRBA fills the upper triangle only; computeMinverse may too.
    B[lower] = B.T[lower]
    Binv = np.array(pin.computeMinverse(model, data, q))
    Binv[lower] = Binv.T[lower]
    h = np.array(pin.nonLinearEffects(model, data, q, v))
    pin.computeJointJacobiansTimeVariation(model, data, q, v)
    pin.updateFramePlacement(model, data, frame_id)
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    dJ = pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    Binv_JT = Binv @ J.T
    Bx = _inverse_spd3(J @ Binv_JT)
    Jdot_qd = dJ @ v
    Hx = Bx @ (J @ (Binv @ h) - Jdot_qd)
    return CartesianState(
        x=np.array(data.oMf[frame_id].translation),
        xd=J @ v,
        J=np.array(J),
        Jdot_qd=np.asarray(Jdot_qd),
        B=B,
        h=h,
        Bx=Bx,
        Hx=np.asarray(Hx),
        Jbar=Binv_JT @ Bx,
    )


# ------------------------------------------------------------------ fuzzy
@dataclass
class FuzzyBasis:
    """Normalised Gaussian fuzzy basis ``S(Z)`` of Eq. (3.49).

    Parameters
    ----------
    centres : ndarray, shape (p, n)
        Rule centres ``c_l`` (Eq. 3.48), in the units of ``Z``.
    widths : ndarray, shape (n,)
        Membership widths ``sigma_j`` (> 0), same units.

    Raises
    ------
    ModelParameterError
        On a shape mismatch or a non-positive width.
    """

    centres: np.ndarray
    widths: np.ndarray

    def __post_init__(self) -> None:
        self.centres = np.atleast_2d(np.asarray(self.centres, dtype=float))
        n = self.centres.shape[1]
        self.widths = np.broadcast_to(np.asarray(self.widths, dtype=float), (n,)).copy()
        if self.centres.shape[0] < 1 or not np.isfinite(self.centres).all():
            raise ModelParameterError(
                f"FuzzyBasis.centres must be a finite (p, n) array with p >= 1, "
                f"got shape {self.centres.shape}"
            )
        if not (np.isfinite(self.widths).all() and (self.widths > 0).all()):
            raise ModelParameterError(
                f"FuzzyBasis.widths must be positive, got {self.widths.tolist()}"
            )
        self._inv2 = 0.5 / self.widths**2
        self._lo = self.centres.min(axis=0)
        self._hi = self.centres.max(axis=0)

    @classmethod
    def grid(cls, per_input: Sequence[Sequence[float]], widths: Sequence[float]) -> FuzzyBasis:
        """All combinations of per-input centres: ``prod_j len(per_input[j])`` rules.

        Parameters
        ----------
        per_input : sequence of sequences of float
            Membership centres of each input ``Z_j``.
        widths : sequence of float
            ``sigma_j`` of each input.
        """
        if not per_input or any(len(c) == 0 for c in per_input):
            raise ModelParameterError("FuzzyBasis.grid needs at least one centre per input")
        centres = np.array(list(itertools.product(*[[float(v) for v in c] for c in per_input])))
        return cls(centres, np.asarray(widths, dtype=float))

    @property
    def n_rules(self) -> int:
        """Number of rules, p."""
        return int(self.centres.shape[0])

    @property
    def n_inputs(self) -> int:
        """Input dimension, n."""
        return int(self.centres.shape[1])

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """``S(Z)``, shape (p,), non-negative and summing to 1.

        An input outside the rule base (its universe of discourse, the box
        spanned by the centres) is clipped to it, so the outermost rules fire
        and the basis never degenerates to a single rule: ``||S(Z)||^2``, the
        adaptation's effective rate, then varies only as much as it does
        inside the box. The rule strengths are normalised in log space (the
        largest subtracted first).
        """
        z = np.asarray(z, dtype=float)
        if z.shape != (self.n_inputs,):
            raise ValueError(f"fuzzy input has shape {z.shape}, expected ({self.n_inputs},)")
        d = self.centres - np.minimum(np.maximum(z, self._lo), self._hi)
        log_w = -(d * d) @ self._inv2
        w = np.exp(log_w - log_w.max())
        return np.asarray(w / w.sum())


def project_to_ball(theta: np.ndarray, radius: float) -> np.ndarray:
    """Euclidean projection onto ``{Theta : ||Theta||_F <= radius}`` (Eq. 3.52)."""
    norm = float(np.linalg.norm(theta))
    if norm <= radius:
        return theta
    return np.asarray(theta * (radius / norm))


@dataclass
class FuzzyApproximator:
    """Adaptive fuzzy estimate ``h_hat = Theta^T S(Z)`` with the corrected law of Eq. (3.55).

    Parameters
    ----------
    basis : FuzzyBasis
        ``S(Z)``.
    rate : float
        Adaptation gain ``gamma`` (> 0), 1/m: ``Theta_dot = gamma S(Z) S^T``
        (``S`` the sliding variable, m/s; ``Theta`` in m/s^2).
    bound : float
        ``M_Theta`` of Eq. (3.52), m/s^2 (> 0). It must exceed
        ``||Theta*||_F``; for a disturbance that is (nearly) the same in
        every rule, ``||Theta*||_F ~ sqrt(p) sup ||h||``.
    n_outputs : int
        Dimension of ``h`` (3 for the TCP position).

    Attributes
    ----------
    theta : ndarray, shape (p, n_outputs)
        Current weights, m/s^2 (start at 0: no prior knowledge).
    """

    basis: FuzzyBasis
    rate: float
    bound: float
    n_outputs: int = 3
    theta: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        for name in ("rate", "bound"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ModelParameterError(
                    f"FuzzyApproximator.{name} must be positive, got {value!r}"
                )
        self.reset()

    def reset(self) -> None:
        """Weights back to 0."""
        self.theta = np.zeros((self.basis.n_rules, self.n_outputs))

    def estimate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h_hat, S(Z))``: the estimate (shape (n_outputs,)) and the basis (shape (p,))."""
        s_z = self.basis(z)
        return s_z @ self.theta, s_z

    def update(self, s_z: np.ndarray, sliding: np.ndarray, dt: float) -> None:
        """One Euler step of ``Theta_dot = gamma S(Z) S^T``, projected onto the ball.

        Parameters
        ----------
        s_z : ndarray, shape (p,)
            The basis at this step.
        sliding : ndarray, shape (n_outputs,)
            Sliding variable ``S``, m/s.
        dt : float
            Step, s.
        """
        step = (self.rate * dt) * np.outer(s_z, sliding)
        self.theta = project_to_ball(self.theta + step, self.bound)


# ------------------------------------------------------------------ control
def saturation(s: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """``sat(S_i / phi_i)`` per axis; ``sgn(S_i)`` where ``phi_i = 0``."""
    out = np.sign(s)
    layer = phi > 0
    out[layer] = np.clip(s[layer] / phi[layer], -1.0, 1.0)
    return out


@dataclass
class SlidingModeGains:
    """Gains of the sliding surface and the switching term (Eqs. 3.60, 3.63-3.65).

    Scalars apply to every axis.

    Parameters
    ----------
    alpha : float or ndarray, shape (3,)
        Surface slope ``alpha_i`` (> 0), 1/s.
    k : float or ndarray, shape (3,)
        Switching gain ``k_i`` (> 0), m/s^2; must exceed the residual
        uncertainty (Eq. 3.64, corrected: ``alpha_B ||xi||`` without the
        fuzzy term).
    phi : float or ndarray, shape (3,)
        Boundary-layer width ``phi_i`` (>= 0), m/s; 0 is the printed
        ``sgn(S)``.
    """

    alpha: np.ndarray | float = 10.0
    k: np.ndarray | float = 15.0
    phi: np.ndarray | float = 0.05

    def __post_init__(self) -> None:
        self.alpha = _vec3(self.alpha, "SlidingModeGains.alpha", allow_zero=False)
        self.k = _vec3(self.k, "SlidingModeGains.k", allow_zero=False)
        self.phi = _vec3(self.phi, "SlidingModeGains.phi", allow_zero=True)

    def error_bound(self, residual: np.ndarray | float | None = None) -> np.ndarray:
        """Steady-state bound on ``|e_i|``, m: ``phi r / (k alpha)``, or ``phi / alpha``.

        Parameters
        ----------
        residual : float or ndarray, shape (3,), optional
            Bound ``r_i`` on ``|h_i - h_hat_i|``, m/s^2 (must be below
            ``k_i``). Without it, the guaranteed ``phi / alpha`` (valid for
            any ``r_i < k_i``).
        """
        phi, k, alpha = np.asarray(self.phi), np.asarray(self.k), np.asarray(self.alpha)
        if residual is None:
            return np.asarray(phi / alpha)
        r = np.broadcast_to(np.asarray(residual, dtype=float), (3,))
        return np.asarray(phi * np.minimum(r / k, 1.0) / alpha)


@dataclass
class NullSpacePosture:
    """Posture term ``tau_0 = -K_n (q - q_rest) - D_n q_dot``, applied through ``N^T``.

    Parameters
    ----------
    q_rest : ndarray, shape (n,)
        Rest posture, rad.
    stiffness : float
        ``K_n`` (>= 0), N m/rad.
    damping : float
        ``D_n`` (>= 0), N m s/rad.
    """

    q_rest: np.ndarray
    stiffness: float = 5.0
    damping: float = 2.0

    def __post_init__(self) -> None:
        self.q_rest = np.asarray(self.q_rest, dtype=float).copy()
        if self.q_rest.ndim != 1 or not np.isfinite(self.q_rest).all():
            raise ModelParameterError(
                f"NullSpacePosture.q_rest must be a finite vector, got {self.q_rest!r}"
            )
        for name in ("stiffness", "damping"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ModelParameterError(f"NullSpacePosture.{name} must be >= 0, got {value!r}")

    def torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``tau_0``, N m, shape (n,)."""
        return np.asarray(-self.stiffness * (q - self.q_rest) - self.damping * v)


@dataclass
class ControlOutput:
    """One control step.

    Attributes
    ----------
    tau : ndarray, shape (n,)
        Joint torques, N m (before actuator limits).
    error : ndarray, shape (3,)
        ``e = X - X_d``, m.
    error_rate : ndarray, shape (3,)
        ``e_dot``, m/s.
    sliding : ndarray, shape (3,)
        ``S = e_dot + alpha e``, m/s (zero for the PD baseline).
    h_hat : ndarray, shape (3,)
        Fuzzy estimate, m/s^2 (zero without it).
    force : ndarray, shape (3,)
        Cartesian force ``F``, N.
    theta_norm : float
        ``||Theta||_F``, m/s^2 (0 without the fuzzy term).
    task_inertia : ndarray, shape (3, 3)
        ``B_x`` of the controller's model at this state, kg.
    """

    tau: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    sliding: np.ndarray
    h_hat: np.ndarray
    force: np.ndarray
    theta_norm: float
    task_inertia: np.ndarray


class FuzzySlidingModeController:
    """Sliding-mode control with optional fuzzy compensation, Eqs. (3.60)-(3.65) corrected.

    See the module docstring for the law, the corrections and the bounds.

    Parameters
    ----------
    model : pinocchio.Model
        The controller's (nominal) model; it may differ from the plant.
    frame_id : int
        TCP frame.
    gains : SlidingModeGains
        ``alpha``, ``K``, ``phi``.
    posture : NullSpacePosture
        Null-space term.
    fuzzy : FuzzyApproximator, optional
        The compensation; None is the same SMC without it.
    """

    def __init__(
        self,
        model: pin.Model,
        frame_id: int,
        gains: SlidingModeGains,
        posture: NullSpacePosture,
        fuzzy: FuzzyApproximator | None = None,
    ) -> None:
        if posture.q_rest.shape != (model.nv,):
            raise ModelParameterError(
                f"NullSpacePosture.q_rest has shape {posture.q_rest.shape}, expected ({model.nv},)"
            )
        if fuzzy is not None and not (np.asarray(gains.phi) > 0).all():
            raise ModelParameterError(
                "the fuzzy term adapts inside the boundary layer only; it needs phi > 0 "
                f"on every axis, got phi = {np.asarray(gains.phi).tolist()}"
            )
        if fuzzy is not None and (fuzzy.basis.n_inputs != 6 or fuzzy.n_outputs != 3):
            raise ModelParameterError(
                "the fuzzy system's input is Z = (e, e_dot) (6 inputs) and its output h (3); "
                f"got {fuzzy.basis.n_inputs} inputs and {fuzzy.n_outputs} outputs"
            )
        self.model = model
        self.data = model.createData()
        self.frame_id = frame_id
        self.gains = gains
        self.posture = posture
        self.fuzzy = fuzzy
        self._alpha = np.asarray(gains.alpha)
        self._k = np.asarray(gains.k)
        self._phi = np.asarray(gains.phi)

    def reset(self) -> None:
        """Forget the adapted weights."""
        if self.fuzzy is not None:
            self.fuzzy.reset()

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        x_d: np.ndarray,
        xd_d: np.ndarray,
        xdd_d: np.ndarray,
        dt: float,
    ) -> ControlOutput:
        """Torques for the state ``(q, v)`` and the reference sample; adapts ``Theta``.

        Parameters
        ----------
        q, v : ndarray, shape (n,)
            Measured joint angles (rad) and rates (rad/s).
        x_d, xd_d, xdd_d : ndarray, shape (3,)
            Reference position (m), velocity (m/s), acceleration (m/s^2).
        dt : float
            Control period, s (the adaptive law's Euler step).

        Returns
        -------
        ControlOutput
        """
        cs = cartesian_dynamics(self.model, self.data, self.frame_id, q, v)
        e = cs.x - x_d
        e_dot = cs.xd - xd_d
        s = e_dot + self._alpha * e
        if self.fuzzy is not None:
            h_hat, s_z = self.fuzzy.estimate(np.concatenate([e, e_dot]))
        else:
            h_hat, s_z = np.zeros(3), None
        acc = xdd_d - self._alpha * e_dot - self._k * saturation(s, self._phi) - h_hat
        force = cs.Hx + cs.Bx @ acc
        tau = cs.J.T @ force + cs.null_space_torque(cs.h + self.posture.torque(q, v))
        theta_norm = 0.0
        if self.fuzzy is not None and s_z is not None:
            if (np.abs(s) <= self._phi).all():
                self.fuzzy.update(s_z, s, dt)
            theta_norm = float(np.linalg.norm(self.fuzzy.theta))
        return ControlOutput(tau, e, e_dot, s, h_hat, force, theta_norm, cs.Bx)


class CartesianPDController:
    """Baseline: Cartesian PD with gravity compensation, ``tau = J^T F + G + N^T tau_0``.

    ``F = -K_p e - K_d e_dot + B_x X_ddot_d`` (N): no Coriolis or inertia
    model, no disturbance estimate, so it shows what the model-based SMC
    adds. ``G(q)`` is Pinocchio's generalised gravity.

    Parameters
    ----------
    model : pinocchio.Model
        Nominal model.
    frame_id : int
        TCP frame.
    kp : float
        Stiffness, N/m (> 0).
    kd : float
        Damping, N s/m (> 0).
    posture : NullSpacePosture
        Null-space term.
    """

    def __init__(
        self,
        model: pin.Model,
        frame_id: int,
        kp: float,
        kd: float,
        posture: NullSpacePosture,
    ) -> None:
        for name, value in (("kp", kp), ("kd", kd)):
            if not (math.isfinite(value) and value > 0):
                raise ModelParameterError(
                    f"CartesianPDController.{name} must be positive, got {value!r}"
                )
        self.model = model
        self.data = model.createData()
        self.frame_id = frame_id
        self.kp = float(kp)
        self.kd = float(kd)
        self.posture = posture

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        x_d: np.ndarray,
        xd_d: np.ndarray,
        xdd_d: np.ndarray,
        dt: float,
    ) -> ControlOutput:
        """Torques for the state and reference (see :meth:`FuzzySlidingModeController.step`)."""
        cs = cartesian_dynamics(self.model, self.data, self.frame_id, q, v)
        e = cs.x - x_d
        e_dot = cs.xd - xd_d
        force = -self.kp * e - self.kd * e_dot + cs.Bx @ xdd_d
        gravity = np.array(pin.computeGeneralizedGravity(self.model, self.data, q))
        tau = cs.J.T @ force + gravity
        tau = tau + cs.null_space_torque(self.posture.torque(q, v))
        zero = np.zeros(3)
        return ControlOutput(tau, e, e_dot, zero, zero, force, 0.0, cs.Bx)
