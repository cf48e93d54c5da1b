"""The one validating path of user files (hocil/fields.py, hocil/meshes.py) on world files.

Each malformed class of issue 13 is fed to :func:`load_world` and must give a
:class:`WorldFileError` naming the file, the field (or line) and the value in
plain numbers. The ranges of ``worlds/README.md`` are checked both ways: the
limit itself loads, a value just beyond it is refused.
"""

from __future__ import annotations

import codecs
import gzip
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hocil.errors import WorldFileError
from hocil.fields import MAX_DEPTH, MAX_INT_DIGITS, read_text
from hocil.meshes import load_mesh
from hocil.world import (
    DIMENSION_RANGE,
    MAX_COORDINATE,
    PLANNER_RANGES,
    TIMING_RANGES,
    load_world,
)

WORLDS = Path(__file__).resolve().parents[1] / "worlds"

SMALL = """\
name: small
robot: mobile_iiwa
bounds: {x: [-3.0, 3.0], y: [-3.0, 3.0]}
obstacles:
  - {name: crate, type: box, size: [0.5, 0.6, 0.7], position: [1.5, 0.0, 0.35]}
start: {joints: {base_x: -2.0}}
goal: {joints: {base_x: 2.0}}
planner: {time_limit: 1.0, seed: 3}
"""


def small() -> dict[str, Any]:
    return yaml.safe_load(SMALL)


def refused(path: Path) -> WorldFileError:
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    err = info.value
    assert err.file == str(path) and str(path) in str(err)
    assert "np.float" not in str(err) and "np.int" not in str(err)
    return err


