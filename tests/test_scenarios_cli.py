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
