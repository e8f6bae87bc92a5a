# SPDX-License-Identifier: BSD-3-Clause
"""Convexity segmentation of the points above a table: voxel patches, their adjacency, and the
LCCP connection test (Stein et al., "Object Partitioning using Local Convexity", CVPR 2014)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def median_spacing(points: np.ndarray, sample: int = 2000) -> float:
    """Median distance from a point to its nearest neighbour, on an evenly strided sample; (n, 3) in."""
    if len(points) < 2:
        return 0.0
    probe = points[:: max(1, len(points) // sample)]
    distances = cKDTree(points).query(probe, k=2)[0][:, 1]
    return float(np.median(distances))


def row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) ids ``0..k-1`` of the distinct rows of the (n, d) non-negative int ``rows``, in their
    lexicographic order: ``np.unique(rows, axis=0, return_inverse=True)[1]`` through one mixed-radix
    int64 key (a 1-D sort, several times faster than unique over rows)."""
    if len(rows) == 0:
        return np.empty(0, dtype=np.int64)
    radix = rows.max(axis=0).astype(np.int64) + 1
    if float(np.prod(radix.astype(float))) >= 2.0**62:  # the key would overflow: fall back
        return np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1)
    key = np.zeros(len(rows), dtype=np.int64)
    for column, size in zip(rows.T, radix):
        key = key * size + column
    return np.unique(key, return_inverse=True)[1].reshape(-1)


