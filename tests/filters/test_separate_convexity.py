# SPDX-License-Identifier: BSD-3-Clause
"""separate(split="convexity"): touching and stacked boxes come apart where distance alone cannot."""

import numpy as np

from symfilter.filters import separate
from symfilter.filters._segment import convex_edges, merge_small, merge_unreliable, patch_normals
from symfilter.plugin import Cloud
from synthetic import visible_faces

CAMERA = np.array([3.0, 2.5, 2.0])


def scene(*boxes, spacing=0.01, noise=0.0005, seed=0):
    """A table z = 0 with boxes on it; returns the cloud and the (n,) box number (-1 = table)."""
    u, v = np.meshgrid(np.arange(-0.5, 1.5, spacing), np.arange(-0.5, 1.5, spacing))
    table = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    faces = [visible_faces(*box, spacing) for box in boxes]
    owner = np.concatenate([np.full(len(table), -1)] + [np.full(len(f), i) for i, f in enumerate(faces)])
    points = np.concatenate([table, *faces])
    # a box hides whatever lies inside it or on its faces (where another box touches it)
    hidden = np.zeros(len(points), bool)
    for i, (low, high) in enumerate(boxes):
        inside = np.all((points >= np.asarray(low) - 1e-6) & (points <= np.asarray(high) + 1e-6), axis=1)
        hidden |= inside & (owner != i)
    points = points + np.random.default_rng(seed).normal(0, noise, points.shape)
    return Cloud(points[~hidden], viewpoint=CAMERA), owner[~hidden]


def best_iou(layers, truth, count):
    objects = [layer for layer in layers if layer.role == "object"]
    scores = []
    for box in range(count):
        members = truth == box
        scores.append(max(((members[layer.attrs["point_id"]]).sum()
                           / (members.sum() + len(layer) - members[layer.attrs["point_id"]].sum()))
                          for layer in objects))
    return scores


def with_ids(cloud):
    return cloud.with_attrs(point_id=np.arange(len(cloud)))


def test_a_box_on_a_box_comes_apart_by_convexity_only():
    cloud, truth = scene(((0.0, 0.0, 0.0), (0.6, 0.5, 0.3)), ((0.15, 0.1, 0.3), (0.45, 0.4, 0.6)))
    by_distance = separate(with_ids(cloud), min_cluster_size=200)
    assert sum(layer.role == "object" for layer in by_distance) == 1
    layers = separate(with_ids(cloud), split="convexity", min_cluster_size=200)
    assert [layer.name for layer in layers if layer.role == "object"] == ["object-00", "object-01"]
    assert min(best_iou(layers, truth, 2)) > 0.9


def test_touching_boxes_come_apart():
    cloud, truth = scene(((0.0, 0.0, 0.0), (0.4, 0.4, 0.3)), ((0.4, 0.05, 0.0), (0.7, 0.35, 0.45)))
    layers = separate(with_ids(cloud), split="convexity", min_cluster_size=200)
    assert sum(layer.role == "object" for layer in layers) == 2
    assert min(best_iou(layers, truth, 2)) > 0.9
    assert layers[0].meta["support_plane"] == layers[-1].meta["support_plane"]


def test_convexity_split_is_repeatable_and_scale_free():
    cloud, _ = scene(((0.0, 0.0, 0.0), (0.6, 0.5, 0.3)), ((0.15, 0.1, 0.3), (0.45, 0.4, 0.6)))
    first = separate(cloud, split="convexity", min_cluster_size=200)
    again = separate(cloud, split="convexity", min_cluster_size=200)
    scaled = separate(cloud.replace(points=cloud.points * 1000.0, viewpoint=CAMERA * 1000.0), split="convexity",
                      min_cluster_size=200)
    assert [len(a) for a in first] == [len(b) for b in again] == [len(c) for c in scaled]
    assert all(np.array_equal(a.points, b.points) for a, b in zip(first, again))


