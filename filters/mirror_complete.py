# SPDX-License-Identifier: BSD-3-Clause
"""Mirror complete: add the unseen side of an object by mirroring it through symmetry planes."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from scipy.spatial import cKDTree

from symfilter.filters._mirror_candidates import bisector_planes, corner_planes, distinct_planes, merge_corners
from symfilter.filters._mirror_output import mirror_cloud, support_footprint
from symfilter.filters._mirror_scoring import (MAX_SCORE_POINTS, RAY_VOXELS, SUPPORT_VOXELS, Rays, refine,
                                               rejection, score_planes)
from symfilter.filters._output import plane_quads
from symfilter.filters._planes import plane_difference
from symfilter.filters.voxelize import voxelize
from symfilter.plugin import Cloud, Length, Param, register


@register(category="Completion", requires=("meta.corners",),
          uses=("meta.planes", "meta.support_plane", "viewpoint"), provides=("meta.symmetry_planes",),
          may_provide=("attr.synthesized", "attr.mirror"))
def mirror_complete(
    cloud: Cloud,
    *,
    voxel_size: Annotated[Length, Param(
        "Voxel edge of the initial voxelization; the result is re-voxelized at twice this size.",
        range=(1e-9, 1e9), unit="model units")] = Length(0.1),
    corner_pairs: Annotated[Literal["nearest", "all"], Param(
        "Which corner pairs propose a plane: each corner with its nearest other corner "
        "(the thesis's 'two close corners'), or every pair.")] = "nearest",
    plane_bisectors: Annotated[bool, Param(
        "Also propose the bisector of every pair of planes in meta['planes'] (maps one face onto "
        "the other, e.g. a pyramid's two visible faces); not in the thesis.")] = False,
    score: Annotated[Literal["visibility", "sum", "mean"], Param(
        "How a candidate is judged: 'sum' of nearest-neighbour distances (the thesis), 'mean' "
        "nearest-neighbour distance in voxels, or 'visibility' (free-space test from the viewpoint; "
        "falls back to 'mean' without a viewpoint).")] = "visibility",
    accept_score: Annotated[float, Param(
        "Accept a plane whose 'sum' (model units) or 'mean' (voxels) score is below this.",
        range=(0.0, 1e12))] = 2.0,
    max_free_space: Annotated[float, Param(
        "'visibility': largest fraction of mirrored points allowed in space the camera saw empty "
        "(in front of the observed surface, or off the silhouette with silhouette_free).",
        range=(0.0, 1.0))] = 0.05,
    min_overlap: Annotated[float, Param(
        "'visibility': smallest fraction of mirrored points that must land on observed points "
        "(within 2 voxels).", range=(0.0, 1.0))] = 0.3,
    min_mirror_difference: Annotated[float, Param(
        "Drop a plane whose difference 1 - |n1.n2| + |d1 - d2| / diagonal to an accepted one is "
        "below this.", range=(0.0, 10.0))] = 0.001,
    silhouette_free: Annotated[bool, Param(
        "'visibility': a mirrored point whose ray misses the object counts as seen empty (an "
        "isolated object); turn off when other objects may hide parts of it.")] = True,
    drop_occluding: Annotated[bool, Param(
        "Remove mirrored points in observed free space (they would hide what the camera saw); "
        "needs the viewpoint.")] = True,
    fill_bottom: Annotated[bool, Param(
        "Add the object's footprint on meta['support_plane'] as synthesized points.")] = False,
    plane_layer: Annotated[bool, Param(
        "Also return an 'aux' mesh layer with one square per accepted plane.")] = True,
    refine_planes: Annotated[bool, Param(
        "Refit every candidate plane to the point pairs it maps onto each other before scoring "
        "(corner midpoints sit off-centre where edge stripping ate one end of a face).")] = False,
    mirror_source: Annotated[Literal["voxelized", "input"], Param(
        "Which points accepted planes mirror into the result: the voxelized object (the thesis) "
        "or the full-resolution input.")] = "voxelized",
    output_voxel_factor: Annotated[float, Param(
        "The result is re-voxelized at this multiple of voxel_size (the thesis: 2); 0 keeps every point.",
        range=(0.0, 100.0))] = 2.0,
) -> Cloud | list[Cloud]:
    """Complete an object by mirroring it through the symmetry planes its corners propose.

    Every output point has ``synthesized`` (0 observed, 1 mirrored or footprint) and ``mirror``
    (index into ``meta["symmetry_planes"]``, -1 for observed and footprint points); other
    attributes are carried over from the point that was mirrored. Normals are mirrored too.

    Notes
    -----
    The thesis's reconstruction step (sections 4.2 and 5; PCL voxel grid, Rusu & Cousins 2011):
    voxelize; merge corners (``meta["corners"]``, from make-corners) closer than one voxel,
    since make-corners yields each corner once per plane; each pair of close corners proposes the
    plane through their midpoint normal to the line joining them; mirror the voxelized object
    through every candidate and score it against the voxelized points; keep accepted planes whose
    difference to an already accepted one is at least ``min_mirror_difference`` (candidates are
    visited from best score to worst); add the accepted mirrors and voxelize at twice the size.

    Beyond the thesis, ``refine_planes`` refits each candidate as the bisector of the point pairs
    it maps onto each other (a few ICP-like rounds: mirrored point, nearest observed point,
    plane = least-squares bisector of the pairs), ``mirror_source="input"`` mirrors the
    full-resolution points, and ``output_voxel_factor=0`` keeps them all.

    The thesis's "Hausdorff" score is the *sum* of nearest-neighbour distances of the mirrored
    points (reported as ``summed_nn_distance``). For an object seen from one side it cannot accept
    a true plane: the mirror of a visible face lands on the hidden side, far from every observed
    point. ``score="visibility"`` follows Thrun & Wegbreit, "Shape from symmetry", ICCV 2005, and
    Bohg et al., "Mind the gap", ICRA 2011: a mirrored point that lands in front of the observed
    surface along its camera ray (space seen empty) counts against the plane, one behind it
    (occluded) is unknown and neutral. With ``silhouette_free`` a point whose ray misses the
    object counts against it too: every point of the true object projects inside the object's
    silhouette unless another object hides it. The score is this violation fraction plus the
    mean distance of the points that land on observed points, divided by the 2-voxel support
    radius; it orders the candidates, ``max_free_space`` and ``min_overlap`` accept them. ``drop_occluding`` is the thesis's future-work filter for mirrors that
    would cover visible parts; ``fill_bottom`` its "map all of the object's points onto the plane
    that the object rests on".

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud

    A top (z = 0) and a front face (x = 1) seen from above the front; the corners of their
    shared edge propose the plane z = -0.5, which adds the hidden bottom:

    >>> grid = np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1).T
    >>> top = np.c_[grid, np.zeros(len(grid))]
    >>> front = np.c_[np.ones(len(grid)), grid[:, 1], -grid[:, 0]]
    >>> scan = Cloud(np.r_[top, front], viewpoint=[3, 0.5, 2], meta={"corners": [[1, 0, 0], [1, 0, -1]]})
    >>> done = mirror_complete(scan, voxel_size=0.05, plane_layer=False)
    >>> done.meta["symmetry_planes"][0]["normal"], round(float(done.points[:, 2].min()), 1)
    ([0.0, 0.0, 1.0], -1.0)
    """
    warnings: list[str] = []
    corners = np.asarray(cloud.meta.get("corners", []), dtype=np.float64).reshape(-1, 3)
    if len(cloud) < 2:
        return _unchanged(cloud, f"{len(cloud)} point(s): nothing to mirror")
    if len(corners) < 2:
        return _unchanged(cloud, f"{len(corners)} corner(s) in meta['corners']: no symmetry plane to propose")

    viewpoint = cloud.viewpoint
    used_score = score
    if score == "visibility" and viewpoint is None:
        used_score = "mean"
        warnings.append("no viewpoint: score 'visibility' fell back to 'mean'")
    if drop_occluding and viewpoint is None:
        warnings.append("no viewpoint: drop_occluding skipped")

    obj = voxelize(cloud, voxel_size=voxel_size)
    obj = obj.with_attrs(synthesized=obj.attr("synthesized", 0, np.uint8),
                         mirror=np.full(len(obj), -1, dtype=np.int32))
    diagonal = max(obj.bbox_diagonal, voxel_size)
    merged = merge_corners(corners, voxel_size)
    points_c, normals_c = corner_planes(merged, corner_pairs)
    if plane_bisectors:
        extra_points, extra_normals = bisector_planes(cloud.meta.get("planes", []), obj.points.mean(axis=0))
        points_c, normals_c = np.r_[points_c, extra_points], np.r_[normals_c, extra_normals]
    if len(points_c) == 0:
        return _unchanged(cloud, f"{len(corners)} corners merge into {len(merged)} at voxel size "
                                 f"{voxel_size}: no pair to propose a plane", warnings)
    offsets_c = -np.einsum("cj,cj->c", normals_c, points_c) + 0.0
    proposed_count = len(points_c)
    unique = distinct_planes(normals_c, offsets_c, diagonal, min_mirror_difference)
    points_c, normals_c, offsets_c = points_c[unique], normals_c[unique], offsets_c[unique]

    support = SUPPORT_VOXELS * voxel_size
    tree = cKDTree(obj.points)
    proposed = (normals_c.copy(), offsets_c.copy())
    rays = None if viewpoint is None else Rays(cloud.points, viewpoint, RAY_VOXELS * voxel_size, support)
    # scores are fractions and means: a fixed-stride sample of the object gives them to ~1 %
    probe = obj.points[:: max(1, -(-len(obj) // MAX_SCORE_POINTS))]
    stats = score_planes(probe, normals_c, offsets_c, tree, rays, support, voxel_size, silhouette_free)
    if refine_planes:
        # refine only plausible candidates (a scene can propose hundreds); then score them again
        plausible = stats["overlap_fraction"] >= 0.5 * min_overlap
        if "violation_fraction" in stats:
            plausible &= stats["violation_fraction"] <= min(1.0, 4.0 * max_free_space + 0.1)
        chosen = np.flatnonzero(plausible)
        if len(chosen):
            normals_c[chosen], offsets_c[chosen] = refine(probe, normals_c[chosen], offsets_c[chosen],
                                                          tree, support, voxel_size)
            points_c = points_c - (np.einsum("cj,cj->c", normals_c, points_c) + offsets_c)[:, None] * normals_c
            again = score_planes(probe, normals_c[chosen], offsets_c[chosen], tree, rays, support, voxel_size,
                                 silhouette_free)
            for name in stats:
                stats[name][chosen] = again[name]

    names = {"sum": "summed_nn_distance", "mean": "mean_nn_voxels", "visibility": "visibility_score"}
    key = stats[names[used_score]]
    if used_score == "visibility":
        passed = (stats["violation_fraction"] <= max_free_space) & (stats["overlap_fraction"] >= min_overlap)
    else:
        passed = key < accept_score
    accepted: list[int] = []
    reasons = [""] * len(points_c)
    for c in np.argsort(key, kind="stable"):  # one step per candidate that passed: small
        if not passed[c]:
            reasons[c] = rejection(used_score, stats, c, accept_score, max_free_space, min_overlap)
            continue
        if accepted:
            difference = plane_difference(normals_c[accepted], offsets_c[accepted], normals_c[c], offsets_c[c],
                                           diagonal)
            if difference.min() < min_mirror_difference:
                twin = int(np.argmin(difference))
                reasons[c] = f"duplicate of accepted plane {twin} (difference {difference[twin]:.3g})"
                continue
        accepted.append(int(c))

    source = obj
    if mirror_source == "input":
        source = cloud.with_attrs(synthesized=cloud.attr("synthesized", 0, np.uint8),
                                  mirror=np.full(len(cloud), -1, dtype=np.int32))
    parts = [source]
    dropped = 0
    for index, c in enumerate(accepted):
        mirrored = mirror_cloud(source, normals_c[c], offsets_c[c], index)
        if drop_occluding and rays is not None:
            free = rays.free(mirrored.points) & (tree.query(mirrored.points, workers=-1)[0] > support)
            dropped += int(free.sum())
            mirrored = mirrored.select(~free)
        parts.append(mirrored)
    completed = Cloud.concat(parts, name=cloud.name, role=cloud.role, viewpoint=viewpoint)

    footprint = 0
    if fill_bottom:
        if "support_plane" in cloud.meta:
            bottom = support_footprint(completed, np.asarray(cloud.meta["support_plane"], dtype=np.float64))
            footprint = len(bottom)
            completed = Cloud.concat([completed, bottom], name=cloud.name, role=cloud.role, viewpoint=viewpoint)
        else:
            warnings.append("fill_bottom: no meta['support_plane']; no footprint added")
    if not accepted:
        warnings.append(f"no candidate plane accepted ({len(points_c)} tried, score '{used_score}')")
    result = completed.replace(faces=None)
    if output_voxel_factor > 0:
        result = voxelize(completed, voxel_size=output_voxel_factor * voxel_size)

    planes = [{"point": points_c[c].tolist(), "normal": normals_c[c].tolist(), "d": float(offsets_c[c]),
               "candidate": c, "score": float(key[c])} for c in accepted]
    candidates = [{"point": points_c[c].tolist(), "normal": normals_c[c].tolist(), "d": float(offsets_c[c]),
                   **{name: float(values[c]) for name, values in stats.items()},
                   **({"proposed_normal": proposed[0][c].tolist(), "proposed_d": float(proposed[1][c])}
                      if refine_planes else {}),
                   "accepted": c in accepted, "rejected_because": reasons[c]} for c in range(len(points_c))]
    report = {"score": used_score, "corners": len(corners), "merged_corners": len(merged),
              "proposed_candidates": proposed_count,
              "candidates": candidates, "accepted": planes, "points_in": len(cloud),
              "points_voxelized": len(obj), "occluding_points_dropped": dropped,
              "footprint_points": footprint, "points_out": len(result)}
    if warnings:
        report["warnings"] = warnings
    result = result.replace(name=cloud.name, meta={**cloud.meta, "symmetry_planes": planes, "report": report})
    if plane_layer and planes:
        return [result, plane_quads(result, normals_c[accepted], offsets_c[accepted])]
    return result


def _unchanged(cloud: Cloud, why: str, warnings: list[str] = ()) -> Cloud:
    return cloud.with_meta(symmetry_planes=[], report={"warnings": [*warnings, why], "accepted": []})
