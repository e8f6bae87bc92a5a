# SPDX-License-Identifier: BSD-3-Clause

import numpy as np
import pytest
from scipy import ndimage

from symfilter.measure import (camera_position_of, evaluate, kinect_sigma, look_at, sample_surface, scan_mesh,
                               scan_scene, visible_mask)

#: unit cube [0, 1]^3, outward triangles
CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
SMALL = dict(width=160, height=120, focal_px=131.25)


def test_look_at_points_the_optical_axis_at_the_target():
    eye, target = np.array([3.0, 2.0, 1.0]), np.array([0.5, 0.5, 0.5])
    extrinsic = look_at(eye, target)
    assert np.allclose(camera_position_of(extrinsic), eye)
    in_camera = extrinsic[:3, :3] @ target + extrinsic[:3, 3]
    assert np.allclose(in_camera[:2], 0) and in_camera[2] > 0
    assert np.allclose(extrinsic[:3, :3] @ extrinsic[:3, :3].T, np.eye(3))
    assert (extrinsic[:3, :3] @ [0, 0, 1.0])[1] < 0  # world up is image up (camera -y)


def test_cube_scan_sees_three_faces_on_the_surface():
    scan = scan_mesh(CUBE_V, CUBE_F, **SMALL)
    assert 1000 < len(scan) < 160 * 120
    assert np.allclose(scan.camera_position - 0.5,
                       np.linalg.norm(scan.camera_position - 0.5)
                       * np.array([np.cos(np.radians(30)) * np.cos(np.radians(35)),
                                   np.cos(np.radians(30)) * np.sin(np.radians(35)), np.sin(np.radians(30))]))
    # every point lies on a face of the cube; the three camera-facing faces are the seen ones
    assert np.all(np.abs(scan.points - 0.5) <= 0.5 + 1e-9)
    on_face = np.isclose(scan.points, 1.0, atol=1e-9)
    assert set(np.flatnonzero(on_face.any(axis=0))) == {0, 1, 2}
    assert np.all(on_face.any(axis=1))
    assert np.allclose(np.linalg.norm(scan.normals, axis=1), 1)
    assert np.all(np.einsum("ij,ij->i", scan.normals, scan.camera_position - scan.points) > 0)
    assert np.all(scan.object == 0)
    assert np.allclose(scan.depth, (scan.points - scan.camera_position) @ scan.extrinsic[2, :3])


def test_cube_scan_precision_is_high_and_recall_low():
    scan = scan_mesh(CUBE_V, CUBE_F, **SMALL)
    gt = sample_surface(CUBE_V, CUBE_F, n=8192, seed=0)
    result = evaluate(scan.points, gt, tau=0.02)
    assert result["precision"] > 0.99
    assert 0.3 < result["recall"] < 0.6  # three of six faces


def test_visible_mask_marks_camera_facing_faces():
    gt = sample_surface(CUBE_V, CUBE_F, n=6000, seed=1)
    eye = np.array([3.0, 2.5, 2.0])  # sees x = 1, y = 1, z = 1
    visible = visible_mask(gt, CUBE_V, CUBE_F, eye)
    front = np.isclose(gt, 1.0).any(axis=1)
    assert np.mean(visible == front) > 0.995
    assert 0.45 < visible.mean() < 0.55


def test_visible_mask_of_a_scan_matches_its_points():
    scan = scan_mesh(CUBE_V, CUBE_F, **SMALL)
    assert np.all(visible_mask(scan.points, CUBE_V, CUBE_F, scan.camera_position, tol=1e-6))


def test_same_seed_same_noisy_points():
    for noise, kwargs in (("kinect", {}), ("kinect-correlated", {}), ("tail10", {"tail_noise": 0.02})):
        first = scan_mesh(CUBE_V, CUBE_F, noise=noise, seed=7, **kwargs, **SMALL)
        again = scan_mesh(CUBE_V, CUBE_F, noise=noise, seed=7, **kwargs, **SMALL)
        other = scan_mesh(CUBE_V, CUBE_F, noise=noise, seed=8, **kwargs, **SMALL)
        assert np.array_equal(first.points, again.points)
        assert not np.array_equal(first.points, other.points)


