"""The two levels of the tracking controller's QP hierarchy, built from task objects.

Thesis Sec. 2.3.3, Eqs. (2.101)–(2.123). :class:`TrackingQPBuilder` turns the
current Jacobian, desired task velocity and merged joint-velocity bounds into
the task lists of the two levels (:meth:`TrackingQPBuilder.slack_tasks`,
:meth:`TrackingQPBuilder.tracking_tasks`), and
:func:`~hocil_control.qp.build_qp` stacks them into
:class:`~hocil_control.qp.QuadraticProgram` instances.

The decision vector of the infinity-norm problem is Eq. (2.114),
``x = (theta_dot, varsigma)`` with shape (n + 1,); without the infinity norm it
is ``theta_dot`` alone, shape (n,).

The slack hierarchy (Eqs. 2.119–2.123)
--------------------------------------
Stage 1 (Eqs. 2.119–2.120) minimises ``||w||`` subject to
``Lambda x + w = v_d`` and the bounds. Eliminating ``w = v_d - Lambda x``
gives the bounded least-squares problem
``min 1/2 ||J theta_dot - v_d||^2`` over the box of merged bounds, whose
Hessian ``J^T J`` is only positive semidefinite; ``w`` is nevertheless unique
(it is ``v_d`` minus the projection of ``v_d`` onto the convex set
``J Omega``). Stage 1 never involves ``varsigma``: its bounds are chosen so
that ``E x <= 0`` cannot restrict ``theta_dot``.

Stage 2 (Eqs. 2.121–2.123) is the infinity-norm QP with the equality
``Lambda x = v_d - w``. When the slack is active, ``v_d - w`` lies on the
boundary of ``J Omega``: the feasible set is a face of the box, linear
independence of the active constraints fails and active-set and
interior-point solvers become unreliable (``shared/NOTES.md``). We therefore
replace the equality by the band ``|Lambda x - (v_d - w)| <= delta`` with a
small ``delta`` (1e-5 m/s by default, above the 1e-7–1e-6 m/s accuracy of
the stage-1 slack) *only when the slack is active*; when it
is not, the exact equality of Eq. (2.117) is kept. The band restores a
feasible set with non-empty interior, so Slater's condition holds, and the
task-velocity error it admits is at most ``sqrt(m) delta`` above the best
achievable one. ``delta`` also grows with the slack (``QPOptions.band_relative``,
1% of ``||w||``): the projection of an unreachable ``v_d`` onto ``J Omega``
is bang-bang in the joints (a face of the box), and a strict band makes
joints that barely contribute flip between their bounds from one period to
the next; the relative band removes that chatter at a cost of 1% of an error
that is there anyway.

Where this departs from Sec. 2.3 (issue 12)
-------------------------------------------
The thesis tracks the end-effector position only and resolves the
redundancy by ``c0`` and the infinity norm. Two additions keep the execution
on what was certified:

* **Plan following.** With a joint-space reference (a planned path), the
  ``c0`` term of stage 2 becomes the joint task
  ``c_plan/2 ||theta_dot - theta_dot_ref||_W^2``
  (:class:`~hocil_control.tasks.PlanFollowing`). The task equality stays
  stage 2's constraint, so the joint task is strictly below it; the slack
  and infinity-norm stages are kept. Without it the infinity norm moves the
  redundant joints off the planned, collision-checked configurations.
* **Velocity dampers** (:mod:`hocil_control.dampers`) are inequality rows
  of *both* stages, above the task: stage 1's slack absorbs a reference
  that would bring two bodies closer than the dampers allow.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hocil.errors import ControlConfigError
from hocil_control.checks import check_fields
from hocil_control.qp import QuadraticProgram, Task, VelocityBounds, build_qp, joint_layout
from hocil_control.tasks import (
    Constraint,
    InfinityNorm,
    JointRegularization,
    JointVelocityBounds,
    PlanFollowing,
    SlackTask,
    VelocityDampers,
    VelocityTask,
)


@dataclass(frozen=True)
class TrackingWeights:
    """Weights of the tracking objective, Eqs. (2.104) and (2.107).

    Attributes
    ----------
    c0 : float
        Joint-velocity regularisation ``c0/2 ||theta_dot||^2`` (thesis: 0.5).
    c1 : float
        Task-velocity error ``c1/2 ||J theta_dot - v_d||^2`` (thesis: 0.4).
    c2 : float
        Infinity norm ``c2/2 varsigma^2`` (thesis: 0.5).
    c_plan : float
        Weight of the plan-following joint task (:class:`~hocil_control.tasks.PlanFollowing`),
        which replaces the ``c0`` term when the source has a joint-space
        reference. Not in the thesis. The infinity norm shaves the fastest
        joint by about ``c2 / (c_plan + c2)`` of its planned speed, and the
        joint feedback then holds an error of that over its gain. On
        ``worlds/default.yaml`` (kinematic executor, one plan) the largest
        deviation from the plan is 0.011 rad with ``c_plan = c0 = 0.5`` and
        6.7e-4 rad with 50 at a joint feedback of 5 /s; 2.0e-3 and 3.7e-4 rad
        at 20 /s (the default); ``python tools/bench_execution.py --worlds
        worlds/default.yaml --ablation`` runs both weightings on the same plans.
    """

    c0: float = 0.5
    c1: float = 0.4
    c2: float = 0.5
    c_plan: float = 50.0

    def __post_init__(self) -> None:
        check_fields(self, ("c0", "c1", "c2", "c_plan"), positive=False)
        if self.c0 == 0.0 and self.c1 == 0.0:
            raise ControlConfigError(
                "TrackingWeights: c0 and c1 cannot both be 0 (the QP is unbounded)"
            )


@dataclass(frozen=True)
class QPOptions:
    """Which of the thesis' variants the builder assembles.

    Attributes
    ----------
    infinity_norm : bool
        Add ``varsigma`` and ``E x <= 0`` (Eqs. 2.106–2.118).
    slack : bool
        Use the two-stage slack hierarchy (Eqs. 2.119–2.123). Without it the
        equality ``J theta_dot = v_d`` is imposed directly and an infeasible
        reference makes the QP infeasible.
    slack_tolerance : float
        ``||w||`` (m/s) below which the slack counts as inactive.
    band : float
        Half-width ``delta`` (m/s) of the stage-2 equality band used when the
        slack is active (see the module docstring).
    band_relative : float
        The band is at least this fraction of ``||w||``: when the reference is
        infeasible by ``||w||`` anyway, giving up another 1% of it lets stage 2
        release the joints that stage 1 drove to a bound without needing them
        (their column is nearly orthogonal to the unreachable direction),
        which otherwise flip between their bounds every period.
    """

    infinity_norm: bool = True
    slack: bool = True
    slack_tolerance: float = 1e-6
    band: float = 1e-5
    band_relative: float = 0.01


@dataclass
class TrackingProblem:
    """Everything one control period's QPs depend on.

    Attributes
    ----------
    jacobian : ndarray, shape (m, n)
        ``J_w`` (Eq. 2.98), m/rad.
    desired_velocity : ndarray, shape (m,)
        ``v_d`` of Eq. (2.103), m/s.
    bounds : VelocityBounds
        Merged joint-velocity bounds (Eq. 2.100), rad/s.
    joint_names : tuple of str
        Controlled joints, length n.
    joint_velocity_reference : ndarray, shape (n,), optional
        Preferred joint velocities for the ``c0`` term (None: zero, as in
        the thesis).
    joint_weights : ndarray, shape (n,), optional
        Diagonal of ``W`` in Eq. (2.101), relative to ``c0`` or ``c_plan``
        (None: identity, as in the thesis).
    dampers : tuple of ndarray, optional
        ``(G, h)`` of the velocity dampers (:mod:`hocil_control.dampers`),
        shapes (k, n) and (k,); None: no collision rows (as in the thesis).
    """

    jacobian: np.ndarray
    desired_velocity: np.ndarray
    bounds: VelocityBounds
    joint_names: tuple[str, ...] = field(default=())
    joint_velocity_reference: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    dampers: tuple[np.ndarray, np.ndarray] | None = None
    _gram: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def gram(self) -> np.ndarray:
        """``J^T J`` (shape (n, n)), computed once and shared by both stages."""
        if self._gram is None:
            self._gram = self.jacobian.T @ self.jacobian
        return self._gram


class TrackingQPBuilder:
    """The two levels of the slack hierarchy (or the single QP) as task lists and QPs.

    Parameters
    ----------
    weights : TrackingWeights
        ``c0, c1, c2``.
    options : QPOptions
        Variant switches and tolerances.
    """

    def __init__(self, weights: TrackingWeights | None = None, options: QPOptions | None = None):
        self.weights = weights or TrackingWeights()
        self.options = options or QPOptions()

    def variable_names(self, problem: TrackingProblem) -> tuple[str, ...]:
        """Names of the decision variables: ``d_<joint>`` and ``varsigma``."""
        extra = (("varsigma", 1),) if self.options.infinity_norm else ()
        return joint_layout(problem.joint_names, problem.jacobian.shape[1], extra).names

    # ------------------------------------------------------------------ stage 1
    def slack_tasks(self, problem: TrackingProblem) -> list[Task]:
        """Stage 1 (Eqs. 2.119–2.120): the slack task over the box."""
        tasks: list[Task] = [SlackTask(problem.jacobian, problem.desired_velocity, problem.gram)]
        if problem.dampers is not None:
            tasks.append(VelocityDampers(*problem.dampers))
        tasks.append(JointVelocityBounds(problem.bounds))
        return tasks

    def slack_stage(self, problem: TrackingProblem) -> QuadraticProgram:
        """Stage 1 with ``w`` eliminated: a bounded least squares.

        Returns
        -------
        QuadraticProgram
            Variables ``theta_dot`` (shape (n,)); ``P = J^T J`` is only
            positive semidefinite (``singular``), so the solver must
            tolerate a singular Hessian (daqp's proximal mode, the TNN's
            proximal outer layer).
        """
        layout = joint_layout(problem.joint_names, problem.jacobian.shape[1])
        return build_qp(layout, self.slack_tasks(problem), "slack", singular=True)

    # ------------------------------------------------------------------ stage 2
    def band(
        self,
        slack: np.ndarray | None,
        band: float | None = None,
        slack_tolerance: float | None = None,
    ) -> float:
        """Half-width of the stage-2 band (0: the exact equality), m/s.

        Parameters
        ----------
        slack : ndarray, shape (m,), optional
            ``w`` from stage 1 (None: the single QP of Eq. 2.116).
        band : float, optional
            Override of ``options.band``.
        slack_tolerance : float, optional
            Override of ``options.slack_tolerance``: the slack norm above
            which the band replaces the equality.
        """
        slack_norm = 0.0 if slack is None else float(np.linalg.norm(slack))
        tolerance = self.options.slack_tolerance if slack_tolerance is None else slack_tolerance
        if slack_norm <= tolerance:
            return 0.0
        half_width = self.options.band if band is None else band
        return max(half_width, self.options.band_relative * slack_norm)

    def tracking_tasks(
        self, problem: TrackingProblem, slack: np.ndarray | None = None, half_width: float = 0.0
    ) -> list[Task]:
        """Stage 2 (Eqs. 2.121–2.123) or Eq. (2.116): regularisation, task, infinity norm, box.

        ``half_width`` > 0 turns the task equality into its band (:meth:`band`).
        """
        w = self.weights
        # Eq. (2.113) uses v_d in the c1 term; with the slack the reachable
        # target is v_d - w and both agree when w = 0.
        v = problem.desired_velocity
        target = v if slack is None else v - slack
        constraint: Constraint = "band" if half_width > 0.0 else "equality"
        joint_task = (
            JointRegularization(w.c0, None, problem.joint_weights)
            if problem.joint_velocity_reference is None
            else PlanFollowing(w.c_plan, problem.joint_velocity_reference, problem.joint_weights)
        )
        tasks: list[Task] = [
            joint_task,
            VelocityTask(w.c1, problem.jacobian, target, constraint, half_width, problem.gram),
        ]
        if self.options.infinity_norm:
            tasks.append(InfinityNorm(w.c2, problem.bounds))
        # Last among the rows, in a block of fixed size: a warm-started solver
        # carries the other rows' multipliers over in order.
        if problem.dampers is not None:
            tasks.append(VelocityDampers(*problem.dampers))
        tasks.append(JointVelocityBounds(problem.bounds))
        return tasks

    def tracking_stage(
        self,
        problem: TrackingProblem,
        slack: np.ndarray | None = None,
        band: float | None = None,
        slack_tolerance: float | None = None,
    ) -> QuadraticProgram:
        """Stage 2, or the single QP of Eq. (2.116) when ``slack`` is None.

        Parameters
        ----------
        problem : TrackingProblem
            Jacobian, ``v_d`` and bounds.
        slack : ndarray, shape (m,), optional
            ``w`` from stage 1. When ``||w||`` exceeds the slack tolerance the
            equality becomes a band of half-width ``options.band``.
        band : float, optional
            Override of ``options.band`` (the tracker widens it when a solver
            reports the banded problem infeasible, and an inexact solver
            asks for at least its own accuracy).
        slack_tolerance : float, optional
            Override of ``options.slack_tolerance``.

        Returns
        -------
        QuadraticProgram
            Variables ``(theta_dot, varsigma)`` or ``theta_dot``; the band's
            rows ``[Lambda; -Lambda]`` come first in ``G``, then ``E``.
        """
        extra = (("varsigma", 1),) if self.options.infinity_norm else ()
        layout = joint_layout(problem.joint_names, problem.jacobian.shape[1], extra)
        half_width = self.band(slack, band, slack_tolerance)
        return build_qp(layout, self.tracking_tasks(problem, slack, half_width), "tracking")


__all__ = ["QPOptions", "TrackingProblem", "TrackingQPBuilder", "TrackingWeights"]
