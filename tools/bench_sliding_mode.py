"""Benchmark of the fuzzy adaptive sliding-mode controller (thesis Sec. 3.2.3) in MuJoCo.

Runs the ``fuzzy_smc`` scenario (default ``worlds/scenarios/fuzzy_smc.yaml``:
the tool tip of a torque-controlled iiwa 14 tracks an obstacle-avoiding
enhanced DMP under an unknown external force and an unknown 1 kg payload)
with every controller variant and prints, per disturbance scale (the
force's constant and amplitude multiplied by it; the payload is unchanged):

* the tracking error table, mm: RMS and maximum of ``|X - X_d|`` over the
  run, the steady-state RMS over the last ``steady_window`` and its largest
  per-axis value against the guaranteed boundary-layer bound ``phi / alpha``;
* the chattering measure, the total variation of the applied torques per
  second (N m/s), and the largest ``|S_i|`` after the layer was entered;
* ``smc_fuzzy`` (Eq. 3.65 corrected, with the fuzzy term), ``smc`` (the same
  law, fuzzy term off), ``smc_sign`` (the printed ``sgn(S)`` of Eq. 3.63, no
  boundary layer) and ``pd`` (Cartesian PD plus gravity compensation);
* the cost of one control step (median, µs) against one MuJoCo step of the
  same simulation (``mj_step1 + mj_step2``), measured interleaved in the
  same loop, and their ratio.

This is a benchmark, not a test: absolute times depend on the machine's load
(the ratio to the MuJoCo step is the figure to compare).

Reproduce::

    python tools/bench_sliding_mode.py --scales 0.5,1,2
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from hocil.scenarios import fuzzy_smc_reference, load_scenario
from hocil_control.scenarios.fuzzy_smc import VARIANTS, FuzzySmcConfig, run

ROOT = Path(__file__).resolve().parent.parent


def _config(base: FuzzySmcConfig, scale: float, variants: tuple[str, ...]) -> FuzzySmcConfig:
    dist = dataclasses.replace(
        base.disturbance,
        constant=base.disturbance.constant * scale,
        amplitude=base.disturbance.amplitude * scale,
    )
    return dataclasses.replace(base, disturbance=dist, variants=variants)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--scenario",
        type=Path,
        default=ROOT / "worlds" / "scenarios" / "fuzzy_smc.yaml",
        help="fuzzy_smc scenario file",
    )
    parser.add_argument("--scales", default="1", help="disturbance scales, comma-separated")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="variants to run")
    parser.add_argument("--duration", type=float, default=None, help="override duration, s")
    args = parser.parse_args(argv)
    loaded = load_scenario(args.scenario)
    base = loaded.config
    if args.duration is not None:
        base = dataclasses.replace(base, duration=args.duration)
    variants = tuple(v for v in args.variants.split(",") if v)
    scales = [float(s) for s in args.scales.split(",") if s]
    print(f"command: python tools/bench_sliding_mode.py {' '.join(sys.argv[1:])}".rstrip())
    print(
        f"scenario {args.scenario.name}: {base.duration:g} s at {base.timestep * 1e3:g} ms, "
        f"alpha = {np.asarray(base.smc.alpha).max():g} 1/s, k = {np.asarray(base.smc.k).max():g} "
        f"m/s^2, phi = {np.asarray(base.smc.phi).max():g} m/s, "
        f"{base.fuzzy.build().basis.n_rules} fuzzy rules, payload {base.plant.payload_mass:g} kg"
    )
    header = (
        f"{'scale':>5} {'variant':<10} {'RMS mm':>8} {'max mm':>8} {'steady mm':>9} "
        f"{'ss axis mm':>10} {'bound mm':>8} {'TV Nm/s':>10} {'max|S| m/s':>10} "
        f"{'ctrl us':>8} {'mj us':>6} {'ratio':>6}"
    )
    all_ok = True
    for scale in scales:
        config = _config(base, scale, variants)
        result = run(config, None, reference_builder=fuzzy_smc_reference)
        all_ok &= result.ok
        metrics = result.metrics
        bound = max(metrics["guaranteed_steady_state_bound_m"]) * 1e3
        print()
        print(
            f"disturbance x{scale:g}: |xi| = {metrics['disturbance_bound_n']:.1f} N, "
            f"alpha_B = {metrics['alpha_b_per_kg']:.3f} 1/kg, corrected Eq. 3.64 needs "
            f"k > {metrics['switching_gain_required_m_s2']:.1f} m/s^2"
            + ("" if metrics["switching_gain_condition_met"] else "  (NOT met)")
        )
        print(header)
        for v, m in metrics["variants"].items():
            ratio = m["control_step_us"] / m["mujoco_step_us"]
            smax = m.get("max_sliding_after_entry_m_s")
            mm = {k: 1e3 * m[k] for k in ("rms_error_m", "max_error_m", "steady_state_error_m")}
            print(
                f"{scale:5g} {v:<10} {mm['rms_error_m']:8.4f} {mm['max_error_m']:8.4f} "
                f"{mm['steady_state_error_m']:9.4f} "
                f"{1e3 * max(m['steady_state_max_axis_error_m']):10.4f} "
                f"{bound:8.2f} {m['torque_variation_nm_s']:10.1f} "
                f"{'-' if smax is None else f'{smax:.4f}':>10} "
                f"{m['control_step_us']:8.1f} {m['mujoco_step_us']:6.1f} {ratio:6.1f}"
            )
        if "fuzzy_rms_reduction_ratio" in metrics:
            print(
                f"fuzzy compensation: RMS error {metrics['fuzzy_rms_reduction_ratio']:.1f}x lower"
            )
        for p in metrics["problems"]:
            print(f"FAIL: {p}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
