"""Sanity benchmark of xNES (hocil_learn.xnes) on 10-D sphere, Rosenbrock and ellipsoid.

Evaluations to reach f <= 1e-10 (median over seeds), for hocil's xNES with the
default settings of Glasmachers et al., GECCO 2010 (no adaptation sampling),
against CMA-ES from the PyPI package ``cma`` (pycma, a reference
implementation of a same-family full-covariance ES) run in the same process
with the same start and initial step size. Published xNES tables are not
reproduced here; the comparison is against that same-run peer.

Reproduce::

    pip install cma && python tools/bench_xnes.py --seeds 5
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from hocil_learn.optimize import function_objective, optimize
from hocil_learn.params import ParameterVector
from hocil_learn.xnes import XNES


def sphere(x: np.ndarray) -> float:
    return float(x @ x)


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def ellipsoid(x: np.ndarray) -> float:
    return float(np.sum(10.0 ** (6.0 * np.arange(x.size) / (x.size - 1)) * x**2))


PROBLEMS = {"sphere": (sphere, 1.0), "rosenbrock": (rosenbrock, 0.0), "ellipsoid": (ellipsoid, 1.0)}


def _cma_evals(
    f, x0: np.ndarray, sigma0: float, target: float, budget: int, seed: int
) -> int | None:
    import cma

    es = cma.CMAEvolutionStrategy(
        x0, sigma0, {"ftarget": target, "maxfevals": budget, "seed": seed + 1, "verbose": -9}
    )
    while not es.stop():
        X = es.ask()
        es.tell(X, [f(np.asarray(x)) for x in X])
    return int(es.result.evaluations) if es.result.fbest <= target else None


def _spread(evals: list[float]) -> str:
    """Median [min-max] (reached/runs) of the evaluations to the target (NaN: not reached)."""
    e = np.asarray(evals)
    reached = int(np.sum(np.isfinite(e)))
    return f"{np.nanmedian(e):.0f} [{np.nanmin(e):.0f}-{np.nanmax(e):.0f}] ({reached}/{e.size})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--dim", type=int, default=10)
    ap.add_argument("--target", type=float, default=1e-10)
    ap.add_argument("--budget", type=int, default=100000)
    args = ap.parse_args(argv)
    try:
        import cma  # noqa: F401

        have_cma = True
    except ImportError:
        have_cma = False
    print(f"{'function':<12} {'xNES evals (median [min-max])':<32} {'CMA-ES evals':<28} xNES s/run")
    for name, (f, start) in PROBLEMS.items():
        x0 = np.full(args.dim, start)
        xe: list[float] = []
        ce: list[float] = []
        tt: list[float] = []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            r = optimize(
                ParameterVector(x0),
                XNES(x0, 1.0, np.random.default_rng(seed)),
                function_objective(f),
                max_evaluations=args.budget,
                target=args.target,
            )
            tt.append(time.perf_counter() - t0)
            evals = r.evaluations_to_target
            xe.append(float(evals) if evals is not None else np.nan)
            if have_cma:
                evals = _cma_evals(f, x0, 1.0, args.target, args.budget, seed)
                ce.append(float(evals) if evals else np.nan)
        cs = _spread(ce) if have_cma else "n/a (pip install cma)"
        print(f"{name:<12} {_spread(xe):<32} {cs:<28} {np.mean(tt):.2f}")
    print(f"reproduce: python tools/bench_xnes.py --seeds {args.seeds} --dim {args.dim}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
