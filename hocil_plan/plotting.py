"""Plan figure (``plan.png``): a top view of the world and the joint trajectories.

This is the only module of the project that imports matplotlib. It uses the
object-oriented :class:`matplotlib.figure.Figure` API and never imports
:mod:`matplotlib.pyplot`. The PNG is rendered by the Agg canvas whatever the
session's backend is, so no display is needed, and the backend of a caller that
uses pyplot itself (a notebook, for example) is left alone. No figure is
registered with pyplot, so there is nothing to close and nothing is shown.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from hocil.errors import WorldFileError
from hocil.io import atomic_open
from hocil.world import Obstacle, obstacle_footprint

#: Figure size, in, and resolution, dots per inch, of :func:`plot_plan`.
FIGSIZE = (14.0, 7.0)
DPI = 110

Bounds = tuple[tuple[float, float], tuple[float, float]]


# --------------------------------------------------------------------------- figure


def _as_array(value: object, name: str, ndim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), has shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class PlanPlot:
    """What the plan figure shows; shapes are checked on construction.

    Attributes
    ----------
    obstacles : sequence of Obstacle
        Static obstacles. An unreadable mesh file gives a warning and a marker
        at the obstacle's position instead of an error.
    t : ndarray, shape (K,)
        Sample times, s (K >= 1).
    q : ndarray, shape (K, n)
        Configurations at ``t``; rad for revolute joints, m for prismatic ones
        and the base translation.
    joint_names : sequence of str, length n
        Names of the columns of ``q``, used as legend labels.
    base_xy : ndarray, shape (K', 2), or None
        Base position in the world x-y plane, m; None for a fixed-base robot
        (no base path and no base markers are drawn).
    ee_xyz : ndarray, shape (K, 3)
        End-effector position in the world frame at ``t``, m.
    bounds : ((x_min, x_max), (y_min, y_max)), optional
        Room bounds, m, drawn as a dashed rectangle.
    title : str, optional
        Figure title.
    waypoints_base_xy : ndarray, shape (W, 2), optional
        Planner waypoints projected on the x-y plane (base position), m.

    Raises
    ------
    ValueError
        Inconsistent shapes.
    """

    obstacles: Sequence[Obstacle]
    t: np.ndarray
    q: np.ndarray
    joint_names: Sequence[str]
    base_xy: np.ndarray | None
    ee_xyz: np.ndarray
    bounds: Bounds | None = None
    title: str = ""
    waypoints_base_xy: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = _as_array(self.t, "t", 1)
        q = _as_array(self.q, "q", 2)
        ee_xyz = _as_array(self.ee_xyz, "ee_xyz", 2)
        k = len(t)
        if k == 0:
            raise ValueError("the trajectory is empty (t has no samples)")
        if q.shape[0] != k:
            raise ValueError(f"q has {q.shape[0]} samples, t has {k}")
        if len(self.joint_names) != q.shape[1]:
            raise ValueError(f"{len(self.joint_names)} joint names for {q.shape[1]} columns of q")
        if ee_xyz.shape != (k, 3):
            raise ValueError(f"ee_xyz must have shape ({k}, 3), has {ee_xyz.shape}")
        base = None
        if self.base_xy is not None:
            base = _as_array(self.base_xy, "base_xy", 2)
            if base.shape[1] != 2 or len(base) == 0:
                raise ValueError(f"base_xy must have shape (K, 2), has {base.shape}")
        way = None
        if self.waypoints_base_xy is not None:
            way = _as_array(self.waypoints_base_xy, "waypoints_base_xy", 2)
            if way.shape[1] != 2:
                raise ValueError(f"waypoints_base_xy must have shape (W, 2), has {way.shape}")
        for name, value in (("t", t), ("q", q), ("ee_xyz", ee_xyz), ("base_xy", base)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "waypoints_base_xy", way)


#: Most obstacles whose names are written on the top view (beyond, the labels hide the scene).
MAX_LABELLED_OBSTACLES = 60


def _draw_obstacles(ax: Axes, obstacles: Sequence[Obstacle]) -> None:
    """Obstacle footprints as one polygon and one line collection (linear in their number)."""
    polygons: list[np.ndarray] = []
    segments: list[np.ndarray] = []
    labels: list[tuple[float, float, str]] = []
    for ob in obstacles:
        try:
            outline = obstacle_footprint(ob)
        except (OSError, ValueError, WorldFileError) as exc:
            if ob.kind != "mesh":
                raise
            # An unreadable mesh must not lose the figure of a finished plan.
            warnings.warn(
                f"plot_plan: cannot load mesh of obstacle {ob.name!r}: {exc}", stacklevel=3
            )
            p = np.asarray(ob.position, dtype=float)
            ax.plot(p[0], p[1], "x", color="0.3", ms=8)
            ax.annotate(ob.name + " (mesh?)", (p[0], p[1]), fontsize=8, ha="center", va="bottom")
            continue
        (polygons if len(outline) >= 3 else segments).append(outline)
        cx, cy = outline.mean(axis=0)
        labels.append((float(cx), float(cy), ob.name))
    if polygons:
        ax.add_collection(
            PolyCollection(
                polygons,
                facecolors="0.75",
                edgecolors="0.25",
                alpha=0.7,
                linewidths=1.0,
                label="obstacles",
                zorder=1,
            )
        )
    if segments:
        ax.add_collection(
            LineCollection(
                segments,
                colors="0.25",
                linewidths=2,
                label=None if polygons else "obstacles",
                zorder=1,
            )
        )
    if polygons or segments:
        ax.autoscale_view()
    if len(labels) > MAX_LABELLED_OBSTACLES:
        return
    for cx, cy, name in labels:
        ax.text(
            cx,
            cy,
            name,
            fontsize=8,
            ha="center",
            va="center",
            zorder=5,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
        )


def plan_figure(plot: PlanPlot) -> Figure:
    """Build the plan figure without writing it; see :func:`plot_plan`.

    Returns
    -------
    matplotlib.figure.Figure
        A figure not registered with pyplot, with three axes in this order:
        the top view (left, spanning the height), the joint trajectories
        (top right) and the end-effector height (bottom right).
    """
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.3, 1.0))
    ax_top = fig.add_subplot(grid[:, 0])
    ax_q = fig.add_subplot(grid[0, 1])
    ax_z = fig.add_subplot(grid[1, 1], sharex=ax_q)
    _draw_top_view(ax_top, plot)
    _draw_joints(ax_q, plot)
    ax_z.plot(plot.t, plot.ee_xyz[:, 2], color="tab:orange", lw=1.5)
    ax_z.set_xlabel("t (s)")
    ax_z.set_ylabel("end-effector z (m)")
    ax_z.set_title("end-effector height")
    ax_z.grid(True, alpha=0.3)
    if plot.title:
        fig.suptitle(plot.title)
    return fig


def _draw_top_view(ax: Axes, plot: PlanPlot) -> None:
    """Obstacles, room bounds, planner waypoints, base and end-effector paths, x-y."""
    _draw_obstacles(ax, plot.obstacles)
    if plot.bounds is not None:
        (x0, x1), (y0, y1) = plot.bounds
        ax.add_patch(
            Rectangle(
                (x0, y0),
                x1 - x0,
                y1 - y0,
                fill=False,
                ls="--",
                lw=1.2,
                ec="0.4",
                label="room bounds",
                zorder=0,
            )
        )
    way, base, ee = plot.waypoints_base_xy, plot.base_xy, plot.ee_xyz
    if way is not None and len(way):
        style: dict[str, Any] = {"marker": "o", "ms": 4, "mfc": "none", "lw": 1.0, "zorder": 3}
        label = "planner waypoints (base)"
        ax.plot(way[:, 0], way[:, 1], ":", color="tab:purple", label=label, **style)
    if base is not None:
        ax.plot(base[:, 0], base[:, 1], "-", color="tab:blue", lw=2.0, label="base path", zorder=3)
        ax.plot(*base[0], "s", color="tab:green", ms=9, mec="k", label="start (base)", zorder=4)
        ax.plot(*base[-1], "s", color="tab:red", ms=9, mec="k", label="goal (base)", zorder=4)
    label = "end-effector path (x-y)"
    ax.plot(ee[:, 0], ee[:, 1], "-", color="tab:orange", lw=1.5, label=label, zorder=3)
    ax.plot(ee[0, 0], ee[0, 1], "o", color="tab:green", ms=8, mec="k", label="start (EE)", zorder=4)
    ax.plot(ee[-1, 0], ee[-1, 1], "*", color="tab:red", ms=13, mec="k", label="goal (EE)", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.05)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("top view")
    ax.grid(True, alpha=0.3)
    # "best" tests every obstacle vertex against each candidate place: quadratic in a big scene.
    many = len(plot.obstacles) > MAX_LABELLED_OBSTACLES
    ax.legend(loc="upper right" if many else "best", fontsize=8, framealpha=0.85)


def _draw_joints(ax: Axes, plot: PlanPlot) -> None:
    """Every joint trajectory q_j(t), with a legend of the joint names."""
    n = plot.q.shape[1]
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    for j, name in enumerate(plot.joint_names):
        ax.plot(plot.t, plot.q[:, j], lw=1.3, color=cmap(j % cmap.N), label=str(name))
    ax.set_ylabel("q (rad; m for prismatic)")
    ax.set_title("joint trajectories")
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelbottom=False)
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=7,
        ncol=1 if n <= 14 else 2,
        borderaxespad=0.0,
    )


def plot_plan(path: str | Path, plot: PlanPlot) -> None:
    """Write the plan figure as a PNG (atomically).

    The left panel is a top view (x-y, equal aspect) of the obstacle
    footprints (:func:`obstacle_footprint`, labelled with their names), the
    room bounds (dashed), the planner waypoints, the base path, the x-y
    projection of the end-effector path, and start and goal markers. On the
    right, the joint trajectories q(t) above the end-effector height z(t).

    Parameters
    ----------
    path : str or Path
        Output file (PNG whatever its suffix); missing parent folders are created.
    plot : PlanPlot
        What to draw.

    Raises
    ------
    ValueError
        An obstacle lacking a dimension its kind needs.

    Notes
    -----
    The figure is :data:`FIGSIZE` inches at :data:`DPI` dots per inch
    (1540 x 770 pixels). It is drawn with the Agg canvas and never shown.
    """
    fig = plan_figure(plot)
    try:
        with atomic_open(path, "wb", fsync=False) as fh:
            fig.savefig(fh, format="png", dpi=DPI)
    finally:
        fig.clear()
