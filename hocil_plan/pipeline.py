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
import itertools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import InvalidStateError
from hocil.io import atomic_open, write_json
from hocil.report import PathCostReport, PlanReport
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
    TimingOptions,
    TimingReport,
    limits_from_robot,
    time_parameterize,
    time_parameterize_segments,
)

log = logging.getLogger(__name__)

#: Resolution of the independent fine check of a planned path, m or rad.
FINE_RESOLUTION = 0.005
#: Halvings of the clearance a spline is held to before it is held to contact
#: (:meth:`_PlanRun.spline_validity`).
MARGIN_HALVINGS = 8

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
    report : PlanReport
        What ``metrics.json`` says (:attr:`metrics` is its JSON form).
    trajectory : JointTrajectory or None
        For a differential drive a :class:`~hocil_plan.timing.PiecewiseTrajectory`.
    timing : TimingReport or None
    checker : CollisionChecker or None
    drive : DrivePath or None
        The differential-drive conversion of ``path`` that was
        time-parameterised (None for other bases or before conversion).
    """

    world: World
    status: PlanStatus
    start: np.ndarray
    goal: np.ndarray
    plan: PlanResult
    path: np.ndarray
    report: PlanReport
    trajectory: JointTrajectory | None = None
    timing: TimingReport | None = None
    checker: CollisionChecker | None = None
    drive: DrivePath | None = None

    @property
    def solved(self) -> bool:
        """True if a path was found and time-parameterised."""
        return self.status is PlanStatus.EXACT_SOLUTION and self.trajectory is not None

    @property
    def metrics(self) -> dict[str, Any]:
        """The content of ``metrics.json``: :attr:`report` as JSON data (a new dict)."""
        return self.report.to_dict()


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

    The steps: resolve the start and the goal (IK for a task-space goal),
    plan with replanning until the path passes its certificate, shortcut,
    convert to turns and drives (differential drive), time-parameterise
    with TOPPRA, and verify the trajectory. The report says how far it got.

    Parameters
    ----------
    world : World
    planner, time_limit, seed : optional
        Override the world's planner settings.
    progress : callable, optional
        ``progress(time_s, best_cost)`` at the first solution and at each
        checkpoint (see :meth:`~hocil_plan.planning.PlanningProblem.solve`).
    checkpoints : tuple of float
        Times (s) at which the planner's best cost is sampled.

    Returns
    -------
    PlanOutcome
    """
    settings = world.planner
    run = _PlanRun(
        world,
        planner or settings.name,
        float(time_limit if time_limit is not None else settings.time_limit),
        int(seed if seed is not None else settings.seed),
    )
    start, goal = run.resolve()
    problem, result, certified = run.plan(start, goal, progress, checkpoints)
    outcome = PlanOutcome(
        world,
        result.status,
        start,
        goal,
        result,
        np.zeros((0, world.robot.n)),
        run.new_report(start, goal, result),
        checker=run.checker,
    )
    if not result.solved:
        return outcome
    report = outcome.report
    # Shortcutting keeps a certified path certified (PlanningProblem.simplify).
    path = problem.simplify(result.path, seed=run.seed) if settings.simplify else result.path
    outcome.path = path
    report.path_cost.shortcut = path_length(path)
    report.waypoints = len(path)
    report.path_certified = certified
    if run.drive_config is not None:
        outcome.drive = run.convert(path, report)
        if not outcome.drive.ok:
            outcome.status = PlanStatus.NOT_DRIVABLE
            return outcome
    # The independent check covers the waypoints that are timed: for a
    # differential drive its turns and drives, not the planner's straight edges.
    followed = outcome.drive.waypoints if outcome.drive is not None else path
    report.path_fine_check_ok = fine_check_path(run.checker, followed, FINE_RESOLUTION)[0]
    outcome.trajectory, outcome.timing = run.time_parameterize(path, outcome.drive, report)
    run.verify(outcome.trajectory, report)
    return outcome


