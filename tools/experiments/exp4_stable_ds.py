"""Experiment 4 (thesis Fig. 4.6-4.8): a stable GMM dynamical system converges from any start.

Fits the stable dynamical system (Eq. 4.43 under Theorem 3, Eq. 4.40) and the
unconstrained GMR system (Eqs. 4.7-4.8) to a LASA shape, rolls both out from
``--starts`` random initial positions in a box 1.5 times the demonstrations'
extent, then moves the goal (Figs. 4.7-4.8: a translated attractor) and
repeats. Writes ``streamlines.png``, ``new_goal.png`` and ``metrics.json``.

Reproduce::

    python tools/experiments/exp4_stable_ds.py --out out/exp4 --seed 0
"""

from __future__ import annotations

import sys
import time
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _common import experiment_parser, finish, output_folder

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.lasa import load_shape


def _box_starts(X: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    lo, hi = X.min(axis=0), X.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.75 * (hi - lo)
    return mid + rng.uniform(-1.0, 1.0, size=(n, X.shape[1])) * half


def _converge(ds: GMMDynamicalSystem, starts: np.ndarray, tol: float) -> dict[str, Any]:
    roll = ds.rollout_batch(starts, 0.01, 60.0, tol=tol)
    final = np.linalg.norm(roll.x[-1] - ds.goal, axis=1)
    return {
        "x": roll.x,
        "converged": final < tol,
        "final_dist": final,
        "time_to_goal": roll.t[roll.arrival],
    }


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp4")
    ap.add_argument("--shape", default="Sshape")
    ap.add_argument("--components", type=int, default=6)
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--tol", type=float, default=1.0, help="convergence radius, mm")
    args = ap.parse_args(argv)
    out = output_folder(args)
    rng = np.random.default_rng(args.seed)
    shape = load_shape(args.shape)
    X = np.concatenate([d.x for d in shape.demos])
    t0 = time.perf_counter()
    stable = GMMDynamicalSystem(args.components, stable=True, rng=np.random.default_rng(args.seed))
    stable.fit(list(shape.demos))
    fit_s = time.perf_counter() - t0
    plain = GMMDynamicalSystem(args.components, stable=False, rng=np.random.default_rng(args.seed))
    plain.fit(list(shape.demos))
    report = stable.check_stability(raise_on_failure=True)
    starts = _box_starts(X, args.starts, rng)
    res_s = _converge(stable, starts, args.tol)
    res_p = _converge(plain, starts, args.tol)

    new_goal = stable.attractor_ + np.array([-10.0, 8.0])
    stable.configure(goal=new_goal)
    starts2 = _box_starts(X, args.starts, rng)
    res_g = _converge(stable, starts2, args.tol)

    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, ds, res, name in (
        (axes[0], stable, res_s, "stable (Eq. 4.43)"),
        (axes[1], plain, res_p, "GMR (Eqs. 4.7-4.8)"),
    ):
        ds.configure(goal=ds.attractor_)
        lo, hi = X.min(axis=0) - 15, X.max(axis=0) + 15
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 40))
        V = ds.velocity(np.column_stack([gx.ravel(), gy.ravel()]))
        ax.streamplot(
            gx, gy, V[:, 0].reshape(gx.shape), V[:, 1].reshape(gx.shape), color="0.8", density=1.2
        )
        for dm in shape.demos:
            ax.plot(dm.x[:, 0], dm.x[:, 1], "k", lw=1.5)
        xs = res["x"]
        for i in range(xs.shape[1]):
            ax.plot(
                xs[:, i, 0],
                xs[:, i, 1],
                color="tab:red" if not res["converged"][i] else "tab:blue",
                lw=0.6,
            )
        ax.plot(*ds.attractor_, "g*", ms=14)
        ax.set_title(
            f"{args.shape}: {name}, {int(np.sum(res['converged']))}/{len(starts)} converge"
        )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(out / "streamlines.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 5))
    for i in range(res_g["x"].shape[1]):
        ax.plot(res_g["x"][:, i, 0], res_g["x"][:, i, 1], color="tab:blue", lw=0.6)
    ax.plot(*new_goal, "g*", ms=14)
    ax.set_title(f"translated goal: {int(np.sum(res_g['converged']))}/{len(starts2)} converge")
    ax.set_aspect("equal")
    fig.savefig(out / "new_goal.png", dpi=120)
    plt.close(fig)

    metrics = {
        "shape": args.shape,
        "seed": args.seed,
        "n_components": args.components,
        "n_starts": args.starts,
        "tol_mm": args.tol,
        "fit_time_s": fit_s,
        "stability_ok": report.ok,
        "max_sym_eigenvalue": float(report.max_sym_eigenvalues.max()),
        "max_attractor_residual": float(report.attractor_residuals.max()),
        "stable_converged_fraction": float(np.mean(res_s["converged"])),
        "stable_max_final_dist_mm": float(res_s["final_dist"].max()),
        "stable_max_time_to_goal_s": float(res_s["time_to_goal"].max()),
        "gmr_converged_fraction": float(np.mean(res_p["converged"])),
        "gmr_stability_ok": plain.check_stability().ok,
        "new_goal": new_goal.tolist(),
        "new_goal_converged_fraction": float(np.mean(res_g["converged"])),
        "train_mse_stable": stable.fit_info_.mse_final,
        "train_mse_gmr": plain.fit_info_.mse_final,
    }
    finish("exp4_stable_ds.py", args, metrics)
    return 0 if metrics["stable_converged_fraction"] == 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
