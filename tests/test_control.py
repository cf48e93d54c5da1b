"""Kinematics, QP structure, limits and tracking of hocil_control (reference solver)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hocil.errors import InfeasibleQPError, NonFiniteInputError, SingularJacobianError
from hocil.pipeline import RunConfig, make_source, run_trajectory
from hocil.robot import RobotModel, RobotSpec, example_robot_data_dir
from hocil_control.executors import KinematicExecutor
from hocil_control.kinematics import ControlledRobot
from hocil_control.limits import merged_velocity_bounds
from hocil_control.qp import VelocityBounds
from hocil_control.references import circle_curve, figure8_curve
from hocil_control.solvers import ReferenceSolver
from hocil_control.tasks import InfinityNorm
from hocil_control.tracker import TaskSample, Tracker, TrackerConfig
from hocil_control.tracking import track
from hocil_control.tracking_qp import QPOptions, TrackingProblem, TrackingQPBuilder, TrackingWeights


@pytest.fixture(scope="module")
def mobile() -> ControlledRobot:
    return ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))


def _panda_spec(base: str) -> RobotSpec:
    root = example_robot_data_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed")
    urdf = root / "panda_description" / "urdf" / "panda.urdf"
    return RobotSpec(urdf=urdf, base=base, ee_frame="panda_hand", package_dirs=[root.parent.parent])


def _random_state(robot: ControlledRobot, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    lim = robot.robot.limits
    # The planar base's default bounds are +-1000 m; positions that large
    # only measure rounding in the finite differences.
    lo = np.maximum(lim.lower, -5.0)
    hi = np.minimum(lim.upper, 5.0)
    state = robot.initial_state(rng.uniform(lo, hi))
    if state.wheels.size:
        state.wheels = rng.uniform(-10, 10, 2)
    return state


# ------------------------------------------------------------------ kinematics
@pytest.mark.parametrize("kind", ["mobile_iiwa", "panda_fixed", "panda_planar"])
def test_jacobian_matches_finite_differences(kind: str, mobile: ControlledRobot) -> None:
    """J_w (Eq. 2.98) against central differences of FK through the exact integrator."""
    if kind == "mobile_iiwa":
        robot = mobile
    else:
        robot = ControlledRobot(RobotModel(_panda_spec(kind.split("_")[1])))
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(20):
        state = _random_state(robot, rng)
        J = robot.jacobian(state)
        assert J.shape == (3, robot.n)
        for i in range(robot.n):
            e = np.zeros(robot.n)
            e[i] = 1.0
            plus = robot.ee_position(robot.integrate(state, e, h))
            minus = robot.ee_position(robot.integrate(state, -e, h))
            np.testing.assert_allclose((plus - minus) / (2 * h), J[:, i], atol=1e-7)


def test_wheel_map_matches_thesis_eq_2_95(mobile: ControlledRobot) -> None:
    drive = mobile.drive
    assert drive is not None
    r, b, d = drive.wheel_radius, drive.half_track, drive.mount_offset
    for psi in np.linspace(-3, 3, 7):
        c, s = math.cos(psi), math.sin(psi)
        J_m = np.array(
            [
                [r / 2 * c + d * r / (2 * b) * s, r / 2 * c - d * r / (2 * b) * s],
                [r / 2 * s - d * r / (2 * b) * c, r / 2 * s + d * r / (2 * b) * c],
            ]
        )
        B = drive.wheel_map(psi)
        np.testing.assert_allclose(B[:2], J_m, atol=1e-15)
        np.testing.assert_allclose(B[2], [-r / (2 * b), r / (2 * b)])
        # The nonholonomic constraint: -x_dot sin psi + y_dot cos psi = d psi_dot.
        for u in ([1.0, 2.0], [-3.0, 0.5]):
            xd, yd, wd = B @ np.array(u)
            assert -xd * s + yd * c == pytest.approx(d * wd, abs=1e-12)


def test_exact_integration_follows_the_arc(mobile: ControlledRobot) -> None:
    """One long step equals many short ones (the arc is integrated in closed form)."""
    state = mobile.initial_state(np.r_[1.0, -2.0, 0.4, np.zeros(7)])
    u = np.r_[3.0, 5.0, np.zeros(7)]
    once = mobile.integrate(state, u, 2.0)
    many = state
    for _ in range(20000):
        many = mobile.integrate(many, u, 1e-4)
    np.testing.assert_allclose(once.q, many.q, atol=1e-9)
    straight = mobile.integrate(state, np.r_[4.0, 4.0, np.zeros(7)], 1.0)
    r = mobile.drive.wheel_radius  # type: ignore[union-attr]
    assert np.hypot(*(straight.q[:2] - state.q[:2])) == pytest.approx(4.0 * r)
    assert straight.q[2] == pytest.approx(state.q[2])


# ---------------------------------------------------------------------- limits
def test_merged_bounds_eq_2_100_properties() -> None:
    rng = np.random.default_rng(0)
    n = 9
    lower = np.r_[-np.inf, -np.inf, -rng.uniform(1, 3, n - 2)]
    upper = np.r_[np.inf, np.inf, rng.uniform(1, 3, n - 2)]
    vmax = rng.uniform(0.5, 2.0, n)
    beta, dt = 10.0, 1e-3
    for _ in range(500):
        q = np.r_[rng.uniform(-100, 100, 2), rng.uniform(lower[2:] - 0.2, upper[2:] + 0.2)]
        b = merged_velocity_bounds(q, lower, upper, vmax, beta)
        assert np.all(b.lower <= b.upper)
        assert np.all(b.lower >= -vmax - 1e-12) and np.all(b.upper <= vmax + 1e-12)
        np.testing.assert_allclose(b.lower[:2], -vmax[:2])  # wheels: velocity only
        np.testing.assert_allclose(b.upper[:2], vmax[:2])
        inside = (q >= lower) & (q <= upper)
        # Inside the range one period can never step over a limit (beta dt <= 1).
        assert np.all((q + b.upper * dt <= upper + 1e-12)[inside])
        assert np.all((q + b.lower * dt >= lower - 1e-12)[inside])
        expected_hi = np.minimum(vmax, beta * (upper - q))
        ok = inside & (expected_hi >= -vmax)
        np.testing.assert_allclose(b.upper[ok], expected_hi[ok])


# --------------------------------------------------------------- QP structure
def _problem(rng: np.random.Generator, n: int = 9, scale: float = 0.3) -> TrackingProblem:
    J = rng.normal(size=(3, n))
    J[:, :2] *= 0.05
    lo = -rng.uniform(0.5, 2.0, n)
    hi = rng.uniform(0.5, 2.0, n)
    return TrackingProblem(J, rng.normal(size=3) * scale, VelocityBounds(lo, hi))


def test_infinity_norm_qp_structure_eqs_2_110_to_2_118() -> None:
    rng = np.random.default_rng(1)
    problem = _problem(rng)
    w = TrackingWeights(0.5, 0.4, 0.5)
    qp = TrackingQPBuilder(w, QPOptions(infinity_norm=True, slack=True)).tracking_stage(problem)
    J, v = problem.jacobian, problem.desired_velocity
    n = 9
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = w.c0 * np.eye(n) + w.c1 * J.T @ J
    Q[n, n] = w.c2
    np.testing.assert_allclose(qp.P, Q)  # Eq. (2.111)
    np.testing.assert_allclose(qp.q, np.r_[-w.c1 * J.T @ v, 0.0])  # Eq. (2.113)
    np.testing.assert_allclose(qp.A, np.c_[J, np.zeros(3)])  # Eq. (2.112)
    np.testing.assert_allclose(qp.b, v)  # Eq. (2.117)
    E = np.block([[np.eye(n), -np.ones((n, 1))], [-np.eye(n), -np.ones((n, 1))]])
    np.testing.assert_allclose(qp.G, E)  # Eqs. (2.110), (2.118)
    np.testing.assert_allclose(qp.h, 0.0)
    np.testing.assert_allclose(qp.lb[:n], problem.bounds.lower)
    assert qp.lb[n] == 0.0 and qp.ub[n] >= np.abs(np.r_[qp.lb[:n], qp.ub[:n]]).max()
    assert qp.variable_names[-1] == "varsigma"


def test_plain_qp_structure_without_infinity_norm() -> None:
    rng = np.random.default_rng(2)
    problem = _problem(rng)
    qp = TrackingQPBuilder(options=QPOptions(infinity_norm=False)).tracking_stage(problem)
    assert qp.n_variables == 9
    assert qp.G.shape == (0, 9)
    np.testing.assert_allclose(qp.A, problem.jacobian)


def test_slack_stage_and_band_structure() -> None:
    rng = np.random.default_rng(3)
    problem = _problem(rng)
    builder = TrackingQPBuilder(options=QPOptions(band=1e-5, band_relative=0.0))
    qp1 = builder.slack_stage(problem)
    J, v = problem.jacobian, problem.desired_velocity
    np.testing.assert_allclose(qp1.P, J.T @ J)  # ||w||^2 with w = v - J x (Eqs. 2.119-2.120)
    np.testing.assert_allclose(qp1.q, -J.T @ v)
    assert qp1.A.shape[0] == 0 and qp1.G.shape[0] == 0
    w = np.array([0.1, 0.0, -0.2])
    qp2 = builder.tracking_stage(problem, slack=w)
    assert qp2.A.shape[0] == 0
    Lam = np.c_[J, np.zeros(3)]
    np.testing.assert_allclose(qp2.G[:3], Lam)
    np.testing.assert_allclose(qp2.h[:3], v - w + 1e-5)
    np.testing.assert_allclose(qp2.G[3:6], -Lam)
    np.testing.assert_allclose(qp2.h[3:6], -(v - w - 1e-5))
    np.testing.assert_allclose(qp2.G[6:], InfinityNorm.constraint(9)[0])
    inactive = builder.tracking_stage(problem, slack=np.zeros(3))
    assert inactive.A.shape == (3, 10)  # exact equality when the slack is zero
    relative = TrackingQPBuilder(options=QPOptions(band=1e-5, band_relative=0.01))
    wide = relative.tracking_stage(problem, slack=w)
    np.testing.assert_allclose(wide.h[:3], v - w + 0.01 * np.linalg.norm(w))


def test_slack_zero_when_feasible_and_nonzero_when_not() -> None:
    rng = np.random.default_rng(4)
    solver = ReferenceSolver()
    builder = TrackingQPBuilder()
    for _ in range(100):
        problem = _problem(rng, scale=0.05)
        x = solver.solve(builder.slack_stage(problem), "slack").x
        w = problem.desired_velocity - problem.jacobian @ x
        # Feasible by construction: v_d = J x0 with x0 strictly inside the box.
        x0 = 0.5 * rng.uniform(problem.bounds.lower, problem.bounds.upper)
        problem.desired_velocity = problem.jacobian @ x0
        x = solver.solve(builder.slack_stage(problem), "slack").x
        w = problem.desired_velocity - problem.jacobian @ x
        assert np.linalg.norm(w) < 1e-7
        # Infeasible: a task velocity beyond the image of the box.
        reach = np.abs(problem.jacobian) @ np.maximum(-problem.bounds.lower, problem.bounds.upper)
        problem.desired_velocity = 2.0 * reach * np.sign(rng.normal(size=3))
        x = solver.solve(builder.slack_stage(problem), "slack").x
        w = problem.desired_velocity - problem.jacobian @ x
        assert np.linalg.norm(w) > 0.5 * np.linalg.norm(reach)
        qp2 = builder.tracking_stage(problem, slack=w)
        solution = solver.solve(qp2, "tracking")
        assert solution.converged
        # Stage 2 keeps the task velocity within the band around v_d - w.
        band = max(1e-5, 0.01 * np.linalg.norm(w))
        gap = problem.jacobian @ solution.x[:9] - (problem.desired_velocity - w)
        assert np.abs(gap).max() <= band + 1e-6


def test_infinity_norm_lowers_the_peak_joint_speed() -> None:
    rng = np.random.default_rng(5)
    solver = ReferenceSolver()
    plain = TrackingQPBuilder(options=QPOptions(infinity_norm=False))
    inf = TrackingQPBuilder(options=QPOptions(infinity_norm=True))
    strictly_lower = 0
    for _ in range(200):
        problem = _problem(rng, scale=0.2)
        problem.bounds = VelocityBounds(np.full(9, -5.0), np.full(9, 5.0))
        a = solver.solve(plain.tracking_stage(problem), "tracking")
        b = solver.solve(inf.tracking_stage(problem), "tracking")
        assert a.converged and b.converged
        peak_a, peak_b = np.abs(a.x).max(), np.abs(b.x[:9]).max()
        assert peak_b <= peak_a + 1e-9
        assert b.x[9] == pytest.approx(peak_b, abs=1e-8)  # varsigma = ||theta_dot||_inf
        strictly_lower += peak_b < peak_a - 1e-6
    assert strictly_lower > 150


# ---------------------------------------------------------------- references
@pytest.mark.parametrize("curve", [circle_curve, figure8_curve])
def test_curve_derivatives(curve) -> None:  # type: ignore[no-untyped-def]
    s = np.linspace(0.0, 2 * np.pi, 997)
    h = 1e-6
    x1, y1, _, _ = curve(s + h)
    x0, y0, _, _ = curve(s - h)
    _, _, dx, dy = curve(s)
    np.testing.assert_allclose((x1 - x0) / (2 * h), dx, atol=1e-6)
    np.testing.assert_allclose((y1 - y0) / (2 * h), dy, atol=1e-6)


def test_figure8_matches_the_thesis_tan_form() -> None:
    s = np.linspace(0.1, 1.4, 50)
    x, y, _, _ = figure8_curve(s)
    np.testing.assert_allclose(x, -10 * np.cos(s) / (np.cos(s) ** 2 - 2))
    np.testing.assert_allclose(y, 5 * np.tan(s) / (np.tan(s) ** 2 + 0.5))


# ------------------------------------------------------------------ tracking
def _run(mobile: ControlledRobot, **kwargs):  # type: ignore[no-untyped-def]
    tracker_options = kwargs.pop("options", QPOptions())
    config = RunConfig(solver="reference", tracker=TrackerConfig(options=tracker_options), **kwargs)
    trajectory = make_source(config, None, robot=mobile.robot).trajectory(config.tracker.period)
    return run_trajectory(trajectory, mobile, config)


def test_circle_tracking_reaches_sub_millimetre_error(mobile: ControlledRobot) -> None:
    outcome = _run(mobile, source="circle", duration=8.0, warmup=5.0)
    m = outcome.metrics
    assert m["tracked"], m["fault"]
    assert m["ee_error_steady_max_m"] < 1e-3
    assert m["joint_limit_violations"] == 0
    # Starts 0.506 m above the reference at a singular pose: the slack engages, then releases.
    assert 0.0 < m["slack_active_fraction"] < 0.2
    assert outcome.log.slack_norm[-1] < 1e-6


def test_too_fast_circle_engages_the_slack(mobile: ControlledRobot) -> None:
    outcome = _run(mobile, source="circle", curve_period=6.0, duration=6.0)
    m = outcome.metrics
    assert m["tracked"], m["fault"]
    late = outcome.log.t > 3.0
    assert np.mean(outcome.log.slack_norm[late] > 1e-4) > 0.5
    wheels = np.abs(outcome.log.command[:, :2])
    assert wheels.max() <= mobile.velocity_limit[0] * (1 + 1e-9)
    assert m["joint_limit_violations"] == 0


def test_without_slack_an_infeasible_reference_is_reported(mobile: ControlledRobot) -> None:
    outcome = _run(
        mobile, source="circle", curve_period=6.0, duration=3.0, options=QPOptions(slack=False)
    )
    assert not outcome.metrics["tracked"]
    assert isinstance(outcome.error, InfeasibleQPError)
    assert "slack" in str(outcome.error)


def test_nan_reference_stops_with_a_clear_error(mobile: ControlledRobot) -> None:
    tracker = Tracker(mobile, ReferenceSolver())
    state = mobile.initial_state(np.zeros(10))
    with pytest.raises(NonFiniteInputError, match="reference position"):
        tracker.step(state, TaskSample(np.array([0.0, np.nan, 1.0]), np.zeros(3)), 0.0)
    state.q[4] = np.inf
    with pytest.raises(NonFiniteInputError, match="robot state"):
        tracker.step(state, TaskSample(np.zeros(3), np.zeros(3)), 0.0)


def test_persistent_singularity_stops_with_a_clear_error(mobile: ControlledRobot) -> None:
    """Arm straight up (z row of J is zero) and a target straight above: unreachable."""
    config = RunConfig(source="circle", solver="reference")
    trajectory = make_source(config, None, robot=mobile.robot).trajectory(1e-3)
    trajectory.position[:] = [0.0, -5.0, 3.0]
    trajectory.velocity[:] = 0.0
    tracker = Tracker(mobile, ReferenceSolver(diagnostics=False))
    executor = KinematicExecutor(mobile, mobile.initial_state(trajectory.initial_configuration))
    _, fault = track(trajectory, tracker, executor)
    assert isinstance(fault, SingularJacobianError)
    assert "singular" in str(fault) and fault.time is not None and fault.time >= 0.25
