"""The package graph: domain packages import only the core, and the core's contracts none.

``hocil_plan``, ``hocil_control`` and ``hocil_learn`` may import :mod:`hocil`'s
contract modules, never each other and never the composition root
(``hocil.pipeline``, ``hocil.scenarios``, ``hocil.plants``, ``hocil.cli``), not even lazily
inside a function or under ``TYPE_CHECKING``, and not through
``importlib.import_module("...")``. The contract modules of the core import
no domain package at all. Every import statement of every module is checked
(AST walk), so a violation anywhere fails with its file and line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOMAINS = ("hocil_plan", "hocil_control", "hocil_learn")
#: The composition root: the only modules that may wire the domains together.
COMPOSITION = ("hocil.pipeline", "hocil.scenarios", "hocil.cli", "hocil.plants")


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every module name ``path`` imports (any depth, any branch), with its line."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import")
            found.append((node.lineno, node.module or ""))
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            first = node.args[0]
            if name in ("import_module", "__import__") and isinstance(first, ast.Constant):
                found.append((node.lineno, str(first.value)))
    return found


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


@pytest.mark.parametrize("package", DOMAINS)
def test_a_domain_package_imports_no_other_domain_and_not_the_composition_root(
    package: str,
) -> None:
    violations = []
    for path in _modules(package):
        for line, name in _imports(path):
            others = [d for d in DOMAINS if d != package and _under(name, d)]
            root = [c for c in COMPOSITION if _under(name, c)]
            if others or root:
                violations.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not violations, "\n".join(violations)


def test_the_core_contracts_import_no_domain_package() -> None:
    violations = []
    for path in _modules("hocil"):
        module = _module_name(path)
        if any(_under(module, c) for c in COMPOSITION):
            continue
        for line, name in _imports(path):
            if any(_under(name, d) for d in DOMAINS) or any(_under(name, c) for c in COMPOSITION):
                violations.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not violations, "\n".join(violations)


def test_the_checker_sees_lazy_and_dynamic_imports(tmp_path: Path) -> None:
    """The AST walk must find imports inside functions, TYPE_CHECKING and import_module."""
    source = tmp_path / "m.py"
    source.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import hocil_plan.world\n"
        "def f():\n    from hocil_learn import dmp\n"
        "import importlib\nimportlib.import_module('hocil_control.tnn')\n"
    )
    names = {name for _, name in _imports(source)}
    assert {"hocil_plan.world", "hocil_learn", "hocil_control.tnn"} <= names


def test_the_domains_are_what_the_composition_root_wires() -> None:
    """The composition root does import every domain (it is where they meet)."""
    imported = {
        name.split(".")[0] for path in _modules("hocil/cli") for _, name in _imports(path)
    } | {name.split(".")[0] for _, name in _imports(ROOT / "hocil" / "pipeline.py")}
    assert set(DOMAINS) <= imported
