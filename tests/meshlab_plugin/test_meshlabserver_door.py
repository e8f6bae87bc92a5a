# SPDX-License-Identifier: BSD-3-Clause
"""Debian's MeshLab 2020.09 with the plugin: meshlabserver runs our chains, alone and mixed with
MeshLab built-ins, and gives what `symfilter run` gives (float32 coordinates)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from symfilter.plugin import registry
from symfilter.plugin.io import load_scan
from symfilter.plugin.mlx import chain_of, write_mlx

from .conftest import ROOT, assert_same_points, meshlabserver

BOX = ROOT / "samples" / "scans" / "box.ply"
CHAINS = ROOT / "samples" / "chains"


#: ours between MeshLab built-ins that both MeshLab versions declare alike (2020.09's "Compute
#: normals for point sets" takes other parameters than 2025.07's, so mixed-meshlab.mlx is for
#: pymeshlab); meshlabserver 2020.09 aborts on a filter whose parameters are not all given, which
#: write_mlx always writes
MIXED = write_mlx(chain_of("Remove Duplicate Vertices", registry.get("voxelize").bind(voxel_size="2%"),
                           registry.get("add-noise").bind(noise="0.2%", seed=1), "Remove Duplicate Vertices",
                           "symmetry-complete").steps)


def symfilter_run(chain, out):
    subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "run", str(chain), str(BOX),
                    "-o", str(out)], check=True, capture_output=True, cwd=ROOT)
    return load_scan(out / "box.ply"), json.loads((out / "box.json").read_text())


def accepted(report: dict) -> list:
    return [e["accepted"] for f in report["filters"] for e in f.get("explain", []) if "accepted" in e]


@pytest.mark.parametrize("chain", ["symfilter.mlx", "mixed", "thesis.mlx"])
def test_meshlabserver_equals_symfilter_run(plugin_2020, tmp_path, chain):
    if chain == "mixed":
        path = tmp_path / "mixed.mlx"
        path.write_text(MIXED)
    else:
        path = CHAINS / chain
    result = meshlabserver("-i", str(BOX), "-o", str(tmp_path / "out.ply"), "-m", "vn", "-s", str(path), cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    expected, report = symfilter_run(path, tmp_path / "run")
    got = load_scan(tmp_path / "out.ply")
    assert_same_points(got.points, expected.points, rel=1e-6)  # MeshLab 2020.09 stores float32
    planes = [json.loads(m) for m in re.findall(r"accepted planes (\[.*\])", result.stdout)]
    assert len(planes) == len(accepted(report))
    for mine, theirs in zip(planes, accepted(report)):
        flat = lambda planes: [x for p in planes for x in [*p["normal"], p["d"]]]  # noqa: E731
        assert flat(mine) == pytest.approx(flat(theirs), abs=1e-5)


def test_mixed_chain_really_mixes():
    names = re.findall(r'<filter name="([^"]+)"', MIXED)
    ours = [n for n in names if registry.find(n) is not None]
    assert ours and len(ours) < len(names)


def test_failing_filter_says_why(plugin_2020, tmp_path):
    chain = tmp_path / "bad.mlx"
    chain.write_text('<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Voxelize">\n'
                     '  <Param name="voxel_size" type="RichString" value="abc"/>\n </filter>\n</FilterScript>\n')
    result = meshlabserver("-i", str(BOX), "-o", str(tmp_path / "out.ply"), "-s", str(chain), cwd=tmp_path)
    assert result.returncode != 0
    assert "Voxelize: symfilter: voxelize: not a length: 'abc'" in result.stdout + result.stderr


def test_filter_list_from_meshlabserver(plugin_2020, tmp_path):
    """`meshlabserver -d` lists every filter of ours with its parameters, in order."""
    meshlabserver("-d", str(tmp_path / "dump.txt"), cwd=tmp_path)
    dump = (tmp_path / "dump.txt").read_text(errors="replace")
    for spec in registry.specs():
        section = re.search(rf"\\section f\d+ {re.escape(spec.label)} \n(.*?)</TABLE>", dump, re.S)
        assert section, spec.label
        rows = re.findall(r"<TR><TD> \\c (\w+)  </TD> <TD> (\w+)", section.group(1))
        assert [name for _, name in rows] == [p.name for p in spec.params], spec.label
        kinds = {"bool": "Bool", "int": "Int", "str": "String"}
        for (kind, _), p in zip(rows, spec.params):
            want = "Enum" if p.choices else ("DynamicFloat" if p.range else "Float") if p.type is float \
                else kinds.get(p.type.__name__, "String")
            assert kind == want, (spec.label, p.name)
