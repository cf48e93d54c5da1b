r"""Variable Cartesian impedance control of the Panda in MuJoCo, Eqs. (4.49)-(4.51).

.. math::
    U = -K_p(x - x_d) - K_D(\dot x - \dot x_d) + U_f \quad (4.49), \qquad
    K_D = 2\sqrt{K_p} \quad (4.50)

mapped to joint torques through the Jacobian transpose,
:math:`\tau = J^T U + \tau_{bias}` — equivalent to the joint-space gains
:math:`K_{p,q} = J^T K_{p,C} J`, :math:`K_{D,q} = J^T K_{D,C} J` of Eq. (4.51)
for small errors. The feedforward :math:`U_f = \Lambda_x \ddot x_d`
(operational-space inertia :math:`\Lambda_x = (J M^{-1} J^T)^{-1}`) and
:math:`\tau_{bias}` = MuJoCo's ``qfrc_bias`` (gravity, Coriolis and
centrifugal terms) come from MuJoCo's own dynamics. Orientation is held by a
fixed rotational impedance, and a joint-space posture term acts in the
null space of the Jacobian (the Panda has 7 joints for 6 task coordinates).

The model is a small MJCF written here from the Pinocchio model of the
example-robot-data Panda URDF (fingers locked): one body per joint at
Pinocchio's joint placement with its inertia, hinge joints with the URDF
limits, torque (``<motor>``) actuators limited to the URDF efforts, a site at
``panda_hand_tcp`` and no collision geometry (the experiment is in free
space). The repository's :mod:`hocil_control.mjcf` models use velocity
actuators, which cannot realise an impedance.

The external force :math:`F_{ext}` (N) is applied at the TCP point with
``mujoco.mj_applyFT`` into ``qfrc_applied`` every step (this avoids the
moment that ``xfrc_applied``, which acts at the body's centre of mass, would
add). The thesis' planar field :math:`F_{ext} = [0, 8]^T` acts along the
robot base's y axis in the horizontal plane z = const in which the
dynamical system runs.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ImpedanceGains", "ImpedanceRun", "PandaImpedanceSim", "panda_mjcf"]

_TCP_FRAME = "panda_hand_tcp"
#: Home posture (rad): elbow up, hand pointing down.
PANDA_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785398])


def _panda_urdf() -> Path:
    from hocil_plan.robot import example_robot_data_dir

    root = example_robot_data_dir()
    if root is None:
        raise ImportError("example-robot-data is not installed (pip install example-robot-data)")
    path = root / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        raise ImportError(f"Panda URDF not found at {path}")
    return path


def _fmt(v: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(a):.12g}" for a in np.asarray(v).reshape(-1))


def panda_mjcf(armature: float = 0.1, timestep: float = 0.001) -> str:
    """MJCF text of a torque-controlled Panda arm built from Pinocchio.

    Parameters
    ----------
    armature : float
        Rotor inertia added to every joint, kg m^2 (the URDF has none; real
        Panda drives reflect roughly 0.1-0.3 kg m^2 and it stabilises the
        light wrist joints at a 1 ms step).
    timestep : float
        Simulation step, s.

    Returns
    -------
    str
        The MJCF document.
    """
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(_panda_urdf()))
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    root = ET.Element("mujoco", model="panda_impedance")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root, "option", timestep=f"{timestep:.12g}", integrator="implicitfast", gravity="0 0 -9.81"
    )
    world = ET.SubElement(root, "worldbody")
    bodies: dict[int, ET.Element] = {0: world}
    acts = ET.SubElement(root, "actuator")
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.shortname() != "JointModelRZ":
            raise ValueError(f"unexpected Panda joint type {jm.shortname()} at {model.names[j]}")
        M = model.jointPlacements[j]
        quat = pin.Quaternion(M.rotation)
        body = ET.SubElement(
            bodies[model.parents[j]],
            "body",
            name=f"link{j}",
            pos=_fmt(M.translation),
            quat=_fmt([quat.w, quat.x, quat.y, quat.z]),
        )
        inertia = model.inertias[j]
        I3 = np.asarray(inertia.inertia)
        ET.SubElement(
            body,
            "inertial",
            pos=_fmt(inertia.lever),
            mass=f"{max(float(inertia.mass), 1e-3):.12g}",
            fullinertia=_fmt([I3[0, 0], I3[1, 1], I3[2, 2], I3[0, 1], I3[0, 2], I3[1, 2]]),
        )
        iq = model.joints[j].idx_q
        ET.SubElement(
            body,
            "joint",
            name=model.names[j],
            type="hinge",
            axis="0 0 1",
            range=_fmt([model.lowerPositionLimit[iq], model.upperPositionLimit[iq]]),
            armature=f"{armature:.12g}",
        )
        effort = float(model.effortLimit[model.joints[j].idx_v])
        ET.SubElement(
            acts, "motor", name=f"tau{j}", joint=model.names[j], ctrlrange=_fmt([-effort, effort])
        )
        bodies[j] = body
    fid = model.getFrameId(_TCP_FRAME)
    frame = model.frames[fid]
    P = frame.placement
    q = pin.Quaternion(P.rotation)
    ET.SubElement(
        bodies[frame.parentJoint],
        "site",
        name="tcp",
        pos=_fmt(P.translation),
        quat=_fmt([q.w, q.x, q.y, q.z]),
        size="0.01",
    )
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True)
class ImpedanceGains:
    r"""Fixed gains of the non-learned directions.

    Attributes
    ----------
    k_fixed : float
        Translational stiffness of the axes not driven by the learner (z), N/m.
    k_rot : float
        Rotational stiffness, N m/rad (damping: critical for unit inertia).
    k_null, d_null : float
        Null-space posture stiffness (N m/rad) and damping (N m s/rad).
    damping_mass : float
        m in :math:`K_D = 2\sqrt{m K_p}`; 1 is Eq. (4.50) literally.
    """

    k_fixed: float = 1500.0
    k_rot: float = 80.0
    k_null: float = 5.0
    d_null: float = 2.0
    damping_mass: float = 1.0


@dataclass
class ImpedanceRun:
    """Result of :meth:`PandaImpedanceSim.track`.

    Attributes
    ----------
    t : ndarray, shape (T,)
    x : ndarray, shape (T, 3)
        TCP position, m (world = robot base frame).
    x_d : ndarray, shape (T, 3)
        Desired TCP position.
    K_p : ndarray, shape (T, 3)
        Translational stiffness used, N/m.
    tau : ndarray, shape (T, 7)
        Commanded torques, N m.
    q : ndarray, shape (T, 7)
        Joint positions, rad.
    stable : bool
        Finite state, torques within limits for most of the run, and the
        final tracking error below 0.1 m.
    max_orientation_error : float
        rad.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    K_p: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    stable: bool
    max_orientation_error: float


