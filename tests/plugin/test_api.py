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
