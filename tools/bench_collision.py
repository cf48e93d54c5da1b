#!/usr/bin/env python3
"""Collision-checking throughput: broadphase, batch and the pairwise coal peer.

Measures, on the same random configurations of a world:

* ``is_valid``: Pinocchio's broadphase manager, one configuration per call;
* ``check_batch``: ``computeCollisionsInParallel`` over a pool (1 and 2 threads);
* ``pairwise``: the independent reference check (every pair through
  ``coal.collide`` from Python), the peer the ratios are taken against;
* ``min_clearance``: all pair distances;
* ``certify_motion``: conservative advancement of short segments, against
  checking the same segments at 5 mm/mrad with ``is_valid``.

Example::

    python tools/bench_collision.py --world worlds/four_cubes.yaml --samples 2000
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _time_per_call(fn, items) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    for x in items:
        fn(x)
    return (time.perf_counter() - t0) / len(items)


def main() -> int:
    from hocil.world import load_world
    from hocil_plan.collision import CollisionChecker, pairwise_is_valid

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--world", default="worlds/four_cubes.yaml")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    world_path = Path(args.world)
    world = load_world(world_path if world_path.exists() else ROOT / world_path)
    rng = np.random.default_rng(args.seed)
    lo, hi = world.robot.limits.lower.copy(), world.robot.limits.upper.copy()
    if world.robot.is_planar:
        # Keep the base among the obstacles, where checks are not trivially free.
        lo[:2], hi[:2] = np.maximum(lo[:2], -3.0), np.minimum(hi[:2], 3.0)
    qs = rng.uniform(lo, hi, size=(args.samples, world.robot.n))
    rows = []
    single = CollisionChecker(world.robot, world.obstacles, margin=world.planner.clearance)
    t_single = _time_per_call(single.is_valid, qs)
    t_pair = _time_per_call(
        lambda q: pairwise_is_valid(single, q), qs[: max(200, args.samples // 5)]
    )
    t_dist = _time_per_call(single.min_clearance, qs[: max(200, args.samples // 5)])
    rows += [("is_valid (broadphase)", t_single), ("pairwise coal (peer)", t_pair)]
    for threads in (1, 2):
        checker = CollisionChecker(
            world.robot, world.obstacles, num_threads=threads, margin=world.planner.clearance
        )
        checker.check_batch(qs[:10])
        t0 = time.perf_counter()
        ok = checker.check_batch(qs)
        rows.append(
            (
                f"check_batch ({threads} thread{'s' if threads > 1 else ''})",
                (time.perf_counter() - t0) / len(qs),
            )
        )
    rows.append(("min_clearance (all pairs)", t_dist))
    # The dampers' proximity query: pairs within 3 cm, AABB-culled, against
    # every pair's exact distance (what it computed before the culling).
    influence = 0.03
    near_qs = qs[: max(200, args.samples // 5)]
    t_near = _time_per_call(lambda q: single.near(q, influence), near_qs)
    rows.append((f"near (pairs within {influence * 100:.0f} cm, AABB-culled)", t_near))
    valid = qs[ok][:100]
    segs = [(a, a + rng.uniform(-0.1, 0.1, size=a.size)) for a in valid]
    t0 = time.perf_counter()
    for a, b in segs:
        single.certify_motion(a, b)
    t_cert = (time.perf_counter() - t0) / len(segs)
    t0 = time.perf_counter()
    for a, b in segs:
        steps = int(np.ceil(np.max(np.abs(b - a)) / 0.005))
        for t in np.linspace(0, 1, steps + 1):
            single.is_valid(a + t * (b - a))
    t_disc = (time.perf_counter() - t0) / len(segs)
    print(
        f"world {world.name}: {len(single.pairs)} pairs, {args.samples} configurations, "
        f"{ok.mean():.0%} valid\n"
    )
    print("| check | µs per configuration | ratio to pairwise coal |")
    print("|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t * 1e6:.1f} | {t / t_pair:.3f} |")
    print("\n| segment check (|dq| <= 0.1) | µs per segment | ratio |")
    print("|---|---|---|")
    print(
        f"| certify_motion (conservative advancement) | {t_cert * 1e6:.0f} "
        f"| {t_cert / t_disc:.2f} |"
    )
    print(f"| is_valid at 5 mm/mrad steps (peer) | {t_disc * 1e6:.0f} | 1.00 |")
    print(
        f"\nReproduce with:\n\n    python tools/bench_collision.py --world {args.world} "
        f"--samples {args.samples} --seed {args.seed}"
    )
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
