"""Planner Arena databases: SQLite in the schema of ``ompl_benchmark_statistics``.

Tables (Planner Arena reads them by position as well as by name):

* ``experiments``: ``id, name, totaltime, timelimit, memorylimit, runcount,
  version, hostname, cpuinfo, date, seed, setup``, then one column per
  experiment property (Planner Arena offers those as problem parameters);
* ``plannerConfigs``: ``id, name, settings`` (the common properties, each
  ``name = value`` line followed by ``;``);
* ``enums``: ``name, value, description`` (the ``status`` enum);
* ``runs``: ``id, experimentid, plannerid``, then one column per run property;
* ``progress``: ``runid, time``, then one column per progress property.

:func:`write_database` writes :class:`~hocil_plan.bench.ompl_log.Experiment`
objects, the same ones the logs are rendered from, with the values the log
reader would store (infinities and NaN as NULL, booleans as 0/1), so a
database built by ``ompl_benchmark_statistics`` from the logs has the same
rows. :func:`read_summary` reads any such database (also one made by OMPL's
own Benchmark) for ``hocil bench --compare``.
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hocil.io import atomic_write
from hocil_plan.bench.ompl_log import STATUS_ENUM, Experiment, check_properties, column
from hocil_plan.bench.stats import median

_SCHEMA = """
CREATE TABLE experiments
    (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512), totaltime REAL,
     timelimit REAL, memorylimit REAL, runcount INTEGER, version VARCHAR(128),
     hostname VARCHAR(1024), cpuinfo TEXT, date DATETIME, seed VARCHAR(24), setup TEXT);
CREATE TABLE plannerConfigs
    (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512) NOT NULL, settings TEXT);
CREATE TABLE enums
    (name VARCHAR(512), value INTEGER, description TEXT, PRIMARY KEY (name, value));
CREATE TABLE runs
    (id INTEGER PRIMARY KEY AUTOINCREMENT, experimentid INTEGER, plannerid INTEGER,
     FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
     FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE);
CREATE TABLE progress
    (runid INTEGER, time REAL, PRIMARY KEY (runid, time),
     FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE);
"""


def _db_value(value: Any) -> Any:
    """The value the log reader would store for ``value``."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _columns(conn: sqlite3.Connection, table: str) -> list[str]:
    return [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]


def _add_columns(conn: sqlite3.Connection, table: str, props: Sequence[tuple[str, str]]) -> None:
    have = set(_columns(conn, table))
    for name, kind in props:
        col = column(name)
        if col not in have:
            conn.execute(f'ALTER TABLE {table} ADD "{col}" {kind}')
            have.add(col)


def write_database(path: str | Path, experiments: Sequence[Experiment]) -> Path:
    """Write a new database with ``experiments`` (atomically replacing ``path``).

    The database is built in memory and written whole, so a reader never
    sees a partial one.
    """
    conn = sqlite3.connect(":memory:")
    try:
        conn.execute("PRAGMA foreign_keys = ON")
        conn.executescript(_SCHEMA)
        conn.executemany(
            "INSERT INTO enums VALUES (?, ?, ?)",
            [("status", i, d) for i, d in enumerate(STATUS_ENUM)],
        )
        exp_props = sorted({(n, k) for e in experiments for n, k, _ in e.properties})
        _add_columns(conn, "experiments", exp_props)
        for exp in experiments:
            _insert_experiment(conn, exp)
        conn.commit()
        data = conn.serialize()
    finally:
        conn.close()
    return atomic_write(path, data)


