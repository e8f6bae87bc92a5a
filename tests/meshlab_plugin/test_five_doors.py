# SPDX-License-Identifier: BSD-3-Clause
"""samples/scans/box.ply with samples/chains/symfilter.mlx: the same 3 planes through every door."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from .conftest import ROOT, in_pymeshlab, meshlabserver

BOX = ROOT / "samples" / "scans" / "box.ply"
CHAIN = ROOT / "samples" / "chains" / "symfilter.mlx"


def planes_of(accepted: list[dict]) -> np.ndarray:
    """(k, 4) plane coefficients, sorted, each with a positive largest normal component."""
    rows = []
    for p in accepted:
        row = np.array([*p["normal"], p["d"]])
        rows.append(row * np.sign(row[np.argmax(np.abs(row[:3]))]))
    return np.array(sorted(rows, key=lambda r: tuple(np.round(r, 3))))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> np.ndarray:
    out = tmp_path_factory.mktemp("run")
    subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "run", str(CHAIN), str(BOX),
                    "-o", str(out)], check=True, capture_output=True, cwd=ROOT)
    report = json.loads((out / "box.json").read_text())
    return planes_of([p for f in report["filters"] for e in f["explain"] for p in e.get("accepted", [])])


def test_symfilter_run_accepts_3(reference):
    assert len(reference) == 3


def test_meshlabserver(plugin_2020, reference, tmp_path):
    done = meshlabserver("-i", str(BOX), "-o", str(tmp_path / "out.ply"), "-m", "vn", "-s", str(CHAIN), cwd=tmp_path)
    found = set(re.findall(r"symfilter symmetry-complete: box: accepted planes (\[.*\])", done.stdout + done.stderr))
    assert len(found) == 1, done.stdout[-2000:]
    found = list(found)
    np.testing.assert_allclose(planes_of(json.loads(found[0])), reference, atol=1e-5)


@pytest.mark.parametrize("door", ["plugin", "run_chain_on_meshset", "apply_filter"])
def test_pymeshlab_doors(plugin_2025, reference, door):
    """pymeshlab with the plugin, and symfilter's own MeshSet doors (api/__init__.py)."""
    code = {
        "plugin": f"ms.set_verbosity(True)\nms.load_new_mesh({str(BOX)!r})\n"
                  f"ms.load_filter_script({str(CHAIN)!r})\nms.apply_filter_script()\n",
        # symfilter.MeshSet keeps the viewpoint of the file it loads (a plain pymeshlab MeshSet
        # cannot: pass viewpoint= there)
        "run_chain_on_meshset": "import symfilter\nms = symfilter.MeshSet()\n" f"ms.load_new_mesh({str(BOX)!r})\n"
                                f"entries = symfilter.run_chain_on_meshset(ms, {str(CHAIN)!r})\n"
                                "out['accepted'] = [p for f in entries for e in f['explain'] for p in e.get('accepted', [])]\n",
        "apply_filter": "import symfilter\nms = symfilter.MeshSet()\n" f"ms.load_new_mesh({str(BOX)!r})\n"
                        "from symfilter.plugin.mlx import read_mlx\n"
                        f"step = read_mlx({str(CHAIN)!r}).steps[0]\n"
                        "layers = symfilter.apply_filter(ms, step.name, **step.args)\n"
                        "out['accepted'] = [p for c in layers for p in c.meta.get('symmetry_planes', [])]\n",
    }[door]
    got = in_pymeshlab(plugin_2025, code)
    if door == "plugin":  # MeshLab's log, which pymeshlab prints with set_verbosity(True)
        found = re.findall(r"LOG: \d+ symfilter symmetry-complete: box: accepted planes (\[.*\])", got["__output__"])
        assert len(found) == 1, got["__output__"][-2000:]
        got["accepted"] = json.loads(found[0])
    assert len(got["accepted"]) == 3
    np.testing.assert_allclose(planes_of(got["accepted"]), reference, atol=1e-5)
