"""Benchmark outputs: OMPL logs, the Planner Arena database, the summary table, plots.

:func:`write_report` writes, into the output folder:

=====================  ===========================================================
``logs/<problem>.log``  one OMPL benchmark log per problem (``ompl_benchmark_statistics``)
``results.db``          Planner Arena database of every problem
``summary.md``          the summary tables, skipped problems, crashed runs, how to
                        reproduce a run (also printed by the CLI)
``summary.csv``         one row per (problem, planner)
``reproduce.txt``       the command that reproduces each run
``plots/*.png``         per suite: time boxplots, success rates, cost against time
=====================  ===========================================================

The folder also holds the journal (``runs.jsonl``, every run's full record),
``manifest.json`` (the settings a resume must match) and
``ompl_messages.log`` (OMPL's warnings and errors from local runs).

Statistics
----------
Per (problem, planner): success rate (exact solutions), median and 95th
percentile of the time to the first solution over solved runs, the median
best cost at each budget over *all* runs with an unsolved run counting as an
infinite cost (so a planner that solves half the runs has an infinite
median, shown as "—"), the median cost after simplification, the number of
solved runs whose path failed the independent fine-resolution check, and the
median collision checks. Percentiles are nearest-rank (an observed value).

The per-suite rows pool the runs of all problems of a suite; costs are then
normalised by each problem's straight-line distance ``|goal - start|`` (a
ratio >= 1), which makes problems comparable.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import platform
import re
import shlex
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hocil.io import atomic_write
from hocil_plan.bench import __version__
from hocil_plan.bench.database import read_summary, write_database
from hocil_plan.bench.ompl_log import STATUS_INDEX, Experiment, PlannerResults, write_log
from hocil_plan.bench.stats import median, nearest_rank
from hocil_plan.planning import PLANNERS

if TYPE_CHECKING:
    from hocil_plan.bench.problems import LoadedProblem
    from hocil_plan.bench.runner import BenchConfig, BenchmarkResult

log = logging.getLogger(__name__)

#: Run properties of every log and database, in column order (OMPL sorts them too).
RUN_PROPERTIES: list[tuple[str, str, str]] = [
    # (property name, SQL type, record field)
    ("approximate solution", "BOOLEAN", "approximate"),
    ("best cost", "REAL", "final_cost"),
    ("collision checks", "INTEGER", "collision_checks"),
    ("correct solution", "BOOLEAN", "fine_check"),
    ("first solution time", "REAL", "first_solution_time"),
    ("invalid solutions", "INTEGER", "invalid_solutions"),
    ("fine check time", "REAL", "fine_check_time"),
    ("iterations", "INTEGER", "iterations"),
    ("memory", "REAL", "memory_mb"),
    ("peak memory", "REAL", "peak_memory_mb"),
    ("run", "INTEGER", "run"),
    ("seed", "INTEGER", "seed"),
    ("setup time", "REAL", "setup_time"),
    ("simplification collision checks", "INTEGER", "simplification_checks"),
    ("simplification time", "REAL", "simplification_time"),
    ("simplified correct solution", "BOOLEAN", "simplified_fine_check"),
    ("simplified solution length", "REAL", "simplified_cost"),
    ("simplified solution segments", "INTEGER", "simplified_segments"),
    ("solution length", "REAL", "final_cost"),
    ("solution segments", "INTEGER", "segments"),
    ("solved", "BOOLEAN", "solved"),
    ("status", "ENUM", "status"),
    ("time", "REAL", "time"),
    ("wall time", "REAL", "wall_time"),
    ("worker", "VARCHAR(128)", "worker"),
]
PROGRESS_PROPERTIES = [("best cost", "REAL"), ("time", "REAL")]


def _safe_name(problem_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "__", problem_id)


def _cpuinfo() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        if names:
            model = f"{names[0]} ({len(names)} logical CPUs)"
    except OSError:
        pass
    return f"{model}\n{platform.platform()}"


def _setup_text(problem: LoadedProblem, settings_text: str) -> str:
    world = problem.world
    robot = world.robot
    lines = [
        f"hocil bench problem {problem.ref.problem_id} ({problem.ref.kind})",
        f"files: {', '.join(problem.ref.files)}",
        f"fingerprint: {problem.ref.fingerprint}",
        f"robot: {robot.name}, {robot.n} DOF ({', '.join(robot.joint_names)}), "
        f"base {robot.base_motion}",
        f"obstacles: {len(world.obstacles)}",
        f"start: {' '.join(f'{v:.6g}' for v in problem.start)}",
        f"goal: {' '.join(f'{v:.6g}' for v in problem.goal)}",
        f"straight-line distance: {problem.straight_line:.6g}",
        f"motion-check resolution: {problem.resolution:g}; "
        f"safety margin: {world.planner.clearance:g} m",
        settings_text,
    ]
    if world.description:
        lines.append(f"notes: {world.description}")
    return "\n".join(lines)


def _planner_settings(
    problem: LoadedProblem, planner: str, config: BenchConfig
) -> list[tuple[str, str]]:
    opts = problem.options
    s = config.settings
    items = [
        ("range", "default" if opts.range is None else repr(opts.range)),
        ("goal_bias", repr(opts.goal_bias)),
        ("rewire_factor", repr(opts.rewire_factor)),
        ("motion_resolution", repr(problem.resolution)),
        ("clearance", repr(problem.world.planner.clearance)),
        ("simplification", f"hocil shortcut_path {100} attempts"),
    ]
    if PLANNERS.get(planner).iteration_cap:
        items.append(("max_iterations", "none" if s.iterations is None else str(s.iterations)))
    return items


def build_experiment(
    problem: LoadedProblem,
    records: Sequence[dict[str, Any]],
    planners: Sequence[str],
    config: BenchConfig,
    started: str,
) -> Experiment:
    """The OMPL experiment of one problem from its run records."""
    settings = config.settings
    schedule = list(settings.schedule)
    by_planner: dict[str, list[dict[str, Any]]] = {}
    for r in sorted(records, key=lambda r: int(r["run"])):
        by_planner.setdefault(r["planner"], []).append(r)
    results = []
    for planner in planners:
        runs = by_planner.get(planner, [])
        if not runs:
            continue
        rows = []
        for r in runs:
            row: list[Any] = []
            for _, kind, key in RUN_PROPERTIES:
                value = r.get(key)
                if key == "status":
                    value = STATUS_INDEX.get(str(value), 0)
                elif kind == "REAL" and value is None and key in ("final_cost", "simplified_cost"):
                    value = math.inf
                elif kind == "REAL" and value is not None:
                    value = float(value)
                row.append(value)
            rows.append(row)
        progress: list[list[list[Any]]] = []
        progress_props: list[tuple[str, str]] = []
        entry = PLANNERS.get(planner)
        if entry.anytime:
            progress_props = list(PROGRESS_PROPERTIES)
            for r in runs:
                costs = r.get("cost_at") or [None] * len(schedule)
                progress.append(
                    [
                        [math.inf if c is None else float(c), float(t)]
                        for t, c in zip(schedule, costs, strict=True)
                    ]
                )
        results.append(
            PlannerResults(
                name=f"geometric_{entry.ompl_name}",
                settings=_planner_settings(problem, planner, config),
                run_properties=[(n, k) for n, k, _ in RUN_PROPERTIES],
                runs=rows,
                progress_properties=progress_props,
                progress=progress,
            )
        )
    settings_text = (
        f"benchmark: time limit {settings.time_limit:g} s, cost sampled at "
        f"{', '.join(f'{t:g}' for t in schedule)} s, base seed {settings.seed}, "
        "fine check "
        + ("off" if settings.fine_resolution is None else f"{settings.fine_resolution:g}")
    )
    robot = problem.world.robot
    return Experiment(
        name=problem.ref.problem_id,
        library="hocil",
        version=__version__,
        properties=[
            ("dof", "INTEGER", int(robot.n)),
            ("motion_resolution", "REAL", float(problem.resolution)),
            ("clearance", "REAL", float(problem.world.planner.clearance)),
            ("obstacles", "INTEGER", len(problem.world.obstacles)),
            ("straight_line", "REAL", problem.straight_line),
        ],
        hostname=socket.gethostname(),
        date=started,
        setup=_setup_text(problem, settings_text),
        cpuinfo=_cpuinfo(),
        seed=settings.seed,
        time_limit=settings.time_limit,
        memory_limit=0.0,
        run_count=len(config.indices),
        total_time=float(sum(float(r.get("wall_time") or 0.0) for r in records)),
        planners=results,
    )


# --------------------------------------------------------------------------- statistics


@dataclass
class Row:
    """One line of the summary table (a problem or a suite, and a planner)."""

    suite: str
    problem: str
    planner: str
    runs: int
    solved: int
    t_median: float
    t_p95: float
    cost_at: list[float]
    simplified: float
    fine_failures: int
    crashed: int
    checks: float

    @property
    def success(self) -> float:
        """Fraction of solved runs."""
        return self.solved / self.runs if self.runs else math.nan


def _cost(value: Any) -> float:
    return math.inf if value is None else float(value)


def _row(
    suite: str,
    problem: str,
    planner: str,
    runs: Sequence[dict[str, Any]],
    budgets: Sequence[float],
    schedule: Sequence[float],
    scale: dict[str, float] | None = None,
) -> Row:
    index = [schedule.index(b) for b in budgets]

    def norm(r: dict[str, Any], value: float) -> float:
        return value / scale[r["problem"]] if scale is not None else value

    solved = [r for r in runs if r["solved"]]
    times = [
        float(r["first_solution_time"]) for r in solved if r["first_solution_time"] is not None
    ]
    cost_at = []
    for k in index:
        cost_at.append(
            median([norm(r, _cost((r.get("cost_at") or [None] * len(schedule))[k])) for r in runs])
        )
    return Row(
        suite=suite,
        problem=problem,
        planner=planner,
        runs=len(runs),
        solved=len(solved),
        t_median=median(times),
        t_p95=nearest_rank(times, 0.95),
        cost_at=cost_at,
        simplified=median([norm(r, _cost(r.get("simplified_cost"))) for r in runs]),
        fine_failures=sum(
            1
            for r in solved
            if r.get("fine_check") is False or r.get("simplified_fine_check") is False
        ),
        crashed=sum(1 for r in runs if r["status"] == "crash"),
        checks=median([float(r["collision_checks"]) for r in runs]),
    )


def summary_rows(
    problems: Sequence[LoadedProblem],
    records: Sequence[dict[str, Any]],
    planners: Sequence[str],
    budgets: Sequence[float],
    schedule: Sequence[float],
) -> tuple[list[Row], list[Row]]:
    """Per-problem rows and per-suite rows (normalised costs)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["problem"], r["planner"]), []).append(r)
    per_problem: list[Row] = []
    suites: dict[str, list[LoadedProblem]] = {}
    for p in problems:
        suites.setdefault(p.ref.suite, []).append(p)
        for planner in planners:
            runs = groups.get((p.ref.problem_id, planner))
            if runs:
                per_problem.append(
                    _row(p.ref.suite, p.ref.problem_id, planner, runs, budgets, schedule)
                )
    per_suite: list[Row] = []
    for suite, members in suites.items():
        scale = {p.ref.problem_id: max(p.straight_line, 1e-12) for p in members}
        for planner in planners:
            runs = [r for p in members for r in groups.get((p.ref.problem_id, planner), [])]
            if runs:
                label = f"{len(members)} problems"
                per_suite.append(_row(suite, label, planner, runs, budgets, schedule, scale))
    return per_problem, per_suite


