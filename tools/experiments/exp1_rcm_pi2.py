"""Experiment 1 (thesis Sec. 3.1.4, Figs. 3.4-3.7): GMM-GMR DMP through an RCM point, then PI².

Seven synthetic kinesthetic demonstrations insert a tool from different
initial points through the RCM point ``P_RCM = [-0.438, 0.4349, 0.2429]`` m
to a target 6 cm beyond it (the thesis' demonstrations are recordings on a
phantom; ours follow the same geometry: a smooth approach to an entry point
5 cm above the RCM, then a straight insertion along the tool axis through the
RCM, sampled at 1000 points, with time warping and 0.5 mm of smooth noise).

1. A GMM-based DMP (Eq. 3.2, K = 10 components) is fitted to them and
   reproduced from ``--starts`` random initial positions (Fig. 3.4): distance
   of each reproduction to the RCM point and to the target.
2. PI² (Algorithm 2) adapts the DMP's shape parameters to the new RCM point
   ``[-0.345, 0.4342, 0.2521]`` m under the cost of Sec. 3.1.4,
   ``r_t = eta1 |d_x| + eta2 |x_ddot| + eta3 |x - P_RCM^new|`` with
   eta = (1e6, 1e3, 1e10) (the RCM term charged once, at the closest sample;
   see :class:`hocil_learn.pi2.RCMCost`). Reported: the distance to the new
   RCM point before and after learning, the cost history, and the
   reproductions of the adapted DMP from the random starts.

Deviations from the thesis' parameters: ``K_p = 1``, ``K_v = sqrt(2 K_p)``,
``alpha_s = 0.01`` are printed without a time unit and cannot be used as
they are (with ``tau`` = 5 s they give a spring 20 times slower than the
motion and a phase that barely decays); we use ``K_p = 100``, critical
damping and ``s(tau) = 0.01`` in normalised time (see ``hocil_learn.dmp``).

Writes ``demonstrations.png``, ``pi2.png``, ``metrics.json``.

Reproduce::

    python tools/experiments/exp1_rcm_pi2.py --out out/exp1 --seed 0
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
from scipy.interpolate import CubicHermiteSpline

from hocil_learn.demos import Demonstration, demos_from_trajectory, save_demonstrations
from hocil_learn.dmp import GMMDMP
from hocil_learn.optimize import optimize, rollout_objective
from hocil_learn.pi2 import PI2, PI2Config, RCMCost, path_distance

P_RCM = np.array([-0.438, 0.4349, 0.2429])
P_RCM_NEW = np.array([-0.345, 0.4342, 0.2521])
AXIS = np.array([0.0, 0.0, -1.0])  # insertion direction of the tool
ENTRY = P_RCM - 0.05 * AXIS  # 5 cm above the RCM point
TARGET = P_RCM + 0.06 * AXIS  # 6 cm beyond it
START_CENTRE = P_RCM + np.array([0.06, -0.10, 0.18])


def make_demonstrations(rng: np.random.Generator, n: int = 7) -> list[Demonstration]:
    """Insertions from random initial points through the RCM point (1000 samples each)."""
    approach, insertion = 3.0, 2.0  # s
    speed = 1.5 * np.linalg.norm(ENTRY - TARGET) / insertion
    demos = []
    for i in range(n):
        start = START_CENTRE + rng.uniform(-0.04, 0.04, 3)
        # Hermite segments: the second has both tangents along the axis, so it is
        # the straight insertion ENTRY -> TARGET, through the RCM point.
        spline = CubicHermiteSpline(
            [0.0, approach, approach + insertion],
            np.array([start, ENTRY, TARGET]),
            np.array([np.zeros(3), speed * AXIS, np.zeros(3)]),
        )
        t = np.linspace(0.0, approach + insertion, 1000)
        (demo,) = demos_from_trajectory(
            t, spline(t), 1, 0.0005, rng, time_warp=0.05, duration_jitter=0.1
        )
        demo.name = f"insertion demo {i}"
        demo.columns = ("x", "y", "z")
        demos.append(demo)
    return demos


def _reproduce(
    model: GMMDMP, starts: np.ndarray, dt: float, point: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    paths, to_point, to_goal = [], [], []
    for s in starts:
        model.configure(start=s)
        x = model.rollout(dt, 3.0 * model.tau).x
        paths.append(x)
        to_point.append(path_distance(x, point))
        to_goal.append(float(np.linalg.norm(x[-1] - TARGET)))
    model.configure(start=model.start_)
    return paths, np.array(to_point), np.array(to_goal)


def _finish_axes(ax: Any, title: str) -> None:
    """Title, axis labels (m) and legend of a 3-D panel."""
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)


def _stats(values: np.ndarray, scale: float = 1e3) -> dict[str, float]:
    return {
        "mean": float(values.mean() * scale),
        "max": float(values.max() * scale),
        "min": float(values.min() * scale),
    }


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp1")
    ap.add_argument("--components", type=int, default=10)
    ap.add_argument("--starts", type=int, default=20, help="random initial positions")
    ap.add_argument("--iterations", type=int, default=100, help="PI² updates")
    ap.add_argument("--rollouts", type=int, default=10, help="PI² roll-outs per update")
    ap.add_argument("--exploration", type=float, default=10.0, help="PI² sigma, shape units")
    ap.add_argument("--dt", type=float, default=0.01, help="roll-out step, s")
    args = ap.parse_args(argv)
    out = output_folder(args)
    rng = np.random.default_rng(args.seed)

    demos = make_demonstrations(rng)
    save_demonstrations(out / "demonstrations.npz", demos)
    t0 = time.perf_counter()
    model = GMMDMP(n_components=args.components, rng=np.random.default_rng(args.seed + 1))
    model.fit(demos)
    fit_s = time.perf_counter() - t0
    starts = START_CENTRE + rng.uniform(-0.05, 0.05, (args.starts, 3))
    paths, to_rcm, to_goal = _reproduce(model, starts, args.dt, P_RCM)

    # PI² towards the new RCM point, from the mean start.
    dt = args.dt
    horizon = 1.5 * model.tau
    cost = RCMCost(rcm=P_RCM_NEW, start=model.start_, goal=TARGET)
    x_before = model.rollout(dt, 3.0 * model.tau).x
    params_before = model.get_params()
    config = PI2Config(n_rollouts=args.rollouts, exploration_std=args.exploration, decay=0.97)
    t0 = time.perf_counter()
    optimizer = PI2(
        params_before,
        config,
        np.random.default_rng(args.seed + 2),
        activations=model.parameter_activations(dt, horizon),
    )
    result = optimize(
        model,
        optimizer,
        rollout_objective(cost, dt, horizon),
        n_iterations=args.iterations,
        evaluate_mean=True,
    )
    pi2_s = time.perf_counter() - t0
    x_after = model.rollout(dt, 3.0 * model.tau).x
    paths_new, to_new, to_goal_new = _reproduce(model, starts, dt, P_RCM_NEW)

    metrics = {
        "experiment": "exp1_rcm_pi2",
        "seed": args.seed,
        "demonstrations": len(demos),
        "samples_per_demonstration": demos[0].n_samples,
        "demonstration_rcm_distance_mm": _stats(
            np.array([path_distance(d.x, P_RCM) for d in demos])
        ),
        "gmm_components": args.components,
        "gmm_converged": bool(model.gmm_.converged_),
        "gmm_iterations": int(model.gmm_.n_iter_),
        "fit_time_s": fit_s,
        "reproduction": {
            "starts": args.starts,
            "rcm_distance_mm": _stats(to_rcm),
            "goal_error_mm": _stats(to_goal),
        },
        "pi2": {
            "iterations": result.n_iterations,
            "rollouts_per_iteration": args.rollouts,
            "exploration_std": args.exploration,
            "eta": [cost.eta1, cost.eta2, cost.eta3],
            "cost_before": float(result.costs[0]),
            "cost_after": float(result.costs[-1]),
            "time_s": pi2_s,
            "new_rcm_distance_before_mm": path_distance(x_before, P_RCM_NEW) * 1e3,
            "new_rcm_distance_after_mm": path_distance(x_after, P_RCM_NEW) * 1e3,
            "old_rcm_distance_after_mm": path_distance(x_after, P_RCM) * 1e3,
            "goal_error_after_mm": float(np.linalg.norm(x_after[-1] - TARGET) * 1e3),
            "shape_change_rms": float(np.sqrt(np.mean((result.params - params_before) ** 2))),
            "from_random_starts": {
                "new_rcm_distance_mm": _stats(to_new),
                "goal_error_mm": _stats(to_goal_new),
            },
        },
    }

    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for i, d in enumerate(demos):
        ax.plot(*d.x.T, color="k", lw=1.0, label="demonstrations" if i == 0 else None)
    for i, x in enumerate(paths):
        ax.plot(
            *x.T, color="tab:blue", lw=0.6, alpha=0.7, label="reproductions" if i == 0 else None
        )
    ax.scatter(*P_RCM, color="tab:red", s=40, label="RCM")
    ax.scatter(*TARGET, color="tab:green", s=40, label="target")
    _finish_axes(ax, "GMM-GMR DMP from random starts (cf. Fig. 3.4)")
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    ax.plot(*x_before.T, color="tab:blue", label="before PI²")
    for i, x in enumerate(paths_new):
        ax.plot(
            *x.T,
            color="tab:orange",
            lw=0.5,
            alpha=0.5,
            label="after, random starts" if i == 0 else None,
        )
    ax.plot(*x_after.T, color="tab:orange", lw=2.0, label="after PI²")
    ax.scatter(*P_RCM, color="tab:red", s=40, label="old RCM")
    ax.scatter(*P_RCM_NEW, color="tab:purple", s=40, label="new RCM")
    _finish_axes(ax, "PI² adapting to the new RCM point (cf. Figs. 3.6b-3.7)")
    save_figure(fig, out / "demonstrations.png")

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].semilogy(result.costs, label="noise-free parameters")
    ax[0].semilogy(
        np.arange(1, result.n_iterations + 1),
        result.sample_costs.mean(axis=1),
        alpha=0.6,
        label="mean of perturbed roll-outs",
    )
    ax[0].set_xlabel("PI² iteration")
    ax[0].set_ylabel("cost")
    ax[0].legend()
    dist = [
        np.linalg.norm(x_before - P_RCM_NEW, axis=1),
        np.linalg.norm(x_after - P_RCM_NEW, axis=1),
    ]
    tt = np.arange(x_before.shape[0]) * dt
    ax[1].plot(tt, dist[0] * 1e3, label="before")
    ax[1].plot(tt, dist[1] * 1e3, label="after")
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("distance to new RCM [mm]")
    ax[1].set_yscale("log")
    ax[1].legend()
    save_figure(fig, out / "pi2.png")
    finish("exp1_rcm_pi2.py", args, metrics)
    return 0


if __name__ == "__main__":
    sys.exit(main())
