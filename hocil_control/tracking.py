"""The track loop: one control period after another, tracker then executor.

Thesis Sec. 2.3.5. :func:`track` runs a :class:`~hocil_control.tracker.Tracker`
along a :class:`~hocil.trajectory.TaskTrajectory` and hands each command to an
:class:`~hocil_control.executors.Executor` (kinematic or MuJoCo), recording a
:class:`TrackingLog`; :func:`tracking_metrics` summarises the log for the
report, and :func:`write_tracking_csv` writes it. The composition root
(:func:`hocil.pipeline.run_trajectory`) wires a source, a tracker and an
executor through this loop.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import ControlError
from hocil.trajectory import TaskTrajectory
from hocil_control.executors import Executor
from hocil_control.kinematics import ControlledRobot
from hocil_control.tracker import Tracker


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

    Returns the log (truncated at a fault) and the fault, if any; a fault is
    not raised so the partial log can still be saved and inspected.
    """
    robot = tracker.robot
    K = trajectory.t.shape[0]
    n = robot.n
    n_q = robot.robot.n
    dt = trajectory.period
    if abs(dt - tracker.config.period) > 1e-12:
        raise ValueError(
            f"reference sampled every {dt} s but the tracker runs every {tracker.config.period} s"
        )
    arrays = {
        "ee_actual": np.full((K, 3), np.nan),
        "joint_positions": np.full((K, n), np.nan),
        "configuration": np.full((K, n_q), np.nan),
        "command": np.full((K, n), np.nan),
        "varsigma": np.full(K, np.nan),
        "slack_norm": np.full(K, np.nan),
        "solve_time": np.full(K, np.nan),
        "step_time": np.full(K, np.nan),
        "residual": np.full(K, np.nan),
        "kkt_error": np.full(K, np.nan),
        "agreement": np.full(K, np.nan),
        "iterations": np.zeros(K, dtype=np.int64),
    }
    fault: ControlError | None = None
    done = K
    last_report = time.perf_counter()
    state = executor.state
    q_ref, qd_ref = trajectory.q, trajectory.qd
    use_joints = use_joint_reference and q_ref is not None and qd_ref is not None
    for k in range(K):
        t = float(trajectory.t[k])
        joint_ref = (q_ref[k], qd_ref[k]) if use_joints else None  # type: ignore[index]
        try:
            step = tracker.step(state, trajectory.position[k], trajectory.velocity[k], t, joint_ref)
        except ControlError as exc:
            fault = exc
            done = k
            break
        arrays["ee_actual"][k] = step.ee_position
        arrays["joint_positions"][k] = robot.joint_positions(state)
        arrays["configuration"][k] = state.q
        arrays["command"][k] = step.command
        arrays["varsigma"][k] = step.varsigma
        arrays["slack_norm"][k] = math.sqrt(float(step.slack @ step.slack))
        arrays["solve_time"][k] = step.solve_time_s
        arrays["step_time"][k] = step.step_time_s
        arrays["residual"][k] = step.residual
        arrays["kkt_error"][k] = step.kkt_error
        arrays["agreement"][k] = step.agreement
        arrays["iterations"][k] = step.iterations
        try:
            state = executor.apply(step.command, dt)
        except ControlError as exc:
            fault = exc
            done = k + 1
            break
        if progress is not None and time.perf_counter() - last_report >= 1.0:
            last_report = time.perf_counter()
            progress(t, float(np.linalg.norm(step.ee_position - trajectory.position[k])))
    sl = slice(0, done)
    trimmed = {key: value[sl] for key, value in arrays.items()}
    tracking_log = TrackingLog(
        t=trajectory.t[sl],
        ee_reference=trajectory.position[sl],
        joint_names=robot.joint_names,
        **trimmed,
    )
    return tracking_log, fault


