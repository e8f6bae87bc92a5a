# SPDX-License-Identifier: BSD-3-Clause
"""What mirror-complete adds to the object: mirrored copies and the footprint on the support plane (private)."""

from __future__ import annotations

import numpy as np

from symfilter.filters._planes import reflect
from symfilter.plugin import Cloud


def mirror_cloud(obj: Cloud, normal: np.ndarray, offset: float, index: int) -> Cloud:
    """``obj`` mirrored through the plane normal (3,), offset, its points marked synthesized by mirror ``index``."""
    points = reflect(obj.points, normal[None], np.array([offset]))[0]
    normals = None
    if obj.normals is not None:
        normals = obj.normals - 2.0 * (obj.normals @ normal)[:, None] * normal
    attrs = {**obj.attrs, "synthesized": np.ones(len(obj), dtype=obj.attrs["synthesized"].dtype),
             "mirror": np.full(len(obj), index, dtype=np.int32)}
    return obj.replace(points=points, normals=normals, attrs=attrs)


def support_footprint(cloud: Cloud, plane: np.ndarray) -> Cloud:
    """The cloud projected onto the support plane a.x + d = 0 (4,), normals pointing away from it."""
    normal, offset = plane[:3], plane[3]
    scale = np.linalg.norm(normal)
    normal, offset = normal / scale, offset / scale
    signed = cloud.points @ normal + offset
    down = -np.sign(np.mean(signed)) * normal if np.mean(signed) else -normal
    attrs = {**cloud.attrs, "synthesized": np.ones(len(cloud), dtype=cloud.attrs["synthesized"].dtype),
             "mirror": np.full(len(cloud), -1, dtype=np.int32)}
    normals = None if cloud.normals is None else np.tile(down, (len(cloud), 1))
    return cloud.replace(points=cloud.points - signed[:, None] * normal, normals=normals, attrs=attrs)
