"""Three-task control of a surgical arm: tool-tip tracking, RCM and manipulability.

Thesis Sec. 2.2.3, Eqs. (2.33)-(2.63). Per control period the robot must

* T1 track a tool-tip reference ``X_d(t)``: ``J_T q_dot = v_d``,
* T2 keep the tool's shaft through the incision: ``J_rcm q_dot = v_rcm``,
* T3 increase the manipulability ``mu = sqrt(det(J_T J_T^T))``,

inside the merged joint position/velocity limits. The feedback of Eq. (2.53)
closes the loop on the task errors::

    v_d   = -k1 (f1(q) - X_d) + X_d_dot
    v_rcm = -k2 (f2(q) - E_rcm_d) + E_rcm_d_dot = -k2 E_rcm(q)

(the desired RCM error and its rate are zero).

The RCM task has two rows, not three (correction)
-------------------------------------------------
``E_rcm = (r_rcm - r_{m-1}) x (r_m - r_{m-1}) / d`` (Eq. 2.34) is a cross
product with the shaft direction ``c``, so ``c^T E_rcm = 0`` identically: the
error lives in the plane normal to the shaft and ``J_rcm`` (3 x m) has rank 2
where ``E_rcm = 0`` (its third singular value is O(|E_rcm|) elsewhere). Used
as printed, the constraint ``J_rcm q_dot = v_rcm`` of Eq. (2.56) violates the
linear independence of the constraints (daqp reports the QP infeasible, and
``W`` of Eq. 2.59 is singular, which the VPRNN's Eq. 2.63 cannot invert), and
away from ``E_rcm = 0`` its third row imposes a spurious, ill-conditioned
condition on the last redundant degree of freedom. We therefore write the
RCM task in an orthonormal basis ``B`` (3 x 2) of the plane normal to the
shaft: ``B^T J_rcm q_dot = -k2 B^T E_rcm``. Since ``E_rcm = B B^T E_rcm``,
``d|E_rcm|^2/dt = 2 (B^T E)^T (B^T E_dot) = -2 k2 |E_rcm|^2`` on the constraint,
so the closed loop is still Eq. (2.53)'s exponential decay, for any choice
of ``B``. Consequently ``lambda2`` has 2 entries and ``N = m + 2n^2 + n + 2``
(30 for the 7-DOF arm) instead of the thesis' ``m + 2n^2 + 2n`` (31).

The three-task QP (Eqs. 2.54-2.56)
----------------------------------
Decision vector ``x = (q_dot, psi)`` (shape (m + n^2,)), with ``D = J_T diamond h``
(Eq. 2.51, shape (m, n^2)) and ``K = I_n kron J_T J_T^T`` (shape (n^2, n^2))::

    min  -h0 q_dot^T D psi + h1/2 |q_dot|^2 + h2/2 |J_T q_dot - v_d|^2
         + h3/2 |J_rcm q_dot - v_rcm|^2 + h4/2 |K psi - vec(I_n)|^2
    s.t. J_T q_dot = v_d,  B^T J_rcm q_dot = v_rcm,  K psi = vec(I_n),
         q_dot in Omega (merged joint limits)

i.e. ``P = [[h1 I + h2 J_T^T J_T + h3 J_rcm^T J_rcm, -h0 D], [-h0 D^T, h4 K^2]]``
and ``q = [-(h2 J_T^T v_d + h3 J_rcm^T v_rcm), -h4 K vec(I_n)]`` in the
convention ``1/2 x^T P x + q^T x``. Each term is a task object of
:mod:`hocil_control.tasks` (:class:`~hocil_control.tasks.JointRegularization`,
:class:`~hocil_control.tasks.VelocityTask`,
:class:`~hocil_control.tasks.LineConstraintTask`,
:class:`~hocil_control.tasks.InverseGramTask`,
:class:`~hocil_control.tasks.ManipulabilityTask`,
:class:`~hocil_control.tasks.JointVelocityBounds`;
:meth:`ThreeTaskBuilder.tasks`), and :func:`hocil_control.qp.build_qp`
stacks them, as it does the tracking QP's.

Convexity of the bilinear term. The thesis says the objective is convex
"to guarantee that the problem is convex". That holds only for small h0:
h0 sits only in the off-diagonal block, so with ``A11`` and ``A22 = h4 K^2``
the diagonal blocks (both positive definite when h1, h4 > 0 and J_T has full
rank) the Hessian is positive semidefinite iff
``h0 <= h0_max = 1 / || A11^-1/2 D A22^-1/2 ||_2`` (Schur complement), computed
by :meth:`ThreeTaskBuilder.convexity_bound`. With h4 = 0 no h0 > 0 is convex.
With the VPRNN row of Table 2.3 (h0 = 0.1, h1 = 10, h4 = 30) the bound is
17-19 on the scenario's poses (``h0_max_min`` in the scenario's metrics), so
the thesis' problem is strictly convex; the RNN row (h0 = h1 = 0.01, h4 = 1)
has a bound of about 0.15, also convex but with less margin. On
the feasible set ``psi = vec((J J^T)^-1)`` is fixed by ``K psi = vec(I_n)``,
so the QP restricted to it is strictly convex for every h0 and
:meth:`ThreeTaskBuilder.reduced_qp` (psi eliminated) has the same solution;
only the full Hessian, which daqp and the monotonicity of the neural
networks' ``W`` need, requires ``h0 <= h0_max``.

Strength of T3. On the feasible set the h2, h3 terms vanish and the QP's
manipulability term adds the drift ``(h0/h1) grad(mu)/mu`` projected into
the tasks' null space (one elbow self-motion; A7 does not move the tip). With
Table 2.3's ``h0/h1 = 0.01`` that drift is small: on the scenario the mean
``mu`` rises by about 1e-7 relative over h0 = 0, in the right direction and
proportional to h0 (``tests/test_multitask_ramis.py``).

Infeasible periods. The hard equalities of Eq. (2.56) have no solution when
the merged joint bounds cannot deliver ``v_d`` and ``v_rcm``; the thesis does
not say what happens then. With an exact solver the controller
(:class:`hocil_control.multitask.controller.QPController`) falls back to the
*soft* QP (:meth:`ThreeTaskBuilder.qp` with ``soft=True``): the task
equalities become penalties weighted 1e3 times h2 and h3, so the command is
the box-constrained least-squares task velocity, and the period is counted
as ``"soft"``. The online solvers (the networks, the TNN) keep solving the
hard problem; their output is projected onto the box.

The linear system W z = l (Eqs. 2.57-2.59)
------------------------------------------
With the Lagrangian of Eq. (2.57),
``L = f + lambda1^T (v_d - J_T q_dot) + lambda2^T (v_rcm - J_rcm q_dot)
+ lambda3^T (vec(I_n) - K psi)``, the stationarity conditions of Eq. (2.58)
are, for ``z = (q_dot, psi, lambda1, lambda2, lambda3)`` (N = m + 2n^2 + n + 2)::

    W = [[P, -A^T], [A, 0]],   l = [-q, b],   A = [[J_T, 0], [B^T J_rcm, 0], [0, K]]

which is the thesis' W of Eq. (2.59) block by block (``w11 = h1 I + ...``:
the thesis prints ``h1`` for ``h1 I``; ``w25 = -K`` uses ``K = K^T``). The
signs are the right ones: ``W`` is not symmetric, but its symmetric part is
``diag(P, 0)``, so ``F(z) = W z - l`` is monotone exactly when ``P`` is
positive semidefinite, i.e. when h0 <= h0_max (above). With the joint limits
the system cannot hold literally when a bound is active; "W z = l, z in
Omega" means the projection equation ``z = P_Omega(z - (W z - l))``, the KKT
conditions of the box-constrained QP (the box multipliers are absorbed by
the projection), which is what the neural solvers' residual measures.
:func:`hocil_control.kkt.kkt_system` of :meth:`ThreeTaskBuilder.qp` is this
system as a :class:`~hocil_control.multitask.neural.BoundedLinearSystem`
(box on ``q_dot``, the rest unbounded; the one KKT function of every QP),
and the neural solvers estimate ``W_dot`` and ``l_dot`` by a backward
difference over the control period (:class:`hocil_control.kkt.NeuralQPSolver`).

Null-space baseline
-------------------
:class:`NullspaceController` is the classical task-priority pseudo-inverse
scheme (Siciliano and Slotine 1991)::

    N1    = I - J_T^+ J_T
    q_dot = J_T^+ v_d + N1 (J_rcm N1)^+ (v_rcm - J_rcm J_T^+ v_d)
            + N12 (h0/h1) grad(mu)/mu,         N12 = N1 (I - (J_rcm N1)^+ J_rcm N1)

(with the two-row ``J_rcm = B^T J_rcm`` of above), whose third term is the
QP's manipulability drift ``(h0/h1) D psi`` (see :class:`~hocil_control.tasks.ManipulabilityTask`)
projected into the null space of both tasks, so both controllers push the
manipulability with the same strength. It knows
no joint limits: its command is scaled down uniformly into the merged box
(the direction, and so the task priorities, kept). When the tasks are
compatible and no bound is active, this is exactly the QP's solution: with
both equalities holding, the QP minimises ``h1/2 |q_dot|^2 - h0 q_dot^T D psi``
on the affine set ``[J_T; J_rcm] q_dot = [v_d; v_rcm]``, whose minimiser is the
minimum-norm solution plus ``(h0/h1)`` times the projected gradient, and the
prioritised pseudo-inverse of two compatible full-rank tasks is that same
minimum-norm solution. The controllers differ at the joint limits (the QP
redistributes, the baseline slows down) and near singularities.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from hocil.errors import ControlConfigError, ModelParameterError
from hocil_control.checks import check_fields
from hocil_control.limits import merged_velocity_bounds
from hocil_control.multitask.controller import ControlStep, TipReference, scale_into_box
from hocil_control.multitask.line_constraint import LineConstraintValue, LinkThroughPoint
from hocil_control.multitask.manipulability import ManipulabilityValue, PointManipulability
from hocil_control.qp import QuadraticProgram, Task, VariableLayout, VelocityBounds, build_qp
from hocil_control.tasks import (
    Constraint,
    InverseGramTask,
    JointRegularization,
    JointVelocityBounds,
    LineConstraintTask,
    ManipulabilityTask,
    VelocityTask,
)

log = logging.getLogger(__name__)

#: Number of task coordinates of the tool tip (and of E_rcm), n of Sec. 2.2.3.
TASK_DIM = 3
#: Rows of the RCM task: E_rcm is always normal to the shaft (see the module docstring).
RCM_ROWS = 2


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RamisWeights:
    """Weights and gains of Eqs. (2.53)-(2.55); defaults are Table 2.3's VPRNN row.

    Attributes
    ----------
    h0 : float
        Manipulability term ``-h0 q_dot^T D psi`` (0 switches T3 off).
    h1 : float
        Joint-velocity damping ``h1/2 |q_dot|^2``, must be > 0.
    h2 : float
        Tracking penalty ``h2/2 |J_T q_dot - v_d|^2``.
    h3 : float
        RCM penalty ``h3/2 |J_rcm q_dot - v_rcm|^2``.
    h4 : float
        ``h4/2 |K psi - vec(I)|^2``; > 0 is needed for a convex bilinear term.
    k1, k2 : float
        Feedback gains of Eq. (2.53), 1/s.
    """

    h0: float = 0.1
    h1: float = 10.0
    h2: float = 50.0
    h3: float = 30.0
    h4: float = 30.0
    k1: float = 5.0
    k2: float = 5.0

    def __post_init__(self) -> None:
        names = ("h0", "h1", "h2", "h3", "h4", "k1", "k2")
        check_fields(self, names, positive=False, error=ModelParameterError)
        check_fields(self, ("h1", "k1", "k2"), error=ModelParameterError)


#: Table 2.3's row for the RNN baseline of [69]: h0 = h1 = 0.01, h2 = h4 = 1, k1 = 5.
#: The row has no h3 (that RNN has no RCM task) nor k2; we use h3 = h2 = 1, k2 = k1.
RNN_WEIGHTS = RamisWeights(h0=0.01, h1=0.01, h2=1.0, h3=1.0, h4=1.0, k1=5.0, k2=5.0)


@dataclass(frozen=True)
class JointLimits:
    """Joint position and velocity limits merged per period (thesis Sec. 2.2.3, ``Omega``).

    Attributes
    ----------
    lower, upper : ndarray, shape (m,)
        Position limits, rad.
    velocity : ndarray, shape (m,)
        Symmetric velocity limits, rad/s.
    alpha : float
        Position-limit gain ``alpha`` of the merged set, 1/s. The thesis gives
        no value; 10 /s (as in the tracker) satisfies ``alpha dt <= 1`` for
        control periods up to 0.1 s, so no period steps over a limit.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    alpha: float = 10.0

    def __post_init__(self) -> None:
        m = np.asarray(self.lower).shape
        for name in ("upper", "velocity"):
            if np.asarray(getattr(self, name)).shape != m:
                raise ModelParameterError(
                    f"JointLimits.{name} has shape {np.asarray(getattr(self, name)).shape}, "
                    f"lower has {m}"
                )
        if not np.all(np.asarray(self.velocity) > 0.0):
            raise ModelParameterError(f"JointLimits.velocity must be positive, got {self.velocity}")
        if not np.all(np.asarray(self.lower) < np.asarray(self.upper)):
            raise ModelParameterError("JointLimits.lower must be below JointLimits.upper")
        if not (np.isfinite(self.alpha) and self.alpha > 0.0):
            raise ModelParameterError(f"JointLimits.alpha must be positive, got {self.alpha}")

    def bounds(self, q: np.ndarray) -> VelocityBounds:
        """Merged bounds ``max(-v, alpha (q_min - q)) <= q_dot <= min(v, alpha (q_max - q))``."""
        return merged_velocity_bounds(q, self.lower, self.upper, self.velocity, self.alpha)


