# SPDX-License-Identifier: BSD-3-Clause
"""Mesh: turn a (completed) point cloud into a triangle mesh."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from scipy.spatial import cKDTree

from symfilter.plugin import Cloud, Length, Param, register, rel

#: Ball-pivoting radii, in mean nearest-neighbour spacings (the Open3D tutorial's 1x-2x of
#: ~1.5 spacings, plus 4x to bridge the gaps of a re-voxelized completion).
BPA_RADII = (1.5, 3.0, 6.0)
#: The naive mesh is an alpha shape whose alpha is this many mean spacings.
NAIVE_ALPHA_SPACINGS = 2.0


@register(category="Remeshing, Simplification and Reconstruction", uses=("viewpoint", "attr.synthesized"))
def mesh(
    cloud: Cloud,
    *,
    method: Annotated[Literal["naive", "ball-pivoting", "poisson", "alpha", "convex-hull"], Param(
        "Surface reconstruction: 'naive' (alpha shape from 2 mean point spacings), 'ball-pivoting', "
        "screened 'poisson', 'alpha' shape with the given alpha, or 'convex-hull'.")] = "naive",
    alpha: Annotated[Length, Param(
        "'alpha': radius of the alpha shape.", range=(1e-9, 1e9), unit="model units")] = rel(0.1),
    depth: Annotated[int, Param("'poisson': octree depth.", range=(1, 12))] = 8,
    density_quantile: Annotated[float, Param(
        "'poisson': drop the vertices whose sample density is in this lowest quantile "
        "(surface invented far from the points).", range=(0.0, 1.0))] = 0.05,
    neighbours: Annotated[int, Param(
        "Neighbours for normal estimation when the cloud has none.", range=(3, 256))] = 16,
) -> Cloud:
    """Reconstruct a triangle mesh from the layer's points.

    Vertex attributes (``object``, ``synthesized``, ...) and colours come from the nearest input
    point. Missing normals are estimated from ``neighbours`` neighbours and oriented towards
    the viewpoint for a plain scan, or outward from the centroid when the cloud has synthesized
    points or no viewpoint (a completed object is seen from all sides).

    Notes
    -----
    The thesis meshed "naively" without saying how; here 'naive' is the alpha shape
    (Edelsbrunner & Muecke 1994, Open3D) with alpha = 2 mean spacings, doubled until it yields
    triangles: the Delaunay tetrahedra that fit in a small ball, no normals needed. 'ball-pivoting'
    is Bernardini et al. 1999 (Open3D) with radii of 1.5, 3 and 6 mean spacings; 'poisson' is
    screened Poisson (Kazhdan & Hoppe 2013, Open3D), single-threaded because Open3D's
    multi-threaded run is not reproducible, with low-density vertices trimmed; 'convex-hull'
    is Qhull through Open3D. The report's ``watertight`` means no boundary and no non-manifold
    edge (self-intersections are not checked).

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> cube = Cloud(np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float))
    >>> hull = mesh(cube, method="convex-hull")
    >>> len(hull.points), len(hull.faces), hull.meta["report"]["watertight"]
    (8, 12, True)
    """
    import open3d as o3d

    if len(cloud) < 4:
        return cloud.with_meta(report={"method": method, "warnings": [f"{len(cloud)} point(s): too few to mesh"]})
    spacing = float(np.mean(cKDTree(cloud.points).query(cloud.points, k=2, workers=-1)[0][:, 1]))
    report = {"method": method, "points_in": len(cloud), "mean_spacing": spacing}
    pcd = cloud.to_open3d() if not cloud.is_mesh else Cloud(cloud.points, normals=cloud.normals).to_open3d()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        if method in ("ball-pivoting", "poisson"):
            report["normals"] = _ensure_normals(pcd, cloud, neighbours)
        try:
            result = _reconstruct(o3d, pcd, method, spacing, alpha, depth, density_quantile, report)
        except RuntimeError as error:  # Qhull on flat or collinear input
            return cloud.with_meta(report={**report, "warnings": [f"{method} failed: {error}"]})
        result.remove_degenerate_triangles()
        result.remove_unreferenced_vertices()
    vertices, faces = np.asarray(result.vertices), np.asarray(result.triangles)
    if len(faces) == 0:
        return cloud.with_meta(report={**report, "warnings": [f"{method} produced no triangles"]})
    result.compute_vertex_normals()
    nearest = cKDTree(cloud.points).query(vertices, workers=-1)[1]
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    report.update(vertices=len(vertices), faces=len(faces), boundary_edges=int(np.sum(uses == 1)),
                  non_manifold_edges=int(np.sum(uses > 2)), watertight=bool(np.all(uses == 2)))
    return Cloud(vertices, normals=np.asarray(result.vertex_normals),
                 colors=None if cloud.colors is None else cloud.colors[nearest], faces=faces,
                 attrs={k: v[nearest] for k, v in cloud.attrs.items()}, name=cloud.name, role=cloud.role,
                 viewpoint=cloud.viewpoint, meta={**cloud.meta, "report": report})


def _ensure_normals(pcd, cloud: Cloud, neighbours: int) -> str:
    """Estimate normals unless every point has one; say where they came from."""
    import open3d as o3d

    if cloud.normals is not None and np.all(np.linalg.norm(cloud.normals, axis=1) > 0):
        return "input"
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbours))
    if cloud.viewpoint is not None and not np.any(cloud.attr("synthesized", 0)):
        pcd.orient_normals_towards_camera_location(cloud.viewpoint)
        return "estimated, towards the viewpoint"
    normals = np.asarray(pcd.normals)
    outward = np.einsum("ij,ij->i", normals, cloud.points - cloud.points.mean(axis=0)) >= 0
    pcd.normals = o3d.utility.Vector3dVector(np.where(outward[:, None], normals, -normals))
    return "estimated, outward from the centroid"


#: Qhull's input is jittered by this share of the bounding-box diagonal (see :func:`_tetrahedra`).
DELAUNAY_JITTER = 1e-7


def _tetrahedra(o3d, points: np.ndarray) -> tuple:
    """The Delaunay tetrahedra of the (n, 3) ``points`` as Open3D's alpha shape takes them: a TetraMesh
    and its (n,) map to the points. Qhull slows a hundredfold on exactly coplanar samples (a box's faces:
    40 s for 12k points, 0.4 s jittered), so it triangulates a copy moved by a seeded jitter of
    ``DELAUNAY_JITTER`` of the diagonal, far below any spacing; the tetrahedra index the points themselves,
    each repeated point once (as Qhull itself keeps them)."""
    from scipy.spatial import Delaunay

    first = np.sort(np.unique(points, axis=0, return_index=True)[1])
    distinct = points[first]
    diagonal = float(np.linalg.norm(np.ptp(distinct, axis=0)))
    jitter = np.random.default_rng(0).normal(scale=DELAUNAY_JITTER * max(diagonal, 1e-300), size=distinct.shape)
    simplices = Delaunay(distinct + jitter).simplices
    mesh = o3d.geometry.TetraMesh(o3d.utility.Vector3dVector(distinct),
                                  o3d.utility.Vector4iVector(simplices.astype(np.int32)))
    return mesh, first.tolist()


def _reconstruct(o3d, pcd, method: str, spacing: float, alpha: float, depth: int, quantile: float, report: dict):
    Mesh = o3d.geometry.TriangleMesh
    if method in ("naive", "alpha"):
        tetrahedra = _tetrahedra(o3d, np.asarray(pcd.points))
        shape = lambda radius: Mesh.create_from_point_cloud_alpha_shape(pcd, radius, *tetrahedra)  # noqa: E731
    if method == "naive":
        # Open3D keeps tetrahedra by circumradius: samples of a thin shell (a sphere) need an
        # alpha near the shell's radius, so double it until something is left
        diagonal = np.linalg.norm(np.ptp(np.asarray(pcd.points), axis=0))
        report["alpha"] = NAIVE_ALPHA_SPACINGS * spacing
        result = shape(report["alpha"])
        while not len(result.triangles) and report["alpha"] < diagonal:
            report["alpha"] *= 2.0
            result = shape(report["alpha"])
        return result
    if method == "alpha":
        report["alpha"] = float(alpha)
        return shape(float(alpha))
    if method == "ball-pivoting":
        radii = [r * spacing for r in BPA_RADII]
        report["radii"] = radii
        return Mesh.create_from_point_cloud_ball_pivoting(pcd, o3d.utility.DoubleVector(radii))
    if method == "poisson":
        result, density = Mesh.create_from_point_cloud_poisson(pcd, depth=depth, n_threads=1)
        density = np.asarray(density)
        low = density < np.quantile(density, quantile) if len(density) else np.zeros(0, bool)
        result.remove_vertices_by_mask(low)
        report.update(depth=depth, trimmed_vertices=int(low.sum()))
        return result
    return pcd.compute_convex_hull()[0]
