# SPDX-License-Identifier: BSD-3-Clause
"""Rotation-axis hypotheses: line-complex fit, refinement, profile and sweep (private to symmetry-complete)."""

from __future__ import annotations

import numpy as np

from symfilter.filters._evidence import Judge
from symfilter.filters._surface import perpendicular_basis
from symfilter.filters._view import HIDDEN, SURFACE

#: Profile cell of a rotation, in point spacings.
PROFILE_CELL = 1.0
#: Points turned about a candidate axis to refine it.
AXIS_PROBE = 500
#: A swept ring is kept when this share of its testable points lands on the scan with agreeing normals.
RING_AGREEMENT = 0.7
#: A profile cell is wall (for end caps) when its normal's axial part is below this share.
WALL_SLOPE = 0.3


#: Normal lines passing the centre closer than this share of the radius, in the median, make a ball
#: (tuning half: balls and apples 0.03-0.29 with Kinect noise; cans, cups, boxes, bottles 0.48-0.68).
BALL_SPREAD = 0.35


def ball_centre(points: np.ndarray, normals: np.ndarray) -> np.ndarray | None:
    """(3,) the point every normal line passes near (a ball's centre): the least-squares point
    closest to the lines, if their median distance to it is below ``BALL_SPREAD`` of the median
    radius and that radius is within the points' extent (bbox diagonal); else None. A nearly flat
    patch (a box's face split off by ``separate``) has lines that meet metres away, nearly in a point
    relative to so long a radius: no ball, and a sweep that size would not fit in memory."""
    projector = np.eye(3)[None] - normals[:, :, None] * normals[:, None, :]  # (n, 3, 3)
    try:
        centre = np.linalg.solve(projector.sum(axis=0), np.einsum("nij,nj->i", projector, points))
    except np.linalg.LinAlgError:
        return None
    offsets = centre - points
    miss = np.linalg.norm(np.cross(offsets, normals), axis=1)
    radius = float(np.median(np.linalg.norm(offsets, axis=1)))
    extent = float(np.linalg.norm(np.ptp(points, axis=0)))
    return centre if np.median(miss) < BALL_SPREAD * radius and radius <= extent else None


def fit_sphere_centre(points: np.ndarray, centre: np.ndarray, iterations: int = 10) -> np.ndarray:
    """(3,) the centre of the sphere nearest the (n, 3) points, by Gauss-Newton on the distances to it
    from ``centre``: depth noise is zero-mean along the rays, so the fit to the raw points is not biased
    the way normal lines from noisy plane fits are (a noisy ball's met 2-4 mm towards the camera).
    A fit whose radius runs beyond the points' extent (bbox diagonal) has left the ball: ``centre``
    is returned unchanged."""
    start = centre
    extent = float(np.linalg.norm(np.ptp(points, axis=0)))
    radius = float(np.median(np.linalg.norm(points - centre, axis=1)))
    for _ in range(iterations):
        offsets = points - centre
        distance = np.maximum(np.linalg.norm(offsets, axis=1), 1e-12)
        jacobian = np.c_[-offsets / distance[:, None], -np.ones(len(points))]
        step = np.linalg.lstsq(jacobian, radius - distance, rcond=None)[0]
        centre, radius = centre + step[:3], radius + step[3]
        if np.linalg.norm(step) < 1e-9 * max(radius, 1e-12):
            break
    return centre if np.isfinite(radius) and abs(radius) <= extent else start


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
        residual = axis_residual(local, normals, direction, point, on_axis=1e-9)
        result = (direction, centre + point * scale, float(np.median(residual[use])))
        use = residual < max_residual
    if result is None:
        return None
    direction, point, residual_median = result
    return direction, axis_point(points, normals, direction, point, use), residual_median


