"""RAMIS scenario: tool-tip tracking with an RCM constraint and manipulability (Sec. 2.2.4).

The thesis' experiments (Figs. 2.19-2.22) track a "sine curve" and an
"angle curve" with the tool tip of a 7-DOF KUKA arm whose straight tool must
pass through the incision, and compare the VPRNN with the RNN of [69] and a
null-space controller on E_end, ||E_rcm|| and the manipulability mu. This
module reproduces them kinematically on
:class:`hocil_control.robots.surgical_iiwa.SurgicalIiwa`: every control period
(1 ms by default) a controller turns the three-task problem of
:mod:`hocil_control.multitask.ramis` into joint velocities, and the joints
are integrated exactly, ``q <- q + dt q_dot`` (velocity-resolved control;
the merged limits with ``alpha dt <= 1`` keep ``q`` inside its range).

Tasks (the tip's path below the RCM)
------------------------------------
Both paths lie in the horizontal plane ``depth`` (0.08 m) below the RCM and
are centred under it, so the tool pivots about the incision by up to about
20 degrees. The thesis does not define them numerically; we use:

``sinusoid``
    ``p(s) = c + (A sin(2 pi k s), L (s - 1/2), 0)``, ``s`` in [0, 1]: a sine of
    amplitude ``A`` (15 mm) with ``k`` (1.5) periods along a 60 mm line
    (``L``) in y.
``angle``
    a V: two straight legs of length ``leg`` (40 mm) meeting at a corner of
    ``angle_deg`` (90 deg) opening, apex towards +x, traversed end -> apex
    -> end. The path has a corner; the timing is rounded instead: each leg
    has its own minimum-jerk law (half the move time each), so the tip stops
    at the apex and the reference velocity and acceleration are continuous.

``s(t)`` is a minimum-jerk law ``10 tau^3 - 15 tau^4 + 6 tau^5`` over
``move_time`` (both tasks start and end at rest), followed by ``hold_time``
at the end point. The initial configuration puts the tip on the path's start
with the shaft through the RCM (:func:`~hocil_control.multitask.ramis.place_tool`
from the robot's nominal pose), plus ``initial_joint_offset``.

Controllers
-----------
``vprnn``
    the VPRNN of Eqs. (2.57)-(2.63) on ``W z = l``, Table 2.3's VPRNN row
    (``weights``, ``beta``).
``gradient_rnn``
    the gradient RNN of Eq. (2.31) on the same kind of system, with
    Table 2.3's RNN row (``rnn_weights``; h3 and k2 are not in the table,
    we use h3 = h2 and k2 = k1).
``vpznn``
    the VP-ZNN of Eqs. (2.26)-(2.30) (not in the thesis' RAMIS comparison;
    available for completeness, with ``mu = beta``: the OP-swab value
    mu = 0.01 is far too slow for a 1 ms control period).
``tnn``
    the two-timescale network of Sec. 2.3.4 on the same QP (not in the
    thesis' RAMIS comparison), with ``weights``.
``nullspace``
    the task-priority pseudo-inverse baseline
    (:class:`~hocil_control.multitask.ramis.NullspaceController`).
``reference``
    the exact QP of Eqs. (2.54)-(2.56) solved by daqp, with ``weights``.

Every controller but the null-space one is the same
:class:`~hocil_control.multitask.controller.QPController` with a registered
solver (:data:`hocil_control.solvers.SOLVERS`). The neural networks run
online: each period they integrate one control period of network time,
warm-started from the previous period's ``z`` (the first period from
``q_dot = 0``, ``psi = vec((J J^T)^-1)``); the TNN settles on the first
period, then runs its fixed steps per period. The runs go through the one
control loop (:func:`hocil_control.loop.run_loop`) with exact joint
integration.

Criteria (``ok``)
-----------------
For each controller in ``judged`` (default ``vprnn``, ``reference`` and ``tnn``): the
steady-state (``t >= settle_time``) tip error ``E_end <= ee_tolerance``
(0.2 mm) and ``||E_rcm|| <= rcm_tolerance`` (0.5 mm). For every controller:
joint positions inside their limits and speeds within the rated maxima (at
every period), the RCM between the tool's base and tip, and no contact of
the arm with the table or the patient (checked every ``collision_every``
periods).

Scenario file keys (``scenario:``)
----------------------------------
``type: ramis`` and, all optional: ``task`` (``sinusoid``), ``sinusoid``
(``amplitude``, ``length``, ``cycles``), ``angle`` (``leg``, ``angle_deg``),
``depth``, ``rcm`` (3 numbers; default the robot's
:data:`~hocil_control.robots.surgical_iiwa.RCM_POINT`), ``move_time`` (6 s),
``hold_time`` (1 s), ``dt`` (0.001 s), ``controllers``, ``judged``,
``weights`` and ``rnn_weights`` (``h0``..``h4``, ``k1``, ``k2``), ``beta``
(1e3), ``vprnn``, ``vpznn``, ``gradient_rnn``, ``tnn`` (fields of the
solvers' config classes, e.g. ``vprnn: {proximal: 1.0e-4}``; see
:data:`SOLVER_DEFAULTS`),
``alpha`` (10 /s), ``settle_time`` (1 s), ``ee_tolerance``, ``rcm_tolerance``,
``initial_joint_offset`` (7 numbers, rad), ``collision_every`` (10), ``plot``
(true).
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hocil.errors import ControlConfigError, ScenarioSetupError
from hocil.fields import FieldReader
from hocil.io import atomic_open
from hocil.report import RamisControllerReport, RamisReport
from hocil.trajectory import minimum_jerk
from hocil_control.checks import check_fields
from hocil_control.executors import JointIntegrator
from hocil_control.loop import Controller, Recorder, run_loop
from hocil_control.multitask.controller import ControlStep, QPController, TipReference
from hocil_control.multitask.ramis import (
    RNN_WEIGHTS,
    JointLimits,
    NullspaceController,
    RamisWeights,
    ThreeTaskBuilder,
    ThreeTaskProblem,
    place_tool,
)
from hocil_control.robots import surgical_iiwa
from hocil_control.scenarios.base import (
    MAX_ANGLE,
    MAX_LENGTH,
    MAX_NETWORK_GAIN,
    ScenarioResult,
    bounded,
    check_network_steps,
    check_periods,
    check_solver_config,
    controller_names,
    count,
    duration,
    gain,
    length,
    part_progress,
    period,
    position,
    solver_section,
)
from hocil_control.solvers import SOLVERS, SolverOptions, make_solver

log = logging.getLogger(__name__)

#: ``type:`` of the scenario files this module runs.
TYPE = "ramis"
#: Controllers that are not a registered solver on the three-task QP.
BASELINES: dict[str, Callable[[ThreeTaskBuilder], Controller[Any, Any, Any]]] = {
    "nullspace": NullspaceController,
}
#: Controllers the scenario can compare: every registered solver, and the baselines.
CONTROLLERS = (*SOLVERS.names(), *BASELINES)
#: Controllers that run with ``rnn_weights`` (Table 2.3's row of the RNN of [69]).
RNN_CONTROLLERS = ("gradient_rnn",)
#: Solvers with a section of configuration fields in the file.
SOLVER_SECTIONS = tuple(name for name, e in SOLVERS.items() if e.config_class is not None)
#: Tip paths.
TASKS = ("sinusoid", "angle")
_WEIGHT_KEYS = ("h0", "h1", "h2", "h3", "h4", "k1", "k2")


# --------------------------------------------------------------------------- trajectories
class TipTrajectory(Protocol):
    """A tool-tip reference ``X_d(t)``."""

    @property
    def duration(self) -> float:
        """Length of the reference, s."""
        ...

    def reference(self, t: float) -> TipReference:
        """``X_d(t)`` (m) and ``X_d_dot(t)`` (m/s)."""
        ...


@dataclass(frozen=True)
class SinusoidTask:
    """Sine path parameters, m (see the module docstring).

    Attributes
    ----------
    amplitude : float
        ``A``, across the path (x), m.
    length : float
        ``L``, along the path (y), m.
    cycles : float
        Number of sine periods ``k`` along ``L``.
    """

    amplitude: float = 0.015
    length: float = 0.06
    cycles: float = 1.5


@dataclass(frozen=True)
class AngleTask:
    """V path parameters (see the module docstring).

    Attributes
    ----------
    leg : float
        Length of each leg, m.
    angle_deg : float
        Opening angle at the apex, degrees, in (0, 180).
    """

    leg: float = 0.04
    angle_deg: float = 90.0


@dataclass(frozen=True)
class SinusoidTrajectory:
    """The sine path on a minimum-jerk law, then a hold (implements :class:`TipTrajectory`)."""

    centre: np.ndarray
    task: SinusoidTask
    move_time: float
    hold_time: float

    @property
    def duration(self) -> float:
        """Move plus hold time, s."""
        return self.move_time + self.hold_time

    def reference(self, t: float) -> TipReference:
        """``X_d(t)``, ``X_d_dot(t)``."""
        s, ds, _ = minimum_jerk(t / self.move_time)
        ds /= self.move_time
        k = self.task.cycles * 2.0 * math.pi
        a, length = self.task.amplitude, self.task.length
        position = self.centre + np.array([a * math.sin(k * s), length * (s - 0.5), 0.0])
        velocity = np.array([a * k * math.cos(k * s), length, 0.0]) * ds
        return TipReference(position, velocity)


@dataclass(frozen=True)
class AngleTrajectory:
    """The V path, one minimum-jerk law per leg, then a hold."""

    centre: np.ndarray
    task: AngleTask
    move_time: float
    hold_time: float

    @property
    def duration(self) -> float:
        """Move plus hold time, s."""
        return self.move_time + self.hold_time

    def corners(self) -> np.ndarray:
        """Start, apex and end of the V, shape (3, 3), m."""
        half = math.radians(self.task.angle_deg) / 2.0
        leg = self.task.leg
        depth_x = leg * math.cos(half)
        apex = self.centre + np.array([depth_x / 2.0, 0.0, 0.0])
        start = apex + leg * np.array([-math.cos(half), -math.sin(half), 0.0])
        end = apex + leg * np.array([-math.cos(half), math.sin(half), 0.0])
        return np.array([start, apex, end])

    def reference(self, t: float) -> TipReference:
        """``X_d(t)``, ``X_d_dot(t)``."""
        p = self.corners()
        half_time = self.move_time / 2.0
        leg = 0 if t < half_time else 1
        s, ds, _ = minimum_jerk((t - leg * half_time) / half_time)
        delta = p[leg + 1] - p[leg]
        return TipReference(p[leg] + s * delta, delta * ds / half_time)


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RamisConfig:
    """A validated ``ramis`` scenario (see the module docstring for the keys).

    Attributes
    ----------
    task : str
        ``"sinusoid"`` or ``"angle"``.
    sinusoid : SinusoidTask
        Sine path.
    angle : AngleTask
        V path.
    depth : float
        Depth of the tip's plane below the RCM, m.
    rcm : tuple of float
        RCM point, m.
    move_time, hold_time : float
        Motion and final rest, s.
    dt : float
        Control period, s.
    controllers : tuple of str
        Controllers to compare, in order.
    judged : tuple of str
        Controllers whose steady-state errors decide ``ok``.
    weights : RamisWeights
        VPRNN, reference and null-space weights (Table 2.3, VPRNN row).
    rnn_weights : RamisWeights
        Gradient-RNN weights (Table 2.3, RNN row).
    beta : float
        The VPRNN's gain ``beta`` of Eq. (2.61) (also the VP-ZNN's ``mu``).
    solvers : dict
        Per solver name (``vprnn``, ``vpznn``, ``gradient_rnn``, ``tnn``),
        extra fields of its config class
        (:class:`~hocil_control.multitask.neural.VPRNNConfig` etc.), over
        :data:`SOLVER_DEFAULTS`; validated by the classes at parse time.
    alpha : float
        Joint-limit gain of the merged bounds, 1/s.
    settle_time : float
        Start of the steady-state window, s.
    ee_tolerance, rcm_tolerance : float
        Steady-state bounds on E_end and ||E_rcm||, m.
    initial_joint_offset : tuple of float
        Added to the on-path initial configuration, rad (7 values).
    collision_every : int
        Scene-collision check period, in control periods.
    plot : bool
        Write the PNG figures.
    """

    task: str = "sinusoid"
    sinusoid: SinusoidTask = field(default_factory=SinusoidTask)
    angle: AngleTask = field(default_factory=AngleTask)
    depth: float = surgical_iiwa.NOMINAL_DEPTH
    rcm: tuple[float, float, float] = surgical_iiwa.RCM_POINT
    move_time: float = 6.0
    hold_time: float = 1.0
    dt: float = 0.001
    controllers: tuple[str, ...] = ("vprnn", "gradient_rnn", "nullspace", "reference", "tnn")
    judged: tuple[str, ...] = ("vprnn", "reference", "tnn")
    weights: RamisWeights = field(default_factory=RamisWeights)
    rnn_weights: RamisWeights = RNN_WEIGHTS
    beta: float = 1e3
    solvers: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    alpha: float = 10.0
    settle_time: float = 1.0
    ee_tolerance: float = 2e-4
    rcm_tolerance: float = 5e-4
    initial_joint_offset: tuple[float, ...] = (0.0,) * 7
    collision_every: int = 10
    plot: bool = True

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ControlConfigError(f"RamisConfig.task must be one of {TASKS}, got {self.task!r}")
        check_fields(self, ("depth", "move_time", "dt", "beta", "alpha", "ee_tolerance"))
        check_fields(self, ("hold_time", "settle_time"), positive=False)
        if not self.rcm_tolerance > 0.0:
            raise ControlConfigError(
                f"RamisConfig.rcm_tolerance must be positive, got {self.rcm_tolerance}"
            )
        if self.alpha * self.dt > 1.0:
            raise ControlConfigError(
                f"RamisConfig.alpha * dt must be <= 1 so no period steps over a joint limit, "
                f"got {self.alpha} * {self.dt}"
            )
        if self.settle_time >= self.duration:
            raise ControlConfigError(
                f"RamisConfig.settle_time ({self.settle_time}) must be below the duration "
                f"({self.duration})"
            )
        unknown = [c for c in (*self.controllers, *self.judged) if c not in CONTROLLERS]
        if unknown:
            raise ControlConfigError(
                f"RamisConfig: unknown controller {unknown[0]!r}; known {CONTROLLERS}"
            )
        if not self.controllers:
            raise ControlConfigError("RamisConfig.controllers must not be empty")
        if len(self.initial_joint_offset) != 7:
            raise ControlConfigError(
                "RamisConfig.initial_joint_offset needs 7 values, got "
                f"{len(self.initial_joint_offset)}"
            )
        if self.collision_every < 1:
            raise ControlConfigError(
                f"RamisConfig.collision_every must be >= 1, got {self.collision_every}"
            )
        if not 0.0 < self.angle.angle_deg < 180.0:
            raise ControlConfigError(
                f"RamisConfig.angle.angle_deg must be in (0, 180), got {self.angle.angle_deg}"
            )

    @property
    def duration(self) -> float:
        """Run length, s."""
        return self.move_time + self.hold_time

    def solver_options(self, kind: str) -> dict[str, Any]:
        """Config fields of the solver ``kind``: defaults, gain, then the file's."""
        gain = {"vprnn": {"beta": self.beta}, "vpznn": {"mu": self.beta}}.get(kind, {})
        return {**SOLVER_DEFAULTS.get(kind, {}), **gain, **self.solvers.get(kind, {})}

    def weights_of(self, controller: str) -> RamisWeights:
        """The weights controller ``controller`` runs with."""
        return self.rnn_weights if controller in RNN_CONTROLLERS else self.weights


