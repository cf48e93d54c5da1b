"""xNES (Algorithm 3): seeded convergence on standard functions and update invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from hocil_learn.xnes import (
    XNES,
    default_learning_rates,
    expm_symmetric,
    minimize_xnes,
    rank_utilities,
)


def sphere(x: np.ndarray) -> float:
    return float(x @ x)


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


@pytest.mark.parametrize("seed", [0, 1])
def test_sphere_10d_reaches_target_within_budget(seed: int) -> None:
    # Measured 7.4k-7.9k evaluations over 5 seeds (tools/bench_xnes.py).
    res = minimize_xnes(sphere, np.ones(10), 1.0, 10000, np.random.default_rng(seed), target=1e-10)
    assert res.reached_target and res.evals_to_target is not None
    assert res.evals_to_target <= 10000
    assert res.f_best <= 1e-10


def test_rosenbrock_10d_reaches_target_within_budget() -> None:
    # Measured 11.2k-12.3k evaluations over 5 seeds (tools/bench_xnes.py).
    res = minimize_xnes(
        rosenbrock, np.zeros(10), 1.0, 16000, np.random.default_rng(0), target=1e-10
    )
    assert res.reached_target
    np.testing.assert_allclose(res.x_best, 1.0, atol=1e-4)


def test_vectorized_and_scalar_paths_agree() -> None:
    a = minimize_xnes(sphere, np.ones(4), 0.5, 400, np.random.default_rng(3))
    b = minimize_xnes(
        lambda X: np.sum(X * X, axis=1),
        np.ones(4),
        0.5,
        400,
        np.random.default_rng(3),
        vectorized=True,
    )
    np.testing.assert_allclose(a.mean, b.mean)
    assert a.history.n_evals == b.history.n_evals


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
        X, S = o1.ask()
        _, S2 = o2.ask()
        c = np.sum((X - 1.0) ** 2, axis=1)
        o1.tell(S, c)
        o2.tell(S2, np.exp(c) + 5.0)  # monotone transform: same ranks, same update
        assert np.isclose(abs(np.linalg.det(o1.B)), 1.0)
    np.testing.assert_allclose(o1.mean, o2.mean)
    np.testing.assert_allclose(o1.B, o2.B)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="sigma0"):
        XNES(np.zeros(2), 0.0, np.random.default_rng(0))
    with pytest.raises(TypeError, match="rng"):
        XNES(np.zeros(2), 1.0, None)  # type: ignore[arg-type]
    o = XNES(np.zeros(2), 1.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="expected"):
        o.tell(np.zeros((3, 2)), np.zeros(3))


def test_expm_symmetric_matches_scipy() -> None:
    rng = np.random.default_rng(2)
    for scale in (1e-3, 0.05, 1.0, 5.0):
        A = rng.normal(scale=scale, size=(30, 30))
        A = A + A.T
        ref = scipy_expm(A)
        np.testing.assert_allclose(expm_symmetric(A), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(expm_symmetric(np.zeros((4, 4))), np.eye(4))
