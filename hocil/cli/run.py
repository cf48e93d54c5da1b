"""``hocil run [WORLD | SCENARIO] [--source NAME] [--solver NAME] [--executor NAME] ...``.

On a world file: generate the reference with the chosen source (the planner,
a predefined curve, a learned DMP or dynamical system), track it with the
hierarchical QP and execute it (:func:`hocil.pipeline.run_world`). On a
scenario file (a ``scenario:`` mapping, ``worlds/scenarios/``): run the
scenario (:mod:`hocil.scenarios`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hocil.cli import arguments
from hocil.cli import exit_codes as codes
from hocil.cli.plan import progress_printer
from hocil.errors import HocilError, NoPlanError, RobotModelError, WorldFileError
from hocil.pipeline import SOURCES, RunConfig, learned_sources, run_world, save_run
from hocil.scenarios import is_scenario_file, load_scenario, run_scenario
from hocil.world import load_world
from hocil_control.executors import EXECUTORS
from hocil_control.solvers import SOLVERS
from hocil_control.time_scaling import TimeScalingConfig
from hocil_control.tracker import TrackerConfig
from hocil_control.tracking_qp import QPOptions
from hocil_learn.io import MODEL_KINDS
from hocil_plan.pipeline import save_outputs
from hocil_plan.planning import PLANNERS, PlanStatus


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``run`` subcommand to the subparsers ``sub``."""
    run = sub.add_parser(
        "run",
        help="plan (or generate) a reference and track it with the hierarchical QP",
        description="Plan, time-parameterise, track and execute. With --source circle or "
        "figure8 the thesis' predefined references are tracked (WORLD is then optional: it "
        "only supplies the robot and obstacles). A scenario file (worlds/scenarios/) runs "
        "its experiment.",
    )
    run.add_argument("world", type=Path, nargs="?", help="world or scenario file (YAML)")
    run.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    run.add_argument(
        "--source",
        choices=SOURCES.names(),
        default="planner",
        help="reference: the planner's path, a predefined curve, or a learned DMP or dynamical "
        "system (with --demos or --model) from the world's start to its goal",
    )
    run.add_argument("--solver", choices=SOLVERS.names(), default="tnn")
    run.add_argument(
        "--check-solver",
        action="store_true",
        help="also solve every period with the other solver and report the disagreement",
    )
    run.add_argument("--executor", choices=EXECUTORS.names(), default="kinematic")
    run.add_argument(
        "--period", type=arguments.real(1e-3, 1e4, "s"), help="T_s of a predefined curve, s"
    )
    run.add_argument(
        "--duration",
        type=arguments.real(1e-3, 1e4, "s"),
        help="run length of a predefined curve, or roll-out length of a learned source "
        "(default: until it settles at the goal), s",
    )
    run.add_argument(
        "--rate",
        type=arguments.real(1.0, 1e5, "Hz"),
        default=1000.0,
        help="control rate, Hz (default 1000)",
    )
    run.add_argument(
        "--tnn-steps",
        type=arguments.integer(1, 100_000),
        default=60,
        help="TNN network steps per control period",
    )
    run.add_argument(
        "--tnn-eps-x",
        type=arguments.real(1e-9, 1e3, "s"),
        help="TNN output-layer time constant (default 0.012; the thesis' 0.04 needs "
        "--tnn-steps 200)",
    )
    run.add_argument("--no-slack", action="store_true", help="single QP without the slack stage")
    run.add_argument(
        "--no-infinity-norm", action="store_true", help="QP without varsigma (Eq. 2.104)"
    )
    run.add_argument(
        "--no-dampers",
        action="store_true",
        help="no velocity dampers (collision rows) in the tracking QPs",
    )
    run.add_argument(
        "--no-time-scaling",
        action="store_true",
        help="keep the reference's own clock when the slack is active",
    )
    run.add_argument(
        "--no-plan-following",
        action="store_true",
        help="track the end effector only, as the thesis does (no joint-space task)",
    )
    run.add_argument("--planner", choices=PLANNERS, help="override the world's planner")
    run.add_argument("--time", type=arguments.time_limit(), help="planning time limit, s")
    run.add_argument("--seed", type=arguments.seed(), help="random seed (planner and IK)")
    run.add_argument("--no-plot", action="store_true", help="do not write the plots")
    learned = run.add_argument_group("learned sources (--source dmp or ds)")
    learned.add_argument(
        "--demos",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="demonstration files (CSV or NPZ, 3-D end-effector positions in m) to fit to",
    )
    learned.add_argument("--model", type=Path, metavar="FILE", help="a model saved by hocil learn")
    learned.add_argument(
        "--learner",
        choices=tuple(MODEL_KINDS),
        help="model kind fitted to --demos (default: enhanced-dmp for dmp, stable-ds for ds)",
    )
    learned.add_argument(
        "--components",
        type=arguments.integer(1, 1000),
        metavar="K",
        help="GMM components of the fit",
    )
    learned.add_argument(
        "--kernels",
        type=arguments.integer(1, 10_000),
        metavar="N",
        help="DMP kernels per coordinate",
    )
    learned.add_argument(
        "--goal-tolerance",
        type=arguments.real(1e-6, 1.0, "m"),
        default=0.005,
        metavar="M",
        help="distance from the goal that the reference and the end effector must reach, m "
        "(default 0.005; exit 11 otherwise)",
    )
    learned.add_argument(
        "--no-world-coupling",
        action="store_true",
        help="roll a DMP out as learned, without coupling the world's obstacles into it "
        "(closest points, safety distance 0.05 m; hocil_learn.dmp.ClosestPointCoupling)",
    )
    run.set_defaults(handler=run_command)
    return run