def axis_residual(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
                  on_axis: float = 1e-12) -> np.ndarray:
    """(n,) sine of the angle between each normal and the plane through the axis and its point
    (0 for points within ``on_axis`` of the axis, where that plane is undefined)."""
    tangent = np.cross(direction, points - point)
    length = np.linalg.norm(tangent, axis=1)
    residual = np.abs(np.einsum("ij,ij->i", normals, tangent)) / np.maximum(length, 1e-12)
    residual[length < on_axis] = 0.0
    return residual


def axis_point(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
               use: np.ndarray | None = None, fallback: bool = True) -> np.ndarray | None:
    """The point where the normals that cross an axis of ``direction`` steeply meet it, seen along the
    axis: least-squares intersection of 2D lines (the line complex fit leans on noisy rim normals).
    ``point`` fixes the height, and is returned when fewer than 20 normals are steep (None without
    ``fallback``)."""
    across = normals - (normals @ direction)[:, None] * direction
    length = np.linalg.norm(across, axis=1)
    steep = length > 0.9
    if use is not None:
        steep &= use
    if steep.sum() < 20:
        return point if fallback else None
    first, second = perpendicular_basis(direction)
    flat = np.c_[points[steep] @ first, points[steep] @ second]
    flat_normals = np.c_[across[steep] @ first, across[steep] @ second] / length[steep, None]
    perpendicular = np.c_[-flat_normals[:, 1], flat_normals[:, 0]]
    rhs = np.einsum("ij,ij->i", perpendicular, flat)
    solution = np.linalg.lstsq(perpendicular, rhs, rcond=None)[0]
    return solution[0] * first + solution[1] * second + (point @ direction) * direction


