"""One single-level multi-task controller for the RAMIS and OP-swab arms, with any solver.

Thesis Secs. 2.1.4 and 2.2.3. Both problems are one level of tasks over the
joint velocities (and, for RAMIS, the auxiliary ``psi``): a
:class:`Formulation` evaluates the tasks at the current joint positions and
builds the level's :class:`~hocil_control.qp.QuadraticProgram` from task
objects (:class:`hocil_control.multitask.ramis.ThreeTaskBuilder`,
:class:`hocil_control.multitask.op_swab.OpSwabQPBuilder`); a registered
solver (:data:`hocil_control.solvers.SOLVERS`: daqp, the TNN, the VPRNN,
VP-ZNN or gradient RNN) solves it, and :class:`QPController` commands the
joint rates, clipped into the merged bounds. It is a
:class:`~hocil_control.loop.Controller`: ``step(q, TipReference, t)``.

Infeasible periods. The hard task equalities have no solution when the
merged joint bounds cannot deliver the task velocities; an exact solver then
reports the QP infeasible and the controller solves the level's *soft* QP
(the equalities as penalties, ``Formulation.qp(problem, soft=True)``), and
the period is counted as ``"soft"``. An online solver keeps solving the hard
problem (the thesis' networks); its output is projected onto the box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from hocil_control.qp import QPSolver, QuadraticProgram, VelocityBounds
from hocil_control.solvers import NONCONVEX

log = logging.getLogger(__name__)

P = TypeVar("P")


@dataclass
class TipReference:
    """The tool-tip reference of one instant: ``X_d`` (m) and ``X_d_dot`` (m/s), shape (3,)."""

    position: np.ndarray
    velocity: np.ndarray


class Formulation(Protocol[P]):
    """A single-level multi-task problem: evaluate it at ``q``, build its QP."""

    def evaluate(self, q: np.ndarray, reference: TipReference) -> P:
        """The problem data at the joint positions ``q`` for ``reference``."""
        ...

    def qp(self, problem: P, soft: bool = False, reduced: bool = False) -> QuadraticProgram:
        """The level's QP; ``soft`` keeps the task equalities as penalties only.

        ``reduced`` eliminates auxiliary variables with a closed form (RAMIS'
        ``psi``), for an exact solver on a non-convex full Hessian.
        """
        ...

    def bounds(self, problem: P) -> VelocityBounds:
        """The merged joint-velocity bounds of the period."""
        ...

    def initial_guess(self, problem: P) -> np.ndarray | None:
        """A primal start for an iterative solver's cold start (None: zeros)."""
        ...


@dataclass
class ControlStep(Generic[P]):
    """One control period's command and the solver's figures.

    Attributes
    ----------
    command : ndarray, shape (m,)
        Joint-velocity command, inside the merged bounds (rad/s; m/s and
        kPa/s for the swab robot's stage and pressure).
    problem : object
        The period's problem data (the formulation's).
    solve_time_s : float
        Wall time of the solver (not the kinematics), s.
    residual : float
        The solver's residual (:attr:`hocil_control.qp.SolverResult.residual`);
        the task residual for the null-space controller.
    iterations : int
        Solver iterations or network steps.
    status : str
        The solver's status, ``"soft"`` for the reference's fallback,
        ``"scaled"`` for a saturated null-space command.
    projection : float
        ``|q_dot_raw - q_dot|_inf`` removed by clipping the solver's output
        into the merged box.
    soft : bool
        The hard QP was infeasible and the soft one was solved.
    settled : bool
        The solver settled from rest in this period (its time is a start-up
        cost, reported apart).
    """

    command: np.ndarray
    problem: P
    solve_time_s: float
    residual: float = float("nan")
    iterations: int = 0
    status: str = ""
    projection: float = 0.0
    soft: bool = False
    settled: bool = False

    @property
    def q_dot(self) -> np.ndarray:
        """The command (joint velocities)."""
        return self.command


def clipped(raw: np.ndarray, bounds: VelocityBounds) -> tuple[np.ndarray, float]:
    """``raw`` clipped into ``bounds`` and the largest change, ``|raw - clipped|_inf``."""
    q_dot = np.clip(raw, bounds.lower, bounds.upper)
    return q_dot, float(np.max(np.abs(raw - q_dot)))


class QPController(Generic[P]):
    """A :class:`Formulation` solved by any registered solver, period by period.

    Parameters
    ----------
    formulation : Formulation
        Evaluates the tasks and builds the QP (its weights are the controller's).
    solver : QPSolver
        The solver (:func:`hocil_control.solvers.make_solver`).
    name : str, optional
        Controller name in logs and plots (default: the solver's).
    """

    def __init__(
        self, formulation: Formulation[P], solver: QPSolver, name: str | None = None
    ) -> None:
        self.formulation = formulation
        self.solver = solver
        self.name = name or solver.name
        self.reduced = False

    def reset(self) -> None:
        """Forget the solver's warm starts."""
        self.solver.reset()

    def step(self, q: np.ndarray, reference: TipReference, t: float = 0.0) -> ControlStep[P]:
        """The joint velocities of the period at the joint positions ``q``."""
        problem = self.formulation.evaluate(q, reference)
        return self.solve(problem)

    def solve(self, problem: P) -> ControlStep[P]:
        """Solve one period's problem; fall back to the soft QP when the hard one is infeasible."""
        f, solver = self.formulation, self.solver
        result = solver.solve(
            f.qp(problem, reduced=self.reduced), "task", initial=f.initial_guess(problem)
        )
        if result.status == NONCONVEX and not self.reduced:
            log.warning("%s: the Hessian is not PSD; using the reduced QP", self.name)
            self.reduced = True
            return self.solve(problem)
        elapsed = result.solve_time_s
        soft = solver.exact and not result.converged
        status = result.status
        if soft:
            log.debug("%s: the hard QP is %s; solving the soft QP", self.name, result.status)
            result = solver.solve(f.qp(problem, soft=True, reduced=self.reduced), "soft")
            elapsed += result.solve_time_s
            status = "soft" if result.converged else result.status
        bounds = f.bounds(problem)
        command, projection = clipped(result.x[: bounds.lower.shape[0]], bounds)
        return ControlStep(
            command=command,
            problem=problem,
            solve_time_s=elapsed,
            residual=float(result.residual),
            iterations=int(result.iterations),
            status=status,
            projection=projection,
            soft=soft,
            settled=result.settled,
        )


def scale_into_box(v: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, float]:
    """Scale ``v`` by the largest ``s`` in [0, 1] with ``lower <= s v <= upper``.

    The box must contain 0 (true for merged bounds inside the position
    limits); otherwise ``v`` is clipped. Returns ``(s v, s)``.
    """
    if np.any(lower > 0.0) or np.any(upper < 0.0):
        return np.clip(v, lower, upper), 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(v > upper, upper / v, np.where(v < lower, lower / v, 1.0))
    s = float(np.clip(np.min(ratios, initial=1.0), 0.0, 1.0))
    return s * v, s


__all__ = [
    "ControlStep",
    "Formulation",
    "QPController",
    "TipReference",
    "clipped",
    "scale_into_box",
]
