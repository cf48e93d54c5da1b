"""TIAGo as a differential-drive URDF robot (issue 12): loading, drivable plans, execution.

The drive geometry must be the URDF's (read here independently from the XML),
a planned base motion must be one the wheels can make (no lateral velocity
of the axle midpoint), the kinematic executor must reach the goal without
contacts, and every bad ``robot.base`` field must be a WorldFileError naming it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hocil.errors import RobotFileError, WorldFileError
from hocil.robot import RobotModel, RobotSpec, example_robot_data_dir
from hocil.world import World, load_world

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "worlds" / "tiago_table.yaml"
ERD = example_robot_data_dir()
pytestmark = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")
URDF = "$EXAMPLE_ROBOT_DATA/tiago_description/robots/tiago_no_hand.urdf"
WHEELS = ["wheel_left_joint", "wheel_right_joint"]
TUCKED = {
    "arm_1_joint": 0.2,
    "arm_2_joint": -1.34,
    "arm_3_joint": -0.2,
    "arm_4_joint": 1.94,
    "arm_5_joint": -1.57,
    "arm_6_joint": 1.37,
}


def short_world(**base: Any) -> dict[str, Any]:
    """TIAGo drives 2.3 m past a crate and turns; the arm moves a little (a quick plan)."""
    return {
        "name": "tiago_short",
        "robot": {
            "urdf": URDF,
            "base": {"type": "differential", "wheel_joints": list(WHEELS), **base},
            "ee_frame": "arm_tool_link",
        },
        "bounds": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "configurations": {
            "a": {"base_x": -1.2, "base_y": -0.4, "base_yaw": 0.0, **TUCKED},
            "b": {
                "base_x": 1.0,
                "base_y": 0.5,
                "base_yaw": 1.2,
                **TUCKED,
                "torso_lift_joint": 0.15,
                "arm_7_joint": 0.5,
                "head_1_joint": 0.4,
            },
        },
        "obstacles": [
            {"name": "crate", "type": "box", "size": [0.5, 0.5, 0.6], "position": [0.0, 0.0, 0.3]}
        ],
        "start": "a",
        "goal": "b",
        "planner": {"time_limit": 1.0, "seed": 3, "max_iterations": 400},
    }


def write(folder: Path, data: dict[str, Any], name: str = "w.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ------------------------------------------------------------------- geometry
def urdf_wheels() -> dict[str, Any]:
    """The wheel joints' origins and the wheel cylinders of the URDF, read with ElementTree."""
    assert ERD is not None
    root = ET.parse(ERD / "tiago_description/robots/tiago_no_hand.urdf").getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {lk.get("name"): lk for lk in root.findall("link")}
    # base_link hangs from base_footprint (the root, on the floor) by this joint.
    lift = joints["base_footprint_joint"].find("origin")
    assert lift is not None
    z0 = float(lift.get("xyz", "0 0 0").split()[2])
    out: dict[str, Any] = {}
    for name in WHEELS:
        joint = joints[name]
        origin, child, limit = joint.find("origin"), joint.find("child"), joint.find("limit")
        assert origin is not None and child is not None and limit is not None
        assert joint.get("type") == "continuous"
        cylinder = links[child.get("link")].find("collision/geometry/cylinder")
        assert cylinder is not None
        xyz = [float(v) for v in origin.get("xyz", "").split()]
        out[name] = {
            "xyz": np.array([xyz[0], xyz[1], xyz[2] + z0]),
            "radius": float(cylinder.get("radius", "nan")),
            "velocity": float(limit.get("velocity", "nan")),
            "link": child.get("link"),
        }
    return out


