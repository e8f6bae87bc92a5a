# SPDX-License-Identifier: BSD-3-Clause
"""symmetry-complete: virtual Kinect scans of known shapes at real scale, goldens on the samples."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters import symmetry_complete, voxelize
from symfilter.measure import evaluate, sample_surface, scan_mesh, visible_mask
from symfilter.plugin import Cloud, rel
from symfilter.plugin.io import load_scan

module = importlib.import_module("symfilter.filters.symmetry_complete")
TOL = 1e-6


def box_mesh(size=(0.2, 0.1, 0.3)) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x, y, z] for x in (0, size[0]) for y in (0, size[1]) for z in (0, size[2])], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def cylinder_mesh(radius=0.04, height=0.12, sides=64) -> tuple[np.ndarray, np.ndarray]:
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = radius * np.c_[np.cos(angle), np.sin(angle)]
    v = np.vstack([np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height)], [[0, 0, 0], [0, 0, height]]])
    i, j = np.arange(sides), (np.arange(sides) + 1) % sides
    f = np.vstack([np.c_[np.full(sides, 2 * sides), j, i], np.c_[np.full(sides, 2 * sides + 1), sides + i, sides + j],
                   np.c_[i, j, sides + j], np.c_[i, sides + j, sides + i]])
    return v, f


def l_block_mesh() -> tuple[np.ndarray, np.ndarray]:
    """Two boxes of different sizes glued into an asymmetric L (no mirror, no rotation)."""
    a, fa = box_mesh((0.2, 0.08, 0.06))
    b, fb = box_mesh((0.05, 0.16, 0.17))
    return np.vstack([a, b + [0.15, 0.0, 0.0]]), np.vstack([fa, fb + len(a)])


def scan_and_score(mesh, noise="none", azimuth=30.0, elevation=35.0, **params):
    v, f = mesh
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=azimuth, elevation_deg=elevation, noise=noise, seed=3)
    done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False, **params)
    gt = sample_surface(v, f, 8192, seed=1)
    visible = visible_mask(gt, v, f, scan.camera_position)
    before = evaluate(scan.points, gt, tau=0.01, gt_visible_mask=visible, gt_mesh=(v, f))
    after = evaluate(done.points, gt, tau=0.01, gt_visible_mask=visible, gt_mesh=(v, f))
    return scan, done, before, after


def test_box_at_kinect_scale_is_completed_by_three_planes():
    scan, done, before, after = scan_and_score(box_mesh())
    assert len(done.meta["symmetry_planes"]) == 3
    assert after["fscore"] > before["fscore"] + 0.2 and after["precision"] > 0.92  # measured 0.685 -> 0.945, P 0.939
    assert after["unseen_recall"] > 0.8
    observed = done.attrs["synthesized"] == 0
    np.testing.assert_array_equal(done.points[observed], scan.points)  # observed points untouched


def test_noisy_box_still_gains():
    _, done, before, after = scan_and_score(box_mesh(), noise="kinect")
    assert after["fscore"] > before["fscore"] + 0.1


def test_cylinder_is_completed_by_its_rotation_axis():
    _, done, before, after = scan_and_score(cylinder_mesh())
    axis = np.array(done.meta["rotation_axis"]["direction"])
    assert abs(axis[2]) > 0.999  # the cylinder's axis is z
    assert after["fscore"] > before["fscore"] + 0.2 and after["precision"] > 0.9


def test_flat_unseen_base_is_closed_and_an_open_top_is_not():
    # a can seen from above: the wall runs straight into the unseen base, and the lid is seen, so
    # the base gets a disc; an open cup seen into gets no lid (space the camera saw empty) and no
    # base either (a cup may stand on a recessed foot: its seen end is open)
    v, f = cylinder_mesh()
    _, done, _, _ = scan_and_score((v, f), close_ends=True)
    assert done.meta["report"]["rotation"]["caps"] > 0
    base = done.points[(np.abs(done.points[:, 2]) < 0.003) & (np.linalg.norm(done.points[:, :2], axis=1) < 0.03)]
    assert len(base) > 50
    _, without, _, _ = scan_and_score((v, f), close_ends=False)
    assert "caps" not in without.meta["report"]["rotation"]
    open_cup = np.delete(f, np.s_[64:128], axis=0)  # the top disc's 64 triangles
    _, cup, _, _ = scan_and_score((v, open_cup), elevation=50.0)
    added = cup.points[cup.attrs["synthesized"] == 1]
    lid = added[(added[:, 2] > 0.115) & (np.linalg.norm(added[:, :2], axis=1) < 0.03)]
    assert len(lid) == 0 and cup.meta["report"]["rotation"]["caps"] == 0


def test_flat_ends_are_closed_with_a_support_plane_too():
    # a can lying on a table (axis along x): its far end is flat and unseen. The table's own axis was
    # once placed in the variable that marks a ball, so with a support plane no end was ever closed
    v, f = cylinder_mesh()
    v = v[:, [2, 1, 0]] - [0.06, 0.0, -0.04]  # axis along x, resting on z = 0
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=60.0, elevation_deg=35.0, seed=3)
    done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position, meta={"support_plane": [0, 0, 1, 0]}),
                             plane_layer=False)
    rotation = done.meta["report"]["rotation"]
    assert rotation.get("accepted") and rotation["caps"] > 0


def sphere_mesh(radius=0.05, subdivisions=3) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_sphere(radius=radius, resolution=40)
    return np.asarray(mesh.vertices) + [0.0, 0.0, radius], np.asarray(mesh.triangles)


def test_ball_is_swept_about_an_axis_across_the_view():
    # a ball's normal lines meet in its centre and fix no axis; one across the line of sight
    # sweeps the seen cap into the whole ball
    scan, done, before, after = scan_and_score(sphere_mesh(), elevation=30.0)
    assert done.meta["report"]["rotation"]["axis"] == "across the view"
    axis = np.array(done.meta["rotation_axis"]["direction"])
    sight = np.array(done.meta["rotation_axis"]["point"]) - scan.camera_position
    assert abs(axis @ sight) / np.linalg.norm(sight) < 0.05
    assert after["unseen_recall"] > 0.8 and after["precision"] > 0.9


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_noisy_ball_centre_comes_from_the_points_not_the_normals(seed):
    # Kinect depth noise tilts plane-fit normals, and their lines met 2-4 mm towards the camera on a
    # 6 cm ball; a sphere fitted to the points themselves (zero-mean noise along the rays) does not
    from symfilter.filters._rotation import ball_centre, fit_sphere_centre
    from symfilter.filters._surface import fit_surface

    v, f = sphere_mesh(radius=0.063)
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=30, noise="kinect", seed=seed)
    surface = fit_surface(scan.points, scan.camera_position, 16)
    start = ball_centre(surface.smooth, surface.normals)
    assert start is not None
    centre = fit_sphere_centre(surface.points, start)
    true = v.mean(axis=0)  # the mesh's centre (it sits on z = 0)
    assert np.linalg.norm(centre - true) < 0.001 < 0.0015 < np.linalg.norm(start - true)


def test_ball_centre_needs_normals_that_meet_in_one_point():
    from symfilter.filters._rotation import ball_centre

    rng = np.random.default_rng(0)
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    centre = np.array([0.1, -0.2, 0.9])
    assert ball_centre(centre + 0.05 * directions, directions) == pytest.approx(centre, abs=1e-9)
    angle, height = rng.uniform(0, 2 * np.pi, 2000), rng.uniform(0, 0.12, 2000)
    radial = np.c_[np.cos(angle), np.sin(angle), np.zeros(2000)]
    assert ball_centre(0.04 * radial + np.c_[np.zeros((2000, 2)), height], radial) is None  # a can's side


def test_a_nearly_flat_patch_is_no_ball_and_its_sphere_fit_stays_put():
    # a box face split off by separate's convexity split: normals nearly parallel, their lines meet
    # metres away; that centre once went to a sphere fit that ran 54-1445 m out, and the sweep about
    # it filled 24 GB (tabletop-complete on the benchmark's box view 3)
    from symfilter.filters._rotation import ball_centre, fit_sphere_centre

    rng = np.random.default_rng(1)
    flat = np.c_[rng.uniform(-0.1, 0.1, (2000, 2)), np.zeros(2000)]
    bent = flat + np.c_[np.zeros((2000, 2)), -(flat[:, 0] ** 2 + flat[:, 1] ** 2) / (2 * 3.0)]
    normals = np.c_[bent[:, 0] / 3.0, bent[:, 1] / 3.0, np.ones(2000)]  # a sphere of radius 3 m
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert ball_centre(bent, normals) is None
    far = np.array([0.0, 0.0, -3.0])
    assert np.array_equal(fit_sphere_centre(bent + rng.normal(0, 1e-3, bent.shape), far), far)


def test_axis_on_the_support_normal_gets_its_point_from_the_scan():
    # the table fixes a can's direction; its point comes from turning the scan onto itself, not
    # from the rim's noisy normals (measured with Kinect noise: 0.4 mm off the true axis)
    v, f = cylinder_mesh()
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35, noise="kinect", seed=3)
    cloud = Cloud(scan.points, viewpoint=scan.camera_position, meta={"support_plane": [0, 0, 1, 0]})
    done = symmetry_complete(cloud, plane_layer=False)
    axis = done.meta["rotation_axis"]
    assert abs(axis["direction"][2]) > 0.999
    assert np.linalg.norm(np.array(axis["point"])[:2]) < 0.002  # the true axis is x = y = 0


def test_back_plane_seen_through_the_top_is_kept():
    # a box seen nearly straight at one face and from above: through the plane between its front
    # and back only the top and a sliver of side map onto the scan (support 0.25), but consistently
    # (0.975); measured unseen recall 0.745 with it, 0.225 without
    v, f = box_mesh((0.2, 0.1, 0.15))
    v = v - [0.1, 0.05, 0.0]
    # the free-plane rules (boxes off: a box's mirrors have looser ones of their own)
    scan, done, before, after = scan_and_score((v, f), azimuth=80.0, elevation=30.0, boxes=False)
    back = [p for p in done.meta["report"]["planes"] if p.get("accepted") and p["support"] < 0.4]
    assert len(back) == 1 and back[0]["consistency"] >= 0.97 and abs(back[0]["normal"][1]) > 0.999
    assert after["unseen_recall"] > 0.7 and after["precision"] > 0.95
    strict = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False,
                               min_support=0.4, min_back_support=0.4, boxes=False)
    assert len(strict.meta["symmetry_planes"]) == len(done.meta["symmetry_planes"]) - 1


def test_a_back_plane_seen_only_through_its_rim_is_kept_by_default():
    # a tall carton-like box seen at two faces and its top: the plane between its front and back maps
    # only the rim onto the scan (support 0.18) at consistency 0.945, which the old rule (support 0.4,
    # or 0.25 at consistency 0.97) refused; measured unseen recall 0.16 -> 0.67, F 0.642 -> 0.846, P 1.00
    v, f = box_mesh((0.08, 0.06, 0.2))
    v = v - [0.04, 0.03, 0.0]
    scan, done, before, after = scan_and_score((v, f), azimuth=80.0, elevation=30.0, boxes=False)
    back = [p for p in done.meta["report"]["planes"] if p.get("accepted") and p["support"] < 0.25]
    assert len(back) == 1 and back[0]["consistency"] < 0.97
    assert after["unseen_recall"] > 0.6 and after["precision"] > 0.95
    _, old, _, old_after = scan_and_score((v, f), azimuth=80.0, elevation=30.0, min_support=0.4,
                                            boxes=False)
    assert len(old.meta["symmetry_planes"]) == len(done.meta["symmetry_planes"]) - 1
    assert old_after["unseen_recall"] < 0.3


def test_box_axes_need_two_planar_faces_near_perpendicular():
    from symfilter.filters._planes import box_axes, dominant_normals
    from symfilter.filters._surface import fit_surface

    def axes(mesh, azimuth=30.0):
        scan = scan_mesh(*mesh, distance=0.9, azimuth_deg=azimuth, elevation_deg=35.0, seed=3)
        surface = fit_surface(scan.points, scan.camera_position, 16)
        diagonal = np.linalg.norm(np.ptp(scan.points, axis=0))
        return box_axes(surface.smooth, surface.normals, dominant_normals(surface.normals), diagonal)

    found = axes(box_mesh())
    assert found is not None and np.allclose(np.sort(np.abs(found).max(axis=1)), 1.0, atol=1e-3)  # the mesh's x, y, z
    assert axes(cylinder_mesh()) is None  # one planar face (the lid) and a curved wall
    assert axes(box_mesh(), azimuth=0.0) is not None


def test_a_box_seen_low_gets_its_third_mirror_once_the_other_two_are_kept():
    # seen 20 deg from above, the mirror between the box's side faces adds too little alone (gain < 0.1)
    # and is asked again once the two others have made the hidden faces; measured F 0.988, unseen
    # recall 0.974 (boxes off: 2 planes, F 0.783, unseen recall 0.408)
    _, done, _, after = scan_and_score(box_mesh(), azimuth=30.0, elevation=20.0)
    kept = [p for p in done.meta["report"]["planes"] if p.get("accepted")]
    assert len(kept) == 3 and all(p.get("box") for p in kept)
    order = [p["normal"] for p in done.meta["symmetry_planes"]]
    assert not np.allclose(kept[0]["normal"], order[0])  # the first candidate was kept last
    assert all(np.allclose(p["normal"], order[p["kept"]]) for p in kept)  # the report names it by that number
    assert all("gain" not in p for p in done.meta["report"]["planes"] if "of kept plane" in p.get("rejected_because", ""))
    assert after["fscore"] > 0.95 and after["unseen_recall"] > 0.9
    _, free, _, free_after = scan_and_score(box_mesh(), azimuth=30.0, elevation=20.0, boxes=False, close_ends=False)
    assert len(free.meta["symmetry_planes"]) == 2 and free_after["unseen_recall"] < 0.5


def gable_carton_mesh(width=0.095, depth=0.07, height=0.19, ridge=0.03) -> tuple[np.ndarray, np.ndarray]:
    """A milk carton: walls width (x) x depth (y) x height (z) under a gable roof whose ridge runs along x."""
    gable = np.array([[-depth / 2, 0.0], [depth / 2, 0.0], [depth / 2, height], [0.0, height + ridge],
                      [-depth / 2, height]])
    i = np.arange(5)
    v = np.vstack([np.c_[np.full(5, x), gable] for x in (-width / 2, width / 2)])
    caps = np.array([[0, 1, 2], [0, 2, 4], [4, 2, 3]])
    f = np.vstack([caps[:, ::-1], caps + 5, np.c_[i, (i + 1) % 5, 5 + (i + 1) % 5], np.c_[i, 5 + (i + 1) % 5, 5 + i]])
    return v, f


def test_a_box_with_two_mirrors_gets_a_lid_where_its_walls_end_unseen():
    # a carton seen 20 deg from above, box mode off: the mirrors between its walls are kept, the one
    # across its height is not (the roof); its walls run straight into the unseen base, which gets a
    # lid, and their other end runs on into the roof, which gets none. Measured: 2 planes, 1,970 lid
    # points, all at z = 0 within 3e-5; unseen recall 0.772 -> 0.901, F 0.854 -> 0.895
    _, open_, _, open_after = scan_and_score(gable_carton_mesh(), elevation=20.0, boxes=False, close_ends=False)
    _, done, _, after = scan_and_score(gable_carton_mesh(), elevation=20.0, boxes=False)
    assert len(done.meta["symmetry_planes"]) == 2 and done.meta["report"]["lid_points"] > 1000
    lid = done.points[done.attrs["mirror"] == -3]
    assert len(lid) == done.meta["report"]["lid_points"] and np.abs(lid[:, 2]).max() < 1e-3  # the base only
    assert after["unseen_recall"] > open_after["unseen_recall"] + 0.1 and after["fscore"] > open_after["fscore"]
    assert "lid_points" not in open_.meta["report"]


def test_real_carton_gets_its_back_from_its_box_faces(shared_data):
    # milk_color.pcd: PCL's Kinect scan of a milk carton, front and side seen. The plane between its
    # front and back has violation 0.028 and consistency 0.849 (bulged edges land in front of the scan):
    # refused as a free plane (0.015, 0.9), kept as a box's; 13,704 -> 29,690 points, back face added
    scan = load_scan(shared_data / "real-scans" / "milk_color.pcd")
    cloud = Cloud(scan.points, viewpoint=np.zeros(3))
    done = symmetry_complete(cloud, plane_layer=False)
    kept = [p for p in done.meta["report"]["planes"] if p.get("accepted")]
    assert len(kept) == 2 and all(p.get("box") for p in kept)
    back = min(kept, key=lambda p: p["support"])
    assert back["violation"] > 0.015 and back["consistency"] < 0.9
    added = done.points[done.attrs["synthesized"] == 1]
    assert np.percentile(added[:, 2], 90) > np.percentile(scan.points[:, 2], 90) + 0.03  # behind the front: the back
    free = symmetry_complete(cloud, plane_layer=False, boxes=False)
    assert len(free.meta["symmetry_planes"]) == 1
    # no table shows its base: its walls end there, unseen, and get a lid (3,899 points, the base's
    # 0.107 m x 0.12 m; the gable roof goes on past the walls' top and gets none)
    lid = done.points[done.attrs["mirror"] == -3]
    assert done.meta["report"]["lid_points"] == len(lid) > 3000
    axis = np.cross(*[np.asarray(p["normal"]) for p in done.meta["symmetry_planes"]])
    heights = done.points @ axis
    assert np.ptp(lid @ axis) < 0.003 and (abs(np.median(lid @ axis) - heights.min()) < 0.003
                                           or abs(np.median(lid @ axis) - heights.max()) < 0.003)


def test_an_upright_axis_turned_far_off_a_box_is_not_swept():
    # a cracker-box-like box on a table, seen at its broad face and top, silhouette off (the table chain):
    # the axis along the table's normal, its point found by turning the scan onto itself, went 0.2-0.4 m
    # off; about so far an axis a flat face looks like a huge ring and the box was swept as a cylinder
    v, f = box_mesh((0.06, 0.16, 0.21))
    v = v - [0.03, 0.08, 0.0]
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=0.0, elevation_deg=48.0, seed=3)
    done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position, meta={"support_plane": [0, 0, 1, 0]}),
                             plane_layer=False, silhouette_free=False)
    assert "rotation_axis" not in done.meta
    assert done.meta["report"]["rotation"]["support_axis_rejected_because"] == "the axis misses the object"


def test_rotation_axis_fitted_far_off_the_object_is_not_swept():
    # a box seen at one face and its top has two families of parallel normals: the line-complex fit
    # puts an axis far away, whose rings once took all memory
    v, f = box_mesh((0.2, 0.1, 0.15))
    scan = scan_mesh(v - [0.1, 0.05, 0.0], f, distance=0.9, azimuth_deg=0.0, elevation_deg=40.0, seed=3)
    done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False)
    assert done.meta["report"]["rotation"].get("fit_rejected_because") == "the fitted axis misses the object"
    # its two mirrors and the lids on both unseen ends (the side faces) make the box, and nothing more
    assert len(done) < 6 * len(scan.points) and done.meta["report"]["lid_points"] > 0
    assert np.all(np.abs(done.points) <= [0.1 + 0.003, 0.05 + 0.003, 0.15 + 0.003]) and done.points[:, 2].min() > -0.003


def test_asymmetric_block_is_refused():
    _, done, before, after = scan_and_score(l_block_mesh(), azimuth=210.0)
    assert done.meta["symmetry_planes"] == [] and "rotation_axis" not in done.meta
    assert len(done) == len(done.points[done.attrs["synthesized"] == 0])
    assert "no symmetry accepted" in done.meta["report"]["warnings"][-1]


def test_output_stays_lean():
    scan, done, _, _ = scan_and_score(cylinder_mesh())
    assert len(done) <= 3 * len(scan.points)
    assert done.meta["report"]["points_merged"] > 0


def test_scale_free_same_planes_at_ten_times_the_size():
    v, f = box_mesh()
    small = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35)
    big = scan_mesh(v * 10, f, distance=9.0, azimuth_deg=30, elevation_deg=35)
    planes = [symmetry_complete(Cloud(s.points, viewpoint=s.camera_position), plane_layer=False)
              .meta["symmetry_planes"] for s in (small, big)]
    assert len(planes[0]) == len(planes[1]) == 3
    for a, b in zip(planes[0], planes[1]):
        assert np.allclose(a["normal"], b["normal"], atol=1e-6) and a["d"] * 10 == pytest.approx(b["d"], rel=1e-6)


def test_support_plane_closes_the_bottom():
    v, f = box_mesh()
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35)
    cloud = Cloud(scan.points, viewpoint=scan.camera_position, meta={"support_plane": [0, 0, 1, 0]})
    done = symmetry_complete(cloud, plane_layer=False)
    footprint = done.points[done.attrs["mirror"] == -2]
    assert done.meta["report"]["footprint_points"] == len(footprint)
    assert np.all(np.abs(footprint[:, 2]) < 1e-9)


def test_footprint_covers_only_where_the_object_touches():
    from symfilter.filters._output import footprint

    spacing, plane = 0.002, np.array([0.0, 0.0, 1.0, 0.0])
    box = sample_surface(*box_mesh((0.1, 0.1, 0.1)), 20000, seed=1)
    under_box = footprint(box, plane, spacing, 2 * spacing)
    assert len(under_box) > 0.8 * (0.1 / spacing) ** 2  # the whole bottom face
    assert np.all((under_box[:, :2] > -spacing) & (under_box[:, :2] < 0.1 + spacing))
    directions = np.random.default_rng(0).normal(size=(20000, 3))
    ball = 0.05 * directions / np.linalg.norm(directions, axis=1, keepdims=True) + [0, 0, 0.05]
    under_ball = footprint(ball, plane, spacing, 2 * spacing)  # measured: 290 points, radius 19 mm
    assert len(under_ball) < 0.2 * np.pi * (0.05 / spacing) ** 2  # the cap within 4 mm, not the 50 mm shadow
    assert np.all(np.linalg.norm(under_ball[:, :2], axis=1) < 0.022)
    assert len(footprint(box + [0, 0, 0.05], plane, spacing, 2 * spacing)) > 0  # a gap left by separate


def test_a_lying_hammer_gets_a_footprint_under_each_contact_not_between_them():
    """A handle (a 0.2 m cylinder lying along x) and a head block at its end touch the table apart:
    one hull over both contacts would floor the space under the raised neck between them."""
    from symfilter.filters._output import footprint

    spacing, plane = 0.002, np.array([0.0, 0.0, 1.0, 0.0])
    rng = np.random.default_rng(2)
    angle, along = rng.uniform(0, 2 * np.pi, 30000), rng.uniform(0.0, 0.2, 30000)
    handle = np.c_[along, 0.012 * np.cos(angle), 0.012 + 0.012 * np.sin(angle)]
    head = sample_surface(*box_mesh((0.03, 0.1, 0.03)), 20000, seed=3) + [0.26, -0.05, 0.0]
    neck = np.c_[rng.uniform(0.2, 0.26, 3000), rng.uniform(-0.01, 0.01, 3000), rng.uniform(0.02, 0.03, 3000)]
    under = footprint(np.vstack([handle, head, neck]), plane, spacing, 2 * spacing)
    between = (under[:, 0] > 0.2 + 3 * spacing) & (under[:, 0] < 0.26 - 3 * spacing)
    assert not between.any()  # one hull over both contacts put 240 points there (measured)
    assert np.sum(under[:, 0] >= 0.26 - spacing) > 0.8 * (0.03 / spacing) * (0.1 / spacing)  # the head's base
    assert np.all(np.abs(under[under[:, 0] < 0.2, 1]) < 0.009)  # the handle: points within 4 mm of the table


def test_deterministic():
    v, f = box_mesh()
    scan = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35, noise="kinect", seed=5)
    runs = [symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].points, runs[1].points)


def _sphere(n=2000):
    directions = np.random.default_rng(0).normal(size=(n, 3))
    return 2.0 * directions / np.linalg.norm(directions, axis=1, keepdims=True)


@pytest.mark.parametrize("points, viewpoint", [
    (np.zeros((0, 3)), np.ones(3)), (np.zeros((5, 3)), np.ones(3)), (np.zeros((100, 3)), np.ones(3)),
    (np.c_[np.linspace(0, 1, 300), np.zeros((300, 2))], np.zeros(3)),  # a line through the camera
    (_sphere(), np.zeros(3)),  # points all around the camera: no pinhole image holds them
    (np.c_[np.random.default_rng(1).random((3000, 2)) * 100 - 50, np.ones(3000)], np.zeros(3)),  # +-88 degrees
], ids=["empty", "five", "coincident", "line-through-camera", "around-camera", "very-wide"])
def test_degenerate_input_is_returned_with_a_reason(points, viewpoint):
    done = symmetry_complete(Cloud(points, viewpoint=viewpoint), plane_layer=False)
    assert len(done) == len(points) and done.meta["report"]["warnings"]
    assert done.meta["symmetry_planes"] == []


def test_docstring_example():
    assert doctest.testmod(module).failed == 0


@pytest.fixture(scope="module")
def sample_runs():
    runs = {}
    for name in ("box", "cylinder"):
        scan = load_scan(f"samples/scans/{name}.ply")
        runs[name] = symmetry_complete(scan)
    return runs


@pytest.mark.parametrize("name", ["box", "cylinder"])
def test_samples_match_golden(sample_runs, golden, name):
    result = sample_runs[name]
    layers = result if isinstance(result, list) else [result]
    coarse = [voxelize(c, voxel_size=rel(0.02)) if c.role == "object" else c for c in layers]
    golden.check(f"symmetry-complete/{name}", coarse, rel_tol=TOL, geometry=True,
                 extra={"points": [len(c) for c in layers]})


def test_samples_golden_can_fail(sample_runs, golden):
    layers = sample_runs["box"] if isinstance(sample_runs["box"], list) else [sample_runs["box"]]
    coarse = [voxelize(c, voxel_size=rel(0.02)) if c.role == "object" else c for c in layers]
    moved = [c.replace(points=c.points + [0.01, 0.0, 0.0]) for c in coarse]
    with pytest.raises(AssertionError):
        golden.compare("symmetry-complete/box", moved, rel_tol=TOL, geometry=True,
                       extra={"points": [len(c) for c in layers]})


@pytest.mark.parametrize("name, least", [("box", 0.99), ("cylinder", 0.98)])
def test_samples_stay_complete(sample_runs, name, least):
    # the 2.5-unit samples must not lose what they had (measured 0.999 and 0.991; a plane offset
    # taken from a 300-point probe's extent once cost them 0.10)
    from symfilter.plugin.io import load_scan as load

    result = sample_runs[name]
    cloud = result[0] if isinstance(result, list) else result
    mesh = load(f"samples/meshes/{name}.ply")
    gt = sample_surface(mesh.points, mesh.faces, 16384, seed=0)
    assert evaluate(cloud.points, gt, tau=0.01, gt_mesh=(mesh.points, mesh.faces))["fscore"] >= least


def test_normal_noise_predicts_the_spread_of_plane_fit_normals():
    # a flat grid at 2 mm with 0.5 mm depth noise: each 16-point fit's normal tilts by one component
    # of sd 0.052 rad, measured; the formula gives 0.055 (for the true noise)
    from symfilter.filters._surface import fit_surface, normal_noise

    grid = np.mgrid[0:0.3:0.002, 0:0.3:0.002].reshape(2, -1).T
    noisy = np.c_[grid, 0.9 + np.random.default_rng(0).normal(0.0, 0.0005, len(grid))]
    surface = fit_surface(noisy, np.zeros(3), 16)
    tilt = np.arccos(np.clip(np.abs(surface.normals[:, 2]), 0.0, 1.0))
    component = np.sqrt(np.mean(tilt**2) / 2.0)
    assert 0.85 < component / normal_noise(0.0005, 0.002, 16) < 1.15


def test_the_axis_residual_limit_grows_with_the_depth_noise_only():
    # measured: clean residual 0.003, limit 0.1201; Kinect noise (0.84 mm at 1.8 mm spacing) residual
    # 0.067, limit 0.140
    clean = scan_and_score(cylinder_mesh())[1].meta["report"]["rotation"]
    noisy = scan_and_score(cylinder_mesh(), noise="kinect")[1].meta["report"]["rotation"]
    assert clean["residual_limit"] < 0.121 and noisy["residual_limit"] > clean["residual_limit"] + 0.002
    assert noisy["residual"] > clean["residual"]


def mug_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder (radius 4 cm, 10 cm high, axis z through the origin) with a ring handle on its side."""
    import open3d as o3d

    body = o3d.geometry.TriangleMesh.create_cylinder(radius=0.04, height=0.1, resolution=64, split=8)
    body.translate([0.0, 0.0, 0.05])
    handle = o3d.geometry.TriangleMesh.create_torus(torus_radius=0.03, tube_radius=0.007, radial_resolution=40,
                                                   tubular_resolution=16)
    handle.rotate(handle.get_rotation_matrix_from_xyz((np.pi / 2, 0.0, 0.0)), center=(0.0, 0.0, 0.0))
    handle.translate([0.055, 0.0, 0.05])
    v = np.vstack([np.asarray(body.vertices), np.asarray(handle.vertices)])
    return v, np.vstack([np.asarray(body.triangles), np.asarray(handle.triangles) + len(body.vertices)])


