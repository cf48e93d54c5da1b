"""Tests of the MJCF export (hocil_control.mjcf) and the MuJoCo executor."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hocil.errors import MjcfConversionError, NonFiniteInputError, SimulationUnstableError
from hocil.world import World, load_world
from hocil_control.kinematics import ControlledRobot, ControlState
from hocil_control.mjcf import FLOOR_GEOM, MjcfOptions, build_mjcf_model
from hocil_control.mujoco_executor import MujocoExecutor, MujocoReport
from hocil_plan.collision import CollisionChecker

WORLDS = Path(__file__).resolve().parents[1] / "worlds"
DT = 1e-3
# Measured position lag of a velocity step (and of a 2 rad/s^2 ramp) held for
# 0.5 s: 0.5-2.7 ms times the commanded speed (iiwa and Panda, tau = 1 ms).
LAG_S = 4e-3


def world_named(name: str) -> World:
    return load_world(WORLDS / f"{name}.yaml")


def start_state(world: World, robot: ControlledRobot) -> ControlState:
    q = world.start.configuration
    if q is None:
        q = world.robot.named_configurations["nominal"]
    return robot.initial_state(q)


def write_world(tmp_path: Path, body: str, name: str = "w") -> World:
    path = tmp_path / f"{name}.yaml"
    path.write_text(textwrap.dedent(body))
    return load_world(path)


@pytest.fixture(scope="module")
def room() -> tuple[World, ControlledRobot]:
    world = world_named("empty_room")
    return world, ControlledRobot(world.robot)


@pytest.fixture(scope="module")
def room_executor(room: tuple[World, ControlledRobot]) -> MujocoExecutor:
    world, robot = room
    return MujocoExecutor(world, robot, start_state(world, robot))


def run_commands(ex: MujocoExecutor, commands: np.ndarray) -> list[ControlState]:
    return [ex.apply(u, DT) for u in commands]


# ------------------------------------------------------------------- model


def executor_at_start(world: World) -> tuple[ControlledRobot, ControlState, MujocoExecutor]:
    """The world's controlled robot, its start state and a MuJoCo executor there."""
    robot = ControlledRobot(world.robot)
    start = start_state(world, robot)
    return robot, start, MujocoExecutor(world, robot, start)


AtStart = tuple[World, ControlledRobot, ControlState, MujocoExecutor]


@pytest.fixture
def at_start(room: tuple[World, ControlledRobot], room_executor: MujocoExecutor) -> AtStart:
    """The room's world, robot, start state and executor, reset to the start."""
    world, robot = room
    start = start_state(world, robot)
    room_executor.reset(start)
    return world, robot, start, room_executor


@pytest.mark.parametrize("name", ["default", "four_cubes", "doorway", "empty_room", "tabletop"])
def test_mjcf_compiles_for_bundled_worlds(name: str) -> None:
    world = world_named(name)
    robot = ControlledRobot(world.robot)
    mj = build_mjcf_model(world, robot, start_state(world, robot))
    model = mujoco.MjModel.from_xml_string(mj.xml)
    assert build_mjcf_model(world, robot, start_state(world, robot)).xml == mj.xml  # deterministic
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.timestep == DT
    # One velocity actuator per controlled joint, in ControlledRobot order.
    assert [model.actuator(i).name for i in range(model.nu)] == list(robot.joint_names)
    for i, jname in enumerate(robot.joint_names):
        assert model.actuator_trnid[i, 0] == model.joint(jname).id
        assert model.actuator_gainprm[i, 0] == pytest.approx(mj.kv[i])
        assert model.actuator_biasprm[i, 2] == pytest.approx(-mj.kv[i])
    # Obstacles are static geoms named after them, with their sizes.
    for ob in world.obstacles:
        g = model.geom(ob.name)
        assert model.body_weldid[g.bodyid[0]] == 0
        if ob.kind == "box":
            assert np.allclose(g.size, 0.5 * ob.size)
        elif ob.kind in ("cylinder", "capsule"):
            assert np.allclose(g.size[:2], [ob.radius, 0.5 * ob.length])
        elif ob.kind == "sphere":
            assert g.size[0] == pytest.approx(ob.radius)
        else:
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_MESH
    # Every planning collision geometry is a geom; the arm is gravity-compensated.
    for geom in world.robot.collision_model.geometryObjects:
        model.geom(geom.name)
    for body in mj.gravcomp_bodies:
        assert model.body_gravcomp[model.body(body).id] == 1.0
    assert len(mj.gravcomp_bodies) >= 7
    if robot.base_kind == "differential":
        assert model.joint(mj.free_joint).type[0] == mujoco.mjtJoint.mjJNT_FREE
        assert model.body_gravcomp[model.body("base_link").id] == 0.0


