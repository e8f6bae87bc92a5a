# SPDX-License-Identifier: BSD-3-Clause
"""The pymeshlab-facing API: our filters on a MeshSet, as methods, and whole chains."""

from pathlib import Path

import numpy as np
import pytest

import symfilter

pymeshlab = pytest.importorskip("pymeshlab")
SAMPLES = Path(__file__).resolve().parents[2] / "samples"


def test_apply_filter_adds_its_outputs_as_layers():
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(SAMPLES / "scans" / "box.ply"))
    before = meshset.current_mesh().vertex_number()
    layers = symfilter.apply_filter(meshset, "voxelize", voxel_size="5%")
    assert meshset.mesh_number() == 2 and meshset.current_mesh().vertex_number() == len(layers[0]) < before
    symfilter.apply_filter(meshset, "add-noise", noise=0.01, keep_input=False)
    assert meshset.mesh_number() == 2


def test_meshset_methods_and_chain_carry_the_synthesized_attribute():
    meshset = symfilter.MeshSet()
    meshset.load_new_mesh(str(SAMPLES / "scans" / "box.ply"))
    assert "mirror_complete" in dir(meshset)
    entries = meshset.run_chain(str(SAMPLES / "chains" / "thesis.mlx"))
    assert [e["filter"] for e in entries][-1] == "mirror-complete"
    labels = [meshset.mesh(i).label() for i in range(meshset.mesh_number())]
    assert labels[0] == "box.ply" and "box-mirrors" in labels and "box-corners" in labels
    completed = meshset.mesh(labels.index("box"))
    synthesized = completed.vertex_custom_scalar_attribute_array("synthesized")
    assert 0 < np.sum(synthesized) < len(synthesized)
    with pytest.raises(AttributeError):
        meshset.no_such_filter  # noqa: B018


def test_the_meshset_doors_carry_the_viewpoint_and_agree_with_symfilter_run(tmp_path):
    """Issue 9: the MeshSet path once judged box.ply from the origin (0 planes here, 4 before) while
    `symfilter run` read the viewpoint from the PLY header (3 planes)."""
    import json
    from pathlib import Path

    import numpy as np
    import pymeshlab
    from click.testing import CliRunner

    import symfilter
    from symfilter.cli import main

    root = Path(__file__).resolve().parents[2]
    scan, chain = root / "samples" / "scans" / "box.ply", root / "samples" / "chains" / "symfilter.mlx"
    assert CliRunner().invoke(main, ["run", str(chain), str(scan), "-o", str(tmp_path)]).exit_code == 0
    report = json.loads((tmp_path / "box.json").read_text())
    planes = [len(x["accepted"]) for e in report["filters"] for x in e["explain"]]
    ours = symfilter.MeshSet()
    ours.load_new_mesh(str(scan))
    layers = symfilter.apply_filter(ours, "symmetry-complete")
    assert [len(layers[0].meta["symmetry_planes"])] == planes == [3]
    assert len(layers[0]) == report["points_out"]
    plain = pymeshlab.MeshSet()
    plain.load_new_mesh(str(scan))
    entries = symfilter.run_chain_on_meshset(plain, str(chain), viewpoint=symfilter.load(scan).viewpoint)
    assert [len(x["accepted"]) for e in entries for x in e["explain"]] == planes
    first = symfilter.load(tmp_path / "box.ply").points
    np.testing.assert_allclose(layers[0].points, first, atol=1e-6 * np.ptp(first, axis=0).max())
