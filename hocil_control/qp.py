"""Quadratic programs of the tracking controller, built from small task objects.

Thesis Sec. 2.3.3, Eqs. (2.101)–(2.123). Building is separate from solving:
:class:`TrackingQPBuilder` turns the current Jacobian, desired task velocity
and merged joint-velocity bounds into :class:`QuadraticProgram` instances;
a solver (:mod:`hocil_control.solvers`, :mod:`hocil_control.tnn`) never sees
the tasks, only the matrices.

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
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np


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
        Which problem this is (``"slack"``, ``"tracking"``), for messages.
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
            Equality multipliers.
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
        """Raise ``ValueError`` naming the first non-finite block (bounds may be infinite)."""
        if np.isfinite(self.P).all() and np.isfinite(self.q).all():
            if not (np.isnan(self.lb).any() or np.isnan(self.ub).any()):
                if np.isfinite(self.A).all() and np.isfinite(self.G).all():
                    if np.isfinite(self.b).all() and np.isfinite(self.h).all():
                        return
        for name in ("P", "q", "A", "b", "G", "h"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{self.label or 'QP'}: {name} contains NaN or inf")
        for name in ("lb", "ub"):
            if np.any(np.isnan(getattr(self, name))):
                raise ValueError(f"{self.label or 'QP'}: {name} contains NaN")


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
    """

    c0: float = 0.5
    c1: float = 0.4
    c2: float = 0.5

    def __post_init__(self) -> None:
        for name in ("c0", "c1", "c2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"TrackingWeights.{name} must be finite and >= 0, got {value}")
        if self.c0 == 0.0 and self.c1 == 0.0:
            raise ValueError("TrackingWeights: c0 and c1 cannot both be 0 (the QP is unbounded)")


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
class VelocityBounds:
    """Merged joint-velocity bounds of Eq. (2.100), shape (n,) each, rad/s."""

    lower: np.ndarray
    upper: np.ndarray


# --------------------------------------------------------------------------- tasks
@dataclass
class JointVelocityRegularization:
    """``c0/2 ||theta_dot - theta_dot_ref||^2`` (Eq. 2.101 with ``W = c0 I``).

    With ``reference = None`` this is the thesis' term ``c0/2 ||theta_dot||^2``.
    A joint-space reference (the planned joint velocities with feedback, see
    :class:`hocil_control.tracker.JointReference`) only changes the linear
    cost; it resolves the redundancy towards the plan without touching the
    task constraint.
    """

    weight: float
    reference: np.ndarray | None = None
    joint_weights: np.ndarray | None = None

    def add_to(self, P: np.ndarray, q: np.ndarray, n: int) -> None:
        """Add this term to the objective ``P``, ``q`` (first ``n`` entries: joints)."""
        diagonal = P.reshape(-1)[:: P.shape[0] + 1]
        w = self.weight if self.joint_weights is None else self.weight * self.joint_weights
        diagonal[:n] += w
        if self.reference is not None:
            q[:n] -= w * self.reference


@dataclass
class TaskVelocityError:
    """``c1/2 ||J theta_dot - v_d||^2`` (Eq. 2.104), shapes J (m, n), v_d (m,)."""

    weight: float
    jacobian: np.ndarray
    target: np.ndarray

    gram: np.ndarray | None = None

    def add_to(self, P: np.ndarray, q: np.ndarray, n: int) -> None:
        """Add this term to the objective ``P``, ``q`` (first ``n`` entries: joints)."""
        J = self.jacobian
        P[:n, :n] += self.weight * (J.T @ J if self.gram is None else self.gram)
        q[:n] -= self.weight * (self.target @ J)


@dataclass
class InfinityNormTask:
    """``c2/2 varsigma^2`` with ``varsigma >= |theta_dot_i|`` (Eqs. 2.106–2.110).

    ``E = [[I, -1], [-I, -1]]`` (Eq. 2.110), shape (2n, n + 1).
    """

    weight: float

    def add_to(self, P: np.ndarray, q: np.ndarray, n: int) -> None:
        """Add this term to the objective ``P``, ``q`` (first ``n`` entries: joints)."""
        P[n, n] += self.weight

    @staticmethod
    @functools.cache
    def _constraint(n: int) -> tuple[np.ndarray, np.ndarray]:
        E = np.zeros((2 * n, n + 1))
        E[:n, :n] = np.eye(n)
        E[n:, :n] = -np.eye(n)
        E[:, n] = -1.0
        E.flags.writeable = False
        zeros = np.zeros(2 * n)
        zeros.flags.writeable = False
        return E, zeros

    @staticmethod
    def constraint(n: int) -> tuple[np.ndarray, np.ndarray]:
        """``E`` (shape (2n, n + 1)) and ``0`` (shape (2n,)) of Eq. (2.118), read-only."""
        return InfinityNormTask._constraint(n)


@dataclass
class TaskVelocityConstraint:
    """``Lambda x = v_d - w`` (Eqs. 2.117/2.122), or its band when the slack is active."""

    jacobian: np.ndarray
    target: np.ndarray
    band: float = 0.0

    def rows(self, n_vars: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Equality (A, b) and inequality (G, h) rows; one pair is empty."""
        m, n = self.jacobian.shape
        Lam = np.zeros((m, n_vars))
        Lam[:, :n] = self.jacobian  # Eq. (2.112)
        if self.band <= 0.0:
            return Lam, self.target.copy(), np.zeros((0, n_vars)), np.zeros(0)
        G = np.vstack([Lam, -Lam])
        h = np.concatenate([self.target + self.band, -(self.target - self.band)])
        return np.zeros((0, n_vars)), np.zeros(0), G, h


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
        Diagonal of ``W`` in Eq. (2.101), relative to ``c0`` (None: identity,
        as in the thesis).
    """

    jacobian: np.ndarray
    desired_velocity: np.ndarray
    bounds: VelocityBounds
    joint_names: tuple[str, ...] = field(default=())
    joint_velocity_reference: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    _gram: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def gram(self) -> np.ndarray:
        """``J^T J`` (shape (n, n)), computed once and shared by both stages."""
        if self._gram is None:
            self._gram = self.jacobian.T @ self.jacobian
        return self._gram


class TrackingQPBuilder:
    """Assemble the two stages of the slack hierarchy (or the single QP).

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
        return _variable_names(
            problem.joint_names, problem.jacobian.shape[1], self.options.infinity_norm
        )

    def slack_stage(self, problem: TrackingProblem) -> QuadraticProgram:
        """Stage 1 (Eqs. 2.119–2.120) with ``w`` eliminated: a bounded least squares.

        Returns
        -------
        QuadraticProgram
            Variables ``theta_dot`` (shape (n,)); ``P = J^T J`` is only
            positive semidefinite, so the solver must tolerate a singular
            Hessian (daqp's proximal mode, the TNN's proximal outer layer).
        """
        J, v = problem.jacobian, problem.desired_velocity
        n = J.shape[1]
        return QuadraticProgram(
            P=problem.gram.copy(),
            q=-(J.T @ v),
            A=np.zeros((0, n)),
            b=np.zeros(0),
            G=np.zeros((0, n)),
            h=np.zeros(0),
            lb=problem.bounds.lower.astype(float).copy(),
            ub=problem.bounds.upper.astype(float).copy(),
            variable_names=self.variable_names(problem)[:n],
            label="slack",
        )

    def tracking_stage(
        self,
        problem: TrackingProblem,
        slack: np.ndarray | None = None,
        band: float | None = None,
        slack_tolerance: float | None = None,
    ) -> QuadraticProgram:
        """Stage 2 (Eqs. 2.121–2.123), or the single QP of Eq. (2.116) when ``slack`` is None.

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
            Override of ``options.slack_tolerance``: the slack norm above
            which the band replaces the equality.

        Returns
        -------
        QuadraticProgram
            Variables ``(theta_dot, varsigma)`` or ``theta_dot``.
        """
        J, v = problem.jacobian, problem.desired_velocity
        n = J.shape[1]
        inf_norm = self.options.infinity_norm
        n_vars = n + 1 if inf_norm else n
        P = np.zeros((n_vars, n_vars))
        q = np.zeros(n_vars)
        w = self.weights
        JointVelocityRegularization(
            w.c0, problem.joint_velocity_reference, problem.joint_weights
        ).add_to(P, q, n)
        # Eq. (2.113) uses v_d in the c1 term; with the slack the reachable
        # target is v_d - w and both agree when w = 0.
        target = v if slack is None else v - slack
        TaskVelocityError(w.c1, J, target, problem.gram).add_to(P, q, n)
        half_width = 0.0
        slack_norm = 0.0 if slack is None else float(np.linalg.norm(slack))
        tolerance = self.options.slack_tolerance if slack_tolerance is None else slack_tolerance
        if slack_norm > tolerance:
            half_width = self.options.band if band is None else band
            half_width = max(half_width, self.options.band_relative * slack_norm)
        A, b, G, h = TaskVelocityConstraint(J, target, half_width).rows(n_vars)
        lb = np.empty(n_vars)
        ub = np.empty(n_vars)
        lb[:n] = problem.bounds.lower
        ub[:n] = problem.bounds.upper
        if inf_norm:
            InfinityNormTask(w.c2).add_to(P, q, n)
            E, e0 = InfinityNormTask.constraint(n)
            G = np.concatenate([G, E]) if G.shape[0] else E.copy()
            h = np.concatenate([h, e0]) if h.shape[0] else e0.copy()
            # varsigma never needs to exceed the largest admissible |theta_dot_i|,
            # so this bound keeps E x <= 0 from restricting theta_dot (Eq. 2.115).
            lb[n] = 0.0
            ub[n] = max(-float(lb[:n].min()), float(ub[:n].max()))
        return QuadraticProgram(
            P=P,
            q=q,
            A=A,
            b=b,
            G=G,
            h=h,
            lb=lb,
            ub=ub,
            variable_names=self.variable_names(problem),
            label="tracking",
        )


@functools.lru_cache(maxsize=64)
def _variable_names(joint_names: tuple[str, ...], n: int, infinity_norm: bool) -> tuple[str, ...]:
    names = joint_names or tuple(f"theta_dot_{i}" for i in range(n))
    out = tuple(f"d_{name}" for name in names)
    return (*out, "varsigma") if infinity_norm else out