#: Scenario defaults of the neural solvers' settings that differ from the
#: solvers' own. The zeroing networks' proximal weight (relative to
#: mean |diag W|) trades two failures on this W, whose smallest saddle mode is
#: ~1e-5 of mean |diag W| (sigma_min([J_T; J_rcm])^2 / h1 ~ 7e-5 against a
#: mean diagonal ~10): too large and the proximal point lags (the solvers'
#: 0.03: no convergence from random starts on a 1.5 s angle task, 1.4 s to
#: converge on a fast on-path sine), too small and the Newton matrix of a
#: degenerate active set is nearly singular (1e-6: one of two random starts
#: diverged). 1e-4 converged in all of these (measured with the neural solvers
#: of commit 3ac522c; offline from rest: 24-38 steps, 614 with an active
#: joint bound).
SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "vprnn": {"proximal": 1e-4},
    "vpznn": {"proximal": 1e-4},
    "gradient_rnn": {},
}


def parse(rd: FieldReader, section: Mapping[str, Any], path: str, folder: Path) -> RamisConfig:
    """Validate the ``scenario:`` mapping (without ``type``) into a :class:`RamisConfig`.

    Bounds (:mod:`hocil_control.scenarios.base`): ``dt`` in [1e-6, 1] s;
    ``move_time`` in (0, 1e4] s, ``hold_time`` and ``settle_time`` in
    [0, 1e4] s; ``depth``, ``ee_tolerance``, ``rcm_tolerance``,
    ``sinusoid.amplitude``, ``sinusoid.length`` and ``angle.leg`` in (0, 1] m;
    ``sinusoid.cycles`` in (0, 1000]; ``angle.angle_deg`` in (0, 180);
    ``rcm`` within 10 m; ``initial_joint_offset`` within 2 pi rad; ``beta``
    in (0, 1e6], ``alpha`` in (0, 1e9] (and ``alpha dt <= 1``), the weights in
    [0, 1e9] (``h1``, ``k1``, ``k2`` > 0); ``collision_every`` in [1, 1e7];
    at most 1e6 control periods and 1e4 network steps per period; the solver
    sections by :data:`~hocil_control.scenarios.base.SOLVER_FIELD_BOUNDS`.
    An optional section given as ``null`` is absent; of another type, an error.

    Raises
    ------
    WorldFileError
        Naming the field: unknown key, wrong type, a number out of its range,
        unknown task or controller.
    """
    keys = (
        "task", "sinusoid", "angle", "depth", "rcm", "move_time", "hold_time", "dt",
        "controllers", "judged", "weights", "rnn_weights", "beta", *SOLVER_SECTIONS,
        "alpha", "settle_time",
        "ee_tolerance", "rcm_tolerance", "initial_joint_offset", "collision_every", "plot",
    )  # fmt: skip
    sec = rd.mapping(section, path, keys)
    default = RamisConfig()
    kw: dict[str, Any] = {}

    def field_path(key: str) -> str:
        return f"{path}.{key}" if path else key

    if "task" in sec:
        kw["task"] = rd.choice(sec["task"], field_path("task"), TASKS, "task")
    if sec.get("sinusoid") is not None:
        p = field_path("sinusoid")
        m = rd.section(sec, "sinusoid", path, ("amplitude", "length", "cycles"))
        d = default.sinusoid
        kw["sinusoid"] = SinusoidTask(
            amplitude=_num(rd, m, "amplitude", p, d.amplitude),
            length=_num(rd, m, "length", p, d.length),
            cycles=_num(rd, m, "cycles", p, d.cycles, high=1000.0),
        )
    if sec.get("angle") is not None:
        p = field_path("angle")
        m = rd.section(sec, "angle", path, ("leg", "angle_deg"))
        angle = _num(rd, m, "angle_deg", p, default.angle.angle_deg, high=180.0)
        if not angle < 180.0:
            raise rd.fail(f"{p}.angle_deg", f"must be below 180 degrees, got {angle:g}")
        kw["angle"] = AngleTask(leg=_num(rd, m, "leg", p, default.angle.leg), angle_deg=angle)
    if "dt" in sec:
        kw["dt"] = period(rd, sec["dt"], field_path("dt"))
    if "move_time" in sec:
        kw["move_time"] = duration(rd, sec["move_time"], field_path("move_time"))
    for key in ("hold_time", "settle_time"):
        if key in sec:
            kw[key] = duration(rd, sec[key], field_path(key), zero=True)
    for key in ("depth", "ee_tolerance", "rcm_tolerance"):
        if key in sec:
            kw[key] = length(rd, sec[key], field_path(key))
    if "beta" in sec:
        kw["beta"] = gain(rd, sec["beta"], field_path("beta"), high=MAX_NETWORK_GAIN)
    if "alpha" in sec:
        kw["alpha"] = gain(rd, sec["alpha"], field_path("alpha"))
    if "rcm" in sec:
        kw["rcm"] = tuple(float(v) for v in position(rd, sec["rcm"], field_path("rcm")))
    if "initial_joint_offset" in sec:
        offset = rd.vector(
            sec["initial_joint_offset"],
            field_path("initial_joint_offset"),
            7,
            low=-MAX_ANGLE,
            high=MAX_ANGLE,
        )
        kw["initial_joint_offset"] = tuple(float(v) for v in offset)
    for key in ("controllers", "judged"):
        if key in sec:
            kw[key] = controller_names(
                rd, sec[key], field_path(key), CONTROLLERS, allow_empty=key == "judged"
            )
    for key in ("weights", "rnn_weights"):
        if sec.get(key) is not None:
            kw[key] = _weights(rd, sec[key], field_path(key), getattr(default, key))
    solvers = {
        kind: solver_section(rd, sec[kind], field_path(kind), kind)
        for kind in SOLVER_SECTIONS
        if sec.get(kind) is not None
    }
    if solvers:
        kw["solvers"] = solvers
    if "collision_every" in sec:
        kw["collision_every"] = count(rd, sec["collision_every"], field_path("collision_every"))
    if "plot" in sec:
        kw["plot"] = rd.boolean(sec["plot"], field_path("plot"))
    judged = kw.get("judged", default.judged)
    controllers = kw.get("controllers", default.controllers)
    missing = [c for c in judged if c not in controllers]
    if missing:
        raise rd.fail(
            field_path("judged"), f"controller {missing[0]!r} is judged but not in controllers"
        )
    try:
        config = RamisConfig(**kw)
    except ValueError as exc:
        # Cross-field conditions (alpha * dt, settle_time < duration) name their fields.
        raise rd.fail(path, str(exc)) from exc
    check_periods(rd, field_path("dt"), config.duration, config.dt)
    check_network_steps(rd, path, config.dt, solvers)
    for kind in SOLVER_SECTIONS:
        check_solver_config(rd, field_path(kind), kind, config.solver_options(kind))
    return config


