# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/realsense_truth.py: a mesh registered to a depth frame comes back at the pose it was seen in."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
truth = importlib.import_module("benchmarks.realsense_truth")

INTRINSICS = (300.0, 300.0, 160.0, 120.0)
GRID = (320, 240)


def _l_shape() -> tuple[np.ndarray, np.ndarray]:
    """An L of two boxes (metres): a 16 x 8 x 4 cm slab with a 4 x 8 x 8 cm post on one end (arms of 16
    and 12 cm: no symmetry but across its thickness, which maps its surface onto itself)."""
    import open3d as o3d

    slab = o3d.geometry.TriangleMesh.create_box(0.16, 0.08, 0.04)
    post = o3d.geometry.TriangleMesh.create_box(0.04, 0.08, 0.08)
    post.translate((0.0, 0.0, 0.04))
    shape = slab + post
    return np.asarray(shape.vertices, dtype=np.float64), np.asarray(shape.triangles, dtype=np.int64)


def _frame(vertices, faces, pose, plane):
    """Ray-cast the posed mesh on its table: camera-frame points (n, 3) and their pixels (n,)."""
    import open3d as o3d

    normal, offset = plane[:3], plane[3]
    posed = vertices @ pose[:3, :3].T + pose[:3, 3]
    # the table: a large square in the plane, around the object
    centre = posed.mean(axis=0) - (posed.mean(axis=0) @ normal + offset) * normal
    a = np.cross(normal, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    corners = centre + 2.0 * np.array([-a - b, a - b, a + b, -a + b])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(posed.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    scene.add_triangles(o3d.core.Tensor(corners.astype(np.float32)), o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32)))
    fx, fy, cx, cy = INTRINSICS
    v, u = np.mgrid[0:GRID[1], 0:GRID[0]]
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u, float)], axis=-1).reshape(-1, 3)
    hit = scene.cast_rays(o3d.core.Tensor(np.c_[np.zeros_like(rays), rays].astype(np.float32)))["t_hit"].numpy()
    seen = np.isfinite(hit)
    return rays[seen] * hit[seen, None], np.flatnonzero(seen)


def test_register_recovers_the_pose_of_an_l_shape_on_a_table():
    vertices, faces = _l_shape()
    plane = np.array([0.0, -np.cos(np.radians(35)), -np.sin(np.radians(35)), 0.0])
    plane[3] = -plane[:3] @ np.array([0.0, 0.25, 0.8])  # a point of the table, 0.8 m ahead and below
    # lay the L on its side (mesh y onto the plane's normal), turned 150 degrees about it: no single
    # start of the search is near that pose
    rotation = truth._axis_rotation(plane[:3], np.radians(150.0)) @ truth._turn_onto(np.array([0, 1.0, 0]), plane[:3])
    pose = np.eye(4)
    pose[:3, :3] = rotation
    on_table = np.array([0.03, 0.25, 0.8])
    on_table -= (on_table @ plane[:3] + plane[3]) * plane[:3]
    pose[:3, 3] = on_table - rotation @ np.array([0.08, 0.0, 0.04])
    points, pixels = _frame(vertices, faces, pose, plane)
    centre = pose[:3, :3] @ np.array([0.08, 0.04, 0.04]) + pose[:3, 3]
    mark = (centre[0] / centre[2] * INTRINSICS[0] + INTRINSICS[2], centre[1] / centre[2] * INTRINSICS[1] + INTRINSICS[3])
    found, stats = truth.register(points, pixels, GRID, INTRINSICS, plane, mark, vertices, faces)
    from symfilter.measure.metrics import surface_distances
    from symfilter.measure.scanner import sample_surface

    samples = sample_surface(vertices, faces, n=4000, seed=1)
    moved = samples @ found[:3, :3].T + found[:3, 3]
    off = surface_distances(moved, vertices @ pose[:3, :3].T + pose[:3, 3], faces)
    assert np.median(off) < 1e-3 and np.percentile(off, 95) < 3e-3, (np.median(off), np.percentile(off, 95))
    assert stats["inliers"] > 0.9 and stats["seen_empty"] < 0.01 and stats["below_table"] < 0.01, stats
    # the score tells a wrong pose: the L turned half a turn about the table's normal puts its post
    # where the camera saw the slab
    wrong = found.copy()
    wrong[:3, :3] = truth._axis_rotation(plane[:3], np.pi) @ found[:3, :3]
    wrong[:3, 3] = centre + truth._axis_rotation(plane[:3], np.pi) @ (found[:3, 3] - centre)
    frame = truth._Frame(points, pixels, GRID, INTRINSICS)
    from scipy.spatial import cKDTree

    right_score, _ = truth._fit(found, samples, points, cKDTree(samples), frame, plane)
    wrong_score, wrong_stats = truth._fit(wrong, samples, points, cKDTree(samples), frame, plane)
    assert wrong_score < right_score - 0.2 and wrong_stats["seen_empty"] > 0.05, (right_score, wrong_stats)


