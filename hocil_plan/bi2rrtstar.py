"""BI²RRT*: bidirectional informed RRT*, the thesis' Algorithm 1 (Sec. 2.3.2).

The planner is an :class:`ompl.base.Planner`, so ``SimpleSetup`` and
``ompl.tools.Benchmark`` drive it exactly like OMPL's own planners. It plans on
a flat ``RealVectorStateSpace`` (see NOTES.md: OMPL's informed samplers need a
flat space, and reading a flat state is 4x cheaper).

Per iteration (Algorithm 1), with the active tree ``T_a`` and the other ``T_b``:

1. **Sample.** Before the first solution: the other tree's root with
   probability ``goal_bias``, a uniform sample otherwise (RandomSample). After
   it: a uniform sample of the prolate hyperspheroid with foci ``X_init``,
   ``X_target``, transverse diameter ``c_best`` and ``c_min = ||X_target -
   X_init||`` (EllipseSample; Gammell et al., IROS 2014, Alg. 2).
2. **NewNode.** Steer from the nearest node ``X_near`` towards the sample by at
   most the range ``u``.
3. **ChooseParent / RewireTree** among the nodes within the asymptotically
   optimal radius ``r(N) = min(u, gamma (log N / N)^(1/d))`` with
   ``gamma = eta * 2 (1 + 1/d)^(1/d) (mu(X) / zeta_d)^(1/d)`` (Karaman &
   Frazzoli, IJRR 2011, Thm. 38; ``eta`` is the rewire factor). Candidate
   parents are tried in order of cost, so the motion check stops at the first
   collision-free one (lazy ChooseParent).
4. **Connect.** The other tree takes one NewNode step from its node nearest
   to the new node ``X_last`` (its ``X_connect_near``), and if the straight
   line from that ``X_connect_new`` to ``X_last`` is free, the trees are
   merged into a candidate solution. Every connection is kept, because later
   rewiring lowers the cost of either side; ``c_best`` is the minimum over
   all of them, recomputed each iteration.
5. **Swap** the roles of the trees.

Two interpretation choices, both stated because Algorithm 1 is silent:

* Algorithm 1 inserts ``X_connect_new`` into ``T_t`` only implicitly (it
  checks the edge ``X_connect_new -> X_last``, not ``X_connect_near ->
  X_connect_new``). We check both edges and insert ``X_connect_new`` with
  ChooseParent/Rewire, so that every tree edge is collision-checked.
* A new node whose cost-to-come plus straight-line cost-to-go to the other
  root is already ``>= c_best`` cannot improve the solution and is not
  inserted (the admissible-heuristic rejection of Informed RRT*).

One addition beyond Algorithm 1, switchable with the ``shortcut_solutions``
parameter (on by default): when the trees' best solution improves by more
than 1 %, a copy of it is shortcut and tightened
(:func:`hocil_plan.shortcut.shortcut_path`, :func:`~hocil_plan.shortcut.tighten_path`,
same motion checker), and ``c_best`` is the better of the two; after
``STAGNATION_ITERATIONS`` iterations without improvement, the best path is
shortcut again. The shortcut
path is a real collision-free solution, so the informed set it defines still
contains every better solution; it only shrinks the set sooner, which is what
AORRTC does with its simplified solutions (Wilson et al., 2025).

Each :meth:`solve` continues from the trees of the previous call, so repeated
calls keep improving the solution; :meth:`clear` forgets them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from hocil_plan.nearest import IncrementalKDTree
from hocil_plan.shortcut import (
    MotionValidFn,
    path_length,
    perturb_path,
    shortcut_path,
    tighten_path,
)

StateValidFn = Callable[[np.ndarray], bool]


@dataclass
class PlannerParam:
    """A declared planner parameter: default and admissible range (OMPL's ``declareParam``)."""

    default: float
    low: float
    high: float
    doc: str


#: Parameters of BI²RRT*. Python planners cannot register OMPL ``ParamSet``
#: entries (the binding returns no ParamSet), so they are declared here and
#: validated by :meth:`BI2RRTstar.set_param`.
PARAMS: dict[str, PlannerParam] = {
    "range": PlannerParam(0.0, 0.0, 1e6, "NewNode step u; 0 = 0.2 x the space's maximum extent"),
    "goal_bias": PlannerParam(0.05, 0.0, 1.0, "probability of sampling the other tree's root"),
    "rewire_factor": PlannerParam(1.1, 1.0, 10.0, "eta, scales the AO rewiring radius"),
    "seed": PlannerParam(0, 0, 2**63 - 1, "seed of the planner's numpy Generator"),
    "max_iterations": PlannerParam(
        0, 0, 2**63 - 1, "stop solve() after this many iterations in total; 0 = no limit"
    ),
    "shortcut_solutions": PlannerParam(
        1, 0, 1, "1: shortcut each improved tree solution and sample informed by its cost"
    ),
}


class _Tree:
    """One RRT* tree: points in a nearest-neighbour index, parents and costs in arrays."""

    def __init__(self, dim: int) -> None:
        self.index = IncrementalKDTree(dim)
        self._cost = np.empty(1024)
        self.parent: list[int] = []
        self.children: list[list[int]] = []

    @property
    def size(self) -> int:
        return self.index.size

    @property
    def cost(self) -> np.ndarray:
        """Cost-to-root of every node, shape (size,); a view, do not resize."""
        return self._cost[: self.index.size]

    def add(self, x: np.ndarray, parent: int, cost: float) -> int:
        i = self.index.add(x)
        if i == len(self._cost):
            self._cost = np.concatenate([self._cost, np.empty(len(self._cost))])
        self._cost[i] = cost
        self.parent.append(parent)
        self.children.append([])
        if parent >= 0:
            self.children[parent].append(i)
        return i

    def reparent(self, i: int, new_parent: int, new_cost: float) -> None:
        """Make ``new_parent`` the parent of ``i`` and propagate the cost change."""
        self.children[self.parent[i]].remove(i)
        self.children[new_parent].append(i)
        self.parent[i] = new_parent
        delta = new_cost - self._cost[i]
        stack = [i]
        while stack:
            k = stack.pop()
            self._cost[k] += delta
            stack.extend(self.children[k])

    def branch(self, i: int) -> list[int]:
        """Node indices from ``i`` up to the root, ``i`` first."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(self.parent[out[-1]])
        return out


@dataclass
class SolveStats:
    """Statistics of a planner instance since the last :meth:`BI2RRTstar.clear`.

    Attributes
    ----------
    iterations : int
        Algorithm 1 iterations.
    first_solution_time : float or None
        Seconds from the start of the first ``solve`` to the first solution.
    progress : list of (float, float)
        ``(time_s, c_best)`` each time the best cost improved.
    tree_sizes : tuple of int
        Node counts of the start and goal trees.
    """

    iterations: int = 0
    first_solution_time: float | None = None
    progress: list[tuple[float, float]] = field(default_factory=list)
    tree_sizes: tuple[int, int] = (0, 0)


def unit_ball_volume(d: int) -> float:
    """Lebesgue measure of the unit ball in R^d, zeta_d."""
    return math.pi ** (d / 2) / math.gamma(d / 2 + 1)


def sample_prolate_hyperspheroid(
    rng: np.random.Generator,
    focus_a: np.ndarray,
    focus_b: np.ndarray,
    c_best: float,
    count: int,
) -> np.ndarray:
    """Uniform samples of the prolate hyperspheroid ``{x: |x-a| + |x-b| <= c_best}``.

    Gammell et al., "Informed RRT*", IROS 2014, Alg. 2 and Eq. (8). The
    rotation to the world frame is a Householder reflection taking ``e_1`` to
    the focal axis, which is orthogonal, so uniformity is preserved.

    Parameters
    ----------
    rng : numpy.random.Generator
    focus_a, focus_b : ndarray, shape (d,)
    c_best : float
        Transverse diameter, must exceed ``|focus_b - focus_a|``.
    count : int

    Returns
    -------
    ndarray, shape (count, d)
    """
    d = focus_a.size
    axis = focus_b - focus_a
    c_min = float(np.linalg.norm(axis))
    centre = 0.5 * (focus_a + focus_b)
    radii = np.full(d, 0.5 * math.sqrt(max(c_best * c_best - c_min * c_min, 0.0)))
    radii[0] = 0.5 * c_best
    g = rng.standard_normal((count, d))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    g *= rng.random((count, 1)) ** (1.0 / d)
    x = g * radii
    if c_min > 0:
        a1 = axis / c_min
        v = a1.copy()
        v[0] -= 1.0
        nv = float(v @ v)
        if nv > 1e-24:
            x = x - np.outer(x @ v, v) * (2.0 / nv)
    return x + centre


class BI2RRTstar(ob.Planner):
    """Bidirectional informed RRT* (thesis Algorithm 1) as an OMPL planner.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Must hold a ``RealVectorStateSpace``.
    motion_valid : callable, optional
        ``motion_valid(a, b)`` on numpy arrays, for the segment ``(a, b]``.
        Defaults to ``si.checkMotion`` through OMPL states (slower); pass a
        batched checker (:class:`hocil_plan.planning.BatchMotionValidator`)
        for speed. It must use the same resolution as ``si``'s motion
        validator for a fair comparison with OMPL planners.
    state_valid : callable, optional
        ``state_valid(x)`` on a numpy array; defaults to ``si.isValid``.
    seed : int
        Seed of the planner's ``numpy.random.Generator``; ``clear()`` re-seeds.
    vertex_shortcuts : bool
        Shortcut solutions only between their vertices, for a ``motion_valid``
        under which a part of a valid edge need not be valid (a differential
        drive's, :class:`hocil_plan.nonholonomic.DriveMotionValidator`).
    refine_motion_valid : callable, optional
        A motion check stricter than ``motion_valid`` (e.g. at a quarter of its
        resolution). Given it, a stagnated best path's waypoints are refined
        by stochastic hill climbing (:func:`~hocil_plan.shortcut.perturb_path`),
        each move accepted only if both new edges pass this check; this slides
        waypoints along obstacle surfaces where shortcutting and midpoint
        tightening stop. Each refinement makes at most ``PERTURB_MOVES`` moves
        and ``refine_checks`` checked moves. Without an iteration cap it also
        stops after ``PERTURB_SECONDS`` or when the termination condition
        fires; with one (``max_iterations``) no clock is consulted, so that a
        seed and a cap give the same path on any machine.
    refine_checks : int, optional
        Most moves per refinement that reach ``refine_motion_valid`` (a
        machine-independent bound for costly checks, such as a drive's).
    """

    #: Improved solutions are handed to the ProblemDefinition at most this often, s.
    PUBLISH_PERIOD = 0.05
    #: Iterations without improvement after which the best path is shortcut again.
    STAGNATION_ITERATIONS = 300
    #: Hill-climbing moves, and the most time they may take, per stagnation.
    PERTURB_MOVES = 400
    PERTURB_SECONDS = 0.1

    def __init__(
        self,
        si: ob.SpaceInformation,
        motion_valid: MotionValidFn | None = None,
        state_valid: StateValidFn | None = None,
        seed: int = 0,
        name: str = "BI2RRTstar",
        vertex_shortcuts: bool = False,
        refine_motion_valid: MotionValidFn | None = None,
        refine_checks: int | None = None,
    ) -> None:
        super().__init__(si, name)
        self._refine_motion_valid = refine_motion_valid
        self._refine_checks = refine_checks
        self._snap = 1.0 if vertex_shortcuts else 0.3
        self._si = si
        self._space = si.getStateSpace()
        self._n = int(self._space.getDimension())
        bounds = self._space.getBounds()
        self._lower = np.array([bounds.low[i] for i in range(self._n)])
        self._upper = np.array([bounds.high[i] for i in range(self._n)])
        self._motion_valid = motion_valid or self._ompl_motion_valid
        self._state_valid = state_valid or self._ompl_state_valid
        self._params: dict[str, float] = {k: p.default for k, p in PARAMS.items()}
        self._params["seed"] = seed
        self._is_setup = False
        self._reset()

    # ------------------------------------------------------------ parameters
    def set_param(self, name: str, value: float) -> None:
        """Set a declared parameter (see :data:`PARAMS`), validating its range."""
        if name not in PARAMS:
            raise KeyError(f"BI2RRTstar has no parameter '{name}'; known: {', '.join(PARAMS)}")
        p = PARAMS[name]
        if not (p.low <= float(value) <= p.high):
            raise ValueError(f"{name}={value} outside [{p.low}, {p.high}]")
        self._params[name] = float(value)
        self._is_setup = False

    def get_param(self, name: str) -> float:
        """Current value of a declared parameter."""
        return self._params[name]

    def setRange(self, value: float) -> None:
        """Set the NewNode step ``u`` (OMPL naming)."""
        self.set_param("range", value)

    def getRange(self) -> float:
        """NewNode step ``u`` actually used (after :meth:`setup`)."""
        return self._range

    # ------------------------------------------------------------- lifecycle
    def setup(self) -> None:
        """Resolve defaults (range, rewiring constant); called by SimpleSetup."""
        super().setup()
        extent = float(self._si.getMaximumExtent())
        u = self._params["range"]
        self._range = u if u > 0 else 0.2 * extent
        d = self._n
        measure = float(np.prod(self._upper - self._lower))
        self._gamma = (
            self._params["rewire_factor"]
            * 2.0
            * (1.0 + 1.0 / d) ** (1.0 / d)
            * (measure / unit_ball_volume(d)) ** (1.0 / d)
        )
        self._is_setup = True

    def clear(self) -> None:
        """Forget the trees, the solutions and the statistics; re-seed the generator."""
        super().clear()
        self._reset()

    def _reset(self) -> None:
        self._rng = np.random.default_rng(int(self._params["seed"]))
        self._trees: list[_Tree] = []
        self._start: np.ndarray | None = None
        self._goal: np.ndarray | None = None
        # Connections: (start-tree node, goal-tree node), the edge between them is free.
        self._conn_start: list[int] = []
        self._conn_goal: list[int] = []
        # Length of each connecting edge; fixed, since tree nodes never move.
        self._conn_bridge: list[float] = []
        # Set when a connection is added or a rewiring changes tree costs, so
        # that c_best is recomputed only when it can have changed.
        self._costs_dirty = False
        self._c_best = math.inf
        self._tree_best = math.inf
        self._best_conn = -1
        self._shortcut: np.ndarray | None = None
        self._shortcut_source_cost = math.inf
        self._last_improvement = 0
        self._active = 0
        self._informed_buffer = np.zeros((0, self._n))
        self._t0: float | None = None
        self._published_cost = math.inf
        self._published_at = 0.0
        self.stats = SolveStats()

    @property
    def best_cost(self) -> float:
        """Cost of the best solution so far (``inf`` if none)."""
        return self._c_best

    # ------------------------------------------------------ state plumbing
    def _to_array(self, state: ob.State) -> np.ndarray:
        return np.array(state[0 : self._n], dtype=float)

    def _to_state(self, x: np.ndarray) -> ob.State:
        s = self._si.allocState()
        self._space.copyFromReals(s, [float(v) for v in x])
        return s

    def _ompl_state_valid(self, x: np.ndarray) -> bool:
        return bool(self._si.isValid(self._to_state(x)))

    def _ompl_motion_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        return bool(self._si.checkMotion(self._to_state(a), self._to_state(b)))

    # ------------------------------------------------------------------ solve
    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Grow both trees until ``ptc``; returns EXACT_SOLUTION once one exists."""
        if not self._is_setup:
            self.setup()
        if self._t0 is None:
            self._t0 = time.perf_counter()
        status = self._take_input_states(ptc)
        if status is not None:
            return status
        start_tree, goal_tree = self._trees
        improved = False
        max_iterations = int(self._params["max_iterations"]) or math.inf
        shortcuts = self._params["shortcut_solutions"] > 0
        while not ptc() and self.stats.iterations < max_iterations:
            self.stats.iterations += 1
            if shortcuts and self._best_conn >= 0:
                improved |= self._shortcut_step(ptc)
            a = self._trees[self._active]
            b = self._trees[1 - self._active]
            x_rand = self._sample(b)
            i_near = a.index.nearest(x_rand)
            x_near = a.index.points[i_near]
            x_new = self._steer(x_near, x_rand)
            if x_new is not None and self._motion_valid(x_near, x_new):
                i_last = self._insert(a, x_new, i_near, b)
                if i_last >= 0:
                    self._connect(a, i_last, b)
            self._active = 1 - self._active
            if self._costs_dirty and self._conn_start:
                improved |= self._update_best()
            self._costs_dirty = False
            if improved and (
                self._published_cost == math.inf
                or time.perf_counter() - self._published_at > self.PUBLISH_PERIOD
            ):
                # Publish the first solution at once, so that an exact-solution
                # termination condition fires; later ones at most every period.
                self._publish_solution()
                improved = False
        self.stats.tree_sizes = (start_tree.size, goal_tree.size)
        if self._best_conn >= 0:
            if self._c_best < self._published_cost:
                self._publish_solution()
            return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)
        return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)

    def _take_input_states(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus | None:
        # Through the planner input states, never pdef.getStartState (NOTES.md:
        # that hands ownership to Python and crashes the next solve).
        pis = self.getPlannerInputStates()
        pis.use(self.getProblemDefinition())
        if self._start is None:
            self._start = self._first_valid(pis.nextStart(), pis.nextStart)
            if self._start is None:
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        if self._goal is None:
            self._goal = self._first_valid(pis.nextGoal(ptc), pis.nextGoal)
            if self._goal is None:
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        if not self._trees:
            for root in (self._start, self._goal):
                t = _Tree(self._n)
                t.add(root, -1, 0.0)
                self._trees.append(t)
            self._c_min = float(np.linalg.norm(self._goal - self._start))
        return None

    def _first_valid(
        self, state: ob.State | None, following: Callable[[], ob.State | None]
    ) -> np.ndarray | None:
        """The first valid one of ``state`` and the states ``following()`` returns after it."""
        while state is not None:
            x = self._to_array(state)
            if self._state_valid(x):
                return x
            state = following()
        return None

    def _sample(self, other: _Tree) -> np.ndarray:
        if self._c_best < math.inf:
            return self._informed_sample()
        if self._rng.random() < self._params["goal_bias"]:
            return other.index.points[0]
        return self._rng.uniform(self._lower, self._upper)

    def _informed_sample(self) -> np.ndarray:
        """EllipseSample of Algorithm 1, restricted to the state bounds."""
        assert self._start is not None and self._goal is not None
        while self._informed_buffer.shape[0] == 0:
            xs = sample_prolate_hyperspheroid(self._rng, self._start, self._goal, self._c_best, 256)
            inside = np.all((xs >= self._lower) & (xs <= self._upper), axis=1)
            self._informed_buffer = xs[inside]
        x = self._informed_buffer[0]
        self._informed_buffer = self._informed_buffer[1:]
        return x

    def _steer(self, x_from: np.ndarray, x_to: np.ndarray) -> np.ndarray | None:
        """NewNode: move from ``x_from`` towards ``x_to`` by at most the range."""
        delta = x_to - x_from
        dist = float(np.sqrt(delta @ delta))
        if dist < 1e-12:
            return None
        if dist <= self._range:
            return np.array(x_to, dtype=float)
        return x_from + delta * (self._range / dist)

    def _radius(self, size: int) -> float:
        n = size + 1
        return min(self._range, self._gamma * (math.log(n) / n) ** (1.0 / self._n))

    def _insert(self, tree: _Tree, x_new: np.ndarray, i_near: int, other: _Tree) -> int:
        """ChooseParent and RewireTree; returns the new node's index or -1."""
        pts = tree.index.points
        near = tree.index.within(x_new, self._radius(tree.size))
        cost = tree.cost
        if near.size:
            d_near = np.linalg.norm(pts[near] - x_new, axis=1)
            through = cost[near] + d_near
        else:
            d_near = np.zeros(0)
            through = np.zeros(0)
        d_nearest = float(np.linalg.norm(pts[i_near] - x_new))
        best_parent, best_cost = i_near, float(cost[i_near]) + d_nearest
        for k in np.argsort(through):
            c = float(through[k])
            if c >= best_cost:
                break
            j = int(near[k])
            if self._motion_valid(pts[j], x_new):
                best_parent, best_cost = j, c
                break
        # Admissible heuristic: a node that cannot beat the trees' best solution is
        # useless. (Not c_best: after a shortcut, c_best is far below what tree paths
        # can reach soon, and rejecting against it would stop the trees growing.)
        if best_cost + float(np.linalg.norm(other.index.points[0] - x_new)) >= self._tree_best:
            return -1
        i_new = tree.add(x_new, best_parent, best_cost)
        pts, cost = tree.index.points, tree.cost  # add() may have reallocated both
        for k in range(near.size):
            j = int(near[k])
            if j == best_parent:
                continue
            c = best_cost + float(d_near[k])
            if c < cost[j] - 1e-12 and self._motion_valid(x_new, pts[j]):
                tree.reparent(j, i_new, c)
                self._costs_dirty = True
        return i_new

    def _connect(self, a: _Tree, i_last: int, b: _Tree) -> None:
        """Grow ``b`` one step towards ``X_last`` and, if possible, record a connection."""
        x_last = a.index.points[i_last]
        i_cn = b.index.nearest(x_last)
        x_cn = b.index.points[i_cn]
        x_cnew = self._steer(x_cn, x_last)
        if x_cnew is None:
            i_join = i_cn
        elif np.array_equal(x_cnew, x_last):
            # X_last is within one step: the edge X_connect_near -> X_last is the connection.
            if not self._motion_valid(x_cn, x_last):
                return
            i_join = i_cn
        else:
            if not self._motion_valid(x_cn, x_cnew):
                return
            i_join = self._insert(b, x_cnew, i_cn, a)
            if i_join < 0:
                return
            if not self._motion_valid(b.index.points[i_join], x_last):
                return
        i_start, i_goal = (i_last, i_join) if a is self._trees[0] else (i_join, i_last)
        self._conn_start.append(i_start)
        self._conn_goal.append(i_goal)
        self._conn_bridge.append(
            float(
                np.linalg.norm(
                    self._trees[0].index.points[i_start] - self._trees[1].index.points[i_goal]
                )
            )
        )
        self._costs_dirty = True

    def _update_best(self) -> bool:
        """Recompute the trees' best cost over all connections; True if c_best improved."""
        s, g = self._trees
        total = (
            s.cost[np.asarray(self._conn_start)]
            + np.asarray(self._conn_bridge)
            + g.cost[np.asarray(self._conn_goal)]
        )
        k = int(np.argmin(total))
        if total[k] < self._tree_best - 1e-12:
            self._tree_best = float(total[k])
            self._best_conn = k
        return self._lower_c_best(self._tree_best)

    def _lower_c_best(self, candidate: float) -> bool:
        """Set c_best to ``candidate`` if lower; record progress; True if it improved."""
        if candidate >= self._c_best - 1e-12:
            return False
        first = self._c_best == math.inf
        self._c_best = candidate
        self._informed_buffer = np.zeros((0, self._n))
        self._last_improvement = self.stats.iterations
        assert self._t0 is not None
        now = time.perf_counter() - self._t0
        if first:
            self.stats.first_solution_time = now
        self.stats.progress.append((now, self._c_best))
        return True

    def _shortcut_step(self, ptc: ob.PlannerTerminationCondition) -> bool:
        """Shortcut the best solution if it is new or has stagnated; True if c_best improved.

        Runs at the top of an iteration, never in the iteration that found a
        solution, so the first solution is published without waiting for it.
        """
        fresh = self._tree_best < 0.99 * self._shortcut_source_cost
        stale = self.stats.iterations - self._last_improvement >= self.STAGNATION_ITERATIONS
        if not (fresh or stale):
            return False
        if fresh:
            self._shortcut_source_cost = self._tree_best
            source, attempts, sweeps = self._tree_path(), 60, 2
        else:
            source, attempts, sweeps = self.best_path(), 30, 2
            self._last_improvement = self.stats.iterations
        short = shortcut_path(
            source, self._motion_valid, self._rng, attempts=attempts, snap_probability=self._snap
        )
        short = tighten_path(short, self._motion_valid, sweeps=sweeps)
        if not fresh and self._refine_motion_valid is not None:
            capped = self._params["max_iterations"] > 0
            short = perturb_path(
                short,
                self._refined_motion_valid,
                self._rng,
                self.PERTURB_MOVES,
                deadline=None if capped else time.perf_counter() + self.PERTURB_SECONDS,
                max_checks=self._refine_checks,
                # The caller's termination condition is a clock too (the
                # anytime loop's deadline).
                stop=None if capped else ptc,
            )
        if path_length(short) < min(self._tree_best, self.shortcut_cost) - 1e-12:
            self._shortcut = short
        return self._lower_c_best(min(self._tree_best, self.shortcut_cost))

    def _refined_motion_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        # The planner's own (coarser, cheaper) check rejects most moves first.
        refine = self._refine_motion_valid
        return refine is not None and self._motion_valid(a, b) and refine(a, b)

    @property
    def shortcut_cost(self) -> float:
        """Cost of the best shortcut solution (``inf`` if none)."""
        return math.inf if self._shortcut is None else path_length(self._shortcut)

    def best_path(self) -> np.ndarray:
        """Waypoints of the best solution, start to goal, shape (K, n); empty if none."""
        if self._best_conn < 0:
            return np.zeros((0, self._n))
        if self._shortcut is not None and self.shortcut_cost <= self._tree_best:
            return self._shortcut.copy()
        return self._tree_path()

    def _tree_path(self) -> np.ndarray:
        """Waypoints through the trees' best connection, start to goal, shape (K, n)."""
        s, g = self._trees
        i_s = self._conn_start[self._best_conn]
        i_g = self._conn_goal[self._best_conn]
        forward = s.branch(i_s)[::-1]
        backward = g.branch(i_g)
        pts = [s.index.points[i] for i in forward] + [g.index.points[i] for i in backward]
        return np.array(pts)

    def search_graph(self) -> dict[str, np.ndarray]:
        """Both trees, for plotting or analysis (OMPL's ``getPlannerData``).

        Overriding ``getPlannerData`` from Python aborts the process in OMPL
        2.0.1's bindings (NOTES.md), so the graph is exported as arrays.

        Returns
        -------
        dict
            ``start_vertices`` (N_s, n), ``start_parents`` (N_s,) with -1 at the
            root, ``start_costs`` (N_s,), and the same three for ``goal_``.
        """
        out: dict[str, np.ndarray] = {}
        for label, tree in zip(("start", "goal"), self._trees, strict=False):
            out[f"{label}_vertices"] = tree.index.points.copy()
            out[f"{label}_parents"] = np.asarray(tree.parent, dtype=int)
            out[f"{label}_costs"] = tree.cost.copy()
        return out

    def _publish_solution(self) -> None:
        self._published_cost = self._c_best
        self._published_at = time.perf_counter()
        path = og.PathGeometric(self._si)
        for x in self.best_path():
            path.append(self._to_state(x))
        self.getProblemDefinition().addSolutionPath(path, False, 0.0, self.getName())
