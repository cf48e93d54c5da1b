"""Imitation learning (thesis Chs. 3 and 4): learned trajectory sources for hocil.

Every learner has one API (scikit-learn / movement_primitives style)::

    model = EnhancedDMP(n_basis=50).fit(demos)     # or GMMDynamicalSystem(6, rng=rng).fit(demos)
    model.configure(start=x0, goal=g)
    roll = model.rollout(dt, duration, tol=None)   # Rollout: t, x, xd, xdd, settled
    model.goal                                     # the configured goal

* one roll-out signature and one result, :class:`hocil_learn.rollout.Rollout`
  (:class:`~hocil_learn.rollout.RolloutModel`; ``model.time_invariant`` says
  whether it is rolled out until it reaches its goal, a dynamical system, or
  for a duration, a DMP); population roll-outs (a policy's candidates, a
  plant's) return subclasses with a population axis;
* learned attributes end in ``_``; ``get_params`` / ``set_params`` expose the
  flat parameter vector of :class:`hocil_learn.params.Parametric`, and one
  loop, :func:`hocil_learn.optimize.optimize`, improves it with either
  ask/tell optimiser, PI² (:class:`hocil_learn.pi2.PI2`, Algorithm 2) or
  xNES (:class:`hocil_learn.xnes.XNES`, Algorithm 3), for any model::

      opt = XNES(model.get_params(), 0.1, rng)      # or PI2(model.get_params(), config, rng)
      result = optimize(model, opt, rollout_objective(cost, dt, duration), n_iterations=100)

* every model class saves itself (``to_state`` / ``from_state``,
  :mod:`hocil_learn.state`); :mod:`hocil_learn.io` registers the classes
  (``MODEL_CLASSES``) and the kinds ``hocil learn`` fits (``MODEL_KINDS``),
  and reads and writes the versioned model file.

Modules (imported on demand; this package imports none of them):

* :mod:`hocil_learn.demos` — demonstrations: file formats, validation,
  synthetic kinesthetic demonstrations from a world's planned path;
* :mod:`hocil_learn.dmp` — classic, enhanced and GMM-based DMPs, obstacle
  coupling (Eqs. 3.1-3.2, 3.17-3.35);
* :mod:`hocil_learn.gmm` — Gaussian mixtures by EM and GMR (Eqs. 3.3-3.10);
* :mod:`hocil_learn.ds` — GMM dynamical systems, unconstrained and stable
  (Eqs. 4.1-4.8, 4.40, 4.43);
* :mod:`hocil_learn.rollout` — the roll-out protocol and result;
* :mod:`hocil_learn.params`, :mod:`hocil_learn.optimize` — the parameter
  vector and the optimisation loop;
* :mod:`hocil_learn.pi2`, :mod:`hocil_learn.xnes` — PI² (Algorithm 2) and
  xNES (Algorithm 3, stability-shaped noise);
* :mod:`hocil_learn.policy`, :mod:`hocil_learn.stiffness`,
  :mod:`hocil_learn.tasks` — policy parameterisation, stiffness learning on
  a point-mass plant, the tasks of Sec. 4.6 with their objectives (the MuJoCo impedance controller
  is :mod:`hocil_control.impedance`; its learning plant
  :class:`hocil.plants.PandaPlant`);
* :mod:`hocil_learn.lasa` — the LASA handwriting dataset;
* :mod:`hocil_learn.source` — a learned model as a trajectory source
  (``hocil run --source dmp|ds``);
* :mod:`hocil_learn.state`, :mod:`hocil_learn.io` — a model's saved state,
  model classes and kinds, fitting by kind, and the versioned model file
  format (``hocil learn``).
"""
