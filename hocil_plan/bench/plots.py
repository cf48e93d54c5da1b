"""Benchmark plots (PNG), one set per suite.

* ``time_<suite>.png``: boxplots of the time to the first solution (solved
  runs, log scale), one panel per problem;
* ``success_<suite>.png``: success rate per problem and planner (a heat map)
  and pooled over the suite (bars);
* ``cost_<suite>.png``: median best cost against time with the interquartile
  band, pooled over the suite with each cost divided by its problem's
  straight-line distance; unsolved runs count as infinite cost, so a curve
  starts where at least half the runs are solved and a band is open above
  until three quarters are;
* ``cost_<suite>_problems.png``: the same per problem, in absolute cost.

As :mod:`hocil_plan.plotting`, it uses matplotlib's object-oriented Figure API
with the Agg canvas: no display and no pyplot state.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocil.io import atomic_open

if TYPE_CHECKING:
    from hocil_plan.bench.problems import LoadedProblem

DPI = 110

_Groups = dict[tuple[str, str], list[dict[str, Any]]]
_Colors = dict[str, Any]


def _colors(planners: Sequence[str]) -> _Colors:
    cmap = colormaps["tab10"]
    return {p: cmap(i % 10) for i, p in enumerate(planners)}


def _panels(members: Sequence[LoadedProblem], title: str) -> tuple[Figure, list[Axes]]:
    """A figure with one panel per problem, five to a row, titled by problem id."""
    cols = min(5, max(1, len(members)))
    rows = math.ceil(len(members) / cols)
    fig = Figure(figsize=(3.2 * cols, 2.6 * rows + 0.6), layout="constrained")
    fig.suptitle(title)
    axes = []
    for i, p in enumerate(members):
        ax = fig.add_subplot(rows, cols, i + 1)
        ax.set_title(p.ref.problem_id, fontsize=8)
        ax.tick_params(labelsize=7)
        axes.append(ax)
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    with atomic_open(path, "wb", fsync=False) as fh:
        fig.savefig(fh, format="png", dpi=DPI)
    return path


def _quantiles(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """25 %, 50 % and 75 % per column, as observed values (infinities allowed)."""
    qs = np.quantile(values, [0.25, 0.5, 0.75], axis=0, method="inverted_cdf")
    return qs[0], qs[1], qs[2]


def _cost_axes(
    ax: Axes,
    runs_by_planner: dict[str, np.ndarray],
    schedule: np.ndarray,
    colors: dict[str, Any],
    ylabel: str,
) -> None:
    top = 0.0
    for planner, costs in runs_by_planner.items():
        if costs.size == 0:
            continue
        lo, mid, hi = _quantiles(costs)
        finite = np.isfinite(mid)
        if not np.any(finite):
            continue
        color = colors[planner]
        ax.plot(schedule[finite], mid[finite], color=color, label=planner, lw=1.6)
        hi_plot = np.where(np.isfinite(hi), hi, np.nan)
        lo_plot = np.where(np.isfinite(lo), lo, np.nan)
        ax.fill_between(schedule, lo_plot, hi_plot, color=color, alpha=0.2, lw=0)
        # Only finite values set the scale (a median is infinite before the first solutions).
        shown = np.concatenate([mid[finite], hi[np.isfinite(hi)]])
        top = max(top, float(shown.max()))
    if top > 0:
        ax.set_ylim(bottom=None, top=top * 1.05)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def plot_suites(
    folder: Path,
    problems: Sequence[LoadedProblem],
    records: Sequence[dict[str, Any]],
    planners: Sequence[str],
    schedule: Sequence[float],
) -> dict[str, Path]:
    """Write every plot of every suite into ``folder``; returns the paths by name."""
    colors = _colors(planners)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["problem"], r["planner"]), []).append(r)
    suites: dict[str, list[LoadedProblem]] = {}
    for p in problems:
        if any((p.ref.problem_id, pl) in groups for pl in planners):
            suites.setdefault(p.ref.suite, []).append(p)
    t = np.asarray(schedule, dtype=float)
    out: dict[str, Path] = {}
    for suite, members in suites.items():
        tag = re.sub(r"[^A-Za-z0-9_.-]+", "_", suite)
        data = _Suite(suite, members, groups, planners, colors, t)
        for pattern, draw in _FIGURES:
            name = pattern.format(tag)
            out[name] = _save(draw(data), folder / f"{name}.png")
    return out


@dataclass(frozen=True)
class _Suite:
    """What every plot of one suite draws from.

    The suite's problems that have runs (``members``), the run records by
    (problem id, planner), the planners and their colours, and the sample
    times ``t`` (s) of the best cost.
    """

    name: str
    members: Sequence[LoadedProblem]
    groups: _Groups
    planners: Sequence[str]
    colors: _Colors
    t: np.ndarray

    def runs(self, problem: LoadedProblem, planner: str) -> list[dict[str, Any]]:
        """The records of ``planner`` on ``problem``."""
        return self.groups.get((problem.ref.problem_id, planner), [])


def _costs(runs: Sequence[dict[str, Any]], n: int, scale: float = 1.0) -> np.ndarray:
    rows = [
        [math.inf if c is None else float(c) / scale for c in (r.get("cost_at") or [None] * n)]
        for r in runs
    ]
    return np.array(rows, dtype=float).reshape(len(rows), n)


def _time_figure(suite: _Suite) -> Figure:
    fig, axes = _panels(suite.members, "time to the first solution (solved runs)")
    planners, colors = suite.planners, suite.colors
    for p, ax in zip(suite.members, axes, strict=True):
        data, labels, cs = [], [], []
        for planner in planners:
            runs = suite.runs(p, planner)
            times = [
                float(r["first_solution_time"])
                for r in runs
                if r["solved"] and r["first_solution_time"]
            ]
            data.append(times if times else [math.nan])
            labels.append(planner)
            cs.append(colors[planner])
        box = ax.boxplot(data, patch_artist=True, widths=0.6)
        for patch, c in zip(box["boxes"], cs, strict=True):
            patch.set_facecolor(c)
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=45, ha="right", fontsize=7)
        if any(np.isfinite(v).any() for v in map(np.asarray, data)):
            ax.set_yscale("log")
        ax.set_ylabel("s", fontsize=7)
    return fig


def _success_figure(suite: _Suite) -> Figure:
    members, planners, colors = suite.members, suite.planners, suite.colors
    rates = np.full((len(members), len(planners)), np.nan)
    totals = np.zeros((len(planners), 2))
    for i, p in enumerate(members):
        for j, planner in enumerate(planners):
            runs = suite.runs(p, planner)
            if runs:
                solved = sum(bool(r["solved"]) for r in runs)
                rates[i, j] = solved / len(runs)
                totals[j] += (solved, len(runs))
    fig = Figure(figsize=(4 + 0.9 * len(planners), 1.5 + 0.28 * len(members)), layout="constrained")
    ax, bar = fig.subplots(1, 2, width_ratios=(2, 1))
    im = ax.imshow(rates, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(planners)), planners, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(members)), [p.ref.problem_id for p in members], fontsize=7)
    for i in range(len(members)):
        for j in range(len(planners)):
            if np.isfinite(rates[i, j]):
                ax.text(j, i, f"{rates[i, j]:.0%}", ha="center", va="center", fontsize=6)
    fig.colorbar(im, ax=ax, label="success rate")
    pooled = np.divide(
        totals[:, 0], totals[:, 1], out=np.zeros(len(planners)), where=totals[:, 1] > 0
    )
    bar.bar(range(len(planners)), pooled, color=[colors[p] for p in planners])
    bar.set_xticks(range(len(planners)), planners, rotation=45, ha="right", fontsize=8)
    bar.set_ylim(0, 1)
    bar.set_title(f"{suite.name}: all problems", fontsize=9)
    ax.set_title(f"{suite.name}: success rate", fontsize=9)
    return fig


def _pooled_cost_figure(suite: _Suite) -> Figure:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    n = len(suite.t)
    pooled = {}
    for planner in suite.planners:
        blocks = [
            _costs(suite.runs(p, planner), n, max(p.straight_line, 1e-12)) for p in suite.members
        ]
        blocks = [b for b in blocks if b.size]
        pooled[planner] = np.vstack(blocks) if blocks else np.zeros((0, n))
    _cost_axes(ax, pooled, suite.t, suite.colors, "cost / straight-line distance")
    count = len(suite.members)
    ax.set_title(f"{suite.name}: median best cost with interquartile band ({count} problems)")
    ax.legend(fontsize=8)
    return fig


def _problem_cost_figure(suite: _Suite) -> Figure:
    fig, axes = _panels(suite.members, "median best cost with interquartile band")
    for i, (p, ax) in enumerate(zip(suite.members, axes, strict=True)):
        data = {pl: _costs(suite.runs(p, pl), len(suite.t)) for pl in suite.planners}
        _cost_axes(ax, data, suite.t, suite.colors, "cost")
        if i == 0:
            ax.legend(fontsize=6)
    return fig


#: The plots of a suite: file name pattern (``{}`` is the suite's tag) and drawing function.
_FIGURES: tuple[tuple[str, Callable[[_Suite], Figure]], ...] = (
    ("time_{}", _time_figure),
    ("success_{}", _success_figure),
    ("cost_{}", _pooled_cost_figure),
    ("cost_{}_problems", _problem_cost_figure),
)