class _PlanRun:
    """The steps of :func:`plan_world` for one world and its resolved settings.

    Attributes
    ----------
    world : World
    name : str
        The planner.
    limit : float
        Planning time limit, s.
    seed : int
        Seed of the IK, the planner and the shortcutter.
    checker : CollisionChecker
    limits : TimingLimits
    drive_config : DriveConfig or None
        For a differential drive.
    """

    def __init__(self, world: World, name: str, limit: float, seed: int) -> None:
        self.world = world
        self.name = name
        self.limit = limit
        self.seed = seed
        self.checker = make_checker(world)
        self.limits = limits_from_robot(world.robot, world.timing)
        base = world.robot.drive
        self.drive_config = drive_config(base.mount_offset, self.limits) if base else None
        self.resolution = world.planner.motion_resolution
        self.replans = 0

    def resolve(self) -> tuple[np.ndarray, np.ndarray]:
        """The start and goal configurations, shape (n,) each (IK from one seeded generator)."""
        world, rng = self.world, np.random.default_rng(self.seed)
        start = resolve_query(world, self.checker, world.start, "start", rng)
        goal = resolve_query(world, self.checker, world.goal, "goal", rng, reference=start)
        return start, goal

    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        progress: Callable[[float, float], None] | None,
        checkpoints: tuple[float, ...],
    ) -> tuple[PlanningProblem, PlanResult, bool]:
        """Plan, replanning at half the resolution while the path fails its certificate.

        A check at a resolution can miss a grazing contact between two
        checked states (NOTES.md); the conservative-advancement certificate
        cannot. Returns the last problem, its result and whether it is certified.
        """
        self.checker.reset_counter()
        options = PlannerOptions.from_settings(self.world.planner)
        while True:
            problem = PlanningProblem(self.checker, self.resolution, drive=self.drive_config)
            result = problem.solve(
                start,
                goal,
                self.name,
                time_limit=self.limit,
                seed=self.seed,
                options=options,
                checkpoints=checkpoints,
                progress_callback=progress,
            )
            certified = result.solved and problem.certify_path(result.path)
            if not result.solved or certified or self.replans >= MAX_REPLANS:
                break
            self.replans += 1
            self.resolution *= 0.5
            log.warning(
                "planned path grazes an obstacle between checked states; "
                "replanning at resolution %g",
                self.resolution,
            )
        if result.invalid_solutions and not result.solved:
            # The start and goal were validated before planning, so the
            # planner's "invalid goal" is its own failure.
            log.warning(
                "%s reported %d path(s) that do not join start and goal and no valid one "
                "(OMPL 2.0.1's AORRTC does this when the straight line is free)",
                self.name,
                result.invalid_solutions,
            )
        return problem, result, certified

    def new_report(self, start: np.ndarray, goal: np.ndarray, result: PlanResult) -> PlanReport:
        """The report of the planning step (what every run writes)."""
        robot = self.world.robot
        return PlanReport(
            world=str(self.world.path),
            solved=False,
            status=result.status.value,
            planner=self.name,
            seed=self.seed,
            time_limit_s=self.limit,
            planning_time_s=result.planning_time,
            first_solution_time_s=result.first_solution_time,
            path_cost=PathCostReport(planner=result.path_cost),
            collision_checks=self.checker.calls,
            motion_resolution=self.resolution,
            replans=self.replans,
            progress=[[t, c] for t, c in result.progress],
            start=start.tolist(),
            goal=goal.tolist(),
            joint_names=list(robot.joint_names),
            base_motion=robot.base_motion,
        )

    def convert(self, path: np.ndarray, report: PlanReport) -> DrivePath:
        """The differential drive's certified turns and drives along ``path``."""
        assert self.drive_config is not None
        t0 = time.perf_counter()
        drive = convert_to_drive(path, self.checker, self.drive_config)
        report.drive_conversion_s = time.perf_counter() - t0
        report.drive_subdivided_edges = drive.subdivided_edges
        report.drive_reversed_edges = drive.reversed_edges
        if not drive.ok:
            log.warning("%s", drive.message)
            report.status = PlanStatus.NOT_DRIVABLE.value
            report.nonholonomic_error = drive.message
            report.collision_checks_total = self.checker.calls
            return drive
        report.path_cost.drive = drive.length
        report.drive_segments = len(drive.segments)
        report.drive_segment_kinds = tuple(drive.kinds)
        report.drive_waypoints = len(drive.waypoints)
        return drive

    def time_parameterize(
        self, path: np.ndarray, drive: DrivePath | None, report: PlanReport
    ) -> tuple[JointTrajectory, TimingReport]:
        """TOPPRA along the path, or rest to rest along each turn and drive."""
        world = self.world
        options = TimingOptions(gridpoints=world.timing.gridpoints, sample_period=SAMPLE_PERIOD)
        t0 = time.perf_counter()
        followed = drive.waypoints if drive is not None else path
        valid, report.timing_margin_m = self.spline_validity(followed)
        names = world.robot.joint_names
        trajectory: JointTrajectory
        if drive is not None:
            trajectory, timing = time_parameterize_segments(
                drive.segments, self.limits, names, is_valid_batch=valid, options=options
            )
        else:
            trajectory, timing = time_parameterize(
                path, self.limits, names, is_valid_batch=valid, options=options
            )
        report.time_parameterization_s = time.perf_counter() - t0
        base = world.robot.drive
        if base is not None:
            q, qd, _ = trajectory.sample(dense_times(trajectory, NONHOLONOMIC_CHECK_PERIOD))
            lateral = lateral_velocity(q, qd, base.mount_offset)
            report.nonholonomic_violation_max_m_s = float(np.max(np.abs(lateral)))
            report.wheel_velocity_max_rad_s = float(np.max(np.abs(wheel_rates(q, qd, base))))
        report.duration_s = trajectory.duration
        report.max_velocity_ratio = timing.max_velocity_ratio
        report.max_acceleration_ratio = timing.max_acceleration_ratio
        report.timing_gridpoints = timing.gridpoints
        report.timing_dense_samples = timing.dense_samples
        report.timing_refinements = timing.refinements
        return trajectory, timing

    def spline_validity(
        self, followed: np.ndarray
    ) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
        """The validity the spline through ``followed`` (shape (N, n)) is held to, and its margin.

        The planner's checker, with its ``clearance`` margin, when the path
        provably keeps that margin (its certificate at ``tolerance = margin``).
        The planner and the certificate of planning check the path's edges at
        a resolution and for contact, so an edge can pass within the margin
        between checked states; the refined spline converges to the path and
        can then never keep the margin there (``worlds/heldout/panda_door.yaml``,
        seed 0: an edge 1.85 mm from a wall, with a 2 mm margin). The spline is
        then held to a clearance the path is certified to keep: half the
        smallest clearance of the path sampled at 5 mm/mrad, halved again
        until the certificate holds (:attr:`PlanReport.timing_margin_m`).

        Returns
        -------
        validity : callable
            ``(M, n) -> bool (M,)``.
        margin : float
            The clearance it requires, m.
        """
        checker = self.checker
        margin = checker.margin
        if margin <= 0.0 or len(followed) < 2 or checker.certify_path(followed, margin)[0]:
            return checker.check_batch, margin
        samples = [followed[:1]]
        for a, b in itertools.pairwise(followed):
            steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / FINE_RESOLUTION)))
            samples.append(a + np.linspace(0.0, 1.0, steps + 1)[1:, None] * (b - a))
        nearest, _ = checker.min_clearance_along(np.concatenate(samples))
        relaxed = max(0.0, 0.5 * min(nearest.distance, margin))
        for _ in range(MARGIN_HALVINGS):
            if checker.certify_path(followed, relaxed)[0]:
                break
            relaxed *= 0.5
        else:
            relaxed = 0.0  # the path's own certificate, at contact
        log.info(
            "the planned path comes within %.3g mm of %s (margin %.3g mm); its spline is "
            "held to %.3g mm",
            1e3 * nearest.distance,
            " and ".join(nearest.pair),
            1e3 * margin,
            1e3 * relaxed,
        )
        relaxed_checker = CollisionChecker(self.world.robot, self.world.obstacles, margin=relaxed)
        return relaxed_checker.check_batch, relaxed

    def verify(self, trajectory: JointTrajectory, report: PlanReport) -> None:
        """Clearance along the trajectory and its certificate; the run is then solved."""
        tolerance = certificate_tolerance(self.checker, SAMPLE_PERIOD, self.limits.acceleration)
        _verify_trajectory(self.checker, trajectory, tolerance, report)
        report.solved = True
        report.collision_checks_total = self.checker.calls


