#!/usr/bin/env python3
"""Generate MoveIt-format (MotionBenchMaker-style) tabletop and shelf problems for the Panda.

Each problem is a ``sceneNNNN.yaml`` (``moveit_msgs/PlanningScene`` in
robowflex's YAML style: ``position: [x, y, z]``, ``orientation: [x, y, z, w]``,
``type: box``) and a ``requestNNNN.yaml`` (``moveit_msgs/MotionPlanRequest``
with a joint goal for ``panda_joint1..7``), in two folders:

* ``panda_tabletop``: a table in front of the robot with 5-8 random boxes,
  cylinders, spheres and an inline mesh (a hexagonal prism); the start is a
  top-down pre-grasp over one object, the goal a side or top-down pre-grasp at
  another one, usually in the clutter;
* ``panda_shelf``: a bookshelf (random distance, yaw, shelf heights) with
  cans and boxes on its shelves; start and goal reach into two different
  compartments (or the start is the ready pose).

Starts and goals come from hocil's IK (``solve_ik``) with a 5 mm safety
margin, so they are valid under ``hocil bench``'s 2 mm default; a problem
whose straight joint-space line is free is redrawn (it would be trivial). The
scenes carry the allowed-collision matrix of the Panda's SRDF and the finger
joints at 0.035 m, as MotionBenchMaker's Panda datasets do. Everything is a
function of ``--seed``: the defaults (12 problems of each kind, seed 2026)
regenerate the same 24 problems byte for byte, so the set is generated,
not committed.

Example (the standard set, about a minute)::

    python tools/make_moveit_scenes.py                  # into bench_out/panda_scenes
    hocil bench bench_out/panda_scenes --runs 8 --time 1 --jobs 2 --out bench_out/panda
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
ARM = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
FINGER_OPENING = 0.035
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
MARGIN = 0.005


class _Flow(list):  # type: ignore[type-arg]
    """A list written in YAML flow style ([a, b, c])."""


def _flow_representer(dumper: yaml.SafeDumper, data: _Flow) -> yaml.Node:
    return dumper.represent_sequence("tag:yaml.org,2002:seq", list(data), flow_style=True)


yaml.SafeDumper.add_representer(_Flow, _flow_representer)


def _r(v: float) -> float:
    return round(float(v), 6)


def _quat_xyzw(yaw: float) -> _Flow:
    return _Flow([0.0, 0.0, _r(math.sin(yaw / 2)), _r(math.cos(yaw / 2))])


def _pose(position: Any, yaw: float = 0.0) -> dict[str, Any]:
    return {"position": _Flow([_r(v) for v in position]), "orientation": _quat_xyzw(yaw)}


def _object(
    oid: str, kind: str, dims: list[float], position: Any, yaw: float = 0.0
) -> dict[str, Any]:
    return {
        "header": {"frame_id": "panda_link0"},
        "id": oid,
        "primitives": [{"type": kind, "dimensions": _Flow([_r(d) for d in dims])}],
        "primitive_poses": [_pose(position, yaw)],
    }


def _prism_mesh(oid: str, radius: float, height: float, position: Any) -> dict[str, Any]:
    """A hexagonal prism as an inline shape_msgs/Mesh (a bottle-like object)."""
    ring = [
        (radius * math.cos(k * math.pi / 3), radius * math.sin(k * math.pi / 3)) for k in range(6)
    ]
    vertices = [_Flow([_r(x), _r(y), _r(z)]) for z in (-height / 2, height / 2) for x, y in ring]
    vertices += [_Flow([0.0, 0.0, _r(-height / 2)]), _Flow([0.0, 0.0, _r(height / 2)])]
    tris = []
    for k in range(6):
        a, b = k, (k + 1) % 6
        tris += [_Flow([a, b, 6 + b]), _Flow([a, 6 + b, 6 + a])]
        tris += [_Flow([12, b, a]), _Flow([13, 6 + a, 6 + b])]
    return {
        "header": {"frame_id": "panda_link0"},
        "id": oid,
        "meshes": [{"vertices": vertices, "triangles": tris}],
        "mesh_poses": [_pose(position)],
    }


def _acm(srdf: Path) -> dict[str, Any]:
    root = ET.parse(srdf).getroot()
    pairs = {
        tuple(sorted((e.get("link1", ""), e.get("link2", ""))))
        for e in root.findall("disable_collisions")
    }
    names = sorted({n for p in pairs for n in p})
    rows = [_Flow([(a, b) in pairs or (b, a) in pairs for b in names]) for a in names]
    return {"entry_names": _Flow(names), "entry_values": rows}


def _tabletop(
    rng: np.random.Generator,
) -> tuple[list[dict[str, Any]], list[tuple[np.ndarray, str]]]:
    """Objects and grasp sites (position, approach 'top' or 'side') of a cluttered table."""
    top = rng.uniform(-0.05, 0.12)
    cx = rng.uniform(0.55, 0.7)
    objects = [_object("table", "box", [0.7, 1.3, 0.04], [cx, 0.0, top - 0.02])]
    sites: list[tuple[np.ndarray, str]] = []
    placed: list[tuple[float, float, float]] = []
    count = int(rng.integers(5, 9))
    tries = 0
    while len(placed) < count and tries < 200:
        tries += 1
        x, y = rng.uniform(0.35, 0.75), rng.uniform(-0.45, 0.45)
        r = rng.uniform(0.03, 0.06)
        if (
            any(math.hypot(x - px, y - py) < r + pr + 0.08 for px, py, pr in placed)
            or math.hypot(x, y) < 0.3
        ):
            continue
        placed.append((x, y, r))
        i = len(placed)
        kind = rng.choice(["box", "cylinder", "cylinder", "sphere", "mesh"]) if i > 1 else "box"
        h = rng.uniform(0.1, 0.28)
        if kind == "box":
            objects.append(
                _object(
                    f"box{i}",
                    "box",
                    [2 * r, rng.uniform(1.2, 2.5) * r, h],
                    [x, y, top + h / 2],
                    rng.uniform(-0.8, 0.8),
                )
            )
        elif kind == "cylinder":
            objects.append(_object(f"can{i}", "cylinder", [h, r], [x, y, top + h / 2]))
        elif kind == "sphere":
            h = 2 * r
            objects.append(_object(f"ball{i}", "sphere", [r], [x, y, top + r]))
        else:
            objects.append(_prism_mesh(f"bottle{i}", r, h, [x, y, top + h / 2]))
        sites.append((np.array([x, y, top + h + rng.uniform(0.06, 0.12)]), "top"))
        sites.append((np.array([x - r - rng.uniform(0.07, 0.1), y, top + 0.6 * h]), "side"))
    return objects, sites


def _shelf(rng: np.random.Generator) -> tuple[list[dict[str, Any]], list[tuple[np.ndarray, str]]]:
    """A bookshelf facing the robot, with objects, and sites inside its compartments."""
    dist = rng.uniform(0.6, 0.78)
    yaw = rng.uniform(-0.35, 0.35)
    width, depth, thick = rng.uniform(0.8, 1.0), 0.36, 0.03
    bottom = rng.uniform(0.0, 0.2)
    heights = [bottom]
    for _ in range(int(rng.integers(2, 4))):
        heights.append(heights[-1] + rng.uniform(0.3, 0.38))
    c, s = math.cos(yaw), math.sin(yaw)

    def world(u: float, v: float, z: float) -> list[float]:
        # Shelf frame: u towards the back wall, v sideways; origin at the front-centre.
        x = dist + u
        return [x * c - v * s, x * s + v * c, z]

    objects = []
    for k, z in enumerate(heights):
        objects.append(
            _object(f"board{k}", "box", [depth, width, thick], world(depth / 2, 0, z), yaw)
        )
    top, mid = heights[-1], (heights[0] + heights[-1]) / 2
    span = top - heights[0] + thick
    objects.append(_object("back", "box", [thick, width, span], world(depth, 0, mid), yaw))
    for side, v in (("left", -width / 2), ("right", width / 2)):
        objects.append(
            _object(f"side_{side}", "box", [depth, thick, span], world(depth / 2, v, mid), yaw)
        )
    sites: list[tuple[np.ndarray, str]] = []
    n_obj = 0
    for k in range(len(heights) - 1):
        z0, z1 = heights[k] + thick / 2, heights[k + 1] - thick / 2
        for _ in range(int(rng.integers(1, 3))):
            v = rng.uniform(-width / 2 + 0.1, width / 2 - 0.1)
            u = rng.uniform(0.12, depth - 0.06)
            n_obj += 1
            if rng.random() < 0.6:
                h, r = rng.uniform(0.1, 0.18), rng.uniform(0.025, 0.04)
                objects.append(_object(f"can{n_obj}", "cylinder", [h, r], world(u, v, z0 + h / 2)))
            else:
                h, r = rng.uniform(0.08, 0.16), rng.uniform(0.03, 0.05)
                objects.append(
                    _object(f"box{n_obj}", "box", [2 * r, 2 * r, h], world(u, v, z0 + h / 2), yaw)
                )
            sites.append((np.array(world(max(0.0, u - r - 0.1), v, z0 + 0.6 * h)), f"side:{yaw}"))
        v = rng.uniform(-width / 2 + 0.12, width / 2 - 0.12)
        sites.append((np.array(world(0.08, v, (z0 + z1) / 2)), f"side:{yaw}"))
    return objects, sites


def _orientation(approach: str) -> np.ndarray:
    """Quaternion (w, x, y, z) of panda_hand: 'top' points down, 'side:YAW' horizontally at YAW."""
    if approach == "top":
        return np.array([0.0, 1.0, 0.0, 0.0])
    yaw = float(approach.split(":")[1]) if ":" in approach else 0.0
    z = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    y = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    x = np.cross(y, z)
    import pinocchio as pin

    q = pin.Quaternion(np.column_stack([x, y, z]))
    return np.array([q.w, q.x, q.y, q.z])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench_out" / "panda_scenes")
    parser.add_argument("--count", type=int, default=12, help="problems of each kind")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--kinds", default="tabletop,shelf")
    args = parser.parse_args()

    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    robot, acm = _panda()
    makers = {"tabletop": _tabletop, "shelf": _shelf}
    for kind in [k.strip() for k in args.kinds.split(",") if k.strip()]:
        folder = args.out / f"panda_{kind}"
        folder.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng([args.seed, list(makers).index(kind)])
        made = 0
        attempts = 0
        while made < args.count:
            attempts += 1
            if attempts > 40 * args.count:
                print(f"giving up on {kind} after {attempts} layouts", file=sys.stderr)
                return 1
            objects, sites = makers[kind](rng)
            number = f"{made + 1:04d}"
            header = f"# Generated by tools/make_moveit_scenes.py --seed {args.seed}\n"
            scene_path = folder / f"scene{number}.yaml"
            scene = _scene(f"panda_{kind}{number}", acm, objects)
            scene_path.write_text(header + yaml.safe_dump(scene, sort_keys=False, width=1000))
            configs = _endpoints(robot, scene_path, sites, rng, shelf=kind == "shelf")
            if configs is None:
                scene_path.unlink()
                continue
            request = yaml.safe_dump(_request(*configs), sort_keys=False, width=1000)
            (folder / f"request{number}.yaml").write_text(header + request)
            made += 1
            print(f"{folder.name}/{number}: {len(objects)} objects", file=sys.stderr)
    return 0


def _panda() -> tuple[Any, dict[str, Any]]:
    """The Panda with its fingers locked at :data:`FINGER_OPENING`, and its SRDF's ACM."""
    from hocil.robot import RobotModel, RobotSpec
    from hocil_plan.bench.moveit import PANDA, lock_joints, write_cached

    urdf, srdf = PANDA.resolve(PANDA.urdf), PANDA.resolve(str(PANDA.srdf))
    locked = lock_joints(urdf.read_text(), dict.fromkeys(FINGERS, FINGER_OPENING), urdf.parent)
    robot = RobotModel(
        RobotSpec(
            urdf=write_cached("panda-generator", ".urdf", locked),
            srdf=srdf,
            ee_frame="panda_hand",
            package_dirs=[urdf.parent, *PANDA.all_package_dirs()],
        )
    )
    return robot, _acm(srdf)