def voxel_patches(points: np.ndarray, size: float, phase: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group points by a voxel grid of edge ``size``, its cells starting at the points' minimum less
    ``phase`` (a fraction of ``size``; ``python -m benchmarks.separation --phases`` measures how much
    the results depend on where the grid falls).

    Returns the (n,) voxel of every point, the (v, 3) centroids and the (v,) point counts; voxels are
    numbered in the lexicographic order of their grid cells (deterministic).
    """
    voxel = row_ids(np.floor((points - points.min(axis=0)) / size + phase).astype(np.int64))
    counts = np.bincount(voxel)
    centroids = np.stack([np.bincount(voxel, points[:, axis]) for axis in range(3)], axis=1) / counts[:, None]
    return voxel, centroids, counts


#: A patch whose points spread across their line by less than this share of its edge is a line: a
#: sliver the grid cuts off a face (one scanner row) fixes no normal (a full face patch spreads 0.29).
LINE_SPREAD = 0.06


def patch_normals(points: np.ndarray, voxel_of: np.ndarray, centroids: np.ndarray, viewpoint: np.ndarray | None,
                  up: np.ndarray, radius: float, min_points: int = 5, min_spread: float = 0.0) -> np.ndarray:
    """(v, 3) unit normals of the voxel patches: the least principal axis of each patch's own points
    (the (n, 3) ``points``, grouped by ``voxel_of`` (n,)), so that a normal never blends the two sides
    of a crease; patches of fewer than ``min_points`` points take the normal of their centroid's
    neighbourhood within ``radius``, and so do patches whose points lie along a line (spread across it
    by less than ``min_spread``, a length). Normals point to the camera, or along ``up`` when it is unknown."""
    import open3d as o3d

    count = len(centroids)
    sizes = np.bincount(voxel_of, minlength=count).astype(float)
    local = points - centroids[voxel_of]
    covariance = np.empty((count, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            covariance[:, i, j] = covariance[:, j, i] = np.bincount(voxel_of, local[:, i] * local[:, j], count)
    variances, axes = np.linalg.eigh(covariance / np.maximum(sizes, 1)[:, None, None])
    normals = axes[:, :, 0]
    sparse = (sizes < min_points) | (np.sqrt(np.maximum(variances[:, 1], 0.0)) < min_spread)
    if sparse.any():
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centroids))
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
        normals[sparse] = np.asarray(cloud.normals)[sparse]
    towards = (viewpoint - centroids) if viewpoint is not None else np.broadcast_to(up, centroids.shape)
    flip = np.einsum("ij,ij->i", normals, towards) < 0
    normals[flip] *= -1
    return normals


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise angle between (m, 3) vectors, in degrees (0 for a zero vector)."""
    cosine = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def convex_edges(centroids: np.ndarray, normals: np.ndarray, pairs: np.ndarray, *, concavity_deg: float,
                 smoothness: float, voxel: float, seed: float, sanity: bool = True,
                 reliable: np.ndarray | None = None, convex_tolerance_deg: float = 0.0) -> np.ndarray:
    """Which adjacency ``pairs`` (m, 2) join one object: LCCP's ``connIsConvex`` on every pair at once.

    A connection is kept when it is convex (normals turn away from each other, or towards each other by
    less than ``convex_tolerance_deg`` along the connection: noise on a flat or gently convex surface),
    or concave by less than ``concavity_deg``; convex-looking connections whose direction runs along the two surfaces'
    intersection line are refused (LCCP's sanity criterion: a box on a box), and so are steps between
    nearly parallel patches higher than ``smoothness * voxel`` beyond what the normals explain.
    A convex connection counts only between ``reliable`` (v,) patches (when given): a patch seen edge-on
    has a normal whose side the camera cannot tell, and a flipped normal makes a concave crease look
    convex. Returns an (m,) bool array.
    """
    source, target = pairs[:, 0], pairs[:, 1]
    n_s, n_t = normals[source], normals[target]
    t_to_s = centroids[source] - centroids[target]
    normal_angle = _angle_deg(n_s, n_t)
    # (n_s - n_t) . d / |d| is 2 sin(bend / 2) for normals bending by ``bend`` along the connection d
    margin = -2.0 * np.sin(np.radians(convex_tolerance_deg) / 2.0)
    convex = np.einsum("ij,ij->i", n_s - n_t, t_to_s) >= margin * np.linalg.norm(t_to_s, axis=1)
    if reliable is not None:
        convex &= reliable[source] & reliable[target]
    keep = convex | (normal_angle < concavity_deg)
    crossing = np.cross(n_s, n_t)
    if sanity:
        intersection = _angle_deg(crossing, t_to_s)
        intersection = np.minimum(intersection, 180.0 - intersection)
        threshold = 60.0 / (1.0 + np.exp(-0.25 * (normal_angle - 25.0)))
        keep &= intersection >= threshold
    expected = np.linalg.norm(crossing, axis=1) * seed
    step = np.minimum(np.abs(np.einsum("ij,ij->i", t_to_s, n_s)), np.abs(np.einsum("ij,ij->i", t_to_s, n_t)))
    keep &= step <= expected + smoothness * voxel
    return keep


def _to_heaviest(a: np.ndarray, b: np.ndarray, weight: np.ndarray, count: int) -> np.ndarray:
    """(count,) target of every segment for the candidate moves ``a[i] -> b[i]`` (k,): each segment that
    may move goes to its heaviest candidate (the lowest label on a tie), every other one stays."""
    order = np.lexsort((b, -weight[b], a))
    a, b = a[order], b[order]
    first = np.r_[True, a[1:] != a[:-1]]
    target = np.arange(count)
    target[a[first]] = b[first]
    return target


def merge_small(labels: np.ndarray, pairs: np.ndarray, sizes_of: np.ndarray, min_size: float,
                max_rounds: int = 8) -> np.ndarray:
    """Give every segment lighter than ``min_size`` to the heaviest segment it touches, as LCCP's
    ``mergeSmallSegments``. ``labels`` (v,) per node, ``pairs`` (m, 2) adjacency, ``sizes_of`` (v,)
    node weights; returns the new (v,) labels.

    In a round a segment only moves to a neighbour that ranks higher (heavier, or as heavy with a lower
    label), so the moves form a forest and following them (pointer jumping) ends at a root; rounds
    repeat while a light segment still moves (one that touched only lighter ones may now touch more).
    """
    for _ in range(max_rounds):
        count = int(labels.max()) + 1
        weight = np.bincount(labels, sizes_of, minlength=count)
        a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
        across = a != b
        a, b = np.r_[a[across], b[across]], np.r_[b[across], a[across]]
        moves = ((weight[b] > weight[a]) | ((weight[b] == weight[a]) & (b < a))) & (weight[a] < min_size)
        a, b = a[moves], b[moves]
        if not len(a):
            break
        target = _to_heaviest(a, b, weight, count)
        while not np.array_equal(target[target], target):
            target = target[target]
        labels = target[labels]
    return labels


def merge_unreliable(labels: np.ndarray, pairs: np.ndarray, sizes_of: np.ndarray, unreliable_of: np.ndarray,
                     share: float = 0.5, max_rounds: int = 64) -> np.ndarray:
    """Give every segment most of whose weight (more than ``share``) lies on unreliable patches (seen edge-on:
    their normals say nothing of convexity) to the heaviest reliable segment it touches. ``labels`` (v,) per
    node, ``pairs`` (m, 2) adjacency, ``sizes_of`` (v,) node weights, ``unreliable_of`` (v,) bool; returns the
    new (v,) labels (a strip of a box's side seen edge-on goes back to the box)."""
    count = int(labels.max()) + 1
    weight = np.bincount(labels, sizes_of, minlength=count)
    # weak or not is judged once, on the segments as cut: a reliable segment that takes a strip stays
    # reliable (and never moves), and a strip that joins a reliable one makes it no weaker
    weak = np.bincount(labels, sizes_of * unreliable_of, minlength=count) > share * weight
    for _ in range(max_rounds):  # a strip may touch only other strips until one of them has moved
        a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
        a, b = np.r_[a, b], np.r_[b, a]
        moves = weak[a] & ~weak[b]
        a, b = a[moves], b[moves]
        if not len(a):
            break
        labels = _to_heaviest(a, b, weight, count)[labels]
        weight = np.bincount(labels, sizes_of, minlength=count)  # a moved strip's label is its target's now
    return labels


@dataclass(frozen=True)
class PatchGraph:
    """Voxel patches of a cloud and their connections: the (n,) patch of every point, (v, 3) centroids,
    (v,) point counts, (v, 3) normals, (m, 2) neighbour pairs, (m,) which pairs join one object
    (:func:`convex_edges`) and (v,) which patches face the camera enough to judge convexity (None
    without a viewpoint)."""

    voxel_of: np.ndarray
    centroids: np.ndarray
    counts: np.ndarray
    normals: np.ndarray
    pairs: np.ndarray
    keep: np.ndarray
    reliable: np.ndarray | None


def patch_graph(points: np.ndarray, *, voxel: float, viewpoint: np.ndarray | None, up: np.ndarray,
                concavity_deg: float = 10.0, smoothness: float = 0.5, normal_radius: float = 3.0,
                grazing_deg: float = 80.0, adjacency: float = 1.5, convex_tolerance_deg: float = 6.0) -> PatchGraph:
    """The :class:`PatchGraph` of the (n, 3) ``points`` (n > 0): voxels of edge ``voxel`` are the patches
    (LCCP uses supervoxels); neighbours are voxels whose centroids lie within ``adjacency`` voxel edges;
    normals come from ``normal_radius`` voxel edges; patches seen more obliquely than ``grazing_deg``
    are unreliable."""
    voxel_of, centroids, counts = voxel_patches(points, voxel)
    normals = patch_normals(points, voxel_of, centroids, viewpoint, up, normal_radius * voxel,
                            min_spread=LINE_SPREAD * voxel)
    pairs = cKDTree(centroids).query_pairs(adjacency * voxel, output_type="ndarray")
    reliable = None
    if viewpoint is not None:
        sight = viewpoint - centroids
        facing = np.einsum("ij,ij->i", normals, sight) / np.linalg.norm(sight, axis=1)
        reliable = (facing > np.cos(np.radians(grazing_deg))) & (counts >= 5)
    if len(pairs):
        keep = convex_edges(centroids, normals, pairs, concavity_deg=concavity_deg, smoothness=smoothness,
                            voxel=voxel, seed=adjacency * voxel, reliable=reliable,
                            convex_tolerance_deg=convex_tolerance_deg)
    else:
        pairs, keep = np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=bool)
    return PatchGraph(voxel_of, centroids, counts, normals, pairs, keep, reliable)


