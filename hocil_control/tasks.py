"""The tasks and constraints of the controllers' QPs, one small object each.

Every class here is a :class:`~hocil_control.qp.Task`: it returns its
contribution to one level of the hierarchy (objective, equality rows,
inequality rows, box) over a :class:`~hocil_control.qp.VariableLayout`, and
:func:`~hocil_control.qp.build_qp` stacks them. The three problems of the
thesis are built from them:

=======================  ====================================================
tracking, stage 1        :class:`SlackTask`, :class:`VelocityDampers`,
(Eqs. 2.119–2.120)       :class:`JointVelocityBounds`
tracking, stage 2        :class:`JointRegularization` (``c0``) or
(Eqs. 2.116, 2.121–2.123)  :class:`PlanFollowing` (``c_plan``),
                         :class:`VelocityTask` (``c1``, equality or band),
                         :class:`InfinityNorm` (``c2``), :class:`VelocityDampers`,
                         :class:`JointVelocityBounds`
RAMIS (Eqs. 2.54–2.56)   :class:`JointRegularization` (``h1``),
                         :class:`VelocityTask` (T1, ``h2``),
                         :class:`LineConstraintTask` (T2, the RCM, ``h3``),
                         :class:`InverseGramTask` (``h4``),
                         :class:`ManipulabilityTask` (T3, ``h0``),
                         :class:`JointVelocityBounds`
OP-swab (Eqs. 2.22–2.23)  :class:`VelocityTask` (``eps1``),
                         :class:`LineConstraintTask` (the OCC, ``eps2``),
                         :class:`JointRegularization` (``eps0``, ``W``),
                         :class:`JointVelocityBounds`
=======================  ====================================================

The joint velocities are the layout's block ``"qd"``; the infinity norm's
``varsigma`` is block ``"varsigma"`` (Eq. 2.114) and the RAMIS
reformulation's ``psi`` block ``"psi"`` (Eq. 2.52).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hocil_control.multitask.line_constraint import LineConstraintValue
from hocil_control.multitask.manipulability import vec
from hocil_control.qp import (
    Bounds,
    Equality,
    Inequality,
    Objective,
    Task,
    VariableLayout,
    VelocityBounds,
)

#: The joint-velocity block of every layout.
JOINTS = "qd"
#: The rows a :class:`VelocityTask` adds: its equality, its band, or none (a soft task).
Constraint = Literal["equality", "band", "none"]


def _joint_rows(layout: VariableLayout, jacobian: np.ndarray) -> np.ndarray:
    """``[J, 0]``: ``J`` (shape (m, n)) on the joint block of a (m, N) row block."""
    rows = np.zeros((jacobian.shape[0], layout.size))
    rows[:, layout.slices[JOINTS]] = jacobian
    return rows


@dataclass
class JointRegularization(Task):
    """``w/2 ||theta_dot - theta_dot_ref||_W^2`` on the joint velocities.

    Eq. (2.101) with ``W = c0 I`` (tracking), ``h1/2 |q_dot|^2`` of Eq. (2.54)
    (RAMIS) and ``eps0/2 ||q_dot||_W^2`` of Eq. (2.22) (OP-swab). With
    ``reference = None`` and ``joint_weights = None`` this is the thesis'
    term. A joint-space reference (the planned joint velocities with
    feedback, :meth:`hocil_control.tracker.Tracker.joint_velocity_reference`)
    only changes the linear cost: it resolves the redundancy towards the plan
    without touching the task constraint.

    Attributes
    ----------
    weight : float
        ``c0``, ``h1`` or ``eps0``.
    reference : ndarray, shape (n,), optional
        Preferred joint velocities, rad/s.
    joint_weights : ndarray, shape (n,), optional
        Diagonal of ``W`` relative to ``weight``.
    """

    weight: float
    reference: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    name = "joint_regularization"

    def objective(self, layout: VariableLayout) -> Objective:
        """The diagonal ``W`` of ``H`` and ``c = -W theta_dot_ref`` on the joint block."""
        w = self.weight if self.joint_weights is None else self.weight * self.joint_weights
        c = None if self.reference is None else -(w * self.reference)
        return Objective(w, c, layout.slices[JOINTS])


@dataclass
class PlanFollowing(JointRegularization):
    """``c_plan/2 ||theta_dot - theta_dot_ref||_W^2``: the joint-space task towards a plan.

    Not in the thesis. When the source certified a joint-space trajectory
    (the planner), ``theta_dot_ref = q_dot_ref + k (q_ref - q)``
    (:meth:`hocil_control.tracker.Tracker.joint_velocity_reference`) and this
    replaces the ``c0`` regularisation of Eq. (2.101) in stage 2. It sits
    below the end-effector task (the task is stage 2's constraint, this its
    objective) and its weight ``c_plan`` dominates the infinity norm's
    ``c2``: a plan's joint velocities are then kept, where the thesis'
    objective would shave the largest of them and let the redundant joints
    drift off the certified configurations (see
    :class:`~hocil_control.tracking_qp.TrackingWeights`).
    """

    name = "plan_following"


@dataclass
class VelocityDampers(Task):
    """Collision-avoidance rows ``G theta_dot <= h`` (:mod:`hocil_control.dampers`, (D2)).

    Attributes
    ----------
    G : ndarray, shape (k, n)
        Rows on the joint velocities.
    h : ndarray, shape (k,)
        Right-hand sides, m/s.
    """

    G: np.ndarray
    h: np.ndarray
    name = "velocity_dampers"

    def inequality(self, layout: VariableLayout) -> Inequality:
        """The rows on the joint block."""
        return Inequality(_joint_rows(layout, self.G), self.h)


@dataclass
class VelocityTask(Task):
    """A task velocity ``J theta_dot = v``: its penalty and, optionally, its constraint.

    The penalty ``w/2 ||J theta_dot - v||^2`` is Eq. (2.104) (``c1``, the
    end effector), Eq. (2.54) (``h2``, the tool tip) and Eq. (2.22)
    (``eps1``, the swab tip). ``constraint`` adds the rows of the task:

    * ``"equality"``: ``Lambda x = v`` (Eqs. 2.112/2.117, 2.56, 2.23);
    * ``"band"``: ``|Lambda x - v| <= band``, the stage-2 band of the slack
      hierarchy (:mod:`hocil_control.tracking_qp`), two inequality rows per
      task row, ``[Lambda; -Lambda]``;
    * ``"none"``: the penalty only (a soft task).

    Attributes
    ----------
    weight : float
        Penalty weight (0: constraint only).
    jacobian : ndarray, shape (m, n)
        ``J``, m/rad.
    target : ndarray, shape (m,)
        ``v``, m/s.
    constraint : str
        ``"equality"``, ``"band"`` or ``"none"``.
    band : float
        Half-width of the band, m/s.
    gram : ndarray, shape (n, n), optional
        ``J^T J`` when the caller already has it (shared by both tracking stages).
    """

    weight: float
    jacobian: np.ndarray
    target: np.ndarray
    constraint: Constraint = "equality"
    band: float = 0.0
    gram: np.ndarray | None = None
    name = "velocity"

    def objective(self, layout: VariableLayout) -> Objective | None:
        """``w J^T J`` and ``-w J^T v`` on the joint block (None without a penalty)."""
        if self.weight == 0.0:
            return None
        J, w = self.jacobian, self.weight
        gram = J.T @ J if self.gram is None else self.gram
        c = self.target @ J
        if w != 1.0:  # 1 * x is x: stage 1 skips two products every period
            gram, c = w * gram, w * c
        return Objective(gram, -c, layout.slices[JOINTS])

    def equality(self, layout: VariableLayout) -> Equality | None:
        """The rows ``[J, 0] x = v`` when the constraint is an equality."""
        if self.constraint != "equality":
            return None
        return Equality(_joint_rows(layout, self.jacobian), self.target.copy())

    def inequality(self, layout: VariableLayout) -> Inequality | None:
        """The band ``[Lambda; -Lambda] x <= [v + band; -(v - band)]``."""
        if self.constraint != "band":
            return None
        rows = _joint_rows(layout, self.jacobian)
        return Inequality(
            np.vstack([rows, -rows]),
            np.concatenate([self.target + self.band, -(self.target - self.band)]),
        )


class SlackTask(VelocityTask):
    """Stage 1 of the slack hierarchy, Eqs. (2.119)–(2.120), with ``w`` eliminated.

    ``min ||w||^2`` s.t. ``Lambda x + w = v_d`` is the bounded least squares
    ``1/2 ||J theta_dot - v_d||^2`` over the box; its Hessian ``J^T J`` is
    only positive semidefinite (build the level with ``singular=True``), but
    ``w = v_d - J theta_dot`` is unique.

    Parameters
    ----------
    jacobian : ndarray, shape (m, n)
        ``J``, m/rad.
    target : ndarray, shape (m,)
        ``v_d``, m/s.
    gram : ndarray, shape (n, n), optional
        ``J^T J``, if known.
    """

    name = "slack"

    def __init__(
        self, jacobian: np.ndarray, target: np.ndarray, gram: np.ndarray | None = None
    ) -> None:
        super().__init__(1.0, jacobian, target, "none", 0.0, gram)


@dataclass
class LineConstraintTask(VelocityTask):
    """A link through a point: the RCM (Eqs. 2.34–2.37) or the OCC (Eqs. 2.16–2.18).

    The error ``E`` of :func:`~hocil_control.multitask.line_constraint.point_line_error`
    is normal to the link, so its 3-row Jacobian has rank 2 on the
    constraint; the task is written in an orthonormal basis ``B`` (shape
    (3, 2)) of the plane normal to the link, ``B^T J_E q_dot = -k B^T E``,
    which keeps the closed loop's ``d|E|^2/dt = -2 k |E|^2`` and the rows
    independent (module docstrings of :mod:`hocil_control.multitask.ramis`
    and :mod:`hocil_control.multitask.op_swab`). Build it with
    :meth:`from_error`.
    """

    name = "line_constraint"

    @staticmethod
    def rows(
        value: LineConstraintValue, basis: np.ndarray, gain: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``B^T J_E`` (shape (2, m)) and ``-gain B^T E`` (shape (2,), m/s)."""
        return basis.T @ value.jacobian, -gain * (basis.T @ value.error)

    @classmethod
    def from_error(
        cls,
        value: LineConstraintValue,
        basis: np.ndarray,
        gain: float,
        weight: float,
        constraint: Constraint = "equality",
    ) -> LineConstraintTask:
        """The task ``B^T J_E q_dot = -gain B^T E`` with penalty ``weight`` (h3, eps2)."""
        jacobian, target = cls.rows(value, basis, gain)
        return cls(weight, jacobian, target, constraint)


