"""What every scenario returns, and the interface a scenario module provides.

A scenario is a self-contained control experiment of the thesis (the RAMIS
surgical tasks of Sec. 2.2.4, OP-swab sampling of Sec. 2.1.5, fuzzy
sliding-mode control of Sec. 3.2.3). It is described by a YAML file with a
top-level ``scenario:`` mapping whose ``type:`` selects the module, and run by
``hocil run FILE`` like a planning world.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from hocil.errors import ControlConfigError
from hocil.fields import FieldReader
from hocil.report import Report


@dataclass
class ScenarioResult:
    """Outcome of one scenario run.

    Attributes
    ----------
    name : str
        Scenario name (its file stem or the ``name:`` field).
    metrics : dict
        JSON-serialisable figures; ``hocil run`` writes them to
        ``metrics.json``.
    summary : list of str
        Lines printed to the terminal.
    ok : bool
        False when one of the scenario's stated acceptance criteria failed
        (an error bound exceeded, a collision); ``hocil run`` then exits with
        a non-zero code.
    files : list of Path
        Files the scenario wrote into the output folder.
    report : Report, optional
        The typed report ``metrics`` was written from (:mod:`hocil.report`).
    """

    name: str
    metrics: dict[str, Any]
    summary: list[str]
    ok: bool = True
    files: list[Path] = field(default_factory=list)
    report: Report | None = None


class ScenarioModule(Protocol):
    """The functions a scenario module exposes (checked by the registry)."""

    TYPE: str

    def parse(self, rd: FieldReader, section: Mapping[str, Any], path: str, folder: Path) -> Any:
        """Validate the ``scenario:`` mapping into the module's config dataclass."""
        ...

    def run(
        self,
        config: Any,
        out_dir: Path | None,
        *,
        progress: Callable[[float], None] | None = None,
    ) -> ScenarioResult:
        """Run the scenario; write plots and CSV into ``out_dir`` when given."""
        ...


def part_progress(
    progress: Callable[[float], None] | None, index: int, count: int
) -> Callable[[float], None] | None:
    """The progress callback of run ``index`` of ``count``, reporting into ``progress``."""
    if progress is None:
        return None
    report = progress

    def part(fraction: float) -> None:
        report((index + fraction) / count)

    return part


# --------------------------------------------------------------------------- bounds
# Every number of a scenario file is finite and within a range that every
# later stage can afford: no overflow in the dynamics, no run whose recorded
# time series would not fit in memory. The modules' docstrings name the
# bound of each key.

#: Longest duration (a run, a hold, a segment, a time constant), s.
MAX_DURATION = 1.0e4
#: Shortest and longest control period (time step), s.
MIN_PERIOD, MAX_PERIOD = 1.0e-6, 1.0
#: Most control periods of one run (duration / period): each run records its
#: time series every period, a few hundred bytes per period and controller.
MAX_PERIODS = 1_000_000
#: Largest gain or weight (1/s, 1/s^2, N/m, dimensionless weights).
MAX_GAIN = 1.0e9
#: Largest gain of a neural network (``beta``, ``mu``), 1/s: the networks'
#: step count per period grows with it.
MAX_NETWORK_GAIN = 1.0e6
#: Largest magnitude of a workspace position, m.
MAX_POSITION = 10.0
#: Largest geometric length (a path, an opening, an offset, a tolerance), m.
MAX_LENGTH = 1.0
#: Largest joint offset, rad.
MAX_ANGLE = 2.0 * math.pi
#: Largest count (periods between two checks, solver steps).
MAX_COUNT = 10_000_000
#: Most steps of a neural network per control period (network time / step).
MAX_NETWORK_STEPS = 10_000
#: Bounds of the numbers of a solver section (``vprnn: {dt: ...}``) by field
#: name; any other field: :data:`MAX_GAIN` in magnitude (floats) or
#: ``[0, MAX_COUNT]`` (integers).
SOLVER_FIELD_BOUNDS: dict[str, tuple[float, float]] = {
    "dt": (1.0e-7, MAX_PERIOD),  # s of network time per step
    "mu": (0.0, MAX_NETWORK_GAIN),
    "beta": (0.0, MAX_NETWORK_GAIN),
    "gain_cap": (0.0, 1.0e12),
    "max_steps": (1, MAX_COUNT),
    "steps_per_period": (1, 10_000),
    "online_extra_blocks": (0, 10),
    "backtracking": (0, 64),
    "check_every": (1, MAX_COUNT),
}


def bounded(rd: FieldReader, value: Any, path: str, high: float, *, zero: bool = False) -> float:
    """A number in ``(0, high]`` (``[0, high]`` with ``zero``)."""
    v = rd.number(value, path, positive=not zero, nonneg=zero)
    if v > high:
        raise rd.fail(path, f"must be at most {high:g}, got {v:g}")
    return v


def duration(rd: FieldReader, value: Any, path: str, *, zero: bool = False) -> float:
    """A duration in ``(0, MAX_DURATION]`` s (``[0, ...]`` with ``zero``)."""
    return bounded(rd, value, path, MAX_DURATION, zero=zero)


def period(rd: FieldReader, value: Any, path: str) -> float:
    """A control period in ``[MIN_PERIOD, MAX_PERIOD]`` s."""
    return rd.number(value, path, low=MIN_PERIOD, high=MAX_PERIOD)


def gain(
    rd: FieldReader, value: Any, path: str, *, zero: bool = False, high: float = MAX_GAIN
) -> float:
    """A gain or weight in ``(0, high]`` (``[0, high]`` with ``zero``)."""
    return bounded(rd, value, path, high, zero=zero)


def length(rd: FieldReader, value: Any, path: str, *, high: float = MAX_LENGTH) -> float:
    """A length or tolerance in ``(0, high]`` m."""
    return bounded(rd, value, path, high)


