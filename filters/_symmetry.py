# SPDX-License-Identifier: BSD-3-Clause
"""Symmetry hypotheses of a single view and their evidence (private to symmetry-complete).

A hypothesis (mirror plane or rotation axis) maps observed points somewhere; the depth image of the
scan (:mod:`symfilter.filters._view`) says whether they land on what the camera saw (support,
with the right normal), in space it saw empty (violation), or where it could not see (neutral).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from symfilter.filters._view import FREE, HIDDEN, OUTSIDE, SURFACE, DepthView

#: Mirrored points classified per batch (candidates x probe points), to bound memory.
BATCH_POINTS = 400_000


@dataclass(frozen=True)
class Evidence:
    """Counts per hypothesis (arrays (c,)), as fractions of the probe points."""

    support: np.ndarray  # landed on the observed surface with an agreeing normal
    surface: np.ndarray  # landed on the observed surface
    hidden: np.ndarray  # landed behind it: new surface the camera could not see
    violation: np.ndarray  # soft count of points in space seen empty (free, off-silhouette, under the support)

    @property
    def consistency(self) -> np.ndarray:
        """Share of the testable points (on the surface or in seen-empty space) that agree."""
        testable = self.surface + self.violation
        return np.divide(self.support, testable, out=np.zeros_like(testable), where=testable > 0)

    def score(self, violation_weight: float) -> np.ndarray:
        return self.support - violation_weight * self.violation


class Judge:
    """Classifies transformed points against one view (and the support plane, when known)."""

    def __init__(self, view: DepthView, support_plane: np.ndarray | None, tolerance: float):
        self.view = view
        self.support_plane = support_plane
        self.tolerance = tolerance

    def classify(self, points: np.ndarray, normals: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Class (m,), normal agreement (m,) and soft violation in [0, 1] (m,) of each point."""
        kind, agree, violation = self.view.classify(points, normals)
        if self.support_plane is not None:
            below = points @ self.support_plane[:3] + self.support_plane[3] < -self.tolerance
            violation[below] = 1.0
            kind[below] = FREE
            agree &= ~below
        return kind, agree, violation

    def evidence(self, transformed: np.ndarray, normals: np.ndarray | None) -> Evidence:
        """Evidence of hypotheses from transformed probes (c, n, 3) and their normals (c, n, 3)."""
        count, n = transformed.shape[:2]
        kind, agree, violation = self.classify(transformed.reshape(-1, 3),
                                               None if normals is None else normals.reshape(-1, 3))
        shape = (count, n)
        return Evidence(support=agree.reshape(shape).mean(axis=1),
                        surface=(kind == SURFACE).reshape(shape).mean(axis=1),
                        hidden=(kind == HIDDEN).reshape(shape).mean(axis=1),
                        violation=violation.reshape(shape).mean(axis=1))


