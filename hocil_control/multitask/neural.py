r"""Recurrent-network solvers of time-varying bounded linear systems ``W z = l, z in Omega``.

Thesis Sec. 2.1.4 (VP-ZNN, Eqs. 2.24–2.32, and the gradient-descent RNN of
Eq. 2.31) and Sec. 2.2.3 (VPRNN, Eqs. 2.57–2.63) with the convergence
analysis of Sec. 2.2.6 (Eqs. 2.64–2.68). Both QPs of issue 6, the RAMIS
three-task QP (Eq. 2.59) and the OP-swab QP (Eqs. 2.22–2.26), are written by
their builders as the KKT system of a convex QP,

.. math::

    W z = l, \qquad z \in \Omega = \{z : \text{lower} \le z \le \text{upper}\},

with ``z = (x, multipliers)``, ``W = [[H, -C^T], [C, 0]]`` and a box on some
entries of ``x`` only (the merged joint-velocity limits of Eq. 2.12); the
multipliers are unbounded. The solvers here see only ``W``, ``l`` and the box
(:class:`BoundedLinearSystem`), the same problem the exact reference solver
(:class:`hocil_control.solvers.ReferenceSolver`) solves as a QP.

What "solving" means with a box
-------------------------------
With the box, ``W z = l`` generally has no solution in ``Omega``: the bounded
entries' rows must absorb the multipliers of the active bounds. The problem is
the affine variational inequality VI(``F``, ``Omega``) with ``F(z) = W z - l``:
find ``z in Omega`` with ``(y - z)^T F(z) >= 0`` for all ``y in Omega``, i.e.
``F_i(z) = 0`` for a free entry, ``F_i <= 0`` at an upper and ``F_i >= 0`` at
a lower bound. For the KKT matrix above this is exactly the KKT system of the
box-constrained QP (``-F_x`` is the box multiplier). Its solutions are the
zeros of the **natural residual**

.. math::

    e(z) = z - P_\Omega\bigl(z - (W z - l)\bigr),

which reduces to ``W z - l`` (the thesis' error ``delta`` of Eq. 2.60 and
``e`` of Eq. 2.27) wherever no bound is active. Every solver reports
``||e(z)||_inf`` as :attr:`NeuralSolution.residual`.

The zeroing networks (VPRNN, VP-ZNN): derivation
------------------------------------------------
Eq. (2.63) (and Eq. 2.29) impose ``d delta/dt = -gamma(t) phi(delta)`` on
``delta = W z - l``, which needs ``W`` invertible and ignores the box: the
thesis saturates the *error* (Eq. 2.62), not ``z``, and Eq. (2.29) adds
``l - l^b`` to the activation's argument, whose zero does not imply a
solution of the VI. We apply the same zeroing design to the natural residual
instead, so that the fixed points are exactly the box-constrained solutions:

1. ``e`` is piecewise affine. Where the set of clamped entries (``u = z - F``
   outside its bound) is fixed, ``e = M_D z - r`` with
   ``M_D = (I - D) + D W`` (``D`` = diagonal 0/1 mask of the free entries):
   a clamped row reads ``z_i = bound_i``, a free row is a row of ``W z = l``.
   Imposing ``de/dt = -gamma(t) phi(e)`` gives the network

   .. math::

       M_D \dot z = -D(\dot W z - \dot l) - \gamma(t)\,\phi(e),

   which *is* Eq. (2.63) when no bound is active (``D = I``, ``M_D = W``).
   Along its trajectories ``V = 1/2 ||e||^2`` obeys Eqs. (2.64)–(2.68)
   verbatim, with ``e`` in place of ``delta``, so ``e -> 0``.
2. ``M_D`` is singular whenever the clamped entries leave the equality rows
   rank deficient (all joints at a bound, say, or a second active joint in
   the RAMIS system, whose 7 joint rates meet 6 task equalities): there ``e``
   does not depend on the multipliers and the network stalls on a plateau
   (``python tools/bench_neural.py``, row "VPRNN proximal=1e-9"). We
   therefore zero the residual of a **proximal** problem
   ``e_rho(z; a) = z - P_Omega(z - (F(z) + rho (z - a)))`` around an anchor
   state ``a``, whose Jacobian ``(I - D) + D (W + rho I)`` is nonsingular for
   every clamped set when ``W + W^T >= 0`` (its free block has a positive
   definite symmetric part). The anchor follows the output:
   ``a <- z`` whenever ``||e_rho||_inf <= anchor_ratio * ||e||_inf``, and
   it moves with the feed-forward part of each step, so the proximal term
   does not resist the predicted motion of a time-varying solution. At
   ``z = a`` the two residuals coincide, so the fixed points are unchanged:
   the network is the proximal-point method (Rockafellar 1976) for the VI,
   each proximal problem solved by the zeroing dynamics.
3. ``rho = proximal * mean(|diag W|) * min(1, ||e||_inf / (proximal_fade *
   (1 + ||l||_inf)))``: full weight far from the solution, fading in
   proportion to the residual near it (no lag in online tracking), with a
   floor of 1e-6 of the full weight; a step that fails the safeguard
   (below) is retried with 100 times the weight, up to the full one.
   Convergence from rest and from random states, against the gradient RNN:
   ``python tools/bench_neural.py`` (table 1).

Integration that respects the stiff gain
----------------------------------------
The gain ``gamma(t) = beta exp(t)`` of Eqs. (2.61)/(2.28) grows without
bound. A forward-Euler step of the error dynamics gives
``delta_+ = (1 - gamma h) delta`` in the linear range of ``phi``, which
diverges once ``gamma h > 2`` (for ``beta = 1e3``, ``h = 1 ms``: after
``t = ln 2 = 0.69 s`` of network time), and ``beta exp(t)`` itself
overflows a double after ``t ~ 702 s``. We therefore

* integrate the **error dynamics exactly** over each step: with
  ``s = Gamma = int gamma dt`` the scalar ODE ``d delta/ds = -phi(delta)``
  has a closed-form flow for both activations (below), so the target error
  after a step is ``Phi_Gamma(e)``, with ``|Phi_Gamma(e)| <= |e|`` for every
  ``Gamma in [0, inf]``, and ``z`` is moved by one step linearised at the
  step's *end* data, ``M_D(s + h) dz = Phi_Gamma(e(z; s)) - e(z; s + h)``:
  ``e(z; s + h) - e(z; s) = h D (W_dot z - l_dot)`` is the feed-forward of
  Eq. (2.63), exact for the first-order hold below. A halving (Armijo)
  safeguard on ``||e_rho||_2`` at the end of the step is the discrete twin
  of ``dV/dt < 0``; it matters only across kinks of ``e``. For
  ``Gamma -> inf`` this is a full semismooth-Newton step with the
  feed-forward, so any gain is stable;
* **cap the gain**: ``gamma(t) = beta exp(min(t, t_cap))`` with
  ``beta exp(t_cap) = gain_cap`` (default 1e8 1/s), and evaluate
  ``Gamma`` piecewise in closed form (log space beyond the cap), so nothing
  overflows. With the default step (1 ms) a capped step has
  ``Gamma >= 1e5``: the linear-range contraction ``exp(-Gamma)`` is 0 in
  double precision for the capped and the uncapped gain alike (it already is
  from ``Gamma ~ 37``), so the cap changes the trajectory only in the
  saturated range of Eq. (2.62), and only for errors above
  ``1e5 * saturation``. ``tests/test_multitask_neural.py`` and
  ``tools/bench_neural.py`` compare capped and uncapped runs over the
  700 s in which ``beta exp(t)`` is representable.

``scheme="euler"`` keeps the literal forward-Euler step of Eq. (2.63) (no
safeguard) for comparison; it diverges as described unless
``gain_cap * dt < 2``.

Activations and their exact flows
---------------------------------
* VPRNN, Eq. (2.62): the saturation ``phi(d) = clip(d, d^-, d^+)``. Eq. (2.67)
  needs ``d^- < 0 < d^+``, which the thesis does not state; we require it.
  Flow: linear descent at speed ``|d^±|`` until the saturation level, then
  ``exp(-s)`` decay.
* VP-ZNN, Eq. (2.28): the printed
  ``(1 + e^{-xi})(1 - e^{-xi d}) / ((1 - e^{-xi})(1 + e^{-xi d}))`` is the
  bipolar sigmoid ``Psi(d) = tanh(xi d / 2) / tanh(xi / 2)`` (odd, strictly
  increasing, ``Psi(1) = 1``, saturating at ``coth(xi/2)``). The thesis calls
  its parameter ``delta`` in the formula and ``xi >= 2`` in the text, and
  the bound "0 <= |e_i| <= 11" that follows is garbled; we use ``xi``
  (default 4). Flow: ``sinh(a d(s)) = sinh(a d_0) exp(-a s / tanh a)``,
  ``a = xi/2``, evaluated in log space.
* Eq. (2.30) rewrites Eq. (2.29) as ``l_dot = (I - B) l_dot + ...``, a
  fixed-point form that converges only when the spectral radius of ``I - B``
  is below 1; we solve the linear system directly (:func:`numpy.linalg.solve`).

Time variation within a call
----------------------------
Online, each :meth:`solve` integrates ``duration`` seconds of network time
that *end* at the given snapshot: over the call the network sees
``W(s) = W - (duration - s) W_dot`` (and likewise ``l``), a first-order
hold back from the snapshot, so the returned ``z`` refers to the system
passed in. Without ``W_dot``/``l_dot`` the solver uses the backward
difference to the previous call's snapshot, and the hold is then the linear
interpolation between the two snapshots. The box is held at the snapshot.
``duration=None`` solves the snapshot as a static problem.

The gradient-descent RNN (Eq. 2.31)
-----------------------------------
``dz/dt = mu (P_Omega(z - (W z - l)) - z)`` — the projection network, the
thesis' baseline — integrated by forward Euler with ``mu h`` at most
``step_safety`` times the best stable step of the linear part
(``argmin_k max_i |1 - k lambda_i(W)|`` over ``0 < k <= min(1, min_i
2 Re lambda_i / |lambda_i|^2)``), from an eigen-analysis of ``W`` that is
redone when ``W`` has drifted by more than ``spectrum_refresh`` (relative
Frobenius norm).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs

from hocil.errors import SolverConfigError, SolverDivergedError, SystemValidationError
from hocil_control.checks import check_number

_LOG = logging.getLogger(__name__)

#: Largest ``x`` with ``exp(x)`` finite in double precision (a little below ln(DBL_MAX)).
_LOG_MAX = 709.0
_LN2 = math.log(2.0)
_SCHEMES = ("exact", "euler")
#: Smallest proximal weight, relative to ``proximal * mean|diag W|``: keeps M_D invertible.
_RHO_FLOOR = 1e-6
#: Factor by which a rejected step raises the proximal weight before it is retried.
_RHO_GROWTH = 100.0


# --------------------------------------------------------------------------- errors


# --------------------------------------------------------------------------- problem
@dataclass
class BoundedLinearSystem:
    """``W z = l`` with ``z_i in [lower_i, upper_i]`` (the VI of the module docstring).

    Attributes
    ----------
    W : ndarray, shape (N, N)
        System matrix (Eq. 2.59's ``W``, Eq. 2.26's ``B``). The zeroing
        networks need ``W + W^T`` positive semidefinite on the bounded and
        proximal directions (true for the KKT matrix ``[[H, -C^T], [C, 0]]``
        of a convex QP).
    l : ndarray, shape (N,)
        Right-hand side (Eq. 2.59's ``l``, Eq. 2.26's ``P``).
    lower, upper : ndarray, shape (N,)
        Box ``Omega``; ``-inf``/``inf`` where unbounded (multipliers).
    W_dot : ndarray, shape (N, N), optional
        ``dW/dt`` for the feed-forward term of Eqs. (2.29)/(2.63), 1/s.
        None: estimated from the previous call, or zero.
    l_dot : ndarray, shape (N,), optional
        ``dl/dt``, same convention.
    labels : tuple of str
        Optional names of the entries of ``z`` (length N), for messages.

    Raises
    ------
    SystemValidationError
        On a wrong shape, a non-finite entry of ``W``, ``l``, ``W_dot`` or
        ``l_dot``, a NaN bound, ``lower > upper`` or an empty bound
        (``lower = inf``/``upper = -inf``); the message names the block,
        the index and its label.
    """

    W: np.ndarray
    l: np.ndarray  # noqa: E741 (the thesis' name, Eq. 2.59; fixed by the solvers' API)
    lower: np.ndarray
    upper: np.ndarray
    W_dot: np.ndarray | None = None
    l_dot: np.ndarray | None = None
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.labels = tuple(self.labels)
        self.W = _float_array(self.W, "W")
        if self.W.ndim != 2 or self.W.shape[0] != self.W.shape[1] or self.W.shape[0] == 0:
            raise SystemValidationError(
                f"BoundedLinearSystem.W must be a non-empty square (N, N) array, "
                f"got shape {self.W.shape}"
            )
        n = self.W.shape[0]
        if self.labels and len(self.labels) != n:
            raise SystemValidationError(
                f"BoundedLinearSystem.labels must have N = {n} names or none, "
                f"got {len(self.labels)}"
            )
        self.l = self._vector(self.l, "l", n)
        self.lower = self._vector(self.lower, "lower", n)
        self.upper = self._vector(self.upper, "upper", n)
        if self.W_dot is not None:
            self.W_dot = _float_array(self.W_dot, "W_dot")
            if self.W_dot.shape != (n, n):
                raise SystemValidationError(
                    f"BoundedLinearSystem.W_dot must have shape {(n, n)}, got {self.W_dot.shape}"
                )
        if self.l_dot is not None:
            self.l_dot = self._vector(self.l_dot, "l_dot", n)
        for name in ("W", "l", "W_dot", "l_dot"):
            value = getattr(self, name)
            # A NaN or inf anywhere makes the sum non-finite: one reduction per block.
            if value is not None and not math.isfinite(float(value.sum())):
                bad = ~np.isfinite(value)
                if bad.any():  # else the sum merely overflowed
                    self._fail_at(name, bad, "is not finite (NaN or inf)")
        for name in ("lower", "upper"):
            value = getattr(self, name)
            if np.isnan(value).any():
                self._fail_at(name, np.isnan(value), "is NaN")
        if (self.lower > self.upper).any():
            self._fail_at("lower", self.lower > self.upper, "exceeds the upper bound")
        if (self.lower == np.inf).any():
            self._fail_at("lower", self.lower == np.inf, "is +inf (empty box)")
        if (self.upper == -np.inf).any():
            self._fail_at("upper", self.upper == -np.inf, "is -inf (empty box)")

    @staticmethod
    def _vector(value: np.ndarray, name: str, n: int) -> np.ndarray:
        array = _float_array(value, name)
        if array.shape != (n,):
            raise SystemValidationError(
                f"BoundedLinearSystem.{name} must have shape ({n},), got {array.shape}"
            )
        return array

    def _fail_at(self, name: str, mask: np.ndarray, what: str) -> None:
        index = tuple(int(i) for i in np.argwhere(mask)[0])
        row = index[0]
        label = f" ({self.labels[row]!r})" if self.labels else ""
        where = index[0] if len(index) == 1 else index
        value = getattr(self, name)[index]
        raise SystemValidationError(f"BoundedLinearSystem.{name}[{where}]{label} {what}: {value!r}")

    @property
    def size(self) -> int:
        """N, the number of unknowns."""
        return int(self.W.shape[0])

    @property
    def bounded(self) -> np.ndarray:
        """Boolean mask, shape (N,): entries with at least one finite bound."""
        return np.isfinite(self.lower) | np.isfinite(self.upper)

    def project(self, z: np.ndarray) -> np.ndarray:
        """``P_Omega(z)``, shape (N,)."""
        return np.clip(z, self.lower, self.upper)

    def natural_residual(self, z: np.ndarray) -> np.ndarray:
        """``e(z) = z - P_Omega(z - (W z - l))``, shape (N,); zero iff ``z`` solves the VI."""
        return z - np.clip(z - (self.W @ z - self.l), self.lower, self.upper)

    def residual(self, z: np.ndarray) -> float:
        """``||e(z)||_inf`` (units of ``z``)."""
        return float(np.max(np.abs(self.natural_residual(z))))


def _float_array(value: object, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SystemValidationError(f"BoundedLinearSystem.{name} is not numeric: {exc}") from exc


@dataclass
class NeuralSolution:
    """Result of one :meth:`solve` call of a neural solver.

    Attributes
    ----------
    z : ndarray, shape (N,)
        The network output (the solution estimate; it may leave the box by
        up to ``residual`` before convergence).
    residual : float
        Natural residual ``||z - P_Omega(z - (W z - l))||_inf`` on the system
        passed in (zero iff ``z`` solves the bounded system / its VI).
    iterations : int
        Euler (integration) steps taken in this call.
    converged : bool
        ``residual <= `` the solver's tolerance.
    network_time : float
        The network's own clock ``t`` after the call, s (the ``exp(t)`` gain's
        argument).
    solve_time_s : float
        Wall time of the call, s.
    """

    z: np.ndarray
    residual: float
    iterations: int
    converged: bool
    network_time: float
    solve_time_s: float


# --------------------------------------------------------------------------- gains
@dataclass(frozen=True)
class VaryingGain:
    """The varying gain ``gamma(t) = scale exp(min(t, t_cap))`` of Eqs. (2.28)/(2.61).

    Attributes
    ----------
    scale : float
        ``beta`` (Eq. 2.61) or ``mu`` (Eq. 2.28), 1/s.
    cap : float
        Largest gain, 1/s (``t_cap = ln(cap / scale)``); ``math.inf`` is the
        thesis' unbounded gain, which becomes ``inf`` (not an overflow error)
        once ``scale exp(t)`` exceeds the doubles.
    """

    scale: float
    cap: float = 1e8

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0.0):
            raise SolverConfigError(f"gain scale must be positive and finite, got {self.scale!r}")
        if not (self.cap >= self.scale):
            raise SolverConfigError(
                f"gain cap must be >= the gain scale {self.scale!r} (or inf), got {self.cap!r}"
            )

    @property
    def cap_time(self) -> float:
        """``t_cap`` in s (``inf`` when uncapped)."""
        return math.log(self.cap / self.scale) if math.isfinite(self.cap) else math.inf

    def value(self, t: float) -> float:
        """``gamma(t)``, 1/s."""
        if t >= self.cap_time:
            return self.cap
        log_value = math.log(self.scale) + t
        return math.exp(log_value) if log_value < _LOG_MAX else math.inf

    def integral(self, t0: float, h: float) -> float:
        """``Gamma = int_{t0}^{t0+h} gamma(t) dt`` (dimensionless), ``inf`` if not representable."""
        if h <= 0.0:
            return 0.0
        t_cap = self.cap_time
        if t0 >= t_cap:
            return self.cap * h
        t_end = min(t0 + h, t_cap)
        # scale (e^{t_end} - e^{t0}) in log space: e^{t0} alone may overflow.
        log_part = math.log(self.scale) + t0 + math.log(math.expm1(t_end - t0))
        part = math.exp(log_part) if log_part < _LOG_MAX else math.inf
        if t0 + h > t_cap:
            part += self.cap * (t0 + h - t_cap)
        return part


# --------------------------------------------------------------------------- activations
@dataclass(frozen=True)
class SaturationActivation:
    """``phi(d) = clip(d, lower, upper)``, Eq. (2.62), with ``lower < 0 < upper``.

    Attributes
    ----------
    lower, upper : float
        ``delta^-`` and ``delta^+`` (units of the error); ``-inf``/``inf``
        makes the activation linear.
    """

    lower: float = -1.0
    upper: float = 1.0

    def __post_init__(self) -> None:
        if not (self.lower < 0.0 < self.upper):
            raise SolverConfigError(
                f"saturation bounds must satisfy lower < 0 < upper (Eq. 2.67 needs "
                f"delta * phi(delta) > 0), got lower={self.lower!r}, upper={self.upper!r}"
            )

    def __call__(self, delta: np.ndarray) -> np.ndarray:
        """``phi(delta)``, elementwise."""
        return np.clip(delta, self.lower, self.upper)

    def flow(self, delta: np.ndarray, s: float) -> np.ndarray:
        """Exact solution at ``s`` of ``d delta / ds = -phi(delta)`` (``s`` may be inf)."""
        out = delta * (math.exp(-s) if s < 745.0 else 0.0)
        for level, mask in ((self.upper, delta > self.upper), (self.lower, delta < self.lower)):
            if not mask.any():
                continue
            d = delta[mask]
            # Linear descent at speed |level| reaches the level after s1.
            s1 = (d - level) / level
            linear = d - level * (s if math.isfinite(s) else 0.0)
            decayed = level * np.exp(-np.maximum(s - s1, 0.0))
            out[mask] = np.where(s <= s1, linear, decayed)
        return out


@dataclass(frozen=True)
class BipolarSigmoidActivation:
    """``Psi(d) = tanh(xi d / 2) / tanh(xi / 2)``: Eq. (2.28) simplified (module docstring).

    Attributes
    ----------
    xi : float
        Steepness (the thesis: ``xi >= 2``); slope ``xi / (2 tanh(xi/2))``
        at 0, limit ``coth(xi/2)`` for large errors.
    """

    xi: float = 4.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.xi) and self.xi > 0.0):
            raise SolverConfigError(f"activation xi must be positive and finite, got {self.xi!r}")

    def __call__(self, delta: np.ndarray) -> np.ndarray:
        """``Psi(delta)``, elementwise."""
        a = 0.5 * self.xi
        return np.tanh(a * delta) / math.tanh(a)

    def flow(self, delta: np.ndarray, s: float) -> np.ndarray:
        """Exact solution at ``s`` of ``d delta / ds = -Psi(delta)`` (``s`` may be inf).

        ``int d delta / tanh(a delta) = ln sinh(a delta) / a`` gives
        ``sinh(a delta(s)) = sinh(a delta_0) exp(-a s / tanh a)``; both sides
        are evaluated as logarithms, so neither ``sinh`` nor ``exp`` overflows.
        """
        a = 0.5 * self.xi
        rate = a * s / math.tanh(a)
        x = a * np.abs(delta)
        with np.errstate(divide="ignore"):
            # log sinh x = x + log(1 - e^{-2x}) - log 2, exact for small x too.
            log_y = x + np.log(-np.expm1(-2.0 * x)) - _LN2 - rate
        big = log_y > 20.0
        asinh = np.where(big, log_y + _LN2, np.arcsinh(np.exp(np.minimum(log_y, 20.0))))
        return np.sign(delta) * asinh / a


# --------------------------------------------------------------------------- configs
@dataclass(frozen=True)
class ZeroingConfig:
    """Integration settings shared by the zeroing networks (VPRNN, VP-ZNN).

    Attributes
    ----------
    gain_cap : float
        Largest gain ``beta exp(t)`` (``mu exp(t)``), 1/s; ``math.inf`` for
        the thesis' unbounded gain (see the module docstring).
    dt : float
        Largest integration step, s of network time (online, a call of
        ``duration`` takes ``ceil(duration / dt)`` equal steps).
    proximal : float
        Full proximal weight ``rho / mean(|diag W|)`` (dimensionless).
    proximal_fade : float
        Residual, relative to ``1 + ||l||_inf``, below which ``rho`` fades in
        proportion to the residual (module docstring, item 3).
    anchor_ratio : float
        The anchor moves to ``z`` when ``||e_rho|| <= anchor_ratio ||e||``, in (0, 1).
    scheme : str
        ``"exact"`` (exact error flow + safeguarded linearised step) or
        ``"euler"`` (the literal forward-Euler step of Eq. 2.63).
    backtracking : int
        Most step halvings of the safeguard (``"exact"`` only; 0 disables it).
    tolerance : float
        Natural-residual tolerance of :attr:`NeuralSolution.converged`
        (and the offline stopping test), units of ``z``.
    max_steps : int
        Step limit of an offline solve (``duration=None``).
    """

    gain_cap: float = 1e8
    dt: float = 1e-3
    proximal: float = 0.03
    proximal_fade: float = 1e-2
    anchor_ratio: float = 0.1
    scheme: str = "exact"
    backtracking: int = 12
    tolerance: float = 1e-9
    max_steps: int = 20_000

    def __post_init__(self) -> None:
        _validate_zeroing(self, type(self).__name__)


@dataclass(frozen=True)
class VPRNNConfig(ZeroingConfig):
    """Parameters of the VPRNN (Eqs. 2.60–2.63) and of its integration (:class:`ZeroingConfig`).

    Attributes
    ----------
    beta : float
        Gain scale ``beta`` of Eq. (2.61), 1/s (thesis Table 2.3: 1e3).
    saturation_lower, saturation_upper : float
        ``delta^-``, ``delta^+`` of Eq. (2.62), units of the residual.
    """

    beta: float = 1e3
    saturation_lower: float = -1.0
    saturation_upper: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        VaryingGain(self.beta, self.gain_cap)
        SaturationActivation(self.saturation_lower, self.saturation_upper)


@dataclass(frozen=True)
class VPZNNConfig(ZeroingConfig):
    """Parameters of the VP-ZNN (Eqs. 2.27–2.30) and of its integration (:class:`ZeroingConfig`).

    Attributes
    ----------
    mu : float
        Gain scale ``mu`` of Eq. (2.28), 1/s (thesis Sec. 2.1.5: 0.01).
    xi : float
        Steepness of the bipolar-sigmoid activation of Eq. (2.28).
    """

    mu: float = 0.01
    xi: float = 4.0

    def __post_init__(self) -> None:
        super().__post_init__()
        VaryingGain(self.mu, self.gain_cap)
        BipolarSigmoidActivation(self.xi)


@dataclass(frozen=True)
class GradientRNNConfig:
    """Parameters of the gradient-descent RNN (Eq. 2.31) and of its Euler integration.

    Attributes
    ----------
    mu : float
        Gain ``mu`` of Eq. (2.31), 1/s (constant).
    dt : float
        Largest Euler step, s of network time (reduced to the stability limit).
    step_safety : float
        Fraction of the best stable step ``mu h`` that is used, in (0, 1].
    spectrum_refresh : float
        Relative Frobenius drift of ``W`` after which the eigen-analysis that
        sets the step is redone (0: every call).
    tolerance : float
        Natural-residual tolerance, units of ``z``.
    max_steps : int
        Step limit of an offline solve.
    """

    mu: float = 1e3
    dt: float = 1e-3
    step_safety: float = 0.9
    spectrum_refresh: float = 0.1
    tolerance: float = 1e-9
    max_steps: int = 200_000

    def __post_init__(self) -> None:
        for name in ("mu", "dt", "tolerance"):
            check_number(f"GradientRNNConfig.{name}", getattr(self, name), error=SolverConfigError)
        if not 0.0 < self.step_safety <= 1.0:
            raise SolverConfigError(
                f"GradientRNNConfig.step_safety must be in (0, 1], got {self.step_safety!r}"
            )
        if not (math.isfinite(self.spectrum_refresh) and self.spectrum_refresh >= 0.0):
            raise SolverConfigError(
                f"GradientRNNConfig.spectrum_refresh must be >= 0, got {self.spectrum_refresh!r}"
            )
        _at_least_one("GradientRNNConfig.max_steps", self.max_steps)


def _at_least_one(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SolverConfigError(f"{name} must be an integer >= 1, got {value!r}")


def _validate_zeroing(config: ZeroingConfig, cls: str) -> None:
    for name in ("dt", "proximal", "proximal_fade", "tolerance"):
        check_number(f"{cls}.{name}", getattr(config, name), error=SolverConfigError)
    if not 0.0 < config.anchor_ratio < 1.0:
        raise SolverConfigError(
            f"{cls}.anchor_ratio must be in (0, 1), got {config.anchor_ratio!r}"
        )
    if config.scheme not in _SCHEMES:
        raise SolverConfigError(
            f"{cls}.scheme must be one of {', '.join(_SCHEMES)}, got {config.scheme!r}"
        )
    if (
        isinstance(config.backtracking, bool)
        or not isinstance(config.backtracking, int)
        or config.backtracking < 0
    ):
        raise SolverConfigError(
            f"{cls}.backtracking must be an integer >= 0, got {config.backtracking!r}"
        )
    _at_least_one(f"{cls}.max_steps", config.max_steps)


# --------------------------------------------------------------------------- solvers
@dataclass
class _Data:
    """The system over one call: ``W(s) = W - (end - s) W_dot`` (and ``l``), box fixed."""

    W: np.ndarray
    rhs: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    W_dot: np.ndarray | None
    l_dot: np.ndarray | None
    end: float

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(W(s), l(s))``."""
        back = self.end - s
        W = self.W if self.W_dot is None or back == 0.0 else self.W - back * self.W_dot
        rhs = self.rhs if self.l_dot is None or back == 0.0 else self.rhs - back * self.l_dot
        return W, rhs

    def drift(self, z: np.ndarray) -> np.ndarray | None:
        """``W_dot z - l_dot`` (shape (N,)), or None when the data are static."""
        if self.W_dot is None and self.l_dot is None:
            return None
        out = np.zeros(self.rhs.shape[0]) if self.W_dot is None else self.W_dot @ z
        return out if self.l_dot is None else out - self.l_dot


