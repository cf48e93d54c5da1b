"""Learned models as trajectory sources for the tracking pipeline.

:class:`LearnedSource` implements :class:`hocil.trajectory.TrajectorySource`
for any :class:`hocil_learn.rollout.RolloutModel` (the DMPs of
:mod:`hocil_learn.dmp`, the dynamical system of :mod:`hocil_learn.ds`): it
configures the model's start and goal, reads the goal back as
``model.goal`` and rolls it out with ``model.rollout(dt, duration, tol=...)``,
which returns a :class:`hocil_learn.rollout.Rollout` with ``x``, ``xd`` of
shape (K, 3) sampled every ``dt`` from ``t = 0``.

The model is started at the end effector of the start configuration (forward
kinematics of the planning model), so the reference begins exactly where the
robot is, and rolled out at the control period. Its velocity is the model's
own state velocity, consistent with the positions to the integration order of
the model (checked in the tests against finite differences).

Duration: with ``duration`` given, the model is rolled out for that long (a
time-invariant model, ``model.time_invariant``, stops earlier if it reaches
its goal within ``tolerance``). Without it (the natural choice for a
dynamical system, which has no time constant) the model is rolled out for up
to ``max_duration`` (a time-invariant one until it is within ``tolerance`` of
its goal) and the reference ends at the first sample that is within
``tolerance`` of the goal and slower than ``velocity_tolerance`` (or at the
last sample, if the model stopped itself within ``tolerance`` of the goal);
then ``hold`` seconds at rest are appended, as
:func:`hocil.trajectory.task_reference` does, so the tracker can settle. No
hold is appended after a motion cut short away from the goal (the velocity
would jump to 0); after a model that stopped itself at the goal the velocity
steps from its final (small) value to 0.

World obstacles: with ``obstacles`` (a :class:`hocil_learn.dmp.ClosestPoints`,
e.g. :class:`hocil.geometry.ObstacleDistances` of the world, wired by
:func:`hocil.pipeline.learned_source`) a primitive with a coupling slot (the
DMPs) is rolled out with :class:`hocil_learn.dmp.ClosestPointCoupling` added
to its own coupling (Eqs. 3.27-3.35 with the obstacles' closest points and a
safety barrier; the model's coupling is restored afterwards). Only the
end-effector reference is coupled: the base and the arm links are not, and
can still hit an obstacle that the reference clears. A world without
obstacles rolls out exactly as without ``obstacles``. Whatever the model, the
reference's smallest distance to the obstacles is reported
(``reference_min_clearance_m`` and the obstacle, in the trajectory's
parameters), and a warning is logged below the coupling's safety distance.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocil.robot import RobotModel
from hocil.trajectory import TaskTrajectory
from hocil_learn.dmp import ClosestPointCoupling, ClosestPoints, CouplingSum
from hocil_learn.rollout import RolloutModel

__all__ = ["LearnedSource"]

log = logging.getLogger(__name__)


@dataclass
class LearnedSource:
    """A learned model as a task-space trajectory source.

    Parameters
    ----------
    model : RolloutModel
        A fitted primitive or dynamical system in world coordinates (m).
    start_configuration : ndarray, shape (n_q,)
        Where the robot starts (planning coordinates).
    robot : RobotModel
        Kinematics of the robot (planning coordinates).
    goal : ndarray, shape (3,), optional
        New goal, m (default: the model's own).
    duration : float, optional
        Roll-out length, s (default: until settled, see the module docstring).
    max_duration : float
        Longest roll-out without ``duration``, s.
    tolerance : float
        Goal distance that counts as arrived, m.
    velocity_tolerance : float
        Speed that counts as at rest, m/s.
    hold : float
        Time at rest appended after a settled end, s.
    name : str
        Source name recorded in the trajectory.
    provenance : dict
        Where the model came from (``model_file``, ``demos``), for the report.
    obstacles : ClosestPoints, optional
        The world's obstacles: coupled into a DMP's roll-out (see the module
        docstring) and used to measure the reference's clearance.
    world_coupling : bool
        Couple the obstacles into the roll-out (off: only measure).
    coupling_options : dict
        Keyword arguments of :class:`~hocil_learn.dmp.ClosestPointCoupling`
        (``gain``, ``safety_distance``, ``influence_distance``, ...).
    """

    model: RolloutModel
    start_configuration: np.ndarray
    robot: RobotModel
    goal: np.ndarray | None = None
    duration: float | None = None
    max_duration: float = 30.0
    tolerance: float = 1e-3
    velocity_tolerance: float = 1e-3
    hold: float = 0.5
    name: str = "learned"
    provenance: dict[str, Any] = field(default_factory=dict)
    obstacles: ClosestPoints | None = None
    world_coupling: bool = True
    coupling_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotModel):
            raise TypeError(
                f"LearnedSource.robot must be a RobotModel, got {type(self.robot).__name__}"
            )
        q0 = np.asarray(self.start_configuration, dtype=float)
        n_q = self.robot.n
        if q0.shape != (n_q,) or not np.isfinite(q0).all():
            raise ValueError(
                f"LearnedSource.start_configuration must be a finite vector of shape ({n_q},), "
                f"got {q0.shape}"
            )
        self.start_configuration = q0
        if self.goal is not None:
            g = np.asarray(self.goal, dtype=float)
            if g.shape != (3,) or not np.isfinite(g).all():
                raise ValueError(f"LearnedSource.goal must be finite of shape (3,), got {g.shape}")
            self.goal = g
        for label in ("max_duration", "tolerance", "velocity_tolerance"):
            value = float(getattr(self, label))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"LearnedSource.{label} must be positive, got {value}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"LearnedSource.duration must be positive, got {self.duration}")
        if not (math.isfinite(self.hold) and self.hold >= 0):
            raise ValueError(f"LearnedSource.hold must be >= 0, got {self.hold}")
        if not isinstance(self.model, RolloutModel):  # an unfitted DS raises "not fitted" here
            raise TypeError(
                f"LearnedSource.model ({type(self.model).__name__}) must be a fitted "
                "hocil_learn.rollout.RolloutModel: configure(), rollout(), start, goal, "
                "n_dims_, time_invariant"
            )
        if self.obstacles is not None and not isinstance(self.obstacles, ClosestPoints):
            raise TypeError(
                "LearnedSource.obstacles must be a hocil_learn.dmp.ClosestPoints "
                f"(names, nearest, clearance), got {type(self.obstacles).__name__}"
            )
        # Fail on bad options here, not at the first roll-out.
        self._world_coupling(None)

    def report(self) -> dict[str, Any]:
        """``{"learned": ...}``: which model ran, where it came from, start and goal."""
        from hocil_learn.io import kind_of

        return {
            "learned": {
                "kind": kind_of(self.model),
                "model": type(self.model).__name__,
                **self.provenance,
                "start_position": self.start_position(),
                "goal_position": self.goal,
            }
        }

    def _world_coupling(self, goal: np.ndarray | None) -> ClosestPointCoupling | None:
        """The world coupling for a roll-out to ``goal``, or None (no obstacles, off, or a DS)."""
        obstacles = self.obstacles
        if obstacles is None or not self.world_coupling or not hasattr(self.model, "coupling"):
            return None
        coupling = ClosestPointCoupling(obstacles, **self.coupling_options)
        if goal is not None:
            coupling.set_goal(goal)
        return coupling if len(obstacles) else None

    def start_position(self) -> np.ndarray:
        """End effector at the start configuration, shape (3,), m."""
        return self.robot.ee_position(self.start_configuration)

    def trajectory(self, control_period: float) -> TaskTrajectory:
        """Configure the model at the robot's end effector and roll it out.

        Raises
        ------
        ValueError
            On a bad period, or if the model is not 3-D or returns samples
            inconsistent with ``control_period``.
        """
        dt = float(control_period)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"control period must be positive, got {control_period}")
        n_dims = self.model.n_dims_
        if n_dims != 3:
            raise ValueError(
                f"{self.name}: the model must be 3-D (end-effector positions), it is {n_dims}-D"
            )
        self.model.configure(start=self.start_position(), goal=self.goal)
        goal = np.asarray(self.model.goal, dtype=float)
        length = self.duration if self.duration is not None else self.max_duration
        tol = self.tolerance if self.model.time_invariant else None
        world = self._world_coupling(goal)
        if world is None:
            roll = self.model.rollout(dt, length, tol=tol)
        else:
            own = self.model.coupling  # type: ignore[attr-defined]  # a DMP's slot
            self.model.coupling = world if own is None else CouplingSum(own, world)  # type: ignore[attr-defined]
            try:
                roll = self.model.rollout(dt, length, tol=tol)
            finally:
                self.model.coupling = own  # type: ignore[attr-defined]
            for i in world.goal_conflicts:
                log.warning(
                    "%s: the goal is within the safety distance (%.3g m) of obstacle %s; "
                    "its barrier is off",
                    self.name,
                    world.safety_distance,
                    self.obstacles.names[i] if self.obstacles is not None else i,
                )
        t, x, xd = (np.asarray(a, dtype=float) for a in (roll.t, roll.x, roll.xd))
        if x.ndim != 2 or x.shape[1] != 3 or xd.shape != x.shape:
            raise ValueError(
                f"{self.name}: the model must be 3-D (end-effector positions); "
                f"rollout gave x {x.shape}, xd {xd.shape}"
            )
        if t.shape[0] != x.shape[0] or t.shape[0] < 2:
            raise ValueError(
                f"{self.name}: rollout gave {t.shape[0]} times for {x.shape[0]} samples"
            )
        if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
            raise ValueError(f"{self.name}: rollout is not sampled every {dt} s")
        settled_at: int | None = None
        at_goal = float(np.linalg.norm(x[-1] - goal)) <= self.tolerance
        if self.duration is None:
            rest = np.linalg.norm(xd, axis=1) <= self.velocity_tolerance
            rest &= np.linalg.norm(x - goal, axis=1) <= self.tolerance
            rest[0] = False  # keep at least two samples for a model that starts settled
            if rest.any():
                settled_at = int(np.argmax(rest))
                x, xd = x[: settled_at + 1], xd[: settled_at + 1]
            elif at_goal:
                settled_at = x.shape[0] - 1
            else:
                log.warning(
                    "%s: not settled within max_duration = %.3g s (final goal distance %.3g m)",
                    self.name,
                    self.max_duration,
                    np.linalg.norm(x[-1] - goal),
                )
        final_speed = float(np.linalg.norm(xd[-1]))
        if self.hold > 0 and (settled_at is not None or final_speed <= self.velocity_tolerance):
            n_hold = round(self.hold / dt)
            x = np.vstack([x, np.repeat(x[-1:], n_hold, axis=0)])
            xd = np.vstack([xd, np.zeros((n_hold, 3))])
        times = np.arange(x.shape[0]) * dt
        params: dict[str, float | str] = {
            "model": type(self.model).__name__,
            "duration": float(times[-1]),
            "settled": "yes" if settled_at is not None else "no",
            "goal_x": float(goal[0]),
            "goal_y": float(goal[1]),
            "goal_z": float(goal[2]),
            "goal_error_m": float(np.linalg.norm(x[-1] - goal)),
        }
        if self.obstacles is not None:
            params.update(self._clearance(x, world))
        return TaskTrajectory(
            t=times,
            position=x,
            velocity=xd,
            initial_configuration=self.start_configuration.copy(),
            source=self.name,
            parameters=params,
        )

    def _clearance(
        self, x: np.ndarray, world: ClosestPointCoupling | None
    ) -> dict[str, float | str]:
        """The reference's clearance to the obstacles, for the trajectory's parameters."""
        assert self.obstacles is not None
        out: dict[str, float | str] = {"world_coupling": "yes" if world is not None else "no"}
        if not len(self.obstacles):
            return out
        distance, _, index = self.obstacles.clearance(x)
        out["reference_min_clearance_m"] = float(distance)
        out["reference_min_clearance_obstacle"] = self.obstacles.names[index]
        if world is not None:
            out["safety_distance_m"] = world.safety_distance
            if distance < world.safety_distance:
                log.warning(
                    "%s: the reference comes within %.3g m of obstacle %s, below the "
                    "coupling's safety distance %.3g m",
                    self.name,
                    distance,
                    self.obstacles.names[index],
                    world.safety_distance,
                )
        return out
