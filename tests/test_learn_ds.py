"""Stable GMM dynamical system (Theorem 3, Eqs. 4.40-4.43): seeded property tests."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import rosen as scipy_rosen
from scipy.optimize import rosen_der as scipy_rosen_der

import hocil_learn.ds as ds_module
from hocil.errors import UnstableModelError
from hocil_learn.ds import GMMDynamicalSystem, _bfgs, project_stable, stable_matrix
from hocil_learn.gmm import GaussianMixture
from hocil_learn.policy import DSPolicy, PolicyRollout
from hocil_learn.tasks import BucketTask
from hocil_learn.xnes import StableDSNoiseShaper


def _spiral_demos(rng: np.random.Generator, n: int = 4) -> list[tuple[np.ndarray, np.ndarray]]:
    # Curved 2-D motions towards (1, -1) that a single linear system cannot fit.
    t = np.linspace(0.0, 3.0, 150)
    demos = []
    for _ in range(n):
        r0 = 1.0 + 0.1 * rng.standard_normal()
        ang = 2.5 * (1 - t / 3.0) ** 2 + 0.1 * rng.standard_normal()
        rad = r0 * (1 - t / 3.0)
        x = np.column_stack([1.0 + rad * np.cos(ang), -1.0 + rad * np.sin(ang)])
        demos.append((t, x))
    return demos


@pytest.fixture(scope="module")
def fitted() -> tuple[GMMDynamicalSystem, GMMDynamicalSystem]:
    rng = np.random.default_rng(0)
    demos = _spiral_demos(rng)
    stable = GMMDynamicalSystem(4, stable=True, rng=np.random.default_rng(1)).fit(demos)
    plain = GMMDynamicalSystem(4, stable=False, rng=np.random.default_rng(1)).fit(demos)
    return stable, plain


@pytest.fixture(scope="module")
def stable(fitted: tuple[GMMDynamicalSystem, GMMDynamicalSystem]) -> GMMDynamicalSystem:
    return fitted[0]


def test_fitted_model_satisfies_eq_4_40(stable: GMMDynamicalSystem) -> None:
    rep = stable.check_stability(raise_on_failure=True)
    assert rep.ok
    sym = 0.5 * (stable.A_ + np.swapaxes(stable.A_, 1, 2))
    assert np.all(np.linalg.eigvalsh(sym) <= -stable.stability_margin * (1 - 1e-9))
    np.testing.assert_allclose(stable.velocity(stable.attractor_), 0.0, atol=1e-12)


def test_lyapunov_derivative_is_negative_everywhere(stable: GMMDynamicalSystem) -> None:
    x = stable.attractor_ + np.random.default_rng(5).uniform(-20.0, 20.0, size=(5000, 2))
    vdot = np.sum((x - stable.attractor_) * stable.velocity(x), axis=1)  # dV/dt, Eq. (4.41)
    assert np.all(vdot < 0.0)


def test_rollouts_converge_from_random_starts(stable: GMMDynamicalSystem) -> None:
    ds = stable
    starts = ds.attractor_ + np.random.default_rng(11).uniform(-3.0, 3.0, size=(200, 2))
    # Worst case contraction is the margin (0.1 1/s): 150 s shrink 3 -> 1e-6.
    roll = ds.rollout_batch(starts, 0.02, 150.0, tol=1e-2)
    x = roll.x
    assert roll.settled and roll.arrived.all()
    assert np.all(np.linalg.norm(x[-1] - ds.goal, axis=1) < 1e-2)
    # Distances to the goal never increase along a roll-out (Lyapunov function).
    dist = np.linalg.norm(x - ds.goal, axis=2)
    assert np.all(np.diff(dist, axis=0) <= 1e-12)


def test_translated_goal_keeps_convergence(stable: GMMDynamicalSystem) -> None:
    ds = stable
    goal = np.array([3.0, 2.0])
    ds.configure(start=np.array([0.0, 0.0]), goal=goal)
    try:
        roll = ds.rollout(0.02, 150.0, tol=1e-2)
        assert roll.settled and roll.xdd is None
        assert np.linalg.norm(roll.x[-1] - goal) < 1e-2
        assert roll.x.shape == roll.xd.shape and roll.t.shape == (roll.x.shape[0],)
    finally:
        ds.configure(goal=ds.attractor_)


def test_stable_fit_is_close_to_the_demonstrations(
    fitted: tuple[GMMDynamicalSystem, GMMDynamicalSystem],
) -> None:
    ds, plain = fitted
    # The constraint costs accuracy but not an order of magnitude on this data.
    assert ds.fit_info_.mse_final < 10 * plain.fit_info_.mse_final + 1e-3


def test_unconstrained_model_is_flagged(
    fitted: tuple[GMMDynamicalSystem, GMMDynamicalSystem],
) -> None:
    _, plain = fitted
    rep = plain.check_stability()
    # GMR (Eqs. 4.7-4.8) does not impose d_k = -Lambda_k x*.
    assert not rep.attractor_ok
    with pytest.raises(UnstableModelError, match="VIOLATED"):
        plain.check_stability(raise_on_failure=True)


def test_parametric_roundtrip_and_violation(stable: GMMDynamicalSystem) -> None:
    ds = stable
    theta = ds.get_params()
    assert theta.shape == (ds.n_params,) == (4 * (4 + 2),)
    ds.set_params(theta)
    np.testing.assert_array_equal(ds.get_params(), theta)
    bad = theta.copy()
    bad[0] = 50.0  # Lambda_0[0, 0] > 0: symmetric part no longer negative definite
    ds.set_params(bad)
    try:
        assert not ds.check_stability().negative_definite
    finally:
        ds.set_params(theta)
    with pytest.raises(ValueError, match="shape"):
        ds.set_params(theta[:-1])


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(2)
    ds = GMMDynamicalSystem(3, stable=True, rng=rng, max_iter=1)
    demos = _spiral_demos(rng, 2)
    ds.fit(demos)
    Y = rng.normal(size=(60, 2))
    V = rng.normal(size=(60, 2))
    p = rng.normal(scale=0.3, size=3 * (1 + 2 + 3 + 3 + 1))
    _, g = ds._objective(p, Y, V)
    eye = np.eye(p.size)
    fd = np.array(
        [
            (ds._objective(p + 1e-6 * e, Y, V)[0] - ds._objective(p - 1e-6 * e, Y, V)[0]) / 2e-6
            for e in eye
        ]
    )
    np.testing.assert_allclose(g, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_stable_matrix_property() -> None:
    rng = np.random.default_rng(4)
    L = rng.normal(scale=3.0, size=(100, 3, 3))
    S = rng.normal(scale=3.0, size=(100, 3, 3))
    A = stable_matrix(L, S, 1e-3)
    assert np.all(np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, 1, 2))) <= -1e-3 + 1e-12)


def test_shaped_noise_keeps_stability(stable: GMMDynamicalSystem) -> None:
    ds = stable
    policy = DSPolicy(ds)
    shaper = policy.stability_shaper()
    assert isinstance(shaper, StableDSNoiseShaper)
    theta = policy.get_params()
    assert shaper.is_stable(theta)
    rng = np.random.default_rng(9)
    Z = shaper.shape_samples(theta, 5.0 * rng.standard_normal((200, theta.size)))
    assert all(shaper.is_stable(theta + z) for z in Z)
    # The raw noise would have broken Eq. (4.40) for most samples.
    raw = 5.0 * rng.standard_normal((200, theta.size))
    assert sum(shaper.is_stable(theta + z) for z in raw) < 100
    # Policy features reproduce the DS velocity (Eqs. 4.9-4.11 with f = 0).
    x = ds.attractor_ + rng.normal(size=(7, 2))
    np.testing.assert_allclose(policy.features(x) @ theta, ds.velocity(x), atol=1e-10)
    np.testing.assert_allclose(policy.velocity(x), ds.velocity(x), atol=1e-10)


def test_bad_demos_errors() -> None:
    rng = np.random.default_rng(0)
    ds = GMMDynamicalSystem(2, rng=rng)
    t = np.linspace(0, 1, 20)
    with pytest.raises(ValueError, match="non-empty"):
        ds.fit([])
    with pytest.raises(ValueError, match="at least 2 samples"):
        ds.fit([(t[:1], np.zeros((1, 2)))])
    with pytest.raises(ValueError, match="finite"):
        ds.fit([(t, np.full((20, 2), np.nan))])
    with pytest.raises(ValueError, match="strictly increasing"):
        ds.fit([(t[::-1], np.zeros((20, 2)))])
    with pytest.raises(ValueError, match="dimension"):
        ds.fit([(t, np.zeros((20, 2))), (t, np.zeros((20, 3)))])
    with pytest.raises(TypeError, match="rng"):
        GMMDynamicalSystem(2)
    with pytest.raises(RuntimeError, match="not fitted"):
        ds.velocity(np.zeros(2))


class _PerturbedMixture(GaussianMixture):
    """EM whose means and covariances are multiplied by (1 + 1e-12 N(0, 1)) (seeded)."""

    seed = 1

    def fit(self, X: np.ndarray) -> _PerturbedMixture:  # type: ignore[override]
        super().fit(X)
        r = np.random.default_rng(self.seed)
        self.means_ = self.means_ * (1.0 + 1e-12 * r.standard_normal(self.means_.shape))
        c = self.covariances_ * (1.0 + 1e-12 * r.standard_normal(self.covariances_.shape))
        self.covariances_ = 0.5 * (c + np.swapaxes(c, 1, 2))
        return self


def test_fit_converges_and_ignores_em_rounding(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bucket task (seed 0) whose 400-iteration fit moved from 0.0017 to 0.0086 m^2/s^2."""

    def fit() -> GMMDynamicalSystem:
        rng = np.random.default_rng(0)
        return GMMDynamicalSystem(4, stable=True, rng=rng).fit(BucketTask().demos(rng))

    ref = fit()
    assert ref.fit_info_.success, ref.fit_info_.message
    assert ref.fit_info_.grad_norm_final <= ref.gtol * ref.fit_info_.grad_norm_initial
    # The joint stage improves on the stable fit of the EM mixture (measured 0.0090 -> 0.0023).
    assert ref.fit_info_.mse_final < 0.5 * ref.fit_info_.mse_projected
    monkeypatch.setattr(ds_module, "GaussianMixture", _PerturbedMixture)
    other = fit()
    assert other.fit_info_.success
    # Measured: 9e-7 relative (the stopping tolerance), |dLambda| 3e-5 1/s.
    assert abs(other.fit_info_.mse_final / ref.fit_info_.mse_final - 1.0) < 1e-5
    np.testing.assert_allclose(other.A_, ref.A_, atol=1e-3)


