"""Tests of hocil_plan.plotting (plan.png)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import trimesh

from hocil.world import Obstacle, obstacle_footprint, quaternion_from_rpy
from hocil_plan.plotting import DPI, FIGSIZE, PlanPlot, plan_figure, plot_plan

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
PNG_SHAPE = (round(FIGSIZE[1] * DPI), round(FIGSIZE[0] * DPI))


def make_obstacles(tmp_path: Path) -> list[Obstacle]:
    stl = tmp_path / "b.stl"
    trimesh.creation.box().export(stl)
    return [
        Obstacle(
            "table", "box", np.array([1.5, 0.0, 0.4]), IDENTITY, size=np.array([0.8, 1.2, 0.8])
        ),
        Obstacle(
            "crate",
            "box",
            np.array([-1.0, 1.0, 0.25]),
            quaternion_from_rpy([0.0, 0.0, 0.6]),
            size=np.array([0.5, 0.3, 0.5]),
        ),
        Obstacle(
            "pillar", "cylinder", np.array([0.0, -1.5, 1.0]), IDENTITY, radius=0.2, length=2.0
        ),
        Obstacle(
            "pipe",
            "cylinder",
            np.array([-1.5, -1.0, 0.3]),
            quaternion_from_rpy([0.0, math.pi / 2, 0.3]),
            radius=0.1,
            length=1.0,
        ),
        Obstacle("ball", "sphere", np.array([0.8, 1.4, 0.5]), IDENTITY, radius=0.25),
        Obstacle(
            "rail",
            "capsule",
            np.array([0.0, 2.0, 0.9]),
            quaternion_from_rpy([math.pi / 2, 0, 0]),
            radius=0.08,
            length=1.0,
        ),
        Obstacle(
            "statue",
            "mesh",
            np.array([-2.0, 0.5, 0.5]),
            quaternion_from_rpy([0.0, 0.0, 0.4]),
            mesh_file=stl,
            scale=np.array([0.4, 0.6, 1.0]),
        ),
    ]


def make_trajectory(n: int, k: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 4.0, k)
    s = t / t[-1]
    q = np.column_stack([np.sin(s * math.pi * (j + 1) / 2) * (0.5 + 0.1 * j) for j in range(n)])
    base_xy = np.column_stack((-1.5 + 2.5 * s, -0.5 + 0.8 * s**2))
    ee = np.column_stack((base_xy[:, 0] + 0.4, base_xy[:, 1], 0.6 + 0.3 * np.sin(math.pi * s)))
    return t, q, base_xy, ee


def check_png(file: Path) -> np.ndarray:
    assert file.is_file()
    assert file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(file)
    assert img.shape[:2] == PNG_SHAPE
    assert img.shape[2] in (3, 4)
    rgb = img[..., :3].reshape(-1, 3)
    assert np.ptp(rgb, axis=0).max() > 0.5  # not a single-colour image
    codes = np.round(rgb * 255).astype(np.int64) @ np.array([65536, 256, 1])
    assert len(np.unique(codes)) > 20
    # Both halves (top view and trajectories) carry ink.
    half = PNG_SHAPE[1] // 2
    dark = img[..., :3].mean(axis=2) < 0.5
    assert dark[:, :half].sum() > 1000
    assert dark[:, half:].sum() > 1000
    return img


def test_footprints_are_exact(tmp_path: Path) -> None:
    obs = {ob.name: ob for ob in make_obstacles(tmp_path)}
    # Axis-aligned box: its rectangle.
    fp = obstacle_footprint(obs["table"])
    assert len(fp) == 4
    np.testing.assert_allclose(fp.min(axis=0), [1.1, -0.6])
    np.testing.assert_allclose(fp.max(axis=0), [1.9, 0.6])
    # Rotated box: 4 corners, area of the rectangle.
    fp = obstacle_footprint(obs["crate"])
    assert len(fp) == 4
    x, y = fp[:, 0], fp[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area == pytest.approx(0.5 * 0.3)
    # Vertical cylinder and sphere: circles of their radius.
    for name, r in (("pillar", 0.2), ("ball", 0.25)):
        ob = obs[name]
        fp = obstacle_footprint(ob)
        np.testing.assert_allclose(np.linalg.norm(fp - ob.position[:2], axis=1), r)
    # Horizontal cylinder: a 1.0 x 0.2 rectangle along yaw 0.3.
    fp = obstacle_footprint(obs["pipe"]) - obs["pipe"].position[:2]
    u = np.array([math.cos(0.3), math.sin(0.3)])
    v = np.array([-u[1], u[0]])
    assert np.ptp(fp @ u) == pytest.approx(1.0, abs=1e-9)
    assert np.ptp(fp @ v) == pytest.approx(0.2, abs=1e-3)
    # Capsule along world y (roll pi/2): length + 2 r along y, 2 r along x.
    fp = obstacle_footprint(obs["rail"])
    assert np.ptp(fp[:, 1]) == pytest.approx(1.0 + 2 * 0.08, abs=1e-9)
    assert np.ptp(fp[:, 0]) == pytest.approx(2 * 0.08, abs=1e-9)
    # Mesh: unit box scaled (0.4, 0.6) and yawed 0.4 -> a 4-vertex hull of that area.
    fp = obstacle_footprint(obs["statue"])
    assert len(fp) == 4
    x, y = fp[:, 0], fp[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area == pytest.approx(0.4 * 0.6)
    np.testing.assert_allclose(fp.mean(axis=0), [-2.0, 0.5], atol=1e-12)


def mobile_plot(tmp_path: Path, names: list[str], title: str) -> PlanPlot:
    """A mobile robot's plot with every element: obstacles, bounds, waypoints, base path."""
    t, q, base_xy, ee = make_trajectory(len(names))
    return PlanPlot(
        obstacles=make_obstacles(tmp_path),
        t=t,
        q=q,
        joint_names=names,
        base_xy=base_xy,
        ee_xyz=ee,
        bounds=((-3.0, 3.0), (-2.5, 2.5)),
        title=title,
        waypoints_base_xy=base_xy[::10],
    )


