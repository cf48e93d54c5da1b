"""``hocil plan WORLD [--out DIR] [--planner NAME] [--time S] [--seed N] [--iterations N]``.

Plans the world's query, shortcuts, time-parameterises and certifies the
path, and writes ``trajectory.csv``, ``trajectory.npz``, ``metrics.json`` and
``plan.png`` (:func:`hocil_plan.pipeline.save_outputs`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hocil.cli import arguments
from hocil.cli.exit_codes import EXIT_NO_SOLUTION, EXIT_OK, EXIT_TIMING, EXIT_USAGE
from hocil.world import load_world
from hocil_plan.pipeline import PlanOutcome, plan_world, save_outputs
from hocil_plan.planning import PLANNERS, PlanStatus, checkpoints_for


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``plan`` subcommand to the subparsers ``sub``."""
    plan = sub.add_parser("plan", help="plan and time-parameterise the query of a world file")
    plan.add_argument("world", type=Path, help="world file (YAML), e.g. worlds/default.yaml")
    plan.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    plan.add_argument("--planner", choices=PLANNERS, help="override the world's planner")
    plan.add_argument("--time", type=arguments.time_limit(), help="planning time limit, s")
    plan.add_argument("--seed", type=arguments.seed(), help="random seed (planner and IK)")
    plan.add_argument(
        "--iterations",
        type=arguments.iterations(),
        help="BI²RRT* iteration cap: with it, the same seed gives the same path on any machine",
    )
    plan.add_argument("--no-plot", action="store_true", help="do not write plan.png")
    plan.set_defaults(handler=run)
    return plan


def progress_printer(quiet_until: float = 1.0) -> Callable[[float, float], None]:
    """A planner progress callback that prints the best cost, once past ``quiet_until`` s."""
    start = time.perf_counter()

    def show(t: float, cost: float) -> None:
        if time.perf_counter() - start >= quiet_until or t >= quiet_until:
            text = f"best cost {cost:.4f}" if cost < float("inf") else "no solution yet"
            print(f"  planner: {t:6.2f} s  {text}", file=sys.stderr, flush=True)

    return show


def run(args: argparse.Namespace) -> int:
    """Run ``hocil plan``; returns the exit code (bad input raises, see :mod:`hocil.cli`)."""
    if args.time is not None and not args.time > 0:
        print("hocil plan: --time must be positive", file=sys.stderr)
        return EXIT_USAGE
    if args.seed is not None and args.seed < 0:
        print("hocil plan: --seed must be >= 0", file=sys.stderr)
        return EXIT_USAGE
    if args.iterations is not None and args.iterations < 1:
        print("hocil plan: --iterations must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    world = load_world(args.world)
    if args.iterations is not None:
        world.planner.max_iterations = args.iterations
    limit = args.time if args.time is not None else world.planner.time_limit
    planner = args.planner or world.planner.name
    print(f"{world.name}: planning with {planner} for up to {limit:g} s", file=sys.stderr)
    outcome = plan_world(
        world,
        args.planner,
        args.time,
        args.seed,
        progress=progress_printer(),
        checkpoints=checkpoints_for(limit),
    )
    failure = _failure(outcome, limit)
    if failure is not None:
        message, code = failure
        save_outputs(outcome, args.out, plot=False)
        print(f"{message}; metrics in {args.out}/metrics.json", file=sys.stderr)
        return code
    written = save_outputs(outcome, args.out, plot=not args.no_plot)
    r = outcome.report
    print(
        f"solved: cost {r.path_cost.planner:.3f} -> {r.path_cost.shortcut:.3f} "
        f"after shortcutting, first solution {r.first_solution_time_s:.3f} s, "
        f"duration {r.duration_s:.2f} s, min clearance {r.min_clearance_m:.3f} m, "
        f"velocity/acceleration ratio {r.max_velocity_ratio:.3f}"
        f"/{r.max_acceleration_ratio:.3f}"
    )
    for path in written.values():
        print(f"  wrote {path}")
    if not r.certified_collision_free or not r.path_fine_check_ok:
        print(
            "trajectory could not be certified collision-free (see metrics.json)", file=sys.stderr
        )
        return EXIT_TIMING
    return EXIT_OK


def _failure(outcome: PlanOutcome, limit: float) -> tuple[str, int] | None:
    """What went wrong and the exit code, or None for a certified trajectory to write."""
    if outcome.status is PlanStatus.NOT_DRIVABLE:
        reason = outcome.report.nonholonomic_error
        return f"the planned path cannot be driven: {reason}", EXIT_TIMING
    if not outcome.plan.solved:
        return f"no solution within {limit:g} s ({outcome.status.value})", EXIT_NO_SOLUTION
    return None
