"""Kinematics, OCC constraint and the OP-swab QP of the 9-DOF RFC robot.

Thesis Sec. 2.1.4, Eqs. (2.8)–(2.32).

Kinematics (Eqs. 2.8, 2.16)
---------------------------
The configuration is ``q = (q_1..q_6, s, alpha, P)`` (:mod:`hocil_control.robots.rfc_swab`):
Pinocchio computes the rigid part, and the MPA (:mod:`hocil_control.multitask.mpa`)
adds its pressure-driven tip offset ``p(P)`` in the MPA base frame ``(o, R)``::

    l_n = o(q_1..8) + R(q_1..8) p(P)
    J   = [J_o - [R p]x J_omega,  R dp/dP]          shape (3, 9)

where ``J_o`` and ``J_omega`` are the linear and angular Jacobians of the
MPA base frame (LOCAL_WORLD_ALIGNED). The pressure column is in m/kPa.

OCC constraint (Eqs. 2.16–2.18) and a correction
------------------------------------------------
The second-to-last link L_{n-1} is the rod from ``l_{n-2}`` (the servo
output) to ``l_{n-1}`` (the MPA base); its line must pass through the oral
cavity centre ``l_occ``. ``E_occ`` of Eq. (2.17) and its Jacobian come from
:func:`hocil_control.multitask.line_constraint.point_line_error`.

``E_occ`` is perpendicular to the link by construction
(``E = (l_occ - l_{n-2}) x c / L`` with ``c = l_{n-1} - l_{n-2}``), so
``c^T E = 0`` for every ``q`` and, differentiating, ``c^T J_occ = -E^T dc/dq``,
which vanishes on the constraint (``E = 0``). The 3-row ``J_occ`` of
Eq. (2.18) therefore has rank 2 where it matters: the equality
``J_occ q_dot = v_occ`` of Eqs. (2.19)/(2.23) has a redundant row, the KKT
matrix ``B`` of Eq. (2.26) is singular and the multiplier ``xi_2`` is not
unique. We use the two components of ``E_occ`` in an orthonormal basis
``N`` (shape (3, 2)) of the plane perpendicular to the link::

    N^T J_occ q_dot = -k2 N^T E_occ

which loses nothing (``E_occ = N N^T E_occ``) and still gives
``d/dt ||E_occ||^2 = -2 k2 ||E_occ||^2``: ``E^T E_dot = E^T N N^T E_dot``
because ``E`` has no component along the link. ``N`` is taken from the stage
frame, which does not turn with the servo, so it varies smoothly and the
neural solvers' warm-started ``xi_2`` stays meaningful between periods.
Hence ``m_occ = 2`` and the neural state has ``N = n + 3 + 2 = 14``
components, not the ``n + 2m = 15`` of Eq. (2.26).

Feedback (Eqs. 2.20–2.21), corrected
------------------------------------
``v_d = -k1 (f_n(q) - l_nd) + l_dot_nd`` (Eq. 2.20). Eq. (2.21) prints
``v_occ = -k2 (l_occ)``, the *point*; the feedback must act on the *error*,
``v_occ = -k2 E_occ`` (then ``E_dot = -k2 E``, which is what the sentence
before Eq. 2.20 asks for: "the position error ... converge to zero").

Objective and constraints (Eqs. 2.9–2.15, 2.19, 2.22–2.23)
----------------------------------------------------------
The joint limits are merged into one velocity box (Eq. 2.12) by
:func:`hocil_control.limits.merged_velocity_bounds` (``sigma`` of Eq. 2.11).
The objective is Eq. (2.22)::

    F = eps0/2 ||q_dot||_W^2 + eps1/2 ||J q_dot - v_d||^2 + eps2/2 ||J_o q_dot - v_o||^2

with ``W = I`` as in the thesis (Eq. 2.13 calls it ``W``, the text after
Eq. 2.15 ``M``; the same matrix), and Eq. (2.23) keeps the equalities
``J q_dot = v_d``, ``J_o q_dot = v_o`` *and* these penalties. On the feasible
set both penalties vanish, so the solution of Eq. (2.23) is that of
Eq. (2.19) with ``W = eps0 I``: the penalties change the Hessian
``H = eps0 W + eps1 J^T J + eps2 J_o^T J_o`` (and thereby the neural
networks' dynamics), not the answer. When the box makes the equalities
infeasible (a large initial error with ``k1 = 10``), Eq. (2.23) has no
solution; :meth:`OpSwabQPBuilder.qp` with ``soft=True`` is then Eq. (2.22)
alone, whose weights set the priorities as the thesis intends, and the
controller falls back to it with an exact solver
(:class:`hocil_control.multitask.controller.QPController`). The terms are the
task objects :class:`~hocil_control.tasks.VelocityTask` (``eps1``, the tip),
:class:`~hocil_control.tasks.LineConstraintTask` (``eps2``, the OCC),
:class:`~hocil_control.tasks.JointRegularization` (``eps0``, ``W``) and
:class:`~hocil_control.tasks.JointVelocityBounds`, stacked by
:func:`hocil_control.qp.build_qp` (:meth:`OpSwabQPBuilder.tasks`).

Neural form (Eqs. 2.24–2.26), sign convention
---------------------------------------------
Stationarity of the Lagrangian (2.24) in ``q_dot`` and in ``xi`` gives,
with ``A = [J; J_o]`` (5 x 9), ``b = [v_d; v_o]`` and
``g = eps1 J^T v_d + eps2 J_o^T v_o``::

    [ H  -A^T ] [q_dot]   [g]
    [ A    0  ] [ xi  ] = [b],     rho^- <= q_dot <= rho^+,  xi free

This is ``B l = P`` of Eq. (2.26) with the ``xi`` rows negated: the rows
``dL/dxi = b - A q_dot = 0`` are the same equations, but only this sign
makes ``W + W^T = diag(2H, 0)`` positive semidefinite, i.e. ``W`` monotone,
which the projection networks (Eq. 2.31) need to converge (with the
symmetric ``B`` of the literal Eq. 2.25 the multipliers follow a gradient
*descent* on ``L`` and diverge). With the box it is the variational
inequality whose natural residual is ``||z - P_Omega(z - (W z - l))||``:
:func:`hocil_control.kkt.kkt_system` of :meth:`OpSwabQPBuilder.qp`, the one
KKT function through which every neural solver reaches every QP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hocil.errors import ModelParameterError
from hocil_control.checks import check_fields, check_number
from hocil_control.limits import merged_velocity_bounds
from hocil_control.multitask.controller import QPController, TipReference
from hocil_control.multitask.line_constraint import LineConstraintValue, point_line_error, skew
from hocil_control.multitask.mpa import MPAModel, MPAParameters
from hocil_control.qp import QuadraticProgram, Task, VelocityBounds, build_qp, joint_layout
from hocil_control.robots.rfc_swab import (
    JOINT_NAMES,
    MPA_BASE_FRAME,
    ROD_START_FRAME,
    RfcSwabRobot,
    build_rfc_swab,
)
from hocil_control.solvers import ReferenceSolver
from hocil_control.tasks import (
    Constraint,
    JointRegularization,
    JointVelocityBounds,
    LineConstraintTask,
    VelocityTask,
)

#: Number of coordinates of the RFC robot.
N_JOINTS = 9
#: Rows of the tip task (position only, Eq. 2.20).
M_TASK = 3
#: Rows of the OCC task after the projection of the module docstring.
M_OCC = 2


@dataclass(frozen=True)
class OpSwabWeights:
    """Weights of Eq. (2.22) (thesis Sec. 2.1.5: 0.1, 10, 10).

    Attributes
    ----------
    eps0 : float
        Joint-velocity regularisation.
    eps1 : float
        Tip-velocity penalty.
    eps2 : float
        OCC-velocity penalty.
    joint_weights : tuple of float or None
        Diagonal of ``W`` relative to ``eps0`` (None: ``W = I``, the thesis).
    """

    eps0: float = 0.1
    eps1: float = 10.0
    eps2: float = 10.0
    joint_weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        check_fields(self, ("eps0", "eps1", "eps2"), error=ModelParameterError)
        if self.joint_weights is not None:
            if len(self.joint_weights) != N_JOINTS:
                raise ModelParameterError(
                    f"OpSwabWeights.joint_weights must have {N_JOINTS} entries, "
                    f"got {len(self.joint_weights)}"
                )
            for i, w in enumerate(self.joint_weights):
                check_number(f"OpSwabWeights.joint_weights[{i}]", w, error=ModelParameterError)


@dataclass(frozen=True)
class OpSwabGains:
    """Feedback gains of Eqs. (2.20)–(2.21) and the limit gain of Eq. (2.11).

    Attributes
    ----------
    k1 : float
        Tip position feedback, 1/s (thesis: 10).
    k2 : float
        OCC error feedback, 1/s (thesis: 10).
    sigma : float
        ``sigma`` of Eq. (2.11), 1/s; the thesis gives no value. With the
        control period ``dt``, ``sigma dt <= 1`` keeps a joint from stepping
        over its position limit in one period.
    """

    k1: float = 10.0
    k2: float = 10.0
    sigma: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self, ("k1", "k2", "sigma"), error=ModelParameterError)


@dataclass
class SwabState:
    """Kinematic quantities of the RFC robot at one configuration.

    Attributes
    ----------
    q : ndarray, shape (9,)
        Configuration (rad, m, kPa).
    tip : ndarray, shape (3,)
        Swab tip ``l_n = f_n(q)``, world frame, m.
    tip_jacobian : ndarray, shape (3, 9)
        ``d l_n / d q`` (Eq. 2.8), the last column in m/kPa.
    occ : LineConstraintValue
        ``E_occ`` of Eq. (2.17) with its 3-row Jacobian (shape (3, 9)) and
        the rod's end points ``a = l_{n-2}``, ``b = l_{n-1}``.
    occ_basis : ndarray, shape (3, 2)
        Orthonormal basis ``N`` of the plane perpendicular to the rod.
    mpa_rotation : ndarray, shape (3, 3)
        World orientation of the MPA base frame.
    """

    q: np.ndarray
    tip: np.ndarray
    tip_jacobian: np.ndarray
    occ: LineConstraintValue
    occ_basis: np.ndarray
    mpa_rotation: np.ndarray

    @property
    def occ_error(self) -> np.ndarray:
        """``N^T E_occ``, shape (2,), m."""
        return self.occ_basis.T @ self.occ.error

    @property
    def occ_jacobian(self) -> np.ndarray:
        """``N^T J_occ``, shape (2, 9)."""
        return self.occ_basis.T @ self.occ.jacobian


class SwabKinematics:
    """Forward kinematics of the 9-DOF RFC robot with the OCC constraint.

    Parameters
    ----------
    occ_point : array_like, shape (3,)
        ``l_occ``, the oral cavity centre in the world frame, m.
    robot : RfcSwabRobot, optional
        The rigid part (built with the default dimensions if omitted).
    mpa : MPAModel, optional
        The MPA (thesis parameters if omitted).

    Attributes
    ----------
    lower, upper : ndarray, shape (9,)
        Position limits (rad, m, kPa), Eq. (2.9).
    velocity : ndarray, shape (9,)
        Symmetric speed limits (rad/s, m/s, kPa/s), Eq. (2.10).
    joint_names : tuple of str
        The nine coordinates.
    """

    def __init__(
        self,
        occ_point: np.ndarray,
        robot: RfcSwabRobot | None = None,
        mpa: MPAModel | None = None,
    ) -> None:
        self.robot = robot or build_rfc_swab()
        self.mpa = mpa or MPAModel()
        point = np.asarray(occ_point, dtype=float).reshape(-1)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ModelParameterError(
                f"SwabKinematics.occ_point must be 3 finite numbers, got {occ_point}"
            )
        self.occ_point = point
        self.model = self.robot.model
        self.data = self.model.createData()
        self._rod_start = self.model.getFrameId(ROD_START_FRAME)
        self._mpa_base = self.model.getFrameId(MPA_BASE_FRAME)
        self._stage = self.model.getFrameId("swab_stage")
        mp: MPAParameters = self.mpa.params
        self.lower = np.append(self.robot.lower, mp.pressure_min)
        self.upper = np.append(self.robot.upper, mp.pressure_max)
        self.velocity = np.append(self.robot.velocity, mp.pressure_rate_limit)
        self.joint_names = JOINT_NAMES
        self.n = N_JOINTS

    def _check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (N_JOINTS,):
            raise ModelParameterError(
                f"configuration must have {N_JOINTS} entries, got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ModelParameterError(f"configuration contains NaN or inf: {q}")
        return q

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Swab tip ``f_n(q)``, shape (3,), m."""
        q = self._check(q)
        pin.framesForwardKinematics(self.model, self.data, q[:8])
        base = self.data.oMf[self._mpa_base]
        return np.asarray(base.translation + base.rotation @ self.mpa.tip(q[8]).position)

    def rod_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``l_{n-2}`` and ``l_{n-1}``, the rod's end points, shape (3,) each, m."""
        q = self._check(q)
        pin.framesForwardKinematics(self.model, self.data, q[:8])
        return (
            self.data.oMf[self._rod_start].translation.copy(),
            self.data.oMf[self._mpa_base].translation.copy(),
        )

    def evaluate(self, q: np.ndarray) -> SwabState:
        """Tip, tip Jacobian, OCC error and Jacobian at ``q`` (shape (9,))."""
        q = self._check(q)
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q[:8])
        pin.updateFramePlacements(model, data)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J_base = pin.getFrameJacobian(model, data, self._mpa_base, frame)
        J_start = pin.getFrameJacobian(model, data, self._rod_start, frame)
        base = data.oMf[self._mpa_base]
        rotation = np.array(base.rotation)
        tip = self.mpa.tip(q[8])
        offset = rotation @ tip.position
        J = np.zeros((3, N_JOINTS))
        J[:, :8] = J_base[:3] - skew(offset) @ J_base[3:]
        J[:, 8] = rotation @ tip.dposition_dpressure
        J_a = np.zeros((3, N_JOINTS))
        J_b = np.zeros((3, N_JOINTS))
        J_a[:, :8] = J_start[:3]
        J_b[:, :8] = J_base[:3]
        a = data.oMf[self._rod_start].translation.copy()
        b = base.translation.copy()
        occ = point_line_error(a, b, self.occ_point, J_a, J_b)
        return SwabState(
            q=q.copy(),
            tip=np.asarray(base.translation + offset),
            tip_jacobian=J,
            occ=occ,
            occ_basis=_perpendicular_basis(b - a, np.array(data.oMf[self._stage].rotation)),
            mpa_rotation=rotation,
        )


