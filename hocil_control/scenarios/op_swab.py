"""OP-swab sampling on an oral-cavity phantom (thesis Sec. 2.1.5, Fig. 2.12).

The 9-DOF RFC robot (:mod:`hocil_control.robots.rfc_swab`) moves the swab tip
along a piecewise straight line, palate -> left tonsil -> right tonsil, each
segment on a minimum-jerk time law, while its rod (link L_{n-1}) keeps
passing through the oral cavity centre (OCC). Each listed controller runs the
same kinematic simulation through the one control loop
(:func:`hocil_control.loop.run_loop`): every period it solves the OP-swab QP
of Eqs. (2.19)–(2.23) (:mod:`hocil_control.multitask.op_swab`) with a
registered solver (:data:`hocil_control.solvers.SOLVERS`: ``reference``,
``vpznn``, ``gradient_rnn``, ``vprnn``, ``tnn``), and the joints (and the MPA
pressure) move with the commanded velocities for one period.

Phantom (a 1:1 adult oral cavity; our dimensions, the thesis gives none)
------------------------------------------------------------------------
The head frame has its origin at the OCC point, the centre of the mouth
opening between the incisors, with ``depth`` along the insertion direction
(world ``+x``: the patient faces the robot), ``up`` along world ``+z`` and
``left`` the patient's left (world ``-y``). Defaults:

================  ===========================  ==================================
mouth opening     50 mm wide, 40 mm high       a comfortable adult opening
                                               (maximal inter-incisal opening is
                                               40–60 mm)
palate target     depth 85, left 0, up 8 mm    the soft palate / uvula region
left tonsil       depth 92, left 17, up -4 mm  palatine tonsils ~35 mm apart,
right tonsil      depth 92, left -17, up -4    just behind the palatoglossal arch
OCC point         world (0.52, 0.11, 0.80) m   in front of the UR5, in reach
================  ===========================  ==================================

Scenario file (``worlds/scenarios/op_swab.yaml``): every key of the
``scenario:`` mapping is optional except ``type: op_swab``; see
:class:`OpSwabConfig` for the defaults and units (SI: m, s; pressure kPa).

Acceptance (``ScenarioResult.ok``)
----------------------------------
For each controller in ``accept`` (default ``vpznn``, ``reference`` and ``tnn``):
steady-state tip error (``t >= settle_time``) at most ``ee_error_bound``
(0.2 mm, the control precision of Table 2.1), steady-state ``||E_occ||`` at
most ``occ_error_bound`` (0.5 mm). For every controller: joint positions
inside their limits and velocities inside their bounds at every period, and
no self-collision on the sampled configurations. The gradient RNN is the
thesis' baseline (Fig. 2.12d) and is reported, not accepted, by default.

Force sensing
-------------
The simulation is kinematic: the swab touches nothing, so no contact force
is simulated. What the run does record is the strain gauge's no-load
voltage ``U_{F=0}(P)`` along the motion (Sec. 2.1.3) and the force that a
reading *without* the pressure compensation would report,
``F(U_{F=0}(P(t)) - U_{F=0}(P(0))) - F(0)`` (Eq. 2.7): the part of the
signal the compensation removes.
"""

from __future__ import annotations

