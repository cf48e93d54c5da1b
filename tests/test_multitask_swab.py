"""OP-swab robot (thesis Sec. 2.1): MPA model, calibration, 9-DOF kinematics, OCC, QP, scenario."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hocil.errors import WorldFileError
from hocil.registry import UnknownNameError
from hocil.report import check_keys
from hocil.scenarios import load_scenario
from hocil_control.kkt import kkt_system
from hocil_control.multitask import mpa
from hocil_control.multitask.controller import QPController, TipReference
from hocil_control.multitask.op_swab import (
    OpSwabQPBuilder,
    OpSwabWeights,
    SwabKinematics,
    solve_configuration,
)
from hocil_control.robots.rfc_swab import JOINT_NAMES, build_rfc_swab
from hocil_control.scenarios import op_swab as scenario
from hocil_control.solvers import ReferenceSolver, SolverOptions, make_solver

OCC = np.array([0.52, 0.11, 0.80])
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def kinematics() -> SwabKinematics:
    return SwabKinematics(OCC)


@pytest.fixture(scope="module")
def start(kinematics: SwabKinematics) -> np.ndarray:
    """A configuration with the tip at the palate and the rod through the OCC point."""
    seed = np.append(kinematics.robot.nominal, 30.0)
    solved = solve_configuration(kinematics, OCC + np.array([0.085, 0.0, 0.008]), seed)
    assert solved.tip_error < 1e-9 and solved.occ_error < 1e-9
    return solved.q


def _random_configurations(kin: SwabKinematics, rng: np.random.Generator, count: int):
    """Configurations around the nominal pose, inside the limits."""
    base = np.append(kin.robot.nominal, 30.0)
    scale = np.array([0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.03, 1.0, 40.0])
    for _ in range(count):
        yield np.clip(base + scale * rng.uniform(-1, 1, 9), kin.lower + 1e-3, kin.upper - 1e-3)


# ------------------------------------------------------------------------- MPA
@pytest.mark.parametrize("pressure", [4.6, 4.5653, 5.0, 17.0, 60.0, 119.0])
def test_mpa_tip_derivative_matches_central_differences(pressure: float) -> None:
    model = mpa.MPAModel()
    step = 1e-4  # kPa
    plus = model.tip(pressure + step).position
    minus = model.tip(pressure - step).position
    numeric = (plus - minus) / (2 * step)
    np.testing.assert_allclose(model.tip(pressure).dposition_dpressure, numeric, atol=1e-11)


def test_mpa_series_branch_is_continuous_with_the_closed_form() -> None:
    # theta/2 = 1e-3 rad is where the Dirichlet ratio switches to its series.
    switch = (math.degrees(2e-3) - mpa.THETA_OFFSET_DEG) / mpa.THETA_SLOPE_DEG_PER_KPA
    model = mpa.MPAModel()
    below, above = model.tip(switch - 1e-9), model.tip(switch + 1e-9)
    np.testing.assert_allclose(below.position, above.position, atol=1e-12)
    np.testing.assert_allclose(below.dposition_dpressure, above.dposition_dpressure, atol=1e-10)


def test_mpa_reproduces_equations_2_5_and_2_6() -> None:
    n = mpa.MPAParameters().n_chambers
    for pressure in (5.0, 30.0, 80.0, 120.0):
        # Eq. (2.6) is 2 gamma / n of Eq. (2.5), per chamber, in degrees (5 printed digits).
        assert mpa.theta_deg(pressure) == pytest.approx(
            2.0 * mpa.gamma_deg(pressure) / n, abs=5e-6 * pressure + 1e-5
        )
        tip = mpa.MPAModel().tip(pressure)
        # Eq. (2.1): beta = n theta = 2 gamma, and the chord of Eq. (2.3) points at gamma.
        assert math.degrees(tip.beta) == pytest.approx(n * mpa.theta_deg(pressure), rel=1e-12)
    assert mpa.gamma_deg(100.0) == pytest.approx(15.300615, abs=1e-9)
    assert mpa.theta_deg(100.0) == pytest.approx(2.78193, abs=1e-9)
    # No bending at theta = 0 (P = 4.565 kPa): the straight MPA has y = l_f (h = l_f - n c).
    straight = mpa.MPAModel().tip(-mpa.THETA_OFFSET_DEG / mpa.THETA_SLOPE_DEG_PER_KPA)
    np.testing.assert_allclose(straight.position, [0.0, 0.0, 0.080], atol=1e-15)


def test_mpa_tip_matches_the_chamber_polygon() -> None:
    """Eq. (2.4) equals the polygon of n segments c' plus the straight tip along beta."""
    model = mpa.MPAModel()
    for pressure in (20.0, 70.0, 120.0):
        points = model.centerline(pressure)
        tip = model.tip(pressure)
        last_vertex = points[-2]
        distal = tip.position - last_vertex
        assert np.linalg.norm(distal) == pytest.approx(model.params.h, rel=1e-12)
        assert math.atan2(distal[0], distal[2]) == pytest.approx(tip.beta, rel=1e-12)
        chord = last_vertex
        assert math.atan2(chord[0], chord[2]) == pytest.approx(0.5 * tip.beta, rel=1e-12)


