"""Plan a world end to end: resolve the query, plan, shortcut, time-parameterise, verify, save.

Python API (the equivalent of ``hocil plan``)::

    from hocil_plan.pipeline import plan_world, save_outputs
    from hocil.world import load_world

    world = load_world("worlds/default.yaml")
    outcome = plan_world(world, time_limit=5.0, seed=1)
    if outcome.solved:
        save_outputs(outcome, "out/")

Failures of the query (a start in collision, an unreachable goal) raise
:class:`~hocil.errors.InvalidStateError`; a planner that finds no path in
time is an expected outcome, reported by ``outcome.status``.

A differential-drive base (``mobile_iiwa``, ``RobotModel.base_motion ==
"differential"``) cannot follow the planner's holonomic edges, so its
shortcut path is converted into certified turn-in-place / straight-drive
segments (:mod:`hocil_plan.nonholonomic`) and each segment is timed rest to
rest (:func:`~hocil_plan.timing.time_parameterize_segments`). A path that
cannot be converted is reported as the status ``not drivable``.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import InvalidStateError
from hocil.trajectory import JointTrajectory
from hocil.world import Query, World
from hocil_plan.collision import CollisionChecker, fine_check_path
from hocil_plan.ik import solve_ik
from hocil_plan.nonholonomic import (
    DriveConfig,
    DrivePath,
    convert_to_drive,
    dense_times,
    lateral_velocity,
    wheel_rates,
)
from hocil_plan.planning import PlannerOptions, PlanningProblem, PlanResult, PlanStatus
from hocil_plan.shortcut import path_length
from hocil_plan.timing import (
    TimingLimits,
    TimingReport,
    limits_from_robot,
    time_parameterize,
    time_parameterize_segments,
)

log = logging.getLogger(__name__)

#: Replans at half the motion resolution when a planned path fails its certificate.
MAX_REPLANS = 2
#: Period of the saved trajectory samples, s.
SAMPLE_PERIOD = 0.01
#: Sampling period of the nonholonomic-constraint and wheel-speed metrics, s.
NONHOLONOMIC_CHECK_PERIOD = 0.001


@dataclass
class PlanOutcome:
    """Everything one planning run produced.

    Attributes
    ----------
    world : World
    status : PlanStatus
    start, goal : ndarray, shape (n,)
        The resolved start and goal configurations.
    plan : PlanResult
        The planner's raw result.
    path : ndarray, shape (K, n)
        The shortcut path (empty if unsolved); for a holonomic or fixed base
        the path that was time-parameterised.
    trajectory : JointTrajectory or None
        For a differential drive a :class:`~hocil_plan.timing.PiecewiseTrajectory`.
    timing : TimingReport or None
    checker : CollisionChecker or None
    drive : DrivePath or None
        The differential-drive conversion of ``path`` that was
        time-parameterised (None for other bases or before conversion).
    metrics : dict
        The content of ``metrics.json``.
    """

    world: World
    status: PlanStatus
    start: np.ndarray
    goal: np.ndarray
    plan: PlanResult
    path: np.ndarray
    trajectory: JointTrajectory | None = None
    timing: TimingReport | None = None
    checker: CollisionChecker | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    drive: DrivePath | None = None

    @property
    def solved(self) -> bool:
        """True if a path was found and time-parameterised."""
        return self.status is PlanStatus.EXACT_SOLUTION and self.trajectory is not None


def make_checker(world: World, num_threads: int = 1) -> CollisionChecker:
    """The collision checker of a world's robot and obstacles, with its safety margin."""
    return CollisionChecker(
        world.robot,
        world.obstacles,
        num_threads=num_threads,
        margin=world.planner.clearance,
        allowed_contacts=world.allowed_contacts,
    )


