"""hocil bench: seeds, anytime records, OMPL logs and the database, resume, parallel runs, CLI."""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ompl.tools import readBenchmarkLog

from hocil.cli import bench as cli
from hocil.errors import BenchConfigError
from hocil_plan.bench import __version__ as bench_version
from hocil_plan.bench.journal import Journal
from hocil_plan.bench.report import compare_databases
from hocil_plan.bench.runner import (
    BenchConfig,
    BenchmarkResult,
    BenchSettings,
    deterministic_part,
    records_by_key,
    run_benchmark,
    run_seed,
)

DATA = Path(__file__).resolve().parent / "data" / "moveit"
SIMPLE = DATA / "simple"
SETTINGS = BenchSettings(time_limit=0.3, iterations=150)
#: BI²RRT* with an iteration cap and RRTConnect (first solution) give clock-free records
#: when the cap and the solution are reached well within the time limit.
DETERMINISTIC_SETTINGS = BenchSettings(time_limit=5.0, iterations=100)
DETERMINISTIC = ("rrtconnect", "bi2rrtstar")
PLANNERS = ("rrtconnect", "bi2rrtstar", "rrtstar", "aorrtc")


def config(out: Path, planners: tuple[str, ...] = PLANNERS, **kw: Any) -> BenchConfig:
    kw.setdefault("plots", False)
    kw.setdefault("settings", SETTINGS)
    return BenchConfig(suites=(str(SIMPLE),), planners=planners, runs=2, out=out, **kw)


@pytest.fixture(scope="module")
def sequential(tmp_path_factory: pytest.TempPathFactory) -> BenchmarkResult:
    out = tmp_path_factory.mktemp("bench") / "seq"
    return run_benchmark(config(out, jobs=0, plots=True))


def test_seed_is_a_function_of_the_key_and_shared_by_planners() -> None:
    seeds = {run_seed("panda_shelf/0003", k) for k in range(100)}
    assert len(seeds) == 100 and all(1 <= s < 2**31 for s in seeds)
    assert run_seed("a", 3) == run_seed("a", 3) != run_seed("b", 3)
    assert run_seed("a", 3, base=1) != run_seed("a", 3)


def test_records_hold_anytime_costs_and_the_fine_check(sequential: BenchmarkResult) -> None:
    records = sequential.records
    assert {(r["planner"], r["run"]) for r in records} == {(p, k) for p in PLANNERS for k in (0, 1)}
    straight = sequential.suite.problems[0].straight_line
    for r in records:
        costs = [math.inf if c is None else c for c in r["cost_at"]]
        assert len(costs) == len(SETTINGS.schedule)
        # The best cost never increases and never beats the straight line.
        assert all(b <= a + 1e-12 for a, b in itertools.pairwise(costs))
        assert all(c >= straight - 1e-9 for c in costs)
        if r["solved"]:
            assert r["first_solution_time"] <= r["time"] + 1e-6
            # The final path is the last improvement; a loaded machine can let a
            # planner's last iteration end (and improve) after the final sample.
            assert math.isclose(r["improvements"][-1][1], r["final_cost"], rel_tol=1e-9)
            assert r["final_cost"] <= costs[-1] + 1e-12
            if r["improvements"][-1][0] <= SETTINGS.schedule[-1]:
                assert math.isclose(costs[-1], r["final_cost"], rel_tol=1e-9)
            assert r["simplified_cost"] <= r["final_cost"] + 1e-12
            assert r["fine_check"] is True and r["simplified_fine_check"] is True
            assert r["collision_checks"] > 0 and r["peak_memory_mb"] > 0
    # RRTConnect and BI²RRT* solve this scene at once; AORRTC is sampled over time.
    assert all(r["solved"] for r in records if r["planner"] != "rrtstar")
    assert all(len(r["improvements"]) >= 1 for r in records if r["planner"] == "aorrtc")


