# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from symfilter.filters import voxelize
from symfilter.plugin import Cloud, ParamError, rel


def _grid_cloud() -> Cloud:
    rng = np.random.default_rng(3)
    points = rng.random((5000, 3)) * 2.0
    normals = np.tile([0.0, 0.0, 1.0], (5000, 1))
    synthesized = (rng.random(5000) < 0.5).astype(np.uint8)
    return Cloud(points, normals=normals, attrs={"synthesized": synthesized, "object": np.full(5000, 3, np.int32)})


def test_one_centroid_per_occupied_voxel():
    cloud = _grid_cloud()
    out = voxelize(cloud, voxel_size=0.5)
    cells = np.floor((cloud.points - cloud.points.min(axis=0)) / 0.5).astype(int)
    assert len(out) == len(np.unique(cells, axis=0)) == 64
    assert np.allclose(np.linalg.norm(out.normals, axis=1), 1.0)
    assert (out.attrs["object"] == 3).all()
    assert out.attrs["synthesized"].sum() == 0  # every voxel holds an observed point


def test_relative_voxel_size_scales_with_the_object():
    cloud = _grid_cloud()
    big = cloud.replace(points=cloud.points * 100.0)
    assert len(voxelize(cloud, voxel_size=rel(0.1))) == len(voxelize(big, voxel_size=rel(0.1)))


def test_output_independent_of_point_order():
    cloud = _grid_cloud()
    order = np.random.default_rng(0).permutation(len(cloud))
    a, b = voxelize(cloud, voxel_size=0.3), voxelize(cloud.select(order), voxel_size=0.3)
    np.testing.assert_allclose(a.points, b.points, atol=1e-12)


def test_validation_on_every_call_and_empty_input():
    with pytest.raises(ParamError, match="voxel_size"):
        voxelize(_grid_cloud(), voxel_size=-1.0)
    assert len(voxelize(Cloud(np.empty((0, 3))), voxel_size=0.1)) == 0
