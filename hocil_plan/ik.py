"""Goal inverse kinematics: the IKNN step of the thesis' Algorithm 1 (Sec. 2.3.2).

:func:`solve_ik` turns an end-effector target (a world position and an optional
orientation) into a configuration that is within the joint limits and
collision-free, so a joint-space planner can use it as its goal.

Method
------
Each attempt runs a Levenberg–Marquardt iteration on the frame error, with the
Jacobian of the end-effector frame in ``LOCAL_WORLD_ALIGNED`` (Pinocchio)::

    e   = (p* - p,  R log3(R^T R*))          (6-D; only the first 3 rows without orientation)
    dq  = J^T (J J^T + lambda I)^-1 e
    q  <- clip(q + dq, lower, upper)

``lambda`` starts at :attr:`IKSettings.damping`; a step that does not reduce
``|e|^2`` is rejected and ``lambda`` multiplied by 10, an accepted one divides
it by 3 (never below the setting). Coordinates sitting on a joint limit whose
step points outwards are removed from the Jacobian for that step, so that
clipping does not stall the iteration. For a planar base the yaw (limits
``[-pi, pi]``, the full circle) is wrapped instead of clipped.

Attempts are seeded first by ``reference`` and then by random configurations
drawn from the caller's generator. For a planar base the random base is drawn
in an annulus of radius ``[0.25, 1] * base_reach`` around the target's
``(x, y)``, heading toward the target within ±45°, because the base's x/y
limits are usually the size of the room. A converged attempt is accepted if it
is within the limits and collision-free; up to :attr:`IKSettings.solutions`
are collected and the one nearest ``reference`` is returned.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hocil.errors import UnreachableGoalError
from hocil.robot import RobotModel
from hocil.world import EndEffectorTarget
from hocil_plan.collision import CollisionChecker

logger = logging.getLogger(__name__)

_LAMBDA_MAX = 1.0e8  # LM damping at which an attempt is considered stalled
_STALL_ITERATIONS = 8  # consecutive accepted steps with < 0.1 % cost decrease
_MAX_STEP = 0.5  # rad or m: largest change of one coordinate per iteration
_INNER_REACH_FRACTION = 0.25  # inner radius of the base annulus, fraction of base_reach
_HEADING_SPREAD = math.pi / 4  # rad: base yaw within this of facing the target


@dataclass(frozen=True)
class IKSettings:
    """Settings of :func:`solve_ik`.

    Attributes
    ----------
    max_restarts : int
        Maximum number of attempts (seeds), counting the ``reference`` seed.
    max_iterations : int
        Maximum Levenberg–Marquardt iterations per attempt.
    position_tolerance : float
        Converged when the end-effector position error is at most this, m.
    orientation_tolerance : float
        And, with an orientation target, the rotation error
        ``|log3(R^T R*)|`` is at most this, rad.
    damping : float
        Smallest damping ``lambda`` of the damped least squares step
        (units m² / rad²).
    base_reach : float
        For a planar base, random seeds put the base within this horizontal
        distance of the target, m.
    solutions : int
        Collect up to this many valid solutions and return the one nearest
        ``reference``. Without a reference the first valid solution is
        returned at once.
    """

    max_restarts: int = 200
    max_iterations: int = 200
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    damping: float = 1e-3
    base_reach: float = 1.3
    solutions: int = 8


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_ik`.

    Attributes
    ----------
    q : ndarray, shape (n,)
        The configuration (m for the planar base x, y; rad otherwise).
    position_error : float
        End-effector position error at ``q``, m.
    orientation_error : float
        Rotation error ``|log3(R^T R*)|`` at ``q``, rad; 0.0 for a
        position-only target.
    restarts : int
        Number of attempts (seeds) run in total, including the first.
    iterations : int
        Levenberg–Marquardt iterations summed over all attempts.
    """

    q: np.ndarray
    position_error: float
    orientation_error: float
    restarts: int
    iterations: int


