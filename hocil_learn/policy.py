r"""Parameterised policy of a GMM dynamical system, Eqs. (4.9)-(4.13).

.. math::
    \dot x_t = f(x_t, t) + \Phi(x_t)(\Theta + \varpi_t)  \quad (4.9)

with :math:`\Phi = [\Phi_1, \dots, \Phi_K]` (Eq. 4.10) and, for r output
rows and a d-dimensional state,

.. math::
    \Phi_k(x) = \omega_k(x)\,[\, I_r \otimes x^T \;|\; I_r \,]
    \quad (4.11),\qquad
    \Theta_k = [\mathrm{vec}_{row}(\Lambda_k), d_k]  \quad (4.13).

Eq. (4.11) is the case d = r = 3; Eq. (4.53) (stiffness learning) is d = 3,
r = 4, where the extra row carries a stiffness (see
:mod:`hocil_learn.stiffness`). The weights :math:`\omega_k` come from the
fitted position mixture :math:`(\lambda_k, \mu_k^x, \Sigma_k^{xx})`, which
Sec. 4.3.2 keeps fixed, so :math:`\Phi(x)\Theta` is linear in
:math:`\Theta`. With :math:`\Theta` initialised to the fitted
:math:`(\Lambda_k, d_k)` and :math:`f \equiv 0`, the policy *is* the
dynamical system of Eq. (4.5) (that is how Eq. 4.44 adds noise directly to
:math:`\Lambda_k, d_k`); a non-zero ``f`` is an optional extra drift.

Exploration is in parameter space (one :math:`\varpi` per roll-out, drawn by
xNES), so :math:`\varpi_t` is constant along a roll-out. Coordinates are
those of the training frame translated to the configured goal, exactly as in
:meth:`hocil_learn.ds.GMMDynamicalSystem.velocity`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.params import check_params
from hocil_learn.xnes import StableDSNoiseShaper

__all__ = ["DSPolicy", "PolicyRollout"]


@dataclass
class PolicyRollout:
    """A batch of policy roll-outs (explicit Euler).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time, s.
    x : ndarray, shape (T, P, d)
        States; a roll-out that stopped (collision) keeps its last state.
    xd : ndarray, shape (T, P, d)
        Velocities (0 after stopping).
    extra : ndarray, shape (T, P, r - d)
        Extra policy outputs (e.g. stiffness targets).
    alive : ndarray of bool, shape (T, P)
        False from the step a roll-out was stopped.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    extra: np.ndarray
    alive: np.ndarray


