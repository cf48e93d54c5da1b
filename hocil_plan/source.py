"""The planner as a trajectory source: plan the world's query, then follow the plan.

:class:`PlannerSource` implements :class:`hocil.trajectory.TrajectorySource`
like every other source of the pipeline. Its :meth:`~PlannerSource.trajectory`
runs :func:`hocil_plan.pipeline.plan_world` (resolve the query, plan with the
chosen planner, shortcut, time-parameterise with TOPPRA, certify) and maps
the certified joint trajectory to the end effector
(:func:`hocil.trajectory.task_reference`), keeping the joint-space reference
for the tracker's plan following.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hocil.errors import NoPlanError
from hocil.trajectory import TaskTrajectory, task_reference
from hocil.world import World
from hocil_plan.pipeline import PlanOutcome, plan_world


@dataclass
class PlannerSource:
    """Plan ``world`` and follow the plan.

    Parameters
    ----------
    world : World
        The world whose query is planned.
    planner, time_limit, seed : optional
        Overrides of the world's planner settings.
    progress : callable, optional
        ``progress(time_s, best_cost)`` on each measured improvement.
    checkpoints : tuple of float
        Times (s) at which the planner's best cost is sampled.
    hold : float
        Time at rest appended at the goal, s, so the tracker can settle.

    Attributes
    ----------
    plan : PlanOutcome or None
        The planning outcome, after :meth:`trajectory` (also when it failed).
    """

    world: World
    planner: str | None = None
    time_limit: float | None = None
    seed: int | None = None
    progress: Callable[[float, float], None] | None = None
    checkpoints: tuple[float, ...] = ()
    hold: float = 0.5
    name: str = "planner"
    plan: PlanOutcome | None = field(default=None, init=False)

    def trajectory(self, control_period: float) -> TaskTrajectory:
        """Plan, then sample the plan's end-effector reference every ``control_period`` s.

        Raises
        ------
        NoPlanError
            If planning produced no certified trajectory (the outcome is
            attached, so its metrics can still be saved).
        InvalidStateError, TimeParameterizationError
            As :func:`~hocil_plan.pipeline.plan_world`.
        """
        self.plan = plan_world(
            self.world,
            self.planner,
            self.time_limit,
            self.seed,
            progress=self.progress,
            checkpoints=self.checkpoints,
        )
        if not self.plan.solved or self.plan.trajectory is None:
            raise NoPlanError(self.plan)
        return task_reference(
            self.world.robot, self.plan.trajectory, control_period, self.hold, self.name
        )

    def report(self) -> dict[str, Any]:
        """The planning metrics (``metrics.json`` of ``hocil plan``)."""
        return self.plan.metrics if self.plan is not None else {}