@dataclass
class InfinityNorm(Task):
    """``c2/2 varsigma^2`` with ``varsigma >= |theta_dot_i|`` (Eqs. 2.106–2.110, 2.118).

    ``E = [[I, -1], [-I, -1]]`` (Eq. 2.110), shape (2n, n + 1), in the rows
    ``E x <= 0``. ``varsigma`` is bounded by ``[0, max_i |bound_i|]``: it
    never needs to exceed the largest admissible ``|theta_dot_i|``, so the
    bound keeps ``E x <= 0`` from restricting ``theta_dot`` (Eq. 2.115).

    Attributes
    ----------
    weight : float
        ``c2``.
    joint_bounds : VelocityBounds
        The merged joint-velocity bounds (for the bound on ``varsigma``).
    """

    weight: float
    joint_bounds: VelocityBounds
    name = "infinity_norm"
    block = "varsigma"

    def objective(self, layout: VariableLayout) -> Objective:
        """``c2`` on ``varsigma``."""
        return Objective(self.weight, None, layout.slices[self.block])

    def inequality(self, layout: VariableLayout) -> Inequality:
        """``E x <= 0`` (a fresh copy of the cached ``E``)."""
        joints = layout.slices[JOINTS]
        E, zeros = self.constraint(joints.stop - joints.start)
        return Inequality(E, zeros)

    def bounds(self, layout: VariableLayout) -> Bounds:
        """``0 <= varsigma <= max(-min lower, max upper)``."""
        top = max(-float(self.joint_bounds.lower.min()), float(self.joint_bounds.upper.max()))
        return Bounds(0.0, top, layout.slices[self.block])

    @staticmethod
    def constraint(n: int) -> tuple[np.ndarray, np.ndarray]:
        """``E`` (shape (2n, n + 1)) and ``0`` (shape (2n,)) of Eq. (2.118), read-only."""
        return _infinity_rows(n)


