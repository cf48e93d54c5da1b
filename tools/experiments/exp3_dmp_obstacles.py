"""Experiment 3 (thesis Figs. 3.11-3.13): enhanced DMP with obstacle coupling, 2-D and 3-D.

The enhanced DMP (Eq. 3.23) is learned from one demonstration and rolled out
with the steering-angle coupling term (Eqs. 3.27-3.35) for obstacles put *on*
the reproduced path, as the thesis does ("we randomly put several obstacles on
the trajectory after the demonstration"):

* ``2d_single`` (Fig. 3.11), ``3d_single`` (Fig. 3.12): one obstacle at
  mid-path;
* ``2d_multiple`` (Fig. 3.13, the "complex scenario"), ``3d_multiple``:
  three obstacles at 30, 50 and 70 % of the path;
* ``2d_multiple_new_goal``: three obstacles on the path to a changed goal
  (goal adaptation and avoidance together, Sec. 3.2.2);
* ``random``: ``--trials`` seeded sets of 1-4 obstacles on the path, per
  dimension, summarised.

Obstacles are points for the coupling term (as in the thesis) and drawn with
radius ``--radius`` for the clearance report. Reported per scene: the minimum
distance to the obstacle centres with and without the coupling term, the
clearance to the obstacle surfaces, the largest deviation from the uncoupled
path, the goal error after 4 tau, the path length relative to the uncoupled
path, the peak acceleration and the roll-out time.

Two variants of the coupling are run:

* ``thesis``: Eq. (3.34) as printed, ``mu = 1000`` 1/s, ``alpha = 20/pi``
  1/rad (the thesis gives no values; these are the classic steering-law
  constants of Hoffmann et al., 2009, which Eq. 3.28 follows);
* ``local``: the same with each obstacle's term scaled by
  ``exp(-distance / 0.1 m)`` and ``mu = 3000`` 1/s (``distance_scale`` of
  :class:`hocil_learn.dmp.ObstacleCoupling`, an extension): the printed term
  depends only on the bearing angle, so obstacles steer the motion from far
  away and the detours are large.

Writes ``obstacles_2d.png``, ``obstacles_3d.png``, ``metrics.json``.

Reproduce::

    python tools/experiments/exp3_dmp_obstacles.py --out out/exp3 --seed 0
"""

from __future__ import annotations

import argparse
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _common import experiment_parser, finish, output_folder, path_length, save_figure

from hocil_control.plotting import sphere_mesh
from hocil_learn.demos import Demonstration, demos_from_trajectory
from hocil_learn.dmp import EnhancedDMP, ObstacleCoupling, min_clearance


def demonstration(d: int, rng: np.random.Generator) -> Demonstration:
    """A 2 s stroke of about 1 m with a hump (and a rise in z for d = 3)."""
    t = np.linspace(0.0, 2.0, 1000)
    mj = 10 * (t / 2) ** 3 - 15 * (t / 2) ** 4 + 6 * (t / 2) ** 5
    cols = [mj, 0.1 * mj + 0.35 * np.sin(np.pi * mj) ** 2]
    if d == 3:
        cols.append(0.4 * mj + 0.15 * np.sin(2 * np.pi * mj))
    (demo,) = demos_from_trajectory(
        t, np.column_stack(cols), 1, 0.002, rng, time_warp=0.0, duration_jitter=0.0
    )
    return demo