def test_the_committed_poses_name_every_mesh_object_of_every_frame():
    poses = json.loads(truth.POSES.read_text())
    marks = json.loads(truth.MARKS.read_text())
    assert set(poses) == set(marks)
    for frame, objects in poses.items():
        assert set(objects) == {name for name in truth.MESHES if name in marks[frame]}
        for name, entry in objects.items():
            pose = np.asarray(entry["pose"])
            assert pose.shape == (4, 4) and np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-5)
            assert 0.3 < pose[2, 3] < 2.0, (frame, name)  # in front of the camera, at table range



def test_markdown_sums_the_objects_apart():
    rows = [{"frame": "0", "object": "box", "layer": "object-00", "apart": True, "completed": True, "fit_median_mm": 1.5,
             "fit_seen_empty": 0.01, "scan_f": 0.5, "chain_f": 0.7, "scan_cd": 0.03, "chain_cd": 0.02,
             "chain_precision": 0.9},
            {"frame": "0", "object": "can", "layer": "object-01", "apart": True, "completed": False, "fit_median_mm": 1.2,
             "fit_seen_empty": 0.0, "scan_f": 0.4, "chain_f": 0.4, "scan_cd": 0.04, "chain_cd": 0.04,
             "chain_precision": 0.8},
            {"frame": "0", "object": "drill", "layer": None, "apart": False, "completed": False, "fit_median_mm": 1.9,
             "fit_seen_empty": 0.1}]
    text = truth.markdown(rows, "chain.mlx")
    assert "| apart | 2 | 0.450 | 0.550 | +0.200 | 1 / 0 |" in text
    assert "| apart and completed | 1 | 0.500 | 0.700 | +0.200 | 1 / 0 |" in text
    assert "| 0 | drill | none | no | no | – | – |" in text


def test_mesh_mirrors_finds_a_boxs_three_mid_planes():
    import open3d as o3d

    from symfilter.measure.scanner import sample_surface

    box = o3d.geometry.TriangleMesh.create_box(0.3, 0.2, 0.1)
    samples = sample_surface(np.asarray(box.vertices), np.asarray(box.triangles), n=8000, seed=0)
    planes = truth.mesh_mirrors(samples, count=3, directions=2000)
    normals = np.abs(np.array([n for n, _, _ in planes]))
    # the three axes, each within 3 degrees (2000 normals lie about 2.6 degrees apart), through the centre
    assert sorted(np.argmax(normals, axis=1).tolist()) == [0, 1, 2] and normals.max(axis=1).min() > np.cos(np.radians(3))
    for n, d, error in planes:
        assert abs(n @ [0.15, 0.1, 0.05] + d) < 1e-3 and error < 0.02
    # a plane across a corner is no mirror: its error is many times theirs
    corner = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    probe = samples[::8]
    mirrored = probe - 2 * ((probe - [0.15, 0.1, 0.05]) @ corner)[:, None] * corner
    from scipy.spatial import cKDTree

    diagonal = np.linalg.norm(np.ptp(samples, axis=0))
    assert cKDTree(samples).query(mirrored)[0].mean() / diagonal > 3 * max(e for _, _, e in planes)