@functools.cache
def _infinity_rows(n: int) -> tuple[np.ndarray, np.ndarray]:
    E = np.zeros((2 * n, n + 1))
    E[:n, :n] = np.eye(n)
    E[n:, :n] = -np.eye(n)
    E[:, n] = -1.0
    E.flags.writeable = False
    zeros = np.zeros(2 * n)
    zeros.flags.writeable = False
    return E, zeros


@dataclass
class ManipulabilityTask(Task):
    """T3: ``-h0 q_dot^T D psi`` (Eq. 2.54), ``D = J_T diamond h`` of shape (m, n^2).

    At ``psi = vec((J J^T)^-1)`` it equals ``-h0 mu_dot / mu`` (Eq. 2.50), so
    the QP trades ``h1/2 |q_dot|^2`` for manipulability growth: with both
    task equalities active its stationary point adds the drift
    ``(h0/h1) D psi = (h0/h1) grad(mu)/mu`` in the tasks' null space. The
    term is the symmetric bilinear block ``-h0 D`` / ``-h0 D^T`` of ``P``.
    """

    weight: float
    diamond: np.ndarray
    name = "manipulability"

    def objective(self, layout: VariableLayout) -> Objective:
        """The off-diagonal blocks over the whole layout (joints and ``psi``)."""
        H = np.zeros((layout.size, layout.size))
        qd, psi = layout.slices[JOINTS], layout.slices["psi"]
        H[qd, psi] = -self.weight * self.diamond
        H[psi, qd] = -self.weight * self.diamond.T
        return Objective(H, np.zeros(layout.size))