def profile_of(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
               cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (height, radius) profile (k, 2) of points about an axis on a grid of ``cell``, the
    (axial, radial) components (k, 2) of the mean normal of each cell, one point of each cell (k,)
    and how many points each cell holds (k,)."""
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
    return means[:, :2], means[:, 2:], first, counts


def sweep(profile: np.ndarray, profile_normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
          spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (m, 3), normals (m, 3) and profile index (m,) of the surface of revolution of a profile,
    every ``spacing`` along each circle."""
    first, second = perpendicular_basis(direction)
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
                         iterations: int = 4, fixed_direction: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Refine an axis so that the scan turned about it lands on itself (point-to-plane Gauss-Newton).

    Turning the observed surface by a few angles about the true axis maps it onto itself where the
    turned and the observed parts overlap; an axis off by ``e`` moves it by about ``angle * e``.
    Correspondences: nearest observed point (``tree``, ``observed_normals``) within ``reach`` whose
    normal agrees (> 0.8); ``points`` (n, 3) and ``normals`` (n, 3) are the ones turned.
    ``fixed_direction`` moves the point only (an axis along a support plane's normal).
    """
    for _ in range(iterations):
        first, second = perpendicular_basis(direction)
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
        if fixed_direction:
            j, jw = j[:, 2:], jw[:, 2:]
            delta = np.r_[0.0, 0.0, -np.linalg.lstsq(jw.T @ j + 1e-9 * np.eye(2), jw.T @ r, rcond=None)[0]]
        else:
            delta = -np.linalg.lstsq(jw.T @ j + 1e-9 * np.eye(4), jw.T @ r, rcond=None)[0]
        direction = direction + delta[0] * first + delta[1] * second
        direction /= np.linalg.norm(direction)
        point = point + delta[2] * first + delta[3] * second
        if np.linalg.norm(delta[:2]) < 1e-5 and np.linalg.norm(delta[2:]) < 1e-3 * reach:
            break
    return direction, point


def crosses_object(points: np.ndarray, direction: np.ndarray, point: np.ndarray) -> bool:
    """Whether the axis passes within the points' bounding box (an axis's point is arbitrary along it)."""
    low, high = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (low + high)
    closest = point + ((centre - point) @ direction) * direction  # the axis's point nearest the box centre
    return bool(np.linalg.norm(closest - centre) <= 0.5 * np.linalg.norm(high - low))


def search_rotation(judge: Judge, surface, additions, *, max_axis_residual: float, min_rings: float,
                    rings_share_of: str = "observed",
                    max_axis_violation: float, min_gain: float, close_ends: bool = True):
    """Try a rotation axis; returns ((direction, point) or None, report).

    Axes tried: the line-complex fit; when the normal lines also meet in one point (a ball), two
    axes through that point across the line of sight; on a support plane, its normal (cans, cups and
    bowls stand upright; the table fixes the direction better than normals do). An axis that passes
    both ring tests beats one that does not; among those, the one with the most rings kept, the
    fewest violations and the most unseen surface swept. A kept axis whose wall runs straight into
    an end gets that end closed by a flat disc where the camera could not see (``close_ends``)."""
    report: dict = {"tried": True}
    axes = []
    centre = None
    probe = np.arange(0, len(surface.smooth), max(1, len(surface.smooth) // AXIS_PROBE))  # points turned to refine
    fit = fit_rotation_axis(surface.smooth, surface.normals)
    if fit is not None and not crosses_object(surface.smooth, *fit[:2]):
        # two families of parallel normals (a box seen at one face and its top) fit an axis far off:
        # a body of revolution's axis runs through it, and a far one would sweep huge rings
        report["fit_rejected_because"] = "the fitted axis misses the object"
        fit = None
    if fit is not None:
        direction, point, residual = fit
        if residual <= max_axis_residual and ring_share(judge, surface, direction, point, additions.spacing,
                                                             rings_share_of) >= 0.5:
            # only a plausible axis is worth refining
            direction, point = refine_rotation_axis(surface.smooth[probe], surface.normals[probe], surface.tree,
                                                    surface.normals, direction, point, 3.0 * additions.spacing)
        axes.append(("fit", direction, point))
        if residual <= max_axis_residual:
            # a ball's normal lines all meet in one point and fix no direction: any axis through its
            # centre is right, and one across the line of sight sweeps the most unseen surface
            centre = ball_centre(surface.smooth, surface.normals)
            if centre is not None:
                centre = fit_sphere_centre(surface.points, centre)
                sight = centre - judge.view.viewpoint
                sight /= np.linalg.norm(sight)
                across = direction - (direction @ sight) * sight
                if np.linalg.norm(across) < 1e-6:
                    across = perpendicular_basis(sight)[0]
                across /= np.linalg.norm(across)
                axes.append(("across the view", across, centre))
                axes.append(("across the view", np.cross(sight, across), centre))
    if judge.support_plane is not None:
        up = judge.support_plane[:3]
        point = axis_point(surface.smooth, surface.normals, up, surface.smooth.mean(axis=0))
        # the table fixes the direction; the point, from noisy rim normals, needs the scan turned onto itself
        point = refine_rotation_axis(surface.smooth[probe], surface.normals[probe], surface.tree, surface.normals,
                                     up, point, 3.0 * additions.spacing, fixed_direction=True)[1]
        if crosses_object(surface.smooth, up, point):  # turned onto itself, a box's face can pull it far off
            axes.append(("support normal", up, point))
        else:
            report["support_axis_rejected_because"] = "the axis misses the object"
    if not axes:
        report["rejected_because"] = "degenerate axis fit"
        return None, report
    spacing = additions.spacing
    best = None
    for source, direction, point in axes:
        residual = float(np.median(axis_residual(surface.smooth, surface.normals, direction, point)))
        trial = {"axis": source, "direction": direction.tolist(), "point": point.tolist(), "residual": residual}
        if residual > max_axis_residual:
            trial["rejected_because"] = f"residual {residual:.3f} > {max_axis_residual:.3f} (max_axis_residual and the noise)"
            trial["merit"] = -np.inf
        else:
            # profile cells of a few spacings average the depth noise along the observed profile
            profile, profile_normals, profile_source, cell_points = profile_of(
                surface.smooth, surface.normals, direction, point, PROFILE_CELL * spacing)
            # judge the rings on a sweep at twice the spacing, then sweep the kept ones at the spacing
            # a ball has no part that does not revolve (no handle): every ring of it must agree, so its
            # axes across the view are judged on the swept surface (a small chair was swept as a ball)
            share_of = "swept" if source == "across the view" else rings_share_of
            ring_ok, share_kept, bad, unseen = judge_rings(judge, profile, profile_normals, direction, point,
                                                           2.0 * spacing, cell_points, share_of)
            rings = len(profile)
            trial.update(rings=rings, rings_kept=int(ring_ok.sum()), kept_share=share_kept, violation=bad,
                         unseen=unseen, merit=share_kept - 10.0 * bad + unseen)
            if share_kept < min_rings:
                trial["rejected_because"] = f"rings kept {share_kept:.2f} < min_rings {min_rings}"
            elif bad > max_axis_violation:
                trial["rejected_because"] = f"violation {bad:.3f} > max_axis_violation {max_axis_violation}"
        if "rejected_because" not in trial:
            trial["merit"] += 100.0  # an axis that passes beats every one that does not
            trial["_sweep"] = (direction, point, profile[ring_ok], profile_normals[ring_ok], profile_source[ring_ok])
        if best is None or trial["merit"] > best["merit"]:
            best = trial
    sweep_args = best.pop("_sweep", None)
    report.update({k: v for k, v in best.items() if k != "merit"})
    report["tried_axes"] = len(axes)
    if "rejected_because" in best:
        return None, report
    direction, point, profile, profile_normals, profile_source = sweep_args
    swept, swept_normals, owner = sweep(profile, profile_normals, direction, point, spacing)
    hidden = judge.classify(swept, swept_normals)[0] == HIDDEN
    count = additions.add(swept[hidden], swept_normals[hidden], -1, profile_source[owner[hidden]])
    report["gain"] = gain = count / len(surface.points)
    if gain < min_gain:
        additions.drop_last(count)
        report["rejected_because"] = f"gain {gain:.3f} < min_gain {min_gain}"
        return None, report
    report["accepted"] = True
    # a ball's axis is arbitrary and its profile ends where the view does, not at a base
    if close_ends and centre is None:
        report["caps"] = close_flat_ends(judge, additions, profile, profile_normals, direction, point,
                                         max_axis_violation)
    return (direction, point), report


def end_caps(profile: np.ndarray, profile_normals: np.ndarray, direction: np.ndarray, point: np.ndarray,
             spacing: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Flat discs (points (m, 3), normals (m, 3)) closing each end of a swept profile (k, 2) whose
    wall runs straight into it (a can's or a cup's base, a bottle's top): the cells of a wall
    (normals (k, 2) within ``WALL_SLOPE`` of radial) reach that end at a radius of a few spacings,
    and the other end is seen closed: a can whose lid is seen has a base, a cup seen into may
    stand on a recessed foot. A rounded end (an apple, a ball) curves towards the axis: no cap."""
    wall = np.abs(profile_normals[:, 0]) < WALL_SLOPE * np.linalg.norm(profile_normals, axis=1)
    if wall.sum() < 10:
        return []
    heights = np.sort(profile[wall, 0])
    # the wall's outermost height where it runs on without gaps (not one stray noisy cell)
    steps = np.diff(heights) <= 1.5 * spacing
    run = steps[:-1] & steps[1:]
    if not run.any():
        return []
    ends = ((-1.0, heights[:-2][run][0]), (1.0, heights[2:][run][-1]))
    caps = []
    for which, (sign, end) in enumerate(ends):
        beyond = sign * (profile[:, 0] - end) > 1.5 * spacing
        near_end = wall & (np.abs(profile[:, 0] - end) <= 3.0 * spacing)
        if beyond.sum() > 3 or near_end.sum() < 3:
            continue  # the profile goes on past the wall (a shoulder, a seen rim), or no wall reaches it
        radius = float(np.median(profile[near_end, 1]))
        if radius < 3.0 * spacing or not _closed_end(profile, profile_normals, *ends[1 - which], spacing):
            continue
        radii = np.arange(0.5 * spacing, radius, spacing)
        disc = np.c_[np.full(len(radii), end), radii]
        points, normals, _ = sweep(disc, np.tile([sign, 0.0], (len(radii), 1)), direction, point, spacing)
        caps.append((points, normals))
    return caps


def _closed_end(profile: np.ndarray, profile_normals: np.ndarray, sign: float, end: float, spacing: float) -> bool:
    """Whether the profile (k, 2) has a seen disc at an end: cells within half the largest radius
    of the axis and a few spacings of ``end`` whose normals (k, 2) face out along the axis (``sign``)."""
    at_end = np.abs(profile[:, 0] - end) <= 3.0 * spacing
    facing = sign * profile_normals[:, 0] > 0.7 * np.linalg.norm(profile_normals, axis=1)
    central = profile[:, 1] < 0.5 * profile[:, 1].max()
    return bool((at_end & facing & central).sum() >= 3)


def close_flat_ends(judge: Judge, additions, profile: np.ndarray, profile_normals: np.ndarray,
                    direction: np.ndarray, point: np.ndarray, max_violation: float) -> int:
    """Add the end caps of a kept rotation that lie where the camera could not see (an open cup's
    top, seen into, lands in space seen empty and is refused); returns the points added."""
    return sum(judge.add_unseen_cap(additions, points, normals, -1, max_violation)
               for points, normals in end_caps(profile, profile_normals, direction, point, additions.spacing))


def judge_rings(judge: Judge, profile: np.ndarray, profile_normals: np.ndarray, direction: np.ndarray,
                point: np.ndarray, step: float, cell_points: np.ndarray,
                share_of: str = "observed") -> tuple[np.ndarray, float, float, float]:
    """Sweep a profile every ``step`` and judge it ring by ring: which rings (k,) agree with the scan
    (``RING_AGREEMENT`` of their testable points land on it with agreeing normals), the share of the
    observed points (``cell_points`` (k,) per profile cell; of the swept ones with ``share_of`` 'swept')
    on those rings, the kept rings' mean
    violation, and the share of their swept points the camera could not see (what the sweep adds).
    Counted by observed points, not swept ones: a mug's handle sweeps wide rings that do not revolve,
    but it is a small part of what the camera saw, and only the kept rings are swept."""
    swept, swept_normals, owner = sweep(profile, profile_normals, direction, point, step)
    kind, agree, violation = judge.classify(swept, swept_normals)
    rings = len(profile)
    testable = np.bincount(owner, weights=(kind == SURFACE), minlength=rings) + np.bincount(
        owner, weights=violation, minlength=rings)
    ring_ok = np.bincount(owner, weights=agree, minlength=rings) >= RING_AGREEMENT * np.maximum(testable, 1e-12)
    kept = ring_ok[owner]
    if not kept.any():
        return ring_ok, 0.0, 1.0, 0.0
    share = float(cell_points[ring_ok].sum() / max(cell_points.sum(), 1)) if share_of == "observed" else float(kept.mean())
    return ring_ok, share, float(violation[kept].mean()), float((kind[kept] == HIDDEN).mean())


def ring_share(judge: Judge, surface, direction: np.ndarray, point: np.ndarray, spacing: float,
               share_of: str = "observed") -> float:
    """Share (of the observed points, or of the ``share_of`` 'swept' surface) on the rings of a coarse
    sweep (four times the spacing) that agree with the scan: a cheap first look before the axis is refined."""
    profile, profile_normals, _, cell_points = profile_of(surface.smooth, surface.normals, direction, point,
                                                         2.0 * spacing)
    return judge_rings(judge, profile, profile_normals, direction, point, 4.0 * spacing, cell_points, share_of)[1]
