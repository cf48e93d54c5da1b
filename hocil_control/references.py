"""The thesis' predefined task-space references (Sec. 2.3.5) as trajectory sources.

Every trajectory source (the planner, these curves, the learned sources of
:mod:`hocil_learn`) implements :class:`hocil.trajectory.TrajectorySource` and
produces a :class:`hocil.trajectory.TaskTrajectory`.

Predefined curves (thesis Sec. 2.3.5)
-------------------------------------
Circle: ``x = 5 sin(2 pi t / T_s)``, ``y = -5 cos(2 pi t / T_s)``, ``z = 1.6``.
The thesis does not state ``T_s``; we use ``T_s = 40 s`` (0.785 m/s), which
the base can follow within its wheel limit of 15 rad/s (1.5 m/s), and
``T_s = 20 s`` (1.57 m/s, 5% too fast) as the deliberately infeasible
reference of the slack comparison.

'8' curve: ``x = -10 cos(s) / (cos(s)^2 - 2)``,
``y = 5 tan(s) / (tan(s)^2 + 1/2)``, ``s = 2 pi t / T_s``. The ``y`` formula has
removable singularities where ``tan`` is infinite; we evaluate the identical
``y = 5 sin(s) cos(s) / (sin(s)^2 + cos(s)^2 / 2)``. The curve spans
``x in [-10, 10]``, ``|y| <= 3.54`` m, is 52.4 m long and its peak speed is
``20 pi / T_s`` m/s; we use ``T_s = 80 s`` (peak 0.785 m/s) and ``T_s = 40 s``
(peak 1.57 m/s, 5% above the wheel limit) as the infeasible variant.

Initial states: all joints at 0 (thesis), base at ``(0, -5)`` with
``psi = 0`` for the circle (thesis); for the '8', which the thesis gives no
start for, at the curve's start ``(10, 0)`` facing its tangent
(``psi = pi/2``). At the zero pose the arm points straight up, so the
end effector starts 0.506 m above the reference height; the feedback of
Eq. (2.103) removes that offset in the first seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hocil.errors import ControlConfigError
from hocil.registry import Registry
from hocil.robot import RobotModel
from hocil.trajectory import TaskTrajectory, sample_times

CIRCLE_PERIOD = 40.0
CIRCLE_FAST_PERIOD = 20.0
FIGURE8_PERIOD = 80.0
FIGURE8_FAST_PERIOD = 40.0
#: End-effector height of the predefined tasks, m (thesis Sec. 2.3.5).
PREDEFINED_HEIGHT = 1.6
#: Time after which the error counts as steady state for the predefined
#: curves, s: the zero pose starts 0.5 m above the reference and the
#: feedback of Eq. (2.103) with k1 = 10 needs a few seconds to bring the arm
#: down and align the base.
CURVE_WARMUP = 5.0


@dataclass
class CurveSource:
    """A closed-form planar curve at constant height (thesis Sec. 2.3.5).

    Attributes
    ----------
    name : str
        ``circle`` or ``figure8``.
    curve : callable
        ``s -> (x, y, dx/ds, dy/ds)`` for arrays ``s = 2 pi t / T_s``.
    period : float
        ``T_s``, s.
    height : float
        Constant z, m.
    duration : float
        Length of the run, s (default one period).
    base_start : tuple of float
        Initial ``(x_m, y_m, psi)``.
    n_q : int
        Size of the planning configuration (all joints start at 0).
    """

    name: str
    curve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    period: float
    height: float
    duration: float
    base_start: tuple[float, float, float]
    n_q: int

    def report(self) -> dict[str, Any]:
        """Nothing beyond the parameters already in ``metrics["reference"]``."""
        return {}

    def trajectory(self, control_period: float) -> TaskTrajectory:
        """Sample the curve every ``control_period`` seconds."""
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ControlConfigError(f"{self.name}: period T_s must be positive, got {self.period}")
        t = sample_times(self.duration, control_period)
        omega = 2.0 * math.pi / self.period
        x, y, dx, dy = self.curve(omega * t)
        position = np.column_stack([x, y, np.full_like(t, self.height)])
        velocity = np.column_stack([omega * dx, omega * dy, np.zeros_like(t)])
        q0 = np.zeros(self.n_q)
        q0[:3] = self.base_start
        return TaskTrajectory(
            t=t,
            position=position,
            velocity=velocity,
            initial_configuration=q0,
            source=self.name,
            parameters={"T_s": self.period, "z": self.height, "duration": self.duration},
        )


def circle_curve(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``x = 5 sin s``, ``y = -5 cos s`` and their derivatives in ``s``."""
    return 5.0 * np.sin(s), -5.0 * np.cos(s), 5.0 * np.cos(s), 5.0 * np.sin(s)


