"""Typed exceptions of :mod:`hocil_plan.bench`.

Bad input (a malformed scene, a suite that names nothing, settings that do
not match the benchmark being resumed) raises; an expected failure of one run
(no solution, a crash of a planner) is a status on its record.
"""

from __future__ import annotations

from hocil_plan.errors import HocilError, WorldFileError


class BenchError(HocilError):
    """Root of the benchmark tool's exceptions."""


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
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class SceneFileError(WorldFileError):
    """A MoveIt planning scene, motion plan request or ``robot.yaml`` is malformed.

    A subclass of :class:`~hocil_plan.errors.WorldFileError`, so callers that
    handle bad world files (the CLI's exit code 3) handle bad scenes too.
    ``file`` is the offending YAML file and ``field`` the dotted path of the
    offending field, e.g. ``world.collision_objects[2].primitives[0].dimensions``.
    """
