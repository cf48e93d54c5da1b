"""xNES (Algorithm 3): seeded convergence on standard functions and update invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from hocil_learn.optimize import OptimizationResult, function_objective, optimize
from hocil_learn.params import ParameterVector
from hocil_learn.xnes import XNES, default_learning_rates, expm_symmetric, rank_utilities


def sphere(x: np.ndarray) -> float:
    return float(x @ x)


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def _minimize(
    f, x0: np.ndarray, sigma0: float, budget: int, seed: int, **options
) -> OptimizationResult:
    """xNES on a plain function of the parameters, within ``budget`` evaluations."""
    vectorized = options.pop("vectorized", False)
    return optimize(
        ParameterVector(x0),
        XNES(x0, sigma0, np.random.default_rng(seed)),
        function_objective(f, vectorized),
        max_evaluations=budget,
        **options,
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_sphere_10d_reaches_target_within_budget(seed: int) -> None:
    # Measured 7.4k-7.9k evaluations over 5 seeds (tools/bench_xnes.py).
    res = _minimize(sphere, np.ones(10), 1.0, 10000, seed, target=1e-10)
    assert res.reached_target and res.evaluations_to_target is not None
    assert res.evaluations_to_target <= 10000 and res.stop == "target"
    assert res.best_cost <= 1e-10


def test_rosenbrock_10d_reaches_target_within_budget() -> None:
    # Measured 11.2k-12.3k evaluations over 5 seeds (tools/bench_xnes.py).
    res = _minimize(rosenbrock, np.zeros(10), 1.0, 16000, 0, target=1e-10)
    assert res.reached_target
    np.testing.assert_allclose(res.best_params, 1.0, atol=1e-4)


def test_vectorized_and_scalar_paths_agree() -> None:
    a = _minimize(sphere, np.ones(4), 0.5, 400, 3)
    b = _minimize(lambda X: np.sum(X * X, axis=1), np.ones(4), 0.5, 400, 3, vectorized=True)
    np.testing.assert_allclose(a.params, b.params)
    assert a.history.n_evaluations == b.history.n_evaluations
    assert a.stop == "evaluations" and a.n_evaluations == 400 - 400 % 8  # whole generations


def test_utilities_and_defaults() -> None:
    for n in (2, 5, 10, 50):
        u = rank_utilities(n)
        assert np.isclose(u.sum(), 0.0) and np.all(np.diff(u) <= 0)
    lam, eta_mu, eta_s, eta_b = default_learning_rates(10)
    assert lam == 10 and eta_mu == 1.0
    assert np.isclose(eta_s, (9 + 3 * np.log(10)) / (5 * 10 * np.sqrt(10))) and eta_b == eta_s


def test_update_keeps_det_B_one_and_is_invariant_to_cost_transform() -> None:
    o1 = XNES(np.zeros(3), 1.0, np.random.default_rng(0))
    o2 = XNES(np.zeros(3), 1.0, np.random.default_rng(0))
    for _ in range(20):
        X = o1.ask()
        o2.ask()
        c = np.sum((X - 1.0) ** 2, axis=1)
        o1.tell(c)
        o2.tell(np.exp(c) + 5.0)  # monotone transform: same ranks, same update
        assert np.isclose(abs(np.linalg.det(o1.B)), 1.0)
    np.testing.assert_allclose(o1.mean, o2.mean)
    np.testing.assert_allclose(o1.B, o2.B)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="sigma0"):
        XNES(np.zeros(2), 0.0, np.random.default_rng(0))
    with pytest.raises(TypeError, match="rng"):
        XNES(np.zeros(2), 1.0, None)  # type: ignore[arg-type]
    o = XNES(np.zeros(2), 1.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="needs the candidates"):
        o.tell(np.zeros(o.popsize))
    o.ask()
    with pytest.raises(ValueError, match="expected"):
        o.tell(np.zeros(3))


def test_expm_symmetric_matches_scipy() -> None:
    rng = np.random.default_rng(2)
    for scale in (1e-3, 0.05, 1.0, 5.0):
        A = rng.normal(scale=scale, size=(30, 30))
        A = A + A.T
        ref = scipy_expm(A)
        np.testing.assert_allclose(expm_symmetric(A), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(expm_symmetric(np.zeros((4, 4))), np.eye(4))