def tracking_metrics(
    tracking_log: TrackingLog,
    robot: ControlledRobot,
    names: tuple[str, str, str],
    warmup: float,
    executor_report: dict[str, Any],
    tracker: Tracker,
    fault: ControlError | None,
    slack_report_threshold: float = 1e-4,
) -> dict[str, Any]:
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
    executor_report : dict
        The executor's own metrics (merged in).
    tracker : Tracker
        Its configuration and warning count.
    fault : ControlError or None
        The fault that stopped the run, if any.
    slack_report_threshold : float
        ``||w||`` (m/s) above which a period counts as slack-active.
    """
    source, solver, executor = names
    err = tracking_log.ee_error
    steady = tracking_log.t >= warmup
    joints = tracking_log.joint_positions
    tol = 1e-6
    over_position = (joints < robot.position_lower - tol) | (joints > robot.position_upper + tol)
    over_velocity = np.abs(tracking_log.command) > robot.velocity_limit * (1 + 1e-6) + 1e-9
    violations = int(np.count_nonzero(over_position.any(axis=1) | over_velocity.any(axis=1)))
    residual = tracking_log.residual[np.isfinite(tracking_log.residual)]
    agreement = tracking_log.agreement[np.isfinite(tracking_log.agreement)]
    agreement_steady = tracking_log.agreement[steady & np.isfinite(tracking_log.agreement)]
    step_us = tracking_log.step_time * 1e6
    solve_us = tracking_log.solve_time * 1e6

    def stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float | None:
        return float(fn(values)) if values.size else None

    metrics: dict[str, Any] = {
        "tracked": fault is None,
        "fault": str(fault) if fault is not None else None,
        "source": source,
        "solver": solver,
        "executor": executor,
        "control_rate_hz": tracker.config.control_rate,
        "periods": int(tracking_log.t.shape[0]),
        "ee_error_max_m": stat(err, np.max),
        "ee_error_rms_m": stat(err, lambda e: np.sqrt(np.mean(e**2))),
        "ee_error_final_m": float(err[-1]) if err.size else None,
        "steady_state_from_s": warmup,
        "ee_error_steady_max_m": stat(err[steady], np.max),
        "ee_error_steady_rms_m": stat(err[steady], lambda e: np.sqrt(np.mean(e**2))),
        "slack_active_fraction": stat(tracking_log.slack_norm > slack_report_threshold, np.mean),
        "slack_threshold_m_s": slack_report_threshold,
        "slack_max_m_s": stat(tracking_log.slack_norm, np.max),
        "joint_limit_violations": violations,
        "varsigma_max_rad_s": stat(tracking_log.varsigma, np.max),
        "joint_speed_max_rad_s": stat(np.abs(tracking_log.command), np.max),
        "solver_time_median_us": stat(solve_us, np.median),
        "solver_time_p99_us": stat(solve_us, lambda s: np.percentile(s, 99)),
        "control_step_median_us": stat(step_us, np.median),
        "control_step_p99_us": stat(step_us, lambda s: np.percentile(s, 99)),
        "solver_iterations_median": stat(tracking_log.iterations, np.median),
        "solver_warnings": tracker.warnings,
        "tnn_residual_max": stat(residual, np.max) if solver == "tnn" else None,
        "tnn_kkt_error_max": (
            stat(tracking_log.kkt_error[np.isfinite(tracking_log.kkt_error)], np.max)
            if solver == "tnn"
            else None
        ),
        "solver_agreement_max_rad_s": stat(agreement, np.max),
        "solver_agreement_steady_max_rad_s": stat(agreement_steady, np.max),
        "tracker": {
            "k1": tracker.config.k1,
            "beta": tracker.config.beta,
            "c0": tracker.config.weights.c0,
            "c1": tracker.config.weights.c1,
            "c2": tracker.config.weights.c2,
            "infinity_norm": tracker.config.options.infinity_norm,
            "slack": tracker.config.options.slack,
        },
    }
    metrics.update(executor_report)
    # Contacts between robot and obstacles exist only in the physics executor.
    metrics["robot_obstacle_contacts"] = executor_report.get("mujoco_robot_obstacle_contacts")
    return metrics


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
    with csv_path.open("w", newline="") as fh:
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


__all__ = ["TrackingLog", "track", "tracking_metrics", "write_tracking_csv"]
