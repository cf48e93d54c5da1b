"""The thesis' control experiments as scenarios: configuration, set-up and metrics.

Each module (``ramis``, ``op_swab``, ``fuzzy_smc``) provides ``TYPE``,
``parse(rd, section, path, folder)`` and ``run(config, out_dir, *, progress)``
(:class:`~hocil_control.scenarios.base.ScenarioModule`); the scenario-file
registry that maps ``scenario.type`` to a module is :mod:`hocil.scenarios`.
"""