def test_kinect_noise_grows_with_depth():
    assert kinect_sigma(0.4) == pytest.approx(0.0012)
    assert kinect_sigma(3.0) == pytest.approx(0.0012 + 0.0019 * 2.6**2)
    spreads = []
    for distance in (1.0, 4.0):
        clean = scan_mesh(CUBE_V, CUBE_F, distance=distance, **SMALL)
        noisy = scan_mesh(CUBE_V, CUBE_F, distance=distance, noise="kinect", seed=0, **SMALL)
        assert np.array_equal(clean.pixels, noisy.pixels)
        offsets = noisy.points - clean.points
        rays = clean.points - clean.camera_position
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        assert np.allclose(np.cross(offsets, rays), 0, atol=1e-9)  # along the ray
        along = np.einsum("ij,ij->i", offsets, rays)
        assert np.std(along) == pytest.approx(np.sqrt(np.mean(kinect_sigma(clean.depth) ** 2)), rel=0.1)
        spreads.append(np.std(along))
    assert spreads[1] > 3 * spreads[0]


def test_correlated_kinect_noise_keeps_its_sigma_but_hides_from_local_plane_fits():
    # a plane square to the camera at 1 m: the same sigma along the rays as "kinect", but neighbouring
    # pixels move together, so a plane through a few of them sees little of it
    from symfilter.filters._surface import fit_surface

    plane_v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float)
    plane_f = np.array([[0, 1, 2], [0, 2, 3]])
    view = dict(distance=1.0, azimuth_deg=0.0, elevation_deg=90.0, width=320, height=240, focal_px=262.5)
    clean = scan_mesh(plane_v, plane_f, **view)
    local = {}
    for noise in ("kinect", "kinect-correlated", "stereo-correlated"):
        noisy = scan_mesh(plane_v, plane_f, noise=noise, seed=3, **view)
        assert np.array_equal(clean.pixels, noisy.pixels)
        offsets = noisy.points - clean.points
        rays = clean.points - clean.camera_position
        along = np.einsum("ij,ij->i", offsets, rays / np.linalg.norm(rays, axis=1, keepdims=True))
        assert np.allclose(np.cross(offsets, rays), 0, atol=1e-9)
        assert np.std(along) == pytest.approx(np.sqrt(np.mean(kinect_sigma(clean.depth) ** 2)), rel=0.1)
        local[noise] = fit_surface(noisy.points, noisy.camera_position, 16).noise / np.std(along)
    assert local["kinect"] > 0.7 and local["kinect-correlated"] < 0.6 * local["kinect"]  # 0.76 and 0.36
    assert local["stereo-correlated"] < 0.5 * local["kinect-correlated"], local  # 0.14: smoother still, as a RealSense's


def test_tail10_noise_reaches_its_value_one_time_in_ten():
    clean = scan_mesh(CUBE_V, CUBE_F, **SMALL)
    noisy = scan_mesh(CUBE_V, CUBE_F, noise="tail10", tail_noise=0.02, seed=0, **SMALL)
    assert np.mean(np.abs(noisy.points - clean.points) >= 0.02) == pytest.approx(0.10, abs=0.01)


def test_table_points_are_labelled_minus_one():
    scan = scan_mesh(CUBE_V, CUBE_F, table=True, **SMALL)
    table = scan.object == -1
    assert table.any() and (scan.object == 0).any() and set(np.unique(scan.object)) == {-1, 0}
    assert np.allclose(scan.points[table, 2], 0.0)
    assert np.allclose(scan.normals[table], [0, 0, 1])
    assert np.all(scan.points[~table, 2] > -1e-9)
    cloud = scan.to_cloud()
    assert np.array_equal(cloud.attrs["object"], scan.object) and np.allclose(cloud.viewpoint, scan.camera_position)


def test_scene_labels_each_mesh():
    shifted = CUBE_V + [0.0, 3.0, 0.0]
    scan = scan_scene([(CUBE_V, CUBE_F), (shifted, CUBE_F)], azimuth_deg=0.0, **SMALL)
    assert set(np.unique(scan.object)) == {0, 1}
    assert np.all(scan.points[scan.object == 1, 1] >= 3.0 - 1e-9)
    assert len(scan.faces) == 24 and np.array_equal(np.bincount(scan.face_object), [12, 12])


