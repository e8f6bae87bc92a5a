# SPDX-License-Identifier: BSD-3-Clause
"""separate: support plane + Euclidean clusters on synthetic table scenes."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters import separate
from symfilter.filters.separate import euclidean_clusters, fit_plane
from symfilter.plugin import Cloud
from synthetic import visible_faces

VIEWPOINT = (6.0, 5.0, 4.0)


BOX_A = ((0.0, 0.0, 0.0), (0.6, 0.4, 0.3))
BOX_B = ((1.5, 1.5, 0.0), (2.0, 2.0, 0.5))


def table_scene(noise=0.002, seed=1, extra=None):
    u, v = np.meshgrid(np.arange(-1, 3, 0.04), np.arange(-1, 3, 0.04))
    table = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    parts = [table, visible_faces(*BOX_A, 0.02), visible_faces(*BOX_B, 0.02)]
    if extra is not None:
        parts.append(extra)
    points = np.concatenate(parts)
    return points + np.random.default_rng(seed).normal(0.0, noise, points.shape)


def inside(points, box, margin=0.01):
    low, high = np.asarray(box[0]) - margin, np.asarray(box[1]) + margin
    return np.all((points >= low) & (points <= high), axis=1)


@pytest.mark.parametrize("viewpoint", [None, VIEWPOINT])
def test_two_boxes_on_a_table(viewpoint):
    cloud = Cloud(table_scene(), viewpoint=viewpoint)
    layers = separate(cloud)
    assert [(c.name, c.role) for c in layers] == [("object-00", "object"), ("object-01", "object"),
                                                  ("support", "support")]
    big, small, support = layers
    # box B has more visible area; every point of each object lies in its own box
    assert len(big) > len(small) > 1000
    assert inside(big.points, BOX_B).all() and inside(small.points, BOX_A).all()
    # the support takes the objects' feet too: everything within plane_distance (1 %)
    assert np.all(np.abs(support.points[:, 2]) <= 0.01 * cloud.bbox_diagonal + 1e-3)
    plane = np.array(big.meta["support_plane"])
    assert np.allclose(plane, [0, 0, 1, 0], atol=2e-3)
    assert all(c.meta["support_plane"] == big.meta["support_plane"] for c in layers)
    assert (big.attrs["object"] == 0).all() and (small.attrs["object"] == 1).all()
    assert (support.attrs["object"] == -1).all() and support.attrs["object"].dtype == np.int32
    report = big.meta["report"]
    assert report["clusters"] == 2 and report["sizes"] == [len(big), len(small)]
    assert report["plane_inliers"] - report["regained_from_plane"] == len(support) and report["dropped"] == []
    assert report["regained_from_plane"] > 0  # the boxes' bottom rows, inside the plane band
    assert all("report" not in c.meta for c in layers[1:])


def test_plane_normal_points_to_the_camera_below():
    flipped = table_scene() * [1, 1, -1]
    layers = separate(Cloud(flipped, viewpoint=(6.0, 5.0, -4.0)))
    assert len(layers) == 3
    assert np.allclose(layers[0].meta["support_plane"], [0, 0, -1, 0], atol=2e-3)


def test_camera_on_the_far_side_finds_no_object():
    cloud = Cloud(table_scene(), viewpoint=(6.0, 5.0, -4.0))
    out = separate(cloud)
    assert out.points is cloud.points
    assert "no object" in out.meta["report"]["warnings"][0]


def test_small_and_below_clusters_are_dropped_into_unassigned():
    rng = np.random.default_rng(3)
    speck = rng.normal([2.8, -0.8, 0.5], 0.005, (5, 3))
    cellar = np.c_[np.mgrid[0:0.3:0.02, 0:0.3:0.02].reshape(2, -1).T + 2.3, np.full(225, -0.4)]
    layers = separate(Cloud(table_scene(extra=np.r_[speck, cellar])))
    assert [c.name for c in layers] == ["object-00", "object-01", "support", "unassigned"]
    unassigned = layers[-1]
    assert unassigned.role == "aux" and len(unassigned) == 5 + 225
    assert (unassigned.attrs["object"] == -1).all()
    reasons = sorted((d["reason"], d["points"]) for d in layers[0].meta["report"]["dropped"])
    assert reasons == [("below the support plane", 225), ("too small", 5)]


def test_repeatable():
    cloud = Cloud(table_scene())
    first, second = separate(cloud), separate(cloud)
    assert all(np.array_equal(a.points, b.points) for a, b in zip(first, second))
    assert first[0].meta["support_plane"] == second[0].meta["support_plane"]


def test_seeded_ransac_ignores_object_points_in_the_band():
    points = table_scene()
    model, inliers = fit_plane(points, 0.057, 1000, seed=5)
    assert np.allclose(model, [0, 0, 1, 0], atol=1e-3)
    assert np.array_equal(fit_plane(points, 0.057, 1000, seed=5)[1], inliers)


def test_euclidean_clusters_are_connected_components():
    points = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [1, 0, 0], [1.05, 0, 0]], dtype=float)
    assert euclidean_clusters(points, 0.11).tolist() == [0, 0, 0, 1, 1]
    assert euclidean_clusters(points, 0.01).tolist() == [0, 1, 2, 3, 4]
    assert euclidean_clusters(np.empty((0, 3)), 0.1).tolist() == []


@pytest.mark.parametrize("points, words", [
    (np.empty((0, 3)), "0 point"),
    (np.array([[1.0, 2.0, 3.0]]), "1 point"),
    (np.c_[np.linspace(0, 1, 50), 2 * np.linspace(0, 1, 50), np.zeros(50)], "collinear"),
    (np.ones((10, 3)), "coincide"),
    (np.c_[np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1).T, np.zeros(400)], "no object"),
    (np.random.default_rng(0).uniform(0, 1, (2000, 3)), "no support plane"),
])
def test_degenerate_scenes_come_back_unchanged(points, words):
    cloud = Cloud(points)
    out = separate(cloud)
    assert isinstance(out, Cloud) and out.points is cloud.points
    assert words in out.meta["report"]["warnings"][0]


def test_matches_golden(golden):
    golden.check("separate/two_boxes", separate(Cloud(table_scene(), viewpoint=VIEWPOINT)), rel_tol=1e-6)


def test_golden_can_fail(golden):
    layers = separate(Cloud(table_scene(), viewpoint=VIEWPOINT))
    moved = [layers[0].replace(points=layers[0].points + [0.01, 0, 0])] + layers[1:]
    with pytest.raises(AssertionError):
        golden.compare("separate/two_boxes", moved, rel_tol=1e-6)
    with pytest.raises(AssertionError):
        golden.compare("separate/two_boxes", layers[:2] + [layers[2].select(np.arange(1, len(layers[2])))], rel_tol=1e-6)


def test_docstring_examples():
    # the package attribute ``separate`` is the function, so fetch the module itself
    result = doctest.testmod(importlib.import_module("symfilter.filters.separate"))
    assert result.attempted > 0 and result.failed == 0