def convexity_segments(points: np.ndarray, *, min_segment_points: int = 0, **graph_options) -> np.ndarray:
    """(n,) segment label per point (``0..k-1``, numbered by first voxel) of the (n, 3) ``points``.

    Segments are the connected components of the kept connections of the :func:`patch_graph` built
    with ``graph_options`` (its keyword arguments: ``voxel``, ``viewpoint``, ``up``, ...);
    segments lying mostly on patches seen edge-on join their heaviest reliable neighbour
    (:func:`merge_unreliable`), then segments of fewer than ``min_segment_points`` points are merged
    into their largest neighbour.
    """
    if len(points) == 0:
        return np.empty(0, dtype=np.int64)
    graph = patch_graph(points, **graph_options)
    joined = graph.pairs[graph.keep]
    count = len(graph.centroids)
    adjacency_matrix = coo_matrix((np.ones(len(joined), dtype=np.int8), (joined[:, 0], joined[:, 1])),
                                  shape=(count, count))
    labels = connected_components(adjacency_matrix, directed=False)[1]
    weights = graph.counts.astype(float)
    if len(graph.pairs) and graph.reliable is not None:
        labels = merge_unreliable(labels, graph.pairs, weights, ~graph.reliable)
    if min_segment_points > 0 and len(graph.pairs):
        labels = merge_small(labels, graph.pairs, weights, min_segment_points)
    _, labels = np.unique(labels, return_inverse=True)
    return labels.reshape(-1)[graph.voxel_of]
