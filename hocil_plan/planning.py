"""OMPL plumbing: the flat state space, the planner registry, the anytime loop, shortcuts.

Planners are chosen by name from :data:`PLANNERS` (a
:class:`~hocil.registry.Registry` of :class:`PlannerEntry`), BI²RRT* like
OMPL's own. One anytime loop (:class:`_AnytimeRun`, run by
:meth:`PlanningProblem.solve`) drives every planner, for ``hocil plan`` and
``hocil bench`` alike.

Every planner, OMPL's and BI²RRT*, runs on the same
:class:`~hocil_plan.collision.CollisionChecker` and the same motion-check
resolution: OMPL's ``DiscreteMotionValidator`` splits an edge into
``ceil(|b - a| / resolution)`` segments and checks the states at their ends,
and :class:`BatchMotionValidator` checks exactly the same states, in one
batched call.

For a differential-drive base (``PlanningProblem(..., drive=DriveConfig())``)
an edge is valid only if the turn-in-place / straight-drive motion that
follows it is (:class:`~hocil_plan.nonholonomic.DriveMotionValidator`, for
BI²RRT* directly and for OMPL's planners through :class:`_DriveMotionValidator`),
and shortcuts join vertices only, so that the planned path can be driven.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from hocil.registry import Registry
from hocil.world import PlannerSettings
from hocil_plan.bi2rrtstar import BI2RRTstar
from hocil_plan.collision import CollisionChecker
from hocil_plan.nonholonomic import DriveConfig, DriveMotionValidator, convert_to_drive
from hocil_plan.shortcut import MotionValidFn, path_length, shortcut_path

#: Extra clearance (m) that BI²RRT*'s waypoint refinement keeps for a drive.
DRIVE_REFINE_CLEARANCE = 0.01
#: Checked moves per refinement for a drive: a drive check sweeps hundreds of
#: states per edge at the refinement's resolution, so checks, not moves, bound it.
DRIVE_REFINE_CHECKS = 8


class PlanStatus(enum.Enum):
    """Outcome of a planning query (OMPL's ``PlannerStatus``, as a Python enum)."""

    EXACT_SOLUTION = "exact solution"
    APPROXIMATE_SOLUTION = "approximate solution"
    TIMEOUT = "timeout"
    INVALID_START = "invalid start"
    INVALID_GOAL = "invalid goal"
    CRASH = "crash"
    UNKNOWN = "unknown"
    #: Not from OMPL: the planner's path cannot be followed by the robot's
    #: differential drive (a turn in place or a drive collides, see
    #: :mod:`hocil_plan.nonholonomic`); set by :func:`hocil_plan.pipeline.plan_world`.
    NOT_DRIVABLE = "not drivable"


_STATUS_FROM_OMPL = {
    ob.PlannerStatus.EXACT_SOLUTION: PlanStatus.EXACT_SOLUTION,
    ob.PlannerStatus.APPROXIMATE_SOLUTION: PlanStatus.APPROXIMATE_SOLUTION,
    ob.PlannerStatus.TIMEOUT: PlanStatus.TIMEOUT,
    ob.PlannerStatus.INVALID_START: PlanStatus.INVALID_START,
    ob.PlannerStatus.INVALID_GOAL: PlanStatus.INVALID_GOAL,
    ob.PlannerStatus.CRASH: PlanStatus.CRASH,
}


def checkpoints_for(time_limit: float) -> tuple[float, ...]:
    """Whole seconds below ``time_limit`` (s): when the best cost is sampled for the report."""
    return tuple(float(t) for t in np.arange(1.0, time_limit, 1.0)) if time_limit > 1.0 else ()


def segment_count(a: np.ndarray, b: np.ndarray, resolution: float) -> int:
    """Number of sub-segments OMPL's ``DiscreteMotionValidator`` uses for ``a -> b``."""
    return max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))


def _bisection_order(count: int) -> np.ndarray:
    """Indices 1..count in coarse-to-fine order, so that a collision is found early."""
    order: list[int] = []
    seen = {0}
    step = 1 << max(0, count.bit_length())
    while step >= 1:
        for k in range(step, count + 1, step):
            if k not in seen:
                seen.add(k)
                order.append(k)
        step //= 2
    return np.array(order, dtype=int)


