r"""Gaussian mixture models fitted by EM, and Gaussian mixture regression.

Thesis Sec. 3.1.3 ("Gaussian Mixture Model", "Gaussian Mixture Regression")
and Sec. 4.3.1 (the GMR dynamical system builds on the same two pieces).

* :class:`GaussianMixture` encodes data :math:`s_j \in \mathbb{R}^D` as
  :math:`p(s_j) = \sum_k \lambda_k \mathcal{N}(s_j; \mu_k, \Sigma_k)`
  (Eqs. 3.3-3.4; Eq. 3.4 is written for D = 3, the code is for any D) and fits
  it by expectation-maximisation with the responsibilities of Eq. (3.5) and the
  mean log-likelihood of Eq. (3.6).
* :func:`gmr` conditions the mixture on some of its dimensions
  (Eqs. 3.7-3.10) and returns the conditional mean and covariance.

Numerics: densities are evaluated through Cholesky factors of the covariances
(never an explicit inverse or determinant of Σ), and the responsibilities are
normalised with log-sum-exp, so points far from every component do not
underflow to 0/0.

Speed (EM on 7 demonstrations x 1000 points of time + 3-D position, K = 10,
about 100 iterations; ``python tools/bench_learn_ds.py --skip-lasa``): EM works
in a component-major layout (data (D, N), responsibilities (K, N)), with one
product ``(K D, D) @ (D, N)`` per iteration for all Mahalanobis distances,
one ``exp`` of the log-densities that serves both the likelihood (the
E-step's normaliser) and the responsibilities, and K GEMMs over N for the
covariances. Responsibilities below ``exp(-500)`` (about 7e-218) are set
to exactly 0: ``exp`` of arguments below -708 (subnormal or underflowing
results) and arithmetic on subnormal numbers are 10-100 times slower than on
normal ones, and far-away components produce many of them; the change to any
sum is below 1e-200 relative. Measured 0.95-1.0 s before and 0.25 s after on
a loaded 2-core machine; the results agree to 1e-12 (same iteration count).

Two corrections to the thesis text, both documented where they are used:

1. **Stopping rule (Eq. 3.6).** The thesis stops when
   :math:`\mathcal{L}^{(t+1)} / \mathcal{L}^{(t)} \le 0.01`. Read literally
   this never triggers (consecutive log-likelihoods have a ratio close to 1),
   and even the intended relative change :math:`|\Delta\mathcal{L} /
   \mathcal{L}|` is ill-defined because the log-likelihood of continuous data
   can be zero or change sign. We stop when the *absolute* change of the mean
   log-likelihood per sample (Eq. 3.6, in nats) is below ``tol``; this is
   scale-free in N and well defined for any sign.
2. **GMR covariance (Eq. 3.10).** The thesis gives
   :math:`\hat\Sigma = \sum_k h_k^2 \hat\Sigma_k`, which is the covariance of
   a weighted sum of independent Gaussians, not of the conditional mixture of
   Eq. (3.9). The default (``covariance="mixture"``) returns the exact second
   moment of Eq. (3.9): :math:`\sum_k h_k(\hat\Sigma_k + \hat m_k \hat m_k^T)
   - \hat m \hat m^T`; ``covariance="thesis"`` returns Eq. (3.10) as printed.
   Both agree when one component dominates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

__all__ = ["GaussianMixture", "gmr", "kmeans_plusplus", "log_gaussian_density"]

_LOG_2PI = float(np.log(2.0 * np.pi))
#: Log-responsibilities below this are treated as exactly 0 responsibility
#: (see the module docstring: avoids subnormal numbers, ~7e-218).
_LOG_TINY = -500.0


def _as_data(X: np.ndarray, name: str = "X") -> np.ndarray:
    """Validate a data matrix: 2-D, float, finite."""
    arr = np.asarray(X, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (N, D), got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name} must be non-empty, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.argmax(bad.any(axis=1)))
        raise ValueError(f"{name} has {int(bad.sum())} non-finite entries (first in row {row})")
    return arr


def _cholesky(covariances: np.ndarray, name: str = "covariances") -> np.ndarray:
    """Lower Cholesky factors of a stack of covariances, shape (K, D, D)."""
    try:
        return np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError as exc:
        eig = np.linalg.eigvalsh(0.5 * (covariances + np.swapaxes(covariances, -1, -2)))
        k = int(np.argmin(eig.min(axis=-1)))
        raise ValueError(
            f"{name}[{k}] is not positive definite (smallest eigenvalue "
            f"{eig[k].min():.3e}); increase reg_covar"
        ) from exc


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """Row-wise log-sum-exp of a finite-or--inf (N, K) array, shape (N,)."""
    m = a.max(axis=1)
    m = np.where(np.isfinite(m), m, 0.0)
    out: np.ndarray = m + np.log(np.exp(a - m[:, None]).sum(axis=1))
    return out


def log_gaussian_density(
    X: np.ndarray, means: np.ndarray, covariances: np.ndarray, chol: np.ndarray | None = None
) -> np.ndarray:
    r"""Log densities of every point under every Gaussian component.

    :math:`\log \mathcal{N}(x_n; \mu_k, \Sigma_k)`, the log of the component
    density of Eq. (3.4), for any dimension D.

    Parameters
    ----------
    X : ndarray, shape (N, D)
        Points.
    means : ndarray, shape (K, D)
        Component means.
    covariances : ndarray, shape (K, D, D)
        Component covariances (symmetric positive definite).
    chol : ndarray, shape (K, D, D), optional
        Precomputed lower Cholesky factors of ``covariances``.

    Returns
    -------
    ndarray, shape (N, K)
        Log densities.
    """
    L = _cholesky(covariances) if chol is None else chol
    XT = np.ascontiguousarray(np.asarray(X, dtype=float).T)
    return np.ascontiguousarray(_log_density_t(XT, means, L).T)


def _log_density_t(XT: np.ndarray, means: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Log densities in component-major layout.

    Parameters
    ----------
    XT : ndarray, shape (D, N)
        Points, one per column (C-contiguous).
    means : ndarray, shape (K, D)
    L : ndarray, shape (K, D, D)
        Lower Cholesky factors of the covariances.

    Returns
    -------
    ndarray, shape (K, N)
        ``log N(x_n; mu_k, Sigma_k)``.
    """
    k, d = means.shape
    # Mahalanobis distance through L^{-1}: ||L_k^{-1}(x - mu_k)||^2. Inverting
    # the small triangular factors once is cheaper than N solves, and all K
    # components then need one product, (K D, D) @ (D, N). With the long axis
    # N last, einsum's vectorised loop takes ~0.3 ms for N = 7000, K = 10,
    # D = 4 (3-4x faster than the (N, D) @ (D, K D) layout); BLAS is avoided
    # on purpose: for an inner dimension of D its threaded GEMM spent up to
    # 15 ms per call waking threads on a loaded 2-core machine.
    L_inv = np.linalg.inv(L)  # (K, D, D)
    z = np.einsum("ba,an->bn", L_inv.reshape(k * d, d), XT)  # rows kD..(k+1)D: L_k^{-1} x
    # Contiguous means: einsum's summation order depends on the strides, and
    # the same model must give the same densities whatever its arrays' layout
    # (a model loaded from a file has contiguous arrays, a fitted one may not).
    z -= np.einsum("kij,kj->ki", L_inv, np.ascontiguousarray(means)).reshape(k * d, 1)
    z *= z
    maha = z.reshape(k, d, -1).sum(axis=1)  # (K, N)
    log_det = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)  # (K,)
    maha += d * _LOG_2PI + log_det[:, None]
    maha *= -0.5
    return maha


