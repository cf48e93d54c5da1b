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
batched in numpy), and :class:`hocil.plants.PandaPlant` wraps it as a
learning plant for xNES (Experiment 6, ``tools/experiments/exp6_stiffness.py``).

The model is written by the project's one MJCF generator
(:mod:`hocil_control.mjcf`, torque actuation) from the Pinocchio model of the
example-robot-data Panda URDF (fingers locked): one body per joint at
Pinocchio's joint placement with its inertia, hinge joints with the URDF
limits, torque (``<motor>``) actuators limited to the URDF efforts, a site at
``panda_hand_tcp`` and no collision geometry (the experiment is in free
space).

The external force :math:`F_{ext}` (N) is applied at the TCP point,
``qfrc_applied`` = :math:`J_p^T F_{ext}` every step (what ``mj_applyFT`` at
the TCP point computes; this avoids the moment that ``xfrc_applied``, which
acts at the body's centre of mass, would add). The thesis' planar field
:math:`F_{ext} = [0, 8]^T` acts along the robot base's y axis in the
horizontal plane z = const in which the dynamical system runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hocil.errors import ControlConfigError, SimulationUnstableError
from hocil.robot import example_robot_data_dir
from hocil_control.kinematics import ControlState
from hocil_control.mjcf import MjcfOptions, MjcfRobot, OpenFloor, build_mjcf_model
from hocil_control.mujoco_executor import MujocoExecutor

__all__ = [
    "PANDA_HOME",
    "ImpedanceGains",
    "ImpedanceRun",
    "PandaImpedanceSim",
    "operational_space_mass",
    "panda_mjcf",
    "panda_model",
]

_TCP_FRAME = "panda_hand_tcp"
#: Home posture (rad): elbow up, hand pointing down.
PANDA_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785398])


def _panda_urdf() -> Path:
    root = example_robot_data_dir()
    if root is None:
        raise ImportError("example-robot-data is not installed (pip install example-robot-data)")
    path = root / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        raise ImportError(f"Panda URDF not found at {path}")
    return path


def panda_model(armature: float = 0.1) -> Any:
    """Pinocchio model of the example-robot-data Panda arm, fingers locked.

    Parameters
    ----------
    armature : float
        Rotor inertia added to every joint, kg m^2 (the URDF has none; real
        Panda drives reflect roughly 0.1-0.3 kg m^2 and it stabilises the
        light wrist joints at a 1 ms step).

    Returns
    -------
    pinocchio.Model
        Seven revolute joints about their z axes, ``armature`` set, no joint
        damping (the impedance controller damps).
    """
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(_panda_urdf()))
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    for j in range(1, model.njoints):
        if model.joints[j].shortname() != "JointModelRZ":
            raise ControlConfigError(
                f"unexpected Panda joint type {model.joints[j].shortname()} at {model.names[j]}"
            )
    model.armature[:] = armature
    model.damping[:] = 0.0
    return model