# --------------------------------------------------------------------------- problem
@dataclass
class ThreeTaskProblem:
    """Everything one control period's three-task problem depends on.

    Attributes
    ----------
    q : ndarray, shape (m,)
        Configuration, rad.
    reference : TipReference
        ``X_d``, ``X_d_dot``.
    tip : ManipulabilityValue
        Tool-tip position ``f1(q)``, ``J_T``, its Hessian, ``mu``, ``psi``,
        ``D = J_T diamond h`` and ``K``.
    rcm : LineConstraintValue
        ``E_rcm = f2(q)`` (Eq. 2.34, shape (3,)) and its Jacobian (3, m).
    rcm_basis : ndarray, shape (3, 2)
        Orthonormal basis ``B`` of the plane normal to the shaft, in which
        ``E_rcm`` lies (see the module docstring).
    rcm_jacobian : ndarray, shape (2, m)
        ``B^T J_rcm``, the RCM task's Jacobian, m/rad.
    v_d : ndarray, shape (3,)
        Tip velocity of Eq. (2.53), m/s.
    v_rcm : ndarray, shape (2,)
        ``B^T (-k2 E_rcm)``, Eq. (2.53) in the basis ``B``, m/s.
    bounds : VelocityBounds
        Merged joint-velocity bounds, rad/s.
    """

    q: np.ndarray
    reference: TipReference
    tip: ManipulabilityValue
    rcm: LineConstraintValue
    rcm_basis: np.ndarray
    rcm_jacobian: np.ndarray
    v_d: np.ndarray
    v_rcm: np.ndarray
    bounds: VelocityBounds

    @property
    def m(self) -> int:
        """Number of joints."""
        return int(self.q.shape[0])

    @property
    def n(self) -> int:
        """Task dimension (3)."""
        return int(self.v_d.shape[0])

    @property
    def tip_error(self) -> np.ndarray:
        """``f1(q) - X_d``, shape (3,), m."""
        return self.tip.position - self.reference.position


