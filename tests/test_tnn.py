"""Tests of the TNN (hocil_control.tnn) and of its online stage adapter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hocil.errors import SolverConfigError
from hocil.robot import RobotModel, RobotSpec
from hocil_control.executors import KinematicExecutor
from hocil_control.kinematics import ControlledRobot
from hocil_control.qp import QuadraticProgram, VelocityBounds
from hocil_control.references import curve_source
from hocil_control.solvers import ReferenceSolver
from hocil_control.tnn import TNNConfig, TNNSolver, TNNState
from hocil_control.tnn_stage import TNNStageSolver, carry_over, extrapolate
from hocil_control.tracker import Tracker
from hocil_control.tracking import track
from hocil_control.tracking_qp import QPOptions, TrackingProblem, TrackingQPBuilder

NAMES = tuple(f"j{i}" for i in range(9))
REFERENCE = ReferenceSolver()


def random_problem(rng: np.random.Generator, feasible: bool) -> TrackingProblem:
    """A tracking problem of the mobile manipulator's size (3 x 9), feasible or not."""
    J = rng.normal(size=(3, 9)) * rng.uniform(0.2, 1.5, size=9)
    vmax = rng.uniform(1.0, 15.0, size=9)
    lower = -vmax * rng.uniform(0.2, 1.0, size=9)
    upper = vmax * rng.uniform(0.2, 1.0, size=9)
    inside = rng.uniform(lower, upper)
    v = J @ inside * (0.5 if feasible else 5.0)
    return TrackingProblem(J, v, VelocityBounds(lower, upper), NAMES)


def stage_qps(
    problem: TrackingProblem, infinity_norm: bool, band: float | None
) -> tuple[QuadraticProgram, QuadraticProgram, np.ndarray]:
    """Stage 1, stage 2 (with the exact slack from daqp) and that slack."""
    builder = TrackingQPBuilder(options=QPOptions(infinity_norm=infinity_norm))
    qp1 = builder.slack_stage(problem)
    x1 = REFERENCE.solve(qp1, "slack").x
    J = problem.jacobian
    slack = problem.desired_velocity - J @ np.clip(x1, problem.bounds.lower, problem.bounds.upper)
    return qp1, builder.tracking_stage(problem, slack, band), slack


# ------------------------------------------------------------ from scratch
@pytest.mark.parametrize("seed", range(4))
def test_converges_to_the_reference_on_random_qps(seed: int) -> None:
    """4 x 26 problems x 2 stages = 208 QPs, each solved from rest to 1e-6 of daqp.

    Stage 1 has a singular Hessian and non-unique minimisers, so it is
    compared by its unique slack ``w``; stage 2 by ``x``. A third of the
    problems are infeasible, so the slack is active and stage 2 has the band
    (the tracker's 1e-5 m/s floor every fourth problem, else the TNN's 1e-4).
    """
    rng = np.random.default_rng(seed)
    network = TNNSolver()
    for k in range(26):
        problem = random_problem(rng, feasible=k % 3 != 0)
        qp1, qp2, slack = stage_qps(problem, infinity_norm=k % 2 == 0, band=1e-4 if k % 4 else None)
        first = network.solve(qp1, tolerance=1e-9)
        J, v = problem.jacobian, problem.desired_velocity
        assert np.abs((v - J @ first.x) - slack).max() <= 1e-6, (seed, k, "slack")
        second = network.solve(qp2, tolerance=1e-9)
        exact = REFERENCE.solve(qp2, "tracking")
        assert exact.converged
        assert np.abs(second.x - exact.x).max() <= 1e-6, (seed, k, "tracking")
        assert second.residual <= 1e-6 and second.kkt_error <= 1e-6


def test_fixed_point_does_not_depend_on_the_proximal_weight() -> None:
    """``H = P + lambda I`` changes the speed, never the solution."""
    rng = np.random.default_rng(7)
    _, qp2, _ = stage_qps(random_problem(rng, True), infinity_norm=True, band=None)
    exact = REFERENCE.solve(qp2, "tracking").x
    for proximal in (0.3, 3.0, 30.0):
        result = TNNSolver(TNNConfig(proximal=proximal)).solve(qp2, tolerance=1e-10)
        assert result.converged
        assert np.abs(result.x - exact).max() <= 1e-7, proximal


def test_the_solution_is_an_equilibrium() -> None:
    """Started at the solution with its multipliers, the network does not move."""
    rng = np.random.default_rng(3)
    _, qp2, _ = stage_qps(random_problem(rng, True), infinity_norm=True, band=None)
    network = TNNSolver()
    settled = network.solve(qp2, tolerance=1e-12).state
    after = network.solve(qp2, settled.copy(), tolerance=1e-30, max_steps=500)
    assert np.abs(after.x - settled.x).max() <= 1e-9
    assert np.abs(after.state.y).max() <= 1e-9


