"""Time scaling at saturation: slow the reference clock while the slack is active.

When a reference asks for more than the wheels or joints can give, the slack
stage of the tracker (Eqs. 2.119–2.120) finds the best reachable task velocity
and the end effector falls behind, while the reference keeps running: the
arm then leaves the plan to catch up. Instead, the reference is sampled at a
time ``tau`` whose rate ``s_dot = d tau / dt`` lies in ``(0, 1]``:

    r_d = r(tau),  r_dot_d = s_dot r_dot(tau),
    q_ref = q(tau), q_dot_ref = s_dot q_dot(tau),

the path is the same and only its speed changes. ``s_dot`` falls
exponentially (time constant ``1 / slow_down``) while ``||w||`` exceeds the
threshold or the joint-space reference asks for more than a joint's or
wheel's speed limit, down to ``minimum``, and recovers linearly at ``recovery`` per
second once it does not. Not in the thesis, whose reference is followed at
its own clock (Sec. 2.3.5); the thesis' curves are run without it.

The run lasts until ``tau`` reaches the end of the reference, at most
``1 + budget`` times the reference's duration; a run that used the whole
budget is reported (and then ends away from the goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hocil.trajectory import TaskTrajectory
from hocil_control.checks import check_fields
from hocil_control.tracker import TaskSample


@dataclass(frozen=True)
class TimeScalingConfig:
    """Parameters of the reference clock.

    Attributes
    ----------
    slack_threshold : float
        ``||w||`` (m/s) above which the reference slows down. It must stand
        above the slack an inexact solver reports by its own error: the TNN's
        stage-1 slack on ``worlds/default.yaml``, where daqp's is 0
        throughout, has a 99.9th percentile of 7e-4 m/s and a maximum of
        1.05e-3 m/s (``hocil run worlds/default.yaml --no-time-scaling``,
        ``slack_norm`` of ``tracking.csv``). A saturated wheel or joint
        leaves centimetres per second.
    minimum : float
        Smallest ``s_dot``.
    slow_down : float
        Rate (1/s) of the exponential decrease of ``s_dot`` under saturation
        (20 /s: halved in 35 ms).
    recovery : float
        Increase of ``s_dot`` per second once the slack is inactive.
    budget : float
        Extra run time allowed, as a fraction of the reference's duration.
    """

    slack_threshold: float = 2e-3
    minimum: float = 0.05
    slow_down: float = 20.0
    recovery: float = 1.0
    budget: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, ("slack_threshold", "minimum", "slow_down", "recovery", "budget"))
        if self.minimum > 1.0:
            raise ValueError(f"TimeScalingConfig.minimum must be <= 1, got {self.minimum}")


class ReferenceClock:
    """Samples a trajectory at the scaled time ``tau``.

    ``finished`` is set once the last sample has been handed out.

    Parameters
    ----------
    trajectory : TaskTrajectory
        The reference, sampled every control period.
    config : TimeScalingConfig or None
        None: ``s_dot = 1`` always (the reference's own clock).
    joints : bool
        Also sample the joint-space reference.
    """

    def __init__(
        self, trajectory: TaskTrajectory, config: TimeScalingConfig | None, joints: bool
    ) -> None:
        self.trajectory = trajectory
        self.config = config
        self.joints = joints and trajectory.q is not None and trajectory.qd is not None
        self.dt = trajectory.period
        self.start = float(trajectory.t[0])
        self.last = int(trajectory.t.shape[0]) - 1
        # The clock counts samples: at s_dot = 1 it stays an exact integer, so a
        # run without scaling samples the reference exactly as it was sampled.
        self.index = 0.0
        self.rate = 1.0
        self.rate_min = 1.0
        self.finished = False

    @property
    def max_periods(self) -> int:
        """Periods the run may last: the reference's, or ``1 + budget`` times them."""
        K = int(self.trajectory.t.shape[0])
        if self.config is None:
            return K
        return K + math.ceil(self.config.budget * K)

    @property
    def tau(self) -> float:
        """The reference time, s."""
        return self.start + self.index * self.dt

    def sample(self) -> TaskSample:
        """The reference at ``tau``, velocities scaled by ``s_dot``."""
        tr = self.trajectory
        k = min(math.floor(self.index), self.last)
        a = self.index - k
        k1 = min(k + 1, self.last)
        self.finished = k >= self.last

        def at(values: np.ndarray) -> np.ndarray:
            if a <= 0.0 or k1 == k:
                return np.asarray(values[k], dtype=float)
            return np.asarray((1.0 - a) * values[k] + a * values[k1], dtype=float)

        s = self.rate
        joints = None
        if self.joints:
            assert tr.q is not None and tr.qd is not None
            joints = (at(tr.q), s * at(tr.qd))
        return TaskSample(at(tr.position), s * at(tr.velocity), joints)

    def advance(self, slack_norm: float, plan_saturation: float = 0.0) -> None:
        """Move ``tau`` on by one period and update ``s_dot``.

        Parameters
        ----------
        slack_norm : float
            This period's ``||w||``, m/s.
        plan_saturation : float
            The largest ratio of the joint-space reference's velocity to its
            limit (:attr:`hocil_control.tracker.StepResult.plan_saturation`):
            above 1 a redundant robot may still meet the task, with other
            joints than the plan's, so the plan's own saturation counts too.
        """
        self.index = min(float(self.last), self.index + self.rate)
        config = self.config
        if config is None:
            return
        if slack_norm > config.slack_threshold or plan_saturation > 1.0:
            self.rate = max(config.minimum, self.rate * math.exp(-config.slow_down * self.dt))
        else:
            self.rate = min(1.0, self.rate + config.recovery * self.dt)
        self.rate_min = min(self.rate_min, self.rate)


__all__ = ["ReferenceClock", "TimeScalingConfig"]
