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
  so the problem becomes unconstrained and is solved by scipy's L-BFGS-B
  with an analytic gradient:

  - :math:`\Lambda_k = -(L_k L_k^T + \epsilon I) + (S_k - S_k^T)`, with
    :math:`L_k` lower triangular and :math:`S_k` strictly lower triangular:
    the symmetric part is :math:`\preceq -\epsilon I` (``stability_margin``)
    for every value of the parameters, the skew part is free, and every
    matrix with symmetric part :math:`\preceq -\epsilon I` is reachable;
  - :math:`d_k = -\Lambda_k x^*` is substituted;
  - :math:`\Sigma_k^{xx} = R_k R_k^T` with :math:`R_k` lower triangular and a
    log-parameterised diagonal (positive definite);
  - :math:`\lambda = \operatorname{softmax}(\alpha)`.

  Eq. (4.43) lists the GMM parameters :math:`\mu^{\dot x}_k` and
  :math:`\Sigma^{\dot x x}_k`; with fixed :math:`(\mu^x_k, \Sigma^{xx}_k)` they
  enter Eq. (4.5) only through :math:`\Lambda_k, d_k` (Eqs. 4.7-4.8), so
  optimising :math:`\Lambda_k` directly is the same problem with the
  redundancy removed (:meth:`GMMDynamicalSystem.joint_gmm` maps back).
  Theorem 3's Lyapunov function is :math:`V = \tfrac12\|x - x^*\|^2` (Eq. 4.41).

Data are expressed relative to the attractor and divided by one length scale
(the RMS distance to the attractor) before fitting; :math:`\Lambda_k` is
invariant to that scaling, so the stability conditions are unaffected.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize

from hocil_learn.gmm import GaussianMixture, log_gaussian_density
from hocil_learn.params import check_params
from hocil_plan.errors import HocilError

__all__ = [
    "DSFitInfo",
    "GMMDynamicalSystem",
    "StabilityReport",
    "UnstableModelError",
    "as_position_velocity",
    "stable_matrix",
]


