# SPDX-License-Identifier: BSD-3-Clause
"""The MeshSet doors run through the engine: filter by filter on a MeshSet gives what the chain
gives, because the viewpoint and metadata our filters leave stay with the layers they add."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import symfilter
from symfilter.plugin import ContractError, Engine
from symfilter.plugin.io import load_scan
from symfilter.plugin.meshlab import recorded_viewpoint
from symfilter.plugin.mlx import read_mlx

pymeshlab = pytest.importorskip("pymeshlab")
SAMPLES = Path(__file__).resolve().parents[2] / "samples"
BOX = SAMPLES / "scans" / "box.ply"


def test_filter_by_filter_on_a_meshset_equals_the_chain():
    chain = read_mlx(SAMPLES / "chains" / "thesis.mlx")
    expected = Engine(chain).run(load_scan(BOX)).document.by_role("object")[0]
    meshset = symfilter.MeshSet()
    meshset.load_new_mesh(str(BOX))
    for step in chain.steps:
        source = meshset.current_mesh_id()
        layers = symfilter.apply_filter(meshset, step.name, **step.args)
        meshset.set_current_mesh(source + 1)  # the object layer comes first among the outputs
    assert [len(x) for x in layers if x.role == "object"] == [len(expected)]
    done = next(x for x in layers if x.role == "object")
    assert "report" not in done.meta
    assert done.meta["symmetry_planes"] == expected.meta["symmetry_planes"] and done.meta["symmetry_planes"]


def test_a_layer_our_filter_added_keeps_the_viewpoint():
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(BOX))
    viewpoint = load_scan(BOX).viewpoint
    symfilter.apply_filter(meshset, "voxelize", voxel_size="2%", viewpoint=viewpoint)
    np.testing.assert_array_equal(recorded_viewpoint(meshset, meshset.current_mesh_id()), viewpoint)
    layers = symfilter.apply_filter(meshset, "strip-edges")  # no viewpoint given: the recorded one
    np.testing.assert_array_equal(layers[0].viewpoint, viewpoint)


def test_apply_filter_refuses_a_mesh_without_what_the_filter_requires():
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(BOX))
    with pytest.raises(ContractError, match="'make-corners' needs meta\\['planes'\\]"):
        symfilter.apply_filter(meshset, "make-corners")
    assert meshset.mesh_number() == 1
