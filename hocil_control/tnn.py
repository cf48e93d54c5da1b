"""Two-timescale multilayer recurrent neural network (TNN) QP solver.

Thesis Sec. 2.3.4, Eqs. (2.124)–(2.132). The network solves

    min 1/2 x^T P x + q^T x   s.t.   A x = b,   G x <= h,   lb <= x <= ub

with an output layer ``x`` (the decision vector) driven by a hidden layer
``y`` (the SQP direction of Eq. 2.125) and hidden dual layers ``mu`` (for
``g(x) = (G x - h, x - ub, lb - x) <= 0``) and ``nu`` (for
``h(x) = A x - b = 0``)::

    eps_x dx/dt  = y                                         (2.126)
    eps_y dy/dt  = F_y(x, y, mu, nu)                         (2.127)
    eps_y dmu/dt = F_mu(x, y, mu, nu)                        (2.128)
    eps_y dnu/dt = F_nu(x, y, mu, nu)                        (2.129)

Corrections to the thesis
-------------------------
* Eqs. (2.130)–(2.132) and the line above them state ``grad g(x) = Lambda``
  and ``grad h(x) = E``; with ``g(x) = E x`` and ``h(x) = Lambda x - v_d``
  (Eq. 2.124) it is the other way round, ``grad g = E^T`` and
  ``grad h = Lambda^T`` (gradients as columns, Eq. 2.125's convention).
  Likewise ``grad f(x) = Q x + b`` (the thesis writes ``H x + b``, confusing
  the QP Hessian with the SQP matrix ``H``).
* The box of merged joint-velocity bounds (Eq. 2.118) is part of ``g``.

Why not the network as printed
------------------------------
With ``H`` equal to the QP Hessian the printed network is locally unstable or
marginal (``shared/NOTES.md``: 0 of 199 instances converged), and stage 1 of
the slack hierarchy has a singular Hessian ``J^T J``, for which the direction
QP (2.125) is not even strictly convex. We therefore use

1. **a proximal SQP matrix** ``H = P + lambda I`` (``lambda > 0``). Then the
   direction QP (2.125) is strongly convex for every ``P >= 0``, and its
   solution ``y*(x)`` is the proximal-point step: ``x + y*(x)`` is the
   proximal map of the QP at ``x``. Its fixed points (``y* = 0``) are
   exactly the KKT points of the QP, whatever ``lambda``; ``lambda`` only
   sets the speed. With ``eps_x dx/dt = y*(x)`` the slow layer is the
   continuous proximal-point method, which converges to a solution of any
   convex QP (Rockafellar, SIAM J. Control Optim. 14(5), 1976), also a
   singular one, where it converges to *a* minimiser.
2. **an augmented-Lagrangian fast layer.** For fixed ``x`` the hidden layers
   are the primal-dual gradient flow of the proximal augmented Lagrangian of
   the direction QP (Dhingra, Khong and Jovanović, "The proximal augmented
   Lagrangian method for nonsmooth composite optimization", IEEE TAC 64(7),
   2019), which is globally exponentially stable for a strongly convex
   objective. With ``z = x + y`` and penalty ``rho > 0``::

       F_y  = -(H y + grad f(x) + A^T (nu + rho (A z - b))
                + C^T [mu + rho (C z - d)]^+)
       F_mu = ([mu + rho (C z - d)]^+ - mu) / rho
       F_nu = A z - b

   where ``C z <= d`` stacks ``G`` and the finite box rows. At ``rho = 1``
   ``F_mu`` and ``F_nu`` are the thesis' Eqs. (2.131)–(2.132) verbatim; the
   only change is the augmented multiplier estimate in ``F_y`` (2.130),
   which is what turns the saddle flow from marginal into exponentially
   stable.

The two timescales (``eps_y < eps_x``) let the fast layer settle on
``y*(x)`` while ``x`` moves. Only their ratio matters in discrete time: the
network is integrated by explicit Euler in *network time*, with the
fast-layer gain ``dt / eps_y = step_scale / L`` chosen from a bound ``L`` on
the fast layer's Lipschitz constant (automatic step rule, below).

Parameters (measured, not the thesis')
--------------------------------------
The thesis gives ``eps_x = 0.04``, ``eps_y = 0.006`` (Sec. 2.3.5) for its
continuous-time network. We keep ``eps_y = 0.006`` and use
``eps_x = 0.012``, a faster output layer, because online use gives the
network only a fixed number of steps per period: on the circle
(``hocil run --source circle --duration 8 --check-solver [--tnn-eps-x 0.04]``)
the agreement with daqp after the 5 s warm-up is 4e-7 rad/s with 0.012 and
1.7e-4 rad/s with 0.04 at 60 steps per period; 0.04 needs about 200 steps
(``--tnn-steps 200``) to meet the 1e-4 target. ``lambda`` (``proximal``) and
``rho`` (``penalty``) were chosen on the slowest mode of the linearised Euler
map of a circle QP (``python tools/tnn_spectrum.py --proximal 0.1 3``:
892 steps at ``lambda = 0.1``, 231 at the default ``lambda = 3``,
``rho = 0.3``). At ``eps_x = eps_y`` the network still converged, but it is
then no longer a two-timescale network.

Conditioning
------------
Before integrating, the problem is rescaled without changing its solution:
variables by the Jacobi scaling ``x = D x~`` with
``D = diag(1 / sqrt(P_ii + lambda))`` and constraint rows to unit norm. The
state is stored unscaled (rad/s and the QP's own multiplier units), so a warm
start survives a change of scaling from one control period to the next.

Step rule
---------
``L = ||H~||_2 + rho ||C~||_2^2`` bounds the Lipschitz constant of the fast
layer's primal field, and ``F_mu`` contracts an inactive multiplier by
``1 - gain / rho`` per step. The Euler gain is
``dt / eps_y = step_scale * min(1 / L, rho)`` with ``step_scale = 0.9``: below
the ``2 / L`` limit of a gradient step and keeping the multiplier decay
monotone. The norms are bounded by Gershgorin's theorem (row sums), which is
cheap and safe.

Convergence test
----------------
On the random-QP suite of ``tests/test_tnn.py`` (>= 200 tracking QPs of
both stages, with and without the infinity norm and the slack band), the
network solved from scratch reaches the daqp solution to 1e-6 in every case.
Online (:meth:`TNNSolver.step_online`) it runs a fixed number of network steps
per control period, warm-started from the previous period's state, which is
how the thesis uses it (Sec. 2.3.5).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hocil.errors import NonFiniteInputError, SolverConfigError, SolverDivergedError
from hocil_control.checks import check_fields
from hocil_control.qp import QuadraticProgram


@dataclass(frozen=True)
class TNNConfig:
    """Parameters of the network and of its Euler integration.

    Attributes
    ----------
    eps_x, eps_y : float
        Time constants of the output and the hidden layers (Eqs. 2.126–2.129),
        thesis values 0.04 and 0.006. Only ``eps_y / eps_x`` matters in
        discrete time.
    proximal : float
        ``lambda`` of ``H = P + lambda I``, relative to the mean diagonal of
        ``P`` (dimensionless). Larger is more robust and slower.
    penalty : float
        Augmented-Lagrangian penalty ``rho`` of the fast layer, in the scaled
        problem (dimensionless).
    step_scale : float
        Fast-layer Euler gain times ``L`` (see the module docstring), in (0, 1].
    steps_per_period : int
        Network steps per control period in online mode.
    online_tolerance : float
        KKT residual above which an online period integrates further blocks
        of ``steps_per_period`` steps (at kinks of the solution path, such as
        a change of the joint that attains the infinity norm).
    online_extra_blocks : int
        Most extra blocks per period (0: always exactly ``steps_per_period``).
    tolerance : float
        Stopping tolerance of :meth:`TNNSolver.solve` (KKT residual, infinity norm).
    max_steps : int
        Step limit of :meth:`TNNSolver.solve`.
    check_every : int
        Steps between two convergence checks in :meth:`TNNSolver.solve`.
    """

    eps_x: float = 0.012
    eps_y: float = 0.006
    proximal: float = 3.0
    penalty: float = 0.3
    step_scale: float = 0.9
    steps_per_period: int = 60
    online_tolerance: float = 2e-5
    online_extra_blocks: int = 3
    tolerance: float = 1e-9
    max_steps: int = 200_000
    check_every: int = 50

    def __post_init__(self) -> None:
        check_fields(
            self, ("eps_x", "eps_y", "proximal", "penalty", "tolerance"), error=SolverConfigError
        )
        if not self.eps_y <= self.eps_x:
            raise SolverConfigError(
                f"TNNConfig: the hidden layer must be the fast one (eps_y <= eps_x), "
                f"got eps_x = {self.eps_x}, eps_y = {self.eps_y}"
            )
        if int(self.online_extra_blocks) < 0:
            raise SolverConfigError(
                f"TNNConfig.online_extra_blocks must be >= 0, got {self.online_extra_blocks!r}"
            )
        if not 0 < self.step_scale <= 1:
            raise SolverConfigError(
                f"TNNConfig.step_scale must be in (0, 1], got {self.step_scale!r}"
            )
        for name in ("steps_per_period", "max_steps", "check_every"):
            if int(getattr(self, name)) < 1:
                raise SolverConfigError(
                    f"TNNConfig.{name} must be >= 1, got {getattr(self, name)!r}"
                )


@dataclass
class TNNState:
    """Neural states, in the unscaled units of the QP.

    Attributes
    ----------
    x : ndarray, shape (N,)
        Output layer, the decision vector.
    y : ndarray, shape (N,)
        Hidden direction layer.
    nu : ndarray, shape (M_eq,)
        Equality multipliers.
    mu : ndarray, shape (M_in,)
        Multipliers of ``G x <= h``.
    mu_upper, mu_lower : ndarray, shape (N,)
        Multipliers of ``x <= ub`` and ``lb <= x`` (zero for infinite bounds).
    """

    x: np.ndarray
    y: np.ndarray
    nu: np.ndarray
    mu: np.ndarray
    mu_upper: np.ndarray
    mu_lower: np.ndarray

    @classmethod
    def zeros(cls, n: int, m_eq: int, m_in: int) -> TNNState:
        """The resting network: every neuron at zero."""
        return cls(
            np.zeros(n), np.zeros(n), np.zeros(m_eq), np.zeros(m_in), np.zeros(n), np.zeros(n)
        )

    def copy(self) -> TNNState:
        """A deep copy."""
        return TNNState(
            self.x.copy(),
            self.y.copy(),
            self.nu.copy(),
            self.mu.copy(),
            self.mu_upper.copy(),
            self.mu_lower.copy(),
        )

    def fits(self, qp: QuadraticProgram) -> bool:
        """Whether the state has the sizes of ``qp``."""
        return (
            self.x.shape[0] == qp.n_variables
            and self.nu.shape[0] == qp.A.shape[0]
            and self.mu.shape[0] == qp.G.shape[0]
        )


@dataclass
class TNNResult:
    """Outcome of integrating the network on one QP.

    Attributes
    ----------
    x : ndarray, shape (N,)
        The output layer (the solution estimate).
    state : TNNState
        The final network state (for the next warm start).
    converged : bool
        Whether the KKT residual is at most the tolerance given.
    steps : int
        Network (Euler) steps taken.
    residual : float
        Largest constraint violation of ``x``.
    kkt_error : float
        Infinity norm of the QP's KKT residual at ``x`` with the network's
        multiplier estimates.
    step_gain : float
        The fast layer's Euler gain ``dt / eps_y`` used.
    solve_time_s : float
        Wall time, s.
    """

    x: np.ndarray
    state: TNNState
    converged: bool
    steps: int
    residual: float
    kkt_error: float
    step_gain: float
    solve_time_s: float
    extras: dict[str, float] = field(default_factory=dict)


class _Scaled:
    """The QP rescaled for integration (see "Conditioning"), rows stacked as ``C z <= d``.

    Rows are ordered: equalities (``m_eq``, no projection), inequalities
    ``G`` (``m_in``), finite upper bounds, finite lower bounds.
    """

    def __init__(self, qp: QuadraticProgram, config: TNNConfig) -> None:
        n = qp.n_variables
        diag = np.diag(qp.P).copy()
        mean_diag = float(np.mean(diag)) if n else 1.0
        self.lam = config.proximal * max(mean_diag, 1e-12)
        self.scale = 1.0 / np.sqrt(np.maximum(diag, 0.0) + self.lam)  # D, shape (n,)
        D = self.scale
        self.P = qp.P * np.outer(D, D)
        self.q = qp.q * D
        self.lam_scaled = self.lam * D * D  # lambda I in scaled variables: diag(lambda D^2)
        upper = np.isfinite(qp.ub)
        lower = np.isfinite(qp.lb)
        self.upper_idx = np.flatnonzero(upper)
        self.lower_idx = np.flatnonzero(lower)
        m_eq, m_in = qp.A.shape[0], qp.G.shape[0]
        self.m_eq, self.m_in = m_eq, m_in
        rows = [qp.A * D, qp.G * D]
        rhs = [qp.b, qp.h]
        eye = np.eye(n)
        rows.append(eye[self.upper_idx] * D)
        rhs.append(qp.ub[self.upper_idx])
        rows.append(-eye[self.lower_idx] * D)
        rhs.append(-qp.lb[self.lower_idx])
        C = np.concatenate(rows) if rows else np.zeros((0, n))
        d = np.concatenate(rhs)
        norms = np.linalg.norm(C, axis=1)
        norms[norms == 0] = 1.0
        self.row_norm = norms
        self.C = C / norms[:, None]
        self.d = d / norms
        self.m = self.C.shape[0]
        # Equality rows are not projected; [.]^+ for all others.
        self.floor = np.zeros(self.m)
        self.floor[:m_eq] = -np.inf
        self.rho = config.penalty
        # Gershgorin bounds of the spectral norms (exact enough, no eigen-solve).
        H = self.P + np.diag(self.lam_scaled)
        gram = self.C.T @ self.C
        primal = float(np.abs(H).sum(axis=1).max(initial=0.0)) + self.rho * float(
            np.abs(gram).sum(axis=1).max(initial=0.0)
        )
        # The dual layer decays inactive multipliers by (1 - gain / rho) per
        # step, so the gain must also stay below rho (see "Step rule").
        self.gain_y = config.step_scale * min(1.0 / primal, self.rho)
        self.gain_x = self.gain_y * config.eps_y / config.eps_x
        self.M = np.concatenate([self.P, self.C])  # one matrix-vector product per step

    # ------------------------------------------------------------- state maps
    def to_scaled(self, state: TNNState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scaled ``(x~, y~, dual~)``; the stacked dual follows the row order."""
        D = self.scale
        dual = np.concatenate(
            [
                state.nu,
                state.mu,
                state.mu_upper[self.upper_idx],
                state.mu_lower[self.lower_idx],
            ]
        )
        # A row scaled by 1 / norm has its multiplier scaled by norm.
        return state.x / D, state.y / D, dual * self.row_norm

    def to_state(self, x: np.ndarray, y: np.ndarray, dual: np.ndarray, n: int) -> TNNState:
        """The unscaled state of scaled ``(x~, y~, dual~)``."""
        D = self.scale
        dual = dual / self.row_norm
        m_eq, m_in = self.m_eq, self.m_in
        k = m_eq + m_in
        mu_upper = np.zeros(n)
        mu_lower = np.zeros(n)
        mu_upper[self.upper_idx] = dual[k : k + self.upper_idx.size]
        mu_lower[self.lower_idx] = dual[k + self.upper_idx.size :]
        return TNNState(x * D, y * D, dual[:m_eq].copy(), dual[m_eq:k].copy(), mu_upper, mu_lower)