@dataclass
class InverseGramTask(Task):
    """``h4/2 |K psi - vec(I_n)|^2`` (Eq. 2.55) and ``K psi = vec(I_n)`` (Eq. 2.52).

    ``kron`` = ``K = I_n kron J_T J_T^T``, shape (n^2, n^2); the constraint
    makes ``psi = vec((J_T J_T^T)^-1)``.
    """

    weight: float
    kron: np.ndarray
    name = "inverse_gram"

    def _identity(self) -> np.ndarray:
        n = round(float(np.sqrt(self.kron.shape[0])))
        return vec(np.eye(n))

    def objective(self, layout: VariableLayout) -> Objective:
        """``h4 K^2`` and ``-h4 K vec(I)`` on ``psi`` (``K`` is symmetric)."""
        K = self.kron
        return Objective(
            self.weight * (K @ K), -(self.weight * (K @ self._identity())), layout.slices["psi"]
        )

    def equality(self, layout: VariableLayout) -> Equality:
        """Rows ``[0, K] x = vec(I_n)``."""
        rows = np.zeros((self.kron.shape[0], layout.size))
        rows[:, layout.slices["psi"]] = self.kron
        return Equality(rows, self._identity())


@dataclass
class JointVelocityBounds(Task):
    """The merged joint position and velocity limits as a velocity box (Eqs. 2.100, 2.12)."""

    limits: VelocityBounds
    name = "joint_bounds"

    def bounds(self, layout: VariableLayout) -> Bounds:
        """``lower <= theta_dot <= upper``."""
        return Bounds(self.limits.lower, self.limits.upper, layout.slices[JOINTS])


__all__ = [
    "JOINTS",
    "Constraint",
    "InfinityNorm",
    "InverseGramTask",
    "JointRegularization",
    "JointVelocityBounds",
    "LineConstraintTask",
    "ManipulabilityTask",
    "SlackTask",
    "VelocityTask",
]
