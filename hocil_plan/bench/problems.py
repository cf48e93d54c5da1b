"""Benchmark problems: finding them in SUITE arguments, loading and validating them.

A SUITE argument is

* a world file (``worlds/tabletop.yaml``);
* a MoveIt problem file, ``sceneNNNN.yaml`` or ``requestNNNN.yaml`` (its
  partner is the file with the same number in the same folder);
* a folder: its MoveIt pairs if it has any, else its world files (every
  ``*.yaml`` but ``robot.yaml``); a folder with neither is searched one
  level down, each subfolder being its own suite.

Problem ids are stable across machines and across the ways a problem is
named: a world's id is its file stem (``tabletop``), a MoveIt problem's is
``<folder>/<number>`` (``panda_shelf/0003``). The seed of a run derives from
the id (:func:`hocil_plan.bench.runner.run_seed`), so running a single file
reproduces a run of the whole folder.

MoveIt problems use the ``robot.yaml`` found in the scene's folder or the
nearest parent folder (:func:`hocil_plan.bench.moveit.load_robot_config`),
else the command's ``--robot`` file, else the Panda of example-robot-data.

Loading a problem (:func:`prepare_problem`) builds its world, its collision
checker and its start and goal (IK for a world's end-effector targets, with
the world's seed, so every process finds the same configurations). A start
or goal that is invalid under the checker raises
:class:`~hocil.errors.InvalidStateError`; :func:`load_suite` reports
such problems as skipped.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hocil.errors import InvalidStateError, SuiteError
from hocil.world import World, load_world
from hocil_plan.bench.moveit import PANDA, RobotConfig, load_moveit_problem, load_robot_config
from hocil_plan.collision import CollisionChecker
from hocil_plan.nonholonomic import DriveConfig
from hocil_plan.pipeline import drive_config, make_checker, resolve_query
from hocil_plan.planning import PlannerOptions
from hocil_plan.timing import limits_from_robot

log = logging.getLogger(__name__)

_SCENE = re.compile(r"^scene(\d+)\.ya?ml$")
_REQUEST = re.compile(r"^request(\d+)\.ya?ml$")
ROBOT_FILE = "robot.yaml"


@dataclass(frozen=True)
class ProblemRef:
    """What a process needs to load a problem (small and picklable).

    Attributes
    ----------
    problem_id : str
        Stable id (see the module docstring).
    suite : str
        Label of the group the problem belongs to (its folder's name).
    kind : str
        ``"world"`` or ``"moveit"``.
    files : tuple of str
        Absolute paths: the world file, or the scene and the request.
    robot : RobotConfig or None
        Robot of a MoveIt problem.
    fingerprint : str
        SHA-256 of the problem's files (and robot settings).
    display : str
        The problem's main file as the user would type it (for commands).
    """

    problem_id: str
    suite: str
    kind: str
    files: tuple[str, ...]
    robot: RobotConfig | None
    fingerprint: str
    display: str


def _fingerprint(files: Sequence[Path], extra: str = "") -> str:
    h = hashlib.sha256(extra.encode())
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path.resolve())


def _robot_for_folder(folder: Path, default: RobotConfig) -> RobotConfig:
    for parent in (folder, *folder.parents):
        candidate = parent / ROBOT_FILE
        if candidate.is_file():
            return load_robot_config(candidate)
    return default


def _moveit_ref(scene: Path, request: Path, number: str, default: RobotConfig) -> ProblemRef:
    folder = scene.parent.resolve()
    robot = _robot_for_folder(folder, default)
    return ProblemRef(
        problem_id=f"{folder.name}/{number}",
        suite=folder.name,
        kind="moveit",
        files=(str(scene.resolve()), str(request.resolve())),
        robot=robot,
        fingerprint=_fingerprint([scene, request], repr(robot)),
        display=_display(scene),
    )


def _world_ref(path: Path) -> ProblemRef:
    return ProblemRef(
        problem_id=path.stem,
        suite=path.resolve().parent.name,
        kind="world",
        files=(str(path.resolve()),),
        robot=None,
        fingerprint=_fingerprint([path]),
        display=_display(path),
    )


def _pairs(folder: Path) -> tuple[dict[str, Path], dict[str, Path]]:
    scenes: dict[str, Path] = {}
    requests: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if m := _SCENE.match(p.name):
            scenes[m.group(1)] = p
        elif m := _REQUEST.match(p.name):
            requests[m.group(1)] = p
    return scenes, requests


def _folder_refs(folder: Path, default: RobotConfig, depth: int = 0) -> list[ProblemRef]:
    scenes, requests = _pairs(folder)
    if scenes or requests:
        for number in sorted(set(scenes) ^ set(requests)):
            have = scenes.get(number) or requests[number]
            missing = "request" if number in scenes else "scene"
            raise SuiteError(str(have), f"no matching {missing}{number}.yaml in {folder}")
        return [
            _moveit_ref(scenes[n], requests[n], n, default)
            for n in sorted(scenes, key=lambda s: (int(s), s))
        ]
    worlds = [
        p
        for p in sorted(folder.glob("*.y*ml"))
        if p.suffix in (".yaml", ".yml") and p.name != ROBOT_FILE
    ]
    if worlds:
        return [_world_ref(p) for p in worlds]
    if depth == 0:
        refs: list[ProblemRef] = []
        for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
            refs += _folder_refs(sub, default, depth + 1)
        return refs
    return []


def discover(paths: Sequence[str | Path], robot: RobotConfig | None = None) -> list[ProblemRef]:
    """The problems named by SUITE arguments, in order, without duplicates.

    Parameters
    ----------
    paths : sequence of str or Path
    robot : RobotConfig, optional
        Robot of MoveIt folders without a ``robot.yaml`` (default: the Panda).

    Raises
    ------
    SuiteError
        If an argument names nothing, a scene has no request (or the
        reverse), or two different problems get the same id.
    """
    default = robot or PANDA
    refs: list[ProblemRef] = []
    for raw in paths:
        path = Path(raw)
        try:
            path.stat()
        except FileNotFoundError:
            raise SuiteError(str(path), "no such file or folder") from None
        except OSError as exc:  # a name too long for the file system, a loop of links, ...
            raise SuiteError(str(path), f"cannot use the path: {exc.strerror or exc}") from None
        if path.is_dir():
            found = _folder_refs(path, default)
            if not found:
                raise SuiteError(str(path), "folder holds no world files or MoveIt problems")
            refs += found
        elif path.is_file():
            m_scene, m_request = _SCENE.match(path.name), _REQUEST.match(path.name)
            if m_scene or m_request:
                number = (m_scene or m_request).group(1)  # type: ignore[union-attr]
                scene = path.with_name(f"scene{number}{path.suffix}")
                request = path.with_name(f"request{number}{path.suffix}")
                for p in (scene, request):
                    if not p.is_file():
                        raise SuiteError(str(path), f"no matching {p.name} beside it")
                refs.append(_moveit_ref(scene, request, number, default))
            else:
                refs.append(_world_ref(path))
        else:
            raise SuiteError(str(path), "no such file or folder")
    unique: dict[str, ProblemRef] = {}
    for ref in refs:
        seen = unique.get(ref.problem_id)
        if seen is None:
            unique[ref.problem_id] = ref
        elif seen.files != ref.files:
            raise SuiteError(
                ref.files[0],
                f"problem id '{ref.problem_id}' is also that of {seen.files[0]}; "
                "rename one folder or file",
            )
    return list(unique.values())


def load_problem_world(ref: ProblemRef) -> World:
    """Load the world of a problem (raises ``WorldFileError``/``SceneFileError`` on bad input)."""
    if ref.kind == "world":
        return load_world(ref.files[0])
    assert ref.robot is not None
    return load_moveit_problem(ref.files[0], ref.files[1], ref.robot, name=ref.problem_id)


@dataclass
class LoadedProblem:
    """A problem ready to plan: world, checker, start, goal and planner settings.

    Attributes
    ----------
    ref : ProblemRef
    world : World
    checker : CollisionChecker
    start, goal : ndarray, shape (n,)
    resolution : float
        Motion-check resolution of every planner, configuration units.
    options : PlannerOptions
        Range, goal bias and rewire factor of the world, for every planner.
    drive : DriveConfig or None
        Differential-drive edge checking (``mobile_iiwa``), as ``hocil plan``.
    """

    ref: ProblemRef
    world: World
    checker: CollisionChecker
    start: np.ndarray
    goal: np.ndarray
    resolution: float
    options: PlannerOptions
    drive: DriveConfig | None = None

    @property
    def straight_line(self) -> float:
        """``|goal - start|``, the lower bound of every path's cost."""
        return float(np.linalg.norm(self.goal - self.start))


def prepare_problem(
    ref: ProblemRef,
    resolution: float | None = None,
    start: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> LoadedProblem:
    """Load a problem and resolve its start and goal.

    Parameters
    ----------
    ref : ProblemRef
    resolution : float, optional
        Overrides the problem's motion-check resolution.
    start, goal : ndarray, optional
        Already resolved configurations (workers get them from the task
        instead of repeating the IK).

    Raises
    ------
    InvalidStateError
        If the start or goal is outside the limits, in collision, or unreachable.
    """
    world = load_problem_world(ref)
    checker = make_checker(world)
    settings = world.planner
    if start is None or goal is None:
        rng = np.random.default_rng(settings.seed)
        start = resolve_query(world, checker, world.start, "start", rng)
        goal = resolve_query(world, checker, world.goal, "goal", rng, reference=start)
    drive = None
    base = world.robot.drive
    if base is not None:
        drive = drive_config(base.mount_offset, limits_from_robot(world.robot, world.timing))
    options = PlannerOptions(
        range=settings.range, goal_bias=settings.goal_bias, rewire_factor=settings.rewire_factor
    )
    return LoadedProblem(
        ref=ref,
        world=world,
        checker=checker,
        start=np.asarray(start, dtype=float),
        goal=np.asarray(goal, dtype=float),
        resolution=float(resolution if resolution is not None else settings.motion_resolution),
        options=options,
        drive=drive,
    )


@dataclass(frozen=True)
class SkippedProblem:
    """A problem that is not run, and why (an invalid start or goal)."""

    ref: ProblemRef
    reason: str


@dataclass
class Suite:
    """The loaded problems of a benchmark and the skipped ones."""

    problems: list[LoadedProblem] = field(default_factory=list)
    skipped: list[SkippedProblem] = field(default_factory=list)


def load_suite(refs: Sequence[ProblemRef], resolution: float | None = None) -> Suite:
    """Load every problem; those with an invalid start or goal are skipped and logged.

    Raises
    ------
    WorldFileError
        (or its subclass ``SceneFileError``) for a malformed file: bad input
        stops the benchmark before anything runs.
    """
    suite = Suite()
    for ref in refs:
        try:
            suite.problems.append(prepare_problem(ref, resolution))
        except InvalidStateError as exc:
            log.warning("skipping %s: %s", ref.problem_id, exc)
            suite.skipped.append(SkippedProblem(ref, str(exc)))
    return suite


class ProblemCache:
    """Loaded problems of a worker process, least recently used first out.

    Tasks of one problem are submitted together, so a small cache is hit by
    almost every task of a worker.
    """

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._items: OrderedDict[tuple[str, str, float | None], LoadedProblem] = OrderedDict()

    def get(
        self, ref: ProblemRef, resolution: float | None, start: np.ndarray, goal: np.ndarray
    ) -> LoadedProblem:
        """The loaded problem of ``ref`` with the given start and goal."""
        key = (ref.problem_id, ref.fingerprint, resolution)
        item = self._items.get(key)
        if item is None:
            item = prepare_problem(ref, resolution, start, goal)
            self._items[key] = item
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        else:
            self._items.move_to_end(key)
        item.start = np.asarray(start, dtype=float)
        item.goal = np.asarray(goal, dtype=float)
        return item