def panda_mjcf(armature: float = 0.1, timestep: float = 0.001) -> str:
    """MJCF text of the torque-controlled Panda arm, from :func:`panda_model`.

    Written by the project's one generator (:func:`hocil_control.mjcf.build_mjcf_model`
    with :meth:`~hocil_control.mjcf.MjcfOptions.torque_arm`): ``<motor>``
    actuators limited to the URDF efforts, a site at ``panda_hand_tcp``, no
    collision geometry (the experiment is in free space).

    Parameters
    ----------
    armature : float
        Rotor inertia of every joint, kg m^2 (see :func:`panda_model`).
    timestep : float
        Simulation step, s.

    Returns
    -------
    str
        The MJCF document.
    """
    model = panda_model(armature)
    robot = MjcfRobot.arm(model, model.getFrameId(_TCP_FRAME))
    q0 = np.asarray(PANDA_HOME, dtype=float)
    scene = OpenFloor("panda_impedance")
    return build_mjcf_model(scene, robot, q0, timestep, MjcfOptions.torque_arm()).xml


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
        model = panda_model()
        robot = MjcfRobot.arm(model, model.getFrameId(_TCP_FRAME))
        mjcf = build_mjcf_model(
            OpenFloor("panda_impedance"),
            robot,
            np.asarray(self.q0, dtype=float),
            self.timestep,
            MjcfOptions.torque_arm(),
        )
        self._robot, self._mjcf = robot, mjcf
        self._speed_limit = np.asarray(model.velocityLimit, dtype=float)
        self.executor = MujocoExecutor.for_model(
            mjcf, robot, self._speed_limit, ControlState(np.asarray(self.q0, dtype=float))
        )
        self.model = self.executor.model
        self.data = self.executor.data
        self.site = self.model.site(mjcf.ee_site).id
        self.tcp_body = int(self.model.site_bodyid[self.site])
        self._batch: list[MujocoExecutor] = []
        self.reset()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the arm at rest at ``q`` (default :attr:`q0`)."""
        self.executor.reset(ControlState(np.asarray(self.q0 if q is None else q, dtype=float)))

    def _batch_executors(self, count: int) -> list[MujocoExecutor]:
        """``count`` executors sharing :attr:`model`, each started from :attr:`data`."""
        while len(self._batch) < count:
            self._batch.append(
                MujocoExecutor.for_model(
                    self._mjcf,
                    self._robot,
                    self._speed_limit,
                    ControlState(np.asarray(self.q0, dtype=float)),
                    model=self.model,
                )
            )
        for ex in self._batch[:count]:
            ex.adopt(self.data)
        return self._batch[:count]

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
            [self.executor], x_d[None], xd_d[None], K_p[None], dt, force, plane_axes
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
        return self._simulate(
            self._batch_executors(x_d.shape[0]), x_d, xd_d, K_p, dt, force, plane_axes
        )

    def _simulate(
        self,
        executors: list[MujocoExecutor],
        x_d: np.ndarray,
        xd_d: np.ndarray,
        K_p: np.ndarray,
        dt: float,
        force: np.ndarray | Callable[[np.ndarray], np.ndarray] | None,
        plane_axes: tuple[int, int],
    ) -> list[ImpedanceRun]:
        """Lock-step simulation of ``executors`` (P) tracking references (P, T, n)."""
        datas = [ex.data for ex in executors]
        ref = self._targets(datas, x_d, xd_d, K_p, dt, force, plane_axes)
        P, T = ref.X_d.shape[:2]
        nv = self.model.nv
        kin = _Kinematics.empty(P, nv)
        lim = self.model.actuator_ctrlrange[:, 1]
        xs = np.zeros((P, T, 3))
        vs = np.zeros((P, T, 3))
        taus = np.zeros((P, T, nv))
        qs = np.zeros((P, T, nv))
        saturated = np.zeros(P, dtype=int)
        max_rot = np.zeros(P)
        ok = np.ones(P, dtype=bool)
        done = np.full(P, T)
        for i in range(T):
            for _ in range(ref.substeps):
                for p, d in enumerate(datas):
                    if ok[p]:
                        kin.read(p, self.model, d, self.site, self.tcp_body, self.gains)
                tau, vel, rot_error = self._torques(kin, ref, i)
                np.maximum(max_rot, rot_error, out=max_rot)
                saturated += np.any(np.abs(tau) > lim, axis=1)
                tau = np.clip(tau, -lim, lim)
                q_app = ref.applied_forces(kin)
                for p, ex in enumerate(executors):
                    if not ok[p]:
                        continue
                    ex.data.qfrc_applied[:] = q_app[p]
                    try:
                        ex.step(tau[p])
                    except SimulationUnstableError:
                        ok[p] = False
                        done[p] = i
            for p, d in enumerate(datas):
                if ok[p]:
                    xs[p, i] = d.site_xpos[self.site]
                    vs[p, i] = vel[p, :3]
                    taus[p, i] = d.ctrl
                    qs[p, i] = d.qpos
            if not ok.any():
                break
        runs = []
        for p in range(P):
            n_done = int(done[p])
            final_err = (
                float(np.linalg.norm(xs[p, n_done - 1] - ref.X_d[p, n_done - 1]))
                if n_done
                else float("inf")
            )
            stable = (
                bool(ok[p])
                and n_done == T
                and saturated[p] < 0.05 * T * ref.substeps
                and final_err < 0.1
            )
            runs.append(
                ImpedanceRun(
                    t=np.arange(n_done) * dt,
                    x=xs[p, :n_done].copy(),
                    x_d=ref.X_d[p, :n_done].copy(),
                    K_p=ref.K[p, :n_done].copy(),
                    tau=taus[p, :n_done].copy(),
                    q=qs[p, :n_done].copy(),
                    stable=bool(stable),
                    max_orientation_error=float(max_rot[p]),
                    xd=vs[p, :n_done].copy(),
                )
            )
        return runs

    def _targets(
        self,
        datas: list[Any],
        x_d: np.ndarray,
        xd_d: np.ndarray,
        K_p: np.ndarray,
        dt: float,
        force: np.ndarray | Callable[[np.ndarray], np.ndarray] | None,
        plane_axes: tuple[int, int],
    ) -> _Targets:
        """Validate the references and complete them to 3-D targets (see :meth:`track`)."""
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
        F_plane = np.array([0.0, 8.0]) if force is None and n == 2 else force
        F_const = np.zeros(3)
        if F_plane is not None and not callable(F_plane):
            F_const[axes] = np.asarray(F_plane, dtype=float)
        g = self.gains
        site = self.site
        X_d = np.repeat(np.array([d.site_xpos[site] for d in datas])[:, None], T, axis=1)
        V_d = np.zeros((P, T, 3))
        K = np.full((P, T, 3), g.k_fixed)
        X_d[:, :, axes] = x_d
        V_d[:, :, axes] = xd_d
        K[:, :, axes] = K_p
        return _Targets(
            X_d=X_d,
            V_d=V_d,
            A_d=np.asarray(np.gradient(V_d, dt, axis=1)),
            K=K,
            D=2.0 * np.sqrt(g.damping_mass * K),  # Eq. (4.50)
            R_d=np.array([d.site_xmat[site].reshape(3, 3) for d in datas]),
            q_rest=np.array([d.qpos for d in datas]),
            axes=axes,
            force_const=F_const,
            force_field=force if callable(force) else None,
            substeps=sub,
        )

    def _torques(
        self, kin: _Kinematics, ref: _Targets, i: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eqs. (4.49)-(4.51) for the whole batch at sample ``i``.

        Returns
        -------
        tau : ndarray, shape (P, nv)
            Joint torques before the limits, N m.
        vel : ndarray, shape (P, 6)
            TCP twist ``[v; w]``.
        rot_error : ndarray, shape (P,)
            Orientation error, rad.
        """
        g = self.gains
        J, qvel = kin.J, kin.qvel
        P, nv = qvel.shape
        vel = np.einsum("pij,pj->pi", J, qvel)  # [v; w]
        # Orientation error as a rotation vector (small-angle form of log(R_d R^T)).
        Re = ref.R_d @ np.swapaxes(kin.R, 1, 2)
        e_rot = 0.5 * np.stack(
            (
                Re[:, 2, 1] - Re[:, 1, 2],
                Re[:, 0, 2] - Re[:, 2, 0],
                Re[:, 1, 0] - Re[:, 0, 1],
            ),
            axis=1,
        )
        Lam = np.linalg.inv(kin.JMinv @ np.swapaxes(J, 1, 2) + 1e-6 * np.eye(6))  # (J M^-1 J^T)^-1
        # Eq. (4.49): U = -K_p (x - x_d) - K_D (v - v_d).
        U = -ref.K[:, i] * (kin.x - ref.X_d[:, i]) - ref.D[:, i] * (vel[:, :3] - ref.V_d[:, i])
        U_rot = g.k_rot * e_rot - 2.0 * np.sqrt(g.k_rot) * vel[:, 3:]
        acc = np.zeros((P, 6))
        acc[:, :3] = ref.A_d[:, i]
        if g.velocity_product_feedforward:
            acc -= np.einsum("pij,pj->pi", kin.Jdot, qvel)
        wrench = np.concatenate([U, U_rot], axis=1) + np.einsum("pij,pj->pi", Lam, acc)
        tau = np.einsum("pji,pj->pi", J, wrench) + kin.bias
        # Dynamically consistent null-space projector N = I - J^T Lam J M^-1.
        N = np.eye(nv) - np.swapaxes(J, 1, 2) @ (Lam @ kin.JMinv)
        tau += np.einsum("pij,pj->pi", N, g.k_null * (ref.q_rest - kin.qpos) - g.d_null * qvel)
        return tau, vel, np.linalg.norm(e_rot, axis=1)


