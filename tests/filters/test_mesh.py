# SPDX-License-Identifier: BSD-3-Clause
"""mesh on a sphere sample and on a completed box (all 6 faces, 3 of them synthesized)."""

import doctest
import importlib

import numpy as np
import pytest

from symfilter.filters.mesh import mesh
from symfilter.plugin import Cloud

# the package attribute of the same name is the filter, not the module
module = importlib.import_module("symfilter.filters.mesh")

METHODS = ["naive", "ball-pivoting", "poisson", "alpha", "convex-hull"]
HALF = np.array([1.0, 0.75, 0.5])


def sphere(n: int = 2000, normals: bool = False, viewpoint=None) -> Cloud:
    points = np.random.default_rng(0).normal(size=(n, 3))
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    return Cloud(points, normals=points if normals else None, name="sphere", viewpoint=viewpoint)


def completed_box(spacing: float = 0.1) -> Cloud:
    """A 2 x 1.5 x 1 box's six faces, the three facing away from +x+y+z marked synthesized."""
    points, normals, synthesized = [], [], []
    for axis in range(3):
        u, w = [a for a in range(3) if a != axis]
        grid = np.meshgrid(np.arange(-HALF[u] + spacing / 2, HALF[u], spacing),
                           np.arange(-HALF[w] + spacing / 2, HALF[w], spacing), indexing="ij")
        for sign in (1, -1):
            face = np.zeros((grid[0].size, 3))
            face[:, u], face[:, w], face[:, axis] = grid[0].ravel(), grid[1].ravel(), sign * HALF[axis]
            normal = np.zeros_like(face)
            normal[:, axis] = sign
            points.append(face), normals.append(normal), synthesized.append(np.full(len(face), sign < 0))
    return Cloud(np.concatenate(points), normals=np.concatenate(normals), name="box", viewpoint=[4, 3.5, 3],
                 attrs={"synthesized": np.concatenate(synthesized).astype(np.uint8),
                        "object": np.full(sum(map(len, points)), 3, dtype=np.int32)})


@pytest.mark.parametrize("method", METHODS)
def test_every_method_returns_a_mesh_with_transferred_attributes(method):
    cloud = completed_box()
    out = mesh(cloud, method=method)
    assert out.is_mesh and len(out.faces) > 10
    assert out.normals is not None and len(out.normals) == len(out.points)
    assert set(out.attrs) == {"synthesized", "object"}
    assert np.all(out.attrs["object"] == 3)
    # the synthesized (-x, -y, -z) faces keep their flag on the mesh
    behind = (out.points < -HALF + 0.05).any(axis=1) & ~(out.points > HALF - 0.05).any(axis=1)
    assert np.all(out.attrs["synthesized"][behind] == 1)
    report = out.meta["report"]
    assert (report["method"], report["vertices"], report["faces"]) == (method, len(out), len(out.faces))
    assert out.name == "box" and out.meta.get("report") is report


@pytest.mark.parametrize("method", ["poisson", "ball-pivoting"])
def test_sphere_vertices_lie_on_the_sphere(method):
    out = mesh(sphere(), method=method)
    radius = np.linalg.norm(out.points, axis=1)
    assert np.abs(radius - 1.0).max() < 0.02
    assert len(out.faces) > 2000
    assert out.meta["report"]["normals"] == "estimated, outward from the centroid"


def test_estimated_normals_of_a_scan_face_the_viewpoint():
    scan = sphere(viewpoint=[0.0, 0.0, 5.0])
    scan = scan.select(scan.points[:, 2] > 0.5)  # the cap the camera sees
    out = mesh(scan, method="ball-pivoting")
    assert out.meta["report"]["normals"] == "estimated, towards the viewpoint"
    assert np.mean(np.einsum("ij,ij->i", out.normals, scan.viewpoint - out.points) > 0) > 0.99


def test_estimated_normals_of_a_completed_cloud_point_outward():
    cloud = sphere(viewpoint=[0.0, 0.0, 5.0])
    cloud = cloud.with_attrs(synthesized=np.ones(len(cloud), dtype=np.uint8))
    out = mesh(cloud, method="ball-pivoting")
    assert out.meta["report"]["normals"] == "estimated, outward from the centroid"
    assert np.mean(np.einsum("ij,ij->i", out.normals, out.points) > 0) > 0.99
    assert out.meta["report"]["watertight"]


def test_poisson_is_deterministic():
    first, second = mesh(sphere(normals=True), method="poisson"), mesh(sphere(normals=True), method="poisson")
    assert np.array_equal(first.points, second.points)
    assert np.array_equal(first.faces, second.faces)


def test_convex_hull_of_a_box_is_watertight():
    report = mesh(completed_box(), method="convex-hull").meta["report"]
    assert report["watertight"] and report["boundary_edges"] == 0


@pytest.mark.parametrize("cloud, why", [
    (Cloud(np.zeros((3, 3))), "too few"),
    (Cloud(np.c_[np.random.default_rng(1).random((50, 2)), np.zeros(50)]), "failed"),
])
def test_degenerate_input_is_returned_unchanged_with_a_warning(cloud, why):
    out = mesh(cloud, method="convex-hull")
    assert np.array_equal(out.points, cloud.points) and out.faces is None
    assert any(why in w for w in out.meta["report"]["warnings"])


def test_golden_box_ball_pivoting(golden):
    golden.check("mesh/box-ball-pivoting", [mesh(completed_box(), method="ball-pivoting")], geometry=True)


def test_golden_box_ball_pivoting_can_fail(golden):
    out = mesh(completed_box(), method="ball-pivoting")
    fewer = out.replace(faces=out.faces[:-2])  # same vertices, two triangles fewer
    with pytest.raises(AssertionError, match="faces_per_part"):
        golden.compare("mesh/box-ball-pivoting", [fewer], geometry=True)


def test_golden_sphere_poisson(golden):
    golden.check("mesh/sphere-poisson", [mesh(sphere(normals=True), method="poisson")], rel_tol=1e-5,
                 geometry=True)


def test_golden_sphere_poisson_can_fail(golden):
    out = mesh(sphere(normals=True), method="poisson")
    points = out.points.copy()
    points[0] *= 1.01  # one vertex pushed 1 % out: counts, bbox and centroid barely change
    with pytest.raises(AssertionError, match="geometry"):
        golden.compare("mesh/sphere-poisson", [out.replace(points=points)], rel_tol=1e-5, geometry=True)


def test_docstring_examples():
    outcome = doctest.testmod(module)
    assert outcome.attempted > 0 and outcome.failed == 0


@pytest.mark.parametrize("method", ["naive", "alpha"])
def test_alpha_shapes_of_exactly_coplanar_samples_have_the_input_points_as_vertices(method):
    # Qhull triangulates a jittered copy (exactly coplanar faces slow it a hundredfold); the mesh is on the points
    from scipy.spatial import cKDTree

    cloud = completed_box(0.05)
    out = mesh(cloud, method=method, alpha=0.1)
    assert len(out.faces) > 1000
    assert cKDTree(cloud.points).query(out.points)[0].max() < 1e-7 * 3  # Open3D's VTK pass rounds to float32
    assert np.array_equal(out.faces, mesh(cloud, method=method, alpha=0.1).faces)


def test_a_repeated_point_is_one_vertex():
    points = completed_box(0.05).points
    out = mesh(Cloud(np.r_[points, points[:500]]))
    assert len(out.faces) > 1000 and len(np.unique(out.points, axis=0)) == len(out.points)
