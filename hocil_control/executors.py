"""Executors: what turns the tracker's joint-velocity commands into robot motion."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from hocil_control.kinematics import ControlledRobot, ControlState


class Executor(Protocol):
    """Advances the robot under a joint-velocity command held for one period."""

    name: str

    @property
    def state(self) -> ControlState:
        """The robot's current state."""
        ...

    def apply(self, u: np.ndarray, duration: float) -> ControlState:
        """Hold ``u`` (shape (n,), rad/s) for ``duration`` seconds; return the new state."""
        ...

    def report(self) -> Mapping[str, Any]:
        """Executor-specific metrics (contacts for MuJoCo)."""
        ...


class KinematicExecutor:
    """Exact kinematic integration of the nonholonomic base and the arm.

    Each command is held for its period and integrated in closed form
    (:meth:`ControlledRobot.integrate`), so the only error between the
    commanded and the executed motion is the zero-order hold itself.
    """

    name = "kinematic"

    def __init__(self, robot: ControlledRobot, initial: ControlState) -> None:
        self.robot = robot
        self._state = initial.copy()
        self.steps = 0

    @property
    def state(self) -> ControlState:
        """The robot's current state."""
        return self._state

    def apply(self, u: np.ndarray, duration: float) -> ControlState:
        """Hold ``u`` for ``duration`` seconds (exact integration)."""
        self._state = self.robot.integrate(self._state, u, duration)
        self.steps += 1
        return self._state

    def report(self) -> dict[str, Any]:
        """No physics, so nothing to report but the step count."""
        return {"executor_steps": self.steps}