def position(rd: FieldReader, value: Any, path: str, bound: float = MAX_POSITION) -> Any:
    """Three numbers within ``[-bound, bound]`` (m), shape (3,)."""
    return rd.vector(value, path, 3, low=-bound, high=bound)


def count(
    rd: FieldReader, value: Any, path: str, minimum: int = 1, maximum: int = MAX_COUNT
) -> int:
    """An integer in ``[minimum, maximum]``."""
    return rd.integer(value, path, minimum=minimum, maximum=maximum)


def check_periods(rd: FieldReader, path: str, run_time: float, step: float) -> None:
    """Refuse a run of more than :data:`MAX_PERIODS` control periods (naming ``path``)."""
    periods = run_time / step
    if periods > MAX_PERIODS:
        raise rd.fail(
            path,
            f"a run of {run_time:g} s at a period of {step:g} s has {periods:.4g} periods "
            f"(at most {MAX_PERIODS}); lengthen the period or shorten the run",
        )


def check_network_steps(
    rd: FieldReader, path: str, network_time: float, solvers: Mapping[str, Mapping[str, Any]]
) -> None:
    """Refuse a solver step ``dt`` that needs more than :data:`MAX_NETWORK_STEPS` per period.

    ``network_time`` is the network time integrated per control period, s;
    ``solvers`` maps a solver section's name (under ``path``) to its fields.
    """
    for kind, fields in solvers.items():
        step = fields.get("dt")
        if step is None:
            continue
        steps = math.ceil(network_time / float(step))
        if steps > MAX_NETWORK_STEPS:
            raise rd.fail(
                f"{path}.{kind}.dt" if path else f"{kind}.dt",
                f"a network step of {float(step):g} s takes {steps} steps per control period "
                f"of {network_time:g} s (at most {MAX_NETWORK_STEPS})",
            )


# --------------------------------------------------------------------------- parsing helpers
def controller_names(
    rd: FieldReader, value: Any, path: str, known: Sequence[str], allow_empty: bool = False
) -> tuple[str, ...]:
    """A list of distinct controller names from ``known`` (a scenario's ``controllers:``).

    Raises
    ------
    WorldFileError
        Naming the offending entry: not a list, empty, unknown or repeated.
    """
    if not isinstance(value, (list, tuple)) or (not value and not allow_empty):
        raise rd.fail(path, f"expected a non-empty list of controller names, got {value!r}")
    names: list[str] = []
    for i, item in enumerate(value):
        name = rd.string(item, f"{path}[{i}]")
        if name not in known:
            raise rd.fail(f"{path}[{i}]", f"unknown controller {name!r}; known: {', '.join(known)}")
        if name in names:
            raise rd.fail(f"{path}[{i}]", f"controller {name!r} is listed twice")
        names.append(name)
    return tuple(names)


def solver_section(
    rd: FieldReader,
    value: Any,
    path: str,
    solver: str,
    defaults: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """A scenario's section of fields of a registered solver's configuration class.

    The names are checked against the class's fields, the numbers against
    :data:`SOLVER_FIELD_BOUNDS`, the values by building the configuration
    once here (over ``defaults``, the scenario-level values the section may
    override), so a bad value is reported as this file's field, not at run
    time.

    Raises
    ------
    WorldFileError
        Naming the field: an unknown name, a wrong type, a rejected value.
    """
    cls = _config_class(solver)
    kinds = {f.name: f.type for f in dataclasses.fields(cls)} if cls is not None else {}
    section = rd.mapping(value, path, tuple(kinds))
    out: dict[str, Any] = {}
    for key, item in section.items():
        low, high = SOLVER_FIELD_BOUNDS.get(key, (None, None))
        if kinds[key] in ("str", str, "bool", bool):
            out[key] = item  # the configuration class checks them
        elif kinds[key] in ("int", int):
            out[key] = rd.integer(
                item,
                f"{path}.{key}",
                minimum=0 if low is None else int(low),
                maximum=MAX_COUNT if high is None else int(high),
            )
        else:
            out[key] = rd.number(
                item,
                f"{path}.{key}",
                low=-MAX_GAIN if low is None else low,
                high=MAX_GAIN if high is None else high,
            )
    check_solver_config(rd, path, solver, {**(defaults or {}), **out})
    return out


def check_solver_config(rd: FieldReader, path: str, solver: str, fields: Mapping[str, Any]) -> None:
    """Build solver ``solver``'s configuration from ``fields``; a rejection names ``path``."""
    cls = _config_class(solver)
    if cls is None:
        return
    try:
        cls(**fields)
    except (ControlConfigError, TypeError, ValueError) as exc:
        raise rd.fail(path, str(exc)) from exc


def _config_class(solver: str) -> type | None:
    # The registry pulls in every solver; a scenario file that names none
    # (fuzzy_smc) should not pay for importing them.
    from hocil_control.solvers import SOLVERS

    return SOLVERS.get(solver).config_class


__all__ = [
    "MAX_ANGLE",
    "MAX_COUNT",
    "MAX_DURATION",
    "MAX_GAIN",
    "MAX_LENGTH",
    "MAX_NETWORK_GAIN",
    "MAX_NETWORK_STEPS",
    "MAX_PERIOD",
    "MAX_PERIODS",
    "MAX_POSITION",
    "MIN_PERIOD",
    "SOLVER_FIELD_BOUNDS",
    "ScenarioModule",
    "ScenarioResult",
    "bounded",
    "check_network_steps",
    "check_periods",
    "check_solver_config",
    "controller_names",
    "count",
    "duration",
    "gain",
    "length",
    "part_progress",
    "period",
    "position",
    "solver_section",
]