def test_step_limit_reports_not_converged() -> None:
    rng = np.random.default_rng(5)
    _, qp2, _ = stage_qps(random_problem(rng, True), infinity_norm=True, band=None)
    result = TNNSolver().solve(qp2, max_steps=10)
    assert result.steps == 10 and not result.converged and result.kkt_error > 1e-6


# ------------------------------------------------------------------ online
def time_varying_problem(t: float) -> TrackingProblem:
    """A smoothly moving 3 x 9 tracking problem (Jacobian, target and bounds)."""
    base = np.random.default_rng(11)
    J0, J1 = base.normal(size=(3, 9)), base.normal(size=(3, 9))
    J = J0 + 0.2 * np.sin(2.0 * t) * J1
    v = np.array([0.5 * np.cos(t), 0.4 * np.sin(t), 0.1])
    vmax = np.full(9, 2.0)
    lower = -vmax * (1.0 - 0.2 * np.sin(t) ** 2)
    return TrackingProblem(J, v, VelocityBounds(lower, vmax), NAMES)


@pytest.mark.parametrize("extra_blocks", [0, 3])
@pytest.mark.parametrize("infinity_norm", [True, False])
def test_online_mode_tracks_the_reference_solution(infinity_norm: bool, extra_blocks: int) -> None:
    """Fixed steps per 1 ms period, warm-started: within 1e-4 of daqp after 0.2 s.

    This problem moves faster than the robot's (its Jacobian changes by 40 %
    per second) and its infinity-norm solutions switch active sets often
    (measured: 1.3e-5 rad/s with exactly 60 steps per period). With extra
    blocks allowed, they are used only at a few periods.
    """
    builder = TrackingQPBuilder(options=QPOptions(infinity_norm=infinity_norm))
    config = TNNConfig(online_extra_blocks=extra_blocks)
    online = TNNStageSolver(config)
    K = config.steps_per_period
    worst = 0.0
    extended = 0
    for k in range(600):
        problem = time_varying_problem(1e-3 * k)
        qp = builder.tracking_stage(problem)
        x = online.solve(qp, "tracking").x
        assert online.last is not None
        if k == 0:
            assert online.last.converged  # settled from rest
            continue
        steps = online.last.steps
        assert steps % K == 0 and K <= steps <= (1 + extra_blocks) * K
        extended += steps > K
        if k >= 200:
            worst = max(worst, float(np.abs(x - REFERENCE.solve(qp, "tracking").x).max()))
    assert worst <= 1e-4
    assert extended <= 30


def test_without_warm_start_the_same_steps_do_not_suffice() -> None:
    """The warm start is what makes the fixed step budget enough (the test above can fail)."""
    builder = TrackingQPBuilder()
    qp = builder.tracking_stage(time_varying_problem(0.4))
    cold = TNNSolver().solve(qp, max_steps=TNNConfig().steps_per_period)
    assert np.abs(cold.x - REFERENCE.solve(qp, "tracking").x).max() > 1e-3


def test_reset_starts_from_rest() -> None:
    builder = TrackingQPBuilder()
    online = TNNStageSolver()
    online.solve(builder.tracking_stage(time_varying_problem(0.0)), "tracking")
    online.solve(builder.tracking_stage(time_varying_problem(0.001)), "tracking")
    online.reset()
    online.solve(builder.tracking_stage(time_varying_problem(0.002)), "tracking")
    assert online.last is not None and online.last.converged
    assert online.last.steps > online.config.steps_per_period


def test_closed_loop_circle_agrees_with_the_reference() -> None:
    """The thesis' circle (kinematic executor): TNN within 1e-4 rad/s of daqp after warm-up."""
    robot = ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))
    trajectory = curve_source("circle", robot.robot, duration=6.0).trajectory(1e-3)
    tracker = Tracker(robot, TNNStageSolver(), check=ReferenceSolver(diagnostics=False))
    executor = KinematicExecutor(robot, robot.initial_state(trajectory.initial_configuration))
    log, fault = track(trajectory, tracker, executor)
    assert fault is None
    steady = log.t >= 5.0
    assert np.nanmax(log.agreement[steady]) <= 1e-4  # measured: 6e-7
    error = np.linalg.norm(log.ee_actual - log.ee_reference, axis=1)
    assert error[steady].max() <= 1e-3  # measured: 1 um


