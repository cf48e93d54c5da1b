"""``hocil bench``: the command line of the benchmark tool.

::

    hocil bench SUITE... [--planners bi2rrtstar,rrtconnect,informedrrtstar,bitstar,aorrtc]
                [--runs N] [--time T] [--interval DT] [--budgets B1,B2,...] [--jobs J]
                [--scheduler ADDRESS] [--out DIR] [--resume] [--iterations N]
                [--resolution R] [--fine-resolution R | --no-fine-check] [--seed S]
                [--only PATTERN]... [--run-index K]... [--robot ROBOT_YAML] [--no-plots]
    hocil bench --compare DB1 DB2

Exit codes: 0 done; 1 internal error; 2 bad usage or settings (including a
resume with different settings); 3 a malformed world file, scene or request
(the message names the file and the field), or a suite path that names no
usable file or folder; 4 no problem could be run (every
start or goal invalid); 130 interrupted (completed runs are kept; continue
with ``--resume``).

``add_parser(subparsers)`` adds the subcommand to a parser and ``main(args)``
runs it; :func:`run` parses ``hocil bench`` arguments alone (``tools/``).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from hocil.cli import arguments

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INVALID_INPUT = 3
EXIT_NOTHING_TO_RUN = 4
EXIT_INTERRUPTED = 130

_HELP = "benchmark planners on world files and MoveIt/MotionBenchMaker problems"


def _floats(text: str) -> tuple[float, ...]:
    """Comma-separated planning budgets, s, each within the ``--time`` range."""
    budget = arguments.time_limit()
    return tuple(budget(v) for v in text.split(",") if v.strip())


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Add the ``bench`` subcommand to ``subparsers`` and return its parser."""
    from hocil_plan.planning import benchmark_planners

    p = subparsers.add_parser(
        "bench",
        help=_HELP,
        description="Run every planner on every problem of the suites with the same checker, "
        "resolution and seeds; write OMPL logs, a Planner Arena database, summary tables and "
        "plots. SUITE is a world file, a MoveIt sceneNNNN.yaml/requestNNNN.yaml, or a folder.",
    )
    p.add_argument(
        "suites", nargs="*", metavar="SUITE", help="world file, MoveIt problem or folder"
    )
    p.add_argument(
        "--planners", default=",".join(benchmark_planners()), help="comma-separated planners"
    )
    p.add_argument(
        "--runs",
        type=arguments.integer(1, 1_000_000),
        default=10,
        help="runs per problem and planner (default 10)",
    )
    p.add_argument(
        "--time",
        type=arguments.time_limit(),
        default=1.0,
        help="planning budget per run, s (default 1)",
    )
    p.add_argument(
        "--interval", type=arguments.time_limit(), help="cost sampling period, s (default: time/10)"
    )
    p.add_argument(
        "--budgets",
        type=_floats,
        default=(),
        help="table cost budgets, s (default: time/10,time/2,time)",
    )
    p.add_argument(
        "--jobs",
        type=arguments.integer(0, 1024),
        default=1,
        help="local worker processes (default 1; 0: this process)",
    )
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on a Dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument(
        "--out", type=Path, default=Path("bench_out"), help="output folder (default bench_out)"
    )
    p.add_argument("--resume", action="store_true", help="continue the benchmark in --out")
    p.add_argument(
        "--iterations",
        type=arguments.iterations(),
        help="BI²RRT* iteration cap (deterministic runs)",
    )
    p.add_argument(
        "--resolution",
        type=arguments.real(1e-4, 1.0),
        help="motion-check resolution of every problem",
    )
    p.add_argument(
        "--fine-resolution",
        type=arguments.real(1e-4, 1.0),
        default=0.005,
        help="step of the independent path check",
    )
    p.add_argument("--no-fine-check", action="store_true", help="skip the independent path check")
    p.add_argument(
        "--seed", type=arguments.seed(), default=0, help="base of every run's seed (default 0)"
    )
    p.add_argument(
        "--only", action="append", default=[], metavar="PATTERN", help="problem ids to run (glob)"
    )
    p.add_argument(
        "--run-index",
        action="append",
        type=arguments.integer(0, 1_000_000),
        metavar="K",
        help="run only index K (repeatable)",
    )
    p.add_argument("--robot", help="robot.yaml for MoveIt folders without one (default: Panda)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--compare", nargs=2, metavar=("DB1", "DB2"), help="compare two results.db files"
    )
    p.set_defaults(handler=main)
    return p