def resolve_query(
    world: World,
    checker: CollisionChecker,
    query: Query,
    role: str,
    rng: np.random.Generator,
    reference: np.ndarray | None = None,
) -> np.ndarray:
    """Turn a start or goal into a valid configuration, shape (n,).

    Raises
    ------
    InvalidStateError
        If the configuration is outside the limits or in collision (naming the
        colliding pairs), or if IK finds no valid configuration
        (:class:`~hocil.errors.UnreachableGoalError`).
    """
    robot = world.robot
    if query.configuration is not None:
        q = np.asarray(query.configuration, dtype=float)
        bad = robot.within_limits(q)
        if bad:
            raise InvalidStateError(role, f"outside the joint limits: {'; '.join(bad)}")
        if not checker.is_valid(q):
            reason = (
                f"in collision or closer than the {checker.margin:g} m safety margin"
                if checker.margin > 0
                else "in collision"
            )
            raise InvalidStateError(role, reason, checker.colliding_pairs(q))
        return q
    assert query.target is not None
    return solve_ik(robot, checker, query.target, rng=rng, reference=reference, role=role).q


def plan_world(
    world: World,
    planner: str | None = None,
    time_limit: float | None = None,
    seed: int | None = None,
    progress: Callable[[float, float], None] | None = None,
    checkpoints: tuple[float, ...] = (),
) -> PlanOutcome:
    """Plan, shortcut and time-parameterise the query of ``world``.

    Parameters
    ----------
    world : World
    planner, time_limit, seed : optional
        Override the world's planner settings.
    progress : callable, optional
        ``progress(time_s, best_cost)`` on each measured improvement.
    checkpoints : tuple of float
        Times (s) at which the planner's best cost is sampled.

    Returns
    -------
    PlanOutcome
    """
    settings = world.planner
    name = planner or settings.name
    limit = float(time_limit if time_limit is not None else settings.time_limit)
    seed_value = int(seed if seed is not None else settings.seed)
    checker = make_checker(world)
    rng = np.random.default_rng(seed_value)
    start = resolve_query(world, checker, world.start, "start", rng)
    goal = resolve_query(world, checker, world.goal, "goal", rng, reference=start)
    resolution = settings.motion_resolution
    limits = limits_from_robot(world.robot, world.timing)
    base = world.robot.drive
    drive_config = _drive_config(base.mount_offset, limits) if base is not None else None
    checker.reset_counter()
    replans = 0
    while True:
        problem = PlanningProblem(checker, resolution, drive=drive_config)
        result = problem.solve(
            start,
            goal,
            name,
            time_limit=limit,
            seed=seed_value,
            options=PlannerOptions(
                range=settings.range,
                goal_bias=settings.goal_bias,
                rewire_factor=settings.rewire_factor,
                max_iterations=settings.max_iterations,
            ),
            checkpoints=checkpoints,
            progress_callback=progress,
        )
        # A check at a resolution can miss a grazing contact between two checked
        # states (NOTES.md); the conservative-advancement certificate cannot.
        certified = result.solved and problem.certify_path(result.path)
        if not result.solved or certified or replans >= MAX_REPLANS:
            break
        replans += 1
        resolution *= 0.5
        log.warning(
            "planned path grazes an obstacle between checked states; replanning at resolution %g",
            resolution,
        )
    planning_checks = checker.calls
    outcome = PlanOutcome(
        world, result.status, start, goal, result, np.zeros((0, world.robot.n)), checker=checker
    )
    metrics: dict[str, Any] = {
        "world": str(world.path),
        "solved": False,
        "status": result.status.value,
        "planner": name,
        "seed": seed_value,
        "time_limit_s": limit,
        "planning_time_s": result.planning_time,
        "first_solution_time_s": result.first_solution_time,
        "path_cost": {"planner": _finite(result.path_cost), "shortcut": None},
        "collision_checks": planning_checks,
        "motion_resolution": resolution,
        "replans": replans,
        "progress": [[t, c] for t, c in result.progress],
        "start": start.tolist(),
        "goal": goal.tolist(),
        "joint_names": list(world.robot.joint_names),
        "base_motion": world.robot.base_motion,
    }
    outcome.metrics = metrics
    if not result.solved:
        return outcome
    # Shortcutting keeps a certified path certified (PlanningProblem.simplify).
    path = problem.simplify(result.path, seed=seed_value) if settings.simplify else result.path
    outcome.path = path
    metrics["path_cost"]["shortcut"] = path_length(path)
    metrics["waypoints"] = len(path)
    metrics["path_certified"] = certified
    tolerance = certificate_tolerance(checker, SAMPLE_PERIOD, limits.acceleration)
    drive: DrivePath | None = None
    if drive_config is not None:
        t0 = time.perf_counter()
        drive = convert_to_drive(path, checker, drive_config)
        outcome.drive = drive
        metrics.update(
            {
                "drive_conversion_s": time.perf_counter() - t0,
                "drive_subdivided_edges": drive.subdivided_edges,
                "drive_reversed_edges": drive.reversed_edges,
            }
        )
        if not drive.ok:
            log.warning("%s", drive.message)
            outcome.status = PlanStatus.NOT_DRIVABLE
            metrics["status"] = PlanStatus.NOT_DRIVABLE.value
            metrics["nonholonomic_error"] = drive.message
            metrics["collision_checks_total"] = checker.calls
            return outcome
        metrics["path_cost"]["drive"] = drive.length
        metrics["drive_segments"] = len(drive.segments)
        metrics["drive_segment_kinds"] = list(drive.kinds)
        metrics["drive_waypoints"] = len(drive.waypoints)
    # The independent check covers the waypoints that are timed: for a
    # differential drive its turns and drives, not the planner's straight edges.
    followed = drive.waypoints if drive is not None else path
    fine_ok, _ = fine_check_path(checker, followed, resolution=0.005)
    metrics["path_fine_check_ok"] = fine_ok

    t0 = time.perf_counter()
    trajectory: JointTrajectory
    if drive is not None:
        trajectory, report = time_parameterize_segments(
            drive.segments,
            limits,
            world.robot.joint_names,
            is_valid_batch=checker.check_batch,
            gridpoints=world.timing.gridpoints,
            sample_period=SAMPLE_PERIOD,
        )
    else:
        trajectory, report = time_parameterize(
            path,
            limits,
            world.robot.joint_names,
            is_valid_batch=checker.check_batch,
            gridpoints=world.timing.gridpoints,
            sample_period=SAMPLE_PERIOD,
        )
    metrics["time_parameterization_s"] = time.perf_counter() - t0
    outcome.trajectory, outcome.timing = trajectory, report
    if base is not None:
        q, qd, _ = trajectory.sample(dense_times(trajectory, NONHOLONOMIC_CHECK_PERIOD))
        lateral = lateral_velocity(q, qd, base.mount_offset)
        metrics["nonholonomic_violation_max_m_s"] = float(np.max(np.abs(lateral)))
        metrics["wheel_velocity_max_rad_s"] = float(np.max(np.abs(wheel_rates(q, qd, base))))
    metrics.update(_verify_trajectory(checker, trajectory, tolerance))
    metrics.update(
        {
            "solved": True,
            "duration_s": trajectory.duration,
            "max_velocity_ratio": report.max_velocity_ratio,
            "max_acceleration_ratio": report.max_acceleration_ratio,
            "timing_gridpoints": report.gridpoints,
            "timing_dense_samples": report.dense_samples,
            "timing_refinements": report.refinements,
            "collision_checks_total": checker.calls,
        }
    )
    return outcome


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _drive_config(mount_offset: float, limits: TimingLimits) -> DriveConfig:
    """Drive settings (planning check and conversion); a turn's arm share follows its min. time."""
    speed = limits.base_linear_velocity
    weight = speed / float(limits.velocity[2]) if speed is not None else 1.0
    return DriveConfig(mount_offset=mount_offset, rotation_weight=weight)


