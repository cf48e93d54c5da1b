"""Model files (hocil_learn.io), ``hocil learn`` and ``hocil run --source dmp|ds``.

Every random draw comes from a seeded generator. The save/load round trip
must give bit-identical roll-outs (the file restores the learned and the
configured state exactly, so nothing is refitted or approximated).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hocil.cli import (
    EXIT_CONTACT,
    EXIT_GOAL_MISSED,
    EXIT_INVALID_INPUT,
    EXIT_OK,
    EXIT_USAGE,
    main,
)
from hocil.errors import ModelFileError
from hocil.pipeline import RunConfig
from hocil.trajectory import minimum_jerk
from hocil.world import load_world
from hocil_control.kinematics import ControlledRobot
from hocil_learn.demos import Demonstration, demos_from_trajectory, save_demonstrations
from hocil_learn.dmp import ObstacleCoupling
from hocil_learn.io import (
    MODEL_KINDS,
    VERSION,
    fit_model,
    kind_of,
    load_model,
    read_model_file,
    reproduction_errors,
    save_model,
)

ROOT = Path(__file__).resolve().parents[1]
EMPTY_ROOM = ROOT / "worlds" / "empty_room.yaml"
DEFAULT = ROOT / "worlds" / "default.yaml"


def _demos(seed: int = 0, n: int = 3) -> list[Demonstration]:
    """Three noisy, time-warped 3-D copies of a 2 s curved reach (301 samples each)."""
    t = np.linspace(0.0, 2.0, 301)
    u = t / 2.0
    mj, _, _ = minimum_jerk(u)
    x = np.column_stack([0.6 * mj, 0.3 * np.sin(np.pi * mj), 0.2 * mj**2])
    return demos_from_trajectory(t, x, n, 0.005, np.random.default_rng(seed))


def _rollout(model: Any) -> list[np.ndarray]:
    """The arrays of a roll-out: until the goal (a dynamical system) or for 2.5 s."""
    if model.time_invariant:
        roll = model.rollout(0.01, 4.0, tol=1e-4)
    else:
        roll = model.rollout(1e-3, 2.5)
    return [a for a in (roll.t, roll.x, roll.xd, roll.xdd) if a is not None]


@pytest.fixture(scope="module")
def fitted() -> dict[str, Any]:
    demos = _demos()
    return {
        kind: fit_model(kind, demos, np.random.default_rng(1), n_components=3)
        if MODEL_KINDS.get(kind).default_components
        else fit_model(kind, demos, np.random.default_rng(1), n_kernels=20)
        for kind in MODEL_KINDS
    }


@pytest.mark.parametrize("kind", list(MODEL_KINDS))
def test_round_trip_gives_identical_rollouts(kind: str, fitted, tmp_path: Path) -> None:
    model = fitted[kind]
    if MODEL_KINDS.get(kind).family == "dmp":
        # The configuration is part of the file: a new goal, time constant, coupling.
        model.configure(goal=model.goal_ + np.array([0.05, -0.03, 0.02]), tau=2.2)
        if kind == "enhanced-dmp":
            model.configure(coupling=ObstacleCoupling([[0.3, 0.2, 0.05]], radii=0.02))
    else:
        model.configure(start=model.start + 0.01, goal=model.goal - 0.02)
        # Non-default fit settings (they do not change roll-outs), so that the
        # check below tells stored settings from defaults.
        model.mixture_reg, model.gtol = 2.5e-3, 3e-6
    path = save_model(model, tmp_path / "model.npz", metadata={"note": kind, "n": 3})
    loaded = read_model_file(path)
    assert type(loaded.model) is type(model)
    assert loaded.kind == kind == kind_of(model)
    assert loaded.version == VERSION and loaded.metadata == {"note": kind, "n": 3}
    for a, b in zip(_rollout(model), _rollout(loaded.model), strict=True):
        np.testing.assert_array_equal(a, b)
    # The learned state, not only the configuration, is restored: re-configure both.
    start, goal = model.start + 0.1, model.goal - 0.1
    model.configure(start=start, goal=goal)
    loaded.model.configure(start=start, goal=goal)
    for a, b in zip(_rollout(model), _rollout(loaded.model), strict=True):
        np.testing.assert_array_equal(a, b)
    if kind == "stable-ds":
        assert loaded.model.check_stability().ok
    if MODEL_KINDS.get(kind).family == "ds":
        # The fit settings come back too, so a refit of the loaded model is the same fit.
        for setting in ("mixture_reg", "gtol", "ridge", "reg_covar"):
            assert getattr(loaded.model, setting) == getattr(model, setting)
    if MODEL_KINDS.get(kind).family == "dmp":
        model.coupling = None


@pytest.mark.parametrize("kind", list(MODEL_KINDS))
def test_files_of_the_previous_code_load_and_save_unchanged(kind: str, tmp_path: Path) -> None:
    """tests/data/models: files written by hocil 5833b55, with roll-outs recorded then.

    They load into the same roll-outs, and saving the loaded model again writes
    the same header text and the same arrays (the format is unchanged).
    """
    data = ROOT / "tests" / "data" / "models"
    loaded = read_model_file(data / f"{kind}.npz")
    assert loaded.kind == kind and loaded.metadata["written_by"] == "hocil 5833b55"
    model = loaded.model
    if model.time_invariant:
        roll = model.rollout(0.01, 4.0, tol=1e-4)
    else:
        roll = model.rollout(1e-2, 2.5)
    with np.load(data / "rollouts.npz") as recorded:
        for name in ("t", "x", "xd", "xdd"):
            if f"{kind}.{name}" in recorded.files:
                np.testing.assert_allclose(
                    getattr(roll, name), recorded[f"{kind}.{name}"], rtol=1e-12, atol=1e-12
                )
            else:
                assert getattr(roll, name) is None
    again = save_model(model, tmp_path / "again.npz", metadata=loaded.metadata)
    with np.load(data / f"{kind}.npz") as old, np.load(again) as new:
        assert old.files == new.files
        assert str(old["header"]) == str(new["header"])
        for name in old.files:
            assert old[name].dtype == new[name].dtype
            np.testing.assert_array_equal(old[name], new[name])


def test_load_model_returns_the_model_and_refuses_bad_input(fitted, tmp_path: Path) -> None:
    path = save_model(fitted["dmp"], tmp_path / "dmp.npz")
    assert kind_of(load_model(path)) == "dmp"
    unfitted = {"weights_": None}  # anything that is not a model
    with pytest.raises(TypeError, match="cannot save a dict"):
        save_model(unfitted, tmp_path / "x.npz")  # type: ignore[arg-type]
    model = fitted["enhanced-dmp"]
    model.configure(coupling=lambda x, xd: 0.0 * x)
    try:
        with pytest.raises(ModelFileError, match="cannot save the coupling term"):
            save_model(model, tmp_path / "x.npz")
    finally:
        model.coupling = None
    assert not (tmp_path / "x.npz").exists()


def test_save_is_atomic(fitted, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An interrupted save leaves the previous file intact and no temporary file."""
    path = save_model(fitted["dmp"], tmp_path / "model.npz")
    before = path.read_bytes()

    def broken(file: Any, **arrays: Any) -> None:
        file.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(ModelFileError, match=r"model\.npz: cannot write .*No space left"):
        save_model(fitted["enhanced-dmp"], path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.npz"]


def _rewrite(src: Path, dst: Path, edit_header: Any = None, edit_arrays: Any = None) -> Path:
    with np.load(src, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    header = json.loads(str(arrays.pop("header")[()]))
    if edit_header is not None:
        edit_header(header)
    if edit_arrays is not None:
        edit_arrays(arrays)
    np.savez(dst, header=np.array(json.dumps(header)), **arrays)
    return dst


def _nan_weights(arrays: dict[str, np.ndarray]) -> None:
    arrays["weights_"] = arrays["weights_"].copy()
    arrays["weights_"][1, 3] = np.nan


CORRUPTIONS = {
    "missing header key": (lambda h: h.pop("version"), None, "missing key 'version'"),
    "wrong format": (lambda h: h.update(format="other"), None, "format is 'other'"),
    "wrong version": (lambda h: h.update(version=VERSION + 1), None, "wrong version"),
    "unknown model": (lambda h: h.update(model="Spline"), None, "unknown model type 'Spline'"),
    "missing hyperparameter": (
        lambda h: h["hyperparameters"].pop("n_basis"),
        None,
        "missing key 'hyperparameters.n_basis'",
    ),
    "bad hyperparameter": (
        lambda h: h["hyperparameters"].update(width=-1.0),
        None,
        "bad hyperparameters: width must be positive",
    ),
    "missing array": (None, lambda a: a.pop("weights_"), "missing key 'weights_'"),
    "NaN": (None, _nan_weights, "array 'weights_' has 1 NaN or infinite values"),
    "wrong shape": (
        None,
        lambda a: a.update(centers_=a["centers_"][:-1]),
        r"'centers_' has shape \(19,\), expected \(20,\)",
    ),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_bad_model_files_name_the_file_and_the_problem(case: str, fitted, tmp_path: Path) -> None:
    good = save_model(fitted["enhanced-dmp"], tmp_path / "good.npz")
    edit_header, edit_arrays, message = CORRUPTIONS[case]
    bad = _rewrite(good, tmp_path / "bad.npz", edit_header, edit_arrays)
    with pytest.raises(ModelFileError, match=rf"bad\.npz: .*{message}") as info:
        load_model(bad)
    assert info.value.file == str(bad)


def test_unreadable_files(fitted, tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match=r"nothing\.npz: no such file"):
        load_model(tmp_path / "nothing.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ModelFileError, match=r"text\.npz: not a model file"):
        load_model(tmp_path / "text.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(ModelFileError, match=r"plain\.npz: missing key 'header'"):
        load_model(tmp_path / "plain.npz")
    good = save_model(fitted["gmr-ds"], tmp_path / "ds.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:-200])  # truncated: the zip directory is lost
    with pytest.raises(ModelFileError, match=r"cut\.npz: "):
        load_model(cut)
    with zipfile.ZipFile(tmp_path / "json.npz", "w") as zf:
        with zf.open("header.npy", "w") as fh:
            np.save(fh, np.array("{not json"))
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(tmp_path / "json.npz")


def test_unstable_stable_ds_file_is_refused(fitted, tmp_path: Path) -> None:
    good = save_model(fitted["stable-ds"], tmp_path / "ds.npz")

    def flip(arrays: dict[str, np.ndarray]) -> None:
        arrays["A_"] = -arrays["A_"]

    bad = _rewrite(good, tmp_path / "bad.npz", edit_arrays=flip)
    with pytest.raises(ModelFileError, match=r"bad\.npz: .*violates Eq\. \(4\.40\)"):
        load_model(bad)


def test_reproduction_errors_restore_the_configuration(fitted) -> None:
    demos = _demos()
    model = fitted["enhanced-dmp"]
    model.configure(start=np.zeros(3), goal=np.ones(3), tau=3.0)
    timed, path = reproduction_errors(model, demos)
    assert timed.shape == path.shape == (3,)
    assert np.all(path <= timed + 1e-12) and timed.max() < 0.02  # demo noise is 5 mm RMS
    np.testing.assert_array_equal(model.start, np.zeros(3))
    assert model.tau == 3.0


# ------------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def room_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One 12 s demonstration in world coordinates from the room's start EE to its goal."""
    world = load_world(EMPTY_ROOM)
    robot = ControlledRobot(world.robot)
    assert world.start.configuration is not None and world.goal.target is not None
    start = robot.ee_position(robot.initial_state(world.start.configuration))
    goal = np.asarray(world.goal.target.position)
    t = np.linspace(0.0, 12.0, 601)
    u = t / 12.0
    mj, _, _ = minimum_jerk(u)
    bump = np.outer(np.sin(np.pi * mj), [0.0, 0.0, 0.1])  # a little lift on the way
    x = start + np.outer(mj, goal - start) + bump
    path = tmp_path_factory.mktemp("demos") / "room.csv"
    save_demonstrations(path, Demonstration(t, x, columns=("x", "y", "z")))
    return path


def test_learn_writes_a_model(room_demo: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "models" / "dmp.npz"
    code = main(["learn", "enhanced-dmp", str(room_demo), "--out", str(out), "--kernels", "30"])
    assert code == EXIT_OK
    text = capsys.readouterr().out
    assert "reproduction RMS" in text and "path RMS" in text and str(out) in text
    loaded = read_model_file(out)
    assert loaded.kind == "enhanced-dmp" and loaded.model.n_basis == 30
    assert loaded.metadata["demos"] == [str(room_demo)]
    # One demonstration of 7.6 m: reproduced to 3.9 mm RMS with 30 kernels (measured).
    assert loaded.metadata["reproduction_rms_m"] < 1e-2


def test_learn_stable_ds_reports_eq_4_40(tmp_path: Path, capsys) -> None:
    demo_file = save_demonstrations(tmp_path / "d.npz", _demos(seed=2))
    out = tmp_path / "ds.npz"
    argv = ["learn", "stable-ds", str(demo_file), "--out", str(out), "--components", "2"]
    assert main([*argv, "--seed", "3"]) == EXIT_OK
    assert "Eq. (4.40) holds" in capsys.readouterr().out
    loaded = read_model_file(out)
    assert loaded.model.n_components == 2 and loaded.metadata["seed"] == 3
    assert loaded.metadata["eq_4_40_holds"] is True


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,x,y,z\n0,0,0,0\n", "needs at least 2 samples"),
        ("t,x,y,z\n0,0,0,0\n1,nan,0,0\n", "NaN"),
        ("time,x\n0,1\n1,2\n", "missing column 't'"),
        ("t,x,y\n0,1\n1,2,3\n", "ragged"),
    ],
)
def test_learn_bad_demonstrations_exit_9(content: str, message: str, tmp_path: Path, capsys):
    bad = tmp_path / "bad_demo.csv"
    bad.write_text(content)
    out = tmp_path / "m.npz"
    assert main(["learn", "dmp", str(bad), "--out", str(out)]) == EXIT_INVALID_INPUT
    err = capsys.readouterr().err
    assert "bad_demo.csv" in err and message in err and "Traceback" not in err
    assert not out.exists()


def test_learn_usage_errors(room_demo: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "m.npz")
    for argv in (
        ["learn", "dmp", "--out", out],
        ["learn", "dmp", str(room_demo), "--out", out, "--components", "3"],
        ["learn", "stable-ds", str(room_demo), "--out", out, "--kernels", "3"],
        ["learn", "dmp", str(room_demo), "--out", out, "--noise", "0.1"],
        ["learn", "dmp", str(room_demo), "--from-world", str(EMPTY_ROOM), "--out", out],
    ):
        assert main(argv) == EXIT_USAGE, argv
    assert main(["learn", "spline", str(room_demo), "--out", out]) == EXIT_USAGE


def test_run_learned_dmp_on_the_empty_room(room_demo: Path, tmp_path: Path) -> None:
    model = tmp_path / "dmp.npz"
    assert main(["learn", "enhanced-dmp", str(room_demo), "--out", str(model)]) == EXIT_OK
    out = tmp_path / "run"
    argv = ["run", str(EMPTY_ROOM), "--source", "dmp", "--model", str(model)]
    code = main([*argv, "--solver", "reference", "--rate", "250", "--no-plot", "--out", str(out)])
    assert code == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert (out / "tracking.csv").is_file()
    assert metrics["tracked"] and metrics["source"] == "dmp"
    assert metrics["ee_error_max_m"] < 2e-3  # measured 0.2 mm at 250 Hz
    assert metrics["executed_collision_free"] is True
    assert metrics["learned"]["kind"] == "enhanced-dmp"
    reference = metrics["reference"]
    assert reference["settled"] == "yes" and reference["goal_error_m"] <= 1e-3
    assert metrics["goal_reached"] is True and metrics["executed_goal_error_m"] <= 5e-3
    np.testing.assert_allclose(metrics["learned"]["goal_position"], [3.0, 2.5, 1.0])


def test_run_learned_reference_into_an_obstacle_is_kept_out_of_contact(
    room_demo: Path, tmp_path: Path, capsys
) -> None:
    """A learned reference ignores the robot's body: re-targeted to the default world it hits.

    Re-targeted to the default world, the room's demonstration runs through
    the pillar (uncoupled: 260 mm deep, measured). The world coupling keeps the
    end-effector reference 65 mm from it (safety distance 50 mm), but without
    the velocity dampers the base still drives into the pillar (exit 8). With
    them the robot stops short, collision-free, and the run says the goal was
    missed (exit 11).
    """
    argv = ["run", str(DEFAULT), "--source", "dmp", "--demos", str(room_demo)]
    argv += ["--solver", "reference", "--rate", "250", "--no-plot"]
    out = tmp_path / "undamped"
    assert main([*argv, "--no-dampers", "--out", str(out)]) == EXIT_CONTACT
    err = capsys.readouterr().err
    assert "took the robot into collision" in err and "base_link" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tracked"] and metrics["executed_collision_free"] is False
    reference = metrics["reference"]
    assert reference["world_coupling"] == "yes"
    assert reference["reference_min_clearance_m"] >= reference["safety_distance_m"] == 0.05
    out = tmp_path / "damped"
    assert main([*argv, "--out", str(out)]) == EXIT_GOAL_MISSED
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tracked"] and metrics["executed_collision_free"] is True
    assert metrics["executed_min_clearance_m"] > 0.0 and metrics["goal_reached"] is False


@pytest.mark.parametrize(("source", "learner"), [("dmp", "dmp"), ("ds", "gmr-ds")])
def test_run_fits_on_the_fly(source: str, learner: str, room_demo: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["run", str(EMPTY_ROOM), "--source", source, "--demos", str(room_demo)]
    argv += ["--learner", learner, "--duration", "0.5", "--solver", "reference"]
    # Cut at 0.5 s the reference stops short of the goal: an honest run says so (exit 11).
    assert main([*argv, "--no-plot", "--out", str(out)]) == EXIT_GOAL_MISSED
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["goal_reached"] is False
    assert metrics["reference_goal_error_m"] > metrics["goal_tolerance_m"] == 0.005
    assert metrics["learned"]["kind"] == learner
    assert metrics["learned"]["demos"] == [str(room_demo)]
    assert metrics["ee_error_max_m"] < 2e-3


def test_run_learned_source_errors(room_demo: Path, tmp_path: Path, capsys) -> None:
    dmp = tmp_path / "dmp.npz"
    assert main(["learn", "dmp", str(room_demo), "--out", str(dmp)]) == EXIT_OK
    capsys.readouterr()
    base = ["run", str(EMPTY_ROOM), "--no-plot", "--out", str(tmp_path / "o")]
    assert main([*base, "--source", "ds", "--model", str(dmp)]) == EXIT_INVALID_INPUT
    assert "dmp.npz: holds a model of kind dmp" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_text("junk")
    assert main([*base, "--source", "dmp", "--model", str(tmp_path / "junk.npz")]) == 9
    assert "junk.npz: not a model file" in capsys.readouterr().err
    for extra in (
        ["--source", "dmp"],
        ["--source", "dmp", "--demos", str(room_demo), "--model", str(dmp)],
        ["--demos", str(room_demo)],
        ["--source", "dmp", "--model", str(dmp), "--kernels", "5"],
        ["--source", "dmp", "--demos", str(room_demo), "--learner", "stable-ds"],
        ["--source", "planner", "--no-world-coupling"],
    ):
        assert main([*base, *extra]) == EXIT_USAGE, extra


def test_run_config_validates_learned_fields() -> None:
    with pytest.raises(ValueError, match="needs exactly one of demos"):
        RunConfig(source="dmp")
    with pytest.raises(ValueError, match="applies only to the learned sources"):
        RunConfig(source="planner", demos=("a.csv",))
    with pytest.raises(ValueError, match="not a ds learner"):
        RunConfig(source="ds", demos=("a.csv",), learner="dmp")
    assert RunConfig(source="dmp", demos="a.csv").demos == ("a.csv",)