def drive_config(mount_offset: float, limits: TimingLimits) -> DriveConfig:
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
    checker: CollisionChecker, trajectory: JointTrajectory, tolerance: float, report: PlanReport
) -> None:
    """Clearance along the trajectory and a conservative-advancement certificate.

    The trajectory is certified on the chords between its samples, each keeping
    ``tolerance`` of clearance (see :func:`certificate_tolerance`), which makes
    the certificate hold for the continuous trajectory.
    """
    q = trajectory.q
    step = max(1, len(q) // 2000)
    worst, _ = checker.min_clearance_along(q[::step])
    t0 = time.perf_counter()
    certified, bad = (
        checker.certify_path(q, tolerance=tolerance)
        if len(q) > 1
        else (worst.distance > tolerance, -1)
    )
    report.min_clearance_m = worst.distance
    report.min_clearance_pair = worst.pair
    report.certified_collision_free = certified
    report.certificate_tolerance_m = tolerance
    report.certificate_time_s = time.perf_counter() - t0
    if not certified:
        report.certificate_failed_at_s = float(trajectory.t[bad])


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
        with atomic_open(csv_path, "w") as fh:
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
        with atomic_open(npz_path, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        written["npz"] = npz_path
    written["metrics"] = write_json(out / "metrics.json", outcome.report)
    if plot and traj is not None:
        from hocil_plan.plotting import PlanPlot, plot_plan

        robot = outcome.world.robot
        png = out / "plan.png"
        figure = PlanPlot(
            obstacles=outcome.world.obstacles,
            t=traj.t,
            q=traj.q,
            joint_names=names,
            base_xy=traj.q[:, :2] if robot.is_planar else None,
            ee_xyz=np.array([robot.ee_position(x) for x in traj.q]),
            bounds=outcome.world.base_bounds,
            title=f"{outcome.world.name}: {outcome.plan.planner}, seed {outcome.plan.seed}",
            waypoints_base_xy=outcome.path[:, :2] if robot.is_planar else None,
        )
        plot_plan(png, figure)
        written["png"] = png
    return written