import csv
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import ModelParameterError, ScenarioSetupError
from hocil.fields import FieldReader, plain
from hocil.io import atomic_open
from hocil.report import OpSwabControllerReport, OpSwabReport
from hocil.trajectory import minimum_jerk
from hocil_control.executors import JointIntegrator
from hocil_control.loop import Recorder, run_loop
from hocil_control.multitask import mpa as mpa_module
from hocil_control.multitask.controller import ControlStep, QPController, TipReference
from hocil_control.multitask.op_swab import (
    N_JOINTS,
    OpSwabGains,
    OpSwabProblem,
    OpSwabQPBuilder,
    OpSwabWeights,
    SwabKinematics,
    solve_configuration,
)
from hocil_control.robots.rfc_swab import JOINT_NAMES
from hocil_control.scenarios.base import (
    MAX_DURATION,
    MAX_GAIN,
    MAX_LENGTH,
    MAX_NETWORK_GAIN,
    ScenarioResult,
    bounded,
    check_network_steps,
    check_periods,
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

logger = logging.getLogger(__name__)

#: The ``type:`` value of this scenario.
TYPE = "op_swab"
#: Controllers the scenario can compare: every registered solver on the OP-swab QP.
CONTROLLERS = SOLVERS.names()
#: Solvers with a section of configuration fields in the file.
SOLVER_SECTIONS = tuple(name for name, e in SOLVERS.items() if e.config_class is not None)

#: Keys of the ``scenario:`` mapping (besides ``type``).
KEYS = (
    "controllers",
    "accept",
    "dt",
    "eps0",
    "eps1",
    "eps2",
    "k1",
    "k2",
    "mu",
    "sigma",
    "joint_weights",
    *SOLVER_SECTIONS,
    "settle_network",
    "network_time",
    "phantom",
    "segment_durations",
    "hold_start",
    "hold_end",
    "initial_offset",
    "initial_pressure",
    "settle_time",
    "convergence_tolerance",
    "ee_error_bound",
    "occ_error_bound",
    "collision_check_every",
    "plots",
)
PHANTOM_KEYS = ("occ_point", "mouth_width", "mouth_height", "palate", "left_tonsil", "right_tonsil")

#: World directions of the head frame's (depth, left, up) axes.
HEAD_AXES = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Phantom:
    """The oral-cavity phantom, in metres (module docstring for the choices).

    Attributes
    ----------
    occ_point : ndarray, shape (3,)
        OCC point ``l_occ`` (centre of the mouth opening), world frame.
    mouth_width, mouth_height : float
        Mouth opening (an ellipse in the plane through ``occ_point``
        perpendicular to the insertion direction).
    palate, left_tonsil, right_tonsil : ndarray, shape (3,)
        Targets as ``(depth, left, up)`` in the head frame.
    """

    occ_point: np.ndarray = field(default_factory=lambda: np.array([0.52, 0.11, 0.80]))
    mouth_width: float = 0.050
    mouth_height: float = 0.040
    palate: np.ndarray = field(default_factory=lambda: np.array([0.085, 0.0, 0.008]))
    left_tonsil: np.ndarray = field(default_factory=lambda: np.array([0.092, 0.017, -0.004]))
    right_tonsil: np.ndarray = field(default_factory=lambda: np.array([0.092, -0.017, -0.004]))

    def to_world(self, head: np.ndarray) -> np.ndarray:
        """World position of a ``(depth, left, up)`` head-frame point, m."""
        return self.occ_point + np.asarray(head, dtype=float) @ HEAD_AXES

    def waypoints(self) -> np.ndarray:
        """Palate, left tonsil, right tonsil in the world frame, shape (3, 3), m."""
        return np.array(
            [self.to_world(p) for p in (self.palate, self.left_tonsil, self.right_tonsil)]
        )

    def mouth_ratio(self, a: np.ndarray, b: np.ndarray, rod_radius: float) -> float:
        """Where the rod's axis crosses the mouth plane, relative to the opening.

        Returns ``(u / A)^2 + (w / B)^2`` for the crossing's offset ``(u, w)``
        (left, up) from the OCC point and the semi-axes ``A``, ``B`` of the
        opening shrunk by the rod radius: below 1, the rod clears the lips.
        """
        normal = HEAD_AXES[0]
        direction = b - a
        along = float((self.occ_point - a) @ normal / (direction @ normal))
        offset = a + along * direction - self.occ_point
        u, w = float(offset @ HEAD_AXES[1]), float(offset @ HEAD_AXES[2])
        half_a = 0.5 * self.mouth_width - rod_radius
        half_b = 0.5 * self.mouth_height - rod_radius
        return (u / half_a) ** 2 + (w / half_b) ** 2


@dataclass
class OpSwabConfig:
    """Validated ``scenario:`` section of an ``op_swab`` file.

    Attributes
    ----------
    controllers : tuple of str
        Controllers to run: registered solvers (``vpznn``, ``gradient_rnn``,
        ``reference``, ``vprnn``, ``tnn``). The first one is drawn in the
        joint panels of the figure.
    accept : tuple of str
        Controllers whose errors must meet the bounds (default ``vpznn``,
        ``reference`` and ``tnn``; only those that are also run count).
    dt : float
        Control period, s (0.002).
    eps0, eps1, eps2 : float
        Weights of Eq. (2.22) (thesis: 0.1, 10, 10).
    k1, k2 : float
        Feedback gains of Eqs. (2.20)–(2.21), 1/s (thesis: 10, 10).
    mu : float
        VP-ZNN gain of Eq. (2.28) (thesis: 0.01).
    sigma : float
        Limit gain of Eq. (2.11), 1/s (not in the thesis; 10).
    joint_weights : tuple of float or None
        Diagonal of ``W`` (None: identity, the thesis).
    solvers : dict
        Per solver name (``vpznn``, ``gradient_rnn``, ``vprnn``, ``tnn``),
        extra fields of its config class (``VPZNNConfig``,
        ``GradientRNNConfig`` of :mod:`hocil_control.multitask.neural`,
        ``TNNConfig``); e.g. ``vpznn: {dt: 0.0005}`` halves the network step
        (1 ms by default, two steps per 2 ms period) and the VP-ZNN's
        tracking error with it.
    settle_network : bool
        Let each network settle on the first period's system before the
        robot moves (True; see :func:`solver_options`).
    network_time : float or None
        Network seconds per control period (None: the control period).
    phantom : Phantom
        Oral cavity geometry.
    segment_durations : tuple of float
        Durations of palate -> left tonsil and left -> right tonsil, s (3, 3).
    hold_start, hold_end : float
        Time at the palate before the motion and at the right tonsil after
        it, s (1.0, 0.5).
    initial_offset : ndarray, shape (3,)
        The robot starts with its tip this far from the palate target (world
        frame, m; default 3 mm below it) and the OCC constraint satisfied, so
        the first second shows the convergence of Fig. 2.12d.
    initial_pressure : float
        MPA pressure of the IK seed, kPa (30).
    settle_time : float
        Steady state starts here, s (default: ``hold_start``).
    convergence_tolerance : float
        Tip error defining "converged" for the convergence time, m (2e-5,
        the 0.02 mm of Fig. 2.12d).
    ee_error_bound, occ_error_bound : float
        Acceptance bounds on the steady-state errors, m (2e-4, 5e-4).
    collision_check_every : int
        Check self-collision every this many periods (50).
    plots : bool
        Write the PNG figures (True).
    """

    controllers: tuple[str, ...] = ("vpznn", "gradient_rnn", "reference", "tnn")
    accept: tuple[str, ...] = ("vpznn", "reference", "tnn")
    dt: float = 0.002
    eps0: float = 0.1
    eps1: float = 10.0
    eps2: float = 10.0
    k1: float = 10.0
    k2: float = 10.0
    mu: float = 0.01
    sigma: float = 10.0
    joint_weights: tuple[float, ...] | None = None
    solvers: dict[str, dict[str, Any]] = field(default_factory=dict)
    settle_network: bool = True
    network_time: float | None = None
    phantom: Phantom = field(default_factory=Phantom)
    segment_durations: tuple[float, ...] = (3.0, 3.0)
    hold_start: float = 1.0
    hold_end: float = 0.5
    initial_offset: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -0.003]))
    initial_pressure: float = 30.0
    settle_time: float | None = None
    convergence_tolerance: float = 2e-5
    ee_error_bound: float = 2e-4
    occ_error_bound: float = 5e-4
    collision_check_every: int = 50
    plots: bool = True

    @property
    def steady_state_start(self) -> float:
        """Start of the steady state, s."""
        return self.hold_start if self.settle_time is None else self.settle_time

    @property
    def duration(self) -> float:
        """Total simulated time, s."""
        return self.hold_start + float(sum(self.segment_durations)) + self.hold_end

    def weights(self) -> OpSwabWeights:
        """The weights of Eq. (2.22)."""
        return OpSwabWeights(self.eps0, self.eps1, self.eps2, self.joint_weights)

    def gains(self) -> OpSwabGains:
        """The gains of Eqs. (2.11), (2.20), (2.21)."""
        return OpSwabGains(self.k1, self.k2, self.sigma)

    def solver_options(self, kind: str) -> dict[str, Any]:
        """Config fields of solver ``kind``: defaults (the VP-ZNN's ``mu``), then the file's."""
        defaults = {"vpznn": {**VPZNN_DEFAULTS, "mu": self.mu}}.get(kind, {})
        return {**defaults, **self.solvers.get(kind, {})}