def test_mesh_obstacles_keep_their_placement() -> None:
    import trimesh

    world = world_named("tabletop")
    robot = ControlledRobot(world.robot)
    ex = MujocoExecutor(world, robot, start_state(world, robot))
    m, d = ex.model, ex.data
    meshes = [ob for ob in world.obstacles if ob.kind == "mesh"]
    assert meshes
    for ob in meshes:
        g = m.geom(ob.name).id
        mesh_id = m.geom_dataid[g]
        adr, num = m.mesh_vertadr[mesh_id], m.mesh_vertnum[mesh_id]
        world_vertices = m.mesh_vert[adr : adr + num] @ d.geom_xmat[g].reshape(3, 3).T
        world_vertices += d.geom_xpos[g]
        tm = trimesh.load(str(ob.mesh_file), force="mesh")
        expected = (np.asarray(tm.vertices) * ob.scale) @ ob.rotation().T + ob.position
        # MuJoCo collides with the convex hull; its bounding box is the mesh's.
        assert np.allclose(world_vertices.min(0), expected.min(0), atol=1e-6)
        assert np.allclose(world_vertices.max(0), expected.max(0), atol=1e-6)


def test_initial_keyframe_places_the_robot(room: tuple[World, ControlledRobot]) -> None:
    world, robot = room
    state = start_state(world, robot)
    state.wheels = np.array([0.3, -1.2])
    mj = build_mjcf_model(world, robot, state)
    model = mujoco.MjModel.from_xml_string(mj.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
    mujoco.mj_forward(model, data)
    a = model.jnt_qposadr[model.joint(mj.free_joint).id]
    assert np.allclose(data.qpos[a : a + 2], state.q[:2])
    w, z = data.qpos[a + 3], data.qpos[a + 6]
    assert 2 * math.atan2(z, w) == pytest.approx(state.q[2])
    for k, jname in enumerate(robot.joint_names):
        value = state.wheels[k] if k < 2 else state.q[k + 1]
        assert data.qpos[model.jnt_qposadr[model.joint(jname).id]] == pytest.approx(value)
    site = model.site(mj.ee_site).id
    assert np.allclose(data.site_xpos[site], robot.ee_position(state), atol=1e-9)


def test_name_clash_raises_conversion_error(
    tmp_path: Path, room: tuple[World, ControlledRobot]
) -> None:
    _, robot = room
    world = write_world(
        tmp_path,
        """
        robot: mobile_iiwa
        bounds: {x: [-5, 5], y: [-5, 5]}
        obstacles:
          - {name: floor, type: box, size: [1, 1, 1], position: [3, 3, 0.5]}
        start: nominal
        goal: nominal
        """,
    )
    with pytest.raises(MjcfConversionError, match="floor"):
        build_mjcf_model(world, robot, robot.initial_state(world.start.configuration))
    with pytest.raises(ValueError, match="velocity_time_constant"):
        MjcfOptions(velocity_time_constant=0.0)


# -------------------------------------------------------------- kinematics
def planar_panda_world(tmp_path: Path) -> World:
    return write_world(
        tmp_path,
        """
        robot:
          urdf: $EXAMPLE_ROBOT_DATA/panda_description/urdf/panda.urdf
          srdf: $EXAMPLE_ROBOT_DATA/panda_description/srdf/panda.srdf
          base: planar
          ee_frame: panda_hand
        bounds: {x: [-3, 3], y: [-3, 3]}
        obstacles:
          - {name: crate, type: box, size: [0.4, 0.4, 0.4], position: [2.0, 0, 0.2]}
        start: {joints: {base_x: 0.5, base_y: 0.2, base_yaw: 3.0}}
        goal: {joints: {base_x: 1.0}}
        """,
        name="planar_panda",
    )


@pytest.mark.parametrize("kind", ["differential", "fixed", "holonomic"])
def test_ee_site_matches_pinocchio(kind: str, tmp_path: Path) -> None:
    if kind == "differential":
        world = world_named("default")
    elif kind == "fixed":
        world = world_named("tabletop")
    else:
        world = planar_panda_world(tmp_path)
    robot = ControlledRobot(world.robot)
    assert robot.base_kind == kind
    ex = MujocoExecutor(world, robot, start_state(world, robot))
    rng = np.random.default_rng(7)
    lo, hi = world.robot.limits.lower.copy(), world.robot.limits.upper.copy()
    if kind != "fixed":
        lo[2], hi[2] = -9.0, 9.0  # headings beyond one turn
    for _ in range(20):
        state = robot.initial_state(rng.uniform(lo, hi))
        if kind == "differential":
            state.wheels = rng.uniform(-10.0, 10.0, 2)
        ex.reset(state)
        assert np.abs(ex.ee_position - robot.ee_position(state)).max() < 1e-6
        back = ex.state
        assert np.allclose(back.q, state.q, atol=1e-9)
        assert np.allclose(back.wheels, state.wheels, atol=1e-12)


def test_collision_geometry_matches_the_planner() -> None:
    """MuJoCo's contacts at random configurations are the planner's colliding pairs."""
    world = world_named("default")
    robot = ControlledRobot(world.robot)
    checker = CollisionChecker(world.robot, world.obstacles)
    ex = MujocoExecutor(world, robot, start_state(world, robot))
    m, d = ex.model, ex.data
    robot_geoms = set(ex.mjcf.robot_geoms)
    rng = np.random.default_rng(0)
    lo, hi = world.robot.limits.lower, world.robot.limits.upper
    colliding = 0
    for _ in range(120):
        q = rng.uniform(lo, hi)
        expected = {
            tuple(sorted(n.removeprefix("obstacle:") for n in pair))
            for pair in checker.colliding_pairs(q)
        }
        ex.reset(robot.initial_state(q))
        found = set()
        for g1, g2 in d.contact.geom[: d.ncon]:
            names = (m.geom(int(g1)).name, m.geom(int(g2)).name)
            if FLOOR_GEOM not in names and set(names) & robot_geoms:
                found.add(tuple(sorted(names)))
        assert found == expected
        colliding += bool(expected)
    assert colliding > 20  # the sample exercises contacts, not only free space


# ---------------------------------------------------------------- tracking
def test_arm_tracks_constant_velocity(at_start: AtStart) -> None:
    _world, robot, start, ex = at_start
    u = np.zeros(robot.n)
    u[2:] = 0.5 * robot.velocity_limit[2:] * np.array([1, -1, 1, 1, -1, 1, -1])
    state = run_commands(ex, np.tile(u, (500, 1)))[-1]
    moved = state.q[3:] - start.q[3:]
    assert np.all(np.abs(moved - 0.5 * u[2:]) <= LAG_S * np.abs(u[2:]))
    assert np.allclose(ex.data.actuator_velocity[2:], u[2:], atol=0.02)
    report = ex.report()
    assert report.steps == 500
    assert report.robot_obstacle_contacts == 0 and report.self_contacts == 0


def test_fixed_base_panda_tracks_constant_velocity() -> None:
    world = world_named("tabletop")
    robot, start, ex = executor_at_start(world)
    u = np.zeros(robot.n)
    u[:7] = 0.3 * robot.velocity_limit[:7] * np.array([1, -1, 1, 1, -1, 1, -1])
    state = ex.apply(u, 0.5)  # one call, many steps
    assert ex.report().steps == 500
    moved = state.q[:7] - start.q[:7]
    assert np.all(np.abs(moved - 0.5 * u[:7]) <= LAG_S * np.abs(u[:7]))


def test_holonomic_base_tracks_world_velocities(tmp_path: Path) -> None:
    world = planar_panda_world(tmp_path)
    robot, start, ex = executor_at_start(world)
    u = np.zeros(robot.n)
    u[:4] = (0.5, -0.3, 0.8, 0.5)  # base x, y (m/s), yaw, joint 1 (rad/s)
    # Ramped over 0.1 s: a velocity step of the base is an impulse that the
    # finite velocity gains of the uncommanded arm joints would give way to.
    commands = np.array([u * min(1.0, (k + 1) * DT / 0.1) for k in range(500)])
    state = run_commands(ex, commands)[-1]
    expected = start
    for cmd in commands:
        expected = robot.integrate(expected, cmd, DT)
    # Open loop, the uncommanded arm joints give way to the Coriolis and
    # centrifugal torques of the 0.8 rad/s yaw (measured: up to 2.5 mrad in
    # 0.5 s); in closed loop the tracker's feedback removes such drift.
    assert np.all(np.abs(state.q - expected.q) <= LAG_S * np.abs(u[: robot.n]) + 4e-3)
    assert np.all(np.abs(state.q[:4] - expected.q[:4]) <= LAG_S * np.abs(u[:4]) + 1e-4)


def test_wheel_loops_do_not_chatter_against_the_chassis(at_start: AtStart) -> None:
    """A 1 m/s^2 ramp to 0.8 m/s and back needs about 4 N m per wheel, not the limit.

    With a 1 ms wheel loop the torque chattered against the chassis' pitch and
    hit the 15 N m limit on this ramp (the closed loop then lost the heading,
    see hocil_control.mjcf); the 10 ms loop stays far below it, with both
    tyres on the floor throughout.
    """
    _world, robot, _start, ex = at_start
    m, d = ex.model, ex.data
    tyres = {m.geom("wheel_left_tyre").id, m.geom("wheel_right_tyre").id}
    assert robot.drive is not None
    limit = float(m.actuator_forcerange[0, 1])
    duration, peak, touching = 2.0, 0.0, 0
    steps = round(duration / DT)
    for k in range(steps):
        t = (k + 1) * DT
        speed = 0.8 * min(1.0, t / 0.8, max(0.0, (duration - t) / 0.8))
        u = np.zeros(robot.n)
        u[:2] = speed / robot.drive.wheel_radius
        ex.apply(u, DT)
        touching += len(tyres & set(d.contact.geom[: d.ncon].flat)) == 2
        peak = max(peak, float(np.max(np.abs(d.actuator_force[:2]))))
    assert touching == steps
    assert peak < 0.6 * limit  # measured: 4.9 N m of 15 (1 ms loop: 15)


def test_equal_wheel_speeds_drive_straight(at_start: AtStart) -> None:
    _world, robot, start, ex = at_start
    assert robot.drive is not None
    r, psi = robot.drive.wheel_radius, float(start.q[2])
    heading = np.array([math.cos(psi), math.sin(psi)])
    lateral = np.array([-math.sin(psi), math.cos(psi)])
    for rate in (5.0, -8.0):
        ex.reset(start)
        u = np.zeros(robot.n)
        u[:2] = rate
        # Ramp up over 0.5 s (<= 1.6 m/s^2): a velocity step, or 3.2 m/s^2, needs
        # more force than the tyres' grip and they slip (measured: 1 % at 0.25 s).
        commands = np.array([u * min(1.0, (k + 1) * DT / 0.5) for k in range(1000)])
        state = run_commands(ex, commands)[-1]
        dx = state.q[:2] - start.q[:2]
        forward = float(dx @ heading)
        rolled = r * float(np.mean(state.wheels - start.wheels))
        # Rolling: the base moves by r times the wheel rotation, up to the creep
        # of MuJoCo's soft tyre friction while the wheels accelerate (measured:
        # 0.7 % with the 10 ms wheel loop; a slip would be a multiple of it) ...
        assert forward == pytest.approx(rolled, rel=0.025)
        # ... and the wheels follow the ramp (0.75 s at full speed).
        assert forward == pytest.approx(r * rate * 0.75, rel=0.02)
        assert abs(float(dx @ lateral)) < 1e-3
        assert abs(state.q[2] - psi) < 1e-3
        assert ex.data.actuator_velocity[:2] == pytest.approx([rate, rate], abs=0.05)
    report = ex.report()
    # Tyre and caster contacts with the floor are never counted.
    assert report.robot_obstacle_contacts == 0
    assert report.floor_contacts == 0 and report.self_contacts == 0


@pytest.mark.parametrize("rates", [(2.0, 8.0), (6.0, 3.0), (-5.0, 5.0)])
def test_unequal_wheel_speeds_turn_the_right_way(
    rates: tuple[float, float],
    room: tuple[World, ControlledRobot],
    room_executor: MujocoExecutor,
) -> None:
    world, robot = room
    start = start_state(world, robot)
    assert robot.drive is not None
    ex = room_executor
    ex.reset(start)
    u = np.zeros(robot.n)
    u[:2] = rates
    # Ramp up over 0.25 s (within the wheels' torque limit), then hold.
    commands = np.array([u * min(1.0, (k + 1) * DT / 0.25) for k in range(1000)])
    state = run_commands(ex, commands)[-1]
    expected = start
    for cmd in commands:
        expected = robot.integrate(expected, cmd, DT)
    psi_dot = float(robot.drive.wheel_map(float(start.q[2]))[2] @ u[:2])
    turned = state.q[2] - start.q[2]
    assert np.sign(turned) == np.sign(psi_dot)
    # Measured: within 2 % of the exact kinematic integration, base within 1 cm.
    assert turned == pytest.approx(expected.q[2] - start.q[2], rel=0.03)
    assert np.linalg.norm(state.q[:2] - expected.q[:2]) < 0.02


def test_heading_is_unwrapped(at_start: AtStart) -> None:
    _world, robot, start, ex = at_start
    u = np.zeros(robot.n)
    # 2 rad/s in place. Faster spins need more than the tyres' grip: the centre of
    # mass is off the axle, so the centripetal force m w^2 e reaches ~500 N at 4 rad/s.
    u[:2] = (-6.0, 6.0)
    psi = [s.q[2] for s in run_commands(ex, np.tile(u, (2500, 1)))]
    assert np.all(np.diff(psi) > -1e-3) and np.max(np.diff(psi)) < 0.01
    assert psi[-1] - start.q[2] > 1.2 * math.pi
    # Long calls too: 300 steps at once cannot lose a turn.
    before = ex.state.q[2]
    after = ex.apply(u, 0.3).q[2]
    assert after - before == pytest.approx(2.0 * 0.3, rel=0.05)


# ---------------------------------------------------------------- contacts
def box_room(tmp_path: Path) -> World:
    return write_world(
        tmp_path,
        """
        robot: mobile_iiwa
        bounds: {x: [-5, 5], y: [-5, 5]}
        obstacles:
          - {name: crate, type: box, size: [0.4, 1.0, 0.6], position: [1.3, 0.0, 0.3]}
        start: {joints: {base_x: 0.0, base_y: 0.0, base_yaw: 0.0}}
        goal: {joints: {base_x: -2.0}}
        """,
        name="box_room",
    )


def test_driving_into_an_obstacle_is_a_contact(tmp_path: Path) -> None:
    world = box_room(tmp_path)
    robot, _, ex = executor_at_start(world)
    u = np.zeros(robot.n)
    u[:2] = 6.0  # 0.6 m/s; the chassis front (x = 0.25) reaches the crate (x = 1.1)
    run_commands(ex, np.tile(u, (2500, 1)))
    report = ex.report()
    assert report.robot_obstacle_contacts >= 1
    first = report.contact_records[0]
    assert first.obstacle == "crate"
    assert first.robot_geom in ex.mjcf.robot_geoms
    assert 0.9 < first.first_time < 2.4 and first.steps >= 1
    assert report.max_penetration_m > 0.0
    assert all(rec.obstacle == "crate" for rec in report.contact_records)
    assert report.floor_contacts == 0
    assert ex.state.q[0] < 1.1 - 0.25 + 0.05  # the crate stopped it

    # Backing off and driving in again starts a second episode.
    ex.apply(-u, 0.5)
    episodes = ex.report().robot_obstacle_contacts
    ex.apply(u, 0.8)
    assert ex.report().robot_obstacle_contacts > episodes


def test_free_space_and_floor_contacts_are_not_counted(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    ex.reset(start_state(world, robot))
    u = np.zeros(robot.n)
    u[:2] = (4.0, 6.0)
    u[2:] = 0.2 * robot.velocity_limit[2:]
    run_commands(ex, np.tile(u, (800, 1)))
    report = ex.report()
    assert ex.data.ncon >= 4  # tyres and casters are on the floor all along
    assert report.robot_obstacle_contacts == 0 and report.contact_records == []
    assert report.self_contacts == 0 and report.floor_contacts == 0


def test_self_contacts_are_reported_separately(
    room: tuple[World, ControlledRobot], room_executor: MujocoExecutor
) -> None:
    world, robot = room
    checker = CollisionChecker(world.robot, [])
    rng = np.random.default_rng(3)
    lo, hi = world.robot.limits.lower, world.robot.limits.upper
    for _ in range(500):
        q = rng.uniform(lo, hi)
        q[:3] = 0.0
        if checker.colliding_pairs(q):
            break
    else:
        pytest.fail("no self-colliding configuration found")
    ex = room_executor
    ex.reset(robot.initial_state(q))
    ex.apply(np.zeros(robot.n), DT)
    report = ex.report()
    assert report.self_contacts >= 1
    assert report.robot_obstacle_contacts == 0
    planner_pairs = {tuple(sorted(p)) for p in checker.colliding_pairs(q)}
    recorded = {tuple(sorted((r.robot_geom, r.obstacle))) for r in report.self_contact_records}
    assert recorded <= planner_pairs


# ------------------------------------------------------------- divergence
def test_absurd_arm_command_raises(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    ex.reset(start_state(world, robot))
    u = np.zeros(robot.n)
    u[4] = 1e4  # iiwa_joint_3, rad/s
    with pytest.raises(SimulationUnstableError, match="iiwa_joint_3") as info:
        ex.apply(u, 0.1)
    assert info.value.time is not None and 0.0 < info.value.time <= 0.1


def test_absurd_wheel_command_raises(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    ex.reset(start_state(world, robot))
    u = np.zeros(robot.n)
    u[:2] = (1e4, -1e4)
    with pytest.raises(SimulationUnstableError, match="wheel") as info:
        for _ in range(2000):
            ex.apply(u, DT)
    assert info.value.time is not None and info.value.time < 1.0


def test_corrupted_state_raises(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    for field in ("qvel", "qpos"):
        ex.reset(start_state(world, robot))
        ex.apply(np.zeros(robot.n), DT)
        getattr(ex.data, field)[5] = np.nan
        with pytest.raises(SimulationUnstableError, match=f"non-finite {field}") as info:
            ex.apply(np.zeros(robot.n), DT)
        # Caught before stepping from it: the time is when the state went bad.
        assert info.value.time == pytest.approx(DT)


def test_invalid_commands_are_rejected(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    ex.reset(start_state(world, robot))
    u = np.zeros(robot.n)
    with pytest.raises(ValueError, match="multiple"):
        ex.apply(u, 1.5e-3)
    with pytest.raises(ValueError, match="multiple"):
        ex.apply(u, 0.0)
    with pytest.raises(ValueError, match="shape"):
        ex.apply(np.zeros(robot.n + 1), DT)
    u[3] = np.nan
    with pytest.raises(NonFiniteInputError):
        ex.apply(u, DT)
    assert ex.report().steps == 0


def test_report_speed_and_mapping(at_start: AtStart) -> None:
    world, robot, _, ex = at_start
    ex.reset(start_state(world, robot))
    run_commands(ex, np.zeros((300, robot.n)))
    report = ex.report()
    assert isinstance(report, MujocoReport)
    assert report.simulated_time_s == pytest.approx(0.3)
    assert report.steps_per_second > 1000 and report.realtime_factor > 1.0
    metrics = {"other": 1}
    metrics.update(report)
    assert metrics["executor_steps"] == 300
    assert metrics["mujoco_robot_obstacle_contacts"] == 0
    assert ex.name == "mujoco" and "<mujoco" in ex.mjcf_xml
