"""Reproduce the thesis' metric comparisons (Figs. 2.28 and 2.32) on the circle and the '8'.

Two comparisons per curve, all with the kinematic executor:

* **TNN vs TNN with the infinity norm** on the feasible reference: the peak
  joint speed ``max_i |theta_dot_i|`` should drop with the infinity norm;
* **TNN vs TNN with the slack** on a deliberately infeasible reference (too
  fast for the wheel limit): without the slack the equality cannot hold and
  the network's output jitters; with it the slack absorbs the unreachable
  part and the motion stays smooth.

Printed per run: steady-state error (max, RMS), peak joint speed (overall
and after the 5 s warm-up), command
roughness (mean ``|theta_dot(k) - theta_dot(k-1)|`` per period, rad/s) and
the fraction of periods with an active slack. With ``--out DIR`` the
comparison figures are written there.

Usage::

    python tools/thesis_comparisons.py --duration 30 --out out/comparisons
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hocil.pipeline import RunConfig, make_source, run_trajectory
from hocil.robot import RobotModel, RobotSpec
from hocil_control.kinematics import ControlledRobot
from hocil_control.plotting import comparison_figure
from hocil_control.references import CURVES
from hocil_control.solvers import SOLVERS
from hocil_control.tracker import TrackerConfig
from hocil_control.tracking import TrackingLog
from hocil_control.tracking_qp import QPOptions

PERIODS = {name: (spec.period, spec.fast_period) for name, spec in CURVES.items()}


def _run(
    robot: ControlledRobot,
    curve: str,
    solver: str,
    period: float,
    duration: float,
    options: QPOptions,
) -> tuple[dict[str, float | None], TrackingLog]:
    config = RunConfig(
        source=curve,
        solver=solver,
        curve_period=period,
        duration=duration,
        tracker=TrackerConfig(options=options),
    )
    trajectory = make_source(config, None, robot=robot.robot).trajectory(config.tracker.period)
    outcome = run_trajectory(trajectory, robot, config)
    log = outcome.log
    m = outcome.metrics
    roughness = (
        float(np.mean(np.abs(np.diff(log.command, axis=0)).max(axis=1))) if log.t.size > 1 else None
    )
    return (
        {
            "tracked": m["tracked"],
            "steady_max_mm": None
            if m["ee_error_steady_max_m"] is None
            else m["ee_error_steady_max_m"] * 1e3,
            "steady_rms_mm": None
            if m["ee_error_steady_rms_m"] is None
            else m["ee_error_steady_rms_m"] * 1e3,
            "peak_speed": m["joint_speed_max_rad_s"],
            "steady_peak_speed": float(np.abs(log.command[log.t >= 5.0]).max())
            if (log.t >= 5.0).any()
            else None,
            "roughness": roughness,
            "slack_active": m["slack_active_fraction"],
        },
        log,
    )


def _fmt(value: object) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--curves", nargs="+", default=["circle", "figure8"], choices=list(PERIODS))
    parser.add_argument("--solver", default="tnn", choices=SOLVERS.names())
    parser.add_argument("--duration", type=float, default=30.0, help="seconds per run")
    parser.add_argument("--out", type=Path, help="write comparison figures here")
    args = parser.parse_args(argv)
    robot = ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))
    columns = ["curve", "comparison", "variant", "tracked", "steady_max_mm", "steady_rms_mm",
               "peak_speed", "steady_peak_speed", "roughness", "slack_active"]  # fmt: skip
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for curve in args.curves:
        feasible, fast = PERIODS[curve]
        plans = [
            ("infinity norm", f"T_s = {feasible:g} s", [
                ("TNN", feasible, QPOptions(infinity_norm=False, slack=True)),
                ("TNN-infinity norm", feasible, QPOptions(infinity_norm=True, slack=True)),
            ]),
            ("slack", f"T_s = {fast:g} s (infeasible)", [
                ("TNN", fast, QPOptions(infinity_norm=True, slack=False)),
                ("TNN-slack", fast, QPOptions(infinity_norm=True, slack=True)),
            ]),
        ]  # fmt: skip
        for comparison, note, variants in plans:
            logs = []
            for label, period, options in variants:
                name = label if args.solver == "tnn" else label.replace("TNN", "QP")
                stats, log = _run(robot, curve, args.solver, period, args.duration, options)
                logs.append((name, log))
                cells = [curve, f"{comparison}, {note}", name] + [
                    _fmt(stats[c]) for c in columns[3:]
                ]
                print("| " + " | ".join(cells) + " |", flush=True)
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                fig = comparison_figure(logs, title=f"{curve}: {comparison} ({note})")
                path = args.out / f"{curve}_{comparison.replace(' ', '_')}.png"
                fig.savefig(path, dpi=110)
                print(f"wrote {path}", file=sys.stderr)
    print("reproduce: python tools/thesis_comparisons.py " + " ".join(argv or sys.argv[1:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
