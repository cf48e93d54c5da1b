"""Exit codes of the ``hocil`` command line, and the one table from exceptions to codes.

====  ==========================================================
0     solved; outputs written
1     unexpected internal error (a bug: please report it)
2     bad command-line usage
3     invalid world file (the message names the file and the field)
4     invalid start or goal (out of limits, in collision, unreachable)
5     no solution within the time limit
6     the path could not be time-parameterised or certified (including
      a path the differential drive cannot follow, status "not drivable")
7     tracking stopped on a fault (singular Jacobian, NaN, infeasible
      QP, unstable simulation); the partial log is written
8     tracked, but the robot touched an obstacle (MuJoCo executor; for
      the learned sources dmp and ds also executed configurations in
      collision, since only a DMP's end-effector reference is kept off
      the obstacles, not the base and links)
9     invalid demonstration or model file, or demonstrations the model
      cannot be fitted to (the message names the file and the problem)
10    a scenario file ran, but one of its stated criteria failed (an
      error bound exceeded; the summary names it); outputs are written
====  ==========================================================

``hocil bench`` has its own codes (:mod:`hocil.cli.bench`).
"""

from __future__ import annotations

from hocil.errors import (
    BenchConfigError,
    ControlError,
    DemonstrationError,
    HocilError,
    InvalidStateError,
    ModelFileError,
    NonholonomicConversionError,
    NoPlanError,
    OutputError,
    RobotFileError,
    RobotModelError,
    SuiteError,
    TimeParameterizationError,
    UnstableModelError,
    WorldFileError,
)

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INVALID_WORLD = 3
EXIT_INVALID_QUERY = 4
EXIT_NO_SOLUTION = 5
EXIT_TIMING = 6
EXIT_TRACKING_FAULT = 7
EXIT_CONTACT = 8
EXIT_INVALID_INPUT = 9
EXIT_CRITERION = 10
EXIT_GOAL_MISSED = 11

#: Exception class -> (exit code, message prefix). The most specific class of
#: an exception's MRO that is listed decides (see :func:`classify`).
EXIT_CODES: dict[type[HocilError], tuple[int, str]] = {
    WorldFileError: (EXIT_INVALID_WORLD, "invalid world file"),
    RobotFileError: (EXIT_INVALID_WORLD, "invalid robot file"),
    OutputError: (EXIT_USAGE, "cannot write the outputs"),
    RobotModelError: (EXIT_USAGE, "invalid robot"),
    InvalidStateError: (EXIT_INVALID_QUERY, "invalid query"),
    NoPlanError: (EXIT_NO_SOLUTION, "no solution"),
    TimeParameterizationError: (EXIT_TIMING, "time parameterisation failed"),
    NonholonomicConversionError: (EXIT_TIMING, "the path cannot be driven"),
    ControlError: (EXIT_TRACKING_FAULT, "tracking stopped"),
    DemonstrationError: (EXIT_INVALID_INPUT, "invalid demonstrations"),
    ModelFileError: (EXIT_INVALID_INPUT, "invalid model file"),
    UnstableModelError: (EXIT_INVALID_INPUT, "cannot fit a stable dynamical system"),
    BenchConfigError: (EXIT_USAGE, "invalid benchmark settings"),
    SuiteError: (EXIT_INVALID_WORLD, "invalid suite"),
}


def classify(exc: BaseException) -> tuple[int, str]:
    """The exit code and message prefix of ``exc``.

    Walks the exception's MRO, so a subclass listed in :data:`EXIT_CODES`
    (``SceneFileError`` under ``WorldFileError``) gets its parent's entry; a
    ``HocilError`` not in the table is bad usage, anything else a bug.
    """
    for cls in type(exc).__mro__:
        if cls in EXIT_CODES:
            return EXIT_CODES[cls]  # type: ignore[index]
    if isinstance(exc, (HocilError, ValueError)):
        return EXIT_USAGE, "hocil"
    return EXIT_INTERNAL, "internal error"
