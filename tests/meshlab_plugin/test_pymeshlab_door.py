# SPDX-License-Identifier: BSD-3-Clause
"""pymeshlab with the plugin: ms.apply_filter for each filter, and .mlx chains through pymeshlab's
own load_filter_script + apply_filter_script, give what `symfilter run` gives."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from symfilter.plugin import ContractError, registry
from symfilter.plugin.io import load_scan

from .conftest import ROOT, assert_same_points, chain_steps, engine, in_pymeshlab, layers_code

BOX = ROOT / "samples" / "scans" / "box.ply"
TABLE = ROOT / "samples" / "scenes" / "tabletop.ply"
CHAINS = ROOT / "samples" / "chains"


def scan_for(name: str):
    return TABLE if name == "separate" else BOX


@pytest.fixture(scope="module")
def applied(plugin_2025) -> dict:
    """Every filter with its defaults, each on a fresh MeshSet; layers or the error message."""
    code = ("from symfilter.plugin import registry\n"
            f"scans = {{s.python_name: ({str(TABLE)!r} if s.python_name == 'separate' else {str(BOX)!r}) "
            "for s in registry.specs()}\n"
            "for name, scan in scans.items():\n"
            "    ms.clear(); ms.load_new_mesh(scan)\n"
            "    try:\n"
            "        ms.apply_filter(name)\n"
            "    except pymeshlab.PyMeshLabException as error:\n"
            "        out[name] = {'error': str(error)}; continue\n"
            "    " + layers_code().replace("out['layers']", "layers") +
            "    out[name] = {'layers': layers}\n")
    return in_pymeshlab(plugin_2025, code)


@pytest.mark.parametrize("spec", registry.specs(), ids=lambda s: s.python_name)
def test_apply_filter_equals_the_engine(applied, spec):
    got = applied[spec.python_name]
    if spec.contract.requires:  # on a bare scan both doors refuse it, with the same line
        with pytest.raises(ContractError) as refused:
            engine(scan_for(spec.python_name), [spec.bind()])
        assert f"symfilter: {refused.value}" in got.get("error", ""), got
        return
    assert "error" not in got, got.get("error")
    want = engine(scan_for(spec.python_name), [spec.bind()]).layers
    assert [layer["label"] for layer in got["layers"]] == [layer.name for layer in want]
    for layer, expected in zip(got["layers"], want):
        assert_same_points(layer["points"], expected.points, rel=1e-9)  # MeshLab 2025.07 holds doubles
    current = [layer for layer in got["layers"] if layer["current"]]
    objects = [layer for layer in want if layer.role != "aux"]
    assert len(current) == 1 and len(current[0]["points"]) == len(objects[-1])


@pytest.mark.parametrize("chain", ["symfilter.mlx", "thesis.mlx", "mixed-meshlab.mlx"])
def test_mlx_through_pymeshlab_apply_filter_script(plugin_2025, tmp_path, chain):
    out = tmp_path / "out"
    subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "run", str(CHAINS / chain),
                    str(BOX), "-o", str(out)], check=True, capture_output=True, cwd=ROOT)
    code = (f"ms.load_new_mesh({str(BOX)!r})\nms.load_filter_script({str(CHAINS / chain)!r})\n"
            "ms.apply_filter_script()\n" + layers_code())
    got = in_pymeshlab(plugin_2025, code)["layers"]
    current = next(layer for layer in got if layer["current"])
    result = load_scan(out / "box.ply")
    assert_same_points(current["points"], result.points, rel=1e-9)
    # synthesized points: a per-vertex attribute, and the vertex quality MeshLab can colour by
    synthesized = result.attrs["synthesized"]  # symfilter run writes 0 where no filter synthesized
    if chain == "mixed-meshlab.mlx":
        assert current["synthesized"] is None and current["quality"] is None and not synthesized.any()
    else:
        assert synthesized.sum() > 0
        assert current["synthesized"] == synthesized.tolist()
        assert current["quality"] == synthesized.tolist()
    # the accepted planes: symfilter run's mirrors layer and the plugin's are the same points
    mirrors = sorted((out / "box").glob("*-mirrors.ply"))
    plugin_mirrors = [layer for layer in got if layer["label"].endswith("-mirrors")]
    assert len(plugin_mirrors) == len(mirrors)
    for layer, path in zip(plugin_mirrors, mirrors):
        assert_same_points(layer["points"], load_scan(path).points, rel=1e-9)


def test_viewpoint_travels(applied):
    """The box scan's viewpoint reaches the filter: without it, 'visibility' scores differently."""
    with_view = applied["symmetry_complete"]["layers"]
    blind = engine(BOX, []).layers[0].replace(viewpoint=None)
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.script import run_chain

    without, _ = run_chain(Document([blind]), [registry.get("symmetry-complete").bind()])
    assert len(with_view[0]["points"]) == len(engine(BOX, [registry.get("symmetry-complete").bind()]).layers[0])
    assert len(with_view[0]["points"]) != len(without.layers[0])


def test_errors_become_meshlab_exceptions(plugin_2025):
    code = (f"ms.load_new_mesh({str(BOX)!r})\n"
            "for name, params in [('voxelize', {'voxel_size': 'abc'}),"
            " ('voxelize', {'voxel_size': '200%'})]:\n"
            "    try:\n"
            "        ms.apply_filter(name, **params)\n"
            "        out[name + str(params)] = None\n"
            "    except pymeshlab.PyMeshLabException as error:\n"
            "        out[name + str(params)] = str(error)\n"
            "out['meshes'] = ms.mesh_number()\n")
    got = in_pymeshlab(plugin_2025, code)
    got.pop("__output__")
    assert got.pop("meshes") == 1
    messages = list(got.values())
    assert "Voxelize: symfilter: voxelize: not a length: 'abc'" in messages[0]
    assert "'voxel_size' must be in (0%, 100%] of the bbox diagonal: 200%" in messages[1]
