# SPDX-License-Identifier: BSD-3-Clause
"""Make corners: the ends of each pair of planes' points along the planes' intersection line."""

from itertools import combinations
from typing import Annotated

import numpy as np

from symfilter.plugin import Cloud, Param, register


@register(category="Completion", requires=("meta.planes", "attr.plane"),
          provides=("meta.corners", "meta.corner_pairs", "meta.corner_sources"))
def make_corners(
    cloud: Cloud,
    *,
    min_angle_deg: Annotated[float, Param("Smallest angle between two planes that are intersected; closer "
                                          "to parallel, their line is ill-defined and the pair is skipped.",
                                          range=(0.0, 90.0), unit="degrees")] = 10.0,
) -> list[Cloud]:
    """Make four corners for every pair of planes, where their points end along their intersection.

    Needs ``meta["planes"]`` and ``attrs["plane"]`` from ``split-planes``. Returns the layer with
    ``meta["corners"]`` ((k, 3) list), ``meta["corner_pairs"]`` ((k, 2) list: the two planes whose
    line holds the corner) and ``meta["corner_sources"]`` ((k,) list: the plane whose points gave
    it), then, when k > 0, an ``aux`` layer ``<name>-corners`` with the corner points. For the
    pair m, corners ``4m .. 4m+3`` are: first plane's low and high end, second plane's low and high
    end. Pairs closer to parallel than ``min_angle_deg`` are skipped and listed in the report.

    Notes
    -----
    The thesis (section 4.2): "The corner generating algorithm generated corners by finding the
    intersection line of each combination of planes. Each plane then has every point mapped onto
    this intersection line. The points on the intersection line that are furthest apart are then
    chosen to be the corners of the plane [...] per unique combination of planes there are 4
    corner points." The line of planes ``n1·x + d1 = 0`` and ``n2·x + d2 = 0`` has direction
    ``u = n1 × n2`` and passes through the solution of ``[n1; n2; u] x = [-d1, -d2, 0]``. Lines
    are computed for all pairs at once; the projections loop over planes (at most ``max_planes``
    of ``split-planes``), each projecting its points onto all its pairs' lines in one product.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> planes = [{"id": 0, "normal": [0, 0, 1], "d": 0.0}, {"id": 1, "normal": [1, 0, 0], "d": -1.0}]
    >>> points = np.array([[0, 0, 0], [0.5, 2, 0], [1, 0, 0.5], [1, 1, 1]])
    >>> cloud = Cloud(points, attrs={"plane": np.array([0, 0, 1, 1])}, meta={"planes": planes})
    >>> corners = make_corners(cloud)[0].meta["corners"]
    >>> np.round(corners, 6).tolist()
    [[1.0, 0.0, 0.0], [1.0, 2.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
    """
    planes = cloud.meta.get("planes")
    labels = cloud.attrs.get("plane")
    warnings = []
    if planes is None or labels is None:
        warnings.append("no planes (run split-planes first): no corners made")
        planes = []
    ids = [int(p["id"]) for p in planes]
    if labels is not None:
        present = set(np.unique(labels).tolist())
        empty = [i for i in ids if i not in present]
        if empty:
            warnings.append(f"planes {empty} have no points: skipped")
            planes = [p for p in planes if int(p["id"]) not in empty]
            ids = [int(p["id"]) for p in planes]
    pairs = np.array(list(combinations(range(len(planes)), 2)), dtype=np.int64).reshape(-1, 2)
    normals = np.array([p["normal"] for p in planes], dtype=np.float64).reshape(-1, 3)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-300)
    offsets = np.array([p["d"] for p in planes], dtype=np.float64).reshape(-1)

    directions = np.cross(normals[pairs[:, 0]], normals[pairs[:, 1]])
    sines = np.linalg.norm(directions, axis=1)
    parallel = sines < np.sin(np.radians(min_angle_deg)) if min_angle_deg > 0 else sines <= 1e-12
    skipped = [[ids[i], ids[j]] for i, j in pairs[parallel]]
    pairs, directions, sines = pairs[~parallel], directions[~parallel], sines[~parallel]
    directions = directions / sines[:, None]
    systems = np.stack([normals[pairs[:, 0]], normals[pairs[:, 1]], directions], axis=1)
    rhs = np.stack([-offsets[pairs[:, 0]], -offsets[pairs[:, 1]], np.zeros(len(pairs))], axis=1)
    anchors = np.linalg.solve(systems, rhs[..., None])[..., 0] if len(pairs) else np.empty((0, 3))

    ends = np.zeros((len(pairs), 2, 2))  # pair, which plane of the pair, (low, high)
    for k, plane_id in enumerate(ids):
        uses = np.argwhere(pairs == k)
        if not len(uses):
            continue
        along = cloud.points[labels == plane_id] @ directions[uses[:, 0]].T
        offset = np.einsum("ij,ij->i", anchors[uses[:, 0]], directions[uses[:, 0]])
        ends[uses[:, 0], uses[:, 1]] = np.stack([along.min(axis=0), along.max(axis=0)], axis=1) - offset[:, None]
    corners = (anchors[:, None, None, :] + ends[..., None] * directions[:, None, None, :]).reshape(-1, 3)
    corner_pairs = np.repeat(np.array(ids, dtype=np.int64)[pairs] if len(pairs) else pairs, 4, axis=0)
    sources = corner_pairs[np.arange(len(corner_pairs)), np.tile([0, 0, 1, 1], len(pairs))]

    report = {"planes": len(planes), "pairs": len(pairs), "corners": len(corners), "skipped_pairs": skipped,
              "min_angle_deg": min_angle_deg}
    if planes and not len(corners):
        warnings.append("no pair of planes meets at min_angle_deg or more: no corners made")
    if warnings:
        report["warnings"] = warnings
    meta = {"corners": corners.tolist(), "corner_pairs": corner_pairs.tolist(), "corner_sources": sources.tolist()}
    out = [cloud.replace(meta={**cloud.meta, **meta, "report": report})]
    if len(corners):
        aux_meta = {k: v for k, v in cloud.meta.items() if k != "report"} | meta
        out.append(Cloud(corners, name=f"{cloud.name}-corners", role="aux", viewpoint=cloud.viewpoint,
                         attrs={"plane": sources.astype(np.int32)}, meta=aux_meta))
    return out