def test_outputs_summary_plots_and_reproduce_command(sequential: BenchmarkResult) -> None:
    out = sequential.out
    summary = (out / "summary.md").read_text()
    for text in (
        "| simple/0001 | bi2rrtstar | 2/2 |",
        "t_first p95 (s)",
        "cost @0.15s",
        "hocil bench",
    ):
        assert text in summary
    header = (out / "summary.csv").read_text().splitlines()[0]
    assert header.startswith("suite,problem,planner,runs,solved,success_rate,t_first_median_s")
    for name in ("time_simple", "success_simple", "cost_simple", "cost_simple_problems"):
        assert (out / "plots" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = (out / "reproduce.txt").read_text().splitlines()
    assert len(lines) == len(PLANNERS) * 2
    assert "--run-index 1" in lines[1] and "--iterations 150" in lines[1]


def _table(db: Path, table: str) -> tuple[list[str], list[tuple[Any, ...]]]:
    conn = sqlite3.connect(db)
    try:
        cols = [r[1] for r in conn.execute(f"PRAGMA table_info({table})")]
        rows = conn.execute(f"SELECT {', '.join(cols)} FROM {table} ORDER BY 1, 2").fetchall()
    finally:
        conn.close()
    return cols, rows


def test_log_is_read_back_by_ompl_into_the_same_database(
    sequential: BenchmarkResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = sorted((sequential.out / "logs").glob("*.log"))
    assert [p.name for p in logs] == ["simple__0001.log"]
    ompl_db = tmp_path / "ompl.db"
    readBenchmarkLog(str(ompl_db), [str(p) for p in logs], False)
    ours = sequential.out / "results.db"
    for table in ("experiments", "plannerConfigs", "enums", "runs", "progress"):
        assert _table(ompl_db, table) == _table(ours, table), table
    cols, exps = _table(ompl_db, "experiments")
    (exp,) = [dict(zip(cols, row, strict=True)) for row in exps]
    assert (exp["name"], exp["runcount"], exp["timelimit"], exp["version"]) == (
        "simple/0001",
        2,
        0.3,
        f"hocil {bench_version}",
    )
    _, planners = _table(ompl_db, "plannerConfigs")
    assert sorted(p[1] for p in planners) == [
        "geometric_AORRTC",
        "geometric_BI2RRTstar",
        "geometric_RRTConnect",
        "geometric_RRTstar",
    ]
    cols, runs = _table(ompl_db, "runs")
    assert cols[:3] == ["id", "experimentid", "plannerid"] and len(runs) == 8
    rows = [dict(zip(cols, r, strict=True)) for r in runs]
    assert {r["run"] for r in rows} == {0, 1}
    assert all(r["status"] == 6 and r["solved"] == 1 for r in rows if r["plannerid"] != 3)
    _, progress = _table(ompl_db, "progress")
    # Progress for the anytime planners (not RRTConnect): one sample per schedule time.
    assert len(progress) == 3 * 2 * len(SETTINGS.schedule)
    # The real script accepts the logs too.
    script = shutil.which("ompl_benchmark_statistics")
    if script is not None:
        proc = subprocess.run(
            [script, *map(str, logs), "-d", str(tmp_path / "script.db")],
            capture_output=True,
            text=True,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert _table(tmp_path / "script.db", "runs") == _table(ours, "runs")


def test_parallel_run_equals_sequential(tmp_path: Path) -> None:
    det = DETERMINISTIC_SETTINGS
    sequential = run_benchmark(config(tmp_path / "seq", DETERMINISTIC, jobs=0, settings=det))
    result = run_benchmark(config(tmp_path / "par", DETERMINISTIC, jobs=2, settings=det))
    seq = records_by_key(sequential.records)
    par = records_by_key(result.records)
    assert seq.keys() == par.keys()
    for key in seq:
        assert deterministic_part(par[key]) == deterministic_part(seq[key]), key
    assert all(r["worker"].rsplit(":", 1)[1] != str(os.getpid()) for r in result.records)


def test_compare_prints_signed_changes(sequential: BenchmarkResult, tmp_path: Path) -> None:
    ours = sequential.out / "results.db"
    slower = tmp_path / "slower.db"
    shutil.copy(ours, slower)
    conn = sqlite3.connect(slower)
    conn.execute(
        "UPDATE runs SET first_solution_time = 2 * first_solution_time, best_cost = 1.5 * best_cost"
    )
    conn.commit()
    conn.close()
    text = compare_databases(ours, slower)
    row = next(line for line in text.splitlines() if "| RRTConnect |" in line)
    assert "+100.0%" in row and "+50.0%" in row
    assert cli.run(["--compare", str(ours), str(slower)]) == cli.EXIT_OK


def test_torn_last_line_is_dropped_and_nothing_duplicated(tmp_path: Path) -> None:
    journal = Journal(tmp_path)
    journal.open({"a": 1}, resume=False, meta={})
    for k in range(2):
        journal.append({"problem": "p", "planner": "x", "run": k})
    journal.close()
    with open(tmp_path / "runs.jsonl", "ab") as fh:
        fh.write(b'{"problem": "p", "planner": "x", "ru')  # killed mid-write
    again = Journal(tmp_path)
    again.open({"a": 1}, resume=True, meta={})
    assert sorted(again.records) == [("p", "x", 0), ("p", "x", 1)]
    with pytest.raises(BenchConfigError, match="already recorded"):
        again.append({"problem": "p", "planner": "x", "run": 1})
    again.append({"problem": "p", "planner": "x", "run": 2})
    again.close()
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line)["run"] for line in lines] == [0, 1, 2]
    with pytest.raises(BenchConfigError, match="pass --resume"):
        Journal(tmp_path).open({"a": 1}, resume=False, meta={})
    with pytest.raises(BenchConfigError, match="settings differ"):
        Journal(tmp_path).open({"a": 2}, resume=True, meta={})


def test_resume_after_a_kill_loses_nothing_and_duplicates_nothing(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    args = [str(SIMPLE), "--planners", "bi2rrtstar", "--runs", "10", "--time", "0.2"]
    args += ["--jobs", "0", "--out", str(out), "--no-plots", "--quiet", "--no-fine-check"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hocil.cli", "bench", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    journal = out / "runs.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if journal.exists() and journal.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    before = journal.read_bytes()
    complete = before[: before.rfind(b"\n") + 1]
    assert 3 <= complete.count(b"\n") < 10, "the kill must interrupt the benchmark"
    assert cli.run([*args, "--resume"]) == cli.EXIT_OK
    after = journal.read_bytes()
    # The completed runs are kept byte for byte, and every run appears once.
    assert after.startswith(complete)
    runs = [json.loads(line)["run"] for line in after.splitlines()]
    assert sorted(runs) == list(range(10))
    db = sqlite3.connect(out / "results.db")
    assert db.execute("SELECT COUNT(*), COUNT(DISTINCT run) FROM runs").fetchone() == (10, 10)
    db.close()
    # Resuming a finished benchmark runs nothing more.
    assert cli.run([*args, "--resume"]) == cli.EXIT_OK
    assert journal.read_bytes() == after


def test_cli_exit_codes_for_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "scene0001.yaml").write_text(
        (SIMPLE / "scene0001.yaml").read_text().replace("type: box", "type: cone", 1)
    )
    shutil.copy(SIMPLE / "request0001.yaml", bad / "request0001.yaml")
    code = cli.run([str(bad), "--out", str(tmp_path / "o1"), "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INVALID_INPUT
    assert "scene0001.yaml" in err and "world.collision_objects[0].primitives[0].type" in err
    assert (
        cli.run([str(DATA / "poses"), "--out", str(tmp_path / "o2"), "--quiet"])
        == cli.EXIT_NOTHING_TO_RUN
    )
    assert "skipped poses/0001" in capsys.readouterr().err
    assert (
        cli.run([str(SIMPLE), "--planners", "prm", "--out", str(tmp_path / "o3")]) == cli.EXIT_USAGE
    )
    assert (
        cli.run([str(tmp_path / "nothing"), "--out", str(tmp_path / "o4")])
        == cli.EXIT_INVALID_INPUT
    )


def test_cost_plot_scales_to_finite_values_when_medians_start_infinite() -> None:
    import numpy as np
    from matplotlib.figure import Figure

    from hocil_plan.bench.plots import _cost_axes

    t = np.array([0.1, 0.2, 0.3, 0.4])
    inf = math.inf
    # First solutions late: median and upper quartile infinite at the first times.
    costs = np.array([[inf, inf, 3.0, 2.0], [inf, 4.0, 3.0, 2.5], [inf, inf, inf, 2.2]])
    ax = Figure().add_subplot()
    _cost_axes(
        ax, {"p": costs, "never": np.full((2, 4), inf)}, t, {"p": "C0", "never": "C1"}, "cost"
    )
    _, high = ax.get_ylim()
    assert math.isfinite(high) and high >= 3.0


def test_joins_rejects_paths_that_skip_the_goal_or_beat_the_straight_line() -> None:
    import numpy as np

    from hocil_plan.planning import joins

    a, b = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert joins(np.array([a, [0.5, 0.5, 0.0], b]), a, b)
    # AORRTC's zero-length "solution" (OMPL 2.0.1) and paths with a wrong end.
    assert not joins(np.array([a, a]), a, b)
    assert not joins(np.array([a, [0.9, 0.0, 0.0]]), a, b)
    assert not joins(np.array([b]), a, b)