def _num(
    rd: FieldReader,
    m: Mapping[str, Any],
    key: str,
    path: str,
    default: float,
    high: float = MAX_LENGTH,
) -> float:
    return bounded(rd, m[key], f"{path}.{key}", high) if key in m else default


def _weights(rd: FieldReader, value: Any, path: str, default: RamisWeights) -> RamisWeights:
    m = rd.mapping(value, path, _WEIGHT_KEYS)
    kw = {}
    for key in _WEIGHT_KEYS:
        if key in m:
            kw[key] = gain(rd, m[key], f"{path}.{key}", zero=key not in ("h1", "k1", "k2"))
        else:
            kw[key] = getattr(default, key)
    return RamisWeights(**kw)


# --------------------------------------------------------------------------- set-up
@dataclass
class RamisSetup:
    """Robot, builders and trajectory of one configuration (shared by all controllers).

    Attributes
    ----------
    robot : SurgicalIiwa
        Kinematics and scene collision model.
    builder : ThreeTaskBuilder
        With ``config.weights``.
    rnn_builder : ThreeTaskBuilder
        With ``config.rnn_weights``.
    trajectory : TipTrajectory
        The tip reference.
    q_path_start : ndarray, shape (7,)
        Tip on the path's start, shaft through the RCM, rad.
    q0 : ndarray, shape (7,)
        Initial configuration (``q_path_start + initial_joint_offset``).
    """

    robot: surgical_iiwa.SurgicalIiwa
    builder: ThreeTaskBuilder
    rnn_builder: ThreeTaskBuilder
    trajectory: TipTrajectory
    q_path_start: np.ndarray
    q0: np.ndarray

    def builder_for(self, controller: str) -> ThreeTaskBuilder:
        """The builder (the weights) controller ``controller`` runs with."""
        return self.rnn_builder if controller in RNN_CONTROLLERS else self.builder


