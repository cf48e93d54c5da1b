"""The task protocol and the one builder: problems inspected without a solver."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hocil.errors import SolverConfigError
from hocil_control import qp as contracts
from hocil_control.tasks import (
    InfinityNorm,
    JointRegularization,
    JointVelocityBounds,
    SlackTask,
    VelocityTask,
)
from hocil_control.tracking_qp import TrackingProblem, TrackingQPBuilder


@dataclass
class Damper(contracts.Task):
    """A made-up collision damper: ``n^T theta_dot <= rate`` (one inequality row)."""

    normal: np.ndarray
    rate: float
    name = "damper"

    def inequality(self, layout: contracts.VariableLayout) -> contracts.Inequality:
        row = np.zeros((1, layout.size))
        row[0, layout["qd"]] = self.normal
        return contracts.Inequality(row, np.array([self.rate]))


def _bounds(n: int) -> contracts.VelocityBounds:
    return contracts.VelocityBounds(-np.arange(1.0, n + 1.0), np.arange(1.0, n + 1.0))


def test_layout_blocks_and_names() -> None:
    layout = contracts.joint_layout(("a", "b", "c"), 3, (("varsigma", 1),))
    assert layout.size == 4 and layout.blocks == ("qd", "varsigma")
    assert layout["qd"] == slice(0, 3) and layout["varsigma"] == slice(3, 4)
    assert layout.names == ("d_a", "d_b", "d_c", "varsigma")
    assert contracts.joint_layout((), 2).names == ("d_theta_dot_0", "d_theta_dot_1")
    with pytest.raises(SolverConfigError, match="repeated"):
        contracts.VariableLayout((("qd", 2), ("qd", 1)))


def test_build_qp_stacks_contributions_in_task_order() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 4))
    v = rng.normal(size=3)
    layout = contracts.joint_layout(tuple("abcd"), 4)
    tasks = [
        JointRegularization(0.5),
        VelocityTask(2.0, J, v, "equality"),
        Damper(np.ones(4), 0.3),
        VelocityTask(0.0, J[:1], v[:1], "band", band=0.1),
        JointVelocityBounds(_bounds(4)),
    ]
    qp = contracts.build_qp(layout, tasks, "test")
    np.testing.assert_allclose(qp.P, 0.5 * np.eye(4) + 2.0 * J.T @ J)
    np.testing.assert_allclose(qp.q, -2.0 * J.T @ v)
    np.testing.assert_allclose(qp.A, J)
    np.testing.assert_allclose(qp.b, v)
    # The damper's row first, then the band's [J_1; -J_1]: the order of the tasks.
    np.testing.assert_allclose(qp.G, np.vstack([np.ones(4), J[:1], -J[:1]]))
    np.testing.assert_allclose(qp.h, [0.3, v[0] + 0.1, -(v[0] - 0.1)])
    np.testing.assert_allclose(qp.ub, np.arange(1.0, 5.0))
    assert qp.label == "test" and qp.variable_names == ("d_a", "d_b", "d_c", "d_d")
    assert not qp.singular


def test_tasks_without_a_contribution_return_none() -> None:
    layout = contracts.joint_layout(("a", "b"), 2)
    soft = VelocityTask(1.0, np.eye(2), np.zeros(2), "none")
    assert soft.equality(layout) is None and soft.inequality(layout) is None
    assert VelocityTask(0.0, np.eye(2), np.zeros(2)).objective(layout) is None
    assert JointVelocityBounds(_bounds(2)).objective(layout) is None
    assert contracts.Task().bounds(layout) is None
    qp = contracts.build_qp(layout, [contracts.Task(), soft])
    assert qp.A.shape == (0, 2) and qp.G.shape == (0, 2)
    assert np.all(np.isinf(qp.lb)) and np.all(np.isinf(qp.ub))  # no box: free


def test_boxes_intersect_and_blocks_are_typed() -> None:
    layout = contracts.joint_layout(("a", "b"), 2, (("varsigma", 1),))
    bounds = contracts.VelocityBounds(np.array([-1.0, -3.0]), np.array([2.0, 0.5]))
    infinity = InfinityNorm(0.5, bounds)
    box = infinity.bounds(layout)
    assert isinstance(box, contracts.Bounds) and box.block == slice(2, 3)
    assert box.upper == 3.0 and box.lower == 0.0  # max |bound|
    objective = infinity.objective(layout)
    assert isinstance(objective, contracts.Objective) and objective.H == 0.5  # c2 I
    tighter = JointVelocityBounds(
        contracts.VelocityBounds(np.array([-0.5, -5.0]), np.array([5.0, 0.2]))
    )
    qp = contracts.build_qp(layout, [JointVelocityBounds(bounds), tighter, infinity])
    np.testing.assert_allclose(qp.lb, [-0.5, -3.0, 0.0])
    np.testing.assert_allclose(qp.ub, [2.0, 0.2, 3.0])
    equality = VelocityTask(1.0, np.eye(2), np.ones(2)).equality(layout)
    assert isinstance(equality, contracts.Equality) and equality.A.shape == (2, 3)


def test_the_tracking_levels_are_built_from_tasks() -> None:
    rng = np.random.default_rng(1)
    J = rng.normal(size=(3, 9))
    problem = TrackingProblem(J, rng.normal(size=3), _bounds(9))
    builder = TrackingQPBuilder()
    stage1 = builder.slack_tasks(problem)
    assert [type(t) for t in stage1] == [SlackTask, JointVelocityBounds]
    qp1 = builder.slack_stage(problem)
    assert qp1.singular and qp1.label == "slack" and qp1.n_variables == 9
    names = [t.name for t in builder.tracking_tasks(problem)]
    assert names == ["joint_regularization", "velocity", "infinity_norm", "joint_bounds"]
    qp2 = builder.tracking_stage(problem)
    assert qp2.A.shape == (3, 10) and qp2.G.shape == (18, 10) and not qp2.singular
    banded = builder.tracking_stage(problem, slack=np.full(3, 0.1))
    assert banded.A.shape == (0, 10) and banded.G.shape == (6 + 18, 10)