class NetworkSolver:
    """Clock, warm start, derivative estimates and bookkeeping shared by the networks.

    The base of :class:`VPRNNSolver`, :class:`VPZNNSolver` and
    :class:`GradientRNNSolver`; :class:`hocil_control.kkt.NeuralQPSolver`
    runs any of them on a :class:`~hocil_control.qp.QuadraticProgram`.
    """

    name = "network"
    _tolerance: float
    _dt: float
    _max_steps: int

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Clock back to 0; forget the warm start and the previous system."""
        self._t = 0.0
        self._z: np.ndarray | None = None
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def network_time(self) -> float:
        """The network's clock, s."""
        return self._t

    def solve(
        self,
        system: BoundedLinearSystem,
        z0: np.ndarray | None = None,
        duration: float | None = None,
    ) -> NeuralSolution:
        """Integrate the network on ``system``.

        Parameters
        ----------
        system : BoundedLinearSystem
            The snapshot of ``W z = l, z in Omega`` at the end of the call.
        z0 : ndarray, shape (N,), optional
            Initial state; None: the previous call's output (warm start) when
            its size fits, else ``P_Omega(0)``.
        duration : float, optional
            Network seconds to integrate (online: one control period). None:
            static problem, integrate until converged or ``max_steps``.

        Returns
        -------
        NeuralSolution

        Raises
        ------
        SystemValidationError
            ``z0`` of the wrong size or not finite; ``duration`` not positive.
        SolverDivergedError
            The state became non-finite (``scheme="euler"`` with too large a gain).
        """
        start = time.perf_counter()
        if not isinstance(system, BoundedLinearSystem):
            raise SystemValidationError(
                f"{self.name}: system must be a BoundedLinearSystem, got {type(system).__name__}"
            )
        z = self._initial_state(system, z0)
        if duration is None:
            data = _Data(system.W, system.l, system.lower, system.upper, None, None, 0.0)
            z, steps = self._integrate(data, z, self._max_steps, self._dt, offline=True)
        else:
            if not (
                isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0
            ):
                raise SystemValidationError(
                    f"{self.name}: duration must be positive and finite, got {duration!r}"
                )
            W_dot, l_dot = self._rates(system, float(duration))
            data = _Data(system.W, system.l, system.lower, system.upper, W_dot, l_dot, duration)
            n_steps = max(1, math.ceil(duration / self._step_limit(system) - 1e-9))
            z, steps = self._integrate(data, z, n_steps, duration / n_steps, offline=False)
        if not np.isfinite(z).all():
            raise SolverDivergedError(
                f"{self.name}: the network state is not finite after {steps} steps at "
                f"t = {self._t:.6g} s (an Euler step with gain * dt > 2 diverges)"
            )
        residual = system.residual(z)
        self._z = z.copy()
        self._previous = (system.W.copy(), system.l.copy())
        return NeuralSolution(
            z=z,
            residual=residual,
            iterations=steps,
            converged=residual <= self._tolerance,
            network_time=self._t,
            solve_time_s=time.perf_counter() - start,
        )

    # ------------------------------------------------------------------ helpers
    def _initial_state(self, system: BoundedLinearSystem, z0: np.ndarray | None) -> np.ndarray:
        n = system.size
        if z0 is not None:
            z = np.array(z0, dtype=float)
            if z.shape != (n,):
                raise SystemValidationError(
                    f"{self.name}: z0 must have shape ({n},), got {z.shape}"
                )
            if not np.isfinite(z).all():
                raise SystemValidationError(f"{self.name}: z0 is not finite")
            return z
        if self._z is not None and self._z.shape == (n,):
            return self._z.copy()
        return system.project(np.zeros(n))

    def _rates(
        self, system: BoundedLinearSystem, duration: float
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        previous = self._previous
        fits = previous is not None and previous[0].shape == system.W.shape
        W_dot = system.W_dot
        l_dot = system.l_dot
        if W_dot is None and fits and previous is not None:
            W_dot = (system.W - previous[0]) / duration
        if l_dot is None and fits and previous is not None:
            l_dot = (system.l - previous[1]) / duration
        # Exactly static data skip the drift products.
        if W_dot is not None and not W_dot.any():
            W_dot = None
        if l_dot is not None and not l_dot.any():
            l_dot = None
        return W_dot, l_dot

    def _step_limit(self, system: BoundedLinearSystem) -> float:
        return self._dt

    def _integrate(
        self, data: _Data, z: np.ndarray, n_steps: int, h: float, offline: bool
    ) -> tuple[np.ndarray, int]:
        raise NotImplementedError


class _ZeroingSolver(NetworkSolver):
    """The proximal zeroing network of the module docstring; subclasses pick gain and activation."""

    def __init__(
        self,
        config: ZeroingConfig,
        gain: VaryingGain,
        activation: SaturationActivation | BipolarSigmoidActivation,
    ) -> None:
        self.config = config
        self.gain = gain
        self.activation = activation
        self._tolerance = config.tolerance
        self._dt = config.dt
        self._max_steps = config.max_steps
        super().__init__()

    def _integrate(
        self, data: _Data, z: np.ndarray, n_steps: int, h: float, offline: bool
    ) -> tuple[np.ndarray, int]:
        cfg = self.config
        lower, upper = data.lower, data.upper
        n = z.shape[0]
        rho_max = _proximal_weight(data.W, cfg.proximal)
        # Residuals above this get the full proximal weight (see the module docstring).
        rho_scale = cfg.proximal_fade * (1.0 + float(np.abs(data.rhs).max()))
        exact = cfg.scheme == "exact"
        static = data.W_dot is None and data.l_dot is None
        anchor = z.copy()
        steps = 0
        for k in range(n_steps):
            # Linearise at the step's end: for the first-order hold the data are
            # affine in s, so e(z; s + h) is exact and needs no feed-forward estimate.
            W1, l1 = data.at((k + 1) * h)
            F1 = W1 @ z - l1
            drift = data.drift(z)
            F0 = F1 if drift is None else F1 - h * drift
            e_true = z - _clip(z - F0, lower, upper)
            r_true = float(np.abs(e_true).max())
            if static and r_true <= cfg.tolerance:
                # At the equilibrium of static data the rest of the call changes nothing.
                if not offline:
                    self._t += (n_steps - k) * h
                break
            # The proximal weight fades with the residual (no bias near the
            # solution) but keeps a floor, and grows again whenever a step is
            # rejected: near a degenerate active set M_D is almost singular.
            rho = max(rho_max * min(1.0, r_true / rho_scale), _RHO_FLOOR * rho_max)
            gamma_int = self.gain.integral(self._t, h)
            gain_now = self.gain.value(self._t)
            first = True
            while True:
                pull = rho * (z - anchor)
                e0 = z - _clip(z - (F0 + pull), lower, upper)
                if first and float(np.abs(e0).max()) <= cfg.anchor_ratio * r_true:
                    anchor = z.copy()
                    pull = np.zeros(n)
                    e0 = e_true
                first = False
                base = F1 + pull
                u1 = z - base
                e1 = z - _clip(u1, lower, upper)
                free = (u1 >= lower) & (u1 <= upper)
                if exact:
                    target = self.activation.flow(e0, gamma_int)
                else:
                    target = e0 - h * gain_now * self.activation(e0)
                # M_D = (I - D) + D (W + rho I): clamped rows read z_i = bound_i.
                M = W1 * free[:, None]
                M.flat[:: n + 1] += np.where(free, rho, 1.0)
                if drift is None:
                    dz = _solve(M, target - e1)
                    dz_ff = None
                else:
                    # The data's motion over the step (Eqs. 2.29/2.63's feed-forward)
                    # as a second column: the anchor moves with it, so the proximal
                    # term does not resist the predicted motion.
                    both = _solve(M, np.stack([target - e0, e0 - e1], axis=1))
                    dz_ff = both[:, 1]
                    dz = both[:, 0] + dz_ff
                step, accepted = 1.0, True
                if exact and cfg.backtracking:
                    step, accepted = self._safeguard(data, z, dz, base, W1, rho, e1, target)
                if accepted or rho >= rho_max:
                    # At full weight the shortest step is taken anyway: it crosses
                    # the kink that defeated the linearisation.
                    break
                rho = min(rho_max, _RHO_GROWTH * rho)
            z = z + step * dz
            if dz_ff is not None:
                anchor = anchor + step * dz_ff
            self._t += h
            steps += 1
            if not exact and not np.isfinite(z).all():
                break
        return z, steps

    def _safeguard(
        self,
        data: _Data,
        z: np.ndarray,
        dz: np.ndarray,
        base: np.ndarray,
        W1: np.ndarray,
        rho: float,
        e1: np.ndarray,
        target: np.ndarray,
    ) -> tuple[float, bool]:
        """Step length, and whether it passed: halve ``dz`` until ``||e_rho||^2`` drops enough.

        Armijo test ``||e(step)||^2 <= ||e(0)||^2 - 1e-4 step (||e(0)||^2 -
        ||target||^2)`` on the step's end data, at most ``backtracking``
        halvings; the strict decrease rules out the two-cycles of a full
        Newton step on a piecewise-affine residual. When every halving fails
        it returns the shortest one and False (the caller then raises ``rho``).
        """
        lower, upper = data.lower, data.upper
        reference = float(e1 @ e1)
        predicted = max(reference - float(target @ target), 0.0)
        slope = W1 @ dz + rho * dz
        step = 1.0
        for _ in range(self.config.backtracking):
            trial = z + step * dz
            e_trial = trial - _clip(trial - (base + step * slope), lower, upper)
            if float(e_trial @ e_trial) <= reference - 1e-4 * step * predicted:
                return step, True
            step *= 0.5
        return 2.0 * step, False


class VPRNNSolver(_ZeroingSolver):
    """The varying-parameter RNN of Eqs. (2.60)–(2.63) with the box as a VI.

    ``M_D z_dot = -D(W_dot z - l_dot) - beta exp(t) phi(e)`` on the proximal
    natural residual ``e`` with the saturation ``phi`` of Eq. (2.62); see the
    module docstring for the derivation, the gain cap and the integration.

    Parameters
    ----------
    config : VPRNNConfig, optional
    """

    name = "vprnn"

    def __init__(self, config: VPRNNConfig | None = None) -> None:
        cfg = config or VPRNNConfig()
        super().__init__(
            cfg,
            VaryingGain(cfg.beta, cfg.gain_cap),
            SaturationActivation(cfg.saturation_lower, cfg.saturation_upper),
        )


class VPZNNSolver(_ZeroingSolver):
    """The varying-parameter ZNN of Eqs. (2.27)–(2.30) with the box as a VI.

    ``M_D l_dot = -D(B_dot l - P_dot) - mu exp(t) Psi(e)`` with the
    bipolar-sigmoid ``Psi`` of Eq. (2.28) (module docstring); the thesis'
    ``B``, ``P``, ``l`` are this module's ``W``, ``l``, ``z``.

    Parameters
    ----------
    config : VPZNNConfig, optional
    """

    name = "vpznn"

    def __init__(self, config: VPZNNConfig | None = None) -> None:
        cfg = config or VPZNNConfig()
        super().__init__(cfg, VaryingGain(cfg.mu, cfg.gain_cap), BipolarSigmoidActivation(cfg.xi))


class GradientRNNSolver(NetworkSolver):
    """The gradient-descent (projection) RNN of Eq. (2.31), the thesis' baseline.

    ``z_dot = mu (P_Omega(z - (W z - l)) - z)``, forward Euler with the step
    rule of the module docstring. It has no feed-forward term, so online it
    lags a moving solution by about ``z*_dot / (mu * rate)``.

    Parameters
    ----------
    config : GradientRNNConfig, optional
    """

    name = "gradient_rnn"

    def __init__(self, config: GradientRNNConfig | None = None) -> None:
        self.config = config or GradientRNNConfig()
        self._tolerance = self.config.tolerance
        self._dt = self.config.dt
        self._max_steps = self.config.max_steps
        self._spectrum_W: np.ndarray | None = None
        self._kappa = 1.0
        super().__init__()

    def reset(self) -> None:
        """Clock back to 0; forget the warm start, the previous system and the step."""
        super().reset()
        self._spectrum_W = None

    @property
    def step_gain(self) -> float:
        """The dimensionless Euler gain ``mu h`` of the last step rule (``step_safety`` applied)."""
        return self._kappa

    def _step_limit(self, system: BoundedLinearSystem) -> float:
        self._update_kappa(system.W)
        return min(self.config.dt, self._kappa / self.config.mu)

    def _update_kappa(self, W: np.ndarray) -> None:
        ref = self._spectrum_W
        if ref is not None and ref.shape == W.shape:
            drift = float(np.linalg.norm(W - ref))
            if drift <= self.config.spectrum_refresh * float(np.linalg.norm(ref)):
                return
        self._kappa = self.config.step_safety * best_euler_gain(W)
        self._spectrum_W = W.copy()

    def _integrate(
        self, data: _Data, z: np.ndarray, n_steps: int, h: float, offline: bool
    ) -> tuple[np.ndarray, int]:
        cfg = self.config
        if offline:
            self._update_kappa(data.W)
            h = min(cfg.dt, self._kappa / cfg.mu)
        gain = cfg.mu * h
        lower, upper = data.lower, data.upper
        static = data.W_dot is None and data.l_dot is None
        W, rhs = data.W, data.rhs
        steps = 0
        for k in range(n_steps):
            if not static:
                W, rhs = data.at(k * h)
            e = z - _clip(z - (W @ z - rhs), lower, upper)
            if static and float(np.abs(e).max()) <= cfg.tolerance:
                if not offline:
                    self._t += (n_steps - k) * h
                break
            z = z - gain * e
            self._t += h
            steps += 1
        return z, steps


def best_euler_gain(W: np.ndarray, samples: int = 64) -> float:
    """Dimensionless Euler gain ``mu h`` minimising ``max_i |1 - mu h lambda_i(W)|``.

    Searched on ``samples`` points of ``(0, k_max]``, ``k_max = min(1,
    min_i 2 Re lambda_i / |lambda_i|^2)`` (the forward-Euler stability limit
    of ``z_dot = -(W z - l)``). Eigenvalues with ``Re lambda <= 0`` (modes
    the gradient network cannot damp) do not constrain the step.

    Parameters
    ----------
    W : ndarray, shape (N, N)
    samples : int

    Returns
    -------
    float
        The gain, in (0, 1].
    """
    eig = np.linalg.eigvals(W)
    modulus2 = np.abs(eig) ** 2
    scale = float(np.max(np.abs(eig), initial=0.0))
    damped = eig.real > 1e-12 * max(scale, 1e-300)
    if not np.any(damped):
        _LOG.debug("gradient RNN: no eigenvalue of W has a positive real part; unit gain")
        return 1.0
    k_max = min(1.0, float(np.min(2.0 * eig.real[damped] / modulus2[damped])))
    gains = k_max * np.arange(1, samples + 1) / samples
    radius = np.abs(1.0 - gains[:, None] * eig[damped][None, :]).max(axis=1)
    return float(gains[int(np.argmin(radius))])


def _proximal_weight(W: np.ndarray, proximal: float) -> float:
    """``rho = proximal * mean(|diag W|)`` (Frobenius fallback for a zero diagonal)."""
    scale = float(np.mean(np.abs(np.diag(W))))
    if scale <= 0.0:
        scale = float(np.linalg.norm(W)) / math.sqrt(W.shape[0])
    return proximal * (scale if scale > 0.0 else 1.0)


def _clip(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``P_Omega(x)``; ``np.clip`` costs twice as much on vectors this short."""
    return np.minimum(np.maximum(x, lower), upper)


#: LAPACK's gesv without numpy.linalg's wrapper overhead (half the time at N = 31).
_GESV = get_lapack_funcs("gesv", (np.zeros((1, 1)),))


def _solve(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    _, _, x, info = _GESV(M, rhs)
    if info == 0:
        return np.asarray(x)
    # Only a W violating the monotonicity assumption gets here.
    _LOG.debug("singular network matrix (gesv info %d); least-squares step", info)
    return np.linalg.lstsq(M, rhs, rcond=None)[0]


__all__ = [
    "BipolarSigmoidActivation",
    "BoundedLinearSystem",
    "GradientRNNConfig",
    "GradientRNNSolver",
    "NetworkSolver",
    "NeuralSolution",
    "SaturationActivation",
    "VPRNNConfig",
    "VPRNNSolver",
    "VPZNNConfig",
    "VPZNNSolver",
    "VaryingGain",
    "ZeroingConfig",
    "best_euler_gain",
]
