# SPDX-License-Identifier: BSD-3-Clause
"""Strip edges: mark the points whose normal differs from their neighbours' (thesis section 4.2)."""

from typing import Annotated

import numpy as np
from scipy.spatial import cKDTree

from symfilter.filters.separate import is_degenerate
from symfilter.plugin import Cloud, Param, register


def view_hemisphere(normals: np.ndarray, points: np.ndarray) -> np.ndarray:
    """A unit direction that the (unoriented) ``normals`` of a single view agree with.

    Maximises ``sum |n_i · d|`` (L1 principal direction, Kwak, IEEE TPAMI 30(9), 2008) by the
    fixed-point iteration ``d <- normalise(sum sign(n_i · d) n_i)`` from the three principal axes
    and the four diagonals between them; the sign is chosen so that the normals point away from
    the centroid on average (outwards), +z on a tie.
    """
    _, axes = np.linalg.eigh(normals.T @ normals)
    diagonals = np.array([[1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]]) / np.sqrt(3.0) @ axes.T
    starts = np.vstack([axes.T, diagonals])
    for _ in range(20):
        signs = np.sign(normals @ starts.T)
        signs[signs == 0] = 1.0
        moved = signs.T @ normals
        starts = moved / np.maximum(np.linalg.norm(moved, axis=1, keepdims=True), 1e-300)
    best = starts[np.argmax(np.abs(normals @ starts.T).sum(axis=0))]
    signs = np.where(normals @ best < 0, -1.0, 1.0)
    outward = np.sum(signs * np.einsum("ij,ij->i", normals, points - points.mean(axis=0)))
    if outward < 0 or (outward == 0 and best[2] < 0):
        best = -best
    return best


@register(category="Completion", uses=("viewpoint",), provides=("attr.edge",))
def strip_edges(
    cloud: Cloud,
    *,
    neighbours: Annotated[int, Param("Neighbours k whose normals a point's normal is compared with.",
                                     range=(1, 1024))] = 16,
    min_mean_dot: Annotated[float, Param("Smallest mean dot product of a non-edge point's normal with its "
                                         "neighbours' normals.", range=(-1.0, 1.0))] = 0.97,
    normal_neighbours: Annotated[int, Param("Neighbours used to estimate each normal (PCA).",
                                            range=(3, 1024))] = 16,
    recompute_normals: Annotated[bool, Param("Estimate normals even when the layer already has them.")] = True,
) -> Cloud:
    """Mark as edges the points whose normal differs from those of their nearest neighbours.

    No point is removed (later filters mirror the whole object): the layer comes back with
    oriented ``normals`` and ``attrs["edge"]`` (uint8, 1 = edge). With fewer than
    ``neighbours + 1`` points, or coincident or collinear points, normals are meaningless: every
    point is marked non-edge (so later filters still see all of them), normals are left as they
    were, and the report carries a warning.

    Notes
    -----
    The thesis (section 4.2): normals from PCL's normal estimation, then "the difference was
    calculated by summing the dot products of the point's normal vector and its nearest k points
    [...] k = 16 [...] all points that had an average normal dot product of 0.97 or higher [are]
    a non-edge". Normals are estimated by PCA over ``normal_neighbours`` nearest neighbours
    (open3d ``estimate_normals``, as PCL ``NormalEstimation``). PCA leaves each normal's sign
    arbitrary and a plain dot product needs consistent signs, so normals are oriented first:
    towards ``cloud.viewpoint`` when known (PCL's ``flipNormalTowardsViewpoint``; every normal of
    a single view faces its camera), else into the hemisphere most normals agree with (see
    :func:`view_hemisphere`; on a tie, outwards from the centroid, then +z). Hoppe's consistent
    propagation (open3d ``orient_normals_consistent_tangent_plane``) does the same without a
    viewpoint but takes seconds on 7 000 points. With ``recompute_normals=False`` normals the layer
    already has are used as they are. A point is not its own neighbour.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> u, v = np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1)
    >>> roof = np.r_[np.c_[u, v, np.zeros_like(u)], np.c_[np.ones_like(u) + 0.05, v, u + 0.05]]
    >>> marked = strip_edges(Cloud(roof))
    >>> int(marked.attrs["edge"].sum()) > 0, int(marked.attrs["edge"][:20].sum())
    (True, 0)
    """
    problem = is_degenerate(cloud.points, 1e-12 * max(cloud.bbox_diagonal, 1.0))
    if problem is None and len(cloud) <= neighbours:
        problem = f"{len(cloud)} points: at least neighbours + 1 = {neighbours + 1} are needed"
    if problem is not None:
        edge = np.zeros(len(cloud), dtype=np.uint8)
        report = {"points": len(cloud), "edges": 0, "non_edges": len(cloud),
                  "warnings": [f"{problem}; no point marked as edge"]}
        return cloud.replace(attrs={**cloud.attrs, "edge": edge}, meta={**cloud.meta, "report": report})

    if cloud.normals is not None and not recompute_normals:
        normals, orientation = cloud.normals, "as given"
    else:
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(normal_neighbours))
        if cloud.viewpoint is not None:
            pcd.orient_normals_towards_camera_location(cloud.viewpoint)
            orientation = "towards the viewpoint"
        else:
            direction = view_hemisphere(np.asarray(pcd.normals), cloud.points)
            pcd.orient_normals_to_align_with_direction(direction)
            orientation = f"into the hemisphere of {np.round(direction, 6).tolist()}"
        normals = np.asarray(pcd.normals).copy()

    _, neighbour_ids = cKDTree(cloud.points).query(cloud.points, k=neighbours + 1)
    mean_dot = np.einsum("nj,nkj->n", normals, normals[neighbour_ids[:, 1:]]) / neighbours
    edge = (mean_dot < min_mean_dot).astype(np.uint8)
    edges = int(edge.sum())
    report = {"points": len(cloud), "edges": edges, "non_edges": len(cloud) - edges,
              "normals": orientation, "mean_dot_quartiles": np.percentile(mean_dot, [25, 50, 75]).round(6).tolist()}
    return cloud.replace(normals=normals, attrs={**cloud.attrs, "edge": edge}, meta={**cloud.meta, "report": report})
