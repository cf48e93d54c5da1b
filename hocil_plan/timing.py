"""Time parameterisation of planned paths with TOPPRA.

:func:`time_parameterize` turns a piecewise-linear, collision-free joint path
into a time-optimal, rest-to-rest trajectory that respects per-coordinate
velocity and acceleration limits and, for a planar base, a bound on the base's
linear speed ``sqrt(xd^2 + yd^2)``.

Pipeline
--------
1. The waypoints are validated and consecutive duplicates removed.
2. A C2 cubic spline with zero end derivatives is fitted through the
   waypoints, parameterised by cumulative chord length ``s``. A cubic spline
   cuts (and overshoots) corners, so when a validity function is given the
   spline is sampled densely and, where it is invalid, midpoints are inserted
   into the polyline segments around the offending ``s`` (points *on* the
   segments, so the refitted spline hugs the polyline); this is repeated up to
   ``max_refinements`` times.
3. TOPPRA (reachability analysis, constant-acceleration output) computes the
   time-optimal path velocity ``sd(s)`` on a grid.
4. TOPPRA enforces the limits only at gridpoints (NOTES.md: "TOPPRA 0.6.10").
   The limits are therefore shrunk by a margin (0.99 to start with), the result
   is checked by dense sampling between the gridpoints, and the margin of a
   violated quantity is shrunk and TOPPRA re-run until the dense check passes.
5. The samples of the timed trajectory are checked for validity. They fall
   between the spline's validity samples of step 2, so one can be invalid
   where the spline dips between two of them; the spline is then re-checked
   (and refined) at a 4x finer resolution and re-timed, up to
   :data:`SAMPLE_RECHECKS` times.

The planar base speed bound is exact at the gridpoints: along the path
``xd = x'(s) sd``, so per-axis limits ``v_max |x'| / ||(x', y')||`` and
``v_max |y'| / ||(x', y')||`` bound the norm ``||(xd, yd)||`` by ``v_max``.
They are given to TOPPRA through one
:class:`toppra.constraint.JointVelocityConstraintVarying` that also carries the
per-joint limits (element-wise minimum).

Rest-to-rest segments
---------------------
:func:`time_parameterize_segments` times several paths that must each start
and end at rest (a differential drive's turns in place and straight drives,
:mod:`hocil_plan.nonholonomic`) one by one with :func:`time_parameterize` and
plays them back to back as a :class:`PiecewiseTrajectory`, which has the
interface of :class:`JointTrajectory`. No spline is fitted across a segment
boundary, so the corners between segments are not rounded.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from hocil.errors import TimeParameterizationError
from hocil.robot import RobotModel
from hocil.trajectory import JointTrajectory
from hocil.world import TimingSettings

logger = logging.getLogger(__name__)

#: Times a path is re-timed after a spline check at a 4x finer resolution when
#: a time sample of its trajectory is invalid (``worlds/tabletop.yaml``: 1 seed
#: in 20 at the default resolution).
SAMPLE_RECHECKS = 2

#: Initial fraction of the limits given to TOPPRA (the dense check may shrink it).
INITIAL_MARGIN = 0.99
#: Dense ratios above this trigger a smaller margin and another TOPPRA run.
TARGET_RATIO = 1.0
#: Dense ratios above this after all TOPPRA runs are an error.
MAX_RATIO = 1.01
#: Maximum number of TOPPRA runs for the margin search.
MAX_TOPPRA_RUNS = 6
#: A segment slower than this factor times its bang-bang bound (plus
#: ``STALL_SLACK`` s) is re-timed on other grids (:func:`time_parameterize_segments`).
STALL_FACTOR = 4.0
STALL_SLACK = 0.5
#: Consecutive waypoints closer than this (Euclidean, rad or m mixed) are merged;
#: a path shorter than this stays put (TOPPRA fails on paths of ~1e-8).
DUPLICATE_TOLERANCE = 1e-6

ValidityFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TimingLimits:
    """Kinematic limits used by the time parameterisation.

    Attributes
    ----------
    velocity : ndarray, shape (n,)
        Per-coordinate bound on ``|qd|``, rad/s or m/s.
    acceleration : ndarray, shape (n,)
        Per-coordinate bound on ``|qdd|``, rad/s^2 or m/s^2.
    planar_base : bool
        If True, coordinates 0 and 1 are the base ``x, y`` (m) and 2 its yaw
        (rad). The yaw rate limit is ``velocity[2]`` and the per-axis base
        accelerations are ``acceleration[0:3]``.
    base_linear_velocity : float or None
        Bound on the base's linear speed ``sqrt(xd^2 + yd^2)``, m/s (only with
        ``planar_base``). ``velocity[0:2]`` still bound each axis.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    planar_base: bool = False
    base_linear_velocity: float | None = None