def dump(tmp_path: Path, data: Any, name: str = "w.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ------------------------------------------------------------------ text
@pytest.mark.parametrize(
    ("case", "data", "reason"),
    [
        ("png", b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "PNG"),
        ("elf", b"\x7fELF\x02\x01\x01" + b"\x00" * 50, "ELF"),
        ("gzip", gzip.compress(SMALL.encode()), "gzip"),
        ("utf16", codecs.BOM_UTF16_LE + SMALL.encode("utf-16-le"), "UTF-16"),
        ("latin1", SMALL.replace("small", "caf\xe9").encode("latin-1"), "byte 0xe9"),
        ("nul", SMALL.encode() + b"\x00", "NUL"),
        ("random", np.random.default_rng(7).bytes(4000), "not"),
        ("empty", b"", "empty"),
        ("blank", b"  \n\n", "empty"),
    ],
    ids=lambda v: v if isinstance(v, str) and v.isidentifier() else "",
)
def test_text_that_is_not_utf8_yaml_is_refused(
    tmp_path: Path, case: str, data: bytes, reason: str
) -> None:
    path = tmp_path / f"{case}.yaml"
    path.write_bytes(data)
    err = refused(path)
    assert reason in err.reason


def test_utf8_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.yaml"
    path.write_bytes(codecs.BOM_UTF8 + SMALL.encode())
    assert load_world(path).name == "small"


def test_latin1_error_gives_offset_and_line(tmp_path: Path) -> None:
    path = tmp_path / "l1.yaml"
    path.write_bytes(SMALL.replace("small", "caf\xe9").encode("latin-1"))
    assert "line 1" in refused(path).reason


def test_directory_is_not_a_world(tmp_path: Path) -> None:
    assert "directory" in refused(tmp_path).reason


def test_overlong_path_component(tmp_path: Path) -> None:
    path = tmp_path / ("x" * 300) / "w.yaml"
    err = refused(path)
    assert "read" in err.reason or "not found" in err.reason


# ------------------------------------------------------------------ YAML
def test_deep_list_nesting_is_refused_with_its_line(tmp_path: Path) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text(SMALL + "description: " + "[" * 500 + "]" * 500 + "\n")
    err = refused(path)
    assert f"at most {MAX_DEPTH}" in err.reason and "line 9" in err.reason


def test_deep_mapping_nesting_is_refused(tmp_path: Path) -> None:
    text = "".join(f"{'  ' * i}k{i}:\n" for i in range(2000)) + "  " * 2000 + "v: 1\n"
    path = tmp_path / "deepmap.yaml"
    path.write_text(text)
    assert "nested" in refused(path).reason


def test_alias_bomb_is_refused_before_it_is_built(tmp_path: Path) -> None:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    assert "alias bomb" in refused(path).reason


@pytest.mark.parametrize("digits", [320, 5000])
def test_huge_integer_literal_is_refused(tmp_path: Path, digits: int) -> None:
    path = tmp_path / "int.yaml"
    path.write_text(SMALL.replace("time_limit: 1.0", "time_limit: " + "9" * digits))
    err = refused(path)
    assert f"{digits} digits" in err.reason and f"at most {MAX_INT_DIGITS}" in err.reason


def test_duplicate_keys_are_refused_with_both_lines(tmp_path: Path) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text(SMALL + "planner: {time_limit: 2.0}\n")
    err = refused(path)
    assert "'planner' is given twice" in err.reason
    assert "line 9" in err.reason and "line 8" in err.reason


def test_invalid_yaml_gives_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(SMALL.replace("[-3.0, 3.0], y", "[-3.0, 3.0, y"))
    assert re.search(r"line \d+, column \d+", refused(path).reason)


def test_read_text_refuses_files_over_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import hocil.fields as fields

    path = tmp_path / "w.yaml"
    path.write_text(SMALL)
    monkeypatch.setattr(fields, "MAX_TEXT_BYTES", 100)
    with pytest.raises(WorldFileError, match="read up to 100"):
        read_text(path)


# ------------------------------------------------------------- structure
@pytest.mark.parametrize("section", ["planner", "time_parameterization", "configurations"])
@pytest.mark.parametrize("value", [[], 0, "", False, "fast"])
def test_wrongly_typed_optional_section_is_an_error(
    tmp_path: Path, section: str, value: Any
) -> None:
    world = small()
    world[section] = value
    err = refused(dump(tmp_path, world))
    assert err.field == section and "expected a mapping" in err.reason


@pytest.mark.parametrize("section", ["planner", "time_parameterization", "configurations"])
def test_null_optional_section_means_the_defaults(tmp_path: Path, section: str) -> None:
    world = small()
    world[section] = None
    load_world(dump(tmp_path, world))


def test_numpy_values_never_leak_into_messages(tmp_path: Path) -> None:
    world = small()
    world["bounds"]["x"] = [5.0, 1.0]
    err = refused(dump(tmp_path, world))
    assert err.field == "bounds.x" and "[5.0, 1.0]" in err.reason


# ---------------------------------------------------------------- ranges
def _numeric_fields() -> list[tuple[str, str, float, float, bool]]:
    cases = [
        ("planner", k, lo, hi, k in ("seed", "max_iterations"))
        for k, (lo, hi) in PLANNER_RANGES.items()
    ]
    cases += [
        ("time_parameterization", k, lo, hi, k == "gridpoints")
        for k, (lo, hi) in TIMING_RANGES.items()
    ]
    return cases


@pytest.mark.parametrize(
    ("section", "key", "low", "high", "integer"),
    _numeric_fields(),
    ids=[f"{s}.{k}" for s, k, *_ in _numeric_fields()],
)
def test_every_setting_range_is_enforced_at_its_limits(
    tmp_path: Path, section: str, key: str, low: float, high: float, integer: bool
) -> None:
    def world_with(value: Any) -> Path:
        world = small()
        world.setdefault(section, {})[key] = value
        return dump(tmp_path, world)

    for ok in (low, high):  # the limits themselves load
        load_world(world_with(int(ok) if integer else float(ok)))
    beyond = (
        [int(high) + 1] if integer else [high * 1.01 + 1e-12, 1e308, float("nan"), float("inf")]
    )
    beyond += [int(low) - 1] if integer else [low - abs(low) * 0.01 - 1e-12, -1e308]
    for bad in beyond:
        err = refused(world_with(bad))
        assert err.field == f"{section}.{key}", (bad, err)


def test_readme_states_every_range() -> None:
    readme = (WORLDS / "README.md").read_text()
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r"^\| `([a-z_.]+)` \| \[([^\]]+)\]", readme, flags=re.MULTILINE)
    }
    for section, key, low, high, integer in _numeric_fields():
        stated = f"{int(low)}, {int(high)}" if integer else f"{low:g}, {high:g}"
        assert rows.get(f"{section}.{key}") == stated, f"{section}.{key}"
    assert f"[-{MAX_COORDINATE:g}, {MAX_COORDINATE:g}]" in readme
    assert f"[{DIMENSION_RANGE[0]:g}, {DIMENSION_RANGE[1]:g}]" in readme


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("obstacles", 0, "position", 0), 1e308),
        (("obstacles", 0, "position", 2), -2e4),
        (("obstacles", 0, "size", 0), 1e-300),
        (("obstacles", 0, "size", 1), 1e5),
        (("bounds", "x", 0), -1e308),
        (("goal",), {"ee_position": [1e308, 0.0, 1.0]}),
        (("start", "joints", "base_x"), 1e308),
    ],
)
def test_geometry_out_of_range_is_refused(
    tmp_path: Path, path: tuple[Any, ...], value: Any
) -> None:
    world = small()
    target = world
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    err = refused(dump(tmp_path, world))
    assert "must be in" in err.reason or "outside" in err.reason, err


