"""DMPs (classic, enhanced, GMM-based), obstacle coupling and demonstration files.

Property tests draw their cases from seeded generators, so every failure is
reproducible; the bounds are stated where they are used.
"""

from __future__ import annotations

import numpy as np
import pytest

from hocil.errors import DemonstrationError
from hocil.trajectory import minimum_jerk
from hocil_learn.demos import (
    Demonstration,
    demos_from_trajectory,
    load_demonstrations,
    save_demonstrations,
)
from hocil_learn.dmp import (
    DMP,
    GMMDMP,
    EnhancedDMP,
    ObstacleCoupling,
    min_clearance,
    reproduction_rms,
)
from hocil_learn.params import Parametric


def _curve(
    rng: np.random.Generator, d: int = 3, duration: float = 2.0, k: int = 501
) -> Demonstration:
    """A smooth random point-to-point motion of about 1 m: minimum jerk plus sine bumps."""
    t = np.linspace(0.0, duration, k)
    u = t / duration
    mj, _, _ = minimum_jerk(u)
    start = rng.uniform(-0.5, 0.5, d)
    delta = rng.uniform(0.3, 1.0, d) * rng.choice([-1.0, 1.0], d)
    bumps = rng.uniform(-0.3, 0.3, (2, d))
    x = (
        start
        + np.outer(mj, delta)
        + np.outer(np.sin(np.pi * mj), bumps[0])
        + np.outer(np.sin(2 * np.pi * mj), bumps[1])
    )
    return Demonstration(t, x, name="curve")


MODELS = {
    "dmp": lambda: DMP(),
    "enhanced": lambda: EnhancedDMP(),
    "gmm": lambda: GMMDMP(n_components=10, rng=np.random.default_rng(5)),
}


@pytest.mark.parametrize("kind", sorted(MODELS))
def test_reproduces_demonstration(kind: str) -> None:
    # RMS bounds on motions of ~1 m with 50 kernels. Measured on these cases:
    # DMP and enhanced DMP 0.8-1.6 mm; the GMM-based DMP 1.8-5.5 mm (its GMR
    # attractor with K = 10 components misses a single demonstration by a few
    # mm and the forcing term cannot fully correct it where the phase is small).
    bound = {"dmp": 3e-3, "enhanced": 3e-3, "gmm": 8e-3}[kind]
    rng = np.random.default_rng(11)
    for _ in range(5):
        demo = _curve(rng)
        model = MODELS[kind]().fit(demo)
        assert reproduction_rms(model, demo) < bound


@pytest.mark.parametrize("kind", sorted(MODELS))
def test_converges_to_new_goal(kind: str) -> None:
    rng = np.random.default_rng(12)
    demo = _curve(rng)
    model = MODELS[kind]().fit(demo)
    for _ in range(5):
        start = demo.x[0] + rng.normal(0, 0.1, 3)
        goal = demo.x[-1] + rng.normal(0, 0.3, 3)
        model.configure(start=start, goal=goal)
        roll = model.rollout(1e-3, 4 * model.tau)
        x, xd = roll.x, roll.xd
        np.testing.assert_allclose(x[0], start, atol=1e-12)
        assert np.linalg.norm(x[-1] - goal) < 1e-3
        assert np.linalg.norm(xd[-1]) < 1e-2


def test_rollout_shapes_and_grid() -> None:
    model = EnhancedDMP(n_basis=20).fit(_curve(np.random.default_rng(1), d=2))
    roll = model.rollout(0.01, 10.0)
    t, x, xd, xdd = roll.t, roll.x, roll.xd, roll.xdd
    assert xdd is not None and not roll.settled
    assert t.shape == (1001,) and x.shape == xd.shape == xdd.shape == (1001, 2)
    np.testing.assert_allclose(t, np.arange(1001) * 0.01)
    assert model.rollout(0.01).duration == pytest.approx(model.tau)  # default: tau
    # tol ends the roll-out at the first sample that close to the goal.
    stopped = model.rollout(0.01, 10.0, tol=1e-2)
    k = stopped.t.shape[0]
    assert stopped.settled and k < 1001
    np.testing.assert_array_equal(stopped.x, x[:k])
    dist = np.linalg.norm(x[:k] - model.goal, axis=1)
    assert dist[-1] < 1e-2 <= dist[:-1].min()
    with pytest.raises(ValueError, match="dt"):
        model.rollout(-1.0)
    with pytest.raises(ValueError, match="tol"):
        model.rollout(0.01, tol=0.0)
    with pytest.raises(ValueError, match=r"goal must have shape \(2,\)"):
        model.configure(goal=np.zeros(3))


