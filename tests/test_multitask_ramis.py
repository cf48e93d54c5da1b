"""RAMIS three-task control (thesis Sec. 2.2): manipulability, RCM, QP, W z = l, scenario."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hocil.errors import WorldFileError
from hocil.report import check_keys
from hocil.scenarios import load_scenario
from hocil_control.kkt import kkt_system
from hocil_control.multitask.controller import QPController, TipReference, scale_into_box
from hocil_control.multitask.line_constraint import LinkThroughPoint
from hocil_control.multitask.manipulability import (
    PointManipulability,
    diamond,
    diamond_kronecker,
    vec,
)
from hocil_control.multitask.ramis import (
    JointLimits,
    NullspaceController,
    RamisWeights,
    ThreeTaskBuilder,
    place_tool,
)
from hocil_control.robots import surgical_iiwa
from hocil_control.scenarios import ramis as scenario
from hocil_control.solvers import ReferenceSolver, make_solver


def _exact(builder: ThreeTaskBuilder) -> QPController:
    return QPController(builder, ReferenceSolver())


def _capped(
    robot: surgical_iiwa.SurgicalIiwa, builder: ThreeTaskBuilder, problem, x_free: np.ndarray
):  # type: ignore[no-untyped-def]
    """Cap the fastest joint below its unconstrained rate: the box becomes active.

    Returns the builder with the capped limits, its problem at the same pose
    and reference, the capped joint and its cap (rad/s).
    """
    velocity = robot.velocity.copy()
    joint = int(np.argmax(np.abs(x_free)))
    velocity[joint] = 0.8 * abs(x_free[joint])
    limits = JointLimits(robot.lower, robot.upper, velocity)
    tight = ThreeTaskBuilder(robot.model, "tool_tip", "tool_base", robot.rcm_point, limits)
    return tight, tight.problem(problem.q, problem.reference), joint, velocity[joint]


def _initial_z(builder: ThreeTaskBuilder, problem) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The networks' start: q_dot = 0, psi = vec((J J^T)^-1), zero multipliers."""
    extra = builder.n_system - builder.n_variables
    return np.concatenate([builder.initial_guess(problem), np.zeros(extra)])


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot() -> surgical_iiwa.SurgicalIiwa:
    return surgical_iiwa.SurgicalIiwa()


@pytest.fixture(scope="module")
def builder(robot: surgical_iiwa.SurgicalIiwa) -> ThreeTaskBuilder:
    limits = JointLimits(robot.lower, robot.upper, robot.velocity)
    return ThreeTaskBuilder(
        robot.model, "tool_tip", "tool_base", robot.rcm_point, limits, RamisWeights()
    )


def _near_nominal(rng: np.random.Generator, spread: float = 0.3) -> np.ndarray:
    return surgical_iiwa.nominal_configuration() + spread * rng.standard_normal(7)


def _random_problem(builder: ThreeTaskBuilder, rng: np.random.Generator):
    """A pose near the RCM (a few mm off) and a reference near the tip."""
    below_rcm = np.array(surgical_iiwa.RCM_POINT) - [0.0, 0.0, 0.08]
    tip = below_rcm + 0.01 * rng.standard_normal(3)
    placed = place_tool(builder, tip, surgical_iiwa.nominal_configuration())
    assert placed.success
    q = placed.q + 0.003 * rng.standard_normal(7)
    reference = TipReference(tip + 0.002 * rng.standard_normal(3), 0.02 * rng.standard_normal(3))
    return builder.problem(q, reference)


# --------------------------------------------------------------------------- manipulability
def test_manipulability_gradient_and_hessian_match_finite_differences(
    robot: surgical_iiwa.SurgicalIiwa,
) -> None:
    rng = np.random.default_rng(11)
    manip = PointManipulability(robot.model, "tool_tip")
    data = robot.model.createData()
    step = 1e-6
    for _ in range(5):
        q = _near_nominal(rng)
        value = manip.evaluate(q)
        eye = np.eye(7) * step
        numeric = np.array([(manip.mu(q + e) - manip.mu(q - e)) / (2 * step) for e in eye])
        np.testing.assert_allclose(value.gradient, numeric, atol=1e-8)
        assert np.abs(value.gradient).max() > 1e-3  # not trivially zero

        def jac(qq: np.ndarray) -> np.ndarray:
            frame = robot.tool_tip_id
            return pin.computeFrameJacobian(robot.model, data, qq, frame, pin.LOCAL_WORLD_ALIGNED)[
                :3
            ]

        hess = np.stack([(jac(q + e) - jac(q - e)) / (2 * step) for e in eye], axis=2)
        np.testing.assert_allclose(value.hessian, hess, atol=1e-8)
        np.testing.assert_allclose(value.jacobian, jac(q), atol=1e-14)


