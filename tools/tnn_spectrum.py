"""Slowest mode of the TNN's Euler map on a tracking QP of the thesis' circle.

The network's online accuracy per period is set by how fast its discretised
dynamics contract near the solution. This tool tracks the circle with the
reference solver for ``--time`` seconds, takes that period's stage-2 QP,
settles the TNN on it, linearises one Euler step (finite differences of the
scaled network state) and prints ``1 / (1 - |lambda|_max)``: the number of
steps the slowest mode needs to shrink by ``e``. These are the figures quoted
in ``hocil_control/tnn.py`` (parameter choice and step rule).

Usage::

    python tools/tnn_spectrum.py
    python tools/tnn_spectrum.py --eps-x 0.04 0.012 0.006 --proximal 3 10
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

from hocil.robot import RobotModel, RobotSpec
from hocil_control.executors import KinematicExecutor
from hocil_control.kinematics import ControlledRobot
from hocil_control.qp import QuadraticProgram, SolverResult
from hocil_control.references import curve_source
from hocil_control.solvers import ReferenceSolver
from hocil_control.tnn import TNNConfig, TNNSolver, _Scaled
from hocil_control.tracker import Tracker
from hocil_control.tracking import track


class _Capture(ReferenceSolver):
    """The reference solver, remembering the last QP of each stage."""

    def __init__(self) -> None:
        super().__init__(diagnostics=False)
        self.last: dict[str, QuadraticProgram] = {}

    def solve(
        self, qp: QuadraticProgram, key: str = "", initial: np.ndarray | None = None
    ) -> SolverResult:
        self.last[key] = qp
        return super().solve(qp, key)


def circle_qp(duration: float) -> QuadraticProgram:
    """The stage-2 QP of the period at ``duration`` s on the circle."""
    robot = ControlledRobot(RobotModel(RobotSpec(builtin="mobile_iiwa")))
    trajectory = curve_source("circle", robot.robot, duration=duration).trajectory(1e-3)
    solver = _Capture()
    executor = KinematicExecutor(robot, robot.initial_state(trajectory.initial_configuration))
    track(trajectory, Tracker(robot, solver), executor)
    return solver.last["tracking"]


def slowest_mode(qp: QuadraticProgram, config: TNNConfig) -> float:
    """``1 / (1 - spectral radius)`` of the Euler map at the settled state, steps."""
    scaled = _Scaled(qp, config)
    settled = TNNSolver(config).solve(qp, tolerance=1e-11).state
    x, y, dual = scaled.to_scaled(settled)
    n = x.shape[0]

    def step(v: np.ndarray) -> np.ndarray:
        # One Euler step of the compiled network (hocil_control.tnn_kernel.euler).
        x, y, dual = v[:n].copy(), v[n : 2 * n].copy(), v[2 * n :].copy()
        scaled.euler(x, y, dual, 1)
        return np.concatenate([x, y, dual])

    v0 = np.concatenate([x, y, dual])
    f0 = step(v0)
    h = 1e-7
    jac = np.array([(step(v0 + h * e) - f0) / h for e in np.eye(v0.size)]).T
    radius = float(np.abs(np.linalg.eigvals(jac)).max())
    return 1.0 / max(1.0 - radius, 1e-12)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--time", type=float, default=3.0, help="period of the QP, s")
    parser.add_argument("--eps-x", type=float, nargs="+", default=[0.04, 0.012])
    parser.add_argument("--proximal", type=float, nargs="+", default=[3.0])
    parser.add_argument("--penalty", type=float, nargs="+", default=[0.3])
    args = parser.parse_args(argv)
    qp = circle_qp(args.time)
    print("| eps_x | proximal | penalty | slowest mode, steps |")
    print("|---|---|---|---|")
    for eps_x, proximal, penalty in itertools.product(args.eps_x, args.proximal, args.penalty):
        config = TNNConfig(eps_x=eps_x, proximal=proximal, penalty=penalty)
        print(f"| {eps_x:g} | {proximal:g} | {penalty:g} | {slowest_mode(qp, config):.0f} |")
    print("reproduce: python tools/tnn_spectrum.py " + " ".join(argv or sys.argv[1:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
