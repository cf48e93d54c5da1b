"""End to end: ``hocil plan`` on every bundled world, outputs, and exit codes."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hocil.cli import (
    EXIT_INTERNAL,
    EXIT_INVALID_QUERY,
    EXIT_INVALID_WORLD,
    EXIT_NO_SOLUTION,
    EXIT_OK,
    EXIT_USAGE,
    main,
)
from hocil.world import load_world
from hocil_plan.collision import fine_check_path
from hocil_plan.pipeline import make_checker
from hocil_plan.timing import TimingLimits, limits_from_robot

ROOT = Path(__file__).resolve().parents[1]
WORLDS = sorted((ROOT / "worlds").glob("*.yaml"))
METRIC_KEYS = {
    "solved",
    "planner",
    "seed",
    "planning_time_s",
    "first_solution_time_s",
    "path_cost",
    "duration_s",
    "collision_checks",
    "min_clearance_m",
    "max_velocity_ratio",
    "max_acceleration_ratio",
}


@pytest.mark.parametrize("world_file", WORLDS, ids=[w.stem for w in WORLDS])
def test_plan_every_bundled_world(world_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = main(["plan", str(world_file), "--out", str(out), "--time", "1.5", "--seed", "7"])
    assert code == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= metrics.keys()
    assert metrics["solved"] is True and metrics["seed"] == 7
    assert metrics["certified_collision_free"] is True
    assert metrics["path_fine_check_ok"] is True and metrics["path_certified"] is True
    assert metrics["path_cost"]["shortcut"] <= metrics["path_cost"]["planner"] + 1e-9
    assert metrics["max_velocity_ratio"] <= 1.01 and metrics["max_acceleration_ratio"] <= 1.01
    assert metrics["min_clearance_m"] > 0
    assert (out / "plan.png").stat().st_size > 10_000

    world = load_world(world_file)
    names = list(world.robot.joint_names)
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", *names, *(f"d_{n}" for n in names)]
    data = np.load(out / "trajectory.npz")
    t, q, qd, qdd = data["t"], data["q"], data["qd"], data["qdd"]
    assert len(rows) - 1 == len(t)
    assert q.shape == qd.shape == qdd.shape == (len(t), len(names))
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(metrics["duration_s"])
    # Independent re-check of what was saved: limits, start/goal, collisions.
    limits: TimingLimits = limits_from_robot(world.robot, world.timing)
    assert np.all(np.abs(qd) <= limits.velocity * 1.01 + 1e-9)
    assert np.all(np.abs(qdd) <= limits.acceleration * 1.01 + 1e-9)
    assert np.all(q >= world.robot.limits.lower - 1e-9) and np.all(
        q <= world.robot.limits.upper + 1e-9
    )
    assert np.allclose(q[0], metrics["start"], atol=1e-9) and np.allclose(
        q[-1], metrics["goal"], atol=1e-9
    )
    checker = make_checker(world)
    ok, bad = fine_check_path(checker, q, resolution=0.005)
    assert ok, f"saved trajectory collides between samples {bad} and {bad + 1}"
    if world.goal.target is not None:
        reached = world.robot.ee_position(q[-1])
        assert np.linalg.norm(reached - world.goal.target.position) < 1e-3


def _write_world(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "w.yaml"
    path.write_text(text)
    return path


BASE_WORLD = """
name: t
robot: mobile_iiwa
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
configurations:
  a: {base_x: -2.0, base_y: 0.0}
  b: {base_x: 2.0, base_y: 0.0}