def test_the_table_world_loads_with_the_urdf_drive_geometry() -> None:
    world = load_world(TABLE)
    robot = world.robot
    wheels = urdf_wheels()
    left, right = (wheels[n] for n in WHEELS)
    assert robot.base_motion == "differential" and robot.is_planar
    drive = robot.drive
    assert drive is not None
    assert drive.wheel_radius == pytest.approx(left["radius"], abs=1e-12)
    assert drive.wheel_radius == pytest.approx(left["xyz"][2], abs=1e-12)  # on the floor
    assert drive.half_track == pytest.approx(0.5 * (left["xyz"][1] - right["xyz"][1]), abs=1e-12)
    assert drive.mount_offset == pytest.approx(-left["xyz"][0], abs=1e-12)
    assert drive.wheel_velocity_limit == pytest.approx(min(left["velocity"], right["velocity"]))
    assert drive.wheel_links == (left["link"], right["link"])
    # The wheels are not planning coordinates; every coordinate is one number.
    assert robot.model.nq == robot.model.nv == robot.n == 13
    assert robot.joint_names[:3] == ("base_x", "base_y", "base_yaw")
    assert not set(WHEELS) & set(robot.joint_names)
    np.testing.assert_allclose(robot.limits.velocity[:3], [0.6, 0.6, 1.0])


def test_omitted_drive_numbers_are_derived_and_given_ones_checked(tmp_path: Path) -> None:
    derived = load_world(write(tmp_path, short_world())).robot.drive
    given = load_world(
        write(tmp_path, short_world(wheel_radius=0.0985, half_track=0.2022, mount_offset=0.0))
    ).robot.drive
    assert derived is not None and given is not None
    assert derived.wheel_radius == pytest.approx(given.wheel_radius, abs=1e-12)
    assert derived.half_track == pytest.approx(given.half_track, abs=1e-12)
    assert derived.mount_offset == given.mount_offset == 0.0
    # Default base limits: 1 m/s and 1 rad/s, at most 80 % of what the wheels allow.
    r, w, b = derived.wheel_radius, derived.wheel_velocity_limit, derived.half_track
    assert derived.linear_velocity == pytest.approx(min(1.0, 0.8 * r * w))
    assert derived.angular_velocity == pytest.approx(min(1.0, 0.8 * r * w / b))


def test_mobile_iiwa_drive_is_derived_the_same_way() -> None:
    from hocil.robots import mobile_iiwa

    robot = RobotModel(RobotSpec(builtin="mobile_iiwa"))
    p = mobile_iiwa.BASE_PARAMETERS
    assert robot.drive is not None and robot.base_motion == "differential"
    assert (robot.drive.wheel_radius, robot.drive.half_track, robot.drive.mount_offset) == (
        pytest.approx(p.wheel_radius),
        pytest.approx(p.half_track),
        pytest.approx(p.mount_offset),
    )
    assert robot.drive.wheel_velocity_limit == mobile_iiwa.WHEEL_VELOCITY_LIMIT


def test_planar_tiago_is_still_refused_for_its_continuous_wheels(tmp_path: Path) -> None:
    data = short_world()
    data["robot"]["base"] = "planar"
    with pytest.raises(WorldFileError) as info:
        load_world(write(tmp_path, data))
    assert info.value.field == "robot"
    assert "wheel_right_joint" in info.value.reason and "wheel_joints" in info.value.reason
    assert ERD is not None
    with pytest.raises(RobotFileError) as direct:
        RobotModel(
            RobotSpec(urdf=ERD / "tiago_description/robots/tiago_no_hand.urdf", base="planar")
        )
    assert direct.value.field == "joint[wheel_right_joint].type"