# --------------------------------------------------------------------------- builder
class ThreeTaskBuilder:
    """Evaluate the tasks at ``q`` and build the QP of Eqs. (2.54)-(2.56) from task objects.

    The RAMIS :class:`~hocil_control.multitask.controller.Formulation`;
    ``W z = l`` of Eq. (2.59) is :func:`hocil_control.kkt.kkt_system` of its QP.

    Parameters
    ----------
    model : pinocchio.Model
        The arm (nq == nv == m).
    tip_frame : str
        The tool tip ``r_m`` (tracked point, manipulability point).
    base_frame : str
        The point ``r_{m-1}`` of Eq. (2.33) on the tool's axis.
    rcm_point : array_like, shape (3,)
        The incision, m.
    limits : JointLimits
        Joint limits.
    weights : RamisWeights
        ``h0..h4, k1, k2``.
    """

    def __init__(
        self,
        model: pin.Model,
        tip_frame: str,
        base_frame: str,
        rcm_point: np.ndarray | Sequence[float],
        limits: JointLimits,
        weights: RamisWeights | None = None,
    ) -> None:
        self.model = model
        self.weights = weights or RamisWeights()
        self.limits = limits
        self.rcm_point = np.asarray(rcm_point, dtype=float).reshape(3)
        self.manipulability = PointManipulability(model, tip_frame)
        self.rcm_constraint = LinkThroughPoint(model, base_frame, tip_frame, self.rcm_point)
        m = model.nv
        if np.asarray(limits.lower).shape != (m,):
            raise ModelParameterError(
                f"JointLimits are for {np.asarray(limits.lower).shape[0]} joints, the model has {m}"
            )
        self.joint_names = tuple(str(name) for name in model.names[1:])
        self.layout = VariableLayout(
            (("qd", m), ("psi", TASK_DIM * TASK_DIM)), _names(self.joint_names, TASK_DIM)
        )

    @property
    def n_variables(self) -> int:
        """Size of the QP's ``x = (q_dot, psi)``: m + n^2."""
        return self.layout.size

    @property
    def n_system(self) -> int:
        """Size of ``z`` in Eq. (2.59): m + 2n^2 + n + 2 (the thesis' m + 2n^2 + 2n, corrected)."""
        return self.layout.size + TASK_DIM * TASK_DIM + TASK_DIM + RCM_ROWS

    def with_weights(self, weights: RamisWeights) -> ThreeTaskBuilder:
        """A builder for the same robot and limits with other weights."""
        clone = ThreeTaskBuilder.__new__(ThreeTaskBuilder)
        clone.__dict__.update(self.__dict__)
        clone.weights = weights
        return clone

    # ------------------------------------------------------------------ problem
    def problem(self, q: np.ndarray, reference: TipReference) -> ThreeTaskProblem:
        """Evaluate kinematics, task velocities (Eq. 2.53) and bounds at ``q`` (m,)."""
        q = np.asarray(q, dtype=float)
        tip = self.manipulability.evaluate(q)
        rcm = self.rcm_constraint.evaluate(q)
        w = self.weights
        v_d = -w.k1 * (tip.position - reference.position) + reference.velocity
        basis = normal_basis(rcm.b - rcm.a, self._tip_x_axis())
        rcm_jacobian, v_rcm = LineConstraintTask.rows(rcm, basis, w.k2)
        return ThreeTaskProblem(
            q=q,
            reference=reference,
            tip=tip,
            rcm=rcm,
            rcm_basis=basis,
            rcm_jacobian=rcm_jacobian,
            v_d=v_d,
            v_rcm=v_rcm,
            bounds=self.limits.bounds(q),
        )

    def evaluate(self, q: np.ndarray, reference: TipReference) -> ThreeTaskProblem:
        """The controller's view of :meth:`problem`."""
        return self.problem(q, reference)

    def bounds(self, problem: ThreeTaskProblem) -> VelocityBounds:
        """The period's merged joint-velocity bounds."""
        return problem.bounds

    def initial_guess(self, problem: ThreeTaskProblem) -> np.ndarray:
        """The networks' start: ``q_dot = 0``, ``psi = vec((J J^T)^-1)``."""
        x = np.zeros(self.layout.size)
        x[self.layout["psi"]] = problem.tip.psi
        return x

    def _tip_x_axis(self) -> np.ndarray:
        """World x axis of the tip frame at the last evaluated ``q`` (normal to the shaft)."""
        pm = self.manipulability
        return np.asarray(pm.data.oMf[pm.frame_id].rotation[:, 0])

    def tasks(
        self, problem: ThreeTaskProblem, soft: bool = False, soft_scale: float = 1e3
    ) -> list[Task]:
        """The tasks of Eqs. (2.54)-(2.56), in the multipliers' order of Eq. (2.59).

        The order of the equality rows is ``lambda1`` (T1), ``lambda2`` (T2),
        ``lambda3`` (``K psi = vec(I)``), as in ``z`` of Eq. (2.59). ``soft``
        drops the two task equalities and multiplies h2 and h3 by
        ``soft_scale`` (the fallback of the module docstring).
        """
        w = self.weights
        scale = soft_scale if soft else 1.0
        constraint: Constraint = "none" if soft else "equality"
        return [
            JointRegularization(w.h1),
            VelocityTask(scale * w.h2, problem.tip.jacobian, problem.v_d, constraint),
            LineConstraintTask(scale * w.h3, problem.rcm_jacobian, problem.v_rcm, constraint),
            InverseGramTask(w.h4, problem.tip.kron),
            ManipulabilityTask(w.h0, problem.tip.diamond),
            JointVelocityBounds(problem.bounds),
        ]

    def qp(
        self,
        problem: ThreeTaskProblem,
        soft: bool = False,
        reduced: bool = False,
        soft_scale: float = 1e3,
    ) -> QuadraticProgram:
        """The QP of Eqs. (2.54)-(2.56) over ``x = (q_dot, psi)``.

        Parameters
        ----------
        problem : ThreeTaskProblem
            The evaluated tasks.
        soft : bool
            Drop the two task equalities and keep them as penalties with
            weights ``soft_scale * h2`` and ``soft_scale * h3`` (``K psi =
            vec(I)`` stays). The controller falls back to this when the hard
            problem is infeasible inside the joint limits: with the thesis'
            h2, h3 alone the damping ``h1`` would win and the arm would lag
            well inside its limits; scaled up, the solution is (nearly) the
            box-constrained least-squares task velocity, regularised by the
            damping and the manipulability term.
        reduced : bool
            :meth:`reduced_qp` instead (``psi`` eliminated).
        soft_scale : float
            Factor on h2 and h3 in the soft problem.

        Returns
        -------
        QuadraticProgram
            ``P`` shape (m + n^2, m + n^2); equalities ``A`` shape (n + 2 + n^2, m + n^2)
            (``n^2`` rows when ``soft``); box on ``q_dot``, ``psi`` free.
        """
        if reduced:
            return self.reduced_qp(problem, soft)
        tasks = self.tasks(problem, soft, soft_scale)
        return build_qp(self.layout, tasks, "ramis_soft" if soft else "ramis")

    def reduced_qp(self, problem: ThreeTaskProblem, soft: bool = False) -> QuadraticProgram:
        """The QP of Eq. (2.56) with ``psi = vec((J J^T)^-1)`` substituted, over ``q_dot``.

        ``K psi = vec(I)`` fixes ``psi``, so this QP has the same ``q_dot`` as
        :meth:`qp` (with the same ``soft``) and is strictly convex for every
        ``h0`` (see the module docstring).
        """
        full = self.qp(problem, soft=soft)
        qd, psi = self.layout["qd"], self.layout["psi"]
        m = self.layout.block_size("qd")
        n_task = 0 if soft else problem.v_d.shape[0] + problem.v_rcm.shape[0]
        return QuadraticProgram(
            P=full.P[qd, qd].copy(),
            q=full.q[qd] + full.P[qd, psi] @ problem.tip.psi,
            A=full.A[:n_task, qd].copy(),
            b=full.b[:n_task].copy(),
            G=np.zeros((0, m)),
            h=np.zeros(0),
            lb=full.lb[qd].copy(),
            ub=full.ub[qd].copy(),
            variable_names=full.variable_names[:m],
            label="ramis_reduced",
        )

    def hessian(self, problem: ThreeTaskProblem) -> np.ndarray:
        """``P`` of :meth:`qp`, shape (m + n^2, m + n^2)."""
        return self.qp(problem).P

    def convexity_bound(self, problem: ThreeTaskProblem) -> float:
        """Largest ``h0`` for which the Hessian of Eq. (2.54) is positive semidefinite.

        ``h0_max = 1 / || L^-1 D A22^-1/2 ||_2`` with ``L L^T = A11`` the joint
        block and ``A22^-1/2 = K^-1 / sqrt(h4)`` (``K`` is symmetric positive
        definite); infinite when ``D = 0``, zero when ``h4 = 0``.
        """
        w = self.weights
        if w.h4 == 0.0:
            return 0.0
        qd = self.layout["qd"]
        P = self.with_weights(replace(w, h0=0.0)).qp(problem).P
        L = np.linalg.cholesky(P[qd, qd])
        M = np.linalg.solve(L, problem.tip.diamond) @ np.linalg.inv(problem.tip.kron)
        norm = float(np.linalg.norm(M, 2)) / np.sqrt(w.h4)
        return np.inf if norm == 0.0 else 1.0 / norm

    def variable_names(self) -> tuple[str, ...]:
        """Names of the entries of the QP's ``x = (q_dot, psi)``."""
        return self.layout.names


