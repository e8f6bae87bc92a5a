# SPDX-License-Identifier: BSD-3-Clause
"""`check` follows the MeshSet ids a chain will have: the layer table is measured again here,
and mesh-id parameters that name no mesh are refused before any scan is read (issue 12)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

pymeshlab = pytest.importorskip("pymeshlab")

from symfilter.cli import main  # noqa: E402
from symfilter.plugin.meshlab import LayerModel, MeshLabStep, layer_effects, python_to_gui  # noqa: E402


def _ids(meshset) -> tuple[list[int], int]:
    ids, candidate = [], 0
    while len(ids) < meshset.mesh_number():
        if meshset.mesh_id_exists(candidate):
            ids.append(candidate)
        candidate += 1
    return ids, meshset.current_mesh_id()


def _predicted(python_name: str, start_meshes: int = 1, current: int | None = None, **kwargs):
    model = LayerModel()
    model.ids, model.next_id = list(range(start_meshes)), start_meshes
    model.current = start_meshes - 1 if current is None else current
    model.check(MeshLabStep(python_name, python_name, (), kwargs))
    return model.ids, model.current


MEASURABLE = sorted(name for name, effect in layer_effects().items()
                    if effect.get("adds", 0) != "unknown" and name not in ("delete_current_mesh", "get_hausdorff_distance"))


def _sphere_with_selection():
    meshset = pymeshlab.MeshSet()
    meshset.create_sphere(subdiv=2)
    meshset.compute_selection_by_condition_per_vertex(condselect="x > 0")
    meshset.compute_selection_by_condition_per_face(condselect="fi < 20")
    return meshset


#: smaller work for the slow ones (none of these parameters changes the layer count)
QUICKER = {"generate_sampling_volumetric": {"samplevolnum": 500, "samplesurfradius": pymeshlab.PercentageValue(2),
                                            "poissonradius": pymeshlab.PercentageValue(10)},
           "generate_marching_cubes_rimls": {"resolution": 20}, "generate_marching_cubes_apss": {"resolution": 20},
           "generate_surface_reconstruction_screened_poisson": {"depth": 5, "threads": 1}}


@pytest.mark.parametrize("python_name", MEASURABLE)
def test_layer_table_matches_what_pymeshlab_does(python_name):
    meshset = _sphere_with_selection()
    meshset.apply_filter(python_name, **QUICKER.get(python_name, {}))
    assert _ids(meshset) == _predicted(python_name, **QUICKER.get(python_name, {}))


@pytest.mark.parametrize("python_name, kwargs", [
    ("generate_sampling_poisson_disk", {"samplenum": 50, "savemontecarlo": True}),
    ("generate_by_merging_visible_meshes", {"deletelayer": False}),
    ("generate_by_merging_visible_meshes", {}),
    ("get_hausdorff_distance", {"sampledmesh": 0, "targetmesh": 1, "savesample": True}),
    ("delete_current_mesh", {}),
])
def test_parameters_that_change_the_layer_count_are_modelled(python_name, kwargs):
    meshset = pymeshlab.MeshSet()
    for _ in range(3):
        meshset.create_sphere(subdiv=1)
    meshset.set_current_mesh(1)
    meshset.apply_filter(python_name, **kwargs)
    assert _ids(meshset) == _predicted(python_name, start_meshes=3, current=1, **kwargs)


def test_every_layer_creating_builtin_is_in_the_table():
    creators = {name for name in pymeshlab.filter_list() if name.startswith(("create_", "generate_"))}
    assert creators <= set(layer_effects())
    assert set(layer_effects()) <= set(pymeshlab.filter_list())


def _chain(tmp_path, body: str):
    path = tmp_path / "chain.mlx"
    path.write_text(f"<!DOCTYPE FilterScript>\n<FilterScript>{body}</FilterScript>\n")
    return path


SAMPLE = ('<filter name="Poisson-disk Sampling"><Param name="SampleNum" type="RichInt" value="200"/>'
          '<Param name="SaveMontecarlo" type="RichBool" value="{montecarlo}"/></filter>')
HAUSDORFF = ('<filter name="Hausdorff Distance"><Param name="SampledMesh" type="RichMesh" value="{sampled}"/>'
             '<Param name="TargetMesh" type="RichMesh" value="0"/></filter>')


@pytest.mark.parametrize("montecarlo, sampled, ok", [("false", 1, True), ("false", 2, False), ("true", 2, True),
                                                     ("false", 0, True)])
def test_check_refuses_a_mesh_id_the_chain_will_not_have(tmp_path, montecarlo, sampled, ok):
    chain = _chain(tmp_path, SAMPLE.format(montecarlo=montecarlo) + HAUSDORFF.format(sampled=sampled))
    result = CliRunner().invoke(main, ["check", str(chain)])
    if ok:
        assert result.exit_code == 0, result.output
        return
    assert result.exit_code == 2 and result.stdout == ""
    line, = result.stderr.strip().splitlines()
    assert line == (f"symfilter: error: {chain}: filter #2 'Hausdorff Distance': parameter 'SampledMesh' names "
                    "mesh 2, but the chain has mesh id(s) 0, 1 here")


def test_check_refuses_deleting_the_only_layer(tmp_path):
    chain = _chain(tmp_path, '<filter name="Delete Current Mesh"/>')
    result = CliRunner().invoke(main, ["check", str(chain)])
    assert result.exit_code == 2
    assert "filter #1 'Delete Current Mesh': deletes the only layer" in result.stderr


def test_a_mesh_id_unknown_until_run_time_fails_that_scan_in_one_line(tmp_path):
    """After one of our filters the ids are known only at run time: the scan fails, no segfault."""
    chain = _chain(tmp_path, '<filter name="Strip Edges"/>' + HAUSDORFF.format(sampled=4))
    assert CliRunner().invoke(main, ["check", str(chain)]).exit_code == 0
    scan = Path(__file__).resolve().parents[2] / "samples" / "scans" / "box.ply"
    result = subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "run", str(chain),
                             str(scan), "-o", str(tmp_path / "out")], capture_output=True, text=True)
    assert result.returncode == 1, result.stderr
    assert ("error: Hausdorff Distance on layer 'box': SampledMesh names mesh 4, which does not exist "
            "(layers: 0 'box')") in result.stderr


def test_a_builtin_that_empties_the_layer_fails_the_scan_in_one_line(tmp_path):
    chain = _chain(tmp_path, '<filter name="Conditional Vertex Selection"><Param name="condSelect" '
                             'type="RichString" value="x &gt; -1e9"/></filter><filter name="Delete Selected Vertices"/>')
    scan = Path(__file__).resolve().parents[2] / "samples" / "scans" / "box.ply"
    result = CliRunner().invoke(main, ["run", str(chain), str(scan), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert f"{scan}: error: Delete Selected Vertices on layer 'box': the layer is left empty" in result.output
