"""The distribution ships every package of the source tree (a plain ``pip install .``)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_with_an_init_is_listed_in_pyproject() -> None:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in [ROOT / "hocil", *ROOT.glob("hocil_*")]
        for init in top.rglob("__init__.py")
    }
    assert found == listed, f"not in pyproject: {found - listed}; not in the tree: {listed - found}"
