"""Benchmark of the RAMIS three-task controllers (thesis Sec. 2.2.4).

Prints three tables, all measured in the same run:

1. **Accuracy** (kinematic simulation at the control period, on path from
   the start): steady-state (t >= settle) max and RMS tool-tip error E_end
   and RCM error ||E_rcm|| for each task and controller; targets
   E_end <= 0.2 mm and ||E_rcm|| <= 0.5 mm; mean manipulability.
2. **Convergence** from random initial configurations near the RCM but off
   the trajectory (tip about 10 mm from the path start, shaft a few mm off
   the incision): time until both errors stay within the targets, VPRNN vs
   gradient RNN (and the reference QP for context); median and max over the
   seeds. The task errors converge at the rate of the feedback gains
   k1 = k2 = 5 /s of Eq. (2.53) for every controller whose solver keeps up,
   so the table also gives the time until the network's own residual stays
   below ``--residual`` (the networks start cold, from ``q_dot = 0``).
3. **Cost**: solver wall time per control period (median, p95), and its
   ratio to the reference solver (daqp on the exact QP) in the same run.

Usage::

    python tools/bench_ramis.py                          # full: both tasks, 7 s, 5 seeds
    python tools/bench_ramis.py --quick                  # 2.5 s runs, 2 seeds
    python tools/bench_ramis.py --tasks sinusoid --controllers reference nullspace

This is a benchmark, not a test: absolute times depend on the machine's
load; compare the ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

from hocil_control.multitask.ramis import place_tool
from hocil_control.scenarios import ramis as scenario


def _row(cells: list[str], widths: list[int]) -> str:
    return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    out = [_row(header, widths), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [_row(r, widths) for r in rows]
    return out


def _random_start(
    env: scenario.RamisSetup, rng: np.random.Generator, tip_offset: float, joint_noise: float
) -> np.ndarray:
    """Tip ``tip_offset`` (m) from the path start in a random direction, then joint noise (rad)."""
    start = env.trajectory.reference(0.0).position
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    placed = place_tool(env.builder, start + tip_offset * direction, env.q_path_start)
    if not placed.success:
        raise RuntimeError("could not place the tool for a random start")
    q = placed.q + joint_noise * rng.standard_normal(placed.q.shape[0])
    return np.clip(q, env.robot.lower, env.robot.upper)


def _settle_time(t: np.ndarray, residual: np.ndarray, bound: float) -> float:
    """First time after which the solver's residual stays <= ``bound``; inf if it never does."""
    above = ~(residual <= bound)  # NaN (no residual) counts as above
    if not above.any():
        return 0.0
    last = int(np.nonzero(above)[0][-1])
    return math.inf if last == t.shape[0] - 1 else float(t[last + 1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(scenario.TASKS), choices=scenario.TASKS)
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=["vprnn", "gradient_rnn", "nullspace", "reference"],
        choices=scenario.CONTROLLERS,
    )
    parser.add_argument(
        "--convergence", nargs="+", default=["vprnn", "gradient_rnn", "reference"],
        choices=scenario.CONTROLLERS, help="controllers of the convergence table",
    )  # fmt: skip
    parser.add_argument("--move-time", type=float, default=6.0, help="s")
    parser.add_argument("--hold-time", type=float, default=1.0, help="s")
    parser.add_argument("--dt", type=float, default=0.001, help="control period, s")
    parser.add_argument("--seeds", type=int, default=5, help="random starts per task")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--tip-offset", type=float, default=0.01, help="random start, m")
    parser.add_argument("--joint-noise", type=float, default=0.003, help="random start, rad")
    parser.add_argument(
        "--residual", type=float, default=1e-6, help="solver residual of the settle column"
    )
    parser.add_argument("--quick", action="store_true", help="2.5 s runs (1.5 s move), 2 seeds")
    args = parser.parse_args(argv)
    if args.quick:
        args.move_time, args.hold_time, args.seeds = 1.5, 1.0, 2
    command = "python tools/bench_ramis.py " + " ".join(argv if argv is not None else sys.argv[1:])
    accuracy_rows: list[list[str]] = []
    cost_rows: list[list[str]] = []
    convergence_rows: list[list[str]] = []
    started = time.perf_counter()
    for task in args.tasks:
        config = scenario.RamisConfig(
            task=task,
            move_time=args.move_time,
            hold_time=args.hold_time,
            dt=args.dt,
            controllers=tuple(args.controllers),
            judged=(),
            plot=False,
        )
        if args.quick:
            # The default sine at 1.5 s would ask for more than the joints' speed.
            config = dataclasses.replace(
                config, sinusoid=scenario.SinusoidTask(amplitude=0.01, length=0.03, cycles=0.5)
            )
        env = scenario.setup(config)
        logs = {}
        for name in args.controllers:
            controller = scenario.make_controller(name, config, env)
            wall = time.perf_counter()
            logs[name] = scenario.simulate(
                controller, env.builder_for(name), env.trajectory, env.q0, config.dt,
                robot=env.robot, collision_every=config.collision_every,
            )  # fmt: skip
            logs[name].wall = time.perf_counter() - wall  # type: ignore[attr-defined]
        reference_median = (
            float(np.nanmedian(logs["reference"].solve_time)) if "reference" in logs else math.nan
        )
        for name, entry in logs.items():
            f = scenario.controller_report(
                entry, config, env.robot.velocity, (env.robot.lower, env.robot.upper)
            )
            ok_ee = f.ee_error_steady_max_m <= 2e-4
            ok_rcm = f.rcm_error_steady_max_m <= 5e-4
            accuracy_rows.append(
                [
                    task,
                    name,
                    f"{1e3 * f.ee_error_steady_max_m:.4f}",
                    f"{1e3 * f.ee_error_steady_rms_m:.4f}",
                    f"{1e3 * f.rcm_error_steady_max_m:.4f}",
                    f"{1e3 * f.rcm_error_steady_rms_m:.4f}",
                    "yes" if ok_ee and ok_rcm else "NO",
                    f"{f.mu_mean:.5f}",
                    f"{f.max_velocity_ratio:.2f}",
                    "yes" if f.limits_ok and not f.scene_collision_samples else "NO",
                ]
            )
            median = float(np.nanmedian(entry.solve_time))
            cost_rows.append(
                [
                    task,
                    name,
                    f"{1e6 * median:.1f}",
                    f"{1e6 * float(np.nanpercentile(entry.solve_time, 95)):.1f}",
                    f"{median / reference_median:.2f}" if reference_median > 0 else "-",
                    f"{float(np.median(entry.iterations)):.0f}",
                    f"{f.residual_median:.2e}",
                    f"{entry.wall:.1f}",  # type: ignore[attr-defined]
                ]
            )
        rng = np.random.default_rng(args.seed)
        starts = [
            _random_start(env, rng, args.tip_offset, args.joint_noise) for _ in range(args.seeds)
        ]
        initial = [env.builder.problem(q, env.trajectory.reference(0.0)) for q in starts]
        e0 = np.array([1e3 * np.linalg.norm(p.tip_error) for p in initial])
        r0 = np.array([1e3 * p.rcm.distance for p in initial])
        for name in args.convergence:
            times = []
            settle = []
            for q0 in starts:
                controller = scenario.make_controller(name, config, env)
                entry = scenario.simulate(
                    controller, env.builder_for(name), env.trajectory, q0, config.dt
                )
                times.append(scenario.convergence_time(entry, 2e-4, 5e-4))
                settle.append(_settle_time(entry.t, entry.residual, args.residual))
            arr = np.array(times)
            converged = np.isfinite(arr)
            settled = np.array(settle)
            convergence_rows.append(
                [
                    task,
                    name,
                    f"{int(converged.sum())}/{arr.size}",
                    f"{np.median(arr[converged]):.3f}" if converged.any() else "-",
                    f"{np.max(arr[converged]):.3f}" if converged.any() else "-",
                    f"{np.median(settled):.3f}" if np.isfinite(settled).all() else "never",
                    f"{np.median(e0):.1f} / {np.median(r0):.2f}",
                ]
            )
    print("Accuracy (kinematic, steady state t >= 1 s; targets E_end <= 0.2 mm, E_rcm <= 0.5 mm)")
    print(
        "\n".join(
            _table(
                ["task", "controller", "E_end max mm", "E_end rms mm", "E_rcm max mm",
                 "E_rcm rms mm", "within", "mu mean", "max |qd|/limit", "limits/scene ok"],
                accuracy_rows,
            )
        )
    )  # fmt: skip
    print()
    print(
        f"Convergence from random starts near the RCM ({args.seeds} seeds from --seed "
        f"{args.seed}): time until E_end <= 0.2 mm and E_rcm <= 0.5 mm for good"
    )
    print(
        "\n".join(
            _table(
                ["task", "controller", "converged", "median s", "max s",
                 f"solver residual <= {args.residual:g}: median s",
                 "median start E_end / E_rcm mm"],
                convergence_rows,
            )
        )
    )  # fmt: skip
    print()
    print("Cost per control period (solver only), ratio to the reference (daqp) in this run")
    print(
        "\n".join(
            _table(
                ["task", "controller", "median us", "p95 us", "ratio", "iterations", "residual",
                 "wall s"],
                cost_rows,
            )
        )
    )  # fmt: skip
    print()
    print(f"command: {command.strip()}   ({time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
