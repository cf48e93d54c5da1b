#!/usr/bin/env python3
"""Benchmark BI²RRT* against OMPL's planners on the bundled worlds (``hocil bench`` preset).

A thin wrapper around :mod:`hocil_plan.bench` kept for its command line: it
runs ``hocil bench`` on the bundled worlds with the planners, runs, budget and
cost budgets given here. Everything else (fairness rules, seeds, outputs: OMPL
logs, ``results.db``, ``summary.md``/``.csv``, plots, ``--resume``) is that of
``hocil bench``; see its documentation.

Example::

    python tools/bench_planners.py --runs 20 --time 10 --jobs 2 --out bench_out

is ``hocil bench worlds/default.yaml ... worlds/tabletop.yaml --planners
bi2rrtstar,rrtconnect,rrtstar,informedrrtstar,bitstar,aorrtc --runs 20 --time 10
--budgets 1,5,10 --jobs 2 --out bench_out``. Extra arguments after ``--`` are
passed through, e.g. ``-- --resume``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_WORLDS = ("default", "four_cubes", "doorway", "empty_room", "tabletop")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", nargs="*", default=list(DEFAULT_WORLDS))
    from hocil_plan.planning import PLANNERS

    parser.add_argument("--planners", default=",".join(PLANNERS.names()), help="every planner")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--time", type=float, default=10.0)
    parser.add_argument("--budgets", default="1,5,10", help="comma-separated seconds")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    parser.add_argument("extra", nargs="*", help="further hocil bench arguments (after --)")
    args = parser.parse_args()
    worlds = [
        w if w.endswith((".yaml", ".yml")) else str(ROOT / "worlds" / f"{w}.yaml")
        for w in args.worlds
    ]
    budgets = ",".join(b for b in args.budgets.split(",") if b and float(b) <= args.time)
    from hocil.cli.bench import run

    return run(
        [
            *worlds,
            "--planners",
            args.planners,
            "--runs",
            str(args.runs),
            "--time",
            f"{args.time:g}",
            *(["--budgets", budgets] if budgets else []),
            "--jobs",
            str(args.jobs),
            "--out",
            str(args.out),
            *args.extra,
        ]
    )


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # skip nanobind's teardown reports