def test_first_stage_is_the_constrained_optimum() -> None:
    """Eq. (4.43) over Lambda for a fixed mixture: a fixed point of the projected gradient."""
    rng = np.random.default_rng(3)
    ds = GMMDynamicalSystem(3, stable=True, rng=rng, max_iter=1).fit(_spiral_demos(rng, 2))
    Y = rng.normal(size=(300, 2))
    V = rng.normal(size=(300, 2)) + Y @ np.array([[-1.0, 2.0], [0.5, 0.3]])
    w = rng.dirichlet(np.ones(3), size=300)
    A, n_iter = ds._fit_fixed_mixture(Y, V, w, rng.normal(size=(3, 2, 2)))
    assert n_iter < 50000
    eps = ds.stability_margin
    sym_eig = np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, 1, 2)))
    assert np.all(sym_eig <= -eps + 1e-12)

    def objective(B: np.ndarray) -> float:
        f = np.einsum("nk,kij,nj->ni", w, B, Y)
        return 0.5 * float(np.mean(np.sum((f - V) ** 2, axis=1))) + ds.ridge * float(np.sum(B * B))

    # Optimality of a convex problem: no feasible point is better.
    best = objective(A)
    for _ in range(200):
        B = project_stable(A + rng.normal(scale=0.3, size=A.shape), eps)
        assert objective(B) >= best - 1e-12
    # Every step towards a random feasible point increases the objective.
    B = project_stable(rng.normal(size=A.shape), eps)
    assert objective(A + 1e-4 * (B - A)) >= best - 1e-14


