"""Fixtures shared by several test modules."""

from __future__ import annotations

import numpy as np
import pytest

from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.policy import DSPolicy
from hocil_learn.tasks import ViaPointTask


@pytest.fixture(scope="module")
def via_point_policy() -> tuple[DSPolicy, ViaPointTask]:
    """A stable DS policy with two stiffness rows (K0 = 300 N/m) fitted to the via-point task."""
    rng = np.random.default_rng(0)
    task = ViaPointTask()
    ds = GMMDynamicalSystem(3, stable=True, rng=rng).fit(task.demos(rng))
    ds.configure(start=task.start)
    return DSPolicy(ds, n_extra=2, extra_init=300.0), task
