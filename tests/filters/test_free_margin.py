# SPDX-License-Identifier: BSD-3-Clause
"""The seen-empty margin on a known support: separate measures the table's depth noise, and
symmetry-complete counts space just in front of the observed surface as seen empty only beyond
free_margin of its sigmas (a RealSense frame's depth is rippled by a few millimetres)."""

import numpy as np
import pytest

from symfilter.filters import separate, symmetry_complete
from symfilter.filters.separate import MIN_SLANT
from symfilter.filters._view import FREE, HIDDEN, SURFACE, UNSURE, DepthView
from symfilter.plugin import Cloud

from synthetic import visible_faces

CAMERA = np.array([3.0, 2.5, 2.0])


def scene(noise: float, seed: int = 0, camera: np.ndarray = CAMERA) -> tuple[Cloud, np.ndarray]:
    """A 2 x 2 m table z = 0 with a 30 x 20 x 30 cm box on it, seen from ``camera``; depth noise along
    each point's ray, ``noise`` at 1 m and growing with the squared range, as a depth camera's does.
    Returns the cloud and the (n,) table mask."""
    u, v = np.meshgrid(np.arange(-0.5, 1.5, 0.01), np.arange(-0.5, 1.5, 0.01))
    table = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    under = np.all((table[:, :2] >= [0.2, 0.2]) & (table[:, :2] <= [0.5, 0.4]), axis=1)
    points = np.r_[table[~under], visible_faces([0.2, 0.2, 0.0], [0.5, 0.4, 0.3], 0.01)]
    rays = points - camera
    ranges = np.linalg.norm(rays, axis=1)
    depth_noise = np.random.default_rng(seed).normal(0, 1, len(points)) * noise * ranges ** 2
    points = points + rays / ranges[:, None] * depth_noise[:, None]
    return Cloud(points, viewpoint=camera), np.r_[np.ones((~under).sum(), bool), np.zeros(len(points) - (~under).sum(), bool)]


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
    # a camera low over one corner: the table runs from 1.1 to 3.6 m, its noise grows 11-fold over it
    cloud, on_table = scene(noise=0.001, seed=3, camera=np.array([-1.2, -1.2, 0.8]))
    layers = separate(cloud, split="convexity", min_cluster_size=50)
    noise = layers[0].meta["support_noise"]
    table = cloud.points[on_table]
    ranges = np.linalg.norm(table - cloud.viewpoint, axis=1)
    # the depth noise along the ray at the table's median range: 0.001 * median^2; off the table it moves
    # a point by |cos| of the ray's angle to the table's normal only (0.24-0.44 here, taken as >= 0.3)
    reference = np.median(ranges)
    slant = np.maximum(np.abs(table - cloud.viewpoint)[:, 2] / ranges, MIN_SLANT)
    assert noise["range"] == pytest.approx(reference, rel=0.01)
    assert noise["sigma"] == pytest.approx(0.001 * reference ** 2, rel=0.1)
    along_normal = 1.4826 * np.median(np.abs(table[:, 2]) / (ranges / reference) ** 2)
    assert along_normal < 0.4 * noise["sigma"]  # the slant matters here
    assert abs(1.4826 * np.median(np.abs(table[:, 2]) / slant) - noise["sigma"]) > 0.08 * noise["sigma"]  # and the range
    # the sigma is the noise at the range it is given with: taken back to that very range, they agree
    at_its_range = 1.4826 * np.median(np.abs(table[:, 2]) / (slant * (ranges / noise["range"]) ** 2))
    assert noise["sigma"] == pytest.approx(at_its_range, rel=0.003)
    assert all(layer.meta["support_noise"] == noise for layer in layers)
    # the distance split measures no noise, and drops one an earlier separate measured on its plane
    again = separate(layers[0].replace(meta={**layers[0].meta, "support_noise": noise}), min_cluster_size=50)
    assert all("support_noise" not in layer.meta for layer in again)
    assert "support_noise" not in separate(cloud, min_cluster_size=50)[0].meta


def test_a_rough_table_seen_at_grazing_rays_is_not_read_as_huge_depth_noise():
    """1 mm of roughness along the table's normal, no depth noise, a camera 35 cm over the table 3.5 m
    away (|cos| 0.06-0.1): the residuals over |cos| would say 12.5 mm; at least MIN_SLANT bounds it."""
    cloud, on_table = scene(noise=0.0, camera=np.array([-2.5, -2.5, 0.35]))
    rough = cloud.points.copy()
    rough[on_table, 2] += np.random.default_rng(0).normal(0, 0.001, int(on_table.sum()))
    noise = separate(cloud.replace(points=rough), split="convexity", min_cluster_size=100)[0].meta["support_noise"]
    assert noise["sigma"] < 1.2 * 0.001 / MIN_SLANT