class ProgressBar:
    """A one-line progress bar with ETA (a line per 5 % when not on a terminal)."""

    def __init__(self, stream: TextIO = sys.stderr, width: int = 24) -> None:
        self.stream = stream
        self.width = width
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last = -1.0

    @staticmethod
    def _clock(seconds: float | None) -> str:
        if seconds is None or not math.isfinite(seconds):
            return "--:--"
        m, s = divmod(round(seconds), 60)
        h, m = divmod(m, 60)
        return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"

    def __call__(self, event: object) -> None:
        """Show a :class:`~hocil_plan.bench.runner.ProgressEvent`."""
        from hocil_plan.bench.runner import ProgressEvent

        assert isinstance(event, ProgressEvent)
        frac = event.done / event.total if event.total else 1.0
        filled = round(frac * self.width)
        r = event.record
        what = "solved" if r.solved else r.status
        t_first = f" t_first {r.first_solution_time:.3f} s" if r.first_solution_time else ""
        line = (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {event.done}/{event.total} "
            f"{100 * frac:3.0f}%  elapsed {self._clock(event.elapsed)}"
            f"  ETA {self._clock(event.eta)}"
            f"  | {r.problem} {r.planner} #{r.run} {what}{t_first}"
        )
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(160))
            if event.done == event.total:
                self.stream.write("\n")
        elif frac - self._last >= 0.05 or event.done == event.total:
            self._last = frac
            self.stream.write(line + "\n")
        self.stream.flush()


def _config(args: argparse.Namespace) -> object:
    from hocil_plan.bench.runner import BenchConfig, BenchSettings

    settings = BenchSettings(
        time_limit=args.time,
        interval=args.interval,
        budgets=tuple(args.budgets),
        iterations=args.iterations,
        resolution=args.resolution,
        fine_resolution=None if args.no_fine_check else args.fine_resolution,
        seed=args.seed,
    )
    # Options that go to the config unchanged.
    same = {k: getattr(args, k) for k in ("runs", "jobs", "scheduler", "out", "resume", "robot")}
    return BenchConfig(
        suites=tuple(str(s) for s in args.suites),
        planners=tuple(p.strip().lower() for p in args.planners.split(",") if p.strip()),
        run_indices=tuple(args.run_index) if args.run_index else None,
        only=tuple(args.only),
        settings=settings,
        plots=not args.no_plots,
        **same,
    )


def main(args: argparse.Namespace) -> int:
    """Run ``hocil bench`` with parsed arguments; returns the exit code."""
    from hocil.errors import BenchConfigError, SuiteError, WorldFileError

    err = sys.stderr
    if args.compare:
        if args.suites:
            print("hocil bench: --compare takes no SUITE", file=err)
            return EXIT_USAGE
        from hocil_plan.bench.report import compare_databases

        try:
            print(compare_databases(*args.compare), end="")
        except (FileNotFoundError, OSError) as exc:
            print(f"hocil bench: {exc}", file=err)
            return EXIT_USAGE
        except Exception as exc:  # sqlite3.DatabaseError and friends: not a results database
            print(f"hocil bench: cannot read the databases: {exc}", file=err)
            return EXIT_USAGE
        return EXIT_OK
    from hocil_plan.bench.runner import BenchConfig, run_benchmark

    try:
        config = _config(args)
    except BenchConfigError as exc:
        print(f"hocil bench: {exc}", file=err)
        return EXIT_USAGE
    assert isinstance(config, BenchConfig)
    bar = None if args.quiet else ProgressBar(err)
    t0 = time.perf_counter()
    try:
        result = run_benchmark(config, progress=bar)
    except BenchConfigError as exc:
        print(f"hocil bench: {exc}", file=err)
        return EXIT_USAGE
    except SuiteError as exc:  # a suite path that names nothing usable: an invalid input
        print(f"invalid suite: {exc}", file=err)
        return EXIT_INVALID_INPUT
    except WorldFileError as exc:
        print(f"invalid problem file: {exc}", file=err)
        return EXIT_INVALID_INPUT
    except KeyboardInterrupt:
        print(
            f"\ninterrupted; completed runs are in {config.out}/runs.jsonl "
            f"(continue with --resume)",
            file=err,
        )
        return EXIT_INTERRUPTED
    for skipped in result.suite.skipped:
        print(f"skipped {skipped.ref.problem_id}: {skipped.reason}", file=err)
    if not result.suite.problems:
        print("hocil bench: no problem has a valid start and goal", file=err)
        return EXIT_NOTHING_TO_RUN
    summary = result.outputs.get("summary_md")
    if summary is not None:
        text = summary.read_text()
        # The per-problem table of a large suite is in the file; print the rest.
        if len(result.suite.problems) > 12:
            head, _, rest = text.partition("## Per problem")
            after = rest.split("\n## ", 1)
            text = head + "## Per problem\n\n(see summary.md)\n"
            text += "\n## " + after[1] if len(after) > 1 else ""
        print(text)
    print(
        f"{result.executed} runs executed, {len(result.records)} recorded, "
        f"{time.perf_counter() - t0:.1f} s; outputs in {config.out}/",
        file=err,
    )
    return EXIT_OK


def run(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (``hocil bench`` arguments) and run."""
    parser = argparse.ArgumentParser(prog="hocil")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["bench", *(sys.argv[1:] if argv is None else argv)])
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    return main(args)
