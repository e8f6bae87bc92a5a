# SPDX-License-Identifier: BSD-3-Clause
"""Denoise: move every point onto the plane of its nearest neighbours (one MLS step)."""

from typing import Annotated

import numpy as np

from symfilter.filters._surface import fit_surface
from symfilter.plugin import Cloud, Param, register


@register(category="Cleaning and Repairing", uses=("viewpoint",))
def denoise(
    cloud: Cloud,
    *,
    neighbours: Annotated[int, Param("Neighbours of the local plane fit (more: smoother, rounder edges).",
                                     range=(3, 256))] = 16,
    iterations: Annotated[int, Param("Times the projection is repeated.", range=(1, 10))] = 1,
) -> Cloud:
    """Project every point onto the least-squares plane of its nearest neighbours.

    Depth noise of a Kinect is mostly along the camera rays and a few millimetres at a metre;
    the local plane averages it out over the neighbourhood, so flat and gently curved surfaces
    come back thin while the points stay where they were sampled across the surface. Points
    farther from their plane than 3 robust sigmas of all such distances (edges, corners) stay. Normals
    are set to the fitted planes' (facing the viewpoint when known); other attributes are kept.

    Notes
    -----
    One step of moving-least-squares projection at degree 1 (Alexa et al., "Computing and
    rendering point set surfaces", IEEE TVCG 2003; PCL's ``MovingLeastSquares`` with polynomial
    order 1). Sharp edges are rounded over about ``neighbours`` points; the report gives the
    median displacement.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> grid = np.mgrid[0:1:0.02, 0:1:0.02].reshape(2, -1).T
    >>> noisy = np.c_[grid, np.random.default_rng(0).normal(0, 0.005, len(grid))]
    >>> clean = denoise(Cloud(noisy))
    >>> bool(np.abs(clean.points[:, 2]).std() < 0.5 * np.abs(noisy[:, 2]).std())
    True
    """
    if len(cloud) < 4:
        return cloud.with_meta(report={"points": len(cloud), "warnings": [f"{len(cloud)} point(s): nothing to fit"]})
    viewpoint = cloud.viewpoint if cloud.viewpoint is not None else cloud.points.mean(axis=0) + [0.0, 0.0, 1e9]
    points, noise = cloud.points, []
    for _ in range(iterations):
        surface = fit_surface(points, viewpoint, neighbours)
        offset = np.linalg.norm(surface.smooth - points, axis=1)
        # move what looks like noise; leave edges and corners, whose offsets are far beyond it
        noise_level = 3.0 * 1.4826 * float(np.median(offset))
        points = np.where((offset <= noise_level)[:, None], surface.smooth, points)
        noise.append(surface.noise)
    moved = np.linalg.norm(points - cloud.points, axis=1)
    report = {"points": len(cloud), "median_displacement": float(np.median(moved)),
              "max_displacement": float(moved.max()), "noise_before": noise[0]}
    return cloud.replace(points=points, normals=surface.normals, faces=None, meta={**cloud.meta, "report": report})
