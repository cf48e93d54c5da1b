"""Learning plants that execute in the control domain's simulators (composition root).

:class:`PandaPlant` is the Panda under the variable impedance controller of
Eqs. (4.49)-(4.51) (:class:`hocil_control.impedance.PandaImpedanceSim`, MuJoCo)
wrapped as a learning plant of :mod:`hocil_learn.stiffness` for xNES
(Experiment 6, ``tools/experiments/exp6_stiffness.py``): it joins a learned
policy (``hocil_learn``) to a controller and simulator (``hocil_control``),
so it lives here, where the domains meet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hocil.trajectory import minimum_jerk
from hocil_control.impedance import ImpedanceRun, PandaImpedanceSim
from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PlantRollout, StiffnessFilter, desired_reference

__all__ = ["PandaPlant"]


@dataclass
class PandaPlant:
    r"""The Panda in MuJoCo as a learning plant (the interface of ``PointMassPlant``).

    :meth:`rollout` computes the desired motion and stiffness of a
    population (:func:`hocil_learn.stiffness.desired_reference`) and
    executes all of them on the Panda under the variable impedance
    controller (Eqs. 4.49-4.51) with :meth:`PandaImpedanceSim.track_batch`,
    every roll-out from the same prepared state: the arm moved from its
    home posture to the task's start (a minimum-jerk approach of
    ``approach_time`` at ``approach_stiffness``) and held there for
    ``settle_time``. The state is prepared once per start and reused; one
    MjModel serves all roll-outs.

    Attributes
    ----------
    sim : PandaImpedanceSim
    force : ndarray, shape (2,) or callable
        :math:`F_{ext}` in the plane, N (a callable is a field of the TCP
        position, row by row).
    stiffness_filter : StiffnessFilter
    plane_axes : (int, int)
        World axes of the planar task.
    approach_time, settle_time : float
        s.
    approach_stiffness : float
        N/m.
    runs_ : list of ImpedanceRun
        The last population's runs (``stable`` flags, orientation errors,
        torques).
    """

    sim: PandaImpedanceSim
    force: np.ndarray | Callable[[np.ndarray], np.ndarray] = field(
        default_factory=lambda: np.array([0.0, 8.0])
    )
    stiffness_filter: StiffnessFilter = field(default_factory=StiffnessFilter)
    plane_axes: tuple[int, int] = (0, 1)
    approach_time: float = 1.5
    settle_time: float = 0.5
    approach_stiffness: float = 1500.0

    def __post_init__(self) -> None:
        self._start: np.ndarray | None = None
        self.runs_: list[ImpedanceRun] = []

    def prepare(self, start: np.ndarray, dt: float) -> None:
        """Reset the arm, move the TCP to ``start`` (plane coordinates, m) and let it settle."""
        sim = self.sim
        sim.reset()
        axes = list(self.plane_axes)
        x0 = sim.tcp_position()[axes]
        goal = np.asarray(start, dtype=float)
        n = max(2, round(self.approach_time / dt) + 1)
        tau = np.linspace(0.0, 1.0, n)
        s, _, _ = minimum_jerk(tau)
        ramp = x0[None] + s[:, None] * (goal - x0)[None]
        k = np.full_like(ramp, self.approach_stiffness)
        sim.track(ramp, np.gradient(ramp, dt, axis=0), k, dt, self.force, self.plane_axes)
        m = max(1, round(self.settle_time / dt))
        hold = np.repeat(goal[None], m, axis=0)
        sim.track(hold, np.zeros_like(hold), k[:m], dt, self.force, self.plane_axes)
        self._start = goal.copy()

    def rollout(
        self,
        policy: DSPolicy,
        thetas: np.ndarray,
        start: np.ndarray,
        dt: float,
        duration: float,
    ) -> PlantRollout:
        """Execute a population on the Panda.

        Parameters
        ----------
        policy : DSPolicy
            Planar (d = 2) with 1 or 2 stiffness rows.
        thetas : ndarray, shape (P, n_params)
        start : ndarray, shape (2,)
        dt : float
            Sample period of the reference, s.
        duration : float
            s (``round(duration / dt)`` steps).

        Returns
        -------
        PlantRollout
            ``x``/``xd`` are the TCP's positions and velocities in the plane;
            a roll-out whose simulation failed keeps its last valid state.
        """
        th = np.atleast_2d(thetas)
        d = policy.d
        if d != len(self.plane_axes):
            raise ValueError(f"PandaPlant needs a planar policy (d = 2), got d = {d}")
        if self._start is None or not np.allclose(self._start, start, atol=1e-12, rtol=0.0):
            self.prepare(start, dt)
        desired, K = desired_reference(policy, th, start, dt, duration, self.stiffness_filter)
        T, P = desired.t.size, th.shape[0]
        K_axes = np.broadcast_to(K, (T, P, d)) if K.shape[2] == 1 else K
        runs = self.sim.track_batch(
            np.swapaxes(desired.x, 0, 1),
            np.swapaxes(desired.xd, 0, 1),
            np.swapaxes(K_axes, 0, 1),
            dt,
            self.force,
            self.plane_axes,
        )
        axes = list(self.plane_axes)
        x = np.empty((T, P, d))
        v = np.zeros((T, P, d))
        for p, run in enumerate(runs):
            n_ok = run.x.shape[0]
            if n_ok == 0:
                x[:, p] = desired.x[0, p]
                continue
            x[:n_ok, p] = run.x[:, axes]
            v[:n_ok, p] = run.xd[:, axes]
            x[n_ok:, p] = run.x[-1, axes]
        self.runs_ = runs
        return PlantRollout(
            t=desired.t,
            x=x,
            xd=v,
            x_d=desired.x,
            xd_d=desired.xd,
            K_p=K,
            rho=np.concatenate([desired.xd, desired.extra], axis=2),
        )
