# SPDX-License-Identifier: BSD-3-Clause
"""Candidate mirror planes of mirror-complete: merged corners, their bisectors, distinct planes (private)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from symfilter.filters._planes import plane_difference


def merge_corners(corners: np.ndarray, radius: float) -> np.ndarray:
    """(m, 3): corners (n, 3) closer than ``radius`` (transitively) averaged into one."""
    pairs = cKDTree(corners).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(corners),) * 2)
    _, label = connected_components(graph, directed=False)
    sums = np.zeros((label.max() + 1, 3))
    np.add.at(sums, label, corners)
    return sums / np.bincount(label)[:, None]


def corner_planes(corners: np.ndarray, which: str) -> tuple[np.ndarray, np.ndarray]:
    """Planes (points (c, 3), unit normals (c, 3)) bisecting corner pairs; normals point to their largest +axis."""
    if len(corners) < 2:
        return np.empty((0, 3)), np.empty((0, 3))
    if which == "all":
        i, j = np.triu_indices(len(corners), k=1)
    else:
        _, nearest = cKDTree(corners).query(corners, k=2)
        i, j = np.sort(np.c_[np.arange(len(corners)), nearest[:, 1]], axis=1).T
        i, j = np.unique(np.c_[i, j], axis=0).T
    direction = corners[j] - corners[i]
    normals = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    sign = np.sign(normals[np.arange(len(normals)), np.argmax(np.abs(normals), axis=1)])
    return 0.5 * (corners[i] + corners[j]), normals * sign[:, None] + 0.0  # + 0.0: no -0.0 in reports


def distinct_planes(normals: np.ndarray, offsets: np.ndarray, diagonal: float, threshold: float) -> np.ndarray:
    """Indices (k,) of the candidates left after dropping those closer than ``threshold`` to an earlier
    one (many corner pairs propose the same plane; each distinct plane is scored once)."""
    keep: list[int] = []
    for c in range(len(normals)):  # greedy over candidates; each test is vectorized over the kept
        if (not keep
                or plane_difference(normals[keep], offsets[keep], normals[c], offsets[c], diagonal).min() >= threshold):
            keep.append(c)
    return np.array(keep, dtype=np.int64)


def bisector_planes(planes: list[dict], centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planes (points (c, 3), unit normals (c, 3)) equidistant from each pair of planes n.x + d = 0:
    the mirror that maps one onto the other; the point is the centre's projection."""
    if len(planes) < 2:
        return np.empty((0, 3)), np.empty((0, 3))
    normals = np.array([p["normal"] for p in planes], dtype=np.float64)
    offsets = np.array([p["d"] for p in planes], dtype=np.float64)
    i, j = np.triu_indices(len(planes), k=1)
    direction, offset = normals[i] - normals[j], offsets[i] - offsets[j]
    length = np.linalg.norm(direction, axis=1)
    keep = length > 1e-6  # parallel planes with the same orientation have no bisector
    direction, offset = direction[keep] / length[keep, None], offset[keep] / length[keep]
    sign = np.sign(direction[np.arange(len(direction)), np.argmax(np.abs(direction), axis=1)])
    direction, offset = direction * sign[:, None], offset * sign
    points = centre - (direction @ centre + offset)[:, None] * direction
    return points, direction + 0.0
