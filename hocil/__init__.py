"""hocil: the contracts that the domain packages share, and the composition root.

The domain packages (:mod:`hocil_plan`, :mod:`hocil_control`,
:mod:`hocil_learn`) import only this package, never each other; the
pipeline and the command line here (:mod:`hocil.pipeline`, :mod:`hocil.cli`)
are the only place that wires them together. See ``ARCHITECTURE.md``.

Modules (imported on demand; this package imports none of them):

* :mod:`hocil.errors` — one root exception, one root per domain;
* :mod:`hocil.fields` — the strict YAML field reader;
* :mod:`hocil.robot`, :mod:`hocil.robots` — the robot model every domain shares;
* :mod:`hocil.world` — world files: robot, obstacles, query and settings;
* :mod:`hocil.trajectory` — joint and task trajectories, the source protocol;
* :mod:`hocil.registry` — named registries of planners, solvers, sources, ...;
* :mod:`hocil.io` — JSON-safe values and atomic writes;
* :mod:`hocil.report` — the typed reports behind ``metrics.json``;
* :mod:`hocil.pipeline`, :mod:`hocil.cli` — the composition root.
"""

__version__ = "0.2.0"
