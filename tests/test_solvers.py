"""The solver registry's contract: every registered solver solves every level's QP.

Each level of the hierarchy (tracking stage 1 and stage 2, with the equality
and with its band; the RAMIS three-task QP; the OP-swab QP) is built once,
from task objects, and solved by every solver of
:data:`hocil_control.solvers.SOLVERS` from a cold start (the online
solvers' first call settles statically from rest), and compared with daqp
within the tolerance the solver states (``solver.tolerance``). Stage 1 has a
singular Hessian and non-unique minimisers, so it is compared by its unique
task velocity ``J x`` (the slack ``w = v_d - J x``).

Measured (worst over these instances): TNN 1.6e-9, VPRNN 3.6e-8, VP-ZNN
5.2e-8, gradient RNN 5.6e-8, all converged; every network reaches every QP
through :func:`hocil_control.kkt.kkt_system`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hocil.errors import SolverConfigError
from hocil.registry import UnknownNameError
from hocil_control.kkt import kkt_system, qp_solution
from hocil_control.multitask.controller import TipReference
from hocil_control.multitask.neural import BoundedLinearSystem
from hocil_control.multitask.op_swab import OpSwabQPBuilder, SwabKinematics, solve_configuration
from hocil_control.multitask.ramis import RNN_WEIGHTS, JointLimits, ThreeTaskBuilder, place_tool
from hocil_control.qp import QuadraticProgram, SolverResult, VelocityBounds, carry_multipliers
from hocil_control.robots import surgical_iiwa
from hocil_control.solvers import SOLVERS, ReferenceSolver, SolverOptions, make_solver
from hocil_control.tracking_qp import TrackingProblem, TrackingQPBuilder

EXACT = ReferenceSolver()
OCC = np.array([0.52, 0.11, 0.80])
#: Problem instances per level.
INSTANCES = 2


def _tracking(rng: np.random.Generator, feasible: bool) -> TrackingProblem:
    J = rng.normal(size=(3, 9)) * rng.uniform(0.2, 1.5, size=9)
    vmax = rng.uniform(1.0, 15.0, size=9)
    lower = -vmax * rng.uniform(0.2, 1.0, size=9)
    upper = vmax * rng.uniform(0.2, 1.0, size=9)
    v = J @ rng.uniform(lower, upper) * (0.5 if feasible else 5.0)
    return TrackingProblem(J, v, VelocityBounds(lower, upper), tuple(f"j{i}" for i in range(9)))


def _slack(rng: np.random.Generator) -> tuple[QuadraticProgram, np.ndarray | None]:
    problem = _tracking(rng, feasible=True)
    return TrackingQPBuilder().slack_stage(problem), problem.jacobian


def _stage2(rng: np.random.Generator) -> tuple[QuadraticProgram, np.ndarray | None]:
    return TrackingQPBuilder().tracking_stage(_tracking(rng, feasible=True)), None


def _banded(rng: np.random.Generator) -> tuple[QuadraticProgram, np.ndarray | None]:
    """Stage 2 of an unreachable reference: the equality is the band (1e-4 m/s, the TNN's)."""
    problem = _tracking(rng, feasible=False)
    builder = TrackingQPBuilder()
    x1 = EXACT.solve(builder.slack_stage(problem)).x
    x1 = np.clip(x1, problem.bounds.lower, problem.bounds.upper)
    slack = problem.desired_velocity - problem.jacobian @ x1
    qp = builder.tracking_stage(problem, slack, band=1e-4)
    assert qp.A.shape[0] == 0 and qp.G.shape[0] == 6 + 18
    return qp, None


def _ramis(rng: np.random.Generator) -> tuple[QuadraticProgram, np.ndarray | None]:
    """Table 2.3's RNN weights: with the VPRNN's (h1 = 10) the gradient RNN contracts by
    only 1 - 2e-6 per step (tests/test_multitask_ramis.py), too slow for a cold start."""
    robot = surgical_iiwa.SurgicalIiwa()
    limits = JointLimits(robot.lower, robot.upper, robot.velocity)
    builder = ThreeTaskBuilder(
        robot.model, "tool_tip", "tool_base", robot.rcm_point, limits, RNN_WEIGHTS
    )
    tip = np.array(surgical_iiwa.RCM_POINT) - [0.0, 0.0, 0.08] + 0.01 * rng.standard_normal(3)
    placed = place_tool(builder, tip, surgical_iiwa.nominal_configuration())
    q = placed.q + 0.003 * rng.standard_normal(7)
    reference = TipReference(tip + 0.002 * rng.standard_normal(3), 0.02 * rng.standard_normal(3))
    return builder.qp(builder.problem(q, reference)), None


def _op_swab(rng: np.random.Generator) -> tuple[QuadraticProgram, np.ndarray | None]:
    kinematics = SwabKinematics(OCC)
    seed = np.append(kinematics.robot.nominal, 30.0)
    start = solve_configuration(kinematics, OCC + np.array([0.085, 0.0, 0.008]), seed).q
    q = start + np.array([0.002] * 6 + [0.002, 0.05, 3.0]) * rng.uniform(-1.0, 1.0, 9)
    state = kinematics.evaluate(q)
    builder = OpSwabQPBuilder(kinematics)
    target = state.tip + rng.uniform(-0.001, 0.001, 3)
    return builder.qp(builder.problem(state, target, rng.uniform(-0.005, 0.005, 3))), None


LEVELS: dict[str, Callable[[np.random.Generator], tuple[QuadraticProgram, np.ndarray | None]]] = {
    "slack": _slack,
    "tracking": _stage2,
    "tracking_band": _banded,
    "ramis": _ramis,
    "op_swab": _op_swab,
}


@pytest.fixture(scope="module")
def problems() -> dict[str, list[tuple[QuadraticProgram, np.ndarray | None]]]:
    rng = np.random.default_rng(2026)
    return {level: [make(rng) for _ in range(INSTANCES)] for level, make in LEVELS.items()}


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("name", SOLVERS.names())
def test_every_solver_solves_every_level_within_its_stated_tolerance(
    name: str, level: str, problems: dict[str, list[tuple[QuadraticProgram, np.ndarray | None]]]
) -> None:
    for qp, jacobian in problems[level]:
        exact = EXACT.solve(qp)
        assert exact.converged, (level, exact.status)
        solver = make_solver(name, SolverOptions(period=1e-3))
        result = solver.solve(qp, level)
        assert isinstance(result, SolverResult)
        assert result.converged, (name, level, result.status, result.residual)
        assert result.x.shape == (qp.n_variables,)
        assert result.solve_time_s >= 0.0 and result.iterations >= 0
        if jacobian is None:
            error = float(np.abs(result.x - exact.x).max())
        else:
            n = jacobian.shape[1]
            error = float(np.abs(jacobian @ result.x[:n] - jacobian @ exact.x[:n]).max())
        assert error <= solver.tolerance, (name, level, error)
        if not solver.exact:
            # Every iterative solver reports how well it met the KKT conditions.
            assert result.kkt_error <= 1e-6, (name, level, result.kkt_error)


def test_the_registry_holds_every_solver_and_names_the_unknown() -> None:
    assert set(SOLVERS.names()) == {"reference", "tnn", "vprnn", "vpznn", "gradient_rnn"}
    for name in SOLVERS.names():
        solver = make_solver(name)
        assert solver.name == name
        assert solver.exact == (name == "reference")
        assert solver.tolerance > 0.0 and solver.task_accuracy >= 0.0
        assert SOLVERS.get(SOLVERS.get(name).check) is not None
    with pytest.raises(UnknownNameError, match="choose one of reference"):
        make_solver("osqp-ish")
    with pytest.raises(SolverConfigError, match="tnn"):
        make_solver("tnn", SolverOptions(config={"tnn": {"no_such_field": 1}}))
    # Options for other solvers are ignored: one mapping serves a solver and its check.
    make_solver("reference", SolverOptions(config={"tnn": {"steps_per_period": 3}}))


def test_the_kkt_system_is_monotone_and_solved_by_the_qp_solution() -> None:
    """``W + W^T = diag(2P, 0, 0)`` and daqp's solution (with its multipliers) solves the VI."""
    import daqp

    qp, _ = _banded(np.random.default_rng(5))
    system = kkt_system(qp)
    assert isinstance(system, BoundedLinearSystem)
    n, m_in = qp.n_variables, qp.G.shape[0]
    assert system.size == n + m_in
    sym = system.W + system.W.T
    np.testing.assert_allclose(sym[:n, :n], 2 * qp.P)
    assert np.abs(sym[n:]).max() == 0.0
    np.testing.assert_array_equal(system.lower[n:], 0.0)  # mu >= 0
    upper = np.concatenate([np.minimum(qp.ub, 1e30), qp.h])
    lower = np.concatenate([np.maximum(qp.lb, -1e30), np.full(m_in, -1e30)])
    x, _, flag, info = daqp.solve(qp.P, qp.q, qp.G, upper, lower, np.zeros(n + m_in, np.int32))
    assert flag == 1
    z = np.concatenate([x, np.asarray(info["lam"])[n:]])
    assert system.residual(z) < 1e-9
    x_back, kkt = qp_solution(qp, z)
    np.testing.assert_array_equal(x_back, x)
    assert kkt < 1e-9


def test_online_networks_warm_start_per_key_and_carry_multipliers_across_the_band() -> None:
    """Keys keep separate networks; the band <-> equality switch keeps ``x`` and maps ``y``."""
    rng = np.random.default_rng(8)
    problem = _tracking(rng, feasible=True)
    builder = TrackingQPBuilder()
    equality = builder.tracking_stage(problem)
    solver = make_solver("vprnn", SolverOptions(period=1e-3))
    first = solver.solve(equality, "tracking")
    assert first.settled and first.converged
    again = solver.solve(equality, "tracking")
    assert not again.settled and again.iterations <= 1  # at the equilibrium already
    other = solver.solve(builder.slack_stage(problem), "slack")
    assert other.settled  # a new key starts cold
    slack = np.full(3, 1e-3)
    banded = builder.tracking_stage(problem, slack)
    assert banded.A.shape[0] == 0
    exact = EXACT.solve(banded)
    for _ in range(20):  # the target jumped by 1e-3 m/s: online it decays as exp(-k)
        moved = solver.solve(banded, "tracking")
        assert not moved.settled
    assert np.abs(moved.x - exact.x).max() < 1e-6
    solver.reset()
    assert solver.solve(equality, "tracking").settled


def test_carry_multipliers_round_trip() -> None:
    y = np.array([1.5, -2.0, 0.0])
    mu = np.array([0.1, 0.0, 0.3])
    band_y, band_mu = carry_multipliers(y, mu, 0, 6 + 3)
    np.testing.assert_allclose(band_mu[:6], [1.5, 0.0, 0.0, 0.0, 2.0, 0.0])
    np.testing.assert_allclose(band_mu[6:], mu)
    back_y, back_mu = carry_multipliers(band_y, band_mu, 3, 3)
    np.testing.assert_allclose(back_y, y)
    np.testing.assert_allclose(back_mu, mu)