def test_a_mug_turns_about_its_body_and_keeps_its_handle_as_seen():
    # the handle's rings are wide and do not revolve: counted over the swept surface, the agreeing rings
    # held 0.16 of it and the body was refused (then mirrored: F 0.65); counted over the observed points
    # they hold 0.91 and the body is swept alone. Measured: F 0.90, unseen recall 0.75
    _, done, before, after = scan_and_score(mug_mesh(), azimuth=220.0, elevation=45.0)
    _, swept, _, swept_after = scan_and_score(mug_mesh(), azimuth=220.0, elevation=45.0, rings_share_of="swept")
    rotation = done.meta["report"]["rotation"]
    assert rotation.get("accepted") and rotation["kept_share"] > 0.8
    assert swept.meta["report"]["rotation"]["kept_share"] < 0.8 and "rotation_axis" not in swept.meta
    added = done.points[done.attrs["synthesized"] == 1]
    assert np.percentile(np.linalg.norm(added[:, :2], axis=1), 99) < 0.043  # the body's rings, not the handle's
    assert after["fscore"] > swept_after["fscore"] + 0.1 and after["unseen_recall"] > 0.6


def test_a_balls_axes_across_the_view_are_judged_on_the_swept_surface(monkeypatch):
    # a ball has no part that does not revolve; counting observed points instead let a small chair,
    # whose normal lines nearly meet, be swept as a ball (output 8x its points)
    from symfilter.filters import _rotation

    calls = []
    judge_rings = _rotation.judge_rings

    def recording(*args):
        if len(args) == 8:  # the trials' calls, which say what they count (not ring_share's quick check)
            calls.append(args[-1])
        return judge_rings(*args)

    monkeypatch.setattr(_rotation, "judge_rings", recording)
    _, done, _, after = scan_and_score(sphere_mesh())
    assert done.meta["report"]["rotation"]["axis"] == "across the view" and after["unseen_recall"] > 0.8
    assert calls.count("swept") == 2 and calls.count("observed") >= 1  # the two axes across the view; the fit


