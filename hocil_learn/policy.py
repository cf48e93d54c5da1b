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
from dataclasses import dataclass, field

import numpy as np

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.params import check_params
from hocil_learn.rollout import Rollout, n_steps
from hocil_learn.xnes import StableDSNoiseShaper

__all__ = ["DSPolicy", "PolicyRollout"]


@dataclass
class PolicyRollout(Rollout):
    """A batch of policy roll-outs (explicit Euler), a :class:`~hocil_learn.rollout.Rollout`.

    ``x`` (T, P, d) are the states (a roll-out that stopped, at a collision,
    keeps its last state) and ``xd`` (T, P, d) the velocities (0 after
    stopping); ``settled``: the roll-outs ended early, every one within
    ``tol`` of the goal or stopped.

    Attributes
    ----------
    extra : ndarray, shape (T, P, r - d)
        Extra policy outputs (e.g. stiffness targets).
    alive : ndarray of bool, shape (T, P)
        False from the step a roll-out was stopped.
    """

    extra: np.ndarray = field(kw_only=True)
    alive: np.ndarray = field(kw_only=True)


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
        duration: float,
        *,
        tol: float | None = None,
        stop: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        chunk: int = 32,
    ) -> PolicyRollout:
        """Roll out a population of parameter vectors from one start (explicit Euler).

        Parameters
        ----------
        thetas : ndarray, shape (P, n_params)
        start : ndarray, shape (d,)
        dt : float
            Euler step, s.
        duration : float
            s; ``round(duration / dt)`` steps (:func:`hocil_learn.rollout.n_steps`).
        tol : float, optional
            End early once every roll-out is stopped or closer than this to
            the goal (the arrays are then shorter than ``n_steps + 1``).
        stop : callable, optional
            ``stop(x_prev (M, d), x_new (M, d)) -> bool (M,)``: roll-outs for
            which it returns True on a step (e.g. a collision) freeze at
            ``x_prev`` (Sec. 4.6.2: "the motion will stop"). It must act row
            by row: it is called once per ``chunk`` steps with the steps of
            every roll-out stacked (M = P x steps).
        chunk : int
            Steps integrated between two evaluations of ``stop`` and of the
            settling test.

        Returns
        -------
        PolicyRollout

        Notes
        -----
        The result is that of checking ``stop`` and the settling test after
        every step. Roll-outs are independent, so the steps of a chunk are
        integrated as if no roll-out stopped in it; then ``stop`` is
        evaluated on all of the chunk's steps at once, a roll-out's records
        after its first stopping step are replaced by its frozen state, and
        the arrays are cut at the first step where every roll-out has
        settled or stopped. Per Euler step this leaves a dozen numpy calls
        on (P, .) arrays: measured 15 us per step for the bucket task's 10
        roll-outs (K = 4, d = 3), against 50 us for the previous loop, which
        evaluated Eq. (4.9) through :meth:`outputs` and the checks every step.
        """
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        if th.ndim != 2 or th.shape[1] != self.n_params:
            raise ValueError(f"thetas must have shape (P, {self.n_params}), got {th.shape}")
        if int(chunk) != chunk or chunk < 1:
            raise ValueError(f"chunk must be an integer >= 1, got {chunk}")
        P, K, r, d = th.shape[0], self.K, self.r, self.d
        n = n_steps(dt, duration)
        W1, S1, Th = self._rollout_operators(th, dt)
        # x1 = [x, 1]: the affine terms of the weights and of Phi(x) Theta are
        # folded into W1, S1 and Th, so each Euler step is a few small GEMMs.
        x1 = np.ones((P, d + 1))
        x1[:, :d] = np.asarray(start, dtype=float)
        xs = np.empty((n + 1, P, d))
        outs = np.empty((n + 1, P, r))
        al = np.empty((n + 1, P), dtype=bool)
        alive = np.ones(P, dtype=bool)
        tol2 = None if tol is None else float(tol) ** 2
        goal = self.goal
        T = n + 1
        s0 = 0
        while s0 <= n:
            s1 = min(s0 + int(chunk), n + 1)
            al[s0:s1] = alive
            for step in range(s0, s1):
                z = x1 @ W1  # L_k^{-1}(x_local - mu_k) for all k, and a constant 1
                z *= z
                a = z @ S1  # log(lambda_k N_k) up to a constant shared by all k
                a -= a.max(axis=1, keepdims=True)
                np.exp(a, out=a)
                a /= a.sum(axis=1, keepdims=True)  # omega_k of Eq. (4.6)
                feat = (a[:, :, None] * x1[:, None, :]).reshape(P, 1, K * (d + 1))
                out = np.matmul(feat, Th)[:, 0]  # [Phi(x)(Theta + varpi), dt * velocity]
                xs[step] = x1[:, :d]
                if self.drift is None:
                    outs[step] = out[:, :r]
                    x1[:, :d] += out[:, r:]
                else:
                    v = (out[:, :d] + self.drift(x1[:, :d].copy(), step * dt)) * alive[:, None]
                    outs[step, :, :d] = v
                    outs[step, :, d:] = out[:, d:r]
                    x1[:, :d] += dt * v
            # Transitions s0 -> s0 + 1, ..., s1 - 1 -> s1 (the last to the current state).
            n_tr = min(s1, n) - s0
            if stop is not None and n_tr > 0 and alive.any():
                nxt = np.concatenate([xs[s0 + 1 : s1], x1[None, :, :d]])[:n_tr]
                hits = (
                    np.asarray(
                        stop(xs[s0 : s0 + n_tr].reshape(-1, d), nxt.reshape(-1, d)), dtype=bool
                    ).reshape(n_tr, P)
                    & alive[None]
                )
                for p in np.flatnonzero(hits.any(axis=0)):
                    j = s0 + int(np.argmax(hits[:, p]))  # first stopping transition j -> j + 1
                    xs[j + 1 : s1, p] = xs[j, p]
                    outs[j + 1 : s1, p] = outs[j, p]
                    outs[j + 1 : s1, p, :d] = 0.0
                    al[j + 1 : s1, p] = False
                    x1[p, :d] = xs[j, p]
                    alive[p] = False
                    Th[p, :, :d] = 0.0  # a stopped roll-out has zero velocity
                    Th[p, :, r:] = 0.0
            if tol2 is not None:
                last = min(s1, n)  # the settling test is not made at step n
                if last > s0:
                    dx = xs[s0:last] - goal
                    done = (np.einsum("tpi,tpi->tp", dx, dx) < tol2) | ~al[s0:last]
                    ok = done.all(axis=1)
                    if ok.any():
                        T = s0 + int(np.argmax(ok)) + 1
                        break
            s0 = s1
        # Velocities of stopped roll-outs are 0; their extra outputs are those
        # of the frozen state.
        return PolicyRollout(
            t=np.arange(T) * dt,
            x=xs[:T],
            xd=outs[:T, :, :d],
            settled=T < n + 1,
            extra=outs[:T, :, d:],
            alive=al[:T],
        )

    def _rollout_operators(
        self, th: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""World-frame operators of :meth:`rollout` for parameters ``th`` (P, n_params).

        With :math:`s = g - x^*` (goal minus training attractor) and
        :math:`x_1 = [x; 1]`:

        * ``W1`` (d + 1, K d + 1): :math:`x_1^T W_1` stacks
          :math:`L_k^{-1}(x - s - \mu_k)` (Cholesky factors :math:`L_k` of
          :math:`\Sigma_k^{xx}`) and a final 1;
        * ``S1`` (K d + 1, K): :math:`(z \odot z)^T S_1` is
          :math:`\log\lambda_k - \log\det L_k - \tfrac12\|L_k^{-1}(\cdot)\|^2`;
        * ``Th`` (P, K (d + 1), r + d): per component the rows
          :math:`[\Lambda_k^T; (d_k - \Lambda_k s)^T]`, so that
          :math:`\Phi(x)\Theta = \sum_k \omega_k (x_1^T \mathrm{Th}_k)^T`,
          followed by dt times the d velocity columns (the Euler increment).
        """
        P, K, r, d = th.shape[0], self.K, self.r, self.d
        shift = self.goal - self.attractor
        W1 = np.zeros((d + 1, K * d + 1))
        W1[:d, : K * d] = self._W
        W1[d, : K * d] = -(shift @ self._W + self._off[0])
        W1[d, K * d] = 1.0
        S1 = np.zeros((K * d + 1, K))
        S1[: K * d] = -0.5 * np.repeat(np.eye(K), d, axis=0)
        S1[K * d] = np.where(np.isfinite(self._log_norm), self._log_norm, -np.inf)
        lam, off = self.unpack(th)  # (P, K, r, d), (P, K, r)
        off_w = off - np.einsum("pkrj,j->pkr", lam, shift)
        Th = np.concatenate([np.swapaxes(lam, -1, -2), off_w[..., None, :]], axis=-2)
        Th = Th.reshape(P, K * (d + 1), r)
        return W1, S1, np.concatenate([Th, dt * Th[..., :d]], axis=-1)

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
