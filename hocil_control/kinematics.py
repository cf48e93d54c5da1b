"""Velocity kinematics of the controlled robot: wheels and arm to end-effector velocity.

Thesis Sec. 2.3.3, Eqs. (2.84)–(2.98).

The controlled velocities of the thesis' mobile manipulator are
``u = (theta_dot_l, theta_dot_r, theta_dot_1..7)`` (n = 9): the two driving
wheels and the arm joints. The planning coordinates
``(x_m, y_m, psi, theta_1..7)`` of Eq. (2.80) are the robot's configuration;
the wheel angles are carried alongside because they are joints of the real
robot (and of the MuJoCo model), though nothing depends on their value.

Differential drive (Eqs. 2.85–2.95)
-----------------------------------
With wheel radius r, half track b and mount offset d (P_M lies d ahead of the
axle midpoint P_0)::

    v     = r/2 (theta_dot_l + theta_dot_r)          forward speed of P_0
    omega = r/(2b) (theta_dot_r - theta_dot_l)       = psi_dot, Eq. (2.91)
    [x_dot_m, y_dot_m] = v [cos psi, sin psi] + d omega [-sin psi, cos psi]

which is Eq. (2.94) and gives ``J_m`` of Eq. (2.95). The nonholonomic
constraint is ``-x_dot_m sin psi + y_dot_m cos psi - d omega = 0``; the
thesis' Eq. (2.92) prints ``x_dot_m cos psi - y_dot_m sin psi + d w = 0``,
which is a typo (it contradicts Eq. 2.94).

Jacobian (Eq. 2.98)
-------------------
``J_w = [J_p(q) B(psi), J_arm(q)]`` where ``J_p`` (3 x 3) is the derivative of
the end-effector position with respect to ``(x_m, y_m, psi)``, computed by
Pinocchio on the planning model, and ``B(psi)`` (3 x 2) maps the wheel rates
to ``(x_dot_m, y_dot_m, psi_dot)``. Column by column this is
``J_{m_i} -/+ (r / 2b) J_psi``; the thesis' Eq. (2.98) writes
``J_{m_i} - J_psi`` for both wheels, dropping the factor ``r/2b`` and the
sign of the right wheel's term.

Exact integration
-----------------
For wheel rates held constant over a period ``dt`` the axle midpoint moves
on a circular arc of curvature ``omega / v``; :meth:`ControlledRobot.integrate`
integrates that arc in closed form (and the arm joints linearly), so the
kinematic executor has no discretisation error of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hocil.errors import ControlConfigError
from hocil.robot import RobotModel

#: Names of the controlled wheel velocities of a differential-drive base (and of
#: the wheels' hinge joints in the MuJoCo model).
WHEEL_JOINTS = ("wheel_left", "wheel_right")
#: Names of the holonomic base velocities of a generic planar base.
HOLONOMIC_JOINTS = ("base_x", "base_y", "base_yaw")


@dataclass
class ControlState:
    """State of the robot during tracking.

    Attributes
    ----------
    q : ndarray, shape (n_q,)
        Configuration in the planning coordinates of the robot model
        (``x_m, y_m, psi, theta_1..7`` for ``mobile_iiwa``), rad or m. The
        heading is not wrapped.
    wheels : ndarray, shape (2,) or (0,)
        Wheel angles ``(theta_l, theta_r)``, rad; empty without wheels.
    velocity : ndarray, shape (n_arm,) or (0,)
        Measured arm joint velocities, rad/s, where the executor measures
        them (MuJoCo: what a torque controller needs); empty otherwise.
    """

    q: np.ndarray
    wheels: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def copy(self) -> ControlState:
        """Deep copy."""
        return ControlState(self.q.copy(), self.wheels.copy(), self.velocity.copy())


@dataclass(frozen=True)
class DifferentialDrive:
    """Differential-drive base geometry (Table 2.4), m.

    Attributes
    ----------
    wheel_radius, half_track, mount_offset : float
        r, b and d, m.
    wheel_links : tuple of str
        The links (frames of the planning model) of the left and right wheel.
    wheel_effort_limit : float or None
        Torque limit of each wheel motor, N m (the URDF's), None if unknown;
        only the physics executor uses it.
    """

    wheel_radius: float
    half_track: float
    mount_offset: float
    wheel_links: tuple[str, str] = WHEEL_JOINTS
    wheel_effort_limit: float | None = None

    def wheel_map(self, psi: float) -> np.ndarray:
        """``B(psi)``: wheel rates to ``(x_dot_m, y_dot_m, psi_dot)``, shape (3, 2).

        The first two rows are ``J_m`` of Eq. (2.95).
        """
        r, b, d = self.wheel_radius, self.half_track, self.mount_offset
        c, s = math.cos(psi), math.sin(psi)
        a, k = r / 2.0, d * r / (2.0 * b)
        return np.array(
            [
                [a * c + k * s, a * c - k * s],
                [a * s - k * c, a * s + k * c],
                [-r / (2.0 * b), r / (2.0 * b)],
            ]
        )

    def integrate(
        self, x_m: float, y_m: float, psi: float, rate_l: float, rate_r: float, dt: float
    ) -> tuple[float, float, float]:
        """Move P_M for ``dt`` seconds at constant wheel rates, exactly (circular arc).

        Returns
        -------
        tuple of float
            New ``(x_m, y_m, psi)``.
        """
        r, b, d = self.wheel_radius, self.half_track, self.mount_offset
        v = 0.5 * r * (rate_l + rate_r)
        omega = r * (rate_r - rate_l) / (2.0 * b)
        x0 = x_m - d * math.cos(psi)
        y0 = y_m - d * math.sin(psi)
        dpsi = omega * dt
        if abs(dpsi) > 1e-9:
            radius = v / omega
            x0 += radius * (math.sin(psi + dpsi) - math.sin(psi))
            y0 -= radius * (math.cos(psi + dpsi) - math.cos(psi))
        else:
            # Second-order expansion of the arc; exact to O(dpsi^2 v dt).
            mid = psi + 0.5 * dpsi
            x0 += v * dt * math.cos(mid)
            y0 += v * dt * math.sin(mid)
        psi_new = psi + dpsi
        return x0 + d * math.cos(psi_new), y0 + d * math.sin(psi_new), psi_new


class ControlledRobot:
    """The robot as the tracker sees it: controlled velocities, Jacobian, integration.

    Three base kinds are supported:

    * a differential drive (``mobile_iiwa``, or a URDF robot with a
      ``differential`` base: ``RobotModel.drive``), ``u = (wheels, arm)``;
    * a URDF robot with ``base: planar``: holonomic base velocities
      ``(x_dot, y_dot, psi_dot)`` in the world frame, then the arm;
    * a fixed base: the arm joints only.

    Parameters
    ----------
    robot : RobotModel
        The planning model (Pinocchio).
    drive : DifferentialDrive, optional
        Base geometry; defaults to the robot's (``RobotModel.drive``).
    wheel_velocity_limit : float, optional
        Wheel speed limit, rad/s (wheels have no position limit, Sec. 2.3.3);
        defaults to the robot's (``RobotModel.drive.wheel_velocity_limit``).
    """

    def __init__(
        self,
        robot: RobotModel,
        drive: DifferentialDrive | None = None,
        wheel_velocity_limit: float | None = None,
    ) -> None:
        self.robot = robot
        geometry = robot.drive
        if drive is None and geometry is not None:
            drive = DifferentialDrive(
                geometry.wheel_radius,
                geometry.half_track,
                geometry.mount_offset,
                geometry.wheel_links,
                geometry.wheel_effort_limit,
            )
        if wheel_velocity_limit is None:
            if drive is not None and geometry is None:
                raise ControlConfigError(
                    "a differential drive given for a robot without one needs wheel_velocity_limit"
                )
            wheel_velocity_limit = geometry.wheel_velocity_limit if geometry is not None else 0.0
        if drive is not None and not (
            math.isfinite(wheel_velocity_limit) and wheel_velocity_limit > 0
        ):
            raise ControlConfigError(
                f"the wheel velocity limit must be positive, got {wheel_velocity_limit}"
            )
        if drive is not None and not robot.is_planar:
            raise ControlConfigError("a differential drive needs a robot with a planar base")
        self.drive = drive
        self.model = robot.model
        self.data = robot.model.createData()
        self.frame_id = robot.ee_frame_id
        limits = robot.limits
        if drive is not None:
            self.base_kind = "differential"
            self.n_base = 2
            base_names: tuple[str, ...] = WHEEL_JOINTS
            base_vel = np.full(2, float(wheel_velocity_limit))
        elif robot.is_planar:
            self.base_kind = "holonomic"
            self.n_base = 3
            base_names = HOLONOMIC_JOINTS
            base_vel = np.asarray(limits.velocity[:3], dtype=float)
        else:
            self.base_kind = "fixed"
            self.n_base = 0
            base_names = ()
            base_vel = np.zeros(0)
        self.is_planar_model = robot.is_planar
        self.arm_offset = 3 if robot.is_planar else 0
        arm = slice(self.arm_offset, robot.n)
        self.joint_names: tuple[str, ...] = base_names + tuple(robot.joint_names[arm])
        self.n = len(self.joint_names)
        #: Velocity limits of the controlled joints, shape (n,), rad/s.
        self.velocity_limit = np.concatenate([base_vel, np.asarray(limits.velocity[arm])])
        #: Position limits of the controlled joints; +-inf for base velocities.
        self.position_lower = np.concatenate(
            [np.full(self.n_base, -np.inf), np.asarray(limits.lower[arm])]
        )
        self.position_upper = np.concatenate(
            [np.full(self.n_base, np.inf), np.asarray(limits.upper[arm])]
        )

    # ------------------------------------------------------------------ state
    def initial_state(self, q: np.ndarray) -> ControlState:
        """A control state at configuration ``q`` (shape (n_q,)), wheels at 0."""
        q = np.asarray(q, dtype=float).copy()
        if q.shape != (self.robot.n,):
            raise ControlConfigError(
                f"configuration has shape {q.shape}, expected ({self.robot.n},)"
            )
        wheels = np.zeros(2 if self.base_kind == "differential" else 0)
        return ControlState(q, wheels)

    def joint_positions(self, state: ControlState) -> np.ndarray:
        """Positions of the controlled joints, shape (n,): wheel angles or base pose, then arm."""
        if self.base_kind == "differential":
            base = state.wheels
        elif self.base_kind == "holonomic":
            base = state.q[:3]
        else:
            base = np.zeros(0)
        return np.concatenate([base, state.q[self.arm_offset :]])

    # ------------------------------------------------------------- kinematics
    def ee_position(self, state: ControlState) -> np.ndarray:
        """End-effector position in the world, shape (3,), m (Eq. 2.82)."""
        pin.framesForwardKinematics(self.model, self.data, state.q)
        return np.array(self.data.oMf[self.frame_id].translation)

    def configuration_jacobian(self, state: ControlState) -> np.ndarray:
        """``d p / d q`` for the planning coordinates, shape (3, n_q), m/rad."""
        J = pin.computeFrameJacobian(
            self.model, self.data, state.q, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        return np.asarray(J[:3])

    def position_and_jacobian(self, state: ControlState) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position (shape (3,)) and ``J_w`` (shape (3, n)) from one FK pass."""
        pin.computeJointJacobians(self.model, self.data, state.q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        p = np.array(self.data.oMf[self.frame_id].translation)
        Jq = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return p, self._controlled_jacobian(np.asarray(Jq[:3]), state)

    def point_jacobian(self, state: ControlState, joint: int, point: np.ndarray) -> np.ndarray:
        """Controlled Jacobian of a world point fixed to Pinocchio joint ``joint``, shape (3, n).

        Uses the joint Jacobians of the last :meth:`position_and_jacobian`
        (which must have been called at ``state``), so a period computes the
        kinematics once for the end effector and every damper row.
        """
        J = pin.getJointJacobian(self.model, self.data, joint, pin.LOCAL_WORLD_ALIGNED)
        r = np.asarray(point, dtype=float) - self.data.oMi[joint].translation
        Jq = np.asarray(J[:3] - pin.skew(r) @ J[3:])
        return self._controlled_jacobian(Jq, state)

    def jacobian(self, state: ControlState) -> np.ndarray:
        """``J_w`` of Eq. (2.98), shape (3, n): controlled velocities to EE velocity."""
        return self._controlled_jacobian(self.configuration_jacobian(state), state)

    def _controlled_jacobian(self, Jq: np.ndarray, state: ControlState) -> np.ndarray:
        if self.base_kind != "differential":
            return Jq
        assert self.drive is not None
        J = np.empty((3, self.n))
        J[:, :2] = Jq[:, :3] @ self.drive.wheel_map(float(state.q[2]))
        J[:, 2:] = Jq[:, 3:]
        return J

    def configuration_velocity(self, state: ControlState, u: np.ndarray) -> np.ndarray:
        """``q_dot`` (shape (n_q,)) produced by the controlled velocities ``u`` (shape (n,))."""
        if self.base_kind != "differential":
            return np.asarray(u, dtype=float).copy()
        assert self.drive is not None
        qd = np.empty(self.robot.n)
        qd[:3] = self.drive.wheel_map(float(state.q[2])) @ u[:2]
        qd[3:] = u[2:]
        return qd

    def integrate(self, state: ControlState, u: np.ndarray, dt: float) -> ControlState:
        """Hold ``u`` (shape (n,)) for ``dt`` seconds, exactly.

        The arm (and a holonomic base, whose velocities are world-frame
        rates) integrates linearly; a differential drive follows its arc.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,):
            raise ControlConfigError(f"command has shape {u.shape}, expected ({self.n},)")
        new = state.copy()
        if self.base_kind == "differential":
            assert self.drive is not None
            x, y, psi = self.drive.integrate(
                float(state.q[0]), float(state.q[1]), float(state.q[2]), u[0], u[1], dt
            )
            new.q[:3] = (x, y, psi)
            new.wheels = state.wheels + u[:2] * dt
            new.q[3:] = state.q[3:] + u[2:] * dt
        else:
            new.q = state.q + u * dt
        return new
