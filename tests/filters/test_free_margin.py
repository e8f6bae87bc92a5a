# SPDX-License-Identifier: BSD-3-Clause
"""The seen-empty margin on a known support: separate measures the table's depth noise, and
symmetry-complete counts space just in front of the observed surface as seen empty only beyond
free_margin of its sigmas (a RealSense frame's depth is rippled by a few millimetres)."""

import numpy as np
import pytest

from symfilter.filters import separate, symmetry_complete
from symfilter.filters._view import FREE, HIDDEN, SURFACE, UNSURE, DepthView
from symfilter.plugin import Cloud

from synthetic import visible_faces

CAMERA = np.array([3.0, 2.5, 2.0])


def scene(noise: float, seed: int = 0) -> Cloud:
    """A 2 x 2 m table z = 0 with a 30 x 20 x 30 cm box on it, seen from CAMERA, with isotropic noise."""
    u, v = np.meshgrid(np.arange(-0.5, 1.5, 0.01), np.arange(-0.5, 1.5, 0.01))
    table = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    under = np.all((table[:, :2] >= [0.2, 0.2]) & (table[:, :2] <= [0.5, 0.4]), axis=1)
    points = np.r_[table[~under], visible_faces([0.2, 0.2, 0.0], [0.5, 0.4, 0.3], 0.01)]
    return Cloud(points + np.random.default_rng(seed).normal(0, noise, points.shape), viewpoint=CAMERA)


def _wall(spacing=0.01):
    """A flat wall 1 m in front of the camera at the origin, seen head-on: points (n, 3), normals (n, 3)."""
    u, v = np.meshgrid(np.arange(-0.2, 0.2, spacing), np.arange(-0.2, 0.2, spacing))
    points = np.c_[u.ravel(), v.ravel(), np.ones(u.size)]
    return points, np.tile([0.0, 0.0, -1.0], (len(points), 1))


def test_points_in_front_of_the_surface_within_the_margin_are_unsure_not_seen_empty():
    points, normals = _wall()
    queries = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0 - 0.015], [0.0, 0.0, 1.0 - 0.035],
                        [0.0, 0.0, 1.0 - 0.06], [0.0, 0.0, 1.05]])
    plain = DepthView(points, normals, np.zeros(3), 0.01, 0.01)
    kind, _, violation = plain.classify(queries)
    assert kind.tolist() == [SURFACE, FREE, FREE, FREE, HIDDEN]
    assert violation.round(3).tolist() == [0.0, 0.5, 1.0, 1.0, 0.0]
    wide = DepthView(points, normals, np.zeros(3), 0.01, 0.01, free_margin=0.04)
    kind, _, violation = wide.classify(queries)
    # 15 and 35 mm in front: unknown (no violation); 60 mm: seen empty, the ramp starting at the margin
    assert kind.tolist() == [SURFACE, UNSURE, UNSURE, FREE, HIDDEN]
    assert violation.round(3).tolist() == [0.0, 0.0, 0.0, 1.0, 0.0]
    assert DepthView(points, normals, np.zeros(3), 0.01, 0.01, free_margin=0.002).free_margin == 0.01


def test_separate_measures_the_tables_noise_with_the_convexity_split_only():
    cloud = scene(noise=0.004, seed=3)
    layers = separate(cloud, split="convexity", min_cluster_size=50)
    noise = layers[0].meta["support_noise"]
    # the scene's noise is isotropic: the residual along the table's normal has its sigma
    assert noise["sigma"] == pytest.approx(0.004, rel=0.15)
    assert noise["range"] == pytest.approx(np.median(np.linalg.norm(cloud.points[cloud.points[:, 2] < 0.01]
                                                                    - cloud.viewpoint, axis=1)), rel=0.05)
    assert all(layer.meta["support_noise"] == noise for layer in layers)
    assert "support_noise" not in separate(cloud, min_cluster_size=50)[0].meta


def test_symmetry_complete_sets_its_margin_from_the_supports_noise_at_the_objects_range():
    cloud = scene(noise=0.0005)
    layers = separate(cloud, split="convexity", min_cluster_size=50)
    layer = layers[0]
    sigma, reference = 0.004, 1.0
    ripple = Cloud(layer.points, viewpoint=layer.viewpoint,
                   meta={**layer.meta, "support_noise": {"sigma": sigma, "range": reference}})
    _, report = _report(symmetry_complete(ripple, free_margin=3.0))
    distance = np.median(np.linalg.norm(layer.points - layer.viewpoint, axis=1))
    assert report["free_margin"] == pytest.approx(max(3.0 * sigma * distance ** 2, report["depth_slack"]), rel=1e-6)
    assert report["free_margin"] > 2 * report["depth_slack"]
    _, off = _report(symmetry_complete(ripple, free_margin=0.0))
    assert off["free_margin"] == off["depth_slack"]
    # without a support plane there is no table to measure: the depth slack alone
    alone = Cloud(layer.points, viewpoint=layer.viewpoint, meta={"support_noise": {"sigma": sigma, "range": reference}})
    _, bare = _report(symmetry_complete(alone, free_margin=3.0))
    assert bare["free_margin"] == bare["depth_slack"]


def _report(result):
    cloud = result[0] if isinstance(result, list) else result
    return cloud, cloud.meta["report"]


def test_the_margin_completes_a_realsense_mustard_bottle_whose_true_mirror_lands_in_front_of_its_rippled_depth(shared_data):
    from symfilter.plugin.io import load_scan

    frame = shared_data / "real-scans" / "rgbd-realsense" / "000001-depth.png"
    layers = separate(load_scan(frame), split="convexity", min_cluster_size=220, join_revolved=True)
    # the mustard bottle: the object layer nearest its pixel (282, 175) in the 640-wide frame
    mark = 175 * 640 + 282
    bottle = min((layer for layer in layers if layer.role == "object"),
                 key=lambda layer: np.abs(layer.attrs["pixel"] - mark).min())
    assert np.abs(bottle.attrs["pixel"] - mark).min() < 5
    settings = dict(silhouette_free=False, fill_bottom=True)  # as tabletop-complete.mlx runs it
    _, plain = _report(symmetry_complete(bottle, free_margin=0.0, **settings))
    _, margin = _report(symmetry_complete(bottle, free_margin=3.0, **settings))
    assert plain["points_added"] == 0 and margin["points_added"] > 0.2 * len(bottle), (plain["points_added"], margin["points_added"])
