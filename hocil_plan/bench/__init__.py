"""``hocil bench``: planner benchmarks of BI²RRT* side by side with OMPL's planners.

The pieces, in the order a benchmark uses them:

* :mod:`~hocil_plan.bench.problems` finds problems in SUITE arguments
  (world files, folders, MoveIt/MotionBenchMaker scene + request pairs read by
  :mod:`~hocil_plan.bench.moveit`) and validates their start and goal;
* :mod:`~hocil_plan.bench.runner` derives each run's seed, executes runs in
  this process, a local process pool, or on Dask
  (:mod:`~hocil_plan.bench.cluster`), and records each finished run in the
  journal (:mod:`~hocil_plan.bench.journal`), atomically, so that ``--resume``
  neither redoes nor loses a run;
* :mod:`~hocil_plan.bench.report` writes OMPL benchmark logs
  (:mod:`~hocil_plan.bench.ompl_log`, readable by ``ompl_benchmark_statistics``),
  a Planner Arena database (:mod:`~hocil_plan.bench.database`), the summary
  table (Markdown, CSV, terminal) and the plots (:mod:`~hocil_plan.bench.plots`);
* :mod:`hocil.cli.bench` is the command line (``add_parser``, ``main``).

Python API::

    from hocil_plan.bench.runner import BenchConfig, BenchSettings, run_benchmark

    config = BenchConfig(
        suites=("worlds/tabletop.yaml", "bench_out/panda_scenes"),  # tools/make_moveit_scenes.py
        planners=("bi2rrtstar", "rrtconnect"),
        runs=5,
        settings=BenchSettings(time_limit=1.0),
        out=Path("bench_out"),
    )
    result = run_benchmark(config)
    print(result.outputs["summary_md"].read_text())
"""

from __future__ import annotations

from importlib import metadata

import hocil


def _version(dist: str, fallback: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return fallback


__version__ = _version("hocil", hocil.__version__)


def ompl_version() -> str:
    """Version of the installed OMPL Python package."""
    return _version("ompl", "unknown")
