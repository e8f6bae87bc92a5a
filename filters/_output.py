# SPDX-License-Identifier: BSD-3-Clause
"""What symmetry-complete adds and returns: merged additions, the footprint, the output layer (private)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError, cKDTree

from symfilter.filters._surface import perpendicular_basis
from symfilter.plugin import Cloud


class Additions:
    """Synthesized points kept so far, merged on a grid of the point spacing.

    Attributes: ``points`` (m, 3), ``normals`` (m, 3), ``mirror`` (m,) int (plane index; -1 rotation,
    -2 footprint, -3 a box's lid), ``source`` (m,) int (index of the observed point it came from, -1 none), ``merged``.
    """

    def __init__(self, observed: np.ndarray, spacing: float):
        self.observed, self.spacing = observed, spacing
        self.points, self.normals = np.empty((0, 3)), np.empty((0, 3))
        self.mirror, self.source = np.empty(0, np.int32), np.empty(0, np.int64)
        self.merged = 0

    def add(self, points: np.ndarray, normals: np.ndarray, mirror: int, source: np.ndarray) -> int:
        """Keep the points farther than one spacing from everything so far, one per grid cell."""
        existing = np.vstack([self.observed, self.points])
        fresh = cKDTree(existing).query(points, distance_upper_bound=self.spacing)[0] > self.spacing
        cells = np.floor(points[fresh] / self.spacing).astype(np.int64)
        first = np.sort(np.unique(cells, axis=0, return_index=True)[1])
        self.merged += len(points) - len(first)
        chosen = np.flatnonzero(fresh)[first]
        self.points = np.vstack([self.points, points[chosen]])
        self.normals = np.vstack([self.normals, normals[chosen]])
        self.mirror = np.r_[self.mirror, np.full(len(chosen), mirror, np.int32)]
        self.source = np.r_[self.source, np.asarray(source)[chosen]]
        return len(chosen)

    def drop_last(self, count: int) -> None:
        keep = len(self.points) - count
        self.points, self.normals = self.points[:keep], self.normals[:keep]
        self.mirror, self.source = self.mirror[:keep], self.source[:keep]


#: Points touching the support plane closer than this many spacings apart are one contact (one hull).
CONTACT_GAP = 8


def footprint(points: np.ndarray, plane: np.ndarray, spacing: float, band: float) -> np.ndarray:
    """Points (m, 3) on the support plane every ``spacing`` under the completed object where it can
    stand: inside its filled outline and inside the convex hull of each contact with the plane (its
    points within ``band`` of its lowest, grouped where less than ``CONTACT_GAP`` spacings apart). A
    can's base is a disc, a ball's a dot, a box's its bottom face, a lying hammer's two strips."""
    normal, offset = plane[:3], plane[3]
    first, second = perpendicular_basis(normal)
    flat = np.c_[points @ first, points @ second]
    low = flat.min(axis=0)
    cells = np.floor((flat - low) / spacing).astype(np.int64)
    grid = np.zeros(cells.max(axis=0) + 1, dtype=bool)
    grid[cells[:, 0], cells[:, 1]] = True
    grid = ndimage.binary_fill_holes(ndimage.binary_closing(np.pad(grid, 2), iterations=2))[2:-2, 2:-2] | grid
    i, j = np.nonzero(grid)
    uv = low + (np.c_[i, j] + 0.5) * spacing
    heights = points @ normal + offset
    touching = flat[heights <= max(heights.min(), 0.0) + band]  # separate keeps a plane-thick gap
    # one hull per contact: a hammer lying on its side touches along its handle and under its head,
    # and one hull over both laid a floor between them
    links = cKDTree(touching).query_pairs(CONTACT_GAP * spacing, output_type="ndarray")
    count, owner = connected_components(coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])),
                                                   shape=(len(touching), len(touching))), directed=False)
    inside = np.zeros(len(uv), dtype=bool)
    for group in (touching[owner == k] for k in range(count)):
        if len(group) < 3:
            continue
        try:  # a hull needs three points off one line; fewer touch nothing worth filling
            extent = max(float(np.ptp(group, axis=0).max()), spacing)
            inside |= Delaunay(group).find_simplex(uv, tol=0.5 * spacing / extent) >= 0
        except (QhullError, ValueError, IndexError):
            pass
    uv = uv[inside]
    return uv[:, :1] * first + uv[:, 1:] * second - offset * normal


def with_added(cloud: Cloud, additions: Additions, work: np.ndarray, work_normals: np.ndarray) -> Cloud:
    """The observed cloud plus the additions; their attributes and colours are those of their source point."""
    count = len(additions.points)
    source = np.where(additions.source >= 0, work[np.maximum(additions.source, 0)], 0)
    attrs = {}
    for key, values in cloud.attrs.items():
        if key not in ("synthesized", "mirror"):
            attrs[key] = np.concatenate([values, values[source]])
    attrs["synthesized"] = np.r_[cloud.attr("synthesized", 0, np.uint8), np.ones(count, np.uint8)]
    attrs["mirror"] = np.r_[np.full(len(cloud), -1, np.int32), additions.mirror]
    observed_normals = cloud.normals
    if observed_normals is None:  # the judged subset's fitted normals, spread to every point of its stride
        stride = int(work[1] - work[0]) if len(work) > 1 else 1
        observed_normals = work_normals[np.minimum(np.arange(len(cloud)) // stride, len(work) - 1)]
    colors = None if cloud.colors is None else np.vstack([cloud.colors, cloud.colors[source]])
    return cloud.replace(points=np.vstack([cloud.points, additions.points]),
                         normals=np.vstack([observed_normals, additions.normals]), colors=colors, faces=None,
                         attrs=attrs)


def plane_quads(cloud: Cloud, normals: np.ndarray, offsets: np.ndarray) -> Cloud:
    """One square (2 triangles) per plane, centred at the centroid's projection, side = diagonal."""
    centroid = cloud.points.mean(axis=0)
    centres = centroid - (normals @ centroid + offsets)[:, None] * normals
    least = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    u = np.cross(normals, least)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(normals, u)
    half = 0.5 * cloud.bbox_diagonal
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    vertices = centres[:, None] + half * (signs[None, :, :1] * u[:, None] + signs[None, :, 1:] * w[:, None])
    faces = (np.arange(len(normals)) * 4)[:, None, None] + np.array([[0, 1, 2], [0, 2, 3]])
    return Cloud(vertices.reshape(-1, 3), normals=np.repeat(normals, 4, axis=0), faces=faces.reshape(-1, 3),
                 attrs={"mirror": np.repeat(np.arange(len(normals), dtype=np.int32), 4)},
                 name=f"{cloud.name}-mirrors", role="aux", viewpoint=cloud.viewpoint)