def test_concave_crease_is_cut_and_convex_edge_kept():
    centroids = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.0, 0, 0.1]])
    up, side = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    # floor (up) meeting a wall behind it (facing +x): concave; a box top (up) over its front face: convex
    concave = convex_edges(np.array([[0.1, 0, 0], [0.0, 0, 0.1]]), np.array([up, side]), np.array([[0, 1]]),
                           concavity_deg=10, smoothness=3, voxel=0.05, seed=0.1)
    convex = convex_edges(np.array([[0.0, 0, 0.1], [0.1, 0, 0.0]]), np.array([up, side]), np.array([[0, 1]]),
                          concavity_deg=10, smoothness=3, voxel=0.05, seed=0.1)
    flat = convex_edges(centroids[:2], np.array([up, up]), np.array([[0, 1]]), concavity_deg=10, smoothness=3,
                        voxel=0.05, seed=0.1)
    assert concave.tolist() == [False] and convex.tolist() == [True] and flat.tolist() == [True]


def test_small_segments_join_their_heaviest_neighbour():
    # segments: 0 (weight 10) - 1 (1) - 2 (5) - 3 (1, isolated); the light ones join the heaviest neighbour
    labels = np.array([0, 1, 2, 3])
    pairs = np.array([[0, 1], [1, 2]])
    merged = merge_small(labels, pairs, np.array([10.0, 1.0, 5.0, 1.0]), min_size=6)
    assert merged.tolist() == [0, 0, 0, 3]


def test_row_ids_number_rows_as_unique_over_rows_does():
    from symfilter.filters._segment import row_ids

    rows = np.random.default_rng(2).integers(0, 7, (500, 3))
    assert np.array_equal(row_ids(rows), np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1))
    huge = np.array([[2**40, 0, 2**30], [0, 2**40, 1], [2**40, 0, 2**30]])  # the key would overflow
    assert row_ids(huge).tolist() == [1, 0, 1]


def test_the_inner_bottom_of_a_pot_at_table_height_goes_with_the_pot():
    spacing, radius = 0.01, 0.3
    u, v = np.meshgrid(np.arange(-1, 1, spacing), np.arange(-1, 1, spacing))
    flat = np.c_[u.ravel(), v.ravel()]
    distance = np.linalg.norm(flat, axis=1)
    table = np.c_[flat[distance > radius + 0.08], np.zeros((distance > radius + 0.08).sum())]
    bottom = np.c_[flat[distance < radius - 0.08], np.full((distance < radius - 0.08).sum(), 0.004)]
    angle, height = np.meshgrid(np.arange(0, 2 * np.pi, spacing / radius), np.arange(0, 0.3, spacing))
    wall = np.c_[radius * np.cos(angle.ravel()), radius * np.sin(angle.ravel()), height.ravel()]
    noise = np.random.default_rng(3).normal(0, 0.001, (len(table) + len(bottom) + len(wall), 3))
    cloud = Cloud(np.r_[table, bottom, wall] + noise, viewpoint=(0.0, -1.5, 2.0))
    layers = separate(cloud.with_attrs(part=np.r_[np.zeros(len(table)), np.ones(len(bottom)), np.full(len(wall), 2)]
                                       .astype(np.int32)), split="convexity", min_cluster_size=200)
    objects = [layer for layer in layers if layer.role == "object"]
    in_objects = np.concatenate([layer.attrs["part"] for layer in objects])
    assert np.count_nonzero(in_objects == 1) > 0.9 * len(bottom)  # regained, not left in the support
    support = next(layer for layer in layers if layer.role == "support")
    assert np.count_nonzero(support.attrs["part"] == 0) > 0.95 * len(table)
    # a concave crease parts the inner bottom from the wall (mOSD labels it a part of its own): one object
    inner = max(objects, key=lambda layer: np.count_nonzero(layer.attrs["part"] == 1))
    assert np.count_nonzero(inner.attrs["part"] == 1) > 0.9 * len(bottom)