def test_state_consistency_and_loop_equivalence() -> None:
    """The filter path equals the stepped path, and x, xd, xdd are mutually consistent."""
    model = DMP().fit(_curve(np.random.default_rng(2)))
    dt = 1e-3
    filtered = model.rollout(dt, 3.0)
    model.configure(coupling=lambda p, v: np.zeros(3))
    stepped = model.rollout(dt, 3.0)
    model.coupling = None
    x, xd, xdd = filtered.x, filtered.xd, filtered.xdd
    x2, xd2, xdd2 = stepped.x, stepped.xd, stepped.xdd
    assert xdd is not None and xdd2 is not None
    np.testing.assert_allclose(x2, x, atol=1e-9)
    np.testing.assert_allclose(xd2, xd, atol=1e-9)
    np.testing.assert_allclose(xdd2, xdd, atol=1e-9)
    # Trapezoidal consistency of the exact ZOH integration: O(dt^2) per step.
    np.testing.assert_allclose(np.diff(x, axis=0), 0.5 * dt * (xd[1:] + xd[:-1]), atol=1e-6)
    np.testing.assert_allclose(np.diff(xd, axis=0), 0.5 * dt * (xdd[1:] + xdd[:-1]), atol=1e-4)


def test_enhanced_goal_change_has_no_overshoot() -> None:
    """Eq. (3.23): changing the goal adds a critically damped, monotone, bounded transition.

    The difference between roll-outs for goals g' and g obeys
    ``tau^2 e'' = -K_p e - K_d tau e' + K_p (g' - g)(1 - s)``, a critically
    damped system driven by a ramp: each coordinate moves monotonically from
    0 to ``g' - g`` and never beyond. The classic DMP has no such guarantee.
    """
    rng = np.random.default_rng(3)
    demo = _curve(rng)
    model = EnhancedDMP().fit(demo)
    reference = model.rollout(1e-3, 3 * model.tau)
    base, base_acc = reference.x, reference.xdd
    assert base_acc is not None
    for _ in range(10):
        shift = rng.normal(0, 0.5, 3)
        model.configure(goal=demo.x[-1] + shift)
        roll = model.rollout(1e-3, 3 * model.tau)
        x, acc = roll.x, roll.xdd
        assert acc is not None
        e = x - base
        for j in range(3):
            lo, hi = sorted((0.0, shift[j]))
            assert e[:, j].min() >= lo - 1e-9 and e[:, j].max() <= hi + 1e-9
            steps = np.diff(e[:, j]) * np.sign(shift[j])
            assert steps.min() >= -1e-12
        # The spring starts relaxed: the initial acceleration does not depend on the goal.
        np.testing.assert_allclose(acc[0], base_acc[0], atol=1e-9)
    # The classic DMP scales its forcing term by (g' - x_0) / (g - x_0): the same
    # goal changes push it outside [0, g' - g] by centimetres.
    classic = DMP().fit(demo)
    base = classic.rollout(1e-3, 3 * classic.tau).x
    worst = 0.0
    for _ in range(10):
        shift = rng.normal(0, 0.5, 3)
        classic.configure(goal=demo.x[-1] + shift)
        x = classic.rollout(1e-3, 3 * classic.tau).x
        e = x - base
        lo, hi = np.minimum(0.0, shift), np.maximum(0.0, shift)
        worst = max(worst, float(np.max(np.maximum(lo - e, e - hi))))
    assert worst > 0.02


