# SPDX-License-Identifier: BSD-3-Clause
"""Split planes: label the non-edge points by the planes RANSAC finds one after another."""

from typing import Annotated

import numpy as np
from scipy.spatial import cKDTree

from symfilter.filters.separate import euclidean_clusters, fit_plane, is_degenerate
from symfilter.plugin import Cloud, Length, Param, register


def _least_squares_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid, full_matrices=False)[2][2]
    return normal, float(-normal @ centroid)


@register(category="Completion", uses=("attr.edge", "viewpoint"), provides=("meta.planes", "attr.plane"))
def split_planes(
    cloud: Cloud,
    *,
    distance: Annotated[Length, Param("Largest distance of a plane's inlier from the plane.",
                                      range=(1e-9, 1e9), unit="model units")] = Length(0.015),
    min_plane_points: Annotated[int, Param("Fewest inliers a plane must have; the search stops at the first "
                                           "plane with fewer.", range=(3, 2**31 - 1))] = 30,
    max_planes: Annotated[int, Param("Most planes to find.", range=(1, 1000))] = 20,
    largest_component: Annotated[bool, Param("Keep only the largest connected patch of each plane's inliers "
                                             "(not in the thesis).")] = False,
    component_gap: Annotated[Length, Param("Largest gap inside one patch when largest_component is on; "
                                           "0 = 3 times the median nearest-neighbour spacing.",
                                           range=(0.0, 1e9), unit="model units")] = Length(0.0),
    iterations: Annotated[int, Param("RANSAC iterations per plane.", range=(1, 10**7))] = 1000,
    seed: Annotated[int, Param("Random seed of the RANSAC; the same seed gives the same planes.",
                               range=(0, 2**31 - 1))] = 0,
) -> Cloud:
    """Label each non-edge point with the plane it lies on, finding planes one after another.

    Candidates are the points with ``attrs["edge"] == 0`` (all points, with a warning, when the
    layer has no ``edge`` attribute). Each point gets ``attrs["plane"]`` (int32, -1 = edge or no
    plane) and ``meta["planes"]`` lists ``{"id", "normal", "d", "points", "centroid"}`` with
    ``normal · x + d = 0``, largest plane first (ties by centroid). Normals are least-squares fits
    to the inliers, oriented like the points' normals when the layer has them, else towards the
    viewpoint, else away from the layer's centroid.

    Notes
    -----
    The thesis (section 4.2) separates the planes with "PCL's RANSAC method, with a distance
    threshold of 0.015" (``pcl::SACSegmentation``, ``SACMODEL_PLANE``; Fischler & Bolles, CACM
    24(6), 1981): here the seeded numpy RANSAC of ``separate`` (open3d's ``segment_plane`` is not
    repeatable) on what is left, repeated until the
    best plane has fewer than ``min_plane_points`` inliers or ``max_planes`` are found. A plane
    through a curved or stepped surface can collect distant patches that happen to be coplanar;
    ``largest_component`` (off by default, as in the thesis) keeps only the largest Euclidean
    cluster of each plane's inliers and returns the rest to the pool, so the patch a corner is
    made from is one face.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> u, v = np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1)
    >>> roof = Cloud(np.r_[np.c_[u, v, np.zeros_like(u)], np.c_[np.full_like(u, 1.05), v, -u - 0.05]])
    >>> planes = split_planes(roof).meta["planes"]
    >>> [(p["points"], (np.round(p["normal"], 6) + 0.0).tolist()) for p in planes]
    [(400, [0.0, 0.0, 1.0]), (400, [1.0, 0.0, 0.0])]
    """
    warnings = []
    if "edge" in cloud.attrs:
        candidates = np.flatnonzero(cloud.attrs["edge"] == 0)
    else:
        candidates = np.arange(len(cloud))
        warnings.append("no 'edge' attribute (run strip-edges first): all points are candidates")
    labels = np.full(len(cloud), -1, dtype=np.int32)
    problem = is_degenerate(cloud.points[candidates], 1e-12 * max(cloud.bbox_diagonal, 1.0))
    if problem is not None:
        warnings.append(f"{problem}; no plane found")
        report = {"candidates": len(candidates), "planes": [], "warnings": warnings}
        return cloud.replace(attrs={**cloud.attrs, "plane": labels},
                             meta={**cloud.meta, "planes": [], "report": report})

    gap = component_gap
    if largest_component and gap <= 0:
        points = cloud.points[candidates]
        gap = 3.0 * float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))

    found = []
    left = candidates
    stop = "max_planes reached"
    while len(found) < max_planes:
        if len(left) < max(3, min_plane_points):
            stop = f"{len(left)} candidate points left (< min_plane_points)"
            break
        _, inliers = fit_plane(cloud.points[left], distance, iterations, seed + len(found))
        if largest_component and inliers.any():
            where = np.flatnonzero(inliers)
            patches = euclidean_clusters(cloud.points[left[where]], gap)
            inliers[:] = False
            inliers[where[patches == np.argmax(np.bincount(patches))]] = True
        if inliers.sum() < min_plane_points:
            stop = f"best plane of the {len(left)} points left has {int(inliers.sum())} inliers (< min_plane_points)"
            break
        found.append(left[inliers])
        left = left[~inliers]

    fits = [_least_squares_plane(cloud.points[ids]) for ids in found]
    centroids = np.array([cloud.points[ids].mean(axis=0) for ids in found]).reshape(-1, 3)
    sizes = np.array([len(ids) for ids in found])
    order = np.lexsort((*centroids.T[::-1], -sizes)) if found else []
    planes = []
    centre = cloud.points.mean(axis=0)
    for rank, k in enumerate(order):
        normal, d = fits[k]
        ids = found[k]
        if cloud.normals is not None:
            facing = float(np.sum(cloud.normals[ids] @ normal))
        elif cloud.viewpoint is not None:
            facing = float(cloud.viewpoint @ normal + d)
        else:
            facing = float((centroids[k] - centre) @ normal)
        if facing < 0:
            normal, d = -normal, -d
        labels[ids] = rank
        planes.append({"id": rank, "normal": (normal + 0.0).tolist(), "d": float(d) + 0.0, "points": int(sizes[k]),
                       "centroid": centroids[k].tolist()})
    report = {"candidates": len(candidates), "unlabelled_candidates": len(left), "stopped": stop,
              "planes": planes}
    if not planes:
        warnings.append("no plane found")
    if warnings:
        report["warnings"] = warnings
    return cloud.replace(attrs={**cloud.attrs, "plane": labels}, meta={**cloud.meta, "planes": planes, "report": report})