def test_target_diagonal_rescales_about_the_centre():
    scan = scan_mesh(CUBE_V, CUBE_F, target_diagonal=1.0, **SMALL)
    assert np.linalg.norm(np.ptp(scan.vertices, axis=0)) == pytest.approx(1.0)
    assert np.allclose(scan.vertices.mean(axis=0), 0.5)
    assert scan.scale == pytest.approx(1 / np.sqrt(3))


def test_extrinsic_overrides_the_orbit():
    extrinsic = look_at([0.5, 0.5, 4.0], [0.5, 0.5, 0.5], up=(0, 1, 0))
    scan = scan_mesh(CUBE_V, CUBE_F, extrinsic=extrinsic, **SMALL)
    assert np.allclose(scan.camera_position, [0.5, 0.5, 4.0])
    assert np.allclose(scan.points[:, 2], 1.0)  # only the top is seen


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="'noise' must be one of"):
        scan_mesh(CUBE_V, CUBE_F, noise="gauss")
    with pytest.raises(ValueError, match="'tail_noise' must be >= 0"):
        scan_mesh(CUBE_V, CUBE_F, noise="tail10", tail_noise=-1.0)
    with pytest.raises(ValueError, match="faces index"):
        scan_mesh(CUBE_V, CUBE_F + 8)


def test_sample_surface_is_seeded_and_area_weighted():
    first = sample_surface(CUBE_V, CUBE_F, n=12000, seed=4)
    assert np.array_equal(first, sample_surface(CUBE_V, CUBE_F, n=12000, seed=4))
    assert not np.array_equal(first, sample_surface(CUBE_V, CUBE_F, n=12000, seed=5))
    # a box 1 x 1 x 0.01: the two big faces carry ~98 % of the area
    thin = CUBE_V * [1.0, 1.0, 0.01]
    points = sample_surface(thin, CUBE_F, n=20000, seed=0)
    big = np.isclose(points[:, 2], 0.0) | np.isclose(points[:, 2], 0.01)
    assert np.mean(big) == pytest.approx(2 / 2.04, abs=0.005)
    counts = np.bincount(np.floor(points[:, 0] * 4).clip(0, 3).astype(int))
    assert counts.min() > 0.9 * counts.max()


def test_full_resolution_scan_samples_every_pixel_of_the_object():
    # how fast this is belongs in benchmarks/ (seconds per stage), not in an assertion here
    import open3d as o3d

    sphere = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=64)  # 16128 triangles
    vertices, faces = np.asarray(sphere.vertices), np.asarray(sphere.triangles)
    scan = scan_mesh(vertices, faces, noise="kinect")
    assert len(scan) > 20000


def test_rectangular_table_is_aligned_with_the_view():
    scan = scan_mesh(CUBE_V, CUBE_F, table=True, table_size=(6.0, 1.6), azimuth_deg=0.0, elevation_deg=60.0,
                     distance=5.0, **SMALL)
    table = scan.points[scan.object == -1]
    # azimuth 0: the view runs along x, so the table is 1.6 deep in x and 6 wide in y
    assert table[:, 0].min() >= 0.5 - 0.8 - 1e-9 and table[:, 0].max() <= 0.5 + 0.8 + 1e-9
    assert table[:, 1].max() - table[:, 1].min() > 1.6
    with pytest.raises(ValueError, match="'table_size' must be > 0"):
        scan_mesh(CUBE_V, CUBE_F, table=True, table_size=(1.0, 0.0))


def _largest_step_shares(scan, width: int, window: int = 8, jump: float = 0.04) -> np.ndarray:
    """Along the image rows: for every run of ``window`` hit pixels whose range changes by at least
    ``jump``, the largest single-pixel step as a share of that change (1: a sharp edge)."""
    image = np.full((scan.pixels[:, 1].max() + 1, width), np.nan)
    image[scan.pixels[:, 1], scan.pixels[:, 0]] = np.linalg.norm(scan.points - scan.camera_position, axis=1)
    runs = np.lib.stride_tricks.sliding_window_view(image, window, axis=1).reshape(-1, window)
    runs = runs[~np.isnan(runs).any(axis=1)]
    change = np.abs(runs[:, -1] - runs[:, 0])
    runs, change = runs[change >= jump], change[change >= jump]
    return np.abs(np.diff(runs, axis=1)).max(axis=1) / change


