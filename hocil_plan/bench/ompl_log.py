"""OMPL benchmark logs: one experiment (problem) per file, in the format of OMPL's Benchmark.

The format is the one ``ompl::tools::Benchmark::saveResultsToStream`` writes
and ``ompl_benchmark_statistics`` (``ompl.tools.readBenchmarkLog``) reads::

    <library> version <version>
    Experiment <name>
    <K> experiment properties
    <name> <TYPE> = <value>                      (K lines)
    Running on <hostname>
    Starting at <date>
    <<<|
    <setup description, any number of lines>
    |>>>
    <<<|
    <cpu description>
    |>>>
    <seed> is the random seed
    <seconds> seconds per run
    <MB> MB per run
    <N> runs per planner
    <seconds> seconds spent to collect the data
    <E> enum type(s)
    <enum name>|<description of 0>|<description of 1>|...
    <P> planners
    then per planner:
      <planner name>
      <C> common properties
      <name> = <value>                           (C lines)
      <M> properties for each run
      <name> <TYPE>                              (M lines)
      <R> runs
      <v1>; <v2>; ...; <vM>;                     (R lines, "; " after every value)
      then either "." or
      <Q> progress properties for each run
      <name> <TYPE>                              (Q lines)
      <R> runs
      <a1>,<b1>,...,;<a2>,<b2>,...,;             (R lines: one "v,v,...,;" per sample)
      .

Types are SQL column types (BOOLEAN, INTEGER, REAL, ENUM, VARCHAR(n));
property names become column names with spaces turned into underscores. An
empty value, ``nan`` or ``inf`` is read as NULL. Progress samples are keyed
by (run, time), so their times must be distinct.

:class:`Experiment` holds one problem's results in typed form;
:func:`write_log` renders it, and :mod:`hocil_plan.bench.database` writes the
same objects into Planner Arena's schema.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hocil.io import atomic_write

#: OMPL's PlannerStatus enum: index -> description (``ompl/base/PlannerStatus.h``).
STATUS_ENUM = (
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
)
#: :class:`hocil_plan.planning.PlanStatus` value -> index in :data:`STATUS_ENUM`.
STATUS_INDEX = {
    "unknown": 0,
    "invalid start": 1,
    "invalid goal": 2,
    "timeout": 4,
    "approximate solution": 5,
    "exact solution": 6,
    "crash": 7,
    "not drivable": 0,
}

Property = tuple[str, str]  # (name with spaces, SQL type)


@dataclass
class PlannerResults:
    """One planner's runs on one problem.

    Attributes
    ----------
    name : str
        Planner Arena's naming: ``geometric_<OMPL planner name>``.
    settings : list of (str, str)
        Common properties (``name = value`` lines).
    run_properties : list of (str, str)
        Run property names and SQL types, in column order.
    runs : list of list
        Typed values (bool, int, float, str or None), one row per run.
    progress_properties : list of (str, str)
        Progress property names and types (must include ``time REAL``).
    progress : list of list of list
        Per run, the samples, each a list of typed values in the order of
        ``progress_properties``. Empty for planners without progress.
    """

    name: str
    settings: list[tuple[str, str]]
    run_properties: list[Property]
    runs: list[list[Any]]
    progress_properties: list[Property] = field(default_factory=list)
    progress: list[list[list[Any]]] = field(default_factory=list)


@dataclass
class Experiment:
    """One problem's benchmark results (an OMPL experiment).

    Attributes
    ----------
    name : str
    library, version : str
        First line: ``<library> version <version>``.
    properties : list of (str, str, Any)
        Experiment properties (name without spaces, SQL type, typed value).
    hostname, date, setup, cpuinfo : str
    seed : int
    time_limit, memory_limit : float
        s and MB (0: no memory limit).
    run_count : int
    total_time : float
        Seconds spent on the experiment's runs.
    planners : list of PlannerResults
    """

    name: str
    library: str
    version: str
    properties: list[tuple[str, str, Any]]
    hostname: str
    date: str
    setup: str
    cpuinfo: str
    seed: int
    time_limit: float
    memory_limit: float
    run_count: int
    total_time: float
    planners: list[PlannerResults]


def format_value(value: Any) -> str:
    """A typed value as it appears in a log (NULL as the empty string or ``inf``)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf"
        # repr round-trips, so the database built from the log holds the same doubles.
        return repr(value)
    text = str(value)
    if "; " in text or "\n" in text or "," in text:
        raise ValueError(f"value {text!r} cannot be written to an OMPL log")
    return text


def _block(text: str) -> list[str]:
    lines = text.rstrip("\n").split("\n") if text else []
    for line in lines:
        if line.startswith("|>>>"):
            raise ValueError("a multi-line value must not contain a line starting with |>>>")
    return ["<<<|", *lines, "|>>>"]


def render_log(exp: Experiment) -> str:
    """The text of the log of ``exp``."""
    out = [f"{exp.library} version {exp.version}", f"Experiment {exp.name}"]
    out.append(f"{len(exp.properties)} experiment properties")
    for name, kind, value in exp.properties:
        if " " in name:
            raise ValueError(f"experiment property name {name!r} must not contain spaces")
        out.append(f"{name} {kind} = {format_value(value)}")
    out += [f"Running on {exp.hostname}", f"Starting at {exp.date}"]
    out += _block(exp.setup)
    out += _block(exp.cpuinfo)
    out += [
        f"{exp.seed} is the random seed",
        f"{format_value(float(exp.time_limit))} seconds per run",
        f"{format_value(float(exp.memory_limit))} MB per run",
        f"{exp.run_count} runs per planner",
        f"{format_value(float(exp.total_time))} seconds spent to collect the data",
        "1 enum type",
        "|".join(("status", *STATUS_ENUM)),
        f"{len(exp.planners)} planners",
    ]
    for planner in exp.planners:
        out.append(planner.name)
        out.append(f"{len(planner.settings)} common properties")
        out += [f"{k} = {v}" for k, v in planner.settings]
        out.append(f"{len(planner.run_properties)} properties for each run")
        out += [f"{name} {kind}" for name, kind in planner.run_properties]
        out.append(f"{len(planner.runs)} runs")
        for row in planner.runs:
            if len(row) != len(planner.run_properties):
                raise ValueError(f"{planner.name}: a run has {len(row)} values")
            out.append("".join(f"{format_value(v)}; " for v in row))
        if planner.progress_properties:
            out.append(f"{len(planner.progress_properties)} progress properties for each run")
            out += [f"{name} {kind}" for name, kind in planner.progress_properties]
            out.append(f"{len(planner.progress)} runs")
            for samples in planner.progress:
                out.append(
                    "".join(
                        "".join(f"{format_value(v)}," for v in sample) + ";" for sample in samples
                    )
                )
        out.append(".")
    return "\n".join(out) + "\n"


def write_log(exp: Experiment, path: str | Path) -> Path:
    """Write the log of ``exp`` atomically; returns the path."""
    return atomic_write(path, render_log(exp))


def column(name: str) -> str:
    """The database column of a property name (spaces become underscores)."""
    return "_".join(name.split())


def check_properties(props: Sequence[Property]) -> None:
    """Refuse duplicate column names."""
    cols = [column(n) for n, _ in props]
    if len(set(cols)) != len(cols):
        raise ValueError(f"duplicate property columns in {cols}")
