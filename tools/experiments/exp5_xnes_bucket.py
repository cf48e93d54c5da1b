"""Experiment 5 (thesis Sec. 4.6.2, Figs. 4.5, 4.9-4.10): xNES obstacle (bucket) avoidance.

Clones synthetic reaching demonstrations into a stable 3-D GMM dynamical
system (Eq. 4.43), starts it from an undemonstrated position from which it
cuts through the bucket wall, and improves its parameters Theta (Eqs.
4.9-4.13) with xNES (Algorithm 3) under stability-shaped noise (Eqs.
4.44-4.48) and the cost of Eq. (4.61): ``--iterations`` x ``--rollouts``
(default 200 x 10, as in the thesis). Reports the collision rate of the first
and last iteration, the path length and the cost. Writes ``paths.png``,
``cost.png`` and ``metrics.json``.

Reproduce::

    python tools/experiments/exp5_xnes_bucket.py --out out/exp5 --seed 0
"""

from __future__ import annotations

import sys
import time
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _common import experiment_parser, finish, output_folder, save_figure

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.optimize import Evaluation, Generation, optimize
from hocil_learn.policy import DSPolicy
from hocil_learn.tasks import BucketTask
from hocil_learn.xnes import XNES


def run(
    seed: int, iterations: int, rollouts: int, sigma0: float, components: int
) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    task = BucketTask()
    ds = GMMDynamicalSystem(components, stable=True, rng=rng).fit(task.demos(rng))
    ds.check_stability(raise_on_failure=True)
    policy = DSPolicy(ds)
    shaper = policy.stability_shaper()
    theta0 = policy.get_params()
    opt = XNES(theta0, sigma0, np.random.default_rng(seed + 1), popsize=rollouts, shaper=shaper)
    hist: dict[str, list[float]] = {
        k: [] for k in ("best", "mean", "collision_rate", "sigma", "goal", "acc", "vel", "ctrl")
    }
    first = last = Evaluation(np.empty(0))
    all_stable = True

    def record(gen: Generation) -> None:
        nonlocal first, last, all_stable
        c = gen.evaluation.terms
        all_stable &= all(shaper.is_stable(x) for x in gen.candidates)
        all_stable &= shaper.is_stable(opt.mean)
        for key, val in (
            ("best", c.total.min()),
            ("mean", c.total.mean()),
            ("collision_rate", c.collided.mean()),
            ("sigma", opt.sigma),
            ("goal", c.goal.mean()),
            ("acc", c.acceleration.mean()),
            ("vel", c.velocity.mean()),
            ("ctrl", c.control.mean()),
        ):
            hist[key].append(float(val))
        if gen.iteration == 0:
            first = gen.evaluation
        last = gen.evaluation

    t0 = time.perf_counter()
    result = optimize(policy, opt, task.objective(), n_iterations=iterations, callback=record)
    elapsed = time.perf_counter() - t0
    final = task.rollout(policy, result.params[None])
    fc = task.cost(final)
    demo_start_roll = task.rollout(policy, theta0[None])
    return {
        "task": task,
        "ds": ds,
        "hist": hist,
        "first_paths": first.rollout.x,
        "last_paths": last.rollout.x,
        "final_path": final.x[:, 0],
        "initial_path": demo_start_roll.x[:, 0],
        "metrics": {
            "seed": seed,
            "iterations": iterations,
            "rollouts": rollouts,
            "sigma0": sigma0,
            "n_params": policy.n_params,
            "learning_time_s": elapsed,
            "collision_rate_first_iteration": float(first.terms.collided.mean()),
            "collision_rate_last_iteration": float(last.terms.collided.mean()),
            "initial_policy_collides": bool(task.cost(demo_start_roll).collided[0]),
            "final_mean_collides": bool(fc.collided[0]),
            "final_mean_goal_error_m": float(np.linalg.norm(final.x[-1, 0] - task.goal)),
            "final_mean_path_length_m": float(fc.path_length[0]),
            "path_length_last_iteration_mean_m": float(last.terms.path_length.mean()),
            "straight_line_m": float(np.linalg.norm(task.goal - task.start)),
            "cost_first_iteration_mean": hist["mean"][0],
            "cost_last_iteration_mean": hist["mean"][-1],
            "cost_final_mean_policy": float(fc.total[0]),
            "all_samples_and_means_satisfy_eq_4_40": bool(all_stable),
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp5")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--rollouts", type=int, default=10)
    ap.add_argument("--sigma0", type=float, default=0.3)
    ap.add_argument("--components", type=int, default=4)
    args = ap.parse_args(argv)
    out = output_folder(args)
    res = run(args.seed, args.iterations, args.rollouts, args.sigma0, args.components)
    task: BucketTask = res["task"]  # type: ignore[assignment]
    fig = plt.figure(figsize=(12, 5))
    for i, (key, title) in enumerate(
        (("first_paths", "first iteration"), ("last_paths", "last iteration"))
    ):
        ax = fig.add_subplot(1, 2, i + 1)
        P = res[key]
        for j in range(P.shape[1]):
            ax.plot(P[:, j, 0], P[:, j, 2], color="tab:gray", lw=0.7)
        ax.plot(
            res["final_path"][:, 0], res["final_path"][:, 2], "tab:blue", lw=2, label="final mean"
        )
        ax.plot(
            res["initial_path"][:, 0],
            res["initial_path"][:, 2],
            "tab:red",
            lw=1.5,
            ls="--",
            label="cloned DS",
        )
        cx, R, w, h = task.center[0], task.radius, task.wall, task.height
        for sgn in (-1, 1):
            ax.add_patch(plt.Rectangle((cx + sgn * R - (w if sgn < 0 else 0), 0), w, h, color="k"))
        ax.plot(*task.goal[[0, 2]], "g*", ms=14)
        ax.set_title(f"{title} (x-z side view)")
        ax.set_aspect("equal")
        ax.legend(loc="upper right")
    save_figure(fig, out / "paths.png")
    h = res["hist"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    axes[0].semilogy(h["mean"], label="mean cost")
    axes[0].semilogy(h["best"], label="best cost")
    axes[0].legend()
    axes[0].set_xlabel("iteration")
    axes[1].plot(h["collision_rate"])
    axes[1].set_title("collision rate")
    axes[2].plot(h["sigma"])
    axes[2].set_title("sigma (Fig. 4.10a)")
    save_figure(fig, out / "cost.png")
    finish("exp5_xnes_bucket.py", args, res["metrics"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