def test_mu_dot_of_eq_2_50_is_the_rate_along_a_random_velocity(
    robot: surgical_iiwa.SurgicalIiwa,
) -> None:
    rng = np.random.default_rng(12)
    manip = PointManipulability(robot.model, "tool_tip")
    for _ in range(5):
        q = _near_nominal(rng)
        q_dot = rng.standard_normal(7)
        value = manip.evaluate(q)
        h = 1e-6
        numeric = (manip.mu(q + h * q_dot) - manip.mu(q - h * q_dot)) / (2 * h)
        # Eq. (2.50) written out: mu q_dot^T (J diamond h) psi.
        rate = value.mu * q_dot @ value.diamond @ value.psi
        assert rate == pytest.approx(numeric, abs=1e-8)
        assert value.rate(q_dot) == pytest.approx(rate, rel=1e-12)


def test_diamond_kronecker_formula_of_eq_2_51_and_psi_identity(
    robot: surgical_iiwa.SurgicalIiwa,
) -> None:
    rng = np.random.default_rng(13)
    value = PointManipulability(robot.model, "tool_tip").evaluate(_near_nominal(rng))
    np.testing.assert_allclose(
        diamond_kronecker(value.jacobian, value.hessian),
        diamond(value.jacobian, value.hessian),
        atol=1e-14,
    )
    # vec(I) = (I kron J J^T) psi (Eq. 2.52) and psi = vec((J J^T)^-1).
    np.testing.assert_allclose(value.kron @ value.psi, vec(np.eye(3)), atol=1e-12)
    assert value.mu == pytest.approx(np.sqrt(np.linalg.det(value.gram)), rel=1e-12)


# --------------------------------------------------------------------------- robot / RCM
def test_nominal_pose_puts_the_tool_through_the_rcm(
    robot: surgical_iiwa.SurgicalIiwa, builder: ThreeTaskBuilder
) -> None:
    q = surgical_iiwa.nominal_configuration()
    rcm = builder.rcm_constraint.evaluate(q)
    assert rcm.distance < 1e-12
    assert 0.0 < rcm.along < 1.0
    base, tip = robot.tool_points(q)
    np.testing.assert_allclose(tip, np.array(surgical_iiwa.RCM_POINT) - [0, 0, 0.08], atol=1e-12)
    assert np.linalg.norm(base - tip) == pytest.approx(robot.tool.length, rel=1e-12)
    assert robot.within_limits(q)
    assert robot.scene_collisions(q) == []
    # Pushing the tool into the patient's table is detected.
    deep = place_tool(builder, np.array([0.6, 0.0, 0.05]), q)
    assert deep.success and "table" in " ".join(robot.scene_collisions(deep.q))
    # An incision 7 mm beside the (vertical) shaft: ||E_rcm|| is that distance.
    beside = LinkThroughPoint(
        robot.model, "tool_base", "tool_tip", robot.rcm_point + np.array([0.007, 0.0, 0.0])
    )
    assert beside.evaluate(q).distance == pytest.approx(0.007, rel=1e-9)


def test_rcm_task_rows_are_independent_and_the_qp_is_solvable(
    builder: ThreeTaskBuilder,
) -> None:
    rng = np.random.default_rng(14)
    # Through the RCM, the thesis' 3-row J_rcm has rank 2 (E_rcm is normal
    # to the shaft); the builder's 2-row task keeps the equality rows
    # independent.
    on_rcm = builder.rcm_constraint.evaluate(surgical_iiwa.nominal_configuration())
    singular = np.linalg.svd(on_rcm.jacobian, compute_uv=False)
    assert singular[1] > 0.1 and singular[2] < 1e-12
    problem = _random_problem(builder, rng)
    qp = builder.qp(problem)
    assert qp.A.shape == (3 + 2 + 9, 16)
    assert np.linalg.matrix_rank(qp.A) == qp.A.shape[0]
    assert np.abs(problem.rcm_basis.T @ (problem.rcm.b - problem.rcm.a)).max() < 1e-12