# --------------------------------------------------------------- bad fields
@pytest.mark.parametrize(
    ("base", "field", "words"),
    [
        ({"wheel_joints": ["wheel_left_joint", "nope"]}, "wheel_joints[1]", "not a joint"),
        ({"wheel_joints": ["arm_1_joint", "wheel_right_joint"]}, "wheel_joints", "continuous"),
        (
            {"wheel_joints": ["torso_fixed_joint", "wheel_right_joint"]},
            "wheel_joints[0]",
            "is fixed",
        ),
        ({"wheel_joints": list(reversed(WHEELS))}, "wheel_joints[0]", "left (+y) wheel first"),
        ({"wheel_joints": ["wheel_left_joint"] * 2}, "wheel_joints[1]", "again"),
        ({"wheel_joints": ["wheel_left_joint"]}, "wheel_joints", "left and the right"),
        ({"wheel_joints": "wheel_left_joint"}, "wheel_joints", "left and the right"),
        ({"wheel_joints": ["wheel_left_joint", 3]}, "wheel_joints[1]", "string"),
        ({"wheel_joints": None}, "wheel_joints", "left and the right"),
        ({"wheel_radius": -0.1}, "wheel_radius", "must be positive"),
        ({"wheel_radius": 0.0}, "wheel_radius", "must be positive"),
        ({"wheel_radius": float("nan")}, "wheel_radius", "finite"),
        ({"wheel_radius": "big"}, "wheel_radius", "expected a number"),
        ({"wheel_radius": 0.12}, "wheel_radius", "on the floor"),
        ({"half_track": 0.25}, "half_track", "disagrees with the wheel joints"),
        ({"half_track": 20.0}, "half_track", "must be in"),
        ({"mount_offset": 0.1}, "mount_offset", "disagrees with the wheel joints"),
        ({"wheel_velocity": 0.0}, "wheel_velocity", "must be positive"),
        ({"linear_velocity": 1e3}, "linear_velocity", "must be in"),
        ({"angular_velocity": -1.0}, "angular_velocity", "must be positive"),
        ({"linear_acceleration": True}, "linear_acceleration", "expected a number"),
        ({"angular_acceleration": 1e9}, "angular_acceleration", "must be in"),
        ({"wheel_base": 0.3}, "wheel_base", "unknown key"),
        ({"type": "tracked"}, "type", "unknown base type"),
    ],
)
def test_bad_drive_fields_name_the_field(
    tmp_path: Path, base: dict[str, Any], field: str, words: str
) -> None:
    data = short_world()
    data["robot"]["base"].update(base)
    if base.get("wheel_joints", "") is None:
        del data["robot"]["base"]["wheel_joints"]
        field, words = "wheel_joints", "missing required key"
    with pytest.raises(WorldFileError) as info:
        load_world(write(tmp_path, data))
    err = info.value
    assert err.field == f"robot.base.{field}", err
    assert words in err.reason, err.reason


def edited_tiago(folder: Path, edit: Any) -> Path:
    """tiago_no_hand.urdf with ``edit(joints, links)`` applied to its elements, by name."""
    assert ERD is not None
    root = ET.parse(ERD / "tiago_description/robots/tiago_no_hand.urdf").getroot()
    edit(
        {j.get("name"): j for j in root.findall("joint")},
        {k.get("name"): k for k in root.findall("link")},
    )
    path = folder / "tiago_edited.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def _set(element: Any, tag: str, **attrs: str) -> None:
    child = element.find(tag)
    for key, value in attrs.items():
        child.set(key, value)


@pytest.mark.parametrize(
    ("edit", "given", "field", "words"),
    [
        (
            lambda j, k: _set(j["wheel_left_joint"], "axis", xyz="1 0 0"),
            {},
            "wheel_joints[0]",
            "turns about",
        ),
        (
            lambda j, k: _set(j["wheel_left_joint"], "parent", link="torso_lift_link"),
            {},
            "wheel_joints[0]",
            "moved by joint",
        ),
        (
            lambda j, k: _set(j["wheel_right_joint"], "origin", xyz="0 -0.25 0"),
            {},
            "wheel_joints",
            "not symmetric",
        ),
        (
            lambda j, k: _set(j["wheel_left_joint"], "origin", xyz="0.05 0.2022 0"),
            {},
            "wheel_joints",
            "not on one axle",
        ),
        (
            lambda j, k: k["wheel_left_link"].remove(k["wheel_left_link"].find("collision")),
            {},
            "wheel_radius",
            "no collision cylinder",
        ),
        (
            lambda j, k: _set(k["wheel_left_link"], "collision/geometry/cylinder", radius="0.09"),
            {},
            "wheel_radius",
            "differ",
        ),
        # The same URDF with the radius given: the wheels' height decides.
        (
            lambda j, k: k["wheel_left_link"].remove(k["wheel_left_link"].find("collision")),
            {"wheel_radius": 0.0985},
            "",
            "",
        ),
    ],
)
def test_a_urdf_the_drive_does_not_fit_names_the_field(
    tmp_path: Path, edit: Any, given: dict[str, float], field: str, words: str
) -> None:
    assert ERD is not None
    data = short_world(**given)
    data["robot"]["urdf"] = str(edited_tiago(tmp_path, edit))
    data["robot"]["package_dirs"] = [str(ERD.parent.parent)]
    path = write(tmp_path, data)
    if not field:
        assert load_world(path).robot.drive.wheel_radius == 0.0985
        return
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    assert info.value.field == f"robot.base.{field}", info.value
    assert words in info.value.reason, info.value.reason


