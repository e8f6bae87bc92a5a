# SPDX-License-Identifier: BSD-3-Clause
"""One table of our per-vertex attributes (plugin/cloud.py ATTRIBUTES), used by the readers, the
merging of layers, the result PLY and the MeshSet bridge."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin import ATTRIBUTES, Cloud, Document
from symfilter.plugin.engine import result_cloud
from symfilter.plugin.io import load_scan, save_ply

SAMPLES = Path(__file__).resolve().parents[2] / "samples"


def test_the_table_names_every_attribute_our_filters_write():
    assert {"object", "synthesized", "plane", "edge", "mirror", "pixel", "selected", "quality"} <= set(ATTRIBUTES)
    assert all(a.meaning and np.dtype(a.dtype) for a in ATTRIBUTES.values())


@pytest.mark.parametrize("name", sorted(ATTRIBUTES))
def test_the_ply_reader_gives_the_tables_dtype(tmp_path, name):
    wrong = np.float32 if np.dtype(ATTRIBUTES[name].dtype).kind in "iu" else np.int32
    cloud = Cloud(np.eye(3), attrs={name: np.array([1, 0, 1], dtype=wrong)})
    save_ply(cloud, tmp_path / "x.ply")
    read = load_scan(tmp_path / "x.ply").attrs[name]
    assert read.dtype == np.dtype(ATTRIBUTES[name].dtype)
    np.testing.assert_array_equal(read, [1, 0, 1])


@pytest.mark.parametrize("name", sorted(ATTRIBUTES))
def test_concat_and_attr_fill_with_the_tables_default(name):
    a = Cloud(np.zeros((2, 3)), attrs={name: ATTRIBUTES[name].array([1, 1])})
    b = Cloud(np.ones((3, 3)))
    merged = Cloud.concat([a, b]).attrs[name]
    np.testing.assert_array_equal(merged[2:], ATTRIBUTES[name].default)
    assert b.attr(name).dtype == np.dtype(ATTRIBUTES[name].dtype)


def test_the_result_marks_support_and_unlabelled_objects():
    obj = Cloud(np.zeros((2, 3)), attrs={"synthesized": np.array([0, 1], np.uint8)})
    support = Cloud(np.ones((3, 3)), role="support")
    result = result_cloud(Document([obj, support]))
    assert result.attrs["object"].tolist() == [0, 0, -1, -1, -1]
    assert result.attrs["synthesized"].tolist() == [0, 1, 0, 0, 0]
    assert {k: v.dtype for k, v in result.attrs.items()} == {"object": np.int32, "synthesized": np.uint8}


def test_the_meshset_bridge_reads_back_every_custom_attribute():
    pytest.importorskip("pymeshlab")
    import pymeshlab

    from symfilter.plugin.meshlab import SCALAR_ATTRS, MeshLabSession, add_layer

    assert set(SCALAR_ATTRS) == {a.name for a in ATTRIBUTES.values() if a.meshlab == "custom"}
    attrs = {name: ATTRIBUTES[name].array([1, 0, 1]) for name in SCALAR_ATTRS}
    meshset = pymeshlab.MeshSet()
    add_layer(meshset, Cloud(np.eye(3), attrs=attrs))
    back = MeshLabSession.adopt(meshset).cloud(meshset.current_mesh_id())
    assert {k: (v.dtype, v.tolist()) for k, v in back.attrs.items()} == \
        {k: (v.dtype, v.tolist()) for k, v in attrs.items()}