def test_the_support_plane_is_the_same_in_every_call_of_a_process(shared_data):
    # open3d's seeded segment_plane gave another plane after some calls in a process than in the first
    # ones (learn26: the third of four calls), and the object layers changed with it
    import subprocess
    import sys

    code = ("import sys\n"
            "from symfilter.filters import separate\n"
            "from symfilter.plugin.io import load_scan\n"
            "cloud = load_scan(sys.argv[1])\n"
            "runs = [separate(cloud, split='convexity', min_cluster_size=300) for _ in range(4)]\n"
            "planes = [layers[0].meta['support_plane'] for layers in runs]\n"
            "sizes = [[len(layer) for layer in layers] for layers in runs]\n"
            "print(all(p == planes[0] for p in planes), all(s == sizes[0] for s in sizes))\n")
    scan = shared_data / "real-scans" / "mosd-learn" / "learn26.pcd"
    done = subprocess.run([sys.executable, "-c", code, str(scan)], capture_output=True, text=True, timeout=300)
    assert done.stdout.split() == ["True", "True"], done.stdout + done.stderr


def test_flat_clusters_part_what_a_gap_parts_and_join_dense_points():
    import sys

    module = sys.modules["symfilter.filters.separate"]
    u, v = np.meshgrid(np.arange(0, 1, 0.01), np.arange(0, 1, 0.01))
    flat = np.c_[u.ravel(), v.ravel()]
    ring = np.hypot(*(flat - 0.5).T)
    flat = flat[(ring < 0.2) | (ring > 0.3)]  # a disc inside a wider ring of empty table
    labels = module.flat_clusters(flat, 0.05)
    exact = module.euclidean_clusters(np.c_[flat, np.zeros(len(flat))], 0.05, cells_per_tolerance=2)
    assert len(np.unique(labels)) == len(np.unique(exact)) == 2
    assert len(np.unique(np.c_[labels, exact], axis=0)) == 2  # the same partition
    assert module.flat_clusters(flat, 0.2).max() == 0  # the gap of 0.1 is less than 0.2
    assert module.flat_clusters(flat * 1e4, 0.05, max_cells=1000) is None


def test_sampled_ransac_finds_the_dominant_plane_the_same_way_every_time():
    import sys

    module = sys.modules["symfilter.filters.separate"]
    rng = np.random.default_rng(5)
    plane = np.c_[rng.uniform(-1, 1, (30000, 2)), rng.normal(0, 0.002, 30000)]
    clutter = rng.uniform(-1, 1, (10000, 3))
    points = np.r_[plane, clutter]
    model, inliers = module.fit_plane_sampled(points, 0.01, 1000, 0)
    assert abs(model[2]) > 0.9999 and abs(model[3]) < 1e-3
    assert inliers[:30000].mean() > 0.99 and inliers[30000:].mean() < 0.02
    again = module.fit_plane_sampled(points, 0.01, 1000, 0)
    assert np.array_equal(model, again[0]) and np.array_equal(inliers, again[1])


def test_a_slightly_concave_connection_counts_as_convex_within_the_tolerance():
    from symfilter.filters._segment import convexity_segments

    up = np.array([0, 0, 1.0])
    bend = np.radians(4.0)  # the normals turn towards each other by 4 degrees along the connection
    normals = np.array([[np.sin(bend / 2), 0, np.cos(bend / 2)], [-np.sin(bend / 2), 0, np.cos(bend / 2)]])
    centroids = np.array([[0.0, 0, 0], [0.1, 0, 0]])
    kept = [convex_edges(centroids, normals, np.array([[0, 1]]), concavity_deg=2, smoothness=3, voxel=0.05,
                         seed=0.1, convex_tolerance_deg=tolerance).tolist() for tolerance in (0.0, 6.0)]
    assert kept == [[False], [True]]
    # a trough bending by about 4 degrees per patch: one surface under the default tolerance only
    angle = np.arange(-0.6, 0.6, 0.004)
    u, y = np.meshgrid(angle, np.arange(0, 0.3, 0.004))
    trough = np.c_[np.sin(u.ravel()), y.ravel(), 1.0 - np.cos(u.ravel())] * 0.8
    labels = [convexity_segments(trough, voxel=0.06, viewpoint=np.array([0.0, 0.15, 3.0]), up=up,
                                 concavity_deg=2.0, **tolerance)
              for tolerance in ({"convex_tolerance_deg": 0.0}, {})]
    assert labels[0].max() > 0 and labels[1].max() == 0


