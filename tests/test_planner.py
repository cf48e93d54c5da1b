"""BI²RRT*: OMPL lifecycle contract, anytime cost, determinism, collision-free paths."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og

from hocil.world import load_world
from hocil_plan.bi2rrtstar import BI2RRTstar, sample_prolate_hyperspheroid
from hocil_plan.collision import fine_check_path
from hocil_plan.nearest import IncrementalKDTree
from hocil_plan.nonholonomic import DriveConfig
from hocil_plan.pipeline import make_checker, resolve_query
from hocil_plan.planning import PlannerOptions, PlanningProblem, PlanStatus, segment_count
from hocil_plan.shortcut import path_length, perturb_path, shortcut_path, tighten_path

WORLDS = Path(__file__).resolve().parents[1] / "worlds"
CIRCLES = [((0.0, 0.0), 0.35), ((0.5, 0.55), 0.2), ((-0.5, -0.5), 0.25)]


def circle_free(x: np.ndarray) -> bool:
    return all((x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2 > r * r for c, r in CIRCLES)


def make_2d_setup() -> tuple[og.SimpleSetup, ob.StateSpace]:
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(-1.0)
    bounds.setHigh(1.0)
    space.setBounds(bounds)
    space.setup()
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: circle_free(np.array(s[0:2])))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(0.002)
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    start, goal = si.allocState(), si.allocState()
    space.copyFromReals(start, [-0.9, 0.0])
    space.copyFromReals(goal, [0.9, 0.1])
    ss.setStartAndGoalStates(start, goal)
    return ss, space


def solution_array(ss: og.SimpleSetup, n: int) -> np.ndarray:
    path = ss.getSolutionPath()
    return np.array([path.getState(i)[0:n] for i in range(path.getStateCount())])


def dense_free_2d(path: np.ndarray, step: float = 1e-3) -> bool:
    for a, b in itertools.pairwise(path):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, k + 1):
            if not circle_free(a + t * (b - a)):
                return False
    return True


def test_lifecycle_contract_through_simple_setup() -> None:
    """OMPL's PlannerTest contract: solve, solve again, clear, solve after immediate stop."""
    ss, _ = make_2d_setup()
    planner = BI2RRTstar(ss.getSpaceInformation(), seed=3)
    ss.setPlanner(planner)
    assert ss.solve(0.5).getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    cost1 = planner.best_cost
    path1 = solution_array(ss, 2)
    assert dense_free_2d(path1)
    # A second solve continues the same trees and can only improve.
    assert ss.solve(0.5).getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.best_cost <= cost1 + 1e-12
    assert planner.stats.iterations > 0
    graph = planner.search_graph()
    for label in ("start", "goal"):
        parents, costs = graph[f"{label}_parents"], graph[f"{label}_costs"]
        vertices = graph[f"{label}_vertices"]
        assert parents[0] == -1 and np.all(parents[1:] >= 0)
        # Cost-to-come is the parent's cost plus the edge length, for every node.
        edges = np.linalg.norm(vertices[1:] - vertices[parents[1:]], axis=1)
        assert np.allclose(costs[1:], costs[parents[1:]] + edges, atol=1e-9)
    # clear() forgets everything.
    ss.clear()
    assert planner.best_cost == math.inf
    assert planner.stats.iterations == 0
    # A termination condition that is already true: no crash, no solution.
    stopped = planner.solve(ob.PlannerTerminationCondition(lambda: True))
    assert stopped.getStatus() == ob.PlannerStatus.TIMEOUT
    assert ss.solve(0.5).getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    assert dense_free_2d(solution_array(ss, 2))


def test_benchmark_runs_python_planner(tmp_path: Path) -> None:
    from ompl import tools as ot

    ss, _ = make_2d_setup()
    bench = ot.Benchmark(ss, "circles")
    bench.addPlanner(BI2RRTstar(ss.getSpaceInformation(), seed=1))
    bench.addPlanner(og.RRTConnect(ss.getSpaceInformation()))
    req = ot.Request()
    req.maxTime = 0.2
    req.runCount = 2
    req.displayProgress = False
    req.saveConsoleOutput = False
    bench.benchmark(req)
    log = tmp_path / "bench.log"
    bench.saveResultsToFile(str(log))
    text = log.read_text()
    assert "BI2RRTstar" in text and "RRTConnect" in text