def _finite_vector(value: object, size: int, what: str, role: str) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` entries, or UnreachableGoalError."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise UnreachableGoalError(role, f"target {what} is not numeric: {exc}") from exc
    if v.shape != (size,):
        raise UnreachableGoalError(role, f"target {what} must have {size} entries, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise UnreachableGoalError(role, f"target {what} is not finite: {v.tolist()}")
    return v


def _target_arrays(target: EndEffectorTarget, role: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate the target; return its position (3,) and rotation matrix (3, 3) or None."""
    p = _finite_vector(target.position, 3, "position (x, y, z in m)", role)
    if target.quaternion is None:
        return p, None
    quat = _finite_vector(target.quaternion, 4, "quaternion (w, x, y, z)", role)
    norm = float(np.linalg.norm(quat))
    if norm < 1e-9:
        raise UnreachableGoalError(role, "target quaternion has zero norm")
    w, x, y, z = quat / norm
    rot = np.array(pin.Quaternion(w, x, y, z).toRotationMatrix())
    return p, rot


class _Solver:
    """One IK problem: the robot, the target and scratch Pinocchio data."""

    def __init__(
        self,
        robot: RobotModel,
        position: np.ndarray,
        rotation: np.ndarray | None,
        settings: IKSettings,
    ) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.fid = robot.ee_frame_id
        self.lower = np.asarray(robot.limits.lower, dtype=float)
        self.upper = np.asarray(robot.limits.upper, dtype=float)
        self.p_des = position
        self.R_des = rotation
        self.m = 3 if rotation is None else 6
        self.settings = settings
        # A planar base yaw with limits [-pi, pi] is a full circle: wrap, don't clip.
        self.wrap_yaw = bool(
            robot.is_planar and self.upper[2] - self.lower[2] >= 2.0 * math.pi - 1e-9
        )
        self.eye = np.eye(self.m)

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Jacobian (m, n), error (m,), position error (m) and rotation error (rad) at q."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)
        M = self.data.oMf[self.fid]
        e_p = self.p_des - M.translation
        pos_err = float(math.sqrt(e_p @ e_p))
        if self.R_des is None:
            return J[:3], e_p, pos_err, 0.0
        R = M.rotation
        w = pin.log3(R.T @ self.R_des)
        rot_err = float(math.sqrt(w @ w))
        return J, np.concatenate((e_p, R @ w)), pos_err, rot_err

    def project(self, q: np.ndarray) -> np.ndarray:
        """Wrap the planar yaw (if a full circle) and clip to the limits."""
        if self.wrap_yaw:
            q[2] = (q[2] + math.pi) % (2.0 * math.pi) - math.pi
        return np.clip(q, self.lower, self.upper, out=q)

    def step(self, q: np.ndarray, J: np.ndarray, e: np.ndarray, lam: float) -> np.ndarray:
        """Damped least squares step, shape (n,), with outward-blocked coordinates frozen."""
        A = J @ J.T
        A += lam * self.eye
        dq = J.T @ np.linalg.solve(A, e)
        blocked = ((q <= self.lower) & (dq < 0.0)) | ((q >= self.upper) & (dq > 0.0))
        if self.wrap_yaw:
            blocked[2] = False
        if blocked.any():
            Jf = J.copy()
            Jf[:, blocked] = 0.0
            A = Jf @ Jf.T
            A += lam * self.eye
            dq = Jf.T @ np.linalg.solve(A, e)
        big = float(np.max(np.abs(dq)))
        if big > _MAX_STEP:
            dq *= _MAX_STEP / big
        return dq

    def converged(self, pos_err: float, rot_err: float) -> bool:
        s = self.settings
        return pos_err <= s.position_tolerance and rot_err <= s.orientation_tolerance

    def run(self, seed: np.ndarray) -> tuple[np.ndarray, float, float, int, bool]:
        """One Levenberg–Marquardt attempt from ``seed`` (n,).

        Returns
        -------
        q : ndarray, shape (n,)
        position_error, orientation_error : float
            m and rad.
        iterations : int
        converged : bool
        """
        s = self.settings
        q = self.project(np.array(seed, dtype=float))
        J, e, pos_err, rot_err = self.evaluate(q)
        cost = float(e @ e)
        lam = s.damping
        slow = 0
        it = 0
        while it < s.max_iterations:
            if self.converged(pos_err, rot_err):
                return q, pos_err, rot_err, it, True
            it += 1
            q_try = self.project(q + self.step(q, J, e, lam))
            J_try, e_try, pos_try, rot_try = self.evaluate(q_try)
            cost_try = float(e_try @ e_try)
            if cost_try < cost:
                slow = slow + 1 if cost_try > 0.999 * cost else 0
                q, J, e, pos_err, rot_err, cost = q_try, J_try, e_try, pos_try, rot_try, cost_try
                lam = max(lam / 3.0, s.damping)
                if slow >= _STALL_ITERATIONS:
                    break
            else:
                lam *= 10.0
                if lam > _LAMBDA_MAX:
                    break
        return q, pos_err, rot_err, it, self.converged(pos_err, rot_err)


def _random_seed(
    robot: RobotModel, solver: _Solver, rng: np.random.Generator, settings: IKSettings
) -> np.ndarray:
    """Draw a random configuration within the limits; for a planar base, near the target."""
    lo, hi = solver.lower, solver.upper
    q = rng.uniform(lo, hi)
    if robot.is_planar:
        r_out = settings.base_reach
        r_in = _INNER_REACH_FRACTION * r_out
        r = math.sqrt(rng.uniform(r_in * r_in, r_out * r_out))
        theta = rng.uniform(-math.pi, math.pi)
        tx, ty = float(solver.p_des[0]), float(solver.p_des[1])
        bx = min(max(tx + r * math.cos(theta), lo[0]), hi[0])
        by = min(max(ty + r * math.sin(theta), lo[1]), hi[1])
        heading = math.atan2(ty - by, tx - bx) + rng.uniform(-_HEADING_SPREAD, _HEADING_SPREAD)
        q[0], q[1], q[2] = bx, by, heading
        q = solver.project(q)
    return q


def solve_ik(
    robot: RobotModel,
    checker: CollisionChecker | None,
    target: EndEffectorTarget,
    *,
    rng: np.random.Generator,
    reference: np.ndarray | None = None,
    settings: IKSettings | None = None,
    role: str = "goal",
) -> IKResult:
    """Find a valid configuration whose end effector reaches ``target``.

    Parameters
    ----------
    robot : RobotModel
        Kinematic model; its position limits bound the solution.
    checker : CollisionChecker or None
        If given, a solution must satisfy ``checker.is_valid(q)``.
    target : EndEffectorTarget
        World position, shape (3,), m, and optional orientation quaternion
        ``(w, x, y, z)``, shape (4,). Without an orientation only the position
        is constrained (3-row task).
    rng : numpy.random.Generator
        Source of the random seeds; the result is deterministic for a given
        generator state.
    reference : ndarray, shape (n,), optional
        First seed, and the configuration the returned solution is nearest to
        (Euclidean distance in joint space) among the valid ones found.
    settings : IKSettings, optional
        Defaults to ``IKSettings()``.
    role : str
        ``"goal"`` or ``"start"``, for the error message.

    Returns
    -------
    IKResult
        The solution and its residual errors.

    Raises
    ------
    UnreachableGoalError
        If the target is not finite, or no attempt converged (the message
        says "out of reach" and gives the best position error in m), or every
        converged solution was in collision (the message names the most
        frequent colliding pair).
    ValueError
        If ``reference`` does not have shape (n,) or is not finite.
    """
    settings = IKSettings() if settings is None else settings
    p_des, R_des = _target_arrays(target, role)
    ref = _reference(reference, robot.n)
    solver = _Solver(robot, p_des, R_des, settings)
    found = _Attempts()
    found.run(robot, checker, solver, rng, settings, ref)
    if not found.solutions:
        reason = found.failure(p_des, R_des is not None)
        logger.info("IK failed for %s: %s", role, reason)
        raise UnreachableGoalError(role, reason)
    if ref is not None:
        dists = [float(np.linalg.norm(q - ref)) for q, _, _ in found.solutions]
        q, pos_err, rot_err = found.solutions[int(np.argmin(dists))]
    else:
        q, pos_err, rot_err = found.solutions[0]
    logger.debug(
        "IK for %s: %d valid solution(s) in %d attempts, %d iterations, position error %.2e m",
        role,
        len(found.solutions),
        found.restarts,
        found.iterations,
        pos_err,
    )
    return IKResult(
        q=q.copy(),
        position_error=pos_err,
        orientation_error=rot_err,
        restarts=found.restarts,
        iterations=found.iterations,
    )


def _reference(reference: np.ndarray | None, n: int) -> np.ndarray | None:
    """``reference`` as a flat array, shape (n,); raises ``ValueError`` if it is not one."""
    if reference is None:
        return None
    ref = np.asarray(reference, dtype=float).reshape(-1)
    if ref.shape != (n,) or not np.all(np.isfinite(ref)):
        raise ValueError(
            f"reference must be a finite configuration of shape ({n},), "
            f"got shape {np.shape(reference)}"
        )
    return ref


@dataclass
class _Attempts:
    """The restarts of :func:`solve_ik`: valid solutions found and why others failed.

    Attributes
    ----------
    solutions : list of (ndarray, float, float)
        ``(q, position error m, orientation error rad)`` of each valid solution.
    collisions : Counter
        Colliding pairs of the converged solutions that were in collision.
    in_collision : int
        Converged solutions in collision.
    best_position, best_orientation : float
        Errors of the attempt closest in position, m and rad.
    iterations, restarts : int
    """

    solutions: list[tuple[np.ndarray, float, float]] = field(default_factory=list)
    collisions: Counter[tuple[str, str]] = field(default_factory=Counter)
    in_collision: int = 0
    best_position: float = math.inf
    best_orientation: float = math.inf
    iterations: int = 0
    restarts: int = 0

    def run(
        self,
        robot: RobotModel,
        checker: CollisionChecker | None,
        solver: _Solver,
        rng: np.random.Generator,
        settings: IKSettings,
        ref: np.ndarray | None,
    ) -> None:
        """Restart from ``ref`` and random seeds until enough valid solutions are found."""
        wanted = max(1, settings.solutions) if ref is not None else 1
        for k in range(max(1, settings.max_restarts)):
            seed = (
                ref if (k == 0 and ref is not None) else _random_seed(robot, solver, rng, settings)
            )
            q, pos_err, rot_err, its, ok = solver.run(seed)
            self.restarts += 1
            self.iterations += its
            if pos_err < self.best_position:
                self.best_position, self.best_orientation = pos_err, rot_err
            if not ok:
                continue
            if robot.within_limits(q, tol=0.0):
                continue  # cannot happen after project(); kept as a guard
            if checker is not None and not checker.is_valid(q):
                self.in_collision += 1
                self.collisions.update(checker.colliding_pairs(q))
                continue
            self.solutions.append((q, pos_err, rot_err))
            if len(self.solutions) >= wanted:
                break

    def failure(self, p_des: np.ndarray, oriented: bool) -> str:
        """Why no solution was found: collisions (the most frequent pair), or out of reach."""
        if self.in_collision:
            worst = ""
            if self.collisions:
                (a, b), count = self.collisions.most_common(1)[0]
                worst = f"; most frequent colliding pair: {a} <-> {b} ({count} times)"
            return (
                f"every converged IK solution ({self.in_collision} of {self.restarts} attempts) "
                f"was in collision{worst}"
            )
        rot = f", orientation error {self.best_orientation:.3g} rad" if oriented else ""
        return (
            f"end-effector target {np.round(p_des, 4).tolist()} is out of reach: "
            f"best position error {self.best_position:.3g} m{rot} after {self.restarts} attempts"
        )
