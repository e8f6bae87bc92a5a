# SPDX-License-Identifier: BSD-3-Clause
"""make-corners: four corners per pair of planes, on exact planes and on a scanned box."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters import make_corners, split_planes, strip_edges
from symfilter.measure.synthetic import box_faces
from symfilter.plugin import Cloud

SIZE = np.array([2.0, 1.5, 1.0])
VIEWPOINT = (6.0, 5.0, 4.0)
#: the box's corners a camera at VIEWPOINT sees on two or three faces
TRUE_CORNERS = np.array([[2.0, 1.5, 1.0], [2.0, 1.5, 0.0], [2.0, 0.0, 1.0], [0.0, 1.5, 1.0]])


def box_scan(spacing=0.03, noise=0.0, seed=0):
    """The +x, +y and +z faces of the box [0, SIZE], as a camera at VIEWPOINT sees them."""
    return box_faces(SIZE, spacing, noise, seed)


def planed_box(noise=0.003):
    return split_planes(strip_edges(Cloud(box_scan(noise=noise), viewpoint=VIEWPOINT)))


def exact_box(spacing=0.03):
    """Each visible face sampled whole (creases in both faces) with its true plane: exact corners."""
    parts, labels = [], []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        u, v = np.meshgrid(*(np.linspace(0, SIZE[i], round(SIZE[i] / spacing) + 1) for i in (a, b)))
        face = np.empty((u.size, 3))
        face[:, a], face[:, b], face[:, axis] = u.ravel(), v.ravel(), SIZE[axis]
        parts.append(face)
        labels.append(np.full(u.size, axis, dtype=np.int32))
    planes = [{"id": i, "normal": np.eye(3)[i].tolist(), "d": -float(SIZE[i])} for i in range(3)]
    return Cloud(np.concatenate(parts), attrs={"plane": np.concatenate(labels)}, meta={"planes": planes})


def test_exact_planes_give_the_true_corners():
    layer, aux = make_corners(exact_box())
    corners = np.array(layer.meta["corners"])
    assert corners.shape == (12, 3)
    # pairs (0, 1), (0, 2), (1, 2) along n_i x n_j = z, -y, x; per pair: the first plane's
    # low and high end, then the second plane's
    expected = [[2, 1.5, 0], [2, 1.5, 1], [2, 1.5, 0], [2, 1.5, 1],
                [2, 1.5, 1], [2, 0, 1], [2, 1.5, 1], [2, 0, 1],
                [0, 1.5, 1], [2, 1.5, 1], [0, 1.5, 1], [2, 1.5, 1]]
    assert np.allclose(corners, expected, atol=1e-9)
    assert layer.meta["corner_pairs"] == [[0, 1]] * 4 + [[0, 2]] * 4 + [[1, 2]] * 4
    assert layer.meta["corner_sources"] == [0, 0, 1, 1, 0, 0, 2, 2, 1, 1, 2, 2]
    assert aux.name == "scan-corners" and aux.role == "aux" and np.array_equal(aux.points, corners)
    assert aux.meta["corners"] == layer.meta["corners"] and "report" not in aux.meta
    assert np.array_equal(layer.points, exact_box().points)


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_scanned_box_corners_are_the_visible_corners(noise):
    layer, aux = make_corners(planed_box(noise))
    corners = np.array(layer.meta["corners"])
    assert corners.shape == (12, 3) and len(aux) == 12
    gaps = np.linalg.norm(corners[:, None] - TRUE_CORNERS[None], axis=2)
    # stripped creases pull the corners in by the edge band (a few point spacings)
    assert gaps.min(axis=1).max() < 0.1
    assert set(gaps.argmin(axis=1)) == {0, 1, 2, 3}
    assert layer.meta["report"]["skipped_pairs"] == [] and "warnings" not in layer.meta["report"]


def test_near_parallel_pairs_are_skipped():
    u, v = np.mgrid[0:1:0.1, 0:1:0.1].reshape(2, -1)
    tilt = np.radians(5.0)
    points = np.r_[np.c_[u, v, np.zeros_like(u)], np.c_[u, v, 1 + u * np.tan(tilt)], np.c_[np.full_like(u, 2), u, v]]
    planes = [{"id": 0, "normal": [0, 0, 1], "d": 0.0},
              {"id": 1, "normal": [-np.sin(tilt), 0, np.cos(tilt)], "d": -np.cos(tilt)},
              {"id": 2, "normal": [1, 0, 0], "d": -2.0}]
    cloud = Cloud(points, attrs={"plane": np.repeat([0, 1, 2], 100).astype(np.int32)}, meta={"planes": planes})
    layer = make_corners(cloud)[0]
    assert layer.meta["report"]["skipped_pairs"] == [[0, 1]] and len(layer.meta["corners"]) == 8
    assert len(make_corners(cloud, min_angle_deg=4.0)[0].meta["corners"]) == 12


@pytest.mark.parametrize("cloud, words", [
    (Cloud(np.zeros((3, 3))), "no planes"),
    (Cloud(np.empty((0, 3)), attrs={"plane": np.empty(0, dtype=np.int32)}, meta={"planes": []}), None),
    (Cloud(np.eye(3), attrs={"plane": np.zeros(3, dtype=np.int32)},
           meta={"planes": [{"id": 0, "normal": [0, 0, 1], "d": 0.0}]}), None),
    (Cloud(np.eye(3), attrs={"plane": np.zeros(3, dtype=np.int32)},
           meta={"planes": [{"id": 0, "normal": [0, 0, 1], "d": 0.0}, {"id": 1, "normal": [1, 0, 0], "d": 0.0}]}),
     "no points"),
])
def test_too_few_planes_make_no_corners(cloud, words):
    out = make_corners(cloud)
    assert len(out) == 1 and out[0].points is cloud.points and out[0].meta["corners"] == []
    if words is not None:
        assert words in out[0].meta["report"]["warnings"][0]


def test_matches_golden(golden):
    golden.check("make-corners/box", make_corners(planed_box()), rel_tol=1e-6, geometry=True)


def test_golden_can_fail(golden):
    layer, aux = make_corners(planed_box())
    nudged = aux.points.copy()
    nudged[0] += [0.01, 0.0, 0.0]
    with pytest.raises(AssertionError):
        golden.compare("make-corners/box", [layer, aux.replace(points=nudged)], rel_tol=1e-6, geometry=True)


def test_docstring_examples():
    result = doctest.testmod(importlib.import_module("symfilter.filters.make_corners"))
    assert result.attempted > 0 and result.failed == 0
