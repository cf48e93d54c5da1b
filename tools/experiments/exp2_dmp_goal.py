"""Experiment 2 (thesis Fig. 3.10): classic against enhanced DMP for a changed goal.

A 2-D demonstration (a smooth stroke with a hump, 2 s, from ``(0, 0)`` to
``(1, 0.1)`` m, plus a little smooth noise) is learned by the classic DMP
(Eqs. 3.17-3.20) and the enhanced DMP (Eqs. 3.21-3.26). Both are rolled out
to the demonstrated goal and to ``--goals`` new goals (a fixed set, as in
Fig. 3.10, plus random ones). For each, reported:

* ``overshoot_mm``: how far the motion passes the new goal along the
  start-goal direction ``e``, ``max(0, max_t (x(t) - g')^T e)`` (the
  overshoot of Fig. 3.10a);
* ``lateral_ratio``: the largest distance of the motion from the start-goal
  line, relative to the demonstration's (how much the shape is stretched);
* ``goal_error_mm`` after 3 tau, ``path_length_ratio`` to the demonstration,
  and ``peak_acceleration_ratio``.

Writes ``goal_adaptation.png`` and ``metrics.json``.

Reproduce::

    python tools/experiments/exp2_dmp_goal.py --out out/exp2 --seed 0
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _common import experiment_parser, finish, output_folder, path_length, save_figure

from hocil.trajectory import minimum_jerk
from hocil_learn.demos import Demonstration, demos_from_trajectory
from hocil_learn.dmp import DMP, EnhancedDMP
from hocil_learn.pi2 import line_distance

#: New goals of the fixed set (m): further, lower (the y displacement changes
#: sign), closer and higher, and back along x.
FIXED_GOALS = np.array([[1.2, 0.3], [1.0, -0.3], [0.6, 0.4], [1.4, -0.1]])


def demonstration(rng: np.random.Generator) -> Demonstration:
    """The demonstrated stroke, 1000 samples over 2 s."""
    t = np.linspace(0.0, 2.0, 1000)
    u = t / 2.0
    mj, _, _ = minimum_jerk(u)
    x = np.column_stack([mj, 0.1 * mj + 0.35 * np.sin(np.pi * mj) ** 2])
    (demo,) = demos_from_trajectory(t, x, 1, 0.002, rng, time_warp=0.0, duration_jitter=0.0)
    return demo


def overshoot(x: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """Distance past the goal along the start-goal direction, m (>= 0)."""
    e = (goal - start) / np.linalg.norm(goal - start)
    return max(0.0, float(np.max((x - goal) @ e)))


def lateral(x: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """Largest distance of a path from the start-goal line, m."""
    return float(line_distance(x, start, goal).max())


def evaluate(model: DMP | EnhancedDMP, demo: Demonstration, goal: np.ndarray) -> dict:
    """Roll out to ``goal`` and measure it against the demonstration."""
    model.configure(start=demo.x[0], goal=goal, tau=demo.duration)
    dt = 1e-3
    roll = model.rollout(dt, 3.0 * demo.duration)
    t, x, xdd = roll.t, roll.x, roll.xdd
    assert xdd is not None  # a DMP is second order
    moving = t <= demo.duration
    times = demo.t - demo.t[0]
    demo_acc = np.gradient(np.gradient(demo.x, times, axis=0), times, axis=0)
    return {
        "goal": goal.tolist(),
        "overshoot_mm": overshoot(x, demo.x[0], goal) * 1e3,
        "lateral_ratio": lateral(x, demo.x[0], goal) / lateral(demo.x, demo.x[0], demo.x[-1]),
        "goal_error_mm": float(np.linalg.norm(x[-1] - goal) * 1e3),
        "path_length_ratio": path_length(x[moving]) / path_length(demo.x),
        "peak_acceleration_ratio": float(
            np.linalg.norm(xdd, axis=1).max() / np.linalg.norm(demo_acc[5:-5], axis=1).max()
        ),
        "_x": x,
    }


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp2")
    ap.add_argument("--goals", type=int, default=20, help="random new goals")
    ap.add_argument("--basis", type=int, default=50)
    args = ap.parse_args(argv)
    out = output_folder(args)
    rng = np.random.default_rng(args.seed)
    demo = demonstration(rng)
    models = {"classic": DMP(n_basis=args.basis), "enhanced": EnhancedDMP(n_basis=args.basis)}
    random_goals = demo.x[-1] + rng.uniform(-0.5, 0.5, (args.goals, 2))
    results: dict[str, dict] = {}
    for name, model in models.items():
        model.fit(demo)
        same = evaluate(model, demo, demo.x[-1])
        fixed = [evaluate(model, demo, g) for g in FIXED_GOALS]
        rand = [evaluate(model, demo, g) for g in random_goals]
        results[name] = {"same": same, "fixed": fixed, "random": rand}

    def summary(rows: list[dict], key: str) -> dict[str, float]:
        values = np.array([r[key] for r in rows])
        return {"mean": float(values.mean()), "max": float(values.max())}

    metrics: dict = {"experiment": "exp2_dmp_goal", "seed": args.seed, "n_basis": args.basis}
    for name, res in results.items():
        metrics[name] = {
            "demonstrated_goal": {k: v for k, v in res["same"].items() if not k.startswith("_")},
            "fixed_goals": [
                {k: v for k, v in r.items() if not k.startswith("_")} for r in res["fixed"]
            ],
            "random_goals": {
                "count": args.goals,
                **{
                    key: summary(res["random"], key)
                    for key in (
                        "overshoot_mm",
                        "lateral_ratio",
                        "goal_error_mm",
                        "path_length_ratio",
                        "peak_acceleration_ratio",
                    )
                },
            },
        }

    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, name in zip(axes, ("classic", "enhanced"), strict=True):
        ax.plot(*demo.x.T, color="k", lw=2.5, label="demonstration")
        for i, r in enumerate(results[name]["fixed"]):
            c = colors[i % len(colors)]
            ax.plot(*r["_x"].T, color=c, lw=1.2)
            ax.plot(*FIXED_GOALS[i], "o", color=c)
        ax.plot(*demo.x[0], "ks")
        mean_overshoot = metrics[name]["random_goals"]["overshoot_mm"]["mean"]
        ax.set_title(f"{name} DMP (mean overshoot {mean_overshoot:.0f} mm, random goals)")
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="lower left")
    title = "Changed goals: original vs enhanced DMP (cf. Fig. 3.10)"
    save_figure(fig, out / "goal_adaptation.png", title=title)
    finish("exp2_dmp_goal.py", args, metrics)
    return 0


if __name__ == "__main__":
    sys.exit(main())
