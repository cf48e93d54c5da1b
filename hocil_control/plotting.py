"""Tracking plots in the style of the thesis' Figs. 2.26–2.28 (matplotlib, no pyplot)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from hocil.world import Obstacle, obstacle_footprint

if TYPE_CHECKING:
    from hocil_control.tracking import TrackingLog


def tracking_figure(
    log: TrackingLog, obstacles: Sequence[Obstacle] = (), title: str = ""
) -> Figure:
    """Four panels: joint positions, joint velocities with varsigma, 3D path, error.

    Parameters
    ----------
    log : TrackingLog
        A tracking run (K periods).
    obstacles : sequence of Obstacle
        Drawn as footprints under the 3D path.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not attached to any GUI backend).
    """
    fig = Figure(figsize=(13, 9), layout="constrained")
    axes = fig.subplots(2, 2)
    t = log.t
    names = log.joint_names
    ax = axes[0, 0]
    for i, name in enumerate(names):
        ax.plot(t, log.joint_positions[:, i], label=name, lw=1)
    ax.set(xlabel="t [s]", ylabel="joint position [rad]", title="(a) joint positions")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    for i, name in enumerate(names):
        ax.plot(t, log.command[:, i], label=f"d_{name}", lw=1)
    ax.plot(t, log.varsigma, "k--", lw=1.5, label="varsigma")
    ax.set(
        xlabel="t [s]", ylabel="joint velocity [rad/s]", title="(b) joint velocities and varsigma"
    )
    ax.legend(fontsize=7, ncol=2)
    fig.delaxes(axes[1, 0])
    ax3 = fig.add_subplot(2, 2, 3, projection="3d")
    ref, act = log.ee_reference, log.ee_actual
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "r-", lw=1.5, label="desired")
    ax3.plot(act[:, 0], act[:, 1], act[:, 2], "b--", lw=1.2, label="actual")
    base_z = float(min(np.nanmin(ref[:, 2]), np.nanmin(act[:, 2]), 0.0))
    outlines = []
    for obstacle in obstacles:
        foot = obstacle_footprint(obstacle)
        closed = np.vstack([foot, foot[:1]])
        outlines.append(np.column_stack([closed, np.full(closed.shape[0], base_z)]))
    if outlines:  # one artist, so a scene of thousands of obstacles draws in linear time
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        ax3.add_collection3d(Line3DCollection(outlines, colors="0.4", linewidths=1))
        corners = np.vstack(outlines)
        ax3.auto_scale_xyz(corners[:, 0], corners[:, 1], corners[:, 2], had_data=True)
    ax3.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="(c) end-effector path")
    ax3.legend(fontsize=8)
    ax = axes[1, 1]
    err = log.ee_error
    ax.semilogy(t, np.maximum(err, 1e-12), "b-", lw=1, label="|r - r_d| [m]")
    ax.semilogy(t, np.maximum(log.slack_norm, 1e-12), "m-", lw=0.8, alpha=0.7, label="|w| [m/s]")
    ax.set(xlabel="t [s]", title="(d) tracking error and slack")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def plot_tracking(
    path: str | Path, log: TrackingLog, obstacles: Sequence[Obstacle] = (), title: str = ""
) -> Path:
    """Write :func:`tracking_figure` to ``path`` (PNG) and return the path."""
    fig = tracking_figure(log, obstacles, title)
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def comparison_figure(runs: Sequence[tuple[str, TrackingLog]], title: str = "") -> Figure:
    """Overlay several runs, as in the thesis' Figs. 2.28 and 2.32.

    Parameters
    ----------
    runs : sequence of (label, TrackingLog)
        The variants to compare.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        End-effector error, peak joint speed and slack norm over time.
    """
    fig = Figure(figsize=(12, 4), layout="constrained")
    axes = fig.subplots(1, 3)
    for label, log in runs:
        axes[0].semilogy(log.t, np.maximum(log.ee_error, 1e-12), lw=1, label=label)
        axes[1].plot(log.t, np.abs(log.command).max(axis=1), lw=1, label=label)
        axes[2].semilogy(log.t, np.maximum(log.slack_norm, 1e-12), lw=1, label=label)
    axes[0].set(xlabel="t [s]", ylabel="|r - r_d| [m]", title="end-effector error")
    axes[1].set(xlabel="t [s]", ylabel="max |theta_dot_i| [rad/s]", title="peak joint speed")
    axes[2].set(xlabel="t [s]", ylabel="|w| [m/s]", title="slack")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def sphere_mesh(center: np.ndarray, radius: float, n: int = 24) -> tuple[np.ndarray, ...]:
    """Grid ``(x, y, z)`` of a sphere's surface for ``plot_surface``/``plot_wireframe``, m.

    Parameters
    ----------
    center : ndarray, shape (3,)
        m.
    radius : float
        m.
    n : int
        Points around the equator (half as many from pole to pole).
    """
    u, w = np.mgrid[0 : 2 * np.pi : complex(0, n), 0 : np.pi : complex(0, n // 2)]
    c = np.asarray(center, dtype=float)
    return (
        c[0] + radius * np.cos(u) * np.sin(w),
        c[1] + radius * np.sin(u) * np.sin(w),
        c[2] + radius * np.cos(w),
    )
