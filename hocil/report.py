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
    collision_checks_total: int | None = optional()


# --------------------------------------------------------------------------- tracking
# (TrackingReport: the tracking part of metrics.json, filled by hocil_control.tracking)


# --------------------------------------------------------------------------- scenarios
# (the scenario reports: written by hocil.scenarios.save_result)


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
