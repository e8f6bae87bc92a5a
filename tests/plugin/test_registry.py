# SPDX-License-Identifier: BSD-3-Clause
"""Lookup by any of a filter's names; third-party filters through the entry-point group."""

import sys
import textwrap
from importlib.metadata import EntryPoint

import pytest

from symfilter.plugin import registry


def test_lookup_by_name_python_name_and_label():
    spec = registry.get("mirror-complete")
    assert registry.get("mirror_complete") is spec and registry.get("Mirror Complete") is spec
    with pytest.raises(registry.UnknownFilter, match="unknown filter 'mirror'"):
        registry.get("mirror")


def test_third_party_filter_registers_through_entry_points(tmp_path, monkeypatch):
    (tmp_path / "thirdparty_flip.py").write_text(textwrap.dedent('''
        from typing import Annotated
        from symfilter.plugin import Cloud, Param, register

        @register(category="Third party")
        def flip_x(cloud: Cloud, *, times: Annotated[int, Param("How often.", range=(1, 3))] = 1) -> Cloud:
            """Mirror the cloud in x."""
            return cloud.replace(points=cloud.points * [(-1) ** times, 1, 1])
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    point = EntryPoint("flip-x", "thirdparty_flip", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [point] if group == registry.ENTRY_POINT_GROUP else [])
    monkeypatch.setattr(registry, "_loaded", False)
    try:
        spec = registry.get("flip-x")
        assert spec.category == "Third party" and spec.params[0].range == (1, 3)
    finally:
        registry._SPECS.pop("flip-x", None)
        sys.modules.pop("thirdparty_flip", None)


def test_a_broken_plugin_warns_and_does_not_break_the_tool(monkeypatch, capsys):
    point = EntryPoint("broken", "no_such_module_anywhere", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [point])
    monkeypatch.setattr(registry, "_loaded", False)
    assert registry.find("voxelize") is not None
    assert "plug-in 'broken'" in capsys.readouterr().err