def test_mpa_parameters_are_validated() -> None:
    with pytest.raises(mpa.ModelParameterError, match="chamber_length"):
        mpa.MPAParameters(chamber_length=-1.0)
    with pytest.raises(mpa.ModelParameterError, match="pressure_min"):
        mpa.MPAParameters(pressure_min=50.0, pressure_max=40.0)
    with pytest.raises(mpa.ModelParameterError, match="tip_length"):
        mpa.MPAParameters(length=0.04)
    with pytest.raises(mpa.ModelParameterError, match="finite"):
        mpa.MPAModel().tip(float("nan"))


def test_force_sensing_calibration_matches_equation_2_7() -> None:
    assert mpa.no_load_voltage(0.0) == pytest.approx(2770.571)
    assert mpa.no_load_voltage(100.0) == pytest.approx(2770.571 - 1069.3)
    assert mpa.force_from_voltage_change(0.0) == pytest.approx(0.88828)
    assert mpa.force_from_voltage_change(1000.0) == pytest.approx(44.66828)
    forces = np.array([0.0, 50.0, 150.0])
    np.testing.assert_allclose(
        mpa.force_from_voltage_change(mpa.voltage_change_from_force(forces)), forces
    )
    # 150 mN (Table 2.1) pressed at 60 kPa: the reading minus the pressure's share.
    pressure = 60.0
    reading = mpa.no_load_voltage(pressure) + mpa.voltage_change_from_force(150.0)
    assert mpa.estimate_contact_force(reading, pressure) == pytest.approx(150.0)
    # Without compensation the same reading, against the 0 kPa baseline, is wrong by 10.693 * 60 mV.
    wrong = mpa.force_from_voltage_change(reading - mpa.no_load_voltage(0.0))
    assert wrong == pytest.approx(150.0 - 0.04378 * 10.693 * 60.0)


# ------------------------------------------------------------------- robot model
def test_rfc_robot_model_and_nominal_pose() -> None:
    robot = build_rfc_swab()
    assert robot.model.nq == robot.model.nv == 8
    assert JOINT_NAMES[-1] == "mpa_pressure" and len(JOINT_NAMES) == 9
    np.testing.assert_allclose(robot.lower[6:], [0.0, -math.radians(150)])
    np.testing.assert_allclose(robot.upper[6:], [0.08, math.radians(150)])
    assert robot.self_collisions(robot.nominal) == []
    kin = SwabKinematics(OCC, robot=robot)
    a, b = kin.rod_points(np.append(robot.nominal, 30.0))
    np.testing.assert_allclose((b - a) / np.linalg.norm(b - a), [1.0, 0.0, 0.0], atol=1e-9)
    assert np.linalg.norm(b - a) == pytest.approx(robot.params.rod_length)
    # Folding the arm onto itself must be detected.
    folded = robot.nominal.copy()
    folded[2] = 3.0
    assert robot.self_collisions(folded)