# --------------------------------------------------------------------------- QP and W
def test_full_and_reduced_qp_agree_and_psi_is_the_inverse_gram(
    builder: ThreeTaskBuilder,
) -> None:
    rng = np.random.default_rng(15)
    solver = ReferenceSolver()
    for _ in range(5):
        problem = _random_problem(builder, rng)
        full = solver.solve(builder.qp(problem))
        reduced = solver.solve(builder.reduced_qp(problem))
        assert full.converged and reduced.converged
        assert full.kkt_error < 1e-9
        np.testing.assert_allclose(full.x[:7], reduced.x, atol=1e-9)
        np.testing.assert_allclose(full.x[7:], problem.tip.psi, atol=1e-9)


def test_convexity_bound_separates_psd_from_indefinite(builder: ThreeTaskBuilder) -> None:
    rng = np.random.default_rng(16)
    problem = _random_problem(builder, rng)
    bound = builder.convexity_bound(problem)
    # Table 2.3's h0 = 0.1 is far inside the convex range.
    assert bound > 10.0
    for factor, psd in ((0.99, True), (1.01, False)):
        w = RamisWeights(h0=factor * bound)
        P = builder.with_weights(w).qp(problem).P
        smallest = float(np.linalg.eigvalsh(P).min())
        assert (smallest >= -1e-9) is psd, (factor, smallest)
    assert builder.with_weights(RamisWeights(h4=0.0)).convexity_bound(problem) == 0.0


def test_nullspace_controller_equals_the_qp_when_no_bound_is_active(
    builder: ThreeTaskBuilder,
) -> None:
    rng = np.random.default_rng(17)
    qp_controller = _exact(builder)
    nullspace = NullspaceController(builder)
    for _ in range(5):
        problem = _random_problem(builder, rng)
        a = qp_controller.solve(problem)
        b = nullspace.solve(problem)
        assert a.status == "optimal" and b.status == "optimal"
        np.testing.assert_allclose(a.q_dot, b.q_dot, atol=1e-8)
        assert a.residual < 1e-9


def test_scale_into_box_keeps_direction() -> None:
    v = np.array([2.0, -0.5, 0.1])
    scaled, s = scale_into_box(v, -np.ones(3), np.ones(3))
    assert s == pytest.approx(0.5)
    np.testing.assert_allclose(scaled, 0.5 * v)
    same, s = scale_into_box(0.1 * v, -np.ones(3), np.ones(3))
    assert s == 1.0 and np.allclose(same, 0.1 * v)


@pytest.mark.parametrize("active_bound", [False, True])
def test_w_system_is_the_kkt_of_the_qp(
    robot: surgical_iiwa.SurgicalIiwa, builder: ThreeTaskBuilder, active_bound: bool
) -> None:
    neural = pytest.importorskip("hocil_control.multitask.neural")
    import daqp

    rng = np.random.default_rng(18)
    problem = _random_problem(builder, rng)
    if active_bound:
        x_free = _exact(builder).solve(problem).q_dot
        builder, problem, _, _ = _capped(robot, builder, problem, x_free)
    qp = builder.qp(problem)
    sol = ReferenceSolver().solve(qp)
    assert sol.converged
    at_bound = np.isclose(sol.x[:7], qp.lb[:7]) | np.isclose(sol.x[:7], qp.ub[:7])
    assert at_bound.any() == active_bound
    system = kkt_system(qp)
    assert isinstance(system, neural.BoundedLinearSystem)
    N = builder.n_system
    assert system.W.shape == (N, N) and N == 7 + 2 * 9 + 3 + 2
    # Multipliers from daqp (qpsolvers sign convention), lambda = -y.
    m_eq = qp.A.shape[0]
    _, _, _, info = daqp.solve(
        qp.P,
        qp.q,
        qp.A,
        np.concatenate([np.minimum(qp.ub, 1e30), qp.b]),
        np.concatenate([np.maximum(qp.lb, -1e30), qp.b]),
        np.concatenate([np.zeros(16, dtype=np.int32), np.full(m_eq, 5, dtype=np.int32)]),
    )
    y = np.asarray(info["lam"])[16:]
    z = np.concatenate([sol.x, -y])  # the Lagrangian's lambda = -y (Eq. 2.57)
    # z solves "W z = l, z in Omega" as the projection equation (the VI).
    assert system.residual(z) < 1e-9
    if active_bound:
        assert np.abs(system.W @ z - system.l).max() > 1e-3  # W z = l alone fails
    # Sign check of the thesis' W (Eq. 2.59): the symmetric part is diag(P, 0).
    sym = 0.5 * (system.W + system.W.T)
    np.testing.assert_allclose(sym[:16, :16], qp.P, atol=1e-12)
    assert np.abs(sym[16:, :]).max() < 1e-12


