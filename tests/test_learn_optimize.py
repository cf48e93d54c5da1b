"""One optimisation loop: PI² and xNES improve a DMP and a GMM dynamical system the same way."""

from __future__ import annotations

import numpy as np
import pytest

from hocil.trajectory import minimum_jerk
from hocil_learn.demos import Demonstration
from hocil_learn.dmp import EnhancedDMP
from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.optimize import (
    Evaluation,
    Generation,
    optimize,
    rollout_objective,
)
from hocil_learn.params import ParameterVector
from hocil_learn.pi2 import PI2, PI2Config
from hocil_learn.rollout import Rollout
from hocil_learn.xnes import XNES

VIA = np.array([0.5, -0.05])


def _demo() -> Demonstration:
    t = np.linspace(0.0, 1.0, 201)
    mj, _, _ = minimum_jerk(t)
    return Demonstration(t, np.column_stack([mj, 0.2 * np.sin(np.pi * mj)]))


def _via_cost(roll: Rollout) -> float:
    """How close the path passes the via point, m²."""
    return float(np.min(np.sum((roll.x - VIA) ** 2, axis=1)))


def _models() -> dict[str, object]:
    demo = _demo()
    return {
        "dmp": EnhancedDMP(n_basis=10).fit(demo),
        "ds": GMMDynamicalSystem(2, stable=True, rng=np.random.default_rng(0)).fit([demo]),
    }


def _optimizer(name: str, model, rng: np.random.Generator):
    """PI² or xNES with 8 roll-outs per generation, at the model's parameters."""
    x0 = model.get_params()
    ds = isinstance(model, GMMDynamicalSystem)
    scale = 0.3 if ds else 0.05  # Lambda_k, d_k are O(1-10); the DMP's weights O(0.1)
    if name == "pi2":
        return PI2(x0, PI2Config(n_rollouts=8, exploration_std=scale, decay=0.95), rng)
    return XNES(x0, scale, rng, popsize=8, shaper=model.stability_shaper() if ds else None)


@pytest.mark.parametrize("optimizer", ["pi2", "xnes"])
@pytest.mark.parametrize("kind", ["dmp", "ds"])
def test_either_optimizer_improves_either_model(kind: str, optimizer: str) -> None:
    model = _models()[kind]
    objective = rollout_objective(_via_cost, 0.02, 1.5, tol=1e-3)
    before = float(objective(model, model.get_params()[None])[0])
    opt = _optimizer(optimizer, model, np.random.default_rng(1))
    result = optimize(model, opt, objective, n_iterations=10, evaluate_mean=True)
    assert result.n_iterations == 10 and result.stop == "iterations"
    assert result.n_evaluations == 1 + 10 * (8 + 1)
    assert result.costs.shape == (11,) and result.costs[0] == pytest.approx(before)
    assert result.sample_costs.shape == (10, 8)
    assert result.best_cost <= min(result.costs.min(), result.sample_costs.min())
    # Measured: 0.047-0.058 m^2 before, 1e-5 to 0.016 m^2 after.
    assert result.best_cost < 0.5 * before
    np.testing.assert_array_equal(model.get_params(), result.params)
    if kind == "ds" and optimizer == "xnes":  # the shaped noise keeps Eq. (4.40)
        assert model.check_stability().ok


def test_the_loop_contract() -> None:
    """Reproducible, continues the same search, stops as asked, reports every generation."""

    def run(seed: int, **options):
        model = ParameterVector(np.ones(3))
        opt = XNES(model.get_params(), 0.5, np.random.default_rng(seed), popsize=6)
        seen: list[Generation] = []

        def objective(m, thetas):
            return Evaluation(np.sum(thetas**2, axis=1), rollout=thetas.shape)

        result = optimize(model, opt, objective, callback=seen.append, **options)
        return model, opt, result, seen

    _, _, a, seen = run(3, n_iterations=5)
    _, _, b, _ = run(3, n_iterations=5)
    np.testing.assert_array_equal(a.params, b.params)
    assert [g.iteration for g in seen] == [0, 1, 2, 3, 4]
    assert seen[0].evaluation.rollout == (6, 3) and seen[-1].n_evaluations == 30
    # Two calls on the same optimiser continue one search: 3 + 2 generations = 5.
    model, opt, first, _ = run(3, n_iterations=3)
    second = optimize(model, opt, lambda m, thetas: np.sum(thetas**2, axis=1), n_iterations=2)
    np.testing.assert_array_equal(second.params, a.params)
    assert first.n_iterations + second.n_iterations == a.n_iterations
    # Whole generations within the budget; a target ends the search early.
    _, _, c, _ = run(3, max_evaluations=20)
    assert c.stop == "evaluations" and c.n_evaluations == 18
    _, _, d, _ = run(3, max_evaluations=10000, target=1e-6)
    assert d.stop == "target" and d.reached_target and d.best_cost <= 1e-6
    assert d.evaluations_to_target == d.n_evaluations
    with pytest.raises(ValueError, match="n_iterations or max_evaluations"):
        run(3)
    with pytest.raises(ValueError, match="evaluate_mean"):
        run(3, n_iterations=2, cost_tol=1e-3)
