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
) -> tuple[TrackingLog, ControlError | None]:
    """Run the tracker along ``trajectory``, one period per sample.

    If the trajectory carries a joint-space reference (the planner's) and
    ``use_joint_reference`` is set, the redundancy is steered towards it.
    ``progress(t, error)`` is called at most once per second of wall time.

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
    log = Recorder(
        K,
        {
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
    q_ref, qd_ref = trajectory.q, trajectory.qd
    joints = use_joint_reference and q_ref is not None and qd_ref is not None

    def reference(k: int, t: float) -> TaskSample:
        joint_ref = (q_ref[k], qd_ref[k]) if joints else None  # type: ignore[index]
        return TaskSample(trajectory.position[k], trajectory.velocity[k], joint_ref)

    last_report = [time.perf_counter()]

    def record(k: int, t: float, state: ControlState, step: StepResult) -> None:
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
        if progress is not None and time.perf_counter() - last_report[0] >= 1.0:
            last_report[0] = time.perf_counter()
            progress(t, float(np.linalg.norm(step.ee_position - trajectory.position[k])))

    outcome = run_loop(tracker, executor, trajectory.t, dt, reference, record, reset=False)
    done = outcome.periods
    tracking_log = TrackingLog(
        t=trajectory.t[:done],
        ee_reference=trajectory.position[:done],
        joint_names=robot.joint_names,
        **log.trimmed(done),
    )
    return tracking_log, outcome.fault


def _stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float | None:
    """``fn(values)`` as a float, None for an empty window."""
    return float(fn(values)) if values.size else None


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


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
    """
    source, solver, executor = names
    lg = tracking_log
    err = lg.ee_error
    steady = lg.t >= warmup
    finite_agreement = np.isfinite(lg.agreement)
    step_us = lg.step_time * 1e6
    solve_us = lg.solve_time * 1e6
    tnn = solver == "tnn"
    config = tracker.config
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
        tracker=TrackerSettings(
            k1=config.k1,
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
                ]
            )
    return csv_path


__all__ = ["TrackingLog", "limit_violations", "track", "tracking_report", "write_tracking_csv"]