def test_invalid_start_is_a_status() -> None:
    ss, space = make_2d_setup()
    si = ss.getSpaceInformation()
    start, goal = si.allocState(), si.allocState()
    space.copyFromReals(start, [0.0, 0.0])  # inside the first circle
    space.copyFromReals(goal, [0.9, 0.1])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(BI2RRTstar(si, seed=0))
    assert ss.solve(0.2).getStatus() == ob.PlannerStatus.INVALID_START


def test_anytime_cost_never_increases_nor_beats_straight_line() -> None:
    ss, _ = make_2d_setup()
    planner = BI2RRTstar(ss.getSpaceInformation(), seed=11)
    ss.setPlanner(planner)
    c_min = float(np.linalg.norm(np.array([0.9, 0.1]) - np.array([-0.9, 0.0])))
    costs = []
    for _ in range(6):
        ss.solve(0.25)
        costs.append(planner.best_cost)
    trace = [c for _, c in planner.stats.progress]
    assert len(trace) >= 2
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(trace))
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(costs))
    assert min(trace) >= c_min - 1e-9
    # The published path has the reported cost.
    assert path_length(solution_array(ss, 2)) == pytest.approx(planner.best_cost, rel=1e-9)


def test_same_seed_same_path_different_seed_different_path() -> None:
    def run(seed: int) -> np.ndarray:
        ss, _ = make_2d_setup()
        planner = BI2RRTstar(ss.getSpaceInformation(), seed=seed)
        planner.set_param("max_iterations", 1500)
        ss.setPlanner(planner)
        assert ss.solve(30.0).getStatus() == ob.PlannerStatus.EXACT_SOLUTION
        return planner.best_path()

    a, b, c = run(5), run(5), run(6)
    assert a.shape == b.shape and np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_parameters_are_declared_and_validated() -> None:
    ss, _ = make_2d_setup()
    planner = BI2RRTstar(ss.getSpaceInformation())
    planner.setRange(0.3)
    planner.setup()
    assert planner.getRange() == pytest.approx(0.3)
    with pytest.raises(ValueError, match="goal_bias"):
        planner.set_param("goal_bias", 1.5)
    with pytest.raises(KeyError, match="no parameter"):
        planner.set_param("bogus", 1.0)


def test_informed_samples_lie_in_the_prolate_hyperspheroid() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=6), rng.normal(size=6)
    c_min = float(np.linalg.norm(b - a))
    c_best = 1.3 * c_min
    xs = sample_prolate_hyperspheroid(rng, a, b, c_best, 20000)
    sums = np.linalg.norm(xs - a, axis=1) + np.linalg.norm(xs - b, axis=1)
    assert np.all(sums <= c_best + 1e-9)
    # Uniform in a centrally symmetric set: the mean is the centre.
    assert np.allclose(xs.mean(axis=0), 0.5 * (a + b), atol=0.02 * c_best)
    # It fills the set: some samples are close to the boundary.
    assert np.max(sums) > c_best * 0.995


def test_incremental_kdtree_matches_brute_force() -> None:
    rng = np.random.default_rng(1)
    index = IncrementalKDTree(5, capacity=8)
    pts = rng.uniform(-1, 1, size=(900, 5))
    for k, p in enumerate(pts):
        index.add(p)
        if k % 37 == 0:
            x = rng.uniform(-1, 1, size=5)
            d = np.linalg.norm(pts[: k + 1] - x, axis=1)
            assert index.nearest(x) == int(np.argmin(d))
            got = np.sort(index.within(x, 0.8))
            assert np.array_equal(got, np.flatnonzero(d <= 0.8))


def test_shortcut_never_lengthens_and_stays_valid() -> None:
    rng = np.random.default_rng(2)

    def motion_free(a: np.ndarray, b: np.ndarray) -> bool:
        return dense_free_2d(np.array([a, b]), step=2e-3)

    for _ in range(5):
        path = np.array(
            [[-0.9, 0.0], [-0.6, 0.6], [-0.2, 0.6], [0.1, 0.45], [0.4, 0.2], [0.9, 0.1]]
        )
        assert dense_free_2d(path)
        short = shortcut_path(path, motion_free, rng, attempts=100)
        assert np.array_equal(short[0], path[0]) and np.array_equal(short[-1], path[-1])
        assert path_length(short) <= path_length(path) + 1e-12
        assert dense_free_2d(short, step=2e-3)
    assert path_length(short) < path_length(path) - 0.05


