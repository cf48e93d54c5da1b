"""The ``hocil`` command line: ``plan``, ``run``, ``learn`` and ``bench``.

``hocil plan WORLD [--out DIR] [--planner NAME] [--time SECONDS] [--seed N]``

``hocil run [WORLD] [--out DIR] [--solver NAME] [--check-solver]
[--executor NAME] [--source NAME] [--demos FILE ... | --model FILE] ...``

``hocil learn KIND (DEMOS ... | --from-world WORLD) --out MODEL [--components K]
[--kernels N] [--seed S]``

``hocil bench SUITE... [--planners ...] [--runs N] [--time T] ...``

Each subcommand is a thin module (:mod:`hocil.cli.plan`, :mod:`hocil.cli.run`,
:mod:`hocil.cli.learn`, :mod:`hocil.cli.bench`) over the pipeline. Bad input
raises a typed exception; :func:`main` turns it into one line on stderr and
the exit code of the one table :data:`hocil.cli.exit_codes.EXIT_CODES`
(documented there and in the README).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from hocil import __version__
from hocil.cli import bench, learn, plan, run
from hocil.cli.exit_codes import (
    EXIT_CONTACT,
    EXIT_CRITERION,
    EXIT_GOAL_MISSED,
    EXIT_INTERNAL,
    EXIT_INVALID_INPUT,
    EXIT_INVALID_QUERY,
    EXIT_INVALID_WORLD,
    EXIT_NO_SOLUTION,
    EXIT_OK,
    EXIT_TIMING,
    EXIT_TRACKING_FAULT,
    EXIT_USAGE,
    classify,
)
from hocil.errors import HocilError, OutputError
from hocil.io import output_folder

__all__ = [
    "EXIT_CONTACT",
    "EXIT_CRITERION",
    "EXIT_GOAL_MISSED",
    "EXIT_INTERNAL",
    "EXIT_INVALID_INPUT",
    "EXIT_INVALID_QUERY",
    "EXIT_INVALID_WORLD",
    "EXIT_NO_SOLUTION",
    "EXIT_OK",
    "EXIT_TIMING",
    "EXIT_TRACKING_FAULT",
    "EXIT_USAGE",
    "build_parser",
    "console_main",
    "main",
]


def build_parser() -> argparse.ArgumentParser:
    """The ``hocil`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="hocil", description="Hierarchical Optimization Control and Imitation Learning"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="print the Python traceback of an internal error (a bug in hocil)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (plan, run, learn, bench):
        command.add_parser(sub)
    return parser


def _quiet_ompl() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hocil`` console script; returns the exit code (never raises).

    A usage error is printed by argparse and returned as :data:`EXIT_USAGE`.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error it has printed (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    _quiet_ompl()
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    source = _input_file(args)
    try:
        _check_outputs(args)
        return int(args.handler(args))
    except HocilError as exc:
        code, label = classify(exc)
        message = str(exc)
        if exc.file is None and source and not message.startswith(source):
            message = f"{source}: {message}"  # e.g. an invalid query names its world file
        print(f"{label}: {message}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as exc:  # the last line of defence: a bug, not bad input
        if args.debug:
            traceback.print_exc()
        detail = " ".join(str(exc).split())[:300]
        print(
            f"internal error in {source or args.command}: {type(exc).__name__}: {detail} "
            f"(this is a bug in hocil {__version__}; please report it with the command and "
            "its input files; --debug prints the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse an unwritable ``--out`` before any work (:class:`~hocil.errors.OutputError`)."""
    out = getattr(args, "out", None)
    if out is None or getattr(args, "compare", None):
        return
    if args.command == "learn":  # --out and --save-demos are files
        for file in (out, getattr(args, "save_demos", None)):
            if file is not None:
                if Path(file).is_dir():
                    raise OutputError(file, "is a folder; give the file to write")
                output_folder(Path(file).parent)
    else:
        output_folder(out)


#: Attributes of the parsed arguments that name a command's input file, in order.
_INPUT_ARGUMENTS = ("world", "from_world", "suites", "demos", "model")


def _input_file(args: argparse.Namespace) -> str:
    """The input file a command reads (for messages), or ``""``."""
    for name in _INPUT_ARGUMENTS:
        value = getattr(args, name, None)
        if isinstance(value, (list, tuple)):
            value = value[0] if value else None
        if value:
            return str(value)
    return ""


def console_main() -> None:
    """Console-script wrapper: exit without interpreter teardown.

    nanobind prints harmless "leaked instance" reports when OMPL's bindings are
    torn down at exit (NOTES.md); every output file is closed by then, so the
    process exits directly and the user does not see them.
    """
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