#: The tip paths by ``task`` name.
TRAJECTORIES: dict[str, Callable[[np.ndarray, RamisConfig], TipTrajectory]] = {
    "sinusoid": lambda c, cfg: SinusoidTrajectory(c, cfg.sinusoid, cfg.move_time, cfg.hold_time),
    "angle": lambda c, cfg: AngleTrajectory(c, cfg.angle, cfg.move_time, cfg.hold_time),
}


def setup(config: RamisConfig) -> RamisSetup:
    """Build the robot, the problem builders, the trajectory and the initial pose.

    Raises
    ------
    ScenarioSetupError
        If no configuration puts the tip on the path's start with the shaft
        through the RCM (e.g. an RCM point out of reach).
    """
    robot = surgical_iiwa.SurgicalIiwa(rcm_point=np.array(config.rcm))
    limits = JointLimits(robot.lower, robot.upper, robot.velocity, alpha=config.alpha)
    builder = ThreeTaskBuilder(
        robot.model,
        surgical_iiwa.TOOL_TIP_FRAME,
        surgical_iiwa.TOOL_BASE_FRAME,
        robot.rcm_point,
        limits,
        config.weights,
    )
    centre = robot.rcm_point - np.array([0.0, 0.0, config.depth])
    trajectory = TRAJECTORIES[config.task](centre, config)
    start = trajectory.reference(0.0).position
    placement = place_tool(builder, start, surgical_iiwa.nominal_configuration())
    if not placement.success:
        raise ScenarioSetupError(
            f"no configuration puts the tool tip at {start.round(4).tolist()} through the RCM "
            f"{robot.rcm_point.round(4).tolist()} (tip error {placement.tip_error:.2e} m, RCM "
            f"error {placement.rcm_error:.2e} m)"
        )
    q0 = np.clip(placement.q + np.array(config.initial_joint_offset), robot.lower, robot.upper)
    return RamisSetup(
        robot=robot,
        builder=builder,
        rnn_builder=builder.with_weights(config.rnn_weights),
        trajectory=trajectory,
        q_path_start=placement.q,
        q0=q0,
    )


