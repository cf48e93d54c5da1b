"""The composition root: world -> source -> trajectory -> tracker -> executor -> report.

This is the one module that wires the domain packages together (they import
only :mod:`hocil`, never each other; ``ARCHITECTURE.md``)::

    World -> TrajectorySource (planner, predefined curve, DMP, DS)
          -> TaskTrajectory -> Tracker (tasks + solver) -> Executor -> report

Python API::

    from hocil.pipeline import RunConfig, run_world, save_run
    from hocil.world import load_world

    world = load_world("worlds/default.yaml")
    outcome = run_world(world, RunConfig(solver="reference", executor="kinematic"))
    save_run(outcome, "out/default")
    print(outcome.metrics["ee_error_max_m"])

Sources are looked up by name in :data:`SOURCES`. Learned sources
(``source="dmp"`` or ``"ds"``, :mod:`hocil_learn`): a DMP or a GMM dynamical
system, fitted on the fly to demonstration files (``demos=...``), loaded from
a model file (``model_file=...``) or given fitted (``model=...``), is
configured to start at the end effector of the world's start configuration
and to end at the world's goal end-effector position (the forward kinematics
of a goal configuration), and rolled out by
:class:`hocil_learn.source.LearnedSource`::

    config = RunConfig(source="dmp", demos=("demos.csv",), solver="reference")
    outcome = run_world(load_world("worlds/empty_room.yaml"), config)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import ControlError, DemonstrationError, ModelFileError, NoPlanError
from hocil.geometry import ObstacleDistances
from hocil.io import atomic_write, write_json
from hocil.registry import Registry
from hocil.report import TrackingReport
from hocil.robot import RobotModel, RobotSpec
from hocil.trajectory import TaskTrajectory, TrajectorySource
from hocil.world import World
from hocil_control.executors import EXECUTORS, make_executor
from hocil_control.kinematics import ControlledRobot
from hocil_control.plotting import plot_tracking
from hocil_control.references import CURVE_WARMUP, CURVES, curve_source
from hocil_control.solvers import SOLVERS, SolverOptions, make_solver
from hocil_control.time_scaling import TimeScalingConfig
from hocil_control.tracker import TRACKER_SOLVER_CONFIG, Tracker, TrackerConfig
from hocil_control.tracking import TrackingLog, track, tracking_report, write_tracking_csv
from hocil_learn.demos import Demonstration, demos_from_trajectory, load_demonstrations
from hocil_learn.io import MODEL_KINDS, fit_model, kind_of, load_model
from hocil_learn.source import LearnedSource
from hocil_plan.collision import CollisionChecker
from hocil_plan.pipeline import make_checker, plan_world, resolve_query, save_outputs
from hocil_plan.planning import checkpoints_for
from hocil_plan.source import PlannerSource

#: The model kind fitted to ``RunConfig.demos`` when ``learner`` is not given.
DEFAULT_LEARNER = {"dmp": "enhanced-dmp", "ds": "stable-ds"}


@dataclass(frozen=True)
class RunConfig:
    """Options of one plan-and-execute run.

    Attributes
    ----------
    source : str
        ``planner``, ``circle``, ``figure8``, or a learned source: ``dmp``
        (a DMP) or ``ds`` (a GMM dynamical system).
    solver : str
        A registered solver (:data:`hocil_control.solvers.SOLVERS`:
        ``tnn``, ``reference``, ...).
    executor : str
        A registered executor (:data:`hocil_control.executors.EXECUTORS`:
        ``kinematic`` or ``mujoco``).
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
    goal_tolerance : float
        Learned sources: the reference's end and the executed end effector
        must both come within this distance of the goal, m (default 5 mm);
        ``metrics["goal_reached"]`` says whether they did.
    time_scaling : TimeScalingConfig or None
        Slow the reference clock while the slack is active
        (:mod:`hocil_control.time_scaling`), for sources that allow it (not
        the thesis' curves); None: never.
    dampers : bool
        Velocity dampers from the world's collision model in the tracker's
        QPs (:mod:`hocil_control.dampers`, parameters in
        ``tracker.dampers``); runs without a world have none.
    world_coupling : bool
        Learned DMPs: couple the world's obstacles into the roll-out
        (:class:`hocil_learn.dmp.ClosestPointCoupling`, closest points by
        :class:`hocil.geometry.ObstacleDistances`); off, the reference is
        rolled out as learned. Either way its clearance to the obstacles is
        reported (``metrics["reference"]["reference_min_clearance_m"]``).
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
    goal_tolerance: float = 0.005
    time_scaling: TimeScalingConfig | None = field(default_factory=TimeScalingConfig)
    dampers: bool = True
    world_coupling: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.goal_tolerance) and self.goal_tolerance > 0):
            raise ValueError(
                f"RunConfig.goal_tolerance must be positive, got {self.goal_tolerance}"
            )
        if int(self.tnn_steps) < 1:
            raise ValueError(f"RunConfig.tnn_steps must be >= 1, got {self.tnn_steps}")
        eps_x = self.tnn_eps_x
        if eps_x is not None and not (math.isfinite(eps_x) and eps_x > 0):
            raise ValueError(f"RunConfig.tnn_eps_x must be positive, got {self.tnn_eps_x}")
        for name, allowed in (
            ("source", SOURCES.names()),
            ("solver", SOLVERS.names()),
            ("executor", EXECUTORS.names()),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(
                    f"RunConfig.{name} = {value!r}; choose one of {', '.join(allowed)}"
                )
        self._check_learned()

    def solver_options(self) -> SolverOptions:
        """The options of the tracker's solvers: the control period and the TNN's settings."""
        tnn: dict[str, Any] = {"steps_per_period": int(self.tnn_steps)}
        if self.tnn_eps_x is not None:
            tnn["eps_x"] = float(self.tnn_eps_x)
        return SolverOptions(
            period=self.tracker.period, config={**TRACKER_SOLVER_CONFIG, "tnn": tnn}
        )

    def _check_learned(self) -> None:
        """Validate the learned-source fields (all unset unless the source is learned)."""
        demos = (self.demos,) if isinstance(self.demos, (str, Path)) else tuple(self.demos)
        object.__setattr__(self, "demos", demos)
        fit_options = {
            "learner": self.learner,
            "n_components": self.n_components,
            "n_kernels": self.n_kernels,
        }
        if not SOURCES.get(self.source).learned:
            given = [k for k in ("demos", "model_file", "model") if getattr(self, k)]
            given += [k for k, v in fit_options.items() if v is not None]
            if given:
                raise ValueError(
                    f"RunConfig.{given[0]} applies only to the learned sources "
                    f"({', '.join(learned_sources())}), not to source {self.source!r}"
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
        if self.learner is not None:
            if self.learner not in MODEL_KINDS:
                raise ValueError(
                    f"RunConfig.learner = {self.learner!r}; choose one of {', '.join(MODEL_KINDS)}"
                )
            family = MODEL_KINDS.get(self.learner).family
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
    tracking: TrackingReport | None = None


# --------------------------------------------------------------------------- sources
@dataclass(frozen=True)
class SourceRequest:
    """What a source factory gets: the run's options, the world and a planner callback."""

    config: RunConfig
    world: World | None
    robot: RobotModel
    plan_progress: Callable[[float, float], None] | None = None


@dataclass(frozen=True)
class SourceEntry:
    """A registered trajectory source.

    Attributes
    ----------
    factory : callable
        ``factory(request) -> TrajectorySource``.
    needs_world : bool
        Whether the source needs a world file (the curves only need a robot).
    learned : bool
        Whether it rolls out a learned model (``demos``, ``model_file``, ...).
    warmup : float
        Default start of the steady-state window, s.
    description : str
        One line for ``--help``.
    time_scaling : bool
        Whether the reference clock may slow at saturation (the thesis'
        curves keep their own clock: their figures are the thesis').
    """

    factory: Callable[[SourceRequest], TrajectorySource]
    needs_world: bool
    learned: bool = False
    warmup: float = 0.0
    description: str = ""
    time_scaling: bool = True


#: Trajectory sources by name (``hocil run --source NAME``).
SOURCES: Registry[SourceEntry] = Registry("source")


def learned_sources() -> tuple[str, ...]:
    """Names of the sources that roll out a learned model."""
    return tuple(name for name, entry in SOURCES.items() if entry.learned)


def _planner(request: SourceRequest) -> TrajectorySource:
    world = _require_world(request)
    config = request.config
    limit = config.time_limit if config.time_limit is not None else world.planner.time_limit
    return PlannerSource(
        world,
        config.planner,
        config.time_limit,
        config.seed,
        progress=request.plan_progress,
        checkpoints=checkpoints_for(limit),
    )


def _curve(name: str) -> Callable[[SourceRequest], TrajectorySource]:
    def factory(request: SourceRequest) -> TrajectorySource:
        config = request.config
        return curve_source(name, request.robot, config.curve_period, config.duration)

    return factory


def _learned(request: SourceRequest) -> TrajectorySource:
    return learned_source(request.config, _require_world(request))


def _require_world(request: SourceRequest) -> World:
    if request.world is None:
        raise ValueError(
            f"source {request.config.source!r} needs a world: it plans or rolls out from the "
            "world's start to its goal"
        )
    return request.world


SOURCES.add("planner", SourceEntry(_planner, True, description="the planner's certified path"))
for _name, _spec in CURVES.items():
    SOURCES.add(
        _name,
        SourceEntry(
            _curve(_name),
            False,
            warmup=CURVE_WARMUP,
            description=_spec.description,
            time_scaling=False,
        ),
    )
SOURCES.add("dmp", SourceEntry(_learned, True, learned=True, description="a learned DMP"))
SOURCES.add(
    "ds", SourceEntry(_learned, True, learned=True, description="a learned dynamical system")
)


def make_source(
    config: RunConfig,
    world: World | None,
    plan_progress: Callable[[float, float], None] | None = None,
    robot: RobotModel | None = None,
) -> TrajectorySource:
    """The trajectory source ``config.source`` names, for ``world`` (or ``robot`` alone)."""
    if robot is None:
        robot = world.robot if world is not None else RobotModel(RobotSpec(builtin="mobile_iiwa"))
    return SOURCES.get(config.source).factory(SourceRequest(config, world, robot, plan_progress))


def learned_model(config: RunConfig) -> Any:
    """The model of a learned source: given, loaded from a model file, or fitted to demos.

    Raises
    ------
    ModelFileError
        If the model file is unusable.
    DemonstrationError
        If a demonstration file is unusable, or not 3-D.
    ValueError
        If the model is of the wrong family for the source (a DMP for
        ``ds``, a dynamical system for ``dmp``) or not 3-D, or the
        demonstrations cannot be fitted.
    """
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
    if MODEL_KINDS.get(kind).family != config.source:
        wanted = [k for k, v in MODEL_KINDS.items() if v.family == config.source]
        message = (
            f"holds a model of kind {kind} ({type(model).__name__}); source "
            f"{config.source!r} runs {', '.join(wanted)}"
        )
        if config.model_file is not None:
            raise ModelFileError(config.model_file, message)
        raise ValueError(f"{origin} {message}")
    n_dims = model.n_dims_
    if n_dims != 3:
        message = f"the model is {n_dims}-D; source {config.source!r} needs 3-D positions"
        if config.model_file is not None:
            raise ModelFileError(config.model_file, message)
        raise ValueError(message)
    return model


def world_goal_position(world: World) -> np.ndarray:
    """The world's goal end-effector position, shape (3,), m (FK of a goal configuration)."""
    goal = world.goal
    if goal.target is not None:
        return np.asarray(goal.target.position, dtype=float).copy()
    if goal.configuration is None:
        raise ValueError(f"world {world.name!r}: the goal is neither a configuration nor a target")
    return world.robot.ee_position(np.asarray(goal.configuration, dtype=float))


def learned_source(config: RunConfig, world: World) -> LearnedSource:
    """A :class:`hocil_learn.source.LearnedSource` from the world's start to its goal.

    The start configuration is the world's (validated, or solved by IK as
    the planner does, with ``config.seed`` or the world's seed); the model
    starts at its end effector and is configured to end at
    :func:`world_goal_position`. The world's obstacles are handed to the
    source as :class:`hocil.geometry.ObstacleDistances`: a DMP is rolled out
    with them coupled in (unless ``config.world_coupling`` is off), and the
    reference's clearance is reported.
    """
    model = learned_model(config)
    seed = int(config.seed if config.seed is not None else world.planner.seed)
    start = resolve_query(
        world, make_checker(world), world.start, "start", np.random.default_rng(seed)
    )
    return LearnedSource(
        model,
        start,
        world.robot,
        goal=world_goal_position(world),
        duration=config.duration,
        name=config.source,
        provenance={
            "model_file": None if config.model_file is None else str(config.model_file),
            "demos": [str(f) for f in config.demos],
        },
        obstacles=ObstacleDistances(world.obstacles),
        world_coupling=config.world_coupling,
    )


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
    checker = CollisionChecker(world.robot, world.obstacles, margin=0.0)
    dt = float(tracking_log.t[1] - tracking_log.t[0]) if tracking_log.t.shape[0] > 1 else every
    stride = max(1, round(every / dt))
    samples = tracking_log.configuration[::stride].copy()
    if world.robot.is_planar:
        samples[:, 2] = np.angle(np.exp(1j * samples[:, 2]))  # the model's yaw range is [-pi, pi]
    if len(samples) == 0:
        raise ValueError("executed_clearance needs at least one tracked period")
    worst, worst_k = checker.min_clearance_along(samples)
    return {
        "executed_min_clearance_m": worst.distance,
        "executed_min_clearance_pair": list(worst.pair),
        "executed_min_clearance_t_s": float(tracking_log.t[worst_k * stride]),
        "executed_collision_free": bool(worst.distance > 0.0),
        "executed_check_period_s": stride * dt,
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
    options = config.solver_options()
    solver = make_solver(config.solver, options)
    check = None
    if config.check_solver:
        check = make_solver(SOLVERS.get(config.solver).check, options)
    proximity = None
    if world is not None and config.dampers and config.tracker.dampers is not None:
        proximity = CollisionChecker(world.robot, world.obstacles, margin=0.0)
    initial = robot.initial_state(trajectory.initial_configuration)
    executor = make_executor(config.executor, world, robot, initial, dt)
    tracker_config = config.tracker
    if tracker_config.k1 is None:  # the executor's gain (kinematic: the thesis' 10 /s)
        tracker_config = replace(tracker_config, k1=executor.task_gain)
    tracker = Tracker(robot, solver, tracker_config, check=check, proximity=proximity)
    entry = SOURCES.get(config.source)
    tracking_log, fault = track(
        trajectory,
        tracker,
        executor,
        progress,
        use_joint_reference=config.joint_reference,
        time_scaling=config.time_scaling if entry.time_scaling else None,
    )
    report = dict(executor.report())
    warmup = config.warmup if config.warmup is not None else entry.warmup
    names = (config.source, config.solver, config.executor)
    tracking = tracking_report(
        tracking_log,
        robot,
        names,
        warmup,
        report,
        tracker,
        fault,
        reference_end=float(trajectory.t[-1]),
    )
    metrics = tracking.to_dict()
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
        tracking=tracking,
    )


def run_world(
    world: World | None,
    config: RunConfig | None = None,
    progress: Callable[[float, float], None] | None = None,
    plan_progress: Callable[[float, float], None] | None = None,
) -> RunOutcome:
    """Generate the reference of ``world`` with the configured source, and track it.

    World -> TrajectorySource -> TaskTrajectory -> Tracker -> Executor -> report.
    The source's own report (for the planner: the planning metrics of
    ``hocil plan``) comes first in ``metrics``, the tracking metrics after it.
    Without a world (the predefined curves) the robot is the built-in
    ``mobile_iiwa`` on an open floor.

    Raises
    ------
    NoPlanError
        If the planner source found no trajectory (the outcome is attached).
    """
    config = config or RunConfig()
    robot = world.robot if world is not None else RobotModel(RobotSpec(builtin="mobile_iiwa"))
    source = make_source(config, world, plan_progress, robot)
    trajectory = source.trajectory(config.tracker.period)
    outcome = run_trajectory(trajectory, ControlledRobot(robot), config, world, progress)
    outcome.plan = getattr(source, "plan", None)
    outcome.metrics = {**source.report(), **outcome.metrics}
    outcome.metrics.update(goal_check(trajectory, outcome.log, config.goal_tolerance))
    return outcome


def goal_check(
    trajectory: TaskTrajectory, tracking_log: Any, tolerance: float
) -> dict[str, float | bool]:
    """Whether a source with a goal (the learned ones) got there, reference and execution.

    Parameters
    ----------
    trajectory : TaskTrajectory
        The reference; its ``parameters`` hold ``goal_x``, ``goal_y``,
        ``goal_z`` (m) for a source with a goal, else nothing is checked.
    tracking_log : TrackingLog
        The executed run (``ee_actual``, shape (K, 3), m).
    tolerance : float
        The allowed distance, m.

    Returns
    -------
    dict
        Empty without a goal; else ``goal_tolerance_m``,
        ``reference_goal_error_m`` (the reference's last sample),
        ``executed_goal_error_m`` (the executed end effector's last sample)
        and ``goal_reached`` (both within ``tolerance``).
    """
    params = trajectory.parameters
    if not all(f"goal_{axis}" in params for axis in "xyz"):
        return {}
    goal = np.array([float(params[f"goal_{axis}"]) for axis in "xyz"])
    reference = float(np.linalg.norm(np.asarray(trajectory.position)[-1] - goal))
    actual = np.asarray(tracking_log.ee_actual)
    executed = float(np.linalg.norm(actual[-1] - goal)) if actual.shape[0] else math.inf
    return {
        "goal_tolerance_m": float(tolerance),
        "reference_goal_error_m": reference,
        "executed_goal_error_m": executed,
        "goal_reached": bool(reference <= tolerance and executed <= tolerance),
    }


def save_run(outcome: RunOutcome, out_dir: str | Path, plot: bool = True) -> dict[str, Path]:
    """Write everything ``hocil plan`` writes, plus ``tracking.csv``, ``metrics.json`` and plots.

    Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    if outcome.plan is not None:
        written.update(save_outputs(outcome.plan, out, plot=plot))
    lg = outcome.log
    written["tracking_csv"] = write_tracking_csv(lg, out / "tracking.csv")
    written["metrics"] = write_json(out / "metrics.json", outcome.metrics)
    if outcome.mjcf_xml:
        written["mjcf"] = atomic_write(out / "mujoco_model.xml", outcome.mjcf_xml)
    if plot and lg.t.shape[0] > 1:
        png = out / "tracking.png"
        obstacles = outcome.world.obstacles if outcome.world is not None else []
        plot_tracking(png, lg, obstacles=obstacles, title=_title(outcome))
        written["tracking_png"] = png
    return written


def _title(outcome: RunOutcome) -> str:
    name = outcome.world.name if outcome.world is not None else outcome.trajectory.source
    c = outcome.config
    return f"{name}: {c.source} reference, {c.solver} solver, {c.executor} executor"


def demos_from_world(
    world: World,
    n: int,
    noise_std: float,
    rng: np.random.Generator,
    sample_period: float = 0.01,
    planner: str | None = None,
    time_limit: float | None = None,
    seed: int | None = None,
    **kwargs: Any,
) -> list[Demonstration]:
    """Synthetic kinesthetic demonstrations of a world's planned end-effector path.

    Plans the world (:func:`hocil_plan.pipeline.plan_world`), maps the planned
    joint trajectory to the end effector by forward kinematics (as
    :func:`hocil.trajectory.task_reference` does) and passes it to
    :func:`hocil_learn.demos.demos_from_trajectory`.

    Parameters
    ----------
    world : World
        A loaded world file.
    n, noise_std, rng
        As in :func:`~hocil_learn.demos.demos_from_trajectory`.
    sample_period : float
        Sampling of the planned trajectory, s.
    planner, time_limit, seed : optional
        Overrides of the world's planner settings (the planner's own seed;
        ``rng`` only drives the demonstration noise).
    **kwargs
        Passed to :func:`~hocil_learn.demos.demos_from_trajectory`.

    Returns
    -------
    list of Demonstration
        3-D end-effector demonstrations, m.

    Raises
    ------
    NoPlanError
        If planning finds no trajectory.
    """
    if not (sample_period > 0 and math.isfinite(sample_period)):
        raise ValueError(f"sample_period must be positive, got {sample_period}")
    outcome = plan_world(world, planner, time_limit, seed)
    if not outcome.solved or outcome.trajectory is None:
        raise NoPlanError(outcome)
    traj = outcome.trajectory
    steps = max(1, math.ceil(traj.duration / sample_period))
    times = np.linspace(0.0, traj.duration, steps + 1)
    q, _, _ = traj.sample(times)
    ee = np.array([world.robot.ee_position(qk) for qk in q])
    demos = demos_from_trajectory(times, ee, n, noise_std, rng, **kwargs)
    for i, d in enumerate(demos):
        d.name = f"world '{world.name}' demo {i}"
        d.columns = ("x", "y", "z")
    return demos


__all__ = [
    "DEFAULT_LEARNER",
    "SOURCES",
    "RunConfig",
    "RunOutcome",
    "SourceEntry",
    "SourceRequest",
    "demos_from_world",
    "executed_clearance",
    "learned_model",
    "learned_source",
    "learned_sources",
    "make_source",
    "run_trajectory",
    "run_world",
    "save_run",
    "world_goal_position",
]
