r"""One optimisation loop for every learner: PI² (Algorithm 2) and xNES (Algorithm 3).

Both optimisers are ask/tell searches over the flat parameter vector of any
:class:`hocil_learn.params.Parametric` model (a DMP's shape weights, a
dynamical system's :math:`\Theta`, a policy's parameters); they implement
:class:`Optimizer`, and :func:`optimize` runs either of them on any model the
same way::

    from hocil_learn.pi2 import PI2, PI2Config
    from hocil_learn.xnes import XNES

    objective = rollout_objective(cost, dt=0.01, duration=2.0)   # cost(Rollout)
    opt = PI2(dmp.get_params(), PI2Config(exploration_std=0.3), rng)
    # or: opt = XNES(ds.get_params(), 0.1, rng, shaper=ds.stability_shaper())
    result = optimize(dmp, opt, objective, n_iterations=50)

An *objective* maps the model and a population of parameter vectors,
``thetas`` of shape (P, n_params), to their costs: shape (P,) (one cost per
roll-out, episodic), or (P, K) (immediate costs per time step, the terminal
cost in the last column, Eq. 3.11; PI² weights the time steps by Eqs.
3.12-3.15, xNES needs (P,)); or to an :class:`Evaluation`, the costs with the
roll-out and the cost terms that produced them, which the loop hands to its
``callback``. :func:`rollout_objective` builds one from a cost
of a single :class:`hocil_learn.rollout.Rollout` (it sets each candidate's
parameters and rolls the model out); a population roll-out (the policy of
:mod:`hocil_learn.policy` and its plants) evaluates all candidates at once
and is written as an objective directly.

Each generation the loop asks for candidates, evaluates them, tells the
costs back and records the step: :class:`OptimizationResult` (one result for
both optimisers) holds the final parameters (also written to the model), the
best parameters evaluated, and the history per generation. With
``evaluate_mean`` the noise-free parameters are evaluated too, before the
first update and after every one (the cost curve of Algorithm 2).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hocil_learn.params import Parametric
from hocil_learn.rollout import Rollout

__all__ = [
    "Evaluation",
    "Generation",
    "Objective",
    "OptimizationHistory",
    "OptimizationResult",
    "Optimizer",
    "function_objective",
    "optimize",
    "rollout_objective",
]


@dataclass(frozen=True)
class Evaluation:
    """What an objective may return: the costs, with the roll-out and the terms behind them.

    ``costs`` has shape (P,) or (P, K); ``rollout`` is the population's
    roll-out (e.g. a :class:`hocil_learn.policy.PolicyRollout`) and ``terms``
    the cost's terms (e.g. a :class:`hocil_learn.tasks.BucketCost`), for the
    loop's ``callback``.
    """

    costs: np.ndarray
    rollout: Any = None
    terms: Any = None


#: ``objective(model, thetas (P, n_params)) -> costs (P,) or (P, K), or an Evaluation``.
Objective = Callable[[Any, np.ndarray], "np.ndarray | Evaluation"]


class Optimizer(Protocol):
    """An ask/tell black-box optimiser of a flat parameter vector (lower cost is better)."""

    @property
    def mean(self) -> np.ndarray:
        """Current parameters (the noise-free estimate), shape (n_params,)."""
        ...

    @property
    def step_size(self) -> float:
        """Scale of the exploration of the next :meth:`ask`."""
        ...

    @property
    def popsize(self) -> int:
        """Candidates per :meth:`ask`, P."""
        ...

    def ask(self) -> np.ndarray:
        """Candidates to evaluate, shape (P, n_params)."""
        ...

    def tell(self, costs: np.ndarray) -> None:
        """Update from the costs of the last :meth:`ask`'s candidates, shape (P,) or (P, K)."""
        ...

    def total(self, costs: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """The cost each candidate is ranked by, shape (P,) (validates ``costs``)."""
        ...

    def converged(self) -> bool:
        """Whether the search has stopped making progress by its own criterion."""
        ...


@dataclass(frozen=True)
class Generation:
    """One generation, as passed to the ``callback`` of :func:`optimize`.

    Attributes
    ----------
    iteration : int
        0 for the first generation.
    candidates : ndarray, shape (P, n_params)
    evaluation : Evaluation
        What the objective returned (the costs, shape (P,) or (P, K)).
    totals : ndarray, shape (P,)
        The costs the optimiser ranked.
    step_size : float
        Exploration scale of these candidates.
    mean_cost : float or None
        Cost of the updated noise-free parameters (with ``evaluate_mean``).
    n_evaluations : int
        Evaluations so far.
    """

    iteration: int
    candidates: np.ndarray
    evaluation: Evaluation
    totals: np.ndarray
    step_size: float
    mean_cost: float | None
    n_evaluations: int


@dataclass
class OptimizationHistory:
    """Per-generation record of :func:`optimize`.

    Attributes
    ----------
    n_evaluations : list of int
        Evaluations after each generation.
    step_size : list of float
        Exploration scale of each generation's candidates.
    sample_costs : list of ndarray, shape (P,)
        Total cost of each generation's candidates.
    mean_costs : list of float
        Noise-free cost before the first update and after every one (empty
        without ``evaluate_mean``).
    """

    n_evaluations: list[int] = field(default_factory=list)
    step_size: list[float] = field(default_factory=list)
    sample_costs: list[np.ndarray] = field(default_factory=list)
    mean_costs: list[float] = field(default_factory=list)


@dataclass
class OptimizationResult:
    """What :func:`optimize` produced (both optimisers).

    Attributes
    ----------
    params : ndarray, shape (n_params,)
        Final parameters (the optimiser's mean), also written to the model.
    best_params : ndarray, shape (n_params,)
        Lowest-cost parameters evaluated (candidates and noise-free means).
    best_cost : float
    n_iterations : int
        Generations run.
    n_evaluations : int
        Parameter vectors evaluated.
    stop : str
        Why the loop ended: ``"iterations"``, ``"evaluations"`` (the next
        generation would exceed ``max_evaluations``), ``"target"``,
        ``"converged"`` (the optimiser's own criterion) or ``"cost_tol"``.
    evaluations_to_target : int or None
        Evaluations when ``best_cost <= target`` was first reached.
    history : OptimizationHistory
    """

    params: np.ndarray
    best_params: np.ndarray
    best_cost: float
    n_iterations: int
    n_evaluations: int
    stop: str
    evaluations_to_target: int | None
    history: OptimizationHistory

    @property
    def reached_target(self) -> bool:
        """A target was given and reached."""
        return self.evaluations_to_target is not None

    @property
    def costs(self) -> np.ndarray:
        """Noise-free costs, shape (n_iterations + 1,) (with ``evaluate_mean``; else (0,))."""
        return np.asarray(self.history.mean_costs, dtype=float)

    @property
    def sample_costs(self) -> np.ndarray:
        """Candidates' total costs, shape (n_iterations, P)."""
        return np.asarray(self.history.sample_costs, dtype=float)

    @property
    def step_sizes(self) -> np.ndarray:
        """Exploration scale per generation, shape (n_iterations,)."""
        return np.asarray(self.history.step_size, dtype=float)


def optimize(
    model: Parametric,
    optimizer: Optimizer,
    objective: Objective,
    *,
    n_iterations: int | None = None,
    max_evaluations: int | None = None,
    target: float | None = None,
    evaluate_mean: bool = False,
    cost_tol: float | None = None,
    patience: int = 10,
    callback: Callable[[Generation], None] | None = None,
) -> OptimizationResult:
    """Minimise ``objective`` over ``model``'s parameters with an ask/tell optimiser.

    Parameters
    ----------
    model : Parametric
        Passed to the objective; ends with the optimiser's final mean.
    optimizer : Optimizer
        :class:`hocil_learn.pi2.PI2` or :class:`hocil_learn.xnes.XNES`, started
        at the model's parameters (or anywhere else); it keeps its state, so
        a second call continues the same search.
    objective : callable
        ``objective(model, thetas) -> costs`` (module docstring).
    n_iterations : int, optional
        Generations to run at most.
    max_evaluations : int, optional
        Evaluations at most (a generation, with its noise-free evaluation,
        runs only if it fits).
    target : float, optional
        Stop once a cost ``<= target`` has been evaluated.
    evaluate_mean : bool
        Also evaluate the noise-free parameters before the first update and
        after each (PI²'s cost history, Algorithm 2).
    cost_tol : float, optional
        With ``evaluate_mean``: stop when the noise-free cost improved by
        less than this fraction over the last ``patience`` generations.
    patience : int
        Generations considered by ``cost_tol``.
    callback : callable, optional
        ``callback(generation)`` after every generation.

    Returns
    -------
    OptimizationResult

    Raises
    ------
    ValueError
        If neither ``n_iterations`` nor ``max_evaluations`` is given, a count
        is not positive, ``cost_tol`` is given without ``evaluate_mean``, or
        (from the optimiser) a cost is malformed.
    """
    for name, value in (("n_iterations", n_iterations), ("max_evaluations", max_evaluations)):
        if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if n_iterations is None and max_evaluations is None:
        raise ValueError("give n_iterations or max_evaluations")
    if cost_tol is not None and not (evaluate_mean and cost_tol >= 0):
        raise ValueError("cost_tol (>= 0) needs evaluate_mean=True (it watches the mean's cost)")
    if int(patience) < 1:
        raise ValueError(f"patience must be >= 1, got {patience}")
    history = OptimizationHistory()
    best_params = np.array(optimizer.mean, dtype=float)
    best_cost = math.inf
    evaluations = 0
    to_target: int | None = None

    def consider(totals: np.ndarray, thetas: np.ndarray) -> None:
        nonlocal best_cost, best_params
        finite = np.isfinite(totals)
        i = int(np.nanargmin(np.where(finite, totals, np.nan))) if finite.any() else 0
        if totals[i] < best_cost:
            best_cost, best_params = float(totals[i]), np.array(thetas[i], dtype=float)

    def evaluate_noise_free() -> float:
        nonlocal evaluations
        theta = np.array(optimizer.mean, dtype=float)[None]
        cost = float(optimizer.total(_evaluate(objective, model, theta).costs, theta)[0])
        evaluations += 1
        history.mean_costs.append(cost)
        consider(np.array([cost]), theta)
        return cost

    if evaluate_mean:
        evaluate_noise_free()
    stop = "iterations"
    iteration = 0
    per_generation = optimizer.popsize + (1 if evaluate_mean else 0)
    while n_iterations is None or iteration < n_iterations:
        if max_evaluations is not None and evaluations + per_generation > max_evaluations:
            stop = "evaluations"
            break
        candidates = optimizer.ask()
        step = float(optimizer.step_size)
        evaluation = _evaluate(objective, model, candidates)
        totals = optimizer.total(evaluation.costs, candidates)
        evaluations += candidates.shape[0]
        consider(totals, candidates)
        optimizer.tell(evaluation.costs)
        mean_cost = evaluate_noise_free() if evaluate_mean else None
        history.n_evaluations.append(evaluations)
        history.step_size.append(step)
        history.sample_costs.append(np.array(totals, dtype=float))
        if callback is not None:
            callback(
                Generation(iteration, candidates, evaluation, totals, step, mean_cost, evaluations)
            )
        iteration += 1
        if target is not None and best_cost <= target:
            to_target, stop = evaluations, "target"
            break
        if optimizer.converged():
            stop = "converged"
            break
        if cost_tol is not None and len(history.mean_costs) > patience:
            old = history.mean_costs[-1 - patience]
            if old - min(history.mean_costs[-patience:]) <= cost_tol * abs(old):
                stop = "cost_tol"
                break
    params = np.array(optimizer.mean, dtype=float)
    model.set_params(params)
    return OptimizationResult(
        params=params,
        best_params=best_params,
        best_cost=best_cost,
        n_iterations=iteration,
        n_evaluations=evaluations,
        stop=stop,
        evaluations_to_target=to_target,
        history=history,
    )


def _evaluate(objective: Objective, model: Any, thetas: np.ndarray) -> Evaluation:
    result = objective(model, thetas)
    if isinstance(result, Evaluation):
        return Evaluation(np.asarray(result.costs), result.rollout, result.terms)
    return Evaluation(np.asarray(result))


def _cost_vector(value: Any) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"cost must return a number or a 1-D array, got shape {arr.shape}")
    return arr


