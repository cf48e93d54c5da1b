"""Stiffness learning (Eqs. 4.50-4.62) on the point-mass plant (the Panda: test_impedance.py)."""

from __future__ import annotations

import numpy as np

from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PointMassPlant, StiffnessFilter, critical_damping, stiffness_cost
from hocil_learn.tasks import ViaPointTask


def test_filter_converges_to_clipped_target() -> None:
    f = StiffnessFilter(alpha=50.0, k_min=10.0, k_max=100.0)
    K = np.array([50.0, 50.0])
    for _ in range(200):
        K = f.step(K, np.array([500.0, -5.0]), 0.01)
    np.testing.assert_allclose(K, [100.0, 10.0], rtol=1e-6)
    np.testing.assert_allclose(critical_damping(np.array([400.0])), [40.0])  # Eq. (4.50)


def test_stiffness_rows_are_linear_in_theta(
    via_point_policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    pol, _ = via_point_policy
    x = pol.goal + np.random.default_rng(1).normal(scale=0.1, size=(5, 2))
    out = pol.outputs(x)
    np.testing.assert_allclose(out[:, 2:], 300.0)  # initial Lambda^K = 0, d^K = K0
    np.testing.assert_allclose(pol.features(x) @ pol.get_params(), out, atol=1e-9)


def test_steady_state_deflection_is_force_over_stiffness(
    via_point_policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    pol, task = via_point_policy
    plant = PointMassPlant(mass=2.0, force=np.array([0.0, 8.0]))
    roll = plant.rollout(pol, pol.get_params()[None], task.goal, 0.005, 6.0)
    # Started at the goal, the DS stays there; the plant settles at F / K_p.
    np.testing.assert_allclose(roll.x[-1, 0] - task.goal, [0.0, 8.0 / 300.0], atol=2e-4)


def test_stiffer_policy_tracks_better_under_the_field(
    via_point_policy: tuple[DSPolicy, ViaPointTask],
) -> None:
    pol, task = via_point_policy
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
