"""Tests of the TNN (hocil_control.tnn) and of its online stage adapter."""

from __future__ import annotations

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
    qp.q[0] = np.nan
    with pytest.raises(SolverConfigError, match="NaN"):
        TNNSolver().solve(qp)
