# SPDX-License-Identifier: BSD-3-Clause
"""split-planes: repeated seeded RANSAC over the non-edge points of a synthetic box."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters import split_planes, strip_edges
from symfilter.measure.synthetic import box_faces
from symfilter.plugin import Cloud

SIZE = np.array([2.0, 1.5, 1.0])
VIEWPOINT = (6.0, 5.0, 4.0)


def box_scan(spacing=0.03, noise=0.0, seed=0):
    """The +x, +y and +z faces of the box [0, SIZE], as a camera at VIEWPOINT sees them."""
    return box_faces(SIZE, spacing, noise, seed)


def stripped_box(noise=0.003, viewpoint=VIEWPOINT):
    return strip_edges(Cloud(box_scan(noise=noise), viewpoint=viewpoint))


@pytest.mark.parametrize("viewpoint", [None, VIEWPOINT])
@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_box_has_three_axis_planes(viewpoint, noise):
    cloud = stripped_box(noise, viewpoint)
    out = split_planes(cloud)
    planes = out.meta["planes"]
    assert [p["id"] for p in planes] == [0, 1, 2]
    normals = np.array([p["normal"] for p in planes])
    # largest face first: z (2 x 1.5), then y (2 x 1), then x (1.5 x 1); outward normals
    assert np.allclose(normals, np.eye(3)[[2, 1, 0]], atol=0.01)
    assert np.allclose([p["d"] for p in planes], -SIZE[[2, 1, 0]], atol=0.01)
    counts = [p["points"] for p in planes]
    assert counts == sorted(counts, reverse=True)
    labels = out.attrs["plane"]
    assert labels.dtype == np.int32
    assert counts == [int(np.sum(labels == i)) for i in range(3)]
    assert (labels[cloud.attrs["edge"] == 1] == -1).all()
    for plane in planes:
        mine = out.points[labels == plane["id"]]
        assert np.allclose(mine.mean(axis=0), plane["centroid"])
        assert np.abs(mine @ plane["normal"] + plane["d"]).max() <= 0.015 + 1e-9
    assert out.meta["report"]["planes"] == planes and "warnings" not in out.meta["report"]


def test_repeatable():
    cloud = stripped_box()
    first, second = split_planes(cloud), split_planes(cloud)
    assert first.meta["planes"] == second.meta["planes"]
    assert np.array_equal(first.attrs["plane"], second.attrs["plane"])


def test_without_edge_attribute_all_points_are_candidates():
    u, v = np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1)
    out = split_planes(Cloud(np.c_[u, v, np.full_like(u, 0.5)]))
    assert len(out.meta["planes"]) == 1 and (out.attrs["plane"] == 0).all()
    assert "no 'edge' attribute" in out.meta["report"]["warnings"][0]


def test_largest_component_keeps_one_patch_per_plane():
    u, v = np.mgrid[0:0.5:0.05, 0:0.5:0.05].reshape(2, -1)
    near = np.c_[u, v, np.zeros_like(u)]
    far = np.c_[u[:50] + 3.0, v[:50], np.zeros(50)]
    cloud = Cloud(np.r_[near, far], attrs={"edge": np.zeros(150, dtype=np.uint8)})
    thesis = split_planes(cloud)
    assert [p["points"] for p in thesis.meta["planes"]] == [150]
    patches = split_planes(cloud, largest_component=True)
    assert [p["points"] for p in patches.meta["planes"]] == [100, 50]
    assert (patches.attrs["plane"][:100] == 0).all() and (patches.attrs["plane"][100:] == 1).all()
    assert [p["points"] for p in split_planes(cloud, largest_component=True, component_gap=10.0)
            .meta["planes"]] == [150]


def test_stops_at_max_planes_and_small_planes():
    cloud = stripped_box()
    assert len(split_planes(cloud, max_planes=2).meta["planes"]) == 2
    assert split_planes(cloud, max_planes=2).meta["report"]["stopped"] == "max_planes reached"
    assert split_planes(cloud, min_plane_points=10**6).meta["planes"] == []


@pytest.mark.parametrize("points, words", [
    (np.empty((0, 3)), "0 point"),
    (np.array([[1.0, 2.0, 3.0]]), "1 point"),
    (np.c_[np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)], "collinear"),
])
def test_degenerate_input_warns(points, words):
    cloud = Cloud(points, attrs={"edge": np.zeros(len(points), dtype=np.uint8)})
    out = split_planes(cloud)
    assert np.array_equal(out.points, cloud.points)
    assert out.meta["planes"] == [] and (out.attrs["plane"] == -1).all()
    assert words in out.meta["report"]["warnings"][0]


def test_all_edges_leaves_no_candidates():
    cloud = Cloud(box_scan(), attrs={"edge": np.ones(len(box_scan()), dtype=np.uint8)})
    out = split_planes(cloud)
    assert out.meta["planes"] == [] and "0 point" in out.meta["report"]["warnings"][0]


def test_matches_golden(golden):
    out = split_planes(stripped_box())
    golden.check("split-planes/box", [out], extra={"plane_points": [p["points"] for p in out.meta["planes"]]})


def test_golden_can_fail(golden):
    out = split_planes(stripped_box())
    counts = [p["points"] for p in out.meta["planes"]]
    with pytest.raises(AssertionError):
        golden.compare("split-planes/box", [out], extra={"plane_points": [counts[0] - 1] + counts[1:]})
    with pytest.raises(AssertionError):
        golden.compare("split-planes/box", [out.replace(points=out.points * 1.001)], extra={"plane_points": counts})


def test_docstring_examples():
    result = doctest.testmod(importlib.import_module("symfilter.filters.split_planes"))
    assert result.attempted > 0 and result.failed == 0