# --------------------------------------------------------- state carry-over
def test_carry_over_maps_equality_multipliers_onto_the_band() -> None:
    """A KKT point of the equality QP maps to a KKT point of a zero-width band."""
    rng = np.random.default_rng(2)
    problem = random_problem(rng, True)
    builder = TrackingQPBuilder()
    equality = builder.tracking_stage(problem)
    settled = TNNSolver().solve(equality, tolerance=1e-11).state
    slack = np.full(3, 1.0)  # any active slack turns the equality into its band ...
    no_relative_band = TrackingQPBuilder(options=QPOptions(band_relative=0.0))
    banded = no_relative_band.tracking_stage(
        TrackingProblem(problem.jacobian, problem.desired_velocity + slack, problem.bounds, NAMES),
        slack,
        band=1e-12,  # ... here of (numerically) zero width around the same target
    )
    assert banded.A.shape[0] == 0 and banded.G.shape[0] == equality.G.shape[0] + 6
    mapped = carry_over(settled, banded)
    assert mapped.fits(banded)
    kkt = banded.kkt_error(mapped.x, mapped.nu, mapped.mu, mapped.mu_upper - mapped.mu_lower)
    assert kkt <= 1e-6
    back = carry_over(mapped, equality)
    assert back.fits(equality)
    assert np.allclose(back.nu, settled.nu) and np.allclose(back.mu, settled.mu)


def test_extrapolation_keeps_inequality_multipliers_non_negative() -> None:
    a = TNNState.zeros(2, 1, 2)
    b = TNNState.zeros(2, 1, 2)
    a.mu[:] = (1.0, 0.1)
    b.mu[:] = (0.5, 1.0)
    b.x[:] = (1.0, 2.0)
    predicted = extrapolate(a, b)
    assert np.allclose(predicted.mu, [0.0, 1.9])
    assert np.allclose(predicted.x, [2.0, 4.0])


# ------------------------------------------------------------------- misuse
def test_bad_configuration_is_rejected() -> None:
    with pytest.raises(SolverConfigError, match="eps_y <= eps_x"):
        TNNConfig(eps_x=0.001, eps_y=0.01)
    with pytest.raises(SolverConfigError, match="step_scale"):
        TNNConfig(step_scale=1.5)
    with pytest.raises(SolverConfigError, match="proximal"):
        TNNConfig(proximal=-1.0)


def test_state_of_the_wrong_size_is_rejected() -> None:
    qp = TrackingQPBuilder().tracking_stage(time_varying_problem(0.0))
    with pytest.raises(SolverConfigError, match="warm-start state has sizes"):
        TNNSolver().solve(qp, TNNState.zeros(3, 0, 0))


def test_nan_data_is_rejected() -> None:
    qp = TrackingQPBuilder().tracking_stage(time_varying_problem(0.0))
    settled = TNNSolver().solve(qp).state
    qp.q[0] = np.nan
    with pytest.raises(SolverConfigError, match="NaN"):
        TNNSolver().solve(qp)
    with pytest.raises(SolverConfigError, match="q contains NaN"):  # the compiled period
        TNNSolver().step_online(qp, settled)


# ------------------------------------------------------------ compiled kernel
def numpy_scaled(qp: QuadraticProgram, config: TNNConfig) -> dict[str, np.ndarray | float]:
    """The scaled problem and the gains, written out in numpy (module docstring of tnn)."""
    n = qp.n_variables
    diag = np.diag(qp.P)
    lam = config.proximal * max(float(np.mean(diag)), 1e-12)
    D = 1.0 / np.sqrt(np.maximum(diag, 0.0) + lam)
    upper, lower = np.flatnonzero(np.isfinite(qp.ub)), np.flatnonzero(np.isfinite(qp.lb))
    eye = np.eye(n)
    C = np.concatenate([qp.A * D, qp.G * D, eye[upper] * D, -eye[lower] * D])
    d = np.concatenate([qp.b, qp.h, qp.ub[upper], -qp.lb[lower]])
    norms = np.linalg.norm(C, axis=1)
    norms[norms == 0] = 1.0
    C, d = C / norms[:, None], d / norms
    P = qp.P * np.outer(D, D)
    H = P + np.diag(lam * D * D)
    L = np.abs(H).sum(axis=1).max() + config.penalty * np.abs(C.T @ C).sum(axis=1).max()
    gain_y = config.step_scale * min(1.0 / L, config.penalty)
    return {
        "D": D, "P": P, "q": qp.q * D, "lam": lam * D * D, "C": C, "d": d, "norms": norms,
        "gain_y": gain_y, "gain_x": gain_y * config.eps_y / config.eps_x,
    }  # fmt: skip


