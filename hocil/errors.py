"""The exceptions of hocil: one root, one root per domain, and the fields a user needs.

Expected failures are statuses on result objects, not exceptions: no path
within the time limit (:class:`hocil_plan.planning.PlanStatus`), a solver that
did not converge (``SolverResult.converged``), a scenario criterion that
failed (``ScenarioResult.ok``). Exceptions are reserved for misuse and bad
input, and each carries the context needed to fix it.

Hierarchy::

    HocilError
    ├── InputError                  bad files and arguments
    │   ├── WorldFileError          (file, field, reason)
    │   │   └── SceneFileError      MoveIt scene / request / robot.yaml
    │   └── RobotModelError
    │       └── RobotFileError      (file, field, reason): URDF / SRDF
    ├── PlanningError
    │   ├── InvalidStateError       (role, reason, colliding_pairs)
    │   │   └── UnreachableGoalError
    │   ├── TimeParameterizationError
    │   ├── NonholonomicConversionError  (edge, reason)
    │   └── NoPlanError             (plan: the outcome, for saving)
    ├── ControlError                (time)
    │   ├── NonFiniteInputError
    │   ├── SingularJacobianError
    │   ├── InfeasibleQPError
    │   ├── SolverDivergedError     every solver's "left the finite numbers"
    │   ├── SimulationUnstableError
    │   ├── ScenarioSetupError      a scenario's targets cannot be reached
    │   └── ControlConfigError      bad parameters or data (also a ValueError)
    │       ├── SolverConfigError       solver parameters, warm-start sizes
    │       ├── SystemValidationError   a bounded linear system's blocks
    │       ├── MjcfConversionError     a robot MuJoCo cannot express
    │       └── ModelParameterError     robot / task / controller parameters
    ├── LearnError
    │   ├── DemonstrationError      (also a ValueError)
    │   ├── ModelFileError          (file, reason; also a ValueError)
    │   └── UnstableModelError      (report)
    └── BenchError
        ├── BenchConfigError
        └── SuiteError              (path, reason)

Every instance has the attributes ``file``, ``field``, ``value`` and
``reason`` (None or empty where they do not apply), so a caller can report
any of them uniformly; the command line maps classes to exit codes in one
table (:data:`hocil.cli.exit_codes.EXIT_CODES`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class HocilError(Exception):
    """Root of every exception raised by hocil.

    Parameters
    ----------
    message : str
        The full message.
    file, field : str, optional
        The offending file and the dotted path of the offending field.
    value : object, optional
        The offending value.
    reason : str, optional
        What was wrong, without the location (default: ``message``).
    """

    file: str | None = None
    field: str | None = None
    value: Any = None
    reason: str = ""

    def __init__(
        self,
        message: str = "",
        *,
        file: str | None = None,
        field: str | None = None,
        value: Any = None,
        reason: str | None = None,
    ) -> None:
        super().__init__(message)
        if file is not None:
            self.file = file
        if field is not None:
            self.field = field
        if value is not None:
            self.value = value
        self.reason = message if reason is None else reason


# --------------------------------------------------------------------------- input
class InputError(HocilError):
    """Root of bad input: files, fields and arguments."""


class WorldFileError(InputError):
    """A world (or scenario) file is malformed.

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
        where = f"field '{field}'" if field else "top level"
        super().__init__(f"{file}: {where}: {reason}", file=str(file), field=field, reason=reason)
        self.file = str(file)
        self.field = field


class SceneFileError(WorldFileError):
    """A MoveIt planning scene, motion plan request or ``robot.yaml`` is malformed.

    A subclass of :class:`WorldFileError`, so callers that handle bad world
    files (the CLI's exit code 3) handle bad scenes too. ``file`` is the
    offending YAML file and ``field`` the dotted path of the offending field,
    e.g. ``world.collision_objects[2].primitives[0].dimensions``.
    """


class OutputError(InputError):
    """An output path cannot be written (a file where a folder is needed, no permission, ...).

    Checked before any work starts, so a long run never ends unable to save.

    Attributes
    ----------
    file : str
        The output path.
    reason : str
        What is wrong.
    """

    def __init__(self, file: Any, reason: str) -> None:
        super().__init__(f"{file}: {reason}", file=str(file), reason=reason)
        self.file = str(file)


class RobotModelError(InputError):
    """A robot description (URDF/SRDF/built-in name) cannot be loaded."""


class RobotFileError(RobotModelError):
    """A URDF or SRDF file is malformed.

    A subclass of :class:`RobotModelError`; the command line reports it as
    an invalid input file (exit code 3, like a world file).

    Attributes
    ----------
    file : str
        Path of the offending file (``<built-in NAME>`` for a built-in robot).
    field : str
        The offending element and attribute, e.g. ``joint[elbow].limit.lower``,
        or the line of an XML syntax error; empty for the whole file.
    reason : str
        What was wrong.
    """

    def __init__(self, file: str, field: str, reason: str) -> None:
        where = f"{field}: " if field else ""
        super().__init__(f"{file}: {where}{reason}", file=str(file), field=field, reason=reason)
        self.file = str(file)
        self.field = field