@dataclass
class PandaImpedanceSim:
    """The Panda under variable Cartesian impedance in MuJoCo.

    Attributes
    ----------
    gains : ImpedanceGains
    q0 : ndarray, shape (7,)
        Initial joint configuration (rad).
    timestep : float
        s.
    """

    gains: ImpedanceGains = field(default_factory=ImpedanceGains)
    q0: np.ndarray = field(default_factory=lambda: PANDA_HOME.copy())
    timestep: float = 0.001

    def __post_init__(self) -> None:
        import mujoco

        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(panda_mjcf(timestep=self.timestep))
        self.data = mujoco.MjData(self.model)
        self.site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self.tcp_body = int(self.model.site_bodyid[self.site])
        self.reset()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the arm at rest at ``q`` (default :attr:`q0`)."""
        d = self.data
        d.qpos[:] = self.q0 if q is None else q
        d.qvel[:] = 0.0
        d.qfrc_applied[:] = 0.0
        self._mj.mj_forward(self.model, d)

    def tcp_position(self) -> np.ndarray:
        """Current TCP position, shape (3,), m."""
        return self.data.site_xpos[self.site].copy()

    def tcp_rotation(self) -> np.ndarray:
        """Current TCP rotation matrix, shape (3, 3)."""
        return self.data.site_xmat[self.site].reshape(3, 3).copy()

    def track(
        self,
        x_d: np.ndarray,
        xd_d: np.ndarray,
        K_p: np.ndarray,
        dt: float,
        force: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
        plane_axes: tuple[int, int] = (0, 1),
    ) -> ImpedanceRun:
        """Track a desired Cartesian trajectory with time-varying stiffness.

        The reference is sampled every ``dt`` and held (zero-order) between
        samples; the simulation runs at :attr:`timestep`.

        Parameters
        ----------
        x_d, xd_d : ndarray, shape (T, n)
            Desired positions/velocities in the plane (n = 2: the axes
            ``plane_axes``; the other axis is held at the start height) or
            in 3-D (n = 3), m and m/s, world frame.
        K_p : ndarray, shape (T, n)
            Stiffness of those axes, N/m (> 0).
        dt : float
            Sample period of the reference, s (a multiple of the timestep).
        force : ndarray, shape (n,) or callable, optional
            External force at the TCP in those axes, N (default: the
            thesis' [0, 8]); a callable ``force(x (1, n)) -> (1, n)`` of the
            TCP position in those axes gives a spatial force field.
        plane_axes : (int, int)
            World axes of a planar reference.

        Returns
        -------
        ImpedanceRun
        """
        mj, m, d = self._mj, self.model, self.data
        x_d = np.asarray(x_d, dtype=float)
        xd_d = np.asarray(xd_d, dtype=float)
        K_p = np.asarray(K_p, dtype=float)
        T, n = x_d.shape
        if xd_d.shape != (T, n) or K_p.shape != (T, n) or n not in (2, 3):
            raise ValueError(f"x_d, xd_d, K_p must share a shape (T, 2|3), got {x_d.shape}")
        if np.any(K_p <= 0.0) or not np.all(np.isfinite(K_p)):
            raise ValueError("K_p must be finite and positive")
        sub = round(dt / self.timestep)
        if sub < 1 or abs(sub * self.timestep - dt) > 1e-9:
            raise ValueError(f"dt={dt} must be a multiple of the timestep {self.timestep}")
        axes = list(plane_axes) if n == 2 else [0, 1, 2]
        field_fn = force if callable(force) else None
        F_plane = np.array([0.0, 8.0]) if force is None and n == 2 else force
        F_plane = (
            np.zeros(n)
            if F_plane is None or callable(F_plane)
            else np.asarray(F_plane, dtype=float)
        )
        g = self.gains
        x0 = self.tcp_position()
        R_d = self.tcp_rotation()
        q_rest = d.qpos.copy()
        X_d = np.repeat(x0[None], T, axis=0)
        V_d = np.zeros((T, 3))
        Kfull = np.full((T, 3), g.k_fixed)
        X_d[:, axes] = x_d
        V_d[:, axes] = xd_d
        Kfull[:, axes] = K_p
        A_d = np.gradient(V_d, dt, axis=0)
        F_ext = np.zeros(3)
        F_ext[axes] = F_plane
        nv = m.nv
        jacp = np.zeros((3, nv))
        jacr = np.zeros((3, nv))
        Mq = np.zeros((nv, nv))
        lim = m.actuator_ctrlrange[:, 1]
        xs, taus, qs = [], [], []
        saturated = 0
        max_rot = 0.0
        ok = True
        for i in range(T):
            for _ in range(sub):
                mj.mj_jacSite(m, d, jacp, jacr, self.site)
                J = np.vstack([jacp, jacr])
                x = d.site_xpos[self.site]
                v = jacp @ d.qvel
                w = jacr @ d.qvel
                R = d.site_xmat[self.site].reshape(3, 3)
                # Orientation error as a rotation vector (small-angle form of log(R_d R^T)).
                Re = R_d @ R.T
                e_rot = 0.5 * np.array(
                    [Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]]
                )
                max_rot = max(max_rot, float(np.linalg.norm(e_rot)))
                Kp = Kfull[i]
                Kd = 2.0 * np.sqrt(g.damping_mass * Kp)  # Eq. (4.50)
                mj.mj_fullM(m, d, Mq)
                M_inv = np.linalg.inv(Mq)
                Lam = np.linalg.inv(J @ M_inv @ J.T + 1e-6 * np.eye(6))
                U = -Kp * (x - X_d[i]) - Kd * (v - V_d[i])  # Eq. (4.49)
                U_rot = g.k_rot * e_rot - 2.0 * np.sqrt(g.k_rot) * w
                U_f = Lam[:, :3] @ A_d[i]  # feedforward
                wrench = np.concatenate([U, U_rot]) + U_f
                tau = J.T @ wrench + d.qfrc_bias
                # Dynamically consistent null-space projector for the posture term.
                Jbar = M_inv @ J.T @ Lam
                N = np.eye(nv) - J.T @ Jbar.T
                tau += N @ (g.k_null * (q_rest - d.qpos) - g.d_null * d.qvel)
                if np.any(np.abs(tau) > lim):
                    saturated += 1
                d.ctrl[:] = np.clip(tau, -lim, lim)
                if field_fn is not None:
                    F_ext = np.zeros(3)
                    F_ext[axes] = np.asarray(field_fn(x[axes][None]), dtype=float).reshape(-1)
                d.qfrc_applied[:] = 0.0
                mj.mj_applyFT(m, d, F_ext, np.zeros(3), x.copy(), self.tcp_body, d.qfrc_applied)
                mj.mj_step(m, d)
                if not np.all(np.isfinite(d.qpos)):
                    ok = False
                    break
            if not ok:
                break
            xs.append(self.tcp_position())
            taus.append(d.ctrl.copy())
            qs.append(d.qpos.copy())
        n_done = len(xs)
        x_arr = np.asarray(xs) if xs else np.zeros((0, 3))
        final_err = float(np.linalg.norm(x_arr[-1] - X_d[n_done - 1])) if n_done else float("inf")
        stable = ok and n_done == T and saturated < 0.05 * T * sub and final_err < 0.1
        return ImpedanceRun(
            t=np.arange(n_done) * dt,
            x=x_arr,
            x_d=X_d[:n_done],
            K_p=Kfull[:n_done],
            tau=np.asarray(taus),
            q=np.asarray(qs),
            stable=bool(stable),
            max_orientation_error=max_rot,
        )