# ---------------------------------------------------------------- meshes
def _binary_stl(triangles: np.ndarray) -> bytes:
    data = b"\x00" * 80 + struct.pack("<I", len(triangles))
    for tri in triangles:
        data += struct.pack("<12fH", 0, 0, 0, *np.asarray(tri, dtype=float).ravel(), 0)
    return data


MESHES: list[tuple[str, bytes | None, str]] = [
    ("empty.stl", b"", "empty"),
    ("text.stl", b"just some words\n", "no triangles"),
    ("zero.stl", b"solid x\nendsolid x\n", "no triangles"),
    ("zero_binary.stl", _binary_stl(np.zeros((0, 3, 3))), "no triangles"),
    ("garbage.stl", np.random.default_rng(3).bytes(5000), "mesh"),
    ("nofaces.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "not finite"),
    ("inf.stl", _binary_stl(np.array([[[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]]])), "not finite"),
    ("index.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "index"),
    ("zero_index.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 0 1 2\nf 2 3 4\n", "index 0"),
    ("flat.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "degenerate"),
    ("far.obj", b"v 0 0 0\nv 1e9 0 0\nv 0 1 0\nf 1 2 3\n", "at most"),
    ("folder.stl", None, "directory"),
]


@pytest.mark.parametrize(("name", "data", "reason"), MESHES, ids=[m[0] for m in MESHES])
def test_corrupt_mesh_is_a_world_file_error(
    tmp_path: Path, name: str, data: bytes | None, reason: str
) -> None:
    mesh = tmp_path / name
    if data is None:
        mesh.mkdir()
    else:
        mesh.write_bytes(data)
    world = small()
    world["obstacles"] = [{"name": "m", "type": "mesh", "file": name, "position": [2.0, 2.0, 0.0]}]
    err = refused(dump(tmp_path, world))
    assert err.field == "obstacles[0].file"
    assert reason in err.reason, err.reason


def test_mesh_scale_that_makes_it_huge_is_refused(tmp_path: Path) -> None:
    world = small()
    world["obstacles"] = [
        {
            "name": "mug",
            "type": "mesh",
            "file": str(WORLDS / "meshes" / "mug.stl"),
            "scale": 1e6,
            "position": [2.0, 2.0, 0.0],
        }
    ]
    err = refused(dump(tmp_path, world))
    assert err.field == "obstacles[0].file" and "scaled vertices" in err.reason


@pytest.mark.parametrize("name", ["mug.stl", "ball.obj"])
def test_bundled_meshes_load_as_trimesh_does(name: str) -> None:
    import trimesh

    mesh = load_mesh(WORLDS / "meshes" / name)
    reference: Any = trimesh.load(str(WORLDS / "meshes" / name), force="mesh")
    np.testing.assert_array_equal(mesh.vertices, reference.vertices)
    np.testing.assert_array_equal(mesh.faces, reference.faces)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("a: &x [*x]\n", "recursive"),
        ("a: &x {b: *x}\n", "recursive"),
        ("a: 2001-13-45\n", "as timestamp"),
        ("a: !!float abc\n", "as float"),
        ("a: !!int 1.5\n", "as int"),
        ("a: !!timestamp x\n", "as timestamp"),
        ("a: !!python/object:os.system x\n", "constructor"),
        ("? [a]\n: 1\n", "plain value"),
    ],
)
def test_crafted_yaml_is_a_clean_error(tmp_path: Path, text: str, reason: str) -> None:
    path = tmp_path / "crafted.yaml"
    path.write_text(SMALL + text)
    assert reason in refused(path).reason


def test_yaml12_exponent_floats_are_numbers(tmp_path: Path) -> None:
    """``1e-3`` is a number to a user (YAML 1.2), though YAML 1.1 reads it as text."""
    path = tmp_path / "exp.yaml"
    path.write_text(SMALL.replace("time_limit: 1.0", "time_limit: 5e-1"))
    assert load_world(path).planner.time_limit == 0.5
