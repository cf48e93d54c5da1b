"""Benchmark of execution fidelity (issue 12): does the robot do what was certified.

For every world and seed the planner plans (its certified path is the
reference), and each executor tracks it with the hierarchical QP (plan
following, velocity dampers, time scaling). Per world and executor it prints:

* plans found and runs tracked to the end;
* executed runs collision-free (the executed configurations checked every
  20 ms with the planning collision model, margin 0) and, for MuJoCo, the
  robot-obstacle and self contacts the physics reported;
* ``plan_deviation_max`` (rad or m): the largest ``|q - q_ref|`` of a run,
  as the maximum and the median over the seeds;
* the end-effector error max (mm), the smallest reference-clock rate
  ``s_dot`` and the largest extra duration it cost.

With ``--learned`` it also fits a DMP and a stable DS to demonstrations
planned in each world (``hocil learn --from-world``'s data) and runs them
with the kinematic executor: collision-free, goal reached or the documented
exit (``goal_reached`` false, exit 11 from the command line).

With ``--ablation`` each tracked plan is also run with the thesis' objective
(``c_plan = c0``), no dampers and no time scaling: the figures the issue
started from, measured in the same run.

Usage::

    python tools/bench_execution.py --seeds 20                       # all worlds
    python tools/bench_execution.py --worlds worlds/default.yaml --seeds 3
    python tools/bench_execution.py --executors kinematic mujoco --seeds 20 --json out.json

A benchmark, not a test. The planner is anytime with a wall-clock limit, so
plans (and figures) vary with the machine's load; the seed fixes the
sampler.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from statistics import median
from typing import Any

import numpy as np

from hocil.errors import HocilError
from hocil.pipeline import RunConfig, demos_from_world, make_source, run_trajectory
from hocil.world import load_world
from hocil_control.kinematics import ControlledRobot
from hocil_control.tracker import TrackerConfig
from hocil_control.tracking_qp import TrackingWeights

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_WORLDS = [
    "worlds/default.yaml",
    "worlds/four_cubes.yaml",
    "worlds/doorway.yaml",
    "worlds/empty_room.yaml",
    "worlds/tabletop.yaml",
    *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "worlds" / "heldout").glob("*.yaml")),
]
LEARNED_WORLDS = ["worlds/default.yaml", "worlds/four_cubes.yaml", "worlds/doorway.yaml"]


def _f(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _summary(metrics: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "tracked",
        "plan_deviation_max",
        "plan_deviation_coordinate",
        "ee_error_max_m",
        "executed_collision_free",
        "executed_min_clearance_m",
        "robot_obstacle_contacts",
        "time_scaling_min",
        "extra_duration_s",
        "reference_completed",
        "goal_reached",
        "damper_nearest_distance_m",
        "slack_active_fraction",
    )
    summary = {k: metrics.get(k) for k in keys}
    summary["self_contacts"] = metrics.get("mujoco_self_contacts")
    return summary


def run_planned(
    world_file: str, seed: int, executors: list[str], config: RunConfig, ablation: bool
) -> list[dict[str, Any]]:
    """Plan once with ``seed`` and track the plan with every executor."""
    world = load_world(ROOT / world_file)
    cfg = replace(config, seed=seed)
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    try:
        source = make_source(cfg, world, None, world.robot)
        trajectory = source.trajectory(cfg.tracker.period)
    except HocilError as exc:
        return [{"world": world_file, "seed": seed, "executor": e, "planned": False,
                 "error": str(exc)} for e in executors]  # fmt: skip
    plan_s = time.perf_counter() - start
    variants = [("issue12", cfg)]
    if ablation:
        thesis = replace(
            cfg,
            tracker=replace(cfg.tracker, weights=TrackingWeights(c_plan=cfg.tracker.weights.c0)),
            dampers=False,
            time_scaling=None,
        )
        variants.append(("thesis", thesis))
    for executor in executors:
        for variant, vcfg in variants:
            t0 = time.perf_counter()
            outcome = run_trajectory(
                trajectory, ControlledRobot(world.robot), replace(vcfg, executor=executor), world
            )
            rows.append(
                {
                    "world": world_file,
                    "seed": seed,
                    "executor": executor,
                    "variant": variant,
                    "planned": True,
                    "plan_s": plan_s,
                    "run_s": time.perf_counter() - t0,
                    **_summary(outcome.metrics),
                }
            )
    return rows


def run_learned(world_file: str, seed: int, source: str, config: RunConfig) -> dict[str, Any]:
    """Fit ``source`` (dmp or ds) to demonstrations planned in the world and run it.

    The demonstrations are ``hocil learn --from-world``'s: 5 noisy copies
    (1 cm) of the planned end-effector path, the plan and the noise seeded.
    """
    import tempfile

    from hocil.pipeline import run_world
    from hocil_learn.demos import save_demonstrations

    world = load_world(ROOT / world_file)
    row: dict[str, Any] = {"world": world_file, "seed": seed, "source": source}
    try:
        demos = demos_from_world(
            world, 5, 0.01, np.random.default_rng(seed), time_limit=config.time_limit, seed=seed
        )
        with tempfile.TemporaryDirectory() as folder:
            files = (str(save_demonstrations(Path(folder) / "demos.npz", demos)),)
            cfg = replace(config, source=source, seed=seed, demos=files)
            outcome = run_world(world, cfg)
    except HocilError as exc:
        return {**row, "error": str(exc)}
    return {**row, **_summary(outcome.metrics)}


def _table(rows: list[dict[str, Any]]) -> str:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        key = (r["world"], r["executor"], r.get("variant", "issue12"))
        groups.setdefault(key, []).append(r)
    header = (
        "| world | executor | variant | plans | tracked | collision-free | contacts "
        "| plan dev max | plan dev median | EE err max mm | s_dot min | extra s max |"
    )
    lines = [header, "|" + "---|" * 12]
    for (world, executor, variant), rs in groups.items():
        planned = [r for r in rs if r.get("planned")]
        dev = [_f(r["plan_deviation_max"]) for r in planned if r["plan_deviation_max"] is not None]
        # Robot-obstacle and self contacts of the physics (none in the kinematic executor).
        contacts = [
            None
            if r["robot_obstacle_contacts"] is None
            else r["robot_obstacle_contacts"] + (r.get("self_contacts") or 0)
            for r in planned
        ]
        contact_text = (
            "n/a" if all(c is None for c in contacts) else str(sum(c or 0 for c in contacts))
        )
        lines.append(
            f"| {Path(world).stem} | {executor} | {variant} | {len(planned)}/{len(rs)} "
            f"| {sum(bool(r['tracked']) for r in planned)} "
            f"| {sum(bool(r['executed_collision_free']) for r in planned)} | {contact_text} "
            f"| {max(dev, default=math.nan):.2g} | {median(dev) if dev else math.nan:.2g} "
            f"| {1e3 * max((_f(r['ee_error_max_m']) for r in planned), default=math.nan):.3g} "
            f"| {min((_f(r['time_scaling_min']) for r in planned), default=math.nan):.2f} "
            f"| {max((_f(r['extra_duration_s']) for r in planned), default=math.nan):.2f} |"
        )
    return "\n".join(lines)


def _learned_table(rows: list[dict[str, Any]]) -> str:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["world"], r["source"]), []).append(r)
    lines = [
        "| world | source | runs | errors | collision-free | goal reached | clearance min mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for (world, source), rs in groups.items():
        ok = [r for r in rs if "error" not in r]
        clear = [_f(r["executed_min_clearance_m"]) for r in ok]
        lines.append(
            f"| {Path(world).stem} | {source} | {len(rs)} | {len(rs) - len(ok)} "
            f"| {sum(bool(r['executed_collision_free']) for r in ok)} "
            f"| {sum(bool(r['goal_reached']) for r in ok)} "
            f"| {1e3 * min(clear, default=math.nan):.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--worlds", nargs="*", default=DEFAULT_WORLDS, help="planned worlds (none: --learned only)"
    )
    parser.add_argument(
        "--learned-worlds", nargs="+", default=LEARNED_WORLDS, help="worlds of --learned"
    )
    parser.add_argument("--seeds", type=int, default=20, help="seeded plans per world")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument(
        "--executors", nargs="+", default=["kinematic"], choices=["kinematic", "mujoco"]
    )
    parser.add_argument("--solver", default="reference")
    parser.add_argument("--time", type=float, help="planner time limit override, s")
    parser.add_argument("--ablation", action="store_true", help="also run the thesis' tracker")
    parser.add_argument("--learned", action="store_true", help="also run DMP and DS sources")
    parser.add_argument("--json", type=Path, help="write every run's figures here")
    parser.add_argument(
        "--k1", type=float, help="task feedback gain, 1/s (default: the executor's)"
    )
    parser.add_argument(
        "--joint-feedback", type=float, help="plan-following feedback gain, 1/s (default 20)"
    )
    args = parser.parse_args(argv)
    tracker = TrackerConfig(k1=args.k1)
    if args.joint_feedback is not None:
        tracker = replace(tracker, joint_feedback=args.joint_feedback)
    config = RunConfig(solver=args.solver, time_limit=args.time, tracker=tracker)
    rows: list[dict[str, Any]] = []
    learned: list[dict[str, Any]] = []
    wall = time.perf_counter()
    for world in args.worlds:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            rows += run_planned(world, seed, args.executors, config, args.ablation)
            last = rows[-1]
            print(
                f"{world} seed {seed}: {last.get('executor')} dev "
                f"{_f(last.get('plan_deviation_max')):.2g} free "
                f"{last.get('executed_collision_free')} ({time.perf_counter() - wall:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    if args.learned:
        for world in args.learned_worlds:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                for source in ("dmp", "ds"):
                    learned.append(run_learned(world, seed, source, config))
    command = "python tools/bench_execution.py " + " ".join(argv or sys.argv[1:])
    print(f"# {command}\n")
    print(_table(rows))
    if learned:
        print()
        print(_learned_table(learned))
    print(f"\nwall {time.perf_counter() - wall:.0f} s")
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": rows, "learned": learned}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    np.seterr(all="raise", under="ignore")
    sys.exit(main())
