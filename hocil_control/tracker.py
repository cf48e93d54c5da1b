"""Velocity-level task tracking with the hierarchical QP, one control period at a time.

Thesis Sec. 2.3.3: per period the tracker

1. evaluates the end effector ``r`` and ``J_w`` (Eq. 2.98),
2. forms ``v_d = -k1 (r - r_d) + r_dot_d`` (Eq. 2.103),
3. merges the position and velocity limits into one box (Eq. 2.100),
4. with a proximity sensor, adds the velocity dampers of the nearest pairs
   (:mod:`hocil_control.dampers`) to both stages,
5. solves stage 1 for the slack ``w`` (Eqs. 2.119–2.120) and stage 2, the
   infinity-norm QP with that slack (Eqs. 2.121–2.123), or the single QP of
   Eq. (2.116) when the slack is switched off; with a joint-space reference
   stage 2's objective follows the plan
   (:class:`~hocil_control.tasks.PlanFollowing`),

and returns the joint-velocity command. Solving is delegated to any
registered :class:`~hocil_control.qp.QPSolver` (the reference solver, the
TNN, the neural networks), keyed by the level (``"slack"``, ``"tracking"``);
with ``check`` a second solver solves the same QPs every period and the
largest disagreement is recorded. The tracker is the main run's
:class:`~hocil_control.loop.Controller`: ``step(state, reference, t)``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from hocil.errors import (
    InfeasibleQPError,
    NonFiniteInputError,
    SingularJacobianError,
)
from hocil.proximity import ProximityPair, ProximitySensor
from hocil_control.checks import check_fields
from hocil_control.dampers import DamperConfig, damper_rows
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.limits import merged_velocity_bounds
from hocil_control.qp import QPSolver, QuadraticProgram, SolverResult, VelocityBounds
from hocil_control.tracking_qp import QPOptions, TrackingProblem, TrackingQPBuilder, TrackingWeights

log = logging.getLogger(__name__)
#: Widest stage-2 band the tracker tries before reporting a failure, m/s.
MAX_BAND = 1e-3
#: Solver settings of the tracker that differ from the solvers' own (the
#: ``config`` of :class:`hocil_control.solvers.SolverOptions`). The gradient
#: RNN has no feed-forward, so it lags the moving solution by about
#: ``x_dot / (mu * rate)``: at its default ``mu = 1e3`` (5 Euler steps per
#: 1 ms period) the circle's steady-state error is 21 mm, at 2e3 0.80 mm,
#: at 3e3 0.53 mm and at 4e3 0.40 mm (``hocil run --source circle --duration 8
#: --solver gradient_rnn``), each step of the gain costing its steps' time.
TRACKER_SOLVER_CONFIG: dict[str, dict[str, float]] = {"gradient_rnn": {"mu": 3e3}}
#: ``k1`` of Eq. (2.103) in the thesis' experiments (Sec. 2.3.5), 1/s.
THESIS_K1 = 10.0


@dataclass(frozen=True)
class TrackerConfig:
    """Controller parameters.

    Attributes
    ----------
    control_rate : float
        Control frequency, Hz (1 kHz by default).
    k1 : float or None
        Position feedback gain of Eq. (2.103), 1/s (thesis: 10). None: the
        executor's :attr:`~hocil_control.executors.Executor.task_gain` in a
        run of :func:`hocil.pipeline.run_trajectory` (the thesis' 10 for the
        kinematic executor, 30 for MuJoCo), :data:`THESIS_K1` for a bare
        :class:`Tracker`.
    beta : float
        Position-limit gain of Eq. (2.100), 1/s. The thesis gives no value;
        10 /s starts braking a joint 0.15 rad before its limit at 1.5 rad/s
        and satisfies ``beta dt <= 1`` for every rate up to 10 Hz.
    weights : TrackingWeights
        ``c0, c1, c2`` (thesis: 0.5, 0.4, 0.5).
    options : QPOptions
        Infinity norm and slack switches.
    singular_tolerance : float
        Smallest singular value of ``J_w`` (m/rad) below which the Jacobian
        counts as singular.
    singular_patience : float
        How long (s) the Jacobian may stay singular while the slack is active
        before tracking stops with :class:`SingularJacobianError`. A robot
        passes through singular poses (the zero pose of the thesis' arm is
        one), so only a persistent loss of rank is a fault.
    solver_warn_tolerance : float
        Residual or KKT error of an inexact solver (TNN) above which the
        tracker logs a warning (once per run, then counts).
    joint_feedback : float
        Gain (1/s) of the joint-space reference of a planned trajectory
        (see :meth:`Tracker.joint_velocity_reference`); unused for task-only
        references such as the thesis' curves. In MuJoCo the base lags its
        plan (the wheels' loops and the tyres): on
        ``worlds/heldout/iiwa_near_table.yaml`` the largest deviation from the
        plan is 0.022 rad (the heading) at 5 /s and 0.006 rad at 20 /s, one
        plan (``python tools/bench_execution.py --worlds
        worlds/heldout/iiwa_near_table.yaml --executors mujoco --joint-feedback 5``).
    base_reference_weight : float
        Weight of the base joints (wheels) relative to the arm's in ``W`` of
        Eq. (2.101) when following a joint-space reference. The planner
        certified the base's swept volume, the largest of the robot, so the
        base follows its plan and the arm absorbs the nonholonomic mismatch.
    dampers : DamperConfig or None
        Velocity dampers (:mod:`hocil_control.dampers`), used when the
        tracker has a proximity sensor; None turns them off.
    """

    control_rate: float = 1000.0
    k1: float | None = None
    beta: float = 10.0
    weights: TrackingWeights = field(default_factory=TrackingWeights)
    options: QPOptions = field(default_factory=QPOptions)
    singular_tolerance: float = 1e-6
    singular_patience: float = 0.25
    solver_warn_tolerance: float = 1e-3
    joint_feedback: float = 20.0
    base_reference_weight: float = 100.0
    dampers: DamperConfig | None = field(default_factory=DamperConfig)

    def __post_init__(self) -> None:
        check_fields(self, ("control_rate", "beta", "singular_patience"))
        if self.k1 is not None:
            check_fields(self, ("k1",))

    @property
    def period(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate


class TaskSample(NamedTuple):
    """The reference of one control period.

    Attributes
    ----------
    position, velocity : ndarray, shape (3,)
        ``r_d`` (m) and ``r_dot_d`` (m/s).
    joints : tuple of ndarray, optional
        The planned ``(q, q_dot)`` (shape (n_q,) each) that steers the
        redundancy (:meth:`Tracker.joint_velocity_reference`).
    """

    position: np.ndarray
    velocity: np.ndarray
    joints: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class StepResult:
    """What one control period produced.

    Attributes
    ----------
    command : ndarray, shape (n,)
        Joint-velocity command ``theta_dot``, rad/s.
    varsigma : float
        The infinity-norm variable (``max |theta_dot_i|`` without it), rad/s.
    slack : ndarray, shape (m,)
        Stage-1 slack ``w`` (zeros without the slack stage), m/s.
    desired_velocity : ndarray, shape (m,)
        ``v_d``, m/s.
    ee_position : ndarray, shape (m,)
        End effector at the start of the period, m.
    solve_time_s : float
        Time of both QP solves, s.
    step_time_s : float
        Time of the whole period's computation (Jacobian, build, solve), s,
        without the check solver.
    residual : float
        Largest constraint violation of the solver's stage-2 output.
    kkt_error : float
        Stage-2 KKT error (NaN if the solver does not report one).
    agreement : float
        ``max |theta_dot - theta_dot_check|`` with the check solver, or NaN.
    iterations : int
        Solver iterations / network steps of both stages.
    nearest_distance : float
        Smallest distance the proximity sensor reported this period
        (within the dampers' influence distance), m; NaN without a sensor,
        inf when nothing was that close.
    damper_pairs : int
        Pairs within the influence distance.
    plan_saturation : float
        Largest ratio of the joint-space reference's velocity to its limit
        (0 without one; above 1 the plan is too fast for the joints).
    """

    command: np.ndarray
    varsigma: float
    slack: np.ndarray
    desired_velocity: np.ndarray
    ee_position: np.ndarray
    solve_time_s: float
    step_time_s: float
    residual: float
    kkt_error: float
    agreement: float
    iterations: int
    nearest_distance: float = float("nan")
    damper_pairs: int = 0
    plan_saturation: float = 0.0


class Tracker:
    """Per-period tracking controller.

    Parameters
    ----------
    robot : ControlledRobot
        Kinematics of the controlled joints.
    solver : QPSolver
        Solver whose output drives the robot.
    config : TrackerConfig, optional
        Controller parameters.
    check : QPSolver, optional
        A second solver run on the same QPs for comparison (``--check-solver``).
    proximity : ProximitySensor, optional
        Near pairs of bodies for the velocity dampers (the world's collision
        checker); without it the QPs are the thesis' (no collision rows).
    """

    def __init__(
        self,
        robot: ControlledRobot,
        solver: QPSolver,
        config: TrackerConfig | None = None,
        check: QPSolver | None = None,
        proximity: ProximitySensor | None = None,
    ) -> None:
        self.robot = robot
        self.proximity = proximity
        self._near: list[ProximityPair] = []
        self.plan_saturation = 0.0
        self.solver = solver
        self.check = check
        config = config or TrackerConfig()
        self.k1 = THESIS_K1 if config.k1 is None else float(config.k1)
        self.config = replace(config, k1=self.k1)
        self.builder = TrackingQPBuilder(self.config.weights, self.config.options)
        self._singular_since: float | None = None
        self.warnings = 0
        self.band_widenings = 0
        self.name = solver.name
        self._reference_weights = np.ones(robot.n)
        self._reference_weights[: robot.n_base] = self.config.base_reference_weight

    def reset(self) -> None:
        """Forget the solvers' warm starts and the singularity timer."""
        self.solver.reset()
        if self.check is not None:
            self.check.reset()
        self._singular_since = None
        self.warnings = 0

    def joint_velocity_reference(
        self, state: ControlState, q_ref: np.ndarray, qd_ref: np.ndarray
    ) -> np.ndarray:
        """Preferred controlled velocities that follow a planned configuration trajectory.

        The end-effector task stays the constraint; this only steers the
        redundancy (the plan-following task of stage 2) towards the plan,
        which matters because the planner certified *its* configurations, not
        whatever the task QP would pick. The arm (and a holonomic base) gets
        ``qd_ref + k (q_ref - q)`` with ``k = joint_feedback``. A differential
        drive gets the wheel rates of :meth:`_drive_reference`, which tracks
        the planned base *pose*, heading included.

        Parameters
        ----------
        state : ControlState
            Current state.
        q_ref, qd_ref : ndarray, shape (n_q,)
            Planned configuration and velocity at this period.

        Returns
        -------
        ndarray, shape (n,)
            Reference for the controlled velocities, rad/s, clipped to the
            velocity limits. :attr:`plan_saturation` is set to the largest
            ratio of the unclipped reference to its limit (above 1: the plan
            asks for more than the joints or wheels can give).
        """
        robot = self.robot
        k = self.config.joint_feedback
        q = state.q
        error = q_ref - q
        if robot.is_planar_model:
            error[2] = (error[2] + np.pi) % (2.0 * np.pi) - np.pi
        qd = qd_ref + k * error
        if robot.base_kind == "differential":
            out = np.concatenate([self._drive_reference(q, q_ref, qd_ref), qd[3:]])
        else:
            out = qd
        self.plan_saturation = float(np.max(np.abs(out) / robot.velocity_limit))
        return np.clip(out, -robot.velocity_limit, robot.velocity_limit)

    def _drive_reference(self, q: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
        """Wheel rates that track the planned pose of the axle midpoint P_0, shape (2,).

        Not in the thesis (which tracks the end effector only). Steering the
        mounting point P_M alone (``J_m^{-1}`` of Eq. 2.95) leaves the heading
        as internal dynamics, unstable when the plan drives backwards: the
        base then turns round (measured: 3.1 rad off the plan on
        ``worlds/four_cubes.yaml``). Kanayama et al.'s tracking law (1990,
        "A stable tracking control method for an autonomous mobile robot"),
        with the heading term taken with ``|v_r|`` so that it also holds in
        reverse and an extra heading gain for the turns in place:

            e = R(-psi) (p_ref - p),  e_psi = psi_ref - psi,
            v = v_r cos e_psi + k e_x,
            omega = omega_r + v_r k_y e_y + (k_psi |v_r| + k) sin e_psi,

        with ``V = (e_x^2 + e_y^2)/2 + (1 - cos e_psi)/k_y`` decreasing:
        ``V_dot = -k e_x^2 - (k_psi |v_r| + k) sin^2 e_psi / k_y``.
        ``k = joint_feedback``; ``k_y = (2 k / 1 m/s)^2`` and
        ``k_psi = 2 sqrt(k_y)`` damp the lateral error critically at the
        rate ``2 k |v_r| / (1 m/s)``.
        """
        drive = self.robot.drive
        assert drive is not None
        k = self.config.joint_feedback
        k_y = (2.0 * k) ** 2
        k_psi = 2.0 * math.sqrt(k_y)
        d = drive.mount_offset
        psi, psi_r = float(q[2]), float(q_ref[2])
        heading, heading_r = (
            np.array([math.cos(psi), math.sin(psi)]),
            np.array([math.cos(psi_r), math.sin(psi_r)]),
        )
        p0 = q[:2] - d * heading
        p0_r = q_ref[:2] - d * heading_r
        omega_r = float(qd_ref[2])
        # P_0's planned velocity: P_M's less the offset's rotation.
        p0_dot_r = qd_ref[:2] - d * omega_r * np.array([-heading_r[1], heading_r[0]])
        v_r = float(p0_dot_r @ heading_r)
        gap = p0_r - p0
        e_x = float(gap @ heading)
        e_y = float(-gap[0] * heading[1] + gap[1] * heading[0])
        e_psi = (psi_r - psi + math.pi) % (2.0 * math.pi) - math.pi
        v = v_r * math.cos(e_psi) + k * e_x
        omega = omega_r + v_r * k_y * e_y + (k_psi * abs(v_r) + k) * math.sin(e_psi)
        r, b = drive.wheel_radius, drive.half_track
        return np.array([(v - b * omega) / r, (v + b * omega) / r])

    def problem(
        self,
        state: ControlState,
        position: np.ndarray,
        velocity: np.ndarray,
        joint_reference: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[TrackingProblem, np.ndarray]:
        """Build the period's tracking problem.

        Parameters
        ----------
        state : ControlState
            Current robot state.
        position, velocity : ndarray, shape (3,)
            ``r_d`` (m) and ``r_dot_d`` (m/s).

        Returns
        -------
        TrackingProblem
            Jacobian, ``v_d`` and merged bounds.
        ndarray, shape (3,)
            The current end-effector position.
        """
        robot = self.robot
        ee, J = robot.position_and_jacobian(state)
        v_d = -self.k1 * (ee - position) + velocity  # Eq. (2.103)
        bounds = merged_velocity_bounds(
            robot.joint_positions(state),
            robot.position_lower,
            robot.position_upper,
            robot.velocity_limit,
            self.config.beta,
        )
        preferred = weights = None
        self.plan_saturation = 0.0
        if joint_reference is not None:
            preferred = self.joint_velocity_reference(state, *joint_reference)
            weights = self._reference_weights
            self.plan_saturation = max(
                self.plan_saturation, _braking_ratio(joint_reference[1], robot, bounds)
            )
        dampers = None
        damping = self.config.dampers
        if self.proximity is not None and damping is not None:
            self._near = self.proximity.near(state.q, damping.influence)
            dampers = damper_rows(
                self._near,
                lambda joint, point: robot.point_jacobian(state, joint, point),
                robot.n,
                damping,
            )
        problem = TrackingProblem(J, v_d, bounds, robot.joint_names, preferred, weights, dampers)
        return problem, ee

    def step(self, state: ControlState, reference: TaskSample, t: float) -> StepResult:
        """Compute one period's command for the reference sample ``reference`` at ``t`` (s).

        Raises
        ------
        NonFiniteInputError
            If the state, the reference or the Jacobian is NaN or infinite.
        InfeasibleQPError
            If a stage cannot be solved (without the slack stage an
            infeasible reference makes the equality unsatisfiable).
        SingularJacobianError
            If ``J_w`` stays singular for ``singular_patience`` seconds
            while the slack is active.
        """
        start = time.perf_counter()
        position, velocity = reference.position, reference.velocity
        if not np.isfinite(np.concatenate([state.q, position, velocity])).all():
            raise NonFiniteInputError(_nonfinite_message(state, position, velocity), time=t)
        problem, ee = self.problem(state, position, velocity, reference.joints)
        if not np.isfinite(problem.jacobian).all():
            raise NonFiniteInputError("the Jacobian is NaN or infinite", time=t)
        options = self.config.options
        stage1, slack = self._slack_stage(problem, t)
        _, stage2 = self._tracking_stage(problem, slack if options.slack else None, t)
        n = problem.jacobian.shape[1]
        # Solvers meet the bounds to their tolerance (daqp: 1e-6); the bounds
        # are physical limits, so the command is clipped into them exactly.
        command = np.clip(stage2.x[:n], problem.bounds.lower, problem.bounds.upper)
        varsigma = float(stage2.x[n]) if options.infinity_norm else float(np.abs(command).max())
        step_time = time.perf_counter() - start  # excludes the check solver
        agreement = float("nan")
        if self.check is not None:
            agreement = self._agreement(problem, stage2, t)
        residual = stage2.residual
        if stage1 is not None and np.isfinite(stage1.residual):
            residual = max(residual, stage1.residual)
        self._watch_solver(residual, stage2.kkt_error, t)
        stages = (stage2,) if stage1 is None else (stage1, stage2)
        return StepResult(
            command=command,
            varsigma=varsigma,
            slack=slack,
            desired_velocity=problem.desired_velocity,
            ee_position=ee,
            solve_time_s=sum(s.solve_time_s for s in stages),
            step_time_s=step_time,
            residual=residual,
            kkt_error=stage2.kkt_error,
            agreement=agreement,
            iterations=sum(s.iterations for s in stages),
            nearest_distance=self._nearest(),
            damper_pairs=len(self._near),
            plan_saturation=self.plan_saturation,
        )

    def _nearest(self) -> float:
        if self.proximity is None or self.config.dampers is None:
            return float("nan")
        return self._near[0].distance if self._near else float("inf")

    def _slack_stage(
        self, problem: TrackingProblem, t: float
    ) -> tuple[SolverResult | None, np.ndarray]:
        """Stage 1 and its slack ``w`` (zeros, no result, without the slack stage)."""
        if not self.config.options.slack:
            return None, np.zeros(problem.desired_velocity.shape[0])
        stage1 = self._solve(self.solver, self.builder.slack_stage(problem), "slack", t)
        slack = self._slack(problem, stage1.x)
        self._watch_singularity(problem.jacobian, slack, t)
        return stage1, slack

    def _watch_solver(self, residual: float, kkt: float, t: float) -> None:
        """Log an inexact solver's first residual above the warning tolerance; count the rest."""
        tolerance = self.config.solver_warn_tolerance
        if residual > tolerance or kkt > tolerance:
            if self.warnings == 0:
                log.warning(
                    "t = %.3f s: solver %s residual %.2e, KKT error %.2e exceed %.0e "
                    "(further warnings are counted in the report)",
                    t,
                    self.solver.name,
                    residual,
                    kkt,
                    tolerance,
                )
            self.warnings += 1

    def _tracking_stage(
        self, problem: TrackingProblem, slack: np.ndarray | None, t: float
    ) -> tuple[QuadraticProgram, SolverResult]:
        """Stage 2; if an exact solver reports the banded problem infeasible, widen the band.

        The band only exists when the slack is active, and its feasible set
        always contains the stage-1 solution; a failure there is numerical
        (the set is thin), so the band is widened tenfold up to 1e-3 m/s
        before the failure is reported.
        """
        band, tolerance = self._band_and_tolerance()
        qp = self.builder.tracking_stage(problem, slack, band, tolerance)
        banded = qp.A.shape[0] == 0 and slack is not None
        while True:
            last_try = not banded or band >= MAX_BAND
            solution = self._solve(self.solver, qp, "tracking", t, raise_on_failure=last_try)
            if solution.converged or not self.solver.exact or last_try:
                return qp, solution
            band *= 10.0
            self.band_widenings += 1
            qp = self.builder.tracking_stage(problem, slack, band, tolerance)

    def _solve(
        self,
        solver: QPSolver,
        qp: QuadraticProgram,
        stage: str,
        t: float,
        raise_on_failure: bool = True,
    ) -> SolverResult:
        solution = solver.solve(qp, stage)
        if not np.isfinite(solution.x).all():
            raise InfeasibleQPError(
                f"{solver.name} solver returned a non-finite solution for the {stage} QP", time=t
            )
        # An online solver that has not converged has not caught up yet; an
        # exact one that has not has found the QP infeasible.
        if not solution.converged and solver.exact and raise_on_failure:
            hint = (
                " (the reference is infeasible for the joint limits; enable the slack stage)"
                if stage == "tracking" and not self.config.options.slack
                else ""
            )
            raise InfeasibleQPError(
                f"the {stage} QP could not be solved: {solution.status}{hint}", time=t
            )
        return solution

    def _agreement(self, problem: TrackingProblem, stage2: SolverResult, t: float) -> float:
        if self.check is None:
            return float("nan")
        slack = None
        if self.config.options.slack:
            first = self._solve(self.check, self.builder.slack_stage(problem), "slack", t)
            slack = self._slack(problem, first.x)
        # The check solves the QP the tracked solver solved (same band choice).
        qp_check = self.builder.tracking_stage(problem, slack, *self._band_and_tolerance())
        other = self._solve(self.check, qp_check, "tracking", t, raise_on_failure=False)
        n = problem.jacobian.shape[1]
        return float(np.abs(other.x[:n] - stage2.x[:n]).max())

    def _band_and_tolerance(self) -> tuple[float, float]:
        """Band half-width and slack tolerance of stage 2 for the tracked solver.

        An inexact solver (the TNN) declares its task-velocity accuracy
        (``task_accuracy``, m/s): a slack below it cannot be told from zero,
        and a band thinner than it would make its rows nearly coincide.
        """
        accuracy = self.solver.task_accuracy
        options = self.config.options
        return max(options.band, accuracy), max(options.slack_tolerance, accuracy)

    def _slack(self, problem: TrackingProblem, stage1_x: np.ndarray) -> np.ndarray:
        """``w = v_d - Lambda x_1`` (Eq. 2.120) with ``x_1`` clipped into the bounds.

        Solvers meet the bounds only to a tolerance; with the clipped ``x_1``
        the stage-2 target ``v_d - w = Lambda x_1`` is reachable exactly
        (``x_1`` itself is feasible), so stage 2 is never infeasible by a
        rounding error. For an inexact solver a slack within its
        ``task_accuracy`` is its own error, not a property of the reference,
        and is set to zero: otherwise stage 2 would chase the network's stage-1
        error instead of ``v_d`` (measured on the '8': agreement with daqp
        1e-3 rad/s where ``J`` is poorly conditioned).
        """
        J = problem.jacobian
        x1 = np.clip(stage1_x[: J.shape[1]], problem.bounds.lower, problem.bounds.upper)
        slack = problem.desired_velocity - J @ x1
        accuracy = self.solver.task_accuracy
        if accuracy > 0.0 and float(np.linalg.norm(slack)) <= accuracy:
            slack[:] = 0.0
        return slack

    def _watch_singularity(self, J: np.ndarray, slack: np.ndarray, t: float) -> None:
        if float(np.linalg.norm(slack)) <= self._band_and_tolerance()[1]:
            self._singular_since = None
            return
        sigma_min = float(np.sqrt(max(np.linalg.eigvalsh(J @ J.T)[0], 0.0)))
        if sigma_min >= self.config.singular_tolerance:
            self._singular_since = None
            return
        if self._singular_since is None:
            self._singular_since = t
        elif t - self._singular_since >= self.config.singular_patience:
            raise SingularJacobianError(
                f"the task Jacobian has been singular (sigma_min = {sigma_min:.1e} m/rad) "
                f"since t = {self._singular_since:.3f} s while the reference needs the lost "
                f"direction (slack |w| = {np.linalg.norm(slack):.3g} m/s)",
                time=t,
            )


def _braking_ratio(qd_ref: np.ndarray, robot: ControlledRobot, bounds: VelocityBounds) -> float:
    """Largest ratio of a planned joint velocity to its merged bound (Eq. 2.100).

    Near a position limit the merged bound brakes a joint before the plan
    does (``beta (q_max - q)``); a plan that runs up to the limit at speed is
    then followed with a lag of its speed over ``beta``, unless the reference
    clock slows (:mod:`hocil_control.time_scaling`). Only the joints with
    position limits count: the wheels' speed is in
    :meth:`Tracker.joint_velocity_reference`.
    """
    offset = robot.arm_offset
    ff = np.asarray(qd_ref[offset:], dtype=float)
    lower = bounds.lower[robot.n_base :]
    upper = bounds.upper[robot.n_base :]
    bound = np.where(ff > 0.0, upper, -lower)
    moving = np.abs(ff) > 1e-6
    if not moving.any():
        return 0.0
    room = np.maximum(bound[moving], 1e-9)
    return float(np.max(np.abs(ff[moving]) / room))


def _nonfinite_message(state: ControlState, position: np.ndarray, velocity: np.ndarray) -> str:
    if not np.isfinite(state.q).all():
        return f"the robot state is NaN or infinite: q = {np.array2string(state.q, precision=3)}"
    if not np.isfinite(position).all():
        return f"the reference position is NaN or infinite: {position}"
    return f"the reference velocity is NaN or infinite: {velocity}"
