# SPDX-License-Identifier: BSD-3-Clause
"""denoise: one MLS step on a noisy plane and a box corner."""

import doctest
import importlib

import numpy as np

from symfilter.filters import denoise
from symfilter.measure import scan_mesh
from symfilter.measure.metrics import surface_distances
from symfilter.plugin import Cloud

module = importlib.import_module("symfilter.filters.denoise")


def test_noisy_kinect_box_gets_closer_to_its_faces():
    v = np.array([[x, y, z] for x in (0, .2) for y in (0, .1) for z in (0, .3)], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    noisy = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35, noise="kinect", seed=2)
    done = denoise(Cloud(noisy.points, viewpoint=noisy.camera_position))
    before, after = surface_distances(noisy.points, v, f), surface_distances(done.points, v, f)
    assert np.median(after) < 0.4 * np.median(before)  # measured: 0.50 mm -> 0.15 mm
    assert done.meta["report"]["median_displacement"] > 0
    assert np.allclose(np.linalg.norm(done.normals, axis=1), 1.0)


def test_clean_edges_stay_where_they_are():
    grid = np.mgrid[0:1:0.02, 0:1:0.02].reshape(2, -1).T
    corner = np.r_[np.c_[grid, np.zeros(len(grid))], np.c_[grid[:, :1], np.zeros(len(grid)), grid[:, 1:]]]
    done = denoise(Cloud(corner, viewpoint=[0.5, 3.0, 3.0]))
    assert np.percentile(np.linalg.norm(done.points - corner, axis=1), 90) < 1e-9


def test_too_few_points_come_back_with_a_reason():
    done = denoise(Cloud(np.zeros((2, 3))))
    assert len(done) == 2 and done.meta["report"]["warnings"]


def test_deterministic_and_input_untouched():
    points = np.random.default_rng(1).normal(size=(500, 3))
    copy = points.copy()
    a, b = denoise(Cloud(points)), denoise(Cloud(points))
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(points, copy)


def test_docstring_example():
    assert doctest.testmod(module).failed == 0
