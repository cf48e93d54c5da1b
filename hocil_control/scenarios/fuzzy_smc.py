"""Scenario ``fuzzy_smc``: fuzzy adaptive sliding-mode control of the KUKA iiwa in MuJoCo.

Thesis Secs. 3.2.3-3.2.4 (Fig. 3.15): an enhanced DMP with obstacle coupling
(:mod:`hocil_learn.dmp`, Eqs. 3.23-3.35) learned from demonstrations produces
an obstacle-avoiding Cartesian trajectory, and the controller of
:mod:`hocil_control.sliding_mode` makes the tool tip of a torque-controlled
7-DOF LBR iiwa 14 (:mod:`hocil_control.robots.iiwa_arm`) track it in MuJoCo
under an external force it does not know.

The run
-------
1. Demonstrations: a CSV/NPZ file (``trajectory.demo``) or, by default,
   ``demo_count`` synthetic kinesthetic demonstrations
   (:func:`hocil_learn.demos.demos_from_trajectory`, seeded) of a
   minimum-jerk stroke from the initial tool tip by ``demo_displacement``
   with a bulge ``demo_hump sin(pi s)``.
2. An :class:`~hocil_learn.dmp.EnhancedDMP` is fitted, started at the
   initial tool tip (plus ``start_offset``), given the new ``goal`` (goal
   adaptation) and the :class:`~hocil_learn.dmp.ObstacleCoupling` of the
   obstacles; an obstacle given by ``on_path`` is put on the *uncoupled*
   path at that fraction of ``tau`` (as the thesis puts obstacles "on the
   trajectory"). The roll-out at the control period, over the whole
   duration, is the reference ``(X_d, X_dot_d, X_ddot_d)``.
3. The plant is the MuJoCo arm with a tool, gravity, joint damping and an
   unknown ``payload_mass`` on the flange; the controllers use the nominal
   Pinocchio model (same arm and tool, no payload, no damping). The
   disturbance ``F(t) = constant + amplitude sin(2 pi f t + phase)`` (N,
   world frame) is applied every step through ``xfrc_applied`` of the body
   carrying the tool tip, with the moment ``(p_tip - p_com) x F`` so that it
   acts at the tip (``tau_e = J^T F`` exactly). Obstacles are spheres that
   collide with the arm's capsules; a contact is reported and fails the run.
4. Each variant runs from the same initial state: ``smc_fuzzy`` (Eq. 3.65
   corrected, with the fuzzy term), ``smc`` (the same law, fuzzy term off),
   optionally ``smc_sign`` (the printed ``sgn(S)`` of Eq. 3.63, no boundary
   layer, no fuzzy term: the chattering reference) and
   ``pd`` (Cartesian PD plus gravity compensation).

Metrics (per variant, SI units; :class:`hocil.report.FuzzySmcVariantReport`)
------------------------------------------------------------------------------
``rms_error_m``, ``max_error_m`` (norm of ``X - X_d`` over the run),
``steady_state_error_m`` and ``steady_state_max_axis_error_m`` (RMS norm and
largest per-axis error over the last ``steady_window`` s, after the DMP has
reached its goal), ``torque_variation_nm_s`` (chattering: total variation
``sum_k sum_j |tau_j(k+1) - tau_j(k)|`` of the applied torques per second,
N m/s), ``layer_entry_s`` (first time ``|S_i| <= phi_i`` on every axis) and
``layer_fraction_after_entry``, ``max_sliding_after_entry_m_s``,
``theta_norm_max_m_s2`` (never above ``M_Theta``), ``min_clearance_m`` of
the tip to the obstacle surfaces, ``obstacle_contacts``,
``torque_saturation_fraction``, ``control_step_us`` and ``mujoco_step_us``
(medians; the MuJoCo step includes the disturbance and the executor's
divergence and contact checks). Globally (:class:`hocil.report.FuzzySmcReport`):
``alpha_b_per_kg`` (largest ``||B_x^{-1}||`` of the nominal model along the
runs), ``disturbance_bound_n`` (``||xi||``), the corrected switching-gain
condition of Eq. (3.64) ``k_i > alpha_B ||xi||`` and the guaranteed
steady-state bound ``phi / alpha`` per axis (``guaranteed_steady_state_bound_m``).
The terminal summary shows errors in mm.

Acceptance (``ok``)
-------------------
Every variant runs without divergence or obstacle contact; for every SMC
variant with a boundary layer the steady-state per-axis error is within the
guaranteed ``phi_i / alpha_i`` and the largest error within
``acceptance.max_error_mm``; with both ``smc_fuzzy`` and ``smc``, the fuzzy
compensation lowers the RMS error.

Outputs (when ``out_dir`` is given)
-----------------------------------
``fuzzy_smc_timeseries.csv`` (``t``, the reference, then per variant the tip
position, error, sliding variable and the 7 torques), ``fuzzy_smc_errors.csv``
(one row of metrics per variant), ``fuzzy_smc_error.png`` (error norm over
time, log scale, and the sliding variable of ``smc_fuzzy`` with the boundary
layer) and ``fuzzy_smc_path.png`` (3-D reference and executed paths with the
obstacles).

Scenario file keys (all optional except ``type``; defaults in brackets)
-----------------------------------------------------------------------
``duration`` [5.0 s], ``timestep`` [0.001 s: MuJoCo step = control period],
``initial_joints`` [-0.5, 0.5, 0, -1.6, 0, 1.0, 0 rad], ``variants``
[smc_fuzzy, smc, pd];
``trajectory``: ``demo`` [none: built-in], ``demo_displacement`` [0, 0.55,
0.10 m], ``demo_hump`` [0.05, 0, 0.12 m], ``demo_count`` [3], ``demo_noise``
[0.005 m], ``goal`` [the demonstrations' mean end, m], ``tau`` [3.0 s],
``n_basis`` [30], ``start_offset`` [0, 0, 0 m], ``seed`` [0],
``obstacles`` [none; items ``{radius, center: [x, y, z]}`` or ``{radius,
on_path: fraction}``], ``coupling``: ``gain`` [3000 1/s], ``alpha``
[20/pi 1/rad], ``distance_scale`` [0.1 m; ``null`` for the printed
Eq. 3.34];
``disturbance``: ``constant`` [5, -5, 5 N], ``amplitude`` [8, 8, 4 N],
``frequency`` [0.5 Hz], ``phase`` [0 rad];
``plant``: ``payload_mass`` [1.0 kg], ``payload_offset`` [0, 0, 0.05 m],
``tool_length`` [0.12 m], ``tool_mass`` [0.1 kg], ``armature`` [0.1 kg m^2],
``joint_damping`` [0.5 N m s/rad];
``smc``: ``alpha`` [10 1/s], ``switching_gain`` [20 m/s^2],
``boundary_layer`` [0.05 m/s] (each a number or 3 numbers);
``fuzzy``: ``error_centres`` [-0.005, 0, 0.005 m], ``rate_centres``
[-0.05, 0, 0.05 m/s], ``error_width`` [0.0075 m], ``rate_width`` [0.075 m/s],
``adaptation_rate`` [2e7 1/m], ``theta_bound`` [3000 m/s^2];
``posture``: ``stiffness`` [5 N m/rad], ``damping`` [2 N m s/rad];
``pd``: ``kp`` [3000 N/m], ``kd`` [150 N s/m];
``acceptance``: ``max_error_mm`` [10], ``steady_window`` [1.0 s].

The armature (reflected rotor inertia, known to the controller) is an
assumption: KUKA does not publish it, and without it the light wrist of
the iiwa_stack inertias gives the tool tip an operational-space mass of
0.5 kg in its lightest direction (``alpha_B`` near 2 1/kg), far below a
geared robot's. 0.1 kg m^2 per joint raises it to about 2 kg.
"""