# ---------------------------------------------------------------- 9-DOF kinematics
def test_full_jacobian_and_occ_jacobian_match_central_differences(
    kinematics: SwabKinematics,
) -> None:
    rng = np.random.default_rng(11)
    steps = np.array([1e-6] * 8 + [1e-4])
    for q in _random_configurations(kinematics, rng, 6):
        state = kinematics.evaluate(q)
        tip_fd = np.empty((3, 9))
        occ_fd = np.empty((3, 9))
        for i in range(9):
            dq = np.zeros(9)
            dq[i] = steps[i]
            plus, minus = kinematics.evaluate(q + dq), kinematics.evaluate(q - dq)
            tip_fd[:, i] = (plus.tip - minus.tip) / (2 * steps[i])
            occ_fd[:, i] = (plus.occ.error - minus.occ.error) / (2 * steps[i])
        np.testing.assert_allclose(state.tip_jacobian, tip_fd, atol=1e-8)
        np.testing.assert_allclose(state.occ.jacobian, occ_fd, atol=1e-8)
        np.testing.assert_allclose(kinematics.tip_position(q), state.tip, atol=1e-15)
        # The pressure column is the MPA's derivative rotated into the world.
        assert np.linalg.norm(state.tip_jacobian[:, 8]) > 2e-4