def test_plot_plan_mobile(tmp_path: Path) -> None:
    names = ["base_x", "base_y", "base_theta"] + [f"joint{i}" for i in range(1, 8)]
    out = tmp_path / "out" / "nested" / "plan.png"  # parent folders do not exist yet
    plot_plan(out, mobile_plot(tmp_path, names, "mobile test"))
    check_png(out)


def test_plan_figure_panels(tmp_path: Path) -> None:
    names = ["base_x", "base_y", "base_theta", "j1", "j2"]
    plot = mobile_plot(tmp_path, names, "panels")
    obstacles, q, ee = plot.obstacles, plot.q, plot.ee_xyz
    fig = plan_figure(plot)
    top, ax_q, ax_z = fig.axes
    fig.canvas.draw()
    # Two panels: the top view on the left, the two time plots stacked on the right.
    p_top, p_q, p_z = (ax.get_position() for ax in (top, ax_q, ax_z))
    assert p_top.x1 < p_q.x0 and p_top.x1 < p_z.x0
    assert p_top.width > p_q.width
    assert p_q.y0 > p_z.y1
    assert p_top.height > p_q.height + p_z.height
    # Top view.
    assert top.get_aspect() == 1.0
    assert top.get_xlabel() == "x (m)" and top.get_ylabel() == "y (m)"
    texts = {tx.get_text() for tx in top.texts}
    assert {ob.name for ob in obstacles} <= texts
    legend = top.get_legend()
    assert legend is not None
    labels = {tx.get_text() for tx in legend.get_texts()}
    assert {
        "obstacles",
        "room bounds",
        "base path",
        "end-effector path (x-y)",
        "planner waypoints (base)",
        "start (base)",
        "goal (base)",
        "start (EE)",
        "goal (EE)",
    } <= labels
    xmin, xmax = top.get_xlim()
    ymin, ymax = top.get_ylim()
    assert xmin <= -3.0 and xmax >= 3.0 and ymin <= -2.5 and ymax >= 2.5
    # Joint trajectories and end-effector height.
    q_legend = ax_q.get_legend()
    assert q_legend is not None
    assert [tx.get_text() for tx in q_legend.get_texts()] == names
    assert len(ax_q.get_lines()) == len(names)
    np.testing.assert_allclose(np.asarray(ax_q.get_lines()[3].get_ydata(), float), q[:, 3])
    np.testing.assert_allclose(np.asarray(ax_z.get_lines()[0].get_ydata(), float), ee[:, 2])
    assert ax_z.get_xlabel() == "t (s)"
    assert fig.get_suptitle() == "panels"


