#!/usr/bin/env python3
"""Time-parameterisation cost: ``hocil_plan.timing.time_parameterize`` against plain TOPPRA.

The peer is one bare TOPPRA call (spline + velocity/acceleration constraints +
``compute_trajectory``) on the same path and gridpoints. hocil adds the base
speed-norm constraint, the margin search and the dense verification; the
ratio shows what those cost.

Example::

    python tools/bench_timing.py --waypoints 20 --repeats 20
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def main() -> int:
    import toppra
    import toppra.algorithm
    import toppra.constraint

    from hocil_plan.timing import TimingLimits, TimingOptions, time_parameterize

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--waypoints", type=int, default=20)
    parser.add_argument("--dof", type=int, default=10)
    parser.add_argument("--gridpoints", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    vel = np.full(args.dof, 1.5)
    acc = np.full(args.dof, 2.0)
    limits = TimingLimits(vel, acc, planar_base=args.dof >= 3, base_linear_velocity=1.0)
    names = tuple(f"q{i}" for i in range(args.dof))
    ours, peer, ratios = [], [], []
    for _ in range(args.repeats):
        wp = np.cumsum(rng.uniform(-0.5, 0.5, size=(args.waypoints, args.dof)), axis=0)
        t0 = time.perf_counter()
        _, report = time_parameterize(
            wp, limits, names, options=TimingOptions(gridpoints=args.gridpoints)
        )
        ours.append(time.perf_counter() - t0)
        ratios.append(max(report.max_velocity_ratio, report.max_acceleration_ratio))
        t0 = time.perf_counter()
        ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
        path = toppra.SplineInterpolator(ss, wp, bc_type="clamped")
        cons = [
            toppra.constraint.JointVelocityConstraint(np.stack([-vel, vel], axis=1)),
            toppra.constraint.JointAccelerationConstraint(np.stack([-acc, acc], axis=1)),
        ]
        grid = np.linspace(0.0, ss[-1], args.gridpoints)
        algo = toppra.algorithm.TOPPRA(
            cons, path, gridpoints=grid, parametrizer="ParametrizeConstAccel"
        )
        algo.compute_trajectory(0.0, 0.0)
        peer.append(time.perf_counter() - t0)
    med_ours, med_peer = statistics.median(ours), statistics.median(peer)
    print(
        f"{args.dof} DOF, {args.waypoints} waypoints, {args.gridpoints} gridpoints, "
        f"{args.repeats} random paths\n"
    )
    print("| step | median ms | ratio to bare TOPPRA |")
    print("|---|---|---|")
    print(
        f"| hocil time_parameterize (verified) | {med_ours * 1e3:.1f} | {med_ours / med_peer:.2f} |"
    )
    print(f"| bare TOPPRA (peer, unverified) | {med_peer * 1e3:.1f} | 1.00 |")
    print(f"\nworst dense limit ratio of hocil's trajectories: {max(ratios):.4f}")
    print(
        f"\nReproduce with:\n\n    python tools/bench_timing.py --waypoints {args.waypoints} "
        f"--dof {args.dof} --gridpoints {args.gridpoints} --repeats {args.repeats} "
        f"--seed {args.seed}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
