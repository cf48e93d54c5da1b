"""Physics executor: velocity or torque commands applied in MuJoCo, one stepping loop.

The tracker computes the controlled joint velocities ``u`` (shape (n,), in
``ControlledRobot.joint_names`` order: ``wheel_left, wheel_right,
iiwa_joint_1..7`` for ``mobile_iiwa``) every control period and hands them to
an executor, which advances the robot and returns the new
:class:`~hocil_control.kinematics.ControlState`. The kinematic executor
integrates ``u`` exactly (``ControlledRobot.integrate``); this one sets the
targets of the velocity actuators of the MJCF model of
:mod:`hocil_control.mjcf` to ``u`` and steps the physics, so wheel slip,
actuator lag, chassis rocking and contacts show up in the returned state.

The same executor steps the torque-controlled arms (``<motor>`` actuators,
:meth:`~hocil_control.mjcf.MjcfOptions.torque_arm`) of the sliding-mode
scenario and of the impedance simulation (:meth:`MujocoExecutor.for_model`):
``u`` is then the joint torques, N m, an optional ``perturbation(data)``
applies external forces between ``mj_step1`` and ``mj_step2`` (when the
kinematics of the current state are up to date), and :attr:`velocity` reads
the joint velocities a torque controller needs. So there is one stepping
loop, with its divergence and contact checks, for every MuJoCo run.

State read-back
---------------
``(x_m, y_m)`` is the chassis frame's origin (P_M on the floor) projected on
the floor, ``psi`` the heading of its x axis, unwrapped across steps (the
angle is continued from the previous read-back, which is exact while the yaw
rate stays below the divergence bound; it is checked at least every
``pi / 2`` of possible rotation). Arm and wheel angles are the hinge
positions. A holonomic base reads ``base_x, base_y, base_yaw`` directly.

Contacts
--------
After every step the contacts are classified (see :mod:`hocil_control.mjcf`):
robot vs obstacle, robot vs robot (self) and robot vs floor; tyre and caster
contacts with the floor are expected and ignored. A contact *episode* of a
geometry pair starts at the first step the pair is in contact and ends at the
first step it is not; each episode is one :class:`ContactRecord`.

Divergence
----------
MuJoCo's automatic reset on divergence is disabled in the model. After
every step the executor checks that every joint speed is finite and below
``divergence_factor`` times its bound (the velocity limit of an actuated
joint; for the chassis free joint, the speed and yaw rate the wheel limit
allows); after every :meth:`MujocoExecutor.apply` it also checks qpos, qvel
and qacc for non-finite values and MuJoCo's warning counters (e.g.
``mjWARN_BADQACC``). Any failure raises
:class:`~hocil.errors.SimulationUnstableError` with the simulation time
and what diverged.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import mujoco
import numpy as np

from hocil.errors import NonFiniteInputError, SimulationUnstableError
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.mjcf import (
    FLOOR_GEOM,
    MjcfModel,
    MjcfOptions,
    MjcfRobot,
    Scene,
    build_mjcf_model,
)

#: ``perturbation(data)``: external forces of this step, set on ``data.xfrc_applied``
#: or ``data.qfrc_applied`` after ``mj_step1`` (kinematics current), before ``mj_step2``.
Perturbation = Callable[[Any], None]

# Pair categories of the contact lookup table.
_IGNORE, _OBSTACLE, _SELF, _FLOOR = 0, 1, 2, 3
_TWO_PI = 2.0 * math.pi


@dataclass
class ContactRecord:
    """One contact episode of a robot geometry.

    Attributes
    ----------
    robot_geom : str
        Robot collision geometry (Pinocchio name, as in planning).
    obstacle : str
        The obstacle; for self contacts the other robot geometry; ``"floor"``
        for floor contacts.
    first_time : float
        Simulation time of the first step in contact, s.
    steps : int
        Number of consecutive steps in contact.
    max_penetration_m : float
        Deepest penetration during the episode, m (>= 0).
    """

    robot_geom: str
    obstacle: str
    first_time: float
    steps: int
    max_penetration_m: float = 0.0


@dataclass
class MujocoReport(Mapping[str, Any]):
    """Summary of a physics execution.

    It is also a read-only mapping of its JSON-ready metrics (:meth:`as_dict`,
    keys prefixed ``mujoco_``), so it can be merged into a metrics dictionary.

    Attributes
    ----------
    steps : int
        Simulation steps taken since the last reset.
    simulated_time_s : float
        ``steps * timestep``, s.
    robot_obstacle_contacts : int
        Distinct robot-obstacle contact episodes (floor and self contacts excluded).
    contact_records : list of ContactRecord
        Those episodes, in order of their start.
    self_contacts : int
        Distinct self-contact episodes (pairs not in the allowed-collision set).
    self_contact_records : list of ContactRecord
        Those episodes.
    floor_contacts : int
        Episodes of robot geometry other than tyres and casters touching the floor.
    floor_contact_records : list of ContactRecord
        Those episodes.
    max_penetration_m : float
        Deepest robot-obstacle penetration, m.
    max_self_penetration_m : float
        Deepest self penetration, m.
    wall_time_s : float
        Wall-clock time spent stepping in :meth:`MujocoExecutor.apply`, s.
    steps_per_second : float
        ``steps / wall_time_s``.
    realtime_factor : float
        ``simulated_time_s / wall_time_s`` (> 1: faster than real time).
    timestep : float
        Simulation step, s.
    """

    steps: int
    simulated_time_s: float
    robot_obstacle_contacts: int
    contact_records: list[ContactRecord]
    self_contacts: int
    self_contact_records: list[ContactRecord]
    floor_contacts: int
    floor_contact_records: list[ContactRecord]
    max_penetration_m: float
    max_self_penetration_m: float
    wall_time_s: float
    steps_per_second: float
    realtime_factor: float
    timestep: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready metrics: ``executor_steps`` and ``mujoco_<field>`` for every other field."""
        out: dict[str, Any] = {"executor_steps": self.steps}
        for f in fields(self):
            if f.name == "steps":
                continue
            value = getattr(self, f.name)
            if isinstance(value, list):
                value = [asdict(rec) for rec in value]
            out[f"mujoco_{f.name}"] = value
        return out

    def __getitem__(self, key: str) -> Any:
        return self.as_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.as_dict())

    def __len__(self) -> int:
        return len(self.as_dict())


