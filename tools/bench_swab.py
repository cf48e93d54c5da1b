"""Benchmark of the OP-swab controllers (thesis Sec. 2.1.5, Fig. 2.12d, Table 2.1).

Prints, for each controller (measured in the same run):

* **tracking**: the kinematic simulation of the scenario (palate -> left
  tonsil -> right tonsil, minimum jerk): steady-state max tip error
  (target <= 0.2 mm) and max ``||E_occ||`` (target <= 0.5 mm);
* **convergence**: from random initial configurations near the mouth (tip
  errors of about 1–8 mm, OCC errors of about 1–5 mm), regulating to the
  palate target: the time until both errors stay below the tolerance
  (0.02 mm, the level of Fig. 2.12d), median and worst over the seeds, and
  the ratio gradient RNN / VP-ZNN; once with the networks settled on the
  first period before the robot moves (the scenario's default) and once
  cold (network and robot start together, network clock at 0);
* **cost**: solver time per control period (the solver alone, not the
  kinematics), median and p99, and the ratio to the reference solver (daqp).

Usage::

    python tools/bench_swab.py                          # all three controllers, 10 seeds
    python tools/bench_swab.py --seeds 3 --controllers vpznn reference
    python tools/bench_swab.py --dt 0.001

This is a benchmark, not a test: absolute times depend on the machine's load;
compare the ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from hocil_control.scenarios import op_swab as scenario


def _row(cells: list[str], widths: list[int]) -> str:
    return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [_row(header, widths), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    return lines + [_row(r, widths) for r in rows]


def _settled_time(t: np.ndarray, ee: np.ndarray, occ: np.ndarray, tol: float) -> float | None:
    """First time after which both errors stay below ``tol`` to the end (None: never)."""
    bad = np.nonzero((ee >= tol) | (occ >= tol))[0]
    if bad.size == 0:
        return float(t[0])
    if bad[-1] + 1 >= t.shape[0]:
        return None
    return float(t[bad[-1] + 1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=["vpznn", "gradient_rnn", "reference"],
        choices=scenario.CONTROLLERS,
    )
    parser.add_argument("--dt", type=float, default=0.002, help="control period, s")
    parser.add_argument("--seeds", type=int, default=10, help="random initial configurations")
    parser.add_argument("--tolerance", type=float, default=2e-5, help="convergence tolerance, m")
    parser.add_argument("--horizon", type=float, default=2.0, help="convergence run length, s")
    args = parser.parse_args(argv)
    config = scenario.OpSwabConfig(controllers=tuple(args.controllers), dt=args.dt, plots=False)
    env = scenario.setup(config)
    print(
        f"OP-swab benchmark: dt = {1e3 * args.dt:g} ms, {args.seeds} seeds, "
        f"tolerance {1e3 * args.tolerance:g} mm",
        flush=True,
    )

    tracking: dict[str, dict[str, float]] = {}
    logs = {}
    for kind in args.controllers:
        start = time.perf_counter()
        log = scenario.simulate(config, env, kind)
        logs[kind] = log
        tracking[kind] = scenario.run_report(config, env, log).to_dict()
        print(f"  tracking {kind}: {time.perf_counter() - start:.1f} s", file=sys.stderr)

    rng = np.random.default_rng(0)
    scale = np.array([0.004] * 6 + [0.003, 0.1, 5.0])
    kin = env.kinematics
    starts = [
        np.clip(env.q0 + scale * rng.uniform(-1.0, 1.0, 9), kin.lower, kin.upper)
        for _ in range(args.seeds)
    ]
    target = env.trajectory.waypoints[0]
    still = dataclasses.replace(
        env,
        trajectory=scenario.PiecewiseMinimumJerk(np.vstack([target, target]), np.array([1.0])),
    )
    initial = [
        (float(np.linalg.norm(kin.tip_position(q) - target)), kin.evaluate(q).occ.distance)
        for q in starts
    ]
    modes = [("settled", config)]
    if "vpznn" in args.controllers or "gradient_rnn" in args.controllers:
        modes.append(("cold", dataclasses.replace(config, settle_network=False)))
    convergence: dict[str, list[float | None]] = {}
    final_error: dict[str, list[float]] = {}
    for mode, mode_config in modes:
        for kind in args.controllers:
            if mode == "cold" and kind == "reference":
                continue
            key = kind if mode == "settled" or kind == "reference" else f"{kind} (cold)"
            convergence[key], final_error[key] = [], []
            start = time.perf_counter()
            for q0 in starts:
                log = scenario.simulate(mode_config, still, kind, q0=q0, duration=args.horizon)
                convergence[key].append(
                    _settled_time(log.t, log.ee_error, log.occ_error, args.tolerance)
                )
                final_error[key].append(float(log.ee_error[-1]))
            print(f"  convergence {key}: {time.perf_counter() - start:.1f} s", file=sys.stderr)

    print()
    print("Tracking (kinematic simulation, steady state after the first second)")
    rows = []
    for kind in args.controllers:
        m = tracking[kind]
        rows.append(
            [
                kind,
                f"{1e3 * m['ee_error_steady_max_m']:.4f}",
                f"{1e3 * m['ee_error_steady_rms_m']:.4f}",
                f"{1e3 * m['occ_error_steady_max_m']:.4f}",
                "yes" if m["ee_error_steady_max_m"] <= 2e-4 else "NO",
                "yes" if m["occ_error_steady_max_m"] <= 5e-4 else "NO",
                f"{m['max_velocity_ratio']:.2f}",
            ]
        )
    header = ["controller", "EE max [mm]", "EE rms [mm]", "OCC max [mm]"]
    header += ["EE <= 0.2 mm", "OCC <= 0.5 mm", "max |qd|/limit"]
    print("\n".join(_table(header, rows)))

    e0 = np.array([e for e, _ in initial])
    o0 = np.array([o for _, o in initial])
    print()
    print(
        f"Convergence to {1e3 * args.tolerance:g} mm (tip and OCC) from {args.seeds} random "
        f"starts (initial tip error {1e3 * e0.min():.2f}–{1e3 * e0.max():.2f} mm, "
        f"OCC {1e3 * o0.min():.2f}–{1e3 * o0.max():.2f} mm), horizon {args.horizon:g} s"
    )
    rows = []
    medians: dict[str, float] = {}
    for key, times in convergence.items():
        reached = [t for t in times if t is not None]
        # A start that never converges counts as infinitely slow in the median.
        median = float(np.median([np.inf if t is None else t for t in times]))
        medians[key] = median
        rows.append(
            [
                key,
                f"{len(reached)}/{len(times)}",
                f"{median:.3f}" if np.isfinite(median) else f"> {args.horizon:g}",
                f"{max(reached):.3f}" if len(reached) == len(times) else f"> {args.horizon:g}",
                f"{1e3 * float(np.median(final_error[key])):.2e}",
            ]
        )
    header = ["controller", "converged", "median [s]", "worst [s]", "final EE median [mm]"]
    print("\n".join(_table(header, rows)))
    if "vpznn" in medians and "gradient_rnn" in medians:
        ratio = medians["gradient_rnn"] / medians["vpznn"]
        print(f"gradient RNN / VP-ZNN median convergence time (settled): {ratio:.2f}")

    print()
    print("Solver time per control period (tracking run; the settling is not a period)")
    reference = tracking.get("reference", {}).get("solve_time_median_us")
    rows = []
    for kind in args.controllers:
        m = tracking[kind]
        ratio = f"{m['solve_time_median_us'] / reference:.1f}" if reference else "-"
        rows.append(
            [
                kind,
                f"{m['solve_time_median_us']:.1f}",
                f"{m['solve_time_p99_us']:.1f}",
                ratio,
                f"{m['iterations_median']:.0f}",
                "-" if m["residual_median"] is None else f"{m['residual_median']:.1e}",
            ]
        )
    header = ["controller", "median [us]", "p99 [us]", "/ reference", "iterations", "residual"]
    header.append("settling [s]")
    for row, kind in zip(rows, args.controllers, strict=True):
        m = tracking[kind]
        row.append(f"{m['settle_time_s']:.2f} ({m['settle_iterations']} steps)")
    print("\n".join(_table(header, rows)))
    print()
    print("command: python tools/bench_swab.py " + " ".join(argv or sys.argv[1:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
