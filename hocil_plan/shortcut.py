"""Seeded path shortcutting.

OMPL's ``PathSimplifier`` draws from OMPL's process-wide RNG, which cannot be
seeded per call, so the same world and seed would not always give the same
path. This is the same idea (partial shortcuts between random points of the
path, Geraerts & Overmars 2007) driven by a ``numpy.random.Generator`` and the
planner's batched motion validator.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

#: ``motion_valid(a, b) -> bool`` for the open-closed segment ``(a, b]``.
MotionValidFn = Callable[[np.ndarray, np.ndarray], bool]


def path_length(path: np.ndarray) -> float:
    """Euclidean length of a piecewise-linear path, shape (K, n)."""
    if len(path) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _point_at(path: np.ndarray, cum: np.ndarray, s: float) -> tuple[int, np.ndarray]:
    """Segment index and point at arc length ``s`` along ``path``."""
    k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(path) - 2))
    seg = cum[k + 1] - cum[k]
    t = 0.0 if seg <= 0 else (s - cum[k]) / seg
    return k, path[k] + t * (path[k + 1] - path[k])


def shortcut_path(
    path: np.ndarray,
    motion_valid: MotionValidFn,
    rng: np.random.Generator,
    *,
    attempts: int = 100,
    max_failures: int | None = None,
    snap_probability: float = 0.3,
) -> np.ndarray:
    """Shorten a collision-free piecewise-linear path by random shortcuts.

    Parameters
    ----------
    path : ndarray, shape (K, n)
    motion_valid : callable
        ``motion_valid(a, b)`` for the straight segment from ``a`` to ``b``.
        Give it a check finer than the planner's: the moves slide waypoints
        towards obstacle surfaces and so find the gaps between a resolution
        check's samples (with the planner's own 0.02 rad check, a tabletop
        path came to graze an obstacle).
    rng : numpy.random.Generator
    attempts : int
        Shortcut attempts.
    max_failures : int, optional
        Stop after this many consecutive failed attempts (default ``attempts // 4``).
    snap_probability : float
        Probability that each end of a shortcut is moved to a vertex. With 1
        every shortcut joins two vertices, so the kept edges are edges of the
        input; that is needed when the validity of a part of an edge does not
        follow from that of the edge (a differential drive's motion,
        :class:`hocil_plan.nonholonomic.DriveMotionValidator`).

    Returns
    -------
    ndarray, shape (K', n)
        A path with the same end points, never longer than the input.
    """
    path = np.asarray(path, dtype=float)
    if len(path) < 3:
        return path.copy()
    limit = max_failures if max_failures is not None else max(10, attempts // 4)
    failures = 0
    for _ in range(attempts):
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        total = float(cum[-1])
        if total <= 0 or len(path) < 3:
            break
        s1, s2 = np.sort(rng.uniform(0.0, total, 2))
        # Snap to a vertex with some probability, so vertices can be removed outright.
        if rng.random() < snap_probability:
            s1 = float(cum[np.searchsorted(cum, s1, side="right") - 1])
        if rng.random() < snap_probability:
            s2 = float(cum[min(len(cum) - 1, np.searchsorted(cum, s2, side="left"))])
        k1, p1 = _point_at(path, cum, s1)
        k2, p2 = _point_at(path, cum, s2)
        if k2 <= k1:
            failures += 1
            if failures >= limit:
                break
            continue
        new_len = float(np.linalg.norm(p2 - p1))
        old_len = s2 - s1
        if new_len >= old_len - 1e-9 or not motion_valid(p1, p2):
            failures += 1
            if failures >= limit:
                break
            continue
        failures = 0
        middle = [p1] if not np.allclose(p1, path[k1]) else []
        tail = [p2] if not np.allclose(p2, path[k2 + 1]) else []
        path = np.vstack([path[: k1 + 1], *middle, *tail, path[k2 + 1 :]])
    return path


def tighten_path(
    path: np.ndarray,
    motion_valid: MotionValidFn,
    sweeps: int = 2,
    step: float = 0.5,
) -> np.ndarray:
    """Pull each interior waypoint towards the midpoint of its neighbours.

    Shortcutting leaves waypoints where random shortcuts happened to end,
    usually a little off the taut path around an obstacle; a move towards the
    neighbours' midpoint is kept when both new segments are valid and the path
    gets shorter, so the result is never longer and stays valid.

    Parameters
    ----------
    path : ndarray, shape (K, n)
    motion_valid : callable
        ``motion_valid(a, b)`` for the straight segment from ``a`` to ``b``.
    sweeps : int
        Passes over the waypoints; stops early when nothing moves.
    step : float
        Fraction of the way to the midpoint tried per move, in (0, 1].

    Returns
    -------
    ndarray, shape (K, n)
    """
    path = np.array(path, dtype=float)
    for _ in range(sweeps):
        moved = False
        for i in range(1, len(path) - 1):
            prev, here, nxt = path[i - 1], path[i], path[i + 1]
            candidate = here + step * (0.5 * (prev + nxt) - here)
            old = np.linalg.norm(here - prev) + np.linalg.norm(nxt - here)
            new = np.linalg.norm(candidate - prev) + np.linalg.norm(nxt - candidate)
            if new < old - 1e-9 and motion_valid(prev, candidate) and motion_valid(candidate, nxt):
                path[i] = candidate
                moved = True
        if not moved:
            break
    return path


def perturb_path(
    path: np.ndarray,
    motion_valid: MotionValidFn,
    rng: np.random.Generator,
    moves: int = 200,
    *,
    scale: float | None = None,
    deadline: float | None = None,
    max_checks: int | None = None,
    stop: Callable[[], bool] | None = None,
) -> np.ndarray:
    """Stochastic hill climbing on the interior waypoints.

    Each move displaces one random interior waypoint by a Gaussian step and
    keeps it if the path gets shorter and both new segments are valid; the
    step size follows the 1/5 success rule (Rechenberg), growing after a
    success and shrinking after a failure. Unlike :func:`tighten_path`,
    which only pulls a waypoint towards its neighbours' midpoint, this slides
    waypoints along an obstacle's surface, where the taut path around it lies
    (measured on the tabletop world: 1.7919 -> 1.7880 in 3000 moves, 0.1 s).

    Parameters
    ----------
    path : ndarray, shape (K, n)
        A valid piecewise-linear path.
    motion_valid : callable
        ``motion_valid(a, b)`` for the straight segment from ``a`` to ``b``.
        Give it a *continuous* check (a certificate such as
        :meth:`hocil_plan.collision.CollisionChecker.certify_motion`), not a
        resolution check: the moves slide waypoints towards obstacle surfaces,
        so they find the gaps between a discrete check's samples (measured:
        with the 0.02 rad check, a tabletop path came to graze an obstacle).
    rng : numpy.random.Generator
    moves : int
        Number of attempted moves.
    scale : float, optional
        Initial step (configuration units); default 5 % of the mean segment.
    deadline : float, optional
        ``time.perf_counter()`` value after which no further move is tried.
        A clock makes the result depend on the machine's speed; for a
        reproducible result bound the work by ``moves`` and ``max_checks``.
    max_checks : int, optional
        Most moves that reach ``motion_valid`` (those that would shorten the
        path): a budget of collision-checking work that, unlike ``deadline``,
        does not depend on the machine.
    stop : callable, optional
        Polled before each move; a True return ends the climbing (e.g. a
        planner's termination condition).

    Returns
    -------
    ndarray, shape (K, n)
        Never longer than ``path`` and valid under ``motion_valid``.
    """
    path = np.array(path, dtype=float)
    k = len(path)
    if k < 3 or moves <= 0:
        return path
    segment = path_length(path) / (k - 1)
    sigma = 0.05 * segment if scale is None else float(scale)
    floor = 1e-6 * max(segment, 1e-12)
    checks = 0
    for _ in range(moves):
        if deadline is not None and time.perf_counter() > deadline:
            break
        if stop is not None and stop():
            break
        i = int(rng.integers(1, k - 1))
        prev, here, nxt = path[i - 1], path[i], path[i + 1]
        candidate = here + rng.normal(scale=sigma, size=here.shape)
        old = np.linalg.norm(here - prev) + np.linalg.norm(nxt - here)
        new = np.linalg.norm(candidate - prev) + np.linalg.norm(nxt - candidate)
        shorter = new < old - 1e-12
        if shorter:
            if max_checks is not None and checks >= max_checks:
                break
            checks += 1
        if shorter and motion_valid(prev, candidate) and motion_valid(candidate, nxt):
            path[i] = candidate
            sigma *= 1.5
        else:
            sigma = max(sigma * 0.9, floor)
    return path
