"""Imitation learning (thesis Chs. 3 and 4): learned trajectory sources for hocil.

Every learner has the same API: ``fit(demos)`` (or ``imitate(t, x)``), then
``configure(start=..., goal=...)``, then ``rollout(dt, ...)``; learned
attributes end in ``_`` and ``get_params`` / ``set_params`` expose the flat
parameter vector of :class:`hocil_learn.params.Parametric`.

Modules (imported on demand; this package imports none of them):

* :mod:`hocil_learn.demos` — demonstrations: file formats, validation,
  synthetic kinesthetic demonstrations from a world's planned path;
* :mod:`hocil_learn.dmp` — classic, enhanced and GMM-based DMPs, obstacle
  coupling (Eqs. 3.1-3.2, 3.17-3.35);
* :mod:`hocil_learn.gmm` — Gaussian mixtures by EM and GMR (Eqs. 3.3-3.10);
* :mod:`hocil_learn.ds` — GMM dynamical systems, unconstrained and stable
  (Eqs. 4.1-4.8, 4.40, 4.43);
* :mod:`hocil_learn.pi2`, :mod:`hocil_learn.xnes` — PI² (Algorithm 2) and
  xNES (Algorithm 3, stability-shaped noise);
* :mod:`hocil_learn.policy`, :mod:`hocil_learn.stiffness`,
  :mod:`hocil_learn.tasks` — policy parameterisation, stiffness learning on
  a point-mass plant, the tasks of Sec. 4.6 (the MuJoCo impedance controller
  is :mod:`hocil_control.impedance`; its learning plant
  :class:`hocil.plants.PandaPlant`);
* :mod:`hocil_learn.lasa` — the LASA handwriting dataset;
* :mod:`hocil_learn.source` — a learned model as a ``hocil_control``
  trajectory source (``hocil run --source dmp|ds``);
* :mod:`hocil_learn.io` — model kinds, fitting by kind, and the versioned
  model file format (``hocil learn``).
"""
