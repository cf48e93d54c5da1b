"""GMM (Eqs. 3.3-3.6) and GMR (Eqs. 3.7-3.10): seeded property tests."""

from __future__ import annotations

import numpy as np
import pytest

from hocil_learn.gmm import GaussianMixture, gmr, kmeans_plusplus


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gmr_recovers_linear_gaussian_model(seed: int) -> None:
    # y = W x + c + e, x ~ N(m, S), e ~ N(0, Q): the joint is Gaussian, so a
    # 1-component GMR must return W x + c and covariance Q.
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(2, 3))
    c = rng.normal(size=2)
    Lq = np.tril(rng.normal(size=(2, 2))) * 0.3 + 0.2 * np.eye(2)
    Q = Lq @ Lq.T
    x = rng.normal(size=(20000, 3)) @ np.diag([1.0, 2.0, 0.5]) + 1.0
    y = x @ W.T + c + rng.normal(size=(20000, 2)) @ Lq.T
    gmm = GaussianMixture(1, rng=rng).fit(np.hstack([x, y]))
    xq = rng.normal(size=(50, 3))
    mean, cov = gmr(gmm, [0, 1, 2], [3, 4], xq)
    assert mean.shape == (50, 2) and cov.shape == (50, 2, 2)
    np.testing.assert_allclose(mean, xq @ W.T + c, atol=0.05)
    np.testing.assert_allclose(cov, np.broadcast_to(Q, cov.shape), atol=0.02)
    # Both covariance options agree for one component (h_k = 1).
    _, cov_thesis = gmr(gmm, [0, 1, 2], [3, 4], xq, covariance="thesis")
    np.testing.assert_allclose(cov_thesis, cov, atol=1e-12)


def test_gmr_mixture_covariance_is_psd_and_matches_sampling() -> None:
    rng = np.random.default_rng(3)
    gmm = GaussianMixture.from_parameters(
        np.array([0.3, 0.7]),
        np.array([[0.0, 0.0], [1.0, 3.0]]),
        np.array([[[1.0, 0.5], [0.5, 1.0]], [[1.0, -0.3], [-0.3, 0.5]]]),
        rng=rng,
    )
    mean, cov = gmr(gmm, [0], [1], np.array([0.5]))
    # Monte Carlo estimate of p(y | x = 0.5) by rejection from the joint.
    X, _ = gmm.sample(400000)
    sel = X[np.abs(X[:, 0] - 0.5) < 0.01, 1]
    assert abs(sel.mean() - mean[0, 0]) < 0.05
    assert abs(sel.var() - cov[0, 0, 0]) < 0.1
    assert np.all(np.linalg.eigvalsh(cov) > 0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_em_log_likelihood_is_monotone(seed: int) -> None:
    rng = np.random.default_rng(seed)
    centers = rng.normal(scale=4.0, size=(4, 3))
    X = np.concatenate([c + rng.normal(size=(300, 3)) for c in centers])
    gmm = GaussianMixture(4, reg_covar=1e-10, tol=1e-8, max_iter=200, rng=rng).fit(X)
    h = gmm.log_likelihood_history_
    assert h.size == gmm.n_iter_ + 1
    assert np.all(np.diff(h) >= -1e-10 * np.abs(h[:-1]).max())
    assert gmm.converged_
    np.testing.assert_allclose(gmm.weights_.sum(), 1.0)
    np.testing.assert_allclose(gmm.score(X), gmm.log_likelihood_, rtol=1e-9)
    np.testing.assert_allclose(gmm.predict_proba(X).sum(axis=1), 1.0)


def test_em_recovers_separated_clusters() -> None:
    rng = np.random.default_rng(7)
    centers = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    X = np.concatenate([c + rng.normal(size=(500, 2)) for c in centers])
    gmm = GaussianMixture(3, rng=rng).fit(X)
    order = np.argsort(gmm.means_[:, 0] + 2 * gmm.means_[:, 1])
    np.testing.assert_allclose(gmm.means_[order], centers, atol=0.2)
    np.testing.assert_allclose(gmm.weights_, 1 / 3, atol=0.02)


def test_far_points_do_not_underflow() -> None:
    rng = np.random.default_rng(0)
    gmm = GaussianMixture(2, rng=rng).fit(rng.normal(size=(200, 2)))
    p = gmm.predict_proba(np.array([[1e4, -1e4]]))
    assert np.all(np.isfinite(p)) and np.isclose(p.sum(), 1.0)
    mean, cov = gmr(gmm, [0], [1], np.array([[1e4]]))
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))


def test_kmeans_plusplus_returns_all_clusters() -> None:
    rng = np.random.default_rng(0)
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 5, axis=0)
    centers, labels = kmeans_plusplus(X, 3, rng)
    assert centers.shape == (3, 2) and labels.shape == (10,)


def test_bad_input_errors() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="rng"):
        GaussianMixture(2)
    with pytest.raises(ValueError, match="n_components"):
        GaussianMixture(0, rng=rng)
    with pytest.raises(ValueError, match="reg_covar"):
        GaussianMixture(2, reg_covar=-1.0, rng=rng)
    g = GaussianMixture(3, rng=rng)
    with pytest.raises(ValueError, match="2-D"):
        g.fit(np.zeros(10))
    with pytest.raises(ValueError, match="non-finite"):
        g.fit(np.array([[0.0, np.nan], [1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(ValueError, match="fewer than n_components"):
        g.fit(np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match="not fitted"):
        g.score_samples(np.zeros((1, 2)))
    g.fit(rng.normal(size=(50, 2)))
    with pytest.raises(ValueError, match="columns"):
        g.predict_proba(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="overlap"):
        gmr(g, [0], [0], np.zeros((1, 1)))
    with pytest.raises(ValueError, match="out of range"):
        gmr(g, [0], [5], np.zeros((1, 1)))
    with pytest.raises(ValueError, match="covariance"):
        gmr(g, [0], [1], np.zeros((1, 1)), covariance="bogus")  # type: ignore[arg-type]
