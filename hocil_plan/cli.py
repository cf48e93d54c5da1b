"""The ``hocil`` command line.

``hocil plan WORLD [--out DIR] [--planner NAME] [--time SECONDS] [--seed N]``

Exit codes (also in the README):

====  ==========================================================
0     solved; outputs written
1     unexpected internal error (a bug: please report it)
2     bad command-line usage
3     invalid world file (the message names the file and the field)
4     invalid start or goal (out of limits, in collision, unreachable)
5     no solution within the time limit
6     the path could not be time-parameterised or certified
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