class UnstableModelError(HocilError):
    """A dynamical system violates the stability conditions of Eq. (4.40).

    Attributes
    ----------
    report : StabilityReport
        The failed check.
    """

    def __init__(self, report: StabilityReport) -> None:
        self.report = report
        super().__init__(report.summary())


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
    """

    mse_initial: float
    mse_final: float
    n_iter: int
    success: bool
    message: str
    n_samples: int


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
    mu: np.ndarray  # (K, d)
    R: np.ndarray  # (K, d, d) lower, positive diagonal
    L: np.ndarray  # (K, d, d) lower
    S: np.ndarray  # (K, d, d) strictly lower
    extra: dict[str, np.ndarray] = field(default_factory=dict)


class GMMDynamicalSystem:
    r"""GMM/GMR autonomous dynamical system, Eqs. (4.1)-(4.8), optionally stable.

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
        L-BFGS-B iteration limit for the constrained fit.
    max_samples : int
        The training set is thinned uniformly to at most this many points
        (EM and the optimiser both scale linearly with it).
    attractor : array_like, shape (d,), optional
        Target :math:`x^*`. Default: the mean of the demonstrations' final
        positions.
    optimizer : str
        scipy.optimize.minimize method for the unconstrained reformulation
        of Eq. (4.43) (default BFGS: measured 3-5x faster than L-BFGS-B here,
        whose Fortran core dominated the run time at ~60 parameters).
    ridge : float
        Weight of :math:`\sum_k\|\Lambda_k\|_F^2` (s^2 scaled-velocity^2
        units) added to Eq. (4.43)'s objective; keeps rarely activated
        components from becoming needlessly stiff.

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
        max_iter: int = 400,
        max_samples: int = 2000,
        attractor: np.ndarray | None = None,
        optimizer: str = "BFGS",
        ridge: float = 1e-4,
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
        self._start: np.ndarray | None = None
        self._goal: np.ndarray | None = None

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
            p0 = self._pack_initial(priors, mu_x, s_xx, A)
            res = minimize(
                self._objective,
                p0,
                args=(Y, V),
                jac=True,
                method=self.optimizer,
                options={"maxiter": self.max_iter},
            )
            u = self._unpack(res.x)
            A_s = stable_matrix(u.L, u.S, self.stability_margin)
            w = np.exp(u.alpha - u.alpha.max())
            self._set_scaled(
                w / w.sum(),
                u.mu,
                u.R @ np.swapaxes(u.R, 1, 2),
                A_s,
                np.zeros((self.n_components, d)),
            )
            mse1 = self._mse_scaled(Y, V)
            self.fit_info_ = DSFitInfo(
                mse0 * scale**2,
                mse1 * scale**2,
                int(res.nit),
                bool(res.success),
                str(res.message),
                n,
            )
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
    def _n_tril(self) -> tuple[int, int]:
        d = self.n_features_in_
        return d * (d + 1) // 2, d * (d - 1) // 2

    def _pack_initial(
        self, priors: np.ndarray, mu: np.ndarray, cov: np.ndarray, A: np.ndarray
    ) -> np.ndarray:
        """Initial optimisation vector: EM solution, Lambda_k projected to Eq. (4.40)."""
        d = mu.shape[1]
        eps = self.stability_margin
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        R = np.linalg.cholesky(cov)
        R_p = R.copy()
        R_p[:, np.arange(d), np.arange(d)] = np.log(np.diagonal(R, axis1=1, axis2=2))
        sym = 0.5 * (A + np.swapaxes(A, 1, 2))
        skew = 0.5 * (A - np.swapaxes(A, 1, 2))
        # -sym clipped to eigenvalues >= 2 eps, so -sym - eps I = L L^T is PD.
        evals, evecs = np.linalg.eigh(-sym)
        evals = np.maximum(evals, 2.0 * eps)
        P = np.einsum("kij,kj,klj->kil", evecs, evals - eps, evecs)
        Lc = np.linalg.cholesky(P)
        parts = [
            np.log(np.maximum(priors, 1e-12)),
            mu.reshape(-1),
            R_p[:, il[0], il[1]].reshape(-1),
            Lc[:, il[0], il[1]].reshape(-1),
            skew[:, isl[0], isl[1]].reshape(-1),
        ]
        return np.concatenate(parts)

    def _unpack(self, p: np.ndarray) -> _Unpacked:
        k, d = self.n_components, self.n_features_in_
        nt, ns = self._n_tril()
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        i = 0
        alpha = p[i : i + k]
        i += k
        mu = p[i : i + k * d].reshape(k, d)
        i += k * d
        R = np.zeros((k, d, d))
        R[:, il[0], il[1]] = p[i : i + k * nt].reshape(k, nt)
        i += k * nt
        diag = np.arange(d)
        R[:, diag, diag] = np.exp(np.clip(R[:, diag, diag], -30.0, 30.0))
        L = np.zeros((k, d, d))
        L[:, il[0], il[1]] = p[i : i + k * nt].reshape(k, nt)
        i += k * nt
        S = np.zeros((k, d, d))
        S[:, isl[0], isl[1]] = p[i : i + k * ns].reshape(k, ns)
        return _Unpacked(alpha, mu, R, L, S)

    def _objective(self, p: np.ndarray, Y: np.ndarray, V: np.ndarray) -> tuple[float, np.ndarray]:
        r"""Eq. (4.43) objective and its analytic gradient (scaled units).

        :math:`F = \frac{1}{2N}\sum_n \|\hat f(y_n) - v_n\|^2` with
        :math:`\hat f(y) = \sum_k \omega_k(y) \Lambda_k y` (attractor at 0).
        """
        k, d = self.n_components, self.n_features_in_
        n = Y.shape[0]
        u = self._unpack(p)
        A = stable_matrix(u.L, u.S, self.stability_margin)
        cov = u.R @ np.swapaxes(u.R, 1, 2)
        log_pi = u.alpha - np.log(np.sum(np.exp(u.alpha - u.alpha.max()))) - u.alpha.max()
        a = log_gaussian_density(Y, u.mu, cov, chol=u.R) + log_pi[None]
        a -= a.max(axis=1, keepdims=True)
        w = np.exp(a)
        w /= w.sum(axis=1, keepdims=True)  # (N, K), Eq. (4.6)
        g = np.einsum("nj,kij->nki", Y, A)  # (N, K, d)
        f = (w[:, :, None] * g).sum(axis=1)
        r = f - V
        F = 0.5 * float(np.sum(r * r)) / n
        rn = r / n
        wr = w.T[:, :, None] * rn[None]  # (K, N, d)
        G = np.matmul(np.swapaxes(wr, 1, 2), Y)  # dF/dLambda_k, (K, d, d)
        # Ridge on Lambda_k: a component that few points activate is otherwise
        # free to become arbitrarily stiff (measured |eig| > 1000 1/s), which
        # makes roll-outs stiff without improving the fit.
        F += self.ridge * float(np.sum(A * A))
        G = G + 2.0 * self.ridge * A
        c = (g * rn[:, None, :]).sum(axis=2)
        e = w * (c - np.sum(w * c, axis=1, keepdims=True))  # dF/d(log-weight logits)
        g_alpha = e.sum(axis=0)
        cov_inv = np.linalg.inv(cov)
        delta = Y[None, :, :] - u.mu[:, None, :]  # (K, N, d)
        ed = e.T[:, :, None] * delta
        g_mu = np.einsum("kij,kj->ki", cov_inv, ed.sum(axis=1))
        M = np.matmul(np.swapaxes(ed, 1, 2), delta)
        H = 0.5 * (cov_inv @ M @ cov_inv - e.sum(axis=0)[:, None, None] * cov_inv)
        g_R = 2.0 * H @ u.R
        diag = np.arange(d)
        g_R[:, diag, diag] *= u.R[:, diag, diag]
        g_L = -(G + np.swapaxes(G, 1, 2)) @ np.tril(u.L)
        g_S = G - np.swapaxes(G, 1, 2)
        il = np.tril_indices(d)
        isl = np.tril_indices(d, -1)
        grad = np.concatenate(
            [
                g_alpha,
                g_mu.reshape(-1),
                g_R[:, il[0], il[1]].reshape(-1),
                g_L[:, il[0], il[1]].reshape(-1),
                g_S[:, isl[0], isl[1]].reshape(-1),
            ]
        )
        del k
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
        r"""Activation weights :math:`\omega_k(x)` of Eq. (4.6), training frame.

        Parameters
        ----------
        x : ndarray, shape (N, d)

        Returns
        -------
        ndarray, shape (N, K)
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

    def configure(self, start: np.ndarray | None = None, goal: np.ndarray | None = None) -> None:
        r"""Set the roll-out start and the goal.

        Moving the goal translates the whole vector field so that the
        attractor lands on it: :math:`\dot x = \hat f(x - g + x^*)`; a
        translation preserves Eq. (4.40) with :math:`x^*` replaced by g.

        Parameters
        ----------
        start : ndarray, shape (d,), optional
        goal : ndarray, shape (d,), optional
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
        self, dt: float = 0.01, max_duration: float = 20.0, tol: float = 1e-3
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Integrate from the configured start until the goal is reached.

        Classic 4th-order Runge-Kutta with a fixed step.

        Parameters
        ----------
        dt : float
            Step, s.
        max_duration : float
            Stop after this long, s.
        tol : float
            Stop once :math:`\|x - g\| <` ``tol`` (position units).

        Returns
        -------
        t : ndarray, shape (T,)
        x : ndarray, shape (T, d)
        xd : ndarray, shape (T, d)
        """
        t, x, xd, _ = self.rollout_batch(self.start[None], dt, max_duration, tol)
        n = int(_[0]) + 1
        return t[:n], x[:n, 0], xd[:n, 0]

    def rollout_batch(
        self, starts: np.ndarray, dt: float = 0.01, max_duration: float = 20.0, tol: float = 1e-3
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Integrate many starts at once (RK4, fixed step).

        Parameters
        ----------
        starts : ndarray, shape (M, d)
        dt, max_duration, tol : float
            As in :meth:`rollout`. Points that reach the goal are frozen.

        Returns
        -------
        t : ndarray, shape (T,)
        x : ndarray, shape (T, M, d)
        xd : ndarray, shape (T, M, d)
        arrival : ndarray of int, shape (M,)
            Index of the first sample within ``tol`` of the goal, or T - 1 if
            it never got there (check ``converged`` with ``final distance``).
        """
        self._check_fitted()
        if not (dt > 0.0 and max_duration > 0.0 and tol > 0.0):
            raise ValueError("dt, max_duration and tol must be positive")
        x = np.array(starts, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_features_in_:
            raise ValueError(f"starts must have shape (M, {self.n_features_in_}), got {x.shape}")
        n_steps = int(np.ceil(max_duration / dt))
        goal = self.goal
        xs = [x.copy()]
        vs = [self.velocity(x)]
        arrival = np.full(x.shape[0], -1)
        active = np.ones(x.shape[0], dtype=bool)
        for step in range(n_steps):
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
            dist = np.linalg.norm(x - goal, axis=1)
            newly = active & (dist < tol)
            arrival[newly] = n_steps
        T = len(xs)
        arrival[arrival < 0] = T - 1
        return np.arange(T) * dt, np.asarray(xs), np.asarray(vs), arrival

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
