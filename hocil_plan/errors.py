"""Typed exceptions of :mod:`hocil_plan`.

Expected failures (no path within the time limit, a time parameterisation that
TOPPRA reports as infeasible) are reported as statuses on result objects.
Exceptions are reserved for misuse and bad input; each carries the context a
user needs to fix it (the file, the field, the colliding pair, ...).
"""

from __future__ import annotations

from collections.abc import Sequence


class HocilError(Exception):
    """Root of every exception raised by hocil."""


class WorldFileError(HocilError):
    """A world file is malformed.

    Attributes
    ----------
    file : str
        Path of the offending file.
    field : str
        Dotted path of the offending field, e.g. ``obstacles[2].size``.
    reason : str
        What was wrong.
    """

    def __init__(self, file: str, field: str, reason: str) -> None:
        self.file = file
        self.field = field
        self.reason = reason
        where = f"field '{field}'" if field else "top level"
        super().__init__(f"{file}: {where}: {reason}")


class RobotModelError(HocilError):
    """A robot description (URDF/SRDF/built-in name) cannot be loaded."""


class InvalidStateError(HocilError):
    """A start or goal configuration is invalid.

    Attributes
    ----------
    role : str
        ``"start"`` or ``"goal"``.
    reason : str
        Why it is invalid.
    colliding_pairs : list of tuple of str
        The colliding geometry pairs, if the state is in collision.
    """

    def __init__(
        self, role: str, reason: str, colliding_pairs: Sequence[tuple[str, str]] = ()
    ) -> None:
        self.role = role
        self.reason = reason
        self.colliding_pairs = list(colliding_pairs)
        msg = f"{role} configuration is invalid: {reason}"
        if self.colliding_pairs:
            pairs = ", ".join(f"{a} <-> {b}" for a, b in self.colliding_pairs[:6])
            more = len(self.colliding_pairs) - 6
            msg += f" (colliding: {pairs}{f', and {more} more' if more > 0 else ''})"
        super().__init__(msg)


class UnreachableGoalError(InvalidStateError):
    """Inverse kinematics found no valid configuration for an end-effector target."""

    def __init__(self, role: str, reason: str) -> None:
        super().__init__(role, reason)


class TimeParameterizationError(HocilError):
    """A path could not be time-parameterised within the limits."""


class NonholonomicConversionError(HocilError):
    """A path cannot be turned into a differential-drive path (bad input or a blocked edge).

    :func:`hocil_plan.nonholonomic.convert_to_drive` reports a blocked edge as
    a status on its result; :meth:`hocil_plan.nonholonomic.DrivePath.require`
    raises this error for it, and bad input raises it directly.

    Attributes
    ----------
    edge : int or None
        Index of the offending edge of the planned path (edge k joins
        waypoints k and k + 1), when there is one.
    reason : str
        What went wrong.
    """

    def __init__(self, reason: str, edge: int | None = None) -> None:
        self.edge = edge
        self.reason = reason
        prefix = f"edge {edge}: " if edge is not None else ""
        super().__init__(prefix + reason)


class ControlError(HocilError):
    """Tracking failed: a fault of the reference, the robot state or the solver.

    Attributes
    ----------
    time : float or None
        Reference time (s) at which the fault occurred, when known.
    """

    def __init__(self, message: str, time: float | None = None) -> None:
        self.time = time
        prefix = f"t = {time:.3f} s: " if time is not None else ""
        super().__init__(prefix + message)


class NonFiniteInputError(ControlError):
    """A reference, state or QP datum is NaN or infinite."""


class SingularJacobianError(ControlError):
    """The task Jacobian stayed rank deficient while the reference needed the lost direction."""


class InfeasibleQPError(ControlError):
    """A tracking QP has no solution (e.g. an infeasible reference without the slack stage)."""


class SolverDivergedError(ControlError):
    """An iterative solver (the TNN) left the finite numbers; lower its step."""


class SimulationUnstableError(ControlError):
    """The physics simulation diverged (non-finite or exploding state)."""
