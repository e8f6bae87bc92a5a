# SPDX-License-Identifier: BSD-3-Clause
"""Voxelize: replace the points in each voxel of a grid by their centroid (PCL VoxelGrid)."""

from typing import Annotated

import numpy as np

from symfilter.plugin import Cloud, Length, Param, register


@register(category="Sampling")
def voxelize(
    cloud: Cloud,
    *,
    voxel_size: Annotated[Length, Param("Edge of the cubic voxels.", range=(1e-9, 1e9), unit="model units")] = Length(0.1),
) -> Cloud:
    """Replace the points inside each voxel by their centroid.

    Normals and colours are averaged per voxel (normals renormalised); integer attributes take the
    value of the voxel's first point in input order, ``synthesized`` is 1 only when every point of
    the voxel was synthesized (an observed point wins).

    Notes
    -----
    As PCL's ``pcl::VoxelGrid`` (Rusu & Cousins, ICRA 2011): the grid is anchored at the
    cloud's minimum corner; each occupied voxel yields the centroid of its points. Voxels are
    emitted in lexicographic order of their integer grid coordinates, so the output does not
    depend on the input order of the points.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> cloud = Cloud(np.array([[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]]))
    >>> len(voxelize(cloud, voxel_size=0.1))
    2
    """
    if len(cloud) == 0:
        return cloud
    cells = np.floor((cloud.points - cloud.points.min(axis=0)) / voxel_size).astype(np.int64)
    _, first, inverse, counts = np.unique(cells, axis=0, return_index=True, return_inverse=True,
                                          return_counts=True)
    inverse = inverse.reshape(-1)

    def mean(values: np.ndarray) -> np.ndarray:
        sums = np.zeros((len(counts), values.shape[1]))
        np.add.at(sums, inverse, values)
        return sums / counts[:, None]

    normals = None
    if cloud.normals is not None:
        normals = mean(cloud.normals)
        lengths = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    attrs = {}
    for key, values in cloud.attrs.items():
        if key == "synthesized":
            observed = np.zeros(len(counts), dtype=np.int64)
            np.add.at(observed, inverse, (values == 0).astype(np.int64))
            attrs[key] = (observed == 0).astype(values.dtype)
        elif np.issubdtype(values.dtype, np.integer):
            attrs[key] = values[first]
        else:
            attrs[key] = mean(values[:, None].astype(np.float64))[:, 0].astype(values.dtype)
    report = {"points_in": len(cloud), "points_out": len(counts), "voxel_size": float(voxel_size)}
    return cloud.replace(points=mean(cloud.points), normals=normals,
                         colors=None if cloud.colors is None else mean(cloud.colors), faces=None,
                         attrs=attrs, meta={**cloud.meta, "report": report})