def _scene(name: str, acm: dict[str, Any], objects: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``moveit_msgs/PlanningScene``: the robot at the ready pose, ``objects`` around it."""
    return {
        "name": name,
        "robot_model_name": "panda",
        "robot_state": {
            "joint_state": {
                "name": _Flow(ARM + FINGERS),
                "position": _Flow(READY + [FINGER_OPENING] * 2),
            }
        },
        "fixed_frame_transforms": [
            {
                "header": {"frame_id": "panda_link0"},
                "child_frame_id": "panda_link0",
                "transform": {
                    "translation": _Flow([0, 0, 0]),
                    "rotation": _Flow([0, 0, 0, 1]),
                },
            }
        ],
        "allowed_collision_matrix": acm,
        "world": {"collision_objects": objects},
    }


def _endpoints(
    robot: Any,
    scene_path: Path,
    sites: list[tuple[np.ndarray, str]],
    rng: np.random.Generator,
    shelf: bool,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A start and a goal at two of ``sites`` (IK) whose straight line collides; None if none.

    A shelf problem may start at the ready pose when only one site is reachable.
    """
    from hocil.errors import InvalidStateError
    from hocil.world import EndEffectorTarget
    from hocil_plan.bench.moveit import parse_scene
    from hocil_plan.collision import CollisionChecker
    from hocil_plan.ik import IKSettings, solve_ik
    from hocil_plan.planning import PlanningProblem

    obstacles = parse_scene(scene_path, robot).obstacles
    checker = CollisionChecker(robot, obstacles, margin=MARGIN)
    problem = PlanningProblem(checker, 0.02)
    # Few restarts: an unreachable site is simply skipped for another one.
    ik_settings = IKSettings(max_restarts=25, solutions=2)
    configs = []
    for idx in rng.permutation(len(sites)):
        position, approach = sites[idx]
        try:
            q = solve_ik(
                robot,
                checker,
                EndEffectorTarget(position, _orientation(approach)),
                rng=rng,
                reference=np.array(READY),
                settings=ik_settings,
            ).q
        except InvalidStateError:
            continue
        configs.append(q)
        if len(configs) == 2 and problem.motion_validator(configs[0], configs[1]):
            configs.pop()  # a free straight line: trivial, try another goal
        if len(configs) == 2:
            break
    if len(configs) < 2 and shelf and configs:
        ready = np.array(READY)
        if checker.is_valid(ready) and not problem.motion_validator(ready, configs[0]):
            configs.insert(0, ready)
    if len(configs) < 2:
        return None
    return configs[0], configs[1]


def _request(start: np.ndarray, goal: np.ndarray) -> dict[str, Any]:
    """A ``moveit_msgs/MotionPlanRequest`` from ``start`` to the joint goal ``goal``."""
    return {
        "group_name": "panda_arm",
        "planner_id": "RRTConnect",
        "allowed_planning_time": 10,
        "num_planning_attempts": 1,
        "start_state": {
            "joint_state": {
                "header": {"frame_id": "panda_link0"},
                "name": _Flow(ARM + FINGERS),
                "position": _Flow([_r(v) for v in start] + [FINGER_OPENING] * 2),
            }
        },
        "goal_constraints": [
            {
                "joint_constraints": [
                    {
                        "joint_name": j,
                        "position": _r(v),
                        "tolerance_above": 0.001,
                        "tolerance_below": 0.001,
                        "weight": 1.0,
                    }
                    for j, v in zip(ARM, goal, strict=True)
                ]
            }
        ],
    }


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