def test_tighten_never_lengthens_and_stays_valid() -> None:
    def motion_free(a: np.ndarray, b: np.ndarray) -> bool:
        return dense_free_2d(np.array([a, b]), step=2e-3)

    path = np.array([[-0.9, 0.0], [-0.6, 0.7], [0.0, 0.75], [0.6, 0.0], [0.9, 0.1]])
    assert dense_free_2d(path)
    tight = tighten_path(path, motion_free, sweeps=10)
    assert np.array_equal(tight[0], path[0]) and np.array_equal(tight[-1], path[-1])
    assert path_length(tight) < path_length(path) - 0.05
    assert dense_free_2d(tight, step=2e-3)


def test_perturbation_slides_a_tight_path_along_the_obstacle() -> None:
    """Where midpoint tightening is stuck, hill climbing still shortens the path."""

    def motion_free(a: np.ndarray, b: np.ndarray) -> bool:
        return dense_free_2d(np.array([a, b]), step=2e-3)

    path = tighten_path(
        np.array([[-0.9, 0.0], [-0.6, 0.7], [0.0, 0.75], [0.6, 0.0], [0.9, 0.1]]),
        motion_free,
        sweeps=50,
    )
    assert np.allclose(tighten_path(path, motion_free, sweeps=5), path)  # stuck
    rng = np.random.default_rng(4)
    better = perturb_path(path, motion_free, rng, moves=3000)
    assert np.array_equal(better[0], path[0]) and np.array_equal(better[-1], path[-1])
    assert path_length(better) < path_length(path) - 1e-3
    assert dense_free_2d(better, step=2e-3)
    # A deadline in the past, or a stop that has fired: no move at all.
    assert np.array_equal(perturb_path(path, motion_free, rng, moves=3000, deadline=0.0), path)
    assert np.array_equal(perturb_path(path, motion_free, rng, moves=3000, stop=lambda: True), path)
    # A budget of 25 checked moves is kept (one motion_valid call per rejected first
    # edge, two otherwise), and the same seed gives the same result.
    capped, calls = [], []
    for _ in range(2):
        count = [0]

        def counted(a: np.ndarray, b: np.ndarray, count: list[int] = count) -> bool:
            count[0] += 1
            return motion_free(a, b)

        rng9 = np.random.default_rng(9)
        capped.append(perturb_path(path, counted, rng9, moves=3000, max_checks=25))
        calls.append(count[0])
    assert np.array_equal(capped[0], capped[1]) and calls[0] == calls[1]
    assert 25 <= calls[0] <= 50
    assert path_length(capped[0]) <= path_length(path)


def test_segment_count_matches_ompl_discretisation() -> None:
    assert segment_count(np.zeros(3), np.array([0.1, 0.0, 0.0]), 0.02) == 5
    assert segment_count(np.zeros(3), np.array([0.1001, 0.0, 0.0]), 0.02) == 6
    assert segment_count(np.zeros(3), np.zeros(3), 0.02) == 1


@pytest.fixture(scope="module")
def four_cubes():  # type: ignore[no-untyped-def]
    world = load_world(WORLDS / "four_cubes.yaml")
    checker = make_checker(world)
    rng = np.random.default_rng(world.planner.seed)
    start = resolve_query(world, checker, world.start, "start", rng)
    goal = resolve_query(world, checker, world.goal, "goal", rng, reference=start)
    return world, checker, start, goal


@pytest.mark.parametrize("planner", ["bi2rrtstar", "rrtconnect", "rrtstar"])
def test_mobile_manipulator_paths_are_collision_free(four_cubes, planner: str) -> None:  # type: ignore[no-untyped-def]
    _world, checker, start, goal = four_cubes
    problem = PlanningProblem(checker, 0.01)
    # A checkpoint long before any first solution: the run must go on through it.
    result = problem.solve(
        start,
        goal,
        planner,
        time_limit=1.5,
        seed=1,
        options=PlannerOptions(range=2.0),
        checkpoints=(0.002, 0.5),
    )
    assert result.status is PlanStatus.EXACT_SOLUTION
    assert np.allclose(result.path[0], start) and np.allclose(result.path[-1], goal)
    assert result.collision_checks > 0
    assert (
        result.first_solution_time is not None
        and result.first_solution_time <= result.planning_time
    )
    # The straight line is blocked by the cubes, and no path beats it.
    assert not checker.certify_motion(start, goal)
    assert result.path_cost >= float(np.linalg.norm(goal - start)) - 1e-9
    # Independent check (pairwise coal, no broadphase) at a max-norm step no
    # coarser than the planner's Euclidean resolution. The pipeline adds the
    # conservative-advancement certificate on top (tests/test_cli.py).
    ok, bad = fine_check_path(checker, result.path, resolution=0.01)
    assert ok, f"segment {bad} collides"