def _perpendicular_basis(direction: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Orthonormal (3, 2) basis of the plane perpendicular to ``direction``.

    Built from the first two axes of ``frame`` (the stage frame, whose ``z``
    is the rod) by Gram–Schmidt, so that it varies smoothly with ``q``.
    """
    u = direction / math.sqrt(direction @ direction)
    e1 = frame[:, 0] - u * (u @ frame[:, 0])
    e1 /= math.sqrt(e1 @ e1)
    # u x e1, written out: np.cross costs more than the rest of this function.
    e2 = np.array(
        [u[1] * e1[2] - u[2] * e1[1], u[2] * e1[0] - u[0] * e1[2], u[0] * e1[1] - u[1] * e1[0]]
    )
    return np.column_stack([e1, e2])


@dataclass
class OpSwabProblem:
    """Data of one control period's OP-swab QP (Eqs. 2.19–2.23).

    Attributes
    ----------
    jacobian : ndarray, shape (3, 9)
        Tip Jacobian ``J``.
    desired_velocity : ndarray, shape (3,)
        ``v_d`` of Eq. (2.20), m/s.
    occ_jacobian : ndarray, shape (2, 9)
        ``N^T J_occ`` (module docstring).
    occ_velocity : ndarray, shape (2,)
        ``v_occ = -k2 N^T E_occ`` (Eq. 2.21 corrected), m/s.
    bounds : VelocityBounds
        ``rho^-``, ``rho^+`` of Eq. (2.12), shape (9,) each.
    state : SwabState
        The kinematics the problem was evaluated at.
    """

    jacobian: np.ndarray
    desired_velocity: np.ndarray
    occ_jacobian: np.ndarray
    occ_velocity: np.ndarray
    bounds: VelocityBounds
    state: SwabState

    @property
    def constraint_matrix(self) -> np.ndarray:
        """``A = [J; N^T J_occ]``, shape (5, 9)."""
        return np.vstack([self.jacobian, self.occ_jacobian])

    @property
    def constraint_target(self) -> np.ndarray:
        """``b = [v_d; v_occ]``, shape (5,)."""
        return np.concatenate([self.desired_velocity, self.occ_velocity])


class OpSwabQPBuilder:
    """Builds the OP-swab QP from task objects (the OP-swab controller's formulation).

    The :class:`~hocil_control.multitask.controller.Formulation` of the
    OP-swab robot; its KKT system (Eqs. 2.24–2.26) is
    :func:`hocil_control.kkt.kkt_system` of :meth:`qp`.

    Parameters
    ----------
    kinematics : SwabKinematics
        Provides limits and joint names.
    weights : OpSwabWeights, optional
        ``eps0, eps1, eps2`` (thesis values by default).
    gains : OpSwabGains, optional
        ``k1, k2, sigma`` (thesis values; ``sigma`` ours).
    """

    def __init__(
        self,
        kinematics: SwabKinematics,
        weights: OpSwabWeights | None = None,
        gains: OpSwabGains | None = None,
    ) -> None:
        self.kinematics = kinematics
        self.weights = weights or OpSwabWeights()
        self.gains = gains or OpSwabGains()
        w = self.weights
        self._joint_weights = None if w.joint_weights is None else np.array(w.joint_weights)
        self.layout = joint_layout(tuple(kinematics.joint_names), N_JOINTS)

    def problem(
        self, state: SwabState, target: np.ndarray, target_velocity: np.ndarray
    ) -> OpSwabProblem:
        """Feedback velocities (Eqs. 2.20–2.21) and merged bounds (Eq. 2.12) at ``state``.

        Parameters
        ----------
        state : SwabState
            Kinematics at the current configuration.
        target, target_velocity : ndarray, shape (3,)
            ``l_nd`` (m) and ``l_dot_nd`` (m/s).
        """
        g = self.gains
        v_d = -g.k1 * (state.tip - target) + target_velocity
        occ_jacobian, v_occ = LineConstraintTask.rows(state.occ, state.occ_basis, g.k2)
        kin = self.kinematics
        bounds = merged_velocity_bounds(state.q, kin.lower, kin.upper, kin.velocity, g.sigma)
        return OpSwabProblem(state.tip_jacobian, v_d, occ_jacobian, v_occ, bounds, state)

    def evaluate(self, q: np.ndarray, reference: TipReference) -> OpSwabProblem:
        """The problem at the configuration ``q`` (shape (9,)) for the tip reference."""
        return self.problem(self.kinematics.evaluate(q), reference.position, reference.velocity)

    def bounds(self, problem: OpSwabProblem) -> VelocityBounds:
        """The period's merged bounds."""
        return problem.bounds

    def initial_guess(self, problem: OpSwabProblem) -> None:
        """The networks start from rest."""
        return None

    def tasks(self, problem: OpSwabProblem, soft: bool = False) -> list[Task]:
        """The tip and OCC tasks of Eq. (2.22), the regularisation and the box.

        Eq. (2.23) (hard) keeps the equalities ``J q_dot = v_d`` and
        ``N^T J_occ q_dot = v_occ`` with their penalties; ``soft`` is
        Eq. (2.22) alone over the box.
        """
        w = self.weights
        constraint: Constraint = "none" if soft else "equality"
        return [
            VelocityTask(w.eps1, problem.jacobian, problem.desired_velocity, constraint),
            LineConstraintTask(w.eps2, problem.occ_jacobian, problem.occ_velocity, constraint),
            JointRegularization(w.eps0, joint_weights=self._joint_weights),
            JointVelocityBounds(problem.bounds),
        ]

    def qp(
        self, problem: OpSwabProblem, soft: bool = False, reduced: bool = False
    ) -> QuadraticProgram:
        """The QP of Eq. (2.23), or of Eq. (2.22) over the box (``soft``).

        ``reduced`` does not apply (no auxiliary variables).

        Returns
        -------
        QuadraticProgram
            Variables ``q_dot`` (shape (9,)); 5 equality rows unless ``soft``.
        """
        label = "op_swab_soft" if soft else "op_swab"
        return build_qp(self.layout, self.tasks(problem, soft), label)


@dataclass
class InitialConfiguration:
    """Result of :func:`solve_configuration`.

    Attributes
    ----------
    q : ndarray, shape (9,)
        Configuration.
    tip_error : float
        ``||f_n(q) - target||``, m.
    occ_error : float
        ``||E_occ||``, m.
    iterations : int
        Iterations used.
    """

    q: np.ndarray
    tip_error: float
    occ_error: float
    iterations: int


def solve_configuration(
    kinematics: SwabKinematics,
    target: np.ndarray,
    seed: np.ndarray,
    *,
    weights: OpSwabWeights | None = None,
    step: float = 0.05,
    tolerance: float = 1e-10,
    max_iterations: int = 2000,
) -> InitialConfiguration:
    """Place the tip at ``target`` with the rod through the OCC point (an IK by the same QP).

    Runs the reference controller on a constant target with a long period
    ``step``: each iteration is a bounded, OCC-constrained Gauss–Newton step
    (``k1 step = 0.5`` with the default gains), and the merged bounds keep
    every joint in its range.

    Parameters
    ----------
    kinematics : SwabKinematics
    target : ndarray, shape (3,)
        Tip position, m.
    seed : ndarray, shape (9,)
        Start configuration.
    weights : OpSwabWeights, optional
        Redundancy resolution (the controller's by default).
    step : float
        Pseudo time step, s.
    tolerance : float
        Stop when the tip and OCC errors are both below this, m.
    max_iterations : int
        Iteration cap.

    Returns
    -------
    InitialConfiguration
        The configuration and its remaining errors (check them: the target
        may be out of reach).
    """
    builder = OpSwabQPBuilder(kinematics, weights, OpSwabGains(sigma=min(10.0, 1.0 / step)))
    controller = QPController(builder, ReferenceSolver())
    q = np.clip(np.asarray(seed, dtype=float), kinematics.lower, kinematics.upper)
    reference = TipReference(np.asarray(target, dtype=float), np.zeros(3))
    tip_error = occ_error = math.inf
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        result = controller.step(q, reference)
        state = result.problem.state
        tip_error = float(np.linalg.norm(state.tip - reference.position))
        occ_error = state.occ.distance
        if tip_error < tolerance and occ_error < tolerance:
            break
        q = q + step * result.q_dot
    return InitialConfiguration(
        q=q, tip_error=tip_error, occ_error=occ_error, iterations=iterations
    )