def test_join_revolved_makes_a_can_whole(shared_data, tmp_path):
    # the benchmark's soup can (tuning half) on its table, view 3: the convexity split cuts a piece off
    # (3511 + 555 points); together they turn about one upright axis, which symmetry-complete's rotation
    # accepts: one object of 4066 points. (The small cup 065-b's inner wall, 244 points seen through its
    # opening, was the example here until strips seen edge-on joined their neighbour.)
    from benchmarks.cases import find_objects, make_cases, prepare_case

    objects, _ = find_objects(["005_tomato_soup_can"], shared=shared_data / "meshes", note=lambda _: None)
    case = make_cases(objects, views=[3], conditions=["clean"])[0]
    with np.load(prepare_case(case, str(tmp_path))["file"]) as data:
        cloud = Cloud(data["points"], viewpoint=np.zeros(3))
    parts = [len(c) for c in separate(cloud, split="convexity", min_cluster_size=220) if c.role == "object"]
    whole = [len(c) for c in separate(cloud, split="convexity", min_cluster_size=220, join_revolved=True)
             if c.role == "object"]
    assert len(parts) == 2 and whole == [sum(parts)]


def test_join_revolved_keeps_two_touching_cans_apart():
    # side by side, two cans' walls meet no common upright axis (measured: 3800 + 3316 points either way)
    from symfilter.measure import scan_mesh

    sides, radius, height = 48, 0.035, 0.11
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = radius * np.c_[np.cos(angle), np.sin(angle)]
    i, j = np.arange(sides), (np.arange(sides) + 1) % sides
    can_v = np.vstack([np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height)], [[0, 0, height]]])
    can_f = np.vstack([np.c_[np.full(sides, 2 * sides), sides + i, sides + j], np.c_[i, j, sides + j],
                       np.c_[i, sides + j, sides + i]])
    table_v = np.array([[-0.3, -0.3, 0], [0.4, -0.3, 0], [0.4, 0.3, 0], [-0.3, 0.3, 0]], float)
    v = np.vstack([can_v, can_v + [2 * radius + 0.003, 0, 0], table_v])  # 3 mm apart: the split parts them
    f = np.vstack([can_f, can_f + len(can_v), [[0, 1, 2], [0, 2, 3]] + 2 * np.array(len(can_v))])
    scan = scan_mesh(v, f, distance=0.8, azimuth_deg=120.0, elevation_deg=40.0, seed=1)
    cloud = Cloud(scan.points, viewpoint=scan.camera_position)
    for join in (False, True):
        objects = [c for c in separate(cloud, split="convexity", min_cluster_size=100, join_revolved=join)
                   if c.role == "object"]
        assert len(objects) == 2 and abs(len(objects[0]) - len(objects[1])) < 0.3 * len(objects[0])


def test_join_revolved_on_a_bare_table_leaves_it_whole():
    # all points on one plane: nothing stands on it, so there is nothing to join (it once fitted
    # normals to zero points and raised)
    rng = np.random.default_rng(0)
    cloud = Cloud(np.c_[rng.uniform(-0.3, 0.3, (5000, 2)), np.full(5000, 1.0)], viewpoint=np.zeros(3))
    layers = separate(cloud, split="convexity", min_cluster_size=220, join_revolved=True)
    layers = layers if isinstance(layers, list) else [layers]
    assert len(layers) == 1 and len(layers[0]) == 5000
    assert "nothing separated" in layers[0].meta["report"]["warnings"][-1]