def _names(joints: tuple[str, ...], n: int) -> tuple[str, ...]:
    out = [f"d_{j}" for j in joints]
    out += [f"psi_{r}{c}" for c in range(n) for r in range(n)]
    return tuple(out)


# --------------------------------------------------------------------------- controllers
class NullspaceController:
    """Task-priority pseudo-inverse control: T1, then T2 in its null space, then T3.

    See the module docstring for the formula. The manipulability term uses
    the builder's ``h0/h1`` (0 when ``h0 = 0``).

    Parameters
    ----------
    builder : ThreeTaskBuilder
        Supplies the weights (``h0``, ``h1``; ``k1``, ``k2`` act through the
        problem's ``v_d``, ``v_rcm``).
    rcond : float
        Relative cutoff of the pseudo-inverses' singular values.
    name : str
        Controller name.
    """

    def __init__(self, builder: ThreeTaskBuilder, rcond: float = 1e-6, name: str = "nullspace"):
        if not rcond > 0.0:
            raise ControlConfigError(f"rcond must be positive, got {rcond}")
        self.builder = builder
        self.rcond = rcond
        self.name = name

    def reset(self) -> None:
        """Stateless."""

    def command(self, problem: ThreeTaskProblem) -> np.ndarray:
        """The unsaturated null-space command, shape (m,), rad/s."""
        J = problem.tip.jacobian
        Jr = problem.rcm_jacobian
        m = problem.m
        J_pinv = self._pinv(J)
        N1 = np.eye(m) - J_pinv @ J
        q1 = J_pinv @ problem.v_d
        Jr_bar = Jr @ N1
        Jr_bar_pinv = self._pinv(Jr_bar)
        q2 = N1 @ Jr_bar_pinv @ (problem.v_rcm - Jr @ q1)
        w = self.builder.weights
        q_dot = q1 + q2
        if w.h0 > 0.0:
            N12 = N1 @ (np.eye(m) - Jr_bar_pinv @ Jr_bar)
            q_dot = q_dot + N12 @ ((w.h0 / w.h1) * problem.tip.gradient / problem.tip.mu)
        return q_dot

    def _pinv(self, A: np.ndarray) -> np.ndarray:
        """``A^+`` of a wide matrix: ``A^T (A A^T)^-1``, or the SVD's when ill-conditioned."""
        gram = A @ A.T
        k = gram.shape[0]
        # det / (mean eigenvalue)^k is a scale-free rank test cheaper than an SVD.
        mean = float(np.trace(gram)) / k
        if mean > 0.0 and float(np.linalg.det(gram)) > (self.rcond**2) * mean**k:
            return A.T @ np.linalg.inv(gram)
        return np.linalg.pinv(A, rcond=self.rcond)

    def step(
        self, q: np.ndarray, reference: TipReference, t: float = 0.0
    ) -> ControlStep[ThreeTaskProblem]:
        """The pseudo-inverse command at the joint positions ``q``."""
        return self.solve(self.builder.problem(q, reference))

    def solve(self, problem: ThreeTaskProblem) -> ControlStep[ThreeTaskProblem]:
        """Pseudo-inverse command, scaled uniformly into the merged box."""
        start = time.perf_counter()
        raw = self.command(problem)
        q_dot, scale = scale_into_box(raw, problem.bounds.lower, problem.bounds.upper)
        elapsed = time.perf_counter() - start
        return ControlStep(
            command=q_dot,
            problem=problem,
            solve_time_s=elapsed,
            residual=task_residual(problem, q_dot),
            status="scaled" if scale < 1.0 else "optimal",
            projection=float(np.max(np.abs(raw - q_dot))),
        )