#: Scenario defaults of the VP-ZNN that differ from the solver's own. The
#: solver's proximal weight 0.03 (relative to mean |diag W|) makes the
#: proximal point lag on this W: the online disagreement with daqp was
#: 4.8e-5 rad/s, against 5.6e-8 at 1e-3, 4.3e-8 at 1e-4 and 3.1e-9 at 1e-6
#: (150 periods of the palate segment, mu = 0.01, 10 ms network step); 1e-4
#: is the RAMIS scenario's value too (hocil_control.scenarios.ramis).
VPZNN_DEFAULTS: dict[str, Any] = {"proximal": 1e-4}


# ----------------------------------------------------------------------- parsing
def _phantom(rd: FieldReader, section: Mapping[str, Any], path: str) -> Phantom:
    ph = Phantom()
    if "occ_point" in section:
        ph.occ_point = position(rd, section["occ_point"], f"{path}.occ_point")
    for key in ("mouth_width", "mouth_height"):
        if key in section:
            setattr(ph, key, length(rd, section[key], f"{path}.{key}"))
    for key in ("palate", "left_tonsil", "right_tonsil"):
        if key in section:
            point = position(rd, section[key], f"{path}.{key}", MAX_LENGTH)
            if point[0] <= 0.0:
                raise rd.fail(
                    f"{path}.{key}[0]",
                    f"depth must be positive (inside the mouth), got {float(point[0]):g}",
                )
            setattr(ph, key, point)
    return ph


