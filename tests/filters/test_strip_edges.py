# SPDX-License-Identifier: BSD-3-Clause
"""strip-edges: thesis edge marking (mean normal dot over k = 16 neighbours) on a synthetic box."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters import strip_edges
from symfilter.measure.synthetic import box_faces
from symfilter.plugin import Cloud

SIZE = np.array([2.0, 1.5, 1.0])
SPACING = 0.03
VIEWPOINT = (6.0, 5.0, 4.0)


def box_scan(spacing=SPACING, noise=0.0, seed=0):
    """The +x, +y and +z faces of the box [0, SIZE], as a camera at VIEWPOINT sees them."""
    return box_faces(SIZE, spacing, noise, seed)


def crease_distance(points):
    """Distance of each point to the nearest of the box's three visible creases."""
    gap = SIZE - points
    return np.min([np.hypot(gap[:, 0], gap[:, 1]), np.hypot(gap[:, 0], gap[:, 2]),
                   np.hypot(gap[:, 1], gap[:, 2])], axis=0)


@pytest.mark.parametrize("viewpoint", [None, VIEWPOINT])
@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_marks_creases_not_face_centres(viewpoint, noise):
    cloud = Cloud(box_scan(noise=noise), viewpoint=viewpoint)
    out = strip_edges(cloud)
    assert len(out) == len(cloud) and np.array_equal(out.points, cloud.points)
    edge = out.attrs["edge"]
    assert edge.dtype == np.uint8 and set(np.unique(edge)) == {0, 1}
    distance = crease_distance(cloud.points)
    assert edge[distance < 1.01 * SPACING].all()
    assert not edge[distance > 5 * SPACING].any()
    report = out.meta["report"]
    assert report["edges"] == edge.sum() and report["edges"] + report["non_edges"] == len(cloud)


@pytest.mark.parametrize("viewpoint", [None, VIEWPOINT])
def test_normals_point_out_of_the_box(viewpoint):
    cloud = Cloud(box_scan(), viewpoint=viewpoint)
    out = strip_edges(cloud)
    on_face = crease_distance(cloud.points) > 5 * SPACING
    axis = np.argmin(np.abs(SIZE - cloud.points), axis=1)
    outward = np.eye(3)[axis]
    assert np.all(np.einsum("ij,ij->i", out.normals[on_face], outward[on_face]) > 0.999)
    if viewpoint is not None:
        assert np.all(np.einsum("ij,ij->i", out.normals, np.asarray(viewpoint) - cloud.points) > 0)


def test_given_normals_are_kept_unless_recomputed():
    points = box_scan()
    given = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    cloud = Cloud(points, normals=given)
    kept = strip_edges(cloud, recompute_normals=False)
    assert np.array_equal(kept.normals, given) and kept.attrs["edge"].sum() == 0
    recomputed = strip_edges(cloud)
    assert not np.array_equal(recomputed.normals, given) and recomputed.attrs["edge"].sum() > 0


def test_single_plane_has_no_edges():
    u, v = np.mgrid[0:1:0.02, 0:1:0.02].reshape(2, -1)
    out = strip_edges(Cloud(np.c_[u, v, 0.3 * u]))
    assert out.attrs["edge"].sum() == 0 and "warnings" not in out.meta["report"]


def test_threshold_is_the_thesis_mean_dot():
    cloud = Cloud(box_scan())
    assert strip_edges(cloud, min_mean_dot=-1.0).attrs["edge"].sum() == 0
    assert strip_edges(cloud, min_mean_dot=1.0).attrs["edge"].sum() > strip_edges(cloud).attrs["edge"].sum()


@pytest.mark.parametrize("points, words", [
    (np.empty((0, 3)), "0 point"),
    (np.array([[1.0, 2.0, 3.0]]), "1 point"),
    (np.c_[np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)], "collinear"),
    (np.random.default_rng(0).uniform(0, 1, (16, 3)), "neighbours + 1"),
])
def test_degenerate_input_warns_and_marks_nothing(points, words):
    cloud = Cloud(points)
    out = strip_edges(cloud)
    assert np.array_equal(out.points, cloud.points) and out.normals is None
    assert out.attrs["edge"].dtype == np.uint8 and not out.attrs["edge"].any()
    assert words in out.meta["report"]["warnings"][0]


def test_matches_golden(golden):
    golden.check("strip-edges/box", [strip_edges(Cloud(box_scan(noise=0.003), viewpoint=VIEWPOINT))])


def test_golden_can_fail(golden):
    out = strip_edges(Cloud(box_scan(noise=0.003), viewpoint=VIEWPOINT))
    edge = out.attrs["edge"].copy()
    edge[np.flatnonzero(edge == 0)[0]] = 1
    with pytest.raises(AssertionError):
        golden.compare("strip-edges/box", [out.with_attrs(edge=edge)])


def test_docstring_examples():
    result = doctest.testmod(importlib.import_module("symfilter.filters.strip_edges"))
    assert result.attempted > 0 and result.failed == 0
