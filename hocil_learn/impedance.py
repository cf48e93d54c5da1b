r"""Variable Cartesian impedance control of the Panda in MuJoCo, Eqs. (4.49)-(4.51).

.. math::
    U = -K_p(x - x_d) - K_D(\dot x - \dot x_d) + U_f \quad (4.49), \qquad
    K_D = 2\sqrt{K_p} \quad (4.50)

mapped to joint torques through the Jacobian transpose,
:math:`\tau = J^T U + \tau_{bias}` — equivalent to the joint-space gains
:math:`K_{p,q} = J^T K_{p,C} J`, :math:`K_{D,q} = J^T K_{D,C} J` of Eq. (4.51)
for small errors. The feedforward :math:`U_f = \Lambda_x(\ddot x_d - \dot J
\dot q)` (operational-space inertia :math:`\Lambda_x = (J M^{-1}
J^T)^{-1}`, :math:`\dot J\dot q` from ``mujoco.mj_jacDot``) and
:math:`\tau_{bias}` = MuJoCo's ``qfrc_bias`` (gravity, Coriolis and
centrifugal terms in joint space) come from MuJoCo's own dynamics. Since
:math:`\ddot x = J M^{-1}(\tau - \tau_{bias} + J^T F_{ext}) + \dot J\dot q`,
the closed loop is :math:`\Lambda_x(\ddot x - \ddot x_d) = U + F_{ext}`:
the impedance of Eq. (4.49) for the arm's operational-space inertia, which
:class:`hocil_learn.stiffness.PointMassPlant` models by a point mass (the
thesis' :math:`U_f` is not specified further; without the
:math:`\dot J\dot q` term the TCP's centripetal acceleration is an
unmodelled disturbance, see :class:`ImpedanceGains`). Orientation is held by
a fixed rotational impedance, and a joint-space posture term acts in the
null space of the Jacobian (the Panda has 7 joints for 6 task coordinates).

:meth:`PandaImpedanceSim.track_batch` simulates a population in lock step
(one MjModel, one copy of the current MjData per roll-out, the controller
batched in numpy), and :class:`PandaPlant` wraps it as a learning plant for
xNES (Experiment 6, ``tools/experiments/exp6_stiffness.py``).

The model is a small MJCF written here from the Pinocchio model of the
example-robot-data Panda URDF (fingers locked): one body per joint at
Pinocchio's joint placement with its inertia, hinge joints with the URDF
limits, torque (``<motor>``) actuators limited to the URDF efforts, a site at
``panda_hand_tcp`` and no collision geometry (the experiment is in free
space). The repository's :mod:`hocil_control.mjcf` models use velocity
actuators, which cannot realise an impedance.

The external force :math:`F_{ext}` (N) is applied at the TCP point,
``qfrc_applied`` = :math:`J_p^T F_{ext}` every step (what ``mj_applyFT`` at
the TCP point computes; this avoids the moment that ``xfrc_applied``, which
acts at the body's centre of mass, would add). The thesis' planar field
:math:`F_{ext} = [0, 8]^T` acts along the robot base's y axis in the
horizontal plane z = const in which the dynamical system runs.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil.trajectory import minimum_jerk
from hocil_learn.policy import DSPolicy
from hocil_learn.stiffness import PlantRollout, StiffnessFilter, desired_reference

__all__ = [
    "ImpedanceGains",
    "ImpedanceRun",
    "PandaImpedanceSim",
    "PandaPlant",
    "operational_space_mass",
    "panda_mjcf",
]

_TCP_FRAME = "panda_hand_tcp"
#: Home posture (rad): elbow up, hand pointing down.
PANDA_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785398])


def _panda_urdf() -> Path:
    from hocil.robot import example_robot_data_dir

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
    velocity_product_feedforward : bool
        Subtract :math:`\dot J\dot q` in the feedforward,
        :math:`U_f = \Lambda_x(\ddot x_d - \dot J\dot q)`, so that the
        closed loop is :math:`\Lambda_x(\ddot x - \ddot x_d) = U +
        F_{ext}` (module docstring). Without it the arm's centripetal and
        Coriolis accelerations at the TCP act as an unmodelled disturbance:
        on the via-point task at K_p = 200 N/m it moved the TCP up to 14 mm
        from the point-mass model's path, against 2.5 mm with it.
    """

    k_fixed: float = 1500.0
    k_rot: float = 80.0
    k_null: float = 5.0
    d_null: float = 2.0
    damping_mass: float = 1.0
    velocity_product_feedforward: bool = True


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
    xd : ndarray, shape (T, 3)
        TCP linear velocity, m/s.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    K_p: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    stable: bool
    max_orientation_error: float
    xd: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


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
        samples; the simulation runs at :attr:`timestep`. The simulation
        continues from, and leaves :attr:`data` in, the current state.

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
            thesis' [0, 8]); a callable ``force(x (P, n)) -> (P, n)`` of the
            TCP positions in those axes (row by row) gives a spatial force
            field.
        plane_axes : (int, int)
            World axes of a planar reference.

        Returns
        -------
        ImpedanceRun
        """
        (run,) = self._simulate(
            [self.data], x_d[None], xd_d[None], K_p[None], dt, force, plane_axes
        )
        return run

    def track_batch(
        self,
        x_d: np.ndarray,
        xd_d: np.ndarray,
        K_p: np.ndarray,
        dt: float,
        force: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
        plane_axes: tuple[int, int] = (0, 1),
    ) -> list[ImpedanceRun]:
        """Track P references, each from a copy of the current state.

        The P simulations share :attr:`model` and advance in lock step, so
        the controller of Eqs. (4.49)-(4.51) is evaluated for all of them by
        one set of batched numpy operations per time step (measured about
        25 us per roll-out and step for P = 10, against 70-90 us for
        :meth:`track` of one roll-out). :attr:`data` is not modified, so a
        state prepared once (e.g. moved to a task's start) serves every
        generation of a learner.

        Parameters
        ----------
        x_d, xd_d, K_p : ndarray, shape (P, T, n)
            As in :meth:`track`, one reference per roll-out.
        dt, force, plane_axes
            As in :meth:`track`.

        Returns
        -------
        list of ImpedanceRun
            One per roll-out, each as :meth:`track` would return from the
            same state.
        """
        x_d = np.asarray(x_d, dtype=float)
        if x_d.ndim != 3:
            raise ValueError(f"x_d must have shape (P, T, n), got {x_d.shape}")
        datas = [copy.copy(self.data) for _ in range(x_d.shape[0])]
        return self._simulate(datas, x_d, xd_d, K_p, dt, force, plane_axes)

    def _simulate(
        self,
        datas: list[Any],
        x_d: np.ndarray,
        xd_d: np.ndarray,
        K_p: np.ndarray,
        dt: float,
        force: np.ndarray | Callable[[np.ndarray], np.ndarray] | None,
        plane_axes: tuple[int, int],
    ) -> list[ImpedanceRun]:
        """Lock-step simulation of ``datas`` (P) tracking references (P, T, n)."""
        mj, m = self._mj, self.model
        x_d = np.asarray(x_d, dtype=float)
        xd_d = np.asarray(xd_d, dtype=float)
        K_p = np.asarray(K_p, dtype=float)
        P, T, n = x_d.shape
        if xd_d.shape != (P, T, n) or K_p.shape != (P, T, n) or n not in (2, 3):
            raise ValueError(f"x_d, xd_d, K_p must share a shape (T, 2|3), got {x_d.shape[1:]}")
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
        site, body = self.site, self.tcp_body
        nv = m.nv
        x0 = np.array([d.site_xpos[site] for d in datas])  # (P, 3)
        R_d = np.array([d.site_xmat[site].reshape(3, 3) for d in datas])
        q_rest = np.array([d.qpos for d in datas])
        X_d = np.repeat(x0[:, None], T, axis=1)  # (P, T, 3)
        V_d = np.zeros((P, T, 3))
        Kfull = np.full((P, T, 3), g.k_fixed)
        X_d[:, :, axes] = x_d
        V_d[:, :, axes] = xd_d
        Kfull[:, :, axes] = K_p
        A_d: np.ndarray = np.asarray(np.gradient(V_d, dt, axis=1))
        Dfull = 2.0 * np.sqrt(g.damping_mass * Kfull)  # Eq. (4.50)
        F_const = np.zeros(3)
        F_const[axes] = F_plane
        J = np.zeros((P, 6, nv))
        Jdot = np.zeros((P, 6, nv))
        JMinv = np.zeros((P, 6, nv))  # J M^{-1} (mj_solveM on the rows of J)
        x = np.zeros((P, 3))
        Rm = np.zeros((P, 3, 3))
        qpos = np.zeros((P, nv))
        qvel = np.zeros((P, nv))
        bias = np.zeros((P, nv))
        lim = m.actuator_ctrlrange[:, 1]
        eye6 = 1e-6 * np.eye(6)
        eye_nv = np.eye(nv)
        use_jdot = g.velocity_product_feedforward
        xs = np.zeros((P, T, 3))
        vs = np.zeros((P, T, 3))
        taus = np.zeros((P, T, nv))
        qs = np.zeros((P, T, nv))
        saturated = np.zeros(P, dtype=int)
        max_rot = np.zeros(P)
        ok = np.ones(P, dtype=bool)
        done = np.full(P, T)
        k_rot, d_rot = g.k_rot, 2.0 * np.sqrt(g.k_rot)
        for i in range(T):
            for _ in range(sub):
                for p, d in enumerate(datas):
                    if not ok[p]:
                        continue
                    mj.mj_jacSite(m, d, J[p, :3], J[p, 3:], site)
                    if use_jdot:
                        mj.mj_jacDot(m, d, Jdot[p, :3], Jdot[p, 3:], d.site_xpos[site], body)
                    mj.mj_solveM(m, d, JMinv[p], J[p])
                    x[p] = d.site_xpos[site]
                    Rm[p] = d.site_xmat[site].reshape(3, 3)
                    qpos[p] = d.qpos
                    qvel[p] = d.qvel
                    bias[p] = d.qfrc_bias
                vel = np.einsum("pij,pj->pi", J, qvel)  # [v; w]
                # Orientation error as a rotation vector (small-angle form of log(R_d R^T)).
                Re = R_d @ np.swapaxes(Rm, 1, 2)
                e_rot = 0.5 * np.stack(
                    (
                        Re[:, 2, 1] - Re[:, 1, 2],
                        Re[:, 0, 2] - Re[:, 2, 0],
                        Re[:, 1, 0] - Re[:, 0, 1],
                    ),
                    axis=1,
                )
                np.maximum(max_rot, np.linalg.norm(e_rot, axis=1), out=max_rot)
                Lam = np.linalg.inv(JMinv @ np.swapaxes(J, 1, 2) + eye6)  # (J M^-1 J^T)^-1
                # Eq. (4.49): U = -K_p (x - x_d) - K_D (v - v_d).
                U = -Kfull[:, i] * (x - X_d[:, i]) - Dfull[:, i] * (vel[:, :3] - V_d[:, i])
                U_rot = k_rot * e_rot - d_rot * vel[:, 3:]
                acc = np.zeros((P, 6))
                acc[:, :3] = A_d[:, i]
                if use_jdot:
                    acc -= np.einsum("pij,pj->pi", Jdot, qvel)
                wrench = np.concatenate([U, U_rot], axis=1) + np.einsum("pij,pj->pi", Lam, acc)
                tau = np.einsum("pji,pj->pi", J, wrench) + bias
                # Dynamically consistent null-space projector N = I - J^T Lam J M^-1.
                N = eye_nv - np.swapaxes(J, 1, 2) @ (Lam @ JMinv)
                tau += np.einsum("pij,pj->pi", N, g.k_null * (q_rest - qpos) - g.d_null * qvel)
                saturated += np.any(np.abs(tau) > lim, axis=1)
                tau = np.clip(tau, -lim, lim)
                if field_fn is not None:
                    F_ext = np.zeros((P, 3))
                    F_ext[:, axes] = np.asarray(field_fn(x[:, axes]), dtype=float).reshape(P, -1)
                else:
                    F_ext = np.broadcast_to(F_const, (P, 3))
                # The force acts at the TCP point: qfrc_applied = J_p^T F_ext.
                q_app = np.einsum("pji,pj->pi", J[:, :3], F_ext)
                for p, d in enumerate(datas):
                    if not ok[p]:
                        continue
                    d.ctrl[:] = tau[p]
                    d.qfrc_applied[:] = q_app[p]
                    mj.mj_step(m, d)
                    if not np.all(np.isfinite(d.qpos)):
                        ok[p] = False
                        done[p] = i
            for p, d in enumerate(datas):
                if ok[p]:
                    xs[p, i] = d.site_xpos[site]
                    vs[p, i] = vel[p, :3]
                    taus[p, i] = d.ctrl
                    qs[p, i] = d.qpos
            if not ok.any():
                break
        runs = []
        for p in range(P):
            n_done = int(done[p])
            final_err = (
                float(np.linalg.norm(xs[p, n_done - 1] - X_d[p, n_done - 1]))
                if n_done
                else float("inf")
            )
            stable = (
                bool(ok[p]) and n_done == T and saturated[p] < 0.05 * T * sub and final_err < 0.1
            )
            runs.append(
                ImpedanceRun(
                    t=np.arange(n_done) * dt,
                    x=xs[p, :n_done].copy(),
                    x_d=X_d[p, :n_done].copy(),
                    K_p=Kfull[p, :n_done].copy(),
                    tau=taus[p, :n_done].copy(),
                    q=qs[p, :n_done].copy(),
                    stable=bool(stable),
                    max_orientation_error=float(max_rot[p]),
                    xd=vs[p, :n_done].copy(),
                )
            )
        return runs


def operational_space_mass(sim: PandaImpedanceSim, axes: tuple[int, ...] = (0, 1)) -> float:
    r"""Mean diagonal of the translational operational-space inertia at the current state.

    :math:`\Lambda_p = (J_p M^{-1} J_p^T)^{-1}` (kg) for the TCP's
    translational Jacobian :math:`J_p`; the mean of the ``axes`` entries of
    its diagonal is the mass of the point-mass learning plant
    (:class:`hocil_learn.stiffness.PointMassPlant`).
    """
    mj, m, d = sim._mj, sim.model, sim.data
    J = np.zeros((3, m.nv))
    mj.mj_jacSite(m, d, J, None, sim.site)
    JMinv = np.zeros((3, m.nv))
    mj.mj_solveM(m, d, JMinv, J)
    Lam = np.linalg.inv(JMinv @ J.T)
    return float(np.mean(np.diag(Lam)[list(axes)]))


@dataclass
class PandaPlant:
    r"""The Panda in MuJoCo as a learning plant (the interface of ``PointMassPlant``).

    :meth:`rollout` computes the desired motion and stiffness of a
    population (:func:`hocil_learn.stiffness.desired_reference`) and
    executes all of them on the Panda under the variable impedance
    controller (Eqs. 4.49-4.51) with :meth:`PandaImpedanceSim.track_batch`,
    every roll-out from the same prepared state: the arm moved from its
    home posture to the task's start (a minimum-jerk approach of
    ``approach_time`` at ``approach_stiffness``) and held there for
    ``settle_time``. The state is prepared once per start and reused; one
    MjModel serves all roll-outs.

    Attributes
    ----------
    sim : PandaImpedanceSim
    force : ndarray, shape (2,) or callable
        :math:`F_{ext}` in the plane, N (a callable is a field of the TCP
        position, row by row).
    stiffness_filter : StiffnessFilter
    plane_axes : (int, int)
        World axes of the planar task.
    approach_time, settle_time : float
        s.
    approach_stiffness : float
        N/m.
    runs_ : list of ImpedanceRun
        The last population's runs (``stable`` flags, orientation errors,
        torques).
    """

    sim: PandaImpedanceSim
    force: np.ndarray | Callable[[np.ndarray], np.ndarray] = field(
        default_factory=lambda: np.array([0.0, 8.0])
    )
    stiffness_filter: StiffnessFilter = field(default_factory=StiffnessFilter)
    plane_axes: tuple[int, int] = (0, 1)
    approach_time: float = 1.5
    settle_time: float = 0.5
    approach_stiffness: float = 1500.0

    def __post_init__(self) -> None:
        self._start: np.ndarray | None = None
        self.runs_: list[ImpedanceRun] = []

    def prepare(self, start: np.ndarray, dt: float) -> None:
        """Reset the arm, move the TCP to ``start`` (plane coordinates, m) and let it settle."""
        sim = self.sim
        sim.reset()
        axes = list(self.plane_axes)
        x0 = sim.tcp_position()[axes]
        goal = np.asarray(start, dtype=float)
        n = max(2, round(self.approach_time / dt) + 1)
        tau = np.linspace(0.0, 1.0, n)
        s, _, _ = minimum_jerk(tau)
        ramp = x0[None] + s[:, None] * (goal - x0)[None]
        k = np.full_like(ramp, self.approach_stiffness)
        sim.track(ramp, np.gradient(ramp, dt, axis=0), k, dt, self.force, self.plane_axes)
        m = max(1, round(self.settle_time / dt))
        hold = np.repeat(goal[None], m, axis=0)
        sim.track(hold, np.zeros_like(hold), k[:m], dt, self.force, self.plane_axes)
        self._start = goal.copy()

    def rollout(
        self,
        policy: DSPolicy,
        thetas: np.ndarray,
        start: np.ndarray,
        dt: float,
        duration: float,
    ) -> PlantRollout:
        """Execute a population on the Panda.

        Parameters
        ----------
        policy : DSPolicy
            Planar (d = 2) with 1 or 2 stiffness rows.
        thetas : ndarray, shape (P, n_params)
        start : ndarray, shape (2,)
        dt : float
            Sample period of the reference, s.
        duration : float
            s (``round(duration / dt)`` steps).

        Returns
        -------
        PlantRollout
            ``x``/``xd`` are the TCP's positions and velocities in the plane;
            a roll-out whose simulation failed keeps its last valid state.
        """
        th = np.atleast_2d(thetas)
        d = policy.d
        if d != len(self.plane_axes):
            raise ValueError(f"PandaPlant needs a planar policy (d = 2), got d = {d}")
        if self._start is None or not np.allclose(self._start, start, atol=1e-12, rtol=0.0):
            self.prepare(start, dt)
        desired, K = desired_reference(policy, th, start, dt, duration, self.stiffness_filter)
        T, P = desired.t.size, th.shape[0]
        K_axes = np.broadcast_to(K, (T, P, d)) if K.shape[2] == 1 else K
        runs = self.sim.track_batch(
            np.swapaxes(desired.x, 0, 1),
            np.swapaxes(desired.xd, 0, 1),
            np.swapaxes(K_axes, 0, 1),
            dt,
            self.force,
            self.plane_axes,
        )
        axes = list(self.plane_axes)
        x = np.empty((T, P, d))
        v = np.zeros((T, P, d))
        for p, run in enumerate(runs):
            n_ok = run.x.shape[0]
            if n_ok == 0:
                x[:, p] = desired.x[0, p]
                continue
            x[:n_ok, p] = run.x[:, axes]
            v[:n_ok, p] = run.xd[:, axes]
            x[n_ok:, p] = run.x[-1, axes]
        self.runs_ = runs
        return PlantRollout(
            t=desired.t,
            x=x,
            xd=v,
            x_d=desired.x,
            xd_d=desired.xd,
            K_p=K,
            rho=np.concatenate([desired.xd, desired.extra], axis=2),
        )
