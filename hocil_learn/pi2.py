"""Policy improvement with path integrals (PI²), thesis Algorithm 2, Eqs. (3.11)-(3.16).

PI² improves the parameters of any :class:`hocil_learn.params.Parametric`
model (a DMP's shape weights, a dynamical system's parameters) under a user
cost, by sampling perturbed parameters, rolling them out, and averaging the
perturbations weighted by the exponentiated negative cost. :class:`PI2` is
an ask/tell :class:`hocil_learn.optimize.Optimizer`, run by the loop that
also runs xNES::

    opt = PI2(dmp.get_params(), PI2Config(exploration_std=0.3), rng,
              activations=dmp.parameter_activations(1e-3, 1.0))
    result = optimize(dmp, opt, rollout_objective(cost, 1e-3, 1.0),
                      n_iterations=50, evaluate_mean=True)

Each iteration (Algorithm 2):

1. draw ``N_k`` perturbations ``eps_n ~ N(0, sigma^2 Sigma)`` (constant over
   the roll-out), roll out ``theta + eps_n`` and evaluate its cost;
2. per time step ``t_i`` the cost-to-go ``S(tau_{i,n})`` (Eq. 3.12: the
   remaining immediate costs plus the terminal cost plus the control cost
   ``1/2 (theta + eps)^T R (theta + eps)`` per remaining step) is turned
   into a probability (Eq. 3.14)
   ``P_{i,n} = exp(-h (S_{i,n} - min_n S_i) / (max_n S_i - min_n S_i)) / Z``,
   i.e. ``1 / gamma`` of Eq. (3.14) is set per time step to
   ``h / (max - min)``, which makes the update invariant to the scale of the
   cost (the thesis' weights span ``1e3`` to ``1e10``) and ``h`` (default 10)
   the only temperature;
3. ``delta theta_{t_i} = sum_n P_{i,n} eps_n`` (Eq. 3.13 / Algorithm 2,
   step 2), averaged over time with the weights ``(N - i) w_{j, t_i}`` of
   Eq. (3.15), ``w_{j, t_i}`` the activation of parameter j at ``t_i`` (the
   DMP's normalised kernel, :meth:`~hocil_learn.dmp.DMP.parameter_activations`;
   1 for models without one);
4. ``theta <- theta + delta theta`` (Eq. 3.16) and the exploration is
   decayed, ``sigma <- decay * sigma``; with ``evaluate_mean`` the loop then
   rolls out the noise-free ``theta`` for the cost curve.

If the cost returns a single number per roll-out there is only one "time
step" and step 3 reduces to ``delta theta = sum_n P_n eps_n`` (episodic PI²).

Notes on the printed equations:

* Eq. (3.12) projects the noise with ``M_t = R^{-1} h_t h_t^T / (h_t^T R^{-1} h_t)``
  onto the kernel vector of the current time step, which removes the part of
  ``eps`` that has no effect on the forcing term at ``t``. With exploration
  held constant over the roll-out, as Algorithm 2 samples it, the time
  weights ``w_{j, t_i}`` of Eq. (3.15) already restrict each parameter's
  update to the time steps where its kernel is active, and for a
  multi-coordinate model the printed ``h_t`` (one vector) would couple the
  coordinates' parameters. We leave the projection out, as the analysis of
  Stulp and Sigaud ("Path integral policy improvement with covariance matrix
  adaptation", ICML 2012) does; the update is then a convex combination of
  the sampled perturbations, so it can never leave their span.
* The probability in Algorithm 2 is normalised by an integral over
  trajectories; with ``N_k`` samples it is the sum over the samples.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from hocil_learn.rollout import Rollout

__all__ = [
    "PI2",
    "PI2Config",
    "RCMCost",
    "line_distance",
    "path_distance",
    "probabilities",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PI2Config:
    """PI² settings (when to stop is the loop's: :func:`hocil_learn.optimize.optimize`).

    Attributes
    ----------
    n_rollouts : int
        Roll-outs per update, ``N_k`` of Algorithm 2 (>= 2).
    exploration_std : float or tuple of float
        Initial ``sigma`` (times ``sqrt`` of the diagonal of ``Sigma``), in
        parameter units; one value, or one per parameter.
    decay : float
        Exploration decay per iteration, in (0, 1].
    eliteness : float
        ``h``: the spread of ``exp(-h ...)`` over the cost range (> 0).
    control_cost : float
        ``R = control_cost * I`` of Eq. (3.11) (>= 0), per time step.
    """

    n_rollouts: int = 10
    exploration_std: float | tuple[float, ...] = 1.0
    decay: float = 0.98
    eliteness: float = 10.0
    control_cost: float = 0.0

    def __post_init__(self) -> None:
        if int(self.n_rollouts) != self.n_rollouts or self.n_rollouts < 2:
            raise ValueError(f"PI2Config.n_rollouts must be >= 2, got {self.n_rollouts}")
        std = np.atleast_1d(np.asarray(self.exploration_std, dtype=float))
        if not (np.isfinite(std).all() and (std > 0).all()):
            raise ValueError(
                f"PI2Config.exploration_std must be positive, got {self.exploration_std}"
            )
        if not (0.0 < self.decay <= 1.0):
            raise ValueError(f"PI2Config.decay must be in (0, 1], got {self.decay}")
        if not (math.isfinite(self.eliteness) and self.eliteness > 0):
            raise ValueError(f"PI2Config.eliteness must be positive, got {self.eliteness}")
        if not (math.isfinite(self.control_cost) and self.control_cost >= 0):
            raise ValueError(f"PI2Config.control_cost must be >= 0, got {self.control_cost}")


def probabilities(costs: np.ndarray, eliteness: float = 10.0) -> np.ndarray:
    """Eq. (3.14) with min-max normalised exponent, over axis 0.

    Parameters
    ----------
    costs : ndarray, shape (n_rollouts, ...)
        Costs-to-go ``S``.
    eliteness : float
        ``h``.

    Returns
    -------
    ndarray, shape like ``costs``
        Non-negative, summing to 1 over axis 0. Where all roll-outs cost the
        same, the weights are uniform.
    """
    lo = costs.min(axis=0, keepdims=True)
    span = costs.max(axis=0, keepdims=True) - lo
    safe = np.where(span > 0, span, 1.0)
    z = np.where(span > 0, -eliteness * (costs - lo) / safe, 0.0)
    w = np.exp(z)
    return np.asarray(w / w.sum(axis=0, keepdims=True))


class PI2:
    """PI² (Algorithm 2) as an ask/tell optimiser (:class:`hocil_learn.optimize.Optimizer`).

    Parameters
    ----------
    x0 : ndarray, shape (n_params,)
        Initial parameters ``theta``, e.g. ``model.get_params()``.
    config : PI2Config
    rng : numpy.random.Generator
        Source of the exploration noise.
    activations : ndarray, shape (K, n_params), optional
        ``w_{j, t_i}`` of Eq. (3.15) for per-time-step costs, e.g.
        ``dmp.parameter_activations(dt, duration)`` on the roll-out's grid;
        default: uniform weights (``w = 1``).

    Notes
    -----
    Costs are validated as in Algorithm 2: they must be finite, and every
    evaluation must give the same number K of time steps.
    """

    def __init__(
        self,
        x0: np.ndarray,
        config: PI2Config,
        rng: np.random.Generator,
        activations: np.ndarray | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        theta = np.array(x0, dtype=float).reshape(-1)
        if theta.size == 0 or not np.isfinite(theta).all():
            raise ValueError("x0 must be a non-empty finite vector")
        n_params = theta.shape[0]
        if np.atleast_1d(np.asarray(config.exploration_std)).size not in (1, n_params):
            raise ValueError(
                f"PI2Config.exploration_std has {np.size(config.exploration_std)} values "
                f"for {n_params} parameters"
            )
        self.config = config
        self.rng = rng
        self.theta = theta
        self.std0 = np.broadcast_to(np.asarray(config.exploration_std, dtype=float), (n_params,))
        self.activations = None if activations is None else np.asarray(activations, dtype=float)
        self.scale = 1.0
        self._eps: np.ndarray | None = None
        self._n_steps: int | None = None
        self._time_weight = np.ones((1, n_params))
        self._remaining = np.ones(1)

    # ----------------------------------------------------------- Optimizer
    @property
    def mean(self) -> np.ndarray:
        """Current ``theta``, shape (n_params,)."""
        return self.theta

    @property
    def step_size(self) -> float:
        """Scale of ``sigma`` relative to the initial one (``decay`` per update)."""
        return self.scale

    @property
    def popsize(self) -> int:
        """``N_k``."""
        return int(self.config.n_rollouts)

    def ask(self) -> np.ndarray:
        """``theta + eps_n``, ``eps_n ~ N(0, sigma^2 Sigma)``, shape (N_k, n_params)."""
        eps = self.rng.standard_normal((self.popsize, self.theta.size)) * (self.scale * self.std0)
        self._eps = eps
        return self.theta + eps

    def total(self, costs: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """Total cost of each roll-out (Eq. 3.11), shape (P,): immediate costs plus ``R``."""
        c = self._costs(costs)
        out = c.sum(axis=1)
        r = self.config.control_cost
        if r > 0:
            out = out + 0.5 * r * c.shape[1] * np.array([float(p @ p) for p in thetas])
        return np.asarray(out)

    def tell(self, costs: np.ndarray) -> None:
        """Eqs. (3.12)-(3.16) from the costs of the last :meth:`ask`, shape (N_k,) or (N_k, K)."""
        if self._eps is None:
            raise ValueError("tell() needs the candidates of an ask() first")
        c = self._costs(costs)
        if c.shape[0] != self.popsize:
            raise ValueError(f"expected the costs of {self.popsize} roll-outs, got {c.shape[0]}")
        eps, self._eps = self._eps, None
        r = self.config.control_cost
        to_go = np.empty_like(c)
        for n in range(c.shape[0]):
            # Cost-to-go S(tau_i) of Eq. (3.12), one row per roll-out.
            to_go[n] = np.cumsum(c[n, ::-1])[::-1]
            if r > 0:
                p = self.theta + eps[n]
                to_go[n] += 0.5 * r * float(p @ p) * self._remaining
        P = probabilities(to_go, self.config.eliteness)  # (N_k, K), Eq. (3.14)
        delta_t = P.T @ eps  # (K, n_params), delta theta_{t_i}
        delta = (self._time_weight * delta_t).sum(axis=0)  # Eq. (3.15)
        self.theta = self.theta + delta  # Eq. (3.16)
        if log.isEnabledFor(logging.DEBUG):
            log.debug(
                "PI2 update |delta theta| %.3g (sigma x%.3g)", np.linalg.norm(delta), self.scale
            )
        self.scale *= self.config.decay

    def converged(self) -> bool:
        """PI² has no internal stopping criterion (the loop's ``cost_tol`` is its own)."""
        return False

    # ------------------------------------------------------------- helpers
    def _costs(self, costs: np.ndarray) -> np.ndarray:
        """``costs`` as (P, K) finite floats; fixes K (and the time weights) on first use."""
        c = np.asarray(costs, dtype=float)
        c = c[:, None] if c.ndim == 1 else c
        if c.ndim != 2 or c.size == 0:
            raise ValueError(f"costs must have shape (P,) or (P, K), got {np.shape(costs)}")
        if not np.isfinite(c).all():
            raise ValueError("cost returned a NaN or infinite value")
        if self._n_steps is None:
            self._set_steps(c.shape[1])
        elif c.shape[1] != self._n_steps:
            raise ValueError(
                f"cost returned {c.shape[1]} values, the first roll-out returned {self._n_steps}"
            )
        return c

    def _set_steps(self, n_steps: int) -> None:
        n_params = self.theta.size
        if self.activations is not None:
            w = self.activations
            if n_steps == 1:
                raise ValueError("activations need a per-time-step cost (cost returned one number)")
            if w.shape != (n_steps, n_params):
                raise ValueError(
                    f"activations must have shape ({n_steps}, {n_params}), got {w.shape}"
                )
        else:
            w = np.ones((n_steps, n_params))
        # (N - i) w_{j, t_i} of Eq. (3.15), normalised per parameter.
        time_weight = (n_steps - np.arange(n_steps))[:, None] * w
        norm = time_weight.sum(axis=0)
        self._time_weight = time_weight / np.where(norm > 0, norm, 1.0)
        self._remaining = (n_steps - np.arange(n_steps)).astype(float)
        self._n_steps = n_steps


@dataclass(frozen=True)
class RCMCost:
    """The via-RCM-point cost of thesis Sec. 3.1.4, per time step.

    ``r_t = (eta_1 |d_x(t)| + eta_2 |x_ddot_t|) dt``, plus, with a new RCM
    point, ``eta_3 min_t |x_t - P_RCM|`` charged at the closest sample.

    ``d_x`` is the distance from the end effector to the line through the
    movement's start and end points (the thesis' definition). The thesis
    prints the RCM term as ``eta_3 |X_t - P_RCM^new|`` inside the immediate
    cost, i.e. summed over every time step; taken literally it pulls the
    whole path towards the point (the optimum would sit on it), which is not
    the task of *passing through* it. We charge the distance of the path to
    the point once, at the sample where it is smallest, so every earlier
    time step's cost-to-go carries it. The integral of Eq. (3.11) is the sum
    times ``dt``.

    Attributes
    ----------
    rcm : ndarray, shape (d,), optional
        New RCM point ``P_RCM^new``, m (None: the first task, without it).
    start, goal : ndarray, shape (d,), optional
        End points of the line of ``d_x``, m (default: the roll-out's first
        and last positions).
    eta1, eta2, eta3 : float
        Weights (thesis: 1e6, 1e3, 1e10).
    """

    rcm: np.ndarray | None = None
    start: np.ndarray | None = None
    goal: np.ndarray | None = None
    eta1: float = 1e6
    eta2: float = 1e3
    eta3: float = 1e10

    def __call__(self, rollout: Rollout) -> np.ndarray:
        """Per-step costs, shape (K,), of a roll-out with accelerations (a DMP's)."""
        t, x, xdd = rollout.t, rollout.x, rollout.xdd
        if xdd is None:
            raise ValueError("RCMCost needs a roll-out with accelerations (xdd)")
        dt = float(t[1] - t[0]) if t.shape[0] > 1 else 1.0
        a = x[0] if self.start is None else np.asarray(self.start, dtype=float)
        b = x[-1] if self.goal is None else np.asarray(self.goal, dtype=float)
        c = (self.eta1 * line_distance(x, a, b) + self.eta2 * np.linalg.norm(xdd, axis=1)) * dt
        if self.rcm is not None:
            dist = np.linalg.norm(x - np.asarray(self.rcm, dtype=float), axis=1)
            k = int(np.argmin(dist))
            c[k] += self.eta3 * dist[k]
        return np.asarray(c)


def line_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``x`` (shape (K, d)) to the line through ``a`` and ``b``, m."""
    direction = b - a
    length = float(np.linalg.norm(direction))
    rel = x - a
    if length < 1e-12:
        return np.asarray(np.linalg.norm(rel, axis=1))
    u = direction / length
    return np.asarray(np.linalg.norm(rel - np.outer(rel @ u, u), axis=1))


def path_distance(x: np.ndarray, point: np.ndarray) -> float:
    """``min_t |x_t - point|``: how close a path (shape (K, d)) passes a point, m."""
    return float(np.linalg.norm(x - np.asarray(point, dtype=float), axis=1).min())