# ----------------------------------------------------------------------------------------------
# mirror planes n.x + d = 0
# ----------------------------------------------------------------------------------------------
def reflect(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(c, n, 3): ``points`` (n, 3) mirrored through each plane of ``normals`` (c, 3), ``offsets`` (c,)."""
    signed = points @ normals.T + offsets
    return points[None] - 2.0 * signed.T[:, :, None] * normals[:, None, :]


def reflect_directions(vectors: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(c, n, 3): direction vectors (n, 3) mirrored through planes with ``normals`` (c, 3)."""
    return vectors[None] - 2.0 * (vectors @ normals.T).T[:, :, None] * normals[:, None, :]


def plane_evidence(judge: Judge, probe: np.ndarray, probe_normals: np.ndarray, normals: np.ndarray,
                   offsets: np.ndarray) -> Evidence:
    """Evidence of every plane, in batches."""
    step = max(1, BATCH_POINTS // max(len(probe), 1))
    parts = []
    for start in range(0, len(normals), step):
        n, d = normals[start:start + step], offsets[start:start + step]
        parts.append(judge.evidence(reflect(probe, n, d), reflect_directions(probe_normals, n)))
    return Evidence(*(np.concatenate([getattr(p, f) for p in parts]) for f in Evidence.__dataclass_fields__))


def fibonacci_hemisphere(count: int) -> np.ndarray:
    """(count, 3) near-uniform unit vectors with z >= 0 (a plane normal and its negative are one plane)."""
    i = np.arange(count) + 0.5
    z = 1.0 - i / count
    azimuth = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.c_[r * np.cos(azimuth), r * np.sin(azimuth), z]


def dominant_normals(normals: np.ndarray, max_count: int = 4, min_share: float = 0.08,
                     radius_deg: float = 12.0) -> np.ndarray:
    """(k, 3) directions many normals share (the faces of a box): peaks of the share of normals
    within ``radius_deg`` of each direction of a half-sphere grid, strongest first."""
    bins = fibonacci_hemisphere(400)
    near = np.abs(normals @ bins.T) > np.cos(np.radians(radius_deg))  # (n, b), sign-free
    counts = near.sum(axis=0)
    found: list[np.ndarray] = []
    for b in np.argsort(-counts, kind="stable"):
        if counts[b] < min_share * len(normals) or len(found) >= max_count:
            break
        direction = bins[b]
        for radius in (radius_deg, radius_deg / 3.0):  # then a tighter mean: edge normals lean
            around = np.abs(normals @ direction) > np.cos(np.radians(radius))
            if not around.any():
                break
            direction = (normals[around] * np.sign(normals[around] @ direction)[:, None]).mean(axis=0)
            direction /= np.linalg.norm(direction)
        if all(abs(direction @ f) < np.cos(np.radians(2 * radius_deg)) for f in found):
            found.append(direction)
    return np.array(found).reshape(-1, 3)


def unique_directions(directions: np.ndarray, min_angle_deg: float = 3.0) -> np.ndarray:
    """Directions (k, 3) without (anti)parallel repeats, normalized, in input order."""
    directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    keep: list[int] = []
    limit = np.cos(np.radians(min_angle_deg))
    for index, direction in enumerate(directions):  # a few hundred directions: small
        if not keep or np.abs(directions[keep] @ direction).max() < limit:
            keep.append(index)
    return directions[keep]


def perpendicular_fan(axis: np.ndarray, step_deg: float) -> np.ndarray:
    """Unit vectors perpendicular to ``axis`` every ``step_deg`` over half a turn."""
    helper = np.eye(3)[np.argmin(np.abs(axis))]
    first = np.cross(axis, helper)
    first /= np.linalg.norm(first)
    second = np.cross(axis, first)
    angles = np.radians(np.arange(0.0, 180.0, step_deg))
    return np.cos(angles)[:, None] * first + np.sin(angles)[:, None] * second


def offset_grid(points: np.ndarray, directions: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Planes (normals (c, 3), offsets (c,)) for every direction at ``steps`` positions across the points."""
    projections = points @ directions.T  # (n, k)
    low, high = np.percentile(projections, [2, 98], axis=0)
    margin = 0.1 * (high - low)
    fractions = np.linspace(0.0, 1.0, steps)
    positions = (low - margin)[None] + fractions[:, None] * (high - low + 2 * margin)[None]  # (steps, k)
    normals = np.repeat(directions[None], steps, axis=0).reshape(-1, 3)
    return normals, -positions.reshape(-1)


def refine_plane(judge: Judge, probe: np.ndarray, probe_normals: np.ndarray, normal: np.ndarray, offset: float,
                 tolerance: float, violation_weight: float, rounds: int = 16,
                 min_improvement: float | None = None) -> tuple[np.ndarray, float]:
    """Compass search over (tilt, tilt, offset) maximizing the plane's score; steps halve when stuck.
    A move must raise the score by ``min_improvement`` (default: one probe point's worth); a larger
    value keeps a measured face normal unless tilting it clearly explains the scan better."""
    angle, shift = np.radians(2.0), tolerance
    if min_improvement is None:
        min_improvement = 1.0 / len(probe)
    moves = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    for _ in range(rounds):
        helper = np.eye(3)[np.argmin(np.abs(normal))]
        first = np.cross(normal, helper)
        first /= np.linalg.norm(first)
        second = np.cross(normal, first)
        centre = -offset * normal + (probe.mean(axis=0) @ first) * first + (probe.mean(axis=0) @ second) * second
        normals = normal + angle * (moves[:, :1] * first + moves[:, 1:2] * second)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        offsets = -(normals @ centre) + shift * moves[:, 2]
        scores = plane_evidence(judge, probe, probe_normals, normals, offsets).score(violation_weight)
        best = int(np.argmax(scores))
        if scores[best] <= scores[0] + min_improvement:
            angle, shift = angle / 2.0, shift / 2.0
            if shift < tolerance / 8.0:
                break
        else:
            normal, offset = normals[best], float(offsets[best])
    # the score is flat where silhouettes pin nothing: take the middle of its best stretch of offsets
    shifts = offset + tolerance * np.linspace(-2.0, 2.0, 33)
    scores = plane_evidence(judge, probe, probe_normals, np.repeat(normal[None], len(shifts), axis=0),
                            shifts).score(violation_weight)
    best = np.flatnonzero(scores >= scores.max() - 1e-12)
    run = best[(best >= best[0]) & (np.cumsum(np.r_[0, np.diff(best) > 1]) == 0)]  # the first contiguous stretch
    return normal, float(shifts[run].mean())


# ----------------------------------------------------------------------------------------------
# rotation axes
# ----------------------------------------------------------------------------------------------
def fit_rotation_axis(points: np.ndarray, normals: np.ndarray, rounds: int = 3,
                      max_residual: float = 0.25) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Axis (direction (3,), point (3,)) whose circles the surface normals are perpendicular to.

    The normal lines of a surface of revolution meet its axis: they belong to a linear line
    complex of pitch 0 (Pottmann, Peternell & Ravani, "An introduction to line geometry with
    applications", CAD 1999). Least squares over Plücker coordinates (n, p x n), then trimmed
    refits on the points whose normal is within ``max_residual`` (sine) of perpendicular to the
    circle through them. Returns None when the fit is degenerate; the third value is the median
    residual (sine) of the last fit.
    """
    centre = points.mean(axis=0)
    scale = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0
    local = (points - centre) / scale
    use = np.ones(len(points), dtype=bool)
    result = None
    for _ in range(rounds):
        if use.sum() < 20:
            return result
        lines = np.c_[np.cross(local[use], normals[use]), normals[use]]  # (m, 6): (p x n, n)
        m = lines.T @ lines
        a, b, c = m[:3, :3], m[:3, 3:], m[3:, 3:]
        try:
            schur = a - b @ np.linalg.solve(c, b.T)
        except np.linalg.LinAlgError:
            return result
        _, vectors = np.linalg.eigh(schur)
        direction = vectors[:, 0]
        moment = -np.linalg.solve(c, b.T @ direction)
        point = np.cross(direction, moment)  # closest point of the axis to the centroid (|direction| = 1)
        radial = local - point
        tangent = np.cross(direction, radial)
        length = np.linalg.norm(tangent, axis=1)
        residual = np.abs(np.einsum("ij,ij->i", normals, tangent)) / np.maximum(length, 1e-12)
        residual[length < 1e-9] = 0.0
        result = (direction, centre + point * scale, float(np.median(residual[use])))
        use = residual < max_residual
    if result is None:
        return None
    direction, point, residual_median = result
    return direction, axis_point(points, normals, direction, point, use), residual_median


def axis_residual(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(n,) sine of the angle between each normal and the plane through the axis and its point."""
    tangent = np.cross(direction, points - point)
    length = np.linalg.norm(tangent, axis=1)
    residual = np.abs(np.einsum("ij,ij->i", normals, tangent)) / np.maximum(length, 1e-12)
    residual[length < 1e-12] = 0.0
    return residual


def axis_point(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
               use: np.ndarray | None = None) -> np.ndarray:
    """The point where the normals that cross an axis of ``direction`` steeply meet it, seen along the
    axis: least-squares intersection of 2D lines (the line complex fit leans on noisy rim normals).
    ``point`` is the fallback and fixes the height."""
    across = normals - (normals @ direction)[:, None] * direction
    length = np.linalg.norm(across, axis=1)
    steep = length > 0.9
    if use is not None:
        steep &= use
    if steep.sum() < 20:
        return point
    helper = np.eye(3)[np.argmin(np.abs(direction))]
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    second = np.cross(direction, first)
    flat = np.c_[points[steep] @ first, points[steep] @ second]
    flat_normals = np.c_[across[steep] @ first, across[steep] @ second] / length[steep, None]
    perpendicular = np.c_[-flat_normals[:, 1], flat_normals[:, 0]]
    rhs = np.einsum("ij,ij->i", perpendicular, flat)
    solution = np.linalg.lstsq(perpendicular, rhs, rcond=None)[0]
    return solution[0] * first + solution[1] * second + (point @ direction) * direction



def profile_of(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
               cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (height, radius) profile (k, 2) of points about an axis on a grid of ``cell``, the
    (axial, radial) components (k, 2) of the mean normal of each cell, and one point of each cell (k,)."""
    relative = points - point
    height = relative @ direction
    radial = relative - height[:, None] * direction
    radius = np.linalg.norm(radial, axis=1)
    outward = radial / np.maximum(radius, 1e-12)[:, None]
    normal_hr = np.c_[normals @ direction, np.einsum("ij,ij->i", normals, outward)]
    cells = np.floor(np.c_[height, radius] / cell).astype(np.int64)
    _, first, inverse, counts = np.unique(cells, axis=0, return_index=True, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 4))
    np.add.at(sums, inverse, np.c_[height, radius, normal_hr])
    means = sums / counts[:, None]
    return means[:, :2], means[:, 2:], first


def sweep(profile: np.ndarray, profile_normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
          spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (m, 3), normals (m, 3) and profile index (m,) of the surface of revolution of a profile,
    every ``spacing`` along each circle."""
    helper = np.eye(3)[np.argmin(np.abs(direction))]
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    second = np.cross(direction, first)
    counts = np.maximum(1, np.ceil(2 * np.pi * profile[:, 1] / spacing)).astype(np.int64)
    owner = np.repeat(np.arange(len(profile)), counts)
    starts = np.cumsum(counts) - counts
    angle = 2 * np.pi * (np.arange(len(owner)) - starts[owner]) / counts[owner]
    outward = np.cos(angle)[:, None] * first + np.sin(angle)[:, None] * second
    points = point + profile[owner, :1] * direction + profile[owner, 1:] * outward
    normals = profile_normals[owner, :1] * direction + profile_normals[owner, 1:] * outward
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return points, normals, owner


def _rotate(points: np.ndarray, direction: np.ndarray, point: np.ndarray, angle: float) -> np.ndarray:
    """``points`` (n, 3) rotated by ``angle`` (radians) about the axis through ``point`` along ``direction``."""
    relative = points - point
    along = (relative @ direction)[:, None] * direction
    across = relative - along
    return point + along + np.cos(angle) * across + np.sin(angle) * np.cross(direction, across)


def refine_rotation_axis(points: np.ndarray, normals: np.ndarray, tree, observed_normals: np.ndarray,
                         direction: np.ndarray, point: np.ndarray, reach: float, angles_deg=(-60.0, -30.0, 30.0, 60.0),
                         iterations: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Refine an axis so that the scan turned about it lands on itself (point-to-plane Gauss-Newton).

    Turning the observed surface by a few angles about the true axis maps it onto itself where the
    turned and the observed parts overlap; an axis off by ``e`` moves it by about ``angle * e``.
    Correspondences: nearest observed point (``tree``, ``observed_normals``) within ``reach`` whose
    normal agrees (> 0.8); ``points`` (n, 3) and ``normals`` (n, 3) are the ones turned.
    """
    for _ in range(iterations):
        helper = np.eye(3)[np.argmin(np.abs(direction))]
        first = np.cross(direction, helper)
        first /= np.linalg.norm(first)
        second = np.cross(direction, first)
        residuals, jacobians = [], []
        for angle in np.radians(angles_deg):  # a handful of angles; each vectorized over the points
            turned = _rotate(points, direction, point, angle)
            distance, index = tree.query(turned, distance_upper_bound=reach)
            found = np.isfinite(distance)
            if found.sum() < 20:
                continue
            target, target_normal = tree.data[index[found]], observed_normals[index[found]]
            turned_normals = _rotate(normals[found], direction, np.zeros(3), angle)
            use = np.einsum("ij,ij->i", turned_normals, target_normal) > 0.8
            source = points[found][use]
            target, target_normal = target[use], target_normal[use]
            base = np.einsum("ij,ij->i", _rotate(source, direction, point, angle) - target, target_normal)
            columns = []
            step = 1e-4 * max(reach, 1e-12) * 10.0
            for change in (("d", first), ("d", second), ("p", first), ("p", second)):
                kind, vector = change
                if kind == "d":
                    tilted = direction + 1e-4 * vector
                    tilted /= np.linalg.norm(tilted)
                    moved = _rotate(source, tilted, point, angle)
                    columns.append((np.einsum("ij,ij->i", moved - target, target_normal) - base) / 1e-4)
                else:
                    moved = _rotate(source, direction, point + step * vector, angle)
                    columns.append((np.einsum("ij,ij->i", moved - target, target_normal) - base) / step)
            residuals.append(base)
            jacobians.append(np.stack(columns, axis=1))
        if not residuals:
            break
        r = np.concatenate(residuals)
        j = np.vstack(jacobians)
        scale = 1.4826 * np.median(np.abs(r)) + 1e-12
        weight = 1.0 / np.maximum(1.0, np.abs(r) / (2.0 * scale))  # Huber
        jw = j * weight[:, None]
        delta = -np.linalg.lstsq(jw.T @ j + 1e-9 * np.eye(4), jw.T @ r, rcond=None)[0]
        direction = direction + delta[0] * first + delta[1] * second
        direction /= np.linalg.norm(direction)
        point = point + delta[2] * first + delta[3] * second
        if np.linalg.norm(delta[:2]) < 1e-5 and np.linalg.norm(delta[2:]) < 1e-3 * reach:
            break
    return direction, point