obstacles:
%s
start: a
goal: %s
planner: {time_limit: 0.5, seed: 1}
"""


def test_invalid_world_exit_code(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = _write_world(
        tmp_path,
        BASE_WORLD % ("  - {name: x, type: box, size: [1, -1, 1], position: [0, 0, 0]}", "b"),
    )
    assert main(["plan", str(world), "--out", str(tmp_path / "o")]) == EXIT_INVALID_WORLD
    err = capsys.readouterr().err
    assert "obstacles[0].size[1]" in err and "positive" in err and str(world) in err
    assert "Traceback" not in err


def test_start_in_collision_names_the_pair(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    world = _write_world(
        tmp_path,
        BASE_WORLD % ("  - {name: crate, type: box, size: [1, 1, 1], position: [-2, 0, 0.5]}", "b"),
    )
    assert main(["plan", str(world), "--out", str(tmp_path / "o")]) == EXIT_INVALID_QUERY
    err = capsys.readouterr().err
    assert "start" in err and "obstacle:crate" in err
    assert str(world) in err  # an exit-4 error names the world file


@pytest.mark.parametrize("debug", [False, True])
def test_internal_error_is_one_line_naming_the_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    debug: bool,
) -> None:
    """A bug (an unexpected exception) is the last line of defence's one line, exit 1."""
    import hocil.cli.plan as plan_command

    def broken(*_: object, **__: object) -> None:
        raise KeyError("an unexpected bug")

    monkeypatch.setattr(plan_command, "load_world", broken)
    world = _write_world(tmp_path, BASE_WORLD % ("  []", "b"))
    argv = (["--debug"] if debug else []) + ["plan", str(world), "--out", str(tmp_path / "o")]
    assert main(argv) == EXIT_INTERNAL
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("internal error in ")]
    assert len(lines) == 1 and str(world) in lines[0] and "KeyError" in lines[0]
    assert "report" in lines[0]
    assert ("Traceback" in err) == debug


def test_unreachable_goal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (BASE_WORLD % ("  []", "{ee_position: [0.0, 0.0, 4.0]}")).replace(
        "obstacles:\n  []", "obstacles: []"
    )
    world = _write_world(tmp_path, text)
    assert main(["plan", str(world), "--out", str(tmp_path / "o")]) == EXIT_INVALID_QUERY
    assert "reach" in capsys.readouterr().err


def test_no_solution_in_time_keeps_metrics(tmp_path: Path) -> None:
    # The goal is walled in on all four sides: no path exists.
    cage = "\n".join(
        f"  - {{name: w{i}, type: box, size: [{sx}, {sy}, 2.5], position: [{px}, {py}, 1.25]}}"
        for i, (sx, sy, px, py) in enumerate(
            [
                (0.2, 2.4, 0.9, 0.0),
                (0.2, 2.4, 3.1, 0.0),
                (2.4, 0.2, 2.0, 1.1),
                (2.4, 0.2, 2.0, -1.1),
            ]
        )
    )
    text = (BASE_WORLD % (cage, "b")).replace("x: [-3.0, 3.0]", "x: [-3.0, 3.2]")
    world = _write_world(tmp_path, text)
    out = tmp_path / "o"
    assert main(["plan", str(world), "--out", str(out), "--time", "0.5"]) == EXIT_NO_SOLUTION
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["solved"] is False and metrics["status"] == "timeout"


def test_usage_errors() -> None:
    assert main(["plan", "w.yaml", "--planner", "nope"]) == EXIT_USAGE
    assert main(["plan", str(WORLDS[0]), "--time", "-1"]) == EXIT_USAGE


def test_console_script_is_quiet(tmp_path: Path) -> None:
    """The installed entry point exits cleanly, without nanobind leak reports."""
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "from hocil.cli import console_main; console_main()",
            "plan",
            str(ROOT / "worlds" / "empty_room.yaml"),
            "--out",
            str(tmp_path),
            "--time",
            "0.5",
            "--no-plot",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "leaked" not in proc.stderr and "Traceback" not in proc.stderr
    assert "solved" in proc.stdout


def test_same_seed_and_iteration_cap_give_the_same_trajectory(tmp_path: Path) -> None:
    world = str(ROOT / "worlds" / "doorway.yaml")
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        args = ["plan", world, "--out", str(out), "--seed", "3", "--iterations", "400", "--no-plot"]
        assert main(args) == EXIT_OK
        outs.append(np.load(out / "trajectory.npz"))
    assert np.array_equal(outs[0]["path"], outs[1]["path"])
    assert np.array_equal(outs[0]["q"], outs[1]["q"])


def test_unwritable_out_is_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    for out in (a_file, a_file / "below", tmp_path / ("x" * 300)):
        assert main(["plan", str(WORLDS[0]), "--out", str(out)]) == EXIT_USAGE
        err = capsys.readouterr().err
        assert "cannot write the outputs" in err and str(out) in err and "planning" not in err
    assert a_file.read_text() == "keep me"
    assert main(["learn", "dmp", "--from-world", str(WORLDS[0]), "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