def test_base_forms(tmp_path: Path) -> None:
    data = short_world()
    data["robot"]["base"] = "differential"
    with pytest.raises(WorldFileError, match="is a mapping") as info:
        load_world(write(tmp_path, data))
    assert info.value.field == "robot.base"
    data["robot"]["base"] = {"type": "fixed", "wheel_radius": 0.1}
    with pytest.raises(WorldFileError) as info:
        load_world(write(tmp_path, data))
    assert info.value.field == "robot.base.wheel_radius"
    assert "only a differential base" in info.value.reason


def test_a_urdf_whose_root_is_above_the_floor_is_refused(tmp_path: Path) -> None:
    """TIAGo re-rooted at base_link (0.0985 m up): the wheels would be half in the floor."""
    assert ERD is not None
    source = ERD / "tiago_description/robots/tiago_no_hand.urdf"
    root = ET.parse(source).getroot()
    for el in list(root):
        if el.tag == "link" and el.get("name") == "base_footprint":
            root.remove(el)
        if el.tag == "joint" and el.get("name") == "base_footprint_joint":
            root.remove(el)
        elif el.tag == "joint" and el.find("parent").get("link") == "base_footprint":  # type: ignore[union-attr]
            el.find("parent").set("link", "base_link")  # type: ignore[union-attr]
            origin = el.find("origin")
            x, y, z = (float(v) for v in origin.get("xyz", "0 0 0").split())  # type: ignore[union-attr]
            origin.set("xyz", f"{x} {y} {z - 0.0985}")  # type: ignore[union-attr]
    urdf = tmp_path / "tiago_base_link.urdf"
    urdf.write_text(ET.tostring(root, encoding="unicode"))
    data = short_world()
    data["robot"]["urdf"] = str(urdf)
    data["robot"]["package_dirs"] = [str(ERD.parent.parent)]
    with pytest.raises(WorldFileError) as info:
        load_world(write(tmp_path, data))
    assert info.value.field == "robot.base.wheel_radius"
    assert "root link's origin must be on the floor" in info.value.reason


# -------------------------------------------------------------- plan and run
@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> World:
    return load_world(write(tmp_path_factory.mktemp("tiago"), short_world()))


@pytest.fixture(scope="module")
def run(short: World) -> Any:
    """Plan and track the short world kinematically (reference QP solver, 250 Hz)."""
    from hocil.pipeline import RunConfig, run_world
    from hocil_control.tracker import TrackerConfig

    outcome = run_world(
        short, RunConfig(solver="reference", tracker=TrackerConfig(control_rate=250.0))
    )
    assert outcome.plan is not None and outcome.plan.solved, outcome.metrics.get("status")
    return outcome


def test_a_planned_base_motion_is_drivable(short: World, run: Any) -> None:
    from hocil_plan.nonholonomic import dense_times, wheel_rates

    plan = run.plan
    trajectory = plan.trajectory
    drive = short.robot.drive
    assert plan.report.base_motion == "differential" and drive is not None
    assert "drive" in plan.drive.kinds and "turn" in plan.drive.kinds
    q, qd, _ = trajectory.sample(dense_times(trajectory, 1e-3))
    psi = q[:, 2]
    lateral = -qd[:, 0] * np.sin(psi) + qd[:, 1] * np.cos(psi) - drive.mount_offset * qd[:, 2]
    assert np.max(np.abs(lateral)) < 1e-9
    # The base really drives and turns, so the check is not vacuous.
    assert np.max(np.hypot(qd[:, 0], qd[:, 1])) > 0.2 and np.max(np.abs(qd[:, 2])) > 0.2
    assert np.max(np.abs(wheel_rates(q, qd, drive))) <= drive.wheel_velocity_limit
    assert plan.report.certified_collision_free