def numpy_euler_step(
    s: dict[str, np.ndarray | float], m_eq: int, rho: float, x: np.ndarray, y: np.ndarray,
    dual: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """One Euler step of Eqs. (2.126)-(2.132) with the proximal SQP matrix, in numpy."""
    P, q, lam, C, d = s["P"], s["q"], s["lam"], s["C"], s["d"]
    gy, gx = float(s["gain_y"]), float(s["gain_x"])
    z = x + y
    shifted = dual + rho * (C @ z - d)
    shifted[m_eq:] = np.maximum(shifted[m_eq:], 0.0)
    y = y - gy * (P @ z + q + lam * y + C.T @ shifted)
    dual = dual + gy / rho * (shifted - dual)
    return x + gx * y, y, dual


def kernel_test_qp(seed: int) -> QuadraticProgram:
    """A stage-2 QP with equalities, inequalities, finite and infinite bounds."""
    rng = np.random.default_rng(seed)
    _, qp, _ = stage_qps(random_problem(rng, True), infinity_norm=True, band=None)
    qp.ub[1] = np.inf  # one-sided and free variables: rows only for finite bounds
    qp.lb[1] = qp.lb[2] = -np.inf
    assert qp.A.shape[0] and qp.G.shape[0]
    return qp


def random_state(qp: QuadraticProgram, rng: np.random.Generator) -> TNNState:
    """A state off the equilibrium, some multipliers active and some not."""
    n, m_eq, m_in = qp.n_variables, qp.A.shape[0], qp.G.shape[0]
    positive = np.abs
    upper = positive(rng.normal(size=n)) * np.isfinite(qp.ub)  # no multiplier on an
    lower = positive(rng.normal(size=n)) * np.isfinite(qp.lb)  # infinite bound
    return TNNState(
        rng.normal(size=n), rng.normal(size=n), rng.normal(size=m_eq),
        positive(rng.normal(size=m_in)), upper, lower,
    )  # fmt: skip


@pytest.mark.parametrize("seed", range(3))
def test_compiled_scaling_and_euler_step_match_numpy(seed: int) -> None:
    """The kernel's scaling, gains and one Euler step against plain numpy, to 1e-12."""
    from hocil_control.tnn import _Scaled

    qp = kernel_test_qp(seed)
    config = TNNConfig()
    reference = numpy_scaled(qp, config)
    s = _Scaled(qp, config)
    assert np.allclose(s.scale, reference["D"], rtol=1e-14, atol=0)
    assert np.abs(s.C - reference["C"]).max() <= 1e-14
    assert np.abs(s.d - reference["d"]).max() <= 1e-12
    assert s.gain_y == pytest.approx(reference["gain_y"], rel=1e-13)
    state = random_state(qp, np.random.default_rng(100 + seed))
    x, y, dual = s.to_scaled(state)
    # The stacked, scaled dual: multipliers times row norms, in row order.
    finite = np.isfinite
    stacked = np.concatenate(
        [state.nu, state.mu, state.mu_upper[finite(qp.ub)], state.mu_lower[finite(qp.lb)]]
    )
    assert np.abs(dual - stacked * reference["norms"]).max() <= 1e-12
    expected = numpy_euler_step(reference, qp.A.shape[0], config.penalty, x, y, dual)
    taken, converged, is_finite = s.euler(x, y, dual, 1)
    assert (taken, converged, is_finite) == (1, False, True)
    for got, want in zip((x, y, dual), expected, strict=True):
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
    # and back to the QP's units
    back = s.to_state(*s.to_scaled(state))
    assert np.abs(back.buffer - state.buffer).max() <= 1e-12


def test_compiled_residuals_match_the_quadratic_program() -> None:
    """``qp_residuals`` is the twin of QuadraticProgram.violation and kkt_error."""
    from hocil_control.tnn_kernel import qp_residuals

    rng = np.random.default_rng(4)
    for seed in range(5):
        qp = kernel_test_qp(seed)
        for _ in range(20):
            state = random_state(qp, rng)
            z_box = rng.normal(size=qp.n_variables)  # both signs
            # Signed inequality multipliers exercise the dual-feasibility term.
            z_in = rng.normal(size=qp.G.shape[0])
            violation, kkt = qp_residuals(
                qp.P, qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.ub, state.x, state.nu, z_in, z_box
            )
            assert violation == pytest.approx(qp.violation(state.x), rel=1e-13, abs=1e-15)
            assert kkt == pytest.approx(
                qp.kkt_error(state.x, state.nu, z_in, z_box), rel=1e-13, abs=1e-15
            )
    nan_x = np.full(qp.n_variables, np.nan)
    zeros = np.zeros
    args = (qp.P, qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.ub)
    out = qp_residuals(*args, nan_x, zeros(qp.A.shape[0]), zeros(qp.G.shape[0]), nan_x)
    assert np.isnan(out).all()


def test_predicted_period_equals_the_period_from_the_extrapolated_state() -> None:
    """``step_predicted`` (prediction inside the kernel) = ``step_online`` from ``extrapolate``."""
    qp = kernel_test_qp(1)
    rng = np.random.default_rng(9)
    network = TNNSolver(TNNConfig(online_extra_blocks=0))
    settled = network.solve(qp, tolerance=1e-10).state
    older = settled.copy()
    older.buffer += 1e-3 * rng.normal(size=older.buffer.shape)
    older.mu = np.abs(older.mu)
    inside = network.step_predicted(qp, settled, older)
    outside = network.step_online(qp, extrapolate(older, settled), settled)
    assert inside.steps == outside.steps == network.config.steps_per_period
    assert np.abs(inside.state.buffer - outside.state.buffer).max() <= 1e-12
    assert inside.kkt_error == pytest.approx(outside.kkt_error, rel=1e-9, abs=1e-15)


def test_state_fields_are_views_of_one_buffer() -> None:
    state = TNNState.zeros(3, 1, 2)
    state.mu[:] = (1.0, 2.0)
    state.x = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(state.buffer[:3], [1.0, 2.0, 3.0])
    assert np.array_equal(state.buffer[7:9], [1.0, 2.0])
    copy = state.copy()
    copy.x[0] = 9.0
    assert state.x[0] == 1.0
    with pytest.raises(ValueError):
        state.y = np.zeros(4)
    with pytest.raises(SolverConfigError, match="same size"):
        TNNState(np.zeros(3), np.zeros(2), np.zeros(0), np.zeros(0), np.zeros(3), np.zeros(3))


# ------------------------------------------------------------- disk cache
KERNEL_IMPORT = """
import json
from hocil_control import tnn_kernel
print(json.dumps({"uncached": tnn_kernel._UNCACHED}))
"""
KERNEL_RUN = """
import json, time
import numpy as np
start = time.perf_counter()
from hocil_control import tnn_kernel
from hocil_control.tnn import TNNSolver
from hocil_control.qp import QuadraticProgram
n = 3
qp = QuadraticProgram(np.eye(n), -np.ones(n), np.ones((1, n)), np.ones(1), np.eye(n)[:1],
                      np.zeros(1), -np.ones(n), np.ones(n))
result = TNNSolver().solve(qp, tolerance=1e-9)
TNNSolver().step_online(qp, result.state)
hits = sum(sum(f.stats.cache_hits.values()) for f in (tnn_kernel.euler, tnn_kernel.online_period))
print(json.dumps({"hits": hits, "converged": result.converged,
                  "uncached": tnn_kernel._UNCACHED, "seconds": time.perf_counter() - start}))
"""


def run_kernel_process(env: dict[str, str], script: str = KERNEL_RUN) -> dict:  # type: ignore[type-arg]
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    full = {**os.environ, "PYTHONPATH": str(root), **env}
    done = subprocess.run(
        [sys.executable, "-W", "always", "-c", script],
        env=full, capture_output=True, text=True, check=True, timeout=300,
    )  # fmt: skip
    report = json.loads(done.stdout.strip().splitlines()[-1])
    report["stderr"] = done.stderr
    return report  # type: ignore[no-any-return]


def test_kernels_are_cached_in_numba_cache_dir(tmp_path: Path) -> None:
    """NUMBA_CACHE_DIR takes the cache; a second process loads it instead of compiling."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path)}
    cold = run_kernel_process(env)
    assert cold["converged"] and cold["hits"] == 0 and not cold["uncached"]
    assert list(tmp_path.rglob("tnn_kernel.euler*.nbi"))
    warm = run_kernel_process(env)
    assert warm["converged"] and warm["hits"] >= 2
    assert warm["seconds"] < cold["seconds"]


def test_without_a_writable_cache_dir_the_kernels_compile_uncached() -> None:
    """No cache location (as with a read-only package and home): a warning, not an ImportError."""
    # The IPython locator alone finds nothing outside IPython: numba then
    # refuses cache=True, as when no directory is writable.
    env = {"NUMBA_CACHE_LOCATOR_CLASSES": "IPythonCacheLocator"}
    report = run_kernel_process(env, KERNEL_IMPORT)
    assert "euler" in report["uncached"] and "online_period" in report["uncached"]
    assert "without a disk cache" in report["stderr"]
