"""Stiffness learning (Eqs. 4.50-4.62) and the MuJoCo variable impedance controller."""

from __future__ import annotations

import numpy as np
import pytest

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PointMassPlant, StiffnessFilter, critical_damping, stiffness_cost
from hocil_learn.tasks import ViaPointTask


@pytest.fixture(scope="module")
def policy() -> tuple[DSPolicy, ViaPointTask]:
    rng = np.random.default_rng(0)
    task = ViaPointTask()
    ds = GMMDynamicalSystem(3, stable=True, rng=rng).fit(task.demos(rng))
    ds.configure(start=task.start)
    return DSPolicy(ds, n_extra=2, extra_init=300.0), task


def test_filter_converges_to_clipped_target() -> None:
    f = StiffnessFilter(alpha=50.0, k_min=10.0, k_max=100.0)
    K = np.array([50.0, 50.0])
    for _ in range(200):
        K = f.step(K, np.array([500.0, -5.0]), 0.01)
    np.testing.assert_allclose(K, [100.0, 10.0], rtol=1e-6)
    np.testing.assert_allclose(critical_damping(np.array([400.0])), [40.0])  # Eq. (4.50)


def test_stiffness_rows_are_linear_in_theta(policy: tuple[DSPolicy, ViaPointTask]) -> None:
    pol, _ = policy
    x = pol.goal + np.random.default_rng(1).normal(scale=0.1, size=(5, 2))
    out = pol.outputs(x)
    np.testing.assert_allclose(out[:, 2:], 300.0)  # initial Lambda^K = 0, d^K = K0
    np.testing.assert_allclose(pol.features(x) @ pol.get_params(), out, atol=1e-9)


def test_steady_state_deflection_is_force_over_stiffness(
    policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    pol, task = policy
    plant = PointMassPlant(mass=2.0, force=np.array([0.0, 8.0]))
    roll = plant.rollout(pol, pol.get_params()[None], task.goal, 0.005, 6.0)
    # Started at the goal, the DS stays there; the plant settles at F / K_p.
    np.testing.assert_allclose(roll.x[-1, 0] - task.goal, [0.0, 8.0 / 300.0], atol=2e-4)


def test_stiffer_policy_tracks_better_under_the_field(
    policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    pol, task = policy
    plant = PointMassPlant(mass=2.0, force=task.force)
    soft = pol.get_params()
    lam, off = pol.unpack(soft.copy())
    off[:, 2:] = 2000.0
    stiff = pol.pack(lam, off)
    roll = plant.rollout(pol, np.stack([soft, stiff]), task.start, task.dt, 3.0)
    via = ViaPointTask(via_offset=0.0).via_points(roll.x_d[:, 0])  # on the desired path
    c = stiffness_cost(roll, task.goal, via)
    assert c.via[1] < 0.1 * c.via[0]
    assert c.stiffness[1] > c.stiffness[0]


def test_mujoco_panda_impedance_is_stable() -> None:
    pytest.importorskip("mujoco")
    from hocil_learn.impedance import PandaImpedanceSim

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
    from hocil_learn.impedance import PandaImpedanceSim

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


def test_panda_follows_the_point_mass_plant(policy: tuple[DSPolicy, ViaPointTask]) -> None:
    """With the velocity-product feedforward the Panda is close to the learning plant."""
    pytest.importorskip("mujoco")
    from hocil_learn.impedance import (
        ImpedanceGains,
        PandaImpedanceSim,
        PandaPlant,
        operational_space_mass,
    )

    pol, task = policy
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
