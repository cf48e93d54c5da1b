r"""GMM-based autonomous dynamical systems, unconstrained and globally stable.

Thesis Sec. 4.3.1 and Sec. 4.5.1. A motion is encoded as the autonomous
system of Eq. (4.5)

.. math::
    \dot x = \hat f(x) = \sum_{k=1}^K \omega_k(x)(\Lambda_k x + d_k),
    \qquad \omega_k(x) = \frac{\lambda_k \mathcal{N}(x; \mu_k^x, \Sigma_k^{xx})}
    {\sum_i \lambda_i \mathcal{N}(x; \mu_i^x, \Sigma_i^{xx})}  \quad (4.6)

(the code calls :math:`\Lambda_k` ``A_`` and :math:`d_k` ``b_``).

* ``stable=False``: the GMR dynamical system. A GMM is fitted by EM to the
  joint data :math:`(x, \dot x)` (Eq. 4.2) and Eqs. (4.7)-(4.8) give
  :math:`\Lambda_k = \Sigma_k^{\dot x x}(\Sigma_k^{xx})^{-1}`,
  :math:`d_k = \mu_k^{\dot x} - \Lambda_k \mu_k^x`. Nothing makes it converge
  to the target; it may have spurious attractors or diverge.
* ``stable=True``: the constrained problem of Eq. (4.43), minimising the mean
  squared velocity error subject to the sufficient conditions of Theorem 3,
  Eq. (4.40): :math:`d_k = -\Lambda_k x^*` and
  :math:`\Lambda_k + \Lambda_k^T \prec 0`, with :math:`\Sigma_k \succ 0` and
  priors on the simplex. The constraints are removed by parameterisation,
  so the problem becomes unconstrained and is solved by BFGS with an
  analytic gradient:

  - :math:`\Lambda_k = -(L_k L_k^T + \epsilon I) + (S_k - S_k^T)`, with
    :math:`L_k` lower triangular and :math:`S_k` strictly lower triangular:
    the symmetric part is :math:`\preceq -\epsilon I` (``stability_margin``)
    for every value of the parameters, the skew part is free, and every
    matrix with symmetric part :math:`\preceq -\epsilon I` is reachable;
  - :math:`d_k = -\Lambda_k x^*` is substituted;
  - the position mixture in coordinates whitened by the EM solution
    :math:`(\mu^0_k, \Sigma^0_k = R^0_k R^{0T}_k)`:
    :math:`\mu_k = \mu^0_k + R^0_k\delta_k` and
    :math:`\Sigma_k^{xx} = R^0_k T_k T_k^T R^{0T}_k`, with :math:`T_k` lower
    triangular with a log-parameterised diagonal (positive definite); the
    EM solution is :math:`\delta = 0, T = I`, and every parameter is O(1)
    however thin the tube of the demonstrations;
  - :math:`\lambda = \operatorname{softmax}(\alpha)` (the shift of
    :math:`\alpha`, which leaves :math:`\lambda` unchanged, is pinned by
    :math:`\tfrac12(\bar\alpha - \bar\alpha^0)^2`).

  Eq. (4.43) lists the GMM parameters :math:`\mu^{\dot x}_k` and
  :math:`\Sigma^{\dot x x}_k`; with fixed :math:`(\mu^x_k, \Sigma^{xx}_k)` they
  enter Eq. (4.5) only through :math:`\Lambda_k, d_k` (Eqs. 4.7-4.8), so
  optimising :math:`\Lambda_k` directly is the same problem with the
  redundancy removed (:meth:`GMMDynamicalSystem.joint_gmm` maps back).
  Theorem 3's Lyapunov function is :math:`V = \tfrac12\|x - x^*\|^2` (Eq. 4.41).

**Solving Eq. (4.43) to convergence.** As printed, a mean squared error
over the whole mixture, Eq. (4.43) is ill-posed: the error keeps falling,
ever more slowly, while components sharpen (BFGS was still improving after
4000 iterations, with position covariances shrunk 100-fold), so a fixed
iteration limit stops it at a point that depends on rounding. With the
previous fit (eigenvalue-clipped GMR start, 400 iterations, never
converged), relative perturbations of 1e-12 of the EM mixture moved the
bucket task's velocity MSE (Sec. 4.6.2, seed 0) between 0.0017 and 0.0086
m^2/s^2, or made a covariance singular. The fit now has two stages:

1. **The best stable fit of the EM mixture** (the start). With the
   position mixture fixed at EM's, Eq. (4.43) in :math:`\Lambda` alone is a
   strictly convex quadratic (``ridge`` > 0) over the convex set
   :math:`\{(\Lambda_k + \Lambda_k^T)/2 \preceq -\epsilon I\}`, solved to its
   unique minimiser by accelerated projected gradient
   (:meth:`GMMDynamicalSystem._fit_fixed_mixture`; the projection
   :func:`project_stable` clips the eigenvalues of each symmetric part).
   Its error is ``fit_info_.mse_projected``.
2. **The joint fit, with a proximal term** that keeps the position mixture
   near EM's density model: ``mixture_reg`` :math:`\gamma` times
   :math:`\bar v^2 [\sum_k \mathrm{KL}(\mathcal N_k \| \mathcal N^0_k) +
   \mathrm{KL}(\lambda \| \lambda^0)]`, with
   :math:`\mathrm{KL}(\mathcal N_k\|\mathcal N^0_k) = \tfrac12(\|T_k\|_F^2 +
   \|\delta_k\|^2 - d - 2\sum_i \log T_{k,ii})` in the whitened coordinates
   and :math:`\bar v^2` the mean squared (scaled) velocity, so that
   :math:`\gamma` is dimensionless. It penalises both collapse (the
   log-determinant) and drift, which removes the ill-posed tail;
   :math:`\gamma = 0` is Eq. (4.43) as printed. BFGS (:func:`_bfgs`) stops
   once the gradient's inf-norm is ``gtol`` times its initial value.

Measured with :math:`\gamma` = 1e-3 (``python tools/bench_learn_ds.py
--skip-xnes --perturbation 1e-12``): every fit of the bucket and via-point
tasks (seeds 0-2, K = 4), of the 3-D ``empty_room`` demonstrations (K = 6)
and of the 30 LASA shapes (K = 6) converged, in 210-800 iterations and
0.2-1.9 s (2-core machine under load);
relative perturbations of 1e-12 of the EM means and covariances changed
the final MSE by at most 1e-6 relative (the stopping tolerance), where
the previous fit changed it by up to a factor 5. The bucket task's MSE is
now 0.00228 m^2/s^2 for every perturbation. Smaller :math:`\gamma` fits a
little better but converges slower, and at 1e-4 again reaches
perturbation-dependent solutions (up to 23% apart).

Data are expressed relative to the attractor and divided by one length scale
(the RMS distance to the attractor) before fitting; :math:`\Lambda_k` is
invariant to that scaling, so the stability conditions are unaffected.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import line_search, minimize

from hocil.errors import UnstableModelError
from hocil_learn.gmm import GaussianMixture, log_gaussian_density
from hocil_learn.params import check_params
from hocil_learn.rollout import Rollout, n_steps
from hocil_learn.state import ModelState, StateReader, floats
from hocil_learn.xnes import StableDSNoiseShaper

__all__ = [
    "BatchRollout",
    "DSFitInfo",
    "GMMDynamicalSystem",
    "StabilityReport",
    "as_position_velocity",
    "project_stable",
    "stable_matrix",
]


#: Default length of a roll-out, s (a dynamical system has no time constant).
_DEFAULT_DURATION = 20.0


@dataclass
class BatchRollout(Rollout):
    """Roll-outs of many starts (:meth:`GMMDynamicalSystem.rollout_batch`), shape (T, M, d).

    Attributes
    ----------
    arrival : ndarray of int, shape (M,)
        Index of each start's first sample within ``tol`` of the goal, or
        T - 1 if it never got there.
    arrived : ndarray of bool, shape (M,)
        Whether it got there.
    """

    arrival: np.ndarray = field(kw_only=True)
    arrived: np.ndarray = field(kw_only=True)


@dataclass(frozen=True)
class StabilityReport:
    r"""Numerical check of Theorem 3, Eq. (4.40).

    Attributes
    ----------
    max_sym_eigenvalues : ndarray, shape (K,)
        Largest eigenvalue of :math:`(\Lambda_k + \Lambda_k^T)/2`, 1/s; must be
        negative.
    attractor_residuals : ndarray, shape (K,)
        :math:`\|\Lambda_k x^* + d_k\|`, velocity units; must be ~0.
    tolerance : float
        Residual tolerance used (absolute, velocity units).
    """

    max_sym_eigenvalues: np.ndarray
    attractor_residuals: np.ndarray
    tolerance: float

    @property
    def negative_definite(self) -> bool:
        """All symmetric parts are negative definite."""
        return bool(np.all(self.max_sym_eigenvalues < 0.0))

    @property
    def attractor_ok(self) -> bool:
        r"""All components vanish at the attractor, :math:`d_k = -\Lambda_k x^*`."""
        return bool(np.all(self.attractor_residuals <= self.tolerance))

    @property
    def ok(self) -> bool:
        """Both conditions of Eq. (4.40) hold."""
        return self.negative_definite and self.attractor_ok

    def summary(self) -> str:
        """One-line human-readable verdict."""
        k_eig = int(np.argmax(self.max_sym_eigenvalues))
        k_res = int(np.argmax(self.attractor_residuals))
        return (
            f"stability (Eq. 4.40) {'OK' if self.ok else 'VIOLATED'}: max eigenvalue of "
            f"sym(Lambda_k) = {self.max_sym_eigenvalues[k_eig]:.3e} (k={k_eig}), "
            f"max |Lambda_k x* + d_k| = {self.attractor_residuals[k_res]:.3e} (k={k_res}, "
            f"tol {self.tolerance:.1e})"
        )


@dataclass(frozen=True)
class DSFitInfo:
    r"""Outcome of :meth:`GMMDynamicalSystem.fit`.

    Attributes
    ----------
    mse_initial, mse_final : float
        Mean squared velocity error :math:`\frac1N\sum\|\hat f(x_n) - \dot x_n\|^2`
        before and after the constrained optimisation (equal for
        ``stable=False``), squared velocity units.
    n_iter : int
        Optimiser iterations (0 for ``stable=False``).
    success : bool
        The optimiser's own convergence flag (the model is valid either way).
    message : str
        The optimiser's message.
    n_samples : int
        Data points used.
    mse_projected : float
        After the first stage (the best stable :math:`\Lambda_k` for the EM
        position mixture, see the module docstring), squared velocity units;
        NaN when unknown (``stable=False``, or read from an older file).
    n_iter_projection : int
        Iterations of that stage.
    grad_norm_initial, grad_norm_final : float
        Inf-norm of the gradient of the second stage's objective at its start
        and end (scaled units); the optimiser stops once the ratio is below
        ``gtol``. NaN when unknown.
    """

    mse_initial: float
    mse_final: float
    n_iter: int
    success: bool
    message: str
    n_samples: int
    mse_projected: float = float("nan")
    n_iter_projection: int = 0
    grad_norm_initial: float = float("nan")
    grad_norm_final: float = float("nan")


def stable_matrix(L: np.ndarray, S: np.ndarray, margin: float) -> np.ndarray:
    r""":math:`\Lambda = -(L L^T + \epsilon I) + (S - S^T)`.

    Parameters
    ----------
    L : ndarray, shape (..., d, d)
        Lower-triangular factors (the upper triangle is ignored).
    S : ndarray, shape (..., d, d)
        Strictly lower-triangular skew generators (the rest is ignored).
    margin : float
        :math:`\epsilon > 0`, 1/s.

    Returns
    -------
    ndarray, shape (..., d, d)
        Matrices whose symmetric part is :math:`\preceq -\epsilon I`.
    """
    d = L.shape[-1]
    Lt = np.tril(L)
    St = np.tril(S, -1)
    return -(Lt @ np.swapaxes(Lt, -1, -2) + margin * np.eye(d)) + (St - np.swapaxes(St, -1, -2))


def project_stable(A: np.ndarray, margin: float) -> np.ndarray:
    r"""Nearest matrix satisfying Eq. (4.40) with margin, in the Frobenius norm.

    The projection onto :math:`\{\Lambda: (\Lambda + \Lambda^T)/2 \preceq -\epsilon I\}`.

    The skew part is kept and the eigenvalues of the symmetric part are
    clipped to at most :math:`-\epsilon`; the two parts are orthogonal, so
    this is the nearest matrix of the (convex) set of Eq. (4.40).

    Parameters
    ----------
    A : ndarray, shape (..., d, d)
    margin : float
        :math:`\epsilon \ge 0`, 1/s.

    Returns
    -------
    ndarray, shape (..., d, d)
    """
    sym = 0.5 * (A + np.swapaxes(A, -1, -2))
    evals, evecs = np.linalg.eigh(sym)
    clipped = np.einsum("...ij,...j,...lj->...il", evecs, np.minimum(evals, -margin), evecs)
    out: np.ndarray = clipped + (A - sym)
    return out


@dataclass(frozen=True)
class _OptResult:
    x: np.ndarray
    fun: float
    jac: np.ndarray
    nit: int
    success: bool
    message: str


def _bfgs(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    gtol: float,
    max_iter: int,
) -> _OptResult:
    r"""BFGS with the O(n^2) inverse-Hessian update and a strong-Wolfe line search.

    The algorithm of ``scipy.optimize.minimize(method="BFGS")`` (Nocedal and
    Wright, Algorithm 6.1, :math:`H_0 = I` rescaled by
    :math:`y^Ts/y^Ty` after the first step; the line search is
    ``scipy.optimize.line_search``, c1 = 1e-4, c2 = 0.9), with the update

    .. math::
        H_+ = H + \frac{(s^Ty + y^THy)\,ss^T}{(s^Ty)^2}
        - \frac{Hy\,s^T + s\,(Hy)^T}{s^Ty}

    written with element-wise operations and one matrix-vector product
    instead of scipy's two n-by-n matrix products per iteration. Those
    products (n = 114 for K = 6 in 3-D) are large enough for OpenBLAS to
    run them on several threads: on a loaded 2-core machine that made a
    fit take 26-34 s instead of 2.5 s. Stops when the gradient inf-norm is
    at most ``gtol``, after ``max_iter`` iterations, or when no step
    satisfying the Wolfe conditions is found twice in a row (once after
    resetting H).
    """
    cache: dict[str, Any] = {}

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray]:
        if cache.get("x") is None or not np.array_equal(cache["x"], x):
            f, g = fun(x)
            cache.update(x=x.copy(), f=float(f), g=np.asarray(g, dtype=float))
        return cache["f"], cache["g"]

    def f_only(x: np.ndarray) -> float:
        return evaluate(x)[0]

    def g_only(x: np.ndarray) -> np.ndarray:
        return evaluate(x)[1]

    x = np.array(x0, dtype=float)
    f, g = evaluate(x)
    g = g.copy()
    n = x.size
    H = np.eye(n)
    f_old: float | None = None
    first = True
    reset = False
    it = 0
    message = "maximum number of iterations reached"
    while it < max_iter:
        if float(np.abs(g).max()) <= gtol:
            message = "gradient inf-norm below gtol"
            break
        p = -np.einsum("ij,j->i", H, g)
        if not float(p @ g) < 0.0:  # not a descent direction (H lost positive definiteness)
            H = np.eye(n)
            p = -g
        with warnings.catch_warnings():  # a failed search is handled below
            warnings.filterwarnings("ignore", "The line search algorithm did not converge")
            alpha, *_ = line_search(f_only, g_only, x, p, g, f, f_old)
        if alpha is None:
            if reset:
                message = "line search failed"
                break
            H = np.eye(n)  # retry once along the steepest descent
            first, reset = True, True
            continue
        reset = False
        s = alpha * p
        x_new = x + s
        f_new, g_new = evaluate(x_new)
        y = g_new - g
        sy = float(s @ y)
        if sy > 0.0:
            if first:
                H *= sy / float(y @ y)
                first = False
            Hy = np.einsum("ij,j->i", H, y)
            H += ((sy + float(y @ Hy)) / sy**2) * np.multiply.outer(s, s)
            H -= np.multiply.outer(Hy / sy, s)
            H -= np.multiply.outer(s, Hy / sy)
        f_old, f, x, g = f, f_new, x_new, g_new.copy()
        it += 1
    success = float(np.abs(g).max()) <= gtol
    return _OptResult(x, f, g, it, success, message)


def _get_attr(obj: Any, names: Sequence[str]) -> Any:
    for n in names:
        if hasattr(obj, n):
            return getattr(obj, n)
    return None


def as_position_velocity(demos: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normalise demonstrations to a list of (positions, velocities).

    Parameters
    ----------
    demos : sequence
        Each item is one of: a tuple ``(t, x)`` or ``(t, x, xd)`` with ``t``
        shape (T,) in s and ``x``/``xd`` shape (T, d); or an object with
        attributes ``t`` (or ``times``) and ``x`` (or ``positions``), and
        optionally ``xd`` (or ``velocities``). Missing velocities are
        estimated by central differences (``numpy.gradient``).

    Returns
    -------
    list of (ndarray (T, d), ndarray (T, d))

    Raises
    ------
    ValueError
        If there are no demonstrations, a demonstration has fewer than two
        samples, shapes disagree, times are not strictly increasing, or a value
        is not finite.
    """
    if isinstance(demos, np.ndarray) or not isinstance(demos, Sequence) or len(demos) == 0:
        raise ValueError("demos must be a non-empty sequence of demonstrations")
    out: list[tuple[np.ndarray, np.ndarray]] = []
    dim: int | None = None
    for i, demo in enumerate(demos):
        if isinstance(demo, tuple):
            if len(demo) not in (2, 3):
                raise ValueError(f"demos[{i}]: a tuple must be (t, x) or (t, x, xd)")
            t, x = demo[0], demo[1]
            xd = demo[2] if len(demo) == 3 else None
        else:
            t = _get_attr(demo, ("t", "times", "time"))
            x = _get_attr(demo, ("x", "positions", "position", "pos"))
            xd = _get_attr(demo, ("xd", "velocities", "velocity", "vel"))
            if t is None or x is None:
                raise ValueError(f"demos[{i}]: needs attributes t and x (or a (t, x) tuple)")
        t = np.asarray(t, dtype=float).reshape(-1)
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[0] != t.size:
            raise ValueError(
                f"demos[{i}]: x must have shape (T, d) with T = len(t) = {t.size}, got {x.shape}"
            )
        if t.size < 2:
            raise ValueError(f"demos[{i}]: needs at least 2 samples, got {t.size}")
        if dim is None:
            dim = x.shape[1]
        elif x.shape[1] != dim:
            raise ValueError(f"demos[{i}]: dimension {x.shape[1]} differs from demos[0] ({dim})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ValueError(f"demos[{i}]: t and x must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError(f"demos[{i}]: t must be strictly increasing")
        if xd is None:
            xd = np.gradient(x, t, axis=0)
        else:
            xd = np.asarray(xd, dtype=float)
            if xd.shape != x.shape:
                raise ValueError(f"demos[{i}]: xd shape {xd.shape} differs from x {x.shape}")
            if not np.all(np.isfinite(xd)):
                raise ValueError(f"demos[{i}]: xd must be finite")
        out.append((x, xd))
    return out


@dataclass
class _Unpacked:
    alpha: np.ndarray  # (K,)
    delta: np.ndarray  # (K, d) whitened mean shift
    T: np.ndarray  # (K, d, d) lower, positive diagonal (whitened covariance factor)
    log_diag: np.ndarray  # (K, d) log of T's diagonal
    mu: np.ndarray  # (K, d)
    R: np.ndarray  # (K, d, d) = R0 T, lower, positive diagonal
    L: np.ndarray  # (K, d, d) lower
    S: np.ndarray  # (K, d, d) strictly lower


@dataclass(frozen=True)
class _Reference:
    """The EM position mixture that whitens the second stage (scaled units)."""

    alpha: np.ndarray  # (K,) log priors
    mu: np.ndarray  # (K, d)
    R: np.ndarray  # (K, d, d) Cholesky factors
    weight: float  # gamma * mean squared scaled velocity


class GMMDynamicalSystem:
    r"""GMM/GMR autonomous dynamical system, Eqs. (4.1)-(4.8), optionally stable.

    Rolled out until it reaches its goal (``time_invariant``; the signature
    and result of :mod:`hocil_learn.rollout`).

    Parameters
    ----------
    n_components : int
        Number of Gaussian components K.
    stable : bool
        Fit under Theorem 3 (Eq. 4.43) if True, plain GMR (Eqs. 4.7-4.8) if
        False.
    rng : numpy.random.Generator
        Randomness of the EM initialisation. Required.
    stability_margin : float
        :math:`\epsilon` in 1/s: every fitted :math:`(\Lambda_k +
        \Lambda_k^T)/2 \preceq -\epsilon I`, a strict version of Eq. (4.40)
        that survives rounding. It is also the slowest contraction allowed:
        far from the data, where one component dominates, the distance to
        the goal shrinks at least as :math:`e^{-\epsilon t}` (10 s time
        constant by default).
    reg_covar : float
        EM covariance ridge, in squared *scaled* units (data are divided by
        their RMS distance to the attractor).
    max_iter : int
        Iteration limit of the second (joint) stage of the constrained fit;
        measured fits converge in 150-900 iterations.
    max_samples : int
        The training set is thinned uniformly to at most this many points
        (EM and the optimiser both scale linearly with it).
    attractor : array_like, shape (d,), optional
        Target :math:`x^*`. Default: the mean of the demonstrations' final
        positions.
    optimizer : str
        ``"BFGS"`` (default): :func:`_bfgs`, scipy's BFGS algorithm with an
        O(n^2) update (measured 1.2 s against scipy's 2.5 s on one BLAS
        thread and 26-34 s on two threads of a loaded machine, 3-D, K = 6);
        any other name is passed to ``scipy.optimize.minimize`` (L-BFGS-B
        needed 2-5 times more iterations here).
    ridge : float
        Weight of :math:`\sum_k\|\Lambda_k\|_F^2` (s^2 scaled-velocity^2
        units) added to Eq. (4.43)'s objective; keeps rarely activated
        components from becoming needlessly stiff.
    mixture_reg : float
        :math:`\gamma`, dimensionless weight of the proximal term that keeps
        the position mixture near the EM solution during the joint fit
        (module docstring); 0 is Eq. (4.43) as printed.
    gtol : float
        The joint fit stops once the gradient's inf-norm is below ``gtol``
        times its initial value.

    Attributes
    ----------
    attractor_ : ndarray, shape (d,)
        Training attractor :math:`x^*` (m or data units).
    priors_ : ndarray, shape (K,)
        :math:`\lambda_k`.
    means_ : ndarray, shape (K, d)
        Position means :math:`\mu_k^x`.
    covariances_ : ndarray, shape (K, d, d)
        Position covariances :math:`\Sigma_k^{xx}`.
    A_ : ndarray, shape (K, d, d)
        :math:`\Lambda_k` in 1/s (Eq. 4.7).
    b_ : ndarray, shape (K, d)
        :math:`d_k` in velocity units (Eq. 4.8).
    fit_info_ : DSFitInfo
        Optimisation summary.
    """

    def __init__(
        self,
        n_components: int = 6,
        *,
        stable: bool = True,
        rng: np.random.Generator | None = None,
        stability_margin: float = 0.1,
        reg_covar: float = 1e-4,
        max_iter: int = 3000,
        max_samples: int = 2000,
        attractor: np.ndarray | None = None,
        optimizer: str = "BFGS",
        ridge: float = 1e-4,
        mixture_reg: float = 1e-3,
        gtol: float = 1e-6,
    ) -> None:
        if int(n_components) != n_components or n_components < 1:
            raise ValueError(f"n_components must be an integer >= 1, got {n_components}")
        if rng is None or not isinstance(rng, np.random.Generator):
            raise TypeError("rng: an explicit numpy.random.Generator is required")
        if not (np.isfinite(stability_margin) and stability_margin > 0.0):
            raise ValueError(f"stability_margin must be > 0, got {stability_margin}")
        if int(max_iter) != max_iter or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter}")
        if int(max_samples) != max_samples or max_samples < 2:
            raise ValueError(f"max_samples must be an integer >= 2, got {max_samples}")
        self.n_components = int(n_components)
        self.stable = bool(stable)
        self.rng = rng
        self.stability_margin = float(stability_margin)
        self.reg_covar = float(reg_covar)
        self.max_iter = int(max_iter)
        self.max_samples = int(max_samples)
        self.attractor = None if attractor is None else np.asarray(attractor, dtype=float)
        self.optimizer = str(optimizer)
        if not (np.isfinite(ridge) and ridge >= 0.0):
            raise ValueError(f"ridge must be >= 0, got {ridge}")
        self.ridge = float(ridge)
        if not (np.isfinite(mixture_reg) and mixture_reg >= 0.0):
            raise ValueError(f"mixture_reg must be >= 0, got {mixture_reg}")
        self.mixture_reg = float(mixture_reg)
        if not (np.isfinite(gtol) and 0.0 < gtol < 1.0):
            raise ValueError(f"gtol must be in (0, 1), got {gtol}")
        self.gtol = float(gtol)
        self._start: np.ndarray | None = None
        self._goal: np.ndarray | None = None

    #: A time-invariant system: rolled out until it reaches its goal.
    time_invariant: ClassVar[bool] = True

    # ------------------------------------------------------------------ fit
    def fit(self, demos: Any) -> GMMDynamicalSystem:
        """Fit to demonstrations.

        Parameters
        ----------
        demos : sequence
            See :func:`as_position_velocity`: ``(t, x)``/``(t, x, xd)`` tuples
            or demonstration objects, positions shape (T_i, d).

        Returns
        -------
        GMMDynamicalSystem
            ``self``, with the goal configured at the attractor and the start at
            the first demonstration's first point.
        """
        pairs = as_position_velocity(demos)
        X = np.concatenate([p[0] for p in pairs])
        Xd = np.concatenate([p[1] for p in pairs])
        if self.attractor is not None:
            if self.attractor.shape != (X.shape[1],):
                raise ValueError(
                    f"attractor must have shape ({X.shape[1]},), got {self.attractor.shape}"
                )
            x_star = self.attractor.copy()
        else:
            x_star = np.mean([p[0][-1] for p in pairs], axis=0)
        return self.fit_arrays(X, Xd, x_star, start=pairs[0][0][0])

    def fit_arrays(
        self,
        X: np.ndarray,
        Xd: np.ndarray,
        attractor: np.ndarray,
        start: np.ndarray | None = None,
    ) -> GMMDynamicalSystem:
        """Fit to stacked position/velocity samples.

        Parameters
        ----------
        X, Xd : ndarray, shape (N, d)
            Positions and velocities.
        attractor : ndarray, shape (d,)
            Target :math:`x^*`.
        start : ndarray, shape (d,), optional
            Default roll-out start.

        Returns
        -------
        GMMDynamicalSystem
            ``self``.
        """
        X = np.asarray(X, dtype=float)
        Xd = np.asarray(Xd, dtype=float)
        x_star = np.asarray(attractor, dtype=float)
        if X.ndim != 2 or Xd.shape != X.shape:
            raise ValueError(f"X and Xd must have equal shapes (N, d), got {X.shape}, {Xd.shape}")
        if x_star.shape != (X.shape[1],):
            raise ValueError(f"attractor must have shape ({X.shape[1]},), got {x_star.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Xd)) and np.all(np.isfinite(x_star))):
            raise ValueError("X, Xd and attractor must be finite")
        n, d = X.shape
        if n < 2 * self.n_components:
            raise ValueError(f"{n} samples are too few for {self.n_components} components")
        if n > self.max_samples:
            keep = np.unique(np.linspace(0, n - 1, self.max_samples).round().astype(int))
            X, Xd = X[keep], Xd[keep]
            n = X.shape[0]
        scale = float(np.sqrt(np.mean(np.sum((X - x_star) ** 2, axis=1))))
        if not scale > 0.0:
            raise ValueError("all positions coincide with the attractor")
        Y = (X - x_star) / scale
        V = Xd / scale

        gmm = GaussianMixture(self.n_components, reg_covar=self.reg_covar, rng=self.rng)
        gmm.fit(np.hstack([Y, V]))
        ix, iv = np.arange(d), np.arange(d, 2 * d)
        mu_x = gmm.means_[:, ix]
        s_xx = gmm.covariances_[:, ix][:, :, ix]
        s_vx = gmm.covariances_[:, iv][:, :, ix]
        A = np.swapaxes(np.linalg.solve(s_xx, np.swapaxes(s_vx, 1, 2)), 1, 2)  # Eq. (4.7)
        b = gmm.means_[:, iv] - np.einsum("kij,kj->ki", A, mu_x)  # Eq. (4.8), scaled
        priors = gmm.weights_.copy()

        self.attractor_ = x_star
        self.scale_ = scale
        self.n_features_in_ = d
        self._set_scaled(priors, mu_x, s_xx, A, b)
        mse0 = self._mse_scaled(Y, V)
        if not self.stable:
            self.fit_info_ = DSFitInfo(
                mse0 * scale**2, mse0 * scale**2, 0, True, "unconstrained GMR", n
            )
        else:
            self._fit_stable(Y, V, priors, mu_x, s_xx, A, mse0 * scale**2)
            self.check_stability(raise_on_failure=True)
        self.configure(start=X[0] if start is None else start, goal=x_star)
        return self

    def _set_scaled(
        self, priors: np.ndarray, mu: np.ndarray, cov: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> None:
        """Store parameters given in scaled, attractor-centred coordinates."""
        s, x_star = self.scale_, self.attractor_
        self.priors_ = priors
        self.means_ = x_star + s * mu
        self.covariances_ = s**2 * cov
        self.A_ = A.copy()
        # Scaled: v~ = A y + b~ with y = (x - x*)/s, v~ = v/s  =>  v = A x + (s b~ - A x*).
        self.b_ = s * b - np.einsum("kij,j->ki", A, x_star)

    # ---------------------------------------------- constrained fit internals
    def _fit_stable(
        self,
        Y: np.ndarray,
        V: np.ndarray,
        priors: np.ndarray,
        mu: np.ndarray,
        cov: np.ndarray,
        A_gmr: np.ndarray,
        mse_gmr: float,
    ) -> None:
        """Eq. (4.43) in two stages (module docstring); scaled units in, model set."""
        k, d = self.n_components, self.n_features_in_
        scale = self.scale_
        A_proj, n_proj = self._fit_fixed_mixture(Y, V, self._gmm_weights(Y, priors, mu, cov), A_gmr)
        self._set_scaled(priors, mu, cov, A_proj, np.zeros((k, d)))
        mse_proj = self._mse_scaled(Y, V)
        with np.errstate(divide="ignore"):
            alpha0 = np.log(priors)
        alpha0 = np.maximum(alpha0, np.log(1e-12))
        self._ref = _Reference(
            alpha0,
            mu.copy(),
            np.linalg.cholesky(cov),
            self.mixture_reg * float(np.mean(np.sum(V * V, axis=1))),
        )
        p0 = self._pack(A_proj)
        _, g0 = self._objective(p0, Y, V)
        g0_norm = float(np.abs(g0).max())
        gtol = self.gtol * max(g0_norm, 1e-300)
        if self.optimizer.upper() == "BFGS":
            res: Any = _bfgs(lambda p: self._objective(p, Y, V), p0, gtol, self.max_iter)
        else:
            res = minimize(
                self._objective,
                p0,
                args=(Y, V),
                jac=True,
                method=self.optimizer,
                options={"maxiter": self.max_iter, "gtol": gtol},
            )
        g_final = float(np.abs(res.jac).max()) if getattr(res, "jac", None) is not None else np.nan
        u = self._unpack(res.x)
        A_s = stable_matrix(u.L, u.S, self.stability_margin)
        w = np.exp(u.alpha - u.alpha.max())
        self._set_scaled(w / w.sum(), u.mu, u.R @ np.swapaxes(u.R, 1, 2), A_s, np.zeros((k, d)))
        mse1 = self._mse_scaled(Y, V)
        converged = bool(res.success) or g_final <= self.gtol * g0_norm
        self.fit_info_ = DSFitInfo(
            mse_gmr,
            mse1 * scale**2,
            int(res.nit),
            converged,
            str(res.message),
            Y.shape[0],
            mse_projected=mse_proj * scale**2,
            n_iter_projection=n_proj,
            grad_norm_initial=g0_norm,
            grad_norm_final=g_final,
        )

    @staticmethod
    def _gmm_weights(
        Y: np.ndarray, priors: np.ndarray, mu: np.ndarray, cov: np.ndarray
    ) -> np.ndarray:
        """Eq. (4.6) activations, shape (N, K), for a mixture in scaled units."""
        with np.errstate(divide="ignore"):
            log_pi = np.log(priors)
        a = log_gaussian_density(Y, mu, cov) + log_pi[None]
        a -= a.max(axis=1, keepdims=True)
        w = np.exp(a)
        out: np.ndarray = w / w.sum(axis=1, keepdims=True)
        return out

    def _fit_fixed_mixture(
        self,
        Y: np.ndarray,
        V: np.ndarray,
        w: np.ndarray,
        A0: np.ndarray,
        tol: float = 1e-11,
        max_iter: int = 50000,
    ) -> tuple[np.ndarray, int]:
        r"""First stage: Eq. (4.43) over :math:`\Lambda` with the mixture fixed.

        Minimises :math:`\frac{1}{2N}\sum_n\|\sum_k w_{nk}\Lambda_k y_n - v_n\|^2
        + \text{ridge}\sum_k\|\Lambda_k\|_F^2` over
        :math:`(\Lambda_k + \Lambda_k^T)/2 \preceq -\epsilon I`: with
        :math:`z_n = [w_{n1} y_n; \dots; w_{nK} y_n]` the objective is the
        quadratic :math:`\tfrac12\operatorname{tr}(\Lambda H \Lambda^T) -
        \operatorname{tr}(\Lambda C)` of :math:`\Lambda = [\Lambda_1 \dots
        \Lambda_K]` (d, K d), :math:`H = Z^T Z / N + 2\,\text{ridge}\,I`,
        :math:`C = Z^T V / N`, minimised by FISTA with gradient-based adaptive
        restart (O'Donoghue and Candes 2015) and the projection
        :func:`project_stable`. Stops when a step moves :math:`\Lambda` by
        less than ``tol`` (1 + :math:`\|\Lambda\|`) (Frobenius).

        Returns
        -------
        A : ndarray, shape (K, d, d)
            The (unique, for ridge > 0) minimiser.
        n_iter : int
        """
        n, d = Y.shape
        k = w.shape[1]
        Z = (w[:, :, None] * Y[:, None, :]).reshape(n, k * d)
        H = Z.T @ Z / n + 2.0 * self.ridge * np.eye(k * d)
        C = Z.T @ V / n
        lip = float(np.linalg.eigvalsh(H)[-1])
        eps = self.stability_margin

        def flat(A: np.ndarray) -> np.ndarray:
            return np.swapaxes(A, 0, 1).reshape(d, k * d)

        def blocks(B: np.ndarray) -> np.ndarray:
            return np.swapaxes(B.reshape(d, k, d), 0, 1)

        x = project_stable(A0, eps)
        y = x.copy()
        t = 1.0
        n_iter = 0
        for n_iter in range(1, max_iter + 1):  # noqa: B007 (returned)
            x_new = project_stable(y - blocks(flat(y) @ H - C.T) / lip, eps)
            if np.sum((y - x_new) * (x_new - x)) > 0.0:  # restart: momentum points uphill
                y, t = x.copy(), 1.0
                continue
            t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
            y = x_new + (t - 1.0) / t_new * (x_new - x)
            step = float(np.linalg.norm(x_new - x))
            x, t = x_new, t_new
            if step <= tol * (1.0 + float(np.linalg.norm(x))):
                break
        return x, n_iter

    def _n_tril(self) -> tuple[int, int]:
        d = self.n_features_in_
        return d * (d + 1) // 2, d * (d - 1) // 2

    def _pack(self, A: np.ndarray) -> np.ndarray:
        r"""Second-stage start: the EM mixture (:math:`\delta = 0, T = I`) and ``A``.

        ``A`` must satisfy Eq. (4.40) with margin :math:`\epsilon`; its
        :math:`-\mathrm{sym}(A) - \epsilon I \succeq 0` is factored by an
        eigen-decomposition (it is singular where the constraint is active).
        """
        k, d = self.n_components, self.n_features_in_
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        sym = 0.5 * (A + np.swapaxes(A, 1, 2))
        skew = 0.5 * (A - np.swapaxes(A, 1, 2))
        evals, evecs = np.linalg.eigh(-sym)
        P = np.einsum(
            "kij,kj,klj->kil", evecs, np.maximum(evals - self.stability_margin, 0.0), evecs
        )
        # Cholesky of the PSD P (ridge 1e-14: P is singular on active constraints).
        Lc = np.linalg.cholesky(P + 1e-14 * np.eye(d))
        parts = [
            self._ref.alpha,
            np.zeros(k * d),
            np.zeros(k * il[0].size),
            Lc[:, il[0], il[1]].reshape(-1),
            skew[:, isl[0], isl[1]].reshape(-1),
        ]
        return np.concatenate(parts)

    def _unpack(self, p: np.ndarray) -> _Unpacked:
        k, d = self.n_components, self.n_features_in_
        nt, ns = self._n_tril()
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        ref = self._ref
        i = 0
        alpha = p[i : i + k]
        i += k
        delta = p[i : i + k * d].reshape(k, d)
        i += k * d
        T = np.zeros((k, d, d))
        T[:, il[0], il[1]] = p[i : i + k * nt].reshape(k, nt)
        i += k * nt
        diag = np.arange(d)
        log_diag = T[:, diag, diag].copy()
        T[:, diag, diag] = np.exp(np.clip(log_diag, -30.0, 30.0))
        L = np.zeros((k, d, d))
        L[:, il[0], il[1]] = p[i : i + k * nt].reshape(k, nt)
        i += k * nt
        S = np.zeros((k, d, d))
        S[:, isl[0], isl[1]] = p[i : i + k * ns].reshape(k, ns)
        mu = ref.mu + np.einsum("kij,kj->ki", ref.R, delta)
        return _Unpacked(alpha, delta, T, log_diag, mu, ref.R @ T, L, S)

    def _objective(self, p: np.ndarray, Y: np.ndarray, V: np.ndarray) -> tuple[float, np.ndarray]:
        r"""Second-stage objective (Eq. 4.43 plus the proximal term) and its gradient.

        :math:`F = \frac{1}{2N}\sum_n \|\hat f(y_n) - v_n\|^2 +
        \text{ridge}\sum_k\|\Lambda_k\|_F^2 + \gamma\bar v^2[\sum_k
        \mathrm{KL}(\mathcal N_k\|\mathcal N^0_k) + \mathrm{KL}(\lambda\|\lambda^0)]
        + \tfrac12(\bar\alpha - \bar\alpha^0)^2` with
        :math:`\hat f(y) = \sum_k \omega_k(y) \Lambda_k y` (attractor at 0,
        scaled units), in the whitened parameters of the module docstring.
        """
        k, d = self.n_components, self.n_features_in_
        n = Y.shape[0]
        ref = self._ref
        u = self._unpack(p)
        A = stable_matrix(u.L, u.S, self.stability_margin)
        amax = float(u.alpha.max())
        log_pi = u.alpha - (amax + np.log(np.sum(np.exp(u.alpha - amax))))
        cov = u.R @ np.swapaxes(u.R, 1, 2)
        a = log_gaussian_density(Y, u.mu, cov, chol=u.R) + log_pi[None]
        a -= a.max(axis=1, keepdims=True)
        w = np.exp(a)
        w /= w.sum(axis=1, keepdims=True)  # (N, K), Eq. (4.6)
        # Component-major products: every sum over the N samples is one GEMM.
        g = (Y @ np.swapaxes(A, 1, 2).transpose(1, 0, 2).reshape(d, k * d)).reshape(n, k, d)
        f = np.einsum("nk,nki->ni", w, g)
        r = f - V
        F = 0.5 * float(np.einsum("ni,ni->", r, r)) / n
        rn = r / n
        wr = (w[:, :, None] * rn[:, None, :]).reshape(n, k * d)
        G = (wr.T @ Y).reshape(k, d, d)  # dF/dLambda_k = sum_n w_nk r_n y_n^T / N
        # Ridge on Lambda_k: a component that few points activate is otherwise
        # free to become arbitrarily stiff (measured |eig| > 1000 1/s), which
        # makes roll-outs stiff without improving the fit.
        F += self.ridge * float(np.sum(A * A))
        G = G + 2.0 * self.ridge * A
        c = np.einsum("nki,ni->nk", g, rn)
        e = w * (c - np.einsum("nk,nk->n", w, c)[:, None])  # dF/d(log-weight logits)
        e_sum = e.sum(axis=0)
        g_alpha = e_sum
        R_inv = np.linalg.inv(u.R)
        cov_inv = np.swapaxes(R_inv, 1, 2) @ R_inv
        eY = e.T @ Y  # (K, d)
        first = eY - e_sum[:, None] * u.mu  # sum_n e_nk (y_n - mu_k)
        g_mu = np.einsum("kij,kj->ki", cov_inv, first)
        # M_k = sum_n e_nk (y_n - mu_k)(y_n - mu_k)^T from sum_n e_nk y_n y_n^T.
        eYY = (e.T @ (Y[:, :, None] * Y[:, None, :]).reshape(n, d * d)).reshape(k, d, d)
        mu_eY = u.mu[:, :, None] * eY[:, None, :]
        M = (
            eYY
            - mu_eY
            - np.swapaxes(mu_eY, 1, 2)
            + e_sum[:, None, None] * u.mu[:, :, None] * u.mu[:, None, :]
        )
        H = 0.5 * (cov_inv @ M @ cov_inv - e_sum[:, None, None] * cov_inv)  # dF/dSigma
        g_delta = np.einsum("kji,kj->ki", ref.R, g_mu)  # mu = mu0 + R0 delta
        g_T = np.swapaxes(ref.R, 1, 2) @ (2.0 * H @ u.R)  # Sigma = R0 T T^T R0^T
        diag = np.arange(d)
        gam = ref.weight
        if gam > 0.0:
            # KL(N_k || N0_k), whitened: (|T|^2 + |delta|^2 - d - 2 sum log T_ii) / 2.
            kl_gauss = np.sum(u.T * u.T) + np.sum(u.delta * u.delta) - 2.0 * np.sum(u.log_diag)
            F += 0.5 * gam * (float(kl_gauss) - k * d)
            g_T = g_T + gam * u.T
        g_T[:, diag, diag] *= u.T[:, diag, diag]  # log-parameterised diagonal
        if gam > 0.0:
            g_T[:, diag, diag] -= gam
            g_delta = g_delta + gam * u.delta
            a0 = ref.alpha - (ref.alpha.max() + np.log(np.sum(np.exp(ref.alpha - ref.alpha.max()))))
            lam = np.exp(log_pi)
            kl = float(np.sum(lam * (log_pi - a0)))
            F += gam * kl
            g_alpha = g_alpha + gam * lam * (log_pi - a0 - kl)
        shift = float(u.alpha.mean() - ref.alpha.mean())
        F += 0.5 * shift * shift
        g_alpha = g_alpha + shift / k
        g_L = -(G + np.swapaxes(G, 1, 2)) @ np.tril(u.L)
        g_S = G - np.swapaxes(G, 1, 2)
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        grad = np.concatenate(
            [
                g_alpha,
                g_delta.reshape(-1),
                g_T[:, il[0], il[1]].reshape(-1),
                g_L[:, il[0], il[1]].reshape(-1),
                g_S[:, isl[0], isl[1]].reshape(-1),
            ]
        )
        return F, grad

    def _mse_scaled(self, Y: np.ndarray, V: np.ndarray) -> float:
        x = self.attractor_ + self.scale_ * Y
        err = self._velocity_train(x) / self.scale_ - V
        return float(np.mean(np.sum(err * err, axis=1)))

    # ------------------------------------------------------------ evaluation
    def _check_fitted(self) -> None:
        if not hasattr(self, "A_"):
            raise RuntimeError("GMMDynamicalSystem is not fitted; call fit(demos) first")

    def weights(self, x: np.ndarray) -> np.ndarray:
        r"""Activation weights :math:`\omega_k(x)` of Eq. (4.6), shape (N, K), training frame.

        ``x`` has shape (N, d).
        """
        self._check_fitted()
        with np.errstate(divide="ignore"):
            log_pi = np.log(self.priors_)
        a = log_gaussian_density(x, self.means_, self.covariances_) + log_pi[None]
        a -= a.max(axis=1, keepdims=True)
        w = np.exp(a)
        out: np.ndarray = w / w.sum(axis=1, keepdims=True)
        return out

    def _velocity_train(self, x: np.ndarray) -> np.ndarray:
        w = self.weights(x)
        g = np.einsum("kij,nj->nki", self.A_, x) + self.b_[None]
        out: np.ndarray = np.einsum("nk,nki->ni", w, g)
        return out

    def velocity(self, x: np.ndarray) -> np.ndarray:
        r""":math:`\dot x = \hat f(x)`, Eq. (4.5), translated to the configured goal.

        Parameters
        ----------
        x : ndarray, shape (N, d) or (d,)
            Positions.

        Returns
        -------
        ndarray, same shape as ``x``
            Velocities.
        """
        self._check_fitted()
        arr = np.asarray(x, dtype=float)
        single = arr.ndim == 1
        X = arr[None] if single else arr
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"x must have shape (N, {self.n_features_in_}), got {arr.shape}")
        assert self._goal is not None
        v = self._velocity_train(X - self._goal + self.attractor_)
        return v[0] if single else v

    __call__ = velocity

    def configure(
        self, *, start: np.ndarray | None = None, goal: np.ndarray | None = None
    ) -> GMMDynamicalSystem:
        r"""Set the roll-out start and the goal.

        Moving the goal translates the whole vector field so that the
        attractor lands on it: :math:`\dot x = \hat f(x - g + x^*)`; a
        translation preserves Eq. (4.40) with :math:`x^*` replaced by g.

        Parameters
        ----------
        start : ndarray, shape (d,), optional
        goal : ndarray, shape (d,), optional

        Returns
        -------
        GMMDynamicalSystem
            ``self``.
        """
        self._check_fitted()
        d = self.n_features_in_
        for name, v in (("start", start), ("goal", goal)):
            if v is not None:
                arr = np.asarray(v, dtype=float)
                if arr.shape != (d,) or not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name} must be a finite array of shape ({d},), got {arr}")
        if start is not None:
            self._start = np.asarray(start, dtype=float).copy()
        if goal is not None:
            self._goal = np.asarray(goal, dtype=float).copy()
        return self

    @property
    def n_dims_(self) -> int:
        """Dimension d (``n_features_in_``)."""
        self._check_fitted()
        return int(self.n_features_in_)

    @property
    def goal(self) -> np.ndarray:
        """Configured goal (attractor after translation), shape (d,)."""
        self._check_fitted()
        assert self._goal is not None
        return self._goal.copy()

    @property
    def start(self) -> np.ndarray:
        """Configured roll-out start, shape (d,)."""
        self._check_fitted()
        assert self._start is not None
        return self._start.copy()

    def rollout(
        self, dt: float, duration: float | None = None, *, tol: float | None = None
    ) -> Rollout:
        r"""Integrate from the configured start (:mod:`hocil_learn.rollout`).

        Classic 4th-order Runge-Kutta with a fixed step.

        Parameters
        ----------
        dt : float
            Step, s.
        duration : float, optional
            Longest roll-out, s (default 20 s); ``round(duration / dt)`` steps.
        tol : float, optional
            Stop once :math:`\|x - g\| <` ``tol`` (position units).

        Returns
        -------
        Rollout
            ``t`` (T,), ``x`` and ``xd`` (T, d); no acceleration.
        """
        roll = self.rollout_batch(self.start[None], dt, duration, tol=tol)
        n = int(roll.arrival[0]) + 1
        return Rollout(roll.t[:n], roll.x[:n, 0], roll.xd[:n, 0], None, bool(roll.arrived[0]))

    def rollout_batch(
        self,
        starts: np.ndarray,
        dt: float,
        duration: float | None = None,
        *,
        tol: float | None = None,
    ) -> BatchRollout:
        """Integrate many starts at once (RK4, fixed step).

        Parameters
        ----------
        starts : ndarray, shape (M, d)
        dt, duration, tol : float
            As in :meth:`rollout`. Points that reach the goal are frozen, and
            the roll-out ends once all have.

        Returns
        -------
        BatchRollout
            ``x``, ``xd`` of shape (T, M, d); ``arrival`` and ``arrived``.
        """
        self._check_fitted()
        n_total = n_steps(dt, _DEFAULT_DURATION if duration is None else duration)
        if tol is not None and not (np.isfinite(tol) and tol > 0.0):
            raise ValueError(f"tol must be positive and finite, got {tol}")
        x = np.array(starts, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_features_in_:
            raise ValueError(f"starts must have shape (M, {self.n_features_in_}), got {x.shape}")
        goal = self.goal
        xs = [x.copy()]
        vs = [self.velocity(x)]
        arrival = np.full(x.shape[0], -1)
        active = np.ones(x.shape[0], dtype=bool)
        for step in range(n_total):
            if tol is not None:
                dist = np.linalg.norm(x - goal, axis=1)
                newly = active & (dist < tol)
                arrival[newly] = step
                active &= ~newly
                if not active.any():
                    break
            xa = x[active]
            k1 = vs[-1][active]
            k2 = self.velocity(xa + 0.5 * dt * k1)
            k3 = self.velocity(xa + 0.5 * dt * k2)
            k4 = self.velocity(xa + dt * k3)
            x = x.copy()
            x[active] = xa + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            v = np.zeros_like(x)
            v[active] = self.velocity(x[active])
            xs.append(x)
            vs.append(v)
        else:
            if tol is not None:
                dist = np.linalg.norm(x - goal, axis=1)
                newly = active & (dist < tol)
                arrival[newly] = n_total
        T = len(xs)
        arrived = arrival >= 0
        arrival[~arrived] = T - 1
        return BatchRollout(
            np.arange(T) * dt,
            np.asarray(xs),
            np.asarray(vs),
            None,
            bool(arrived.all()),
            arrival=arrival,
            arrived=arrived,
        )

    def reproduce(self, demo: Any) -> Rollout:
        """Roll out from a demonstration's start, to the attractor, for its duration.

        The step is the demonstration's mean sample period, and the roll-out
        has one sample more than the demonstration (it covers its end). The
        configuration is restored afterwards.

        Parameters
        ----------
        demo : Demonstration
        """
        dt = float(np.mean(np.diff(demo.t)))
        start, goal = self.start, self.goal
        self.configure(start=demo.x[0], goal=self.attractor_)
        try:
            return self.rollout(dt, demo.duration + dt)
        finally:
            self.configure(start=start, goal=goal)

    # -------------------------------------------------------------- stability
    def check_stability(
        self, raise_on_failure: bool = False, tolerance: float | None = None
    ) -> StabilityReport:
        r"""Verify Eq. (4.40) numerically (eigenvalues of each symmetric part).

        Parameters
        ----------
        raise_on_failure : bool
            Raise :class:`UnstableModelError` if a condition is violated.
        tolerance : float, optional
            Absolute tolerance on :math:`\|\Lambda_k x^* + d_k\|`; default
            1e-9 times (1 + the largest :math:`\|d_k\|`).

        Returns
        -------
        StabilityReport
        """
        self._check_fitted()
        sym = 0.5 * (self.A_ + np.swapaxes(self.A_, 1, 2))
        eig = np.linalg.eigvalsh(sym).max(axis=1)
        res = np.linalg.norm(np.einsum("kij,j->ki", self.A_, self.attractor_) + self.b_, axis=1)
        tol = (
            1e-9 * (1.0 + float(np.abs(self.b_).max()) + float(np.abs(self.A_).max()))
            if tolerance is None
            else float(tolerance)
        )
        report = StabilityReport(eig, res, tol)
        if raise_on_failure and not report.ok:
            raise UnstableModelError(report)
        return report

    def joint_gmm(self, velocity_cov: float = 1e-6) -> GaussianMixture:
        r"""The joint GMM over :math:`(x, \dot x)` implied by Eqs. (4.7)-(4.8).

        :math:`\mu_k^{\dot x} = \Lambda_k\mu_k^x + d_k`,
        :math:`\Sigma_k^{\dot x x} = \Lambda_k\Sigma_k^{xx}` and
        :math:`\Sigma_k^{\dot x\dot x} = \Lambda_k\Sigma_k^{xx}\Lambda_k^T +`
        ``velocity_cov`` I, so that GMR (:func:`hocil_learn.gmm.gmr`) on the
        result reproduces :meth:`velocity` in the training frame.
        """
        self._check_fitted()
        d = self.n_features_in_
        mu_v = np.einsum("kij,kj->ki", self.A_, self.means_) + self.b_
        s_vx = self.A_ @ self.covariances_
        s_vv = s_vx @ np.swapaxes(self.A_, 1, 2) + velocity_cov * np.eye(d)
        cov = np.block([[self.covariances_, np.swapaxes(s_vx, 1, 2)], [s_vx, s_vv]])
        return GaussianMixture.from_parameters(
            self.priors_, np.hstack([self.means_, mu_v]), cov, rng=self.rng
        )

    # ------------------------------------------------------------------ state
    def to_state(self) -> ModelState:
        """The learned and configured state, for a model file (:mod:`hocil_learn.state`).

        The random generator is only used by :meth:`fit` and is not saved.

        Raises
        ------
        RuntimeError
            If the system is not fitted.
        """
        self._check_fitted()
        info = self.fit_info_
        return ModelState(
            hyperparameters={
                "n_components": self.n_components,
                "stable": self.stable,
                "stability_margin": self.stability_margin,
                "reg_covar": self.reg_covar,
                "max_iter": self.max_iter,
                "max_samples": self.max_samples,
                "attractor": None if self.attractor is None else floats(self.attractor),
                "optimizer": self.optimizer,
                "ridge": self.ridge,
                "mixture_reg": self.mixture_reg,
                "gtol": self.gtol,
            },
            attributes={
                "n_features_in_": int(self.n_features_in_),
                "scale_": float(self.scale_),
                "fit_info": {
                    "mse_initial": float(info.mse_initial),
                    "mse_final": float(info.mse_final),
                    "n_iter": int(info.n_iter),
                    "success": bool(info.success),
                    "message": str(info.message),
                    "n_samples": int(info.n_samples),
                },
            },
            arrays={
                "attractor_": self.attractor_,
                "priors_": self.priors_,
                "means_": self.means_,
                "covariances_": self.covariances_,
                "A_": self.A_,
                "b_": self.b_,
                "start": self.start,
                "goal": self.goal,
            },
        )

    @classmethod
    def from_state(cls, reader: StateReader, rng: np.random.Generator) -> GMMDynamicalSystem:
        """The system saved by :meth:`to_state`; a stable one must satisfy Eq. (4.40).

        Raises
        ------
        ModelFileError
            For a missing, misshapen or invalid entry, or a "stable" system
            that violates Eq. (4.40).
        """
        hp = reader.section("hyperparameters")
        for key in ("stable", "attractor", "optimizer"):
            reader.value("hyperparameters", key)
        attractor = hp["attractor"]
        kwargs = {
            "stable": reader.boolean("hyperparameters", "stable"),
            "stability_margin": reader.number("hyperparameters", "stability_margin"),
            "reg_covar": reader.number("hyperparameters", "reg_covar"),
            "max_iter": reader.number("hyperparameters", "max_iter", integer=True),
            "max_samples": reader.number("hyperparameters", "max_samples", integer=True),
            "attractor": None if attractor is None else np.asarray(attractor, dtype=float),
            "optimizer": reader.string("hyperparameters", "optimizer", max_length=64),
            "ridge": reader.number("hyperparameters", "ridge"),
        }
        # Files written before these fit settings were stored lack them; the
        # model then refits with the defaults (they do not affect predictions).
        for key in ("mixture_reg", "gtol"):
            if key in hp:
                kwargs[key] = reader.number("hyperparameters", key)
        k = reader.number("hyperparameters", "n_components", integer=True)
        model = reader.construct(lambda: cls(k, rng=rng, **kwargs))
        d = reader.number("attributes", "n_features_in_", integer=True)
        if d < 1:
            raise reader.fail(f"header key 'attributes.n_features_in_' must be >= 1, got {d}")
        model.n_features_in_ = d
        model.scale_ = float(reader.number("attributes", "scale_"))
        model.attractor_ = reader.array("attractor_", (d,))
        model.priors_ = reader.array("priors_", (k,))
        model.means_ = reader.array("means_", (k, d))
        model.covariances_ = reader.array("covariances_", (k, d, d))
        model.A_ = reader.array("A_", (k, d, d))
        model.b_ = reader.array("b_", (k, d))
        if (model.priors_ < 0).any() or not model.priors_.sum() > 0:
            raise reader.fail("array 'priors_' must be non-negative and not all zero")
        reader.cholesky("covariances_", model.covariances_)
        info = "attributes.fit_info"
        model.fit_info_ = DSFitInfo(
            float(reader.number(info, "mse_initial", low=0.0)),
            float(reader.number(info, "mse_final", low=0.0)),
            int(reader.number(info, "n_iter", integer=True, low=0, high=2**31)),
            reader.boolean(info, "success"),
            reader.string(info, "message"),
            int(reader.number(info, "n_samples", integer=True, low=0, high=2**31)),
        )
        model._start = reader.array("start", (d,))
        model._goal = reader.array("goal", (d,))
        if model.stable:
            report = model.check_stability()
            if not report.ok:
                raise reader.fail(
                    f"the stable dynamical system violates Eq. (4.40): {report.summary()}"
                )
        return model

    # -------------------------------------------- Parametric, Eqs. 4.12-4.13
    @property
    def n_params(self) -> int:
        r"""K (d^2 + d): :math:`\Theta_k = [\mathrm{vec}(\Lambda_k), d_k]`, Eq. (4.13)."""
        self._check_fitted()
        d = self.n_features_in_
        return self.n_components * (d * d + d)

    def get_params(self) -> np.ndarray:
        r""":math:`\Theta` of Eq. (4.12): per component vec(:math:`\Lambda_k`) then :math:`d_k`."""
        self._check_fitted()
        k = self.n_components
        return np.concatenate([self.A_.reshape(k, -1), self.b_], axis=1).reshape(-1)

    def stability_shaper(self, margin: float = 1e-3) -> StableDSNoiseShaper:
        """The stability-shaped xNES noise of Eqs. (4.44)-(4.48) for :meth:`get_params`."""
        self._check_fitted()
        return StableDSNoiseShaper.for_layout(
            self.n_components, self.n_features_in_, self.attractor_, margin=margin
        )

    def set_params(self, theta: np.ndarray) -> None:
        r"""Replace :math:`(\Lambda_k, d_k)` from a flat :math:`\Theta` (Eq. 4.12).

        The weights :math:`\omega_k` (priors, position means and covariances)
        stay fixed, as in Sec. 4.3.2. Nothing forces Eq. (4.40) here; call
        :meth:`check_stability` (xNES keeps it through shaped noise).
        """
        self._check_fitted()
        d = self.n_features_in_
        arr = check_params(theta, self.n_params, "GMMDynamicalSystem").reshape(
            self.n_components, d * d + d
        )
        self.A_ = arr[:, : d * d].reshape(-1, d, d).copy()
        self.b_ = arr[:, d * d :].copy()