def _stack(rows: Sequence[np.ndarray]) -> np.ndarray:
    sizes = {row.size for row in rows}
    if len(sizes) != 1:
        raise ValueError(f"the costs of one population differ in length: {sorted(sizes)}")
    out = np.stack(rows)
    return out[:, 0] if out.shape[1] == 1 else out


def rollout_objective(
    cost: Callable[[Rollout], float | np.ndarray],
    dt: float,
    duration: float | None = None,
    tol: float | None = None,
) -> Objective:
    """An objective that sets each candidate's parameters and rolls the model out once.

    ``cost(rollout)`` returns a number, or an array of shape (K,) of immediate
    costs per time step (the terminal cost in the last entry); ``dt``,
    ``duration`` and ``tol`` are passed to ``model.rollout``
    (:mod:`hocil_learn.rollout`). The objective's costs of ``thetas`` (P,
    n_params) have shape (P,) or (P, K).
    """

    def objective(model: Any, thetas: np.ndarray) -> np.ndarray:
        rows = []
        for theta in np.atleast_2d(thetas):
            model.set_params(theta)
            rows.append(_cost_vector(cost(model.rollout(dt, duration, tol=tol))))
        return _stack(rows)

    return objective


def function_objective(
    f: Callable[[np.ndarray], float] | Callable[[np.ndarray], np.ndarray],
    vectorized: bool = False,
) -> Objective:
    """An objective of the parameters alone: ``f(theta) -> float``, or ``f(thetas) -> (P,)``.

    For benchmarks on plain functions (with
    :class:`hocil_learn.params.ParameterVector` as the model).
    """

    def objective(model: Any, thetas: np.ndarray) -> np.ndarray:
        if vectorized:
            return np.asarray(f(thetas), dtype=float).reshape(-1)
        return np.array([float(f(theta)) for theta in thetas])  # type: ignore[arg-type]

    return objective
