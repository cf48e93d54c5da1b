"""The ``hocil`` command line.

``hocil plan WORLD [--out DIR] [--planner NAME] [--time SECONDS] [--seed N]``

``hocil run [WORLD] [--out DIR] [--solver tnn|reference] [--check-solver]
[--executor kinematic|mujoco] [--source planner|circle|figure8] ...``

Exit codes (also in the README):

====  ==========================================================
0     solved; outputs written
1     unexpected internal error (a bug: please report it)
2     bad command-line usage
3     invalid world file (the message names the file and the field)
4     invalid start or goal (out of limits, in collision, unreachable)
5     no solution within the time limit
6     the path could not be time-parameterised or certified (including
      a path the differential drive cannot follow, status "not drivable")
7     tracking stopped on a fault (singular Jacobian, NaN, infeasible
      QP, unstable simulation); the partial log is written
8     tracked, but the robot touched an obstacle (MuJoCo executor)
====  ==========================================================
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INVALID_WORLD = 3
EXIT_INVALID_QUERY = 4
EXIT_NO_SOLUTION = 5
EXIT_TIMING = 6
EXIT_TRACKING_FAULT = 7
EXIT_CONTACT = 8


def _parser() -> argparse.ArgumentParser:
    from hocil_plan.planning import PLANNERS

    parser = argparse.ArgumentParser(
        prog="hocil", description="Hierarchical Optimization Control and Imitation Learning"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    plan = sub.add_parser("plan", help="plan and time-parameterise the query of a world file")
    plan.add_argument("world", type=Path, help="world file (YAML), e.g. worlds/default.yaml")
    plan.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    plan.add_argument("--planner", choices=PLANNERS, help="override the world's planner")
    plan.add_argument("--time", type=float, help="planning time limit, s")
    plan.add_argument("--seed", type=int, help="random seed (planner and IK)")
    plan.add_argument(
        "--iterations",
        type=int,
        help="BI²RRT* iteration cap: with it, the same seed gives the same path on any machine",
    )
    plan.add_argument("--no-plot", action="store_true", help="do not write plan.png")

    run = sub.add_parser(
        "run",
        help="plan (or generate) a reference and track it with the hierarchical QP",
        description="Plan, time-parameterise, track and execute. With --source circle or "
        "figure8 the thesis' predefined references are tracked (WORLD is then optional: it "
        "only supplies the robot and obstacles).",
    )
    run.add_argument("world", type=Path, nargs="?", help="world file (YAML)")
    run.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    run.add_argument("--source", choices=("planner", "circle", "figure8"), default="planner")
    run.add_argument("--solver", choices=("tnn", "reference"), default="tnn")
    run.add_argument(
        "--check-solver",
        action="store_true",
        help="also solve every period with the other solver and report the disagreement",
    )
    run.add_argument("--executor", choices=("kinematic", "mujoco"), default="kinematic")
    run.add_argument("--period", type=float, help="T_s of a predefined curve, s")
    run.add_argument("--duration", type=float, help="run length of a predefined curve, s")
    run.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz (default 1000)")
    run.add_argument(
        "--tnn-steps", type=int, default=60, help="TNN network steps per control period"
    )
    run.add_argument("--no-slack", action="store_true", help="single QP without the slack stage")
    run.add_argument(
        "--no-infinity-norm", action="store_true", help="QP without varsigma (Eq. 2.104)"
    )
    run.add_argument("--planner", choices=PLANNERS, help="override the world's planner")
    run.add_argument("--time", type=float, help="planning time limit, s")
    run.add_argument("--seed", type=int, help="random seed (planner and IK)")
    run.add_argument("--no-plot", action="store_true", help="do not write the plots")
    return parser


def _progress_printer(quiet_until: float = 1.0):  # type: ignore[no-untyped-def]
    start = time.perf_counter()

    def show(t: float, cost: float) -> None:
        if time.perf_counter() - start >= quiet_until or t >= quiet_until:
            text = f"best cost {cost:.4f}" if cost < float("inf") else "no solution yet"
            print(f"  planner: {t:6.2f} s  {text}", file=sys.stderr, flush=True)

    return show


def _cmd_plan(args: argparse.Namespace) -> int:
    import numpy as np

    from hocil_plan.errors import InvalidStateError, TimeParameterizationError, WorldFileError
    from hocil_plan.pipeline import plan_world, save_outputs
    from hocil_plan.planning import PlanStatus
    from hocil_plan.world import load_world

    if args.time is not None and not args.time > 0:
        print("hocil plan: --time must be positive", file=sys.stderr)
        return EXIT_USAGE
    if args.seed is not None and args.seed < 0:
        print("hocil plan: --seed must be >= 0", file=sys.stderr)
        return EXIT_USAGE
    if args.iterations is not None and args.iterations < 1:
        print("hocil plan: --iterations must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    try:
        world = load_world(args.world)
    except WorldFileError as exc:
        print(f"invalid world file: {exc}", file=sys.stderr)
        return EXIT_INVALID_WORLD
    if args.iterations is not None:
        world.planner.max_iterations = args.iterations
    limit = args.time if args.time is not None else world.planner.time_limit
    planner = args.planner or world.planner.name
    print(f"{world.name}: planning with {planner} for up to {limit:g} s", file=sys.stderr)
    checkpoints = tuple(float(t) for t in np.arange(1.0, limit, 1.0)) if limit > 1.0 else ()
    try:
        outcome = plan_world(
            world,
            args.planner,
            args.time,
            args.seed,
            progress=_progress_printer(),
            checkpoints=checkpoints,
        )
    except InvalidStateError as exc:
        print(f"invalid query: {exc}", file=sys.stderr)
        return EXIT_INVALID_QUERY
    except TimeParameterizationError as exc:
        print(f"time parameterisation failed: {exc}", file=sys.stderr)
        return EXIT_TIMING
    if outcome.status is PlanStatus.NOT_DRIVABLE:
        save_outputs(outcome, args.out, plot=False)
        print(
            f"the planned path cannot be driven: {outcome.metrics['nonholonomic_error']}; "
            f"metrics in {args.out}/metrics.json",
            file=sys.stderr,
        )
        return EXIT_TIMING
    if not outcome.plan.solved:
        save_outputs(outcome, args.out, plot=False)
        print(
            f"no solution within {limit:g} s ({outcome.status.value}); "
            f"metrics in {args.out}/metrics.json",
            file=sys.stderr,
        )
        return EXIT_NO_SOLUTION
    written = save_outputs(outcome, args.out, plot=not args.no_plot)
    m = outcome.metrics
    print(
        f"solved: cost {m['path_cost']['planner']:.3f} -> {m['path_cost']['shortcut']:.3f} "
        f"after shortcutting, first solution {m['first_solution_time_s']:.3f} s, "
        f"duration {m['duration_s']:.2f} s, min clearance {m['min_clearance_m']:.3f} m, "
        f"velocity/acceleration ratio {m['max_velocity_ratio']:.3f}"
        f"/{m['max_acceleration_ratio']:.3f}"
    )
    for path in written.values():
        print(f"  wrote {path}")
    if not m.get("certified_collision_free", False) or not m.get("path_fine_check_ok", False):
        print(
            "trajectory could not be certified collision-free (see metrics.json)", file=sys.stderr
        )
        return EXIT_TIMING
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from hocil_control.qp import QPOptions
    from hocil_control.run import NoPlanError, RunConfig, run_trajectory, run_world, save_run
    from hocil_control.tracker import TrackerConfig
    from hocil_plan.errors import (
        InvalidStateError,
        RobotModelError,
        TimeParameterizationError,
        WorldFileError,
    )
    from hocil_plan.pipeline import save_outputs
    from hocil_plan.planning import PlanStatus
    from hocil_plan.world import load_world

    for name in ("time", "period", "duration", "rate"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            print(f"hocil run: --{name} must be positive", file=sys.stderr)
            return EXIT_USAGE
    if args.world is None and args.source == "planner":
        print("hocil run: a WORLD file is needed with --source planner", file=sys.stderr)
        return EXIT_USAGE
    try:
        tracker = TrackerConfig(
            control_rate=args.rate,
            options=QPOptions(infinity_norm=not args.no_infinity_norm, slack=not args.no_slack),
        )
        config = RunConfig(
            source=args.source,
            solver=args.solver,
            executor=args.executor,
            check_solver=args.check_solver,
            tracker=tracker,
            curve_period=args.period,
            duration=args.duration,
            planner=args.planner,
            time_limit=args.time,
            seed=args.seed,
            tnn_steps=args.tnn_steps,
        )
    except ValueError as exc:
        print(f"hocil run: {exc}", file=sys.stderr)
        return EXIT_USAGE
    world = None
    if args.world is not None:
        try:
            world = load_world(args.world)
        except WorldFileError as exc:
            print(f"invalid world file: {exc}", file=sys.stderr)
            return EXIT_INVALID_WORLD
    label = world.name if world is not None else "open floor"
    print(
        f"{label}: {args.source} reference, {args.solver} solver, {args.executor} executor",
        file=sys.stderr,
    )

    def show(t: float, error: float) -> None:
        print(f"  tracking: t = {t:7.2f} s  error {error * 1e3:8.3f} mm", file=sys.stderr)

    try:
        if world is not None:
            outcome = run_world(world, config, progress=show, plan_progress=_progress_printer())
        else:
            from hocil_control.kinematics import ControlledRobot
            from hocil_control.run import source_for
            from hocil_plan.robot import RobotModel, RobotSpec

            robot = ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))
            trajectory = source_for(config, robot).trajectory(tracker.period)
            outcome = run_trajectory(trajectory, robot, config, None, progress=show)
    except NoPlanError as exc:
        save_outputs(exc.plan, args.out, plot=False)
        print(f"no solution: {exc}; metrics in {args.out}/metrics.json", file=sys.stderr)
        # A path the differential drive cannot follow is a certification failure.
        drivable = exc.plan.status is not PlanStatus.NOT_DRIVABLE
        return EXIT_NO_SOLUTION if drivable else EXIT_TIMING
    except InvalidStateError as exc:
        print(f"invalid query: {exc}", file=sys.stderr)
        return EXIT_INVALID_QUERY
    except TimeParameterizationError as exc:
        print(f"time parameterisation failed: {exc}", file=sys.stderr)
        return EXIT_TIMING
    except (ValueError, RobotModelError) as exc:
        print(f"hocil run: {exc}", file=sys.stderr)
        return EXIT_USAGE
    written = save_run(outcome, args.out, plot=not args.no_plot)
    m = outcome.metrics
    for path in written.values():
        print(f"  wrote {path}")
    if outcome.error is not None:
        print(f"tracking stopped: {outcome.error}", file=sys.stderr)
        return EXIT_TRACKING_FAULT

    def mm(value: float | None) -> str:
        return "n/a" if value is None else f"{value * 1e3:.3f} mm"

    print(
        f"tracked {m['periods']} periods: EE error max {mm(m['ee_error_max_m'])}, "
        f"rms {mm(m['ee_error_rms_m'])}, steady-state max {mm(m['ee_error_steady_max_m'])}, "
        f"final {mm(m['ee_error_final_m'])}; slack active {100 * m['slack_active_fraction']:.1f}% "
        f"of periods; solver {m['solver_time_median_us']:.0f} us median"
    )
    if m.get("solver_agreement_max_rad_s") is not None:
        print(
            f"solver agreement: max {m['solver_agreement_max_rad_s']:.2e} rad/s, "
            f"steady state {m['solver_agreement_steady_max_rad_s']:.2e} rad/s"
        )
    contacts = m.get("robot_obstacle_contacts")
    if contacts:
        print(f"FAILURE: {contacts} robot-obstacle contact(s) in MuJoCo", file=sys.stderr)
        return EXIT_CONTACT
    return EXIT_OK


def _quiet_ompl() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hocil`` console script."""
    args = _parser().parse_args(argv)
    _quiet_ompl()
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "plan":
            return _cmd_plan(args)
        if args.command == "run":
            return _cmd_run(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_USAGE


def console_main() -> None:
    """Console-script wrapper: exit without interpreter teardown.

    nanobind prints harmless "leaked instance" reports when OMPL's bindings are
    torn down at exit (NOTES.md); every output file is closed by then, so the
    process exits directly and the user does not see them.
    """
    import os

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    console_main()
