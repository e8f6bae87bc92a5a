# SPDX-License-Identifier: BSD-3-Clause
"""Separate: split a scene into its support plane and the objects standing on it (PCL, Rusu)."""

import logging
from typing import Annotated, Literal

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from symfilter.filters._rotation import axis_point, axis_residual  # symmetry-complete's line geometry
from symfilter.filters._segment import convexity_segments, median_spacing, row_ids
from symfilter.filters._surface import fit_surface, perpendicular_basis
from symfilter.filters.symmetry_complete import symmetry_complete
from symfilter.plugin import Cloud, Length, Param, register, rel


def euclidean_clusters(points: np.ndarray, tolerance: float, cells_per_tolerance: int = 4) -> np.ndarray:
    """Label the connected components of the graph joining points closer than ``tolerance``.

    Returns an (n,) int array of component labels in ``0..k-1``: the partition PCL's
    ``EuclideanClusterExtraction`` grows by repeated radius searches, computed in one pass on the
    centroids of a voxel grid of ``tolerance / cells_per_tolerance`` (points sharing a cell are
    joined, cells whose centroids are closer than ``tolerance`` are linked). Exact up to the
    cell size; dense stereo scans have millions of point pairs within ``tolerance``, the grid
    a few thousand (table_scene_mug_stereo_textured.pcd: 12.9 s exact, 0.06 s on the grid,
    the same partition).
    """
    if len(points) == 0:
        return np.empty(0, dtype=np.int64)
    if tolerance <= 0:
        return np.arange(len(points))
    cell = row_ids(np.floor((points - points.min(axis=0)) / (tolerance / cells_per_tolerance)).astype(np.int64))
    counts = np.bincount(cell)
    centroids = np.zeros((len(counts), 3))
    np.add.at(centroids, cell, points)
    centroids /= counts[:, None]
    pairs = cKDTree(centroids).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(centroids), len(centroids)))
    return connected_components(graph, directed=False)[1][cell]


def flat_clusters(flat: np.ndarray, tolerance: float, max_cells: int = 2**24) -> np.ndarray | None:
    """(n,) labels of the 8-connected components of the occupancy of (n, 2) points on a grid of
    ``tolerance / 2``: points in touching cells join (at most 1.5 ``tolerance`` apart), an empty cell
    parts them (a gap of half a ``tolerance`` or more). A stand-in for :func:`euclidean_clusters` where
    the points are dense, as a table is: ndimage on the grid, no KD-tree (the band of a 640x480 RealSense
    frame: 0.09 s -> 0.03 s, the same benchmark scores). None when the grid would exceed ``max_cells``."""
    from scipy import ndimage

    # column by column: numpy reduces an (n, 2) array along axis 0 several times slower
    rows, cols = (np.floor((flat[:, axis] - flat[:, axis].min()) / (0.5 * tolerance)).astype(np.int64)
                  for axis in range(2))
    shape = (int(rows.max()) + 1, int(cols.max()) + 1)
    if float(shape[0]) * float(shape[1]) > max_cells:
        return None
    occupied = np.zeros(shape, dtype=bool)
    occupied[rows, cols] = True
    grid, _ = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    return grid[rows, cols] - 1


def is_degenerate(points: np.ndarray, tolerance: float) -> str | None:
    """Why ``points`` cannot hold a plane (fewer than 3, coincident, collinear), or None."""
    if len(points) < 3:
        return f"{len(points)} point(s): a plane needs at least 3"
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if singular[0] <= tolerance:
        return "all points coincide"
    if singular[1] <= tolerance * singular[0]:
        return "all points are collinear"
    return None