@pytest.mark.parametrize(
    ("world_name", "drive"), [("tabletop", False), ("four_cubes", False), ("default", True)]
)
def test_bi2rrtstar_returns_within_its_time_limit(world_name: str, drive: bool) -> None:
    """The anytime refinement (shortcuts, tightening) must not outlast the budget.

    A refinement step that cannot be interrupted once made BI²RRT* overrun a
    10 s budget by up to 50 s on the tabletop; the slack here allows for a
    loaded machine, not for such a step.
    """
    world = load_world(WORLDS / f"{world_name}.yaml")
    checker = make_checker(world)
    rng = np.random.default_rng(world.planner.seed)
    start = resolve_query(world, checker, world.start, "start", rng)
    goal = resolve_query(world, checker, world.goal, "goal", rng, reference=start)
    problem = PlanningProblem(
        checker, world.planner.motion_resolution, drive=DriveConfig() if drive else None
    )
    result = problem.solve(start, goal, "bi2rrtstar", time_limit=3.0, seed=5)
    assert result.status is PlanStatus.EXACT_SOLUTION
    assert result.planning_time < 3.0 + 1.0


def test_registry_flags_and_benchmark_defaults() -> None:
    """Every planner is driven by its entry's flags; the benchmark set leaves RRT* out."""
    from hocil_plan.planning import PLANNERS, PlannerEntry, benchmark_planners

    assert benchmark_planners() == (
        "bi2rrtstar",
        "rrtconnect",
        "informedrrtstar",
        "bitstar",
        "aorrtc",
    )
    for name, entry in PLANNERS.items():
        assert not (entry.single_solve and entry.publishes_on_return), name
    assert [n for n, e in PLANNERS.items() if e.single_solve] == ["aorrtc"]
    assert [n for n, e in PLANNERS.items() if not e.anytime] == ["rrtconnect"]
    with pytest.raises(ValueError, match="single-solve"):
        PlannerEntry(PLANNERS.get("aorrtc").factory, "X", True, True, True)
    with pytest.raises(KeyError, match="unknown planner 'dijkstra'"):
        PLANNERS.get("dijkstra")


def test_progress_heartbeat_then_non_increasing_costs(four_cubes) -> None:  # type: ignore[no-untyped-def]
    """The anytime loop reports inf at a checkpoint before the first solution, then costs."""
    _world, checker, start, goal = four_cubes
    calls: list[tuple[float, float]] = []
    result = PlanningProblem(checker, 0.02).solve(
        start,
        goal,
        "bi2rrtstar",
        time_limit=5.0,
        seed=1,
        options=PlannerOptions(max_iterations=400),
        checkpoints=(1e-6, 0.5),
        progress_callback=lambda t, c: calls.append((t, c)),
    )
    assert result.solved and result.iterations == 400
    assert calls[0][1] == math.inf
    costs = [c for _, c in calls[1:]]
    assert costs and all(b < a for a, b in itertools.pairwise(costs))
    assert costs[-1] == pytest.approx(result.path_cost)


def test_a_failing_progress_callback_ends_the_run_and_is_raised(four_cubes) -> None:  # type: ignore[no-untyped-def]
    """An exception inside OMPL's solve() would abort the process: it is raised after it."""
    _world, checker, start, goal = four_cubes

    def fail(t: float, cost: float) -> None:
        raise RuntimeError("callback failed")

    problem = PlanningProblem(checker, 0.02)
    with pytest.raises(RuntimeError, match="callback failed"):
        problem.solve(
            start, goal, "rrtconnect", time_limit=5.0, checkpoints=(1e-6,), progress_callback=fail
        )
    # The problem is still usable afterwards.
    assert problem.solve(start, goal, "rrtconnect", time_limit=5.0).solved