def test_the_kinematic_run_reaches_the_goal_without_contacts(short: World, run: Any) -> None:
    from hocil_control.kinematics import ControlledRobot

    robot = ControlledRobot(short.robot)
    assert robot.base_kind == "differential"
    assert robot.joint_names[:2] == ("wheel_left", "wheel_right")
    assert robot.velocity_limit[0] == short.robot.drive.wheel_velocity_limit
    metrics, log = run.metrics, run.log
    assert metrics["tracked"] and metrics["executor"] == "kinematic"
    assert log.joint_names[:2] == ("wheel_left", "wheel_right")
    goal = short.goal.configuration
    assert goal is not None
    final = log.configuration[-1]
    np.testing.assert_allclose(final[:2], goal[:2], atol=2e-3)
    assert math.remainder(final[2] - goal[2], 2 * math.pi) == pytest.approx(0.0, abs=2e-3)
    assert np.linalg.norm(log.ee_actual[-1] - short.robot.ee_position(goal)) < 2e-3
    assert metrics["ee_error_max_m"] < 5e-3
    assert metrics["executed_collision_free"] and metrics["executed_min_clearance_m"] > 0


def test_mujoco_rolls_tiago_on_its_wheels(short: World) -> None:
    """Wheel commands move the MuJoCo chassis as Eq. (2.94) says, on the URDF's casters."""
    from hocil_control.kinematics import ControlledRobot
    from hocil_control.mujoco_executor import MujocoExecutor

    robot = ControlledRobot(short.robot)
    q0 = short.start.configuration
    assert q0 is not None and robot.drive is not None
    executor = MujocoExecutor(short, robot, robot.initial_state(q0))
    supports = executor.mjcf.support_geoms
    # TIAGo's four caster spheres carry the chassis; no caster is generated.
    assert sum(name.startswith("caster_") and name.endswith("_support") for name in supports) == 4
    assert not any(name.startswith("caster_") and name[7:].isdigit() for name in supports)
    assert 'type="mesh"' in executor.mjcf_xml  # the COLLADA meshes, from Pinocchio's triangles
    r, b = robot.drive.wheel_radius, robot.drive.half_track
    u = np.zeros(robot.n)
    executor.apply(u, 0.5)  # settle on the floor
    rest = executor.state.q.copy()
    np.testing.assert_allclose(rest, q0, atol=1e-4)
    for v, omega in ((0.4, 0.0), (0.0, 0.8), (0.3, 0.5)):
        u[:2] = [(v - b * omega) / r, (v + b * omega) / r]
        executor.apply(u, 0.5)  # the wheels' velocity loops and the contacts settle
        a = executor.state.q.copy()
        executor.apply(u, 0.5)
        z = executor.state.q
        psi = 0.5 * (a[2] + z[2])
        forward = ((z[0] - a[0]) * np.cos(psi) + (z[1] - a[1]) * np.sin(psi)) / 0.5
        lateral = (-(z[0] - a[0]) * np.sin(psi) + (z[1] - a[1]) * np.cos(psi)) / 0.5
        turn = (z[2] - a[2]) / 0.5
        # Measured: within 0.3 % of the commanded speeds, sideslip 0.3 mm/s at most.
        assert forward == pytest.approx(v, abs=0.01 * max(v, 0.1)), (v, omega, forward)
        assert turn == pytest.approx(omega, abs=0.01 * max(omega, 0.1)), (v, omega, turn)
        assert abs(lateral) < 2e-3, (v, omega, lateral)
    report = executor.report()
    assert report.floor_contacts == 0 and report.robot_obstacle_contacts == 0


def test_readme_states_the_drive_ranges() -> None:
    import re

    from hocil.drive import DRIVE_RANGES

    readme = (ROOT / "worlds" / "README.md").read_text()
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r"^\| `([a-z_.]+)` \| \[([^\]]+)\]", readme, flags=re.MULTILINE)
    }
    for key, (low, high) in DRIVE_RANGES.items():
        assert rows.get(f"robot.base.{key}") == f"{low:g}, {high:g}", key
