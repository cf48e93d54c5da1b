"""Benchmark of the tracking controller: per-step cost and tracking accuracy.

Prints, for the reference solver and the TNN (measured in the same run):

* the cost of one control step (Jacobian, merged bounds, both QP stages,
  solve) along a real closed-loop run: median and p99, in microseconds, and
  the ratio TNN / reference;
* the tracking error on the thesis' circle and '8' curves with the
  kinematic executor: steady-state max and RMS, after the warm-up;
* the TNN's per-period agreement with the reference solver after warm-up
  (``--check-solver`` mode of the tracker);
* the cost of building the two QPs of one period (the slack and the tracking
  stage, from the task objects by the one builder), without solving them,
  against the whole reference step.

Usage::

    python tools/bench_control.py                       # both curves, full period
    python tools/bench_control.py --duration 20 --curves circle
    python tools/bench_control.py --duration 20 --executors mujoco

This is a benchmark, not a test: absolute times depend on the machine's load;
compare the ratios.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from hocil.pipeline import RunConfig, make_source, run_trajectory
from hocil.robot import RobotModel, RobotSpec
from hocil_control.kinematics import ControlledRobot
from hocil_control.solvers import make_solver
from hocil_control.tracker import Tracker


def _row(cells: list[str], widths: list[int]) -> str:
    return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--curves", nargs="+", default=["circle", "figure8"])
    parser.add_argument("--solvers", nargs="+", default=["reference", "tnn"])
    parser.add_argument("--duration", type=float, help="seconds per curve (default: one period)")
    parser.add_argument("--warmup", type=float, default=5.0, help="steady state starts here, s")
    parser.add_argument(
        "--executors", nargs="+", default=["kinematic"], choices=["kinematic", "mujoco"]
    )
    args = parser.parse_args(argv)
    robot = ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))
    header = [
        "curve", "executor", "solver", "step median us", "step p99 us", "solve median us",
        "steps/period", "steady max mm", "steady rms mm", "agreement max rad/s", "wall s",
    ]  # fmt: skip
    widths = [max(len(h), 9) for h in header]
    rows = []
    step_medians: dict[tuple[str, str, str], float] = {}
    runs = [(c, e, s) for c in args.curves for e in args.executors for s in args.solvers]
    for curve, executor, solver in runs:
        config = RunConfig(
            source=curve,
            solver=solver,
            executor=executor,
            duration=args.duration,
            warmup=args.warmup,
            check_solver=solver != "reference",
        )
        trajectory = make_source(config, None, robot=robot.robot).trajectory(config.tracker.period)
        start = time.perf_counter()
        outcome = run_trajectory(trajectory, robot, config)
        wall = time.perf_counter() - start
        m = outcome.metrics
        if not m["tracked"]:
            print(f"{curve}/{solver}: tracking stopped: {m['fault']}", file=sys.stderr)
        # The tracker stops its step timer before running the check solver.
        step_us = outcome.log.step_time * 1e6
        step_medians[(curve, executor, solver)] = float(np.median(step_us))
        agreement = m["solver_agreement_steady_max_rad_s"]
        rows.append(
            [
                curve,
                executor,
                solver,
                f"{np.median(step_us):.1f}",
                f"{np.percentile(step_us, 99):.1f}",
                f"{m['solver_time_median_us']:.1f}",
                f"{m['solver_iterations_median']:.0f}",
                f"{m['ee_error_steady_max_m'] * 1e3:.4f}",
                f"{m['ee_error_steady_rms_m'] * 1e3:.4f}",
                "n/a" if agreement is None else f"{agreement:.2e}",
                f"{wall:.1f}",
            ]
        )
    print(_row(header, widths))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in rows:
        print(_row(row, widths))
    for curve in args.curves:
        for executor in args.executors:
            tnn, ref = (curve, executor, "tnn"), (curve, executor, "reference")
            if tnn in step_medians and ref in step_medians:
                ratio = step_medians[tnn] / step_medians[ref]
                print(f"{curve} ({executor}): TNN step / reference step = {ratio:.2f}")
    build_us = _build_cost(robot)
    print(f"building both stages' QPs: {build_us:.1f} us per period (median of 2000)")
    command = "python tools/bench_control.py " + " ".join(argv or sys.argv[1:])
    print(f"reproduce: {command.strip()}")
    return 0


def _build_cost(robot: ControlledRobot, repeats: int = 2000) -> float:
    """Median time (us) of building stage 1 and stage 2 of one tracking period."""
    tracker = Tracker(robot, make_solver("reference"))
    q = np.zeros(robot.robot.n)
    q[3:] = 0.3
    problem = tracker.problem(robot.initial_state(q), np.array([0.5, 0.1, 1.4]), np.zeros(3))
    problem = problem[0] if isinstance(problem, tuple) else problem
    times = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        tracker.builder.slack_stage(problem)
        tracker.builder.tracking_stage(problem)
        times[k] = time.perf_counter() - start
    return float(np.median(times) * 1e6)


if __name__ == "__main__":
    raise SystemExit(main())
