# SPDX-License-Identifier: BSD-3-Clause
"""The built plugin declares exactly the filters and parameters of `symfilter filters --json`."""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys

import pytest

from .conftest import ROOT, in_pymeshlab

_LINE = re.compile(r"\t(\w+) : (.+?) = (.*?)(?: \[min: ([^;]+); max: ([^\]]+)\])?$")


def catalogue() -> dict:
    done = subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "filters", "--json",
                           "--no-meshlab"], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(done.stdout)


def expected_line(p: dict) -> tuple:
    """(type, default, min, max) as pymeshlab prints a parameter of our catalogue."""
    kind, default = p["type"], p["default"]
    if kind == "bool":
        return ("bool", str(bool(default)), None, None)
    if kind == "int":
        return ("int", str(default), None, None)
    if kind == "float" and p["range"]:
        return ("float (bounded)", float(default), float(p["range"][0]), float(p["range"][1]))
    if kind == "float":
        return ("float", float(default), None, None)
    return ("str", f"'{default}'", None, None)  # lengths ("2%", "0.1") and choices (by label)


def table_differences(printed: dict[str, str], filters: list[dict]) -> list[str]:
    """What the plugin, as pymeshlab prints each filter's parameters, lacks or has differently."""
    problems = []
    if sorted(printed) != sorted(f["python_name"] for f in filters):
        problems.append(f"filters: plugin {sorted(printed)} != declared {sorted(f['python_name'] for f in filters)}")
    for f in filters:
        lines = [_LINE.match(line) for line in printed.get(f["python_name"], "").splitlines() if line.startswith("\t")]
        got = {m.group(1): m for m in lines if m}
        if list(got) != [p["name"] for p in f["params"]]:
            problems.append(f"{f['python_name']}: parameters {list(got)} != {[p['name'] for p in f['params']]}")
            continue
        for p in f["params"]:
            m, want = got[p["name"]], expected_line(p)
            values = (m.group(2), m.group(3), m.group(4), m.group(5))
            if values[0] != want[0]:
                problems.append(f"{f['python_name']}.{p['name']}: type {values[0]!r} != {want[0]!r}")
            elif isinstance(want[1], float):
                numbers = [float(v) for v in values[1:] if v is not None]
                wanted = [w for w in want[1:] if w is not None]
                if numbers != pytest.approx(wanted, rel=1e-5):
                    problems.append(f"{f['python_name']}.{p['name']}: {numbers} != {wanted}")
            elif values[1] != want[1]:
                problems.append(f"{f['python_name']}.{p['name']}: default {values[1]!r} != {want[1]!r}")
    return problems


@pytest.fixture(scope="module")
def printed(plugin_2025) -> dict[str, str]:
    code = ("from symfilter.plugin.meshlab import _printed\n"
            "from symfilter.plugin import registry\n"
            "names = [n for n in pymeshlab.filter_list() if registry.find(n) is not None "
            "and registry.find(n).python_name == n]\n"
            "out = {n: _printed(pymeshlab.print_filter_parameter_list, n) for n in names}\n")
    out = in_pymeshlab(plugin_2025, code)
    out.pop("__output__")
    return out


def test_plugin_declares_the_catalogue(printed):
    filters = catalogue()["symfilter"]
    assert len(filters) >= 10
    assert table_differences(printed, filters) == []


@pytest.mark.parametrize("change", ["default", "range", "rename", "new_filter", "type"])
def test_drift_is_caught(printed, change):
    filters = copy.deepcopy(catalogue()["symfilter"])
    target = next(f for f in filters if f["python_name"] == "mirror_complete")
    param = next(p for p in target["params"] if p["name"] == "accept_score")
    if change == "default":
        param["default"] = 2.5
    elif change == "range":
        param["range"] = [0.0, 10.0]
    elif change == "rename":
        param["name"] = "accept"
    elif change == "new_filter":
        filters.append({**target, "python_name": "mirror_complete_2"})
    else:
        param["type"] = "int"
    assert table_differences(printed, filters) != []