def certificate_tolerance(
    checker: CollisionChecker, sample_period: float, acceleration_limit: np.ndarray
) -> float:
    """Clearance (m) each chord between trajectory samples must keep.

    Between two samples ``h`` apart a coordinate leaves its chord by at most
    ``h^2 / 8 * max|qdd|`` (5 % margin for the dense-check tolerance of the
    limits), which the checker's displacement bounds turn into metres; the
    factor 2 covers self-collision pairs, where both bodies move.
    """
    deviation = sample_period**2 / 8.0 * np.asarray(acceleration_limit) * 1.05
    return 2.0 * float(np.max(checker.displacement_bounds @ deviation))


def _verify_trajectory(
    checker: CollisionChecker, trajectory: JointTrajectory, tolerance: float
) -> dict[str, Any]:
    """Clearance along the trajectory and a conservative-advancement certificate.

    The trajectory is certified on the chords between its samples, each keeping
    ``tolerance`` of clearance (see :func:`certificate_tolerance`), which makes
    the certificate hold for the continuous trajectory.
    """
    q = trajectory.q
    step = max(1, len(q) // 2000)
    clearances = [checker.min_clearance(x) for x in q[::step]]
    worst = min(clearances, key=lambda c: c.distance)
    t0 = time.perf_counter()
    certified, bad = (
        checker.certify_path(q, tolerance=tolerance)
        if len(q) > 1
        else (worst.distance > tolerance, -1)
    )
    return {
        "min_clearance_m": worst.distance,
        "min_clearance_pair": list(worst.pair),
        "certified_collision_free": certified,
        "certificate_tolerance_m": tolerance,
        "certificate_time_s": time.perf_counter() - t0,
        **({"certificate_failed_at_s": float(trajectory.t[bad])} if not certified else {}),
    }


def save_outputs(outcome: PlanOutcome, out_dir: str | Path, plot: bool = True) -> dict[str, Path]:
    """Write ``trajectory.csv``, ``trajectory.npz``, ``metrics.json`` and ``plan.png``.

    ``metrics.json`` is written even for an unsolved run. Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    traj = outcome.trajectory
    names = list(outcome.world.robot.joint_names)
    if traj is not None:
        csv_path = out / "trajectory.csv"
        with csv_path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["t", *names, *(f"d_{n}" for n in names)])
            for k in range(len(traj.t)):
                writer.writerow(
                    [
                        f"{traj.t[k]:.6f}",
                        *(f"{v:.9g}" for v in traj.q[k]),
                        *(f"{v:.9g}" for v in traj.qd[k]),
                    ]
                )
        written["csv"] = csv_path
        npz_path = out / "trajectory.npz"
        arrays = {
            "t": traj.t,
            "q": traj.q,
            "qd": traj.qd,
            "qdd": traj.qdd,
            "joint_names": np.array(names),
            "path": outcome.path,
        }
        if outcome.drive is not None:
            # The waypoints that were timed: the turn/drive conversion of ``path``.
            arrays["drive_path"] = outcome.drive.waypoints
        np.savez(npz_path, **arrays)  # type: ignore[arg-type]
        written["npz"] = npz_path
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(outcome.metrics, indent=2, default=_json_default) + "\n")
    written["metrics"] = metrics_path
    if plot and traj is not None:
        from hocil_plan.plotting import plot_plan

        robot = outcome.world.robot
        ee = np.array([robot.ee_position(x) for x in traj.q])
        png = out / "plan.png"
        plot_plan(
            png,
            obstacles=outcome.world.obstacles,
            t=traj.t,
            q=traj.q,
            joint_names=names,
            base_xy=traj.q[:, :2] if robot.is_planar else None,
            ee_xyz=ee,
            bounds=outcome.world.base_bounds,
            title=f"{outcome.world.name}: {outcome.plan.planner}, seed {outcome.plan.seed}",
            waypoints_base_xy=outcome.path[:, :2] if robot.is_planar else None,
        )
        written["png"] = png
    return written


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