# --------------------------------------------------------------------------- planning
class PlanningError(HocilError):
    """Root of the planning domain's exceptions (:mod:`hocil_plan`)."""


class InvalidStateError(PlanningError):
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
        self.colliding_pairs = list(colliding_pairs)
        msg = f"{role} configuration is invalid: {reason}"
        if self.colliding_pairs:
            pairs = ", ".join(f"{a} <-> {b}" for a, b in self.colliding_pairs[:6])
            more = len(self.colliding_pairs) - 6
            msg += f" (colliding: {pairs}{f', and {more} more' if more > 0 else ''})"
        super().__init__(msg, field=role, reason=reason)


class UnreachableGoalError(InvalidStateError):
    """Inverse kinematics found no valid configuration for an end-effector target."""

    def __init__(self, role: str, reason: str) -> None:
        super().__init__(role, reason)


class TimeParameterizationError(PlanningError):
    """A path could not be time-parameterised within the limits."""


class NonholonomicConversionError(PlanningError):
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
        prefix = f"edge {edge}: " if edge is not None else ""
        super().__init__(prefix + reason, value=edge, reason=reason)


class NoPlanError(PlanningError):
    """A source that plans produced no trajectory; carries the plan outcome for saving.

    Attributes
    ----------
    plan : object
        The :class:`hocil_plan.pipeline.PlanOutcome`, with its status and metrics.
    """

    def __init__(self, plan: Any) -> None:
        self.plan = plan
        super().__init__(f"no trajectory: {plan.status.value}", value=plan.status.value)


# --------------------------------------------------------------------------- control
class ControlError(HocilError):
    """Root of the control domain's exceptions: a fault of the reference, state or solver.

    Attributes
    ----------
    time : float or None
        Reference time (s) at which the fault occurred, when known.
    """

    def __init__(self, message: str, time: float | None = None, **fields: Any) -> None:
        self.time = time
        prefix = f"t = {time:.3f} s: " if time is not None else ""
        super().__init__(prefix + message, reason=message, **fields)


class NonFiniteInputError(ControlError):
    """A reference, state or QP datum is NaN or infinite."""


class SingularJacobianError(ControlError):
    """The task Jacobian stayed rank deficient while the reference needed the lost direction."""


class InfeasibleQPError(ControlError):
    """A tracking QP has no solution (e.g. an infeasible reference without the slack stage)."""


class SolverDivergedError(ControlError):
    """An iterative solver (a neural network) left the finite numbers; lower its step."""


class SimulationUnstableError(ControlError):
    """The physics simulation diverged (non-finite or exploding state)."""


class ScenarioSetupError(ControlError):
    """A scenario cannot be set up: its targets (or its start) cannot be reached."""


class ControlConfigError(ControlError, ValueError):
    """Bad parameters or data given to a control component (the message names them).

    Also a ``ValueError``, since it is bad input.
    """


class SolverConfigError(ControlConfigError):
    """A solver parameter is out of range, or a warm-start state does not fit the problem."""


class SystemValidationError(ControlConfigError):
    """A bounded linear system's block or an initial state has a bad shape or value."""


class MjcfConversionError(ControlConfigError):
    """The robot or world cannot be expressed as an MJCF model (the message says why)."""


class ModelParameterError(ControlConfigError):
    """A robot, task or controller parameter is invalid (MPA, OP-swab, sliding mode)."""


# --------------------------------------------------------------------------- learning
class LearnError(HocilError):
    """Root of the learning domain's exceptions (:mod:`hocil_learn`)."""


class DemonstrationError(LearnError, ValueError):
    """A demonstration (or a demonstration file) is unusable; the message says why.

    Also a ``ValueError``, since it is bad input.
    """


class ModelFileError(LearnError, ValueError):
    """A model file cannot be written or read; the message names the file and the problem.

    Attributes
    ----------
    file : str
        The model file.
    reason : str
        What is wrong.
    """

    def __init__(self, file: Any, reason: str) -> None:
        super().__init__(f"{file}: {reason}", file=str(file), reason=reason)
        self.file = str(file)


class UnstableModelError(LearnError):
    """A dynamical system violates the stability conditions of Eq. (4.40).

    Attributes
    ----------
    report : object
        The failed :class:`hocil_learn.ds.StabilityReport`.
    """

    def __init__(self, report: Any) -> None:
        self.report = report
        super().__init__(report.summary())


# --------------------------------------------------------------------------- bench
class BenchError(HocilError):
    """Root of the benchmark tool's exceptions.

    Bad input (a malformed scene, a suite that names nothing, settings that do
    not match the benchmark being resumed) raises; an expected failure of one
    run (no solution, a crash of a planner) is a status on its record.
    """


class BenchConfigError(BenchError):
    """The benchmark settings are invalid or conflict with an existing output folder."""


class SuiteError(BenchError):
    """A SUITE argument names no problem, or two problems share one id.

    Attributes
    ----------
    path : str
        The offending argument or file.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        super().__init__(f"{path}: {reason}", file=str(path), reason=reason)