def figure8_curve(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The thesis' '8' curve and its derivatives in ``s`` (see the module docstring)."""
    c, sn = np.cos(s), np.sin(s)
    den_x = c**2 - 2.0
    x = -10.0 * c / den_x
    # d/ds [-10 c / (c^2 - 2)] = -10 (-s (c^2 - 2) - c (-2 c s)) / (c^2 - 2)^2
    dx = -10.0 * (-sn * den_x + 2.0 * c**2 * sn) / den_x**2
    den_y = sn**2 + 0.5 * c**2
    num_y = sn * c
    y = 5.0 * num_y / den_y
    d_num = c**2 - sn**2
    d_den = sn * c  # d/ds (sn^2 + c^2 / 2) = 2 sn c - sn c
    dy = 5.0 * (d_num * den_y - num_y * d_den) / den_y**2
    return x, y, dx, dy


@dataclass(frozen=True)
class CurveSpec:
    """A predefined curve of Sec. 2.3.5: its formula, periods and start.

    Attributes
    ----------
    curve : callable
        ``s -> (x, y, dx/ds, dy/ds)``.
    period : float
        The default ``T_s``, s (feasible for the wheel limit).
    fast_period : float
        The deliberately infeasible ``T_s`` of the slack comparison, s.
    base_start : tuple of float
        Initial ``(x_m, y_m, psi)`` (m, m, rad).
    description : str
        One line for ``--help``.
    """

    curve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    period: float
    fast_period: float
    base_start: tuple[float, float, float]
    description: str


#: The predefined curves by name (``hocil run --source NAME``).
CURVES: Registry[CurveSpec] = Registry("curve")
CURVES.add(
    "circle",
    CurveSpec(
        circle_curve, CIRCLE_PERIOD, CIRCLE_FAST_PERIOD, (0.0, -5.0, 0.0), "the thesis' circle"
    ),
)
CURVES.add(
    "figure8",
    CurveSpec(
        figure8_curve,
        FIGURE8_PERIOD,
        FIGURE8_FAST_PERIOD,
        (10.0, 0.0, math.pi / 2.0),
        "the thesis' 8",
    ),
)


def curve_source(
    name: str,
    robot: RobotModel,
    period: float | None = None,
    duration: float | None = None,
    height: float = PREDEFINED_HEIGHT,
) -> CurveSource:
    """The predefined curve ``name`` (:data:`CURVES`) for ``robot``.

    Parameters
    ----------
    name : str
        ``circle`` (starting at ``(0, -5)`` with ``psi = 0``) or ``figure8``
        (starting at ``(10, 0)`` facing ``+y``).
    robot : RobotModel
        A robot with a planar base (the curves span 20 m).
    period : float, optional
        ``T_s``, s (default: the curve's).
    duration : float, optional
        Run length, s (default one period).
    height : float
        Constant end-effector height, m.
    """
    spec = CURVES.get(name)
    _require_mobile(robot, name)
    T = spec.period if period is None else period
    return CurveSource(name, spec.curve, T, height, duration or T, spec.base_start, robot.n)


def _require_mobile(robot: RobotModel, name: str) -> None:
    if not robot.is_planar:
        raise ControlConfigError(
            f"the {name} reference spans 20 m and needs a mobile base; "
            f"robot '{robot.name}' has a fixed base"
        )
