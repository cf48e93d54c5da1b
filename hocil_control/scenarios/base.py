"""What every scenario returns, and the interface a scenario module provides.

A scenario is a self-contained control experiment of the thesis (the RAMIS
surgical tasks of Sec. 2.2.4, OP-swab sampling of Sec. 2.1.5, fuzzy
sliding-mode control of Sec. 3.2.3). It is described by a YAML file with a
top-level ``scenario:`` mapping whose ``type:`` selects the module, and run by
``hocil run FILE`` like a planning world.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from hocil.fields import FieldReader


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
    """

    name: str
    metrics: dict[str, Any]
    summary: list[str]
    ok: bool = True
    files: list[Path] = field(default_factory=list)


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
