# SPDX-License-Identifier: BSD-3-Clause
"""The package-level import graph has no cycle: filters import plugin, plugin never imports filters
(the registry finds our filters through the ``symfilter.filters`` entry point, as third-party ones)."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GRAPH = runpy.run_path(str(ROOT / "tools" / "import_graph.py"))


def test_the_import_graph_has_no_cycle():
    edges = GRAPH["edges"]()
    assert ("symfilter.filters", "symfilter.plugin") in edges and ("symfilter.cli", "symfilter.plugin") in edges
    assert not any(a == "symfilter.plugin" for a, _ in edges), sorted(edges)
    assert GRAPH["find_cycle"](edges) is None


def test_the_script_prints_the_edges_and_no_cycle():
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "import_graph.py")], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.splitlines()[-1] == "no cycle"
    assert "symfilter.filters (filters/) -> symfilter.plugin (plugin/)" in done.stdout


def test_a_lazy_import_back_is_a_cycle(tmp_path):
    """The circle issue 10 removed: the registry importing the filters inside a function."""
    (tmp_path / "plugin").mkdir()
    (tmp_path / "filters").mkdir()
    (tmp_path / "plugin" / "registry.py").write_text(
        "import importlib\n\ndef _load():\n    importlib.import_module('symfilter.filters')\n")
    (tmp_path / "filters" / "__init__.py").write_text("from symfilter.plugin import register\n")
    packages = {"symfilter.plugin": "plugin", "symfilter.filters": "filters"}
    edges = GRAPH["edges"](tmp_path, packages)
    assert edges == {("symfilter.plugin", "symfilter.filters"), ("symfilter.filters", "symfilter.plugin")}
    assert GRAPH["find_cycle"](edges) == ["symfilter.filters", "symfilter.plugin", "symfilter.filters"]
    (tmp_path / "plugin" / "registry.py").write_text("def _load():\n    from ..filters import x  # noqa\n")
    (tmp_path / "plugin" / "__init__.py").write_text("")
    assert ("symfilter.plugin", "symfilter.filters") in GRAPH["edges"](tmp_path, packages)


def test_the_registry_finds_our_filters_through_the_entry_point():
    from importlib.metadata import entry_points

    from symfilter.plugin import registry

    points = {p.name: p.value for p in entry_points(group=registry.ENTRY_POINT_GROUP)}
    assert points.get(registry.BUILTIN) == "symfilter.filters"


def test_an_install_without_the_entry_point_says_how_to_fix_it(monkeypatch):
    import pytest

    from symfilter.plugin import registry

    monkeypatch.setattr(registry, "entry_points", lambda group: [])
    monkeypatch.setattr(registry, "_SPECS", {})
    monkeypatch.setattr(registry, "_loaded", False)
    with pytest.raises(RuntimeError, match="pip install -e"):
        registry.specs()