# --------------------------------------------------------------------------- scenario
def _short_config(**kw) -> scenario.RamisConfig:
    base = dict(
        task="sinusoid",
        sinusoid=scenario.SinusoidTask(amplitude=0.01, length=0.03, cycles=0.5),
        move_time=1.5,
        hold_time=0.3,
        dt=0.002,
        settle_time=0.5,
        controllers=("reference",),
        judged=("reference",),
        plot=False,
    )
    base.update(kw)
    return scenario.RamisConfig(**base)


def test_manipulability_term_raises_mean_mu_on_the_scenario() -> None:
    means = {}
    for h0 in (0.0, 0.1, 5.0):
        config = _short_config(weights=RamisWeights(h0=h0))
        env = scenario.setup(config)
        log = scenario.simulate(_exact(env.builder), env.builder, env.trajectory, env.q0, config.dt)
        assert log.ee_error[log.t >= config.settle_time].max() < config.ee_tolerance
        means[h0] = float(log.mu.mean())
    # h0 = 0.1 (Table 2.3) barely moves mu (drift gain h0/h1 = 0.01; about
    # +3e-8 here), but in the right direction, and the gain grows with h0
    # (to first order linearly: 50x the h0 gives about 100x the gain here).
    gain_01 = means[0.1] - means[0.0]
    gain_5 = means[5.0] - means[0.0]
    assert gain_01 > 0.0
    assert gain_5 > 20.0 * gain_01