def test_project_stable_is_the_nearest_stable_matrix() -> None:
    rng = np.random.default_rng(6)
    A = rng.normal(scale=2.0, size=(50, 3, 3))
    P = project_stable(A, 0.1)
    assert np.all(np.linalg.eigvalsh(0.5 * (P + np.swapaxes(P, 1, 2))) <= -0.1 + 1e-12)
    np.testing.assert_allclose(project_stable(P, 0.1), P, atol=1e-12)  # idempotent
    np.testing.assert_allclose(P - np.swapaxes(P, 1, 2), A - np.swapaxes(A, 1, 2), atol=1e-12)
    for _ in range(20):  # no stable matrix is nearer
        Q = stable_matrix(rng.normal(size=A.shape), rng.normal(size=A.shape), 0.1)
        assert np.all(
            np.linalg.norm(A - P, axis=(1, 2)) <= np.linalg.norm(A - Q, axis=(1, 2)) + 1e-12
        )


def test_bfgs_reaches_the_rosenbrock_minimum() -> None:
    def rosen(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(scipy_rosen(x)), scipy_rosen_der(x)

    res = _bfgs(rosen, np.zeros(10), 1e-8, 2000)
    assert res.success and res.nit < 200  # scipy's BFGS: 63 iterations
    np.testing.assert_allclose(res.x, 1.0, atol=1e-6)


@pytest.mark.parametrize("chunk", [1, 7, 32])
def test_chunked_rollout_equals_stepwise_checks(chunk: int) -> None:
    """DSPolicy.rollout checks stops and settling per chunk; the result is that of every step."""
    rng = np.random.default_rng(0)
    task = BucketTask()
    ds = GMMDynamicalSystem(3, stable=True, rng=rng).fit(task.demos(rng, 3))
    policy = DSPolicy(ds, n_extra=1, extra_init=5.0)
    theta = policy.get_params()
    shaper = policy.stability_shaper()
    X = theta + shaper.shape_samples(theta, 0.3 * rng.standard_normal((8, theta.size)))
    ref = _stepwise_rollout(policy, X, task.start, task.dt, 400, task.stop, 0.05)
    roll = policy.rollout(X, task.start, task.dt, 4.0, stop=task.stop, tol=0.05, chunk=chunk)
    assert 0 < (~ref.alive[-1]).sum() < 8  # some roll-outs stopped at the wall, some not
    assert roll.t.size == ref.t.size
    np.testing.assert_array_equal(roll.alive, ref.alive)
    for name in ("x", "xd", "extra"):
        np.testing.assert_allclose(getattr(roll, name), getattr(ref, name), atol=1e-12)


def _stepwise_rollout(
    policy: DSPolicy,
    thetas: np.ndarray,
    start: np.ndarray,
    dt: float,
    n_steps: int,
    stop: Any,
    settle_tol: float,
) -> PolicyRollout:
    """Reference: explicit Euler with the stop and settling tests after every step."""
    P = thetas.shape[0]
    x = np.repeat(start[None], P, axis=0)
    alive = np.ones(P, dtype=bool)
    xs, vs, es, al = [], [], [], []
    for step in range(n_steps + 1):
        out = policy.outputs(x, thetas)
        v = np.where(alive[:, None], out[:, : policy.d], 0.0)
        xs.append(x)
        vs.append(v)
        es.append(out[:, policy.d :])
        al.append(alive.copy())
        if step == n_steps:
            break
        if np.all(~alive | (np.linalg.norm(x - policy.goal, axis=1) < settle_tol)):
            break
        x_new = x + dt * v
        hit = np.asarray(stop(x, x_new), dtype=bool) & alive
        alive &= ~hit
        x = np.where(hit[:, None], x, x_new)
    return PolicyRollout(
        np.arange(len(xs)) * dt, np.array(xs), np.array(vs), extra=np.array(es), alive=np.array(al)
    )
