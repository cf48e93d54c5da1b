"""Typed reports: what ``metrics.json`` says, as dataclasses with one naming convention.

Every report is a dataclass deriving from :class:`Report`; :meth:`Report.to_dict`
turns it into the JSON object written to ``metrics.json`` (via
:func:`hocil.io.to_jsonable`: non-finite floats become ``null``).

Naming convention (checked by :func:`check_key` and ``tests/test_report.py``)
------------------------------------------------------------------------------
* SI units, with the unit as the key's suffix wherever the value has one:
  ``_m``, ``_s``, ``_m_s`` (m/s), ``_rad``, ``_rad_s``, ``_n`` (N), ``_nm``
  (N m), ``_hz``, ``_us`` (microseconds, for solver and step times only),
  ``_kg`` ...; never ``_mm`` or ``_ms``.
* Dimensionless values say what they are: ``_fraction``, ``_ratio``,
  ``_count`` or a plain count noun (``periods``, ``replans``).
* Words are spelled out: ``steady_state_...``, not ``ss_...``.

Fields that only some runs have (a differential drive's segments, the
certificate's failure time) are declared with :func:`optional` and left out
of the JSON when they are None, so the files of different runs differ only
by what happened in them.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any

from hocil.io import to_jsonable

#: Key fragments the convention forbids, with the spelling to use instead.
FORBIDDEN_KEY_PARTS: dict[str, str] = {
    r"_mm$": "metres (_m)",
    r"_mm_": "metres (_m)",
    r"_ms$": "seconds (_s)",
    r"(^|_)ss_": "steady_state_",
    r"_deg$": "radians (_rad)",
}


def check_key(key: str) -> None:
    """Raise ``ValueError`` if a metrics key breaks the naming convention."""
    for pattern, instead in FORBIDDEN_KEY_PARTS.items():
        if re.search(pattern, key):
            raise ValueError(f"metrics key {key!r} breaks the naming convention: use {instead}")


def optional(default: Any = None) -> Any:
    """A report field left out of :meth:`Report.to_dict` while it is None."""
    return dataclasses.field(default=default, metadata={"optional": True})


def nested(factory: Any) -> Any:
    """A report field holding another report (or a mapping), written as a JSON object."""
    return dataclasses.field(default_factory=factory)


class Report:
    """Base of the typed reports: a dataclass that writes itself as JSON data."""

    def to_dict(self) -> dict[str, Any]:
        """The report as a JSON-ready ``dict`` (field order; optional None fields left out)."""
        if not dataclasses.is_dataclass(self):
            raise TypeError(f"{type(self).__name__} must be a dataclass to be a Report")
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            out[f.name] = to_jsonable(value)
        return out


def walk_keys(data: Any, prefix: str = "") -> list[str]:
    """Every key of nested JSON data, as dotted paths (for convention checks)."""
    keys: list[str] = []
    if isinstance(data, dict):
        for k, v in data.items():
            path = f"{prefix}.{k}" if prefix else str(k)
            keys.append(path)
            keys += walk_keys(v, path)
    elif isinstance(data, list):
        for v in data:
            keys += walk_keys(v, prefix)
    return keys


def check_keys(data: Any) -> None:
    """Raise ``ValueError`` naming the first key of ``data`` that breaks the convention."""
    for path in walk_keys(data):
        check_key(path.rsplit(".", 1)[-1])


# --------------------------------------------------------------------------- planning
# (PlanReport: the planning part of metrics.json, filled by hocil_plan.pipeline)


@dataclasses.dataclass
class PathCostReport(Report):
    """Path lengths in configuration space (Euclidean over rad and m), per stage.

    Attributes
    ----------
    planner : float or None
        The planner's path; None if unsolved.
    shortcut : float or None
        After shortcutting (the planner's path if shortcutting is off).
    drive : float or None
        The differential drive's turn/drive conversion (drives only).
    """

    planner: float | None
    shortcut: float | None = None
    drive: float | None = optional()


@dataclasses.dataclass
class PlanReport(Report):
    """``metrics.json`` of ``hocil plan`` (and the planning part of ``hocil run``'s).

    The first block is written for every run; the rest as far as the run got
    (shortcut, drive conversion, time parameterisation, verification).

    Attributes
    ----------
    world : str
        The world file.
    solved : bool
        A certified trajectory was produced.
    status : str
        A :class:`hocil_plan.planning.PlanStatus` value.
    planner : str
    seed : int
    time_limit_s, planning_time_s : float
        Budget and wall time of the planner (of the last replan), s.
    first_solution_time_s : float or None
        Time to the first solution, s.
    path_cost : PathCostReport
    collision_checks : int
        Configurations checked while planning (every replan).
    motion_resolution : float
        Motion-check resolution of the last plan, configuration units.
    replans : int
        Replans at a finer resolution after a path failed its certificate.
    progress : list of [float, float]
        ``[time_s, best_cost]`` at each improvement.
    start, goal : list of float
        The resolved configurations.
    joint_names : list of str
    base_motion : str
        ``differential``, ``holonomic`` or ``fixed``.
    waypoints : int
        Waypoints of the shortcut path.
    path_certified : bool
        The planner's path passed its conservative-advancement certificate.
    drive_conversion_s : float
        Wall time of the turn/drive conversion, s (drives only, as below).
    drive_subdivided_edges, drive_reversed_edges : int
        Edges the conversion split, and edges driven backwards.
    nonholonomic_error : str
        Why the path cannot be driven (status ``not drivable``).
    drive_segments : int
    drive_segment_kinds : list of str
        ``turn`` or ``drive`` per rest-to-rest segment.
    drive_waypoints : int
    path_fine_check_ok : bool
        The timed waypoints' path passed the independent 5 mm/mrad check.
    time_parameterization_s : float
        Wall time of TOPPRA and its checks, s.
    nonholonomic_violation_max_m_s : float
        Largest lateral velocity of the drive's mount point, m/s.
    wheel_velocity_max_rad_s : float
    min_clearance_m : float
        Smallest clearance along the trajectory samples, m.
    min_clearance_pair : list of str
        The two bodies of that clearance.
    certified_collision_free : bool
        The trajectory's chords passed the certificate.
    certificate_tolerance_m : float
        Clearance each chord had to keep, m.
    certificate_time_s : float
    certificate_failed_at_s : float
        Time of the first uncertified chord, s (only if it failed).
    duration_s : float
        Duration of the trajectory, s.
    max_velocity_ratio, max_acceleration_ratio : float
        Densely sampled ``|qd| / limit`` and ``|qdd| / limit``.
    timing_gridpoints, timing_dense_samples, timing_refinements : int
        TOPPRA gridpoints, dense-check samples and waypoint refinements.
    timing_margin_m : float
        Clearance the spline of the time parameterisation is held to, m: the
        planner's ``clearance``, or half the clearance the certified path
        itself keeps where that is less (the spline converges to the path).
    collision_checks_total : int
        Configurations checked by the whole run.
    """

    world: str
    solved: bool
    status: str
    planner: str
    seed: int
    time_limit_s: float
    planning_time_s: float
    first_solution_time_s: float | None
    path_cost: PathCostReport
    collision_checks: int
    motion_resolution: float
    replans: int
    progress: list[list[float]]
    start: list[float]
    goal: list[float]
    joint_names: list[str]
    base_motion: str
    waypoints: int | None = optional()
    path_certified: bool | None = optional()
    drive_conversion_s: float | None = optional()
    drive_subdivided_edges: int | None = optional()
    drive_reversed_edges: int | None = optional()
    nonholonomic_error: str | None = optional()
    drive_segments: int | None = optional()
    drive_segment_kinds: tuple[str, ...] | None = optional()
    drive_waypoints: int | None = optional()
    path_fine_check_ok: bool | None = optional()
    time_parameterization_s: float | None = optional()
    nonholonomic_violation_max_m_s: float | None = optional()
    wheel_velocity_max_rad_s: float | None = optional()
    min_clearance_m: float | None = optional()
    min_clearance_pair: tuple[str, str] | None = optional()
    certified_collision_free: bool | None = optional()
    certificate_tolerance_m: float | None = optional()
    certificate_time_s: float | None = optional()
    certificate_failed_at_s: float | None = optional()
    duration_s: float | None = optional()
    max_velocity_ratio: float | None = optional()
    max_acceleration_ratio: float | None = optional()
    timing_gridpoints: int | None = optional()
    timing_dense_samples: int | None = optional()
    timing_refinements: int | None = optional()
    timing_margin_m: float | None = optional()
    collision_checks_total: int | None = optional()


# --------------------------------------------------------------------------- tracking
@dataclasses.dataclass
class TrackerSettings(Report):
    """The controller's parameters in ``metrics.json`` (``tracker``).

    Attributes
    ----------
    k1, beta : float
        Feedback gain of Eq. (2.103) and position-limit gain of Eq. (2.100), 1/s.
    c0, c1, c2 : float
        Weights of Eqs. (2.104) and (2.107).
    infinity_norm, slack : bool
        The variant switches.
    """

    k1: float
    beta: float
    c0: float
    c1: float
    c2: float
    infinity_norm: bool
    slack: bool


@dataclasses.dataclass
class TrackingReport(Report):
    """The tracking part of ``metrics.json`` (``hocil run``).

    Filled by :func:`hocil_control.tracking.tracking_report`. Statistics of
    an empty window are None. ``tnn_*`` are set only for the TNN and the
    ``solver_agreement_*`` only with ``--check-solver``; they are written as
    ``null`` otherwise (the keys are the same for every run). The
    executor's own figures (``executor_steps``, ``mujoco_*``) follow the
    fields, then ``robot_obstacle_contacts`` (MuJoCo only, else ``null``).

    Attributes
    ----------
    tracked : bool
        No fault stopped the run.
    fault : str or None
        The fault's message.
    source, solver, executor : str
        The registered names used.
    control_rate_hz : float
        Control frequency.
    periods : int
        Control periods tracked.
    ee_error_max_m, ee_error_rms_m, ee_error_final_m : float or None
        End-effector error ``||r - r_d||`` over the run, m.
    steady_state_from_s : float
        Start of the steady-state window, s.
    ee_error_steady_max_m, ee_error_steady_rms_m : float or None
        The error in the steady-state window, m.
    slack_active_fraction : float or None
        Fraction of periods with ``||w|| > slack_threshold_m_s``.
    slack_threshold_m_s, slack_max_m_s : float or None
        That threshold and the largest ``||w||``, m/s.
    joint_limit_violations : int
        Periods with a joint outside its position or velocity limits.
    varsigma_max_rad_s, joint_speed_max_rad_s : float or None
        Largest ``varsigma`` and ``|theta_dot_i|``, rad/s.
    solver_time_median_us, solver_time_p99_us : float or None
        Both stages' solve time per period, us.
    control_step_median_us, control_step_p99_us : float or None
        The whole control step (Jacobian, build, solve), us.
    solver_iterations_median : float or None
        Iterations or network steps per period.
    solver_warnings : int
        Periods whose solver residual or KKT error exceeded the warning tolerance.
    tnn_residual_max, tnn_kkt_error_max : float or None
        The TNN's largest constraint violation and KKT error.
    solver_agreement_max_rad_s, solver_agreement_steady_max_rad_s : float or None
        Largest disagreement with the check solver, rad/s.
    plan_deviation_max, plan_deviation_rms : float or None
        ``|q - q_ref(tau)|`` over the periods and the planning coordinates
        (rad, or m for the base position; the heading wrapped), for a source
        with a joint-space reference (None otherwise).
    plan_deviation_coordinate : str or None
        The coordinate of ``plan_deviation_max``.
    time_scaling_min : float
        Smallest rate ``s_dot`` of the reference clock (1: never slowed).
    extra_duration_s : float
        How much longer the run took than the reference, s.
    reference_completed : bool
        The reference clock reached the reference's end.
    damper_nearest_distance_m : float or None
        Smallest distance the velocity dampers saw (within their influence
        distance), m; None without dampers or when nothing came that close.
    tracker : TrackerSettings
        The controller's parameters.
    executor_metrics : dict
        The executor's figures, merged into the top level of the JSON.
    robot_obstacle_contacts : int or None
        Robot-obstacle contacts (MuJoCo executor only).
    """

    tracked: bool
    fault: str | None
    source: str
    solver: str
    executor: str
    control_rate_hz: float
    periods: int
    ee_error_max_m: float | None
    ee_error_rms_m: float | None
    ee_error_final_m: float | None
    steady_state_from_s: float
    ee_error_steady_max_m: float | None
    ee_error_steady_rms_m: float | None
    slack_active_fraction: float | None
    slack_threshold_m_s: float
    slack_max_m_s: float | None
    joint_limit_violations: int
    varsigma_max_rad_s: float | None
    joint_speed_max_rad_s: float | None
    solver_time_median_us: float | None
    solver_time_p99_us: float | None
    control_step_median_us: float | None
    control_step_p99_us: float | None
    solver_iterations_median: float | None
    solver_warnings: int
    tnn_residual_max: float | None
    tnn_kkt_error_max: float | None
    solver_agreement_max_rad_s: float | None
    solver_agreement_steady_max_rad_s: float | None
    plan_deviation_max: float | None
    plan_deviation_rms: float | None
    plan_deviation_coordinate: str | None
    time_scaling_min: float
    extra_duration_s: float
    reference_completed: bool
    damper_nearest_distance_m: float | None
    tracker: TrackerSettings
    executor_metrics: dict[str, Any] = dataclasses.field(default_factory=dict)
    robot_obstacle_contacts: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: the fields, the executor's figures, then the contacts."""
        out = super().to_dict()
        contacts = out.pop("robot_obstacle_contacts")
        out.update(out.pop("executor_metrics"))
        out["robot_obstacle_contacts"] = contacts
        return out


# --------------------------------------------------------------------------- scenarios
# (the scenario reports: written by hocil.scenarios.save_result)


@dataclasses.dataclass
class RamisControllerReport(Report):
    """One controller's figures in a RAMIS scenario's ``metrics.json`` (``controllers.<name>``).

    Filled by :func:`hocil_control.scenarios.ramis.controller_report`. The
    steady state is ``t >= settle_time_s``.

    Attributes
    ----------
    ee_error_steady_max_m, ee_error_steady_rms_m : float
        Tool-tip error ``E_end`` in the steady state, m.
    rcm_error_steady_max_m, rcm_error_steady_rms_m : float
        ``||E_rcm||`` (Eq. 2.34) in the steady state, m.
    ee_error_max_m, rcm_error_max_m : float
        The same over the whole run, m.
    mu_mean, mu_min, mu_final : float
        Manipulability ``mu = sqrt(det(J_T J_T^T))`` (Eq. 2.38), m^3.
    convergence_time_s : float or None
        First time after which both errors stay within the bounds.
    solve_time_median_us, solve_time_p95_us : float
        Solver time per period (not the kinematics), us.
    iterations_median : float
        Solver iterations or network steps per period.
    residual_median, residual_max : float or None
        The solver's residual (:attr:`hocil_control.qp.SolverResult.residual`).
    not_converged_periods, soft_periods, scaled_periods : int
        Periods an online solver had not converged, the exact QP fell back to
        the soft QP, the null-space command was scaled into the box.
    max_velocity_ratio : float
        Largest ``|q_dot_i| / q_dot_max_i``.
    merged_bound_violation_rad_s : float
        Largest excess of the command over the merged bounds, rad/s.
    position_margin_min_rad : float
        Smallest distance of a joint to its position limits, rad.
    rcm_along_min_fraction, rcm_along_max_fraction : float
        Position of the RCM along the shaft (0 at the tool base, 1 at the tip).
    scene_collision_samples : int
        Sampled periods with the arm touching the table or the patient.
    first_collision : str
        The first contact, or empty.
    h0_max_min : float
        Smallest convexity bound of ``h0`` seen (sampled).
    limits_ok, rcm_inside_tool, errors_ok : bool
        The criteria: joint limits and speeds held; the RCM stayed on the
        shaft; both steady-state errors within the bounds.
    solve_time_ratio : float or None
        Median solver time over the reference's (when it ran).
    passed : bool
        Safe, and within the bounds if judged.
    """

    ee_error_steady_max_m: float
    ee_error_steady_rms_m: float
    rcm_error_steady_max_m: float
    rcm_error_steady_rms_m: float
    ee_error_max_m: float
    rcm_error_max_m: float
    mu_mean: float
    mu_min: float
    mu_final: float
    convergence_time_s: float | None
    solve_time_median_us: float
    solve_time_p95_us: float
    iterations_median: float
    residual_median: float | None
    residual_max: float | None
    not_converged_periods: int
    soft_periods: int
    scaled_periods: int
    max_velocity_ratio: float
    merged_bound_violation_rad_s: float
    position_margin_min_rad: float
    rcm_along_min_fraction: float
    rcm_along_max_fraction: float
    scene_collision_samples: int
    first_collision: str
    h0_max_min: float
    limits_ok: bool
    rcm_inside_tool: bool
    errors_ok: bool
    solve_time_ratio: float | None = optional()
    passed: bool = False


@dataclasses.dataclass
class RamisReport(Report):
    """A RAMIS scenario's ``metrics.json`` (after the scenario's name, type, file and ok).

    Attributes
    ----------
    task : str
        ``"sinusoid"`` or ``"angle"``.
    duration_s, dt_s, settle_time_s : float
        Run length, control period and start of the steady state, s.
    rcm_m : list of float
        The incision, m.
    ee_tolerance_m, rcm_tolerance_m : float
        The steady-state bounds, m.
    judged : list of str
        Controllers whose errors decide the result.
    q0_rad : list of float
        The initial configuration, rad.
    controllers : dict
        Per controller, a :class:`RamisControllerReport`.
    """

    task: str
    duration_s: float
    dt_s: float
    rcm_m: list[float]
    settle_time_s: float
    ee_tolerance_m: float
    rcm_tolerance_m: float
    judged: list[str]
    q0_rad: list[float]
    controllers: dict[str, RamisControllerReport]


@dataclasses.dataclass
class OpSwabControllerReport(Report):
    """One controller's figures in the OP-swab scenario's ``metrics.json``.

    Filled by :func:`hocil_control.scenarios.op_swab.run_report`. The steady
    state starts at ``steady_state_start_s``. SI units throughout (the MPA's
    pressure in Pa, the strain gauge's voltage in V, forces in N).

    Attributes
    ----------
    ee_error_max_m, ee_error_steady_max_m, ee_error_steady_rms_m : float
        Swab-tip error over the run and in the steady state, m.
    occ_error_max_m, occ_error_steady_max_m : float
        ``||E_occ||`` (Eq. 2.17), m.
    convergence_time_s : float or None
        First time the tip error stays below the convergence tolerance.
    occ_along_min_fraction, occ_along_max_fraction : float
        Position of the OCC point along the rod (0 at the servo, 1 at the MPA).
    mouth_ratio_max : float
        Where the rod crosses the mouth plane, relative to the opening (< 1: clear).
    positions_within_limits, velocities_within_bounds : bool
        The limits held at every period.
    min_position_margin_fraction : float
        Smallest distance to a position limit, relative to the range.
    max_velocity_ratio : float
        Largest ``|q_dot_i| / q_dot_max_i``.
    bound_excess_max : float
        Largest excess of the solver's raw output over the merged box,
        in the joints' units per second.
    pressure_min_pa, pressure_max_pa : float
        MPA pressure range along the run, Pa.
    no_load_voltage_range_v : list of float
        The strain gauge's no-load voltage range ``U_{F=0}(P)``, V.
    uncompensated_force_error_max_n : float
        Largest force error a reading without pressure compensation would
        report, N (Eq. 2.7).
    solve_time_median_us, solve_time_p99_us : float
        Solver time per period (settling excluded), us.
    settle_time_s : float
        Wall time of a network's settling from rest, s (0 without).
    settle_iterations : int
        Its network steps.
    residual_median, residual_max : float or None
        The solver's residual.
    iterations_median : float
        Solver iterations or network steps per period.
    infeasible_periods : int
        Periods the exact QP fell back to Eq. (2.22).
    self_collisions : int
        Self-collisions found on the checked periods.
    wall_time_s : float
        Wall time of the run, s.
    """

    ee_error_max_m: float
    ee_error_steady_max_m: float
    ee_error_steady_rms_m: float
    occ_error_max_m: float
    occ_error_steady_max_m: float
    convergence_time_s: float | None
    occ_along_min_fraction: float
    occ_along_max_fraction: float
    mouth_ratio_max: float
    positions_within_limits: bool
    velocities_within_bounds: bool
    min_position_margin_fraction: float
    max_velocity_ratio: float
    bound_excess_max: float
    pressure_min_pa: float
    pressure_max_pa: float
    no_load_voltage_range_v: list[float]
    uncompensated_force_error_max_n: float
    solve_time_median_us: float
    solve_time_p99_us: float
    settle_time_s: float
    settle_iterations: int
    residual_median: float | None
    residual_max: float | None
    iterations_median: float
    infeasible_periods: int
    self_collisions: int
    wall_time_s: float


@dataclasses.dataclass
class OpSwabReport(Report):
    """The OP-swab scenario's ``metrics.json`` (after the scenario's name, type, file and ok).

    Attributes
    ----------
    controllers : dict
        Per controller, an :class:`OpSwabControllerReport`.
    dt_s, duration_s, steady_state_start_s : float
        Control period, run length and start of the steady state, s.
    ee_error_bound_m, occ_error_bound_m : float
        The acceptance bounds, m.
    waypoints_m : list
        Palate, left and right tonsil, m.
    occ_point_m : list of float
        The oral cavity centre, m.
    failures : list of str
        The criteria that failed.
    """

    controllers: dict[str, OpSwabControllerReport]
    dt_s: float
    duration_s: float
    steady_state_start_s: float
    ee_error_bound_m: float
    occ_error_bound_m: float
    waypoints_m: list[list[float]]
    occ_point_m: list[float]
    failures: list[str] = dataclasses.field(default_factory=list)


@dataclass
class FuzzySmcVariantReport(Report):
    """One controller variant of the ``fuzzy_smc`` scenario (Sec. 3.2.3, Fig. 3.15).

    Errors are norms of ``X - X_d`` of the tool tip over the run, m; the
    steady state is the last ``steady_window`` s.
    """

    rms_error_m: float
    max_error_m: float
    steady_state_error_m: float
    steady_state_max_axis_error_m: list[float]
    #: Total variation of the applied torques per second (chattering), N m/s.
    torque_variation_nm_s: float
    torque_saturation_fraction: float
    #: Largest ``||Theta||_F`` of the fuzzy system (never above ``M_Theta``), m/s^2.
    theta_norm_max_m_s2: float
    obstacle_contacts: int
    control_step_us: float
    mujoco_step_us: float
    #: Largest ``||B_x^{-1}||`` of the nominal model seen along the run, 1/kg.
    alpha_b_per_kg: float
    first_contact: list[Any] | None = optional()
    #: Smallest distance of the tool tip to an obstacle surface, m.
    min_clearance_m: float | None = optional()
    #: First time ``|S_i| <= phi_i`` on every axis (SMC variants), s.
    layer_entry_s: float | None = optional()
    layer_fraction_after_entry: float | None = optional()
    max_sliding_after_entry_m_s: float | None = optional()


@dataclass
class FuzzySmcReport(Report):
    """The ``fuzzy_smc`` scenario's ``metrics.json`` (after the common header)."""

    variants: dict[str, FuzzySmcVariantReport]
    failed_variants: dict[str, str]
    alpha_b_per_kg: float
    #: ``||xi||``, the disturbance bound, N.
    disturbance_bound_n: float
    #: The corrected Eq. (3.64) needs ``k_i > alpha_B ||xi||``, m/s^2.
    switching_gain_required_m_s2: float
    switching_gain_m_s2: list[float]
    switching_gain_condition_met: bool
    #: ``phi / alpha`` per axis, the guaranteed steady-state error, m.
    guaranteed_steady_state_bound_m: list[float]
    fuzzy_rules: int
    problems: list[str]
    reference_min_clearance_m: float | None = optional()
    #: RMS error of ``smc`` over that of ``smc_fuzzy``.
    fuzzy_rms_reduction_ratio: float | None = optional()
