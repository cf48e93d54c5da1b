#!/usr/bin/env python3
"""Large scenes in linear time: load a world of N primitive obstacles and build its checker.

For every N, writes a seeded world file of N random spheres, boxes and
cylinders (rotated at random) spread over a square whose area grows with N
(a constant density, ``--density`` obstacles per m^2), around a disc of 3 m
kept free so that the mobile iiwa's start at the origin is collision-free.
Then times, each on its own:

* ``load_world``: reading, parsing and validating the file;
* the collision checker of the world
  (:func:`hocil_plan.pipeline.make_checker`, as ``hocil plan`` builds it);
* ``is_valid`` on ``--queries`` random configurations, the base anywhere in
  the world's bounds;

and, for N up to ``--pairs-up-to``, the checker with one Pinocchio geometry
object per obstacle (``large_scene=False``, the small-scene path) for
comparison. The targets: 10,000 obstacles load and build their checker in
at most 10 s, 100,000 in at most 60 s.

Usage::

    python tools/bench_scene_scaling.py
    python tools/bench_scene_scaling.py --sizes 1000 10000 --queries 200

This is a benchmark, not a test: times depend on the machine's load.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: Radius of the disc around the start (the origin) kept free of obstacles, m.
FREE_RADIUS = 3.0
#: The targets of issue 13: (obstacles, seconds for load_world plus the checker).
TARGETS = ((10_000, 10.0), (100_000, 60.0))


def scene_text(n: int, seed: int, density: float) -> str:
    """A world file of ``n`` random primitive obstacles around a free start, as YAML.

    Parameters
    ----------
    n : int
        Number of obstacles.
    seed : int
        Seed of the positions, sizes and orientations.
    density : float
        Obstacles per m^2 of the square they are spread over.

    Returns
    -------
    str
        The world file: the mobile iiwa, bounds on the square, the obstacles,
        start ``nominal`` (the origin) and a joint-space goal 1 m away.
    """
    rng = np.random.default_rng(seed)
    half = 0.5 * math.sqrt(n / density + math.pi * FREE_RADIUS**2)
    lines = [
        f"name: scene_{n}",
        f"description: {n} random primitive obstacles (seed {seed}, {density:g} per m^2)",
        "robot: mobile_iiwa",
        f"bounds: {{x: [{-half:.3f}, {half:.3f}], y: [{-half:.3f}, {half:.3f}]}}",
        "obstacles:",
    ]
    k = 0
    while k < n:
        x, y = rng.uniform(-half, half, 2)
        if math.hypot(x, y) < FREE_RADIUS:
            continue
        z = rng.uniform(0.1, 2.0)
        where = f"position: [{x:.4f}, {y:.4f}, {z:.4f}]"
        rpy = ", ".join(f"{a:.4f}" for a in rng.uniform(-math.pi, math.pi, 3))
        kind = k % 3
        if kind == 0:
            radius = rng.uniform(0.05, 0.4)
            lines.append(f"  - {{name: s{k}, type: sphere, radius: {radius:.4f}, {where}}}")
        elif kind == 1:
            size = ", ".join(f"{s:.4f}" for s in rng.uniform(0.1, 0.8, 3))
            lines.append(
                f"  - {{name: b{k}, type: box, size: [{size}], {where}, "
                f"orientation: {{rpy: [{rpy}]}}}}"
            )
        else:
            radius, length = rng.uniform(0.05, 0.3), rng.uniform(0.2, 2.0)
            lines.append(
                f"  - {{name: c{k}, type: cylinder, radius: {radius:.4f}, length: {length:.4f}, "
                f"{where}, orientation: {{rpy: [{rpy}]}}}}"
            )
        k += 1
    lines += ["start: nominal", "goal: {joints: {base_x: 1.0}}"]
    return "\n".join(lines) + "\n"


def main() -> int:
    from hocil.world import load_world
    from hocil_plan.collision import CollisionChecker
    from hocil_plan.pipeline import make_checker

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000])
    parser.add_argument("--queries", type=int, default=1000)
    parser.add_argument("--density", type=float, default=0.25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pairs-up-to", type=int, default=1000)
    parser.add_argument("--keep", type=Path, default=None, help="write the worlds here")
    args = parser.parse_args()

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for n in args.sizes:
            path = folder / f"scene_{n}.yaml"
            path.write_text(scene_text(n, args.seed, args.density), encoding="utf-8")
            gc.collect()
            t0 = time.perf_counter()
            world = load_world(path)
            t_load = time.perf_counter() - t0
            t0 = time.perf_counter()
            checker = make_checker(world)
            t_build = time.perf_counter() - t0
            start = world.start.configuration
            start_ok = start is not None and checker.is_valid(start)
            rng = np.random.default_rng(args.seed)
            robot = world.robot
            qs = rng.uniform(robot.limits.lower, robot.limits.upper, (args.queries, robot.n))
            t0 = time.perf_counter()
            valid = [checker.is_valid(q) for q in qs]
            t_query = (time.perf_counter() - t0) / len(qs)
            t_pairs = math.nan
            if n <= args.pairs_up_to:
                t0 = time.perf_counter()
                pairs = CollisionChecker(
                    robot, world.obstacles, margin=world.planner.clearance, large_scene=False
                )
                t_pairs = time.perf_counter() - t0
                if [pairs.is_valid(q) for q in qs[:200]] != valid[:200]:
                    raise SystemExit(f"N = {n}: the two checkers disagree")
                del pairs
            rows.append(
                (
                    n,
                    path.stat().st_size / 1e6,
                    t_load,
                    t_build,
                    t_query,
                    float(np.mean(valid)),
                    start_ok,
                    t_pairs,
                    checker.large_scene,
                )
            )
            print(f"N = {n}: load {t_load:.2f} s, checker {t_build:.2f} s", file=sys.stderr)
            del world, checker
            if args.keep is None:
                path.unlink()

    print(
        "| obstacles | file, MB | load_world, s | checker, s | total, s | is_valid, µs "
        "| valid | start valid | Pinocchio pairs checker, s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n, mb, t_load, t_build, t_query, frac, start_ok, t_pairs, large in rows:
        pairs = f"{t_pairs:.2f}" if math.isfinite(t_pairs) else "-"
        print(
            f"| {n} | {mb:.1f} | {t_load:.2f} | {t_build:.2f}{'' if large else ' (pairs)'} "
            f"| {t_load + t_build:.2f} | {t_query * 1e6:.0f} | {frac:.0%} "
            f"| {'yes' if start_ok else 'NO'} | {pairs} |"
        )
    print()
    failed = False
    for n, limit in TARGETS:
        total = [r[2] + r[3] for r in rows if r[0] == n]
        if not total:
            print(f"{n} obstacles: not measured (add it to --sizes)")
            continue
        ok = total[0] <= limit
        failed |= not ok
        print(
            f"{n} obstacles: load_world + checker {total[0]:.1f} s "
            f"({'within' if ok else 'ABOVE'} the {limit:g} s target)"
        )
    sizes = " ".join(map(str, args.sizes))
    print(
        f"\nReproduce with:\n\n    python tools/bench_scene_scaling.py --sizes {sizes} "
        f"--queries {args.queries} --density {args.density:g} --seed {args.seed} "
        f"--pairs-up-to {args.pairs_up_to}"
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