def test_joint_limits_hold_when_sampled_with_tight_limits(
    robot: surgical_iiwa.SurgicalIiwa,
) -> None:
    config = _short_config(task="angle", angle=scenario.AngleTask(leg=0.03), move_time=1.0)
    env = scenario.setup(config)
    q0 = env.q0
    # Without limits the task moves A1 by -0.30 rad and A5 by +0.44 rad at up
    # to 0.6-1.5 rad/s; these limits cut both ranges and every speed to about
    # 60%, so every controller has to respect them.
    lower = q0 - np.array([0.2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    upper = q0 + np.array([1.0, 1.0, 1.0, 1.0, 0.3, 1.0, 1.0])
    velocity = np.array([0.35, 0.55, 0.3, 0.77, 0.5, 0.9, 1.0])
    limits = JointLimits(lower, upper, velocity, alpha=10.0)
    builder = ThreeTaskBuilder(
        robot.model, "tool_tip", "tool_base", robot.rcm_point, limits, RamisWeights()
    )
    options = scenario.solver_options(config)
    controllers: list = [
        _exact(builder),
        NullspaceController(builder),
        QPController(builder, make_solver("vprnn", options)),
    ]
    for controller in controllers:
        log = scenario.simulate(controller, builder, env.trajectory, q0, config.dt)
        assert np.all(log.q >= lower - 1e-12) and np.all(log.q <= upper + 1e-12)
        assert np.all(np.abs(log.q_dot) <= velocity + 1e-12)
        assert np.all(log.q_dot >= log.lower - 1e-12) and np.all(log.q_dot <= log.upper + 1e-12)
        # The limits did bite (otherwise the test would test nothing): some
        # periods command a joint at its merged bound, and a joint gets
        # within 2 mrad of a position limit.
        at_bound = np.isclose(log.q_dot, log.lower, atol=1e-9) | np.isclose(
            log.q_dot, log.upper, atol=1e-9
        )
        at_bound &= np.abs(log.q_dot) > 1e-6
        assert at_bound.any(axis=1).sum() > 10, controller.name
        assert np.min(np.minimum(log.q - lower, upper - log.q)) < 2e-3, controller.name


def test_scenario_files_load_and_bad_fields_are_named(tmp_path: Path) -> None:
    for name in ("ramis_sinusoid", "ramis_angle"):
        loaded = load_scenario(ROOT / "worlds" / "scenarios" / f"{name}.yaml")
        assert loaded.type == "ramis" and loaded.config.weights == RamisWeights()
        assert loaded.config.beta == 1e3
    cases = {
        "weights: {h0: 0.1, h9: 1}": "scenario.weights.h9",
        "task: circle": "scenario.task",
        "dt: -0.001": "scenario.dt",
        "controllers: [vprnn, magic]": "scenario.controllers[1]",
        "sinusoid: {amplitude: zero}": "scenario.sinusoid.amplitude",
        "initial_joint_offset: [0, 0]": "scenario.initial_joint_offset",
        "judged: [vprnn]\n  controllers: [reference]": "scenario.judged",
        "speed: 3": "scenario.speed",
        "vprnn: {proximal: -1.0}": "scenario.vprnn",
        "vprnn: {gain: 2.0}": "scenario.vprnn.gain",
    }
    for text, field in cases.items():
        path = tmp_path / "bad.yaml"
        path.write_text(f"scenario:\n  type: ramis\n  {text}\n")
        with pytest.raises(WorldFileError) as info:
            load_scenario(path)
        assert info.value.field == field, (text, info.value)


def test_scenario_run_writes_outputs_and_meets_its_bounds(tmp_path: Path) -> None:
    pytest.importorskip("hocil_control.multitask.neural")
    controllers = ("vprnn", "gradient_rnn", "nullspace", "reference")
    config = _short_config(
        controllers=controllers, judged=("vprnn", "reference"), move_time=1.2, plot=True
    )
    result = scenario.run(config, tmp_path)
    assert result.ok, result.summary
    check_keys(result.metrics)  # SI units in the keys (hocil.report)
    figures = result.metrics["controllers"]
    for name in ("vprnn", "nullspace", "reference"):
        assert figures[name]["ee_error_steady_max_m"] < 2e-4, name
        assert figures[name]["rcm_error_steady_max_m"] < 5e-4, name
    for name in controllers:
        assert figures[name]["limits_ok"]
        assert figures[name]["merged_bound_violation_rad_s"] == 0.0
        assert figures[name]["scene_collision_samples"] == 0
        assert (tmp_path / f"ramis_{name}.csv").stat().st_size > 0
    assert figures["reference"]["solve_time_ratio"] == 1.0
    for file in ("ramis_errors.png", "ramis_path.png"):
        assert (tmp_path / file).stat().st_size > 0
    header = (tmp_path / "ramis_reference.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "ee_error_m", "rcm_error_m", "mu"]


def test_angle_trajectory_stops_at_the_corner() -> None:
    traj = scenario.AngleTrajectory(np.zeros(3), scenario.AngleTask(), 2.0, 0.0)
    corners = traj.corners()
    at_apex = traj.reference(1.0)
    np.testing.assert_allclose(at_apex.position, corners[1], atol=1e-12)
    assert np.linalg.norm(at_apex.velocity) < 1e-12
    edge = corners[1] - corners[0]
    cos = edge @ (corners[2] - corners[1]) / np.linalg.norm(edge) ** 2
    assert cos == pytest.approx(0.0, abs=1e-12)  # 90 degree opening
    # Velocity is the derivative of position (central difference).
    h = 1e-6
    for t in (0.3, 1.4):
        numeric = (traj.reference(t + h).position - traj.reference(t - h).position) / (2 * h)
        np.testing.assert_allclose(traj.reference(t).velocity, numeric, atol=1e-8)
    sine = scenario.SinusoidTrajectory(np.zeros(3), scenario.SinusoidTask(), 3.0, 0.0)
    for t in (0.7, 2.1):
        numeric = (sine.reference(t + h).position - sine.reference(t - h).position) / (2 * h)
        np.testing.assert_allclose(sine.reference(t).velocity, numeric, atol=1e-8)


# --------------------------------------------------------------------------- neural solvers
def _interior_problems(builder: ThreeTaskBuilder, seeds: range):
    for seed in seeds:
        problem = _random_problem(builder, np.random.default_rng(100 + seed))
        step = _exact(builder).solve(problem)
        assert step.status == "optimal"
        yield problem, step.q_dot


def test_neural_solvers_converge_to_the_reference_solution(
    robot: surgical_iiwa.SurgicalIiwa, builder: ThreeTaskBuilder
) -> None:
    neural = pytest.importorskip("hocil_control.multitask.neural")
    from hocil_control.multitask.ramis import RNN_WEIGHTS

    # Tolerance on q_dot (rad/s) and psi: 1e-6, for a natural residual of 1e-9.
    # The scenario's settings (proximal weight 1e-4: see SOLVER_DEFAULTS).
    options = scenario.RamisConfig().solver_options
    cases = [
        (builder, neural.VPRNNSolver(neural.VPRNNConfig(**options("vprnn")))),
        (builder, neural.VPZNNSolver(neural.VPZNNConfig(**options("vpznn")))),
        # The gradient RNN is run with its own Table 2.3 weights: with the
        # VPRNN's (h1 = 10) its linear rate is 1 - 2e-6 per step (the saddle
        # point's smallest mode is sigma_min([J_T; J_rcm])^2 / h1 ~ 7e-5).
        (builder.with_weights(RNN_WEIGHTS), neural.GradientRNNSolver()),
    ]
    for case_builder, solver in cases:
        for problem, x_ref in _interior_problems(case_builder, range(3)):
            system = kkt_system(case_builder.qp(problem))
            solver.reset()
            out = solver.solve(system, z0=_initial_z(case_builder, problem))
            assert out.converged, (solver.name, out.residual, out.iterations)
            np.testing.assert_allclose(out.z[:7], x_ref, atol=1e-6, err_msg=solver.name)
            np.testing.assert_allclose(out.z[7:16], problem.tip.psi, atol=1e-6)


def test_vprnn_matches_the_reference_with_an_active_joint_bound(
    robot: surgical_iiwa.SurgicalIiwa, builder: ThreeTaskBuilder
) -> None:
    neural = pytest.importorskip("hocil_control.multitask.neural")
    problem, x_free = next(_interior_problems(builder, range(1, 2)))
    tight, problem, joint, cap = _capped(robot, builder, problem, x_free)
    step = _exact(tight).solve(problem)
    assert step.status == "optimal"
    x_ref = step.q_dot
    assert abs(abs(x_ref[joint]) - cap) < 1e-12  # the bound is active
    solver = neural.VPRNNSolver(
        neural.VPRNNConfig(**scenario.RamisConfig().solver_options("vprnn"))
    )
    out = solver.solve(kkt_system(tight.qp(problem)), z0=_initial_z(tight, problem))
    assert out.converged
    # The box multiplier's row makes the problem worse conditioned: 1e-5 rad/s.
    np.testing.assert_allclose(out.z[:7], x_ref, atol=1e-5)
    assert np.all(out.z[:7] <= problem.bounds.upper + 1e-9)
    assert np.all(out.z[:7] >= problem.bounds.lower - 1e-9)


def test_vprnn_converges_online_from_a_random_start_near_the_rcm() -> None:
    pytest.importorskip("hocil_control.multitask.neural")
    config = _short_config(task="angle", controllers=("vprnn",), judged=("vprnn",))
    env = scenario.setup(config)
    rng = np.random.default_rng(21)
    offset = rng.standard_normal(3)
    start = env.trajectory.reference(0.0).position + 0.01 * offset / np.linalg.norm(offset)
    q0 = place_tool(env.builder, start, env.q_path_start).q + 0.003 * rng.standard_normal(7)
    controller = scenario.make_controller("vprnn", config, env)
    log = scenario.simulate(controller, env.builder, env.trajectory, q0, config.dt)
    assert log.ee_error[0] > 5e-3 and log.rcm_error[0] > 5e-4  # really off the path
    # exp(-k t) with k = 5 /s takes ln(50)/5 = 0.78 s from 10 mm to 0.2 mm.
    t_conv = scenario.convergence_time(log, config.ee_tolerance, config.rcm_tolerance)
    assert t_conv < 1.0, t_conv
    assert np.median(log.residual[log.t > t_conv]) < 1e-8


def test_tnn_controller_meets_the_scenario_bounds() -> None:
    """The TNN on the three-task QP (settled on the first period, then 60 steps per period).

    Measured on this short sine: steady-state E_end and ||E_rcm|| equal to the
    exact QP's to 1e-9 m.
    """
    config = _short_config(controllers=("tnn", "reference"), judged=("tnn", "reference"))
    result = scenario.run(config, None)
    assert result.ok, result.summary
    tnn, exact = (result.metrics["controllers"][name] for name in ("tnn", "reference"))
    assert tnn["ee_error_steady_max_m"] <= 2e-4 and tnn["rcm_error_steady_max_m"] <= 5e-4
    assert tnn["ee_error_steady_max_m"] == pytest.approx(exact["ee_error_steady_max_m"], abs=1e-6)
    assert tnn["limits_ok"] and tnn["soft_periods"] == 0
