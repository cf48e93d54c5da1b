"""Scenario files: the thesis' control experiments, run by ``hocil run FILE``.

A scenario file is YAML with one top-level mapping, ``scenario:``, whose
``type:`` names the experiment:

=============  ======================================================
``ramis``      RAMIS tracking with an RCM constraint and manipulability
               (thesis Sec. 2.2.4), :mod:`hocil_control.scenarios.ramis`
``op_swab``    OP-swab sampling with the OCC constraint (Sec. 2.1.5),
               :mod:`hocil_control.scenarios.op_swab`
``fuzzy_smc``  fuzzy adaptive sliding-mode control in MuJoCo
               (Sec. 3.2.3), :mod:`hocil_control.scenarios.fuzzy_smc`
=============  ======================================================

The other keys of the mapping belong to that module; each module documents
its own. The registry (:data:`SCENARIOS`) imports a module only when a file
asks for it, so a planning run never pays for MuJoCo or the neural solvers.

The ``fuzzy_smc`` scenario follows a reference from a learned DMP with
obstacle coupling (Sec. 3.2.3); :func:`fuzzy_smc_reference` builds it from
:mod:`hocil_learn` here, in the composition root, and the control module
receives it as a function.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from hocil.errors import ModelParameterError, WorldFileError
from hocil.fields import FieldReader, read_yaml
from hocil.io import write_json
from hocil.registry import Registry
from hocil.trajectory import minimum_jerk
from hocil_control.scenarios.base import ScenarioModule, ScenarioResult

if TYPE_CHECKING:
    from hocil_control.scenarios.fuzzy_smc import FuzzySmcConfig, Reference

__all__ = [
    "SCENARIOS",
    "LoadedScenario",
    "ScenarioResult",
    "fuzzy_smc_reference",
    "is_scenario_file",
    "load_scenario",
    "run_scenario",
    "save_result",
]


@dataclass(frozen=True)
class ScenarioEntry:
    """A registered scenario type.

    Attributes
    ----------
    module : str
        The module implementing it (imported when a file names the type).
    run_options : callable
        Extra keyword arguments of the module's ``run`` (what the composition
        root injects, such as the learned reference of ``fuzzy_smc``).
    """

    module: str
    run_options: Callable[[], dict[str, Any]] = field(default=dict)


#: ``scenario.type`` -> the module that runs it.
SCENARIOS: Registry[ScenarioEntry] = Registry("scenario")


@dataclass
class LoadedScenario:
    """A validated scenario file.

    Attributes
    ----------
    name : str
        The file's stem, or its ``name:`` field.
    type : str
        The ``scenario.type`` value.
    config : Any
        The module's config dataclass.
    module : ScenarioModule
        The module that runs it.
    file : Path
        The file it came from.
    """

    name: str
    type: str
    config: Any
    module: ScenarioModule
    file: Path


def is_scenario_file(path: str | Path) -> bool:
    """True if ``path`` is a YAML mapping with a top-level ``scenario`` key.

    The file is read through :func:`hocil.fields.read_yaml` (strict UTF-8,
    bounded YAML); unreadable or malformed files answer False, and loading
    them as a world then reports the problem.
    """
    try:
        data = read_yaml(path)
    except WorldFileError:
        return False
    return isinstance(data, Mapping) and "scenario" in data


def load_scenario(path: str | Path) -> LoadedScenario:
    """Read and validate a scenario file.

    The file is read through :func:`hocil.fields.read_yaml`; ``name`` is a
    string of at most 200 characters, ``scenario`` a mapping whose ``type``
    names a registered scenario; the module validates (and bounds) the rest
    (see each module's ``parse``).

    Raises
    ------
    WorldFileError
        Naming the file and the field: an unreadable, binary, non-UTF-8 or
        non-YAML file, a missing or unknown ``type``, or any field the
        module rejects.
    """
    file = Path(path)
    rd = FieldReader(file)
    top = rd.mapping(read_yaml(file), "", ("name", "scenario"))
    name = rd.string(top["name"], "name", max_length=200) if "name" in top else file.stem
    section = rd.mapping(rd.require(top, "scenario", ""), "scenario", _any_keys(top["scenario"]))
    kind = rd.string(rd.require(section, "type", "scenario"), "scenario.type")
    if kind not in SCENARIOS:
        raise rd.fail("scenario.type", f"unknown scenario {kind!r}; known: {', '.join(SCENARIOS)}")
    module = cast(ScenarioModule, importlib.import_module(SCENARIOS.get(kind).module))
    rest = {k: v for k, v in section.items() if k != "type"}
    config = module.parse(rd, rest, "scenario", file.parent)
    return LoadedScenario(name=name, type=kind, config=config, module=module, file=file)


def _any_keys(value: Any) -> tuple[str, ...]:
    # The module validates its own keys; here only "is it a mapping" matters.
    return tuple(value) if isinstance(value, Mapping) else ()


def run_scenario(
    scenario: LoadedScenario,
    out_dir: Path | None,
    *,
    progress: Callable[[float], None] | None = None,
) -> ScenarioResult:
    """Run a loaded scenario and, given ``out_dir``, write ``metrics.json`` there too."""
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    options = SCENARIOS.get(scenario.type).run_options()
    result = scenario.module.run(scenario.config, out_dir, progress=progress, **options)
    if out_dir is not None:
        result.files.append(save_result(result, scenario, out_dir))
    return result


def save_result(result: ScenarioResult, scenario: LoadedScenario, out_dir: Path) -> Path:
    """Write ``metrics.json`` atomically (a killed run never leaves half a file)."""
    payload = {
        "scenario": scenario.name,
        "type": scenario.type,
        "file": str(scenario.file),
        "ok": result.ok,
        **result.metrics,
    }
    return write_json(out_dir / "metrics.json", payload)


def fuzzy_smc_reference(config: FuzzySmcConfig, start: np.ndarray) -> Reference:
    """Fit the enhanced DMP and roll it out with obstacle coupling (steps 1-2 of the run).

    Parameters
    ----------
    config : FuzzySmcConfig
        The scenario.
    start : ndarray, shape (3,)
        Initial tool-tip position, m (the reference starts at
        ``start + trajectory.start_offset``).

    Returns
    -------
    Reference
    """
    from hocil_control.scenarios.fuzzy_smc import Reference
    from hocil_learn.demos import demos_from_trajectory, load_demonstrations
    from hocil_learn.dmp import EnhancedDMP, ObstacleCoupling

    tr = config.trajectory
    rng = np.random.default_rng(tr.seed)
    if tr.demo_file is not None:
        demos = load_demonstrations(tr.demo_file)
        if demos[0].n_dims != 3:
            raise ModelParameterError(
                f"trajectory.demo: {tr.demo_file} holds {demos[0].n_dims}-D demonstrations, "
                "expected 3-D positions"
            )
    else:
        t = np.linspace(0.0, tr.tau, 500)
        u = t / tr.tau
        s, _, _ = minimum_jerk(u)
        path = (
            start[None, :]
            + np.outer(s, tr.demo_displacement)
            + np.outer(np.sin(np.pi * s), tr.demo_hump)
        )
        demos = demos_from_trajectory(t, path, tr.demo_count, tr.demo_noise, rng)
    dmp = EnhancedDMP(n_basis=tr.n_basis).fit(demos)
    dmp.configure(start=start + tr.start_offset, tau=tr.tau)
    if tr.goal is not None:
        dmp.configure(goal=tr.goal)
    dt = config.timestep
    free = dmp.rollout(dt, config.duration).x
    moving = round(tr.tau / dt)
    centres, radii = [], []
    for ob in tr.obstacles:
        if ob.center is not None:
            centres.append(ob.center)
        else:
            # ObstacleSpec guarantees on_path is set when center is not.
            frac = float(ob.on_path)  # type: ignore[arg-type]
            centres.append(free[min(round(frac * moving), free.shape[0] - 1)])
        radii.append(ob.radius)
    centre_arr = np.array(centres).reshape(-1, 3)
    radius_arr = np.array(radii, dtype=float)
    if centres:
        dmp.configure(
            coupling=ObstacleCoupling(
                centre_arr,
                gain=tr.coupling_gain,
                alpha=tr.coupling_alpha,
                radii=radius_arr,
                distance_scale=tr.coupling_distance_scale,
            )
        )
    roll = dmp.rollout(dt, config.duration)
    assert roll.xdd is not None  # a DMP is second order
    return Reference(
        roll.t, roll.x, roll.xd, roll.xdd, free, centre_arr, radius_arr, [d.x for d in demos]
    )


SCENARIOS.add("ramis", ScenarioEntry("hocil_control.scenarios.ramis"))
SCENARIOS.add("op_swab", ScenarioEntry("hocil_control.scenarios.op_swab"))
SCENARIOS.add(
    "fuzzy_smc",
    ScenarioEntry(
        "hocil_control.scenarios.fuzzy_smc",
        lambda: {"reference_builder": fuzzy_smc_reference},
    ),
)