def test_symmetry_complete_sets_its_margin_from_the_supports_noise_at_the_objects_range():
    cloud, _ = scene(noise=0.0005)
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


def _realsense_mustard_bottle(shared_data) -> Cloud:
    """Frame 000001's mustard bottle, as tabletop-complete.mlx's separate cuts it."""
    return _realsense_object(shared_data, "000001", (282, 175))


def _realsense_object(shared_data, frame: str, pixel: tuple[int, int]) -> Cloud:
    """The object layer of a RealSense frame nearest ``pixel`` (u, v), as tabletop-complete.mlx's separate cuts it."""
    from symfilter.plugin.io import load_scan

    path = shared_data / "real-scans" / "rgbd-realsense" / f"{frame}-depth.png"
    layers = separate(load_scan(path), split="convexity", min_cluster_size=220, join_revolved=True)
    mark = pixel[1] * 640 + pixel[0]
    bottle = min((layer for layer in layers if layer.role == "object"),
                 key=lambda layer: np.abs(layer.attrs["pixel"] - mark).min())
    assert np.abs(bottle.attrs["pixel"] - mark).min() < 5
    return bottle


def _report(result):
    cloud = result[0] if isinstance(result, list) else result
    return cloud, cloud.meta["report"]


def test_the_margin_completes_a_realsense_mustard_bottle_whose_true_mirror_lands_in_front_of_its_rippled_depth(shared_data):
    bottle = _realsense_mustard_bottle(shared_data)
    settings = dict(silhouette_free=False, fill_bottom=True)  # as tabletop-complete.mlx runs it
    _, plain = _report(symmetry_complete(bottle, free_margin=0.0, **settings))
    _, margin = _report(symmetry_complete(bottle, free_margin=3.0, **settings))
    assert plain["points_added"] == 0 and margin["points_added"] > 0.2 * len(bottle), (plain["points_added"], margin["points_added"])


@pytest.mark.parametrize("noise", [{"sigma": None, "range": 1.0}, {"sigma": "x"}, {"sigma": float("nan")},
                                   {"sigma": -1.0}, [0.004, 1.0], None])
def test_an_unusable_support_noise_gives_no_margin(noise):
    from symfilter.filters.symmetry_complete import _support_sigma

    assert _support_sigma(noise, np.array([[0.0, 0.0, 1.0]]), np.zeros(3)) == 0.0


def test_the_support_noise_scales_with_the_squared_range_and_only_from_a_support_near_the_object():
    from symfilter.filters.symmetry_complete import _support_sigma

    points = np.array([[0.0, 0.0, 2.0]])
    assert _support_sigma({"sigma": 0.002, "range": 1.0}, points, np.zeros(3)) == pytest.approx(0.008)
    assert _support_sigma({"sigma": 0.002, "range": None}, points, np.zeros(3)) == 0.002  # no viewpoint: unscaled
    assert _support_sigma({"sigma": 0.002, "range": 1e-9}, points, np.zeros(3)) == 0.0  # not this object's table


@pytest.mark.parametrize("frame, pixel, kind", [("000001", (282, 175), "mirror"), ("000000", (420, 340), "rotation")])
def test_no_point_is_added_where_the_camera_saw_in_front_of_the_surface(shared_data, frame, pixel, kind):
    """The margin makes space just in front of the surface unknown, not a place to add points: the
    mustard bottle is completed by a mirror, the white bowl by a rotation."""
    from symfilter.filters.symmetry_complete import NEIGHBOURS, WORK_POINTS
    from symfilter.filters._surface import fit_surface

    bottle = _realsense_object(shared_data, frame, pixel)
    result, report = _report(symmetry_complete(bottle, free_margin=3.0, silhouette_free=False, fill_bottom=True))
    assert ("rotation_axis" in result.meta) == (kind == "rotation")
    points = bottle.points[np.arange(0, len(bottle), -(-len(bottle) // WORK_POINTS))]
    surface = fit_surface(points, np.zeros(3), NEIGHBOURS)
    view = DepthView(points, surface.normals, np.zeros(3), surface.spacing, report["depth_slack"], report["free_margin"])
    # every added point but the footprint on the table (mirror -2; a rotation's are -1, as observed ones)
    added = (result.attr("synthesized", 0, np.uint8) == 1) & (result.attr("mirror", -1, np.int64) != -2)
    classes = view.classify(result.points[added])[0]
    assert added.sum() > 1000 and (classes == UNSURE).mean() < 0.01 and (classes == FREE).mean() < 0.01, (
        added.sum(), (classes == UNSURE).mean(), (classes == FREE).mean())
