"""Differential-drive paths from holonomic plans: turn in place, drive straight, turn in place.

The planner treats a differential-drive base (``mobile_iiwa``, or a URDF robot
with a ``differential`` base, :mod:`hocil.drive`) as holonomic: its edges are
straight lines in ``q = (x_m, y_m, psi, theta_1..7)`` (thesis Eq. 2.80), where
``(x_m, y_m)`` is the arm mount P_M, a distance ``d`` ahead of the wheel-axle
midpoint P_0 along the heading ``psi``. A differential drive cannot follow
such an edge. With forward speed ``v`` of P_0 and yaw rate ``omega = psi_dot``
(Eq. 2.91), the mount moves as (Eq. 2.94, giving ``J_m`` of Eq. 2.95)::

    [x_dot_m, y_dot_m] = v [cos psi, sin psi] + d omega [-sin psi, cos psi]

so P_0 can only move along the heading. The nonholonomic constraint
(Eq. 2.92, whose printed signs are a typo, see :mod:`hocil_control.kinematics`)
is that the lateral velocity of P_0 vanishes::

    v_lat = -x_dot_m sin psi + y_dot_m cos psi - d psi_dot = 0

:func:`lateral_velocity` evaluates ``v_lat``, :func:`nonholonomic_violation`
its maximum along a trajectory.

Conversion of one planned edge a -> b
-------------------------------------
With ``P_0 = P_M - d [cos psi, sin psi]`` at both ends (:func:`axle_midpoint`):

* if P_0 moves by more than ``drive_tolerance``: (i) turn in place about
  ``P_0(a)`` from ``psi_a`` to the travel heading ``theta = atan2(dy_0, dx_0)``,
  or ``theta + pi`` (driving backwards) if that needs less rotation in total;
  (ii) drive straight from ``P_0(a)`` to ``P_0(b)`` at that heading; (iii) turn
  in place about ``P_0(b)`` to ``psi_b``. The other direction is the fallback
  when the first does not certify.
* otherwise the edge is a pure turn about P_0 (P_0 is interpolated linearly
  over it, which moves it by at most ``drive_tolerance``), or, if the heading
  does not change either, an ``"arm"`` piece in which only the arm moves.

A turn in place moves P_M on a circular arc of radius ``d`` about P_0, which
is not a straight line in ``q``: it is discretised into chords of at most
``max_turn_step`` in ``psi``. At the middle of a chord the heading is exact
and P_M is ``d (1 - cos(step / 2))`` inside the arc (7.8e-5 m for
``d = 0.25`` m and 0.05 rad), a pure translation of the whole robot, so every
body point is within that distance of its pose on the exact turn. A drive is
two waypoints: all its coordinates are affine in one progress parameter, and
the clamped spline of :func:`hocil_plan.timing.time_parameterize` through
waypoints whose base coordinates are collinear (and whose heading is
constant) keeps the base exactly on the line, whatever the arm does.

Arm joints move linearly over the whole edge, proportionally to a progress
measure that counts a drive's length in metres and a turn's rotation in
radians times ``rotation_weight`` (m/rad; the pipeline uses the ratio of the
base's linear and angular speed limits, so the arm's share of each piece
follows the base's minimum travel time). They therefore move during the
turns and the drive, and every planned waypoint is passed exactly.

Yaw range
---------
The planner's flat state space bounds the yaw to the robot's limits
(``[-pi, pi]`` for a planar base, :mod:`hocil_plan.planning`), and its edges
interpolate the yaw linearly without wrapping. The output keeps the yaw
continuous and within those limits, so the checker, the time
parameterisation and the tracker see no jump: of the representations
``theta + k pi`` of the travel heading inside the yaw range, the one with the
smallest total rotation ``|h - psi_a| + |psi_b - h|`` is used for each driving
direction. Where the yaw range spans more than ``2 pi`` this is the shortest
angular difference; with ``[-pi, pi]`` a turn that would be shortest across
``±pi`` goes the other way round, as the planner's own edges do.

Certification and fallbacks
---------------------------
Every piece is certified with
:meth:`hocil_plan.collision.CollisionChecker.certify_path` (conservative
advancement along each chord), keeping the checker's safety margin (the time
parameterisation checks the waypoints and the spline samples with that
margin). If a piece of the forward variant fails, the
reverse direction is tried; if that fails too, the planned edge is split at
its midpoint (the planned edge is collision-free, and shorter edges need
smaller turns and sweep less) and both halves are converted, recursively, up
to ``max_depth``. An edge that still cannot be converted is an expected
failure, not misuse: :func:`convert_to_drive` returns a :class:`DrivePath`
with status :attr:`DriveStatus.BLOCKED` and a message naming the edge and the
piece, which :func:`hocil_plan.pipeline.plan_world` reports as the status
``not drivable``; :meth:`DrivePath.require` raises
:class:`~hocil.errors.NonholonomicConversionError` for callers that want
an exception.

Planning for the drive
----------------------
Converting a path planned for a holonomic base fails where that path slides
sideways past an obstacle: each turn in place rotates the chassis about P_0
and swings the arm, and the straight drive offsets P_M from the planned line
by about ``d sin(beta)`` for a sideslip angle ``beta`` (measured on
``worlds/default.yaml``: the arm 5 to 19 cm inside the pillar, whatever the
direction, the subdivision or the arm timing). Subdividing does not help,
because each sub-edge still turns by ``beta``. So :func:`plan_world
<hocil_plan.pipeline.plan_world>` plans differential-drive robots with
:class:`DriveMotionValidator`: an edge is valid if its preferred
turn-drive-turn motion is, shortcuts join vertices only (a part of an edge is
not a drivable edge), and the conversion after shortcutting then certifies
what the planner checked at its resolution (falling back as above when the
certificate, unlike the sampled check, fails).

Segments
--------
The pieces are returned as rest-to-rest segments: consecutive pieces of the
same kind that continue each other without reversing (turns about the same
P_0 in the same sense, drives in the same direction, arm-only pieces) are
merged; a turn and a drive are always separate, so no spline is fitted
across the corner between them
(:func:`hocil_plan.timing.time_parameterize_segments`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from hocil.drive import DriveGeometry
from hocil.errors import NonholonomicConversionError
from hocil.robots.mobile_iiwa import BASE_PARAMETERS
from hocil.trajectory import JointTrajectory
from hocil_plan.collision import CollisionChecker
from hocil_plan.shortcut import path_length
from hocil_plan.timing import PiecewiseTrajectory

#: Segment kinds: a turn in place about P_0, a straight drive, or the arm alone.
TURN, DRIVE, ARM = "turn", "drive", "arm"
SEGMENT_KINDS = (TURN, DRIVE, ARM)


class DriveStatus(enum.Enum):
    """Outcome of :func:`convert_to_drive`."""

    CONVERTED = "converted"
    BLOCKED = "blocked"


@dataclass(frozen=True)
class DriveConfig:
    """Parameters of the conversion to a differential-drive path.

    Attributes
    ----------
    mount_offset : float
        d, the distance from P_0 to P_M along the heading, m (0: P_M is the
        axle midpoint and a turn in place does not move it; negative: P_M
        is behind the axle).
    max_turn_step : float
        Largest heading change of one chord of a turn in place, rad. P_M
        leaves the arc by at most ``d (1 - cos(max_turn_step / 2))``.
    drive_tolerance : float
        P_0 displacements up to this are turned in place, m (P_0 is then
        interpolated over the turn, a lateral drift of at most this much).
    heading_tolerance : float
        Heading changes up to this are not turned in place, rad.
    rotation_weight : float
        Metres of progress per radian of turn, m/rad, for sharing out the arm
        motion of an edge among its pieces.
    max_depth : int
        Deepest midpoint subdivision of a planned edge (up to
        ``2 ** max_depth`` sub-edges).
    certify_tolerance : float or None
        Clearance every piece must keep, m (``certify_path``'s tolerance).
        None: the checker's safety margin, because the time parameterisation
        checks the waypoints and the spline with that margin
        (``is_valid_batch = checker.check_batch``), and a piece certified only
        for contact can have waypoints inside it.
    """

    mount_offset: float = BASE_PARAMETERS.mount_offset
    max_turn_step: float = 0.05
    drive_tolerance: float = 1e-5
    heading_tolerance: float = 1e-7
    rotation_weight: float = 1.0
    max_depth: int = 4
    certify_tolerance: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.mount_offset):
            raise NonholonomicConversionError(
                f"DriveConfig.mount_offset must be finite, got {self.mount_offset}"
            )
        positive = ("max_turn_step", "drive_tolerance", "heading_tolerance")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise NonholonomicConversionError(f"DriveConfig.{name} must be > 0, got {value}")
        if not (math.isfinite(self.rotation_weight) and self.rotation_weight >= 0):
            raise NonholonomicConversionError(
                f"DriveConfig.rotation_weight must be >= 0, got {self.rotation_weight}"
            )
        if self.max_depth < 0:
            raise NonholonomicConversionError(
                f"DriveConfig.max_depth must be >= 0, got {self.max_depth}"
            )
        if self.certify_tolerance is not None and not self.certify_tolerance >= 0:
            raise NonholonomicConversionError(
                f"DriveConfig.certify_tolerance must be >= 0, got {self.certify_tolerance}"
            )


@dataclass
class DrivePath:
    """A path a differential drive can follow exactly, as rest-to-rest segments.

    Attributes
    ----------
    segments : list of ndarray, shape (M_k, n)
        Piecewise-linear segments, M_k >= 2; segment k + 1 starts at the last
        waypoint of segment k. Empty if the conversion is blocked.
    kinds : list of str
        Kind of each segment: ``"turn"``, ``"drive"`` or ``"arm"``.
    status : DriveStatus
    message : str
        Why the conversion is blocked (empty if converted).
    failed_edge : int or None
        Edge of the planned path that could not be converted.
    subdivided_edges : int
        Planned edges and sub-edges that were split at their midpoint.
    reversed_edges : int
        Converted (sub-)edges that drive backwards.
    certified_pieces : int
        Pieces given to the certificate, accepted or not.
    """

    segments: list[np.ndarray]
    kinds: list[str]
    status: DriveStatus = DriveStatus.CONVERTED
    message: str = ""
    failed_edge: int | None = None
    subdivided_edges: int = 0
    reversed_edges: int = 0
    certified_pieces: int = 0

    @property
    def ok(self) -> bool:
        """True if the path was converted."""
        return self.status is DriveStatus.CONVERTED

    @property
    def waypoints(self) -> np.ndarray:
        """All segments concatenated, shared end points once, shape (M, n)."""
        if not self.segments:
            return np.zeros((0, 0))
        return np.vstack([self.segments[0], *(s[1:] for s in self.segments[1:])])

    @property
    def length(self) -> float:
        """Length of :attr:`waypoints` (Euclidean in configuration space, m and rad mixed)."""
        wp = self.waypoints
        return path_length(wp) if len(wp) > 1 else 0.0

    def require(self) -> DrivePath:
        """Return self if converted.

        Raises
        ------
        NonholonomicConversionError
            If the conversion is blocked.
        """
        if not self.ok:
            raise NonholonomicConversionError(self.message, self.failed_edge)
        return self


# ----------------------------------------------------------------- kinematics
def axle_midpoint(q: np.ndarray, mount_offset: float) -> np.ndarray:
    """P_0, the wheel-axle midpoint, ``P_M - d [cos psi, sin psi]``.

    Parameters
    ----------
    q : ndarray, shape (n,) or (K, n)
        Configurations ``(x_m, y_m, psi, ...)``, m and rad.
    mount_offset : float
        d, m.

    Returns
    -------
    ndarray, shape (2,) or (K, 2)
        P_0, m.
    """
    q = np.asarray(q, dtype=float)
    psi = q[..., 2]
    return np.stack(
        [q[..., 0] - mount_offset * np.cos(psi), q[..., 1] - mount_offset * np.sin(psi)], axis=-1
    )


def lateral_velocity(q: np.ndarray, qd: np.ndarray, mount_offset: float) -> np.ndarray:
    """Velocity of P_0 across the heading, the nonholonomic constraint's residual.

    ``v_lat = -x_dot_m sin psi + y_dot_m cos psi - d psi_dot``, zero for a
    motion a differential drive can make (Eqs. 2.92 and 2.94).

    Parameters
    ----------
    q, qd : ndarray, shape (K, n)
        Configurations and their velocities, m, rad, m/s, rad/s.
    mount_offset : float
        d, m.

    Returns
    -------
    ndarray, shape (K,)
        Lateral velocity of P_0, m/s.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    psi = q[:, 2]
    return -qd[:, 0] * np.sin(psi) + qd[:, 1] * np.cos(psi) - mount_offset * qd[:, 2]


def wheel_rates(q: np.ndarray, qd: np.ndarray, params: DriveGeometry) -> np.ndarray:
    """Wheel speeds that realise the base velocity, Eq. (2.91) inverted.

    The forward speed of P_0 is ``v = x_dot_m cos psi + y_dot_m sin psi``
    (Eq. 2.94 projected on the heading) and ``omega = psi_dot``; the wheels
    turn at ``(v -/+ b omega) / r``. The lateral part of the velocity, which
    no wheel speed can produce, is ignored (see :func:`lateral_velocity`).

    Parameters
    ----------
    q, qd : ndarray, shape (K, n)
        Configurations and velocities.
    params : DriveGeometry
        Wheel radius r and half track b, m (``RobotModel.drive``).

    Returns
    -------
    ndarray, shape (K, 2)
        Left and right wheel speeds, rad/s.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    psi = q[:, 2]
    v = qd[:, 0] * np.cos(psi) + qd[:, 1] * np.sin(psi)
    bw = params.half_track * qd[:, 2]
    return np.stack([v - bw, v + bw], axis=1) / params.wheel_radius


def dense_times(trajectory: JointTrajectory, period: float = 1e-3) -> np.ndarray:
    """Times every ``period`` over a trajectory plus its piece boundaries, s, shape (M,)."""
    t = np.linspace(0.0, trajectory.duration, max(2, math.ceil(trajectory.duration / period) + 1))
    if isinstance(trajectory, PiecewiseTrajectory):
        t = np.union1d(t, trajectory.start_times)
    return t


def nonholonomic_violation(
    trajectory: JointTrajectory, mount_offset: float, period: float = 1e-3
) -> float:
    """Largest ``|v_lat|`` of P_0 (m/s) over the trajectory sampled every ``period`` s.

    See :func:`lateral_velocity`; ``period`` should be well below the
    duration of the shortest piece.
    """
    q, qd, _ = trajectory.sample(dense_times(trajectory, period))
    return float(np.max(np.abs(lateral_velocity(q, qd, mount_offset))))


# ----------------------------------------------------------------- conversion
@dataclass
class _Piece:
    kind: str
    waypoints: np.ndarray


@dataclass
class _Converter:
    """Converts edges; keeps the statistics and the first failure."""

    checker: CollisionChecker
    config: DriveConfig
    yaw_range: tuple[float, float]
    subdivided: int = 0
    reversed: int = 0
    certified: int = 0
    failure: str = ""

    def pose(self, p0: np.ndarray, psi: float, arm: np.ndarray) -> np.ndarray:
        d = self.config.mount_offset
        return np.concatenate([[p0[0] + d * math.cos(psi), p0[1] + d * math.sin(psi), psi], arm])

    def turn(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Chords of the turn in place from ``u`` to ``v`` (P_0 interpolated), shape (M, n)."""
        d = self.config.mount_offset
        steps = max(1, math.ceil(abs(v[2] - u[2]) / self.config.max_turn_step - 1e-9))
        psi = np.linspace(u[2], v[2], steps + 1)
        p0 = np.linspace(axle_midpoint(u, d), axle_midpoint(v, d), steps + 1)
        out = np.empty((steps + 1, len(u)))
        out[:, 0] = p0[:, 0] + d * np.cos(psi)
        out[:, 1] = p0[:, 1] + d * np.sin(psi)
        out[:, 2] = psi
        out[:, 3:] = np.linspace(u[3:], v[3:], steps + 1)
        # The end points are the given ones bit for bit, so segments join exactly.
        out[0], out[-1] = u, v
        return out

    def headings(self, psi_a: float, psi_b: float, theta: float) -> list[tuple[float, bool]]:
        """Travel headings ``(h, backwards)`` in the yaw range, least total rotation first.

        Per driving direction the representation ``theta + k pi`` (k even:
        forwards, odd: backwards) with the least ``|h - psi_a| + |psi_b - h|``.
        """
        lo, hi = self.yaw_range
        best: dict[bool, tuple[float, float]] = {}
        span = hi - lo
        k_max = 2 + (math.ceil(span / math.pi) if math.isfinite(span) else 2)
        for k in range(-k_max, k_max + 1):
            h = theta + k * math.pi
            if not (lo - 1e-12 <= h <= hi + 1e-12):
                continue
            h = min(max(h, lo), hi)
            cost = abs(h - psi_a) + abs(psi_b - h)
            backwards = k % 2 != 0
            if backwards not in best or cost < best[backwards][0]:
                best[backwards] = (cost, h)
        order = sorted(best.items(), key=lambda item: item[1][0])
        return [(h, backwards) for backwards, (_, h) in order]

    def turn_drive_turn(self, a: np.ndarray, b: np.ndarray, h: float) -> list[_Piece]:
        """Pieces of the edge ``a -> b`` driven at heading ``h``."""
        cfg = self.config
        d = cfg.mount_offset
        p0a, p0b = axle_midpoint(a, d), axle_midpoint(b, d)
        turn1 = abs(h - a[2]) > cfg.heading_tolerance
        turn2 = abs(b[2] - h) > cfg.heading_tolerance
        w1 = cfg.rotation_weight * abs(h - a[2]) if turn1 else 0.0
        w2 = float(np.hypot(*(p0b - p0a)))
        w3 = cfg.rotation_weight * abs(b[2] - h) if turn2 else 0.0
        total = w1 + w2 + w3
        arm_a, arm_b = a[3:], b[3:]
        # Knots: start, end of the first turn, end of the drive, end.
        r1 = self.pose(p0a, h, arm_a + (w1 / total) * (arm_b - arm_a)) if turn1 else a
        r2 = self.pose(p0b, h, arm_a + ((w1 + w2) / total) * (arm_b - arm_a)) if turn2 else b
        pieces = []
        if turn1:
            pieces.append(_Piece(TURN, self.turn(a, r1)))
        pieces.append(_Piece(DRIVE, np.array([r1, r2])))
        if turn2:
            pieces.append(_Piece(TURN, self.turn(r2, b)))
        return pieces

    def variants(self, a: np.ndarray, b: np.ndarray) -> Iterator[tuple[list[_Piece], bool]]:
        """Candidate conversions of ``a -> b``, preferred first, with their ``backwards`` flag."""
        cfg = self.config
        d = cfg.mount_offset
        delta = axle_midpoint(b, d) - axle_midpoint(a, d)
        if float(np.hypot(*delta)) <= cfg.drive_tolerance:
            kind = TURN if abs(b[2] - a[2]) > cfg.heading_tolerance else ARM
            yield ([_Piece(kind, self.turn(a, b) if kind == TURN else np.array([a, b]))], False)
            return
        theta = math.atan2(delta[1], delta[0])
        for h, backwards in self.headings(float(a[2]), float(b[2]), theta):
            yield self.turn_drive_turn(a, b, h), backwards

    def certify(self, pieces: list[_Piece]) -> str:
        """Empty string if every piece is certified, else what failed."""
        d = self.config.mount_offset
        tolerance = self.config.certify_tolerance
        if tolerance is None:
            tolerance = self.checker.margin
        for piece in pieces:
            self.certified += 1
            ok, bad = self.checker.certify_path(piece.waypoints, tolerance=tolerance)
            if not ok:
                wp = piece.waypoints
                p0 = axle_midpoint(wp[bad], d)
                if piece.kind == TURN:
                    what = (
                        f"turn in place about P_0 = ({p0[0]:.3f}, {p0[1]:.3f}) m from "
                        f"psi = {wp[0, 2]:.3f} to {wp[-1, 2]:.3f} rad"
                    )
                elif piece.kind == DRIVE:
                    p1 = axle_midpoint(wp[-1], d)
                    what = (
                        f"drive of P_0 from ({p0[0]:.3f}, {p0[1]:.3f}) to "
                        f"({p1[0]:.3f}, {p1[1]:.3f}) m at psi = {wp[0, 2]:.3f} rad"
                    )
                else:
                    what = f"arm motion at P_0 = ({p0[0]:.3f}, {p0[1]:.3f}) m"
                return f"the {what} is not certified collision-free (chord {bad})"
        return ""

    def edge(self, a: np.ndarray, b: np.ndarray, depth: int, max_depth: int) -> list[_Piece] | None:
        """Certified pieces of ``a -> b``, subdividing up to ``max_depth``; None if blocked."""
        for pieces, backwards in self.variants(a, b):
            why = self.certify(pieces)
            if not why:
                self.reversed += int(backwards)
                return pieces
            if not self.failure:
                self.failure = why
        if depth >= max_depth:
            return None
        self.subdivided += 1
        mid = 0.5 * (a + b)
        left = self.edge(a, mid, depth + 1, max_depth)
        if left is None:
            return None
        right = self.edge(mid, b, depth + 1, max_depth)
        return None if right is None else left + right


def _sense(piece: _Piece, mount_offset: float) -> float:
    """+1 / -1: direction of a turn (psi) or a drive (along the heading); 0 for the arm."""
    wp = piece.waypoints
    if piece.kind == TURN:
        return math.copysign(1.0, wp[-1, 2] - wp[0, 2])
    if piece.kind == DRIVE:
        delta = axle_midpoint(wp[-1], mount_offset) - axle_midpoint(wp[0], mount_offset)
        return math.copysign(1.0, delta[0] * math.cos(wp[0, 2]) + delta[1] * math.sin(wp[0, 2]))
    return 0.0


def _merge(pieces: list[_Piece], mount_offset: float) -> list[_Piece]:
    """Join consecutive pieces of one kind that continue each other without reversing.

    Two adjacent turns share their pivot P_0 and two adjacent drives their
    heading (both go through the shared waypoint), so the kind and the sense
    decide; adjacent arm-only pieces always join.
    """
    merged = [pieces[0]]
    for piece in pieces[1:]:
        last = merged[-1]
        if piece.kind == last.kind and _sense(piece, mount_offset) == _sense(last, mount_offset):
            merged[-1] = _Piece(last.kind, np.vstack([last.waypoints, piece.waypoints[1:]]))
        else:
            merged.append(piece)
    return merged


def _validate_path(path: np.ndarray, n: int) -> np.ndarray:
    try:
        wp = np.array(path, dtype=float)
    except (TypeError, ValueError) as exc:
        raise NonholonomicConversionError(f"the path is not a numeric array: {exc}") from exc
    if wp.ndim != 2 or wp.shape[1] != n or len(wp) < 1:
        raise NonholonomicConversionError(
            f"the path must have shape (N, {n}) with N >= 1, got {wp.shape}"
        )
    if not np.all(np.isfinite(wp)):
        i = int(np.argwhere(~np.isfinite(wp))[0, 0])
        raise NonholonomicConversionError(f"waypoint {i} of the path is not finite")
    return wp


def convert_to_drive(
    path: np.ndarray, checker: CollisionChecker, config: DriveConfig | None = None
) -> DrivePath:
    """Convert a planned piecewise-linear path into certified differential-drive segments.

    See the module docstring for the construction, the yaw convention and
    the fallbacks.

    Parameters
    ----------
    path : ndarray, shape (N, n)
        Planned waypoints ``(x_m, y_m, psi, theta_1..)``, m and rad, whose
        edges are collision-free (e.g. certified).
    checker : CollisionChecker
        Checker of the robot (planar base) and its world; certifies the pieces.
    config : DriveConfig, optional
        Defaults to ``DriveConfig()`` (the mobile iiwa's mount offset).

    Returns
    -------
    DrivePath
        Rest-to-rest segments through every planned waypoint, or status
        :attr:`DriveStatus.BLOCKED` with a message and the failed edge.

    Raises
    ------
    NonholonomicConversionError
        If the robot has no planar base or the path is malformed.
    """
    cfg = config if config is not None else DriveConfig()
    robot = checker.robot
    if not robot.is_planar:
        raise NonholonomicConversionError(
            f"robot '{robot.name}' has no planar base to convert to a differential drive"
        )
    wp = _validate_path(path, robot.n)
    yaw_range = (float(robot.limits.lower[2]), float(robot.limits.upper[2]))
    conv = _Converter(checker, cfg, yaw_range)
    pieces: list[_Piece] = []
    for k in range(len(wp) - 1):
        a, b = wp[k], wp[k + 1]
        if np.array_equal(a, b):
            continue
        conv.failure = ""
        edge = conv.edge(a, b, 0, cfg.max_depth)
        if edge is None:
            return DrivePath(
                [],
                [],
                status=DriveStatus.BLOCKED,
                message=(
                    f"edge {k} of {len(wp) - 1} cannot be driven by the differential drive: "
                    f"{conv.failure}, and neither the other driving direction nor "
                    f"{cfg.max_depth} levels of midpoint subdivision gave certified pieces"
                ),
                failed_edge=k,
                subdivided_edges=conv.subdivided,
                reversed_edges=conv.reversed,
                certified_pieces=conv.certified,
            )
        pieces.extend(edge)
    if not pieces:
        pieces = [_Piece(ARM, wp[[0, -1]])]
    merged = _merge(pieces, cfg.mount_offset)
    return DrivePath(
        [p.waypoints for p in merged],
        [p.kind for p in merged],
        subdivided_edges=conv.subdivided,
        reversed_edges=conv.reversed,
        certified_pieces=conv.certified,
    )


# ------------------------------------------------------------- planning check
def _coarse_to_fine(count: int) -> np.ndarray:
    """Indices 1..count, those with more trailing zero bits first (a bisection order)."""
    k = np.arange(1, count + 1)
    return k[np.argsort(-(k & -k), kind="stable")]


class DriveMotionValidator:
    """Discrete check of the motion that drives a planned edge, for the planner.

    The planner's edges stay straight lines in ``q`` (its state space, cost and
    sampling are unchanged), but an edge ``a -> b`` is valid only if the
    turn-drive-turn motion that :func:`convert_to_drive` tries first for it
    (the driving direction with the least rotation) is: its states, spaced at
    most ``resolution`` apart (Euclidean, m and rad) along every chord, are
    checked coarse to fine in batches. Paths planned with it can be converted
    edge by edge; the certificate (:meth:`certify`, conservative advancement)
    is still needed, as for a holonomic path checked at a resolution.

    The motion of ``b -> a`` is that of ``a -> b`` reversed (same heading, same
    arm progress), so the check is symmetric, as a bidirectional planner needs.

    Parameters
    ----------
    checker : CollisionChecker
        Checker of a robot with a planar base.
    resolution : float
        Largest distance between checked states, configuration units.
    config : DriveConfig, optional
    chunk : int
        States per batch call.
    """

    def __init__(
        self,
        checker: CollisionChecker,
        resolution: float,
        config: DriveConfig | None = None,
        chunk: int = 32,
    ) -> None:
        if not checker.robot.is_planar:
            raise NonholonomicConversionError(
                f"robot '{checker.robot.name}' has no planar base to drive"
            )
        if not resolution > 0:
            raise NonholonomicConversionError(f"resolution must be > 0, got {resolution}")
        self.checker = checker
        self.resolution = float(resolution)
        self.config = config if config is not None else DriveConfig()
        self.chunk = chunk
        lower, upper = checker.robot.limits.lower, checker.robot.limits.upper
        self._conv = _Converter(checker, self.config, (float(lower[2]), float(upper[2])))

    def motion_states(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """States of the preferred drive motion of ``(a, b]``, shape (M, n), ending at ``b``."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        pieces, _ = next(self._conv.variants(a, b))
        chords = np.vstack([pieces[0].waypoints, *(p.waypoints[1:] for p in pieces[1:])])
        steps = np.maximum(
            1, np.ceil(np.linalg.norm(np.diff(chords, axis=0), axis=1) / self.resolution)
        ).astype(int)
        # For each chord k, the fractions 1/steps_k, ..., 1 of it.
        starts = np.repeat(np.arange(len(steps)), steps)
        local = np.arange(int(steps.sum())) - np.repeat(np.cumsum(steps) - steps, steps) + 1
        frac = (local / steps[starts])[:, None]
        states = chords[starts] + frac * (chords[starts + 1] - chords[starts])
        states[-1] = b
        return states

    def __call__(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True if every checked state of the drive motion of ``(a, b]`` is valid."""
        if np.array_equal(a, b):
            return self.checker.is_valid(np.asarray(b, dtype=float))
        states = self.motion_states(a, b)
        order = _coarse_to_fine(len(states)) - 1
        for k in range(0, len(order), self.chunk):
            if not np.all(self.checker.check_batch(states[order[k : k + self.chunk]])):
                return False
        return True

    def certify(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True if ``a -> b`` converts, without subdivision, into certified pieces."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if np.array_equal(a, b):
            return True
        self._conv.failure = ""
        return self._conv.edge(a, b, 0, 0) is not None
