"""The main run: the tracker along a task trajectory, through the one control loop.

Thesis Sec. 2.3.5. :func:`track` runs a :class:`~hocil_control.tracker.Tracker`
along a :class:`~hocil.trajectory.TaskTrajectory` and hands each command to an
:class:`~hocil_control.executors.Executor` (kinematic or MuJoCo) through
:func:`hocil_control.loop.run_loop`, recording a :class:`TrackingLog`;
:func:`tracking_report` summarises the log as the typed
:class:`hocil.report.TrackingReport` of ``metrics.json``, and
:func:`write_tracking_csv` writes it. The composition root
(:func:`hocil.pipeline.run_trajectory`) wires a source, a tracker and an
executor through this module.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import ControlConfigError, ControlError
from hocil.io import atomic_open
from hocil.report import TrackerSettings, TrackingReport
from hocil.trajectory import TaskTrajectory
from hocil_control.executors import Executor
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.loop import Recorder, run_loop
from hocil_control.time_scaling import ReferenceClock, TimeScalingConfig
from hocil_control.tracker import StepResult, TaskSample, Tracker


@dataclass
class TrackingLog:
    """Per-period record of a tracking run (K periods, n joints).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Period start times, s.
    ee_reference : ndarray, shape (K, 3)
        ``r_d``, m.
    ee_actual : ndarray, shape (K, 3)
        End effector at the period start, m.
    joint_positions : ndarray, shape (K, n)
        Controlled joint positions (wheel angles, arm), rad.
    configuration : ndarray, shape (K, n_q)
        Planning-coordinate configuration, rad or m.
    command : ndarray, shape (K, n)
        Joint-velocity commands, rad/s.
    varsigma : ndarray, shape (K,)
        Infinity-norm variable, rad/s.
    slack_norm : ndarray, shape (K,)
        ``||w||``, m/s.
    solve_time : ndarray, shape (K,)
        Both QP solves, s.
    step_time : ndarray, shape (K,)
        Whole control step (Jacobian, build, solve), s.
    residual, kkt_error, agreement : ndarray, shape (K,)
        Solver diagnostics (NaN where unavailable).
    iterations : ndarray, shape (K,)
        Solver iterations or network steps per period.
    joint_names : tuple of str
        Controlled joint names, length n.
    reference_time : ndarray, shape (K,)
        The reference clock ``tau`` of each period, s (equal to ``t``
        without time scaling).
    time_scale : ndarray, shape (K,)
        ``s_dot`` of each period (:mod:`hocil_control.time_scaling`).
    configuration_reference : ndarray, shape (K, n_q), optional
        The planned configuration ``q_ref(tau)`` (sources with a joint-space
        reference only).
    nearest_distance : ndarray, shape (K,)
        Smallest distance seen by the dampers' proximity sensor, m (NaN
        without one, inf when nothing was within its influence distance).
    """

    t: np.ndarray
    ee_reference: np.ndarray
    ee_actual: np.ndarray
    joint_positions: np.ndarray
    configuration: np.ndarray
    command: np.ndarray
    varsigma: np.ndarray
    slack_norm: np.ndarray
    solve_time: np.ndarray
    step_time: np.ndarray
    residual: np.ndarray
    kkt_error: np.ndarray
    agreement: np.ndarray
    iterations: np.ndarray
    joint_names: tuple[str, ...]
    reference_time: np.ndarray
    time_scale: np.ndarray
    configuration_reference: np.ndarray | None
    nearest_distance: np.ndarray

    @property
    def ee_error(self) -> np.ndarray:
        """``||r - r_d||`` per period, shape (K,), m."""
        return np.asarray(np.linalg.norm(self.ee_actual - self.ee_reference, axis=1))


def track(
    trajectory: TaskTrajectory,
    tracker: Tracker,
    executor: Executor,
    progress: Callable[[float, float], None] | None = None,
    use_joint_reference: bool = True,
    time_scaling: TimeScalingConfig | None = None,
) -> tuple[TrackingLog, ControlError | None]:
    """Run the tracker along ``trajectory``, one period per sample.

    If the trajectory carries a joint-space reference (the planner's) and
    ``use_joint_reference`` is set, the redundancy is steered towards it.
    With ``time_scaling`` the reference clock slows while the slack is
    active (:mod:`hocil_control.time_scaling`) and the run lasts until the
    clock reaches the reference's end. ``progress(t, error)`` is called at
    most once per second of wall time.

    Returns the log (truncated at a fault) and the fault, if any; a fault is
    not raised so the partial log can still be saved and inspected.
    """
    robot = tracker.robot
    K = trajectory.t.shape[0]
    n = robot.n
    dt = trajectory.period
    if abs(dt - tracker.config.period) > 1e-12:
        raise ControlConfigError(
            f"reference sampled every {dt} s but the tracker runs every {tracker.config.period} s"
        )
    q_ref, qd_ref = trajectory.q, trajectory.qd
    joints = use_joint_reference and q_ref is not None and qd_ref is not None
    clock = ReferenceClock(trajectory, time_scaling, joints)
    periods = clock.max_periods
    log = Recorder(
        periods,
        {
            "ee_reference": (3,),
            "reference_time": (),
            "time_scale": (),
            "configuration_reference": (robot.robot.n,),
            "nearest_distance": (),
            "ee_actual": (3,),
            "joint_positions": (n,),
            "configuration": (robot.robot.n,),
            "command": (n,),
            "varsigma": (),
            "slack_norm": (),
            "solve_time": (),
            "step_time": (),
            "residual": (),
            "kkt_error": (),
            "agreement": (),
            "iterations": (),
        },
        {"iterations": np.int64},
    )
    samples: list[TaskSample] = []

    def reference(k: int, t: float) -> TaskSample:
        sample = clock.sample()
        samples[:] = [sample]
        return sample

    last_report = [time.perf_counter()]

    def record(k: int, t: float, state: ControlState, step: StepResult) -> None:
        sample = samples[0]
        log["ee_reference"][k] = sample.position
        log["reference_time"][k] = clock.tau
        log["time_scale"][k] = clock.rate
        if sample.joints is not None:
            log["configuration_reference"][k] = sample.joints[0]
        log["nearest_distance"][k] = step.nearest_distance
        log["ee_actual"][k] = step.ee_position
        log["joint_positions"][k] = robot.joint_positions(state)
        log["configuration"][k] = state.q
        log["command"][k] = step.command
        log["varsigma"][k] = step.varsigma
        log["slack_norm"][k] = math.sqrt(float(step.slack @ step.slack))
        log["solve_time"][k] = step.solve_time_s
        log["step_time"][k] = step.step_time_s
        log["residual"][k] = step.residual
        log["kkt_error"][k] = step.kkt_error
        log["agreement"][k] = step.agreement
        log["iterations"][k] = step.iterations
        clock.advance(log["slack_norm"][k], step.plan_saturation)
        if progress is not None and time.perf_counter() - last_report[0] >= 1.0:
            last_report[0] = time.perf_counter()
            progress(t, float(np.linalg.norm(step.ee_position - sample.position)))

    times = trajectory.t[0] + dt * np.arange(periods)
    times[:K] = trajectory.t  # the reference's own instants, then the extension
    outcome = run_loop(
        tracker,
        executor,
        times,
        dt,
        reference,
        record,
        reset=False,
        finished=lambda: clock.finished,
    )
    done = outcome.periods
    arrays = log.trimmed(done)
    if not joints:
        arrays["configuration_reference"] = None  # type: ignore[assignment]
    tracking_log = TrackingLog(t=times[:done], joint_names=robot.joint_names, **arrays)
    return tracking_log, outcome.fault


def _stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float | None:
    """``fn(values)`` as a float, None for an empty window."""
    return float(fn(values)) if values.size else None


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def _plan_deviation(lg: TrackingLog, robot: ControlledRobot) -> dict[str, Any]:
    """``plan_deviation_max/rms/coordinate``: executed minus planned configurations."""
    empty = {"plan_deviation_max": None, "plan_deviation_rms": None}
    if lg.configuration_reference is None or not lg.t.size:
        return {**empty, "plan_deviation_coordinate": None}
    error = lg.configuration - lg.configuration_reference
    if robot.is_planar_model:
        error[:, 2] = (error[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
    size = np.abs(error)
    k, j = np.unravel_index(int(np.argmax(size)), size.shape)
    return {
        "plan_deviation_max": float(size[k, j]),
        "plan_deviation_rms": _rms(error),
        "plan_deviation_coordinate": str(robot.robot.joint_names[j]),
    }


def limit_violations(
    tracking_log: TrackingLog, robot: ControlledRobot, tolerance: float = 1e-6
) -> int:
    """Periods with a joint outside its position limits or its speed limit."""
    joints = tracking_log.joint_positions
    over_position = (joints < robot.position_lower - tolerance) | (
        joints > robot.position_upper + tolerance
    )
    over_velocity = np.abs(tracking_log.command) > robot.velocity_limit * (1 + 1e-6) + 1e-9
    return int(np.count_nonzero(over_position.any(axis=1) | over_velocity.any(axis=1)))


def tracking_report(
    tracking_log: TrackingLog,
    robot: ControlledRobot,
    names: tuple[str, str, str],
    warmup: float,
    executor_report: Mapping[str, Any],
    tracker: Tracker,
    fault: ControlError | None,
    slack_report_threshold: float = 1e-4,
    reference_end: float = float("nan"),
) -> TrackingReport:
    """The tracking part of ``metrics.json``.

    Parameters
    ----------
    tracking_log : TrackingLog
        The run.
    robot : ControlledRobot
        Its limits (for the violation count).
    names : tuple of str
        ``(source, solver, executor)`` names, for the report.
    warmup : float
        Start of the steady-state window, s.
    executor_report : mapping
        The executor's own metrics (merged in).
    tracker : Tracker
        Its configuration and warning count.
    fault : ControlError or None
        The fault that stopped the run, if any.
    slack_report_threshold : float
        ``||w||`` (m/s) above which a period counts as slack-active.
    reference_end : float
        Last instant of the reference, s (for ``reference_completed``; NaN:
        the last logged reference time).
    """
    if not np.isfinite(reference_end):
        reference_end = float(tracking_log.reference_time[-1]) if tracking_log.t.size else 0.0
    source, solver, executor = names
    lg = tracking_log
    err = lg.ee_error
    steady = lg.t >= warmup
    finite_agreement = np.isfinite(lg.agreement)
    step_us = lg.step_time * 1e6
    solve_us = lg.solve_time * 1e6
    tnn = solver == "tnn"
    config = tracker.config
    near = lg.nearest_distance
    completed = bool(lg.reference_time.size) and bool(
        lg.reference_time[-1] >= reference_end - 1e-9 * max(1.0, abs(reference_end))
    )
    extra = float(lg.t[-1] - lg.reference_time[-1]) if lg.t.size else 0.0
    return TrackingReport(
        tracked=fault is None,
        fault=str(fault) if fault is not None else None,
        source=source,
        solver=solver,
        executor=executor,
        control_rate_hz=config.control_rate,
        periods=int(lg.t.shape[0]),
        ee_error_max_m=_stat(err, np.max),
        ee_error_rms_m=_stat(err, _rms),
        ee_error_final_m=float(err[-1]) if err.size else None,
        steady_state_from_s=warmup,
        ee_error_steady_max_m=_stat(err[steady], np.max),
        ee_error_steady_rms_m=_stat(err[steady], _rms),
        slack_active_fraction=_stat(lg.slack_norm > slack_report_threshold, np.mean),
        slack_threshold_m_s=slack_report_threshold,
        slack_max_m_s=_stat(lg.slack_norm, np.max),
        joint_limit_violations=limit_violations(lg, robot),
        varsigma_max_rad_s=_stat(lg.varsigma, np.max),
        joint_speed_max_rad_s=_stat(np.abs(lg.command), np.max),
        solver_time_median_us=_stat(solve_us, np.median),
        solver_time_p99_us=_stat(solve_us, lambda s: np.percentile(s, 99)),
        control_step_median_us=_stat(step_us, np.median),
        control_step_p99_us=_stat(step_us, lambda s: np.percentile(s, 99)),
        solver_iterations_median=_stat(lg.iterations, np.median),
        solver_warnings=tracker.warnings,
        tnn_residual_max=_stat(lg.residual[np.isfinite(lg.residual)], np.max) if tnn else None,
        tnn_kkt_error_max=(_stat(lg.kkt_error[np.isfinite(lg.kkt_error)], np.max) if tnn else None),
        solver_agreement_max_rad_s=_stat(lg.agreement[finite_agreement], np.max),
        solver_agreement_steady_max_rad_s=_stat(lg.agreement[steady & finite_agreement], np.max),
        **_plan_deviation(lg, robot),
        time_scaling_min=_stat(lg.time_scale, np.min) or 1.0,
        extra_duration_s=extra,
        reference_completed=completed,
        damper_nearest_distance_m=_stat(near[np.isfinite(near)], np.min),
        tracker=TrackerSettings(
            k1=tracker.k1,
            beta=config.beta,
            c0=config.weights.c0,
            c1=config.weights.c1,
            c2=config.weights.c2,
            infinity_norm=config.options.infinity_norm,
            slack=config.options.slack,
        ),
        executor_metrics=dict(executor_report),
        # Contacts between robot and obstacles exist only in the physics executor.
        robot_obstacle_contacts=executor_report.get("mujoco_robot_obstacle_contacts"),
    )


def write_tracking_csv(tracking_log: TrackingLog, path: str | Path) -> Path:
    """Write ``tracking.csv``: one row per control period (columns in the README)."""
    lg = tracking_log
    names = lg.joint_names
    header = [
        "t",
        "ref_x", "ref_y", "ref_z",
        "ee_x", "ee_y", "ee_z",
        "ee_error",
        *(f"q_{n}" for n in names),
        *(f"d_{n}" for n in names),
        "varsigma", "slack_norm", "solver_time_us", "step_time_us",
        "residual", "kkt_error", "agreement", "iterations",
        "tau", "s_dot", "nearest_distance",
    ]  # fmt: skip
    err = lg.ee_error
    csv_path = Path(path)
    with atomic_open(csv_path) as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for k in range(lg.t.shape[0]):
            writer.writerow(
                [
                    f"{lg.t[k]:.6f}",
                    *(f"{v:.9g}" for v in lg.ee_reference[k]),
                    *(f"{v:.9g}" for v in lg.ee_actual[k]),
                    f"{err[k]:.9g}",
                    *(f"{v:.9g}" for v in lg.joint_positions[k]),
                    *(f"{v:.9g}" for v in lg.command[k]),
                    f"{lg.varsigma[k]:.9g}",
                    f"{lg.slack_norm[k]:.9g}",
                    f"{lg.solve_time[k] * 1e6:.2f}",
                    f"{lg.step_time[k] * 1e6:.2f}",
                    f"{lg.residual[k]:.3g}",
                    f"{lg.kkt_error[k]:.3g}",
                    f"{lg.agreement[k]:.3g}",
                    int(lg.iterations[k]),
                    f"{lg.reference_time[k]:.6f}",
                    f"{lg.time_scale[k]:.6g}",
                    f"{lg.nearest_distance[k]:.6g}",
                ]
            )
    return csv_path


__all__ = ["TrackingLog", "limit_violations", "track", "tracking_report", "write_tracking_csv"]
