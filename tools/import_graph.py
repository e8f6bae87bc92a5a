# SPDX-License-Identifier: BSD-3-Clause
"""Print the package-level import graph of symfilter and whether it has a cycle (exit 1 if it does).

    python tools/import_graph.py

Every import counts, also one inside a function (a lazy import is still a dependency) and
``importlib.import_module("literal")``. Folders are mapped to packages as setup.cfg maps them.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: package -> folder, as setup.cfg's package_dir (plus the benchmark package)
PACKAGES = {"symfilter": "api", "symfilter.plugin": "plugin", "symfilter.filters": "filters",
            "symfilter.cli": "cli", "symfilter.measure": "measure", "benchmarks": "benchmarks"}


def _modules(package: str, folder: Path):
    for path in sorted(folder.rglob("*.py")):
        parts = list(path.relative_to(folder).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        yield ".".join([package, *parts]), is_package, path


def _imported(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute names of what a module imports (relative imports resolved)."""
    names = set()
    here = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = here[: len(here) - node.level + 1] if node.level else []
            target = ".".join([*base, node.module] if node.module else base)
            names.add(target)
            names.update(f"{target}.{alias.name}" for alias in node.names)
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            names.add(node.args[0].value)
    return names


def _package_of(name: str, packages) -> str | None:
    matches = [p for p in packages if name == p or name.startswith(p + ".")]
    return max(matches, key=len) if matches else None


def edges(root: Path = ROOT, packages: dict[str, str] = PACKAGES) -> set[tuple[str, str]]:
    """``(importer, imported)`` package pairs over every module of every package."""
    found = set()
    for package, folder in packages.items():
        if not (root / folder).is_dir():
            continue
        for module, is_package, path in _modules(package, root / folder):
            tree = ast.parse(path.read_text(), str(path))
            for name in _imported(tree, module, is_package):
                target = _package_of(name, packages)
                if target is not None and target != package:
                    found.add((package, target))
    return found


def find_cycle(pairs: set[tuple[str, str]]) -> list[str] | None:
    """One cycle of the directed graph as [a, b, ..., a], or None."""
    graph: dict[str, list[str]] = {}
    for a, b in sorted(pairs):
        graph.setdefault(a, []).append(b)
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in graph.get(node, []):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def main() -> int:
    pairs = edges()
    folder = {p: f"{f}/" for p, f in PACKAGES.items()}
    for a, b in sorted(pairs):
        print(f"{a} ({folder[a]}) -> {b} ({folder[b]})")
    cycle = find_cycle(pairs)
    if cycle:
        print("cycle: " + " -> ".join(cycle))
        return 1
    print("no cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
