# SPDX-License-Identifier: BSD-3-Clause
"""Scoring and refinement of mirror-complete's candidate planes (private).

Refinement lives here because it is one step of scoring: it runs on the same probe, tree and
support radius (a mirrored point within ``support`` lands on the observed surface), between two
scorings of the same candidates.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from symfilter.filters._planes import reflect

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


class Rays:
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


def score_planes(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, tree: cKDTree,
                 rays: Rays | None, support: float, voxel: float, silhouette_free: bool) -> dict[str, np.ndarray]:
    """Every score (c,) of every candidate (c, 3), (c,) on ``points`` (n, 3), in batches of mirrored points."""
    n, count = len(points), len(normals)
    out = {k: np.full(count, np.nan) for k in ("summed_nn_distance", "mean_nn_voxels", "overlap_fraction",
                                                "near_mean_nn", "free_space_fraction", "outside_fraction",
                                                "violation_fraction", "visibility_score")}
    step = max(1, BATCH_POINTS // n)
    for start in range(0, count, step):
        stop = min(start + step, count)
        mirrored = reflect(points, normals[start:stop], offsets[start:stop]).reshape(-1, 3)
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


def rejection(score: str, stats: dict[str, np.ndarray], c: int, accept: float, max_free: float,
              min_overlap: float) -> str:
    """Why candidate ``c`` failed the acceptance test of ``score``."""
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


def refine(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, tree: cKDTree, support: float,
           voxel: float, rounds: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Planes (c, 3), (c,) refit as the least-squares bisector of the pairs (p, nearest observed point
    to p's mirror) they map onto each other, p in ``points`` (n, 3); a loop over candidates, each
    round vectorized."""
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