def _bounded_vector(rd: FieldReader, value: Any, path: str, n: int, high: float) -> list[float]:
    """``n`` numbers, each in ``(0, high]``."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise rd.fail(path, f"expected a list of {n} numbers, got {plain(value)}")
    return [bounded(rd, v, f"{path}[{i}]", high) for i, v in enumerate(value)]


def parse(rd: FieldReader, section: Mapping[str, Any], path: str, folder: Path) -> OpSwabConfig:
    """Validate the ``scenario:`` mapping of an ``op_swab`` file (``type`` already removed).

    Bounds (:mod:`hocil_control.scenarios.base`): ``dt`` in [1e-6, 1] s;
    ``eps0``, ``eps1``, ``eps2``, ``k1``, ``k2``, ``sigma`` and
    ``joint_weights`` in (0, 1e9]; ``mu`` in (0, 1e6]; ``initial_pressure``
    in the MPA's [5, 120] kPa; ``convergence_tolerance``, ``ee_error_bound``,
    ``occ_error_bound``, ``phantom.mouth_width`` and ``mouth_height`` in
    (0, 1] m; ``hold_start``, ``hold_end`` and ``settle_time`` in [0, 1e4] s,
    ``segment_durations`` in (0, 1e4] s; ``network_time`` in [1e-6, 1] s;
    ``phantom.occ_point`` within 10 m, the head-frame targets and
    ``initial_offset`` within 1 m; ``collision_check_every`` in [1, 1e7]; at
    most 1e6 control periods per run and 1e4 network steps per period; the
    solver sections by :data:`~hocil_control.scenarios.base.SOLVER_FIELD_BOUNDS`.
    An optional section given as ``null`` is absent; of another type, an error.

    Parameters
    ----------
    rd : FieldReader
        Strict field reader of the file (errors name the file and the field).
    section : mapping
        The mapping without ``type``.
    path : str
        Field path prefix (``"scenario"``).
    folder : Path
        Folder of the file (unused: the scenario reads no other files).

    Raises
    ------
    WorldFileError
        Naming the offending field: an unknown key, a wrong type, a number
        out of its range, an unknown controller.
    """
    del folder
    s = rd.mapping(section, path, KEYS)
    cfg = OpSwabConfig()

    def at(key: str) -> str:
        return f"{path}.{key}" if path else key

    if "controllers" in s:
        cfg.controllers = controller_names(rd, s["controllers"], at("controllers"), CONTROLLERS)
    if "accept" in s:
        value = s["accept"]
        cfg.accept = () if value == [] else controller_names(rd, value, at("accept"), CONTROLLERS)
    if "dt" in s:
        cfg.dt = period(rd, s["dt"], at("dt"))
    for key in ("eps0", "eps1", "eps2", "k1", "k2", "sigma"):
        if key in s:
            setattr(cfg, key, gain(rd, s[key], at(key)))
    if "mu" in s:
        cfg.mu = gain(rd, s["mu"], at("mu"), high=MAX_NETWORK_GAIN)
    if "initial_pressure" in s:
        mpa = mpa_module.MPAParameters()
        cfg.initial_pressure = rd.number(
            s["initial_pressure"],
            at("initial_pressure"),
            low=mpa.pressure_min,
            high=mpa.pressure_max,
        )
    for key in ("convergence_tolerance", "ee_error_bound", "occ_error_bound"):
        if key in s:
            setattr(cfg, key, length(rd, s[key], at(key)))
    for key in ("hold_start", "hold_end", "settle_time"):
        if key in s:
            setattr(cfg, key, duration(rd, s[key], at(key), zero=True))
    if "joint_weights" in s:
        weights = _bounded_vector(rd, s["joint_weights"], at("joint_weights"), N_JOINTS, MAX_GAIN)
        cfg.joint_weights = tuple(weights)
    for kind in SOLVER_SECTIONS:
        if s.get(kind) is not None:
            defaults = {"vpznn": {"mu": cfg.mu}}.get(kind)
            cfg.solvers[kind] = solver_section(rd, s[kind], at(kind), kind, defaults)
    cfg.phantom = _phantom(rd, rd.section(s, "phantom", path, PHANTOM_KEYS), at("phantom"))
    if "segment_durations" in s:
        value = s["segment_durations"]
        cfg.segment_durations = tuple(
            _bounded_vector(rd, value, at("segment_durations"), 2, MAX_DURATION)
        )
    if "initial_offset" in s:
        cfg.initial_offset = position(rd, s["initial_offset"], at("initial_offset"), MAX_LENGTH)
    if "collision_check_every" in s:
        cfg.collision_check_every = count(
            rd, s["collision_check_every"], at("collision_check_every")
        )
    if "plots" in s:
        cfg.plots = rd.boolean(s["plots"], at("plots"))
    if "settle_network" in s:
        cfg.settle_network = rd.boolean(s["settle_network"], at("settle_network"))
    if s.get("network_time") is not None:
        cfg.network_time = period(rd, s["network_time"], at("network_time"))
    if cfg.steady_state_start >= cfg.duration:
        raise rd.fail(
            at("settle_time"),
            f"steady state starts at {cfg.steady_state_start:g} s, "
            f"after the run ends ({cfg.duration:g} s)",
        )
    if cfg.sigma * cfg.dt > 1.0:
        raise rd.fail(at("sigma"), f"sigma * dt must be <= 1 (got {cfg.sigma:g} * {cfg.dt:g})")
    check_periods(rd, at("dt"), cfg.duration, cfg.dt)
    network_time = cfg.network_time if cfg.network_time is not None else cfg.dt
    check_network_steps(rd, path, network_time, cfg.solvers)
    return cfg


# -------------------------------------------------------------------- trajectory
@dataclass
class PiecewiseMinimumJerk:
    """Straight segments between waypoints, each on a minimum-jerk time law.

    ``l_d(t) = p_k + (p_{k+1} - p_k) s(tau)``, ``tau = (t - t_k) / T_k``,
    ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``: zero velocity and acceleration at
    every waypoint, so the path has corners but the reference is C^2.

    Attributes
    ----------
    waypoints : ndarray, shape (K, 3)
        Points, m.
    durations : ndarray, shape (K - 1,)
        Segment durations, s.
    hold_start : float
        Time at the first waypoint before the first segment, s.
    """

    waypoints: np.ndarray
    durations: np.ndarray
    hold_start: float = 0.0

    def __post_init__(self) -> None:
        self.waypoints = np.asarray(self.waypoints, dtype=float)
        self.durations = np.asarray(self.durations, dtype=float)
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 3:
            raise ModelParameterError(
                f"waypoints must have shape (K, 3), got {self.waypoints.shape}"
            )
        if self.durations.shape != (self.waypoints.shape[0] - 1,):
            raise ModelParameterError(
                f"durations must have {self.waypoints.shape[0] - 1} entries, "
                f"got {self.durations.shape}"
            )
        if not np.all(self.durations > 0):
            raise ModelParameterError(f"durations must be positive, got {self.durations}")
        self._starts = self.hold_start + np.concatenate([[0.0], np.cumsum(self.durations)[:-1]])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) at time ``t`` (s), shape (3,) each."""
        k = int(np.searchsorted(self._starts, t, side="right")) - 1
        if k < 0:
            return self.waypoints[0].copy(), np.zeros(3)
        T = float(self.durations[k])
        tau = (t - self._starts[k]) / T
        if tau >= 1.0:
            if k == len(self.durations) - 1:
                return self.waypoints[-1].copy(), np.zeros(3)
            tau = 1.0
        delta = self.waypoints[k + 1] - self.waypoints[k]
        s, ds, _ = minimum_jerk(tau)
        return self.waypoints[k] + s * delta, ds / T * delta


