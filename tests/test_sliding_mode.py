"""Tests of the fuzzy adaptive sliding-mode controller (thesis Sec. 3.2.3) and its scenario."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hocil.errors import ModelParameterError, SingularJacobianError, WorldFileError
from hocil.report import check_keys
from hocil.scenarios import fuzzy_smc_reference, load_scenario
from hocil.world import Obstacle
from hocil_control.robots.iiwa_arm import (
    IIWA14_TORQUE_LIMITS,
    IiwaArmSpec,
    build_iiwa_arm,
    iiwa_arm_mjcf,
)
from hocil_control.scenarios.fuzzy_smc import (
    FuzzyConfig,
    FuzzySmcConfig,
    ObstacleSpec,
    TrajectoryConfig,
    run,
)
from hocil_control.sliding_mode import (
    FuzzyApproximator,
    FuzzyBasis,
    FuzzySlidingModeController,
    NullSpacePosture,
    SlidingModeGains,
    cartesian_dynamics,
    project_to_ball,
    saturation,
)

ROOT = Path(__file__).resolve().parent.parent
Q0 = np.array([-0.5, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def arm():
    return build_iiwa_arm(IiwaArmSpec(armature=0.1, tool_length=0.12, tool_mass=0.1))


def _states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(Q0 + rng.uniform(-0.6, 0.6, 7), rng.uniform(-1.0, 1.0, 7)) for _ in range(n)]


def _tip(arm, q: np.ndarray) -> np.ndarray:
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, q)
    return np.array(data.oMf[arm.tcp_frame_id].translation)


# ------------------------------------------------------------- dynamics
def test_cartesian_model_reproduces_task_acceleration(arm) -> None:
    """Eq. (3.39): B_x X_ddot + H_x = J_bar^T tau, with X_ddot = J q_ddot + J_dot q_dot."""
    model = arm.model
    data = model.createData()
    rng = np.random.default_rng(1)
    for q, v in _states(6, 2):
        cs = cartesian_dynamics(model, data, arm.tcp_frame_id, q, v)
        tau = rng.normal(0.0, 20.0, 7)
        qdd = pin.aba(model, model.createData(), q, v, tau)
        xdd = cs.J @ qdd + cs.Jdot_qd
        # Independent: Pinocchio's classical acceleration of the tip.
        ref = model.createData()
        pin.forwardKinematics(model, ref, q, v, qdd)
        pin.updateFramePlacements(model, ref)
        acc = pin.getFrameClassicalAcceleration(
            model, ref, arm.tcp_frame_id, pin.LOCAL_WORLD_ALIGNED
        ).linear
        np.testing.assert_allclose(xdd, acc, atol=1e-10)
        np.testing.assert_allclose(cs.Bx @ xdd + cs.Hx, cs.Jbar.T @ tau, rtol=1e-9, atol=1e-9)
        # tau = J^T F + N^T tau0 realises F whatever the null-space torque is.
        force = rng.normal(0.0, 10.0, 3)
        tau = cs.J.T @ force + cs.null_space_torque(rng.normal(0.0, 10.0, 7))
        qdd = pin.aba(model, model.createData(), q, v, tau)
        np.testing.assert_allclose(
            cs.Bx @ (cs.J @ qdd + cs.Jdot_qd) + cs.Hx, force, rtol=1e-9, atol=1e-9
        )


def test_cartesian_terms_against_direct_and_finite_differences(arm) -> None:
    model = arm.model
    data = model.createData()
    h = 1e-5
    for q, v in _states(4, 3):
        cs = cartesian_dynamics(model, data, arm.tcp_frame_id, q, v)
        np.testing.assert_allclose(cs.x, _tip(arm, q), atol=1e-12)
        J_fd = np.column_stack(
            [(_tip(arm, q + h * e) - _tip(arm, q - h * e)) / (2 * h) for e in np.eye(7)]
        )
        np.testing.assert_allclose(cs.J, J_fd, atol=1e-8)
        # With q_ddot = 0 the tip's acceleration is J_dot q_dot.
        hs = 1e-4
        acc_fd = (_tip(arm, q + hs * v) - 2 * cs.x + _tip(arm, q - hs * v)) / hs**2
        np.testing.assert_allclose(cs.Jdot_qd, acc_fd, atol=2e-5)
        B = pin.crba(model, model.createData(), q)
        B = np.triu(B) + np.triu(B, 1).T
        np.testing.assert_allclose(cs.B, B, atol=1e-12)
        np.testing.assert_allclose(cs.h, pin.rnea(model, model.createData(), q, v, np.zeros(7)))
        Bx = np.linalg.inv(cs.J @ np.linalg.solve(B, cs.J.T))
        np.testing.assert_allclose(cs.Bx, Bx, rtol=1e-10)
        np.testing.assert_allclose(cs.Jbar, np.linalg.solve(B, cs.J.T) @ Bx, rtol=1e-9, atol=1e-12)


def test_singular_jacobian_raises(arm) -> None:
    # Arm straight up: every joint moves the tip along x or not at all (rank 1).
    with pytest.raises(SingularJacobianError):
        cartesian_dynamics(
            arm.model, arm.model.createData(), arm.tcp_frame_id, np.zeros(7), np.zeros(7)
        )


# --------------------------------------------------------------- models
def test_mujoco_model_matches_pinocchio() -> None:
    plant = build_iiwa_arm(
        IiwaArmSpec(tool_length=0.12, tool_mass=0.1, payload_mass=1.0, armature=0.1)
    )
    mjcf = iiwa_arm_mjcf(plant, obstacles=[Obstacle.sphere("ob", (0.5, 0.0, 0.5), 0.04)])
    mm = mujoco.MjModel.from_xml_string(mjcf.xml)
    data = mujoco.MjData(mm)
    assert mm.nu == 7 and np.allclose(mm.actuator_ctrlrange[:, 1], IIWA14_TORQUE_LIMITS)
    np.testing.assert_allclose(mm.dof_damping, 0.5)
    for q, v in _states(4, 4):
        data.qpos[:] = q
        data.qvel[:] = v
        mujoco.mj_forward(mm, data)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(mm, data, M)
        pdata = plant.model.createData()
        B = pin.crba(plant.model, pdata, q)
        np.testing.assert_allclose(M, np.triu(B) + np.triu(B, 1).T, atol=1e-12)
        np.testing.assert_allclose(
            data.qfrc_bias, pin.nonLinearEffects(plant.model, pdata, q, v), atol=1e-10
        )
        np.testing.assert_allclose(data.site(mjcf.ee_site).xpos, _tip(plant, q), atol=1e-12)


def _iiwa_stack_urdf() -> str:
    """The iiwa_stack iiwa14.xacro chain (its link frames, its inertial values, no tool)."""
    pi = math.pi
    joints = [
        ((0, 0, 0.1575), (0, 0, 0)),
        ((0, 0, 0.2025), (pi / 2, 0, pi)),
        ((0, 0.2045, 0), (pi / 2, 0, pi)),
        ((0, 0, 0.2155), (pi / 2, 0, 0)),
        ((0, 0.1845, 0), (-pi / 2, pi, 0)),
        ((0, 0, 0.2155), (pi / 2, 0, 0)),
        ((0, 0.081, 0), (-pi / 2, pi, 0)),
    ]
    inertials = [
        (4.0, (0, -0.03, 0.12), (0.1, 0.09, 0.02)),
        (4.0, (0.0003, 0.059, 0.042), (0.05, 0.018, 0.044)),
        (3.0, (0, 0.03, 0.13), (0.08, 0.075, 0.01)),
        (2.7, (0, 0.067, 0.034), (0.03, 0.01, 0.029)),
        (1.7, (0.0001, 0.021, 0.076), (0.02, 0.018, 0.005)),
        (1.8, (0, 0.0006, 0.0004), (0.005, 0.0036, 0.0047)),
        (0.3, (0, 0, 0.02), (0.001, 0.001, 0.001)),
    ]
    parts = ['<robot name="stack"><link name="link_0"/>']
    for i, ((xyz, rpy), (m, c, d)) in enumerate(zip(joints, inertials, strict=True)):
        parts.append(
            f'<link name="link_{i + 1}"><inertial><origin xyz="{c[0]} {c[1]} {c[2]}"/>'
            f'<mass value="{m}"/><inertia ixx="{d[0]}" iyy="{d[1]}" izz="{d[2]}" ixy="0" '
            'ixz="0" iyz="0"/></inertial></link>'
            f'<joint name="j{i + 1}" type="revolute"><parent link="link_{i}"/>'
            f'<child link="link_{i + 1}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" '
            f'rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" effort="300" velocity="10"/></joint>'
        )
    parts.append("</robot>")
    return "".join(parts)


def test_iiwa_inertias_are_the_iiwa_stack_values_in_our_frames() -> None:
    """Same dynamics as the iiwa_stack model written in its own (rotated) link frames."""
    ours = build_iiwa_arm()
    stack = pin.buildModelFromXML(_iiwa_stack_urdf())
    for q, v in _states(5, 5):
        B1 = pin.crba(ours.model, ours.model.createData(), q)
        B2 = pin.crba(stack, stack.createData(), q)
        np.testing.assert_allclose(np.triu(B1), np.triu(B2), atol=1e-12)
        np.testing.assert_allclose(
            pin.nonLinearEffects(ours.model, ours.model.createData(), q, v),
            pin.nonLinearEffects(stack, stack.createData(), q, v),
            atol=1e-10,
        )


# ---------------------------------------------------------------- fuzzy
def test_fuzzy_basis_is_normalised_and_matches_eq_3_49() -> None:
    rng = np.random.default_rng(6)
    basis = FuzzyBasis.grid([[-1.0, 0.0, 1.0], [-2.0, 2.0], [0.0, 0.5]], [0.7, 1.5, 0.3])
    assert basis.n_rules == 12 and basis.n_inputs == 3
    for _ in range(200):
        z = rng.uniform(-1.0, 1.0, 3) * [1.0, 2.0, 0.25] + [0.0, 0.0, 0.25]  # inside the box
        s = basis(z)
        assert s.shape == (12,) and (s >= 0).all()
        assert abs(s.sum() - 1.0) < 1e-12
        # Eq. (3.49): product of Gaussian memberships, normalised over the rules.
        w = np.prod(np.exp(-((z - basis.centres) ** 2) / (2 * basis.widths**2)), axis=1)
        np.testing.assert_allclose(s, w / w.sum(), rtol=1e-10)
    # Far outside the rule base the input is clipped: still a valid, non-degenerate basis.
    far = basis(np.array([1e6, -1e6, 1e6]))
    np.testing.assert_allclose(far, basis(np.array([1.0, -2.0, 0.5])))
    assert abs(far.sum() - 1.0) < 1e-12 and far.max() < 1.0


def test_projection_keeps_theta_in_the_ball() -> None:
    rng = np.random.default_rng(7)
    basis = FuzzyBasis.grid([[-1.0, 1.0]] * 6, [1.0] * 6)
    fz = FuzzyApproximator(basis, rate=1e3, bound=5.0)
    for _ in range(500):
        s_z = basis(rng.normal(size=6))
        fz.update(s_z, rng.normal(0.0, 3.0, 3), 1e-2)
        assert np.linalg.norm(fz.theta) <= 5.0 * (1 + 1e-12)
    assert np.linalg.norm(fz.theta) > 4.9  # the bound was active
    # Inside the ball the update is exactly Theta + dt gamma S(Z) S^T (the corrected Eq. 3.55).
    fz.reset()
    s_z, s = basis(np.zeros(6)), np.array([1e-3, -2e-3, 5e-4])
    fz.update(s_z, s, 1e-3)
    np.testing.assert_allclose(fz.theta, 1e3 * 1e-3 * np.outer(s_z, s))
    # The projection is non-expansive (what keeps the Lyapunov argument, Eq. 3.52).
    for _ in range(100):
        a, b = rng.normal(0, 5, (2, 64, 3))
        pa, pb = project_to_ball(a, 5.0), project_to_ball(b, 5.0)
        assert np.linalg.norm(pa - pb) <= np.linalg.norm(a - b) + 1e-12


def test_adaptive_law_makes_the_lyapunov_function_decrease() -> None:
    """Inside the layer, S_dot = -K S / phi + (Theta* - Theta)^T S(Z): V never grows."""
    rng = np.random.default_rng(8)
    basis = FuzzyBasis.grid([[-1.0, 0.0, 1.0]] * 2, [0.8, 0.8])
    gamma, k, phi, dt = 50.0, np.array([2.0, 3.0, 1.0]), np.full(3, 10.0), 2e-4
    theta_star = rng.normal(0.0, 1.0, (basis.n_rules, 3))
    fz = FuzzyApproximator(basis, rate=gamma, bound=1e3)
    s = np.array([0.5, -0.3, 0.2])

    def lyapunov() -> float:
        tt = fz.theta - theta_star
        return 0.5 * float(s @ s) + 0.5 * float(np.sum(tt * tt)) / gamma

    values = [lyapunov()]
    for i in range(5000):
        z = np.array([math.sin(4e-3 * i), math.cos(9e-3 * i)])
        h_hat, s_z = fz.estimate(z)
        s_dot = -k * saturation(s, phi) + (theta_star.T @ s_z - h_hat)
        fz.update(s_z, s, dt)
        s = s + dt * s_dot
        values.append(lyapunov())
    steps = np.diff(values)
    # Non-increasing up to the Euler step's O(dt^2) error.
    assert steps.max() <= 1e-6 * values[0]
    # S itself is driven towards 0 (the parameters need not converge).
    assert float(s @ s) < 0.5 * 0.38


def test_config_validation_names_the_field() -> None:
    with pytest.raises(ModelParameterError, match="alpha"):
        SlidingModeGains(alpha=-1.0)
    with pytest.raises(ModelParameterError, match="phi"):
        SlidingModeGains(phi=[0.1, float("nan"), 0.1])
    with pytest.raises(ModelParameterError, match="widths"):
        FuzzyBasis(np.zeros((2, 2)), np.array([1.0, 0.0]))
    with pytest.raises(ModelParameterError, match="bound"):
        FuzzyApproximator(FuzzyBasis.grid([[0.0]] * 6, [1.0] * 6), rate=1.0, bound=0.0)
    arm = build_iiwa_arm()
    fuzzy = FuzzyConfig().build()
    with pytest.raises(ModelParameterError, match="phi > 0"):
        FuzzySlidingModeController(
            arm.model, arm.tcp_frame_id, SlidingModeGains(phi=0.0), NullSpacePosture(Q0), fuzzy
        )
    with pytest.raises(ModelParameterError, match="variants"):
        FuzzySmcConfig(variants=("smc", "fancy"))
    with pytest.raises(ModelParameterError, match="on_path"):
        ObstacleSpec(0.1, on_path=1.5)


_BAD = [
    ("smc: {boundary_layer: -0.1}", "scenario.smc.boundary_layer"),
    ("smc: {alpha: [1.0, 2.0]}", "scenario.smc.alpha"),
    ("smc: {boundary_layer: [0.1]}", "scenario.smc.boundary_layer"),
    ("smc: {boundary_layer: 0}", "scenario.smc.boundary_layer"),
    ("smc: {switching_gain: [1, 2, -3]}", "scenario.smc.switching_gain[2]"),
    ("fuzzy: {adaptation_rate: 0}", "scenario.fuzzy.adaptation_rate"),
    ("fuzzy: {bogus: 1}", "scenario.fuzzy.bogus"),
    ("fuzzy: {error_centres: []}", "scenario.fuzzy.error_centres"),
    ("variants: [smc, fancy]", "scenario.variants[1]"),
    ("variants: [smc, smc]", "scenario.variants[1]"),
    ("trajectory: {obstacles: [{radius: 0.1}]}", "scenario.trajectory.obstacles[0]"),
    (
        "trajectory: {obstacles: [{radius: 0.1, on_path: 2}]}",
        "scenario.trajectory.obstacles[0].on_path",
    ),
    ("trajectory: {demo: missing.csv}", "scenario.trajectory.demo"),
    ("trajectory: {goal: [1, 2]}", "scenario.trajectory.goal"),
    ("disturbance: {frequency: -1}", "scenario.disturbance.frequency"),
    ("plant: {payload_mass: -1}", "scenario.plant.payload_mass"),
    ("initial_joints: [0, 0, 0]", "scenario.initial_joints"),
    ("acceptance: {steady_window: 9}", "scenario.acceptance.steady_window"),
    ("duration: 0", "scenario.duration"),
    ("controller: smc", "scenario.controller"),
]


@pytest.mark.parametrize(("line", "field"), _BAD)
def test_bad_scenario_file_names_the_field(tmp_path: Path, line: str, field: str) -> None:
    file = tmp_path / "bad.yaml"
    file.write_text(f"scenario:\n  type: fuzzy_smc\n  {line}\n")
    with pytest.raises(WorldFileError) as info:
        load_scenario(file)
    assert info.value.field == field, str(info.value)


def test_bundled_scenario_file_parses() -> None:
    scenario = load_scenario(ROOT / "worlds" / "scenarios" / "fuzzy_smc.yaml")
    cfg = scenario.config
    assert isinstance(cfg, FuzzySmcConfig)
    assert cfg.variants == ("smc_fuzzy", "smc", "pd")
    assert cfg.fuzzy.build().basis.n_rules == 729
    assert cfg.trajectory.obstacles[0].on_path == 0.45
    np.testing.assert_allclose(cfg.initial_joints, Q0)


# ----------------------------------------------------------- closed loop
def test_closed_loop_is_stable_and_fuzzy_compensation_helps(tmp_path: Path) -> None:
    """MuJoCo, unknown force and payload, a 2 cm initial error: S enters the layer and stays."""
    offset = np.array([0.012, -0.01, 0.01])
    config = FuzzySmcConfig(
        duration=1.0,
        trajectory=TrajectoryConfig(
            tau=0.7, start_offset=offset, obstacles=(ObstacleSpec(0.03, on_path=0.5),)
        ),
        # 64 rules keep the test fast; gamma scaled so gamma ||S(0)||^2 matches the default.
        fuzzy=FuzzyConfig(
            error_centres=(-0.005, 0.005),
            rate_centres=(-0.05, 0.05),
            adaptation_rate=2.0e7 * 0.00147 * 64,
        ),
        variants=("smc_fuzzy", "smc", "smc_sign"),
        max_error_mm=30.0,
        steady_window=0.25,
    )
    result = run(config, tmp_path, reference_builder=fuzzy_smc_reference)
    assert result.ok, result.summary
    mv = result.metrics["variants"]
    bound = np.asarray(config.smc.phi) / np.asarray(config.smc.alpha)
    e0 = float(np.linalg.norm(offset))
    for v in ("smc_fuzzy", "smc"):
        m = mv[v]
        assert m["layer_entry_s"] is not None and m["layer_entry_s"] < 0.05
        assert m["layer_fraction_after_entry"] == 1.0
        assert m["max_error_m"] <= e0 + 0.5e-3  # bounded by the initial error
        assert (np.asarray(m["steady_state_max_axis_error_m"]) <= bound).all()
        assert m["obstacle_contacts"] == 0 and m["min_clearance_m"] > 0
    assert mv["smc_fuzzy"]["theta_norm_max_m_s2"] <= config.fuzzy.theta_bound * (1 + 1e-12)
    # The compensation removes most of the steady error the boundary layer leaves.
    assert mv["smc_fuzzy"]["steady_state_error_m"] < 0.2 * mv["smc"]["steady_state_error_m"]
    assert result.metrics["fuzzy_rms_reduction_ratio"] > 1.0
    check_keys(result.metrics)
    # The boundary layer is what avoids chattering: sgn(S) varies the torques far more.
    assert mv["smc_sign"]["torque_variation_nm_s"] > 3.0 * mv["smc"]["torque_variation_nm_s"]
    names = {p.name for p in result.files}
    assert {"fuzzy_smc_timeseries.csv", "fuzzy_smc_errors.csv", "fuzzy_smc_error.png"} <= names
    header = (tmp_path / "fuzzy_smc_timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "xd_x", "xd_y", "xd_z"] and "smc_fuzzy_tau7" in header
