#!/usr/bin/env python3
"""Measure ``hocil bench`` itself: its overhead per run, and the import time of MoveIt problems.

Overhead: a benchmark of ``--runs`` BI²RRT* runs of ``--time`` seconds on a
small scene (BI²RRT* uses its whole budget), in this process (``--jobs 0``)
and in a one-worker pool (the default). The tool's own time per run is the
benchmark's wall time minus what the runs spent planning, simplifying and in
the fine check, divided by the number of runs; the one-time start (loading
the suite, spawning workers) is reported apart.

Import: discovering and loading (parsing, building the world and checker,
validating start and goal) every MoveIt problem under ``--import``, e.g. a
folder made by ``tools/make_moveit_scenes.py --count 50``.

Example::

    python tools/bench_tool_overhead.py --runs 20 --time 1 --import /tmp/scenes100
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _overhead(jobs: int, runs: int, budget: float) -> None:
    from hocil_plan.bench.runner import BenchConfig, BenchSettings, ProgressEvent, run_benchmark

    marks: list[float] = []

    def progress(event: ProgressEvent) -> None:
        marks.append(time.perf_counter())

    with tempfile.TemporaryDirectory() as tmp:
        config = BenchConfig(
            suites=(str(ROOT / "tests" / "data" / "moveit" / "simple"),),
            planners=("bi2rrtstar",),
            runs=runs,
            settings=BenchSettings(time_limit=budget),
            jobs=jobs,
            out=Path(tmp) / "out",
            plots=False,
        )
        t0 = time.perf_counter()
        result = run_benchmark(config, progress=progress, write_outputs=False)
        t_end = marks[-1]
        t_out = time.perf_counter()
        from hocil_plan.bench.report import write_report

        write_report(result, config, {"started": ""})
        t_report = time.perf_counter() - t_out
    recs = result.records

    def busy(r: dict[str, float]) -> float:
        return r["time"] + r["simplification_time"] + r["fine_check_time"]

    work = sum(busy(r) for r in recs)
    startup = marks[0] - t0 - busy(recs[0])
    worker_side = sum(
        r["wall_time"] - r["time"] - r["simplification_time"] - r["fine_check_time"] for r in recs
    )
    # From the first run's end to the last run's end, runs - 1 runs happened back to back.
    steady = (t_end - marks[0]) - sum(busy(r) for r in recs[1:])
    print(
        f"jobs={jobs}: {len(recs)} runs of {budget:g} s; total {t_end - t0:.2f} s, of which "
        f"planning+simplify+check {work:.2f} s; start-up (suite, workers) {startup:.2f} s; "
        f"steady overhead {1e3 * steady / max(1, len(recs) - 1):.1f} ms/run "
        f"({100 * steady / max(1, len(recs) - 1) / budget:.2f} % of the budget), of which in the "
        f"worker {1e3 * worker_side / len(recs):.1f} ms/run; "
        f"fine check {1e3 * sum(r['fine_check_time'] for r in recs) / len(recs):.1f} ms/run; "
        f"writing the outputs once {t_report:.2f} s"
    )


def _import(folder: Path) -> None:
    from hocil_plan.bench.problems import discover, load_suite

    t0 = time.perf_counter()
    refs = discover([folder])
    t1 = time.perf_counter()
    suite = load_suite(refs)
    t2 = time.perf_counter()
    print(
        f"import: {len(refs)} problems discovered in {t1 - t0:.2f} s, loaded and validated in "
        f"{t2 - t1:.2f} s ({1e3 * (t2 - t1) / max(1, len(refs)):.1f} ms each); "
        f"{len(suite.problems)} valid, {len(suite.skipped)} skipped"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--time", type=float, default=1.0)
    parser.add_argument("--jobs", type=int, nargs="*", default=[0, 1])
    parser.add_argument("--import", dest="folder", type=Path, help="folder of MoveIt problems")
    args = parser.parse_args()
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    if args.folder is not None:
        _import(args.folder)
    for jobs in args.jobs:
        _overhead(jobs, args.runs, args.time)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)
