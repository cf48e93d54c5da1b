"""Control: tasks, one QP builder, every solver in one registry, one control loop.

* :mod:`hocil_control.qp` — the contracts: :class:`~hocil_control.qp.QuadraticProgram`,
  the task protocol (:class:`~hocil_control.qp.Task` returning
  ``Objective``/``Equality``/``Inequality``/``Bounds`` over a
  ``VariableLayout``), the one builder :func:`~hocil_control.qp.build_qp`,
  the solver protocol and :class:`~hocil_control.qp.SolverResult`;
* :mod:`hocil_control.tasks` — the tasks (EE velocity, joint regularisation,
  slack stage, infinity norm, RCM/OCC line constraint, manipulability, box);
* :mod:`hocil_control.tracking_qp` — the slack hierarchy of Sec. 2.3.3;
  :mod:`hocil_control.multitask` — the RAMIS and OP-swab problems (Secs. 2.1, 2.2);
* :mod:`hocil_control.solvers` — the registry ``SOLVERS`` (daqp, the TNN of
  :mod:`hocil_control.tnn`, the networks of :mod:`hocil_control.multitask.neural`
  through the one KKT function of :mod:`hocil_control.kkt`);
* :mod:`hocil_control.loop` — the one control loop; :mod:`hocil_control.tracker`
  and :mod:`hocil_control.tracking` — the main run; :mod:`hocil_control.executors`.
"""