def test_obstacle_coupling_keeps_clearance_and_reaches_goal() -> None:
    """Obstacles put on the reproduced path are avoided, and the goal is still reached.

    Without coupling such a path passes within ~2 mm of the obstacles. At the
    default gains the clearance over these seeded cases is 3.7-29 cm on
    ~1 m motions (bound: 2 cm), and the goal error after 4 tau is < 2e-5 m.
    """
    rng = np.random.default_rng(4)
    for d in (2, 3):
        demo = _curve(rng, d=d)
        model = EnhancedDMP().fit(demo)
        path = model.rollout(1e-3).x
        for _ in range(6):
            n_obstacles = int(rng.integers(1, 4))
            k = path.shape[0]
            picks = rng.choice(np.arange(int(0.3 * k), int(0.7 * k)), n_obstacles, replace=False)
            centers = path[picks] + rng.normal(0, 0.002, (n_obstacles, d))
            coupling = ObstacleCoupling(centers)
            model.configure(coupling=coupling)
            roll = model.rollout(1e-3, 4 * model.tau)
            x, xd = roll.x, roll.xd
            model.coupling = None
            assert min_clearance(x, coupling) > 0.02
            assert np.linalg.norm(x[-1] - demo.x[-1]) < 1e-4
            assert np.linalg.norm(xd[-1]) < 1e-3


