#!/usr/bin/env python3
"""Benchmark BI²RRT* against OMPL's planners on the bundled worlds.

Every planner runs on the same :class:`~hocil_plan.collision.CollisionChecker`
(same safety margin) and the same motion-check resolution, from the same
start and goal (resolved once per world with the world's seed). Each
(world, planner) pair runs in its own process, so ``--jobs 2`` uses both
cores; OMPL's C++ planners draw from OMPL's process-wide RNG, seeded once per
process, so a pair's sequence of runs is reproducible as a whole.

Per run it records success, the time to the first solution, the best cost at
each budget (``--budgets``, sampled by solving in slices, see
:meth:`hocil_plan.planning.PlanningProblem.solve`; AORRTC, which cannot be
sliced, runs once per budget and once more to its first solution) and the
number of collision checks of the full-length run. It prints a Markdown
table and the command that reproduces it, and saves the raw runs as JSON.

Example::

    python tools/bench_planners.py --runs 20 --time 10 --jobs 2 --out bench_out
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_WORLDS = ("default", "four_cubes", "doorway", "empty_room", "tabletop")
DEFAULT_PLANNERS = ("bi2rrtstar", "rrtconnect", "rrtstar", "informedrrtstar", "bitstar", "aorrtc")


def run_pair(
    world_file: str, planner: str, runs: int, time_limit: float, budgets: list[float]
) -> list[dict[str, Any]]:
    """Run one planner on one world ``runs`` times (in this process)."""
    import numpy as np
    from ompl import util as ou

    from hocil_plan.pipeline import make_checker, resolve_query
    from hocil_plan.planning import ONE_SHOT, PlannerOptions, PlanningProblem
    from hocil_plan.world import load_world

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(12345)
    world = load_world(world_file)
    checker = make_checker(world)
    rng = np.random.default_rng(world.planner.seed)
    start = resolve_query(world, checker, world.start, "start", rng)
    goal = resolve_query(world, checker, world.goal, "goal", rng, reference=start)
    problem = PlanningProblem(checker, world.planner.motion_resolution)
    records = []
    for k in range(runs):
        checker.reset_counter()
        common = {"seed": k, "options": PlannerOptions(range=world.planner.range)}
        if planner in ONE_SHOT:
            # One planner instance per budget (it cannot continue across solve calls).
            first = problem.solve(
                start, goal, planner, time_limit=time_limit, stop_at_first=True, **common
            )
            at_budget = {}
            for b in budgets:
                res = problem.solve(start, goal, planner, time_limit=b, **common)
                at_budget[str(b)] = res.path_cost if res.solved else None
            first_time = first.first_solution_time
            checks = res.collision_checks
        else:
            res = problem.solve(
                start, goal, planner, time_limit=time_limit, checkpoints=tuple(budgets), **common
            )
            at_budget = {}
            for b in budgets:
                costs = [c for t, c in res.progress if t <= b + 1e-3]
                at_budget[str(b)] = min(costs) if costs else None
            first_time = res.first_solution_time
            checks = res.collision_checks
        records.append(
            {
                "world": world.name,
                "planner": planner,
                "run": k,
                "solved": res.solved,
                "first_solution_time": first_time,
                "final_cost": res.path_cost if res.solved else None,
                "cost_at": at_budget,
                "collision_checks": checks,
                "planning_time": res.planning_time,
                "c_min": float(np.linalg.norm(goal - start)),
            }
        )
    return records


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    values = sorted(values)
    idx = min(len(values) - 1, max(0, math.ceil(q * len(values)) - 1))
    return values[idx]


def summarise(records: list[dict[str, Any]], budgets: list[float]) -> str:
    """Markdown table: success, first-solution time, cost at each budget, checks."""
    header = (
        "| world | planner | success | median t_first (s) | p95 t_first (s) | "
        + " | ".join(f"median cost @{b:g}s" for b in budgets)
        + " | median checks |"
    )
    lines = [header, "|" + "---|" * (6 + len(budgets))]
    pairs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        pairs.setdefault((r["world"], r["planner"]), []).append(r)
    for (world, planner), rs in pairs.items():
        solved = [r for r in rs if r["solved"]]
        tf = [r["first_solution_time"] for r in solved if r["first_solution_time"] is not None]
        cells = []
        for b in budgets:
            cs = [r["cost_at"][str(b)] for r in rs]
            # An unsolved run counts as infinite cost, so the median is honest.
            vals = [c if c is not None else math.inf for c in cs]
            med = statistics.median(vals) if vals else math.inf
            cells.append("—" if math.isinf(med) else f"{med:.3f}")
        checks = statistics.median([r["collision_checks"] for r in rs])
        lines.append(
            f"| {world} | {planner} | {len(solved)}/{len(rs)} | "
            f"{statistics.median(tf) if tf else math.nan:.3f} | {_percentile(tf, 0.95):.3f} | "
            + " | ".join(cells)
            + f" | {checks:.0f} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", nargs="*", default=list(DEFAULT_WORLDS))
    parser.add_argument("--planners", default=",".join(DEFAULT_PLANNERS))
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--time", type=float, default=10.0)
    parser.add_argument("--budgets", default="1,5,10", help="comma-separated seconds")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    parser.add_argument("--pair", nargs=2, metavar=("WORLD", "PLANNER"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    budgets = [float(b) for b in args.budgets.split(",") if b]
    if args.pair:
        records = run_pair(args.pair[0], args.pair[1], args.runs, args.time, budgets)
        json.dump(records, sys.stdout)
        sys.stdout.flush()
        os._exit(0)  # skip nanobind's teardown reports
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    worlds = [str(w if w.endswith(".yaml") else ROOT / "worlds" / f"{w}.yaml") for w in args.worlds]
    args.out.mkdir(parents=True, exist_ok=True)

    def launch(pair: tuple[str, str]) -> list[dict[str, Any]]:
        cmd = [
            sys.executable,
            __file__,
            "--runs",
            str(args.runs),
            "--time",
            str(args.time),
            "--budgets",
            args.budgets,
            "--pair",
            pair[0],
            pair[1],
        ]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(f"FAILED {pair}: {proc.stderr[-2000:]}", file=sys.stderr)
            return []
        print(
            f"done {Path(pair[0]).stem} {pair[1]} in {time.perf_counter() - t0:.0f} s",
            file=sys.stderr,
        )
        return list(json.loads(proc.stdout))

    pairs = [(w, p) for w in worlds for p in planners]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(launch, pairs))
    records = [r for rs in results for r in rs]
    (args.out / "runs.json").write_text(json.dumps(records, indent=1))
    table = summarise(records, budgets)
    command = (
        f"python tools/bench_planners.py --worlds {' '.join(args.worlds)} "
        f"--planners {args.planners} --runs {args.runs} --time {args.time:g} "
        f"--budgets {args.budgets} --jobs {args.jobs}"
    )
    report = f"{table}\n\nReproduce with:\n\n    {command}\n"
    (args.out / "summary.md").write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