#: ``hocil run`` options that apply only to planning worlds, with their defaults.
_RUN_DEFAULTS: dict[str, object] = {
    "source": "planner",
    "solver": "tnn",
    "check_solver": False,
    "executor": "kinematic",
    "period": None,
    "duration": None,
    "rate": 1000.0,
    "tnn_steps": 60,
    "tnn_eps_x": None,
    "no_slack": False,
    "no_infinity_norm": False,
    "no_dampers": False,
    "no_time_scaling": False,
    "no_plan_following": False,
    "planner": None,
    "time": None,
    "seed": None,
    "demos": None,
    "model": None,
    "learner": None,
    "components": None,
    "kernels": None,
    "no_world_coupling": False,
}


def _learned_usage(args: argparse.Namespace) -> str | None:
    """The usage error of the learned-source options of ``hocil run``, if any."""
    learned = args.source in learned_sources()
    fit = {"--learner": args.learner, "--components": args.components, "--kernels": args.kernels}
    if not learned:
        given = [
            flag
            for flag, value in {"--demos": args.demos, "--model": args.model, **fit}.items()
            if value is not None
        ]
        if args.no_world_coupling:
            given.append("--no-world-coupling")
        if given:
            return f"{given[0]} applies only to --source {' or '.join(learned_sources())}"
        return None
    if args.demos is not None and args.model is not None:
        return "give --demos or --model, not both"
    if args.demos is None and args.model is None:
        return f"--source {args.source} needs --demos FILE ... or --model FILE"
    if args.model is not None:
        given = [flag for flag, value in fit.items() if value is not None]
        if given:
            return f"{given[0]} applies only when fitting to --demos, not to a saved --model"
    for flag in ("components", "kernels"):
        value = getattr(args, flag)
        if value is not None and value < 1:
            return f"--{flag} must be >= 1"
    return None


def _config(args: argparse.Namespace) -> RunConfig:
    """The run configuration of the command line (``ValueError`` names a bad option)."""
    tracker = TrackerConfig(
        control_rate=args.rate,
        options=QPOptions(infinity_norm=not args.no_infinity_norm, slack=not args.no_slack),
    )
    return RunConfig(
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
        tnn_eps_x=args.tnn_eps_x,
        demos=tuple(args.demos or ()),
        model_file=args.model,
        learner=args.learner,
        n_components=args.components,
        n_kernels=args.kernels,
        goal_tolerance=args.goal_tolerance,
        joint_reference=not args.no_plan_following,
        dampers=not args.no_dampers,
        time_scaling=None if args.no_time_scaling else TimeScalingConfig(),
        world_coupling=not args.no_world_coupling,
    )