class TimedSplinePath:
    """A spline path ``q(s)`` timed by a piecewise constant-acceleration ``s(t)``.

    This evaluates the same continuous trajectory as toppra's
    ``ParametrizeConstAccel`` (kept as :attr:`toppra_trajectory`), vectorised.
    On grid interval ``i`` (``t_i <= t < t_{i+1}``), with ``tau = t - t_i``:
    ``s = s_i + sd_i tau + u_i tau^2 / 2``, ``sd = sd_i + u_i tau``,
    ``qd = q'(s) sd`` and ``qdd = q''(s) sd^2 + q'(s) u_i``.

    Parameters
    ----------
    path : toppra.SplineInterpolator
        Geometric path ``q(s)``, ``s`` in [0, L] (chord length, mixed units).
    gridpoints : ndarray, shape (G,)
        Path parameters of the TOPPRA grid, increasing, from 0 to L.
    sd : ndarray, shape (G,)
        Path velocity ``ds/dt`` at the gridpoints, 1/s (0 at both ends).
    toppra_trajectory : object, optional
        The toppra trajectory object these data came from.

    Attributes
    ----------
    times : ndarray, shape (G,)
        Times of the gridpoints, s; ``times[-1]`` is the duration.
    """

    def __init__(
        self,
        path: toppra.SplineInterpolator,
        gridpoints: np.ndarray,
        sd: np.ndarray,
        toppra_trajectory: object | None = None,
    ) -> None:
        self.path = path
        self.gridpoints = np.asarray(gridpoints, dtype=float)
        self.sd = np.maximum(np.asarray(sd, dtype=float).reshape(-1), 0.0)
        self.toppra_trajectory = toppra_trajectory
        ds = np.diff(self.gridpoints)
        self.u = 0.5 * (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / ds
        self.times = np.concatenate([[0.0], np.cumsum(2.0 * ds / (self.sd[:-1] + self.sd[1:]))])

    @property
    def duration(self) -> float:
        """Duration of the trajectory, s."""
        return float(self.times[-1])

    def evaluate_on_intervals(
        self, intervals: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate at times ``times[intervals] + tau`` using those intervals' accelerations.

        Parameters
        ----------
        intervals : ndarray of int, shape (M,)
            Grid interval indices, in [0, G - 2].
        tau : ndarray, shape (M,)
            Time since the start of the interval, s.

        Returns
        -------
        s : ndarray, shape (M,)
            Path parameter.
        q, qd, qdd : ndarray, shape (M, n)
            Position, velocity (per s) and acceleration (per s^2).
        """
        sd0 = self.sd[intervals]
        u = self.u[intervals]
        s = self.gridpoints[intervals] + sd0 * tau + 0.5 * u * tau**2
        s = np.clip(s, self.gridpoints[0], self.gridpoints[-1])
        sd = sd0 + u * tau
        q = self.path(s, 0)
        dq = self.path(s, 1)
        ddq = self.path(s, 2)
        qd = dq * sd[:, None]
        qdd = ddq * (sd**2)[:, None] + dq * u[:, None]
        return s, q, qd, qdd

    def __call__(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate at ``times`` (s, shape (M,)); outside [0, T] the robot is at rest.

        Returns
        -------
        q, qd, qdd : ndarray, shape (M, n)
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        tc = np.clip(t, 0.0, self.duration)
        idx = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.u) - 1)
        _, q, qd, qdd = self.evaluate_on_intervals(idx, tc - self.times[idx])
        outside = (t < 0.0) | (t > self.duration)
        qd[outside] = 0.0
        qdd[outside] = 0.0
        return q, qd, qdd


@dataclass
class PiecewiseTrajectory(JointTrajectory):
    """Rest-to-rest trajectories played one after the other.

    A path that must stop at some of its waypoints (a differential drive
    turning in place at a corner, :mod:`hocil_plan.nonholonomic`) is timed
    piece by piece, each piece with :func:`time_parameterize`, and the pieces
    are concatenated here. Every piece starts and ends at rest, so the whole
    trajectory is C1 (positions and velocities continuous) with bounded,
    piecewise continuous accelerations, like a single :class:`JointTrajectory`.
    The inherited sampled arrays and :meth:`sample` cover the whole
    trajectory, so this is a drop-in replacement for :class:`JointTrajectory`.

    Attributes
    ----------
    pieces : tuple of JointTrajectory
        The rest-to-rest pieces, in order, each with its own time starting at
        0 (pieces of zero duration are dropped).
    start_times : ndarray, shape (P,)
        Time at which each piece starts, s; ``start_times[0] = 0`` and
        ``start_times[k + 1] = start_times[k] + pieces[k].duration``.
    """

    pieces: tuple[JointTrajectory, ...] = ()
    start_times: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the continuous trajectory (as :meth:`JointTrajectory.sample`).

        At a boundary between two pieces both are at rest at the same
        configuration; the later piece is evaluated there.
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        if not self.pieces:
            return super().sample(t)
        return _sample_pieces(self.pieces, self.start_times, t)


def _sample_pieces(
    pieces: Sequence[JointTrajectory], start_times: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate consecutive rest-to-rest pieces at times ``t`` (s, shape (M,))."""
    n = pieces[0].q.shape[1]
    q = np.empty((len(t), n))
    qd = np.empty((len(t), n))
    qdd = np.empty((len(t), n))
    which = np.clip(np.searchsorted(start_times, t, side="right") - 1, 0, len(pieces) - 1)
    for k in np.unique(which):
        mask = which == k
        # Outside its own [0, T_k] a piece rests at its end points, which is
        # right for t < 0 (first piece) and t > duration (last piece).
        q[mask], qd[mask], qdd[mask] = pieces[k].sample(t[mask] - start_times[k])
    return q, qd, qdd


@dataclass(frozen=True)
class TimingReport:
    """How well the returned trajectory respects the limits, and what it cost.

    Attributes
    ----------
    max_velocity_ratio : float
        Maximum over the dense samples and coordinates of ``|qd| / limit``,
        including the base speed ``||(xd, yd)|| / base_linear_velocity``.
    max_acceleration_ratio : float
        Maximum over the dense samples and coordinates of ``|qdd| / limit``.
    dense_samples : int
        Number of time samples of the dense check.
    gridpoints : int
        Number of TOPPRA gridpoints actually used (the uniform grid plus the
        spline knots).
    refinements : int
        How many times waypoints were densified to keep the spline valid.
    velocity_margin : float
        Fraction of the velocity limits given to TOPPRA in the final run.
    acceleration_margin : float
        Fraction of the acceleration limits given to TOPPRA in the final run.
    toppra_runs : int
        Number of TOPPRA runs of the margin search.
    """

    max_velocity_ratio: float
    max_acceleration_ratio: float
    dense_samples: int
    gridpoints: int
    refinements: int
    velocity_margin: float = INITIAL_MARGIN
    acceleration_margin: float = INITIAL_MARGIN
    toppra_runs: int = 1


def limits_from_robot(robot: RobotModel, settings: TimingSettings) -> TimingLimits:
    """Build the timing limits of a robot under ``time_parameterization`` settings.

    The overrides replace the robot's limits first: ``base_*`` (only for a
    planar base; ignored otherwise) and ``joint_acceleration`` (every non-base
    joint). Then all velocity limits, including the base speed norm, are
    multiplied by ``velocity_scale`` and all acceleration limits by
    ``acceleration_scale``.

    Parameters
    ----------
    robot : RobotModel
        Robot whose :attr:`RobotModel.limits` are the nominal limits.
    settings : TimingSettings
        Scales and overrides (m/s, rad/s, m/s^2, rad/s^2).

    Returns
    -------
    TimingLimits
        Arrays of shape (n,). For a planar base, ``base_linear_velocity`` is the
        override or, without one, the smaller of the robot's x and y limits.
    """
    vel = np.array(robot.limits.velocity, dtype=float)
    acc = np.array(robot.limits.acceleration, dtype=float)
    base_speed: float | None = None
    first_joint = 0
    if robot.is_planar:
        first_joint = 3
        if settings.base_linear_velocity is not None:
            vel[0:2] = settings.base_linear_velocity
        if settings.base_angular_velocity is not None:
            vel[2] = settings.base_angular_velocity
        if settings.base_linear_acceleration is not None:
            acc[0:2] = settings.base_linear_acceleration
        if settings.base_angular_acceleration is not None:
            acc[2] = settings.base_angular_acceleration
        base_speed = float(min(vel[0], vel[1]))
    else:
        overrides = (
            settings.base_linear_velocity,
            settings.base_angular_velocity,
            settings.base_linear_acceleration,
            settings.base_angular_acceleration,
        )
        if any(v is not None for v in overrides):
            logger.debug("robot %s has no planar base: base_* timing settings ignored", robot.name)
    if settings.joint_acceleration is not None:
        acc[first_joint:] = settings.joint_acceleration
    vel *= settings.velocity_scale
    acc *= settings.acceleration_scale
    if base_speed is not None:
        base_speed *= settings.velocity_scale
    return TimingLimits(
        velocity=vel,
        acceleration=acc,
        planar_base=robot.is_planar,
        base_linear_velocity=base_speed,
    )


# ---------------------------------------------------------------- validation
def _validate_limits(limits: TimingLimits, n: int) -> tuple[np.ndarray, np.ndarray]:
    vel = np.asarray(limits.velocity, dtype=float)
    acc = np.asarray(limits.acceleration, dtype=float)
    for name, arr in (("velocity", vel), ("acceleration", acc)):
        if arr.shape != (n,):
            raise TimeParameterizationError(
                f"{name} limits have shape {arr.shape}, expected ({n},) to match the waypoints"
            )
        if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
            raise TimeParameterizationError(
                f"{name} limits must be finite and positive, got {np.array2string(arr)}"
            )
    if limits.planar_base and n < 3:
        raise TimeParameterizationError(
            f"a planar base needs at least 3 coordinates (x, y, yaw), got {n}"
        )
    if limits.base_linear_velocity is not None:
        if not limits.planar_base:
            raise TimeParameterizationError("base_linear_velocity is only valid with planar_base")
        v = limits.base_linear_velocity
        if not (math.isfinite(v) and v > 0):
            raise TimeParameterizationError(
                f"base_linear_velocity must be finite and positive, got {v}"
            )
    return vel, acc


def _validate_waypoints(waypoints: np.ndarray, joint_names: Sequence[str]) -> np.ndarray:
    try:
        wp = np.array(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TimeParameterizationError(f"waypoints are not a numeric array: {exc}") from exc
    if wp.ndim != 2:
        raise TimeParameterizationError(
            f"waypoints must be a 2-D array (N, n), got shape {wp.shape}"
        )
    n_pts, n = wp.shape
    if n != len(joint_names):
        raise TimeParameterizationError(
            f"waypoints have {n} coordinates but {len(joint_names)} joint names were given"
        )
    if n == 0:
        raise TimeParameterizationError("waypoints have no coordinates")
    if n_pts < 2:
        raise TimeParameterizationError(f"a path needs at least 2 waypoints, got {n_pts}")
    bad = ~np.isfinite(wp)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise TimeParameterizationError(
            f"waypoint {i} has a non-finite value in coordinate {j} ({joint_names[j]}): {wp[i, j]}"
        )
    return wp


def _remove_duplicates(wp: np.ndarray) -> np.ndarray:
    keep = [0]
    for i in range(1, len(wp)):
        if np.linalg.norm(wp[i] - wp[keep[-1]]) > DUPLICATE_TOLERANCE:
            keep.append(i)
    if len(keep) > 1 and keep[-1] != len(wp) - 1:
        keep[-1] = len(wp) - 1  # end exactly at the last waypoint
    return wp[keep]


def _check_validity(is_valid_batch: ValidityFunction, qs: np.ndarray) -> np.ndarray:
    ok = np.asarray(is_valid_batch(qs), dtype=bool).reshape(-1)
    if ok.shape != (len(qs),):
        raise TimeParameterizationError(
            f"is_valid_batch returned shape {ok.shape} for {len(qs)} configurations"
        )
    return ok


# ------------------------------------------------------------- geometric path
def _chord_parameters(wp: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])


def _fit_spline(ss: np.ndarray, wp: np.ndarray) -> toppra.SplineInterpolator:
    return toppra.SplineInterpolator(ss, wp, bc_type="clamped")


def _dense_path_parameters(
    path: toppra.SplineInterpolator, length: float, resolution: float
) -> np.ndarray:
    """Path parameters (M,) such that no coordinate moves more than ``resolution`` between them."""
    s0 = np.linspace(0.0, length, max(2, math.ceil(length / resolution) + 1))
    step = np.abs(np.diff(path(s0, 0), axis=0)).max(axis=1)
    sub = np.maximum(1, np.ceil(step / resolution)).astype(int)
    start = np.repeat(s0[:-1], sub)
    width = np.repeat(np.diff(s0) / sub, sub)
    offset = np.arange(int(sub.sum())) - np.repeat(np.cumsum(sub) - sub, sub)
    return np.concatenate([start + offset * width, [length]])


def _refine_until_valid(
    wp: np.ndarray,
    is_valid_batch: ValidityFunction,
    max_refinements: int,
    resolution: float,
) -> tuple[np.ndarray, np.ndarray, toppra.SplineInterpolator, int]:
    """Densify the polyline until its spline is valid at every dense sample."""
    refinements = 0
    while True:
        ss = _chord_parameters(wp)
        path = _fit_spline(ss, wp)
        s_dense = _dense_path_parameters(path, float(ss[-1]), resolution)
        ok = _check_validity(is_valid_batch, path(s_dense, 0))
        if ok.all():
            return wp, ss, path, refinements
        bad_s = s_dense[~ok]
        if refinements >= max_refinements:
            raise TimeParameterizationError(
                f"the spline through the waypoints is invalid at s={bad_s[0]:.6g} "
                f"(of {ss[-1]:.6g}; {len(bad_s)} of {len(s_dense)} dense samples invalid) "
                f"after {refinements} refinements (max_refinements={max_refinements})"
            )
        seg = np.clip(np.searchsorted(ss, bad_s, side="right") - 1, 0, len(ss) - 2)
        marked = np.zeros(len(ss) - 1, dtype=bool)
        for d in (-1, 0, 1):
            marked[np.clip(seg + d, 0, len(ss) - 2)] = True
        mids = 0.5 * (wp[:-1][marked] + wp[1:][marked])
        insert_at = np.nonzero(marked)[0] + 1
        wp = np.insert(wp, insert_at, mids, axis=0)
        refinements += 1
        logger.debug(
            "spline invalid at %d samples (first s=%.4g): refinement %d, %d waypoints",
            len(bad_s),
            bad_s[0],
            refinements,
            len(wp),
        )


def _make_grid(ss: np.ndarray, gridpoints: int) -> np.ndarray:
    """Uniform grid of ``gridpoints`` points over [0, L] merged with the spline knots."""
    length = float(ss[-1])
    uniform = np.linspace(0.0, length, gridpoints)
    grid = np.union1d(uniform, ss)
    min_gap = 1e-3 * length / max(gridpoints - 1, 1)
    keep = np.concatenate([[True], np.diff(grid) > min_gap])
    grid = grid[keep]
    grid[-1] = length
    return grid


# -------------------------------------------------------------------- TOPPRA
def _velocity_table(
    path: toppra.SplineInterpolator,
    grid: np.ndarray,
    vel: np.ndarray,
    base_speed: float,
) -> np.ndarray:
    """Per-gridpoint velocity bounds (G, n, 2) that bound the base speed norm at ``base_speed``."""
    upper = np.tile(vel, (len(grid), 1))
    dxy = path(grid, 1)[:, :2]
    norm = np.hypot(dxy[:, 0], dxy[:, 1])
    moving = norm > 1e-12
    share = np.ones_like(dxy)
    share[moving] = np.abs(dxy[moving]) / norm[moving, None]
    # Floor: where |x'| ~ 0 the x speed is negligible anyway; keeps lower < upper.
    share = np.maximum(share, 1e-9)
    upper[:, :2] = np.minimum(upper[:, :2], base_speed * share)
    return np.stack([-upper, upper], axis=2)


def _run_toppra(
    path: toppra.SplineInterpolator,
    grid: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    base_speed: float | None,
) -> TimedSplinePath:
    if base_speed is None:
        pc_vel = toppra.constraint.JointVelocityConstraint(vel)
    else:
        table = _velocity_table(path, grid, vel, base_speed)

        def vlim(s: float) -> np.ndarray:
            i = int(np.clip(np.searchsorted(grid, s), 0, len(grid) - 1))
            if abs(grid[i] - s) <= 1e-12 * max(1.0, abs(s)):
                return table[i]
            return _velocity_table(path, np.array([s]), vel, base_speed)[0]

        pc_vel = toppra.constraint.JointVelocityConstraintVarying(vlim)
    pc_acc = toppra.constraint.JointAccelerationConstraint(acc)
    instance = toppra.algorithm.TOPPRA(
        [pc_vel, pc_acc],
        path,
        gridpoints=grid,
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    traj = instance.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise TimeParameterizationError(
            f"TOPPRA failed to parameterise the path: {instance.problem_data.return_code}"
        )
    sd = np.asarray(instance.problem_data.sd_vec, dtype=float)
    return TimedSplinePath(path, np.asarray(instance.problem_data.gridpoints), sd, traj)


def _dense_ratios(
    timed: TimedSplinePath,
    vel: np.ndarray,
    acc: np.ndarray,
    base_speed: float | None,
    per_interval: int,
) -> tuple[float, float, int]:
    """Maximum velocity and acceleration ratios over ``per_interval`` samples per grid interval.

    Both ends of every interval are sampled with that interval's path
    acceleration, so both one-sided accelerations at each gridpoint are seen.
    """
    m = max(per_interval, 2)
    n_int = len(timed.u)
    idx = np.repeat(np.arange(n_int), m)
    frac = np.tile(np.linspace(0.0, 1.0, m), n_int)
    tau = frac * np.diff(timed.times)[idx]
    _, _, qd, qdd = timed.evaluate_on_intervals(idx, tau)
    v_ratio = float(np.max(np.abs(qd) / vel))
    if base_speed is not None:
        v_ratio = max(v_ratio, float(np.max(np.hypot(qd[:, 0], qd[:, 1]))) / base_speed)
    a_ratio = float(np.max(np.abs(qdd) / acc))
    return v_ratio, a_ratio, len(idx)


def _bang_bang_time(distance: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """Rest-to-rest time (s) of each coordinate moving ``distance`` alone at its limits."""
    d = np.asarray(distance, dtype=float)
    cruise = d >= vel**2 / acc
    return np.where(cruise, d / vel + vel / acc, 2.0 * np.sqrt(d / acc))


def _sample_times(duration: float, sample_period: float) -> np.ndarray:
    t = np.arange(0.0, duration, sample_period)
    t = t[t < duration - 1e-9 * max(1.0, duration)]
    return np.concatenate([t, [duration]])


@dataclass(frozen=True)
class TimingOptions:
    """Settings of the time parameterisation.

    Attributes
    ----------
    gridpoints : int
        Points of the uniform TOPPRA grid over a path (the spline knots are
        added to it); for rest-to-rest segments, over each segment (fewer lose
        time optimality on short, curved segments: 5.6 s instead of 3.9 s for
        a turn at 60 points).
    dense_factor : int
        Samples per grid interval of the dense limit check.
    max_refinements : int
        Maximum number of waypoint densifications.
    sample_period : float
        Period of :attr:`JointTrajectory.t`, s.
    check_resolution : float
        Maximum change of any coordinate between validity samples of the
        spline, rad or m.

    Raises
    ------
    TimeParameterizationError
        For a value out of range.
    """

    gridpoints: int = 600
    dense_factor: int = 20
    max_refinements: int = 6
    sample_period: float = 0.01
    check_resolution: float = 0.01

    def __post_init__(self) -> None:
        if self.gridpoints < 2 or self.dense_factor < 1 or self.max_refinements < 0:
            raise TimeParameterizationError(
                f"need gridpoints >= 2, dense_factor >= 1, max_refinements >= 0; got "
                f"{self.gridpoints}, {self.dense_factor}, {self.max_refinements}"
            )
        if not (self.sample_period > 0 and self.check_resolution > 0):
            raise TimeParameterizationError("sample_period and check_resolution must be positive")


def time_parameterize(
    waypoints: np.ndarray,
    limits: TimingLimits,
    joint_names: Sequence[str],
    *,
    is_valid_batch: ValidityFunction | None = None,
    options: TimingOptions | None = None,
) -> tuple[JointTrajectory, TimingReport]:
    """Time-optimal, rest-to-rest trajectory along a piecewise-linear path.

    Parameters
    ----------
    waypoints : ndarray, shape (N, n)
        Collision-free piecewise-linear path, N >= 2, rad or m.
    limits : TimingLimits
        Velocity and acceleration limits, shape (n,) each.
    joint_names : sequence of str
        Coordinate names, length n.
    is_valid_batch : callable, optional
        ``(M, n) -> bool (M,)``, e.g. :meth:`CollisionChecker.check_batch`.
        If given, the spline is made valid by refinement and the time samples
        are checked.
    options : TimingOptions, optional
        Grid, checks and sample period (the defaults of :class:`TimingOptions`).

    Returns
    -------
    trajectory : JointTrajectory
        Samples at ``options.sample_period`` (plus the final time) and the
        continuous trajectory.
    report : TimingReport
        Densely sampled limit ratios (both <= 1.01) and effort counters.

    Raises
    ------
    TimeParameterizationError
        Bad input, a spline that stays invalid after ``max_refinements``,
        a TOPPRA failure, or limits that cannot be verified within 1 %.
    """
    opts = options or TimingOptions()
    names = tuple(str(j) for j in joint_names)
    wp = _validate_waypoints(waypoints, names)
    vel, acc = _validate_limits(limits, wp.shape[1])
    if is_valid_batch is not None:
        ok = _check_validity(is_valid_batch, wp)
        if not ok.all():
            raise TimeParameterizationError(
                f"waypoint {int(np.argmin(ok))} of the input path is invalid"
            )
    wp = _remove_duplicates(wp)
    if len(wp) == 1:
        q0 = wp[:1].copy()
        zeros = np.zeros_like(q0)
        return (
            JointTrajectory(np.zeros(1), q0, zeros, zeros.copy(), names, 0.0),
            TimingReport(0.0, 0.0, 1, 0, 0),
        )
    base_speed = limits.base_linear_velocity if limits.planar_base else None
    resolution = opts.check_resolution
    refinements = 0
    for attempt in range(SAMPLE_RECHECKS + 1):
        if is_valid_batch is None:
            ss = _chord_parameters(wp)
            path = _fit_spline(ss, wp)
        else:
            wp, ss, path, more = _refine_until_valid(
                wp, is_valid_batch, opts.max_refinements, resolution
            )
            refinements += more
        grid = _make_grid(ss, opts.gridpoints)
        timed, report = _search_margins(path, grid, vel, acc, base_speed, opts.dense_factor)
        report = replace(report, refinements=refinements)
        t = _sample_times(timed.duration, opts.sample_period)
        q, qd, qdd = timed(t)
        # A time sample falls between two of the spline's validity samples; if
        # it is invalid, the spline dips there between them: check the spline
        # more densely and refine again.
        if _first_invalid(is_valid_batch, q) < 0:
            break
        if attempt == SAMPLE_RECHECKS:
            _check_samples(is_valid_batch, t, q)  # raises
        resolution *= 0.25
        logger.debug("a timed sample is invalid: spline re-checked at resolution %g", resolution)
    logger.info(
        "time parameterisation: %.3f s, %d gridpoints, %d refinements, %d TOPPRA runs, "
        "ratios v=%.4f a=%.4f",
        timed.duration,
        len(grid),
        refinements,
        report.toppra_runs,
        report.max_velocity_ratio,
        report.max_acceleration_ratio,
    )
    return JointTrajectory(t, q, qd, qdd, names, timed.duration, timed), report


def _search_margins(
    path: toppra.SplineInterpolator,
    grid: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    base_speed: float | None,
    dense_factor: int,
) -> tuple[TimedSplinePath, TimingReport]:
    """Run TOPPRA with shrinking margins until the dense check passes (step 4 of the module doc).

    Raises
    ------
    TimeParameterizationError
        If the dense ratios still exceed :data:`MAX_RATIO` after
        :data:`MAX_TOPPRA_RUNS` runs.
    """
    v_margin = a_margin = INITIAL_MARGIN
    runs = 0
    while True:
        runs += 1
        speed = None if base_speed is None else v_margin * base_speed
        timed = _run_toppra(path, grid, v_margin * vel, a_margin * acc, speed)
        v_ratio, a_ratio, n_dense = _dense_ratios(timed, vel, acc, base_speed, dense_factor)
        logger.debug(
            "TOPPRA run %d: margins (%.4f, %.4f), dense ratios (%.4f, %.4f)",
            runs,
            v_margin,
            a_margin,
            v_ratio,
            a_ratio,
        )
        if (v_ratio <= TARGET_RATIO and a_ratio <= TARGET_RATIO) or runs >= MAX_TOPPRA_RUNS:
            break
        if v_ratio > TARGET_RATIO:
            v_margin *= 0.998 * TARGET_RATIO / v_ratio
        if a_ratio > TARGET_RATIO:
            a_margin *= 0.998 * TARGET_RATIO / a_ratio
    if v_ratio > MAX_RATIO or a_ratio > MAX_RATIO:
        raise TimeParameterizationError(
            f"limits exceeded between gridpoints after {runs} TOPPRA runs: velocity ratio "
            f"{v_ratio:.4f}, acceleration ratio {a_ratio:.4f} (allowed {MAX_RATIO}); "
            f"use more gridpoints"
        )
    report = TimingReport(
        max_velocity_ratio=v_ratio,
        max_acceleration_ratio=a_ratio,
        dense_samples=n_dense,
        gridpoints=len(grid),
        refinements=0,
        velocity_margin=v_margin,
        acceleration_margin=a_margin,
        toppra_runs=runs,
    )
    return timed, report


def _first_invalid(is_valid_batch: ValidityFunction | None, q: np.ndarray) -> int:
    """Index of the first invalid sample ``q[i]`` (shape (K, n)), or -1 (also without validity)."""
    if is_valid_batch is None:
        return -1
    ok = _check_validity(is_valid_batch, q)
    return -1 if ok.all() else int(np.argmin(ok))


def _check_samples(is_valid_batch: ValidityFunction | None, t: np.ndarray, q: np.ndarray) -> None:
    """Raise if a sample ``q[i]`` (at ``t[i]``, s) of a timed trajectory is invalid."""
    i = _first_invalid(is_valid_batch, q)
    if i >= 0:
        raise TimeParameterizationError(
            f"the timed trajectory is invalid at t={t[i]:.4g} s (sample {i} of {len(t)})"
        )


def time_parameterize_segments(
    segments: Sequence[np.ndarray],
    limits: TimingLimits,
    joint_names: Sequence[str],
    *,
    is_valid_batch: ValidityFunction | None = None,
    options: TimingOptions | None = None,
) -> tuple[PiecewiseTrajectory, TimingReport]:
    """Time-optimal trajectory that comes to rest at the end of every segment.

    Each segment is parameterised rest-to-rest with :func:`time_parameterize`
    (so no spline is fitted across a segment boundary, and a corner between
    two segments is traversed exactly, at rest), and the pieces are played one
    after the other as a :class:`PiecewiseTrajectory`.

    Parameters
    ----------
    segments : sequence of ndarray, shape (M_k, n)
        Piecewise-linear paths, M_k >= 2; each starts where the previous one
        ends.
    limits : TimingLimits
        Velocity and acceleration limits, shape (n,) each.
    joint_names : sequence of str
        Coordinate names, length n.
    is_valid_batch : callable, optional
        As for :func:`time_parameterize`; the concatenated samples are checked too.
    options : TimingOptions, optional
        As for :func:`time_parameterize`; ``gridpoints`` is per segment.

    Returns
    -------
    trajectory : PiecewiseTrajectory
        Samples at ``options.sample_period`` over the whole duration (plus the
        final time) and the continuous pieces.
    report : TimingReport
        Over all segments: the maximum dense ratios, the total numbers of
        dense samples, gridpoints, refinements and TOPPRA runs, and the
        smallest margins.

    Raises
    ------
    TimeParameterizationError
        No segments, segments that do not join up, or any failure of
        :func:`time_parameterize` on a segment (the message names the segment).
    """
    opts = options or TimingOptions()
    names = tuple(str(j) for j in joint_names)
    wps = _validate_segments(segments, names)
    vel, acc = _validate_limits(limits, wps[0].shape[1])
    pieces: list[JointTrajectory] = []
    reports: list[TimingReport] = []
    for k, wp in enumerate(wps):
        bound = float(np.max(_bang_bang_time(np.abs(wp[-1] - wp[0]), vel, acc)))
        try:
            piece, report = _time_segment(wp, limits, names, is_valid_batch, opts, bound)
        except TimeParameterizationError as exc:
            raise TimeParameterizationError(f"segment {k} of {len(wps)}: {exc}") from exc
        reports.append(report)
        if piece.duration > 0.0:
            pieces.append(piece)
    if not pieces:
        pieces = [time_parameterize(wps[0], limits, names)[0]]
    durations = np.array([p.duration for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    duration = float(durations.sum())
    t = _sample_times(duration, opts.sample_period) if duration > 0 else np.zeros(1)
    q, qd, qdd = _sample_pieces(pieces, starts, t)
    _check_samples(is_valid_batch, t, q)
    trajectory = PiecewiseTrajectory(
        t, q, qd, qdd, names, duration, None, pieces=tuple(pieces), start_times=starts
    )
    report = TimingReport(
        max_velocity_ratio=max(r.max_velocity_ratio for r in reports),
        max_acceleration_ratio=max(r.max_acceleration_ratio for r in reports),
        dense_samples=sum(r.dense_samples for r in reports),
        gridpoints=sum(r.gridpoints for r in reports),
        refinements=sum(r.refinements for r in reports),
        velocity_margin=min(r.velocity_margin for r in reports),
        acceleration_margin=min(r.acceleration_margin for r in reports),
        toppra_runs=sum(r.toppra_runs for r in reports),
    )
    logger.info(
        "time parameterisation of %d segments: %.3f s, %d gridpoints, ratios v=%.4f a=%.4f",
        len(wps),
        duration,
        report.gridpoints,
        report.max_velocity_ratio,
        report.max_acceleration_ratio,
    )
    return trajectory, report


def _validate_segments(segments: Sequence[np.ndarray], names: tuple[str, ...]) -> list[np.ndarray]:
    """The segments as float arrays; each must start where the previous one ends."""
    if len(segments) == 0:
        raise TimeParameterizationError("no segments to time-parameterise")
    wps = [_validate_waypoints(seg, names) for seg in segments]
    for k in range(1, len(wps)):
        gap = float(np.max(np.abs(wps[k][0] - wps[k - 1][-1])))
        if gap > 1e-9:
            raise TimeParameterizationError(
                f"segment {k} starts {gap:.3g} away from the end of segment {k - 1}"
            )
    return wps


def _time_segment(
    wp: np.ndarray,
    limits: TimingLimits,
    names: tuple[str, ...],
    is_valid_batch: ValidityFunction | None,
    options: TimingOptions,
    bound: float,
) -> tuple[JointTrajectory, TimingReport]:
    """One rest-to-rest segment, re-timed on other grids if TOPPRA stalled.

    TOPPRA 0.6.10 occasionally returns a nearly stalled profile for one grid
    (measured: a 2.35 rad turn in place took 199 s instead of 3.9 s at 100
    gridpoints, ``sd`` = 2.6e-4 at the gridpoint before the end, while 80 or
    120 gridpoints were fine). A segment that takes more than
    :data:`STALL_FACTOR` times ``bound`` (the rest-to-rest bang-bang time of
    its largest coordinate displacement, s) plus :data:`STALL_SLACK` is
    therefore parameterised again on other grids, and the fastest result is
    kept.
    """
    n = options.gridpoints
    best: tuple[JointTrajectory, TimingReport] | None = None
    for grid in (n, n + n // 3 + 1, 2 * n + 3):
        candidate = time_parameterize(
            wp,
            limits,
            names,
            is_valid_batch=is_valid_batch,
            options=replace(options, gridpoints=grid),
        )
        if best is None or candidate[0].duration < best[0].duration:
            best = candidate
        if best[0].duration <= STALL_FACTOR * bound + STALL_SLACK:
            break
        logger.debug(
            "%.3f s at %d gridpoints, bang-bang bound %.3f s: another grid",
            candidate[0].duration,
            grid,
            bound,
        )
    assert best is not None
    return best
