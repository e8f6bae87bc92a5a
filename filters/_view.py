# SPDX-License-Identifier: BSD-3-Clause
"""What the camera saw: a depth image of a scan rebuilt around its viewpoint (private).

Free-space reasoning after Thrun & Wegbreit, "Shape from symmetry" (ICCV 2005) and Bohg et al.,
"Mind the gap" (ICRA 2011): along every camera ray the space in front of the observed surface was
seen empty, the space behind it is unknown.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from symfilter.filters._surface import perpendicular_basis

#: Classes of a query point, as returned by :meth:`DepthView.classify`.
SURFACE, HIDDEN, FREE, OUTSIDE, UNSURE = 0, 1, 2, 3, 4
#: Widest view imaged (tan of 75 degrees off the optical axis) and largest image side, in pixels.
MAX_TAN, MAX_PIXELS = 3.73, 2000


class DepthView:
    """A gnomonic (pinhole) depth image of observed points seen from ``viewpoint``.

    Parameters
    ----------
    points : (n, 3) float — observed points
    normals : (n, 3) float — their unit normals
    viewpoint : (3,) float — camera centre
    spacing : float — typical distance between neighbouring points (sets the pixel size)
    tolerance : float — depth slack: a query point within it of the observed surface is on it
    free_margin : float — a query point in front of the surface is in space seen empty only beyond
        this (at least ``tolerance``); nearer, the depth's own error could have put it there
    """

    def __init__(self, points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, spacing: float,
                 tolerance: float, free_margin: float = 0.0):
        self.viewpoint = np.asarray(viewpoint, dtype=np.float64)
        offsets = points - self.viewpoint
        ranges = np.linalg.norm(offsets, axis=1)
        seen = ranges > 1e-12 * max(float(ranges.max(initial=0.0)), 1e-300)  # a point at the camera is not imaged
        if not seen.any():
            raise ValueError("every point is at the viewpoint")
        points, normals, offsets, ranges = points[seen], normals[seen], offsets[seen], ranges[seen]
        axis = (offsets / ranges[:, None]).mean(axis=0)
        if np.linalg.norm(axis) < 0.5:  # one pinhole image cannot hold them
            raise ValueError("the points surround the viewpoint (more than a half sphere of directions)")
        axis /= np.linalg.norm(axis)
        self.basis = np.stack([*perpendicular_basis(axis), axis])  # rows: image u, image v, optical axis
        self.pixel = max(spacing / float(np.median(ranges)), 1e-12)  # one point per pixel, in tan units
        _, uv, ahead = self._project(points)
        ahead &= np.all(np.abs(uv) <= MAX_TAN, axis=1)  # within 75 degrees of the optical axis
        if not ahead.any():
            raise ValueError("no point in front of the viewpoint")
        points, normals, ranges, uv = points[ahead], normals[ahead], ranges[ahead], uv[ahead]
        # a scan's own resolution, unless that makes a huge image (a wide, sparse cloud)
        self.pixel = max(self.pixel, float(np.ptp(uv, axis=0).max()) / MAX_PIXELS)
        margin = 4
        self.origin = uv.min(axis=0) - margin * self.pixel
        self.shape = tuple((np.ceil((uv.max(axis=0) - self.origin) / self.pixel).astype(int) + margin + 1))
        cells = self._cells(uv)
        flat = np.ravel_multi_index(cells.T, self.shape)
        order = np.lexsort((ranges, flat))  # per pixel, the nearest point first
        first_in_pixel = np.r_[True, flat[order][1:] != flat[order][:-1]]
        nearest = order[first_in_pixel]
        depth = np.full(self.shape, np.inf)
        depth.flat[flat[nearest]] = ranges[nearest]
        normal_image = np.zeros(self.shape + (3,))
        normal_image.reshape(-1, 3)[flat[nearest]] = normals[nearest]
        seen = np.isfinite(depth)
        # a one-point-per-pixel image has holes where the scan's own pixels fall between ours
        self.mask = ndimage.binary_closing(seen, structure=np.ones((3, 3)), iterations=2) | seen
        _, (ii, jj) = ndimage.distance_transform_edt(~seen, return_indices=True)
        filled = depth[ii, jj]
        self.near = ndimage.minimum_filter(filled, size=3)
        self.far = ndimage.maximum_filter(filled, size=3)
        self.normals = normal_image[ii, jj]
        self.tolerance = float(tolerance)
        self.free_margin = max(float(free_margin), self.tolerance)
        self.outside_pixels = 2.0
        off = ndimage.distance_transform_edt(~self.mask) / self.outside_pixels
        self.outside_penalty = np.minimum(off, 1.0)
        # flat copies for classify's per-pixel lookups (it runs hundreds of times per scan)
        self._mask_flat, self._near_flat, self._far_flat = self.mask.ravel(), self.near.ravel(), self.far.ravel()
        self._normals_flat = self.normals.reshape(-1, 3)
        self._penalty_flat = self.outside_penalty.ravel()

    def ignore_silhouette(self) -> None:
        """Points off the silhouette become unknown, not seen empty (other objects may hide them)."""
        self.outside_penalty = np.zeros_like(self.outside_penalty)
        self._penalty_flat = self.outside_penalty.ravel()

    def _project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera-frame coordinates (m, 3), image coordinates (m, 2) in tan units, in-front flags (m,)."""
        local = (points - self.viewpoint) @ self.basis.T
        depth = local[:, 2]
        ahead = depth > 1e-12
        uv = local[:, :2] / np.where(ahead, depth, 1.0)[:, None]
        return local, uv, ahead

    def _cells(self, uv: np.ndarray) -> np.ndarray:
        return np.floor((uv - self.origin) / self.pixel).astype(np.int64)

    def classify(self, points: np.ndarray, normals: np.ndarray | None = None,
                 max_angle_deg: float = 45.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Class (m,) int8, normal agreement (m,) bool and soft violation (m,) of each query point.

        SURFACE: within ``tolerance`` of the observed depth band; HIDDEN: behind it (unknown
        space); FREE: in front of it by more than ``free_margin`` (seen empty); UNSURE: in front of
        it by less (neither on it nor seen empty: no support, no violation, never added); OUTSIDE:
        off the observed silhouette (seen empty for an isolated object). Agreement is True for SURFACE points whose normal is within
        ``max_angle_deg`` of the observed one (without normals: every SURFACE point); a point near
        the surface whose normal faces away from the camera is HIDDEN. The soft
        violation grows from 0 to 1 over one ``tolerance`` beyond ``free_margin``, and over
        ``outside_pixels`` off the silhouette, so that scores vary smoothly with a hypothesis.
        """
        local, uv, ahead = self._project(points)
        cells = self._cells(uv)
        inside = ahead & (cells[:, 0] >= 0) & (cells[:, 0] < self.shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < self.shape[1])
        flat = np.where(inside, cells[:, 0] * self.shape[1] + cells[:, 1], 0)
        ranges = np.sqrt(np.einsum("ij,ij->i", local, local))
        inside &= self._mask_flat[flat]
        near = self._near_flat[flat]
        front = near - self.tolerance - ranges
        beyond = near - self.free_margin - ranges
        kind = np.full(len(points), OUTSIDE, dtype=np.int8)
        kind[inside] = HIDDEN
        kind[inside & (front > 0)] = UNSURE
        kind[inside & (beyond > 0)] = FREE
        on = inside & (front <= 0) & (ranges <= self._far_flat[flat] + self.tolerance)
        kind[on] = SURFACE
        violation = np.where(inside, np.clip(beyond / self.tolerance, 0.0, 1.0),
                             np.where(ahead, self._penalty_flat[flat], 1.0))
        violation[~inside & ~ahead] = 1.0
        agree = on
        if normals is not None:
            # a surface facing away from the camera cannot have been seen, wherever it lies
            # (the inside of a cup's near wall, just behind its outside): unknown, not a mismatch
            back = on & (np.einsum("ij,ij->i", normals, local @ self.basis) > 0)
            kind[back] = HIDDEN
            agree = on & ~back & (np.einsum("ij,ij->i", normals, self._normals_flat[flat])
                                  >= np.cos(np.radians(max_angle_deg)))
        return kind, agree, violation