from __future__ import annotations

import csv
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import ModelParameterError, SimulationUnstableError
from hocil.fields import FieldReader, plain
from hocil.report import FuzzySmcReport, FuzzySmcVariantReport
from hocil.world import Obstacle
from hocil_control.kinematics import ControlState
from hocil_control.loop import Recorder, run_loop
from hocil_control.mjcf import MjcfModel, MjcfRobot
from hocil_control.mujoco_executor import MujocoExecutor
from hocil_control.plotting import sphere_mesh
from hocil_control.robots.iiwa_arm import (
    IiwaArm,
    IiwaArmSpec,
    build_iiwa_arm,
    iiwa_arm_mjcf,
)
from hocil_control.scenarios.base import (
    MAX_ANGLE,
    MAX_DURATION,
    MAX_GAIN,
    MAX_LENGTH,
    MAX_POSITION,
    ScenarioResult,
    check_periods,
    count,
    duration,
    gain,
    length,
    period,
    position,
)
from hocil_control.sliding_mode import (
    CartesianPDController,
    ControlOutput,
    FuzzyApproximator,
    FuzzyBasis,
    FuzzySlidingModeController,
    NullSpacePosture,
    SlidingModeGains,
)

__all__ = [
    "TYPE",
    "VARIANTS",
    "DisturbanceConfig",
    "FuzzyConfig",
    "FuzzySmcConfig",
    "ObstacleSpec",
    "PlantConfig",
    "Reference",
    "TrajectoryConfig",
    "VariantRun",
    "parse",
    "run",
    "simulate_variant",
]

logger = logging.getLogger(__name__)

#: ``type:`` value of the scenario files.
TYPE = "fuzzy_smc"
#: Controller variants a file may ask for.
VARIANTS = ("smc_fuzzy", "smc", "smc_sign", "pd")
#: Default initial joint angles, rad: the tool tip in front of the robot, elbow bent.
DEFAULT_Q0 = (-0.5, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0)
#: A joint faster than this many times its rated speed means the simulation diverged.
_DIVERGENCE_FACTOR = 10.0


def _fail(name: str, value: Any, need: str) -> ModelParameterError:
    return ModelParameterError(f"{name} must be {need}, got {value!r}")


def _vector(value: Any, name: str, length: int = 3) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (length,) or not np.isfinite(arr).all():
        raise _fail(name, value, f"{length} finite numbers")
    return arr.copy()


def _positive(value: Any, name: str, *, zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise _fail(name, value, ">= 0" if zero else "> 0")
    return v


# ------------------------------------------------------------------ configs
@dataclass(frozen=True)
class ObstacleSpec:
    """A spherical obstacle: a fixed ``center`` or a fraction ``on_path`` of the free path.

    Attributes
    ----------
    radius : float
        m (> 0).
    center : ndarray, shape (3,), optional
        m.
    on_path : float, optional
        In [0, 1]: the sample at ``on_path * tau`` of the uncoupled DMP path.
    """

    radius: float
    center: np.ndarray | None = None
    on_path: float | None = None

    def __post_init__(self) -> None:
        _positive(self.radius, "obstacle.radius")
        if (self.center is None) == (self.on_path is None):
            raise ModelParameterError("an obstacle needs exactly one of center and on_path")
        if self.center is not None:
            object.__setattr__(self, "center", _vector(self.center, "obstacle.center"))
        if self.on_path is not None and not 0.0 <= float(self.on_path) <= 1.0:
            raise _fail("obstacle.on_path", self.on_path, "in [0, 1]")


@dataclass
class TrajectoryConfig:
    """The DMP reference (see the module docstring for every field's meaning and unit)."""

    demo_file: Path | None = None
    demo_displacement: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.55, 0.10]))
    demo_hump: np.ndarray = field(default_factory=lambda: np.array([0.05, 0.0, 0.12]))
    demo_count: int = 3
    demo_noise: float = 0.005
    goal: np.ndarray | None = None
    tau: float = 3.0
    n_basis: int = 30
    start_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obstacles: tuple[ObstacleSpec, ...] = ()
    coupling_gain: float = 3000.0
    coupling_alpha: float = 20.0 / math.pi
    coupling_distance_scale: float | None = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        self.demo_displacement = _vector(self.demo_displacement, "trajectory.demo_displacement")
        self.demo_hump = _vector(self.demo_hump, "trajectory.demo_hump")
        self.start_offset = _vector(self.start_offset, "trajectory.start_offset")
        if self.goal is not None:
            self.goal = _vector(self.goal, "trajectory.goal")
        if int(self.demo_count) != self.demo_count or self.demo_count < 1:
            raise _fail("trajectory.demo_count", self.demo_count, "an integer >= 1")
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise _fail("trajectory.n_basis", self.n_basis, "an integer >= 2")
        _positive(self.demo_noise, "trajectory.demo_noise", zero=True)
        _positive(self.tau, "trajectory.tau")
        _positive(self.coupling_gain, "trajectory.coupling.gain")
        _positive(self.coupling_alpha, "trajectory.coupling.alpha")
        if self.coupling_distance_scale is not None:
            _positive(self.coupling_distance_scale, "trajectory.coupling.distance_scale")
        if self.demo_file is None and float(np.linalg.norm(self.demo_displacement)) == 0.0:
            raise _fail("trajectory.demo_displacement", self.demo_displacement.tolist(), "nonzero")


@dataclass
class DisturbanceConfig:
    """External force at the tool tip, ``constant + amplitude sin(2 pi f t + phase)``, N.

    Attributes
    ----------
    constant, amplitude : ndarray, shape (3,)
        N, world frame.
    frequency : float
        Hz (>= 0).
    phase : float
        rad.
    """

    constant: np.ndarray = field(default_factory=lambda: np.array([5.0, -5.0, 5.0]))
    amplitude: np.ndarray = field(default_factory=lambda: np.array([8.0, 8.0, 4.0]))
    frequency: float = 0.5
    phase: float = 0.0

    def __post_init__(self) -> None:
        self.constant = _vector(self.constant, "disturbance.constant")
        self.amplitude = _vector(self.amplitude, "disturbance.amplitude")
        _positive(self.frequency, "disturbance.frequency", zero=True)
        if not math.isfinite(float(self.phase)):
            raise _fail("disturbance.phase", self.phase, "finite")

    def force(self, t: float) -> np.ndarray:
        """Force at time ``t`` (s), N, shape (3,)."""
        return np.asarray(
            self.constant
            + self.amplitude * math.sin(2.0 * math.pi * self.frequency * t + self.phase)
        )

    def bound(self) -> np.ndarray:
        """``xi_i = |constant_i| + |amplitude_i|``, N, shape (3,) (Eq. 3.42's bound)."""
        return np.asarray(np.abs(self.constant) + np.abs(self.amplitude))