def test_a_lid_is_bounded_by_the_box_not_by_stray_points(monkeypatch):
    # a 36-point patch 3 m off at the box's base height stretched the lid over the whole distance
    # (2.97M points, 780 MB; at 10 m a MemoryError); the lid now spans the walls' 1st-99th percentiles
    # and is never larger than the object's point count
    from symfilter.filters import _planes

    sizes = []
    wall_ends = _planes._wall_ends

    def recording(points, *args):
        lids = wall_ends(points, *args)
        sizes.extend(len(lid) / len(points) for lid, _ in lids)
        return lids

    monkeypatch.setattr(_planes, "_wall_ends", recording)
    scan = scan_mesh(*box_mesh(), distance=0.9, azimuth_deg=30.0, elevation_deg=20.0, seed=3)
    s = 0.0018
    yy, zz = np.meshgrid(np.arange(6) * s, np.arange(3) * s)
    patch = np.c_[np.full(yy.size, 3.1), 3.05 + yy.ravel(), zz.ravel() + 0.0005]
    patch = np.vstack([patch, patch + [0.0, 0.0, 3 * s + 0.0005]])
    points = np.vstack([scan.points, patch])
    done = symmetry_complete(Cloud(points, viewpoint=scan.camera_position), plane_layer=False, boxes=False)
    assert len(done) < 3 * len(points) and max(sizes, default=0.0) <= 1.0


def test_a_many_sided_prism_gets_no_box_lid():
    # a cylinder's wall, mirrored by a plane through its axis and one across it, is no box: its
    # walls facing one way span a fraction of the rectangle's side (a lid stuck out 3 mm at its corners)
    scan = scan_mesh(*cylinder_mesh(sides=32), distance=1.0, azimuth_deg=30.0, elevation_deg=35.0, seed=3)
    done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False, rotation=False)
    assert len(done.meta["symmetry_planes"]) >= 1 and not (done.attrs["mirror"] == -3).any()
