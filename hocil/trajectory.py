"""Trajectories and the trajectory-source protocol, shared by every stage of the pipeline.

Data flow (``ARCHITECTURE.md``)::

    World -> TrajectorySource -> TaskTrajectory -> Tracker -> Executor -> Report

* :class:`JointTrajectory` is a time-parameterised joint-space trajectory,
  sampled and continuous (the planner's output after TOPPRA, Sec. 2.3.5).
* :class:`TaskTrajectory` is what the tracker follows: the end-effector
  reference ``r_d(t)``, ``r_dot_d(t)`` of Eq. (2.103) sampled at the control
  period, plus the joint-space reference it came from when there is one,
  and the configuration the robot starts in.
* :class:`TrajectorySource` is the one protocol of every source: the planner
  (:mod:`hocil_plan.source`), the thesis' predefined curves
  (:mod:`hocil_control.references`), and the learned DMPs and dynamical
  systems (:mod:`hocil_learn.source`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hocil.robot import RobotModel

#: ``times (M,) -> (q, qd, qdd)``, each of shape (M, n): a continuous trajectory.
Sampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def minimum_jerk(u: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk time law ``s = 10 u^3 - 15 u^4 + 6 u^5`` and its derivatives.

    Parameters
    ----------
    u : float or ndarray
        Normalised time, clipped to [0, 1] (at rest before 0 and after 1).

    Returns
    -------
    s, ds, dds : ndarray, shape of ``u``
        ``s(u)`` in [0, 1], ``ds/du`` and ``d2s/du2`` (zero at both ends).
    """
    t = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def sample_times(duration: float, dt: float) -> np.ndarray:
    """Times ``0, dt, ..., duration`` (rounded to whole periods), shape (K,), s.

    Raises
    ------
    ValueError
        If ``dt`` or ``duration`` is not positive and finite.
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"control period must be positive, got {dt}")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be positive, got {duration}")
    steps = round(duration / dt)
    return np.arange(steps + 1) * dt


@dataclass
class JointTrajectory:
    """A time-parameterised joint-space trajectory, sampled and continuous.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times, s, strictly increasing, ``t[0] = 0``, ``t[-1] = duration``.
    q : ndarray, shape (K, n)
        Positions at ``t``, rad or m.
    qd : ndarray, shape (K, n)
        Velocities at ``t``, rad/s or m/s.
    qdd : ndarray, shape (K, n)
        Accelerations at ``t``, rad/s^2 or m/s^2 (a piecewise constant path
        acceleration jumps at gridpoints; the right-hand value is given, the
        left-hand one at the final time).
    joint_names : tuple of str
        Coordinate names, length n.
    duration : float
        Total time, s.
    timed_path : callable or None
        The continuous trajectory, ``times -> (q, qd, qdd)``
        (:class:`hocil_plan.timing.TimedSplinePath`); None for a trajectory
        that stays put.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    joint_names: tuple[str, ...]
    duration: float
    timed_path: Sampler | None = field(default=None, repr=False, compare=False)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the continuous trajectory.

        Parameters
        ----------
        times : ndarray, shape (M,)
            Times, s. Before 0 and after ``duration`` the robot rests at the
            first / last configuration (zero velocity and acceleration).

        Returns
        -------
        q, qd, qdd : ndarray, shape (M, n)
            Positions (rad or m), velocities (per s) and accelerations (per s^2).
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        if self.timed_path is None:
            q = np.repeat(self.q[:1], len(t), axis=0)
            return q, np.zeros_like(q), np.zeros_like(q)
        return self.timed_path(t)


@dataclass
class TaskTrajectory:
    """A reference for the tracker, sampled at the control period.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times, s, ``t[k] = k * dt``.
    position : ndarray, shape (K, 3)
        End-effector reference ``r_d``, m.
    velocity : ndarray, shape (K, 3)
        ``r_dot_d``, m/s.
    initial_configuration : ndarray, shape (n_q,)
        Where the robot starts (planning coordinates).
    q : ndarray, shape (K, n_q), optional
        Joint-space reference the task reference came from (planner).
    qd : ndarray, shape (K, n_q), optional
        Its velocity.
    source : str
        Source name (``planner``, ``circle``, ...).
    parameters : dict
        Source parameters, for reports.

    Raises
    ------
    ValueError
        If there are fewer than 2 samples, a shape is wrong or a sample is
        NaN or infinite (the message names the array and the time).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    initial_configuration: np.ndarray
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    source: str = ""
    parameters: dict[str, float | str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        k = self.t.shape[0]
        if k < 2:
            raise ValueError(f"{self.source} reference needs at least 2 samples, got {k}")
        for name in ("position", "velocity"):
            arr = getattr(self, name)
            if arr.shape != (k, 3):
                raise ValueError(
                    f"{self.source} reference: {name} has shape {arr.shape}, expected ({k}, 3)"
                )
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                when = self.t[np.argmax(bad)]
                raise ValueError(
                    f"{self.source} reference: {name} is NaN or infinite at t = {when:.3f} s"
                )

    @property
    def duration(self) -> float:
        """Length of the reference, s."""
        return float(self.t[-1])

    @property
    def period(self) -> float:
        """Sample period, s."""
        return float(self.t[1] - self.t[0])


@runtime_checkable
class TrajectorySource(Protocol):
    """Anything that produces a task reference at a given control period.

    Attributes
    ----------
    name : str
        The source's registered name (``planner``, ``circle``, ``dmp``, ...).
    """

    name: str

    def trajectory(self, control_period: float) -> TaskTrajectory:
        """The reference sampled every ``control_period`` seconds."""
        ...

    def report(self) -> Mapping[str, Any]:
        """What the report should say about this source (after :meth:`trajectory`)."""
        ...


def task_reference(
    robot: RobotModel,
    trajectory: JointTrajectory,
    control_period: float,
    hold: float = 0.5,
    name: str = "planner",
) -> TaskTrajectory:
    """The end-effector reference of a joint-space trajectory.

    ``r_d = p(q(t))`` and ``r_dot_d = J(q(t)) q_dot(t)``: the forward
    kinematics of the planned configurations, so a planned path is tracked
    in the task space exactly as in thesis Sec. 2.3.5. The joint-space
    reference is kept alongside.

    Parameters
    ----------
    robot : RobotModel
        Kinematics (planning coordinates).
    trajectory : JointTrajectory
        The timed plan.
    control_period : float
        Sample period, s.
    hold : float
        Extra time at the final point, s, so the tracker can settle.
    name : str
        Source name recorded in the reference.

    Returns
    -------
    TaskTrajectory
    """
    t = sample_times(trajectory.duration + hold, control_period)
    q, qd, _ = trajectory.sample(t)
    position = np.empty((t.shape[0], 3))
    velocity = np.empty((t.shape[0], 3))
    for k in range(t.shape[0]):
        position[k] = robot.ee_position(q[k])
        velocity[k] = robot.ee_jacobian(q[k])[:3] @ qd[k]
    return TaskTrajectory(
        t=t,
        position=position,
        velocity=velocity,
        initial_configuration=q[0].copy(),
        q=q,
        qd=qd,
        source=name,
        parameters={"duration": trajectory.duration, "hold": hold},
    )