def test_plot_plan_fixed_base(tmp_path: Path) -> None:
    obstacles = make_obstacles(tmp_path)[:3]
    names = [f"panda_joint{i}" for i in range(1, 8)]
    t, q, _, ee = make_trajectory(len(names), k=25)
    out = tmp_path / "fixed.png"
    plot = PlanPlot(obstacles=obstacles, t=t, q=q, joint_names=names, base_xy=None, ee_xyz=ee)
    plot_plan(out, plot)
    check_png(out)
    fig = plan_figure(plot)
    legend = fig.axes[0].get_legend()
    assert legend is not None
    labels = {tx.get_text() for tx in legend.get_texts()}
    assert "base path" not in labels and "start (base)" not in labels
    assert {"start (EE)", "goal (EE)", "end-effector path (x-y)"} <= labels


def test_single_sample_and_no_obstacles(tmp_path: Path) -> None:
    out = tmp_path / "one.png"
    plot = PlanPlot(
        obstacles=[],
        t=np.zeros(1),
        q=np.zeros((1, 2)),
        joint_names=["a", "b"],
        base_xy=np.zeros((1, 2)),
        ee_xyz=np.array([[0.3, 0.0, 0.5]]),
        bounds=((-1, 1), (-1, 1)),
    )
    plot_plan(out, plot)
    assert out.is_file()
    assert matplotlib.image.imread(out).shape[:2] == PNG_SHAPE


def test_missing_mesh_warns(tmp_path: Path) -> None:
    ob = Obstacle("ghost", "mesh", np.zeros(3), IDENTITY, mesh_file=tmp_path / "missing.stl")
    t, q, base_xy, ee = make_trajectory(2, k=10)
    out = tmp_path / "ghost.png"
    with pytest.warns(UserWarning, match="ghost"):
        plot_plan(
            out,
            PlanPlot(obstacles=[ob], t=t, q=q, joint_names=["a", "b"], base_xy=base_xy, ee_xyz=ee),
        )
    assert out.is_file()


def test_bad_shapes(tmp_path: Path) -> None:
    t, q, base_xy, ee = make_trajectory(3, k=10)
    kw = {
        "obstacles": [],
        "t": t,
        "q": q,
        "joint_names": ["a", "b", "c"],
        "base_xy": base_xy,
        "ee_xyz": ee,
    }
    for bad, match in (
        ({"joint_names": ["a", "b"]}, "joint names"),
        ({"q": q[:-1]}, "samples"),
        ({"ee_xyz": ee[:, :2]}, "ee_xyz"),
        ({"base_xy": ee}, "base_xy"),
        ({"t": np.zeros(0), "q": np.zeros((0, 3)), "ee_xyz": np.zeros((0, 3))}, "empty"),
    ):
        with pytest.raises(ValueError, match=match):
            PlanPlot(**{**kw, **bad})  # type: ignore[arg-type]


def test_does_not_import_pyplot(tmp_path: Path) -> None:
    code = (
        "import sys, numpy as np\n"
        "from hocil_plan.plotting import PlanPlot, plot_plan\n"
        f"plot_plan({str(tmp_path / 'p.png')!r}, PlanPlot(obstacles=[], t=np.arange(3.0),"
        " q=np.zeros((3, 1)), joint_names=['a'], base_xy=None, ee_xyz=np.ones((3, 3))))\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    assert (tmp_path / "p.png").is_file()
