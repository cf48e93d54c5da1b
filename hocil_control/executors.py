"""Executors: what turns a controller's commands into robot motion, one period at a time.

The executor side of the one control loop (:func:`hocil_control.loop.run_loop`):
``state``, ``apply(u, duration) -> state`` and ``report()``. The main run's
executors (:data:`EXECUTORS`: kinematic, MuJoCo) move the mobile
manipulator's :class:`~hocil_control.kinematics.ControlState`; the scenarios'
fixed-base arms use :class:`JointIntegrator`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

import numpy as np

from hocil.registry import Registry
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.mjcf import Scene


class Executor(Protocol):
    """Advances the robot under a joint-velocity command held for one period.

    ``task_gain`` is the end-effector feedback gain ``k1`` (1/s, Eq. 2.103)
    the executor is tracked with when the run does not set one: the
    kinematic executor executes the command exactly and takes the thesis'
    10 /s; a physics executor, whose joints and wheels lag the command, a
    higher one.
    """

    name: str
    task_gain: float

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
    task_gain = 10.0  # the thesis' k1 (Sec. 2.3.5)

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


#: ``factory(scene, robot, initial, dt) -> Executor``; ``scene`` None is an open floor.
ExecutorFactory = Callable[[Scene | None, ControlledRobot, ControlState, float], Executor]
#: Executors by name (``hocil run --executor NAME``).
EXECUTORS: Registry[ExecutorFactory] = Registry("executor")


@EXECUTORS.register("kinematic")
def _kinematic(
    scene: Scene | None, robot: ControlledRobot, initial: ControlState, dt: float
) -> Executor:
    return KinematicExecutor(robot, initial)


@EXECUTORS.register("mujoco")
def _mujoco(
    scene: Scene | None, robot: ControlledRobot, initial: ControlState, dt: float
) -> Executor:
    from hocil_control.mjcf import OpenFloor
    from hocil_control.mujoco_executor import MujocoExecutor

    return MujocoExecutor(scene or OpenFloor(), robot, initial, timestep=min(dt, 1e-3))


class JointIntegrator:
    """Velocity-resolved joints integrated exactly: ``q <- q + dt q_dot`` per period.

    The kinematic execution of the RAMIS and OP-swab scenarios: the command
    is held over the period, so with merged limits satisfying
    ``alpha dt <= 1`` (Eq. 2.100, Eq. 2.12) no period steps over a limit.

    Parameters
    ----------
    q0 : ndarray, shape (m,)
        Initial joint positions (rad, m, kPa).
    """

    name = "joint_integrator"

    def __init__(self, q0: np.ndarray) -> None:
        self._q = np.asarray(q0, dtype=float).copy()
        self.steps = 0

    @property
    def state(self) -> np.ndarray:
        """The joint positions, shape (m,)."""
        return self._q

    def apply(self, u: np.ndarray, duration: float) -> np.ndarray:
        """Hold the joint velocities ``u`` (shape (m,)) for ``duration`` seconds."""
        self._q = self._q + duration * u
        self.steps += 1
        return self._q

    def report(self) -> dict[str, Any]:
        """The step count."""
        return {"executor_steps": self.steps}


def make_executor(
    name: str, scene: Scene | None, robot: ControlledRobot, initial: ControlState, dt: float
) -> Executor:
    """An executor by registered name, starting at ``initial`` (``scene`` None: open floor)."""
    return EXECUTORS.get(name)(scene, robot, initial, dt)