def run_command(args: argparse.Namespace) -> int:
    """Run ``hocil run``; returns the exit code (bad input raises, see :mod:`hocil.cli`)."""
    if args.world is not None and is_scenario_file(args.world):
        return _run_scenario_file(args)
    for name in ("time", "period", "duration", "rate"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            print(f"hocil run: --{name} must be positive", file=sys.stderr)
            return codes.EXIT_USAGE
    if args.world is None and SOURCES.get(args.source).needs_world:
        print(f"hocil run: a WORLD file is needed with --source {args.source}", file=sys.stderr)
        return codes.EXIT_USAGE
    usage = _learned_usage(args)
    if usage is not None:
        print(f"hocil run: {usage}", file=sys.stderr)
        return codes.EXIT_USAGE
    try:
        config = _config(args)
    except ValueError as exc:
        print(f"hocil run: {exc}", file=sys.stderr)
        return codes.EXIT_USAGE
    world = load_world(args.world) if args.world is not None else None
    label = world.name if world is not None else "open floor"
    print(
        f"{label}: {args.source} reference, {args.solver} solver, {args.executor} executor",
        file=sys.stderr,
    )

    def show(t: float, error: float) -> None:
        print(f"  tracking: t = {t:7.2f} s  error {error * 1e3:8.3f} mm", file=sys.stderr)

    try:
        outcome = run_world(world, config, progress=show, plan_progress=progress_printer())
    except NoPlanError as exc:
        save_outputs(exc.plan, args.out, plot=False)
        print(f"no solution: {exc}; metrics in {args.out}/metrics.json", file=sys.stderr)
        # A path the differential drive cannot follow is a certification failure.
        drivable = exc.plan.status is not PlanStatus.NOT_DRIVABLE
        return codes.EXIT_NO_SOLUTION if drivable else codes.EXIT_TIMING
    except (ValueError, RobotModelError) as exc:
        if isinstance(exc, HocilError) and not isinstance(exc, RobotModelError):
            raise  # demonstrations, model files, ...: the exit-code table of hocil.cli
        print(f"hocil run: {exc}", file=sys.stderr)
        return codes.EXIT_USAGE
    written = save_run(outcome, args.out, plot=not args.no_plot)
    for path in written.values():
        print(f"  wrote {path}")
    if outcome.error is not None:
        print(f"tracking stopped: {outcome.error}", file=sys.stderr)
        return codes.EXIT_TRACKING_FAULT
    return _summary(outcome.metrics)


def _summary(m: dict[str, Any]) -> int:
    """Print the run's figures; the exit code says whether the robot touched anything."""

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
    learned = m.get("learned")
    if learned is not None:
        reference = m.get("reference", {})
        origin = learned["model_file"] or ", ".join(learned["demos"]) or "the given model"
        print(
            f"learned reference: {learned['kind']} ({learned['model']}) from {origin}; "
            f"{reference.get('duration', float('nan')):.2f} s, "
            f"settled at the goal: {reference.get('settled', 'n/a')}, "
            f"goal error {mm(reference.get('goal_error_m'))}"
        )
        if "reference_min_clearance_m" in reference:
            print(
                f"  reference clearance {mm(reference['reference_min_clearance_m'])} "
                f"(to {reference['reference_min_clearance_obstacle']}; world coupling "
                f"{reference.get('world_coupling', 'no')})"
            )
    goal_missed = m.get("goal_reached") is False
    contacts = m.get("robot_obstacle_contacts")
    if contacts:
        print(f"FAILURE: {contacts} robot-obstacle contact(s) in MuJoCo", file=sys.stderr)
        return codes.EXIT_CONTACT
    if m.get("executed_collision_free") is False:
        # The executed configurations are checked for every source: a learned
        # reference keeps only the end effector off the obstacles (the base and
        # links are not coupled), and tracking errors can cut corners.
        what = "the learned reference took" if learned is not None else "the execution took"
        print(
            f"FAILURE: {what} the robot into collision "
            f"({' - '.join(m['executed_min_clearance_pair'])} at "
            f"t = {m['executed_min_clearance_t_s']:.2f} s)",
            file=sys.stderr,
        )
        return codes.EXIT_CONTACT
    if goal_missed:
        print(
            f"FAILURE: the goal was missed: the reference ends "
            f"{mm(m['reference_goal_error_m'])} and the end effector "
            f"{mm(m['executed_goal_error_m'])} from it (tolerance {mm(m['goal_tolerance_m'])}, "
            "--goal-tolerance)",
            file=sys.stderr,
        )
        return codes.EXIT_GOAL_MISSED
    return codes.EXIT_OK


def _run_scenario_file(args: argparse.Namespace) -> int:
    """``hocil run`` on a scenario file (a ``scenario:`` mapping, worlds/scenarios/)."""
    ignored = [
        f"--{name.replace('_', '-')}"
        for name, default in _RUN_DEFAULTS.items()
        if getattr(args, name) != default
    ]
    if ignored:
        print(
            f"hocil run: {', '.join(ignored)} {'does' if len(ignored) == 1 else 'do'} not "
            "apply to a scenario file; "
            "its settings are in the file",
            file=sys.stderr,
        )
        return codes.EXIT_USAGE
    try:
        scenario = load_scenario(args.world)
    except WorldFileError as exc:
        print(f"invalid scenario file: {exc}", file=sys.stderr)
        return codes.EXIT_INVALID_WORLD
    print(f"{scenario.name}: scenario {scenario.type}", file=sys.stderr)
    last = [-1.0]

    def show(fraction: float) -> None:
        if fraction - last[0] >= 0.1 or fraction >= 1.0:
            last[0] = fraction
            print(f"  {100 * fraction:5.1f} %", file=sys.stderr)

    try:
        result = run_scenario(scenario, args.out, progress=show)
    except (ValueError, FloatingPointError) as exc:
        print(f"scenario stopped: {exc}", file=sys.stderr)
        return codes.EXIT_TRACKING_FAULT
    for line in result.summary:
        print(line)
    for path in result.files:
        print(f"  wrote {path}")
    if not result.ok:
        print("FAILURE: a criterion of the scenario failed (see above)", file=sys.stderr)
        return codes.EXIT_CRITERION
    return codes.EXIT_OK
