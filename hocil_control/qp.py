"""The contracts of the controllers' quadratic programs: tasks, one builder, solver results.

Building is separate from solving (Pink and mink style). A *task*
(:class:`Task`, :mod:`hocil_control.tasks`) is a small object that returns its
contribution to one level of the hierarchy as typed tuples over a
:class:`VariableLayout` (joint velocities plus extra variables such as
``varsigma`` or ``psi``), or None when it has none:

* :class:`Objective` ``(H, c)``: ``1/2 x^T H x + c^T x`` on a block of ``x``;
* :class:`Equality` ``(A, b)``: rows ``A x = b``;
* :class:`Inequality` ``(G, h)``: rows ``G x <= h``;
* :class:`Bounds` ``(lower, upper)``: a box on a block of ``x``.

:func:`build_qp` stacks the contributions of a level's tasks, in order, into a
:class:`QuadraticProgram`; the three problems of the thesis (the tracking
hierarchy of Sec. 2.3.3, the RAMIS three-task QP of Sec. 2.2.3 and the
OP-swab QP of Sec. 2.1.4) all come out of it, so a test can inspect any of
them (shapes, which rows exist) without a solver. A solver
(:mod:`hocil_control.solvers`) never sees the tasks, only the matrices, and
returns a :class:`SolverResult`.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from hocil.errors import NonFiniteInputError, SolverConfigError


# --------------------------------------------------------------------------- the problem
@dataclass
class QuadraticProgram:
    """``min 1/2 x^T P x + q^T x`` s.t. ``A x = b``, ``G x <= h``, ``lb <= x <= ub``.

    The qpsolvers convention. Empty constraint blocks have zero rows.

    Attributes
    ----------
    P : ndarray, shape (N, N)
        Symmetric positive semidefinite Hessian.
    q : ndarray, shape (N,)
        Linear cost.
    A : ndarray, shape (M_eq, N)
        Equality constraint matrix.
    b : ndarray, shape (M_eq,)
        Equality right-hand side.
    G : ndarray, shape (M_in, N)
        Inequality constraint matrix.
    h : ndarray, shape (M_in,)
        Inequality right-hand side.
    lb, ub : ndarray, shape (N,)
        Box bounds (``-inf``/``inf`` allowed).
    variable_names : tuple of str
        Name of each decision variable, length N.
    label : str
        Which problem this is (``"slack"``, ``"tracking"``, ``"ramis"``,
        ``"op_swab"``), for messages.
    singular : bool
        Whether ``P`` may be singular (stage 1 of the slack hierarchy): the
        exact solver then uses its proximal iterations.
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    variable_names: tuple[str, ...] = ()
    label: str = ""
    singular: bool = False

    @property
    def n_variables(self) -> int:
        """Number of decision variables N."""
        return int(self.q.shape[0])

    def objective(self, x: np.ndarray) -> float:
        """Objective value at ``x`` (shape (N,))."""
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def violation(self, x: np.ndarray) -> float:
        """Largest constraint violation at ``x`` (infinity norm, >= 0)."""
        parts = np.concatenate(
            [np.abs(self.A @ x - self.b), self.G @ x - self.h, self.lb - x, x - self.ub, [0.0]]
        )
        return float(parts.max())

    def kkt_error(
        self, x: np.ndarray, y_eq: np.ndarray, z_in: np.ndarray, z_box: np.ndarray
    ) -> float:
        """Infinity norm of the KKT residual.

        Parameters
        ----------
        x : ndarray, shape (N,)
            Primal point.
        y_eq : ndarray, shape (M_eq,)
            Equality multipliers (``P x + q + A^T y + ... = 0``).
        z_in : ndarray, shape (M_in,)
            Inequality multipliers (>= 0 at a KKT point).
        z_box : ndarray, shape (N,)
            Box multipliers, positive for an active upper bound, negative for
            an active lower bound (the qpsolvers convention).

        Returns
        -------
        float
            Max of stationarity, primal feasibility, dual feasibility and
            complementarity residuals.
        """
        grad = self.P @ x + self.q + self.A.T @ y_eq + self.G.T @ z_in + z_box
        slack_in = self.G @ x - self.h
        # Complementarity of the box: a positive multiplier pairs with the
        # upper bound, a negative one with the lower; inf * 0 must not occur.
        gap_box = np.where(z_box > 0, self.ub - x, np.where(z_box < 0, x - self.lb, 0.0))
        parts = np.concatenate(
            [
                np.abs(grad),
                np.abs(self.A @ x - self.b),
                slack_in,
                self.lb - x,
                x - self.ub,
                -z_in,
                np.abs(z_in * slack_in),
                np.abs(z_box * gap_box),
                [0.0],
            ]
        )
        return float(parts.max())

    def check_finite(self) -> None:
        """Raise :class:`NonFiniteInputError` naming the first non-finite block.

        Bounds may be infinite, not NaN.
        """
        if np.isfinite(self.P).all() and np.isfinite(self.q).all():
            if not (np.isnan(self.lb).any() or np.isnan(self.ub).any()):
                if np.isfinite(self.A).all() and np.isfinite(self.G).all():
                    if np.isfinite(self.b).all() and np.isfinite(self.h).all():
                        return
        for name in ("P", "q", "A", "b", "G", "h"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise NonFiniteInputError(f"{self.label or 'QP'}: {name} contains NaN or inf")
        for name in ("lb", "ub"):
            if np.any(np.isnan(getattr(self, name))):
                raise NonFiniteInputError(f"{self.label or 'QP'}: {name} contains NaN")


@dataclass
class VelocityBounds:
    """Merged joint-velocity bounds of Eq. (2.100) (Eq. 2.12), shape (n,) each, rad/s."""

    lower: np.ndarray
    upper: np.ndarray


# --------------------------------------------------------------------------- layout
class VariableLayout:
    """Named, contiguous blocks of a level's decision vector ``x``.

    Parameters
    ----------
    blocks : sequence of (str, int)
        Block names and sizes, in order (``("qd", 9), ("varsigma", 1)``).
    names : sequence of str, optional
        A name per variable (length N); default ``<block>_<i>``.

    Attributes
    ----------
    size : int
        N, the number of variables.
    names : tuple of str
        Variable names, length N.
    slices : dict
        Block name -> its index range (``layout.slices["qd"]`` is
        ``layout["qd"]`` without a method call, for the tasks' hot path).
    """

    def __init__(self, blocks: Sequence[tuple[str, int]], names: Sequence[str] | None = None):
        self.slices: dict[str, slice] = {}
        start = 0
        for block, size in blocks:
            if size < 0 or block in self.slices:
                raise SolverConfigError(f"VariableLayout: bad or repeated block {block!r}")
            self.slices[block] = slice(start, start + int(size))
            start += int(size)
        self.size = start
        if names is None:
            names = [f"{b}_{i}" for b, s in blocks for i in range(int(s))]
        self.names = tuple(names)
        if len(self.names) != self.size:
            raise SolverConfigError(
                f"VariableLayout: {len(self.names)} names for {self.size} variables"
            )

    def __getitem__(self, block: str) -> slice:
        """The index range of ``block``."""
        return self.slices[block]

    def __contains__(self, block: object) -> bool:
        return block in self.slices

    def block_size(self, block: str) -> int:
        """Number of variables of ``block``."""
        s = self.slices[block]
        return s.stop - s.start

    @property
    def blocks(self) -> tuple[str, ...]:
        """Block names, in order."""
        return tuple(self.slices)

    def __repr__(self) -> str:
        parts = ", ".join(f"{b}: {s.stop - s.start}" for b, s in self.slices.items())
        return f"VariableLayout({parts})"


@functools.lru_cache(maxsize=64)
def joint_layout(
    joint_names: tuple[str, ...], n: int, extra: tuple[tuple[str, int], ...] = ()
) -> VariableLayout:
    """The layout ``(qd, *extra)`` with variables ``d_<joint>`` (cached: built every period)."""
    joints = joint_names or tuple(f"theta_dot_{i}" for i in range(n))
    names = [f"d_{name}" for name in joints]
    for block, size in extra:
        names += [block] if size == 1 else [f"{block}_{i}" for i in range(size)]
    return VariableLayout((("qd", n), *extra), names)


# --------------------------------------------------------------------------- contributions
class Objective(NamedTuple):
    """``1/2 x_I^T H x_I + c^T x_I`` on the variables ``I = block`` (all when None).

    ``H`` has shape (k, k); shape (k,) or a number is a diagonal
    ``diag(H)`` (``H I``). ``c`` has shape (k,), None for zero.
    """

    H: np.ndarray | float
    c: np.ndarray | None
    block: slice | None = None


class Equality(NamedTuple):
    """Rows ``A x = b`` over the whole layout, ``A`` shape (M, N)."""

    A: np.ndarray
    b: np.ndarray


class Inequality(NamedTuple):
    """Rows ``G x <= h`` over the whole layout, ``G`` shape (M, N)."""

    G: np.ndarray
    h: np.ndarray


class Bounds(NamedTuple):
    """``lower <= x_I <= upper`` on the variables ``I = block`` (all when None).

    ``lower`` and ``upper`` have shape (k,) or are numbers (the same for all).
    """

    lower: np.ndarray | float
    upper: np.ndarray | float
    block: slice | None = None


class Task:
    """A contributor to one level of the hierarchy; override what the task has.

    Every method returns its contribution over ``layout`` or None when the
    task has none (or is inactive). Adding a task (plan following, a
    collision damper) is one subclass; :func:`build_qp` needs no change.
    """

    #: Short name for messages and inspection.
    name = "task"

    def objective(self, layout: VariableLayout) -> Objective | None:
        """The task's cost term, or None."""
        return None

    def equality(self, layout: VariableLayout) -> Equality | None:
        """The task's equality rows, or None."""
        return None

    def inequality(self, layout: VariableLayout) -> Inequality | None:
        """The task's inequality rows, or None."""
        return None

    def bounds(self, layout: VariableLayout) -> Bounds | None:
        """The task's box on some variables, or None."""
        return None


def build_qp(
    layout: VariableLayout, tasks: Iterable[Task], label: str = "", singular: bool = False
) -> QuadraticProgram:
    """Stack the contributions of one level's ``tasks`` into a :class:`QuadraticProgram`.

    Objectives are summed, equality and inequality rows stacked in the order
    of the tasks (their multipliers follow that order), and boxes
    intersected (variables without one are free). A task's arrays may be
    used without a copy, so tasks return fresh arrays (or read-only ones,
    which are copied).

    Parameters
    ----------
    layout : VariableLayout
        The level's variables.
    tasks : iterable of Task
        The level's tasks, in order.
    label : str
        The problem's name (:attr:`QuadraticProgram.label`).
    singular : bool
        Whether the Hessian may be singular (:attr:`QuadraticProgram.singular`).
    """
    N = layout.size
    P = np.zeros((N, N))
    q = np.zeros(N)
    lower, upper = _free_box(N)
    lb, ub = lower.copy(), upper.copy()
    eq_rows: list[np.ndarray] = []
    eq_rhs: list[np.ndarray] = []
    in_rows: list[np.ndarray] = []
    in_rhs: list[np.ndarray] = []
    boxed: list[slice] = []
    # The builder runs twice per control period: the cheap cases (a diagonal
    # term, a block's first box) skip the general array operations.
    for task in tasks:
        objective = task.objective(layout)
        if objective is not None:
            H, c, i = objective
            if i is None:
                i = slice(0, N)
            if isinstance(H, np.ndarray) and H.ndim == 2:
                P[i, i] += H
            elif i.stop - i.start == 1:
                P[i.start, i.start] += float(H)
            else:  # a diagonal
                P.reshape(-1)[i.start * (N + 1) : i.stop * (N + 1) : N + 1] += H
            if c is not None:
                q[i] += c
        equality = task.equality(layout)
        if equality is not None:
            eq_rows.append(equality.A)
            eq_rhs.append(equality.b)
        inequality = task.inequality(layout)
        if inequality is not None:
            in_rows.append(inequality.G)
            in_rhs.append(inequality.h)
        box = task.bounds(layout)
        if box is not None:
            i = slice(0, N) if box.block is None else box.block
            overlap = False
            for j in boxed:
                if i.start < j.stop and j.start < i.stop:
                    overlap = True
                    break
            if overlap:
                lb[i] = np.maximum(lb[i], box.lower)
                ub[i] = np.minimum(ub[i], box.upper)
            else:
                lb[i] = box.lower
                ub[i] = box.upper
            boxed.append(i)
    return QuadraticProgram(
        P=P,
        q=q,
        A=_stack(eq_rows, N),
        b=_stack(eq_rhs, None),
        G=_stack(in_rows, N),
        h=_stack(in_rhs, None),
        lb=lb,
        ub=ub,
        variable_names=layout.names,
        label=label,
        singular=singular,
    )


@functools.lru_cache(maxsize=64)
def _empty(width: int | None) -> np.ndarray:
    """An empty row block (shape (0, width)) or vector (width None), shared: it holds no data.

    Writeable, because C solvers (daqp) refuse read-only buffers.
    """
    return np.zeros((0, width)) if width is not None else np.zeros(0)


@functools.lru_cache(maxsize=64)
def _free_box(n: int) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    lower.flags.writeable = upper.flags.writeable = False
    return lower, upper


def _stack(parts: list[np.ndarray], width: int | None) -> np.ndarray:
    if not parts:
        return _empty(width)
    if len(parts) == 1 and parts[0].flags.writeable:
        return parts[0]  # a task's fresh array (read-only ones are shared: copied)
    return np.concatenate(parts)


def carry_multipliers(
    y: np.ndarray, mu: np.ndarray, m_eq: int, m_in: int
) -> tuple[np.ndarray, np.ndarray]:
    """Map a warm start's multipliers onto a QP whose task rows changed form.

    From one control period to the next the tracking QP may switch between
    the task equality ``Lambda x = t`` and its band
    (:meth:`hocil_control.tracking_qp.TrackingQPBuilder.band`), whose rows
    ``[Lambda; -Lambda]`` come first in ``G``; the other inequality rows are
    kept in order at the end. The equality multipliers ``y`` (qpsolvers'
    sign, ``P x + q + A^T y + G^T mu = 0``) map to the band's pair of rows as
    ``(y^+, y^-)`` and back as their difference, a KKT point of one form
    mapping to a KKT point of the other when the band has zero width.

    Parameters
    ----------
    y : ndarray, shape (M_eq_old,)
        Equality multipliers of the previous QP.
    mu : ndarray, shape (M_in_old,)
        Inequality multipliers (>= 0) of the previous QP.
    m_eq, m_in : int
        Row counts of the new QP.

    Returns
    -------
    tuple of ndarray
        ``(y, mu)`` of shapes (m_eq,) and (m_in,).
    """
    new_y = np.zeros(m_eq)
    new_mu = np.zeros(m_in)
    old_eq = y.shape[0]
    if old_eq == m_eq and mu.shape[0] == m_in:
        return y.copy(), mu.copy()
    if old_eq and not m_eq:  # equality -> band
        task = np.concatenate([np.maximum(y, 0.0), np.maximum(-y, 0.0)])
        rest = mu
    elif m_eq and not old_eq:  # band -> equality
        band = min(2 * m_eq, mu.shape[0])
        upper, lower = mu[: band // 2], mu[band // 2 : band]
        if upper.shape[0] == m_eq:
            new_y = upper - lower
        task, rest = np.zeros(0), mu[band:]
    else:
        task, rest = np.zeros(0), mu
    keep = min(rest.shape[0], m_in - task.shape[0])
    new_mu[: task.shape[0]] = task[:m_in]
    if keep > 0:
        new_mu[m_in - keep :] = rest[rest.shape[0] - keep :]
    return new_y, new_mu


# --------------------------------------------------------------------------- solving
@dataclass
class SolverResult:
    """What every solver returns for one :class:`QuadraticProgram` (qpsolvers' ``Solution`` style).

    Attributes
    ----------
    x : ndarray, shape (N,)
        The solution (the best estimate if not converged).
    converged : bool
        Whether the solver met its own criterion: an exact solver found the
        optimum; an iterative one reached its tolerance.
    status : str
        The solver's status text (``"optimal"``, ``"infeasible"``,
        ``"converged"``, ``"not converged"``, ...).
    solve_time_s : float
        Wall time of the solve, without assembling the problem, s.
    residual : float
        The solver's residual: the largest constraint violation of ``x``
        (exact solver, TNN) or the natural residual of the KKT system
        (neural solvers); NaN when not computed.
    iterations : int
        Solver iterations or network steps.
    kkt_error : float
        Infinity norm of the QP's KKT residual at ``x`` with the solver's
        multipliers; NaN where unavailable.
    settled : bool
        An online solver solved this call statically from rest (its first
        call): the time is a start-up cost, not a control period's.
    extras : dict
        Solver-specific figures (the TNN's Euler gain, a network's clock).
    """

    x: np.ndarray
    converged: bool
    status: str
    solve_time_s: float
    residual: float = float("nan")
    iterations: int = 0
    kkt_error: float = float("nan")
    settled: bool = False
    extras: dict[str, float] = field(default_factory=dict)


class QPSolver(Protocol):
    """What every registered solver provides (:data:`hocil_control.solvers.SOLVERS`).

    Attributes
    ----------
    name : str
        The registered name.
    exact : bool
        An exact solver's failure to converge means the problem has no
        solution (an infeasible period); an online solver's means it has not
        caught up yet.
    tolerance : float
        The agreement with the exact solution this solver is stated to reach
        on a static problem, in the units of ``x`` (``tests/test_solvers.py``).
    task_accuracy : float
        Task-velocity accuracy of its online output, m/s (0 for an exact
        solver): the tracker treats a slack below it as zero and makes the
        stage-2 band at least this wide.
    """

    name: str
    exact: bool
    tolerance: float
    task_accuracy: float

    def solve(
        self, qp: QuadraticProgram, key: str = "", initial: np.ndarray | None = None
    ) -> SolverResult:
        """Solve ``qp``; ``key`` names the problem whose warm start an online solver keeps.

        ``initial`` (shape (N,)) is a primal start for a cold start of an
        iterative solver (ignored by exact solvers and on warm starts).
        """
        ...

    def reset(self) -> None:
        """Forget every warm start."""
        ...