def test_obstacle_coupling_is_perpendicular_and_matches_eq_330() -> None:
    """P is orthogonal to the velocity (no work) and |P| = mu |v| theta exp(-alpha theta)."""
    rng = np.random.default_rng(6)
    for _ in range(50):
        center = rng.normal(0, 1, 3)
        coupling = ObstacleCoupling(center, gain=7.0, alpha=2.0)
        x, v = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
        p = coupling(x, v)
        rel = center - x
        theta = np.arccos(rel @ v / np.linalg.norm(rel) / np.linalg.norm(v))
        assert abs(p @ v) < 1e-9 * max(1.0, np.linalg.norm(p) * np.linalg.norm(v))
        expected = 7.0 * np.linalg.norm(v) * theta * np.exp(-2.0 * theta)
        assert np.linalg.norm(p) == pytest.approx(expected, rel=1e-9)
        # It turns away from the obstacle: the obstacle's component along P is negative.
        assert p @ rel < 0
        # T_R of Eq. (3.29): rotation by pi/2 about (M - X) x X_dot.
        axis = np.cross(rel, v)
        axis /= np.linalg.norm(axis)
        rotated = np.cross(axis, v)  # R v for v perpendicular to the axis
        np.testing.assert_allclose(p, 7.0 * rotated * theta * np.exp(-2.0 * theta), atol=1e-9)
        local = ObstacleCoupling(center, gain=7.0, alpha=2.0, distance_scale=0.5)
        factor = np.exp(-np.linalg.norm(rel) / 0.5)
        np.testing.assert_allclose(local(x, v), factor * p, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(local.from_lists(list(x), list(v)), factor * p, atol=1e-12)
    assert np.all(ObstacleCoupling(np.zeros(2))(np.ones(2), np.zeros(2)) == 0.0)
    with pytest.raises(ValueError, match="gain"):
        ObstacleCoupling(np.zeros(3), gain=-1.0)
    with pytest.raises(ValueError, match=r"\(O, 2\) or \(O, 3\)"):
        ObstacleCoupling(np.zeros((2, 4)))


def test_parametric_interface() -> None:
    model = GMMDMP(n_components=4, rng=np.random.default_rng(0), n_basis=10).fit(
        _curve(np.random.default_rng(7))
    )
    assert isinstance(model, Parametric)
    theta = model.get_params()
    assert theta.shape == (model.n_params,) == (30,)
    theta[:] = 0.0  # a copy: the model is unchanged
    assert np.any(model.get_params() != 0.0)
    before = model.rollout(1e-3).x
    model.set_params(model.get_params())
    np.testing.assert_array_equal(model.rollout(1e-3).x, before)
    with pytest.raises(ValueError, match=r"shape \(30,\)"):
        model.set_params(np.zeros(29))
    with pytest.raises(ValueError, match="non-finite"):
        model.set_params(np.full(30, np.nan))
    act = model.parameter_activations(1e-3)
    assert act.shape == (before.shape[0], 30)
    np.testing.assert_allclose(act[:, :10].sum(axis=1), 1.0)


def test_unfitted_and_bad_arguments() -> None:
    with pytest.raises(RuntimeError, match="not fitted"):
        DMP().rollout(0.01)
    with pytest.raises(ValueError, match="n_basis"):
        DMP(n_basis=1)
    with pytest.raises(TypeError, match="Generator"):
        GMMDMP(rng=None)
    with pytest.raises(DemonstrationError, match="different dimensions"):
        DMP().fit([_curve(np.random.default_rng(0), d=2), _curve(np.random.default_rng(0), d=3)])
    with pytest.raises(DemonstrationError, match="no demonstrations"):
        DMP().fit([])


# ---------------------------------------------------------------- demonstrations
def test_demonstration_validation() -> None:
    t = np.linspace(0, 1, 5)
    with pytest.raises(DemonstrationError, match="ragged lengths"):
        Demonstration(t, np.zeros((4, 3)))
    with pytest.raises(DemonstrationError, match="at least 2 samples"):
        Demonstration(t[:1], np.zeros((1, 3)))
    x = np.zeros((5, 3))
    x[2, 1] = np.nan
    with pytest.raises(DemonstrationError, match="NaN or infinite at sample 2"):
        Demonstration(t, x)
    with pytest.raises(DemonstrationError, match="strictly increasing"):
        Demonstration(np.array([0, 0.1, 0.1, 0.3, 0.4]), np.zeros((5, 3)))


def test_csv_and_npz_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(8)
    demos = [_curve(rng, k=50), _curve(rng, k=70)]
    for suffix in (".csv", ".npz"):
        file = save_demonstrations(tmp_path / f"demos{suffix}", demos)
        loaded = load_demonstrations(file)
        assert len(loaded) == 2
        for a, b in zip(loaded, demos, strict=True):
            np.testing.assert_array_equal(a.t, b.t)
            np.testing.assert_array_equal(a.x, b.x)
    # One demonstration per file, several files.
    files = [save_demonstrations(tmp_path / f"one{i}.npz", d) for i, d in enumerate(demos)]
    assert len(load_demonstrations(files)) == 2
    single = tmp_path / "single.csv"
    single.write_text("# comment\nt,x,y\n0,0,0\n0.5,1,2\n1.0,2,3\n")
    (demo,) = load_demonstrations(single)
    assert demo.columns == ("x", "y") and demo.x.shape == (3, 2)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("x,y\n0,1\n1,2\n", "missing column 't'"),
        ("t\n0\n1\n", "no position columns"),
        ("t,x\n0,1\n1\n", r"line 3 has 1 fields, the header has 2 \(ragged rows\)"),
        ("t,x\n0,1\n1,nan\n", "line 3, column 'x': 'nan' is NaN or infinite"),
        ("t,x\n0,1\n", "at least 2 samples"),
        ("t,x\n0,1\n0,2\n", "strictly increasing"),
        ("t,x\n0,1\n1,abc\n", "'abc' is not a number"),
        ("demo,t,x\na,0,1\na,1,2\nb,0,1\n", r"demo b\): needs at least 2 samples"),
    ],
)
def test_bad_csv_files(tmp_path, content: str, message: str) -> None:
    file = tmp_path / "bad.csv"
    file.write_text(content)
    with pytest.raises(DemonstrationError, match=message) as info:
        load_demonstrations(file)
    assert "bad.csv" in str(info.value)


def test_bad_npz_files(tmp_path) -> None:
    file = tmp_path / "bad.npz"
    np.savez(file, t_0=np.arange(3.0), x_0=np.zeros((3, 2)), t_1=np.arange(3.0))
    with pytest.raises(DemonstrationError, match="'x_1' is missing"):
        load_demonstrations(file)
    np.savez(file, t=np.arange(3.0), x=np.zeros((4, 2)))
    with pytest.raises(DemonstrationError, match="ragged lengths"):
        load_demonstrations(file)
    np.savez(file, y=np.arange(3.0))
    with pytest.raises(DemonstrationError, match="no demonstrations"):
        load_demonstrations(file)
    with pytest.raises(DemonstrationError, match="no such file"):
        load_demonstrations(tmp_path / "missing.csv")
    other = tmp_path / "demo.txt"
    other.write_text("t,x\n0,1\n1,2\n")
    with pytest.raises(DemonstrationError, match="unknown format"):
        load_demonstrations(other)