def test_segments_seen_edge_on_join_their_heaviest_reliable_neighbour():
    # segments 0 (heavy, reliable), 1 (light, reliable), 2 and 3 (edge-on strips; 3 touches only 2 and 1)
    labels = np.array([0, 0, 0, 1, 2, 2, 3])
    pairs = np.array([[0, 4], [3, 4], [5, 6], [6, 3]])
    sizes = np.ones(7)
    unreliable = np.array([False, False, False, False, True, True, True])
    merged = merge_unreliable(labels, pairs, sizes, unreliable)
    assert merged[4] == merged[5] == 0  # the heaviest reliable neighbour, not segment 1
    assert merged[6] == 1  # a strip touching a strip and a reliable segment: the reliable one
    assert np.array_equal(merge_unreliable(labels, pairs, sizes, np.zeros(7, bool)), labels)
    # a small reliable segment (1) that takes a strip (2) stays itself: it never moves into the heavy one (0)
    labels = np.array([0] * 10 + [1, 1] + [2] * 5)
    pairs = np.array([[9, 10], [11, 12], [12, 13], [13, 14], [14, 15], [15, 16]])
    unreliable = np.r_[np.zeros(12, bool), np.ones(5, bool)]
    assert merge_unreliable(labels, pairs, np.ones(17), unreliable).tolist() == [0] * 10 + [1] * 7
    # a chain of strips, each touching the next, all go to the one reliable segment at its end
    labels, pairs = np.arange(6), np.c_[np.arange(5), np.arange(1, 6)]
    unreliable = np.r_[False, np.ones(5, bool)]
    assert merge_unreliable(labels, pairs, np.ones(6), unreliable).tolist() == [0] * 6


def test_a_box_side_seen_edge_on_stays_with_the_box(tmp_path):
    """The benchmark's sample box on its table, view 3: its grazing side faces came apart in four pieces
    beside 21310 points (1883, 747, 308 and 243); the three seen mostly edge-on go back. A 1070-point
    strip of its top stayed apart: a row of slivers the grid cut off the top face (five points on one
    scanner row each) got arbitrary normals, 160 degrees off the face's; they now take their
    neighbourhood's, and the box is one object."""
    from benchmarks.cases import find_objects, make_cases, prepare_case

    objects, _ = find_objects(["box"], shared=None, note=lambda _: None)  # a sample mesh: no ../shared needed
    case = make_cases(objects, views=[3], conditions=["clean"])[0]
    with np.load(prepare_case(case, str(tmp_path))["file"]) as data:
        points, labels = data["points"], data["labels"]
    layers = separate(Cloud(points, viewpoint=np.zeros(3)), split="convexity", min_cluster_size=220)
    objects = [layer for layer in layers if layer.role == "object"]
    assert [len(o) for o in objects] == [24491] and sum(map(len, objects)) >= 0.99 * (labels >= 0).sum()


def test_a_patch_of_points_on_one_line_takes_its_neighbourhoods_normal():
    # a flat face (z = 1) in 16 patches, and a sliver patch: five points along one scanner row, whose
    # least principal axis is whatever the noise makes it (here y, 90 degrees off the face's normal)
    grid = np.stack(np.meshgrid(np.arange(20) * 0.01, np.arange(20) * 0.01), axis=-1).reshape(-1, 2)
    row = np.c_[0.2 + 0.01 * np.arange(5), 0.1 + 1e-7 * (np.arange(5) % 2), 1.0 + 1e-4 * (np.arange(5) % 2)]
    points = np.r_[np.c_[grid, np.ones(len(grid))], row]
    voxel_of = np.r_[(grid[:, 0] // 0.05) * 4 + grid[:, 1] // 0.05, np.full(5, 16)].astype(np.int64)
    centroids = np.stack([np.bincount(voxel_of, points[:, k]) for k in range(3)], axis=1) / np.bincount(voxel_of)[:, None]
    args = (points, voxel_of, centroids, np.array([0.1, 0.1, 0.0]), np.array([0.0, 0.0, -1.0]), 0.15)
    assert abs(patch_normals(*args)[16, 2]) < 0.1  # its own points: a normal along the face
    normals = patch_normals(*args, min_spread=0.003)
    assert np.allclose(np.abs(normals[:, 2]), 1.0, atol=1e-3)
    assert abs(patch_normals(*args, min_spread=0.00001)[16, 2]) < 0.1  # spread across the row 5e-5 > limit
