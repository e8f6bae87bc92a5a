# SPDX-License-Identifier: BSD-3-Clause
"""MeshLab chains that need the state MeshLab keeps between filters give pymeshlab's own result,
through `symfilter run` and through the Python API (issue 12)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pymeshlab = pytest.importorskip("pymeshlab")

import symfilter  # noqa: E402
from symfilter.cli import main  # noqa: E402
from symfilter.plugin.io import load_scan  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from meshlab_chains import CHAINS, layers_of, record, reference  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
CASES = [(name, kind) for name, (_, kinds) in CHAINS.items() for kind in kinds]
#: MeshLab's samplers draw from one generator per process: these run in fresh processes
FRESH_PROCESS = {"sample_then_hausdorff"}

_FRESH_REFERENCE = """
import sys, numpy as np
sys.path.insert(0, {helpers!r})
from meshlab_chains import layers_of, reference
layers = layers_of(reference({script!r}, {scan!r}))
np.savez({out!r}, **{{f"v{{i}}": v for i, (v, f) in enumerate(layers)}}, **{{f"f{{i}}": f for i, (v, f) in enumerate(layers)}})
"""

_FRESH_API = """
import sys, numpy as np, pymeshlab, symfilter
sys.path.insert(0, {helpers!r})
from meshlab_chains import layers_of
ms = pymeshlab.MeshSet()
ms.load_new_mesh({scan!r})
symfilter.run_chain_on_meshset(ms, {script!r}, keep_input=False)
layers = layers_of(ms)
np.savez({out!r}, **{{f"v{{i}}": v for i, (v, f) in enumerate(layers)}}, **{{f"f{{i}}": f for i, (v, f) in enumerate(layers)}})
"""


def _in_fresh_process(template: str, script: Path, scan: Path, out: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    code = template.format(helpers=str(Path(__file__).parent), script=str(script), scan=str(scan), out=str(out))
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    arrays = np.load(out)
    return [(arrays[f"v{i}"], arrays[f"f{i}"]) for i in range(len(arrays.files) // 2)]


@pytest.fixture
def scan_of(request):
    def scan(kind: str) -> Path:
        if kind == "points":
            return SAMPLES / "scans" / "box.ply"
        mug = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes" / "025_mug.ply"
        if not mug.exists():
            pytest.skip(f"shared mesh {mug} is absent")
        return mug
    return scan


def assert_same_layers(ours: list[tuple[np.ndarray, np.ndarray]], theirs: list[tuple[np.ndarray, np.ndarray]]):
    """Same layers in the same order: vertex and face counts equal, positions within 1e-6 of the diagonal."""
    assert [(len(v), len(f)) for v, f in ours] == [(len(v), len(f)) for v, f in theirs]
    for (our_v, our_f), (their_v, their_f) in zip(ours, theirs):
        if len(their_v):
            diagonal = float(np.linalg.norm(their_v.max(axis=0) - their_v.min(axis=0)))
            assert np.abs(our_v - their_v).max() <= 1e-6 * diagonal
        np.testing.assert_array_equal(our_f.reshape(-1, 3), their_f.reshape(-1, 3))


def _expected(name, script, scan, tmp_path):
    if name in FRESH_PROCESS:
        return _in_fresh_process(_FRESH_REFERENCE, script, scan, tmp_path / "reference.npz")
    return layers_of(reference(script, scan))


def _cli_layers(name, script, scan, out) -> tuple[list, dict]:
    arguments = ["run", str(script), str(scan), "-o", str(out), "--reproducible"]
    if name in FRESH_PROCESS:
        result = subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", *arguments], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
    else:
        result = CliRunner().invoke(main, arguments)
        assert result.exit_code == 0, result.output
    layers = []
    for path in sorted((out / scan.stem).glob("*.ply")):
        cloud = load_scan(path)
        layers.append((cloud.points, np.empty((0, 3), int) if cloud.faces is None else cloud.faces))
    return layers, json.loads((out / f"{scan.stem}.json").read_text())


@pytest.mark.parametrize("name, kind", CASES)
def test_symfilter_run_gives_pymeshlabs_result(name, kind, scan_of, tmp_path):
    scan = scan_of(kind)
    script = record(name, scan, tmp_path / f"{name}.mlx")
    expected = _expected(name, script, scan, tmp_path)
    ours, report = _cli_layers(name, script, scan, tmp_path / "out")
    assert_same_layers(ours, expected)
    assert [layer["points"] for layer in report["filters"][-1]["layers"]] == [len(v) for v, _ in expected]


@pytest.mark.parametrize("name, kind", CASES)
def test_python_api_gives_pymeshlabs_result_in_place(name, kind, scan_of, tmp_path):
    scan = scan_of(kind)
    script = record(name, scan, tmp_path / f"{name}.mlx")
    expected = _expected(name, script, scan, tmp_path)
    if name in FRESH_PROCESS:
        ours = _in_fresh_process(_FRESH_API, script, scan, tmp_path / "api.npz")
    else:
        meshset = pymeshlab.MeshSet()
        meshset.load_new_mesh(str(scan))
        symfilter.run_chain_on_meshset(meshset, script, keep_input=False)
        ours = layers_of(meshset)
    assert_same_layers(ours, expected)


def _select_positive_x(ms):
    ms.compute_selection_by_condition_per_vertex(condselect="x > 0")


def _quality_is_height(ms):
    ms.compute_scalar_by_function_per_vertex(q="z")


def _delete_low_quality(ms):
    ms.compute_selection_by_scalar_per_vertex(minq=0.0, maxq=0.5)
    ms.meshing_remove_selected_vertices()


@pytest.mark.parametrize("before, after", [(_select_positive_x, lambda ms: ms.meshing_remove_selected_vertices()),
                                           (_quality_is_height, _delete_low_quality)], ids=["selection", "quality"])
def test_selection_and_quality_survive_one_of_our_filters_in_the_middle(before, after, tmp_path):
    from xml.etree import ElementTree

    scan = SAMPLES / "scans" / "box.ply"
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(scan))
    before(ms)
    ms.save_filter_script(str(tmp_path / "before.mlx"))
    split = len(ElementTree.parse(tmp_path / "before.mlx").getroot())
    after(ms)
    meshlab_only = tmp_path / "meshlab-only.mlx"
    ms.save_filter_script(str(meshlab_only))
    root = ElementTree.parse(meshlab_only).getroot()
    root.insert(split, ElementTree.Element("filter", name="Strip Edges"))
    script = tmp_path / "mixed.mlx"
    script.write_text("<!DOCTYPE FilterScript>\n" + ElementTree.tostring(root, encoding="unicode"))
    expected = layers_of(reference(meshlab_only, scan))
    ours, report = _cli_layers("mixed", script, scan, tmp_path / "out")
    assert [entry["filter"] for entry in report["filters"]][split] == "strip-edges"
    assert 0 < len(ours[0][0]) < 12464
    assert_same_layers(ours, expected)
    assert "edge" in load_scan(next((tmp_path / "out" / "box").glob("*.ply"))).attrs
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(scan))
    symfilter.run_chain_on_meshset(meshset, script, keep_input=False)
    assert_same_layers(layers_of(meshset), expected)
    assert meshset.current_mesh().vertex_custom_scalar_attribute_array("edge").any()


def test_a_mesh_id_names_an_auxiliary_layer_of_ours(tmp_path):
    """Make Corners' aux layer is MeshSet mesh 1: Hausdorff Distance can sample it."""
    corners = (SAMPLES / "chains" / "corners.mlx").read_text().split("<filter name=\"Mirror Complete\">")[0]
    script = tmp_path / "corners-hausdorff.mlx"
    script.write_text(corners + '<filter name="Hausdorff Distance"><Param name="SampledMesh" type="RichMesh" value="1"/>'
                      '<Param name="TargetMesh" type="RichMesh" value="0"/><Param name="SaveSample" type="RichBool" '
                      'value="true"/><Param name="SampleVert" type="RichBool" value="true"/>'
                      '<Param name="SampleNum" type="RichInt" value="1000"/></filter></FilterScript>\n')
    scan = SAMPLES / "scans" / "box.ply"
    _, report = _cli_layers("corners-hausdorff", script, scan, tmp_path / "out")
    layers = report["filters"][-1]["layers"]
    assert [layer["name"] for layer in layers[:2]] == ["box", "box-corners"]
    corner_count = layers[1]["points"]
    assert 0 < corner_count and [layer["points"] for layer in layers[2:]] == [corner_count, corner_count]