def test_occ_jacobian_has_rank_two_on_the_constraint(
    kinematics: SwabKinematics, start: np.ndarray
) -> None:
    """Why the OCC equality uses two rows: the printed 3-row J_occ is rank 2 at E = 0."""
    state = kinematics.evaluate(start)
    singular = np.linalg.svd(state.occ.jacobian, compute_uv=False)
    assert singular[2] < 1e-9 * singular[0]
    assert np.linalg.svd(state.occ_jacobian, compute_uv=False)[1] > 0.1
    # The projected error keeps all of E (E is perpendicular to the rod).
    rng = np.random.default_rng(2)
    q = next(_random_configurations(kinematics, rng, 1))
    off = kinematics.evaluate(q)
    assert np.linalg.norm(off.occ_error) == pytest.approx(off.occ.distance, rel=1e-12)
    basis = off.occ_basis
    np.testing.assert_allclose(basis.T @ basis, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(basis.T @ (off.occ.b - off.occ.a), 0.0, atol=1e-12)


# ------------------------------------------------------------------------ the QP
def _problems(kin: SwabKinematics, start: np.ndarray, count: int, seed: int):
    """Periods near the palate: OCC errors up to ~1.5 mm, tip errors up to 1 mm, 5 mm/s.

    Feasible for Eq. (2.23): the rod pivots about the mouth, so ``A = [J; J_o]``
    has singular values of only ~0.015 m/rad, and a large error times
    ``k1 = k2 = 10`` would need joint speeds beyond the limits.
    """
    rng = np.random.default_rng(seed)
    builder = OpSwabQPBuilder(kin)
    for _ in range(count):
        scale = np.array([0.002] * 6 + [0.002, 0.05, 3.0])
        q = np.clip(start + scale * rng.uniform(-1, 1, 9), kin.lower, kin.upper)
        state = kin.evaluate(q)
        target = state.tip + rng.uniform(-0.001, 0.001, 3)
        yield builder, builder.problem(state, target, rng.uniform(-0.005, 0.005, 3))


def test_op_swab_qp_solution_meets_the_equalities_and_ignores_the_penalties(
    kinematics: SwabKinematics, start: np.ndarray
) -> None:
    solver = ReferenceSolver()
    plain = OpSwabQPBuilder(kinematics, OpSwabWeights(eps0=0.1, eps1=1e-9, eps2=1e-9))
    for builder, problem in _problems(kinematics, start, 20, seed=5):
        qp = builder.qp(problem)
        assert qp.A.shape == (5, 9) and qp.P.shape == (9, 9)
        solution = solver.solve(qp)
        assert solution.converged, solution.status
        x = solution.x
        np.testing.assert_allclose(
            problem.constraint_matrix @ x, problem.constraint_target, atol=1e-10
        )
        assert np.all(x >= problem.bounds.lower - 1e-12) and np.all(
            x <= problem.bounds.upper + 1e-12
        )
        # Eq. (2.23) = Eq. (2.19) with W = eps0 I: the penalties vanish on the feasible set.
        other = solver.solve(plain.qp(problem))
        np.testing.assert_allclose(x, other.x, atol=1e-8)


def test_reference_controller_falls_back_to_the_penalty_qp_when_infeasible(
    kinematics: SwabKinematics, start: np.ndarray
) -> None:
    controller = QPController(OpSwabQPBuilder(kinematics), ReferenceSolver())
    state = kinematics.evaluate(start)
    far = state.tip + np.array([0.0, 0.05, 0.0])  # 5 cm: 0.5 m/s of feedback
    step = controller.step(start, TipReference(far, np.zeros(3)))
    assert step.soft and step.status == "soft"
    lo, hi = step.problem.bounds.lower, step.problem.bounds.upper
    assert np.all(step.q_dot >= lo) and np.all(step.q_dot <= hi)
    # The penalty QP still moves the tip towards the target.
    assert (step.problem.state.tip_jacobian @ step.q_dot) @ (far - state.tip) > 0.0


def test_kkt_system_is_monotone_and_solved_by_the_reference_solution(
    kinematics: SwabKinematics, start: np.ndarray
) -> None:
    import daqp

    for builder, problem in _problems(kinematics, start, 10, seed=8):
        system = kkt_system(builder.qp(problem))
        W, rhs = system.W, system.l
        assert W.shape == (14, 14) and rhs.shape == (14,)
        assert np.linalg.eigvalsh(W + W.T).min() > -1e-12
        qp = builder.qp(problem)
        rows = qp.A
        upper = np.concatenate([qp.ub, qp.b])
        lower = np.concatenate([qp.lb, qp.b])
        sense = np.zeros(14, dtype=np.int32)
        sense[9:] = 5
        x, _, flag, info = daqp.solve(qp.P, qp.q, rows, upper, lower, sense)
        assert flag == 1
        # daqp's multipliers: H x - g + A^T lam_eq + lam_box = 0, so xi = -lam_eq.
        z = np.concatenate([x, -np.asarray(info["lam"])[9:]])
        lo = np.concatenate([problem.bounds.lower, np.full(5, -np.inf)])
        hi = np.concatenate([problem.bounds.upper, np.full(5, np.inf)])
        natural = z - np.clip(z - (W @ z - rhs), lo, hi)
        assert np.abs(natural).max() < 1e-9


def test_neural_solvers_converge_to_the_reference_solution_and_vpznn_tracks_it() -> None:
    """Settled on the first period, both networks match daqp; online, only the VP-ZNN keeps up.

    Tolerances on ``q_dot`` (rad/s, m/s, kPa/s): 1e-6 after settling (the
    networks stop at a natural residual of 1e-9; ``W`` has a condition
    number of about 1e4), 1e-6 online for the VP-ZNN (measured 2e-8), and
    the gradient RNN's online lag, which the VP-ZNN's feed-forward removes,
    must be at least 1e3 times the VP-ZNN's disagreement.
    """
    pytest.importorskip("hocil_control.multitask.neural")
    config = scenario.OpSwabConfig(hold_start=0.05, segment_durations=(1.0, 1.0))
    env = scenario.setup(config)
    worst: dict[str, float] = {}
    # A 10 ms network step: the exact zeroing step is stable for any step, and
    # the settling of mu exp(t) (about 8 s of network time) then takes 800 steps.
    vpznn = {**scenario.VPZNN_DEFAULTS, "mu": 0.01, "dt": 0.01}
    for kind, options in (("vpznn", vpznn), ("gradient_rnn", {})):
        solver = make_solver(kind, SolverOptions(period=config.dt, config={kind: options}))
        network = QPController(env.builder, solver)
        reference = QPController(env.builder, ReferenceSolver())
        q = env.q0.copy()
        worst[kind] = 0.0
        for k in range(150):
            tip = TipReference(*env.trajectory(k * config.dt))
            ours = network.step(q, tip)
            exact = reference.step(q, tip)
            gap = float(np.abs(ours.q_dot - exact.q_dot).max())
            if k == 0:
                assert ours.settled and gap < 1e-6, (kind, gap)
            else:
                worst[kind] = max(worst[kind], gap)
            q = q + config.dt * ours.q_dot
    assert worst["vpznn"] < 1e-6
    assert worst["gradient_rnn"] > 1e3 * worst["vpznn"]


# -------------------------------------------------------------------- limits
def test_merged_bounds_keep_every_joint_in_range_when_sampled(kinematics: SwabKinematics) -> None:
    builder = OpSwabQPBuilder(kinematics)
    dt = 1.0 / builder.gains.sigma  # the largest period Eq. (2.12) is safe for
    rng = np.random.default_rng(4)
    state = kinematics.evaluate(np.append(kinematics.robot.nominal, 30.0))
    for _ in range(2000):
        # Near and at the limits, where the position terms of Eq. (2.12) bind.
        q = kinematics.lower + (kinematics.upper - kinematics.lower) * rng.beta(0.3, 0.3, 9)
        state.q = q
        bounds = builder.problem(state, state.tip, np.zeros(3)).bounds
        for q_dot in (bounds.lower, bounds.upper, rng.uniform(bounds.lower, bounds.upper)):
            nxt = q + dt * q_dot
            assert np.all(nxt >= kinematics.lower - 1e-12) and np.all(
                nxt <= kinematics.upper + 1e-12
            )
        assert np.all(bounds.upper <= kinematics.velocity) and np.all(
            bounds.lower >= -kinematics.velocity
        )


# ------------------------------------------------------------------- scenario
def test_minimum_jerk_reference() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.02, -0.01]])
    traj = scenario.PiecewiseMinimumJerk(points, np.array([1.0, 2.0]), hold_start=0.5)
    for t, expected in ((0.0, points[0]), (0.5, points[0]), (1.5, points[1]), (3.5, points[2])):
        position, velocity = traj(t)
        np.testing.assert_allclose(position, expected, atol=1e-15)
        np.testing.assert_allclose(velocity, 0.0, atol=1e-15)
    for t in np.linspace(0.51, 3.49, 17):
        h = 1e-6
        numeric = (traj(t + h)[0] - traj(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(traj(t)[1], numeric, atol=1e-7)
        # Every point lies on one of the two straight segments.
        p = traj(t)[0]
        k = 0 if t < 1.5 else 1
        seg = points[k + 1] - points[k]
        assert np.linalg.norm(np.cross(p - points[k], seg)) < 1e-12


def test_short_scenario_tracks_with_the_occ_constraint(tmp_path: Path) -> None:
    config = scenario.OpSwabConfig(
        controllers=("reference",),
        accept=("reference",),
        dt=0.005,
        segment_durations=(1.0, 1.0),
        hold_start=0.4,
        hold_end=0.1,
    )
    result = scenario.run(config, tmp_path)
    assert result.ok, result.summary
    check_keys(result.metrics)  # SI units in the keys (hocil.report)
    m = result.metrics["controllers"]["reference"]
    assert m["ee_error_steady_max_m"] < 2e-4 and m["occ_error_steady_max_m"] < 5e-4
    assert m["positions_within_limits"] and m["velocities_within_bounds"]
    assert 0.0 < m["occ_along_min_fraction"] <= m["occ_along_max_fraction"] < 1.0
    assert m["mouth_ratio_max"] < 1.0
    assert (tmp_path / "op_swab.png").is_file()
    header = (tmp_path / "op_swab_reference.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x_d", "y_d"] and "d_mpa_pressure" in header


def test_a_tight_bound_fails_the_scenario() -> None:
    config = scenario.OpSwabConfig(
        controllers=("reference",),
        accept=("reference",),
        dt=0.005,
        segment_durations=(0.3, 0.3),
        hold_start=0.2,
        hold_end=0.0,
        settle_time=0.0,  # the initial 3 mm error is inside the "steady state"
    )
    result = scenario.run(config, None)
    assert not result.ok
    assert any("steady-state tip error" in line for line in result.metrics["failures"])


def test_bundled_scenario_file_loads() -> None:
    loaded = load_scenario(REPO / "worlds" / "scenarios" / "op_swab.yaml")
    assert loaded.type == "op_swab"
    cfg = loaded.config
    assert (cfg.eps0, cfg.eps1, cfg.eps2, cfg.mu, cfg.k1, cfg.k2) == (
        0.1,
        10.0,
        10.0,
        0.01,
        10.0,
        10.0,
    )


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ("dt: -0.001", "scenario.dt"),
        ("phantom: {mouth_width: 0}", "scenario.phantom.mouth_width"),
        ("phantom: {palate: [0.08, 0.0]}", "scenario.phantom.palate"),
        ("phantom: {left_tonsil: [-0.09, 0.017, 0.0]}", "scenario.phantom.left_tonsil[0]"),
        ("controllers: [reference, pinv]", "scenario.controllers[1]"),
        ("segment_durations: [3.0]", "scenario.segment_durations"),
        ("no_such_key: 1", "scenario.no_such_key"),
        ("joint_weights: [1, 1, 1]", "scenario.joint_weights"),
        ("sigma: 1000.0", "scenario.sigma"),
        ("vpznn: {bogus: 1}", "scenario.vpznn.bogus"),
        ("gradient_rnn: {mu: -5.0}", "scenario.gradient_rnn.mu"),
    ],
)
def test_bad_scenario_field_is_named(tmp_path: Path, body: str, field: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(f"scenario:\n  type: op_swab\n  {body}\n")
    with pytest.raises(WorldFileError) as info:
        load_scenario(path)
    assert info.value.field == field
    assert str(path) in str(info.value)


def test_unreachable_target_is_reported(kinematics: SwabKinematics) -> None:
    config = scenario.OpSwabConfig()
    config.phantom.left_tonsil = np.array([0.6, 0.017, -0.004])
    with pytest.raises(scenario.ScenarioSetupError, match="left_tonsil"):
        scenario.setup(config)


def test_controller_kind_is_validated() -> None:
    with pytest.raises(UnknownNameError, match="pinv"):
        make_solver("pinv")


def test_tnn_controller_meets_the_scenario_bounds() -> None:
    """The TNN on the OP-swab QP, settled on the first period (2 ms control period)."""
    config = scenario.OpSwabConfig(
        controllers=("tnn", "reference"),
        accept=("tnn", "reference"),
        segment_durations=(1.0, 1.0),
        hold_start=0.4,
        hold_end=0.1,
        plots=False,
    )
    result = scenario.run(config, None)
    assert result.ok, result.summary
    m = result.metrics["controllers"]["tnn"]
    assert m["ee_error_steady_max_m"] <= 2e-4 and m["occ_error_steady_max_m"] <= 5e-4
    assert m["settle_iterations"] > 0 and m["infeasible_periods"] == 0
