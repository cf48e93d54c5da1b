"""Benchmark of the neural solvers of W z = l on a box (hocil_control.multitask.neural).

Three figures, on random convex box-constrained equality QPs written as KKT
systems (``z = (x, lambda)``, box on part of ``x``) of the thesis' sizes:

* RAMIS (Eq. 2.59): N = m + 2 n^2 + 2 n = 31 (16 primal entries, 7 of them
  bounded joint rates, 15 multipliers);
* OP-swab (Eq. 2.26): N = n + 2 m = 15 (9 bounded joint rates, 6 multipliers).

1. **Convergence from random initial states** (offline, ``duration=None``):
   network seconds and Euler steps to the natural-residual tolerance (1e-9),
   VPRNN and VP-ZNN against the gradient RNN at the same gain scale.
2. **Per control period**, online on a slowly moving problem (1 ms period,
   warm start, one period of network time per call): wall time per call as a
   ratio to the exact daqp solve of the same QP in the same run, and the
   error to that exact solution after a 0.5 s transient.
3. **Gain cap**: largest difference between the capped (1e8 1/s) and the
   uncapped VPRNN over 700 s of online tracking (``beta exp(t)`` overflows at
   ~702 s), and when the literal forward-Euler scheme of Eq. (2.63) blows up.

Run::

    python tools/bench_neural.py [--instances 40] [--seed 0] [--horizon 2.0] [--scale 1.0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable

import numpy as np

from hocil.errors import SolverDivergedError
from hocil_control.kkt import kkt_system
from hocil_control.multitask.neural import (
    GradientRNNConfig,
    GradientRNNSolver,
    VPRNNConfig,
    VPRNNSolver,
    VPZNNConfig,
    VPZNNSolver,
)
from hocil_control.qp import QuadraticProgram
from hocil_control.solvers import ReferenceSolver

SIZES = {"RAMIS N=31": (16, 15, 7), "OP-swab N=15": (9, 6, 9)}


def problem(
    Q: np.ndarray, c: np.ndarray, A: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> QuadraticProgram:
    """``min 1/2 x^T Q x + c^T x`` s.t. ``A x = b``, ``lb <= x <= ub``.

    The networks solve its KKT system ``kkt_system(qp)``, ``z = (x, lambda)``
    with the box on ``x``; daqp solves the QP itself.
    """
    n = c.shape[0]
    return QuadraticProgram(Q, c, A, b, np.zeros((0, n)), np.zeros(0), lb, ub)


def random_problem(rng: np.random.Generator, n: int, m: int, n_bounded: int) -> QuadraticProgram:
    root = rng.normal(size=(n, n))
    Q = root @ root.T / n + rng.uniform(0.05, 0.5) * np.eye(n)
    A = rng.normal(size=(m, n))
    half = rng.uniform(0.3, 2.0, size=n)
    b = A @ (0.9 * half * rng.uniform(-1.0, 1.0, size=n))
    lb, ub = -half, half.copy()
    lb[n_bounded:] = -np.inf
    ub[n_bounded:] = np.inf
    return problem(Q, 3.0 * rng.normal(size=n), A, b, lb, ub)


class Moving:
    """``Q``, ``c``, ``A`` oscillating at 2 rad/s around a random problem."""

    def __init__(self, rng: np.random.Generator, n: int, m: int, n_bounded: int) -> None:
        self.base = random_problem(rng, n, m, n_bounded)
        self.dQ = 0.2 * np.diag(rng.uniform(0.0, 1.0, size=n))
        self.dA = 0.2 * rng.normal(size=(m, n))
        self.dc = rng.normal(size=n)

    def at(self, t: float) -> QuadraticProgram:
        """The problem at time ``t`` (s)."""
        s = math.sin(2.0 * t)
        p = self.base
        return problem(p.P + s * self.dQ, p.q + s * self.dc, p.A + s * self.dA, p.b, p.lb, p.ub)


SOLVERS: dict[str, Callable[[], object]] = {
    "VPRNN beta=1e3": lambda: VPRNNSolver(),
    # Without the proximal term (module docstring of neural.py, item 2).
    "VPRNN proximal=1e-9": lambda: VPRNNSolver(VPRNNConfig(proximal=1e-9, max_steps=2000)),
    "gradient RNN mu=1e3": lambda: GradientRNNSolver(),
    "VP-ZNN mu=0.01 dt=0.25": lambda: VPZNNSolver(VPZNNConfig(dt=0.25)),
    "gradient RNN mu=0.01": lambda: GradientRNNSolver(GradientRNNConfig(mu=0.01, dt=1e6)),
}


def convergence(args: argparse.Namespace) -> None:
    print("\n1. Convergence from random initial states (offline, tolerance 1e-9)")
    header = f"{'size':14s} {'solver':24s} {'ok':>7s} {'t_net med':>10s} {'t_net p90':>10s}"
    print(header + f" {'steps med':>10s} {'steps p90':>10s} {'err_x max':>10s}")
    for size, (n, m, nb) in SIZES.items():
        rng = np.random.default_rng(args.seed)
        problems = [random_problem(rng, n, m, nb) for _ in range(args.instances)]
        exact = [ReferenceSolver().solve(p).x for p in problems]
        starts = [args.scale * rng.normal(size=n + m) for _ in problems]
        for name, make in SOLVERS.items():
            times, steps, errors, ok = [], [], [], 0
            for p, x, z0 in zip(problems, exact, starts, strict=True):
                sol = make().solve(kkt_system(p), z0=z0)  # type: ignore[attr-defined]
                ok += bool(sol.converged)
                times.append(sol.network_time)
                steps.append(sol.iterations)
                errors.append(float(np.max(np.abs(sol.z[:n] - x))))
            print(
                f"{size:14s} {name:24s} {ok:3d}/{len(problems):<3d} "
                f"{np.median(times):10.3g} {np.percentile(times, 90):10.3g} "
                f"{np.median(steps):10.0f} {np.percentile(steps, 90):10.0f} {max(errors):10.2g}"
            )


def per_period(args: argparse.Namespace) -> None:
    period = 1e-3
    print(f"\n2. Online, {1e3 * period:g} ms period, {args.horizon:g} s, warm start;")
    print("   wall time per call relative to the exact daqp solve of the same QP in the same run,")
    print("   error |x - x*|_inf after 0.5 s")
    header = f"{'size':14s} {'solver':22s} {'steps/call':>10s} {'us/call':>9s} {'daqp us':>8s}"
    print(header + f" {'ratio':>7s} {'err med':>9s} {'err max':>9s}")
    reference = ReferenceSolver(diagnostics=False)
    online = {
        "VPRNN": lambda: VPRNNSolver(),
        "VP-ZNN mu=0.01": lambda: VPZNNSolver(),
        "VP-ZNN mu=10": lambda: VPZNNSolver(VPZNNConfig(mu=10.0)),
        "gradient RNN mu=1e3": lambda: GradientRNNSolver(),
    }
    for size, (n, m, nb) in SIZES.items():
        moving = Moving(np.random.default_rng(args.seed + 1), n, m, nb)
        times = np.arange(1, round(args.horizon / period) + 1) * period
        problems = [moving.at(float(t)) for t in times]
        systems = [kkt_system(p) for p in problems]
        qps = list(problems)
        exact, ref_wall = [], []
        for qp in qps:
            start = time.perf_counter()
            exact.append(reference.solve(qp).x)
            ref_wall.append(time.perf_counter() - start)
        ref_us = 1e6 * float(np.median(ref_wall))
        for name, make in online.items():
            solver = make()
            wall, steps, errors = [], 0, []
            for t, system, x in zip(times, systems, exact, strict=True):
                sol = solver.solve(system, duration=period)  # type: ignore[attr-defined]
                wall.append(sol.solve_time_s)
                steps += sol.iterations
                if t > 0.5:
                    errors.append(float(np.max(np.abs(sol.z[:n] - x))))
            us = 1e6 * float(np.median(wall))
            print(
                f"{size:14s} {name:22s} {steps / len(times):10.1f} {us:9.0f} {ref_us:8.0f} "
                f"{us / ref_us:7.1f} {np.median(errors):9.2g} {max(errors):9.2g}"
            )


def gain_cap(args: argparse.Namespace) -> None:
    print("\n3. Gain cap (VPRNN, RAMIS size, online, 2 s calls, dt = 0.5 s)")
    n, m, nb = SIZES["RAMIS N=31"]
    moving = Moving(np.random.default_rng(args.seed + 2), n, m, nb)
    slow = [kkt_system(moving.at(0.01 * float(t))) for t in np.arange(1, 351) * 2.0]
    runs = {}
    for cap in (1e8, math.inf):
        solver = VPRNNSolver(VPRNNConfig(gain_cap=cap, dt=0.5))
        runs[cap] = np.array([solver.solve(s, duration=2.0).z for s in slow])
    diff = float(np.max(np.abs(runs[1e8] - runs[math.inf])))
    print(f"   max |z_capped - z_uncapped| over t in [0, 700] s: {diff:.2g}")
    # Forward Euler of Eq. (2.63) on an inactive box (no kinks), warm-started at the solution.
    wide = Moving(np.random.default_rng(args.seed + 3), n, m, 0)
    fast = [kkt_system(wide.at(float(t))) for t in np.arange(0, 2001) * 1e-3]
    z0 = VPRNNSolver().solve(fast[0]).z
    first_bad = math.nan
    for cap in (math.inf, 1e3):
        euler = VPRNNSolver(VPRNNConfig(scheme="euler", gain_cap=cap))
        euler.solve(fast[0], z0=z0, duration=1e-3)
        worst = 0.0
        with np.errstate(all="ignore"):
            for k, s in enumerate(fast[1:]):
                try:
                    res = euler.solve(s, duration=1e-3).residual
                except SolverDivergedError:
                    res = math.inf
                worst = max(worst, res)
                if cap == math.inf and res > 1e-3:
                    first_bad = (k + 2) * 1e-3
                    break
        if cap == math.inf:
            print(
                f"   forward Euler, dt = 1 ms, uncapped: residual > 1e-3 from t = {first_bad:.3f} s"
                f" (gamma h = 2 at t = ln 2 = 0.693 s)"
            )
        else:
            print(f"   forward Euler, dt = 1 ms, gain capped at 1/dt: max residual {worst:.2g}")
    exact = VPRNNSolver(VPRNNConfig(gain_cap=math.inf))
    exact.solve(fast[0], z0=z0, duration=1e-3)
    final = max(exact.solve(s, duration=1e-3).residual for s in fast[1:])
    print(f"   exact scheme, dt = 1 ms, uncapped: max residual over 2 s {final:.2g}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--instances", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--horizon", type=float, default=2.0, help="online run, s")
    parser.add_argument("--scale", type=float, default=1.0, help="std of the random z0")
    args = parser.parse_args(argv)
    command = "python tools/bench_neural.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"command: {command.strip()}")
    convergence(args)
    per_period(args)
    gain_cap(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
