"""Benchmark of the tracking controller: per-step cost and tracking accuracy.

Prints, for the reference solver and the TNN (measured in the same run):

* the cost of one control step (Jacobian, merged bounds, both QP stages,
  solve) along a real closed-loop run: median and p99, in microseconds, and
  the ratio TNN / reference. Steps are timed in runs without the check
  solver: its daqp calls between two steps evict the caches and added 16 us
  to the TNN's median step (measured); the agreement comes from a second run
  of the same curve with the check solver;
* the tracking error on the thesis' circle and '8' curves with the
  kinematic executor: steady-state max and RMS, after the warm-up;
* the TNN's per-period agreement with the reference solver after warm-up
  (``--check-solver`` mode of the tracker);
* the cost of building the two QPs of one period (the slack and the tracking
  stage, from the task objects by the one builder), without solving them,
  against the whole reference step;
* the first-call cost of the TNN's compiled kernels (``hocil_control.tnn_kernel``)
  in a fresh process: importing them, and the first three control periods of
  a stage (the settling solve and two online periods, which compile or load
  every kernel the tracker uses), with an empty ("cold") and a filled
  ("warm") numba cache, in a temporary ``NUMBA_CACHE_DIR``.

Usage::

    python tools/bench_control.py                       # both curves, full period
    python tools/bench_control.py --duration 20 --curves circle
    python tools/bench_control.py --duration 20 --executors mujoco
    python tools/bench_control.py --curves circle --duration 8 --tnn-eps-x 0.04 --tnn-steps 200

This is a benchmark, not a test: absolute times depend on the machine's load;
compare the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hocil.pipeline import RunConfig, make_source, run_trajectory
from hocil.robot import RobotModel, RobotSpec
from hocil_control.kinematics import ControlledRobot
from hocil_control.qp import VelocityBounds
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
    parser.add_argument("--tnn-steps", type=int, default=60, help="TNN steps per period")
    parser.add_argument("--tnn-eps-x", type=float, help="TNN eps_x (default: TNNConfig's)")
    parser.add_argument("--no-compile", action="store_true", help="skip the first-call cost")
    parser.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.probe:
        print(json.dumps(_first_call_probe()))
        return 0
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
            tnn_steps=args.tnn_steps,
            tnn_eps_x=args.tnn_eps_x,
        )
        trajectory = make_source(config, None, robot=robot.robot).trajectory(config.tracker.period)
        start = time.perf_counter()
        outcome = run_trajectory(trajectory, robot, config)
        wall = time.perf_counter() - start
        agreement = None
        if solver != "reference":
            checked = run_trajectory(trajectory, robot, replace(config, check_solver=True))
            agreement = checked.metrics["solver_agreement_steady_max_rad_s"]
        m = outcome.metrics
        if not m["tracked"]:
            print(f"{curve}/{solver}: tracking stopped: {m['fault']}", file=sys.stderr)
        step_us = outcome.log.step_time * 1e6
        step_medians[(curve, executor, solver)] = float(np.median(step_us))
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
    if not args.no_compile and "tnn" in args.solvers:
        cold, warm = _first_call_cost()
        for name, probe in (("cold (empty cache)", cold), ("warm (cache filled)", warm)):
            print(
                f"TNN kernels, {name}: import {probe['import_s']:.2f} s, "
                f"first three control periods {probe['first_periods_s']:.2f} s"
            )
    command = "python tools/bench_control.py " + " ".join(argv or sys.argv[1:])
    print(f"reproduce: {command.strip()}")
    return 0


def _first_call_cost() -> tuple[dict[str, float], dict[str, float]]:
    """The first-call probe in two fresh processes sharing an empty, then filled, cache dir."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="hocil-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
        probes = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, __file__, "--probe"],
                env=env, capture_output=True, text=True, check=True,
            )  # fmt: skip
            probes.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return probes[0], probes[1]


def _first_call_probe() -> dict[str, float]:
    """Times, in this process, the kernels' import and a stage's first three periods."""
    start = time.perf_counter()
    import hocil_control.tnn_kernel  # noqa: F401  (numba, the kernels' decoration)
    from hocil_control.tnn_stage import TNNStageSolver
    from hocil_control.tracking_qp import TrackingProblem, TrackingQPBuilder

    imported = time.perf_counter()
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 9))
    bounds = VelocityBounds(np.full(9, -2.0), np.full(9, 2.0))
    builder = TrackingQPBuilder()
    names = tuple(f"j{i}" for i in range(9))
    qps = [
        builder.tracking_stage(TrackingProblem(J, np.array([0.3, 0.1 * k, 0.0]), bounds, names))
        for k in range(3)
    ]
    solver = TNNStageSolver()
    begin = time.perf_counter()
    for qp in qps:  # settle (solve), online (one candidate), online (predicted)
        solver.solve(qp, "tracking")
    return {"import_s": imported - start, "first_periods_s": time.perf_counter() - begin}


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
