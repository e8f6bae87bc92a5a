# SPDX-License-Identifier: BSD-3-Clause
"""Mirror complete: add the unseen side of an object by mirroring it through symmetry planes."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from symfilter.filters._output import plane_quads
from symfilter.filters.voxelize import voxelize
from symfilter.plugin import Cloud, Length, Param, register

#: A mirrored point within this many voxels of an observed point "lands on" the observed surface;
#: it is also the depth slack of the free-space test (one voxel of quantisation on either side).
SUPPORT_VOXELS = 2.0
#: Angular tolerance of the free-space test: a mirrored point's ray must pass within this many
#: voxels (at the point's range) of an observed ray to be compared with it.
RAY_VOXELS = 1.5
#: Object points (a fixed-stride sample) on which candidates are scored and refined.
MAX_SCORE_POINTS = 1500
#: Mirrored points processed per batch (candidates x points), to bound memory.
BATCH_POINTS = 2_000_000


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
    merged = _merge(corners, voxel_size)
    points_c, normals_c = _candidates(merged, corner_pairs)
    if plane_bisectors:
        extra_points, extra_normals = _bisectors(cloud.meta.get("planes", []), obj.points.mean(axis=0))
        points_c, normals_c = np.r_[points_c, extra_points], np.r_[normals_c, extra_normals]
    if len(points_c) == 0:
        return _unchanged(cloud, f"{len(corners)} corners merge into {len(merged)} at voxel size "
                                 f"{voxel_size}: no pair to propose a plane", warnings)
    offsets_c = -np.einsum("cj,cj->c", normals_c, points_c) + 0.0
    proposed_count = len(points_c)
    unique = _distinct(normals_c, offsets_c, diagonal, min_mirror_difference)
    points_c, normals_c, offsets_c = points_c[unique], normals_c[unique], offsets_c[unique]

    support = SUPPORT_VOXELS * voxel_size
    tree = cKDTree(obj.points)
    proposed = (normals_c.copy(), offsets_c.copy())
    rays = None if viewpoint is None else _Rays(cloud.points, viewpoint, RAY_VOXELS * voxel_size, support)
    # scores are fractions and means: a fixed-stride sample of the object gives them to ~1 %
    probe = obj.points[:: max(1, -(-len(obj) // MAX_SCORE_POINTS))]
    stats = _score(probe, normals_c, offsets_c, tree, rays, support, voxel_size, silhouette_free)
    if refine_planes:
        # refine only plausible candidates (a scene can propose hundreds); then score them again
        plausible = stats["overlap_fraction"] >= 0.5 * min_overlap
        if "violation_fraction" in stats:
            plausible &= stats["violation_fraction"] <= min(1.0, 4.0 * max_free_space + 0.1)
        chosen = np.flatnonzero(plausible)
        if len(chosen):
            normals_c[chosen], offsets_c[chosen] = _refine(probe, normals_c[chosen], offsets_c[chosen],
                                                           tree, support, voxel_size)
            points_c = points_c - (np.einsum("cj,cj->c", normals_c, points_c) + offsets_c)[:, None] * normals_c
            again = _score(probe, normals_c[chosen], offsets_c[chosen], tree, rays, support, voxel_size,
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
            reasons[c] = _rejection(used_score, stats, c, accept_score, max_free_space, min_overlap)
            continue
        if accepted:
            difference = _difference(normals_c[accepted], offsets_c[accepted], normals_c[c], offsets_c[c], diagonal)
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
        mirrored = _mirror_cloud(source, normals_c[c], offsets_c[c], index)
        if drop_occluding and rays is not None:
            free = rays.free(mirrored.points) & (tree.query(mirrored.points, workers=-1)[0] > support)
            dropped += int(free.sum())
            mirrored = mirrored.select(~free)
        parts.append(mirrored)
    completed = Cloud.concat(parts, name=cloud.name, role=cloud.role, viewpoint=viewpoint)

    footprint = 0
    if fill_bottom:
        if "support_plane" in cloud.meta:
            bottom = _footprint(completed, np.asarray(cloud.meta["support_plane"], dtype=np.float64))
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


def _merge(corners: np.ndarray, radius: float) -> np.ndarray:
    """Average corners that are closer than ``radius`` (transitively) into one."""
    pairs = cKDTree(corners).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(corners),) * 2)
    _, label = connected_components(graph, directed=False)
    sums = np.zeros((label.max() + 1, 3))
    np.add.at(sums, label, corners)
    return sums / np.bincount(label)[:, None]


def _candidates(corners: np.ndarray, which: str) -> tuple[np.ndarray, np.ndarray]:
    """Planes (point, unit normal) bisecting corner pairs; normals point to their largest +axis."""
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


def _difference(normals: np.ndarray, offsets: np.ndarray, normal: np.ndarray, offset: float,
                diagonal: float) -> np.ndarray:
    """The thesis's mirror difference, here 1 - |n1.n2| + |d1 - d2| / diagonal (d2 sign-aligned)."""
    cosine = normals @ normal
    return 1.0 - np.abs(cosine) + np.abs(offsets - np.sign(cosine) * offset) / diagonal