def test_synthetic_demonstrations_are_seeded_warped_and_end_at_goal() -> None:
    base = _curve(np.random.default_rng(9), k=400)
    a = demos_from_trajectory(base.t, base.x, 7, 0.01, np.random.default_rng(1))
    b = demos_from_trajectory(base.t, base.x, 7, 0.01, np.random.default_rng(1))
    c = demos_from_trajectory(base.t, base.x, 7, 0.01, np.random.default_rng(2))
    assert len(a) == 7
    for da, db in zip(a, b, strict=True):
        np.testing.assert_array_equal(da.x, db.x)
    assert not np.allclose(a[0].x, c[0].x)
    durations = [d.duration for d in a]
    assert max(durations) > min(durations)  # time-warped
    for d in a:
        np.testing.assert_allclose(d.x[-1], base.x[-1], atol=1e-9)  # noise vanishes at the goal
        np.testing.assert_allclose(d.x[0], base.x[0], atol=1e-9)
    # Without warping the shape deviation has RMS noise_std (per coordinate).
    plain = demos_from_trajectory(
        base.t, base.x, 20, 0.01, np.random.default_rng(3), time_warp=0.0, duration_jitter=0.0
    )
    rms = np.sqrt(np.mean([np.mean((d.x - base.x) ** 2) for d in plain]))
    assert 0.005 < rms < 0.02
    # Warping alone re-times the motion but keeps it on the same geometric path.
    warped = demos_from_trajectory(base.t, base.x, 5, 0.0, np.random.default_rng(4), time_warp=0.2)
    dense = demos_from_trajectory(
        base.t, base.x, 1, 0.0, np.random.default_rng(0), time_warp=0.0, n_samples=20000
    )[0].x
    for d in warped:
        assert not np.allclose(d.x, base.x, atol=1e-3)
        gap = np.min(np.linalg.norm(d.x[:, None, :] - dense[None, ::4], axis=2), axis=1)
        assert gap.max() < 2e-3
    with pytest.raises(ValueError, match="time_warp"):
        demos_from_trajectory(base.t, base.x, 2, 0.01, np.random.default_rng(0), time_warp=0.5)
    with pytest.raises(TypeError, match="Generator"):
        demos_from_trajectory(base.t, base.x, 2, 0.01, 3)  # type: ignore[arg-type]


def test_obstacle_rollout_list_path_matches_array_path() -> None:
    """The Python-float stepping used for ObstacleCoupling equals the generic array stepping."""
    rng = np.random.default_rng(10)
    for d in (2, 3):
        model = EnhancedDMP(n_basis=20).fit(_curve(rng, d=d))
        path = model.rollout(1e-3).x
        coupling = ObstacleCoupling(path[[400, 1000, 1500]] + rng.normal(0, 0.01, (3, d)))
        model.configure(coupling=coupling)
        fast = model.rollout(1e-3)
        model.coupling = None
        model.configure(coupling=coupling.__call__)  # a bound method has no from_lists
        slow = model.rollout(1e-3)
        model.coupling = None
        for name in ("t", "x", "xd", "xdd"):
            np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), atol=1e-10)


def test_zoh_discretisation_matches_matrix_exponential() -> None:
    from scipy.linalg import expm

    from hocil_learn.dmp import zoh_second_order

    rng = np.random.default_rng(13)
    cases = [(100.0, 20.0), (100.0, 2.0), (100.0, 40.0), (25.0, 0.0)]  # critical, under, over
    cases += [tuple(rng.uniform(0.1, 1e3, 2)) for _ in range(20)]
    for a, b in cases:
        for dt in (1e-4, 1e-3, 1e-2, 0.1):
            A, B = zoh_second_order(a, b, 0.7, dt)
            aug = np.zeros((3, 3))
            aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2] = 1.0, -a, -b, 0.7
            E = expm(aug * dt)
            np.testing.assert_allclose(A, E[:2, :2], rtol=1e-10, atol=1e-13)
            np.testing.assert_allclose(B, E[:2, 2], rtol=1e-9, atol=1e-16)
