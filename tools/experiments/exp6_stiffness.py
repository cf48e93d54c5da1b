"""Experiment 6 (thesis Sec. 4.6.3, Figs. 4.11-4.14): stiffness learning with via-points.

A stable planar GMM dynamical system (Eq. 4.43) is cloned from synthetic
demonstrations in the Panda's horizontal plane. Its policy gets two
stiffness rows (Eqs. 4.52-4.59, one per axis), and xNES (Algorithm 3, with
the DS rows' noise shaped by Eqs. 4.44-4.48) learns the motion and the
stiffness under the force field F_ext = [0, 8] N so that the robot passes 4
via-points offset 15 mm from the demonstrated path, with the cost of
Eq. (4.62). Learning runs on the batched Cartesian point-mass plant
(:class:`hocil_learn.stiffness.PointMassPlant`, mass = the Panda's
operational-space mass at the start); the initial and final policies are then
executed on the Panda in MuJoCo under the variable impedance controller
(Eqs. 4.49-4.51, :mod:`hocil_learn.impedance`). Writes ``paths.png``,
``stiffness.png``, ``cost.png`` and ``metrics.json``.

Reproduce::

    python tools/experiments/exp6_stiffness.py --out out/exp6 --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.impedance import ImpedanceGains, PandaImpedanceSim
from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PointMassPlant, StiffnessFilter, stiffness_cost
from hocil_learn.tasks import ViaPointTask, min_jerk_demos
from hocil_learn.xnes import XNES


def _mujoco_run(sim: PandaImpedanceSim, task: ViaPointTask, roll_xd, roll_vd, roll_K, dt):
    """Move the TCP to the task start (stiff, 1.5 s), then track the learned reference."""
    sim.reset()
    x0 = sim.tcp_position()[:2]
    ((_, ramp),) = min_jerk_demos(x0[None], task.start, 1.5, 151, np.random.default_rng(0))
    vramp = np.gradient(ramp, dt, axis=0)
    sim.track(ramp, vramp, np.full_like(ramp, 1500.0), dt, force=task.force_field)
    settle = np.repeat(task.start[None], 50, axis=0)
    sim.track(
        settle, np.zeros_like(settle), np.repeat(roll_K[:1], 50, axis=0), dt, force=task.force_field
    )
    return sim.track(roll_xd, roll_vd, roll_K, dt, force=task.force_field)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/exp6")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--rollouts", type=int, default=10)
    ap.add_argument("--sigma0", type=float, default=0.3)
    ap.add_argument("--k0", type=float, default=200.0, help="initial stiffness, N/m")
    ap.add_argument(
        "--ds-scale",
        type=float,
        default=0.2,
        help="exploration scale of the DS rows relative to sigma0",
    )
    ap.add_argument("--components", type=int, default=4)
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument(
        "--uniform-field", action="store_true", help="apply F_ext everywhere (default: a band of y)"
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    task = ViaPointTask(field_band=None) if args.uniform_field else ViaPointTask()
    ds = GMMDynamicalSystem(args.components, stable=True, rng=rng).fit(task.demos(rng))
    ds.check_stability(raise_on_failure=True)
    ds.configure(start=task.start)
    n_steps = round(task.duration / task.dt)
    nominal = ds.rollout(dt=task.dt, max_duration=task.duration, tol=1e-4)[1]
    via = task.via_points(nominal)
    policy = DSPolicy(ds, n_extra=2, extra_init=args.k0)

    sim = None
    mass = 1.0
    if not args.no_mujoco:
        import mujoco

        sim = PandaImpedanceSim()
        J = np.zeros((3, sim.model.nv))
        mujoco.mj_jacSite(sim.model, sim.data, J, None, sim.site)
        M = np.zeros((sim.model.nv, sim.model.nv))
        mujoco.mj_fullM(sim.model, sim.data, M)
        Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
        mass = float(np.mean(np.diag(Lam)[:2]))
        # Same K_D = 2 sqrt(m K_p) (Eq. 4.50 with the effective mass) on both plants.
        sim = PandaImpedanceSim(gains=ImpedanceGains(damping_mass=mass))
    plant = PointMassPlant(
        mass=mass, force=task.force_field, stiffness_filter=StiffnessFilter(k_min=100.0)
    )

    # Per-parameter exploration scales: DS rows in 1/s and m/s, stiffness rows in N/m per m and N/m.
    lam, off = policy.unpack(np.full(policy.n_params, args.ds_scale))
    lam[:, 2:] = 1000.0
    off[:, 2:] = 300.0
    scales = policy.pack(lam, off)
    opt = XNES(
        policy.get_params(),
        args.sigma0,
        np.random.default_rng(args.seed + 1),
        B0=np.diag(scales),
        popsize=args.rollouts,
        shaper=policy.stability_shaper(),
    )
    hist: dict[str, list[float]] = {
        k: [] for k in ("mean", "best", "via", "goal", "acc", "stiff", "ctrl", "sigma")
    }
    t0 = time.perf_counter()
    for _ in range(args.iterations):
        X, S = opt.ask()
        roll = plant.rollout(policy, X, task.start, task.dt, n_steps)
        c = stiffness_cost(roll, task.goal, via)
        opt.tell(S, c.total)
        for key, val in (
            ("mean", c.total.mean()),
            ("best", c.total.min()),
            ("via", c.via.mean()),
            ("goal", c.goal.mean()),
            ("acc", c.acceleration.mean()),
            ("stiff", c.stiffness.mean()),
            ("ctrl", c.control.mean()),
            ("sigma", opt.sigma),
        ):
            hist[key].append(float(val))
    learn_s = time.perf_counter() - t0

    theta0 = policy.get_params()
    results = {}
    for name, th in (("initial", theta0), ("final", opt.mean)):
        roll = plant.rollout(policy, th[None], task.start, task.dt, n_steps)
        c = stiffness_cost(roll, task.goal, via)
        entry = {
            "roll": roll,
            "plant_via_errors_mm": c.via_errors[0].tolist(),
            "plant_goal_error_mm": float(np.linalg.norm(roll.x[-1, 0] - task.goal) * 1e3),
            "cost": float(c.total[0]),
        }
        if sim is not None:
            run = _mujoco_run(sim, task, roll.x_d[:, 0], roll.xd_d[:, 0], roll.K_p[:, 0], task.dt)
            xy = run.x[:, :2]
            d = np.linalg.norm(xy[:, None] - via[None], axis=2).min(axis=0)
            entry.update(
                {
                    "mujoco": xy,
                    "mujoco_via_errors_mm": (d * 1e3).tolist(),
                    "mujoco_goal_error_mm": float(np.linalg.norm(xy[-1] - task.goal) * 1e3),
                    "mujoco_stable": run.stable,
                    "mujoco_max_orientation_error_rad": run.max_orientation_error,
                }
            )
        results[name] = entry
    K = results["final"]["roll"].K_p[:, 0]  # (T, 2)
    Ky = K[:, 1]
    i_max = int(np.argmax(Ky))
    metrics = {
        "seed": args.seed,
        "iterations": args.iterations,
        "rollouts": args.rollouts,
        "sigma0": args.sigma0,
        "plant_mass_kg": mass,
        "learning_time_s": learn_s,
        "n_params": policy.n_params,
        "via_points_m": via.tolist(),
        "goal_m": task.goal.tolist(),
        "force_N": task.force.tolist(),
        "field_band_y_m": None if task.field_band is None else list(task.field_band),
        "cost_first_iteration_mean": hist["mean"][0],
        "cost_last_iteration_mean": hist["mean"][-1],
        "final_policy_satisfies_eq_4_40": policy.stability_shaper().is_stable(opt.mean),
        "stiffness_y_start_N_per_m": float(Ky[0]),
        "stiffness_y_max_N_per_m": float(Ky[i_max]),
        "stiffness_y_max_time_s": float(i_max * task.dt),
        "stiffness_y_end_N_per_m": float(Ky[-1]),
        "stiffness_x_start_max_end": [float(K[0, 0]), float(K[:, 0].max()), float(K[-1, 0])],
    }
    for name, e in results.items():
        for key, val in e.items():
            if key not in ("roll", "mujoco"):
                metrics[f"{name}_{key}"] = val
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))

    fig, ax = plt.subplots(figsize=(7, 6))
    for _, x in task.demos(np.random.default_rng(args.seed)):
        ax.plot(x[:, 0], x[:, 1], color="0.7", lw=1)
    for name, col in (("initial", "tab:red"), ("final", "tab:blue")):
        e = results[name]
        ax.plot(
            e["roll"].x[:, 0, 0],
            e["roll"].x[:, 0, 1],
            color=col,
            label=f"{name} (point-mass plant)",
        )
        if "mujoco" in e:
            ax.plot(
                e["mujoco"][:, 0],
                e["mujoco"][:, 1],
                color=col,
                ls="--",
                label=f"{name} (Panda, MuJoCo)",
            )
    ax.plot(via[:, 0], via[:, 1], "ko", label="via-points")
    ax.plot(*task.goal, "g*", ms=14)
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("F_ext = [0, 8] N")
    fig.savefig(out / "paths.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    t = results["final"]["roll"].t
    ax.plot(t, K[:, 0], label="K_p,x")
    ax.plot(t, K[:, 1], label="K_p,y (against the field)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("N/m")
    ax.legend()
    fig.savefig(out / "stiffness.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    for key in ("mean", "via", "goal", "acc", "stiff", "ctrl"):
        ax.semilogy(np.maximum(hist[key], 1e-12), label=key)
    ax.legend()
    ax.set_xlabel("iteration")
    fig.savefig(out / "cost.png", dpi=120)
    plt.close(fig)
    print(json.dumps(metrics, indent=2))
    print(
        f"reproduce: python tools/experiments/exp6_stiffness.py --out {args.out} --seed {args.seed}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