def _distinct(normals: np.ndarray, offsets: np.ndarray, diagonal: float, threshold: float) -> np.ndarray:
    """Indices of the candidates left after dropping those closer than ``threshold`` to an earlier
    one (many corner pairs propose the same plane; each distinct plane is scored once)."""
    keep: list[int] = []
    for c in range(len(normals)):  # greedy over candidates; each test is vectorized over the kept
        if not keep or _difference(normals[keep], offsets[keep], normals[c], offsets[c], diagonal).min() >= threshold:
            keep.append(c)
    return np.array(keep, dtype=np.int64)


def _bisectors(planes: list[dict], centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planes (point, unit normal) equidistant from each pair of planes n.x + d = 0: the mirror
    that maps one onto the other; the point is the centre's projection."""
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


def _reflect(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(c, n, 3): ``points`` (n, 3) mirrored through each plane n.x + d = 0 of (c, 3), (c,)."""
    signed = points @ normals.T + offsets  # (n, c)
    return points[None] - 2.0 * signed.T[:, :, None] * normals[:, None, :]


class _Rays:
    """Observed ranges around the viewpoint: which query points lie in space the camera saw empty."""

    def __init__(self, observed: np.ndarray, viewpoint: np.ndarray, lateral: float, slack: float):
        offsets = observed - viewpoint
        self.range = np.linalg.norm(offsets, axis=1)
        keep = self.range > 0
        self.range = self.range[keep]
        self.tree = cKDTree(offsets[keep] / self.range[keep, None])
        self.viewpoint, self.lateral, self.slack = viewpoint, lateral, slack

    def free(self, points: np.ndarray) -> np.ndarray:
        """Bool (n,): an observed ray passes within ``lateral`` of the point and every such ray
        (up to 4) saw a surface more than ``slack`` beyond it."""
        return self.classify(points)[0]

    def classify(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bools (n,), (n,): in space seen empty (see :meth:`free`), and on the silhouette (some
        observed ray passes within ``lateral``), from one k-nearest-ray query."""
        offsets = points - self.viewpoint
        ranges = np.linalg.norm(offsets, axis=1)
        units = offsets / np.maximum(ranges, 1e-300)[:, None]
        k = min(4, len(self.range))
        angle, index = self.tree.query(units, k=k, workers=-1)
        angle, index = angle.reshape(len(points), k), index.reshape(len(points), k)
        near = angle <= self.lateral / np.maximum(ranges, 1e-300)[:, None]
        beyond = self.range[index] > ranges[:, None] + self.slack
        return near.any(axis=1) & np.all(beyond | ~near, axis=1), near[:, 0]


def _score(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, tree: cKDTree,
           rays: _Rays | None, support: float, voxel: float, silhouette_free: bool) -> dict[str, np.ndarray]:
    """Every score of every candidate, computed in batches of mirrored points."""
    n, count = len(points), len(normals)
    out = {k: np.full(count, np.nan) for k in ("summed_nn_distance", "mean_nn_voxels", "overlap_fraction",
                                                "near_mean_nn", "free_space_fraction", "outside_fraction",
                                                "violation_fraction", "visibility_score")}
    step = max(1, BATCH_POINTS // n)
    for start in range(0, count, step):
        stop = min(start + step, count)
        mirrored = _reflect(points, normals[start:stop], offsets[start:stop]).reshape(-1, 3)
        distance = tree.query(mirrored, workers=-1)[0].reshape(stop - start, n)
        near = distance <= support
        out["summed_nn_distance"][start:stop] = distance.sum(axis=1)
        out["mean_nn_voxels"][start:stop] = distance.mean(axis=1) / voxel
        out["overlap_fraction"][start:stop] = near.mean(axis=1)
        near_sum = np.where(near, distance, 0.0).sum(axis=1)
        near_mean = np.divide(near_sum, near.sum(axis=1), out=np.full(stop - start, support),
                              where=near.any(axis=1))
        out["near_mean_nn"][start:stop] = near_mean
        if rays is not None:
            free, seen = rays.classify(mirrored)
            free = free.reshape(stop - start, n) & ~near
            outside = ~seen.reshape(stop - start, n) & ~near
            violation = (free | outside) if silhouette_free else free
            out["free_space_fraction"][start:stop] = free.mean(axis=1)
            out["violation_fraction"][start:stop] = violation.mean(axis=1)
            out["outside_fraction"][start:stop] = outside.mean(axis=1)
            out["visibility_score"][start:stop] = violation.mean(axis=1) + near_mean / support
    if rays is None:
        for key in ("free_space_fraction", "outside_fraction", "violation_fraction", "visibility_score"):
            del out[key]
    return out


def _refine(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, tree: cKDTree, support: float,
            voxel: float, rounds: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Refit each plane as the least-squares bisector of the pairs (p, nearest observed point to
    p's mirror) it maps onto each other; a loop over candidates, each round vectorized."""
    normals, offsets = normals.copy(), offsets.copy()
    for c in range(len(normals)):
        n, d = normals[c], offsets[c]
        for _ in range(rounds):
            mirrored = points - 2.0 * (points @ n + d)[:, None] * n
            distance, nearest = tree.query(mirrored)  # a few thousand points: threads cost more than they save
            partner = tree.data[nearest]
            chord = points - partner
            length = np.linalg.norm(chord, axis=1)
            # pairs far from the plane pin its direction; pairs that map onto themselves do not
            use = (distance <= support) & (length > 2.0 * voxel)
            if use.sum() < 10:
                break
            units = chord[use] / length[use, None]
            units *= np.sign(units @ n)[:, None]
            new_n = units.mean(axis=0)
            new_n /= np.linalg.norm(new_n)
            if new_n @ n < np.cos(np.radians(10.0)):  # a jump means the pairs are not one mirror
                break
            midpoints = 0.5 * (points[use] + partner[use])
            new_d = -float(np.median(midpoints @ new_n))
            converged = abs(new_d - d) < 1e-3 * voxel and new_n @ n > 1 - 1e-9
            n, d = new_n, new_d
            if converged:
                break
        normals[c], offsets[c] = n, d
    return normals, offsets


def _rejection(score: str, stats: dict[str, np.ndarray], c: int, accept: float, max_free: float,
               min_overlap: float) -> str:
    if score == "sum":
        return f"summed_nn_distance {stats['summed_nn_distance'][c]:.4g} >= accept_score {accept}"
    if score == "mean":
        return f"mean_nn_voxels {stats['mean_nn_voxels'][c]:.4g} >= accept_score {accept}"
    why = []
    if stats["violation_fraction"][c] > max_free:
        why.append(f"violation_fraction {stats['violation_fraction'][c]:.3f} > max_free_space {max_free}")
    if stats["overlap_fraction"][c] < min_overlap:
        why.append(f"overlap_fraction {stats['overlap_fraction'][c]:.3f} < min_overlap {min_overlap}")
    return "; ".join(why)


def _mirror_cloud(obj: Cloud, normal: np.ndarray, offset: float, index: int) -> Cloud:
    points = _reflect(obj.points, normal[None], np.array([offset]))[0]
    normals = None
    if obj.normals is not None:
        normals = obj.normals - 2.0 * (obj.normals @ normal)[:, None] * normal
    attrs = {**obj.attrs, "synthesized": np.ones(len(obj), dtype=obj.attrs["synthesized"].dtype),
             "mirror": np.full(len(obj), index, dtype=np.int32)}
    return obj.replace(points=points, normals=normals, attrs=attrs)


def _footprint(cloud: Cloud, plane: np.ndarray) -> Cloud:
    """The cloud projected onto the support plane a.x + d = 0, normals pointing away from it."""
    normal, offset = plane[:3], plane[3]
    scale = np.linalg.norm(normal)
    normal, offset = normal / scale, offset / scale
    signed = cloud.points @ normal + offset
    down = -np.sign(np.mean(signed)) * normal if np.mean(signed) else -normal
    attrs = {**cloud.attrs, "synthesized": np.ones(len(cloud), dtype=cloud.attrs["synthesized"].dtype),
             "mirror": np.full(len(cloud), -1, dtype=np.int32)}
    normals = None if cloud.normals is None else np.tile(down, (len(cloud), 1))
    return cloud.replace(points=cloud.points - signed[:, None] * normal, normals=normals, attrs=attrs)