#: a 10 cm cube on its table, 1 m away, in a 320x240 image: its edges against the table step by more than 6 cm
EDGE_VIEW = dict(width=320, height=240, focal_px=262.5, distance=1.0, elevation_deg=35.0, table=True)
SMALL_CUBE = CUBE_V * 0.1


def _median_step_share(**smear) -> float:
    """Median :func:`_largest_step_shares` of the small cube's scan with ``smear`` (0.06 m in 8 pixels of
    3.8 mm each is steeper than its table, which slopes 1.4 mm per mm across)."""
    return float(np.median(_largest_step_shares(scan_mesh(SMALL_CUBE, CUBE_F, **smear, **EDGE_VIEW), 320, jump=0.06)))


def test_edge_smear_ramps_depth_edges_over_pixels_and_leaves_flat_surfaces_where_they_were():
    view, cube = EDGE_VIEW, SMALL_CUBE
    sharp = scan_mesh(cube, CUBE_F, **view)
    smeared = scan_mesh(cube, CUBE_F, edge_smear_px=1.5, **view)
    assert np.array_equal(sharp.pixels, smeared.pixels)
    assert np.array_equal(sharp.points, scan_mesh(cube, CUBE_F, edge_smear_px=0.0, **view).points)
    rays = sharp.points - sharp.camera_position
    assert np.allclose(np.cross(smeared.points - sharp.points, rays), 0, atol=1e-9)  # along the rays only
    z_sharp, z_smeared = (sharp.points - sharp.camera_position) @ sharp.extrinsic[2, :3], \
        (smeared.points - sharp.camera_position) @ sharp.extrinsic[2, :3]
    assert z_sharp.min() - 1e-12 <= z_smeared.min() and z_smeared.max() <= z_sharp.max() + 1e-12  # an average of hits
    # the smear comes before the noise, which then moves every point as it would have without it
    noisy = {s: scan_mesh(cube, CUBE_F, edge_smear_px=s, noise="stereo-correlated", seed=5, **view) for s in (0.0, 1.5)}
    assert np.allclose(noisy[1.5].points - smeared.points, noisy[0.0].points - sharp.points, atol=1e-12)
    sharp_steps, smeared_steps = _median_step_share(), _median_step_share(edge_smear_px=1.5)
    assert sharp_steps > 0.8 and smeared_steps < 0.4, (sharp_steps, smeared_steps)  # 0.90, 0.27
    # 10 pixels clear of any edge (the cube, the table's own border against no hit) a point moves by less
    # than 0.1 mm (a plane's depth is not linear across the image; the Kinect sigma there is 1.5 mm)
    table = sharp.object == -1
    image = np.zeros((240, 320), bool)
    image[sharp.pixels[table, 1], sharp.pixels[table, 0]] = True
    inner = ndimage.binary_erosion(image, iterations=10, border_value=0)[sharp.pixels[:, 1], sharp.pixels[:, 0]]
    assert inner.sum() > 500
    assert np.abs(smeared.points[inner] - sharp.points[inner]).max() < 1e-4
    for bad in (-1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="edge_smear_px"):
            scan_mesh(cube, CUBE_F, edge_smear_px=bad, **view)


def test_edge_keep_smooths_across_small_depth_steps_only():
    sharp = scan_mesh(SMALL_CUBE, CUBE_F, **EDGE_VIEW)
    # keep 0: no step is small enough, every hit stays where it was
    assert np.allclose(scan_mesh(SMALL_CUBE, CUBE_F, edge_smear_px=2.0, edge_keep=0.0, **EDGE_VIEW).points,
                       sharp.points, rtol=0, atol=1e-12)
    # the cube's edges against the table behind it step by more than 6 cm
    kept = _median_step_share(edge_smear_px=2.0, edge_keep=0.01)
    ramped = _median_step_share(edge_smear_px=2.0, edge_keep=1.0)
    assert kept > 0.8 and ramped < 0.4, (kept, ramped)
    with pytest.raises(ValueError, match="edge_keep"):
        scan_mesh(SMALL_CUBE, CUBE_F, edge_smear_px=2.0, edge_keep=-1.0, **EDGE_VIEW)
