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
1.7e-4 rad/s with 0.04 at 60 steps per period. With the compiled network
(``python tools/bench_control.py --curves circle figure8 --duration 8
--tnn-eps-x 0.04 --tnn-steps K``), 0.04 meets the 1e-4 target on the
circle and the '8' from ``K = 150`` (2.9e-6 and 4.8e-5 rad/s; 1.1e-4 at
``K = 100``), for a control step of 1.12 times the reference solver's
(0.012 at 60 steps: about 1.0 times). On the default world neither setting
meets it in every period (``hocil run worlds/default.yaml --check-solver``:
23 % of the periods above 1e-4 rad/s at the defaults, as with the numpy
network; 8 % with 0.04 at 150 steps, 0.7 % with 0.012 at 200 steps), so the
defaults stay. ``lambda`` (``proximal``) and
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

Compiled integration
--------------------
The network is integrated by the numba kernels of
:mod:`hocil_control.tnn_kernel`, the one implementation of the scaling, the
step rule, the Euler step (Eqs. 2.126–2.132 as above) and the residuals; this
module holds the configuration, the state and the orchestration. An online
period (:meth:`TNNSolver.step_online`, :meth:`TNNSolver.step_predicted`) is a
single kernel call. The kernels are compiled on first use and cached on disk
(see the kernel module for the cache directory); ``python
tools/bench_control.py`` prints the first-call cost with an empty and with a
filled cache.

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

import time
from dataclasses import dataclass, field
from typing import Any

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


def _buffer_field(field: int, doc: str) -> property:
    """A :class:`TNNState` field: a view of its part of the buffer; setting it copies in."""
    return property(
        lambda self: self.buffer[self._slice(field)],
        lambda self, value: self._set(field, value),
        doc=doc,
    )


class TNNState:
    """Neural states, in the unscaled units of the QP, stored in one buffer.

    The fields are views of :attr:`buffer`, ``[x, y, nu, mu, mu_upper,
    mu_lower]``, so the compiled kernels take a state as one array.
    Assigning a field copies into the buffer (the size must stay the same);
    writing into a field (``state.x[:] = ...``) writes the buffer.

    Parameters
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

    Attributes
    ----------
    buffer : ndarray, shape (4 N + M_eq + M_in,)
    n, m_eq, m_in : int
        N, M_eq and M_in.
    """

    __slots__ = ("buffer", "m_eq", "m_in", "n")

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        nu: np.ndarray,
        mu: np.ndarray,
        mu_upper: np.ndarray,
        mu_lower: np.ndarray,
    ) -> None:
        parts = [np.asarray(v, dtype=float).reshape(-1) for v in (x, y, nu, mu, mu_upper, mu_lower)]
        n = parts[0].shape[0]
        if not parts[1].shape[0] == parts[4].shape[0] == parts[5].shape[0] == n:
            raise SolverConfigError(
                "TNNState: x, y, mu_upper and mu_lower must have the same size, got "
                f"{[v.shape[0] for v in parts]}"
            )
        self.buffer = np.concatenate(parts)
        self.n, self.m_eq, self.m_in = n, parts[2].shape[0], parts[3].shape[0]

    @classmethod
    def from_buffer(cls, buffer: np.ndarray, n: int, m_eq: int, m_in: int) -> TNNState:
        """The state whose fields are views of ``buffer`` (not copied)."""
        state = cls.__new__(cls)
        state.buffer, state.n, state.m_eq, state.m_in = buffer, n, m_eq, m_in
        return state

    @classmethod
    def zeros(cls, n: int, m_eq: int, m_in: int) -> TNNState:
        """The resting network: every neuron at zero."""
        return cls.from_buffer(np.zeros(4 * n + m_eq + m_in), n, m_eq, m_in)

    def copy(self) -> TNNState:
        """A deep copy."""
        return TNNState.from_buffer(self.buffer.copy(), self.n, self.m_eq, self.m_in)

    def fits(self, qp: QuadraticProgram) -> bool:
        """Whether the state has the sizes of ``qp``."""
        return self.n == qp.q.shape[0] and self.m_eq == qp.A.shape[0] and self.m_in == qp.G.shape[0]

    def _slice(self, field: int) -> slice:
        """Where field ``field`` (0-5: x, y, nu, mu, mu_upper, mu_lower) sits in the buffer."""
        n, m_eq, m_in = self.n, self.m_eq, self.m_in
        starts = (0, n, 2 * n, 2 * n + m_eq, 2 * n + m_eq + m_in, 3 * n + m_eq + m_in)
        stop = starts[field + 1] if field < 5 else None
        return slice(starts[field], stop)

    def _set(self, field: int, value: np.ndarray) -> None:
        self.buffer[self._slice(field)] = value

    x = _buffer_field(0, "Output layer, shape (N,).")
    y = _buffer_field(1, "Hidden direction layer, shape (N,).")
    nu = _buffer_field(2, "Equality multipliers, shape (M_eq,).")
    mu = _buffer_field(3, "Inequality multipliers, shape (M_in,).")
    mu_upper = _buffer_field(4, "Upper-bound multipliers, shape (N,).")
    mu_lower = _buffer_field(5, "Lower-bound multipliers, shape (N,).")

    def __repr__(self) -> str:
        return f"TNNState(n={self.n}, m_eq={self.m_eq}, m_in={self.m_in})"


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


