# SPDX-License-Identifier: BSD-3-Clause
"""MeshLab built-ins on the several layers `separate` makes: each object layer runs a per-layer
built-in as its own MeshSet would (a copy or a sample, then Delete Current Mesh, gives every object
back), a built-in that works on every visible layer runs once (Flatten, Screened Poisson of the
visible layers), a merge keeps every layer's attributes, and an in-place chain leaves the layer it
ran on current."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pymeshlab = pytest.importorskip("pymeshlab")

import symfilter  # noqa: E402
from symfilter.cli import main  # noqa: E402
from symfilter.plugin.io import load_scan  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
SCENE = SAMPLES / "scenes" / "tabletop.ply"
SEPARATE = '<filter name="Separate"><Param name="split" type="RichEnum" value="1" enum_cardinality="2"/></filter>'
COMPLETE = '<filter name="Symmetry Complete"/>'
DUPLICATE = '<filter name="Duplicate Current layer"/>'
DELETE = '<filter name="Delete Current Mesh"/>'
SAMPLE = ('<filter name="Poisson-disk Sampling"><Param name="SampleNum" type="RichInt" value="500"/>'
          '<Param name="Subsample" type="RichBool" value="true"/></filter>')


def _flatten(delete_layers: bool) -> str:
    return (f'<filter name="Flatten Visible Layers"><Param name="MergeVisible" type="RichBool" value="true"/>'
            f'<Param name="DeleteLayer" type="RichBool" value="{str(delete_layers).lower()}"/>'
            '<Param name="MergeVertices" type="RichBool" value="true"/>'
            '<Param name="AlsoUnreferenced" type="RichBool" value="true"/></filter>')


def _run(tmp_path: Path, name: str, *filters: str) -> tuple[dict, object]:
    chain = tmp_path / f"{name}.mlx"
    chain.write_text("<!DOCTYPE FilterScript>\n<FilterScript>\n" + "\n".join(filters) + "\n</FilterScript>\n")
    out = tmp_path / name
    result = CliRunner().invoke(main, ["run", str(chain), str(SCENE), "-o", str(out), "--reproducible"])
    assert result.exit_code == 0, result.output
    return json.loads((out / "tabletop.json").read_text()), load_scan(out / "tabletop.ply")


@pytest.mark.parametrize("made", [DUPLICATE, SAMPLE])
def test_a_layer_made_then_deleted_gives_every_object_back(tmp_path, made):
    """Before: only object-00 came back (17,495 of 25,278 points), the other objects' layers left as aux."""
    _, plain = _run(tmp_path, "plain", SEPARATE)
    report, result = _run(tmp_path, "made", SEPARATE, made, DELETE)
    assert len(result) == len(plain)
    assert np.unique(result.attrs["object"]).tolist() == np.unique(plain.attrs["object"]).tolist() == [-1, 0, 1, 2]
    _, completed = _run(tmp_path, "completed", SEPARATE, made, DELETE, COMPLETE)
    _, completed_plain = _run(tmp_path, "completed_plain", SEPARATE, COMPLETE)
    assert len(completed) == len(completed_plain)


def test_deleting_each_object_leaves_the_table_alone(tmp_path):
    """Delete Current Mesh after separate deletes the objects; the table is not renamed into one and
    completed (before: 'object-00' was the table, then mirrored)."""
    report, result = _run(tmp_path, "deleted", SEPARATE, DELETE, COMPLETE)
    assert np.unique(result.attrs["object"]).tolist() == [-1]
    completion, = [step for step in report["filters"] if step["filter"] == "symmetry-complete"]
    assert completion["explain"] == []  # no layer was left to complete


def test_flatten_runs_once_and_keeps_every_layers_attributes(tmp_path):
    _, completed = _run(tmp_path, "completed", SEPARATE, COMPLETE)
    _, flat = _run(tmp_path, "flat", SEPARATE, COMPLETE, _flatten(True))
    # every point of every layer, the mirror planes' quads too, with its object and synthesized flag
    # (pymeshlab's merge drops custom attributes; before, all took object-00's: object 0 everywhere)
    assert len(flat) >= len(completed)
    assert np.unique(flat.attrs["object"]).tolist() == [-1, 0, 1, 2]
    assert int(flat.attrs["synthesized"].astype(bool).sum()) == int(completed.attrs["synthesized"].astype(bool).sum())
    # keeping the layers, one merged layer is made, not one per object layer (88,818 points before)
    report, kept = _run(tmp_path, "kept", SEPARATE, _flatten(False))
    assert len(kept) == report["points_in"]


def test_a_reconstruction_of_all_visible_layers_is_made_once(tmp_path):
    poisson = ('<filter name="Surface Reconstruction: Screened Poisson"><Param name="visibleLayer" type="RichBool" '
               'value="true"/><Param name="depth" type="RichInt" value="6"/></filter>')
    _, result = _run(tmp_path, "poisson", SEPARATE, poisson)
    # what pymeshlab makes of the same four layers (three objects and the table) in one call
    _run(tmp_path, "separated", SEPARATE)
    meshset = pymeshlab.MeshSet()
    for path in sorted((tmp_path / "separated" / "tabletop").glob("*.ply")):
        meshset.load_new_mesh(str(path))
    meshset.generate_surface_reconstruction_screened_poisson(visiblelayer=True, depth=6)
    # one reconstruction, the table in it, is the result (before: three, 28,042 points)
    assert len(result) == meshset.current_mesh().vertex_number()