def _fmt(value: float, digits: int = 3) -> str:
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "—"
    return f"{value:.{digits}f}"


def markdown_table(rows: Sequence[Row], budgets: Sequence[float], first: str) -> str:
    """A Markdown table of ``rows`` (``first`` is the title of the first column)."""
    head = (
        [first, "planner", "success", "t_first median (s)", "t_first p95 (s)"]
        + [f"cost @{b:g}s" for b in budgets]
        + ["simplified", "fine-check fails", "median checks"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        name = r.problem if first == "problem" else f"{r.suite} ({r.problem})"
        cells = [
            name,
            r.planner,
            f"{r.solved}/{r.runs}" + (f" ({r.crashed} crashed)" if r.crashed else ""),
            _fmt(r.t_median),
            _fmt(r.t_p95),
            *(_fmt(c) for c in r.cost_at),
            _fmt(r.simplified),
            str(r.fine_failures),
            _fmt(r.checks, 0),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def csv_text(rows: Sequence[Row], budgets: Sequence[float]) -> str:
    """The summary rows as CSV (empty cells for undefined values, ``inf`` for no solution)."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        [
            "suite",
            "problem",
            "planner",
            "runs",
            "solved",
            "success_rate",
            "t_first_median_s",
            "t_first_p95_s",
        ]
        + [f"cost_at_{b:g}s_median" for b in budgets]
        + ["simplified_cost_median", "fine_check_failures", "crashed", "collision_checks_median"]
    )

    def cell(v: float) -> str:
        return "" if math.isnan(v) else repr(v)

    for r in rows:
        writer.writerow(
            [
                r.suite,
                r.problem,
                r.planner,
                r.runs,
                r.solved,
                cell(r.success),
                cell(r.t_median),
                cell(r.t_p95),
            ]
            + [cell(c) for c in r.cost_at]
            + [cell(r.simplified), r.fine_failures, r.crashed, cell(r.checks)]
        )
    return buf.getvalue()


def reproduce_command(problem: LoadedProblem, planner: str, run: int, config: BenchConfig) -> str:
    """The command that repeats one run (same problem id, run index, so the same seed)."""
    s = config.settings
    args = [
        "hocil",
        "bench",
        problem.ref.display,
        "--planners",
        planner,
        "--run-index",
        str(run),
        "--time",
        f"{s.time_limit:g}",
        "--budgets",
        ",".join(f"{b:g}" for b in s.table_budgets),
    ]
    if s.interval is not None:
        args += ["--interval", f"{s.interval:g}"]
    if s.iterations is not None:
        args += ["--iterations", str(s.iterations)]
    if s.resolution is not None:
        args += ["--resolution", f"{s.resolution:g}"]
    if s.fine_resolution is None:
        args += ["--no-fine-check"]
    elif s.fine_resolution != 0.005:
        args += ["--fine-resolution", f"{s.fine_resolution:g}"]
    if s.seed:
        args += ["--seed", str(s.seed)]
    if config.robot:
        args += ["--robot", config.robot]
    args += [
        "--jobs",
        "0",
        "--out",
        f"bench_repro/{_safe_name(problem.ref.problem_id)}-{planner}-{run}",
    ]
    return shlex.join(args)


def write_report(
    result: BenchmarkResult, config: BenchConfig, manifest: dict[str, Any]
) -> dict[str, Path]:
    """Write every output of a benchmark; returns the paths by kind."""
    out = Path(config.out)
    problems = result.suite.problems
    planners = list(config.planners)
    for r in result.records:
        if r["planner"] not in planners:
            planners.append(r["planner"])
    started = str(manifest.get("started", ""))
    by_problem: dict[str, list[dict[str, Any]]] = {}
    for r in result.records:
        by_problem.setdefault(r["problem"], []).append(r)
    experiments = []
    outputs: dict[str, Path] = {}
    for p in problems:
        recs = by_problem.get(p.ref.problem_id)
        if not recs:
            continue
        exp = build_experiment(p, recs, planners, config, started)
        experiments.append(exp)
        write_log(exp, out / "logs" / f"{_safe_name(p.ref.problem_id)}.log")
    outputs["logs"] = out / "logs"
    outputs["database"] = write_database(out / "results.db", experiments)
    s = config.settings
    budgets, schedule = list(s.table_budgets), list(s.schedule)
    per_problem, per_suite = summary_rows(problems, result.records, planners, budgets, schedule)
    md = render_summary(result, config, per_problem, per_suite, budgets)
    atomic_write(out / "summary.md", md)
    outputs["summary_md"] = out / "summary.md"
    atomic_write(out / "summary.csv", csv_text([*per_suite, *per_problem], budgets))
    outputs["summary_csv"] = out / "summary.csv"
    loaded = {p.ref.problem_id: p for p in problems}
    commands = [
        f"{r['problem']} {r['planner']} run {r['run']} (seed {r['seed']}): "
        + reproduce_command(loaded[r["problem"]], r["planner"], int(r["run"]), config)
        for r in sorted(
            result.records,
            key=lambda r: (r["problem"], planners.index(r["planner"]), int(r["run"])),
        )
    ]
    atomic_write(out / "reproduce.txt", "\n".join(commands) + "\n")
    outputs["reproduce"] = out / "reproduce.txt"
    if config.plots:
        from hocil_plan.bench.plots import plot_suites

        outputs.update(plot_suites(out / "plots", problems, result.records, planners, schedule))
    return outputs


def render_summary(
    result: BenchmarkResult,
    config: BenchConfig,
    per_problem: Sequence[Row],
    per_suite: Sequence[Row],
    budgets: Sequence[float],
) -> str:
    """The text of ``summary.md``."""
    s = config.settings
    n = len(result.records)
    parts = [
        "# Benchmark summary",
        "",
        f"{len(result.suite.problems)} problems, planners {', '.join(config.planners)}, "
        f"{n} runs recorded, time limit {s.time_limit:g} s per run, cost sampled every "
        f"{(s.interval or s.time_limit / 10):g} s.",
        "",
        "Costs are path lengths in configuration space; '—' is a median without a "
        "solution (unsolved runs count as infinite cost). Suite rows normalise each cost "
        "by the problem's straight-line distance.",
        "",
        "## Per suite",
        "",
        markdown_table(per_suite, budgets, "suite"),
        "",
        "## Per problem",
        "",
        markdown_table(per_problem, budgets, "problem"),
    ]
    if result.suite.skipped:
        parts += ["", "## Skipped problems (invalid start or goal)", ""]
        parts += [
            f"- {sk.ref.problem_id} ({sk.ref.display}): {sk.reason}" for sk in result.suite.skipped
        ]
    crashed = [r for r in result.records if r["status"] == "crash"]
    if crashed:
        parts += ["", "## Crashed runs", ""]
        parts += [
            f"- {r['problem']} {r['planner']} run {r['run']}: {r.get('error')}" for r in crashed
        ]
    bogus: dict[tuple[str, str], int] = {}
    for r in result.records:
        if r.get("invalid_solutions"):
            bogus[(r["problem"], r["planner"])] = bogus.get((r["problem"], r["planner"]), 0) + 1
    if bogus:
        parts += ["", "## Invalid solutions reported by planners (ignored)", ""]
        parts += [
            f"- {planner} on {problem}: {k} run(s) reported paths that do not join start and goal"
            for (problem, planner), k in sorted(bogus.items())
        ]
    invalid = [
        r
        for r in result.records
        if r["solved"] and (r.get("fine_check") is False or r.get("simplified_fine_check") is False)
    ]
    loaded = {p.ref.problem_id: p for p in result.suite.problems}
    parts += ["", "## Reproducing a run", ""]
    parts.append(
        "The seed of run k on a problem is a hash of (problem id, k, --seed); one command "
        "repeats a run (all of them are in reproduce.txt), e.g.:"
    )
    example = invalid[0] if invalid else (result.records[0] if result.records else None)
    if example is not None and example["problem"] in loaded:
        parts += [
            "",
            "    "
            + reproduce_command(
                loaded[example["problem"]], example["planner"], int(example["run"]), config
            ),
        ]
    if invalid:
        parts += ["", "Runs whose path failed the independent fine-resolution check:", ""]
        parts += [
            "    " + reproduce_command(loaded[r["problem"]], r["planner"], int(r["run"]), config)
            for r in invalid[:20]
            if r["problem"] in loaded
        ]
    return "\n".join(parts) + "\n"


# --------------------------------------------------------------------------- compare


def compare_databases(db_a: str | Path, db_b: str | Path) -> str:
    """A Markdown table of the change from ``db_a`` to ``db_b`` per (problem, planner).

    Changes of the median time to the first solution and of the median final
    cost are signed relative changes (``-12.0%`` is faster or cheaper);
    pairs present in only one database are listed at the end.
    """
    a, b = read_summary(db_a), read_summary(db_b)
    keys = [k for k in a if k in b]
    lines = [
        f"Comparing {db_a} (A) with {db_b} (B); negative changes are improvements.",
        "",
        "| problem | planner | success A → B | median t_first A → B (s) | Δ time | "
        "median cost A → B | Δ cost |",
        "|---|---|---|---|---|---|---|",
    ]

    def change(x: float, y: float) -> str:
        if math.isnan(x) or math.isnan(y):
            return "n/a"
        if math.isinf(x) and math.isinf(y):
            return "="
        if math.isinf(x):
            return "-inf (now solved)"
        if math.isinf(y):
            return "+inf (no longer solved)"
        if x == 0:
            return "=" if y == 0 else "+"
        d = 100.0 * (y - x) / x
        return f"{d:+.1f}%" if abs(d) >= 0.05 else "="

    for exp, planner in sorted(keys):
        sa, sb = a[(exp, planner)], b[(exp, planner)]
        lines.append(
            f"| {exp} | {planner.removeprefix('geometric_')} | "
            f"{sa.success:.0%} → {sb.success:.0%} | "
            f"{_fmt(sa.median_time)} → {_fmt(sb.median_time)} | "
            f"{change(sa.median_time, sb.median_time)} | "
            f"{_fmt(sa.median_cost)} → {_fmt(sb.median_cost)} | "
            f"{change(sa.median_cost, sb.median_cost)} |"
        )
    only_a = sorted(set(a) - set(b))
    only_b = sorted(set(b) - set(a))
    if only_a:
        lines += ["", "Only in A: " + ", ".join(f"{e}/{p}" for e, p in only_a)]
    if only_b:
        lines += ["", "Only in B: " + ", ".join(f"{e}/{p}" for e, p in only_b)]
    return "\n".join(lines) + "\n"
