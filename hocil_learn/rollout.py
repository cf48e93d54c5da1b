"""One roll-out signature and one roll-out result for every learned model.

Every model of :mod:`hocil_learn` (the DMPs of :mod:`hocil_learn.dmp`, the
dynamical system of :mod:`hocil_learn.ds`) implements :class:`RolloutModel`::

    model.configure(start=x0, goal=g)
    roll = model.rollout(dt, duration, tol=None)   # -> Rollout
    roll.t, roll.x, roll.xd, roll.xdd, roll.settled

* ``dt`` is the sample period (s); the samples are at ``t = k dt`` from
  ``t = 0`` (the configured start), ``round(duration / dt)`` steps
  (:func:`n_steps`);
* ``duration`` is the length (s); by default the model's own: a DMP's time
  constant ``tau``, 20 s for a dynamical system (which has none);
* ``tol``, if given, ends the roll-out at the first sample within ``tol`` (m)
  of the configured goal (:attr:`Rollout.settled` is then True).

The configured goal is read as ``model.goal`` and the start as
``model.start``. ``model.time_invariant`` says how a caller that wants the
whole motion rolls the model out: a time-invariant system (the dynamical
system) is integrated until it reaches its goal (``tol``), a primitive with a
time constant (a DMP) for a duration (it is at rest at the goal from a few
``tau`` on). :class:`hocil_learn.source.LearnedSource` uses nothing else.

Population roll-outs (many parameter vectors or starts at once: the policy of
:mod:`hocil_learn.policy`, the plants of :mod:`hocil_learn.stiffness`,
:meth:`hocil_learn.ds.GMMDynamicalSystem.rollout_batch`) return subclasses of
:class:`Rollout` whose arrays carry a population axis after the time axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = ["Rollout", "RolloutModel", "n_steps", "resample", "until_goal"]


@dataclass
class Rollout:
    """What a roll-out produced, sampled every ``dt`` from ``t = 0``.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times ``k dt``, s.
    x : ndarray, shape (T, d) (a population: (T, P, d))
        Positions, m (or data units).
    xd : ndarray, same shape as ``x``
        Velocities, m/s.
    xdd : ndarray, same shape as ``x``, optional
        Accelerations, m/s² (None for a first-order system, which has none).
    settled : bool
        The roll-out ended before ``duration`` because it reached the goal
        within ``tol`` (a population: every member did).
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray | None = None
    settled: bool = False

    @property
    def duration(self) -> float:
        """``t[-1]``, s."""
        return float(self.t[-1])


@runtime_checkable
class RolloutModel(Protocol):
    """A learned model that can be configured and rolled out (see the module docstring)."""

    #: Rolled out until it reaches its goal (True) or for a duration (False).
    time_invariant: ClassVar[bool]

    @property
    def n_dims_(self) -> int:
        """Dimension d of the positions."""
        ...

    @property
    def start(self) -> np.ndarray:
        """Configured start, shape (d,)."""
        ...

    @property
    def goal(self) -> np.ndarray:
        """Configured goal, shape (d,)."""
        ...

    def configure(self, *, start: np.ndarray | None = None, goal: np.ndarray | None = None) -> Any:
        """Set the start and the goal (None keeps the current one)."""
        ...

    def rollout(
        self, dt: float, duration: float | None = None, *, tol: float | None = None
    ) -> Rollout:
        """Integrate from the configured start (see the module docstring)."""
        ...


def n_steps(dt: float, duration: float) -> int:
    """Steps of a roll-out of ``duration`` s at ``dt`` s: ``max(1, round(duration / dt))``.

    Raises
    ------
    ValueError
        If ``dt`` or ``duration`` is not positive and finite.
    """
    for name, value in (("dt", dt), ("duration", duration)):
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive and finite, got {value}")
    return max(1, round(float(duration) / float(dt)))


def until_goal(x: np.ndarray, goal: np.ndarray, tol: float | None) -> tuple[int, bool]:
    """Samples to keep of a path ``x`` (T, d) that stops within ``tol`` of ``goal``.

    Returns
    -------
    count : int
        ``T``, or one more than the index of the first sample closer than
        ``tol`` to ``goal``.
    settled : bool
        Whether such a sample exists.

    Raises
    ------
    ValueError
        If ``tol`` is given and not positive.
    """
    if tol is None:
        return x.shape[0], False
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be positive and finite, got {tol}")
    inside = np.linalg.norm(x - goal, axis=1) < tol
    if not inside.any():
        return x.shape[0], False
    return int(np.argmax(inside)) + 1, True


def resample(roll: Rollout, times: np.ndarray) -> np.ndarray:
    """A single roll-out's positions linearly interpolated at ``times`` (s), shape (N, d)."""
    return np.column_stack([np.interp(times, roll.t, roll.x[:, j]) for j in range(roll.x.shape[1])])
