"""The variable Cartesian impedance controller of the Panda in MuJoCo (Eqs. 4.49-4.51).

Its learning plant (:class:`hocil.plants.PandaPlant`) is checked against the
point-mass plant that the stiffness learner uses (:mod:`hocil_learn.stiffness`).
"""

from __future__ import annotations

import numpy as np
import pytest

from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PointMassPlant, StiffnessFilter
from hocil_learn.tasks import ViaPointTask


def test_mujoco_panda_impedance_is_stable() -> None:
    pytest.importorskip("mujoco")
    from hocil_control.impedance import PandaImpedanceSim

    sim = PandaImpedanceSim()
    x0 = sim.tcp_position()
    T, dt = 60, 0.01
    s = np.linspace(0.0, 1.0, T)
    xd = x0[None, :2] + np.column_stack([0.05 * s, 0.03 * s])
    run = sim.track(xd, np.gradient(xd, dt, axis=0), np.full((T, 2), 800.0), dt)
    assert run.stable and np.all(np.isfinite(run.x))
    # Under F = [0, 8] N the y deflection approaches F / K_p = 10 mm.
    assert 0.0 < run.x[-1, 1] - xd[-1, 1] < 0.015
    assert abs(run.x[-1, 0] - xd[-1, 0]) < 0.005
    assert run.max_orientation_error < 0.05
    with pytest.raises(ValueError, match="positive"):
        sim.track(xd, xd, -np.ones((T, 2)), dt)


def test_track_batch_equals_track_from_the_same_state() -> None:
    pytest.importorskip("mujoco")
    from hocil_control.impedance import PandaImpedanceSim

    sim = PandaImpedanceSim()
    x0 = sim.tcp_position()
    T, dt = 25, 0.01
    s = np.linspace(0.0, 1.0, T)[:, None]
    xd = np.stack([x0[None, :2] + s * [0.04, 0.02], x0[None, :2] + s * [-0.02, 0.03]])
    vd = np.gradient(xd, dt, axis=1)
    K = np.stack(
        [np.full((T, 2), 400.0), np.column_stack([300 + 500 * s[:, 0], np.full(T, 900.0)])]
    )
    runs = sim.track_batch(xd, vd, K, dt)
    assert np.all(sim.data.qvel == 0.0)  # the prepared state is not modified
    for p in range(2):
        single = PandaImpedanceSim().track(xd[p], vd[p], K[p], dt)
        np.testing.assert_allclose(runs[p].x, single.x, atol=1e-12)
        np.testing.assert_allclose(runs[p].xd, single.xd, atol=1e-12)
        assert runs[p].stable and single.stable


def test_panda_follows_the_point_mass_plant(
    via_point_policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    """With the velocity-product feedforward the Panda is close to the learning plant."""
    pytest.importorskip("mujoco")
    from hocil.plants import PandaPlant
    from hocil_control.impedance import ImpedanceGains, PandaImpedanceSim, operational_space_mass

    pol, task = via_point_policy
    mass = operational_space_mass(PandaImpedanceSim())
    assert 2.0 < mass < 5.0  # measured 3.48 kg at the home posture
    filt = StiffnessFilter(k_min=100.0)
    point = PointMassPlant(mass=mass, force=task.force_field, stiffness_filter=filt, timestep=1e-3)
    ref = point.rollout(pol, pol.get_params()[None], task.start, task.dt, 2.5)
    dev = {}
    for feedforward in (True, False):
        gains = ImpedanceGains(damping_mass=mass, velocity_product_feedforward=feedforward)
        panda = PandaPlant(PandaImpedanceSim(gains=gains), task.force_field, filt)
        roll = panda.rollout(pol, pol.get_params()[None], task.start, task.dt, 2.5)
        assert roll.x.shape == ref.x.shape and panda.runs_[0].stable
        np.testing.assert_array_equal(roll.x_d, ref.x_d)  # same desired motion and stiffness
        np.testing.assert_array_equal(roll.K_p, ref.K_p)
        dev[feedforward] = float(np.abs(roll.x - ref.x).max())
    # Measured 4.3 mm with and 9.4 mm without, for a 25 mm deflection by the field.
    assert dev[True] < 6e-3 and dev[True] < 0.6 * dev[False]
