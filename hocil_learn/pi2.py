"""Policy improvement with path integrals (PI²), thesis Algorithm 2, Eqs. (3.11)-(3.16).

PI² improves the parameters of any :class:`hocil_learn.params.Parametric`
model (a DMP's shape weights, a dynamical system's parameters) under a user
cost, by sampling perturbed parameters, rolling them out, and averaging the
perturbations weighted by the exponentiated negative cost::

    result = pi2(dmp, cost, rollout=lambda m: m.rollout(1e-3),
                 config=PI2Config(n_iterations=50), rng=np.random.default_rng(0))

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
   decayed, ``sigma <- decay * sigma``.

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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocil_learn.params import Parametric

__all__ = [
    "PI2Config",
    "PI2Result",
    "RCMCost",
    "line_distance",
    "path_distance",
    "pi2",
    "probabilities",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PI2Config:
    """PI² settings.

    Attributes
    ----------
    n_iterations : int
        Maximum number of updates.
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
    cost_tol : float, optional
        Stop early when the noise-free cost improved by less than this
        fraction over the last ``patience`` iterations.
    patience : int
        Iterations considered by ``cost_tol``.
    """

    n_iterations: int = 50
    n_rollouts: int = 10
    exploration_std: float | tuple[float, ...] = 1.0
    decay: float = 0.98
    eliteness: float = 10.0
    control_cost: float = 0.0
    cost_tol: float | None = None
    patience: int = 10

    def __post_init__(self) -> None:
        if int(self.n_iterations) != self.n_iterations or self.n_iterations < 1:
            raise ValueError(f"PI2Config.n_iterations must be >= 1, got {self.n_iterations}")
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
        if self.cost_tol is not None and not (self.cost_tol >= 0):
            raise ValueError(f"PI2Config.cost_tol must be >= 0, got {self.cost_tol}")
        if int(self.patience) < 1:
            raise ValueError(f"PI2Config.patience must be >= 1, got {self.patience}")


@dataclass
class PI2Result:
    """What a PI² run produced.

    Attributes
    ----------
    params : ndarray, shape (n_params,)
        Final parameters (also written to the model).
    best_params : ndarray, shape (n_params,)
        Noise-free parameters with the lowest cost seen.
    best_cost : float
    costs : ndarray, shape (n_done + 1,)
        Total cost of the noise-free parameters before the first update and
        after every update.
    rollout_costs : ndarray, shape (n_done, n_rollouts)
        Total cost of every perturbed roll-out.
    exploration_std : ndarray, shape (n_done,)
        Scale of ``sigma`` (relative to the initial one) at each iteration.
    n_evaluations : int
        Roll-outs evaluated (perturbed and noise-free).
    converged : bool
        Whether ``cost_tol`` stopped the run before ``n_iterations``.
    """

    params: np.ndarray
    best_params: np.ndarray
    best_cost: float
    costs: np.ndarray
    rollout_costs: np.ndarray
    exploration_std: np.ndarray
    n_evaluations: int
    converged: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_iterations(self) -> int:
        """Updates done."""
        return int(self.rollout_costs.shape[0])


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


def _as_cost(value: Any) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"cost must return a number or a 1-D array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("cost returned a NaN or infinite value")
    return arr


def pi2(
    model: Parametric,
    cost: Callable[[Any], float | np.ndarray],
    rollout: Callable[[Any], Any],
    config: PI2Config,
    rng: np.random.Generator,
    activations: np.ndarray | None = None,
) -> PI2Result:
    """Improve ``model``'s parameters by PI² (Algorithm 2).

    Parameters
    ----------
    model : Parametric
        Changed in place; ends with the final parameters.
    cost : callable
        ``cost(rollout(model)) ->`` a number (episodic) or an array of shape
        (K,) of immediate costs per time step, the terminal cost included in
        the last entry (Eq. 3.11). Must be finite.
    rollout : callable
        ``rollout(model) -> anything cost accepts``, e.g.
        ``lambda m: m.rollout(1e-3)``.
    config : PI2Config
    rng : numpy.random.Generator
        Source of the exploration noise.
    activations : ndarray, shape (K, n_params), optional
        ``w_{j, t_i}`` of Eq. (3.15) for per-time-step costs, e.g.
        ``dmp.parameter_activations(dt, duration)`` on the roll-out's grid;
        default: uniform weights (``w = 1``).

    Returns
    -------
    PI2Result
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    theta = np.asarray(model.get_params(), dtype=float).copy()
    n_params = theta.shape[0]
    if np.atleast_1d(np.asarray(config.exploration_std)).size not in (1, n_params):
        raise ValueError(
            f"PI2Config.exploration_std has {np.size(config.exploration_std)} values "
            f"for {n_params} parameters"
        )
    std0 = np.broadcast_to(np.asarray(config.exploration_std, dtype=float), (n_params,))
    K = config.n_rollouts
    r = config.control_cost

    def evaluate(params: np.ndarray) -> np.ndarray:
        model.set_params(params)
        return _as_cost(cost(rollout(model)))

    first = evaluate(theta)
    n_steps = first.size
    if activations is not None:
        w = np.asarray(activations, dtype=float)
        if n_steps == 1:
            raise ValueError("activations need a per-time-step cost (cost returned one number)")
        if w.shape != (n_steps, n_params):
            raise ValueError(f"activations must have shape ({n_steps}, {n_params}), got {w.shape}")
    else:
        w = np.ones((n_steps, n_params))
    # (N - i) w_{j, t_i} of Eq. (3.15), normalised per parameter.
    time_weight = (n_steps - np.arange(n_steps))[:, None] * w
    norm = time_weight.sum(axis=0)
    time_weight = time_weight / np.where(norm > 0, norm, 1.0)
    remaining = (n_steps - np.arange(n_steps)).astype(float)

    def total(c: np.ndarray, params: np.ndarray) -> float:
        return float(c.sum() + 0.5 * r * n_steps * float(params @ params))

    costs = [total(first, theta)]
    best_cost, best_params = costs[0], theta.copy()
    rollout_costs: list[np.ndarray] = []
    scales: list[float] = []
    evaluations = 1
    converged = False
    scale = 1.0
    for iteration in range(config.n_iterations):
        eps = rng.standard_normal((K, n_params)) * (scale * std0)
        to_go = np.empty((K, n_steps))
        totals = np.empty(K)
        for n in range(K):
            c = evaluate(theta + eps[n])
            if c.size != n_steps:
                raise ValueError(
                    f"cost returned {c.size} values, the first roll-out returned {n_steps}"
                )
            # Cost-to-go S(tau_i) of Eq. (3.12), one row per roll-out.
            to_go[n] = np.cumsum(c[::-1])[::-1]
            if r > 0:
                p = theta + eps[n]
                to_go[n] += 0.5 * r * float(p @ p) * remaining
            totals[n] = to_go[n, 0]
        evaluations += K
        P = probabilities(to_go, config.eliteness)  # (K, n_steps), Eq. (3.14)
        delta_t = P.T @ eps  # (n_steps, n_params), delta theta_{t_i}
        delta = (time_weight * delta_t).sum(axis=0)  # Eq. (3.15)
        theta = theta + delta  # Eq. (3.16)
        rollout_costs.append(totals)
        scales.append(scale)
        current = total(evaluate(theta), theta)
        evaluations += 1
        costs.append(current)
        if current < best_cost:
            best_cost, best_params = current, theta.copy()
        log.debug("PI2 iteration %d: cost %.6g (sigma x%.3g)", iteration, current, scale)
        scale *= config.decay
        if config.cost_tol is not None and len(costs) > config.patience:
            old = costs[-1 - config.patience]
            if old - min(costs[-config.patience :]) <= config.cost_tol * abs(old):
                converged = True
                break
    model.set_params(theta)
    return PI2Result(
        params=theta,
        best_params=best_params,
        best_cost=best_cost,
        costs=np.asarray(costs),
        rollout_costs=np.asarray(rollout_costs),
        exploration_std=np.asarray(scales),
        n_evaluations=evaluations,
        converged=converged,
    )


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

    def __call__(self, rollout: tuple[np.ndarray, ...]) -> np.ndarray:
        """Per-step costs, shape (K,), of a roll-out ``(t, x, xd, xdd)``."""
        t, x, _, xdd = rollout[:4]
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
