"""The one control loop: reference sample, controller, executor, record, every period.

Thesis Secs. 2.1.5, 2.2.4 and 2.3.5 run their controllers the same way, one
control period after another::

    state = executor.state
    for each period k at time t:
        command = controller.step(state, reference(k, t), t)
        record(k, t, state, command)
        state = executor.apply(command.command, dt)

:func:`run_loop` is that loop for every run of the package: the main run's
tracker (:func:`hocil_control.tracking.track`, the mobile manipulator with a
kinematic or MuJoCo executor), the RAMIS and OP-swab scenarios (their
multi-task controllers with a :class:`~hocil_control.executors.JointIntegrator`)
and, by the same protocols, a torque controller stepping a MuJoCo plant. A
:class:`Controller` is anything with ``name``, ``reset()`` and
``step(state, reference, t)`` returning an object with a ``command``; an
executor is the :class:`~hocil_control.executors.Executor` protocol. What a
run logs is the caller's ``record`` callback (its own arrays), so the loop
neither copies nor interprets the figures.

A :class:`~hocil.errors.ControlError` raised by the controller or the
executor ends the loop: :class:`LoopOutcome` reports how many periods were
recorded and the fault, so a partial log can still be saved (the main run
writes it; a scenario re-raises it, :meth:`LoopOutcome.raise_fault`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from hocil.errors import ControlError

S = TypeVar("S")
S_co = TypeVar("S_co", covariant=True)
S_contra = TypeVar("S_contra", contravariant=True)
R_contra = TypeVar("R_contra", contravariant=True)
C = TypeVar("C", bound="Commanded")
C_co = TypeVar("C_co", covariant=True)


class Commanded(Protocol):
    """What a controller's step returns: at least the command to execute."""

    @property
    def command(self) -> Any:
        """The command held over the next period (joint velocities, torques)."""
        ...


class Controller(Protocol[S_contra, R_contra, C_co]):
    """One control period at a time: ``step(state, reference sample, t) -> output``."""

    name: str

    def reset(self) -> None:
        """Forget warm starts and timers before a run."""
        ...

    def step(self, state: S_contra, reference: R_contra, t: float) -> C_co:
        """The output of the period starting at ``t`` (s), with its ``command``."""
        ...


class Plant(Protocol[S_co]):
    """The executor side of the loop (:class:`hocil_control.executors.Executor`)."""

    @property
    def state(self) -> S_co:
        """The current state."""
        ...

    def apply(self, u: Any, duration: float) -> S_co:
        """Hold ``u`` for ``duration`` seconds; return the new state."""
        ...


@dataclass
class LoopOutcome:
    """How a run of :func:`run_loop` ended.

    Attributes
    ----------
    periods : int
        Periods recorded (all of them unless a fault stopped the run).
    fault : ControlError or None
        The fault that stopped the run.
    """

    periods: int
    fault: ControlError | None = None

    def raise_fault(self) -> None:
        """Re-raise the fault, if any (for runs that must not continue past one)."""
        if self.fault is not None:
            raise self.fault


def run_loop(
    controller: Controller[S, Any, C],
    executor: Plant[S],
    times: np.ndarray,
    dt: float,
    reference: Callable[[int, float], Any],
    record: Callable[[int, float, S, C], None],
    progress: Callable[[float], None] | None = None,
    reset: bool = True,
    finished: Callable[[], bool] | None = None,
) -> LoopOutcome:
    """Run ``controller`` on ``executor`` at the instants ``times``, one period ``dt`` each.

    Parameters
    ----------
    controller : Controller
        Its ``step(state, reference(k, t), t)`` gives the period's output.
    executor : Plant
        Holds the output's ``command`` for ``dt`` seconds per period.
    times : ndarray, shape (K,)
        Period start times, s.
    dt : float
        Control period, s.
    reference : callable
        ``reference(k, t)``: the reference sample of period ``k``.
    record : callable
        ``record(k, t, state, output)``: called once per period, before the
        command is executed (``state`` is the period's starting state).
    progress : callable, optional
        Called with the fraction done, every 1 % of the periods.
    reset : bool
        Reset the controller first.
    finished : callable, optional
        Asked after every period; True ends the run there (a reference
        whose clock was slowed ends when it does, before ``times`` runs out).

    Returns
    -------
    LoopOutcome
        The number of recorded periods and the fault, if a controller or
        executor fault (:class:`~hocil.errors.ControlError`) stopped the run.
    """
    if reset:
        controller.reset()
    K = int(times.shape[0])
    every = max(1, K // 100)
    state = executor.state
    for k in range(K):
        t = float(times[k])
        try:
            output = controller.step(state, reference(k, t), t)
        except ControlError as exc:
            return LoopOutcome(k, exc)
        record(k, t, state, output)
        try:
            state = executor.apply(output.command, dt)
        except ControlError as exc:
            return LoopOutcome(k + 1, exc)
        if progress is not None and k % every == 0:
            progress(k / K)
        if finished is not None and finished():
            return LoopOutcome(k + 1)
    return LoopOutcome(K)


class Recorder:
    """Preallocated per-period arrays, filled by index (a ``record`` helper).

    Parameters
    ----------
    periods : int
        K.
    shapes : dict
        Name -> per-period shape (``()`` for scalars); arrays start as NaN
        (``int`` ones as 0, ``object`` ones as None).
    dtypes : dict, optional
        Name -> dtype (default float).
    """

    def __init__(
        self,
        periods: int,
        shapes: dict[str, tuple[int, ...]],
        dtypes: dict[str, Any] | None = None,
    ) -> None:
        dtypes = dtypes or {}
        self.arrays: dict[str, np.ndarray] = {}
        for name, shape in shapes.items():
            dtype = dtypes.get(name, float)
            fill: Any = np.nan if np.dtype(dtype).kind == "f" else 0
            if np.dtype(dtype).kind == "O":
                fill = None
            self.arrays[name] = np.full((periods, *shape), fill, dtype=dtype)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def trimmed(self, periods: int) -> dict[str, np.ndarray]:
        """The first ``periods`` rows of every array."""
        return {name: values[:periods] for name, values in self.arrays.items()}


__all__ = ["Commanded", "Controller", "LoopOutcome", "Plant", "Recorder", "run_loop"]