def kmeans_plusplus(
    X: np.ndarray, n_clusters: int, rng: np.random.Generator, n_iter: int = 30
) -> tuple[np.ndarray, np.ndarray]:
    """k-means++ seeding followed by Lloyd iterations.

    Used to initialise EM (Arthur & Vassilvitskii, "k-means++: the advantages
    of careful seeding", SODA 2007). An empty cluster is re-seeded at the point
    farthest from its centre, so exactly ``n_clusters`` centres are returned.

    Parameters
    ----------
    X : ndarray, shape (N, D)
        Data (already scaled as the caller wants distances to be measured).
    n_clusters : int
        Number of clusters, ``1 <= n_clusters <= N``.
    rng : numpy.random.Generator
        Source of randomness for the seeding.
    n_iter : int
        Maximum number of Lloyd iterations.

    Returns
    -------
    centers : ndarray, shape (n_clusters, D)
    labels : ndarray of int, shape (N,)
    """
    n = X.shape[0]
    centers = np.empty((n_clusters, X.shape[1]))
    centers[0] = X[rng.integers(n)]
    d2 = ((X - centers[0]) ** 2).sum(axis=1)
    for c in range(1, n_clusters):
        total = d2.sum()
        # All remaining points coincide with a centre: any choice is as good.
        idx = int(rng.integers(n)) if total <= 0.0 else int(rng.choice(n, p=d2 / total))
        centers[c] = X[idx]
        d2 = np.minimum(d2, ((X - centers[c]) ** 2).sum(axis=1))
    labels = np.zeros(n, dtype=int)
    XT = np.ascontiguousarray(X.T)
    for it in range(n_iter):
        # Squared distances (K, N), summed over D in the same order as
        # ((X[:, None] - centers[None]) ** 2).sum(axis=2), so bit-identical.
        dist_t = np.square(XT[0][None, :] - centers[:, 0:1])
        for a in range(1, XT.shape[0]):
            dist_t += np.square(XT[a][None, :] - centers[:, a : a + 1])
        new_labels = dist_t.argmin(axis=0)
        if it > 0 and np.array_equal(new_labels, labels):
            break
        labels = new_labels
        counts = np.bincount(labels, minlength=n_clusters)
        sums = np.column_stack(
            [np.bincount(labels, weights=col, minlength=n_clusters) for col in XT]
        )
        for c_empty in np.flatnonzero(counts == 0):
            far = int(dist_t[labels, np.arange(n)].argmax())
            sums[c_empty], counts[c_empty] = X[far], 1
            labels[far] = c_empty
        centers = sums / counts[:, None]
    return centers, labels