@dataclass
class _Targets:
    """The desired TCP motion of a batch, completed to 3-D, shapes (P, T, 3)."""

    X_d: np.ndarray
    V_d: np.ndarray
    A_d: np.ndarray
    K: np.ndarray
    D: np.ndarray
    R_d: np.ndarray
    q_rest: np.ndarray
    axes: list[int]
    force_const: np.ndarray
    force_field: Callable[[np.ndarray], np.ndarray] | None
    substeps: int

    def applied_forces(self, kin: _Kinematics) -> np.ndarray:
        """``qfrc_applied = J_p^T F_ext``: the external force acts at the TCP point, (P, nv)."""
        P = kin.x.shape[0]
        if self.force_field is not None:
            F_ext = np.zeros((P, 3))
            F_ext[:, self.axes] = np.asarray(
                self.force_field(kin.x[:, self.axes]), dtype=float
            ).reshape(P, -1)
        else:
            F_ext = np.broadcast_to(self.force_const, (P, 3))
        return np.einsum("pji,pj->pi", kin.J[:, :3], F_ext)


@dataclass
class _Kinematics:
    """What the controller reads from each roll-out's MuJoCo state, batched."""

    J: np.ndarray
    Jdot: np.ndarray
    JMinv: np.ndarray  # J M^{-1} (mj_solveM on the rows of J)
    x: np.ndarray
    R: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    bias: np.ndarray

    @classmethod
    def empty(cls, P: int, nv: int) -> _Kinematics:
        """Zeros for ``P`` roll-outs of an ``nv``-joint arm."""
        return cls(
            np.zeros((P, 6, nv)),
            np.zeros((P, 6, nv)),
            np.zeros((P, 6, nv)),
            np.zeros((P, 3)),
            np.zeros((P, 3, 3)),
            np.zeros((P, nv)),
            np.zeros((P, nv)),
            np.zeros((P, nv)),
        )

    def read(self, p: int, m: Any, d: Any, site: int, body: int, gains: ImpedanceGains) -> None:
        """Fill row ``p`` from the MjData ``d``."""
        mujoco.mj_jacSite(m, d, self.J[p, :3], self.J[p, 3:], site)
        if gains.velocity_product_feedforward:
            mujoco.mj_jacDot(m, d, self.Jdot[p, :3], self.Jdot[p, 3:], d.site_xpos[site], body)
        mujoco.mj_solveM(m, d, self.JMinv[p], self.J[p])
        self.x[p] = d.site_xpos[site]
        self.R[p] = d.site_xmat[site].reshape(3, 3)
        self.qpos[p] = d.qpos
        self.qvel[p] = d.qvel
        self.bias[p] = d.qfrc_bias


def operational_space_mass(sim: PandaImpedanceSim, axes: tuple[int, ...] = (0, 1)) -> float:
    r"""Mean diagonal of the translational operational-space inertia at the current state.

    :math:`\Lambda_p = (J_p M^{-1} J_p^T)^{-1}` (kg) for the TCP's
    translational Jacobian :math:`J_p`; the mean of the ``axes`` entries of
    its diagonal is the mass of the point-mass learning plant
    (:class:`hocil_learn.stiffness.PointMassPlant`).
    """
    m, d = sim.model, sim.data
    J = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, J, None, sim.site)
    JMinv = np.zeros((3, m.nv))
    mujoco.mj_solveM(m, d, JMinv, J)
    Lam = np.linalg.inv(JMinv @ J.T)
    return float(np.mean(np.diag(Lam)[list(axes)]))