@dataclass
class PlantConfig:
    """What the plant has (payload, damping) and the controller's model may lack.

    Attributes
    ----------
    payload_mass : float
        Unknown payload on the flange, kg (>= 0).
    payload_offset : ndarray, shape (3,)
        Its centre in the flange frame, m.
    tool_length : float
        Straight tool on the flange, m (>= 0); the controlled point is its tip.
    tool_mass : float
        kg (>= 0), known to the controller.
    armature : float
        Reflected rotor inertia per joint, kg m^2 (>= 0), known to the controller.
    joint_damping : float
        Viscous damping, N m s/rad (>= 0), unknown to the controller.
    """

    payload_mass: float = 1.0
    payload_offset: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.05]))
    tool_length: float = 0.12
    tool_mass: float = 0.1
    armature: float = 0.1
    joint_damping: float = 0.5

    def __post_init__(self) -> None:
        self.payload_offset = _vector(self.payload_offset, "plant.payload_offset")
        for name in ("payload_mass", "tool_length", "tool_mass", "armature", "joint_damping"):
            _positive(getattr(self, name), f"plant.{name}", zero=True)

    def plant_spec(self) -> IiwaArmSpec:
        """The simulated arm."""
        return IiwaArmSpec(
            tool_length=self.tool_length,
            tool_mass=self.tool_mass,
            payload_mass=self.payload_mass,
            payload_offset=tuple(float(v) for v in self.payload_offset),  # type: ignore[arg-type]
            armature=self.armature,
            joint_damping=self.joint_damping,
        )

    def model_spec(self) -> IiwaArmSpec:
        """The controller's nominal arm: no payload, no damping."""
        return IiwaArmSpec(
            tool_length=self.tool_length,
            tool_mass=self.tool_mass,
            armature=self.armature,
            joint_damping=0.0,
        )


@dataclass
class FuzzyConfig:
    """Rules and adaptation of the fuzzy system (Eqs. 3.48-3.55).

    The rules are the grid of ``error_centres`` on each of ``e_x, e_y, e_z``
    (m) times ``rate_centres`` on each of the three error rates (m/s):
    ``len(error_centres)^3 len(rate_centres)^3`` rules (729 by default).

    Attributes
    ----------
    error_centres, rate_centres : tuple of float
        Membership centres, m and m/s.
    error_width, rate_width : float
        Gaussian widths ``sigma``, m and m/s (> 0).
    adaptation_rate : float
        ``gamma`` of ``Theta_dot = gamma S(Z) S^T``, 1/m (> 0). Near
        ``Z = 0`` the fuzzy term is an integral action on ``S`` of rate
        ``gamma ||S(0)||^2`` (1/s^2; 2e7 x 0.00147 = 2.9e4 by default, close
        to the critical ``(k / phi)^2 / 4 = 4e4`` of the loop
        ``s^2 + (k / phi) s + gamma ||S||^2`` inside the layer).
    theta_bound : float
        ``M_Theta``, m/s^2 (> 0).
    """

    error_centres: tuple[float, ...] = (-0.005, 0.0, 0.005)
    rate_centres: tuple[float, ...] = (-0.05, 0.0, 0.05)
    error_width: float = 0.0075
    rate_width: float = 0.075
    adaptation_rate: float = 2.0e7
    theta_bound: float = 3000.0

    def __post_init__(self) -> None:
        for name in ("error_centres", "rate_centres"):
            values = tuple(float(v) for v in getattr(self, name))
            if not values or not all(math.isfinite(v) for v in values):
                raise _fail(f"fuzzy.{name}", getattr(self, name), "a non-empty list of numbers")
            setattr(self, name, values)
        for name in ("error_width", "rate_width", "adaptation_rate", "theta_bound"):
            _positive(getattr(self, name), f"fuzzy.{name}")

    def build(self) -> FuzzyApproximator:
        """A fresh :class:`FuzzyApproximator` (weights 0)."""
        basis = FuzzyBasis.grid(
            [self.error_centres] * 3 + [self.rate_centres] * 3,
            [self.error_width] * 3 + [self.rate_width] * 3,
        )
        return FuzzyApproximator(basis, self.adaptation_rate, self.theta_bound)


@dataclass
class FuzzySmcConfig:
    """The whole scenario (see the module docstring for the file keys and defaults).

    Attributes
    ----------
    duration : float
        Simulated time, s (> 0).
    timestep : float
        MuJoCo step and control period, s (> 0).
    initial_joints : ndarray, shape (7,)
        rad.
    trajectory, disturbance, plant, fuzzy
        Sub-configurations.
    smc : SlidingModeGains
        ``alpha``, ``k``, ``phi``.
    posture_stiffness, posture_damping : float
        Null-space posture term, N m/rad and N m s/rad.
    pd_kp, pd_kd : float
        PD baseline, N/m and N s/m.
    variants : tuple of str
        Subset of :data:`VARIANTS`, in run order.
    max_error_mm : float
        Acceptance bound on the largest error of the SMC variants, mm.
    steady_window : float
        Length of the final window of the steady-state metrics, s.
    name : str
        Used in plot titles.
    """

    duration: float = 5.0
    timestep: float = 1e-3
    initial_joints: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_Q0))
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    smc: SlidingModeGains = field(default_factory=lambda: SlidingModeGains(10.0, 20.0, 0.05))
    fuzzy: FuzzyConfig = field(default_factory=FuzzyConfig)
    posture_stiffness: float = 5.0
    posture_damping: float = 2.0
    pd_kp: float = 3000.0
    pd_kd: float = 150.0
    variants: tuple[str, ...] = ("smc_fuzzy", "smc", "pd")
    max_error_mm: float = 10.0
    steady_window: float = 1.0
    name: str = "fuzzy_smc"

    def __post_init__(self) -> None:
        _positive(self.duration, "duration")
        _positive(self.timestep, "timestep")
        self.initial_joints = _vector(self.initial_joints, "initial_joints", 7)
        for name in ("posture_stiffness", "posture_damping"):
            _positive(getattr(self, name), name, zero=True)
        for name in ("pd_kp", "pd_kd", "max_error_mm", "steady_window"):
            _positive(getattr(self, name), name)
        self.variants = tuple(self.variants)
        if not self.variants:
            raise _fail("variants", list(self.variants), "a non-empty list")
        for v in self.variants:
            if v not in VARIANTS:
                raise _fail("variants", v, f"one of {', '.join(VARIANTS)}")
        if len(set(self.variants)) != len(self.variants):
            raise _fail("variants", list(self.variants), "without repeats")
        if "smc_fuzzy" in self.variants and not (np.asarray(self.smc.phi) > 0).all():
            raise _fail("smc.phi", np.asarray(self.smc.phi).tolist(), "> 0 when smc_fuzzy runs")
        if self.steady_window >= self.duration:
            raise _fail(
                "steady_window", self.steady_window, f"shorter than duration {self.duration}"
            )
        if round(self.duration / self.timestep) < 2:
            raise _fail("timestep", self.timestep, f"much shorter than duration {self.duration}")