class TNNSolver:
    """The TNN of Eqs. (2.126)–(2.132), integrated by explicit Euler.

    Parameters
    ----------
    config : TNNConfig, optional
    """

    def __init__(self, config: TNNConfig | None = None) -> None:
        self.config = config or TNNConfig()

    # ----------------------------------------------------------------- public
    def solve(
        self,
        qp: QuadraticProgram,
        state: TNNState | None = None,
        tolerance: float | None = None,
        max_steps: int | None = None,
    ) -> TNNResult:
        """Integrate until the KKT residual is below ``tolerance`` (from rest by default).

        Parameters
        ----------
        qp : QuadraticProgram
        state : TNNState, optional
            Initial state (warm start); zeros if omitted.
        tolerance : float, optional
            KKT tolerance; ``config.tolerance`` by default.
        max_steps : int, optional
            Step limit; ``config.max_steps`` by default.

        Returns
        -------
        TNNResult
            ``converged`` is False if the step limit was reached first.
        """
        tol = self.config.tolerance if tolerance is None else float(tolerance)
        limit = self.config.max_steps if max_steps is None else int(max_steps)
        return self._integrate(qp, state, limit, tol)

    def step_online(
        self, qp: QuadraticProgram, state: TNNState | None, *alternatives: TNNState
    ) -> TNNResult:
        """One control period: ``config.steps_per_period`` steps from ``state``.

        ``alternatives`` are further candidate warm starts (e.g. a predicted
        state); the network starts from the candidate whose vector field is
        smallest (closest to equilibrium), see :meth:`field_norm`.
        If the KKT residual is then above ``config.online_tolerance``, up to
        ``config.online_extra_blocks`` further blocks of steps follow.
        ``converged`` tells whether the KKT residual is within
        ``config.tolerance``; the tracker compares residual and KKT error with
        its own warning tolerance.
        """
        config = self.config
        result = self._integrate(qp, state, config.steps_per_period, None, alternatives)
        for _ in range(config.online_extra_blocks):
            if result.kkt_error <= config.online_tolerance:
                break
            more = self._integrate(qp, result.state, config.steps_per_period, None)
            more.steps += result.steps
            more.solve_time_s += result.solve_time_s
            result = more
        return result

    def field_norm(self, qp: QuadraticProgram, state: TNNState) -> float:
        """Infinity norm of the network's Euler increment at ``state`` (scaled units)."""
        s = _Scaled(qp, self.config)
        return _field_norm(s, *s.to_scaled(state))

    # --------------------------------------------------------------- private
    def _integrate(
        self,
        qp: QuadraticProgram,
        state: TNNState | None,
        steps: int,
        tol: float | None,
        alternatives: tuple[TNNState, ...] = (),
    ) -> TNNResult:
        start = time.perf_counter()
        try:
            qp.check_finite()
        except NonFiniteInputError as exc:
            raise SolverConfigError(f"TNN: {exc}") from exc
        n = qp.n_variables
        if state is None:
            state = TNNState.zeros(n, qp.A.shape[0], qp.G.shape[0])
        elif not state.fits(qp):
            raise SolverConfigError(
                f"TNN warm-start state has sizes (n={state.x.shape[0]}, m_eq={state.nu.shape[0]}, "
                f"m_in={state.mu.shape[0]}) but the {qp.label or 'QP'} has "
                f"(n={n}, m_eq={qp.A.shape[0]}, m_in={qp.G.shape[0]})"
            )
        s = _Scaled(qp, self.config)
        x, y, dual = s.to_scaled(state)
        if alternatives:
            best = _field_norm(s, x, y, dual)
            for other in alternatives:
                if not other.fits(qp):
                    continue
                candidate = s.to_scaled(other)
                norm = _field_norm(s, *candidate)
                if norm < best:
                    best, (x, y, dual) = norm, candidate
        x, y, dual, taken, converged = self._run(s, x, y, dual, steps, tol, self.config.check_every)
        if not (np.isfinite(x).all() and np.isfinite(dual).all()):
            raise SolverDivergedError(
                f"TNN diverged on the {qp.label or 'QP'} (gain {s.gain_y:.3g}); "
                "lower TNNConfig.step_scale"
            )
        new_state = s.to_state(x, y, dual, n)
        x_out = new_state.x
        kkt = qp.kkt_error(
            x_out, new_state.nu, new_state.mu, new_state.mu_upper - new_state.mu_lower
        )
        residual = qp.violation(x_out)
        if tol is not None:
            converged = kkt <= tol
        else:
            converged = kkt <= self.config.tolerance
        return TNNResult(
            x=x_out,
            state=new_state,
            converged=bool(converged),
            steps=taken,
            residual=residual,
            kkt_error=kkt,
            step_gain=s.gain_y,
            solve_time_s=time.perf_counter() - start,
        )

    @staticmethod
    def _run(
        s: _Scaled,
        x: np.ndarray,
        y: np.ndarray,
        dual: np.ndarray,
        steps: int,
        tol: float | None,
        check_every: int = 50,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool]:
        """Explicit Euler on the scaled network; every name is a local for speed."""
        n = x.shape[0]
        M, q, C_T, d = s.M, s.q, s.C.T, s.d
        lam, floor, rho = s.lam_scaled, s.floor, s.rho
        gy, gx = s.gain_y, s.gain_x
        gd = gy / rho
        maximum, dot = np.maximum, np.dot
        taken = 0
        converged = False
        while taken < steps:
            block = steps - taken if tol is None else min(check_every, steps - taken)
            for _ in range(block):
                z = x + y
                Mz = dot(M, z)
                shifted = maximum(dual + rho * (Mz[n:] - d), floor)  # [mu + rho g]^+, nu + rho h
                # F_y (2.130) with H = P + lambda I: H y + grad f(x) = P z + q + lambda y.
                y = y - gy * (Mz[:n] + q + lam * y + dot(C_T, shifted))
                dual = dual + gd * (shifted - dual)  # F_mu (2.131), F_nu (2.132)
                x = x + gx * y  # (2.126)
            taken += block
            if tol is not None:
                z = x
                Mz = dot(M, z)
                violation = Mz[n:] - d
                shifted = maximum(dual + rho * violation, floor)
                stationarity = Mz[:n] + q + dot(C_T, dual)
                primal = np.concatenate([np.abs(violation[: s.m_eq]), violation[s.m_eq :]])
                worst = max(
                    float(np.abs(stationarity).max(initial=0.0)),
                    float(primal.max(initial=0.0)),
                    float(np.abs(shifted - dual).max(initial=0.0)) / rho,
                )
                if not math.isfinite(worst):
                    break
                # Scaled residuals are within a factor of the row norms / D of the
                # unscaled ones; the exact KKT test is done by the caller.
                if worst <= 0.1 * tol:
                    converged = True
                    break
        return x, y, dual, taken, converged


def _field_norm(s: _Scaled, x: np.ndarray, y: np.ndarray, dual: np.ndarray) -> float:
    """Largest component of one Euler increment of the scaled network at ``(x, y, dual)``."""
    n = x.shape[0]
    Mz = s.M @ (x + y)
    shifted = np.maximum(dual + s.rho * (Mz[n:] - s.d), s.floor)
    dy = s.gain_y * (Mz[:n] + s.q + s.lam_scaled * y + s.C.T @ shifted)
    d_dual = (s.gain_y / s.rho) * (shifted - dual)
    return max(
        float(np.abs(dy).max(initial=0.0)),
        float(np.abs(d_dual).max(initial=0.0)),
        s.gain_x * float(np.abs(y).max(initial=0.0)),
    )