class BatchMotionValidator:
    """Motion check of ``(a, b]`` with the states OMPL would check, in batches.

    Parameters
    ----------
    checker : CollisionChecker
    resolution : float
        Longest sub-segment, in configuration units (Euclidean, m and rad).
    chunk : int
        States per batch call; checking coarse-to-fine in chunks stops early
        on a collision without paying for the whole edge.
    """

    def __init__(self, checker: CollisionChecker, resolution: float, chunk: int = 32) -> None:
        self.checker = checker
        self.resolution = resolution
        self.chunk = chunk
        self._orders: dict[int, np.ndarray] = {}

    def __call__(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True if every checked state of ``(a, b]`` is valid."""
        count = segment_count(a, b, self.resolution)
        if count == 1:
            return self.checker.is_valid(b)
        order = self._orders.get(count)
        if order is None:
            order = _bisection_order(count)
            self._orders[count] = order
        ts = order / count
        for k in range(0, count, self.chunk):
            t = ts[k : k + self.chunk, None]
            if not np.all(self.checker.check_batch(a + t * (b - a))):
                return False
        return True


class _DriveMotionValidator(ob.MotionValidator):
    """OMPL motion validator that runs a :class:`DriveMotionValidator` (for OMPL's planners)."""

    def __init__(self, si: ob.SpaceInformation, check: DriveMotionValidator, n: int) -> None:
        super().__init__(si)
        self._check = check
        self._n = n

    def checkMotion(self, s1: ob.State, s2: ob.State, *last_valid: Any) -> bool:
        """True if the drive motion from ``s1`` to ``s2`` is valid (OMPL's signature).

        The overload with a ``lastValid`` output is answered like the plain one
        and leaves ``lastValid`` unset (none of the :data:`PLANNERS` uses it;
        an exception here would abort inside OMPL's C++).
        """
        return self._check(np.array(s1[0 : self._n]), np.array(s2[0 : self._n]))


def joins(path: np.ndarray, start: np.ndarray, goal: np.ndarray, tolerance: float = 1e-6) -> bool:
    """True if ``path`` runs from ``start`` to ``goal`` and is not shorter than the straight line.

    OMPL 2.0.1's AORRTC adds a zero-length "solution" when its first
    solution is the straight line (it then searches for a path cheaper than
    the straight line, logs "Zero-length path found" and returns
    INVALID_GOAL); such a path must not count.
    """
    if len(path) < 2:
        return False
    if np.max(np.abs(path[0] - start)) > tolerance or np.max(np.abs(path[-1] - goal)) > tolerance:
        return False
    c_min = float(np.linalg.norm(goal - start))
    return path_length(path) >= c_min - 1e-9 * max(1.0, c_min)


@dataclass(frozen=True)
class PlannerOptions:
    """Planner parameters; None keeps the planner's default.

    Attributes
    ----------
    range : float or None
        Maximal edge length (OMPL's ``range``; u of Algorithm 1).
    goal_bias : float or None
    rewire_factor : float or None
    max_iterations : int or None
        BI²RRT* only: stop after this many iterations in total, which makes a
        run deterministic for a given seed whatever the machine's speed.
    """

    range: float | None = None
    goal_bias: float | None = None
    rewire_factor: float | None = None
    max_iterations: int | None = None

    @classmethod
    def from_settings(cls, settings: PlannerSettings) -> PlannerOptions:
        """The options of a world file's ``planner`` section."""
        return cls(
            range=settings.range,
            goal_bias=settings.goal_bias,
            rewire_factor=settings.rewire_factor,
            max_iterations=settings.max_iterations,
        )


@dataclass
class PlanResult:
    """Result of one planning query.

    Attributes
    ----------
    status : PlanStatus
    planner : str
    seed : int
    path : ndarray, shape (K, n)
        Waypoints, start to goal; empty if unsolved.
    path_cost : float
        Path length (Euclidean in configuration space), ``inf`` if unsolved.
    planning_time : float
        Wall time of ``solve``, s.
    first_solution_time : float or None
        Time to the first solution, s (for OMPL's planners, from the
        intermediate-solution callback, or the planning time if they stop at
        the first solution).
    progress : list of (float, float)
        ``(time_s, best_cost)`` each time the cost was seen to improve (for
        BI²RRT*, its own record of every improvement).
    collision_checks : int
        Configurations checked during planning.
    iterations : int or None
        Iterations of a planner that counts them (BI²RRT*).
    invalid_solutions : int
        Solutions the planner reported that do not :func:`join <joins>` start
        and goal; they are ignored.
    """

    status: PlanStatus
    planner: str
    seed: int
    path: np.ndarray
    path_cost: float
    planning_time: float
    first_solution_time: float | None
    progress: list[tuple[float, float]] = field(default_factory=list)
    collision_checks: int = 0
    iterations: int | None = None
    invalid_solutions: int = 0

    @property
    def solved(self) -> bool:
        """True for an exact solution."""
        return self.status is PlanStatus.EXACT_SOLUTION


def refinement_motion_check(
    checker: CollisionChecker, resolution: float, drive: DriveConfig | None = None
) -> BatchMotionValidator | DriveMotionValidator:
    """The motion check of BI²RRT*'s waypoint refinement.

    The refinement slides waypoints towards obstacle surfaces, so it checks
    the same kind of motion as the planner (straight segments, or the drive's
    turn-drive-turn motion) at a quarter of the resolution. A drive's turns
    sweep the whole arm about P_0, so for a drive it also keeps
    :data:`DRIVE_REFINE_CLEARANCE` more clearance: without it, refined turns
    grazed obstacles between checked states and failed the drive certificate
    (default world, seed 3).
    """
    if drive is None:
        return BatchMotionValidator(checker, resolution / 4)
    clear_checker = CollisionChecker(
        checker.robot,
        checker.obstacles,
        margin=checker.margin + DRIVE_REFINE_CLEARANCE,
        allowed_contacts=checker.allowed_contacts,
    )
    return DriveMotionValidator(clear_checker, resolution / 4, drive)


# --------------------------------------------------------------------------- the planners

#: ``factory(problem, seed, options)``: a fresh planner on ``problem.si``.
PlannerFactory = Callable[["PlanningProblem", int, PlannerOptions], ob.Planner]


@dataclass(frozen=True)
class PlannerEntry:
    """A planner by name: how to build it, and how the anytime loop must drive it.

    OMPL's planners differ in when they hand their solutions to the
    ProblemDefinition and in which parts of the lifecycle (``setup``,
    ``solve(ptc)`` repeatedly, ``clear``) they survive; the anytime loop of
    :meth:`PlanningProblem.solve` reads these flags instead of the planner's name.

    Attributes
    ----------
    factory : PlannerFactory
        Builds a fresh planner; every solve gets a new one.
    ompl_name : str
        The planner's OMPL name (Planner Arena shows ``geometric_<name>``).
    anytime : bool
        Keeps improving its solution until the time limit (the others stop
        at their first solution).
    publishes_on_return : bool
        Adds its solution to the ProblemDefinition only when ``solve``
        returns, and re-adds its best one at every return (OMPL's RRT*
        family); it is solved in slices. The others add each solution as they
        find it, and are solved once under a polling termination condition.
    single_solve : bool
        ``solve`` must be called once per instance: OMPL 2.0.1's AORRTC spins
        in a second ``solve``, and segfaults when reused after ``clear()``
        (NOTES.md). Such a planner cannot be solved in slices.
    iteration_cap : bool
        Honours :attr:`PlannerOptions.max_iterations` (deterministic runs).
    benchmark_default : bool
        One of ``hocil bench``'s planners when ``--planners`` is not given.
    """

    factory: PlannerFactory
    ompl_name: str
    anytime: bool
    publishes_on_return: bool = False
    single_solve: bool = False
    iteration_cap: bool = False
    benchmark_default: bool = True

    def __post_init__(self) -> None:
        if self.single_solve and self.publishes_on_return:
            raise ValueError(
                f"{self.ompl_name}: a planner that publishes only on return is solved in "
                "slices, so it cannot be single-solve"
            )


#: The planners, by the names of world files and the command line, in that order.
PLANNERS: Registry[PlannerEntry] = Registry("planner")


def benchmark_planners() -> tuple[str, ...]:
    """The planners of ``hocil bench`` when ``--planners`` is not given."""
    return tuple(name for name, entry in PLANNERS.items() if entry.benchmark_default)


def _bi2rrtstar(problem: PlanningProblem, seed: int, options: PlannerOptions) -> ob.Planner:
    """BI²RRT* on the problem's batched motion check (and, for a drive, its drive check)."""
    drive = problem.drive
    planner = BI2RRTstar(
        problem.si,
        motion_valid=problem.motion_validator,
        state_valid=problem.checker.is_valid,
        seed=seed,
        vertex_shortcuts=drive is not None,
        refine_motion_valid=refinement_motion_check(problem.checker, problem.resolution, drive),
        refine_checks=None if drive is None else DRIVE_REFINE_CHECKS,
    )
    for param, value in (
        ("range", options.range),
        ("goal_bias", options.goal_bias),
        ("rewire_factor", options.rewire_factor),
        ("max_iterations", options.max_iterations),
    ):
        if value is not None:
            planner.set_param(param, value)
    return planner


def _ompl(planner_class: Callable[[ob.SpaceInformation], ob.Planner]) -> PlannerFactory:
    """A factory of one of OMPL's planners, with the options it has setters for."""

    def make(problem: PlanningProblem, seed: int, options: PlannerOptions) -> ob.Planner:
        # OMPL's planners draw from OMPL's process-wide RNG (seeded by the caller,
        # see hocil_plan.bench.runner.seed_ompl), not from ``seed``.
        planner = planner_class(problem.si)
        for setter, value in (
            ("setRange", options.range),
            ("setGoalBias", options.goal_bias),
            ("setRewireFactor", options.rewire_factor),
        ):
            if value is not None and hasattr(planner, setter):
                getattr(planner, setter)(value)
        return planner

    return make


PLANNERS.add(
    "bi2rrtstar", PlannerEntry(_bi2rrtstar, "BI2RRTstar", anytime=True, iteration_cap=True)
)
PLANNERS.add("rrtconnect", PlannerEntry(_ompl(og.RRTConnect), "RRTConnect", anytime=False))
# RRT* is in the registry for comparison runs; Informed RRT* supersedes it in
# the default benchmark.
PLANNERS.add(
    "rrtstar",
    PlannerEntry(
        _ompl(og.RRTstar),
        "RRTstar",
        anytime=True,
        publishes_on_return=True,
        benchmark_default=False,
    ),
)
PLANNERS.add(
    "informedrrtstar",
    PlannerEntry(
        _ompl(og.InformedRRTstar), "InformedRRTstar", anytime=True, publishes_on_return=True
    ),
)
PLANNERS.add(
    "bitstar", PlannerEntry(_ompl(og.BITstar), "BITstar", anytime=True, publishes_on_return=True)
)
PLANNERS.add("aorrtc", PlannerEntry(_ompl(og.AORRTC), "AORRTC", anytime=True, single_solve=True))


# --------------------------------------------------------------------------- the anytime loop


class _AnytimeRun:
    """The anytime solve loop of every planner, for ``hocil plan`` and ``hocil bench``.

    One instance is one run (:meth:`PlanningProblem.solve`): :meth:`drive`
    solves, keeping the best valid solution and its progress. Every solution
    is checked with :func:`joins`; an invalid one is counted and ignored.

    Attributes
    ----------
    best_cost : float
        Length of the best valid solution seen, ``inf`` before one.
    best_path : ndarray, shape (K, n), or None
    improvements : list of (float, float)
        ``(time_s, cost)`` each time ``best_cost`` fell.
    invalid : int
        Solutions seen that do not :func:`join <joins>` start and goal.
    """

    def __init__(
        self,
        setup: og.SimpleSetup,
        n: int,
        start: np.ndarray,
        goal: np.ndarray,
        checkpoints: tuple[float, ...],
        progress: Callable[[float, float], None] | None,
    ) -> None:
        self.setup = setup
        self.pdef = setup.getProblemDefinition()
        self.n = n
        self.start = start
        self.goal = goal
        self.best_cost = math.inf
        self.best_path: np.ndarray | None = None
        self.improvements: list[tuple[float, float]] = []
        self.invalid = 0
        self.t0 = time.perf_counter()
        self._seen = 0
        self._checkpoints = checkpoints
        self._due = sorted(checkpoints)
        self._reported = math.inf
        self._progress = progress
        self.error: Exception | None = None

    def drive(
        self, planner: ob.Planner, entry: PlannerEntry, time_limit: float
    ) -> tuple[PlanStatus, float]:
        """Drive ``planner`` (set up in :attr:`setup`) until ``time_limit`` s; (status, wall time).

        The OMPL bindings expose neither the intermediate-solution callback
        nor the progress properties to Python, and a Python planner cannot
        declare progress properties (NOTES.md), so the best cost of every
        planner is observed from outside, in one of two ways chosen by
        ``entry``:

        * Planners that add each solution as they find it (RRTConnect,
          AORRTC, BI²RRT*): one ``solve`` whose termination condition is a
          Python function that also polls the ProblemDefinition, so the times
          are exact to one iteration. One call, so AORRTC's single-solve rule
          holds.
        * Planners that publish only on return (RRT*, Informed RRT*, BIT*): a
          first ``solve`` with a cost threshold of infinity returns at the
          first solution; then ``solve`` continues in slices that end at each
          checkpoint and at the time limit. Each slice's solution is read and
          stamped at the slice's end, and the ProblemDefinition is cleared so
          that the next slice's solution is not hidden behind a stale one.

        The status is the planner's last one, before :meth:`status` corrects it.
        """
        objective = self.setup.getOptimizationObjective()
        deadline = self.t0 + time_limit
        ptc = ob.PlannerTerminationCondition(lambda: self.poll(deadline))
        if entry.publishes_on_return:
            # They return as soon as the objective is satisfied: a threshold of
            # infinity makes the first solve end at the first solution.
            objective.setCostThreshold(ob.Cost(math.inf))
            status = _status(planner.solve(ptc))
            objective.setCostThreshold(ob.Cost(0.0))
            self.offer(self.now())
            if self.best_path is not None:
                self.report(self.now())
                self.pdef.clearSolutionPaths()
                for until in sorted(
                    {*(c for c in self._checkpoints if c < time_limit), time_limit}
                ):
                    budget = until - self.now()
                    if budget <= 0.0 or self.error is not None:
                        continue
                    planner.solve(ob.timedPlannerTerminationCondition(budget))
                    # A slice's solution is the planner's best at the slice's end
                    # time; stamp it there, not at the return a moment later.
                    self.offer(min(self.now(), until))
                    self.pdef.clearSolutionPaths()
                    self.report(self.now())
            elapsed = self.now()
        else:
            objective.setCostThreshold(ob.Cost(0.0))
            status = _status(planner.solve(ptc))
            elapsed = self.now()
            self.offer(elapsed)
        self.report(elapsed, final=True)
        if self.error is not None:
            raise self.error
        return status, elapsed

    def status(self, last: PlanStatus) -> PlanStatus:
        """The run's status: an exact solution if a valid path was kept.

        A planner that reported solutions but none that joins start and goal
        failed in its own way (start and goal were valid), whatever it said.
        """
        if self.best_path is not None:
            return PlanStatus.EXACT_SOLUTION
        if last is PlanStatus.EXACT_SOLUTION or self.invalid:
            return PlanStatus.UNKNOWN
        return last

    def now(self) -> float:
        """Seconds since the run began."""
        return time.perf_counter() - self.t0

    def offer(self, at: float) -> None:
        """Read the ProblemDefinition's best solution; keep it if it is valid and better."""
        if not self.pdef.hasExactSolution():
            return
        sol = self.setup.getSolutionPath()
        path = np.array([sol.getState(i)[0 : self.n] for i in range(sol.getStateCount())])
        if not joins(path, self.start, self.goal):
            # Not cleared here: clearing the solutions from inside a running
            # solve() (the polling termination condition) crashes AORRTC. Its
            # zero-length path also zeroes its own best cost, so nothing
            # better follows it anyway.
            self.invalid += 1
            return
        cost = path_length(path)
        if cost < self.best_cost - 1e-12:
            self.best_cost, self.best_path = cost, path
            self.improvements.append((at, cost))

    def poll(self, deadline: float) -> bool:
        """The polling termination condition: read new solutions, report, stop at ``deadline``.

        OMPL calls it from inside ``solve``, where an exception would abort
        the process, so a failing progress callback only ends the run (and
        is raised by :meth:`drive` once ``solve`` has returned).
        """
        now = time.perf_counter()
        if self.pdef.getSolutionCount() != self._seen:
            self.offer(now - self.t0)
            self._seen = self.pdef.getSolutionCount()
        self.report(now - self.t0)
        return now >= deadline or self.error is not None

    def report(self, at: float, final: bool = False) -> None:
        """Call the progress callback at the first solution and at each checkpoint passed.

        Before the first solution a checkpoint reports ``inf`` (a heartbeat
        during a long search); after it, a checkpoint reports the best cost
        if it improved since the last report. ``final`` reports a last
        improvement.
        """
        due = final
        while self._due and self._due[0] <= at:
            self._due.pop(0)
            due = True
        if self.best_cost < self._reported - 1e-12:
            if due or self._reported == math.inf:
                self._reported = self.best_cost
                self._notify(at, self.best_cost)
        elif due and self.best_cost == math.inf and not final:
            self._notify(at, math.inf)

    def _notify(self, at: float, cost: float) -> None:
        if self._progress is None or self.error is not None:
            return
        try:
            self._progress(at, cost)
        except Exception as exc:  # raised again once OMPL's solve() has returned
            self.error = exc


def _status(status: ob.PlannerStatus) -> PlanStatus:
    return _STATUS_FROM_OMPL.get(status.getStatus(), PlanStatus.UNKNOWN)


class PlanningProblem:
    """A flat OMPL space over a robot's configuration, with its validity checking.

    Parameters
    ----------
    checker : CollisionChecker
    resolution : float
        Motion-check resolution, configuration units per check.
    drive : DriveConfig, optional
        Plan for a differential drive (planar base only): edges and shortcuts
        are valid only if their turn-in-place / straight-drive motion is (see
        :mod:`hocil_plan.nonholonomic`).
    """

    def __init__(
        self,
        checker: CollisionChecker,
        resolution: float = 0.02,
        drive: DriveConfig | None = None,
    ) -> None:
        self.checker = checker
        self.drive = drive
        robot = checker.robot
        self.n = robot.n
        self.lower = robot.limits.lower.copy()
        self.upper = robot.limits.upper.copy()
        self.resolution = resolution
        space = ob.RealVectorStateSpace(self.n)
        bounds = ob.RealVectorBounds(self.n)
        for i in range(self.n):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        space.setBounds(bounds)
        space.setup()
        self.space = space
        self.setup = og.SimpleSetup(space)
        self.si = self.setup.getSpaceInformation()
        n = self.n
        is_valid = checker.is_valid
        self.setup.setStateValidityChecker(lambda s: is_valid(np.array(s[0:n])))
        self.si.setStateValidityCheckingResolution(resolution / self.si.getMaximumExtent())
        self.setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(self.si))
        self.motion_validator: BatchMotionValidator | DriveMotionValidator
        if drive is None:
            self.motion_validator = BatchMotionValidator(checker, resolution)
        else:
            self.motion_validator = DriveMotionValidator(checker, resolution, drive)
            # Kept on self: OMPL holds the validator, Python must keep it alive.
            self._ompl_validator = _DriveMotionValidator(self.si, self.motion_validator, n)
            self.si.setMotionValidator(self._ompl_validator)

    def state(self, x: np.ndarray) -> ob.State:
        """An OMPL state holding ``x`` (shape (n,))."""
        s = self.si.allocState()
        self.space.copyFromReals(s, [float(v) for v in x])
        return s

    def make_planner(
        self, name: str, seed: int = 0, options: PlannerOptions | None = None
    ) -> ob.Planner:
        """A fresh planner of :data:`PLANNERS` on this problem.

        OMPL's C++ planners draw from OMPL's process-wide RNG, which can only be
        seeded globally (``ompl.util.RNG.setSeed``), so their runs are
        reproducible only as the first planner of a process (or after
        :func:`hocil_plan.bench.runner.seed_ompl`); BI²RRT* owns a
        ``numpy.random.Generator`` seeded by ``seed``.

        Raises
        ------
        UnknownNameError
            For a name that is not registered.
        """
        return PLANNERS.get(name).factory(self, seed, options or PlannerOptions())

    def solve(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        planner_name: str = "bi2rrtstar",
        time_limit: float = 5.0,
        seed: int = 0,
        options: PlannerOptions | None = None,
        checkpoints: tuple[float, ...] = (),
        progress_callback: Callable[[float, float], None] | None = None,
    ) -> PlanResult:
        """Plan from ``start`` to ``goal`` (shape (n,) each) within ``time_limit`` seconds.

        Every call plans with a fresh planner (AORRTC must not be reused) in
        OMPL's lifecycle: ``clear`` the setup, set the query, ``setup``, then
        the anytime loop (:class:`_AnytimeRun`) calls ``solve(ptc)``.

        Parameters
        ----------
        start, goal : ndarray, shape (n,)
        planner_name : str
            A name of :data:`PLANNERS`.
        time_limit : float
            Planning budget, s.
        seed : int
            Seed of BI²RRT*'s generator (see :meth:`make_planner`).
        options : PlannerOptions, optional
        checkpoints : tuple of float
            Times (s) at which the best cost is sampled and reported (for the
            planners that publish only on return, the ends of their solve slices).
        progress_callback : callable, optional
            ``progress_callback(time_s, best_cost)`` at the first solution and
            at each checkpoint: ``inf`` before the first solution (a
            heartbeat), the best cost when it improved.
        """
        entry = PLANNERS.get(planner_name)
        self.setup.clear()
        self.setup.setStartAndGoalStates(self.state(start), self.state(goal))
        planner = entry.factory(self, seed, options or PlannerOptions())
        self.setup.setPlanner(planner)
        self.setup.setup()
        calls0 = self.checker.calls
        run = _AnytimeRun(self.setup, self.n, start, goal, checkpoints, progress_callback)
        last, planning_time = run.drive(planner, entry, time_limit)
        progress, first = run.improvements, run.improvements[0][0] if run.improvements else None
        iterations = None
        if isinstance(planner, BI2RRTstar):
            # The planner records every improvement itself, at its exact time.
            iterations = int(planner.stats.iterations)
            if planner.stats.progress and run.best_path is not None:
                progress = [(float(t), float(c)) for t, c in planner.stats.progress]
                first = planner.stats.first_solution_time
        path = run.best_path if run.best_path is not None else np.zeros((0, self.n))
        return PlanResult(
            status=run.status(last),
            planner=planner_name,
            seed=seed,
            path=path,
            path_cost=path_length(path) if len(path) else math.inf,
            planning_time=planning_time,
            first_solution_time=first,
            progress=progress,
            collision_checks=self.checker.calls - calls0,
            iterations=iterations,
            invalid_solutions=run.invalid,
        )

    def certify_path(self, path: np.ndarray) -> bool:
        """True if a planned path is certified collision-free.

        Holonomic: conservative advancement along its edges. Differential
        drive: every edge converts into certified drive pieces
        (:func:`~hocil_plan.nonholonomic.convert_to_drive`).
        """
        if self.drive is None:
            return self.checker.certify_path(path)[0]
        return convert_to_drive(path, self.checker, self.drive).ok

    def simplify(self, path: np.ndarray, seed: int = 0, attempts: int = 300) -> np.ndarray:
        """Shortcut a path (seeded, deterministic) keeping it certified.

        A shortcut is accepted only if it passes the planner's motion check and
        the certificate (the checker's conservative advancement, or for a
        differential drive the certified conversion of the new edge), so a
        certified input path stays certified: every other piece is part of an
        input segment, or for a differential drive (whose shortcuts join
        vertices) an input edge.
        """
        discrete = self.motion_validator
        certify: MotionValidFn
        if isinstance(discrete, DriveMotionValidator):
            certify = discrete.certify
            snap = 1.0
        else:
            certify = self.checker.certify_motion
            snap = 0.3

        def certified_motion(a: np.ndarray, b: np.ndarray) -> bool:
            return discrete(a, b) and certify(a, b)

        return shortcut_path(
            path,
            certified_motion,
            np.random.default_rng(seed),
            attempts=attempts,
            snap_probability=snap,
        )
