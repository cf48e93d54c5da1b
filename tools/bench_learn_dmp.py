"""Benchmark of the DMPs of hocil_learn: roll-out and fit times, against movement_primitives.

Prints, measured in the same run (median of ``--repeats``):

* roll-out of 1000 steps (dt = 1 ms, 3-D, 50 kernels per coordinate) of the
  classic, enhanced and GMM-based DMPs; "warm" reuses the phase and kernel
  features of the previous roll-out on the same grid (what PI² does), "cold"
  recomputes them (a new duration or time constant); target <= 5 ms;
* roll-out of 1000 steps with the obstacle coupling term (1 and 3 obstacles),
  which must be stepped sample by sample;
* fit time for one and for seven demonstrations of 1000 samples (the GMM-based
  DMP includes EM with K = 10 components);
* reproduction RMS error on the fitted demonstration;
* the DMP of ``movement_primitives`` (PyPI), if installed, on the same
  demonstration and grid: ``imitate`` and ``open_loop`` with its Cython
  Euler and RK4 steppers, and its reproduction RMS error.

This is a benchmark, not a test: absolute times depend on the machine's load.

Reproduce::

    python tools/bench_learn_dmp.py --repeats 50
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

from hocil.trajectory import minimum_jerk
from hocil_learn.demos import Demonstration, demos_from_trajectory
from hocil_learn.dmp import DMP, GMMDMP, EnhancedDMP, ObstacleCoupling, reproduction_rms


def _median_ms(
    fn: Callable[[], object], repeats: int, setup: Callable[[], object] | None = None
) -> float:
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def _demo(rng: np.random.Generator, n: int) -> list[Demonstration]:
    t = np.linspace(0.0, 1.0, 1000)
    mj, _, _ = minimum_jerk(t)
    x = np.column_stack([mj, 0.3 * np.sin(np.pi * mj), 0.5 * mj**2 + 0.1 * np.sin(2 * np.pi * mj)])
    if n == 1:
        return [Demonstration(t, x, name="bench")]
    return demos_from_trajectory(t, x, n, 0.005, rng, duration_jitter=0.0)


def _row(cells: list[str], widths: list[int]) -> str:
    return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    one = _demo(rng, 1)
    seven = _demo(rng, 7)
    demo = one[0]
    dt, length = 1e-3, 1.0  # 1000 steps
    rows: list[list[str]] = []

    makers: dict[str, Callable[[], DMP | EnhancedDMP | GMMDMP]] = {
        "hocil DMP (Eq. 3.17)": lambda: DMP(n_basis=50),
        "hocil EnhancedDMP (Eq. 3.23)": lambda: EnhancedDMP(n_basis=50),
        "hocil GMMDMP (Eq. 3.2, K=10)": lambda: GMMDMP(
            n_components=10, rng=np.random.default_rng(args.seed), n_basis=50
        ),
    }
    rollout_ms: dict[str, float] = {}
    for name, make in makers.items():
        model = make().fit(one)
        model.rollout(dt, length)
        warm = _median_ms(lambda m=model: m.rollout(dt, length), args.repeats)
        cold = _median_ms(
            lambda m=model: m.rollout(dt, length),
            args.repeats,
            setup=lambda m=model: m._cache.clear(),
        )
        fit1 = _median_ms(lambda mk=make: mk().fit(one), max(3, args.repeats // 10))
        fit7 = _median_ms(lambda mk=make: mk().fit(seven), max(3, args.repeats // 10))
        rms = reproduction_rms(make().fit(one), demo)
        rollout_ms[name] = warm
        rows.append(
            [name, f"{warm:.3f}", f"{cold:.3f}", f"{fit1:.1f}", f"{fit7:.1f}", f"{rms * 1e3:.2f}"]
        )

    coupled = []
    model = EnhancedDMP(n_basis=50).fit(one)
    path = model.rollout(dt, length).x
    for n_obs in (1, 3):
        centers = path[np.linspace(300, 700, n_obs).astype(int)]
        model.configure(coupling=ObstacleCoupling(centers))
        ms = _median_ms(lambda: model.rollout(dt, length), max(5, args.repeats // 5))
        coupled.append((n_obs, ms))
        model.coupling = None

    try:
        from movement_primitives.dmp import DMP as PeerDMP
    except ImportError as exc:
        peer_note = f"movement_primitives not available ({exc}); `pip install movement_primitives`"
    else:
        import movement_primitives

        peer_note = f"movement_primitives {getattr(movement_primitives, '__version__', '?')}"
        T, Y = demo.t, demo.x

        def make_peer() -> PeerDMP:
            peer = PeerDMP(n_dims=3, execution_time=1.0, dt=dt, n_weights_per_dim=50, int_dt=dt)
            peer.imitate(T, Y)
            peer.configure(start_y=Y[0], goal_y=Y[-1])
            return peer

        peer = make_peer()
        fit_peer = _median_ms(make_peer, max(3, args.repeats // 10))
        for step in ("euler-cython", "rk4-cython", "euler"):
            ms = _median_ms(lambda s=step: peer.open_loop(step_function=s), args.repeats)
            t_p, y_p = peer.open_loop(step_function=step)
            rep = np.column_stack([np.interp(T, t_p, y_p[:, j]) for j in range(3)])
            rms_peer = float(np.sqrt(np.mean(np.sum((rep - Y) ** 2, axis=1))))
            rows.append(
                [
                    f"movement_primitives DMP ({step})",
                    f"{ms:.3f}",
                    "-",
                    f"{fit_peer:.1f}",
                    "-",
                    f"{rms_peer * 1e3:.2f}",
                ]
            )

    header = [
        "model",
        "rollout 1000 warm ms",
        "rollout 1000 cold ms",
        "fit 1x1000 ms",
        "fit 7x1000 ms",
        "reproduction RMS mm",
    ]
    widths = [max(len(h), max(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print(_row(header, widths))
    print(_row(["-" * w for w in widths], widths))
    for r in rows:
        print(_row(r, widths))
    print()
    for n_obs, ms in coupled:
        print(f"EnhancedDMP + ObstacleCoupling ({n_obs} obstacle(s)), 1000 steps: {ms:.2f} ms")
    worst = max(rollout_ms.values())
    print(
        f"target: DMP roll-out of 1000 steps <= 5 ms: {'met' if worst <= 5.0 else 'NOT met'} "
        f"(worst warm {worst:.3f} ms)"
    )
    print(f"peer: {peer_note}")
    print(f"reproduce: python tools/bench_learn_dmp.py --repeats {args.repeats} --seed {args.seed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
