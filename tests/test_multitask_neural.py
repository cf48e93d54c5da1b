"""Tests of the recurrent-network solvers (hocil_control.multitask.neural).

Every solver is checked against the exact solution of the same QP from
daqp (:class:`hocil_control.solvers.ReferenceSolver`): random convex QPs
``min 1/2 x^T Q x + c^T x`` s.t. ``A x = b``, box on (some of) ``x``, written
as the KKT system ``W z = l`` with ``z = (x, lambda)``,
``W = [[Q, -A^T], [A, 0]]``, ``l = (-c, b)`` and the box on ``x`` only.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from hocil.errors import (
    ControlConfigError,
    SolverConfigError,
    SolverDivergedError,
    SystemValidationError,
)
from hocil_control.kkt import kkt_system
from hocil_control.multitask.neural import (
    BipolarSigmoidActivation,
    BoundedLinearSystem,
    GradientRNNConfig,
    GradientRNNSolver,
    SaturationActivation,
    VaryingGain,
    VPRNNConfig,
    VPRNNSolver,
    VPZNNConfig,
    VPZNNSolver,
)
from hocil_control.qp import QuadraticProgram
from hocil_control.solvers import ReferenceSolver

REFERENCE = ReferenceSolver()
#: Agreement with daqp required of every offline solve (units of x).
OFFLINE_TOLERANCE = 1e-7


@dataclass
class KKTProblem:
    """A box-constrained equality QP and its KKT system."""

    Q: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    @property
    def n(self) -> int:
        return int(self.c.shape[0])

    def qp(self) -> QuadraticProgram:
        n = self.n
        return QuadraticProgram(
            self.Q, self.c, self.A, self.b, np.zeros((0, n)), np.zeros(0), self.lb, self.ub
        )

    def system(self, **rates: np.ndarray) -> BoundedLinearSystem:
        """The KKT system ``W z = l`` (:func:`hocil_control.kkt.kkt_system`), optional rates."""
        system = kkt_system(self.qp())
        return dataclasses.replace(system, **rates) if rates else system

    def exact(self) -> np.ndarray:
        solution = REFERENCE.solve(self.qp())
        assert solution.converged, solution.status
        return solution.x

    def active(self, x: np.ndarray) -> int:
        return int(np.sum((x <= self.lb + 1e-9) | (x >= self.ub - 1e-9)))


def random_problem(
    rng: np.random.Generator, n: int = 9, m: int = 4, n_bounded: int | None = None, tight=True
) -> KKTProblem:
    """Strictly convex, feasible; ``tight`` boxes make several bounds active."""
    n_bounded = n if n_bounded is None else n_bounded
    root = rng.normal(size=(n, n))
    Q = root @ root.T / n + rng.uniform(0.05, 0.5) * np.eye(n)
    A = rng.normal(size=(m, n))
    c = 3.0 * rng.normal(size=n)
    half = rng.uniform(0.3, 2.0, size=n) if tight else np.full(n, 1e3)
    b = A @ (0.9 * np.minimum(half, 2.0) * rng.uniform(-1.0, 1.0, size=n))
    lb, ub = -half, half.copy()
    lb[n_bounded:] = -np.inf
    ub[n_bounded:] = np.inf
    return KKTProblem(Q, c, A, b, lb, ub)


SOLVERS = {
    "vprnn": lambda: VPRNNSolver(),
    # The exact integration allows long steps; mu = 0.01 (Sec. 2.1.5) needs t ~ 8 s.
    "vpznn": lambda: VPZNNSolver(VPZNNConfig(dt=0.25)),
    "gradient_rnn": lambda: GradientRNNSolver(),
}


# ------------------------------------------------------------------ the system
def test_nan_in_any_block_is_a_typed_error_naming_block_index_and_label() -> None:
    problem = random_problem(np.random.default_rng(0))
    good = problem.system()
    for block, index in (("W", (2, 3)), ("l", (5,)), ("lower", (1,)), ("upper", (4,))):
        data = {
            "W": good.W.copy(),
            "l": good.l.copy(),
            "lower": good.lower.copy(),
            "upper": good.upper.copy(),
        }
        data[block][index] = np.nan
        with pytest.raises(SystemValidationError) as info:
            BoundedLinearSystem(**data, labels=good.labels)
        message = str(info.value)
        assert f"BoundedLinearSystem.{block}[" in message
        assert repr(good.labels[index[0]]) in message
    with pytest.raises(SystemValidationError, match=r"l_dot\[0\]"):
        BoundedLinearSystem(
            good.W, good.l, good.lower, good.upper, l_dot=np.full(good.size, np.nan)
        )
    # A NaN is a ControlConfigError and a ValueError for callers that catch broadly.
    assert issubclass(SystemValidationError, ControlConfigError)
    assert issubclass(SystemValidationError, ValueError)


def test_shapes_and_bounds_are_validated() -> None:
    good = random_problem(np.random.default_rng(1)).system()
    n = good.size
    with pytest.raises(SystemValidationError, match="square"):
        BoundedLinearSystem(good.W[:, :-1], good.l, good.lower, good.upper)
    with pytest.raises(SystemValidationError, match=r"l must have shape"):
        BoundedLinearSystem(good.W, good.l[:-1], good.lower, good.upper)
    with pytest.raises(SystemValidationError, match="W_dot must have shape"):
        BoundedLinearSystem(good.W, good.l, good.lower, good.upper, W_dot=np.zeros((n, 1)))
    lower = good.lower.copy()
    lower[0] = good.upper[0] + 1.0
    with pytest.raises(SystemValidationError, match="exceeds the upper bound"):
        BoundedLinearSystem(good.W, good.l, lower, good.upper)
    with pytest.raises(SystemValidationError, match="labels"):
        BoundedLinearSystem(good.W, good.l, good.lower, good.upper, labels=("a",))
    solver = VPRNNSolver()
    with pytest.raises(SystemValidationError, match="z0 must have shape"):
        solver.solve(good, z0=np.zeros(n + 1))
    with pytest.raises(SystemValidationError, match="duration"):
        solver.solve(good, duration=0.0)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(SolverConfigError, match="lower < 0 < upper"):
        VPRNNConfig(saturation_lower=0.5)
    with pytest.raises(SolverConfigError, match=r"VPRNNConfig\.dt"):
        VPRNNConfig(dt=-1.0)
    with pytest.raises(SolverConfigError, match=r"VPZNNConfig\.scheme"):
        VPZNNConfig(scheme="rk4")
    with pytest.raises(SolverConfigError, match="gain cap"):
        VPZNNConfig(mu=1.0, gain_cap=0.5)
    with pytest.raises(SolverConfigError, match=r"GradientRNNConfig\.step_safety"):
        GradientRNNConfig(step_safety=1.5)


# ------------------------------------------------------------ gains and flows
def test_gain_integral_matches_quadrature_across_the_cap() -> None:
    gain = VaryingGain(1e3, cap=1e5)  # cap reached at t = ln 100 = 4.6 s
    for t0, h in ((0.0, 1e-3), (1.0, 0.5), (4.4, 0.5), (4.7, 2.0), (0.0, 10.0)):
        numeric, _ = quad(lambda t: gain.value(t), t0, t0 + h, points=[gain.cap_time], limit=200)
        assert gain.integral(t0, h) == pytest.approx(numeric, rel=1e-9)
    assert gain.value(1e6) == 1e5


def test_uncapped_gain_saturates_to_inf_without_floating_point_errors() -> None:
    gain = VaryingGain(1e3, cap=math.inf)
    with np.errstate(all="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isfinite(gain.value(700.0))
        assert gain.value(710.0) == math.inf
        assert gain.integral(720.0, 1e-3) == math.inf
        assert gain.integral(700.0, 1e-3) == pytest.approx(1e3 * math.exp(700.0) * math.expm1(1e-3))


@pytest.mark.parametrize(
    "activation",
    [SaturationActivation(-0.5, 2.0), SaturationActivation(), BipolarSigmoidActivation(4.0)],
    ids=["saturation-asymmetric", "saturation", "bipolar-sigmoid"],
)
def test_exact_flow_solves_the_error_ode(activation) -> None:
    """``flow(d, s)`` against an accurate numerical solution of ``dd/ds = -phi(d)``."""
    start = np.array([-7.0, -2.0, -0.3, 0.0, 1e-9, 0.4, 1.5, 9.0])
    for s in (0.05, 0.7, 3.0, 12.0):
        numeric = solve_ivp(
            lambda _, d: -activation(d), (0.0, s), start, rtol=1e-11, atol=1e-13, method="DOP853"
        ).y[:, -1]
        np.testing.assert_allclose(activation.flow(start, s), numeric, rtol=1e-7, atol=1e-10)
    # The flow never increases |d|, and an infinite gain integral zeroes the error.
    for s in (0.0, 1e-6, 1.0, 1e3, math.inf):
        out = activation.flow(start, s)
        assert np.all(np.abs(out) <= np.abs(start) + 1e-15)
        assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(activation.flow(start, math.inf), np.zeros_like(start))


def test_bipolar_sigmoid_is_the_printed_eq_2_28() -> None:
    xi = 4.0
    d = np.linspace(-3.0, 3.0, 61)
    printed = ((1 + np.exp(-xi)) * (1 - np.exp(-xi * d))) / (
        (1 - np.exp(-xi)) * (1 + np.exp(-xi * d))
    )
    psi = BipolarSigmoidActivation(xi)
    np.testing.assert_allclose(psi(d), printed, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(psi(-d), -psi(d))
    assert np.all(np.diff(psi(d)) > 0)
    assert psi(np.array([1.0]))[0] == pytest.approx(1.0)


# ----------------------------------------------------------- offline solving
@pytest.mark.parametrize("tight", [True, False], ids=["active-bounds", "inactive-bounds"])
@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_offline_solution_matches_the_reference_qp(name: str, tight: bool) -> None:
    rng = np.random.default_rng(10 + tight)
    active = 0
    count = 6 if name == "gradient_rnn" else 12
    for _ in range(count):
        problem = random_problem(rng, tight=tight)
        x_star = problem.exact()
        active += problem.active(x_star)
        solution = SOLVERS[name]().solve(problem.system())
        assert solution.converged, (name, solution.residual, solution.iterations)
        np.testing.assert_allclose(solution.z[: problem.n], x_star, atol=OFFLINE_TOLERANCE)
    # The suite must exercise what its name says.
    assert (active >= count) if tight else (active == 0)


@pytest.mark.parametrize("name", ["vprnn", "vpznn"])
def test_zeroing_networks_converge_from_random_states_on_ramis_sized_systems(name: str) -> None:
    """N = 7 + 9 + 3 + 3 + 9 = 31 as in Eq. (2.59): box on the 7 joint rates only."""
    rng = np.random.default_rng(20)
    for _ in range(6):
        problem = random_problem(rng, n=16, m=15, n_bounded=7)
        x_star = problem.exact()
        system = problem.system()
        z0 = 5.0 * rng.normal(size=system.size)
        solution = SOLVERS[name]().solve(system, z0=z0)
        assert solution.converged
        np.testing.assert_allclose(solution.z[:16], x_star, atol=OFFLINE_TOLERANCE)


def test_zeroing_networks_converge_faster_than_the_gradient_rnn() -> None:
    """Same gain scale, each with its own stable step: 10x fewer steps.

    At ``beta = mu = 1e3`` the VPRNN and the gradient RNN need similar
    *network* time (tens of ms: the saturated phase of Eq. 2.62 dominates);
    at the thesis' ``mu = 0.01`` the VP-ZNN needs 100x less than the gradient
    RNN, whose rate stays ``mu``.
    """
    rng = np.random.default_rng(30)
    for _ in range(2):
        system = random_problem(rng).system()
        gradient = GradientRNNSolver(GradientRNNConfig(mu=1e3)).solve(system)
        vprnn = VPRNNSolver(VPRNNConfig(beta=1e3)).solve(system)
        assert gradient.converged and vprnn.converged
        assert vprnn.iterations * 10 < gradient.iterations
        # mu = 0.01 (Sec. 2.1.5): the gradient RNN's step is then limited only by stability.
        slow = GradientRNNSolver(GradientRNNConfig(mu=0.01, dt=1e6)).solve(system)
        vpznn = VPZNNSolver(VPZNNConfig(mu=0.01, dt=0.25)).solve(system)
        assert slow.converged and vpznn.converged
        assert vpznn.iterations * 10 < slow.iterations
        assert vpznn.network_time * 100 < slow.network_time


def test_the_fixed_point_is_the_box_solution_not_the_unconstrained_one() -> None:
    """With active bounds the unconstrained ``W^{-1} l`` leaves the box; the networks do not."""
    problem = random_problem(np.random.default_rng(40))
    system = problem.system()
    unconstrained = np.linalg.solve(system.W, system.l)[: problem.n]
    x_star = problem.exact()
    assert np.max(np.abs(unconstrained - x_star)) > 0.1
    for name in ("vprnn", "vpznn"):
        z = SOLVERS[name]().solve(system).z[: problem.n]
        assert np.all(z >= problem.lb - 1e-9) and np.all(z <= problem.ub + 1e-9)


# -------------------------------------------------------------- online use
class MovingProblem:
    """A slowly time-varying QP: Q, c and A oscillate at ``omega``, the box is fixed.

    With ``tight`` boxes four or five bounds are active and the active set
    changes along the way.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        n: int = 9,
        m: int = 4,
        tight: bool = True,
        n_bounded: int | None = None,
    ) -> None:
        self.base = random_problem(rng, n, m, n_bounded, tight=tight)
        self.dQ = 0.2 * np.diag(rng.uniform(0.0, 1.0, size=n))
        self.dA = 0.2 * rng.normal(size=(m, n))
        self.dc = 1.0 * rng.normal(size=n)
        self.omega = 2.0  # rad/s

    def at(self, t: float) -> KKTProblem:
        s = math.sin(self.omega * t)
        p = self.base
        return KKTProblem(p.Q + s * self.dQ, p.c + s * self.dc, p.A + s * self.dA, p.b, p.lb, p.ub)


