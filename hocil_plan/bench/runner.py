"""Benchmark runs: the seed of a run, one run in a worker, and the whole sweep.

Fairness
--------
Every planner of a problem plans on the same
:class:`~hocil_plan.planning.PlanningProblem`: the same collision checker
(same safety margin), the same motion-check resolution, the same planner
options (range, goal bias, rewire factor where a planner has them), the same
start and goal, and run k of every planner uses the same seed
(:func:`run_seed`). Paths are simplified by the same seeded shortcutter with
the planner's motion check, and checked by the same independent
fine-resolution check.

Seeds and reproducibility
-------------------------
OMPL's C++ planners draw from OMPL's process-wide RNG. ``ompl.util.RNG.setSeed``
reseeds the generator of per-instance seeds even after sampling started
(OMPL logs an error that it "will not lead to deterministic sampling", which
is about instances created *before* the call; measured: the same seed gives
the same path and the same collision-check count, whatever ran before in the
process). Each run therefore seeds OMPL first, then builds a fresh
``PlanningProblem`` and planner, so every RNG the planner uses is created
after the seed. BI²RRT* owns a ``numpy.random.Generator`` seeded with the
same value. A worker runs one run at a time (a lock), because the RNG is
global to the process.

What is then identical between a sequential, a parallel and a Dask run of
the same seeds: everything that does not depend on the clock. That is the
whole record of a planner that stops at its first solution (RRTConnect) and
of BI²RRT* with an iteration cap (``iterations``) that it reaches within the
time limit, except wall-clock times and memory; and for every planner the
first solution whenever it is found
before the time limit. How far an anytime planner improves within a
wall-clock budget depends on the machine's speed and load, as for any
time-limited benchmark.

Measuring progress
------------------
Every run is planned by :meth:`~hocil_plan.planning.PlanningProblem.solve`,
the anytime loop of ``hocil plan`` too, which observes the best cost from
outside the same way for each planner family (the OMPL bindings expose
neither the intermediate-solution callback nor the planners' progress
properties to Python):

* RRTConnect, AORRTC: one ``solve`` whose termination condition is a Python
  function; it also polls the ProblemDefinition, to which these planners add
  each solution as they find it, so the times are exact to one iteration.
* BI²RRT*: one ``solve``; the planner records each improvement itself.
* RRT*, Informed RRT*, BIT* add their solution only when ``solve`` returns:
  a first ``solve`` with a cost threshold of infinity returns at the first
  solution, then ``solve`` continues in slices that end at each sample time.

The best cost is sampled at the times of :attr:`BenchSettings.schedule`
(every ``interval`` seconds, and at the table's budgets).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import itertools
import logging
import math
import multiprocessing
import os
import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from fnmatch import fnmatch
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
from ompl import util as ou

from hocil.errors import BenchConfigError
from hocil_plan.bench.journal import Journal, RunKey, key_of
from hocil_plan.bench.problems import (
    LoadedProblem,
    ProblemCache,
    ProblemRef,
    Suite,
    discover,
    load_suite,
)
from hocil_plan.collision import CollisionChecker, scene_is_free
from hocil_plan.nonholonomic import DriveMotionValidator
from hocil_plan.planning import PLANNERS, PlanningProblem, PlanStatus, benchmark_planners
from hocil_plan.shortcut import path_length, shortcut_path

log = logging.getLogger(__name__)

#: File (in the output folder) that receives OMPL's messages of local runs.
OMPL_MESSAGES = "ompl_messages.log"
#: Shortcut attempts of the common simplification step.
SIMPLIFY_ATTEMPTS = 100


def run_seed(problem_id: str, run: int, base: int = 0) -> int:
    """Seed of run ``run`` of every planner on ``problem_id``, in ``[1, 2^31 - 1)``.

    A run is keyed by (problem, planner, run index). The planner is
    deliberately not hashed: run k of every planner on a problem gets the same
    seed (the fairness rule); the seed is still a function of the key, so
    the key alone reproduces a run. ``base`` (``--seed``) shifts every seed.
    """
    digest = hashlib.sha256(f"{base}:{problem_id}:{run}".encode()).digest()
    # OMPL refuses a seed of 0; keep it in 31 bits for every RNG involved.
    return 1 + int.from_bytes(digest[:4], "big") % (2**31 - 2)


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class BenchSettings:
    """The settings that change results (stored in the manifest; a resume must match).

    Attributes
    ----------
    time_limit : float
        Planning budget of a run, s.
    interval : float or None
        Sampling period of the best cost, s (default: a tenth of the budget).
    budgets : tuple of float
        Times (s) of the summary table's cost columns (default: a tenth, a
        half and all of the budget); they are sampled too.
    iterations : int or None
        BI²RRT* iteration cap (deterministic runs); OMPL's planners have none.
    resolution : float or None
        Motion-check resolution of every problem (default: each problem's own).
    fine_resolution : float or None
        Step of the independent path check, rad or m; None skips it.
    seed : int
        Base of every run's seed (:func:`run_seed`).
    """

    time_limit: float = 1.0
    interval: float | None = None
    budgets: tuple[float, ...] = ()
    iterations: int | None = None
    resolution: float | None = None
    fine_resolution: float | None = 0.005
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise BenchConfigError(f"time limit must be positive, got {self.time_limit}")
        if self.interval is not None and not 0 < self.interval <= self.time_limit:
            raise BenchConfigError(
                f"interval must be in (0, time limit = {self.time_limit:g}], got {self.interval}"
            )
        for b in self.budgets:
            if not 0 < b <= self.time_limit:
                raise BenchConfigError(
                    f"budget {b:g} must be in (0, time limit = {self.time_limit:g}]"
                )
        if self.iterations is not None and self.iterations < 1:
            raise BenchConfigError(f"iterations must be >= 1, got {self.iterations}")
        for name in ("resolution", "fine_resolution"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise BenchConfigError(f"{name} must be positive, got {value}")
        if self.seed < 0:
            raise BenchConfigError(f"seed must be >= 0, got {self.seed}")

    @property
    def grid(self) -> tuple[float, ...]:
        """Sample times every ``interval`` up to the time limit (which is included)."""
        dt = self.interval if self.interval is not None else self.time_limit / 10.0
        count = max(1, math.ceil(self.time_limit / dt - 1e-9))
        return tuple(round(min(k * dt, self.time_limit), 9) for k in range(1, count + 1))

    @property
    def table_budgets(self) -> tuple[float, ...]:
        """The summary table's budgets, s."""
        t = self.time_limit
        budgets = self.budgets or (round(t / 10.0, 9), round(t / 2.0, 9), t)
        return tuple(sorted(set(budgets)))

    @property
    def schedule(self) -> tuple[float, ...]:
        """All sample times of the best cost: the grid and the budgets, s."""
        return tuple(sorted(set(self.grid) | set(self.table_budgets)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for the manifest)."""
        d = asdict(self)
        d["budgets"] = list(self.table_budgets)
        d["schedule"] = list(self.schedule)
        return d


@dataclass(frozen=True)
class RunTask:
    """One run to execute (picklable; sent to workers).

    Attributes
    ----------
    problem : ProblemRef
    start, goal : tuple of float
        Resolved configurations (workers do not repeat the IK).
    planner : str
    run : int
        Run index.
    seed : int
    settings : BenchSettings
    """

    problem: ProblemRef
    start: tuple[float, ...]
    goal: tuple[float, ...]
    planner: str
    run: int
    seed: int
    settings: BenchSettings

    @property
    def key(self) -> RunKey:
        """(problem id, planner, run index)."""
        return (self.problem.problem_id, self.planner, self.run)


@dataclass
class RunRecord:
    """Everything measured in one run (a line of the journal).

    Costs are path lengths in configuration space (rad, and m for a mobile
    base); ``None`` stands for "no solution" (an infinite cost) in JSON.

    Attributes
    ----------
    problem, planner, run, seed
        The run's key and seed.
    status : str
        A :class:`~hocil_plan.planning.PlanStatus` value.
    solved, approximate : bool
        Exact solution; approximate solution only.
    time : float
        Planning wall time, s.
    first_solution_time : float or None
        Time to the first exact solution, s.
    cost_at : list of float or None
        Best cost at each time of the settings' ``schedule``.
    improvements : list of [float, float]
        ``[time_s, cost]`` each time the best cost was seen to improve.
    final_cost, simplified_cost : float or None
        Length of the planner's path and of its simplification.
    segments, simplified_segments : int
    collision_checks, simplification_checks : int
        Configurations checked while planning and while simplifying.
    iterations : int or None
        BI²RRT* iterations.
    invalid_solutions : int
        Solutions the planner reported that do not join start and goal
        (:func:`joins`); they are not counted as solutions.
    memory_mb, peak_memory_mb : float
        Growth of the worker's resident memory during planning, and its peak, MB.
    fine_check, simplified_fine_check : bool or None
        The independent fine-resolution check of the two paths (None: not run).
    setup_time, simplification_time, fine_check_time, wall_time : float
        Seconds: building the problem for the run, simplifying, checking,
        and the whole run in the worker.
    worker : str
        ``host:pid`` of the process that ran it.
    error : str or None
        The exception of a crashed run.
    path, simplified_path : list of list of float
        Waypoints, shape (K, n).
    """

    problem: str
    planner: str
    run: int
    seed: int
    status: str = PlanStatus.UNKNOWN.value
    solved: bool = False
    approximate: bool = False
    time: float = 0.0
    first_solution_time: float | None = None
    cost_at: list[float | None] = field(default_factory=list)
    improvements: list[list[float]] = field(default_factory=list)
    final_cost: float | None = None
    simplified_cost: float | None = None
    segments: int = 0
    simplified_segments: int = 0
    collision_checks: int = 0
    simplification_checks: int = 0
    iterations: int | None = None
    invalid_solutions: int = 0
    memory_mb: float = 0.0
    peak_memory_mb: float = 0.0
    fine_check: bool | None = None
    simplified_fine_check: bool | None = None
    setup_time: float = 0.0
    simplification_time: float = 0.0
    fine_check_time: float = 0.0
    wall_time: float = 0.0
    worker: str = ""
    error: str | None = None
    path: list[list[float]] = field(default_factory=list)
    simplified_path: list[list[float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (no infinities)."""
        return asdict(self)

    @property
    def key(self) -> RunKey:
        """(problem id, planner, run index)."""
        return (self.problem, self.planner, self.run)


#: Fields that do not depend on the clock or the process (see the module docstring).
DETERMINISTIC_FIELDS = (
    "problem",
    "planner",
    "run",
    "seed",
    "status",
    "solved",
    "approximate",
    "final_cost",
    "simplified_cost",
    "segments",
    "simplified_segments",
    "collision_checks",
    "simplification_checks",
    "iterations",
    "fine_check",
    "simplified_fine_check",
    "path",
    "simplified_path",
)


# --------------------------------------------------------------------------- one run


def seed_ompl(seed: int) -> None:
    """Reseed OMPL's process-wide RNG without its "already started" error message."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


class _MemoryProbe:
    """Resident-memory growth and peak of this process over a span (Linux ``/proc``).

    Writing 5 to ``/proc/self/clear_refs`` resets the peak (``VmHWM``) to the
    current size, so each run's peak is its own although a worker runs many.
    """

    def __init__(self) -> None:
        self.start_kb = 0.0

    @staticmethod
    def _status(field_name: str) -> float:
        """A ``/proc/self/status`` field, kB (else the peak from ``getrusage``)."""
        with contextlib.suppress(OSError), open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field_name):
                    return float(line.split()[1])
        import resource

        return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)

    def start(self) -> None:
        """Reset the peak and note the current size."""
        with contextlib.suppress(OSError), open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        self.start_kb = self._status("VmRSS:")

    def stop(self) -> tuple[float, float]:
        """(growth, peak) in MB."""
        peak = self._status("VmHWM:")
        return max(0.0, peak - self.start_kb) / 1024.0, peak / 1024.0


def cost_samples(
    improvements: Sequence[Sequence[float]], schedule: Sequence[float], tolerance: float = 0.0
) -> list[float]:
    """Best cost at each time of ``schedule`` from ``(time, cost)`` improvements (inf before)."""
    out = []
    for t in schedule:
        costs = [c for s, c in improvements if s <= t + tolerance]
        out.append(min(costs) if costs else math.inf)
    return out


def fine_states(
    checker: CollisionChecker,
    path: np.ndarray,
    resolution: float,
    drive: Any = None,
) -> np.ndarray:
    """The configurations the independent check visits along ``path``.

    A holonomic path is sampled so that no coordinate moves more than
    ``resolution`` between samples. For a differential drive each edge is
    the turn-drive-turn motion the planner checked
    (:meth:`~hocil_plan.nonholonomic.DriveMotionValidator.motion_states`),
    sampled ``resolution`` apart.
    """
    path = np.asarray(path, dtype=float)
    if len(path) == 0:
        return path
    states = [path[:1]]
    mover = DriveMotionValidator(checker, resolution, drive) if drive is not None else None
    for a, b in itertools.pairwise(path):
        if mover is not None:
            states.append(mover.motion_states(a, b))
            continue
        steps = max(1, math.ceil(float(np.max(np.abs(b - a))) / resolution))
        t = np.arange(1, steps + 1)[:, None] / steps
        states.append(a + t * (b - a))
    return np.vstack(states)


def independent_check(checker: CollisionChecker, states: np.ndarray) -> bool:
    """True if every state is within limits and free of contact (margin 0).

    Uses Pinocchio's pair-by-pair ``computeCollisions`` on a fresh
    ``GeometryData``: no broadphase and no safety margin, so it shares
    neither the planner checker's data structure nor its tolerance (like
    :func:`hocil_plan.collision.fine_check_path`, whose Python pair loop is
    five times slower; a benchmark checks thousands of states per run). In a
    large scene the obstacles outside ``geom_model`` are checked pair by pair
    (:func:`hocil_plan.collision.scene_is_free`, without the scene's tree).
    """
    gdata = pin.GeometryData(checker.geom_model)
    model, data, gmodel = checker.model, checker.data, checker.geom_model
    for q in states:
        if not checker.in_bounds(q):
            return False
        if pin.computeCollisions(model, data, gmodel, gdata, q, True):
            return False
        if checker.scene is not None and not scene_is_free(checker, gdata.oMg, margin=0.0):
            return False
    return True


_WORKER_LOCK = threading.Lock()
_WORKER_CACHE = ProblemCache()
_WORKER_READY = [False]


def _worker_identity() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def execute_run(task: RunTask) -> RunRecord:
    """Execute one run (in whatever process calls it); never raises for a failed run.

    A planner exception becomes a record with status ``crash`` and the
    error; a crash of the process itself is handled by the caller.
    """
    with _WORKER_LOCK:
        if not _WORKER_READY[0]:
            if not _OMPL_OUTPUT:  # a Dask worker: only errors, into the worker's log
                ou.setLogLevel(ou.LogLevel.LOG_ERROR)
            _WORKER_READY[0] = True
        t_begin = time.perf_counter()
        record = RunRecord(task.problem.problem_id, task.planner, task.run, task.seed)
        record.worker = _worker_identity()
        settings = task.settings
        try:
            loaded = _WORKER_CACHE.get(
                task.problem, settings.resolution, np.array(task.start), np.array(task.goal)
            )
            _run_into(record, loaded, task)
        except Exception as exc:  # a planner bug must not end a benchmark of hundreds of runs
            log.exception("run %s failed", task.key)
            record.status = PlanStatus.CRASH.value
            record.error = f"{type(exc).__name__}: {exc}"
            record.cost_at = [None] * len(settings.schedule)
        record.wall_time = time.perf_counter() - t_begin
        return record


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _run_into(record: RunRecord, loaded: LoadedProblem, task: RunTask) -> None:
    settings = task.settings
    t_setup = time.perf_counter()
    seed_ompl(task.seed)
    problem = PlanningProblem(loaded.checker, loaded.resolution, drive=loaded.drive)
    options = loaded.options
    if settings.iterations is not None and PLANNERS.get(task.planner).iteration_cap:
        options = replace(options, max_iterations=settings.iterations)
    checker = loaded.checker
    memory = _MemoryProbe()
    record.setup_time = time.perf_counter() - t_setup
    checks0 = checker.calls
    memory.start()
    start, goal, budget = loaded.start, loaded.goal, settings.time_limit
    planned = problem.solve(
        start, goal, task.planner, budget, task.seed, options, settings.schedule
    )
    record.memory_mb, record.peak_memory_mb = memory.stop()
    record.collision_checks = checker.calls - checks0
    record.status = planned.status.value
    record.solved = planned.status is PlanStatus.EXACT_SOLUTION
    record.approximate = planned.status is PlanStatus.APPROXIMATE_SOLUTION
    record.time = planned.planning_time
    record.first_solution_time = planned.first_solution_time
    record.improvements = [[t, c] for t, c in planned.progress]
    record.iterations = planned.iterations
    record.invalid_solutions = planned.invalid_solutions
    if planned.invalid_solutions:
        record.error = (
            f"the planner reported {planned.invalid_solutions} solution(s) that do not join "
            "start and goal (ignored)"
        )
    record.cost_at = [_finite(c) for c in cost_samples(planned.progress, settings.schedule)]
    if not record.solved:
        return
    path = planned.path
    record.final_cost = path_length(path)
    record.segments = len(path) - 1
    record.path = path.tolist()
    t0 = time.perf_counter()
    checks0 = checker.calls
    simplified = shortcut_path(
        path,
        problem.motion_validator,
        np.random.default_rng(task.seed),
        attempts=SIMPLIFY_ATTEMPTS,
        # A differential drive's edges are valid only whole (hocil_plan.planning.simplify).
        snap_probability=1.0 if loaded.drive is not None else 0.3,
    )
    record.simplification_time = time.perf_counter() - t0
    record.simplification_checks = checker.calls - checks0
    record.simplified_cost = path_length(simplified)
    record.simplified_segments = len(simplified) - 1
    record.simplified_path = simplified.tolist()
    if settings.fine_resolution is not None:
        t0 = time.perf_counter()
        res = settings.fine_resolution
        record.fine_check = independent_check(
            checker, fine_states(checker, path, res, loaded.drive)
        )
        record.simplified_fine_check = independent_check(
            checker, fine_states(checker, simplified, res, loaded.drive)
        )
        record.fine_check_time = time.perf_counter() - t0


# --------------------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class BenchConfig:
    """A whole benchmark (the ``hocil bench`` command line).

    Attributes
    ----------
    suites : tuple of str
        SUITE arguments (see :mod:`hocil_plan.bench.problems`).
    planners : tuple of str
    runs : int
        Runs per (problem, planner): indices ``0 .. runs - 1``.
    run_indices : tuple of int or None
        Run only these indices instead (to reproduce single runs).
    only : tuple of str
        ``fnmatch`` patterns of problem ids to keep.
    settings : BenchSettings
    jobs : int
        Local worker processes; 0 runs in this process.
    scheduler : str or None
        Address of a Dask scheduler; overrides ``jobs``.
    out : Path
    resume : bool
    robot : str or None
        ``robot.yaml`` of MoveIt folders without one.
    plots : bool
    """

    suites: tuple[str, ...]
    planners: tuple[str, ...] = field(default_factory=benchmark_planners)
    runs: int = 10
    run_indices: tuple[int, ...] | None = None
    only: tuple[str, ...] = ()
    settings: BenchSettings = field(default_factory=BenchSettings)
    jobs: int = 1
    scheduler: str | None = None
    out: Path = Path("bench_out")
    resume: bool = False
    robot: str | None = None
    plots: bool = True

    def __post_init__(self) -> None:
        if not self.suites:
            raise BenchConfigError("no SUITE given")
        unknown = [p for p in self.planners if p not in PLANNERS]
        if unknown or not self.planners:
            raise BenchConfigError(
                f"unknown planner(s) {', '.join(unknown) or '(none given)'}; "
                f"known: {', '.join(PLANNERS.names())}"
            )
        if len(set(self.planners)) != len(self.planners):
            raise BenchConfigError("a planner is listed twice")
        if self.runs < 1:
            raise BenchConfigError(f"runs must be >= 1, got {self.runs}")
        if self.run_indices is not None and any(k < 0 for k in self.run_indices):
            raise BenchConfigError("run indices must be >= 0")
        if self.jobs < 0:
            raise BenchConfigError(f"jobs must be >= 0, got {self.jobs}")

    @property
    def indices(self) -> tuple[int, ...]:
        """The run indices to execute."""
        return self.run_indices if self.run_indices is not None else tuple(range(self.runs))


@dataclass(frozen=True)
class ProgressEvent:
    """A run finished: counts, times (s) and the run's record."""

    done: int
    total: int
    elapsed: float
    eta: float | None
    record: RunRecord


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` produced.

    Attributes
    ----------
    out : Path
    suite : Suite
    records : list of dict
        Every recorded run of the benchmark's problems (journal order).
    executed : int
        Runs executed by this call (the others were resumed).
    interrupted : bool
    elapsed : float
        Wall time of this call, s.
    outputs : dict of str to Path
    """

    out: Path
    suite: Suite
    records: list[dict[str, Any]]
    executed: int
    interrupted: bool
    elapsed: float
    outputs: dict[str, Path] = field(default_factory=dict)


def plan_tasks(suite: Suite, config: BenchConfig) -> list[RunTask]:
    """Every run of the benchmark, problem by problem (so workers' caches hit)."""
    tasks = []
    for problem in suite.problems:
        pid = problem.ref.problem_id
        for planner in config.planners:
            for k in config.indices:
                tasks.append(
                    RunTask(
                        problem=problem.ref,
                        start=tuple(float(v) for v in problem.start),
                        goal=tuple(float(v) for v in problem.goal),
                        planner=planner,
                        run=k,
                        seed=run_seed(pid, k, config.settings.seed),
                        settings=config.settings,
                    )
                )
    return tasks


class _Backend(Protocol):
    capacity: int

    def submit(self, task: RunTask) -> cf.Future[RunRecord]: ...

    def restart(self) -> None: ...

    def close(self, cancel: bool) -> None: ...


#: OMPL's message handler of this process, kept alive while OMPL uses it.
_OMPL_OUTPUT: list[Any] = []


def redirect_ompl_messages(path: Path | None) -> None:
    """Send OMPL's messages (warnings and errors) to ``path`` instead of the terminal.

    Planners print diagnostics from C++ (AORRTC's "zero-length path found",
    for example) that would tear up the progress bar; the file keeps them.
    ``None`` restores the terminal.
    """
    if path is None:
        handler = ou.OutputHandlerSTD()
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        handler = ou.OutputHandlerFile(str(path))
    ou.useOutputHandler(handler)
    _OMPL_OUTPUT[:] = [handler]
    ou.setLogLevel(ou.LogLevel.LOG_WARN)


def _quiet_worker(messages: str | None = None) -> None:
    """Initialiser of local workers: OMPL's messages to a file, no nanobind exit reports."""
    import atexit

    if messages is not None:
        redirect_ompl_messages(Path(messages))
    else:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)

    def _silence_teardown() -> None:
        # nanobind prints harmless "leaked instance" reports during interpreter
        # teardown (NOTES.md); they would clutter the progress display.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)

    atexit.register(_silence_teardown)


class _LocalPool:
    """A process pool of ``jobs`` spawned workers (crash-isolated from the caller)."""

    def __init__(self, jobs: int, messages: Path | None = None) -> None:
        self.capacity = jobs
        self._jobs = jobs
        self._messages = str(messages) if messages is not None else None
        self._pool = self._make()

    def _make(self) -> cf.ProcessPoolExecutor:
        # spawn, not fork: the parent holds OMPL/Pinocchio state and maybe threads.
        return cf.ProcessPoolExecutor(
            max_workers=self._jobs,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_quiet_worker,
            initargs=(self._messages,),
        )

    def submit(self, task: RunTask) -> cf.Future[RunRecord]:
        return self._pool.submit(execute_run, task)

    def restart(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._make()

    def close(self, cancel: bool) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _InProcess:
    """Runs each task in the calling process when it is submitted."""

    capacity = 1

    def __init__(self, messages: Path | None = None) -> None:
        self._messages = messages
        if messages is not None:
            redirect_ompl_messages(messages)

    def submit(self, task: RunTask) -> cf.Future[RunRecord]:
        future: cf.Future[RunRecord] = cf.Future()
        future.set_result(execute_run(task))
        return future

    def restart(self) -> None:
        """Nothing to restart."""

    def close(self, cancel: bool) -> None:
        """Give OMPL's messages back to the terminal."""
        if self._messages is not None:
            redirect_ompl_messages(None)


#: A run whose worker process died this many times is recorded as a crash.
MAX_ATTEMPTS = 2


def _crash_record(task: RunTask, reason: str) -> RunRecord:
    record = RunRecord(task.problem.problem_id, task.planner, task.run, task.seed)
    record.status = PlanStatus.CRASH.value
    record.error = reason
    record.cost_at = [None] * len(task.settings.schedule)
    return record


def execute_tasks(
    tasks: Sequence[RunTask],
    backend: _Backend,
    on_record: Callable[[RunRecord], None],
) -> None:
    """Run ``tasks`` on ``backend``, keeping at most ``capacity`` in flight.

    A worker process that dies (a segfault in a planner) breaks a local
    pool: the pool is restarted and the runs that were in flight are
    resubmitted; one that was in flight :data:`MAX_ATTEMPTS` times is
    recorded as a crash. Records reach ``on_record`` as runs finish.
    """
    queue = list(reversed(tasks))
    attempts: dict[RunKey, int] = {}
    flight: dict[cf.Future[RunRecord], RunTask] = {}
    try:
        while queue or flight:
            while queue and len(flight) < backend.capacity:
                task = queue.pop()
                flight[backend.submit(task)] = task
            done, _ = cf.wait(flight, return_when=cf.FIRST_COMPLETED)
            broken = False
            for future in done:
                task = flight.pop(future)
                try:
                    on_record(future.result())
                except cf.process.BrokenProcessPool:
                    broken = True
                    attempts[task.key] = attempts.get(task.key, 0) + 1
                    if attempts[task.key] >= MAX_ATTEMPTS:
                        on_record(_crash_record(task, "the worker process died during the run"))
                    else:
                        queue.append(task)
                except cf.CancelledError:
                    queue.append(task)
                except Exception as exc:  # e.g. a Dask worker killed too often
                    on_record(_crash_record(task, f"{type(exc).__name__}: {exc}"))
            if broken:
                for task in list(flight.values()):
                    attempts[task.key] = attempts.get(task.key, 0) + 1
                    if attempts[task.key] >= MAX_ATTEMPTS:
                        on_record(_crash_record(task, "the worker process died during the run"))
                    else:
                        queue.append(task)
                flight.clear()
                log.warning("a worker process died; restarting the pool")
                backend.restart()
    except BaseException:
        backend.close(cancel=True)
        raise
    backend.close(cancel=False)


def _meta() -> dict[str, Any]:
    from hocil_plan.bench import __version__, ompl_version

    return {
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "hostname": socket.gethostname(),
        "hocil_version": __version__,
        "ompl_version": ompl_version(),
    }


def select(refs: Iterable[ProblemRef], patterns: Sequence[str]) -> list[ProblemRef]:
    """The problems whose id matches one of the ``fnmatch`` patterns (all if none)."""
    refs = list(refs)
    if not patterns:
        return refs
    return [r for r in refs if any(fnmatch(r.problem_id, p) for p in patterns)]


def run_benchmark(
    config: BenchConfig,
    progress: Callable[[ProgressEvent], None] | None = None,
    write_outputs: bool = True,
) -> BenchmarkResult:
    """Run (or resume) a benchmark and write its outputs.

    Parameters
    ----------
    config : BenchConfig
    progress : callable, optional
        Called with a :class:`ProgressEvent` after each run.
    write_outputs : bool
        Write the logs, database, tables and plots at the end (also after an
        interruption, from the runs completed so far).

    Returns
    -------
    BenchmarkResult

    Raises
    ------
    BenchConfigError, SuiteError, WorldFileError
        Bad settings or input, before anything runs.
    KeyboardInterrupt
        Re-raised after the outputs of the completed runs are written.
    """
    from hocil_plan.bench.moveit import load_robot_config

    t_begin = time.perf_counter()
    robot = load_robot_config(config.robot) if config.robot else None
    refs = select(discover(config.suites, robot), config.only)
    if not refs:
        raise BenchConfigError(f"no problem matches --only {' '.join(config.only)}")
    suite = load_suite(refs, config.settings.resolution)
    journal = Journal(config.out)
    journal.open(config.settings.to_dict(), config.resume, _meta())
    tasks = [t for t in plan_tasks(suite, config) if t.key not in journal.records]
    total = len(tasks)
    done = [0]
    t_runs = time.perf_counter()

    def on_record(record: RunRecord) -> None:
        journal.append(record.to_dict())
        done[0] += 1
        if progress is not None:
            elapsed = time.perf_counter() - t_runs
            eta = elapsed / done[0] * (total - done[0]) if done[0] else None
            progress(ProgressEvent(done[0], total, elapsed, eta, record))

    backend: _Backend
    if config.scheduler:
        from hocil_plan.bench.cluster import DaskBackend

        backend = DaskBackend(config.scheduler)
    elif config.jobs == 0:
        backend = _InProcess(config.out / OMPL_MESSAGES)
    else:
        backend = _LocalPool(min(config.jobs, max(1, total)), config.out / OMPL_MESSAGES)
    interrupted = False
    try:
        execute_tasks(tasks, backend, on_record)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        journal.close()
        ids = {p.ref.problem_id for p in suite.problems}
        records = [r for r in journal.records.values() if r["problem"] in ids]
        result = BenchmarkResult(
            out=config.out,
            suite=suite,
            records=records,
            executed=done[0],
            interrupted=interrupted,
            elapsed=time.perf_counter() - t_begin,
        )
        if write_outputs and records:
            from hocil_plan.bench.report import write_report

            result.outputs = write_report(result, config, journal.manifest)
    return result


def records_by_key(records: Iterable[dict[str, Any]]) -> dict[RunKey, dict[str, Any]]:
    """Index run records by (problem, planner, run)."""
    return {key_of(r): r for r in records}


def deterministic_part(record: dict[str, Any]) -> dict[str, Any]:
    """The fields of a record that must not depend on the clock or the process."""
    return {k: record[k] for k in DETERMINISTIC_FIELDS}
