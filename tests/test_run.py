"""End to end: ``hocil run`` (plan, time-parameterise, track, execute) and its failures."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hocil.cli import EXIT_OK, EXIT_TRACKING_FAULT, EXIT_USAGE, main
from hocil.world import load_world
from hocil_control.solvers import SOLVERS
from hocil_plan.collision import CollisionChecker

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "worlds" / "default.yaml"
RUN_KEYS = {
    "ee_error_max_m",
    "ee_error_rms_m",
    "ee_error_final_m",
    "slack_active_fraction",
    "joint_limit_violations",
    "robot_obstacle_contacts",
    "solver",
    "solver_time_median_us",
    "tnn_residual_max",
}
PLAN_FILES = ("trajectory.csv", "trajectory.npz", "plan.png")


def read_tracking(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


# The TNN in MuJoCo is measured by tools/bench_control.py rather than here:
# it needs ~2 ms per period (36 s for this world).
@pytest.mark.parametrize(("executor", "solver"), [("kinematic", "tnn"), ("mujoco", "reference")])
def test_run_default_world(executor: str, solver: str, tmp_path: Path) -> None:
    """The README's main job: plan and execute the default world, collision-free."""
    out = tmp_path / "out"
    code = main(
        ["run", str(DEFAULT), "--out", str(out), "--executor", executor, "--solver", solver]
    )
    assert code == EXIT_OK
    for name in (*PLAN_FILES, "tracking.csv", "metrics.json", "tracking.png"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert RUN_KEYS <= metrics.keys()
    assert metrics["solved"] and metrics["tracked"] and metrics["solver"] == solver
    assert metrics["joint_limit_violations"] == 0
    assert metrics["executed_collision_free"]
    # The planned reference starts at the robot's own end effector, so the
    # error is the tracking error throughout. Measured: 0.1 mm kinematic;
    # 13 mm in MuJoCo, where the wheels' velocity loops lag when a turn in
    # place starts.
    assert metrics["ee_error_max_m"] < (2e-3 if executor == "kinematic" else 3e-2)
    if executor == "mujoco":
        assert metrics["robot_obstacle_contacts"] == 0
        assert (out / "mujoco_model.xml").is_file()
    else:
        assert metrics["robot_obstacle_contacts"] is None
    header, data = read_tracking(out / "tracking.csv")
    assert header[:8] == ["t", "ref_x", "ref_y", "ref_z", "ee_x", "ee_y", "ee_z", "ee_error"]
    assert {"varsigma", "slack_norm", "solver_time_us"} <= set(header)
    assert data.shape[0] == metrics["periods"]
    # The log ends where the plan ends, at the goal.
    world = load_world(DEFAULT)
    assert world.goal.target is not None
    goal = np.asarray(world.goal.target.position)
    assert np.linalg.norm(data[-1, 4:7] - goal) < 5e-3
    # The executed configurations are checked by the run itself
    # (executed_collision_free above); the planned samples are re-checked here
    # with an independent checker without safety margin.
    checker = CollisionChecker(world.robot, world.obstacles, margin=0.0)
    npz = np.load(out / "trajectory.npz")
    assert checker.check_batch(npz["q"]).all()


def test_run_circle_without_world(tmp_path: Path) -> None:
    out = tmp_path / "circle"
    argv = ["run", "--source", "circle", "--duration", "1.5", "--solver", "reference"]
    code = main([*argv, "--out", str(out)])
    assert code == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["source"] == "circle" and metrics["periods"] == 1501
    assert metrics["reference"]["T_s"] == 40.0
    # Starts 0.506 m away from the reference (the thesis' start pose): the
    # slack is active while the wheels are saturated.
    assert metrics["ee_error_max_m"] == pytest.approx(0.506, abs=1e-3)
    assert metrics["slack_active_fraction"] > 0


#: Steady-state circle error per solver, measured with ``--duration 8`` (m).
CIRCLE_STEADY_ERROR = {
    "reference": 8.4e-7,
    "tnn": 8.4e-7,
    "vprnn": 8.4e-7,
    "vpznn": 8.5e-7,
    # No feed-forward: it lags the moving solution (mu = 3e3 in the tracker,
    # hocil_control.tracker.TRACKER_SOLVER_CONFIG).
    "gradient_rnn": 5.3e-4,
}


@pytest.mark.parametrize("solver", SOLVERS.names())
def test_run_circle_with_every_registered_solver(solver: str, tmp_path: Path) -> None:
    """``hocil run --source circle --solver NAME``: every solver tracks the circle to 1 mm."""
    out = tmp_path / solver
    argv = ["run", "--source", "circle", "--duration", "8", "--solver", solver, "--no-plot"]
    assert main([*argv, "--out", str(out)]) == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tracked"] and metrics["solver"] == solver
    assert metrics["steady_state_from_s"] == 5.0 and metrics["periods"] == 8001
    assert metrics["ee_error_steady_max_m"] <= 1e-3
    assert metrics["ee_error_steady_max_m"] == pytest.approx(CIRCLE_STEADY_ERROR[solver], rel=0.1)
    assert metrics["joint_limit_violations"] == 0


def test_tracking_fault_exits_7_and_keeps_the_log(tmp_path: Path) -> None:
    """Without the slack stage a too-fast reference makes the QP infeasible."""
    out = tmp_path / "fault"
    argv = "run --source circle --period 10 --duration 2 --no-slack --solver reference"
    code = main([*argv.split(), "--out", str(out), "--no-plot"])
    assert code == EXIT_TRACKING_FAULT
    metrics = json.loads((out / "metrics.json").read_text())
    assert not metrics["tracked"] and "infeasible" in metrics["fault"]
    # The reference is out of reach from the first period on: the log has
    # its header and the periods before the fault (none here).
    header, data = read_tracking(out / "tracking.csv")
    assert header[0] == "t" and data.shape[0] < 2001


@pytest.mark.parametrize(
    "argv",
    [
        ["run"],  # the planner source needs a world
        ["run", "--source", "circle", "--period", "-1"],
        ["run", "--source", "circle", "--rate", "0"],
    ],
)
def test_run_usage_errors(argv: list[str]) -> None:
    assert main(argv) == EXIT_USAGE
    assert main(["run", "--source", "spiral"]) == EXIT_USAGE