def test_an_in_place_chain_leaves_the_layer_it_ran_on_current():
    """run_chain_on_meshset(keep_input=False) on the second of three meshes, a chain ending with one of
    our filters: the second stays current, as apply_filter_script leaves it (before: the last)."""
    meshset = symfilter.MeshSet()
    for name in ("box", "cylinder", "house"):
        meshset.load_new_mesh(str(SAMPLES / "scans" / f"{name}.ply"))
    meshset.set_current_mesh(1)
    symfilter.run_chain_on_meshset(meshset, SAMPLES / "chains" / "symfilter.mlx", keep_input=False)
    assert meshset.current_mesh_id() == 1 and meshset.current_mesh().label() == "cylinder"
    assert meshset.current_mesh().vertex_number() > 12101  # completed in place


def _hausdorff(sampled: int, target: int) -> str:
    return (f'<filter name="Hausdorff Distance"><Param name="SampledMesh" type="RichMesh" value="{sampled}"/>'
            f'<Param name="TargetMesh" type="RichMesh" value="{target}"/><Param name="SaveSample" type="RichBool" '
            'value="true"/><Param name="SampleNum" type="RichInt" value="300"/></filter>')


def test_a_builtin_naming_its_meshes_runs_once(tmp_path):
    """Hausdorff Distance between meshes 0 and 1 after separate: one pair of sample layers, as
    pymeshlab makes (before: one pair per object layer, six)."""
    _run(tmp_path, "hausdorff", SEPARATE, _hausdorff(0, 1))
    layers = sorted(p.name for p in (tmp_path / "hausdorff" / "tabletop").glob("*.ply"))
    assert sum("Hausdorff" in name for name in layers) == 2, layers


@pytest.mark.parametrize("made", [DUPLICATE, SAMPLE])
def test_an_object_completed_in_a_layer_made_from_it_comes_back_when_that_is_deleted(tmp_path, made):
    """Separate, Poisson-disk (or Duplicate), Symmetry Complete, Delete Current Mesh: every object's
    own layer comes back (before: only the table was left)."""
    _, plain = _run(tmp_path, "plain", SEPARATE)
    _, result = _run(tmp_path, "made", SEPARATE, made, COMPLETE, DELETE)
    assert len(result) == len(plain)
    assert np.unique(result.attrs["object"]).tolist() == [-1, 0, 1, 2]


def test_a_table_with_nothing_on_it_still_turns_with_all_its_layers(tmp_path):
    table = load_scan(SCENE)
    alone = table.select(table.attrs["object"] < 0)
    from symfilter.plugin.io import save_ply

    save_ply(alone, tmp_path / "table.ply")
    chain = tmp_path / "turn.mlx"
    chain.write_text("<!DOCTYPE FilterScript>\n<FilterScript>\n" + SEPARATE + (
        '<filter name="Transform: Rotate"><Param name="rotAxis" type="RichEnum" value="2" enum_cardinality="4"/>'
        '<Param name="angle" type="RichDynamicFloat" value="90" min="-360" max="360"/>'
        '<Param name="ToAll" type="RichBool" value="true"/></filter>') + "\n</FilterScript>\n")
    result = CliRunner().invoke(main, ["run", str(chain), str(tmp_path / "table.ply"), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    turned = load_scan(tmp_path / "out" / "table.ply")
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(turned.points, alone.points @ quarter.T, atol=1e-9)  # before: not turned at all
    np.testing.assert_allclose(turned.viewpoint, quarter @ alone.viewpoint, atol=1e-9)


def test_an_in_place_chain_names_the_meshsets_own_meshes(tmp_path):
    """keep_input=False on a MeshSet of three scans: a chain comparing meshes 1 and 2 is checked against
    the MeshSet's ids, not one scan's (before: 'names mesh 1, but the chain has mesh id(s) 0 here')."""
    chain = tmp_path / "compare.mlx"
    chain.write_text("<!DOCTYPE FilterScript>\n<FilterScript>\n" + _hausdorff(1, 2) + "\n</FilterScript>\n")
    ours, theirs = symfilter.MeshSet(), pymeshlab.MeshSet()
    for meshset in (ours, theirs):
        for name in ("box", "cylinder", "house"):
            meshset.load_new_mesh(str(SAMPLES / "scans" / f"{name}.ply"))
        meshset.set_current_mesh(1)
    symfilter.run_chain_on_meshset(ours, chain, keep_input=False)
    theirs.load_filter_script(str(chain))
    theirs.apply_filter_script()
    assert ours.mesh_number() == theirs.mesh_number() == 5
    assert ours.current_mesh_id() == theirs.current_mesh_id()