def solver_options(config: RamisConfig) -> SolverOptions:
    """The solvers' options: the control period, the file's fields, no settling.

    The networks start online from ``q_dot = 0``, ``psi = vec((J J^T)^-1)``
    (the thesis' online mode from the first period; the TNN always settles
    first); the reference solver computes its residual (the QP's constraint
    violation) every period.
    """
    config_fields = {name: config.solver_options(name) for name in SOLVER_SECTIONS}
    return SolverOptions(period=config.dt, config=config_fields, diagnostics=True, settle=False)


def make_controller(
    name: str, config: RamisConfig, env: RamisSetup
) -> Controller[np.ndarray, TipReference, ControlStep[ThreeTaskProblem]]:
    """The named controller of :data:`CONTROLLERS` for this configuration."""
    builder = env.builder_for(name)
    if name in BASELINES:
        return BASELINES[name](builder)
    return QPController(builder, make_solver(name, solver_options(config)), name=name)


# --------------------------------------------------------------------------- simulation
@dataclass
class RamisLog:
    """One controller's run, K control periods.

    Attributes
    ----------
    controller : str
        Its name.
    t : ndarray, shape (K,)
        Time, s.
    q, q_dot : ndarray, shape (K, 7)
        Joint positions (rad) at ``t`` and the command (rad/s) applied over
        ``[t, t + dt]``.
    tip, target : ndarray, shape (K, 3)
        Tool tip and its reference, m.
    ee_error : ndarray, shape (K,)
        ``E_end = |tip - target|``, m.
    rcm_error : ndarray, shape (K,)
        ``||E_rcm||`` (Eq. 2.34), m.
    mu : ndarray, shape (K,)
        Manipulability (Eq. 2.38).
    along : ndarray, shape (K,)
        Position of the RCM along the shaft (0 base, 1 tip).
    lower, upper : ndarray, shape (K, 7)
        Merged velocity bounds of each period, rad/s.
    solve_time : ndarray, shape (K,)
        Solver wall time per period, s (NaN for a settling period).
    residual : ndarray, shape (K,)
        Solver residual per period (see ``ControlStep.residual``).
    iterations : ndarray, shape (K,)
        Solver iterations per period.
    status : list of str
        Solver status per period.
    collisions : list of tuple
        ``(t, pair names)`` of the sampled periods in contact with the scene.
    h0_max : float
        Smallest convexity bound of the controller's weights seen in the
        run (:meth:`ThreeTaskBuilder.convexity_bound`, sampled), inf if
        never sampled.
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    tip: np.ndarray
    target: np.ndarray
    ee_error: np.ndarray
    rcm_error: np.ndarray
    mu: np.ndarray
    along: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    solve_time: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    status: list[str]
    collisions: list[tuple[float, list[str]]]
    h0_max: float


def simulate(
    controller: Controller[np.ndarray, TipReference, ControlStep[ThreeTaskProblem]],
    builder: ThreeTaskBuilder,
    trajectory: TipTrajectory,
    q0: np.ndarray,
    dt: float,
    duration: float | None = None,
    robot: surgical_iiwa.SurgicalIiwa | None = None,
    collision_every: int = 10,
    convexity_every: int = 100,
    progress: Callable[[float], None] | None = None,
) -> RamisLog:
    """Run ``controller`` on ``trajectory`` from ``q0`` with exact joint integration.

    Parameters
    ----------
    controller : Controller
        The controller (reset first).
    builder : ThreeTaskBuilder
        The controller's builder (for the sampled convexity bound).
    trajectory : TipTrajectory
        Tip reference.
    q0 : ndarray, shape (7,)
        Initial configuration, rad.
    dt : float
        Control period, s.
    duration : float, optional
        Run length, s (default: the trajectory's).
    robot : SurgicalIiwa, optional
        For the scene-collision checks (skipped without it).
    collision_every, convexity_every : int
        Sampling periods of the collision check and of the convexity bound.
    progress : callable, optional
        Called with the fraction done (every 1% of the run).

    Raises
    ------
    ControlError
        A solver fault (a network that left the finite numbers).
    """
    total = trajectory.duration if duration is None else duration
    steps = round(total / dt) + 1
    t_arr = np.arange(steps) * dt
    record = _Record(steps, q0.shape[0], builder, robot, collision_every, convexity_every)
    outcome = run_loop(
        controller,
        JointIntegrator(q0),
        t_arr,
        dt,
        lambda k, t: trajectory.reference(t),
        record,
        progress,
    )
    outcome.raise_fault()
    return RamisLog(
        controller=controller.name,
        t=t_arr,
        **record.log.trimmed(steps),
        status=record.status,
        collisions=record.collisions,
        h0_max=record.h0_max,
    )


class _Record:
    """The per-period figures of a RAMIS run (the ``record`` of :func:`run_loop`)."""

    def __init__(
        self,
        steps: int,
        m: int,
        builder: ThreeTaskBuilder,
        robot: surgical_iiwa.SurgicalIiwa | None,
        collision_every: int,
        convexity_every: int,
    ) -> None:
        self.log = Recorder(
            steps,
            {
                "q": (m,), "q_dot": (m,), "lower": (m,), "upper": (m,), "tip": (3,),
                "target": (3,), "ee_error": (), "rcm_error": (), "mu": (), "along": (),
                "solve_time": (), "residual": (), "iterations": (),
            },
            {"iterations": int},
        )  # fmt: skip
        self.builder, self.robot = builder, robot
        self.collision_every, self.convexity_every = collision_every, convexity_every
        self.status: list[str] = []
        self.collisions: list[tuple[float, list[str]]] = []
        self.h0_max = math.inf

    def __call__(
        self, k: int, t: float, q: np.ndarray, step: ControlStep[ThreeTaskProblem]
    ) -> None:
        problem, log = step.problem, self.log
        log["q"][k] = q
        log["q_dot"][k] = step.q_dot
        log["lower"][k] = problem.bounds.lower
        log["upper"][k] = problem.bounds.upper
        log["tip"][k] = problem.tip.position
        log["target"][k] = problem.reference.position
        log["ee_error"][k] = float(np.linalg.norm(problem.tip_error))
        log["rcm_error"][k] = problem.rcm.distance
        log["mu"][k] = problem.tip.mu
        log["along"][k] = problem.rcm.along
        # A settling period is a start-up cost, not a control period's.
        log["solve_time"][k] = math.nan if step.settled else step.solve_time_s
        log["residual"][k] = step.residual
        log["iterations"][k] = step.iterations
        self.status.append(step.status)
        if self.robot is not None and k % self.collision_every == 0:
            pairs = self.robot.scene_collisions(q)
            if pairs:
                self.collisions.append((t, pairs))
        if k % self.convexity_every == 0:
            self.h0_max = min(self.h0_max, self.builder.convexity_bound(problem))


def convergence_time(log_: RamisLog, ee_tolerance: float, rcm_tolerance: float) -> float:
    """First time after which ``E_end <= ee_tolerance`` and ``||E_rcm|| <= rcm_tolerance`` for good.

    NaN if the run ends outside the bounds.
    """
    outside = (log_.ee_error > ee_tolerance) | (log_.rcm_error > rcm_tolerance)
    if not outside.any():
        return 0.0
    last = int(np.nonzero(outside)[0][-1])
    if last == outside.shape[0] - 1:
        return math.nan
    return float(log_.t[last + 1])


def _finite_stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float:
    finite = values[np.isfinite(values)]
    return float(fn(finite)) if finite.size else math.nan


def controller_report(
    log_: RamisLog,
    config: RamisConfig,
    velocity_limit: np.ndarray,
    position_limits: tuple[np.ndarray, np.ndarray],
) -> RamisControllerReport:
    """Figures of one run; ``solve_time_ratio`` and ``passed`` are set by :func:`run`."""
    steady = log_.t >= config.settle_time
    lo, hi = position_limits
    margin = float(np.min(np.minimum(log_.q - lo, hi - log_.q)))
    velocity_ratio = float(np.max(np.abs(log_.q_dot) / velocity_limit))
    bound_violation = float(
        np.max(np.maximum(log_.q_dot - log_.upper, log_.lower - log_.q_dot).clip(min=0.0))
    )
    ss_ee = log_.ee_error[steady]
    ss_rcm = log_.rcm_error[steady]
    statuses = np.array(log_.status)
    along_min, along_max = float(log_.along.min()), float(log_.along.max())
    return RamisControllerReport(
        ee_error_steady_max_m=float(ss_ee.max()),
        ee_error_steady_rms_m=float(np.sqrt(np.mean(ss_ee**2))),
        rcm_error_steady_max_m=float(ss_rcm.max()),
        rcm_error_steady_rms_m=float(np.sqrt(np.mean(ss_rcm**2))),
        ee_error_max_m=float(log_.ee_error.max()),
        rcm_error_max_m=float(log_.rcm_error.max()),
        mu_mean=float(log_.mu.mean()),
        mu_min=float(log_.mu.min()),
        mu_final=float(log_.mu[-1]),
        convergence_time_s=convergence_time(log_, config.ee_tolerance, config.rcm_tolerance),
        solve_time_median_us=1e6 * _finite_stat(log_.solve_time, np.median),
        solve_time_p95_us=1e6 * _finite_stat(log_.solve_time, lambda v: np.percentile(v, 95)),
        iterations_median=float(np.median(log_.iterations)),
        residual_median=_finite_stat(log_.residual, np.median),
        residual_max=_finite_stat(log_.residual, np.max),
        not_converged_periods=int(np.sum(statuses == "not converged")),
        soft_periods=int(np.sum(statuses == "soft")),
        scaled_periods=int(np.sum(statuses == "scaled")),
        max_velocity_ratio=velocity_ratio,
        merged_bound_violation_rad_s=bound_violation,
        position_margin_min_rad=margin,
        rcm_along_min_fraction=along_min,
        rcm_along_max_fraction=along_max,
        scene_collision_samples=len(log_.collisions),
        first_collision=(
            f"t={log_.collisions[0][0]:.3f} s: {', '.join(log_.collisions[0][1])}"
            if log_.collisions
            else ""
        ),
        h0_max_min=log_.h0_max,
        limits_ok=bool(margin >= -1e-9 and velocity_ratio <= 1.0 + 1e-9),
        rcm_inside_tool=bool(along_min > 0.0 and along_max < 1.0),
        errors_ok=bool(ss_ee.max() <= config.ee_tolerance and ss_rcm.max() <= config.rcm_tolerance),
    )


# --------------------------------------------------------------------------- run
def run(
    config: RamisConfig,
    out_dir: Path | None,
    *,
    progress: Callable[[float], None] | None = None,
) -> ScenarioResult:
    """Run every configured controller on the task; write plots and CSV into ``out_dir``.

    Returns
    -------
    ScenarioResult
        ``metrics``: the :class:`~hocil.report.RamisReport` (``task``,
        ``duration_s``, ``dt_s``, ``rcm_m``, the initial configuration and,
        per controller (``controllers.<name>``), the
        :class:`~hocil.report.RamisControllerReport` of
        :func:`controller_report` with ``solve_time_ratio`` (median solver
        time over the reference's, when it ran) and ``passed``). ``ok`` is
        False when a judged controller misses an error bound or any
        controller leaves its limits, loses the RCM off the shaft or touches
        the table or the patient.
    """
    env = setup(config)
    logs: list[RamisLog] = []
    n = len(config.controllers)
    for i, name in enumerate(config.controllers):
        logs.append(
            simulate(
                make_controller(name, config, env),
                env.builder_for(name),
                env.trajectory,
                env.q0,
                config.dt,
                robot=env.robot,
                collision_every=config.collision_every,
                progress=part_progress(progress, i, n),
            )
        )
    if progress is not None:
        progress(1.0)
    per = {
        entry.controller: controller_report(
            entry, config, env.robot.velocity, (env.robot.lower, env.robot.upper)
        )
        for entry in logs
    }
    ok = _judge(per, config)
    report = RamisReport(
        task=config.task,
        duration_s=config.duration,
        dt_s=config.dt,
        rcm_m=list(config.rcm),
        settle_time_s=config.settle_time,
        ee_tolerance_m=config.ee_tolerance,
        rcm_tolerance_m=config.rcm_tolerance,
        judged=list(config.judged),
        q0_rad=env.q0.tolist(),
        controllers=per,
    )
    files: list[Path] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        for entry in logs:
            files.append(write_csv(entry, out_dir / f"ramis_{entry.controller}.csv"))
        if config.plot:
            files.extend(plot_ramis(logs, config, env, out_dir))
    return ScenarioResult(
        name=f"ramis_{config.task}",
        metrics=report.to_dict(),
        summary=_summary(config, per),
        ok=ok,
        files=files,
        report=report,
    )


def _judge(per: Mapping[str, RamisControllerReport], config: RamisConfig) -> bool:
    """Set each report's ``solve_time_ratio`` and ``passed``; whether all passed."""
    if "reference" in per:
        ref_time = per["reference"].solve_time_median_us
        for figures in per.values():
            figures.solve_time_ratio = (
                figures.solve_time_median_us / ref_time if ref_time > 0 else math.nan
            )
    ok = True
    for name, f in per.items():
        safe = f.limits_ok and f.rcm_inside_tool and f.scene_collision_samples == 0
        f.passed = bool(safe and (f.errors_ok or name not in config.judged))
        ok = ok and f.passed
    return ok


def _summary(config: RamisConfig, per: Mapping[str, RamisControllerReport]) -> list[str]:
    lines = [
        f"RAMIS {config.task}: {config.duration:g} s at {1e3 * config.dt:g} ms; steady state "
        f"t >= {config.settle_time:g} s, bounds E_end <= {1e3 * config.ee_tolerance:g} mm, "
        f"|E_rcm| <= {1e3 * config.rcm_tolerance:g} mm (judged: {', '.join(config.judged)})",
        f"{'controller':<13} {'E_end max':>10} {'E_rcm max':>10} {'mu mean':>8} "
        f"{'t_conv':>7} {'solve us':>9} {'ratio':>6}  result",
    ]
    for name, f in per.items():
        ratio = math.nan if f.solve_time_ratio is None else f.solve_time_ratio
        conv = math.nan if f.convergence_time_s is None else f.convergence_time_s
        verdict = "ok" if f.passed else "FAIL"
        if f.passed and not f.errors_ok:
            verdict = "ok (not judged; errors above the bounds)"
        lines.append(
            f"{name:<13} {1e3 * f.ee_error_steady_max_m:>8.4f}mm "
            f"{1e3 * f.rcm_error_steady_max_m:>8.4f}mm "
            f"{f.mu_mean:>8.4f} {conv:>6.3f}s "
            f"{f.solve_time_median_us:>9.1f} {ratio:>6.2f}  {verdict}"
        )
        if not f.limits_ok:
            lines.append(f"  {name}: joint limits violated")
        if f.scene_collision_samples:
            lines.append(f"  {name}: scene contact {f.first_collision}")
        if not f.rcm_inside_tool:
            lines.append(f"  {name}: the RCM left the shaft")
    return lines


def write_csv(entry: RamisLog, path: Path) -> Path:
    """One row per period: t, errors, mu, tip, target, q, q_dot, solver figures."""
    m = entry.q.shape[1]
    header = ["t", "ee_error_m", "rcm_error_m", "mu", "rcm_along"]
    header += [f"tip_{a}" for a in "xyz"] + [f"target_{a}" for a in "xyz"]
    header += [f"q{i + 1}" for i in range(m)] + [f"qd{i + 1}" for i in range(m)]
    header += ["solve_time_s", "residual", "iterations", "status"]
    with atomic_open(path) as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for k in range(entry.t.shape[0]):
            row: list[Any] = [f"{entry.t[k]:.6f}"]
            row += [f"{v:.9g}" for v in (entry.ee_error[k], entry.rcm_error[k], entry.mu[k])]
            row.append(f"{entry.along[k]:.6f}")
            row += [f"{v:.9g}" for v in (*entry.tip[k], *entry.target[k])]
            row += [f"{v:.9g}" for v in (*entry.q[k], *entry.q_dot[k])]
            row += [f"{entry.solve_time[k]:.3e}", f"{entry.residual[k]:.3e}"]
            row += [int(entry.iterations[k]), entry.status[k]]
            writer.writerow(row)
    return path


def plot_ramis(
    logs: Sequence[RamisLog], config: RamisConfig, env: RamisSetup, out_dir: Path
) -> list[Path]:
    """``ramis_errors.png`` (E_end, ||E_rcm||, mu vs time) and ``ramis_path.png`` (3-D tip path)."""
    # A bare Figure renders with Agg and never touches pyplot's global state.
    from matplotlib.figure import Figure

    # Fixed margins: the constrained layout's text measurements took half the
    # plotting time (seconds) on the project's machines.
    fig = Figure(figsize=(10, 9))
    fig.subplots_adjust(left=0.08, right=0.98, top=0.96, bottom=0.06, hspace=0.25)
    axes = fig.subplots(3, 1, sharex=True)
    # About 2000 points a line is plenty at this size and keeps drawing fast.
    every = max(1, logs[0].t.shape[0] // 2000)
    floor = 1e-6  # mm; a run on the path starts at exactly zero error
    for entry in logs:
        t = entry.t[::every]
        ee = np.maximum(1e3 * entry.ee_error[::every], floor)
        rcm = np.maximum(1e3 * entry.rcm_error[::every], floor)
        axes[0].semilogy(t, ee, lw=1, label=entry.controller)
        axes[1].semilogy(t, rcm, lw=1, label=entry.controller)
        axes[2].plot(t, entry.mu[::every], lw=1, label=entry.controller)
    axes[0].axhline(1e3 * config.ee_tolerance, color="k", ls=":", lw=1)
    axes[1].axhline(1e3 * config.rcm_tolerance, color="k", ls=":", lw=1)
    axes[0].set(ylabel="E_end [mm]", title=f"(a) tool-tip error, {config.task} task")
    axes[1].set(ylabel="||E_rcm|| [mm]", title="(b) RCM error")
    axes[2].set(xlabel="t [s]", ylabel="mu [m^3]", title="(c) manipulability")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    errors_png = out_dir / "ramis_errors.png"
    fig.savefig(errors_png, dpi=110)

    fig = Figure(figsize=(8, 7))
    fig.subplots_adjust(left=0.02, right=0.98, top=0.95, bottom=0.02)
    ax3 = fig.add_subplot(1, 1, 1, projection="3d")
    ref = logs[0].target[::every]
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k-", lw=2, label="desired")
    for entry in logs:
        tip = entry.tip[::every]
        ax3.plot(tip[:, 0], tip[:, 1], tip[:, 2], lw=1, ls="--", label=entry.controller)
    rcm = env.robot.rcm_point
    ax3.scatter([rcm[0]], [rcm[1]], [rcm[2]], color="r", s=30, label="RCM")
    first = logs[0]
    for k in np.linspace(0, first.t.shape[0] - 1, 8).astype(int):
        base, tip = env.robot.tool_points(first.q[k])
        ax3.plot([base[0], tip[0]], [base[1], tip[1]], [base[2], tip[2]], color="0.5", lw=0.8)
    ax3.set(
        xlabel="x [m]",
        ylabel="y [m]",
        zlabel="z [m]",
        title=f"tool-tip path ({config.task}); shafts of {first.controller}",
    )
    ax3.set_aspect("equal")
    ax3.legend(fontsize=8)
    path_png = out_dir / "ramis_path.png"
    fig.savefig(path_png, dpi=110)
    return [errors_png, path_png]
