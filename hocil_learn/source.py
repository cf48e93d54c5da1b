"""Learned models as trajectory sources for the tracking pipeline.

:class:`LearnedSource` implements :class:`hocil.trajectory.TrajectorySource`
for any model with the primitive API of :mod:`hocil_learn`:

* ``configure(start=..., goal=...)`` (``goal`` is passed only when given);
* ``rollout(dt, duration=...) -> (t, x, xd, ...)`` with ``x``, ``xd`` of
  shape (K, 3) sampled every ``dt`` from ``t = 0``; a model whose
  ``rollout`` takes ``max_duration`` (and ``tol``) instead, like a
  time-invariant dynamical system that integrates until it reaches its
  goal, is called with those.

That covers the DMPs of :mod:`hocil_learn.dmp` and a time-invariant
dynamical system alike. The model is started at the end effector of the
start configuration (forward kinematics of the planning model), so the
reference begins exactly where the robot is, and rolled out at the control
period. Its velocity is the model's own state velocity, consistent with
the positions to the integration order of the model (checked in the tests
against finite differences).

Duration: with ``duration`` given, the model is rolled out for exactly that
long. Without it (the natural choice for a dynamical system, which has no
time constant) the model is rolled out for up to ``max_duration`` and the
reference ends at the first sample that is within ``tolerance`` of the goal
and slower than ``velocity_tolerance`` (or at the last sample, if the model
stopped itself within ``tolerance`` of the goal); then ``hold`` seconds at
rest are appended, as :func:`hocil.trajectory.task_reference`
does, so the tracker can settle. No hold is appended after a motion cut
short away from the goal (the velocity would jump to 0); after a model that
stopped itself at the goal the velocity steps from its final (small) value
to 0.
"""

from __future__ import annotations

import inspect
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hocil.robot import RobotModel
from hocil.trajectory import TaskTrajectory

__all__ = ["LearnedSource", "RolloutModel"]

log = logging.getLogger(__name__)


class RolloutModel(Protocol):
    """What :class:`LearnedSource` needs from a model."""

    def configure(self, *args: Any, **kwargs: Any) -> Any:
        """Set start (and goal)."""
        ...

    def rollout(self, dt: float, duration: float | None = None) -> tuple[np.ndarray, ...]:
        """``(t, x, xd, ...)`` sampled every ``dt``."""
        ...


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
        if not (
            callable(getattr(self.model, "configure", None))
            and callable(getattr(self.model, "rollout", None))
        ):
            raise TypeError(
                f"LearnedSource.model ({type(self.model).__name__}) needs configure() and rollout()"
            )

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

    def start_position(self) -> np.ndarray:
        """End effector at the start configuration, shape (3,), m."""
        return self.robot.ee_position(self.start_configuration)

    def _model_goal(self) -> np.ndarray | None:
        if self.goal is not None:
            return self.goal
        for attr in ("goal", "goal_", "attractor_"):
            value = getattr(self.model, attr, None)
            if isinstance(value, np.ndarray) and value.shape == (3,):
                return value
        return None

    def _rollout_kwargs(self, length: float) -> dict[str, float]:
        """Keyword arguments for the model's ``rollout`` (``duration`` or ``max_duration``)."""
        try:
            names = inspect.signature(self.model.rollout).parameters
        except (TypeError, ValueError):
            return {"duration": length}
        if "duration" in names:
            return {"duration": length}
        if "max_duration" in names:
            kwargs = {"max_duration": length}
            if "tol" in names:
                kwargs["tol"] = self.tolerance
            return kwargs
        return {}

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
        n_dims = getattr(self.model, "n_dims_", None)
        if n_dims is not None and n_dims != 3:
            raise ValueError(
                f"{self.name}: the model must be 3-D (end-effector positions), it is {n_dims}-D"
            )
        start = self.start_position()
        if self.goal is None:
            self.model.configure(start=start)
        else:
            self.model.configure(start=start, goal=self.goal)
        length = self.duration if self.duration is not None else self.max_duration
        result = self.model.rollout(dt, **self._rollout_kwargs(length))
        if len(result) < 3:
            raise ValueError(f"{self.name}: rollout must return (t, x, xd, ...)")
        t, x, xd = (np.asarray(a, dtype=float) for a in result[:3])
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
        goal = self._model_goal()
        settled_at: int | None = None
        at_goal = goal is not None and float(np.linalg.norm(x[-1] - goal)) <= self.tolerance
        if self.duration is None:
            rest = np.linalg.norm(xd, axis=1) <= self.velocity_tolerance
            if goal is not None:
                rest &= np.linalg.norm(x - goal, axis=1) <= self.tolerance
            rest[0] = False  # keep at least two samples for a model that starts settled
            if rest.any():
                settled_at = int(np.argmax(rest))
                x, xd = x[: settled_at + 1], xd[: settled_at + 1]
            elif at_goal:
                settled_at = x.shape[0] - 1
            else:
                log.warning(
                    "%s: not settled within max_duration = %.3g s (final goal distance %s)",
                    self.name,
                    self.max_duration,
                    "n/a" if goal is None else f"{np.linalg.norm(x[-1] - goal):.3g} m",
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
        }
        if goal is not None:
            params.update(
                {"goal_x": float(goal[0]), "goal_y": float(goal[1]), "goal_z": float(goal[2])}
            )
            params["goal_error_m"] = float(np.linalg.norm(x[-1] - goal))
        return TaskTrajectory(
            t=times,
            position=x,
            velocity=xd,
            initial_configuration=self.start_configuration.copy(),
            source=self.name,
            parameters=params,
        )
