"""PI² (Algorithm 2) on via-point tasks, and the via-RCM cost of Sec. 3.1.4."""

from __future__ import annotations

import numpy as np
import pytest

from hocil.trajectory import minimum_jerk
from hocil_learn.demos import Demonstration
from hocil_learn.dmp import EnhancedDMP
from hocil_learn.pi2 import PI2Config, RCMCost, line_distance, path_distance, pi2, probabilities

DT = 2e-3


def _model() -> EnhancedDMP:
    t = np.linspace(0.0, 1.0, 401)
    mj, _, _ = minimum_jerk(t)
    x = np.column_stack([mj, 0.2 * np.sin(np.pi * mj)])
    return EnhancedDMP(n_basis=15).fit(Demonstration(t, x))


def _rollout(model: EnhancedDMP) -> tuple[np.ndarray, ...]:
    return model.rollout(DT, duration=1.0)


def _via_cost(via: np.ndarray, k_via: int):
    def cost(rollout: tuple[np.ndarray, ...]) -> np.ndarray:
        _, x, _, xdd = rollout
        c = 1e-4 * np.sum(xdd**2, axis=1) * DT
        c[k_via] += 1e2 * float(np.sum((x[k_via] - via) ** 2))
        return c

    return cost


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pi2_lowers_the_cost_on_a_via_point_task(seed: int) -> None:
    model = _model()
    via = np.array([0.5, -0.1])  # 0.3 m below the demonstrated path at mid-motion
    cost = _via_cost(via, 250)
    activations = model.parameter_activations(DT, duration=1.0)
    config = PI2Config(n_iterations=40, n_rollouts=10, exploration_std=0.3, decay=0.95)
    result = pi2(model, cost, _rollout, config, np.random.default_rng(seed), activations)
    assert result.costs.shape == (41,)
    assert result.rollout_costs.shape == (40, 10)
    assert result.costs[-1] < 0.1 * result.costs[0]
    assert result.best_cost <= result.costs.min() + 1e-12
    # The model holds the final parameters, and passes close to the via point.
    np.testing.assert_array_equal(model.get_params(), result.params)
    _, x, _, _ = model.rollout(DT, duration=3.0)
    assert np.linalg.norm(x[250] - via) < 0.05
    assert np.linalg.norm(x[-1] - np.array([1.0, 0.0])) < 1e-3  # still converges to the goal


def test_episodic_pi2_lowers_the_cost() -> None:
    model = _model()
    step_cost = _via_cost(np.array([0.5, -0.1]), 250)
    config = PI2Config(n_iterations=40, n_rollouts=10, exploration_std=0.3, decay=0.95)
    result = pi2(
        model,
        lambda r: float(step_cost(r).sum()),
        _rollout,
        config,
        np.random.default_rng(0),
    )
    assert result.costs[-1] < 0.2 * result.costs[0]


def test_pi2_is_reproducible_and_validates() -> None:
    cost = _via_cost(np.array([0.5, -0.1]), 250)
    config = PI2Config(n_iterations=3, n_rollouts=4, exploration_std=0.3)
    a = pi2(_model(), cost, _rollout, config, np.random.default_rng(7))
    b = pi2(_model(), cost, _rollout, config, np.random.default_rng(7))
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.costs, b.costs)
    with pytest.raises(ValueError, match="n_rollouts"):
        PI2Config(n_rollouts=1)
    with pytest.raises(ValueError, match="decay"):
        PI2Config(decay=1.5)
    with pytest.raises(TypeError, match="Generator"):
        pi2(_model(), cost, _rollout, config, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="activations must have shape"):
        pi2(_model(), cost, _rollout, config, np.random.default_rng(0), np.ones((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        pi2(_model(), lambda r: float("nan"), _rollout, config, np.random.default_rng(0))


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
    c = cost((t, x, x, xdd))
    assert c.shape == (101,)
    # On the start-goal line with zero acceleration only the RCM term remains,
    # charged once at the closest sample.
    assert np.count_nonzero(c) == 1 and c[50] == pytest.approx(10.0 * 0.1)
    assert path_distance(x, rcm) == pytest.approx(0.1)
    np.testing.assert_allclose(
        line_distance(np.array([[0.0, 1.0, 0.0]]), np.zeros(3), np.array([1.0, 0, 0])), 1.0
    )