def track(solver, moving: MovingProblem, period: float, horizon: float, after: float):
    """Online calls every ``period``; errors to the exact solution at the times after ``after``."""
    times = np.arange(1, round(horizon / period) + 1) * period
    errors = []
    steps = 0
    for t in times:
        problem = moving.at(float(t))
        solution = solver.solve(problem.system(), duration=period)
        steps += solution.iterations
        if t > after:
            errors.append(float(np.max(np.abs(solution.z[: problem.n] - problem.exact()))))
    return np.array(errors), steps, len(times)


def test_online_tracking_of_a_time_varying_problem() -> None:
    """Warm-started, one control period (2 ms) of network time per call, FD feed-forward.

    After a 0.4 s transient the VPRNN's error to the exact moving solution is
    at the rounding level (median 1e-14 measured) except in the period where
    the active set changes (1.9e-4 measured); the gradient RNN (mu = 1e3, no
    feed-forward) lags by about 1e-3 throughout.
    """
    moving = MovingProblem(np.random.default_rng(50))
    vprnn, vprnn_steps, calls = track(SOLVERS["vprnn"](), moving, 2e-3, 0.8, 0.4)
    gradient, _, _ = track(SOLVERS["gradient_rnn"](), moving, 2e-3, 0.8, 0.4)
    assert float(np.median(vprnn)) < 1e-10
    assert float(vprnn.max()) < 1e-3
    assert 1e-4 < float(np.median(gradient)) < 5e-3
    assert float(gradient.max()) < 5e-3
    # Two network steps per 2 ms period (dt = 1 ms): a fixed cost per period.
    assert vprnn_steps == 2 * calls