def normal_basis(axis: np.ndarray, helper: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``B = [u, c x u]`` (shape (3, 2)) of the plane normal to ``axis``.

    ``u`` is ``helper`` with its component along ``c = axis / |axis|`` removed.
    The builder passes the tool-tip frame's x axis, which is normal to the
    shaft (the shaft is the frame's z axis) and moves continuously with the
    robot, so ``B`` and hence ``W`` of Eq. (2.59) are continuous in time: a
    basis picked from the world axes switches where the shaft's tilt crosses
    a diagonal, a jump in ``lambda2`` that the networks' backward-difference
    ``W_dot`` turns into a destabilising impulse. Only ``B B^T = I - c c^T``
    enters the closed loop (module docstring), so any such basis is valid.

    Raises
    ------
    ControlConfigError
        If ``helper`` is (nearly) parallel to ``axis``.
    """
    # Plain floats: numpy's norm and cross cost tens of microseconds on 3-vectors.
    x, y, z = (float(v) for v in axis)
    norm = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / norm, y / norm, z / norm
    hx, hy, hz = (float(v) for v in helper)
    along = hx * x + hy * y + hz * z
    ux, uy, uz = hx - along * x, hy - along * y, hz - along * z
    un = math.sqrt(ux * ux + uy * uy + uz * uz)
    if un < 1e-6 * math.sqrt(hx * hx + hy * hy + hz * hz):
        raise ControlConfigError("normal_basis: the helper direction is parallel to the shaft")
    ux, uy, uz = ux / un, uy / un, uz / un
    return np.array([[ux, y * uz - z * uy], [uy, z * ux - x * uz], [uz, x * uy - y * ux]])


def task_residual(problem: ThreeTaskProblem, q_dot: np.ndarray) -> float:
    """``|[J_T; J_rcm] q_dot - [v_d; v_rcm]|_inf``, m/s."""
    r1 = problem.tip.jacobian @ q_dot - problem.v_d
    r2 = problem.rcm_jacobian @ q_dot - problem.v_rcm
    return float(max(np.max(np.abs(r1)), np.max(np.abs(r2))))


# --------------------------------------------------------------------------- placement
@dataclass
class ToolPlacement:
    """Result of :func:`place_tool`.

    Attributes
    ----------
    q : ndarray, shape (m,)
        Configuration, rad.
    tip_error : float
        ``|f1(q) - tip|``, m.
    rcm_error : float
        ``|E_rcm(q)|``, m.
    iterations : int
        Gauss-Newton iterations.
    success : bool
        Both errors below the tolerance and ``q`` inside the limits.
    """

    q: np.ndarray
    tip_error: float
    rcm_error: float
    iterations: int
    success: bool


def place_tool(
    builder: ThreeTaskBuilder,
    tip: np.ndarray,
    seed: np.ndarray,
    tolerance: float = 1e-10,
    max_iterations: int = 100,
    along: Callable[[float], bool] | None = None,
) -> ToolPlacement:
    """Configuration with the tool tip at ``tip`` and the shaft through the RCM.

    Gauss-Newton on the six equations ``f1(q) = tip``, ``E_rcm(q) = 0`` with
    minimum-norm steps from ``seed`` (the seventh degree of freedom stays
    near the seed), clipped to the position limits.

    Parameters
    ----------
    builder : ThreeTaskBuilder
        Robot, RCM point and limits.
    tip : ndarray, shape (3,)
        Tool-tip target, m.
    seed : ndarray, shape (m,)
        Start, rad.
    tolerance : float
        On both errors, m.
    max_iterations : int
        Iteration cap.
    along : callable, optional
        Extra acceptance test on the RCM's position along the shaft (0 at
        the tool base, 1 at the tip); default: strictly inside (0, 1).
    """
    q = np.asarray(seed, dtype=float).copy()
    lower, upper = builder.limits.lower, builder.limits.upper
    inside = along or (lambda s: 0.0 < s < 1.0)
    tip = np.asarray(tip, dtype=float)
    e_tip = e_rcm = np.inf
    rcm = builder.rcm_constraint.evaluate(q)
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 (reported below)
        value = builder.manipulability.evaluate(q)
        rcm = builder.rcm_constraint.evaluate(q)
        basis = normal_basis(rcm.b - rcm.a, builder._tip_x_axis())
        residual = np.concatenate([value.position - tip, basis.T @ rcm.error])
        e_tip = float(np.linalg.norm(residual[:3]))
        e_rcm = rcm.distance
        if e_tip < tolerance and e_rcm < tolerance:
            break
        jac = np.vstack([value.jacobian, basis.T @ rcm.jacobian])
        q = np.clip(q - np.linalg.pinv(jac) @ residual, lower, upper)
    ok = e_tip < tolerance and e_rcm < tolerance and inside(rcm.along)
    return ToolPlacement(q=q, tip_error=e_tip, rcm_error=e_rcm, iterations=iterations, success=ok)
