"""Print the package import graph and the longest functions of hocil.

Reproduces the architecture figures of the closing notes (issue 11)::

    python tools/architecture_report.py            # this checkout
    python tools/architecture_report.py --top 20   # more functions

The graph has an edge ``a -> b`` when any module of package ``a`` imports
package ``b`` anywhere (also inside functions); ``tests/test_architecture.py``
is the check that fails on a forbidden edge, this only reports.
"""

from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

PACKAGES = ("hocil", "hocil_plan", "hocil_control", "hocil_learn")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--top", type=int, default=10, help="how many long functions to list")
    args = parser.parse_args()
    edges: dict[str, set[str]] = defaultdict(set)
    lengths: list[tuple[int, str]] = []
    for package in PACKAGES:
        for path in sorted((args.root / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                names: list[str] = []
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names = [node.module]
                for name in names:
                    top = name.split(".")[0]
                    if top in PACKAGES and top != package:
                        edges[package].add(top)
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    where = f"{path.relative_to(args.root)}:{node.lineno} {node.name}"
                    lengths.append((n, where))
    print("package import graph:")
    for package in PACKAGES:
        print(f"  {package} -> {', '.join(sorted(edges[package])) or '(nothing)'}")
    print(f"{args.top} longest functions (lines):")
    for n, where in sorted(lengths, reverse=True)[: args.top]:
        print(f"  {n:4d}  {where}")
    print(f"{len(lengths)} functions; reproduce with: python tools/architecture_report.py")


if __name__ == "__main__":
    main()