class GaussianMixture:
    r"""Full-covariance Gaussian mixture model fitted by EM (Eqs. 3.3-3.6).

    Parameters
    ----------
    n_components : int
        Number of components K (>= 1).
    reg_covar : float
        Non-negative ridge added to every covariance diagonal after each
        M-step, in squared data units; keeps components from collapsing onto
        a few (or collinear) points.
    max_iter : int
        Maximum number of EM iterations (>= 1).
    tol : float
        Convergence threshold on the absolute change of the mean
        log-likelihood per sample, Eq. (3.6), in nats. This replaces the
        thesis' ratio rule, which is a typo (see the module docstring).
    rng : numpy.random.Generator
        Randomness for the k-means++ initialisation. Required: there is no
        global seeding.
    init : {"kmeans", "quantile"}
        ``"kmeans"``: k-means++ and Lloyd on the data standardised per column
        (so seconds and metres weigh alike), then one M-step from the hard
        labels. ``"quantile"``: split the data into K equal consecutive blocks
        along the first column (the usual choice for time-indexed
        trajectories), deterministic.

    Attributes
    ----------
    weights_ : ndarray, shape (K,)
        Priors :math:`\lambda_k = p(k)`, summing to 1.
    means_ : ndarray, shape (K, D)
        Component means :math:`\mu_k`.
    covariances_ : ndarray, shape (K, D, D)
        Component covariances :math:`\Sigma_k`.
    converged_ : bool
        Whether the stopping rule fired before ``max_iter``.
    n_iter_ : int
        Number of EM iterations run.
    log_likelihood_ : float
        Mean log-likelihood per sample of the training data under the final
        parameters, Eq. (3.6), in nats.
    log_likelihood_history_ : ndarray, shape (n_iter_ + 1,)
        Mean log-likelihood after initialisation and after every M-step.
    """

    def __init__(
        self,
        n_components: int,
        reg_covar: float = 1e-6,
        max_iter: int = 300,
        tol: float = 1e-4,
        rng: np.random.Generator | None = None,
        init: Literal["kmeans", "quantile"] = "kmeans",
    ) -> None:
        if isinstance(n_components, bool) or int(n_components) != n_components:
            raise ValueError(f"n_components must be an integer, got {n_components!r}")
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        if not (np.isfinite(reg_covar) and reg_covar >= 0.0):
            raise ValueError(f"reg_covar must be finite and >= 0, got {reg_covar}")
        if int(max_iter) != max_iter or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter}")
        if not (np.isfinite(tol) and tol > 0.0):
            raise ValueError(f"tol must be finite and > 0, got {tol}")
        if init not in ("kmeans", "quantile"):
            raise ValueError(f"init must be 'kmeans' or 'quantile', got {init!r}")
        if rng is None:
            raise TypeError("rng: an explicit numpy.random.Generator is required")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.n_components = int(n_components)
        self.reg_covar = float(reg_covar)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.rng = rng
        self.init = init

    # ------------------------------------------------------------------ build
    @classmethod
    def from_parameters(
        cls,
        weights: np.ndarray,
        means: np.ndarray,
        covariances: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> GaussianMixture:
        """Build a fitted-looking mixture from explicit parameters.

        Parameters
        ----------
        weights : ndarray, shape (K,)
            Non-negative priors; they are normalised to sum to 1.
        means : ndarray, shape (K, D)
        covariances : ndarray, shape (K, D, D)
            Symmetric positive definite.
        rng : numpy.random.Generator, optional
            Only needed if the model will be re-fitted or sampled from.

        Returns
        -------
        GaussianMixture
        """
        w = np.asarray(weights, dtype=float)
        mu = np.asarray(means, dtype=float)
        cov = np.asarray(covariances, dtype=float)
        if mu.ndim != 2:
            raise ValueError(f"means must have shape (K, D), got {mu.shape}")
        k, d = mu.shape
        if w.shape != (k,):
            raise ValueError(f"weights must have shape ({k},), got {w.shape}")
        if cov.shape != (k, d, d):
            raise ValueError(f"covariances must have shape ({k}, {d}, {d}), got {cov.shape}")
        if not (np.all(np.isfinite(w)) and np.all(w >= 0.0) and w.sum() > 0.0):
            raise ValueError("weights must be finite, non-negative and not all zero")
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))):
            raise ValueError("means and covariances must be finite")
        _cholesky(cov)
        gmm = cls(k, rng=rng if rng is not None else np.random.default_rng(0))
        gmm.weights_ = w / w.sum()
        gmm.means_ = mu.copy()
        gmm.covariances_ = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        gmm.converged_ = True
        gmm.n_iter_ = 0
        gmm.log_likelihood_ = float("nan")
        gmm.log_likelihood_history_ = np.empty(0)
        return gmm

    # -------------------------------------------------------------------- fit
    def fit(self, X: np.ndarray) -> GaussianMixture:
        r"""Fit the mixture to data by EM.

        E-step: responsibilities :math:`p(k|s_j)` of Eq. (3.5), computed in
        log space. M-step: :math:`\lambda_k = E_k/N`, :math:`\mu_k =
        \sum_j p(k|s_j) s_j / E_k`, :math:`\Sigma_k = \sum_j p(k|s_j)(s_j -
        \mu_k)(s_j-\mu_k)^T / E_k + \text{reg\_covar}\, I`, with the
        cumulative posterior :math:`E_k` of Eq. (3.5).

        Parameters
        ----------
        X : ndarray, shape (N, D)
            Training data, N >= n_components, finite.

        Returns
        -------
        GaussianMixture
            ``self``.

        Raises
        ------
        ValueError
            If X is not 2-D and finite, or has fewer rows than components.
        """
        X = _as_data(X)
        n = X.shape[0]
        k = self.n_components
        if n < k:
            raise ValueError(f"X has {n} samples, fewer than n_components={k}")
        XT = np.ascontiguousarray(X.T)  # EM runs component-major, (D, N)
        self._m_step_t(XT, np.ascontiguousarray(self._initial_responsibilities(X).T))
        history: list[float] = []
        converged = False
        n_iter = 0
        while True:
            # The E-step's normaliser is the likelihood of the current
            # parameters, so each iteration costs one density evaluation and
            # one exp, shared by the likelihood and the responsibilities.
            log_prob = self._weighted_log_prob_t(XT)  # (K, N)
            peak = log_prob.max(axis=0)
            peak = np.where(np.isfinite(peak), peak, 0.0)
            log_prob -= peak[None, :]
            resp = np.zeros_like(log_prob)
            np.exp(log_prob, out=resp, where=log_prob > _LOG_TINY)
            total = resp.sum(axis=0)
            history.append(float((peak + np.log(total)).mean()))
            if len(history) > 1 and abs(history[-1] - history[-2]) < self.tol:
                converged = True
                break
            if n_iter == self.max_iter:
                break
            resp /= total[None, :]
            self._m_step_t(XT, resp)
            n_iter += 1
        self.converged_ = converged
        self.n_iter_ = n_iter
        self.log_likelihood_ = float(history[-1])
        self.log_likelihood_history_ = np.asarray(history)
        return self

    def _initial_responsibilities(self, X: np.ndarray) -> np.ndarray:
        n = X.shape[0]
        k = self.n_components
        if self.init == "quantile":
            labels = np.minimum((np.argsort(np.argsort(X[:, 0], kind="stable")) * k) // n, k - 1)
        else:
            scale = X.std(axis=0)
            scale[scale <= 0.0] = 1.0
            _, labels = kmeans_plusplus((X - X.mean(axis=0)) / scale, k, self.rng)
        resp = np.zeros((n, k))
        resp[np.arange(n), labels] = 1.0
        return resp

    def _m_step(self, X: np.ndarray, resp: np.ndarray) -> None:
        """M-step from data (N, D) and responsibilities (N, K)."""
        self._m_step_t(np.ascontiguousarray(X.T), np.ascontiguousarray(resp.T))

    def _m_step_t(self, XT: np.ndarray, resp_t: np.ndarray) -> None:
        """M-step in component-major layout: data (D, N), responsibilities (K, N)."""
        d = XT.shape[0]
        # Guard against empty components (E_k = 0) without changing others.
        nk = resp_t.sum(axis=1) + 10.0 * np.finfo(float).eps
        means = (resp_t @ XT.T) / nk[:, None]
        diff = XT[None, :, :] - means[:, :, None]  # (K, D, N)
        weighted = diff * resp_t[:, None, :]
        cov = np.matmul(weighted, np.swapaxes(diff, 1, 2))  # K GEMMs over N
        cov /= nk[:, None, None]
        cov += self.reg_covar * np.eye(d)[None]
        self.weights_ = nk / nk.sum()
        self.means_ = means
        self.covariances_ = cov

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise RuntimeError("GaussianMixture is not fitted; call fit(X) first")

    def _check_dim(self, X: np.ndarray, name: str = "X") -> np.ndarray:
        X = _as_data(X, name)
        if X.shape[1] != self.means_.shape[1]:
            raise ValueError(
                f"{name} has {X.shape[1]} columns, the model has {self.means_.shape[1]} dimensions"
            )
        return X

    def _weighted_log_prob(self, X: np.ndarray) -> np.ndarray:
        """``log lambda_k + log N(x_n; mu_k, Sigma_k)``, shape (N, K)."""
        return np.ascontiguousarray(self._weighted_log_prob_t(np.ascontiguousarray(X.T)).T)

    def _weighted_log_prob_t(self, XT: np.ndarray) -> np.ndarray:
        """The same in component-major layout: data (D, N) -> (K, N)."""
        with np.errstate(divide="ignore"):
            log_w = np.log(self.weights_)
        out = _log_density_t(XT, self.means_, _cholesky(self.covariances_))
        out += log_w[:, None]
        return out

    def _mean_log_likelihood(self, X: np.ndarray) -> float:
        return float(_logsumexp_rows(self._weighted_log_prob(X)).mean())

    # ---------------------------------------------------------------- predict
    def score_samples(self, X: np.ndarray) -> np.ndarray:
        r"""Log density :math:`\log p(s_j)` of Eq. (3.3) at each point.

        Parameters
        ----------
        X : ndarray, shape (N, D)

        Returns
        -------
        ndarray, shape (N,)
        """
        self._check_fitted()
        X = self._check_dim(X)
        out: np.ndarray = _logsumexp_rows(self._weighted_log_prob(X))
        return out

    def score(self, X: np.ndarray) -> float:
        """Mean log-likelihood per sample, Eq. (3.6), in nats."""
        return float(self.score_samples(X).mean())

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Responsibilities :math:`p(k|s_j)` of Eq. (3.5), shape (N, K), rows summing to 1.

        ``X`` has shape (N, D).
        """
        self._check_fitted()
        X = self._check_dim(X)
        log_prob = self._weighted_log_prob(X)
        out: np.ndarray = np.exp(log_prob - _logsumexp_rows(log_prob)[:, None])
        return out

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Most responsible component per point, shape (N,)."""
        return self.predict_proba(X).argmax(axis=1)

    def sample(
        self, n_samples: int, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw samples from the mixture.

        Parameters
        ----------
        n_samples : int
        rng : numpy.random.Generator, optional
            Defaults to the model's generator.

        Returns
        -------
        X : ndarray, shape (n_samples, D)
        labels : ndarray of int, shape (n_samples,)
        """
        self._check_fitted()
        gen = self.rng if rng is None else rng
        labels = gen.choice(self.n_components, size=int(n_samples), p=self.weights_)
        L = _cholesky(self.covariances_)
        z = gen.standard_normal((int(n_samples), self.means_.shape[1]))
        X = self.means_[labels] + np.einsum("nij,nj->ni", L[labels], z)
        return X, labels

    def marginal(self, idx: Sequence[int]) -> GaussianMixture:
        """The mixture marginalised onto the dimensions ``idx``.

        Parameters
        ----------
        idx : sequence of int
            Kept dimensions.

        Returns
        -------
        GaussianMixture
            Same weights, means ``means_[:, idx]``, covariances
            ``covariances_[:, idx][:, :, idx]``.
        """
        self._check_fitted()
        ii = np.asarray(idx, dtype=int)
        return GaussianMixture.from_parameters(
            self.weights_, self.means_[:, ii], self.covariances_[:, ii][:, :, ii], rng=self.rng
        )


def _check_indices(idx: Sequence[int], d: int, name: str) -> np.ndarray:
    arr = np.asarray(idx, dtype=int).reshape(-1)
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if arr.min() < 0 or arr.max() >= d:
        raise ValueError(f"{name}={arr.tolist()} out of range for a {d}-D model")
    if np.unique(arr).size != arr.size:
        raise ValueError(f"{name}={arr.tolist()} has repeated indices")
    return arr


def gmr(
    gmm: GaussianMixture,
    in_idx: Sequence[int],
    out_idx: Sequence[int],
    x_in: np.ndarray,
    covariance: Literal["mixture", "thesis"] = "mixture",
) -> tuple[np.ndarray, np.ndarray]:
    r"""Gaussian mixture regression, Eqs. (3.7)-(3.10).

    Partition every component as in Eq. (3.7) into input (``in_idx``, e.g.
    time or position) and output (``out_idx``) blocks; each component's
    conditional is (Eq. 3.8)

    .. math::
        \hat m_k(x) = \mu_{o,k} + \Sigma_{oi,k}\Sigma_{ii,k}^{-1}(x - \mu_{i,k}),
        \quad \hat\Sigma_k = \Sigma_{oo,k} - \Sigma_{oi,k}\Sigma_{ii,k}^{-1}\Sigma_{io,k},

    mixed with the input responsibilities
    :math:`h_k(x) \propto \lambda_k \mathcal{N}(x; \mu_{i,k}, \Sigma_{ii,k})`
    (Eq. 3.9, normalised in log space). The mean is
    :math:`\sum_k h_k \hat m_k` (Eq. 3.10).

    Parameters
    ----------
    gmm : GaussianMixture
        A fitted mixture of dimension D.
    in_idx, out_idx : sequence of int
        Disjoint input and output dimensions.
    x_in : ndarray, shape (N, d_in)
        Query inputs. A 1-D array is accepted when ``d_in == 1``.
    covariance : {"mixture", "thesis"}
        ``"mixture"`` (default): the exact covariance of the conditional
        mixture of Eq. (3.9), :math:`\sum_k h_k(\hat\Sigma_k + \hat m_k\hat
        m_k^T) - \hat m\hat m^T`. ``"thesis"``: Eq. (3.10) as printed,
        :math:`\sum_k h_k^2\hat\Sigma_k` (see the module docstring).

    Returns
    -------
    mean : ndarray, shape (N, d_out)
        Conditional expectation.
    cov : ndarray, shape (N, d_out, d_out)
        Conditional covariance.

    Raises
    ------
    ValueError
        On bad indices, a shape mismatch, non-finite inputs or an unknown
        ``covariance`` option.
    """
    gmm._check_fitted()
    d = gmm.means_.shape[1]
    ii = _check_indices(in_idx, d, "in_idx")
    oo = _check_indices(out_idx, d, "out_idx")
    if np.intersect1d(ii, oo).size:
        raise ValueError(f"in_idx {ii.tolist()} and out_idx {oo.tolist()} overlap")
    if covariance not in ("mixture", "thesis"):
        raise ValueError(f"covariance must be 'mixture' or 'thesis', got {covariance!r}")
    x = np.asarray(x_in, dtype=float)
    if x.ndim == 1 and ii.size == 1:
        x = x[:, None]
    x = _as_data(x, "x_in")
    if x.shape[1] != ii.size:
        raise ValueError(f"x_in has {x.shape[1]} columns, in_idx has {ii.size}")

    mu_i = gmm.means_[:, ii]  # (K, di)
    mu_o = gmm.means_[:, oo]  # (K, do)
    cov = gmm.covariances_
    s_ii = cov[:, ii][:, :, ii]
    s_oi = cov[:, oo][:, :, ii]
    s_oo = cov[:, oo][:, :, oo]
    # Regression matrices Sigma_oi Sigma_ii^{-1} via a solve (Sigma_ii symmetric).
    gain = np.swapaxes(np.linalg.solve(s_ii, np.swapaxes(s_oi, 1, 2)), 1, 2)  # (K, do, di)
    cond_cov = s_oo - gain @ np.swapaxes(s_oi, 1, 2)  # (K, do, do)
    cond_cov = 0.5 * (cond_cov + np.swapaxes(cond_cov, 1, 2))
    cond_mean = mu_o[None] + np.einsum("koi,nki->nko", gain, x[:, None, :] - mu_i[None])

    with np.errstate(divide="ignore"):
        log_w = np.log(gmm.weights_)
    log_h = log_gaussian_density(x, mu_i, s_ii) + log_w[None, :]
    h = np.exp(log_h - _logsumexp_rows(log_h)[:, None])  # (N, K), Eq. (3.9)

    mean = np.einsum("nk,nko->no", h, cond_mean)
    if covariance == "thesis":
        out_cov = np.einsum("nk,kab->nab", h**2, cond_cov)
    else:
        dev = cond_mean - mean[:, None, :]
        out_cov = np.einsum("nk,kab->nab", h, cond_cov) + np.einsum("nk,nka,nkb->nab", h, dev, dev)
    return mean, out_cov
