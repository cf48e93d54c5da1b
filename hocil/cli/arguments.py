"""Bounded numeric command-line options (argparse ``type=`` callables).

Every number a user types is checked against the same ranges as the world
file's fields (:data:`hocil.world.PLANNER_RANGES`), so ``--time 1e12`` is a
usage error (exit 2) naming the option, never an allocation of terabytes.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from hocil.world import PLANNER_RANGES

#: ``--seed`` range (the planner's seed range: OMPL's RNG takes 32 bits).
SEED_RANGE = (int(PLANNER_RANGES["seed"][0]), int(PLANNER_RANGES["seed"][1]))
#: ``--time`` range, s.
TIME_RANGE = PLANNER_RANGES["time_limit"]
#: ``--iterations`` range.
ITERATION_RANGE = (
    int(PLANNER_RANGES["max_iterations"][0]),
    int(PLANNER_RANGES["max_iterations"][1]),
)


def real(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An option type: a finite float in ``[low, high]``."""
    suffix = f" {unit}" if unit else ""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(
                f"must be in [{low:g}, {high:g}]{suffix}, got {text.strip()[:40]}"
            )
        return value

    return parse


def integer(low: int, high: int) -> Callable[[str], int]:
    """An option type: an integer in ``[low, high]``."""

    def parse(text: str) -> int:
        stripped = text.strip()
        if len(stripped) > 20:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {stripped[:20]}...")
        try:
            value = int(stripped)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {value}")
        return value

    return parse


def seed() -> Callable[[str], int]:
    """The ``--seed`` option type."""
    return integer(*SEED_RANGE)


def time_limit() -> Callable[[str], float]:
    """The ``--time`` option type (a planning budget, s)."""
    return real(*TIME_RANGE, unit="s")


def iterations() -> Callable[[str], int]:
    """The ``--iterations`` option type."""
    return integer(*ITERATION_RANGE)