@dataclass
class _ContactLog:
    """Running contact episodes of one category."""

    records: list[ContactRecord] = field(default_factory=list)
    active: dict[tuple[int, int], ContactRecord] = field(default_factory=dict)
    max_penetration: float = 0.0


class MujocoExecutor:
    """Executes velocity commands on the MuJoCo model of a world.

    Parameters
    ----------
    world : Scene
        The world (obstacles).
    robot : ControlledRobot
        The controlled robot.
    initial : ControlState
        Initial state.
    timestep : float
        Simulation step, s; :meth:`apply` durations are multiples of it.
    options : MjcfOptions, optional
        Settings of the generated model.
    divergence_factor : float
        Divergence bound: the simulation counts as diverged when
        ``sum_i (q_dot_i / (divergence_factor * v_i))^2 >= 1``, with ``v_i`` the
        velocity bound of degree of freedom ``i`` (so a single joint at
        ``divergence_factor`` times its limit trips it).

    Attributes
    ----------
    mjcf_xml : str
        The generated MJCF model (the pipeline saves it).
    mjcf : MjcfModel
        The generated model with the names of its parts.
    model : mujoco.MjModel
        The compiled model.
    data : mujoco.MjData
        The simulation state.
    timestep : float
        Simulation step, s.
    name : str
        ``"mujoco"`` (the executor's name in run reports).
    """

    name = "mujoco"
    #: ``k1`` of Eq. (2.103), 1/s. The wheels and joints lag the command in the
    #: physics, and the error that leaves is about that lag over ``k1``. On one
    #: plan of ``worlds/heldout/iiwa_near_table.yaml`` the EE error max is
    #: 1.41 mm at the thesis' 10 /s and 0.74 mm at 30 /s, the plan deviation
    #: 0.0019 and 0.00082 (``python tools/bench_execution.py --worlds
    #: worlds/heldout/iiwa_near_table.yaml --first-seed 13 --seeds 1
    #: --executors mujoco --k1 10``, or 30).
    task_gain = 30.0

    def __init__(
        self,
        world: Scene,
        robot: ControlledRobot,
        initial: ControlState,
        timestep: float = 1e-3,
        options: MjcfOptions | None = None,
        divergence_factor: float = 10.0,
    ) -> None:
        spec = MjcfRobot.of(robot)
        mjcf = build_mjcf_model(world, spec, initial, timestep, options)
        self._setup(mjcf, spec, robot.velocity_limit, initial, divergence_factor, None, None)

    @classmethod
    def for_model(
        cls,
        mjcf: MjcfModel,
        robot: MjcfRobot,
        velocity_limit: np.ndarray,
        initial: ControlState,
        *,
        divergence_factor: float = 10.0,
        perturbation: Perturbation | None = None,
        model: Any = None,
    ) -> MujocoExecutor:
        """An executor of a generated model (a torque-controlled arm, say).

        Parameters
        ----------
        mjcf : MjcfModel
            The generated model (:func:`~hocil_control.mjcf.build_mjcf_model`).
        robot : MjcfRobot
            What it was generated from.
        velocity_limit : ndarray, shape (n,)
            Speed bound of each controlled joint, rad/s (the divergence check).
        initial : ControlState
            Initial configuration.
        divergence_factor : float
            As in the constructor.
        perturbation : callable, optional
            External forces of each step (see :data:`Perturbation`).
        model : mujoco.MjModel, optional
            An already compiled ``mjcf`` to share between executors (the
            lock-step batches of the impedance simulation).
        """
        self = cls.__new__(cls)
        self._setup(mjcf, robot, velocity_limit, initial, divergence_factor, perturbation, model)
        return self

    def _setup(
        self,
        mjcf: MjcfModel,
        robot: MjcfRobot,
        velocity_limit: np.ndarray,
        initial: ControlState,
        divergence_factor: float,
        perturbation: Perturbation | None,
        model: Any,
    ) -> None:
        if not divergence_factor > 1.0:
            raise ValueError(f"divergence_factor must exceed 1, got {divergence_factor}")
        self.robot = robot
        self.mjcf = mjcf
        self.mjcf_xml = mjcf.xml
        self.model = mujoco.MjModel.from_xml_string(mjcf.xml) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.timestep = float(self.model.opt.timestep)
        self.perturbation = perturbation
        m = self.model
        self._differential = robot.base_kind == "differential"
        self._n = len(robot.controlled_joints)
        self._nq_plan = robot.model.nq
        self._arm_offset = robot.arm_offset
        self._arm_q = _index([int(m.jnt_qposadr[m.joint(j).id]) for j in mjcf.arm_joints])
        self._arm_v = _index([int(m.jnt_dofadr[m.joint(j).id]) for j in mjcf.arm_joints])
        self._free_q = self._free_v = 0
        self._wheel_q: slice | np.ndarray = slice(0, 0)
        self._planar_q: slice | np.ndarray | None = None
        if self._differential:
            if mjcf.free_joint is None:
                raise ValueError("a differential-drive model needs its chassis free joint")
            free = m.joint(mjcf.free_joint).id
            self._free_q = int(m.jnt_qposadr[free])
            self._free_v = int(m.jnt_dofadr[free])
            self._wheel_q = _index(
                [int(m.jnt_qposadr[m.joint(j).id]) for j in robot.controlled_joints[:2]]
            )
        elif robot.base_kind == "holonomic":
            names = [str(n) for n in robot.model.names[1:4]]
            self._planar_q = _index([int(m.jnt_qposadr[m.joint(j).id]) for j in names])
        self._ee_site = int(m.site(mjcf.ee_site).id)
        limit = np.asarray(velocity_limit, dtype=float)
        if limit.shape != (self._n,):
            raise ValueError(f"velocity_limit has shape {limit.shape}, expected ({self._n},)")
        self._inv_vmax2 = self._divergence_weights(divergence_factor, limit)
        self._build_contact_table()
        self._warnings = self.data.warning.number  # a live view on mjData
        self._psi = 0.0
        self.reset(initial)

    # ---------------------------------------------------------------- setup
    def _divergence_weights(self, factor: float, limit: np.ndarray) -> np.ndarray:
        """``1 / (factor v_i)^2`` per degree of freedom, shape (nv,), s^2/rad^2 or s^2/m^2."""
        m, robot = self.model, self.robot
        vmax = np.full(m.nv, np.nan)
        for i, name in enumerate(robot.controlled_joints):
            vmax[m.jnt_dofadr[m.joint(name).id]] = factor * limit[i]
        self._unwrap_every = 1 << 30
        if self._differential:
            if robot.drive is None:
                raise ValueError("a differential-drive model needs its drive geometry")
            r, b = robot.drive.wheel_radius, robot.drive.half_track
            wheel = float(np.max(limit[:2]))
            angular = factor * r * wheel / b
            vmax[self._free_v : self._free_v + 3] = factor * r * wheel
            vmax[self._free_v + 3 : self._free_v + 6] = angular
            # Yaw unwrapping: read the heading before it can turn by pi / 2.
            self._unwrap_every = max(1, int(0.5 * math.pi / (angular * self.timestep)))
        if not np.all(vmax > 0):
            raise ValueError("every degree of freedom needs a positive velocity bound")
        return 1.0 / vmax**2

    def _build_contact_table(self) -> None:
        m, mj = self.model, self.mjcf
        ng = m.ngeom
        robot = np.zeros(ng, dtype=bool)
        obstacle = np.zeros(ng, dtype=bool)
        floor = np.zeros(ng, dtype=bool)
        for name in mj.robot_geoms:
            robot[m.geom(name).id] = True
        for name in mj.obstacle_geoms:
            obstacle[m.geom(name).id] = True
        floor[m.geom(FLOOR_GEOM).id] = True
        table = np.zeros((ng, ng), dtype=np.int8)
        table[np.ix_(robot, obstacle)] = _OBSTACLE
        table[np.ix_(obstacle, robot)] = _OBSTACLE
        table[np.ix_(robot, robot)] = _SELF
        table[np.ix_(robot, floor)] = _FLOOR
        table[np.ix_(floor, robot)] = _FLOOR
        self._table = table
        self._is_robot = robot
        self._names = [m.geom(i).name for i in range(ng)]
        # Contacts need a closer look only when a planning geometry of the robot
        # is involved (tyres and casters are not planning geometry).
        self._watch = frozenset(int(i) for i in np.flatnonzero(robot))

    # ---------------------------------------------------------------- state
    def adopt(self, source: Any) -> None:
        """Continue from the simulation state of ``source``, an MjData of the same model.

        The contact records and the timing of :meth:`report` start afresh, as
        after :meth:`reset` (the lock-step batches of
        :class:`hocil_control.impedance.PandaImpedanceSim` start every roll-out
        from one prepared state).
        """
        mujoco.mj_copyData(self.data, self.model, source)
        if self._differential:
            a = self._free_q
            w, z = float(self.data.qpos[a + 3]), float(self.data.qpos[a + 6])
            self._psi = 2.0 * math.atan2(z, w)
        self._clear_logs()

    def _clear_logs(self) -> None:
        self._steps = 0
        self._wall = 0.0
        self._logs = {_OBSTACLE: _ContactLog(), _SELF: _ContactLog(), _FLOOR: _ContactLog()}
        self._any_active = False

    def reset(self, state: ControlState | None = None) -> None:
        """Put the robot at rest at ``state`` (default: the initial keyframe), time 0.

        The chassis of a differential drive is placed on the floor (z = 0,
        level). Clears the contact records and the timing of :meth:`report`.

        Parameters
        ----------
        state : ControlState, optional
            Configuration ``q`` (shape (n_q,)) and wheel angles (shape (2,) or (0,)).
        """
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, 0)
        if state is not None:
            q = np.asarray(state.q, dtype=float)
            if q.shape != (self._nq_plan,):
                raise ValueError(f"state.q has shape {q.shape}, expected ({self._nq_plan},)")
            wheels = np.asarray(state.wheels, dtype=float)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(wheels))):
                raise NonFiniteInputError("reset state is not finite")
            d.qpos[self._arm_q] = q[self._arm_offset :]
            if self._differential:
                a, psi = self._free_q, float(q[2])
                d.qpos[a : a + 3] = (q[0], q[1], 0.0)
                d.qpos[a + 3 : a + 7] = (math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi))
                if wheels.size:
                    if wheels.shape != (2,):
                        raise ValueError(f"state.wheels has shape {wheels.shape}, expected (2,)")
                    d.qpos[self._wheel_q] = wheels
            elif self._planar_q is not None:
                d.qpos[self._planar_q] = q[:3]
        if self._differential:
            a = self._free_q
            w, z = float(d.qpos[a + 3]), float(d.qpos[a + 6])
            # Start the unwrapping at the given heading, not at its wrapped value.
            self._psi = float(state.q[2]) if state is not None else 2.0 * math.atan2(z, w)
        mujoco.mj_forward(m, d)
        self._lift = self._differential and bool(self.mjcf.gravcomp_bodies)
        if self._lift:
            # Cancel the lift of the arm's gravity compensation on the chassis (see mjcf).
            v = self._free_v
            np.negative(d.qfrc_gravcomp[v : v + 6], out=d.qfrc_applied[v : v + 6])
        self._clear_logs()

    def _read_psi(self) -> float:
        """Heading of the chassis x axis, continued from the last read-back, rad."""
        a = self._free_q + 3
        w, x, y, z = self.data.qpos[a : a + 4].tolist()
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self._psi += (yaw - self._psi + math.pi) % _TWO_PI - math.pi
        return self._psi

    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def state(self) -> ControlState:
        """The robot state read back from the simulation.

        Returns
        -------
        ControlState
            ``q`` (shape (n_q,)): ``(x_m, y_m, psi)`` of P_M (differential drive,
            psi unwrapped) or the holonomic base pose, then the arm joints, rad;
            ``wheels`` (shape (2,) or (0,)): wheel angles, rad; for a fixed
            base, ``velocity``: the measured joint velocities, rad/s.
        """
        qpos = self.data.qpos
        q = np.empty(self._nq_plan)
        q[self._arm_offset :] = qpos[self._arm_q]
        if self._differential:
            a = self._free_q
            q[0] = qpos[a]
            q[1] = qpos[a + 1]
            q[2] = self._read_psi()
            return ControlState(q, qpos[self._wheel_q].copy())
        if self._planar_q is not None:
            q[:3] = qpos[self._planar_q]
        return ControlState(q, np.zeros(0), np.array(self.data.qvel[self._arm_v]))

    @property
    def velocity(self) -> np.ndarray:
        """Velocities of the arm joints (all joints of a fixed-base arm), rad/s, a copy."""
        return np.array(self.data.qvel[self._arm_v])

    @property
    def ee_position(self) -> np.ndarray:
        """World position of the end-effector site, shape (3,), m."""
        return np.array(self.data.site_xpos[self._ee_site])

    # ------------------------------------------------------------- stepping
    def apply(self, u: np.ndarray, duration: float) -> ControlState:
        """Hold the velocity targets ``u`` for ``duration`` seconds.

        Parameters
        ----------
        u : ndarray, shape (n,)
            Controlled joint velocities in ``robot.joint_names`` order, rad/s
            (m/s for a holonomic base's translations); for a torque-actuated
            model the joint torques, N m (clamped to the actuator ranges).
        duration : float
            Time to simulate, s; a positive integer multiple of the time step.

        Returns
        -------
        ControlState
            The state at the end of the interval (see :attr:`state`).

        Raises
        ------
        ValueError
            If ``u`` has the wrong shape or ``duration`` is not a multiple of the step.
        NonFiniteInputError
            If ``u`` is not finite.
        SimulationUnstableError
            If the simulation diverged (see the module docstring).
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (self._n,):
            raise ValueError(f"command has shape {u.shape}, expected ({self._n},)")
        if not math.isfinite(u @ u):
            raise NonFiniteInputError(f"velocity command is not finite: {u}", time=self.time)
        ratio = duration / self.timestep
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6:
            raise ValueError(
                f"duration {duration!r} s is not a positive multiple of the time step "
                f"{self.timestep!r} s"
            )
        self.step(u, n)
        return self.state

    def step(self, u: np.ndarray, n: int = 1) -> None:
        """Hold ``u`` (shape (n,), checked by :meth:`apply`) for ``n`` time steps.

        The one stepping loop of every MuJoCo run: the perturbation, the
        divergence and contact checks of the module docstring after each step.

        Raises
        ------
        SimulationUnstableError
            If the simulation diverged.
        """
        m, d = self.model, self.data
        # MuJoCo 4.1 can crash (segfault) stepping from a non-finite state,
        # where 4.0 warned and reset; the state only changes between calls
        # through the integrator (checked below) or from outside, so one
        # check per call suffices (a sum is non-finite if any entry is).
        if not math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())):
            self._raise_warning()
        step = mujoco.mj_step
        qvel, inv_vmax2 = d.qvel, self._inv_vmax2
        watch = self._watch
        lift = self._lift
        v0 = self._free_v
        gravcomp = d.qfrc_gravcomp[v0 : v0 + 6]
        applied = d.qfrc_applied[v0 : v0 + 6]
        unwrap_every = self._unwrap_every
        perturb = self.perturbation
        d.ctrl[:] = u
        done = 0
        start = time.perf_counter()
        try:
            while done < n:
                if lift:
                    np.negative(gravcomp, out=applied)
                if perturb is None:
                    step(m, d)
                else:
                    # Split so that the forces see this state's kinematics.
                    mujoco.mj_step1(m, d)
                    perturb(d)
                    mujoco.mj_step2(m, d)
                done += 1
                if not (qvel @ (inv_vmax2 * qvel) < 1.0):
                    self._raise_speed()
                if self._any_active or (d.ncon and not watch.isdisjoint(d.contact.geom.flat)):
                    self._contacts()
                if done % unwrap_every == 0:
                    self._read_psi()
        finally:
            self._steps += done
            self._wall += time.perf_counter() - start
        if any(self._warnings.tolist()):
            self._raise_warning()

    def _contacts(self) -> None:
        """Classify this step's contacts and update the episodes."""
        d = self.data
        con = d.contact
        geom = con.geom
        cats = self._table[geom[:, 0], geom[:, 1]] if len(geom) else np.zeros(0, np.int8)
        dist = con.dist
        # Contacts are detected at the start of the step that just ended.
        now = float(d.time) - self.timestep
        current: dict[int, dict[tuple[int, int], float]] = {_OBSTACLE: {}, _SELF: {}, _FLOOR: {}}
        for i in np.flatnonzero(cats):
            g1, g2 = int(geom[i, 0]), int(geom[i, 1])
            cat = int(cats[i])
            if cat == _SELF:
                key = (min(g1, g2), max(g1, g2))
            else:
                key = (g1, g2) if self._is_robot[g1] else (g2, g1)
            depth = max(0.0, -float(dist[i]))
            pairs = current[cat]
            pairs[key] = max(pairs.get(key, 0.0), depth)
        any_active = False
        for cat, log in self._logs.items():
            pairs = current[cat]
            for key in [k for k in log.active if k not in pairs]:
                del log.active[key]
            for key, depth in pairs.items():
                rec = log.active.get(key)
                if rec is None:
                    rec = ContactRecord(self._names[key[0]], self._names[key[1]], now, 0)
                    log.active[key] = rec
                    log.records.append(rec)
                rec.steps += 1
                rec.max_penetration_m = max(rec.max_penetration_m, depth)
                log.max_penetration = max(log.max_penetration, depth)
            any_active = any_active or bool(log.active)
        self._any_active = any_active

    def _raise_speed(self) -> None:
        m, d = self.model, self.data
        qvel = np.array(d.qvel)
        ratio = np.abs(qvel) * np.sqrt(self._inv_vmax2)
        bad = np.flatnonzero(~np.isfinite(qvel))
        if bad.size == 0:
            bad = np.argsort(-ratio)[:3]
        what = [
            f"{m.joint(int(m.dof_jntid[i])).name} (dof {i}) at {qvel[i]:.4g}, "
            f"{ratio[i]:.3g} x its divergence bound"
            for i in bad[:3]
        ]
        raise SimulationUnstableError(
            "simulation diverged, joint speeds beyond the divergence bound or non-finite: "
            + "; ".join(what),
            time=self.time,
        )

    def _raise_warning(self) -> None:
        d = self.data
        what = [
            f"{mujoco.mjtWarning(i).name} x{count} (index {d.warning[i].lastinfo})"
            for i, count in enumerate(self._warnings.tolist())
            if count
        ]
        for name in ("qpos", "qvel", "qacc"):
            arr = np.asarray(getattr(d, name))
            if not np.all(np.isfinite(arr)):
                what.append(
                    f"non-finite {name} at {np.flatnonzero(~np.isfinite(arr))[:4].tolist()}"
                )
        raise SimulationUnstableError(
            "MuJoCo reported instability: " + "; ".join(what), time=self.time
        )

    # --------------------------------------------------------------- report
    def report(self) -> MujocoReport:
        """Contacts, penetration and speed since the last reset.

        Returns
        -------
        MujocoReport
            The summary; records of contacts still active have their steps so far.
        """
        logs = self._logs
        sim = self._steps * self.timestep
        wall = self._wall
        return MujocoReport(
            steps=self._steps,
            simulated_time_s=sim,
            robot_obstacle_contacts=len(logs[_OBSTACLE].records),
            contact_records=list(logs[_OBSTACLE].records),
            self_contacts=len(logs[_SELF].records),
            self_contact_records=list(logs[_SELF].records),
            floor_contacts=len(logs[_FLOOR].records),
            floor_contact_records=list(logs[_FLOOR].records),
            max_penetration_m=logs[_OBSTACLE].max_penetration,
            max_self_penetration_m=logs[_SELF].max_penetration,
            wall_time_s=wall,
            steps_per_second=self._steps / wall if wall > 0 else 0.0,
            realtime_factor=sim / wall if wall > 0 else 0.0,
            timestep=self.timestep,
        )


def _index(addresses: list[int]) -> slice | np.ndarray:
    """A slice if the qpos addresses are contiguous (faster to read), else an index array."""
    if addresses and addresses == list(range(addresses[0], addresses[0] + len(addresses))):
        return slice(addresses[0], addresses[0] + len(addresses))
    return np.array(addresses, dtype=np.intp)
