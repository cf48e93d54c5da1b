"""Plan (or generate), track and execute: the pipeline behind ``hocil run``.

World -> TrajectorySource (planner, predefined curve, learned model) -> TaskTrajectory
-> Tracker (hierarchical QP + solver) -> Executor (kinematic or MuJoCo)
-> report (``tracking.csv``, ``metrics.json``, plots).

Python API::

    from hocil_plan.world import load_world
    from hocil_control.run import RunConfig, run_world, save_run

    world = load_world("worlds/default.yaml")
    outcome = run_world(world, RunConfig(solver="reference", executor="kinematic"))
    save_run(outcome, "out/default")
    print(outcome.metrics["ee_error_max_m"])

Learned sources (``source="dmp"`` or ``"ds"``, :mod:`hocil_learn`): a DMP or
a GMM dynamical system, fitted on the fly to demonstration files
(``demos=...``), loaded from a model file (``model_file=...``) or given
fitted (``model=...``), is configured to start at the end effector of the
world's start configuration and to end at the world's goal end-effector
position (the forward kinematics of a goal configuration), and rolled out by
:class:`hocil_learn.source.LearnedSource`::

    config = RunConfig(source="dmp", demos=("demos.csv",), solver="reference")
    outcome = run_world(load_world("worlds/empty_room.yaml"), config)
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocil_control.executors import Executor, KinematicExecutor
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.references import (
    JointTrajectorySource,
    TaskTrajectory,
    TrajectorySource,
    circle_source,
    figure8_source,
)
from hocil_control.solvers import ReferenceSolver, StageSolver
from hocil_control.tracker import Tracker, TrackerConfig
from hocil_plan.errors import ControlError
from hocil_plan.world import World

log = logging.getLogger(__name__)

SOURCES = ("planner", "circle", "figure8", "dmp", "ds")
#: Sources that roll out a learned model (:mod:`hocil_learn`).
LEARNED_SOURCES = ("dmp", "ds")
#: The model kind fitted to ``RunConfig.demos`` when ``learner`` is not given.
DEFAULT_LEARNER = {"dmp": "enhanced-dmp", "ds": "stable-ds"}
SOLVERS = ("tnn", "reference")
EXECUTORS = ("kinematic", "mujoco")
#: Time after which the error counts as steady state for the predefined
#: curves, s: the zero pose starts 0.5 m above the reference and the
#: feedback of Eq. (2.103) with k1 = 10 needs a few seconds to bring the arm
#: down and align the base.
CURVE_WARMUP = 5.0


@dataclass(frozen=True)
class RunConfig:
    """Options of one plan-and-execute run.

    Attributes
    ----------
    source : str
        ``planner``, ``circle``, ``figure8``, or a learned source: ``dmp``
        (a DMP) or ``ds`` (a GMM dynamical system).
    solver : str
        ``tnn`` or ``reference``.
    executor : str
        ``kinematic`` or ``mujoco``.
    check_solver : bool
        Also solve every period's QPs with the other solver and record the
        disagreement.
    tracker : TrackerConfig
        Controller parameters.
    curve_period : float, optional
        ``T_s`` of a predefined curve, s (default: the documented one).
    duration : float, optional
        Run length for a predefined curve, s (default ``T_s``), or the
        roll-out length of a learned source, s (default: until it settles
        at the goal, see :mod:`hocil_learn.source`).
    planner, time_limit, seed : optional
        Overrides of the world's planner settings (source ``planner``).
    warmup : float, optional
        Start of the steady-state window, s (default: 5 s for curves, 0 for
        planned references, which start at the robot's own end effector).
    joint_reference : bool
        Steer the redundancy towards the planned configurations (planner
        source only); off, the tracker sees the end-effector reference alone,
        exactly as in the thesis.
    tnn_steps : int
        TNN network steps per control period (online mode).
    tnn_eps_x : float, optional
        The TNN output layer's time constant ``eps_x`` (default: TNNConfig's
        0.012; the thesis' 0.04 needs about 200 steps per period).
    demos : tuple of path
        Learned sources: demonstration files (:mod:`hocil_learn.demos`
        format, 3-D end-effector positions in world coordinates, m) to fit
        the model to.
    model_file : path, optional
        Learned sources: a model file saved by ``hocil learn`` or
        :func:`hocil_learn.io.save_model`, instead of ``demos``.
    model : object, optional
        Learned sources: an already fitted model, instead of ``demos``.
    learner : str, optional
        The model kind fitted to ``demos`` (:data:`hocil_learn.io.MODEL_KINDS`;
        default :data:`DEFAULT_LEARNER`).
    n_components, n_kernels : int, optional
        GMM components and DMP kernels of that fit (default per kind); the
        GMM's EM initialisation uses ``seed`` (default 0).
    """

    source: str = "planner"
    solver: str = "tnn"
    executor: str = "kinematic"
    check_solver: bool = False
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    curve_period: float | None = None
    duration: float | None = None
    planner: str | None = None
    time_limit: float | None = None
    seed: int | None = None
    warmup: float | None = None
    joint_reference: bool = True
    tnn_steps: int = 60
    tnn_eps_x: float | None = None
    demos: tuple[str | Path, ...] = ()
    model_file: str | Path | None = None
    model: Any = field(default=None, compare=False, repr=False)
    learner: str | None = None
    n_components: int | None = None
    n_kernels: int | None = None

    def __post_init__(self) -> None:
        if int(self.tnn_steps) < 1:
            raise ValueError(f"RunConfig.tnn_steps must be >= 1, got {self.tnn_steps}")
        eps_x = self.tnn_eps_x
        if eps_x is not None and not (math.isfinite(eps_x) and eps_x > 0):
            raise ValueError(f"RunConfig.tnn_eps_x must be positive, got {self.tnn_eps_x}")
        for name, allowed in (("source", SOURCES), ("solver", SOLVERS), ("executor", EXECUTORS)):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(
                    f"RunConfig.{name} = {value!r}; choose one of {', '.join(allowed)}"
                )
        self._check_learned()

    def _check_learned(self) -> None:
        """Validate the learned-source fields (all unset unless the source is learned)."""
        demos = (self.demos,) if isinstance(self.demos, (str, Path)) else tuple(self.demos)
        object.__setattr__(self, "demos", demos)
        fit_options = {
            "learner": self.learner,
            "n_components": self.n_components,
            "n_kernels": self.n_kernels,
        }
        if self.source not in LEARNED_SOURCES:
            given = [k for k in ("demos", "model_file", "model") if getattr(self, k)]
            given += [k for k, v in fit_options.items() if v is not None]
            if given:
                raise ValueError(
                    f"RunConfig.{given[0]} applies only to the learned sources "
                    f"({', '.join(LEARNED_SOURCES)}), not to source {self.source!r}"
                )
            return
        origins = [k for k, v in (("demos", self.demos), ("model_file", self.model_file)) if v] + (
            ["model"] if self.model is not None else []
        )
        if len(origins) != 1:
            raise ValueError(
                f"source {self.source!r} needs exactly one of demos (demonstration files), "
                f"model_file (a saved model) or model (a fitted one); got "
                f"{', '.join(origins) or 'none'}"
            )
        if origins[0] != "demos":
            given = [k for k, v in fit_options.items() if v is not None]
            if given:
                raise ValueError(
                    f"RunConfig.{given[0]} applies only when fitting to demos, "
                    f"not to a {origins[0]}"
                )
        from hocil_learn.io import MODEL_KINDS

        if self.learner is not None:
            if self.learner not in MODEL_KINDS:
                raise ValueError(
                    f"RunConfig.learner = {self.learner!r}; choose one of {', '.join(MODEL_KINDS)}"
                )
            family = MODEL_KINDS[self.learner].family
            if family != self.source:
                choices = [k for k, v in MODEL_KINDS.items() if v.family == self.source]
                raise ValueError(
                    f"learner {self.learner!r} is not a {self.source} learner; "
                    f"source {self.source!r} fits one of {', '.join(choices)}"
                )
        for name in ("n_components", "n_kernels"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
                raise ValueError(f"RunConfig.{name} must be an integer >= 1, got {value!r}")


@dataclass
class TrackingLog:
    """Per-period record of a tracking run (K periods, n joints).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Period start times, s.
    ee_reference : ndarray, shape (K, 3)
        ``r_d``, m.
    ee_actual : ndarray, shape (K, 3)
        End effector at the period start, m.
    joint_positions : ndarray, shape (K, n)
        Controlled joint positions (wheel angles, arm), rad.
    configuration : ndarray, shape (K, n_q)
        Planning-coordinate configuration, rad or m.
    command : ndarray, shape (K, n)
        Joint-velocity commands, rad/s.
    varsigma : ndarray, shape (K,)
        Infinity-norm variable, rad/s.
    slack_norm : ndarray, shape (K,)
        ``||w||``, m/s.
    solve_time : ndarray, shape (K,)
        Both QP solves, s.
    step_time : ndarray, shape (K,)
        Whole control step (Jacobian, build, solve), s.
    residual, kkt_error, agreement : ndarray, shape (K,)
        Solver diagnostics (NaN where unavailable).
    iterations : ndarray, shape (K,)
        Solver iterations or network steps per period.
    joint_names : tuple of str
        Controlled joint names, length n.
    """

    t: np.ndarray
    ee_reference: np.ndarray
    ee_actual: np.ndarray
    joint_positions: np.ndarray
    configuration: np.ndarray
    command: np.ndarray
    varsigma: np.ndarray
    slack_norm: np.ndarray
    solve_time: np.ndarray
    step_time: np.ndarray
    residual: np.ndarray
    kkt_error: np.ndarray
    agreement: np.ndarray
    iterations: np.ndarray
    joint_names: tuple[str, ...]

    @property
    def ee_error(self) -> np.ndarray:
        """``||r - r_d||`` per period, shape (K,), m."""
        return np.asarray(np.linalg.norm(self.ee_actual - self.ee_reference, axis=1))


@dataclass
class RunOutcome:
    """Everything a run produced."""

    world: World | None
    config: RunConfig
    trajectory: TaskTrajectory
    log: TrackingLog
    metrics: dict[str, Any]
    plan: Any = None
    executor_report: dict[str, Any] = field(default_factory=dict)
    error: ControlError | None = None
    mjcf_xml: str | None = None


def make_solver(
    name: str, diagnostics: bool = False, tnn_steps: int = 60, tnn_eps_x: float | None = None
) -> StageSolver:
    """A stage solver by name (``tnn`` or ``reference``; ``tnn_steps`` per period)."""
    if name == "reference":
        return ReferenceSolver(diagnostics=diagnostics)
    if name == "tnn":
        from hocil_control.tnn import TNNConfig
        from hocil_control.tnn_stage import TNNStageSolver

        config = TNNConfig(steps_per_period=int(tnn_steps))
        if tnn_eps_x is not None:
            config = dataclasses.replace(config, eps_x=float(tnn_eps_x))
        return TNNStageSolver(config)
    raise ValueError(f"unknown solver {name!r}; choose one of {', '.join(SOLVERS)}")


def make_executor(
    name: str, world: World | None, robot: ControlledRobot, initial: ControlState, dt: float
) -> Executor:
    """A kinematic or MuJoCo executor starting at ``initial``."""
    if name == "kinematic":
        return KinematicExecutor(robot, initial)
    if name == "mujoco":
        from hocil_control.mjcf import OpenFloor
        from hocil_control.mujoco_executor import MujocoExecutor

        scene = world if world is not None else OpenFloor()
        return MujocoExecutor(scene, robot, initial, timestep=min(dt, 1e-3))
    raise ValueError(f"unknown executor {name!r}; choose one of {', '.join(EXECUTORS)}")


def track(
    trajectory: TaskTrajectory,
    tracker: Tracker,
    executor: Executor,
    progress: Callable[[float, float], None] | None = None,
    use_joint_reference: bool = True,
) -> tuple[TrackingLog, ControlError | None]:
    """Run the tracker along ``trajectory``, one period per sample.

    If the trajectory carries a joint-space reference (the planner's) and
    ``use_joint_reference`` is set, the redundancy is steered towards it.

    Returns the log (truncated at a fault) and the fault, if any; a fault is
    not raised so the partial log can still be saved and inspected.
    """
    robot = tracker.robot
    K = trajectory.t.shape[0]
    n = robot.n
    n_q = robot.robot.n
    dt = trajectory.period
    if abs(dt - tracker.config.period) > 1e-12:
        raise ValueError(
            f"reference sampled every {dt} s but the tracker runs every {tracker.config.period} s"
        )
    arrays = {
        "ee_actual": np.full((K, 3), np.nan),
        "joint_positions": np.full((K, n), np.nan),
        "configuration": np.full((K, n_q), np.nan),
        "command": np.full((K, n), np.nan),
        "varsigma": np.full(K, np.nan),
        "slack_norm": np.full(K, np.nan),
        "solve_time": np.full(K, np.nan),
        "step_time": np.full(K, np.nan),
        "residual": np.full(K, np.nan),
        "kkt_error": np.full(K, np.nan),
        "agreement": np.full(K, np.nan),
        "iterations": np.zeros(K, dtype=np.int64),
    }
    fault: ControlError | None = None
    done = K
    last_report = time.perf_counter()
    state = executor.state
    q_ref, qd_ref = trajectory.q, trajectory.qd
    use_joints = use_joint_reference and q_ref is not None and qd_ref is not None
    for k in range(K):
        t = float(trajectory.t[k])
        joint_ref = (q_ref[k], qd_ref[k]) if use_joints else None  # type: ignore[index]
        try:
            step = tracker.step(state, trajectory.position[k], trajectory.velocity[k], t, joint_ref)
        except ControlError as exc:
            fault = exc
            done = k
            break
        arrays["ee_actual"][k] = step.ee_position
        arrays["joint_positions"][k] = robot.joint_positions(state)
        arrays["configuration"][k] = state.q
        arrays["command"][k] = step.command
        arrays["varsigma"][k] = step.varsigma
        arrays["slack_norm"][k] = math.sqrt(float(step.slack @ step.slack))
        arrays["solve_time"][k] = step.solve_time_s
        arrays["step_time"][k] = step.step_time_s
        arrays["residual"][k] = step.residual
        arrays["kkt_error"][k] = step.kkt_error
        arrays["agreement"][k] = step.agreement
        arrays["iterations"][k] = step.iterations
        try:
            state = executor.apply(step.command, dt)
        except ControlError as exc:
            fault = exc
            done = k + 1
            break
        if progress is not None and time.perf_counter() - last_report >= 1.0:
            last_report = time.perf_counter()
            progress(t, float(np.linalg.norm(step.ee_position - trajectory.position[k])))
    sl = slice(0, done)
    trimmed = {key: value[sl] for key, value in arrays.items()}
    tracking_log = TrackingLog(
        t=trajectory.t[sl],
        ee_reference=trajectory.position[sl],
        joint_names=robot.joint_names,
        **trimmed,
    )
    return tracking_log, fault


def tracking_metrics(
    tracking_log: TrackingLog,
    robot: ControlledRobot,
    config: RunConfig,
    warmup: float,
    executor_report: dict[str, Any],
    tracker: Tracker,
    fault: ControlError | None,
    slack_report_threshold: float = 1e-4,
) -> dict[str, Any]:
    """The tracking part of ``metrics.json``."""
    err = tracking_log.ee_error
    steady = tracking_log.t >= warmup
    joints = tracking_log.joint_positions
    tol = 1e-6
    over_position = (joints < robot.position_lower - tol) | (joints > robot.position_upper + tol)
    over_velocity = np.abs(tracking_log.command) > robot.velocity_limit * (1 + 1e-6) + 1e-9
    violations = int(np.count_nonzero(over_position.any(axis=1) | over_velocity.any(axis=1)))
    residual = tracking_log.residual[np.isfinite(tracking_log.residual)]
    agreement = tracking_log.agreement[np.isfinite(tracking_log.agreement)]
    agreement_steady = tracking_log.agreement[steady & np.isfinite(tracking_log.agreement)]
    step_us = tracking_log.step_time * 1e6
    solve_us = tracking_log.solve_time * 1e6

    def stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float | None:
        return float(fn(values)) if values.size else None

    metrics: dict[str, Any] = {
        "tracked": fault is None,
        "fault": str(fault) if fault is not None else None,
        "source": config.source,
        "solver": config.solver,
        "executor": config.executor,
        "control_rate_hz": tracker.config.control_rate,
        "periods": int(tracking_log.t.shape[0]),
        "ee_error_max_m": stat(err, np.max),
        "ee_error_rms_m": stat(err, lambda e: np.sqrt(np.mean(e**2))),
        "ee_error_final_m": float(err[-1]) if err.size else None,
        "steady_state_from_s": warmup,
        "ee_error_steady_max_m": stat(err[steady], np.max),
        "ee_error_steady_rms_m": stat(err[steady], lambda e: np.sqrt(np.mean(e**2))),
        "slack_active_fraction": stat(tracking_log.slack_norm > slack_report_threshold, np.mean),
        "slack_threshold_m_s": slack_report_threshold,
        "slack_max_m_s": stat(tracking_log.slack_norm, np.max),
        "joint_limit_violations": violations,
        "varsigma_max_rad_s": stat(tracking_log.varsigma, np.max),
        "joint_speed_max_rad_s": stat(np.abs(tracking_log.command), np.max),
        "solver_time_median_us": stat(solve_us, np.median),
        "solver_time_p99_us": stat(solve_us, lambda s: np.percentile(s, 99)),
        "control_step_median_us": stat(step_us, np.median),
        "control_step_p99_us": stat(step_us, lambda s: np.percentile(s, 99)),
        "solver_iterations_median": stat(tracking_log.iterations, np.median),
        "solver_warnings": tracker.warnings,
        "tnn_residual_max": stat(residual, np.max) if config.solver == "tnn" else None,
        "tnn_kkt_error_max": (
            stat(tracking_log.kkt_error[np.isfinite(tracking_log.kkt_error)], np.max)
            if config.solver == "tnn"
            else None
        ),
        "solver_agreement_max_rad_s": stat(agreement, np.max),
        "solver_agreement_steady_max_rad_s": stat(agreement_steady, np.max),
        "tracker": {
            "k1": tracker.config.k1,
            "beta": tracker.config.beta,
            "c0": tracker.config.weights.c0,
            "c1": tracker.config.weights.c1,
            "c2": tracker.config.weights.c2,
            "infinity_norm": tracker.config.options.infinity_norm,
            "slack": tracker.config.options.slack,
        },
    }
    metrics.update(executor_report)
    # Contacts between robot and obstacles exist only in the physics executor.
    metrics["robot_obstacle_contacts"] = executor_report.get("mujoco_robot_obstacle_contacts")
    return metrics


def executed_clearance(
    world: World, tracking_log: TrackingLog, every: float = 0.02
) -> dict[str, Any]:
    """Clearance of the executed motion, checked every ``every`` seconds.

    The tracker resolves the redundancy its own way and the base is
    nonholonomic, so the executed configurations are not the planned ones;
    this checks them with the planning collision model (margin 0, every
    robot-obstacle and self pair) instead of assuming the plan's certificate
    carries over.
    """
    from hocil_plan.collision import CollisionChecker

    checker = CollisionChecker(world.robot, world.obstacles, margin=0.0)
    dt = float(tracking_log.t[1] - tracking_log.t[0]) if tracking_log.t.shape[0] > 1 else every
    stride = max(1, round(every / dt))
    samples = tracking_log.configuration[::stride].copy()
    if world.robot.is_planar:
        samples[:, 2] = np.angle(np.exp(1j * samples[:, 2]))  # the model's yaw range is [-pi, pi]
    worst = None
    worst_k = 0
    for k, q in enumerate(samples):
        clearance = checker.min_clearance(q)
        if worst is None or clearance.distance < worst.distance:
            worst, worst_k = clearance, k
    assert worst is not None
    return {
        "executed_min_clearance_m": worst.distance,
        "executed_min_clearance_pair": list(worst.pair),
        "executed_min_clearance_t_s": float(tracking_log.t[worst_k * stride]),
        "executed_collision_free": bool(worst.distance > 0.0),
        "executed_check_period_s": stride * dt,
    }


def source_for(
    config: RunConfig,
    robot: ControlledRobot,
    plan_trajectory: Any = None,
    world: World | None = None,
) -> TrajectorySource:
    """The trajectory source a run config names (a learned source needs ``world``)."""
    if config.source in LEARNED_SOURCES:
        if world is None:
            raise ValueError(
                f"source {config.source!r} needs a world: the learned motion starts at the "
                "end effector of its start configuration and ends at its goal"
            )
        return learned_source(config, world, robot)
    if config.source == "circle":
        kwargs: dict[str, Any] = {"duration": config.duration}
        if config.curve_period is not None:
            kwargs["period"] = config.curve_period
        return circle_source(robot, **kwargs)
    if config.source == "figure8":
        kwargs = {"duration": config.duration}
        if config.curve_period is not None:
            kwargs["period"] = config.curve_period
        return figure8_source(robot, **kwargs)
    if plan_trajectory is None:
        raise ValueError("the planner source needs a planned trajectory")
    return JointTrajectorySource(robot, plan_trajectory.sample, plan_trajectory.duration)


def learned_model(config: RunConfig) -> Any:
    """The model of a learned source: given, loaded from a model file, or fitted to demos.

    Raises
    ------
    hocil_learn.io.ModelFileError
        If the model file is unusable.
    hocil_learn.demos.DemonstrationError
        If a demonstration file is unusable, or not 3-D.
    ValueError
        If the model is of the wrong family for the source (a DMP for
        ``ds``, a dynamical system for ``dmp``) or not 3-D, or the
        demonstrations cannot be fitted.
    """
    from hocil_learn.demos import DemonstrationError, load_demonstrations
    from hocil_learn.io import MODEL_KINDS, ModelFileError, fit_model, kind_of, load_model

    if config.model is not None:
        model, origin = config.model, "the given model"
    elif config.model_file is not None:
        model, origin = load_model(config.model_file), str(config.model_file)
    else:
        demos = load_demonstrations(list(config.demos))
        files = ", ".join(str(f) for f in config.demos)
        if demos[0].n_dims != 3:
            raise DemonstrationError(
                f"{files}: the demonstrations are {demos[0].n_dims}-D; source "
                f"{config.source!r} needs 3-D end-effector positions (m, world frame)"
            )
        kind = config.learner or DEFAULT_LEARNER[config.source]
        seed = 0 if config.seed is None else config.seed
        try:
            model = fit_model(
                kind,
                demos,
                np.random.default_rng(seed),
                n_components=config.n_components,
                n_kernels=config.n_kernels,
            )
        except DemonstrationError:
            raise
        except ValueError as exc:  # data the learner cannot fit, e.g. too few samples
            raise DemonstrationError(f"{files}: cannot fit {kind}: {exc}") from None
        origin = files
    try:
        kind = kind_of(model)
    except TypeError as exc:
        raise ValueError(f"source {config.source!r}: {exc}") from None
    if MODEL_KINDS[kind].family != config.source:
        wanted = [k for k, v in MODEL_KINDS.items() if v.family == config.source]
        message = (
            f"holds a model of kind {kind} ({type(model).__name__}); source "
            f"{config.source!r} runs {', '.join(wanted)}"
        )
        if config.model_file is not None:
            raise ModelFileError(config.model_file, message)
        raise ValueError(f"{origin} {message}")
    n_dims = getattr(model, "n_dims_", getattr(model, "n_features_in_", None))
    if n_dims != 3:
        message = f"the model is {n_dims}-D; source {config.source!r} needs 3-D positions"
        if config.model_file is not None:
            raise ModelFileError(config.model_file, message)
        raise ValueError(message)
    return model


def world_goal_position(world: World, robot: ControlledRobot) -> np.ndarray:
    """The world's goal end-effector position, shape (3,), m (FK of a goal configuration)."""
    goal = world.goal
    if goal.target is not None:
        return np.asarray(goal.target.position, dtype=float).copy()
    assert goal.configuration is not None  # a Query is a configuration or a target
    return robot.ee_position(robot.initial_state(np.asarray(goal.configuration, dtype=float)))


def learned_source(config: RunConfig, world: World, robot: ControlledRobot) -> Any:
    """A :class:`hocil_learn.source.LearnedSource` from the world's start to its goal.

    The start configuration is the world's (validated, or solved by IK as
    the planner does, with ``config.seed`` or the world's seed); the model
    starts at its end effector and is configured to end at
    :func:`world_goal_position`.
    """
    from hocil_learn.source import LearnedSource
    from hocil_plan.pipeline import make_checker, resolve_query

    model = learned_model(config)
    seed = int(config.seed if config.seed is not None else world.planner.seed)
    start = resolve_query(
        world, make_checker(world), world.start, "start", np.random.default_rng(seed)
    )
    return LearnedSource(
        model,
        start,
        robot,
        goal=world_goal_position(world, robot),
        duration=config.duration,
        name=config.source,
    )


def _learned_report(config: RunConfig, source: Any) -> dict[str, Any]:
    """``metrics["learned"]``: which model the learned source ran and where it came from."""
    from hocil_learn.io import kind_of

    return {
        "kind": kind_of(source.model),
        "model": type(source.model).__name__,
        "model_file": None if config.model_file is None else str(config.model_file),
        "demos": [str(f) for f in config.demos],
        "start_position": source.start_position(),
        "goal_position": source.goal,
    }


def run_trajectory(
    trajectory: TaskTrajectory,
    robot: ControlledRobot,
    config: RunConfig,
    world: World | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> RunOutcome:
    """Track a task reference with the configured solver and executor."""
    dt = config.tracker.period
    solver = make_solver(config.solver, False, config.tnn_steps, config.tnn_eps_x)
    check = None
    if config.check_solver:
        other = "reference" if config.solver == "tnn" else "tnn"
        check = make_solver(other, False, config.tnn_steps, config.tnn_eps_x)
    tracker = Tracker(robot, solver, config.tracker, check=check)
    initial = robot.initial_state(trajectory.initial_configuration)
    executor = make_executor(config.executor, world, robot, initial, dt)
    tracking_log, fault = track(
        trajectory, tracker, executor, progress, use_joint_reference=config.joint_reference
    )
    report = dict(executor.report())
    if config.warmup is not None:
        warmup = config.warmup
    else:
        warmup = CURVE_WARMUP if config.source in ("circle", "figure8") else 0.0
    metrics = tracking_metrics(tracking_log, robot, config, warmup, report, tracker, fault)
    metrics["reference"] = {"source": trajectory.source, **trajectory.parameters}
    if world is not None and tracking_log.t.shape[0]:
        metrics.update(executed_clearance(world, tracking_log))
    return RunOutcome(
        world=world,
        config=config,
        trajectory=trajectory,
        log=tracking_log,
        metrics=metrics,
        executor_report=report,
        error=fault,
        mjcf_xml=getattr(executor, "mjcf_xml", None),
    )


def run_world(
    world: World,
    config: RunConfig | None = None,
    progress: Callable[[float, float], None] | None = None,
    plan_progress: Callable[[float, float], None] | None = None,
) -> RunOutcome:
    """Plan (or generate) the reference of ``world`` and track it.

    For ``source = planner`` this first runs :func:`hocil_plan.pipeline.plan_world`;
    if planning fails, the outcome carries the plan and no tracking log is
    produced (``outcome.metrics["tracked"]`` is False).
    """
    from hocil_plan.pipeline import plan_world

    config = config or RunConfig()
    robot = ControlledRobot(world.robot)
    plan = None
    if config.source == "planner":
        limit = config.time_limit if config.time_limit is not None else world.planner.time_limit
        checkpoints = tuple(float(t) for t in np.arange(1.0, limit, 1.0)) if limit > 1.0 else ()
        plan = plan_world(
            world,
            config.planner,
            config.time_limit,
            config.seed,
            progress=plan_progress,
            checkpoints=checkpoints,
        )
        if not plan.solved:
            raise NoPlanError(plan)
        source = source_for(config, robot, plan.trajectory)
    else:
        source = source_for(config, robot, world=world)
    trajectory = source.trajectory(config.tracker.period)
    outcome = run_trajectory(trajectory, robot, config, world, progress)
    outcome.plan = plan
    if plan is not None:
        outcome.metrics = {**plan.metrics, **outcome.metrics}
    if config.source in LEARNED_SOURCES:
        outcome.metrics["learned"] = _learned_report(config, source)
    return outcome


class NoPlanError(Exception):
    """Planning did not produce a trajectory; carries the plan outcome for saving."""

    def __init__(self, plan: Any) -> None:
        self.plan = plan
        super().__init__(f"no trajectory: {plan.status.value}")


def save_run(outcome: RunOutcome, out_dir: str | Path, plot: bool = True) -> dict[str, Path]:
    """Write everything ``hocil plan`` writes, plus ``tracking.csv``, ``metrics.json`` and plots.

    Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    if outcome.plan is not None:
        from hocil_plan.pipeline import save_outputs

        written.update(save_outputs(outcome.plan, out, plot=plot))
    lg = outcome.log
    names = lg.joint_names
    csv_path = out / "tracking.csv"
    header = [
        "t",
        "ref_x", "ref_y", "ref_z",
        "ee_x", "ee_y", "ee_z",
        "ee_error",
        *(f"q_{n}" for n in names),
        *(f"d_{n}" for n in names),
        "varsigma", "slack_norm", "solver_time_us", "step_time_us",
        "residual", "kkt_error", "agreement", "iterations",
    ]  # fmt: skip
    err = lg.ee_error
    with csv_path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for k in range(lg.t.shape[0]):
            writer.writerow(
                [
                    f"{lg.t[k]:.6f}",
                    *(f"{v:.9g}" for v in lg.ee_reference[k]),
                    *(f"{v:.9g}" for v in lg.ee_actual[k]),
                    f"{err[k]:.9g}",
                    *(f"{v:.9g}" for v in lg.joint_positions[k]),
                    *(f"{v:.9g}" for v in lg.command[k]),
                    f"{lg.varsigma[k]:.9g}",
                    f"{lg.slack_norm[k]:.9g}",
                    f"{lg.solve_time[k] * 1e6:.2f}",
                    f"{lg.step_time[k] * 1e6:.2f}",
                    f"{lg.residual[k]:.3g}",
                    f"{lg.kkt_error[k]:.3g}",
                    f"{lg.agreement[k]:.3g}",
                    int(lg.iterations[k]),
                ]
            )
    written["tracking_csv"] = csv_path
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(_jsonable(outcome.metrics), indent=2) + "\n")
    written["metrics"] = metrics_path
    if outcome.mjcf_xml:
        mjcf_path = out / "mujoco_model.xml"
        mjcf_path.write_text(outcome.mjcf_xml)
        written["mjcf"] = mjcf_path
    if plot and lg.t.shape[0] > 1:
        from hocil_control.plotting import plot_tracking

        png = out / "tracking.png"
        obstacles = outcome.world.obstacles if outcome.world is not None else []
        plot_tracking(png, lg, obstacles=obstacles, title=_title(outcome))
        written["tracking_png"] = png
    return written


def _title(outcome: RunOutcome) -> str:
    name = outcome.world.name if outcome.world is not None else outcome.trajectory.source
    c = outcome.config
    return f"{name}: {c.source} reference, {c.solver} solver, {c.executor} executor"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


__all__ = [
    "DEFAULT_LEARNER",
    "LEARNED_SOURCES",
    "RunConfig",
    "RunOutcome",
    "TrackingLog",
    "learned_model",
    "learned_source",
    "run_trajectory",
    "run_world",
    "save_run",
    "source_for",
    "track",
    "world_goal_position",
]
