"""Reference QP solver and the common solver interface of the tracker.

The tracker solves two small QPs per control period (10 variables, up to 24
inequality rows). Measured on this machine (``shared/NOTES.md`` and
``tools/bench_control.py``): daqp, a dual active-set solver, is exact
(active set, no tolerance-driven error in the null space of ``J``) and the
fastest candidate, 30–45 us per call through :func:`qpsolvers.solve_qp` and
about 20 us called natively; piqp takes 90–110 us and needs tight
tolerances to agree at 1e-6. The reference solver therefore calls daqp
natively by default; any other qpsolvers backend can be chosen by name and
goes through :func:`qpsolvers.solve_qp`.

Stage 1 of the slack hierarchy has a singular Hessian ``J^T J``; daqp handles
it with its proximal-point iterations (``eps_prox``), which converge to an
exact minimiser.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hocil.registry import Registry
from hocil_control.qp import QuadraticProgram

#: daqp's representation of an infinite bound.
_DAQP_INF = 1e30
_DAQP_EQUALITY = 5
_DAQP_EXIT = {
    1: "optimal",
    2: "optimal (soft constraints)",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "non-convex",
    -6: "initial point infeasible",
}


@dataclass
class QPSolution:
    """Result of one QP solve.

    Attributes
    ----------
    x : ndarray, shape (N,)
        Primal solution (best estimate if not optimal).
    success : bool
        True if the solver reports an optimal solution.
    status : str
        Solver status text.
    solve_time_s : float
        Wall time of the call, s.
    residual : float
        Largest constraint violation of ``x``.
    kkt_error : float
        Infinity norm of the KKT residual, NaN if multipliers are unavailable.
    iterations : int
        Solver iterations or network steps.
    """

    x: np.ndarray
    success: bool
    status: str
    solve_time_s: float
    residual: float
    kkt_error: float = float("nan")
    iterations: int = 0
    extras: dict[str, float] = field(default_factory=dict)


class StageSolver(Protocol):
    """What the tracker needs from a solver: solve one QP of a named stage."""

    name: str

    def solve(self, qp: QuadraticProgram, stage: str) -> QPSolution:
        """Solve ``qp``; ``stage`` keys the warm start of online solvers."""
        ...

    def reset(self) -> None:
        """Forget warm-start state."""
        ...


class ReferenceSolver:
    """Exact QP solver: daqp (native) or any qpsolvers backend.

    Parameters
    ----------
    backend : str
        ``"daqp"`` (native call, default) or a :mod:`qpsolvers` solver name.
    singular_proximal : float
        daqp's ``eps_prox`` for QPs whose Hessian is singular (stage 1).
    diagnostics : bool
        Check the data for NaN and compute the residual and KKT error of every
        solution (about 60 us per call). The tracker validates its inputs
        once per period and turns this off on its hot path.
    """

    name = "reference"

    def __init__(
        self, backend: str = "daqp", singular_proximal: float = 1e-6, diagnostics: bool = True
    ) -> None:
        if backend != "daqp":
            import qpsolvers

            if backend not in qpsolvers.available_solvers:
                raise ValueError(
                    f"QP solver '{backend}' is not available; "
                    f"installed: {', '.join(qpsolvers.available_solvers)}"
                )
        self.backend = backend
        self.singular_proximal = singular_proximal
        self.diagnostics = diagnostics

    def reset(self) -> None:
        """Nothing to forget: every call solves from scratch."""

    def solve(self, qp: QuadraticProgram, stage: str = "") -> QPSolution:
        """Solve ``qp`` exactly; see :class:`QPSolution`."""
        if self.diagnostics:
            qp.check_finite()
        if self.backend == "daqp":
            return self._solve_daqp(qp, stage)
        return self._solve_qpsolvers(qp)

    def _solve_daqp(self, qp: QuadraticProgram, stage: str) -> QPSolution:
        import daqp

        n = qp.n_variables
        m_eq, m_in = qp.A.shape[0], qp.G.shape[0]
        if m_eq and m_in:
            rows = np.concatenate((qp.A, qp.G))
        else:
            rows = qp.A if m_eq else qp.G
        upper = np.concatenate((np.minimum(qp.ub, _DAQP_INF), qp.b, qp.h))
        lower = np.concatenate((np.maximum(qp.lb, -_DAQP_INF), qp.b, _minus_inf(m_in)))
        # daqp stores its working set in ``sense``, so it gets a fresh copy.
        sense = _daqp_sense(n, m_eq, m_in).copy()
        # Stage 1 (label "slack") is the one QP whose Hessian J^T J is singular.
        singular = qp.label == "slack" or stage == "slack"
        # eta_prox is the proximal iterations' stopping tolerance; daqp's
        # automatic choice left errors of up to 4e-6 m/s in the slack.
        settings = {"eps_prox": self.singular_proximal, "eta_prox": 1e-12} if singular else {}
        start = time.perf_counter()
        x, _, flag, info = daqp.solve(qp.P, qp.q, rows, upper, lower, sense, **settings)
        elapsed = time.perf_counter() - start
        x = np.asarray(x, dtype=float)
        residual = kkt = float("nan")
        if self.diagnostics:
            lam = np.asarray(info.get("lam", np.zeros(upper.shape[0])), dtype=float)
            m_eq = qp.A.shape[0]
            kkt = qp.kkt_error(x, lam[n : n + m_eq], lam[n + m_eq :], lam[:n])
            residual = qp.violation(x)
        return QPSolution(
            x=x,
            success=flag in (1, 2),
            status=_DAQP_EXIT.get(int(flag), f"daqp exit flag {flag}"),
            solve_time_s=elapsed,
            residual=residual,
            kkt_error=kkt,
            iterations=int(info.get("iterations", 0)),
        )

    def _solve_qpsolvers(self, qp: QuadraticProgram) -> QPSolution:
        import qpsolvers

        problem = qpsolvers.Problem(
            qp.P,
            qp.q,
            qp.G if qp.G.shape[0] else None,
            qp.h if qp.G.shape[0] else None,
            qp.A if qp.A.shape[0] else None,
            qp.b if qp.A.shape[0] else None,
            qp.lb,
            qp.ub,
        )
        start = time.perf_counter()
        solution = qpsolvers.solve_problem(problem, solver=self.backend)
        elapsed = time.perf_counter() - start
        ok = bool(solution.found) and solution.x is not None
        x = np.asarray(solution.x, dtype=float) if ok else np.zeros(qp.n_variables)
        kkt = float("nan")
        if ok and solution.y is not None and solution.z is not None and solution.z_box is not None:
            y = solution.y if qp.A.shape[0] else np.zeros(0)
            z = solution.z if qp.G.shape[0] else np.zeros(0)
            kkt = qp.kkt_error(x, y, z, solution.z_box)
        return QPSolution(
            x=x,
            success=ok,
            status="optimal" if ok else "not solved",
            solve_time_s=elapsed,
            residual=qp.violation(x),
            kkt_error=kkt,
        )


@functools.lru_cache(maxsize=32)
def _daqp_sense(n: int, m_eq: int, m_in: int) -> np.ndarray:
    sense = np.zeros(n + m_eq + m_in, dtype=np.int32)
    sense[n : n + m_eq] = _DAQP_EQUALITY
    return sense


@functools.lru_cache(maxsize=32)
def _minus_inf(m: int) -> np.ndarray:
    return np.full(m, -_DAQP_INF)


#: ``factory(steps_per_period=..., eps_x=..., diagnostics=...) -> StageSolver``.
SolverFactory = Callable[..., StageSolver]
#: The tracker's stage solvers by name (``hocil run --solver NAME``).
SOLVERS: Registry[SolverFactory] = Registry("solver")


@SOLVERS.register("tnn")
def _tnn(
    steps_per_period: int = 60, eps_x: float | None = None, diagnostics: bool = False
) -> StageSolver:
    """The two-timescale network of Sec. 2.3.4, run online (``steps_per_period`` per period)."""
    from hocil_control.tnn import TNNConfig
    from hocil_control.tnn_stage import TNNStageSolver

    config = TNNConfig(steps_per_period=int(steps_per_period))
    if eps_x is not None:
        config = dataclasses.replace(config, eps_x=float(eps_x))
    return TNNStageSolver(config)


@SOLVERS.register("reference")
def _reference(
    steps_per_period: int = 60, eps_x: float | None = None, diagnostics: bool = False
) -> StageSolver:
    """The exact reference solver (native daqp); the network options do not apply."""
    return ReferenceSolver(diagnostics=diagnostics)


def make_solver(
    name: str, diagnostics: bool = False, tnn_steps: int = 60, tnn_eps_x: float | None = None
) -> StageSolver:
    """A stage solver by registered name (``tnn_steps`` network steps per period)."""
    return SOLVERS.get(name)(steps_per_period=tnn_steps, eps_x=tnn_eps_x, diagnostics=diagnostics)