def test_online_tracking_through_degenerate_active_sets_at_the_ramis_size() -> None:
    """16 primal entries, 15 equalities, 7 bounded: a second active bound makes M_D singular.

    The fading proximal weight alone let one step explode there (|z| ~ 1e9);
    its floor and the retry with a larger weight keep the tracking exact.
    """
    moving = MovingProblem(np.random.default_rng(1), n=16, m=15, n_bounded=7)
    errors, _, _ = track(SOLVERS["vprnn"](), moving, 1e-3, 0.6, 0.1)
    assert float(np.median(errors)) < 1e-8
    assert float(errors.max()) < 1e-2


def test_vpznn_tracks_once_its_gain_has_grown() -> None:
    """mu = 0.01 (Sec. 2.1.5): mu exp(t) is 0.01-0.03 1/s in the first second, 30 at t = 8 s."""
    moving = MovingProblem(np.random.default_rng(55))
    moving.omega = 0.2
    early, _, _ = track(VPZNNSolver(), moving, 0.02, 1.0, 0.5)
    late, _, _ = track(VPZNNSolver(VPZNNConfig(dt=0.02)), moving, 0.02, 10.0, 8.0)
    assert float(early.min()) > 1e-2
    assert float(late.max()) < 1e-6


def test_capped_gain_matches_the_uncapped_one_where_that_is_representable() -> None:
    """beta exp(t) is finite up to t ~ 702 s; over 700 s of online tracking both agree."""
    moving = MovingProblem(np.random.default_rng(60))
    moving.omega = 0.02
    period = 2.0
    runs = {}
    for cap in (1e8, math.inf):
        solver = VPRNNSolver(VPRNNConfig(gain_cap=cap, dt=0.5))
        z = []
        with np.errstate(over="raise", invalid="raise"):
            for t in np.arange(1, 351) * period:
                z.append(solver.solve(moving.at(float(t)).system(), duration=period).z)
        runs[cap] = np.array(z)
        assert solver.network_time == pytest.approx(700.0)
    np.testing.assert_allclose(runs[1e8], runs[math.inf], rtol=0, atol=1e-10)


