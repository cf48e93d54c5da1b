"""What every scenario returns, and the interface a scenario module provides.

A scenario is a self-contained control experiment of the thesis (the RAMIS
surgical tasks of Sec. 2.2.4, OP-swab sampling of Sec. 2.1.5, fuzzy
sliding-mode control of Sec. 3.2.3). It is described by a YAML file with a
top-level ``scenario:`` mapping whose ``type:`` selects the module, and run by
``hocil run FILE`` like a planning world.
"""

from __future__ import annotations

import dataclasses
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

    The names are checked against the class's fields, the values by building
    the configuration once here (over ``defaults``, the scenario-level values
    the section may override), so a bad value is reported as this file's
    field, not at run time.

    Raises
    ------
    WorldFileError
        Naming the field: an unknown name, a wrong type, a rejected value.
    """
    cls = _config_class(solver)
    names = tuple(f.name for f in dataclasses.fields(cls)) if cls is not None else ()
    section = rd.mapping(value, path, names)
    out: dict[str, Any] = {}
    for key, item in section.items():
        if isinstance(item, (bool, str)):
            out[key] = item
        elif isinstance(item, int):
            out[key] = rd.integer(item, f"{path}.{key}")
        else:
            out[key] = rd.number(item, f"{path}.{key}")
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
    "ScenarioModule",
    "ScenarioResult",
    "check_solver_config",
    "controller_names",
    "part_progress",
    "solver_section",
]
