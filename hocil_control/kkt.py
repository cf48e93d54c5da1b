"""From a QP to the neural solvers: the one KKT function, and the networks as QP solvers.

The recurrent networks of :mod:`hocil_control.multitask.neural` (VPRNN,
VP-ZNN, gradient RNN) solve the variational inequality of a bounded linear
system ``W z = l, z in Omega`` (:class:`~hocil_control.multitask.neural.BoundedLinearSystem`).
:func:`kkt_system` writes the KKT conditions of any
:class:`~hocil_control.qp.QuadraticProgram`
``min 1/2 x^T P x + q^T x``, ``A x = b``, ``G x <= h``, ``lb <= x <= ub`` as
one, with ``z = (x, nu, mu)``::

        [ P  -A^T  G^T ]        [ -q ]
    W = [ A    0    0  ],   l = [  b ],   x in [lb, ub], nu free, mu >= 0
        [-G    0    0  ]        [ -h ]

Sign convention (that of neural.py): ``F(z) = W z - l`` and the VI asks
``F_i = 0`` for a free entry, ``F_i >= 0`` at a lower and ``F_i <= 0`` at an
upper bound. The rows of ``nu`` read ``A x = b``; those of ``mu`` read
``h - G x >= 0`` with equality where ``mu > 0`` (complementarity); the rows
of ``x`` read ``P x + q - A^T nu + G^T mu = 0`` where no bound is active,
so ``nu = -y`` and ``mu = z`` in qpsolvers' convention
``P x + q + A^T y + G^T z + z_box = 0`` (``nu`` is the Lagrange multiplier
of the thesis' Lagrangians, Eqs. 2.24 and 2.57). The symmetric part of ``W``
is ``diag(P, 0, 0)``: ``F`` is monotone exactly when the QP is convex, which
the projection networks need. Without inequality rows this is the thesis'
``B l = P`` of Eq. (2.26) (OP-swab, rows of ``xi`` negated) and ``W z = l``
of Eq. (2.59) (RAMIS) block by block.

:class:`NeuralQPSolver` runs a network on a QP per call, online: warm-started
from the previous call's ``z`` of the same key, integrating one control
period of network time (or ``network_time``), with the feed-forward rates
``W_dot``, ``l_dot`` of Eqs. (2.29)/(2.63) estimated by a backward difference
over the control period.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hocil.errors import SolverConfigError
from hocil_control.multitask.neural import BoundedLinearSystem, NetworkSolver
from hocil_control.qp import QuadraticProgram, SolverResult, carry_multipliers


def kkt_system(
    qp: QuadraticProgram,
    previous: BoundedLinearSystem | None = None,
    dt: float | None = None,
) -> BoundedLinearSystem:
    """The KKT conditions of ``qp`` as a bounded linear system (module docstring).

    Parameters
    ----------
    qp : QuadraticProgram
        N variables, M_eq equalities, M_in inequalities.
    previous : BoundedLinearSystem, optional
        The system of the previous control period; with ``dt`` and the same
        size it gives the backward-difference rates ``W_dot``, ``l_dot``.
    dt : float, optional
        Time since ``previous``, s.

    Returns
    -------
    BoundedLinearSystem
        ``W`` shape (N + M_eq + M_in, N + M_eq + M_in), ``z = (x, nu, mu)``.
    """
    n, m_eq, m_in = qp.n_variables, qp.A.shape[0], qp.G.shape[0]
    size = n + m_eq + m_in
    W = np.zeros((size, size))
    W[:n, :n] = qp.P
    eq, ineq = slice(n, n + m_eq), slice(n + m_eq, size)
    if m_eq:
        W[:n, eq] = -qp.A.T
        W[eq, :n] = qp.A
    if m_in:
        W[:n, ineq] = qp.G.T
        W[ineq, :n] = -qp.G
    rhs = np.concatenate([-qp.q, qp.b, -qp.h])
    lower = np.concatenate([qp.lb, _free(m_eq), np.zeros(m_in)])
    upper = np.concatenate([qp.ub, -_free(m_eq), -_free(m_in)])
    W_dot = l_dot = None
    if previous is not None and dt is not None and dt > 0.0 and previous.W.shape == W.shape:
        W_dot = (W - previous.W) / dt
        l_dot = (rhs - previous.l) / dt
    return BoundedLinearSystem(
        W=W,
        l=rhs,
        lower=lower,
        upper=upper,
        W_dot=W_dot,
        l_dot=l_dot,
        labels=_labels(qp.variable_names, n, m_eq, m_in),
    )


@functools.lru_cache(maxsize=64)
def _free(m: int) -> np.ndarray:
    return np.full(m, -np.inf)


@functools.lru_cache(maxsize=64)
def _labels(names: tuple[str, ...], n: int, m_eq: int, m_in: int) -> tuple[str, ...]:
    primal = names if len(names) == n else tuple(f"x_{i}" for i in range(n))
    return (
        *primal,
        *(f"nu_{i}" for i in range(m_eq)),
        *(f"mu_{i}" for i in range(m_in)),
    )


def qp_solution(qp: QuadraticProgram, z: np.ndarray) -> tuple[np.ndarray, float]:
    """``x`` and the QP's KKT error of a network state ``z = (x, nu, mu)``.

    The box multipliers are absorbed by the projection; they are recovered
    from the stationarity residual where the projection is active
    (``x - F_x`` outside the box, the VI's sense of an active bound).
    """
    n, m_eq = qp.n_variables, qp.A.shape[0]
    x = z[:n]
    y = -z[n : n + m_eq]
    mu = z[n + m_eq :]
    stationarity = qp.P @ x + qp.q + qp.A.T @ y + qp.G.T @ mu
    u = x - stationarity
    z_box = np.where((u >= qp.ub) | (u <= qp.lb), -stationarity, 0.0)
    return x, qp.kkt_error(x, y, mu, z_box)


@dataclass
class _Warm:
    """What an online network keeps between calls of one key."""

    z: np.ndarray
    system: BoundedLinearSystem
    m_eq: int
    m_in: int


class NeuralQPSolver:
    """A recurrent network of :mod:`~hocil_control.multitask.neural` as a QP solver.

    Each key (a level of the hierarchy) gets its own network (its own clock
    ``t`` of the varying gain). The first call of a key either settles the
    network on that QP statically, from ``initial`` or rest (``settle``), or
    integrates online from ``initial``; every later call integrates
    ``network_time`` seconds online from the previous ``z``. When the QP's
    constraint rows change form between calls (the tracking band), the
    multipliers are carried over by :func:`~hocil_control.qp.carry_multipliers`.

    Parameters
    ----------
    name : str
        The registered name.
    make_network : callable
        A fresh network per key.
    period : float
        Control period, s (the rates' time base).
    network_time : float, optional
        Network seconds per call (None: ``period``, the thesis' online mode).
    settle : bool
        Settle on the first call of a key.
    tolerance : float
        The stated agreement with the exact solution (units of ``x``).
    task_accuracy : float
        Task-velocity accuracy of the online output, m/s (see
        :class:`~hocil_control.qp.QPSolver`).
    """

    exact = False

    def __init__(
        self,
        name: str,
        make_network: Callable[[], NetworkSolver],
        period: float,
        network_time: float | None = None,
        settle: bool = True,
        tolerance: float = 1e-6,
        task_accuracy: float = 0.0,
    ) -> None:
        for label, value in (("period", period), ("network_time", network_time or period)):
            if not (math.isfinite(value) and value > 0.0):
                raise SolverConfigError(f"{name}: {label} must be positive, got {value!r}")
        self.name = name
        self.make_network = make_network
        self.period = float(period)
        self.network_time = float(network_time or period)
        self.settle = settle
        self.tolerance = tolerance
        self.task_accuracy = task_accuracy
        self._networks: dict[str, NetworkSolver] = {}
        self._warm: dict[str, _Warm] = {}

    def reset(self) -> None:
        """Forget every key's network, clock and warm start."""
        self._networks.clear()
        self._warm.clear()

    def network(self, key: str = "") -> NetworkSolver:
        """The network of ``key`` (created on first use)."""
        if key not in self._networks:
            self._networks[key] = self.make_network()
        return self._networks[key]

    def solve(
        self, qp: QuadraticProgram, key: str = "", initial: np.ndarray | None = None
    ) -> SolverResult:
        """One call of the network of ``key`` on ``qp`` (see the class docstring)."""
        network = self.network(key)
        n, m_eq, m_in = qp.n_variables, qp.A.shape[0], qp.G.shape[0]
        warm = self._warm.get(key)
        settled = False
        if warm is None:
            system = kkt_system(qp)
            z0 = None
            if initial is not None:
                z0 = np.concatenate([initial, np.zeros(m_eq + m_in)])
            if self.settle:
                solution = network.solve(system, z0=z0)
                settled = True
            else:
                solution = network.solve(system, z0=z0, duration=self.network_time)
        else:
            system = kkt_system(qp, warm.system, self.period)
            z0 = warm.z
            if z0.shape[0] != system.size:
                z0 = _carry(warm, n, m_eq, m_in)
            solution = network.solve(system, z0=z0, duration=self.network_time)
        z = np.asarray(solution.z, dtype=float)
        self._warm[key] = _Warm(z.copy(), system, m_eq, m_in)
        x, kkt = qp_solution(qp, z)
        return SolverResult(
            x=x.copy(),
            converged=bool(solution.converged),
            status="converged" if solution.converged else "not converged",
            solve_time_s=float(solution.solve_time_s),
            residual=float(solution.residual),
            iterations=int(solution.iterations),
            kkt_error=kkt,
            settled=settled,
            extras={"network_time_s": float(solution.network_time)},
        )


def _carry(warm: _Warm, n: int, m_eq: int, m_in: int) -> np.ndarray:
    """The previous ``z`` on a QP of the same variables whose rows changed form."""
    z = warm.z
    if z.shape[0] < n:
        return np.zeros(n + m_eq + m_in)
    y = -z[n : n + warm.m_eq]
    mu = z[n + warm.m_eq : n + warm.m_eq + warm.m_in]
    new_y, new_mu = carry_multipliers(y, mu, m_eq, m_in)
    return np.concatenate([z[:n], -new_y, new_mu])


__all__ = ["NeuralQPSolver", "kkt_system", "qp_solution"]