# --------------------------------------------------------------------- simulation
@dataclass
class RunLog:
    """Time series of one controller's run (K periods).

    Attributes
    ----------
    controller : str
        Controller name.
    t : ndarray, shape (K,)
        Period start times, s.
    q, q_dot : ndarray, shape (K, 9)
        Configuration and command (rad, m, kPa; per second).
    lower, upper : ndarray, shape (K, 9)
        Merged velocity bounds of Eq. (2.12).
    tip, target : ndarray, shape (K, 3)
        Actual and desired tip positions, m.
    occ_error : ndarray, shape (K,)
        ``||E_occ||``, m.
    along : ndarray, shape (K,)
        Position of the OCC point along the rod (0 at the servo, 1 at the MPA base).
    mouth_ratio : ndarray, shape (K,)
        :meth:`Phantom.mouth_ratio` (below 1: the rod clears the lips).
    solve_time_s, residual : ndarray, shape (K,)
        Solver wall time (NaN for a settling period) and residual per period.
    iterations : ndarray, shape (K,)
        Solver iterations or network steps.
    fallbacks : int
        Periods where Eq. (2.23) was infeasible (reference solver only).
    bound_excess : ndarray, shape (K,)
        How far the raw solver output left the box before clipping.
    collisions : list of tuple
        ``(t, pair)`` of every self-collision found on the checked periods.
    wall_time_s : float
        Wall time of the whole run, s.
    settle_time_s, settle_iterations : float, int
        Wall time and network steps of the network's settling (0 without).
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    tip: np.ndarray
    target: np.ndarray
    occ_error: np.ndarray
    along: np.ndarray
    mouth_ratio: np.ndarray
    solve_time_s: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    fallbacks: int
    bound_excess: np.ndarray
    collisions: list[tuple[float, tuple[str, str]]]
    wall_time_s: float
    settle_time_s: float = 0.0
    settle_iterations: int = 0

    @property
    def ee_error(self) -> np.ndarray:
        """``||l_n - l_nd||`` per period, m."""
        return np.linalg.norm(self.tip - self.target, axis=1)


@dataclass
class Setup:
    """Everything the runs share: kinematics, builder, reference and start.

    Attributes
    ----------
    kinematics : SwabKinematics
    builder : OpSwabQPBuilder
    trajectory : PiecewiseMinimumJerk
    q0 : ndarray, shape (9,)
        Start configuration.
    """

    kinematics: SwabKinematics
    builder: OpSwabQPBuilder
    trajectory: PiecewiseMinimumJerk
    q0: np.ndarray


#: Iterations of the placement IK; a reachable target takes 30-40 from the nominal pose.
_IK_ITERATIONS = 400


def setup(config: OpSwabConfig) -> Setup:
    """Build the robot, the reference and the start configuration.

    Raises
    ------
    ScenarioSetupError
        If a target (or the start) cannot be reached with the rod through the
        OCC point (naming the target).
    """
    kinematics = SwabKinematics(config.phantom.occ_point)
    builder = OpSwabQPBuilder(kinematics, config.weights(), config.gains())
    waypoints = config.phantom.waypoints()
    seed = np.append(kinematics.robot.nominal, config.initial_pressure)
    names = ("palate", "left_tonsil", "right_tonsil")
    q = seed
    for name, point in zip(names, waypoints, strict=True):
        solved = solve_configuration(
            kinematics, point, q, weights=config.weights(), max_iterations=_IK_ITERATIONS
        )
        if solved.tip_error > 1e-6 or solved.occ_error > 1e-6:
            raise ScenarioSetupError(
                f"phantom.{name} at {np.round(point, 4).tolist()} m is out of reach with the rod "
                f"through the OCC point (tip error {solved.tip_error:.2e} m, "
                f"OCC error {solved.occ_error:.2e} m)"
            )
        q = solved.q
    start = solve_configuration(
        kinematics,
        waypoints[0] + config.initial_offset,
        seed,
        weights=config.weights(),
        max_iterations=_IK_ITERATIONS,
    )
    if start.tip_error > 1e-6 or start.occ_error > 1e-6:
        raise ScenarioSetupError(
            f"initial_offset {config.initial_offset.tolist()} m puts the start out of reach "
            f"(tip error {start.tip_error:.2e} m)"
        )
    trajectory = PiecewiseMinimumJerk(
        waypoints, np.array(config.segment_durations), config.hold_start
    )
    return Setup(kinematics, builder, trajectory, start.q)


def solver_options(config: OpSwabConfig) -> SolverOptions:
    """The solvers' options: the period, the file's fields, the settling and network time.

    Before the first period a network may first *settle*: it solves that
    period's problem statically, from rest, while the robot waits, as the
    TNN always does. This matters for the VP-ZNN with the thesis'
    ``mu = 0.01``: its gain ``mu exp(t)`` is below 1/s for the first 4.6 s
    of network time, so a network started together with the robot leaves
    the robot standing for seconds (measured: the 3 mm initial error is
    still 2.9 mm at t = 1 s); settled, its clock has passed that phase and
    it tracks the moving solution with the feed-forward of Eq. (2.29). The
    reference solver computes its residual every period.
    """
    return SolverOptions(
        period=config.dt,
        config={name: config.solver_options(name) for name in SOLVER_SECTIONS},
        diagnostics=True,
        network_time=config.network_time,
        settle=config.settle_network,
    )


def make_controller(config: OpSwabConfig, env: Setup, kind: str) -> QPController[OpSwabProblem]:
    """The controller of solver ``kind`` on the OP-swab QP."""
    return QPController(env.builder, make_solver(kind, solver_options(config)), name=kind)


def simulate(
    config: OpSwabConfig,
    env: Setup,
    kind: str,
    *,
    q0: np.ndarray | None = None,
    duration: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunLog:
    """Kinematic simulation of one controller.

    Parameters
    ----------
    config : OpSwabConfig
    env : Setup
        Shared robot, builder and reference.
    kind : str
        Controller name (a registered solver).
    q0 : ndarray, shape (9,), optional
        Start configuration (default ``env.q0``).
    duration : float, optional
        Simulated time, s (default ``config.duration``).
    progress : callable, optional
        Called with the fraction done, in [0, 1].

    Raises
    ------
    ControlError
        A solver fault (a network that left the finite numbers).
    """
    controller = make_controller(config, env, kind)
    dt = config.dt
    steps = round((config.duration if duration is None else duration) / dt)
    t = np.arange(steps) * dt
    start = time.perf_counter()
    references = [TipReference(*env.trajectory(tk)) for tk in t]
    record = _Record(steps, config, env, references)
    executor = JointIntegrator(env.q0 if q0 is None else np.asarray(q0, dtype=float))
    outcome = run_loop(controller, executor, t, dt, lambda k, tk: references[k], record, progress)
    outcome.raise_fault()
    if progress is not None:
        progress(1.0)
    return RunLog(
        controller=kind,
        t=t,
        **record.log.trimmed(steps),
        fallbacks=record.fallbacks,
        collisions=record.collisions,
        wall_time_s=time.perf_counter() - start,
        settle_time_s=record.settle_time_s,
        settle_iterations=record.settle_iterations,
    )


class _Record:
    """The per-period figures of an OP-swab run (the ``record`` of :func:`run_loop`)."""

    def __init__(
        self, steps: int, config: OpSwabConfig, env: Setup, references: Sequence[TipReference]
    ) -> None:
        n = N_JOINTS
        self.log = Recorder(
            steps,
            {
                "q": (n,), "q_dot": (n,), "lower": (n,), "upper": (n,), "tip": (3,),
                "target": (3,), "occ_error": (), "along": (), "mouth_ratio": (),
                "solve_time_s": (), "residual": (), "iterations": (), "bound_excess": (),
            },
            {"iterations": int},
        )  # fmt: skip
        self.config, self.references = config, references
        self.robot = env.kinematics.robot
        self.fallbacks = self.settle_iterations = 0
        self.settle_time_s = 0.0
        self.collisions: list[tuple[float, tuple[str, str]]] = []

    def __call__(self, k: int, t: float, q: np.ndarray, result: ControlStep[OpSwabProblem]) -> None:
        state, log, config = result.problem.state, self.log, self.config
        log["q"][k] = q
        log["q_dot"][k] = result.q_dot
        log["lower"][k] = result.problem.bounds.lower
        log["upper"][k] = result.problem.bounds.upper
        log["tip"][k] = state.tip
        log["target"][k] = self.references[k].position
        log["occ_error"][k] = state.occ.distance
        log["along"][k] = state.occ.along
        rod_radius = self.robot.params.rod_radius
        log["mouth_ratio"][k] = config.phantom.mouth_ratio(state.occ.a, state.occ.b, rod_radius)
        # The settling is not a control period's cost; it is reported apart.
        log["solve_time_s"][k] = np.nan if result.settled else result.solve_time_s
        if result.settled:
            self.settle_time_s, self.settle_iterations = result.solve_time_s, result.iterations
        log["residual"][k] = result.residual
        log["iterations"][k] = result.iterations
        log["bound_excess"][k] = result.projection
        self.fallbacks += int(result.soft)
        if k % config.collision_check_every == 0:
            self.collisions.extend((float(t), pair) for pair in self.robot.self_collisions(q[:8]))


def convergence_time(
    t: np.ndarray, error: np.ndarray, tolerance: float, until: float
) -> float | None:
    """First time after which ``error`` stays below ``tolerance`` up to ``until``, s.

    None if it never does.
    """
    window = t <= until
    above = np.nonzero(error[window] >= tolerance)[0]
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    if last + 1 >= int(window.sum()):
        return None
    return float(t[last + 1])


def _nan_stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float | None:
    """``fn`` of the finite values, None if there are none."""
    finite = values[np.isfinite(values)]
    return float(fn(finite)) if finite.size else None


def run_report(config: OpSwabConfig, env: Setup, log: RunLog) -> OpSwabControllerReport:
    """Figures of one run (SI units: m, s, Pa, V, N)."""
    kin = env.kinematics
    steady = log.t >= config.steady_state_start
    ee = log.ee_error
    span = kin.upper - kin.lower
    margin = np.minimum(log.q - kin.lower, kin.upper - log.q) / span
    tol = 1e-9
    velocity_ok = bool(
        np.all(log.q_dot >= log.lower - tol) and np.all(log.q_dot <= log.upper + tol)
    )
    position_ok = bool(np.all(log.q >= kin.lower - tol) and np.all(log.q <= kin.upper + tol))
    pressure = log.q[:, 8]
    no_load = np.asarray(mpa_module.no_load_voltage(pressure))
    uncompensated = mpa_module.FORCE_SLOPE_MN_PER_MV * (no_load - no_load[0])
    times_us = 1e6 * log.solve_time_s
    return OpSwabControllerReport(
        ee_error_max_m=float(ee.max()),
        ee_error_steady_max_m=float(ee[steady].max()),
        ee_error_steady_rms_m=float(np.sqrt(np.mean(ee[steady] ** 2))),
        occ_error_max_m=float(log.occ_error.max()),
        occ_error_steady_max_m=float(log.occ_error[steady].max()),
        convergence_time_s=convergence_time(
            log.t, ee, config.convergence_tolerance, config.steady_state_start
        ),
        occ_along_min_fraction=float(log.along.min()),
        occ_along_max_fraction=float(log.along.max()),
        mouth_ratio_max=float(log.mouth_ratio.max()),
        positions_within_limits=position_ok,
        velocities_within_bounds=velocity_ok,
        min_position_margin_fraction=float(margin.min()),
        max_velocity_ratio=float(np.max(np.abs(log.q_dot) / kin.velocity)),
        bound_excess_max=float(log.bound_excess.max()),
        # The model's units are kPa, mV and mN; the report's are SI.
        pressure_min_pa=1e3 * float(pressure.min()),
        pressure_max_pa=1e3 * float(pressure.max()),
        no_load_voltage_range_v=[1e-3 * float(no_load.min()), 1e-3 * float(no_load.max())],
        uncompensated_force_error_max_n=1e-3 * float(np.abs(uncompensated).max()),
        solve_time_median_us=float(np.nanmedian(times_us)),
        solve_time_p99_us=float(np.nanpercentile(times_us, 99)),
        settle_time_s=log.settle_time_s,
        settle_iterations=log.settle_iterations,
        residual_median=_nan_stat(log.residual, np.median),
        residual_max=_nan_stat(log.residual, np.max),
        iterations_median=float(np.median(log.iterations)),
        infeasible_periods=log.fallbacks,
        self_collisions=len(log.collisions),
        wall_time_s=log.wall_time_s,
    )


def run(
    config: OpSwabConfig,
    out_dir: Path | None,
    *,
    progress: Callable[[float], None] | None = None,
) -> ScenarioResult:
    """Run every controller, write CSV and plots into ``out_dir``, and judge the criteria."""
    env = setup(config)
    logs: list[RunLog] = []
    count = len(config.controllers)
    for i, kind in enumerate(config.controllers):
        logs.append(simulate(config, env, kind, progress=part_progress(progress, i, count)))
    per = {log.controller: run_report(config, env, log) for log in logs}
    result = OpSwabReport(
        controllers=per,
        dt_s=config.dt,
        duration_s=config.duration,
        steady_state_start_s=config.steady_state_start,
        ee_error_bound_m=config.ee_error_bound,
        occ_error_bound_m=config.occ_error_bound,
        waypoints_m=env.trajectory.waypoints.tolist(),
        occ_point_m=config.phantom.occ_point.tolist(),
        failures=_failures(config, logs, per),
    )
    files: list[Path] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        for log in logs:
            files.append(write_csv(log, out_dir / f"op_swab_{log.controller}.csv"))
        if config.plots:
            files.append(plot_runs(config, env, logs, out_dir / "op_swab.png"))
    return ScenarioResult(
        name="op_swab",
        metrics=result.to_dict(),
        summary=_summary(config, per, result.failures),
        ok=not result.failures,
        files=files,
        report=result,
    )


def _failures(
    config: OpSwabConfig, logs: Sequence[RunLog], per: Mapping[str, OpSwabControllerReport]
) -> list[str]:
    """The acceptance criteria that failed (module docstring), one line each."""
    failures: list[str] = []
    for log in logs:
        m = per[log.controller]
        if log.controller in config.accept:
            if m.ee_error_steady_max_m > config.ee_error_bound:
                failures.append(
                    f"{log.controller}: steady-state tip error "
                    f"{1e3 * m.ee_error_steady_max_m:.3f} mm "
                    f"> {1e3 * config.ee_error_bound:.3f} mm"
                )
            if m.occ_error_steady_max_m > config.occ_error_bound:
                failures.append(
                    f"{log.controller}: steady-state OCC error "
                    f"{1e3 * m.occ_error_steady_max_m:.3f} mm "
                    f"> {1e3 * config.occ_error_bound:.3f} mm"
                )
        if not m.positions_within_limits:
            failures.append(f"{log.controller}: a joint left its position limits")
        if not m.velocities_within_bounds:
            failures.append(f"{log.controller}: a joint velocity left its bounds")
        if log.collisions:
            t_hit, pair = log.collisions[0]
            failures.append(
                f"{log.controller}: self-collision {pair[0]}–{pair[1]} at t = {t_hit:.3f} s"
            )
    return failures


def _summary(
    config: OpSwabConfig, per: Mapping[str, OpSwabControllerReport], failures: Sequence[str]
) -> list[str]:
    summary = [
        f"OP-swab sampling: palate -> left tonsil -> right tonsil, {config.duration:.1f} s at "
        f"dt = {1e3 * config.dt:g} ms",
        "controller     steady EE max [mm]  steady OCC max [mm]  converge [s]  solve median [us]",
    ]
    for name, m in per.items():
        conv = m.convergence_time_s
        summary.append(
            f"{name:<14} {1e3 * m.ee_error_steady_max_m:>18.4f}  "
            f"{1e3 * m.occ_error_steady_max_m:>19.4f}  "
            f"{'never' if conv is None else f'{conv:.3f}':>12}  {m.solve_time_median_us:>17.1f}"
        )
    summary.extend(f"FAILED: {line}" for line in failures)
    return summary


# ----------------------------------------------------------------------- outputs
def write_csv(log: RunLog, path: Path) -> Path:
    """One row per period: time, reference and tip (m), errors (m), joints, commands, solver."""
    header = [
        "t",
        "x_d",
        "y_d",
        "z_d",
        "x",
        "y",
        "z",
        "ee_error_m",
        "occ_error_m",
        "occ_along",
        *JOINT_NAMES,
        *(f"d_{name}" for name in JOINT_NAMES),
        "solve_time_us",
        "residual",
    ]
    with atomic_open(path) as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        ee = log.ee_error
        for k in range(log.t.shape[0]):
            writer.writerow(
                [
                    f"{log.t[k]:.6f}",
                    *(f"{v:.9f}" for v in log.target[k]),
                    *(f"{v:.9f}" for v in log.tip[k]),
                    f"{ee[k]:.3e}",
                    f"{log.occ_error[k]:.3e}",
                    f"{log.along[k]:.6f}",
                    *(f"{v:.9f}" for v in log.q[k]),
                    *(f"{v:.9f}" for v in log.q_dot[k]),
                    f"{1e6 * log.solve_time_s[k]:.2f}",
                    f"{log.residual[k]:.3e}",
                ]
            )
    return path


def plot_runs(config: OpSwabConfig, env: Setup, logs: Sequence[RunLog], path: Path) -> Path:
    """Fig. 2.12-style figure: 3-D path, joints, velocities in bounds, error comparison."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    # Fixed margins: the constrained layout doubled the drawing time (about 5 s here).
    fig = Figure(figsize=(15, 9))
    fig.subplots_adjust(left=0.05, right=0.94, bottom=0.07, top=0.92, wspace=0.3, hspace=0.3)
    main = logs[0]
    kin = env.kinematics
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    mm = 1e3
    ref = main.target * mm
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "r-", lw=2, label="desired")
    for log in logs:
        tip = log.tip * mm
        ax3.plot(tip[:, 0], tip[:, 1], tip[:, 2], "--", lw=1, label=log.controller)
    ph = config.phantom
    angle = np.linspace(0.0, 2.0 * np.pi, 60)
    ring = (
        ph.occ_point
        + np.outer(0.5 * ph.mouth_width * np.cos(angle), HEAD_AXES[1])
        + np.outer(0.5 * ph.mouth_height * np.sin(angle), HEAD_AXES[2])
    ) * mm
    ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], "k-", lw=0.8, label="mouth")
    for k in np.linspace(0, main.t.shape[0] - 1, 6).astype(int):
        a, b = kin.rod_points(main.q[k])
        rod = np.vstack([a, b]) * mm
        ax3.plot(rod[:, 0], rod[:, 1], rod[:, 2], "0.5", lw=2)
    occ = ph.occ_point * mm
    ax3.scatter([occ[0]], [occ[1]], [occ[2]], c="k", marker="x", s=40)
    ax3.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]", title="(a) swab tip and rod")
    ax3.legend(fontsize=7)
    ax = fig.add_subplot(2, 3, 2)
    normalised = (main.q - kin.lower) / (kin.upper - kin.lower)
    for i, name in enumerate(JOINT_NAMES):
        ax.plot(main.t, normalised[:, i], lw=1, label=name)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set(
        xlabel="t [s]", ylabel="(q - q^-) / (q^+ - q^-)", title=f"(b) joints ({main.controller})"
    )
    ax.legend(fontsize=6, ncol=2)
    ax = fig.add_subplot(2, 3, 3)
    for i, name in enumerate(JOINT_NAMES):
        line = ax.plot(main.t, main.q_dot[:, i] / kin.velocity[i], lw=1, label=name)[0]
        ax.plot(main.t, main.upper[:, i] / kin.velocity[i], ":", color=line.get_color(), lw=0.6)
        ax.plot(main.t, main.lower[:, i] / kin.velocity[i], ":", color=line.get_color(), lw=0.6)
    ax.set(
        xlabel="t [s]",
        ylabel="q_dot / q_dot_max",
        title="(c) velocities and merged bounds (dotted)",
        ylim=(-1.05, 1.05),
    )
    panels = (
        ("ee_error", config.ee_error_bound, "|l_n - l_nd| [mm]", "(d) tip error"),
        ("occ_error", config.occ_error_bound, "|E_occ| [mm]", "(e) OCC error"),
    )
    for index, (series, bound, ylabel, title) in enumerate(panels, start=4):
        ax = fig.add_subplot(2, 3, index)
        for log in logs:
            error = np.maximum(getattr(log, series) * mm, 1e-6)
            ax.semilogy(log.t, error, lw=1, label=log.controller)
        ax.axhline(bound * mm, color="k", ls="--", lw=0.8, label=f"{bound * mm:g} mm")
        ax.set(xlabel="t [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(2, 3, 6)
    for log in logs:
        ax.plot(log.t, log.q[:, 8], lw=1, label=f"P, {log.controller}")
    ax.set(xlabel="t [s]", ylabel="P [kPa]", title="(f) MPA pressure and no-load voltage")
    ax.legend(fontsize=7, loc="upper left")
    twin = ax.twinx()
    twin.plot(main.t, np.asarray(mpa_module.no_load_voltage(main.q[:, 8])), "k:", lw=1)
    twin.set_ylabel("U_{F=0} [mV]")
    ax.ticklabel_format(axis="y", useOffset=False)
    twin.ticklabel_format(axis="y", useOffset=False)
    fig.suptitle("OP-swab sampling with the OCC constraint (thesis Fig. 2.12)")
    fig.savefig(path, dpi=110)
    return path
