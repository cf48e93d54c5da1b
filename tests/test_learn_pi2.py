"""PI² (Algorithm 2) on via-point tasks, and the via-RCM cost of Sec. 3.1.4."""

from __future__ import annotations

import numpy as np
import pytest

from hocil.trajectory import minimum_jerk
from hocil_learn.demos import Demonstration
from hocil_learn.dmp import EnhancedDMP
from hocil_learn.optimize import OptimizationResult, optimize, rollout_objective
from hocil_learn.pi2 import PI2, PI2Config, RCMCost, line_distance, path_distance, probabilities
from hocil_learn.rollout import Rollout

DT = 2e-3


def _model() -> EnhancedDMP:
    t = np.linspace(0.0, 1.0, 401)
    mj, _, _ = minimum_jerk(t)
    x = np.column_stack([mj, 0.2 * np.sin(np.pi * mj)])
    return EnhancedDMP(n_basis=15).fit(Demonstration(t, x))


def _via_cost(via: np.ndarray, k_via: int):
    def cost(rollout: Rollout) -> np.ndarray:
        x, xdd = rollout.x, rollout.xdd
        assert xdd is not None
        c = 1e-4 * np.sum(xdd**2, axis=1) * DT
        c[k_via] += 1e2 * float(np.sum((x[k_via] - via) ** 2))
        return c

    return cost


def _pi2(
    model: EnhancedDMP,
    cost,
    config: PI2Config,
    rng: np.random.Generator,
    n_iterations: int,
    activations: np.ndarray | None = None,
) -> OptimizationResult:
    """PI² on ``model`` with roll-outs of 1 s at DT, the noise-free cost evaluated."""
    optimizer = PI2(model.get_params(), config, rng, activations=activations)
    objective = rollout_objective(cost, DT, 1.0)
    return optimize(model, optimizer, objective, n_iterations=n_iterations, evaluate_mean=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pi2_lowers_the_cost_on_a_via_point_task(seed: int) -> None:
    model = _model()
    via = np.array([0.5, -0.1])  # 0.3 m below the demonstrated path at mid-motion
    cost = _via_cost(via, 250)
    activations = model.parameter_activations(DT, 1.0)
    config = PI2Config(n_rollouts=10, exploration_std=0.3, decay=0.95)
    result = _pi2(model, cost, config, np.random.default_rng(seed), 40, activations)
    assert result.costs.shape == (41,)
    assert result.sample_costs.shape == (40, 10)
    np.testing.assert_allclose(result.step_sizes, 0.95 ** np.arange(40))
    assert result.n_evaluations == 41 + 40 * 10 and result.stop == "iterations"
    assert result.costs[-1] < 0.1 * result.costs[0]
    assert result.best_cost <= result.costs.min() + 1e-12
    # The model holds the final parameters, and passes close to the via point.
    np.testing.assert_array_equal(model.get_params(), result.params)
    x = model.rollout(DT, 3.0).x
    assert np.linalg.norm(x[250] - via) < 0.05
    assert np.linalg.norm(x[-1] - np.array([1.0, 0.0])) < 1e-3  # still converges to the goal


def test_episodic_pi2_lowers_the_cost() -> None:
    model = _model()
    step_cost = _via_cost(np.array([0.5, -0.1]), 250)
    config = PI2Config(n_rollouts=10, exploration_std=0.3, decay=0.95)
    episodic = _pi2(
        model, lambda r: float(step_cost(r).sum()), config, np.random.default_rng(0), 40
    )
    assert episodic.costs[-1] < 0.2 * episodic.costs[0]


def test_pi2_is_reproducible_and_validates() -> None:
    cost = _via_cost(np.array([0.5, -0.1]), 250)
    config = PI2Config(n_rollouts=4, exploration_std=0.3)
    a = _pi2(_model(), cost, config, np.random.default_rng(7), 3)
    b = _pi2(_model(), cost, config, np.random.default_rng(7), 3)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.costs, b.costs)
    with pytest.raises(ValueError, match="n_rollouts"):
        PI2Config(n_rollouts=1)
    with pytest.raises(ValueError, match="decay"):
        PI2Config(decay=1.5)
    with pytest.raises(TypeError, match="Generator"):
        PI2(np.zeros(3), config, 3)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="activations must have shape"):
        _pi2(_model(), cost, config, rng, 3, np.ones((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        _pi2(_model(), lambda r: float("nan"), config, rng, 3)
    with pytest.raises(ValueError, match="needs the candidates"):
        PI2(np.zeros(3), config, rng).tell(np.zeros(4))


def test_probabilities_are_normalised_and_prefer_low_cost() -> None:
    rng = np.random.default_rng(3)
    costs = rng.uniform(0, 5, (10, 7))
    p = probabilities(costs, 10.0)
    np.testing.assert_allclose(p.sum(axis=0), 1.0)
    assert np.all(np.argmax(p, axis=0) == np.argmin(costs, axis=0))
    # Invariant to the scale and offset of the cost (the thesis' weights span 1e3 to 1e10).
    np.testing.assert_allclose(probabilities(1e8 * costs + 3.0, 10.0), p)
    np.testing.assert_allclose(probabilities(np.ones((4, 2))), 0.25)


def test_rcm_cost_terms() -> None:
    t = np.linspace(0, 1, 101)
    x = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    xdd = np.zeros_like(x)
    rcm = np.array([0.5, 0.1, 0.0])
    cost = RCMCost(rcm=rcm, eta1=1.0, eta2=1.0, eta3=10.0)
    c = cost(Rollout(t, x, x, xdd))
    assert c.shape == (101,)
    # On the start-goal line with zero acceleration only the RCM term remains,
    # charged once at the closest sample.
    assert np.count_nonzero(c) == 1 and c[50] == pytest.approx(10.0 * 0.1)
    assert path_distance(x, rcm) == pytest.approx(0.1)
    np.testing.assert_allclose(
        line_distance(np.array([[0.0, 1.0, 0.0]]), np.zeros(3), np.array([1.0, 0, 0])), 1.0
    )
