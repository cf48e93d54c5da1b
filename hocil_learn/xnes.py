r"""Exponential natural evolution strategies (xNES), thesis Algorithm 3.

The search distribution is :math:`\mathcal{N}(\mu, \sigma^2 B B^T)`. Each
generation samples :math:`s_i \sim \mathcal{N}(0, I)`, evaluates
:math:`\xi_i = \mu + \sigma B s_i`, sorts by cost and applies the
natural-coordinate updates of Eqs. (4.33)-(4.39) with rank-based utilities
:math:`v_i` (Sec. 4.4.2, Eq. 4.27):

.. math::
    G_\delta = \sum_i v_i s_i, \quad G_M = \sum_i v_i (s_i s_i^T - I), \quad
    G_\sigma = \operatorname{tr}(G_M)/m, \quad G_B = G_M - G_\sigma I,

    \mu \leftarrow \mu + \eta_\mu \sigma B G_\delta, \quad
    \sigma \leftarrow \sigma \exp(\tfrac{\eta_\sigma}{2} G_\sigma), \quad
    B \leftarrow B \exp(\tfrac{\eta_B}{2} G_B).

Corrections to the printed equations (derived from Eq. 4.31 and checked
against Glasmachers et al. 2010):

* Eq. (4.32): the log-density's normaliser is :math:`-\log\det C`, not
  :math:`-\operatorname{tr}(C)`.
* Eq. (4.34) carries a factor 1/2 that Algorithm 3 moves into the
  :math:`\eta/2` of the exponential; we follow Algorithm 3.
* Eq. (4.37) omits the factor :math:`\sigma B` of the mean update
  (Algorithm 3 has it); Eq. (4.38) writes :math:`\eta_\delta` where
  Algorithm 3 has :math:`\eta_\sigma`. We use Algorithm 3.
* Algorithm 3 samples :math:`\mu + \sigma B^T s` but updates the mean with
  :math:`\sigma B`; with the multiplicative update of B these differ once B
  stops being symmetric. The consistent choice is :math:`\sigma B s` in both.

Default hyper-parameters are those of T. Glasmachers, T. Schaul, Y. Sun,
D. Wierstra and J. Schmidhuber, "Exponential natural evolution strategies",
GECCO 2010 (doi:10.1145/1830483.1830557), Table 1 (also Wierstra et al.,
JMLR 15, 2014, Table 1): population :math:`4 + \lfloor 3 \ln m\rfloor`,
:math:`\eta_\mu = 1`, :math:`\eta_\sigma = \eta_B = (9 + 3\ln m)/(5 m\sqrt m)`,
utilities :math:`v_i = \max(0, \ln(l/2 + 1) - \ln i) / \sum_j \max(0,
\ln(l/2+1) - \ln j) - 1/l` for rank i = 1 (best) ... l.

Stability-shaped exploration (Sec. 4.5.1, Eqs. 4.44-4.48) is provided by
:class:`StableDSNoiseShaper`; any object with the :class:`NoiseShaper`
methods can be plugged in.

:class:`XNES` is an ask/tell :class:`hocil_learn.optimize.Optimizer`: the
loop :func:`hocil_learn.optimize.optimize` runs it on any
:class:`hocil_learn.params.Parametric` model, as it runs PI²::

    opt = XNES(policy.get_params(), 0.3, rng, popsize=10, shaper=policy.stability_shaper())
    result = optimize(policy, opt, objective, n_iterations=200)
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = [
    "XNES",
    "NoiseShaper",
    "StableDSNoiseShaper",
    "default_learning_rates",
    "expm_symmetric",
    "rank_utilities",
]


def expm_symmetric(A: np.ndarray) -> np.ndarray:
    r"""Matrix exponential of a symmetric matrix (the :math:`G_B` update of Eq. 4.39).

    Scaling and squaring with a degree-12 Taylor polynomial: A is divided
    by :math:`2^s` so that :math:`\|A/2^s\|_1 \le 1/4` (truncation error
    below :math:`0.25^{13}/13! \approx 10^{-17}`), and the result is squared
    s times. Only matrix products are used (agrees with
    ``scipy.linalg.expm`` to 1e-15 on the updates of this module).
    ``scipy.linalg.expm`` and ``numpy.linalg.eigh`` call LAPACK routines that
    OpenBLAS runs on several threads even at m = 50; on a loaded 2-core
    machine a call then took 7-15 ms instead of 0.1 ms, and the spinning
    worker threads slowed the single-threaded roll-outs that follow. ``A`` and
    the result have shape (m, m).
    """
    A = np.asarray(A, dtype=float)
    norm = float(np.abs(A).sum(axis=0).max()) if A.size else 0.0
    s = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    As = A / 2.0**s
    E = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, 13):
        term = term @ As / k
        E = E + term
    for _ in range(s):
        E = E @ E
    out: np.ndarray = 0.5 * (E + E.T)
    return out


def default_learning_rates(m: int) -> tuple[int, float, float, float]:
    r"""Glasmachers et al. (2010) defaults for dimension m.

    Returns
    -------
    popsize : int
        :math:`4 + \lfloor 3 \ln m \rfloor`.
    eta_mu, eta_sigma, eta_B : float
        :math:`1` and :math:`(9 + 3\ln m)/(5 m \sqrt m)` twice.
    """
    if m < 1:
        raise ValueError(f"dimension must be >= 1, got {m}")
    eta = (9.0 + 3.0 * np.log(m)) / (5.0 * m * np.sqrt(m))
    return 4 + int(np.floor(3.0 * np.log(m))), 1.0, float(eta), float(eta)


def rank_utilities(popsize: int) -> np.ndarray:
    """Rank-based utilities :math:`v_i`, best first (Sec. 4.4.2).

    Parameters
    ----------
    popsize : int
        Population size l >= 2.

    Returns
    -------
    ndarray, shape (l,)
        Non-increasing, summing to 0.
    """
    if popsize < 2:
        raise ValueError(f"popsize must be >= 2, got {popsize}")
    ranks = np.arange(1, popsize + 1)
    raw = np.maximum(0.0, np.log(popsize / 2.0 + 1.0) - np.log(ranks))
    out: np.ndarray = raw / raw.sum() - 1.0 / popsize
    return out


class NoiseShaper(Protocol):
    """Modifies sampled perturbations and mean steps (e.g. to keep stability)."""

    def shape_samples(self, mean: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Perturbations ``Z`` (l, m) around ``mean`` (m,) -> shaped (l, m)."""
        ...

    def shape_step(self, mean: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Mean step (m,) -> shaped step (m,)."""
        ...


class XNES:
    r"""Ask/tell xNES optimiser (Algorithm 3, :class:`hocil_learn.optimize.Optimizer`).

    Parameters
    ----------
    x0 : ndarray, shape (m,)
        Initial mean :math:`\mu_\Theta^{init}`.
    sigma0 : float
        Initial step size, > 0.
    rng : numpy.random.Generator
        Sampling randomness. Required.
    B0 : ndarray, shape (m, m), optional
        Initial shape matrix; it is normalised to :math:`|\det B| = 1` and the
        factor moved into sigma, as in Algorithm 3
        (:math:`\sigma = |\det C|^{1/m}`, :math:`B = C/\sigma`).
    popsize, eta_mu, eta_sigma, eta_B : optional
        Defaults: :func:`default_learning_rates`.
    shaper : NoiseShaper, optional
        Applied to each generation's perturbations :math:`\sigma B s_i` and
        to the mean step; the gradient then uses the natural coordinates
        :math:`\tilde s_i = (\sigma B)^{-1} \tilde z_i` of the points actually
        evaluated.
    min_sigma : float
        :meth:`converged` once sigma falls below this.
    """

    def __init__(
        self,
        x0: np.ndarray,
        sigma0: float,
        rng: np.random.Generator,
        *,
        B0: np.ndarray | None = None,
        popsize: int | None = None,
        eta_mu: float | None = None,
        eta_sigma: float | None = None,
        eta_B: float | None = None,
        shaper: NoiseShaper | None = None,
        min_sigma: float = 1e-14,
    ) -> None:
        mu = np.array(x0, dtype=float).reshape(-1)
        if mu.size == 0 or not np.all(np.isfinite(mu)):
            raise ValueError("x0 must be a non-empty finite vector")
        if not (np.isfinite(sigma0) and sigma0 > 0.0):
            raise ValueError(f"sigma0 must be finite and > 0, got {sigma0}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        m = mu.size
        l_def, emu, esig, eb = default_learning_rates(m)
        self.popsize = int(popsize) if popsize is not None else l_def
        if self.popsize < 2:
            raise ValueError(f"popsize must be >= 2, got {self.popsize}")
        self.eta_mu = float(eta_mu) if eta_mu is not None else emu
        self.eta_sigma = float(eta_sigma) if eta_sigma is not None else esig
        self.eta_B = float(eta_B) if eta_B is not None else eb
        for name in ("eta_mu", "eta_sigma", "eta_B"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        sigma = float(sigma0)
        if B0 is None:
            B = np.eye(m)
        else:
            B = np.array(B0, dtype=float)
            if B.shape != (m, m):
                raise ValueError(f"B0 must have shape ({m}, {m}), got {B.shape}")
            det = abs(float(np.linalg.det(B)))
            if not det > 0.0:
                raise ValueError("B0 must be non-singular")
            f = det ** (1.0 / m)
            B, sigma = B / f, sigma * f
        self.mean = mu
        self.sigma = sigma
        self.B = B
        self.rng = rng
        self.shaper = shaper
        self.min_sigma = float(min_sigma)
        self.utilities = rank_utilities(self.popsize)
        self.n_evals = 0
        self.n_iter = 0
        self._S: np.ndarray | None = None

    @property
    def dim(self) -> int:
        """Search dimension m."""
        return int(self.mean.size)

    @property
    def step_size(self) -> float:
        """The step size sigma."""
        return self.sigma

    def ask(self) -> np.ndarray:
        r"""Sample a generation.

        Returns
        -------
        ndarray, shape (l, m)
            Candidates :math:`\xi_i = \mu + \sigma B s_i` to evaluate (their
            natural coordinates :math:`s_i` are kept for :meth:`tell`).
        """
        S = self.rng.standard_normal((self.popsize, self.dim))
        Z = self.sigma * S @ self.B.T
        if self.shaper is not None:
            Z = self.shaper.shape_samples(self.mean, Z)
            S = np.asarray(np.linalg.solve(self.sigma * self.B, Z.T).T, dtype=float)
        self._S = S
        return self.mean[None] + Z

    def total(self, costs: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """The costs, shape (l,) (one per candidate; non-finite ones rank last)."""
        c = np.asarray(costs, dtype=float)
        if c.ndim != 1:
            raise ValueError(f"xNES needs one cost per candidate, shape (l,), got {c.shape}")
        return c

    def converged(self) -> bool:
        """Whether sigma fell below ``min_sigma``."""
        return self.sigma < self.min_sigma

    def tell(self, costs: np.ndarray) -> None:
        r"""Update the distribution from the last :meth:`ask`'s costs (lower is better).

        Parameters
        ----------
        costs : ndarray, shape (l,)
            Costs :math:`S(\xi_i)`; non-finite costs rank last.
        """
        if self._S is None:
            raise ValueError("tell() needs the candidates of an ask() first")
        S = self._S
        c = np.asarray(costs, dtype=float).reshape(-1)
        if c.shape != (self.popsize,):
            raise ValueError(f"expected costs ({self.popsize},), got {c.shape}")
        self._S = None
        c = np.where(np.isfinite(c), c, np.inf)
        order = np.argsort(c, kind="stable")
        v = self.utilities
        Ss = S[order]
        m = self.dim
        g_delta = v @ Ss  # Eq. (4.33)
        g_M = (Ss.T * v) @ Ss - v.sum() * np.eye(m)  # Eq. (4.34), Algorithm 3
        g_sigma = float(np.trace(g_M)) / m  # Eq. (4.35)
        g_B = g_M - g_sigma * np.eye(m)  # Eq. (4.36)
        step = self.eta_mu * self.sigma * self.B @ g_delta
        if self.shaper is not None:
            step = self.shaper.shape_step(self.mean, step)
        self.mean = self.mean + step
        self.sigma *= float(np.exp(0.5 * self.eta_sigma * g_sigma))
        self.B = self.B @ expm_symmetric(0.5 * self.eta_B * g_B)  # G_B is symmetric
        self.n_evals += self.popsize
        self.n_iter += 1


class StableDSNoiseShaper:
    r"""Stability-shaped exploration noise, Eqs. (4.44)-(4.48).

    For every component k, the perturbation of :math:`\Lambda_k` is split into
    a skew part (kept: its quadratic form vanishes, Eq. 4.46) and a symmetric
    part scaled by :math:`\eta_\varpi`, halved from 1 until
    :math:`(\Lambda_k + \Lambda_k^T)/2 + \eta_\varpi \varpi^{sym}`
    :math:`\preceq -\epsilon I` (Eqs. 4.45, 4.47). The offset then follows
    Eq. (4.44): :math:`d_{k,a} = -\Lambda_{k,a} x_g`. Eq. (4.48) prints
    :math:`\varpi^d = \varpi^\Lambda x_g`; substituting
    :math:`d_k = -\Lambda_k x_g` in Eq. (4.44) gives
    :math:`\varpi^d = -\varpi^\Lambda x_g` (sign typo), which is what is applied.
    Setting the offset from Eq. (4.44) directly also repairs a mean whose
    offsets drifted.

    The same shaping is applied to the mean step of each generation: xNES'
    utilities sum to zero, so the new mean is not a convex combination of
    the (stable) samples and could otherwise leave the stable set.

    Parameters
    ----------
    lambda_index : ndarray of int, shape (K, d, d)
        Positions of :math:`\Lambda_k` (row-major) in the parameter vector.
    offset_index : ndarray of int, shape (K, d)
        Positions of :math:`d_k`.
    goal : ndarray, shape (d,)
        Attractor :math:`x_g`, in the coordinates of the parameters.
    margin : float
        :math:`\epsilon` in 1/s (strict negative definiteness).
    max_halvings : int
        After this many halvings :math:`\eta_\varpi = 0` (the symmetric
        perturbation is dropped).
    """

    def __init__(
        self,
        lambda_index: np.ndarray,
        offset_index: np.ndarray,
        goal: np.ndarray,
        margin: float = 1e-3,
        max_halvings: int = 30,
    ) -> None:
        li = np.asarray(lambda_index, dtype=int)
        oi = np.asarray(offset_index, dtype=int)
        g = np.asarray(goal, dtype=float).reshape(-1)
        if li.ndim != 3 or li.shape[1] != li.shape[2]:
            raise ValueError(f"lambda_index must have shape (K, d, d), got {li.shape}")
        if oi.shape != li.shape[:2]:
            raise ValueError(f"offset_index must have shape {li.shape[:2]}, got {oi.shape}")
        if g.shape != (li.shape[1],):
            raise ValueError(f"goal must have shape ({li.shape[1]},), got {g.shape}")
        if not margin > 0.0:
            raise ValueError(f"margin must be > 0, got {margin}")
        self.lambda_index = li
        self.offset_index = oi
        self.goal = g
        self.margin = float(margin)
        self.max_halvings = int(max_halvings)
        self.last_eta_: np.ndarray = np.ones(0)

    @classmethod
    def for_layout(
        cls,
        n_components: int,
        dim: int,
        goal: np.ndarray,
        rows: int | None = None,
        margin: float = 1e-3,
    ) -> StableDSNoiseShaper:
        r"""Shaper for the layout of Eqs. (4.12)-(4.13) / (4.54)-(4.55).

        Per component :math:`\Theta_k = [\mathrm{vec}_{rows}(\Lambda^{ext}_k),
        d^{ext}_k]` with ``rows`` output rows (``dim`` for Eq. 4.13,
        ``dim + n_stiffness`` for Eq. 4.55); the first ``dim`` rows are the
        dynamical system's :math:`\Lambda_k`, :math:`d_k`.
        """
        r = dim if rows is None else int(rows)
        if r < dim:
            raise ValueError(f"rows ({r}) must be >= dim ({dim})")
        per = r * dim + r
        base = np.arange(n_components)[:, None, None] * per
        li = base + (np.arange(dim)[:, None] * dim + np.arange(dim)[None, :])[None]
        oi = np.arange(n_components)[:, None] * per + r * dim + np.arange(dim)[None, :]
        return cls(li, oi, goal, margin)

    def _shape(self, mean: np.ndarray, Z: np.ndarray) -> np.ndarray:
        Z = np.array(Z, dtype=float)
        lam_mean = mean[self.lambda_index]  # (K, d, d)
        W = Z[:, self.lambda_index]  # (l, K, d, d)
        skew = 0.5 * (W - np.swapaxes(W, -1, -2))
        sym = 0.5 * (W + np.swapaxes(W, -1, -2))
        base = 0.5 * (lam_mean + np.swapaxes(lam_mean, -1, -2))[None]
        eta = np.ones(W.shape[:2])
        for _ in range(self.max_halvings):
            top = np.linalg.eigvalsh(base + eta[..., None, None] * sym)[..., -1]
            bad = top > -self.margin
            if not bad.any():
                break
            eta = np.where(bad, 0.5 * eta, eta)
        else:
            top = np.linalg.eigvalsh(base + eta[..., None, None] * sym)[..., -1]
            eta = np.where(top > -self.margin, 0.0, eta)
        W_new = skew + eta[..., None, None] * sym
        Z[:, self.lambda_index] = W_new
        lam_new = lam_mean[None] + W_new
        # Eq. (4.44): offsets follow the perturbed matrices exactly.
        Z[:, self.offset_index] = (
            -np.einsum("lkij,j->lki", lam_new, self.goal) - mean[self.offset_index][None]
        )
        self.last_eta_ = eta
        return Z

    def shape_samples(self, mean: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Shape a generation's perturbations, shape (l, m) -> (l, m)."""
        return self._shape(mean, Z)

    def shape_step(self, mean: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Shape a mean step, shape (m,) -> (m,)."""
        out: np.ndarray = self._shape(mean, np.asarray(step)[None])[0]
        return out

    def is_stable(self, theta: np.ndarray) -> bool:
        """Eq. (4.40) holds for the parameter vector ``theta`` (m,)."""
        lam = theta[self.lambda_index]
        top = np.linalg.eigvalsh(0.5 * (lam + np.swapaxes(lam, -1, -2)))[..., -1]
        res = theta[self.offset_index] + np.einsum("kij,j->ki", lam, self.goal)
        return bool(np.all(top < 0.0) and np.all(np.abs(res) <= 1e-9 * (1 + np.abs(lam).max())))