# -------------------------------------------------------------------- parse
_TOP_KEYS = (
    "duration",
    "timestep",
    "initial_joints",
    "trajectory",
    "disturbance",
    "plant",
    "smc",
    "fuzzy",
    "posture",
    "pd",
    "variants",
    "acceptance",
)


#: Largest force of the disturbance (constant, amplitude), N.
MAX_FORCE = 1.0e6
#: Largest mass (payload, tool), kg, and armature, kg m^2.
MAX_MASS = 1.0e3
#: Most demonstrations, kernels of the DMP, membership centres per input, obstacles.
MAX_DEMOS, MAX_BASIS, MAX_CENTRES, MAX_OBSTACLES = 100, 500, 20, 100


def _gain(rd: FieldReader, value: Any, path: str, *, nonneg: bool = False) -> float | np.ndarray:
    """A gain given as one number or three (per axis), each in (0, 1e9] ([0, 1e9] with nonneg)."""
    if isinstance(value, (list, tuple)):
        if len(value) != 3:
            raise rd.fail(path, f"expected a number or a list of 3 numbers, got {plain(value)}")
        return np.array([gain(rd, v, f"{path}[{i}]", zero=nonneg) for i, v in enumerate(value)])
    return gain(rd, value, path, zero=nonneg)


def _parse_variants(rd: FieldReader, value: Any, p: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise rd.fail(p, f"expected a non-empty list of {', '.join(VARIANTS)}")
    names = [rd.string(v, f"{p}[{i}]") for i, v in enumerate(value)]
    for i, v in enumerate(names):
        if v not in VARIANTS:
            raise rd.fail(f"{p}[{i}]", f"unknown variant {v!r}; known: {', '.join(VARIANTS)}")
        if v in names[:i]:
            raise rd.fail(f"{p}[{i}]", f"variant {v!r} is listed twice")
    return tuple(names)


def _parse_disturbance(rd: FieldReader, value: Any, p: str) -> DisturbanceConfig:
    d = rd.mapping(value, p, ("constant", "amplitude", "frequency", "phase"))
    kw: dict[str, Any] = {}
    for key in ("constant", "amplitude"):
        if key in d:
            kw[key] = position(rd, d[key], f"{p}.{key}", MAX_FORCE)
    if "frequency" in d:
        kw["frequency"] = gain(rd, d["frequency"], f"{p}.frequency", zero=True, high=1.0e4)
    if "phase" in d:
        kw["phase"] = rd.number(d["phase"], f"{p}.phase", low=-1.0e4, high=1.0e4)
    return DisturbanceConfig(**kw)


def _parse_plant(rd: FieldReader, value: Any, p: str) -> PlantConfig:
    keys = ("payload_mass", "payload_offset", "tool_length", "tool_mass", "armature")
    d = rd.mapping(value, p, (*keys, "joint_damping"))
    kw: dict[str, Any] = {}
    for key in (*keys, "joint_damping"):
        if key not in d:
            continue
        if key == "payload_offset":
            kw[key] = position(rd, d[key], f"{p}.{key}", MAX_LENGTH)
        else:
            high = {"tool_length": MAX_LENGTH, "joint_damping": MAX_GAIN}.get(key, MAX_MASS)
            kw[key] = gain(rd, d[key], f"{p}.{key}", zero=True, high=high)
    return PlantConfig(**kw)


def _parse_smc(rd: FieldReader, value: Any, p: str) -> SlidingModeGains:
    d = rd.mapping(value, p, ("alpha", "switching_gain", "boundary_layer"))
    default = SlidingModeGains(10.0, 20.0, 0.05)
    return SlidingModeGains(
        alpha=_gain(rd, d["alpha"], f"{p}.alpha") if "alpha" in d else default.alpha,
        k=_gain(rd, d["switching_gain"], f"{p}.switching_gain")
        if "switching_gain" in d
        else default.k,
        phi=_gain(rd, d["boundary_layer"], f"{p}.boundary_layer", nonneg=True)
        if "boundary_layer" in d
        else default.phi,
    )


def _parse_fuzzy(rd: FieldReader, value: Any, p: str) -> FuzzyConfig:
    keys = (
        "error_centres",
        "rate_centres",
        "error_width",
        "rate_width",
        "adaptation_rate",
        "theta_bound",
    )
    d = rd.mapping(value, p, keys)
    kw: dict[str, Any] = {}
    for key in keys:
        if key not in d:
            continue
        if key.endswith("centres"):
            items = d[key]
            if not isinstance(items, list) or not 1 <= len(items) <= MAX_CENTRES:
                raise rd.fail(
                    f"{p}.{key}",
                    f"expected a list of 1 to {MAX_CENTRES} numbers, got {plain(items)}",
                )
            kw[key] = tuple(
                rd.number(v, f"{p}.{key}[{i}]", low=-MAX_POSITION, high=MAX_POSITION)
                for i, v in enumerate(items)
            )
        elif key.endswith("width"):
            kw[key] = length(rd, d[key], f"{p}.{key}", high=MAX_POSITION)
        else:
            kw[key] = gain(rd, d[key], f"{p}.{key}", high=1.0e12)
    return FuzzyConfig(**kw)


#: Sections of the scenario that parse into one config field of the same name.
_SECTIONS: dict[str, Callable[[FieldReader, Any, str], Any]] = {
    "variants": _parse_variants,
    "disturbance": _parse_disturbance,
    "plant": _parse_plant,
    "smc": _parse_smc,
    "fuzzy": _parse_fuzzy,
}


def parse(rd: FieldReader, section: Mapping[str, Any], path: str, folder: Path) -> FuzzySmcConfig:
    """Validate the ``scenario:`` mapping (without ``type``) into a :class:`FuzzySmcConfig`.

    Bounds (:mod:`hocil_control.scenarios.base`): ``duration`` in (0, 1e4] s,
    ``timestep`` in [1e-6, 1] s, at most 1e6 steps; ``initial_joints`` within
    2 pi rad; ``trajectory``: ``demo_displacement``, ``demo_hump``, ``goal``
    within 10 m, ``start_offset`` within 1 m, ``demo_count`` in [1, 100],
    ``demo_noise`` in [0, 1] m, ``tau`` in (0, 1e4] s, ``n_basis`` in
    [2, 500], ``seed`` in [0, 2^63 - 1], at most 100 ``obstacles`` with
    ``radius`` in (0, 10] m and ``center`` within 10 m, ``coupling.gain`` and
    ``alpha`` in (0, 1e9], ``distance_scale`` in (0, 10] m; ``disturbance``
    forces within 1e6 N, ``frequency`` in [0, 1e4] Hz, ``phase`` within 1e4
    rad; ``plant`` masses and ``armature`` in [0, 1e3], ``tool_length`` and
    ``payload_offset`` within 1 m, ``joint_damping`` in [0, 1e9]; ``smc``,
    ``posture``, ``pd`` gains in (0, 1e9] ([0, 1e9] for ``boundary_layer``
    and ``posture``); ``fuzzy``: 1 to 20 centres within 10, widths in
    (0, 10], ``adaptation_rate`` and ``theta_bound`` in (0, 1e12];
    ``acceptance.max_error_mm`` in (0, 1e6], ``steady_window`` in (0, 1e4] s.
    An optional section given as ``null`` is absent; of another type, an error.

    Parameters
    ----------
    rd : FieldReader
        Strict field reader of the file.
    section : mapping
        The ``scenario:`` mapping, ``type`` removed.
    path : str
        Field path prefix (``"scenario"``).
    folder : Path
        Folder of the file (relative ``trajectory.demo`` paths start there).

    Returns
    -------
    FuzzySmcConfig

    Raises
    ------
    WorldFileError
        Naming the file and the field: unknown keys, wrong types, values
        out of range.
    """
    m = rd.mapping(section, path, _TOP_KEYS)
    kw: dict[str, Any] = {}
    if "duration" in m:
        kw["duration"] = duration(rd, m["duration"], f"{path}.duration")
    if "timestep" in m:
        kw["timestep"] = period(rd, m["timestep"], f"{path}.timestep")
    if "initial_joints" in m:
        kw["initial_joints"] = rd.vector(
            m["initial_joints"], f"{path}.initial_joints", 7, low=-MAX_ANGLE, high=MAX_ANGLE
        )
    if m.get("trajectory") is not None:
        kw["trajectory"] = _parse_trajectory(rd, m["trajectory"], f"{path}.trajectory", folder)
    for key, parse_section in _SECTIONS.items():
        if m.get(key) is not None:
            kw[key] = parse_section(rd, m[key], f"{path}.{key}")
    for part, keys, prefix, zero, high in (
        ("posture", ("stiffness", "damping"), "posture_", True, MAX_GAIN),
        ("pd", ("kp", "kd"), "pd_", False, MAX_GAIN),
        ("acceptance", ("max_error_mm", "steady_window"), "", False, 1.0e6),
    ):
        d = rd.section(m, part, path, keys)
        for key in keys:
            if key in d:
                limit = MAX_DURATION if key == "steady_window" else high
                kw[prefix + key] = gain(rd, d[key], f"{path}.{part}.{key}", zero=zero, high=limit)
    if "steady_window" in kw and kw["steady_window"] >= kw.get("duration", 5.0):
        raise rd.fail(f"{path}.acceptance.steady_window", "must be shorter than the duration")
    if round(kw.get("duration", 5.0) / kw.get("timestep", 1e-3)) < 2:
        raise rd.fail(f"{path}.timestep", "must be much shorter than the duration")
    check_periods(rd, f"{path}.timestep", kw.get("duration", 5.0), kw.get("timestep", 1e-3))
    variants = kw.get("variants", FuzzySmcConfig.variants)
    phi = np.asarray(kw["smc"].phi if "smc" in kw else 0.05)
    if "smc_fuzzy" in variants and not (phi > 0).all():
        raise rd.fail(
            f"{path}.smc.boundary_layer",
            "must be positive on every axis when smc_fuzzy runs (it adapts inside the layer)",
        )
    name = Path(rd.file).stem
    try:
        return FuzzySmcConfig(name=name, **kw)
    except ModelParameterError as exc:  # a cross-field check the reader cannot make
        raise rd.fail(path, str(exc)) from exc


def _parse_trajectory(rd: FieldReader, value: Any, path: str, folder: Path) -> TrajectoryConfig:
    keys = (
        "demo",
        "demo_displacement",
        "demo_hump",
        "demo_count",
        "demo_noise",
        "goal",
        "tau",
        "n_basis",
        "start_offset",
        "obstacles",
        "coupling",
        "seed",
    )
    m = rd.mapping(value, path, keys)
    kw: dict[str, Any] = {}
    if m.get("demo") is not None:
        demo = Path(rd.string(m["demo"], f"{path}.demo"))
        demo = demo if demo.is_absolute() else folder / demo
        try:
            exists = demo.is_file()
        except OSError as exc:  # a name too long for the file system, ...
            raise rd.fail(f"{path}.demo", f"cannot read {demo}: {exc.strerror or exc}") from None
        if not exists:
            raise rd.fail(f"{path}.demo", f"file does not exist: {demo}")
        kw["demo_file"] = demo
    for key in ("demo_displacement", "demo_hump", "goal"):
        if key in m:
            kw[key] = position(rd, m[key], f"{path}.{key}")
    if "start_offset" in m:
        kw["start_offset"] = position(rd, m["start_offset"], f"{path}.start_offset", MAX_LENGTH)
    if "demo_count" in m:
        kw["demo_count"] = count(rd, m["demo_count"], f"{path}.demo_count", maximum=MAX_DEMOS)
    if "n_basis" in m:
        kw["n_basis"] = count(rd, m["n_basis"], f"{path}.n_basis", 2, MAX_BASIS)
    if "seed" in m:
        kw["seed"] = count(rd, m["seed"], f"{path}.seed", 0, 2**63 - 1)
    if "demo_noise" in m:
        kw["demo_noise"] = rd.number(m["demo_noise"], f"{path}.demo_noise", nonneg=True, high=1.0)
    if "tau" in m:
        kw["tau"] = duration(rd, m["tau"], f"{path}.tau")
    c = rd.section(m, "coupling", path, ("gain", "alpha", "distance_scale"))
    p = f"{path}.coupling"
    if "gain" in c:
        kw["coupling_gain"] = gain(rd, c["gain"], f"{p}.gain")
    if "alpha" in c:
        kw["coupling_alpha"] = gain(rd, c["alpha"], f"{p}.alpha")
    if "distance_scale" in c:
        ds = c["distance_scale"]
        kw["coupling_distance_scale"] = (
            None if ds is None else length(rd, ds, f"{p}.distance_scale", high=MAX_POSITION)
        )
    if m.get("obstacles") is not None:
        p = f"{path}.obstacles"
        items = m["obstacles"]
        if not isinstance(items, list) or len(items) > MAX_OBSTACLES:
            raise rd.fail(p, f"expected a list of at most {MAX_OBSTACLES}, got {plain(items)}")
        obstacles = []
        for i, item in enumerate(items):
            pi = f"{p}[{i}]"
            o = rd.mapping(item, pi, ("radius", "center", "on_path"))
            radius = length(rd, rd.require(o, "radius", pi), f"{pi}.radius", high=MAX_POSITION)
            if ("center" in o) == ("on_path" in o):
                raise rd.fail(pi, "give exactly one of center and on_path")
            if "center" in o:
                obstacles.append(
                    ObstacleSpec(radius, center=position(rd, o["center"], f"{pi}.center"))
                )
            else:
                frac = rd.number(o["on_path"], f"{pi}.on_path", low=0.0, high=1.0)
                obstacles.append(ObstacleSpec(radius, on_path=frac))
        kw["obstacles"] = tuple(obstacles)
    if kw.get("demo_file") is None and "demo_displacement" in kw:
        if float(np.linalg.norm(kw["demo_displacement"])) == 0.0:
            raise rd.fail(f"{path}.demo_displacement", "must be nonzero")
    return TrajectoryConfig(**kw)


# --------------------------------------------------------------- reference
@dataclass
class Reference:
    """The DMP reference sampled at the control period.

    Attributes
    ----------
    t : ndarray, shape (K + 1,)
        s.
    x, xd, xdd : ndarray, shape (K + 1, 3)
        m, m/s, m/s^2.
    free_path : ndarray, shape (K + 1, 3)
        The same DMP without obstacle coupling, m.
    centres : ndarray, shape (O, 3)
        Obstacle centres, m.
    radii : ndarray, shape (O,)
        m.
    demos : list of ndarray
        Demonstrated positions, each (K_i, 3), m (for the plot).
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    free_path: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    demos: list[np.ndarray]


# --------------------------------------------------------------- simulation
@dataclass
class VariantRun:
    """Time series of one controller variant in MuJoCo (K control periods).

    Attributes
    ----------
    variant : str
        Name from :data:`VARIANTS`.
    t : ndarray, shape (K,)
        Control instants, s.
    x : ndarray, shape (K, 3)
        Tool-tip position at each instant (MuJoCo site), m.
    error : ndarray, shape (K, 3)
        ``X - X_d``, m.
    sliding : ndarray, shape (K, 3)
        ``S``, m/s (0 for ``pd``).
    h_hat : ndarray, shape (K, 3)
        Fuzzy estimate, m/s^2.
    tau : ndarray, shape (K, 7)
        Applied (limited) torques, N m.
    saturated : ndarray of bool, shape (K,)
        Whether any command hit its torque limit.
    theta_norm : ndarray, shape (K,)
        ``||Theta||_F`` after the step, m/s^2.
    alpha_b : float
        Largest ``||B_x^{-1}||`` of the nominal model seen, 1/kg.
    contacts : list of tuple
        ``(time, geom1, geom2)`` of each arm-obstacle contact episode start.
    control_time : ndarray, shape (K,)
        Wall time of each controller step, s.
    mujoco_time : ndarray, shape (K,)
        Wall time of each ``mj_step1 + mj_step2``, s.
    """

    variant: str
    t: np.ndarray
    x: np.ndarray
    error: np.ndarray
    sliding: np.ndarray
    h_hat: np.ndarray
    tau: np.ndarray
    saturated: np.ndarray
    theta_norm: np.ndarray
    alpha_b: float
    contacts: list[tuple[float, str, str]]
    control_time: np.ndarray
    mujoco_time: np.ndarray


def make_controller(
    config: FuzzySmcConfig, variant: str, nominal: IiwaArm
) -> FuzzySlidingModeController | CartesianPDController:
    """The controller of ``variant`` on the nominal model, with a fresh fuzzy system."""
    posture = NullSpacePosture(
        config.initial_joints, config.posture_stiffness, config.posture_damping
    )
    if variant == "pd":
        return CartesianPDController(
            nominal.model, nominal.tcp_frame_id, config.pd_kp, config.pd_kd, posture
        )
    gains = config.smc
    if variant == "smc_sign":
        gains = SlidingModeGains(config.smc.alpha, config.smc.k, 0.0)
    fuzzy = config.fuzzy.build() if variant == "smc_fuzzy" else None
    return FuzzySlidingModeController(nominal.model, nominal.tcp_frame_id, gains, posture, fuzzy)


@dataclass
class _TorqueStep:
    """One period of a variant: the limited torques (the loop's command) and the output."""

    command: np.ndarray
    output: ControlOutput
    control_time_s: float


@dataclass
class _TorqueController:
    """A Cartesian torque controller as a :class:`hocil_control.loop.Controller`.

    ``step(state, k, t)`` runs the sliding-mode or PD law on the measured
    ``(q, q_dot)`` (``state.q``, ``state.velocity``) against reference sample
    ``k`` and limits the torques to the plant's ratings.
    """

    law: FuzzySlidingModeController | CartesianPDController
    reference: Reference
    limits: np.ndarray
    dt: float
    name: str

    def reset(self) -> None:
        self.law.reset()

    def step(self, state: ControlState, k: int, t: float) -> _TorqueStep:
        start = time.perf_counter()
        ref = self.reference
        out = self.law.step(state.q, state.velocity, ref.x[k], ref.xd[k], ref.xdd[k], self.dt)
        elapsed = time.perf_counter() - start
        return _TorqueStep(np.minimum(np.maximum(out.tau, -self.limits), self.limits), out, elapsed)


@dataclass
class _TimedExecutor:
    """The MuJoCo executor with the wall time of each period's step recorded."""

    executor: MujocoExecutor
    times: list[float] = field(default_factory=list)

    @property
    def state(self) -> ControlState:
        return self.executor.state

    def apply(self, u: np.ndarray, duration: float) -> ControlState:
        start = time.perf_counter()
        state = self.executor.apply(u, duration)
        self.times.append(time.perf_counter() - start)
        return state


def simulate_variant(
    config: FuzzySmcConfig,
    variant: str,
    reference: Reference,
    nominal: IiwaArm,
    plant: IiwaArm,
    mjcf: MjcfModel,
    *,
    progress: Callable[[float], None] | None = None,
) -> VariantRun:
    """Run one variant in MuJoCo (step 3-4 of the run) through the one control loop.

    Each period (:func:`hocil_control.loop.run_loop`) the controller runs on
    the measured ``(q, q_dot)``, and the torques are applied for one step by
    the project's MuJoCo executor
    (:class:`~hocil_control.mujoco_executor.MujocoExecutor`, which clamps them
    to the torque limits), with the disturbance set on ``xfrc_applied``
    between ``mj_step1`` and ``mj_step2``, when the tool tip's position is
    that of the measured state. The recorded tip position is the
    controller's measurement ``X = X_d + e`` (the nominal model's forward
    kinematics, which equal the plant's: the payload changes only masses).

    Raises
    ------
    SimulationUnstableError
        When the state becomes non-finite or the joint speeds exceed
        :data:`_DIVERGENCE_FACTOR` times the rated speeds (the executor's check).
    """
    robot = MjcfRobot.arm(plant.model, plant.tcp_frame_id, plant.collision_model)

    def disturbance(data: Any) -> None:
        # data.time is the start of this step: mj_step2 advances it.
        force = config.disturbance.force(float(data.time))
        data.xfrc_applied[body, :3] = force
        data.xfrc_applied[body, 3:] = _cross(data.site_xpos[site] - data.xipos[body], force)

    executor = MujocoExecutor.for_model(
        mjcf,
        robot,
        np.abs(plant.model.velocityLimit),
        ControlState(np.asarray(config.initial_joints, dtype=float)),
        divergence_factor=_DIVERGENCE_FACTOR,
        perturbation=disturbance,
    )
    body = executor.model.body(mjcf.ee_body).id
    site = executor.model.site(mjcf.ee_site).id
    dt = config.timestep
    n = reference.t.shape[0] - 1
    controller = _TorqueController(
        make_controller(config, variant, nominal), reference, plant.torque_limits, dt, variant
    )
    log = Recorder(
        n,
        {"x": (3,), "error": (3,), "sliding": (3,), "h_hat": (3,), "tau": (7,)}
        | {"saturated": (), "theta_norm": (), "control_time": ()},
        {"saturated": bool},
    )
    alpha_b = [0.0]

    def record(k: int, t: float, state: ControlState, step: _TorqueStep) -> None:
        out = step.output
        log["x"][k] = reference.x[k] + out.error
        log["error"][k] = out.error
        log["sliding"][k] = out.sliding
        log["h_hat"][k] = out.h_hat
        log["tau"][k] = step.command
        log["saturated"][k] = bool((np.abs(out.tau) >= plant.torque_limits).any())
        log["theta_norm"][k] = out.theta_norm
        log["control_time"][k] = step.control_time_s
        if k % 20 == 0:
            # ||B_x^-1|| = 1 / lambda_min(B_x): the alpha_B of Assumption 1, sampled.
            alpha_b[0] = max(alpha_b[0], 1.0 / float(np.linalg.eigvalsh(out.task_inertia)[0]))

    timed = _TimedExecutor(executor)
    outcome = run_loop(
        controller, timed, reference.t[:n], dt, lambda k, t: k, record, progress=progress
    )
    if outcome.fault is not None:
        fault = outcome.fault
        raise SimulationUnstableError(f"{variant}: {fault.reason}", time=fault.time) from fault
    contacts = [
        (rec.first_time, rec.robot_geom, rec.obstacle) for rec in executor.report().contact_records
    ]
    arrays = log.trimmed(n)
    return VariantRun(
        variant=variant,
        t=reference.t[:n].copy(),
        x=arrays["x"],
        error=arrays["error"],
        sliding=arrays["sliding"],
        h_hat=arrays["h_hat"],
        tau=arrays["tau"],
        saturated=arrays["saturated"],
        theta_norm=arrays["theta_norm"],
        alpha_b=alpha_b[0],
        contacts=contacts,
        control_time=arrays["control_time"],
        mujoco_time=np.array(timed.times),
    )


def _cross(a: np.ndarray, b: np.ndarray) -> list[float]:
    """``a x b`` for 3-vectors on Python floats (numpy.cross costs ~20 us per call)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


# ------------------------------------------------------------------ metrics
def variant_metrics(
    config: FuzzySmcConfig, run: VariantRun, reference: Reference
) -> FuzzySmcVariantReport:
    """The per-variant metrics of the module docstring (SI units)."""
    norm = np.linalg.norm(run.error, axis=1)
    dt = config.timestep
    window = run.t >= run.t[-1] + dt - config.steady_window
    duration = run.t.shape[0] * dt
    report = FuzzySmcVariantReport(
        rms_error_m=float(np.sqrt(np.mean(norm**2))),
        max_error_m=float(norm.max()),
        steady_state_error_m=float(np.sqrt(np.mean(norm[window] ** 2))),
        steady_state_max_axis_error_m=np.abs(run.error[window]).max(axis=0).tolist(),
        torque_variation_nm_s=float(np.abs(np.diff(run.tau, axis=0)).sum() / duration),
        torque_saturation_fraction=float(run.saturated.mean()),
        theta_norm_max_m_s2=float(run.theta_norm.max()),
        obstacle_contacts=len(run.contacts),
        first_contact=list(run.contacts[0]) if run.contacts else None,
        control_step_us=float(np.median(run.control_time) * 1e6),
        mujoco_step_us=float(np.median(run.mujoco_time) * 1e6),
        alpha_b_per_kg=run.alpha_b,
    )
    if reference.centres.shape[0]:
        dist = np.linalg.norm(run.x[:, None, :] - reference.centres[None], axis=2)
        report.min_clearance_m = float((dist - reference.radii).min())
    if run.variant != "pd":
        phi = np.asarray(config.smc.phi) if run.variant != "smc_sign" else np.zeros(3)
        inside = (np.abs(run.sliding) <= phi + 1e-12).all(axis=1)
        entry = int(np.argmax(inside)) if inside.any() else None
        report.layer_entry_s = None if entry is None else float(run.t[entry])
        report.layer_fraction_after_entry = None if entry is None else float(inside[entry:].mean())
        start = entry if entry is not None else 0
        report.max_sliding_after_entry_m_s = float(np.abs(run.sliding[start:]).max())
    return report


# --------------------------------------------------------------------- run
#: ``builder(config, start) -> Reference``: steps 1-2 of the run (the learned DMP);
#: :func:`hocil.scenarios.fuzzy_smc_reference` is the one ``hocil run`` uses.
ReferenceBuilder = Callable[[FuzzySmcConfig, np.ndarray], Reference]


def run(
    config: FuzzySmcConfig,
    out_dir: Path | None,
    *,
    progress: Callable[[float], None] | None = None,
    reference_builder: ReferenceBuilder,
) -> ScenarioResult:
    """Simulate every variant, compute the metrics, write CSV and plots.

    Parameters
    ----------
    config : FuzzySmcConfig
        The scenario.
    out_dir : Path, optional
        Output folder for CSV and PNG files.
    progress : callable, optional
        Called with the completed fraction in [0, 1].
    reference_builder : callable
        ``builder(config, start) -> Reference``: fits the enhanced DMP and
        rolls it out with obstacle coupling from the initial tool tip
        ``start`` (shape (3,), m); steps 1-2 of the module docstring.

    Returns
    -------
    ScenarioResult
        ``ok`` per the acceptance rules of the module docstring.
    """
    plant = build_iiwa_arm(config.plant.plant_spec())
    nominal = build_iiwa_arm(config.plant.model_spec())
    start = nominal.tcp_position(config.initial_joints)
    reference = reference_builder(config, start)
    spheres = [
        Obstacle.sphere(f"obstacle_{i}", c, float(r))
        for i, (c, r) in enumerate(zip(reference.centres, reference.radii, strict=True))
    ]
    mjcf = iiwa_arm_mjcf(
        plant, timestep=config.timestep, obstacles=spheres, initial_q=config.initial_joints
    )
    runs: dict[str, VariantRun] = {}
    failures: dict[str, str] = {}
    n_var = len(config.variants)
    for i, variant in enumerate(config.variants):

        def sub(frac: float, i: int = i) -> None:
            if progress is not None:
                progress((i + frac) / n_var)

        try:
            runs[variant] = simulate_variant(
                config, variant, reference, nominal, plant, mjcf, progress=sub
            )
        except SimulationUnstableError as exc:
            logger.warning("variant %s diverged: %s", variant, exc)
            failures[variant] = str(exc)
    if progress is not None:
        progress(1.0)
    per_variant = {v: variant_metrics(config, r, reference) for v, r in runs.items()}
    phi, alpha, k = (np.asarray(a) for a in (config.smc.phi, config.smc.alpha, config.smc.k))
    xi = float(np.linalg.norm(config.disturbance.bound()))
    alpha_b = max((r.alpha_b for r in runs.values()), default=float("nan"))
    bound = phi / alpha
    reference_clearance = None
    if reference.centres.shape[0]:
        gaps = np.linalg.norm(reference.x[:, None] - reference.centres[None], axis=2)
        reference_clearance = float((gaps - reference.radii).min())
    report = FuzzySmcReport(
        variants=per_variant,
        failed_variants=failures,
        alpha_b_per_kg=alpha_b,
        disturbance_bound_n=xi,
        switching_gain_required_m_s2=float(alpha_b * xi),
        switching_gain_m_s2=np.asarray(k, dtype=float).tolist(),
        switching_gain_condition_met=bool((k > alpha_b * xi).all()),
        guaranteed_steady_state_bound_m=bound.tolist(),
        fuzzy_rules=config.fuzzy.build().basis.n_rules,
        problems=[f"{v} diverged: {msg}" for v, msg in failures.items()],
        reference_min_clearance_m=reference_clearance,
    )
    problems = report.problems
    for v, mv in per_variant.items():
        if mv.obstacle_contacts:
            problems.append(f"{v}: arm touched an obstacle ({mv.first_contact})")
        if mv.min_clearance_m is not None and mv.min_clearance_m <= 0:
            problems.append(f"{v}: tool tip inside an obstacle")
        if v in ("smc_fuzzy", "smc"):
            ss = np.asarray(mv.steady_state_max_axis_error_m)
            if (ss > bound).any():
                problems.append(
                    f"{v}: steady-state error {(ss * 1e3).round(3).tolist()} mm exceeds "
                    f"phi/alpha {np.round(bound * 1e3, 3).tolist()} mm"
                )
            if mv.max_error_m * 1e3 > config.max_error_mm:
                problems.append(
                    f"{v}: max error {mv.max_error_m * 1e3:.2f} mm > {config.max_error_mm:g} mm"
                )
    if "smc_fuzzy" in per_variant and "smc" in per_variant:
        gain = per_variant["smc"].rms_error_m / max(per_variant["smc_fuzzy"].rms_error_m, 1e-15)
        report.fuzzy_rms_reduction_ratio = gain
        if gain <= 1.0:
            problems.append("the fuzzy compensation did not lower the RMS error")
    metrics = report.to_dict()
    summary = _summary(config, report)
    summary.extend(f"FAIL: {p}" for p in problems)
    files: list[Path] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        files.extend(_write_csv(out_dir, reference, runs, per_variant))
        files.extend(_plot(out_dir, config, reference, runs))
    return ScenarioResult(
        name=config.name, metrics=metrics, summary=summary, ok=not problems, files=files
    )


def _summary(config: FuzzySmcConfig, report: FuzzySmcReport) -> list[str]:
    lines = [
        f"fuzzy sliding-mode control, {config.duration:g} s at {config.timestep * 1e3:g} ms, "
        f"{report.fuzzy_rules} fuzzy rules, payload {config.plant.payload_mass:g} kg unknown, "
        f"|xi| = {report.disturbance_bound_n:.1f} N",
        f"{'variant':<10} {'RMS mm':>9} {'max mm':>9} {'steady mm':>10} {'TV Nm/s':>9} "
        f"{'ctrl us':>8} {'mj us':>7}",
    ]
    for v, mv in report.variants.items():
        lines.append(
            f"{v:<10} {mv.rms_error_m * 1e3:9.4f} {mv.max_error_m * 1e3:9.4f} "
            f"{mv.steady_state_error_m * 1e3:10.4f} {mv.torque_variation_nm_s:9.1f} "
            f"{mv.control_step_us:8.1f} {mv.mujoco_step_us:7.1f}"
        )
    k = np.asarray(config.smc.k)
    lines.append(
        f"Eq. 3.64 (corrected): k = {k.min():g} m/s^2 vs alpha_B |xi| = "
        f"{report.switching_gain_required_m_s2:.2f} m/s^2; guaranteed steady-state bound "
        f"phi/alpha = {max(report.guaranteed_steady_state_bound_m) * 1e3:.2f} mm"
    )
    if report.fuzzy_rms_reduction_ratio is not None:
        lines.append(
            f"fuzzy compensation lowers the RMS error {report.fuzzy_rms_reduction_ratio:.1f}x"
        )
    return lines


def _write_csv(
    out_dir: Path,
    reference: Reference,
    runs: Mapping[str, VariantRun],
    per_variant: Mapping[str, FuzzySmcVariantReport],
) -> list[Path]:
    if not runs:
        return []
    n = next(iter(runs.values())).t.shape[0]
    header = ["t", "xd_x", "xd_y", "xd_z"]
    columns = [reference.t[:n], *reference.x[:n].T]
    for v, r in runs.items():
        header += [f"{v}_{c}" for c in ("x", "y", "z", "ex", "ey", "ez", "sx", "sy", "sz")]
        header += [f"{v}_tau{j + 1}" for j in range(7)]
        columns += [*r.x.T, *r.error.T, *r.sliding.T, *r.tau.T]
    series = out_dir / "fuzzy_smc_timeseries.csv"
    np.savetxt(
        series, np.column_stack(columns), delimiter=",", header=",".join(header), comments=""
    )
    table = out_dir / "fuzzy_smc_errors.csv"
    keys = (
        "rms_error_m",
        "max_error_m",
        "steady_state_error_m",
        "torque_variation_nm_s",
        "torque_saturation_fraction",
        "min_clearance_m",
        "obstacle_contacts",
        "control_step_us",
        "mujoco_step_us",
    )
    with table.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["variant", *keys])
        for v, mv in per_variant.items():
            row = mv.to_dict()
            writer.writerow([v, *(row.get(key, "") for key in keys)])
    return [series, table]


def _plot(
    out_dir: Path, config: FuzzySmcConfig, reference: Reference, runs: Mapping[str, VariantRun]
) -> list[Path]:
    from matplotlib.figure import Figure

    if not runs:
        return []
    files = []
    fig = Figure(figsize=(11, 7), layout="constrained")
    ax_e, ax_s = fig.subplots(2, 1, sharex=True)
    for v, r in runs.items():
        ax_e.semilogy(r.t, np.maximum(np.linalg.norm(r.error, axis=1) * 1e3, 1e-4), lw=1, label=v)
    ax_e.set(ylabel="|X - X_d| [mm]", title=f"{config.name}: tracking error (Fig. 3.15b)")
    ax_e.legend()
    phi = float(np.asarray(config.smc.phi).max())
    for v, r in runs.items():
        if v != "pd":
            peak = np.abs(r.sliding).max(axis=1)
            ax_s.semilogy(r.t, np.maximum(peak, 1e-7), lw=1, label=v)
    ax_s.axhline(phi, color="k", ls="--", lw=0.8, label="boundary layer phi")
    ax_s.set(xlabel="t [s]", ylabel="max_i |S_i| [m/s]", title="sliding variable")
    ax_s.legend()
    path = out_dir / "fuzzy_smc_error.png"
    fig.savefig(path, dpi=120)
    files.append(path)

    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    for demo in reference.demos:
        ax.plot(*demo.T, color="0.7", lw=0.8)
    ax.plot(*reference.free_path.T, "k:", lw=1, label="DMP without obstacles")
    ax.plot(*reference.x.T, "r-", lw=1.5, label="reference (DMP with obstacles)")
    for v, r in runs.items():
        ax.plot(*r.x.T, "--", lw=1, label=f"executed: {v}")
    for c, rad in zip(reference.centres, reference.radii, strict=True):
        ax.plot_wireframe(*sphere_mesh(c, float(rad)), color="tab:orange", lw=0.4)
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="tool-tip paths (Fig. 3.15a)")
    ax.set_aspect("equal")
    ax.view_init(elev=15.0, azim=-20.0)
    ax.legend(fontsize=8)
    path = out_dir / "fuzzy_smc_path.png"
    fig.savefig(path, dpi=120)
    files.append(path)
    return files