class DSPolicy:
    r"""Linear-in-parameters policy :math:`\Phi(x)\Theta` on a fitted GMM DS.

    Parameters
    ----------
    ds : GMMDynamicalSystem
        Fitted system; its position mixture gives :math:`\omega_k`, its
        :math:`(\Lambda_k, d_k)` initialise :math:`\Theta`, and its goal
        sets the translation.
    n_extra : int
        Extra output rows beyond the d velocity rows (r = d + n_extra).
    extra_init : float or ndarray, shape (n_extra,)
        Initial :math:`d_k` of the extra rows (their :math:`\Lambda` rows start
        at 0), e.g. an initial stiffness in N/m.
    drift : callable, optional
        :math:`f(x, t)` of Eq. (4.9), ``drift(x (P, d), t) -> (P, d)``;
        default 0.

    Attributes
    ----------
    theta : ndarray, shape (n_params,)
        Current :math:`\Theta` (Eq. 4.12).
    """

    def __init__(
        self,
        ds: GMMDynamicalSystem,
        n_extra: int = 0,
        extra_init: float | np.ndarray = 0.0,
        drift: Callable[[np.ndarray, float], np.ndarray] | None = None,
    ) -> None:
        if not hasattr(ds, "A_"):
            raise ValueError("ds must be fitted before building a policy")
        if int(n_extra) != n_extra or n_extra < 0:
            raise ValueError(f"n_extra must be an integer >= 0, got {n_extra}")
        self.d = ds.n_features_in_
        self.r = self.d + int(n_extra)
        self.K = ds.n_components
        self.priors = ds.priors_.copy()
        self.means = ds.means_.copy()
        self.covariances = ds.covariances_.copy()
        self.chol = np.linalg.cholesky(self.covariances)
        # Precomputed for weights(): one (d, K d) product per call (see
        # hocil_learn.gmm.log_gaussian_density for the same factorisation).
        L_inv = np.linalg.inv(self.chol)
        self._W = np.swapaxes(L_inv, 1, 2).transpose(1, 0, 2).reshape(self.d, -1)
        self._off = np.einsum("kij,kj->ki", L_inv, self.means).reshape(1, -1)
        with np.errstate(divide="ignore"):
            self._log_norm = np.log(self.priors) - np.log(
                np.diagonal(self.chol, axis1=1, axis2=2)
            ).sum(axis=1)
        self.attractor = ds.attractor_.copy()
        self.goal = ds.goal
        self.drift = drift
        lam = np.zeros((self.K, self.r, self.d))
        off = np.zeros((self.K, self.r))
        lam[:, : self.d] = ds.A_
        off[:, : self.d] = ds.b_
        off[:, self.d :] = np.broadcast_to(np.asarray(extra_init, dtype=float), (int(n_extra),))
        self.theta = self.pack(lam, off)

    # ---------------------------------------------------------- parameters
    @property
    def n_params(self) -> int:
        """K (r d + r)."""
        return self.K * (self.r * self.d + self.r)

    def get_params(self) -> np.ndarray:
        r""":math:`\Theta`, shape (n_params,), a copy."""
        return self.theta.copy()

    def set_params(self, theta: np.ndarray) -> None:
        r"""Replace :math:`\Theta` (shape (n_params,))."""
        self.theta = check_params(theta, self.n_params, "DSPolicy")

    def pack(self, lam: np.ndarray, off: np.ndarray) -> np.ndarray:
        r"""(K, r, d) matrices and (K, r) offsets -> :math:`\Theta` (Eq. 4.13 order)."""
        return np.concatenate([lam.reshape(self.K, -1), off], axis=1).reshape(-1)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`\Theta` of shape (..., n_params) -> (..., K, r, d), (..., K, r)."""
        th = np.asarray(theta, dtype=float)
        lead = th.shape[:-1]
        th = th.reshape(*lead, self.K, self.r * self.d + self.r)
        lam = th[..., : self.r * self.d].reshape(*lead, self.K, self.r, self.d)
        return lam, th[..., self.r * self.d :]

    def stability_shaper(self, margin: float = 1e-3) -> StableDSNoiseShaper:
        """Eqs. (4.44)-(4.48) shaper for this layout (training-frame attractor)."""
        return StableDSNoiseShaper.for_layout(self.K, self.d, self.attractor, self.r, margin)

    # ---------------------------------------------------------- evaluation
    def _local(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) - self.goal + self.attractor

    def weights(self, x: np.ndarray) -> np.ndarray:
        r""":math:`\omega_k` of Eq. (4.6) at world positions x (N, d) -> (N, K)."""
        z = np.einsum("na,ab->nb", self._local(x), self._W) - self._off
        z *= z
        # log(pi_k N_k) up to a constant shared by all k (it cancels in Eq. 4.6).
        a = self._log_norm[None] - 0.5 * z.reshape(z.shape[0], self.K, self.d).sum(axis=2)
        a -= a.max(axis=1, keepdims=True)
        w = np.exp(a)
        out: np.ndarray = w / w.sum(axis=1, keepdims=True)
        return out

    def features(self, x: np.ndarray) -> np.ndarray:
        r"""The control matrix :math:`\Phi(x)` of Eqs. (4.10)-(4.11)/(4.53).

        Parameters
        ----------
        x : ndarray, shape (N, d)

        Returns
        -------
        ndarray, shape (N, r, n_params)
        """
        x = np.atleast_2d(x)
        y = self._local(x)
        w = self.weights(x)
        n = x.shape[0]
        block = np.zeros((n, self.r, self.r * self.d + self.r))
        for i in range(self.r):
            block[:, i, i * self.d : (i + 1) * self.d] = y
            block[:, i, self.r * self.d + i] = 1.0
        return np.concatenate([w[:, k, None, None] * block for k in range(self.K)], axis=2)

    def outputs(self, x: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        r""":math:`\Phi(x)\Theta` for one or per-point parameters.

        Parameters
        ----------
        x : ndarray, shape (P, d)
        theta : ndarray, shape (n_params,) or (P, n_params), optional
            Default: :attr:`theta`.

        Returns
        -------
        ndarray, shape (P, r)
            Rows :math:`0..d-1` are velocities, the rest the extra outputs.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        th = self.theta if theta is None else np.asarray(theta, dtype=float)
        lam, off = self.unpack(th)
        w = self.weights(x)
        y = self._local(x)
        if th.ndim == 1:
            g = np.einsum("krj,pj->pkr", lam, y) + off[None]
        else:
            g = np.einsum("pkrj,pj->pkr", lam, y) + off
        out: np.ndarray = (w[:, :, None] * g).sum(axis=1)
        return out

    def velocity(
        self, x: np.ndarray, t: float = 0.0, theta: np.ndarray | None = None
    ) -> np.ndarray:
        """Eq. (4.9) velocity rows, shape (P, d)."""
        v = self.outputs(x, theta)[:, : self.d]
        if self.drift is not None:
            v = v + self.drift(np.atleast_2d(x), t)
        return v

    def rollout(
        self,
        thetas: np.ndarray,
        start: np.ndarray,
        dt: float,
        n_steps: int,
        stop: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        settle_tol: float | None = None,
    ) -> PolicyRollout:
        """Roll out a population of parameter vectors from one start.

        Parameters
        ----------
        thetas : ndarray, shape (P, n_params)
        start : ndarray, shape (d,)
        dt : float
            Euler step, s.
        n_steps : int
        stop : callable, optional
            ``stop(x_prev (P, d), x_new (P, d)) -> bool (P,)``: roll-outs for
            which it returns True (e.g. a collision on the step) freeze at
            ``x_prev`` (Sec. 4.6.2: "the motion will stop").
        settle_tol : float, optional
            End early once every roll-out is stopped or closer than this to
            the goal (the arrays are then shorter than ``n_steps + 1``).

        Returns
        -------
        PolicyRollout
        """
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        P = th.shape[0]
        x = np.repeat(np.asarray(start, dtype=float)[None], P, axis=0)
        alive = np.ones(P, dtype=bool)
        xs, vs, es, al = [], [], [], []
        for step in range(int(n_steps) + 1):
            out = self.outputs(x, th)
            v = out[:, : self.d]
            if self.drift is not None:
                v = v + self.drift(x, step * dt)
            v = np.where(alive[:, None], v, 0.0)
            xs.append(x)
            vs.append(v)
            es.append(out[:, self.d :])
            al.append(alive.copy())
            if step == n_steps:
                break
            if settle_tol is not None and np.all(
                ~alive | (np.linalg.norm(x - self.goal, axis=1) < settle_tol)
            ):
                break
            x_new = x + dt * v
            if stop is not None:
                hit = np.asarray(stop(x, x_new), dtype=bool) & alive
                alive &= ~hit
                x_new = np.where(hit[:, None], x, x_new)
            x = x_new
        return PolicyRollout(
            t=np.arange(len(xs)) * dt,
            x=np.asarray(xs),
            xd=np.asarray(vs),
            extra=np.asarray(es),
            alive=np.asarray(al),
        )

    @staticmethod
    def control_cost(outputs: np.ndarray, R: float | np.ndarray) -> np.ndarray:
        r"""Control cost :math:`\tfrac12 \rho_t^T R \rho_t` of Eq. (4.14).

        :math:`\rho_t = \Phi(x_t)(\Theta+\varpi)` is the policy output.

        Parameters
        ----------
        outputs : ndarray, shape (..., r)
        R : float or ndarray, shape (r, r)

        Returns
        -------
        ndarray, shape (...)
        """
        o = np.asarray(outputs, dtype=float)
        if np.ndim(R) == 0:
            out: np.ndarray = 0.5 * float(R) * np.sum(o * o, axis=-1)
            return out
        return 0.5 * np.einsum("...i,ij,...j->...", o, np.asarray(R), o)
