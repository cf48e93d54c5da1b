"""``hocil run`` on scenario files: dispatch, field errors and refused options.

The scenarios' own runs are tested in their modules' test files; these cover
the registry and the command line without running a simulation.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hocil.cli import EXIT_INVALID_WORLD, EXIT_USAGE, main
from hocil.errors import WorldFileError
from hocil.scenarios import SCENARIOS, is_scenario_file, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_FILES = sorted((ROOT / "worlds" / "scenarios").glob("*.yaml"))


def test_every_bundled_scenario_file_loads_and_every_type_has_one() -> None:
    assert SCENARIO_FILES
    types = set()
    for path in SCENARIO_FILES:
        assert is_scenario_file(path)
        types.add(load_scenario(path).type)
    assert types == set(SCENARIOS.names())
    assert not is_scenario_file(ROOT / "worlds" / "default.yaml")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("scenario:\n  type: nope\n", "scenario.type"),
        ("scenario: 3\n", "scenario"),
        ("scenario:\n  dt: 0.001\n", "scenario.type"),
        ("scenario:\n  type: ramis\n  dt: -1\n", "scenario.dt"),
        ("scenario:\n  type: op_swab\n  no_such_key: 1\n", "scenario.no_such_key"),
        ("scenario:\n  type: fuzzy_smc\n  duration: zero\n", "scenario.duration"),
        ("scenario:\n  type: ramis\nextra: 1\n", "extra"),
    ],
)
def test_bad_fields_are_named(tmp_path: Path, text: str, field: str, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(WorldFileError) as info:
        load_scenario(path)
    assert info.value.field == field
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == EXIT_INVALID_WORLD
    assert field in capsys.readouterr().err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_planning_options_are_refused_for_a_scenario_file(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = ROOT / "worlds" / "scenarios" / "op_swab.yaml"
    assert main(["run", str(path), "--solver", "reference", "--out", str(tmp_path)]) == EXIT_USAGE
    assert "--solver does not apply to a scenario file" in capsys.readouterr().err


# ----------------------------------------------- malformed files and bounded numbers (issue 13)
def _scenario(kind: str, body: str) -> str:
    lines = "".join(f"  {line}\n" for line in body.splitlines())
    return f"scenario:\n  type: {kind}\n{lines}"


OFFSET, TRAJ, DIST = "scenario.initial_joint_offset", "scenario.trajectory", "scenario.disturbance"
_MANY = "[" + ", ".join(["{radius: 0.01, on_path: 0.5}"] * 101) + "]"
_BOUNDED = [
    ("ramis", "dt: 1.0e-9", "scenario.dt", "must be in [1e-06, 1]"),
    ("ramis", "dt: .nan", "scenario.dt", "finite"),
    ("ramis", "move_time: 1.0e+5", "scenario.move_time", "must be at most"),
    ("ramis", "dt: 1.0e-5\nmove_time: 100", "scenario.dt", "periods"),
    ("ramis", "beta: 1.0e+7", "scenario.beta", "must be at most"),
    ("ramis", "rcm: [1000, 0, 0]", "scenario.rcm[0]", "must be in [-10, 10]"),
    ("ramis", "depth: 5", "scenario.depth", "must be at most"),
    ("ramis", "initial_joint_offset: [7, 0, 0, 0, 0, 0, 0]", f"{OFFSET}[0]", "in"),
    ("ramis", "sinusoid: []", "scenario.sinusoid", "expected a mapping"),
    ("ramis", "weights: 5", "scenario.weights", "expected a mapping"),
    ("ramis", "weights: {h2: 1.0e+10}", "scenario.weights.h2", "must be at most"),
    ("ramis", "collision_every: 100000000", "scenario.collision_every", "<= 10000000"),
    ("ramis", "task: 3", "scenario.task", "expected a non-empty string"),
    ("ramis", "vprnn: {dt: 1.0e-9}", "scenario.vprnn.dt", "must be in"),
    ("ramis", "dt: 0.01\nvprnn: {dt: 1.0e-7}", "scenario.vprnn.dt", "steps per control period"),
    ("ramis", "vprnn: {max_steps: 1.5}", "scenario.vprnn.max_steps", "expected an integer"),
    ("ramis", "tnn: {steps_per_period: 100000}", "scenario.tnn.steps_per_period", "<= 10000"),
    ("ramis", "vprnn: [1]", "scenario.vprnn", "expected a mapping"),
    ("op_swab", "initial_pressure: 500", "scenario.initial_pressure", "must be in [5, 120]"),
    ("op_swab", "hold_start: 1.0e+5", "scenario.hold_start", "must be at most"),
    ("op_swab", "phantom: 3", "scenario.phantom", "expected a mapping"),
    ("op_swab", "phantom: {occ_point: [0.5, 0.1, 1.0e+6]}", "scenario.phantom.occ_point[2]", "in"),
    ("op_swab", "mu: 1.0e+7", "scenario.mu", "must be at most"),
    ("op_swab", "k1: .inf", "scenario.k1", "finite"),
    ("op_swab", "segment_durations: [1.0e+5, 1]", "scenario.segment_durations[0]", "at most"),
    ("op_swab", "collision_check_every: 0", "scenario.collision_check_every", ">= 1"),
    ("op_swab", "dt: 1.0e-6", "scenario.dt", "periods"),
    ("op_swab", "network_time: 2", "scenario.network_time", "must be in"),
    ("op_swab", "vpznn: {dt: 1.0e-7}", "scenario.vpznn.dt", "steps per control period"),
    ("fuzzy_smc", "timestep: 1.0e-7", "scenario.timestep", "must be in"),
    ("fuzzy_smc", "duration: 2000", "scenario.timestep", "periods"),
    ("fuzzy_smc", "trajectory: []", "scenario.trajectory", "expected a mapping"),
    ("fuzzy_smc", "trajectory: {coupling: 3}", f"{TRAJ}.coupling", "expected a"),
    ("fuzzy_smc", "trajectory: {n_basis: 100000}", "scenario.trajectory.n_basis", "<= 500"),
    ("fuzzy_smc", "trajectory: {demo_count: 1000}", "scenario.trajectory.demo_count", "<= 100"),
    ("fuzzy_smc", "trajectory: {seed: -1}", "scenario.trajectory.seed", ">= 0"),
    ("fuzzy_smc", "trajectory: {tau: 1.0e+5}", "scenario.trajectory.tau", "must be at most"),
    ("fuzzy_smc", f"trajectory: {{obstacles: {_MANY}}}", f"{TRAJ}.obstacles", "at most 100"),
    ("fuzzy_smc", f"trajectory: {{demo: {'x' * 300}.csv}}", f"{TRAJ}.demo", "cannot read"),
    ("fuzzy_smc", "disturbance: {amplitude: [1.0e+7, 0, 0]}", f"{DIST}.amplitude[0]", "1e+07"),
    ("fuzzy_smc", "plant: {payload_mass: 1.0e+5}", "scenario.plant.payload_mass", "at most"),
    ("fuzzy_smc", f"fuzzy: {{rate_centres: {list(range(25))}}}", "scenario.fuzzy.rate_centres", ""),
    ("fuzzy_smc", "posture: 5", "scenario.posture", "expected a mapping"),
    ("fuzzy_smc", "acceptance: []", "scenario.acceptance", "expected a mapping"),
    ("fuzzy_smc", "initial_joints: [10, 0, 0, 0, 0, 0, 0]", "scenario.initial_joints[0]", "in"),
    ("fuzzy_smc", "smc: {alpha: 1.0e+12}", "scenario.smc.alpha", "must be at most"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "body", "field", "words"),
    [pytest.param(*case, id=f"{case[0]}-{case[2]}-{i}") for i, case in enumerate(_BOUNDED)],
)
def test_out_of_range_and_mistyped_fields_are_named(
    tmp_path: Path, kind: str, body: str, field: str, words: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(_scenario(kind, body))
    with pytest.raises(WorldFileError) as info:
        load_scenario(path)
    err = info.value
    assert err.file == str(path) and err.field == field, str(err)
    assert words in str(err) and str(path) in str(err) and field in str(err)
    assert "np.float64" not in str(err)


@pytest.mark.parametrize("kind", ["ramis", "op_swab", "fuzzy_smc"])
def test_null_optional_sections_are_absent(tmp_path: Path, kind: str) -> None:
    sections = {
        "ramis": ["sinusoid", "angle", "weights", "vprnn"],
        "op_swab": ["phantom", "vpznn", "network_time"],
        "fuzzy_smc": ["trajectory", "disturbance", "posture", "acceptance", "smc"],
    }[kind]
    path = tmp_path / "nulls.yaml"
    path.write_text(_scenario(kind, "\n".join(f"{key}: null" for key in sections)))
    assert load_scenario(path).type == kind


_BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n"
    for p, c in zip("abcdefgh", "bcdefghi", strict=True)
)


@pytest.mark.parametrize(
    ("content", "field", "words"),
    [
        (b"scenario:\n  type: ramis\n  name: caf\xe9\n", "", "not UTF-8"),
        (b"scenario:\x00\n", "", "binary"),
        (b"", "", "empty"),
        (b"scenario:\n  type: ramis\n  dt: 0.001\n  dt: 0.002\n", "", "given twice"),
        (b"scenario: [unclosed\n", "", "not valid YAML"),
        (_BOMB.encode() + b"scenario: {type: ramis}\n", "", "alias bomb"),
        ("name: " + "n" * 300 + "\nscenario: {type: ramis}\n", "name", "at most 200"),
    ],
)
def test_unreadable_scenario_files_are_world_file_errors(
    tmp_path: Path, content: bytes | str, field: str, words: str
) -> None:
    path = tmp_path / "bad.yaml"
    if isinstance(content, str):
        path.write_text(content)
    else:
        path.write_bytes(content)
    assert is_scenario_file(path) == (field == "name")  # malformed: loaded as a world instead
    with pytest.raises(WorldFileError) as info:
        load_scenario(path)
    assert info.value.file == str(path) and info.value.field == field
    assert words in str(info.value)
    assert is_scenario_file(tmp_path) is False  # a directory: no crash