def fit_plane(points: np.ndarray, distance: float, iterations: int, seed: int,
              max_scored: int = 20000) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC plane ``[a, b, c, d]`` (unit normal, ``n·x + d = 0``) and the inlier mask.

    Seeded numpy RANSAC (Fischler & Bolles, CACM 24(6), 1981), kept for ``split="distance"`` so that
    its planes stay as recorded (:func:`fit_plane_sampled` is the faster one). All hypotheses are
    drawn at once, scored on a seeded sample of at most ``max_scored`` points, and the best is
    refined by least squares on its inliers (as PCL's ``optimizeModelCoefficients``), robustly.
    """
    rng = np.random.default_rng(seed)
    n = len(points)
    hypotheses = _plane_hypotheses(points, rng, iterations)
    if hypotheses is None:
        return np.zeros(4), np.zeros(n, dtype=bool)
    normals, offsets = hypotheses
    scored = points if n <= max_scored else points[np.sort(rng.choice(n, max_scored, replace=False))]
    counts = np.empty(len(normals), dtype=np.int64)
    block = max(1, 4_000_000 // len(scored))
    for start in range(0, len(normals), block):  # bounded memory: (points x block) distances at a time
        stop = start + block
        counts[start:stop] = np.count_nonzero(
            np.abs(scored @ normals[start:stop].T + offsets[start:stop]) <= distance, axis=0)
    best = int(np.argmax(counts))
    return _refined(points, np.append(normals[best], offsets[best]), distance)


def _plane_hypotheses(points: np.ndarray, rng: np.random.Generator,
                      iterations: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Planes (unit normals (k, 3), offsets (k,)) through ``iterations`` random point triples, the
    degenerate (collinear) ones left out; None when all are."""
    triples = points[rng.integers(len(points), size=(iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    valid = lengths > 1e-12 * max(float(np.ptp(points, axis=0).max()), 1e-300) ** 2
    if not valid.any():
        return None
    normals = normals[valid] / lengths[valid, None]
    return normals, -np.einsum("ij,ij->i", normals, triples[valid, 0])


def fit_plane_sampled(points: np.ndarray, distance: float, iterations: int, seed: int,
                      max_sampled: int = 20000, max_scored: int = 4000, max_refined: int = 50000,
                      confidence: float = 0.99, block: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`fit_plane`, on evenly strided samples: hypotheses from at most ``max_sampled`` points,
    scored on at most ``max_scored`` of them, the best refined (as :func:`_refined`, from the 3 x 3
    covariance) on at most ``max_refined``; the inlier mask is then taken over all points.

    At most ``iterations`` hypotheses, scored ``block`` at a time, stopping once ``confidence`` says
    none better is likely: ``log(1 - confidence) / log(1 - w**3)`` hypotheses for the best inlier share
    ``w`` so far (Hartley & Zisserman, section 4.7.1; PCL's ``RandomSampleConsensus`` with its default
    probability 0.99). Seeded numpy only, so the same input gives the same plane in every call (open3d's
    ``segment_plane`` under ``o3d.utility.random.seed`` did not: learn26 got another plane in the third
    of four calls in one process).
    """
    n = len(points)
    sample = points[:: max(1, -(-n // max_sampled))]
    if len(sample) < 3:
        return np.zeros(4), np.zeros(n, dtype=bool)
    hypotheses = _plane_hypotheses(sample, np.random.default_rng(seed), iterations)
    if hypotheses is None:
        return np.zeros(4), np.zeros(n, dtype=bool)
    normals, offsets = hypotheses
    scored = sample[:: max(1, -(-len(sample) // max_scored))]
    best, best_count, needed, start = 0, -1, float(len(normals)), 0
    while start < min(needed, len(normals)):
        stop = start + block
        counts = np.count_nonzero(np.abs(scored @ normals[start:stop].T + offsets[start:stop]) <= distance, axis=0)
        top = int(np.argmax(counts))
        if counts[top] > best_count:
            best, best_count = start + top, int(counts[top])
            share = best_count / len(scored)
            if share >= 1.0:
                break
            if share > 0.0:
                needed = np.log(1.0 - confidence) / np.log1p(-share**3)
        start = stop
    model = np.append(normals[best], offsets[best])
    model, _ = _refined(points[:: max(1, -(-n // max_refined))], model, distance, exact=False)
    return model, np.abs(points @ model[:3] + model[3]) <= distance


def _refined(points: np.ndarray, model: np.ndarray, distance: float,
             exact: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The plane ``model`` refit to its inliers' core, its inlier mask, and a canonical sign; the
    normal from the core's SVD (``exact``) or, several times faster, its 3 x 3 covariance."""
    for _ in range(3):
        residual = np.abs(points @ model[:3] + model[3])
        inliers = residual <= distance
        if not inliers.any():
            break
        # refit to the inliers' core (3 robust sigmas): object points that dip into the
        # threshold band must not tilt the plane, as they do a plain least-squares refit
        band = max(3.0 * 1.4826 * float(np.median(residual[inliers])), 1e-3 * distance)
        core = points[residual <= band]
        if len(core) < 3:
            break
        centroid = core.mean(axis=0)
        if exact:
            normal = np.linalg.svd(core - centroid, full_matrices=False)[2][2]
        else:
            centred = core - centroid
            normal = np.linalg.eigh(centred.T @ centred)[1][:, 0]
        model = np.append(normal, -normal @ centroid)
    inliers = np.abs(points @ model[:3] + model[3]) <= distance
    if model[np.argmax(np.abs(model[:3]))] < 0:  # a canonical sign; callers orient the plane
        model = -model
    return model, inliers


_LOG = logging.getLogger(__name__)


def _left_whole(cloud: Cloud, report: dict, warning: str) -> Cloud:
    """The scene's points unchanged (as given: the caller may have made it the support layer), with
    ``warning`` in its report, as its ``notice`` (the line ``symfilter run`` prints for the scan) and on
    one log line (stderr by default, for the Python API)."""
    notice = f"separate: {cloud.name}: {warning}"
    _LOG.warning(notice)
    return cloud.with_meta(report={**report, "warnings": [warning], "notice": notice})


def _clean_meta(cloud: Cloud, **meta) -> dict:
    """The input's metadata without its report, nor an earlier separate's table noise (measured on
    another plane), with ``meta`` added."""
    return {**{k: v for k, v in cloud.meta.items() if k not in ("report", "support_noise")}, **meta}


@register(category="Segmentation", uses=("viewpoint",),
          may_provide=("meta.support_plane", "meta.support_noise", "attr.object"))
def separate(
    cloud: Cloud,
    *,
    plane_distance: Annotated[Length, Param("Largest distance of a support-plane inlier from the plane.",
                                            range=(1e-9, 1e9), unit="model units")] = rel(0.01),
    min_plane_fraction: Annotated[float, Param("Smallest share of the points the support plane must hold; "
                                               "below it the scene has no support plane.",
                                               range=(0.0, 1.0))] = 0.2,
    cluster_tolerance: Annotated[Length, Param("Largest gap between two points of one object.",
                                               range=(1e-9, 1e9), unit="model units")] = rel(0.02),
    min_cluster_size: Annotated[int, Param("Fewest points an object may have.", range=(1, 2**31 - 1))] = 50,
    max_cluster_size: Annotated[int, Param("Most points an object may have.", range=(1, 2**31 - 1))] = 10**7,
    iterations: Annotated[int, Param("RANSAC iterations for the support plane.", range=(1, 10**7))] = 1000,
    seed: Annotated[int, Param("Random seed of the RANSAC; the same seed gives the same plane.",
                               range=(0, 2**31 - 1))] = 0,
    split: Annotated[Literal["distance", "convexity"],
                     Param("How objects are told apart: 'distance' joins points closer than cluster_tolerance; "
                           "'convexity' also cuts concave creases between touching or stacked objects (LCCP).")
                     ] = "distance",
    patch_spacings: Annotated[float, Param("Edge of the voxel patches of split='convexity', in median point "
                                           "spacings of the scan.", range=(1.0, 100.0))] = 6.0,
    concavity_deg: Annotated[float, Param("Largest concave bend, in degrees, that split='convexity' still "
                                          "treats as one surface.", range=(0.0, 180.0))] = 10.0,
    join_revolved: Annotated[bool, Param(
        "With split='convexity', join neighbouring pieces again when together they are one upright body of "
        "revolution that symmetry-complete's rotation accepts (a cup's outer wall and the inner wall seen "
        "through its opening): whole objects for completion. Off for part labels such as mOSD's.")] = False,
) -> list[Cloud]:
    """Split a scene into the support plane and one layer per object standing on it.

    Returns layers ``object-00``, ``object-01``, ... (role ``object``, largest first, ties broken by
    the lexicographic order of their centroids), ``support`` (role ``support``) and, when some
    points belong to no kept object, ``unassigned`` (role ``aux``). Attribute ``object`` is the
    object's index, -1 outside objects. Every layer carries ``meta["support_plane"] = [a, b, c, d]``
    (unit normal, ``n·x + d = 0``, the normal pointing to the camera, or to the objects when the
    viewpoint is unknown) so later filters can close the unseen bottom; with ``split="convexity"``
    also ``meta["support_noise"] = {"sigma": s, "range": r}``, one robust sigma of the table's depth
    error along the line of sight (its residuals over |cos| of the ray's angle to its normal) at ``r``,
    the median range of its RANSAC inliers (without a viewpoint ``r`` is None and ``s`` the residuals'
    own sigma; the distance split drops one an earlier separate measured). Degenerate scenes (fewer
    than 3 points, collinear points, no plane holding ``min_plane_fraction`` of the points) come back
    unchanged with a warning in the report; a table with no object on it comes back whole as the
    ``support`` layer (``object`` -1 everywhere), so that the filters after it leave it as it is.

    Notes
    -----
    The thesis separates objects "using Rusu's work on PCL" (section 4.1): the dominant plane is
    found by RANSAC (``pcl::SACSegmentation`` with ``SACMODEL_PLANE``; here the seeded numpy
    RANSAC :func:`fit_plane`, because open3d's ``segment_plane`` is not repeatable) and removed,
    and the rest is split by ``pcl::EuclideanClusterExtraction`` (Rusu, "Semantic 3D Object
    Maps for Everyday Manipulation in Human Living Environments", PhD thesis, TU München 2009,
    section 6.2). Euclidean clusters are the connected components of
    the graph linking points at most ``cluster_tolerance`` apart, which we compute with
    ``cKDTree.query_pairs`` and ``scipy.sparse.csgraph.connected_components``; clusters outside
    ``[min_cluster_size, max_cluster_size]`` and clusters whose median lies below the plane are
    dropped (named in the report), as in PCL's tabletop pipeline.

    ``split="convexity"`` tells apart objects that touch or stand on each other, after the
    object-centred LCCP (Stein et al., "Object Partitioning using Local Convexity", CVPR 2014; PCL's
    ``LCCPSegmentation``). Its plane comes from :func:`fit_plane_sampled` (seeded numpy RANSAC on
    strided samples, stopping at 0.99 confidence as PCL's does). The RANSAC band is narrowed to the
    table's own noise (4 robust sigmas of the residuals over the squared range from the camera, as depth
    noise grows) and the plane re-fitted at that width; only points above it and over the table's
    outline (convex hull) count. They are grouped into voxel patches of ``patch_spacings`` median point
    spacings (scale-free), each with the normal of its own points, and neighbouring patches stay joined
    when their connection is convex (normals turning towards each other by less than 6 degrees along it
    still count: noise), or concave by less than ``concavity_deg``, and passes LCCP's sanity and
    smoothness tests;
    segments lying mostly on patches seen edge-on (whose normals cannot tell convex from concave: a box's
    side at a grazing angle) join their heaviest reliable neighbour, and
    segments lighter than ``min_cluster_size`` join their heaviest neighbour. Pieces of the table band
    cut off from the table by a patch edge (the inner bottom of a pot) go to the nearest object.
    Hand-written on numpy and scipy because PCL has no maintained Python binding;
    ``python -m benchmarks.separation`` measures it on real Kinect tabletops.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> table = np.c_[np.mgrid[0:2:0.05, 0:2:0.05].reshape(2, -1).T, np.zeros(1600)]
    >>> cube = np.mgrid[0:0.3:0.05, 0:0.3:0.05, 0.05:0.35:0.05].reshape(3, -1).T
    >>> layers = separate(Cloud(np.r_[table, cube + 0.3, cube + 1.2]), min_cluster_size=10)
    >>> [(layer.name, len(layer)) for layer in layers]
    [('object-00', 216), ('object-01', 216), ('support', 1600)]
    >>> np.round(layers[0].meta["support_plane"], 6).tolist()
    [0.0, 0.0, 1.0, 0.0]
    """
    points = cloud.points
    # a degenerate scene is degenerate in any sample; a large one is judged on an evenly strided sample
    probe = points[:: max(1, len(points) // 20000)] if split == "convexity" else points
    diagonal = float(np.linalg.norm(np.ptp(probe, axis=0))) if len(probe) else 0.0
    problem = is_degenerate(probe, 1e-12 * max(diagonal, 1.0))
    if problem is not None:
        return _left_whole(cloud, {"points": len(cloud)}, f"{problem}; nothing separated")
    ransac = fit_plane_sampled if split == "convexity" else fit_plane
    plane, on_plane = ransac(points, plane_distance, iterations, seed)
    inliers = int(on_plane.sum())
    if inliers < max(3, min_plane_fraction * len(cloud)):
        warning = (f"the best plane holds {inliers} of {len(cloud)} points (< {min_plane_fraction:g}): "
                   "no support plane, the scene is left whole")
        return _left_whole(cloud, {"points": len(cloud), "plane": plane.tolist(), "plane_inliers": inliers}, warning)
    signed = points @ plane[:3] + plane[3]
    if cloud.viewpoint is not None:
        flip = cloud.viewpoint @ plane[:3] + plane[3] < 0
    else:
        off = signed[~on_plane]
        flip = np.count_nonzero(off < 0) > np.count_nonzero(off > 0)
    if flip:
        plane, signed = -plane, -signed
    plane = plane + 0.0  # no -0.0 in the JSON

    if split == "convexity":
        # the table's own noise (4 robust sigmas of its inliers), not the RANSAC band, bounds the support:
        # the inner bottom of a pot stands a few millimetres above the table
        # depth noise grows with the squared range (Khoshelham & Elberink, Sensors 12(2), 2012): the band
        # is 4 robust sigmas of range-normalised residuals, shrunk while the table holds most of it
        reference = None  # the range the residuals are normalised to
        if cloud.viewpoint is not None:
            rays = points - cloud.viewpoint
            ranges = np.linalg.norm(rays, axis=1)
            reference = float(np.median(ranges[on_plane]))
            growth = (ranges / reference) ** 2
        else:
            growth = np.ones(len(points))
        plane, signed, on_plane = _fit_table(points, plane, on_plane, growth, plane_distance, iterations, seed)
        # the table's depth noise, smooth error included (one robust sigma at the reference range): the
        # only surface known to be flat, so symmetry-complete can tell that error from empty space; an
        # error along the ray moves a point off the table by |cos| of the ray's angle to its normal only
        # (taken as at least MIN_SLANT: at grazing rays the table's own roughness is what shows)
        slant = np.ones(len(points))
        if cloud.viewpoint is not None:
            slant = np.maximum(np.abs(rays @ plane[:3]) / np.maximum(ranges, 1e-12), MIN_SLANT)
        support_noise = {"sigma": 1.4826 * float(np.median(np.abs(signed[on_plane])
                                                           / (growth[on_plane] * slant[on_plane]))),
                         "range": reference}
    rest = np.flatnonzero(~on_plane)
    if split == "convexity":
        rest = rest[_over_table(points, on_plane, rest, plane)]
    if split == "convexity":
        patch_edge = patch_spacings * max(median_spacing(points[rest]), 1e-12)
        labels = _convex_objects(points[rest], cloud.viewpoint, plane, patch_edge, concavity_deg,
                                 cluster_tolerance, min_cluster_size, join_revolved)
    else:
        labels = euclidean_clusters(points[rest], cluster_tolerance)
    count = int(labels.max()) + 1 if len(labels) else 0
    sizes = np.bincount(labels, minlength=count)
    sums = np.zeros((count, 3))
    np.add.at(sums, labels, points[rest])
    centroids = sums / np.maximum(sizes, 1)[:, None]
    above = _medians_positive(signed[rest], labels, count)
    small, large = sizes < min_cluster_size, sizes > max_cluster_size
    keep = ~small & ~large & above
    order = np.lexsort((*centroids.T[::-1], -sizes))
    kept = [int(k) for k in order if keep[k]]
    dropped = [{"points": int(sizes[k]), "centroid": centroids[k].tolist(),
                "reason": "too small" if small[k] else "too large" if large[k] else "below the support plane"}
               for k in order if not keep[k]]
    report = {"points": len(cloud), "plane": plane.tolist(), "plane_inliers": inliers,
              "clusters": len(kept), "sizes": [int(sizes[k]) for k in kept], "dropped": dropped}
    if not kept:
        # nothing on the table: the scene goes on as the support, so no later filter completes the table
        # itself (a lone die below min_cluster_size had the whole table mirrored)
        scene = cloud.with_attrs(object=np.full(len(cloud), -1, dtype=np.int32)).replace(
            role="support", meta=_clean_meta(cloud, support_plane=plane.tolist()))
        return _left_whole(scene, report, "no object stands on the support plane; nothing separated")

    index = np.full(len(cloud), -1, dtype=np.int32)
    rank = np.full(count, -1, dtype=np.int32)
    rank[kept] = np.arange(len(kept), dtype=np.int32)
    index[rest] = rank[labels]
    regained = _reattach(points, signed, on_plane, index, plane, cluster_tolerance, plane_distance)
    if split == "convexity":
        regained += _reattach_islands(points, on_plane, index, plane, patch_edge)
    on_plane &= index < 0
    report["regained_from_plane"] = regained
    report["sizes"] = np.bincount(index[index >= 0], minlength=len(kept)).tolist()
    tagged = cloud.with_attrs(object=index)
    meta = _clean_meta(cloud, support_plane=plane.tolist(),
                       **({"support_noise": support_noise} if split == "convexity" else {}))
    # each object's point indices in input order, from one stable sort (not one mask per object)
    grouped = np.argsort(index, kind="stable")
    members = np.split(grouped, np.cumsum(np.bincount(index + 1, minlength=len(kept) + 1)))[1:len(kept) + 1]
    layers = [tagged.select(ids).replace(name=f"object-{i:02d}", role="object", meta=meta)
              for i, ids in enumerate(members)]
    layers.append(tagged.select(on_plane).replace(name="support", role="support", meta=meta))
    unassigned = (index < 0) & ~on_plane
    if unassigned.any():
        layers.append(tagged.select(unassigned).replace(name="unassigned", role="aux", meta=meta))
    layers[0] = layers[0].with_meta(report=report)
    return layers


#: Least |cos| of a ray's angle to the table's normal by which its residual is taken back along the ray
#: (73 degrees off the normal): a 1 mm rough table seen at 85 degrees would read as 12 mm of depth noise.
MIN_SLANT = 0.3


def _fit_table(points: np.ndarray, plane: np.ndarray, on_plane: np.ndarray, growth: np.ndarray,
               distance: float, iterations: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Narrow the RANSAC band (``distance`` wide, ``on_plane`` (n,) bool) to the table's own noise:
    4 robust sigmas of the residuals divided by ``growth`` (n,), shrunk while the table holds most of
    the band, then a second RANSAC at that width among the first band's points (a wide band tilts
    towards whatever stands on the table). Returns the plane (oriented as given), the (n,) signed
    distances and the new (n,) support mask (below the table: within ``distance``)."""
    band = distance
    signed = points @ plane[:3] + plane[3]
    inside = on_plane.copy()
    for _ in range(4):
        band = min(max(4.0 * 1.4826 * float(np.median(np.abs(signed[inside]) / growth[inside])),
                       1e-3 * distance), band)
        inside = np.abs(signed) <= band * growth
    slab = np.flatnonzero(on_plane)
    refined, thin = fit_plane_sampled(points[slab], band * float(np.median(growth[slab])), iterations, seed)
    if thin.sum() >= 0.5 * len(slab):
        refined = refined if refined[:3] @ plane[:3] >= 0 else -refined
        plane = refined + 0.0
        signed = points @ plane[:3] + plane[3]
    return plane, signed, (signed <= band * growth) & (signed >= -distance)


def _over_table(points: np.ndarray, on_plane: np.ndarray, candidates: np.ndarray, plane: np.ndarray,
                sample: int = 4000) -> np.ndarray:
    """(k,) bool: which ``candidates`` (indices into the (n, 3) ``points``) project inside the convex
    hull of the table's points on the plane; what stands beyond the table's edge is no object on it."""
    first, second = perpendicular_basis(plane[:3])
    table = np.flatnonzero(on_plane)
    table = table[:: max(1, len(table) // sample)]
    flat = lambda ids: np.c_[points[ids] @ first, points[ids] @ second]  # noqa: E731
    return _inside_hull(flat(table), flat(candidates), degenerate=True)  # a table that is a line: keep all


def _inside_hull(outline: np.ndarray, query: np.ndarray, degenerate: bool) -> np.ndarray:
    """(m,) bool: which (m, 2) query points lie in the convex hull of the (k, 2) outline points;
    ``degenerate`` for all of them when the outline has no area (a line, a point)."""
    try:
        hull = Delaunay(outline[ConvexHull(outline).vertices])
    except QhullError:
        return np.full(len(query), degenerate)
    return hull.find_simplex(query) >= 0


def _convex_objects(points: np.ndarray, viewpoint: np.ndarray | None, plane: np.ndarray, voxel: float,
                    concavity_deg: float, tolerance: float, min_points: int, join_revolved: bool = False) -> np.ndarray:
    """(n,) object labels of the (n, 3) off-plane points: convexity segments (patches of edge ``voxel``)
    within Euclidean clusters; with ``join_revolved``, neighbouring ones that make one upright body of
    revolution joined again."""
    segments = convexity_segments(points, voxel=voxel, viewpoint=viewpoint, up=plane[:3],
                                  concavity_deg=concavity_deg, min_segment_points=min_points)
    clusters = euclidean_clusters(points, tolerance)
    labels = row_ids(np.c_[clusters, segments])
    if join_revolved:
        labels = _join_revolved(points, labels, clusters, viewpoint, plane, 2.0 * voxel)
    return labels


#: Median sine of the angle between a wall's normals and the planes through an upright axis (as
#: symmetry-complete's max_axis_residual) above which pieces are not tried as one body of revolution.
UPRIGHT_RESIDUAL = 0.12


def _join_revolved(points: np.ndarray, labels: np.ndarray, clusters: np.ndarray, viewpoint: np.ndarray | None,
                   plane: np.ndarray, reach: float) -> np.ndarray:
    """(n,) labels with neighbouring pieces (within ``reach``, in one Euclidean cluster) joined while their
    union is one body of revolution standing on ``plane``: its walls agree with one axis along the table's
    normal, and symmetry-complete's rotation passes its ring tests on it (a cup's outer wall and the inner
    wall seen through its opening). Two cans side by side, or a can on a box, share no such axis."""
    pair = np.unique(np.c_[clusters, labels], axis=0)  # (cluster, piece) rows
    shared = np.unique(pair[:, 0], return_counts=True)
    split = shared[0][shared[1] >= 2]
    if len(split) == 0 or len(points) < 20:  # no cluster was cut: nothing to join (and no normals to fit)
        return labels
    up = plane[:3]
    eye = viewpoint if viewpoint is not None else np.zeros(3)  # symmetry-complete's own assumption (PCL's frame)
    normals = fit_surface(points, eye, 16).normals
    walls = np.abs(normals @ up) < np.cos(np.radians(30.0))  # a level patch tells nothing of an upright axis
    joined = labels.copy()
    for cluster in split:
        pieces = [int(k) for k in pair[pair[:, 0] == cluster, 1]]
        members = {k: np.flatnonzero(labels == k) for k in pieces}
        trees = {k: cKDTree(points[members[k]]) for k in pieces}
        touching = {(a, b) for a in pieces for b in pieces if a < b and  # once per cluster: a few pieces
                    np.isfinite(trees[a].query(points[members[b]], distance_upper_bound=reach)[0]).any()}
        groups = sorted(([k] for k in pieces), key=lambda g: (-len(members[g[0]]), g[0]))
        while groups:
            group = groups.pop(0)
            grown = True
            while grown:
                grown = False
                for other in list(groups):
                    near = any((min(k, other[0]), max(k, other[0])) in touching for k in group)
                    parts = [members[k] for k in group + other]
                    if near and _one_body(points, normals, walls, parts, up) and _turns(points, parts, eye, plane):
                        group = group + other
                        groups.remove(other)
                        grown = True
            for k in group[1:]:
                joined[members[k]] = group[0]
    return np.unique(joined, return_inverse=True)[1].reshape(-1)


def _one_body(points: np.ndarray, normals: np.ndarray, walls: np.ndarray, parts: list[np.ndarray],
              up: np.ndarray) -> bool:
    """Whether the parts (index arrays) can be one body of revolution about an axis along ``up``: the
    walls' normals meet it, each part's too (a level part, such as a bowl's inner bottom, lies within)."""
    union = np.concatenate(parts)
    wall = union[walls[union]]
    if len(wall) < 20 or len(wall) < 0.2 * len(union):
        return False
    point = axis_point(points[wall], normals[wall], up, points[union].mean(axis=0), fallback=False)
    if point is None:  # too few steep normals to place the axis
        return False
    residual = axis_residual(points[wall], normals[wall], up, point)  # (len(wall),), in the order of ``wall``
    if np.median(residual) > UPRIGHT_RESIDUAL:
        return False
    radial = points[wall] - point
    reach = np.percentile(np.linalg.norm(radial - np.outer(radial @ up, up), axis=1), 95)
    start = 0
    for part in parts:  # ``wall`` lists each part's wall points in turn, as ``union`` lists the parts
        part_wall = part[walls[part]]
        part_residual, start = residual[start:start + len(part_wall)], start + len(part_wall)
        if len(part_wall) >= 0.2 * len(part):
            if np.median(part_residual) > UPRIGHT_RESIDUAL:
                return False
        else:
            offset = points[part].mean(axis=0) - point
            if np.linalg.norm(offset - (offset @ up) * up) > reach:
                return False
    return True


def _turns(points: np.ndarray, parts: list[np.ndarray], eye: np.ndarray, plane: np.ndarray) -> bool:
    """Whether symmetry-complete keeps a rotation of the parts' union (as tabletop-complete runs it:
    a neighbour may hide part of it)."""
    union = Cloud(points[np.sort(np.concatenate(parts))], viewpoint=eye, meta={"support_plane": plane.tolist()})
    done = symmetry_complete(union, max_planes=0, silhouette_free=False, fill_bottom=False, close_ends=False,
                             plane_layer=False, rings_share_of="swept")  # every piece must revolve
    return "rotation_axis" in done.meta


#: Share of a table-band island that must lie inside the outline of the objects around it to join them.
ENCLOSED = 0.9


def _reattach_islands(points: np.ndarray, on_plane: np.ndarray, index: np.ndarray, plane: np.ndarray,
                      gap: float, max_cells: int = 2**24) -> int:
    """Give table-band points cut off from the table by more than about ``gap`` (an island: the inner
    bottom of a pot, walled off by the pot) to the object nearest to the island, when one lies within
    two gaps. The table is the band's largest piece (:func:`flat_clusters` of the band on the plane).
    ``index`` (n,) is updated in place; returns how many points were given back."""
    band = np.flatnonzero(on_plane & (index < 0))
    owners = np.flatnonzero(index >= 0)
    if len(band) < 2 or not len(owners):
        return 0
    first, second = perpendicular_basis(plane[:3])
    on_band = points[band]
    parts = flat_clusters(np.c_[on_band @ first, on_band @ second], gap, max_cells)
    if parts is None:  # a huge sparse plane: cluster the points in 3-D instead
        parts = euclidean_clusters(points[band], gap, cells_per_tolerance=2)
    sizes = np.bincount(parts)
    island = parts != np.argmax(sizes)
    if not island.any():
        return 0
    distance, nearest = cKDTree(points[owners]).query(points[band[island]], distance_upper_bound=2.0 * gap)
    count = int(parts.max()) + 1
    # an island goes to the object nearest to its closest point, if any is near
    reached = np.isfinite(distance)
    if not reached.any():
        return 0
    island_of = parts[island]
    order = np.lexsort((distance, island_of))
    first_of = order[np.r_[True, island_of[order][1:] != island_of[order][:-1]]]
    owner_of = np.full(count, -1)
    owner_of[island_of[first_of]] = np.where(reached[first_of],
                                             index[owners[np.minimum(nearest[first_of], len(owners) - 1)]], -1)
    # only an island inside the outline of the objects around it is walled off by them (a pot's inner
    # bottom); the table beyond a flat object lying on it is cut off by the object's shadow only
    flat_band = np.c_[on_band @ first, on_band @ second][island]
    object_of = index[owners]
    touching = np.unique(np.c_[island_of[reached], object_of[nearest[reached]]], axis=0)
    for part in np.unique(touching[:, 0]):
        around = np.isin(object_of, touching[touching[:, 0] == part, 1])
        outline = points[owners[around]]
        inside = _inside_hull(np.c_[outline @ first, outline @ second], flat_band[island_of == part], False)
        if inside.mean() < ENCLOSED:
            owner_of[part] = -1
    given = owner_of[island_of]
    index[band[island][given >= 0]] = given[given >= 0]
    return int((given >= 0).sum())


def _reattach(points: np.ndarray, signed: np.ndarray, on_plane: np.ndarray, index: np.ndarray,
              plane: np.ndarray, tolerance: float, distance: float) -> int:
    """Give back to an object the plane-band points that lie above the table's own noise and under
    the object's outline (the bottom few millimetres of a box, most of a spatula lying flat);
    ``index`` (n,) is updated in place. Returns how many points were given back."""
    table = on_plane & (index < 0)
    if not table.any() or not (index >= 0).any():
        return 0
    # the table's noise: 4 robust sigmas of its points' distances (trimmed statistics)
    band = max(4.0 * 1.4826 * float(np.median(np.abs(signed[table]))), 0.1 * distance)
    candidates = np.flatnonzero(table & (signed > band))
    if not len(candidates):
        return 0
    first, second = perpendicular_basis(plane[:3])
    owners = np.flatnonzero(index >= 0)
    sample = points[owners[:: max(1, len(owners) // 2000)]]
    spacing = float(np.median(cKDTree(sample).query(sample, k=2)[0][:, 1])) if len(sample) > 1 else tolerance
    cell = max(2.0 * spacing, 1e-12)  # the outline on a grid of about the objects' point spacing
    involved = points[np.r_[owners, candidates]]  # only these need a cell (not the whole frame)
    flat = np.floor(np.c_[involved @ first, involved @ second] / cell).astype(np.int64)
    low = np.array([flat[:, 0].min(), flat[:, 1].min()])
    shape = np.array([flat[:, 0].max(), flat[:, 1].max()]) - low + 1
    keys = lambda ij: (ij[:, 0] - low[0]) * shape[1] + (ij[:, 1] - low[1])  # noqa: E731
    owner_keys, first_owner = np.unique(keys(flat[:len(owners)]), return_index=True)
    best = np.full(len(candidates), -1, dtype=np.int64)
    for di in (-1, 0, 1):  # the outline, grown by one cell
        for dj in (-1, 0, 1):
            shifted = flat[len(owners):] + (di, dj)
            inside = np.all((shifted >= low) & (shifted < low + shape), axis=1)
            at = np.searchsorted(owner_keys, keys(shifted))
            at = np.minimum(at, len(owner_keys) - 1)
            hit = inside & (owner_keys[at] == keys(shifted)) & (best < 0)
            best[hit] = owners[first_owner[at[hit]]]
    found = best >= 0
    index[candidates[found]] = index[best[found]]
    return int(found.sum())


def _medians_positive(values: np.ndarray, labels: np.ndarray, count: int) -> np.ndarray:
    """Whether each label's median of ``values`` is positive, without a loop over labels."""
    order = np.lexsort((values, labels))
    starts = np.searchsorted(labels[order], np.arange(count))
    sizes = np.bincount(labels, minlength=count)
    low = values[order][starts + (sizes - 1) // 2]
    high = values[order][starts + sizes // 2]
    return (low + high) / 2 > 0
