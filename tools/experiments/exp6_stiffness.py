"""Experiment 6 (thesis Sec. 4.6.3, Figs. 4.11-4.14): stiffness learning with via-points.

A stable planar GMM dynamical system (Eq. 4.43) is cloned from synthetic
demonstrations in the Panda's horizontal plane. Its policy gets two
stiffness rows (Eqs. 4.52-4.59, one per axis), and xNES (Algorithm 3, with
the DS rows' noise shaped by Eqs. 4.44-4.48) learns the motion and the
stiffness under the force field F_ext = [0, 8] N so that the robot passes 4
via-points offset 15 mm from the demonstrated path, with the cost of
Eq. (4.62). Learning has two stages, each generation's 10 roll-outs
evaluated as one batch:

1. ``--iterations`` (default 200) generations on the point-mass plant
   (:class:`hocil_learn.stiffness.PointMassPlant`: the closed loop of the
   impedance controller for an operational-space inertia ``m I``, m = the
   Panda's at the task's start, integrated at the simulation's 1 ms with the
   reference held per sample): about 10 s;
2. ``--mujoco-iterations`` (default 40) generations on the Panda in MuJoCo
   under the variable impedance controller (Eqs. 4.49-4.51,
   :class:`hocil.plants.PandaPlant`: one MjModel, one copy of a
   state prepared at the task's start per roll-out, 10 roll-outs stepped in
   lock step), continuing the same xNES distribution: about 0.7 s per
   generation.

The point-mass stage alone does not transfer: its policy passes the
via-points within 0.2-2.1 mm on the point-mass plant but misses them by up
to 8.6 mm on the Panda (seed 0; 3.5 mm for seed 1), because with
stiffnesses of 100-600 N/m a force error of 0.5 N moves the TCP by
millimetres, and the arm's dynamics (the variation of its inertia along the
path, the coupling with the orientation and null-space control) are not in
the model. The MuJoCo stage corrects that residual on the real plant.
Measured (loaded 2-core machine), via-point errors on the Panda in mm:

======  =====================  =====================  ======================
seed    initial policy         after the plant stage  final (+ 40 on MuJoCo)
======  =====================  =====================  ======================
0       8.5, 1.1, 1.5, 9.6     8.6, 7.2, 6.1, 3.6     2.1, 0.9, 1.2, 0.3
1       8.6, 0.6, 1.2, 9.8     3.5, 2.7, 1.8, 3.5     2.5, 1.2, 1.3, 1.6
======  =====================  =====================  ======================

(Eq. 4.62 cost on the Panda 205 -> 42 for seed 0, 209 -> 44 for seed 1;
8-9 s on the point-mass plant plus 29-33 s on MuJoCo.) Learning on the
Panda only, ``--iterations 0 --mujoco-iterations 200``, took 171 s and
ended at 1.0, 2.8, 1.2, 1.0 mm (cost 63, seed 0). The learned K_p,y rises
to 610-710 N/m as the motion enters the field and falls to k_min = 100 N/m
before the goal (``stiffness.png``).

Writes ``paths.png``, ``stiffness.png``, ``cost.png`` and ``metrics.json``.

Reproduce::

    python tools/experiments/exp6_stiffness.py --out out/exp6 --seed 0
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
from hocil_learn.optimize import Generation, Objective, optimize
from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PlantRollout, PointMassPlant, StiffnessFilter
from hocil_learn.tasks import ViaPointTask
from hocil_learn.xnes import XNES

_HIST_KEYS = ("mean", "best", "via", "goal", "acc", "stiff", "ctrl", "sigma")


def _learn(
    opt: XNES, policy: DSPolicy, objective: Objective, iterations: int, hist: dict[str, list[float]]
) -> float:
    """Run ``iterations`` xNES generations of ``objective``; returns the wall time, s."""
    if iterations == 0:
        return 0.0

    def record(gen: Generation) -> None:
        c = gen.evaluation.terms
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

    t0 = time.perf_counter()
    optimize(policy, opt, objective, n_iterations=iterations, callback=record)
    return time.perf_counter() - t0


def _evaluate(
    plant: Any, policy: DSPolicy, task: ViaPointTask, via: np.ndarray, theta: np.ndarray
) -> tuple[PlantRollout, dict[str, Any]]:
    """One roll-out of ``theta``: via-point and goal errors (mm) and the cost."""
    evaluation = task.objective(plant, via)(policy, theta[None])
    roll, c = evaluation.rollout, evaluation.terms
    return roll, {
        "via_errors_mm": c.via_errors[0].tolist(),
        "via_error_max_mm": float(c.via_errors[0].max()),
        "goal_error_mm": float(np.linalg.norm(roll.x[-1, 0] - task.goal) * 1e3),
        "cost": float(c.total[0]),
    }


def _stiffness_profile(K: np.ndarray, x_d: np.ndarray, task: ViaPointTask) -> dict[str, Any]:
    """Summary of the K_p profile (T, 2) along the desired path x_d (T, 2)."""
    Ky = K[:, 1]
    i_max = int(np.argmax(Ky))
    out: dict[str, Any] = {
        "stiffness_y_start_N_per_m": float(Ky[0]),
        "stiffness_y_max_N_per_m": float(Ky[i_max]),
        "stiffness_y_max_time_s": float(i_max * task.dt),
        "stiffness_y_end_N_per_m": float(Ky[-1]),
        "stiffness_x_start_max_end": [float(K[0, 0]), float(K[:, 0].max()), float(K[-1, 0])],
    }
    if task.field_band is not None:
        inside = (x_d[:, 1] >= task.field_band[0]) & (x_d[:, 1] <= task.field_band[1])
        near_goal = np.linalg.norm(x_d - task.goal, axis=1) < 0.03
        out["stiffness_y_mean_in_field_N_per_m"] = (
            float(Ky[inside].mean()) if inside.any() else None
        )
        out["stiffness_y_mean_within_30mm_of_goal_N_per_m"] = (
            float(Ky[near_goal].mean()) if near_goal.any() else None
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = experiment_parser(__doc__, "out/exp6")
    ap.add_argument("--iterations", type=int, default=200, help="point-mass plant generations")
    ap.add_argument("--mujoco-iterations", type=int, default=40, help="then generations on MuJoCo")
    ap.add_argument("--rollouts", type=int, default=10)
    ap.add_argument("--sigma0", type=float, default=0.3)
    ap.add_argument("--k0", type=float, default=200.0, help="initial stiffness, N/m")
    ap.add_argument("--ds-scale", type=float, default=0.2, help="DS rows' exploration / sigma0")
    ap.add_argument("--components", type=int, default=4)
    ap.add_argument("--no-mujoco", action="store_true", help="point-mass plant only (no Panda)")
    ap.add_argument("--uniform-field", action="store_true", help="F_ext everywhere, not in a band")
    args = ap.parse_args(argv)
    if args.iterations < 0 or args.mujoco_iterations < 0:
        ap.error("iteration counts must be >= 0")
    out = output_folder(args)
    rng = np.random.default_rng(args.seed)
    task = ViaPointTask(field_band=None) if args.uniform_field else ViaPointTask()
    ds = GMMDynamicalSystem(args.components, stable=True, rng=rng).fit(task.demos(rng))
    ds.check_stability(raise_on_failure=True)
    ds.configure(start=task.start)
    nominal = ds.rollout(task.dt, task.duration, tol=1e-4).x
    via = task.via_points(nominal)
    policy = DSPolicy(ds, n_extra=2, extra_init=args.k0)
    stiffness_filter = StiffnessFilter(k_min=100.0)

    panda = None
    mass = 1.0
    timestep = None
    if not args.no_mujoco:
        from hocil.plants import PandaPlant
        from hocil_control.impedance import (
            ImpedanceGains,
            PandaImpedanceSim,
            operational_space_mass,
        )

        probe = PandaImpedanceSim()
        mass = operational_space_mass(probe)
        timestep = probe.timestep
        # Same K_D = 2 sqrt(m K_p) (Eq. 4.50 with the effective mass) on both plants.
        sim = PandaImpedanceSim(gains=ImpedanceGains(damping_mass=mass))
        panda = PandaPlant(sim, force=task.force_field, stiffness_filter=stiffness_filter)
    plant = PointMassPlant(
        mass=mass, force=task.force_field, stiffness_filter=stiffness_filter, timestep=timestep
    )

    # Per-parameter exploration scales: DS rows in 1/s and m/s, stiffness rows in N/m per m and N/m.
    lam, off = policy.unpack(np.full(policy.n_params, args.ds_scale))
    lam[:, 2:] = 1000.0
    off[:, 2:] = 300.0
    opt = XNES(
        policy.get_params(),
        args.sigma0,
        np.random.default_rng(args.seed + 1),
        B0=np.diag(policy.pack(lam, off)),
        popsize=args.rollouts,
        shaper=policy.stability_shaper(),
    )
    theta0 = policy.get_params()
    hist: dict[str, list[float]] = {k: [] for k in _HIST_KEYS}
    learn_plant_s = _learn(opt, policy, task.objective(plant, via), args.iterations, hist)
    theta_plant = opt.mean.copy()
    learn_mujoco_s = 0.0
    n_mujoco = 0
    if panda is not None and args.mujoco_iterations > 0:
        n_mujoco = args.mujoco_iterations
        learn_mujoco_s = _learn(opt, policy, task.objective(panda, via), n_mujoco, hist)
    theta_final = opt.mean.copy()

    results: dict[str, dict[str, Any]] = {}
    rolls: dict[str, dict[str, PlantRollout]] = {}
    for name, th in (
        ("initial", theta0),
        ("after_plant_stage", theta_plant),
        ("final", theta_final),
    ):
        rolls[name] = {}
        entry: dict[str, Any] = {}
        roll, e = _evaluate(plant, policy, task, via, th)
        rolls[name]["plant"] = roll
        entry.update({f"plant_{k}": v for k, v in e.items()})
        if panda is not None:
            roll, e = _evaluate(panda, policy, task, via, th)
            rolls[name]["mujoco"] = roll
            run = panda.runs_[0]
            entry.update({f"mujoco_{k}": v for k, v in e.items()})
            entry["mujoco_stable"] = run.stable
            entry["mujoco_max_orientation_error_rad"] = run.max_orientation_error
        results[name] = entry
    final_roll = rolls["final"]["plant"]
    metrics: dict[str, Any] = {
        "seed": args.seed,
        "iterations_point_mass": args.iterations,
        "iterations_mujoco": n_mujoco,
        "rollouts": args.rollouts,
        "sigma0": args.sigma0,
        "plant_mass_kg": mass,
        "plant_timestep_s": timestep,
        "learning_time_point_mass_s": learn_plant_s,
        "learning_time_mujoco_s": learn_mujoco_s,
        "mujoco_seconds_per_iteration": learn_mujoco_s / n_mujoco if n_mujoco else None,
        "n_params": policy.n_params,
        "via_points_m": via.tolist(),
        "goal_m": task.goal.tolist(),
        "force_N": task.force.tolist(),
        "field_band_y_m": None if task.field_band is None else list(task.field_band),
        "cost_first_iteration_mean": hist["mean"][0] if hist["mean"] else None,
        "cost_last_iteration_mean": hist["mean"][-1] if hist["mean"] else None,
        "final_policy_satisfies_eq_4_40": policy.stability_shaper().is_stable(theta_final),
        **_stiffness_profile(final_roll.K_p[:, 0], final_roll.x_d[:, 0], task),
    }
    for name, entry in results.items():
        for key, val in entry.items():
            metrics[f"{name}_{key}"] = val

    fig, ax = plt.subplots(figsize=(7, 6))
    for _, x in task.demos(np.random.default_rng(args.seed)):
        ax.plot(x[:, 0], x[:, 1], color="0.7", lw=1)
    for name, col in (("initial", "tab:red"), ("final", "tab:blue")):
        for plant_name, ls, label in (
            ("plant", "-", "point-mass plant"),
            ("mujoco", "--", "Panda, MuJoCo"),
        ):
            if plant_name in rolls[name]:
                x = rolls[name][plant_name].x[:, 0]
                ax.plot(x[:, 0], x[:, 1], color=col, ls=ls, label=f"{name} ({label})")
    ax.plot(via[:, 0], via[:, 1], "ko", label="via-points")
    ax.plot(*task.goal, "g*", ms=14)
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("F_ext = [0, 8] N")
    fig.savefig(out / "paths.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    K = final_roll.K_p[:, 0]
    ax.plot(final_roll.t, K[:, 0], label="K_p,x")
    ax.plot(final_roll.t, K[:, 1], label="K_p,y (against the field)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("N/m")
    ax.legend()
    fig.savefig(out / "stiffness.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    for key in ("mean", "via", "goal", "acc", "stiff", "ctrl"):
        ax.semilogy(np.maximum(hist[key], 1e-12), label=key)
    if n_mujoco:
        ax.axvline(args.iterations - 0.5, color="k", ls=":", label="MuJoCo stage")
    ax.legend()
    ax.set_xlabel("iteration")
    fig.savefig(out / "cost.png", dpi=120)
    plt.close(fig)
    finish("exp6_stiffness.py", args, metrics)
    return 0


if __name__ == "__main__":
    sys.exit(main())