def _insert_experiment(conn: sqlite3.Connection, exp: Experiment) -> None:
    cols = [
        "name",
        "totaltime",
        "timelimit",
        "memorylimit",
        "runcount",
        "version",
        "hostname",
        "cpuinfo",
        "date",
        "seed",
        "setup",
    ]
    values: list[Any] = [
        exp.name,
        float(exp.total_time),
        float(exp.time_limit),
        float(exp.memory_limit),
        int(exp.run_count),
        f"{exp.library} {exp.version}",
        exp.hostname,
        _multiline(exp.cpuinfo),
        exp.date,
        str(exp.seed),
        _multiline(exp.setup),
    ]
    for name, _, value in exp.properties:
        cols.append(name)
        values.append(_db_value(value))
    cur = conn.execute(
        f"INSERT INTO experiments ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
        values,
    )
    experiment_id = cur.lastrowid
    for planner in exp.planners:
        check_properties(planner.run_properties)
        settings = "".join(f"{k} = {v}\n;" for k, v in planner.settings)
        row = conn.execute(
            "SELECT id FROM plannerConfigs WHERE name = ? AND settings = ?",
            (planner.name, settings),
        ).fetchone()
        if row is None:
            planner_id = conn.execute(
                "INSERT INTO plannerConfigs (name, settings) VALUES (?, ?)",
                (planner.name, settings),
            ).lastrowid
        else:
            planner_id = row[0]
        _add_columns(conn, "runs", planner.run_properties)
        run_cols = ["experimentid", "plannerid", *(column(n) for n, _ in planner.run_properties)]
        sql = f"INSERT INTO runs ({', '.join(run_cols)}) VALUES ({', '.join('?' * len(run_cols))})"
        run_ids = []
        for values_row in planner.runs:
            cur = conn.execute(
                sql, [experiment_id, planner_id, *(_db_value(v) for v in values_row)]
            )
            run_ids.append(cur.lastrowid)
        if not planner.progress_properties:
            continue
        _add_columns(conn, "progress", [p for p in planner.progress_properties if p[0] != "time"])
        prog_cols = ["runid", *(column(n) for n, _ in planner.progress_properties)]
        prog_sql = (
            f"INSERT INTO progress ({', '.join(prog_cols)}) "
            f"VALUES ({', '.join('?' * len(prog_cols))})"
        )
        for run_id, samples in zip(run_ids, planner.progress, strict=True):
            conn.executemany(prog_sql, [[run_id, *(_db_value(v) for v in s)] for s in samples])


def _multiline(text: str) -> str:
    """A multi-line value as the log reader stores it (each line with its newline)."""
    lines = text.rstrip("\n").split("\n") if text else []
    return "".join(line + "\n" for line in lines)


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class PairSummary:
    """Statistics of one (problem, planner) in a database.

    Attributes
    ----------
    runs : int
    success : float
        Fraction of runs with an exact solution.
    median_time : float
        Median time to the first solution over solved runs (``first_solution_time``,
        else ``time``), s; NaN if none solved.
    median_cost : float
        Median final cost over all runs, unsolved counting as infinite.
    """

    runs: int
    success: float
    median_time: float
    median_cost: float


def read_summary(path: str | Path) -> dict[tuple[str, str], PairSummary]:
    """Per (experiment name, planner name) statistics of a Planner Arena database.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    sqlite3.DatabaseError
        If it is not such a database.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no database at {path}")
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        cols = set(_columns(conn, "runs"))
        time_col = "first_solution_time" if "first_solution_time" in cols else "time"
        cost_col = next((c for c in ("best_cost", "solution_length") if c in cols), None)
        cost_sql = f"runs.{cost_col}" if cost_col else "NULL"
        rows = conn.execute(
            f"SELECT experiments.name, plannerConfigs.name, runs.solved, runs.{time_col}, "
            f"{cost_sql} FROM runs JOIN experiments ON runs.experimentid = experiments.id "
            "JOIN plannerConfigs ON runs.plannerid = plannerConfigs.id"
        ).fetchall()
    finally:
        conn.close()
    groups: dict[tuple[str, str], list[tuple[bool, Any, Any]]] = {}
    for exp, planner, solved, t, cost in rows:
        groups.setdefault((exp, planner), []).append((bool(solved), t, cost))
    out = {}
    for key, items in groups.items():
        solved_times = [float(t) for ok, t, _ in items if ok and t is not None]
        costs = [float(c) if ok and c is not None else math.inf for ok, _, c in items]
        out[key] = PairSummary(
            runs=len(items),
            success=sum(ok for ok, _, _ in items) / len(items),
            median_time=median(solved_times),
            median_cost=median(costs),
        )
    return out
