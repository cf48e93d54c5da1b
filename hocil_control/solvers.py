"""Every QP solver of the controllers, in one registry, behind one protocol.

A solver takes a :class:`~hocil_control.qp.QuadraticProgram` and returns a
:class:`~hocil_control.qp.SolverResult` (:class:`~hocil_control.qp.QPSolver`);
the ``key`` of a call names the problem whose warm start an online solver
keeps (the tracker's ``"slack"`` and ``"tracking"`` levels, a scenario's
single level). Registered names (:data:`SOLVERS`, ``hocil run --solver NAME``,
the scenario files' controller lists):

================  ===========================================================
``reference``     daqp, a dual active-set solver, called natively: exact
``tnn``           the two-timescale network of Sec. 2.3.4, online
                  (:mod:`hocil_control.tnn_stage`)
``vprnn``         the varying-parameter RNN of Sec. 2.2.3 (Eqs. 2.60–2.63)
``vpznn``         the varying-parameter ZNN of Sec. 2.1.4 (Eqs. 2.27–2.30)
``gradient_rnn``  the gradient-descent RNN of Eq. (2.31), the thesis' baseline
================  ===========================================================

The three networks of :mod:`hocil_control.multitask.neural` solve bounded
linear systems; they reach every QP through the one KKT function
:func:`hocil_control.kkt.kkt_system` (:class:`hocil_control.kkt.NeuralQPSolver`).

The reference solver
--------------------
The tracker solves two small QPs per control period (10 variables, up to 24
inequality rows). Measured on this machine (``shared/NOTES.md`` and
``tools/bench_control.py``): daqp is exact (active set, no tolerance-driven
error in the null space of ``J``) and the fastest candidate, 30–45 us per
call through :func:`qpsolvers.solve_qp` and about 20 us called natively;
piqp takes 90–110 us and needs tight tolerances to agree at 1e-6. The
reference solver therefore calls daqp natively by default; any other
qpsolvers backend can be chosen by name and goes through
:func:`qpsolvers.solve_problem`. A QP whose Hessian is singular (stage 1 of
the slack hierarchy, :attr:`~hocil_control.qp.QuadraticProgram.singular`) is
solved with daqp's proximal-point iterations (``eps_prox``), which converge to
an exact minimiser.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocil.errors import SolverConfigError
from hocil.registry import Registry
from hocil_control.kkt import NeuralQPSolver
from hocil_control.multitask import neural
from hocil_control.qp import QPSolver, QuadraticProgram, SolverResult
from hocil_control.tnn import TNNConfig
from hocil_control.tnn_stage import TNNStageSolver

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
#: The status of a QP whose Hessian is not positive semidefinite.
NONCONVEX = _DAQP_EXIT[-5]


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
    exact = True
    #: daqp meets the KKT conditions to rounding (measured: 1e-15 on the
    #: tracking QPs); the agreement of two exact solutions is set by the
    #: problem's conditioning, so the stated tolerance is that of the tests.
    tolerance = 1e-9
    task_accuracy = 0.0

    def __init__(
        self, backend: str = "daqp", singular_proximal: float = 1e-6, diagnostics: bool = True
    ) -> None:
        if backend != "daqp":
            import qpsolvers

            if backend not in qpsolvers.available_solvers:
                raise SolverConfigError(
                    f"QP solver '{backend}' is not available; "
                    f"installed: {', '.join(qpsolvers.available_solvers)}"
                )
        self.backend = backend
        self.singular_proximal = singular_proximal
        self.diagnostics = diagnostics

    def reset(self) -> None:
        """Nothing to forget: every call solves from scratch."""

    def solve(
        self, qp: QuadraticProgram, key: str = "", initial: np.ndarray | None = None
    ) -> SolverResult:
        """Solve ``qp`` exactly (``key`` and ``initial`` do not apply)."""
        if self.diagnostics:
            qp.check_finite()
        if self.backend == "daqp":
            return self._solve_daqp(qp)
        return self._solve_qpsolvers(qp)

    def _solve_daqp(self, qp: QuadraticProgram) -> SolverResult:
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
        # eta_prox is the proximal iterations' stopping tolerance; daqp's
        # automatic choice left errors of up to 4e-6 m/s in the slack.
        settings = {"eps_prox": self.singular_proximal, "eta_prox": 1e-12} if qp.singular else {}
        start = time.perf_counter()
        x, _, flag, info = daqp.solve(qp.P, qp.q, rows, upper, lower, sense, **settings)
        elapsed = time.perf_counter() - start
        x = np.asarray(x, dtype=float)
        residual = kkt = float("nan")
        if self.diagnostics:
            lam = np.asarray(info.get("lam", np.zeros(upper.shape[0])), dtype=float)
            kkt = qp.kkt_error(x, lam[n : n + m_eq], lam[n + m_eq :], lam[:n])
            residual = qp.violation(x)
        return SolverResult(
            x=x,
            converged=flag in (1, 2),
            status=_DAQP_EXIT.get(int(flag), f"daqp exit flag {flag}"),
            solve_time_s=elapsed,
            residual=residual,
            kkt_error=kkt,
            iterations=int(info.get("iterations", 0)),
        )

    def _solve_qpsolvers(self, qp: QuadraticProgram) -> SolverResult:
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
        return SolverResult(
            x=x,
            converged=ok,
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


# --------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class SolverOptions:
    """What a solver factory gets.

    Attributes
    ----------
    period : float
        The control period, s: an online network integrates this much
        network time per call (or ``network_time``) and estimates the
        problem's rate of change over it.
    config : mapping
        Per solver name, fields of its configuration class
        (:attr:`SolverEntry.config_class`) over the class's defaults, e.g.
        ``{"tnn": {"steps_per_period": 200}, "vprnn": {"proximal": 1e-4}}``;
        entries for other solvers are ignored, so one mapping serves a
        solver and its check solver.
    diagnostics : bool
        The reference solver's NaN checks and KKT figures.
    network_time : float, optional
        Network seconds per call of a neural solver (None: ``period``).
    settle : bool
        Let a neural solver settle on its first call (solve that system
        statically from rest) before running online; the TNN always settles.
    """

    period: float = 1e-3
    config: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    diagnostics: bool = False
    network_time: float | None = None
    settle: bool = True

    def for_solver(self, name: str) -> dict[str, Any]:
        """The configuration fields given for solver ``name``."""
        return dict(self.config.get(name, {}))


@dataclass(frozen=True)
class SolverEntry:
    """A registered solver.

    Attributes
    ----------
    factory : callable
        ``factory(options, config) -> QPSolver``, ``config`` the merged
        fields of :attr:`config_class`.
    config_class : type or None
        The dataclass of the solver's parameters (None: none), which the
        scenario files' solver sections are validated against.
    check : str
        The solver ``--check-solver`` compares this one with.
    description : str
        One line for messages and ``--help``.
    """

    factory: Callable[[SolverOptions, dict[str, Any]], QPSolver]
    config_class: type | None = None
    check: str = "reference"
    description: str = ""

    def config(self, name: str, options: SolverOptions) -> Any:
        """The solver's configuration object for ``options`` (None without a class).

        Raises
        ------
        SolverConfigError
            If a field is unknown or its value invalid.
        """
        if self.config_class is None:
            return None
        try:
            return self.config_class(**options.for_solver(name))
        except TypeError as exc:
            raise SolverConfigError(f"solver {name!r}: {exc}") from exc


#: Every solver by name (``hocil run --solver NAME``, scenario controllers).
SOLVERS: Registry[SolverEntry] = Registry("solver")


def _reference(options: SolverOptions, config: Any) -> QPSolver:
    return ReferenceSolver(diagnostics=options.diagnostics)


def _tnn(options: SolverOptions, config: Any) -> QPSolver:
    return TNNStageSolver(config)


def _network(
    name: str, network: Callable[[Any], neural.NetworkSolver]
) -> Callable[[SolverOptions, Any], QPSolver]:
    def factory(options: SolverOptions, config: Any) -> QPSolver:
        return NeuralQPSolver(
            name,
            lambda: network(config),
            period=options.period,
            network_time=options.network_time,
            settle=options.settle,
            tolerance=NETWORK_TOLERANCE,
        )

    return factory


#: The networks' stated agreement with daqp on a static QP (units of ``x``):
#: settled from rest to a natural residual of 1e-9, the worst measured over
#: tests/test_solvers.py's levels was 5.6e-8 (gradient RNN, OP-swab).
NETWORK_TOLERANCE = 1e-6

SOLVERS.add("reference", SolverEntry(_reference, check="tnn", description="daqp, exact"))
SOLVERS.add(
    "tnn",
    SolverEntry(_tnn, TNNConfig, description="the two-timescale network of Sec. 2.3.4, online"),
)
for _name, _network_class, _config_class, _description in (
    ("vprnn", neural.VPRNNSolver, neural.VPRNNConfig, "varying-parameter RNN, Eqs. (2.60)-(2.63)"),
    ("vpznn", neural.VPZNNSolver, neural.VPZNNConfig, "varying-parameter ZNN, Eqs. (2.27)-(2.30)"),
    ("gradient_rnn", neural.GradientRNNSolver, neural.GradientRNNConfig, "gradient RNN, Eq. 2.31"),
):
    SOLVERS.add(
        _name,
        SolverEntry(
            _network(_name, _network_class), _config_class, description=f"the {_description}"
        ),
    )


def make_solver(name: str, options: SolverOptions | None = None) -> QPSolver:
    """The solver registered as ``name``, configured by ``options``.

    Raises
    ------
    UnknownNameError
        If ``name`` is not registered (the message lists the known names).
    SolverConfigError
        If a configuration field of ``options`` is invalid.
    """
    options = options or SolverOptions()
    entry = SOLVERS.get(name)
    return entry.factory(options, entry.config(name, options))


__all__ = [
    "NONCONVEX",
    "SOLVERS",
    "ReferenceSolver",
    "SolverEntry",
    "SolverOptions",
    "make_solver",
]