def run_scene(
    model: EnhancedDMP,
    start: np.ndarray,
    goal: np.ndarray,
    fractions: np.ndarray,
    args: argparse.Namespace,
    variant: dict,
) -> dict:
    """Obstacles at ``fractions`` of the uncoupled path; roll out with and without coupling."""
    model.coupling = None
    model.configure(start=start, goal=goal)
    dt = 1e-3
    horizon = 4.0 * model.tau
    free = model.rollout(dt, horizon).x
    moving = round(model.tau / dt)
    centers = free[(fractions * moving).astype(int)]
    coupling = ObstacleCoupling(centers, alpha=args.alpha, radii=args.radius, **variant)
    model.configure(coupling=coupling)
    t0 = time.perf_counter()
    roll = model.rollout(dt, horizon)
    elapsed = time.perf_counter() - t0
    model.coupling = None
    x, xd, xdd = roll.x, roll.xd, roll.xdd
    assert xdd is not None  # a DMP is second order
    free_dist = np.linalg.norm(free[:, None] - centers[None], axis=2).min()
    return {
        "obstacles": centers.tolist(),
        "min_distance_to_centres_mm": (min_clearance(x, coupling) + args.radius) * 1e3,
        "min_distance_without_coupling_mm": float(free_dist * 1e3),
        "clearance_to_surface_mm": min_clearance(x, coupling) * 1e3,
        "max_deviation_from_uncoupled_mm": float(np.linalg.norm(x - free, axis=1).max() * 1e3),
        "collision_free": bool(min_clearance(x, coupling) > 0),
        "goal_error_mm": float(np.linalg.norm(x[-1] - goal) * 1e3),
        "final_speed_mm_s": float(np.linalg.norm(xd[-1]) * 1e3),
        "path_length_ratio": path_length(x) / path_length(free),
        "peak_acceleration_m_s2": float(np.linalg.norm(xdd, axis=1).max()),
        "peak_acceleration_without_coupling_m_s2": float(
            np.linalg.norm(np.gradient(np.gradient(free, dt, axis=0), dt, axis=0), axis=1)[
                5:-5
            ].max()
        ),
        "rollout_time_ms": elapsed * 1e3,
        "rollout_steps": int(x.shape[0] - 1),
        "_x": x,
        "_free": free,
        "_centers": centers,
    }


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp3")
    ap.add_argument("--trials", type=int, default=50, help="random obstacle sets per dimension")
    ap.add_argument("--radius", type=float, default=0.03, help="obstacle radius for reports, m")
    ap.add_argument("--gain", type=float, default=1000.0, help="mu of Eq. 3.28, 1/s (thesis)")
    ap.add_argument("--local-gain", type=float, default=3000.0, help="mu, 1/s (local variant)")
    ap.add_argument("--distance-scale", type=float, default=0.1, help="m (local variant)")
    ap.add_argument("--alpha", type=float, default=20.0 / np.pi, help="alpha of Eq. 3.28")
    args = ap.parse_args(argv)
    out = output_folder(args)
    rng = np.random.default_rng(args.seed)
    models, demos = {}, {}
    for d in (2, 3):
        demos[d] = demonstration(d, rng)
        models[d] = EnhancedDMP().fit(demos[d])

    variants = {
        "thesis": {"gain": args.gain},
        "local": {"gain": args.local_gain, "distance_scale": args.distance_scale},
    }
    three = np.array([0.3, 0.5, 0.7])
    new_goal = demos[2].x[-1] + np.array([0.2, -0.4])
    scenes: dict[str, dict[str, dict]] = {}
    random_summary: dict[str, dict[str, dict]] = {}
    trial_sets = {
        d: [np.sort(rng.uniform(0.2, 0.8, int(rng.integers(1, 5)))) for _ in range(args.trials)]
        for d in (2, 3)
    }
    for vname, variant in variants.items():
        sc: dict[str, dict] = {}
        for d in (2, 3):
            start, goal = demos[d].x[0], demos[d].x[-1]
            sc[f"{d}d_single"] = run_scene(models[d], start, goal, np.array([0.5]), args, variant)
            sc[f"{d}d_multiple"] = run_scene(models[d], start, goal, three, args, variant)
        sc["2d_multiple_new_goal"] = run_scene(
            models[2], demos[2].x[0], new_goal, three, args, variant
        )
        scenes[vname] = sc
        random_summary[vname] = {}
        for d in (2, 3):
            rows = [
                run_scene(models[d], demos[d].x[0], demos[d].x[-1], fractions, args, variant)
                for fractions in trial_sets[d]
            ]
            centres = np.array([r["min_distance_to_centres_mm"] for r in rows])
            deviation = np.array([r["max_deviation_from_uncoupled_mm"] for r in rows])
            random_summary[vname][f"{d}d"] = {
                "trials": args.trials,
                "obstacles_per_trial": "1-4 on the path at 20-80 %",
                "min_distance_to_centres_mm": {
                    "min": float(centres.min()),
                    "median": float(np.median(centres)),
                },
                "min_distance_without_coupling_mm_max": float(
                    max(r["min_distance_without_coupling_mm"] for r in rows)
                ),
                "collision_free_fraction": float(np.mean([r["collision_free"] for r in rows])),
                "max_deviation_from_uncoupled_mm_median": float(np.median(deviation)),
                "goal_error_mm_max": float(max(r["goal_error_mm"] for r in rows)),
                "path_length_ratio_max": float(max(r["path_length_ratio"] for r in rows)),
                "rollout_time_ms_median": float(np.median([r["rollout_time_ms"] for r in rows])),
            }

    metrics = {
        "experiment": "exp3_dmp_obstacles",
        "seed": args.seed,
        "alpha": args.alpha,
        "radius_m": args.radius,
        "variants": variants,
        "scenes": {
            vname: {
                name: {k: v for k, v in s.items() if not k.startswith("_")}
                for name, s in sc.items()
            }
            for vname, sc in scenes.items()
        },
        "random": random_summary,
    }

    names2 = ["2d_single", "2d_multiple", "2d_multiple_new_goal"]
    styles = {"thesis": "tab:blue", "local": "tab:orange"}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, name in zip(axes, names2, strict=True):
        base = scenes["thesis"][name]
        ax.plot(*demos[2].x.T, color="k", lw=2, label="demonstration")
        ax.plot(*base["_free"].T, "--", color="tab:gray", label="without coupling")
        for vname, color in styles.items():
            ax.plot(*scenes[vname][name]["_x"].T, color=color, lw=1.5, label=f"{vname} coupling")
        for c in base["_centers"]:
            ax.add_patch(plt.Circle(c, args.radius, color="tab:red", alpha=0.5))
        clear = ", ".join(f"{v} {scenes[v][name]['clearance_to_surface_mm']:.0f}" for v in styles)
        ax.set_title(f"{name}: clearance {clear} mm", fontsize=10)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="lower right", fontsize=8)
    save_figure(
        fig,
        out / "obstacles_2d.png",
        "Enhanced DMP with obstacle coupling, 2-D (cf. Figs. 3.11, 3.13)",
    )

    fig = plt.figure(figsize=(11, 5))
    for i, name in enumerate(["3d_single", "3d_multiple"]):
        base = scenes["thesis"][name]
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        ax.plot(*demos[3].x.T, color="k", lw=2, label="demonstration")
        ax.plot(*base["_free"].T, "--", color="tab:gray", label="without coupling")
        for vname, color in styles.items():
            ax.plot(*scenes[vname][name]["_x"].T, color=color, lw=1.5, label=f"{vname} coupling")
        for c in base["_centers"]:
            ax.plot_surface(*sphere_mesh(c, args.radius, 20), color="tab:red", alpha=0.5)
        clear = ", ".join(f"{v} {scenes[v][name]['clearance_to_surface_mm']:.0f}" for v in styles)
        ax.set_title(f"{name}: clearance {clear} mm", fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    fig.axes[0].legend(loc="upper left", fontsize=8)
    save_figure(
        fig, out / "obstacles_3d.png", "Enhanced DMP with obstacle coupling, 3-D (cf. Fig. 3.12)"
    )
    finish("exp3_dmp_obstacles.py", args, metrics)
    return 0


if __name__ == "__main__":
    sys.exit(main())