def test_capped_gain_survives_a_long_run_and_still_solves() -> None:
    """1e4 s of network time: no overflow, no invalid value, the exact solution at the end."""
    moving = MovingProblem(np.random.default_rng(70))
    moving.omega = 1e-3
    solver = VPRNNSolver(VPRNNConfig(dt=5.0))
    # Underflow (exp(-Gamma) -> 0) is the intended outcome; overflow and NaN are not.
    with np.errstate(over="raise", invalid="raise", divide="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        for t in np.arange(1, 501) * 20.0:
            solution = solver.solve(moving.at(float(t)).system(), duration=20.0)
    assert solution.network_time == pytest.approx(1e4)
    assert solver.gain.value(solution.network_time) == 1e8
    problem = moving.at(1e4)
    np.testing.assert_allclose(solution.z[: problem.n], problem.exact(), atol=1e-8)


def test_forward_euler_of_the_stiff_gain_diverges_and_the_exact_scheme_does_not() -> None:
    """gamma h = beta exp(t) h exceeds 2 at t = ln 2 for beta h = 1 (module docstring).

    The saturation bounds the Euler oscillation by ``gamma h |delta^+|``, so
    the literal scheme's residual grows like ``exp(t)`` and reaches the
    non-finite numbers near ``t ~ 700 s``; the exact scheme converges.
    """
    # Inactive bounds: the safeguard-free Euler step then meets no kinks.
    moving = MovingProblem(np.random.default_rng(80), tight=False)
    euler = VPRNNSolver(VPRNNConfig(scheme="euler", gain_cap=math.inf))
    exact = VPRNNSolver(VPRNNConfig(gain_cap=math.inf))
    residuals = {}
    for t in np.arange(1, 1501) * 1e-3:
        system = moving.at(float(t)).system()
        with np.errstate(all="ignore"):
            residuals[round(float(t), 3)] = euler.solve(system, duration=1e-3).residual
        solution = exact.solve(system, duration=1e-3)
    assert solution.residual < 1e-9
    assert residuals[0.5] < 1e-6 < 1.0 < residuals[1.5]
    coarse = VPRNNSolver(VPRNNConfig(scheme="euler", gain_cap=math.inf, dt=1.0))
    with pytest.raises(SolverDivergedError), np.errstate(all="ignore"):
        for t in np.arange(1, 801):
            coarse.solve(moving.at(float(t)).system(), duration=1.0)
    assert coarse.network_time < 720.0
    # With a cap that keeps gamma h <= 1 the literal Euler step is stable too.
    capped = VPRNNSolver(VPRNNConfig(scheme="euler", gain_cap=1e3))
    for t in np.arange(1, 501) * 1e-3:
        solution = capped.solve(moving.at(float(t)).system(), duration=1e-3)
    assert solution.residual < 1e-6


def test_given_derivatives_and_finite_differences_track_alike() -> None:
    moving = MovingProblem(np.random.default_rng(90))
    period = 5e-3
    with_rates = VPRNNSolver()
    without = VPRNNSolver()
    for t in np.arange(1, 201) * period:
        system = moving.at(float(t)).system()
        ahead = moving.at(float(t) + 1e-6).system()
        rates = {"W_dot": (ahead.W - system.W) / 1e-6, "l_dot": (ahead.l - system.l) / 1e-6}
        a = with_rates.solve(moving.at(float(t)).system(**rates), duration=period)
        b = without.solve(system, duration=period)
    assert a.residual < 1e-7 and b.residual < 1e-7


def test_reset_and_warm_start() -> None:
    problem = random_problem(np.random.default_rng(100))
    system = problem.system()
    solver = VPRNNSolver()
    first = solver.solve(system)
    assert first.network_time > 0
    again = solver.solve(system, duration=1e-3)
    # Warm-started at the solution: nothing left to do, the clock still advances.
    assert again.iterations == 0 and again.converged
    assert again.network_time == pytest.approx(first.network_time + 1e-3)
    solver.reset()
    assert solver.network_time == 0.0
    cold = solver.solve(system, duration=1e-3)
    assert cold.iterations == 1 and not cold.converged