def _kernel() -> Any:
    """The compiled kernels (:mod:`hocil_control.tnn_kernel`), imported on first use.

    Importing numba takes about 0.5 s; a run that does not use the TNN skips it.
    """
    global _KERNEL
    if _KERNEL is None:
        from hocil_control import tnn_kernel

        _KERNEL = tnn_kernel
    return _KERNEL


_KERNEL: Any = None


class _Scaled:
    """The QP rescaled for integration (see "Conditioning"), rows stacked as ``C z <= d``.

    Rows are ordered: equalities (``m_eq``, no projection), inequalities
    ``G`` (``m_in``), finite upper bounds, finite lower bounds. Built by the
    compiled :func:`~hocil_control.tnn_kernel.scale_problem`.

    Attributes
    ----------
    scale : ndarray, shape (N,)
        Jacobi scaling ``D``, ``x = D x~``.
    M : ndarray, shape (N + M_eq + M_in, N)
        ``[P~; A~; G~]``: the scaled Hessian and the unit-norm dense
        constraint rows; the box rows are ``+-e_i`` (``upper_idx``, ``lower_idx``).
    MT : ndarray, shape (N, N + M_eq + M_in)
        Its transpose (contiguous).
    q, lam_scaled : ndarray, shape (N,)
        Scaled linear cost and proximal term ``lambda D^2``.
    d, row_norm : ndarray, shape (m,)
        Scaled right-hand sides and the row norms divided out.
    upper_idx, lower_idx : ndarray of int
        Variables with a finite upper / lower bound.
    n, m_eq, m_in, m : int
        Variables, equality, inequality and all rows.
    rho, gain_y, gain_x : float
        Penalty and the Euler gains ``dt / eps_y``, ``dt / eps_x``.
    """

    def __init__(self, qp: QuadraticProgram, config: TNNConfig) -> None:
        self.kernel = kernel = _kernel()
        (
            self.scale, self.M, self.MT, self.q, self.lam_scaled, self.d, self.row_norm,
            self.upper_idx, self.lower_idx, self.gain_y, self.gain_x,
        ) = kernel.scale_problem(
            qp.P, qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.ub,
            config.proximal, config.penalty, config.step_scale, config.eps_y / config.eps_x,
        )  # fmt: skip
        self.n = int(qp.q.shape[0])
        self.m_eq, self.m_in = int(qp.A.shape[0]), int(qp.G.shape[0])
        self.m = int(self.d.shape[0])
        self.rho = float(config.penalty)

    @property
    def C(self) -> np.ndarray:
        """The scaled constraint rows ``C~``, shape (m, N), box rows included (a new array)."""
        n = self.n
        box = np.eye(n)
        return np.concatenate([self.M[n:], box[self.upper_idx], -box[self.lower_idx]])

    # ------------------------------------------------------------- state maps
    def to_scaled(self, state: TNNState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scaled ``(x~, y~, dual~)``; the stacked dual follows the row order."""
        return self.kernel.pack_state(  # type: ignore[no-any-return]
            self.scale, self.row_norm, self.upper_idx, self.lower_idx, self.m_eq, state.buffer
        )

    def to_state(self, x: np.ndarray, y: np.ndarray, dual: np.ndarray) -> TNNState:
        """The unscaled state of scaled ``(x~, y~, dual~)``."""
        out = np.empty(4 * self.n + self.m_eq + self.m_in)
        self.kernel.unpack_into(
            self.scale, self.row_norm, self.upper_idx, self.lower_idx, self.m_eq, x, y, dual, out
        )
        return TNNState.from_buffer(out, self.n, self.m_eq, self.m_in)

    # ------------------------------------------------------------- the network
    def field_norm(self, x: np.ndarray, y: np.ndarray, dual: np.ndarray) -> float:
        """Largest component of one Euler increment at the scaled ``(x, y, dual)``."""
        return float(
            self.kernel.field_norm(
                self.M, self.MT, self.upper_idx, self.lower_idx, self.q, self.lam_scaled,
                self.d, self.m_eq, self.rho, self.gain_y, self.gain_x, x, y, dual,
            )
        )  # fmt: skip

    def euler(
        self,
        x: np.ndarray,
        y: np.ndarray,
        dual: np.ndarray,
        steps: int,
        tol: float | None = None,
        check_every: int = 50,
    ) -> tuple[int, bool, bool]:
        """Explicit Euler in place on the scaled state (:func:`~hocil_control.tnn_kernel.euler`).

        ``tol=None`` takes exactly ``steps`` steps. Returns ``(taken,
        converged, finite)``.
        """
        taken, converged, finite = self.kernel.euler(
            self.M, self.MT, self.upper_idx, self.lower_idx, self.q, self.lam_scaled,
            self.d, self.m_eq, self.rho, self.gain_y, self.gain_x, x, y, dual,
            int(steps), -1.0 if tol is None else float(tol), int(check_every),
        )  # fmt: skip
        return int(taken), bool(converged), bool(finite)


class TNNSolver:
    """The TNN of Eqs. (2.126)–(2.132), integrated by explicit Euler.

    The integration runs in the compiled kernels of
    :mod:`hocil_control.tnn_kernel`.

    Parameters
    ----------
    config : TNNConfig, optional
    """

    def __init__(self, config: TNNConfig | None = None) -> None:
        self.config = config or TNNConfig()
        # online_period's arguments from the config, rebuilt if the config is replaced.
        self._params: tuple[TNNConfig | None, tuple[Any, ...], tuple[Any, ...]] = (None, (), ())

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
        start = time.perf_counter()
        tol = self.config.tolerance if tolerance is None else float(tolerance)
        limit = self.config.max_steps if max_steps is None else int(max_steps)
        _check_finite(qp)
        state = self._start(qp, state)
        s = _Scaled(qp, self.config)
        x, y, dual = s.to_scaled(state)
        taken, _, finite = s.euler(x, y, dual, limit, tol, self.config.check_every)
        if not finite:
            raise _diverged(qp, s.gain_y)
        new_state = s.to_state(x, y, dual)
        residual, kkt = s.kernel.qp_residuals(
            qp.P, qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.ub,
            new_state.x, new_state.nu, new_state.mu, new_state.mu_upper - new_state.mu_lower,
        )  # fmt: skip
        return TNNResult(
            x=new_state.x,
            state=new_state,
            converged=bool(kkt <= tol),
            steps=taken,
            residual=float(residual),
            kkt_error=float(kkt),
            step_gain=s.gain_y,
            solve_time_s=time.perf_counter() - start,
        )

    def step_online(
        self,
        qp: QuadraticProgram,
        state: TNNState | None,
        alternative: TNNState | None = None,
    ) -> TNNResult:
        """One control period: ``config.steps_per_period`` steps from ``state``.

        ``alternative`` is a further candidate warm start; the network starts
        from it if its vector field is strictly smaller (closer to
        equilibrium), see :meth:`field_norm`. If the KKT residual is then
        above ``config.online_tolerance``, up to ``config.online_extra_blocks``
        further blocks of steps follow. ``converged`` tells whether the KKT
        residual is within ``config.tolerance``; the tracker compares residual
        and KKT error with its own warning tolerance. The whole period is one
        call of the compiled :func:`~hocil_control.tnn_kernel.online_period`.
        """
        kernel = _kernel()
        state = self._start(qp, state)
        if alternative is not None and alternative.fits(qp):
            return self._online(qp, state, alternative, kernel.BETTER_OF_TWO)
        return self._online(qp, state, state, kernel.FROM_STATE)

    def step_predicted(self, qp: QuadraticProgram, state: TNNState, older: TNNState) -> TNNResult:
        """:meth:`step_online` from the better of ``state`` and its first-order prediction.

        The prediction is ``2 state - older``
        (:func:`hocil_control.tnn_stage.extrapolate`, the same compiled
        function); the network starts from it unless ``state`` itself has a
        strictly smaller vector field. Both must fit ``qp``.
        """
        if not (state.fits(qp) and older.fits(qp)):
            self._start(qp, state)
            self._start(qp, older)
        return self._online(qp, state, older, _kernel().PREDICTED)

    def _online(
        self, qp: QuadraticProgram, state: TNNState, other: TNNState, mode: int
    ) -> TNNResult:
        start = time.perf_counter()
        config = self.config
        if self._params[0] is not config:
            self._params = (config, *_kernel_parameters(config))
        out = np.empty(state.buffer.shape[0])
        taken, residual, kkt, gain, status = _kernel().online_period(
            qp.P, qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.ub, *self._params[1],
            state.buffer, other.buffer, mode, *self._params[2], out,
        )  # fmt: skip
        if status:
            if status == _KERNEL.NONFINITE_DATA:
                _check_finite(qp)  # names the block
            raise _diverged(qp, gain)
        new_state = TNNState.from_buffer(out, state.n, state.m_eq, state.m_in)
        return TNNResult(
            out[: state.n], new_state, kkt <= config.tolerance, taken, residual, kkt, gain,
            time.perf_counter() - start,
        )  # fmt: skip

    def field_norm(self, qp: QuadraticProgram, state: TNNState) -> float:
        """Infinity norm of the network's Euler increment at ``state`` (scaled units)."""
        s = _Scaled(qp, self.config)
        return s.field_norm(*s.to_scaled(state))

    # --------------------------------------------------------------- private
    @staticmethod
    def _start(qp: QuadraticProgram, state: TNNState | None) -> TNNState:
        """``state``, or the resting network if None; raise if it does not fit ``qp``."""
        n = qp.n_variables
        if state is None:
            return TNNState.zeros(n, qp.A.shape[0], qp.G.shape[0])
        if not state.fits(qp):
            raise SolverConfigError(
                f"TNN warm-start state has sizes (n={state.x.shape[0]}, m_eq={state.nu.shape[0]}, "
                f"m_in={state.mu.shape[0]}) but the {qp.label or 'QP'} has "
                f"(n={n}, m_eq={qp.A.shape[0]}, m_in={qp.G.shape[0]})"
            )
        return state


def _kernel_parameters(config: TNNConfig) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The arguments of :func:`~hocil_control.tnn_kernel.online_period` taken from ``config``."""
    network = (
        float(config.proximal), float(config.penalty), float(config.step_scale),
        float(config.eps_y / config.eps_x),
    )  # fmt: skip
    blocks = (
        int(config.steps_per_period), float(config.online_tolerance),
        int(config.online_extra_blocks),
    )  # fmt: skip
    return network, blocks


def _check_finite(qp: QuadraticProgram) -> None:
    """Raise :class:`SolverConfigError` if the QP's data are not finite."""
    try:
        qp.check_finite()
    except NonFiniteInputError as exc:
        raise SolverConfigError(f"TNN: {exc}") from exc


def _diverged(qp: QuadraticProgram, gain: float) -> SolverDivergedError:
    return SolverDivergedError(
        f"TNN diverged on the {qp.label or 'QP'} (gain {gain:.3g}); lower TNNConfig.step_scale"
    )
