# SPDX-License-Identifier: BSD-3-Clause
"""Mirror-plane hypotheses n.x + d = 0: candidates, evidence, refinement (private to symmetry-complete;
mirror-complete reuses ``reflect`` and ``plane_difference``)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from symfilter.filters._evidence import Evidence, Judge
from symfilter.filters._surface import perpendicular_basis
from symfilter.filters._view import HIDDEN

#: Mirrored points classified per batch (candidates x probe points), to bound memory.
BATCH_POINTS = 400_000
#: Probe sizes: points on which planes are searched (coarse), refined, and judged (fine).
COARSE_PROBE, REFINE_PROBE, FINE_PROBE = 128, 300, 1024
#: Offsets tried per candidate normal, across the object.
OFFSETS = 16
#: Score gain (share of the probe) a move must bring to tilt a plane off a measured face normal.
FACE_STICKINESS = 0.02
#: A violation costs this many supports in a plane's score.
VIOLATION_WEIGHT = 4.0
#: Least angle between two kept mirror planes: two parallel mirrors compose to a translation, which
#: no bounded object has (a finite object's mirrors all meet at its centre, at angles of 180/k deg).
MIN_PLANE_ANGLE_DEG = 20.0
#: Score (share of the probe) within which a plane through the middle of the observed extent is preferred.
MIDDLE_SLACK = 0.02
#: A box: two measured faces within BOX_ANGLE_DEG of perpendicular, each with BOX_MIN_FACE of the points
#: within BOX_BAND (of the diagonal: real cartons bulge) of its plane, together BOX_MIN_SHARE of them.
BOX_ANGLE_DEG, BOX_BAND, BOX_MIN_FACE, BOX_MIN_SHARE = 5.0, 0.01, 0.1, 0.6
#: What a mirror across a box's axes needs instead of max_violation / min_consistency / min_support: the
#: box's faces back it, as the rings back a rotation (the same violation limit as max_axis_violation).
BOX_MAX_VIOLATION, BOX_MIN_CONSISTENCY, BOX_MIN_SUPPORT = 0.05, 0.8, 0.05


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
    first, second = perpendicular_basis(axis)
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
                 min_improvement: float | None = None, extent: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Compass search over (tilt, tilt, offset) maximizing the plane's score; steps halve when stuck.
    A move must raise the score by ``min_improvement`` (default: one probe point's worth); a larger
    value keeps a measured face normal unless tilting it clearly explains the scan better. Where the
    score hardly tells offsets apart, the plane halves the extent of ``extent`` (m, 3; default the
    probe, whose few points miss the object's ends) along its normal."""
    angle, shift = np.radians(2.0), tolerance
    if min_improvement is None:
        min_improvement = 1.0 / len(probe)
    moves = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    for _ in range(rounds):
        first, second = perpendicular_basis(normal)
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
    # where the evidence hardly tells (within MIDDLE_SLACK of the best score), the plane halves the
    # observed extent along its normal: a box's back plane, whose top and side faces span the depth
    along = (probe if extent is None else extent) @ normal
    middle = -0.5 * (along.min() + along.max())
    near = scores >= scores.max() - MIDDLE_SLACK
    if near[np.argmin(np.abs(shifts - middle))] and shifts[near].min() <= middle <= shifts[near].max():
        return normal, float(middle)
    return normal, float(shifts[run].mean())


def box_axes(points: np.ndarray, normals: np.ndarray, faces: np.ndarray, diagonal: float) -> np.ndarray | None:
    """(3, 3) rows: the axes of a box two of whose faces the view shows (two planar faces near perpendicular
    that hold most of the points), or None. ``points`` (n, 3), ``normals`` (n, 3), ``faces`` (k, 3)."""
    band = BOX_BAND * diagonal
    fitted = []
    for face in faces:
        aligned = np.abs(normals @ face) > np.cos(np.radians(20.0))
        if aligned.sum() < 3:
            continue
        members = aligned & (np.abs(points @ face - np.median(points[aligned] @ face)) < band)
        if members.sum() < 3:
            continue
        centre = points[members].mean(axis=0)
        normal = np.linalg.svd(points[members] - centre, full_matrices=False)[2][-1]
        fitted.append((face, normal, np.abs((points - centre) @ normal) < band))
    best, best_share = None, BOX_MIN_SHARE
    for i in range(len(fitted)):  # a handful of faces
        for j in range(i + 1, len(fitted)):
            (face_i, first, on_first), (face_j, second, on_second) = fitted[i], fitted[j]
            share = float((on_first | on_second).mean())
            if (abs(first @ second) < np.sin(np.radians(BOX_ANGLE_DEG)) and min(on_first.mean(), on_second.mean())
                    >= BOX_MIN_FACE and share >= best_share):
                best, best_share = (face_i, face_j), share
    if best is None:
        return None
    # the axes are the measured face normals the search starts from (the plane fits only test the faces):
    # a fit's thresholded members would move them with every rounding of the input
    first, second = best
    second = second - (second @ first) * first
    second /= np.linalg.norm(second)
    return np.array([first, second, np.cross(first, second)])


def search_planes(judge: Judge, surface, additions, candidates: np.ndarray, exact: int, *, max_planes: int,
                  max_violation: float, min_support: float, min_consistency: float, min_gain: float,
                  min_back_support: float = 1.0, back_consistency: float = 1.0, boxes: bool = True):
    """Search, refine and keep mirror planes; returns (kept [(normal, d)], report entries, candidates tried)."""
    smooth, normals = surface.smooth, surface.normals
    n = len(smooth)
    fine = np.arange(0, n, max(1, n // FINE_PROBE))
    middle = fine[:: max(1, len(fine) // REFINE_PROBE)]
    coarse = fine[:: max(1, len(fine) // COARSE_PROBE)]
    plane_normals, plane_offsets = offset_grid(smooth[fine], candidates, OFFSETS)
    coarse_evidence = plane_evidence(judge, smooth[coarse], normals[coarse], plane_normals, plane_offsets)
    score = coarse_evidence.score(VIOLATION_WEIGHT)
    promising = np.flatnonzero((coarse_evidence.hidden >= min_gain) & (coarse_evidence.violation <= 0.15))
    order = promising[np.argsort(-score[promising], kind="stable")]
    diagonal = float(np.linalg.norm(smooth.max(axis=0) - smooth.min(axis=0)))
    seeds: list[int] = []
    for c in order:  # the best few distinct planes
        if len(seeds) >= max_planes + 1:
            break
        if not seeds or plane_difference(plane_normals[seeds], plane_offsets[seeds], plane_normals[c], plane_offsets[c],
                                         diagonal).min() > 0.05:
            seeds.append(int(c))
    # a seed on a measured face normal is refined twice: kept on the normal unless tilting clearly
    # helps (a box), and free (a carton whose faces bulge); the evidence below picks
    runs = [(c, None) for c in seeds] + [(c, FACE_STICKINESS) for c in seeds if c % len(candidates) < exact]
    refined = [refine_plane(judge, smooth[middle], normals[middle], plane_normals[c], plane_offsets[c],
                            judge.tolerance, VIOLATION_WEIGHT, min_improvement=sticky, extent=smooth)
               for c, sticky in runs]
    box = box_axes(smooth[fine], normals[fine], candidates[:exact], diagonal) if boxes else None
    if box is not None:  # a box's three mid-planes are candidates too, kept on its axes unless tilting clearly helps
        along = smooth @ box.T
        middles = -0.5 * (along.min(axis=0) + along.max(axis=0))
        refined += [refine_plane(judge, smooth[middle], normals[middle], axis, float(offset), judge.tolerance,
                                 VIOLATION_WEIGHT, min_improvement=FACE_STICKINESS, extent=smooth)
                    for axis, offset in zip(box, middles)]
    entries: list[dict] = []
    accepted: list[tuple[np.ndarray, float]] = []
    if not refined:
        return accepted, entries, len(plane_normals)
    r_normals = np.array([v for v, _ in refined])
    r_offsets = np.array([d for _, d in refined])
    evidence = plane_evidence(judge, smooth[fine], normals[fine], r_normals, r_offsets)

    def keep(normal: np.ndarray, offset: float, entry: dict) -> bool:
        """Keep a plane that passed its evidence tests if it is new and adds enough; say why not otherwise."""
        close = [k for k, (v, _) in enumerate(accepted) if abs(normal @ v) > np.cos(np.radians(MIN_PLANE_ANGLE_DEG))]
        if len(accepted) >= max_planes:
            entry.pop("gain", None)  # a retry's: what it added alone is no longer the question
            entry["rejected_because"] = f"max_planes {max_planes} reached"
            return False
        if close:
            entry.pop("gain", None)
            entry["rejected_because"] = (f"within {MIN_PLANE_ANGLE_DEG:g} deg of kept plane {close[0]} (its 'kept' "
                                         "number): the same plane, or a parallel mirror (no bounded object has two)")
            return False
        # planes compose with each other (a box's octants), not with the rotation: its sweep is whole
        from_planes = additions.mirror >= 0
        source = np.vstack([smooth, additions.points[from_planes]])
        source_normals = np.vstack([normals, additions.normals[from_planes]])
        source_index = np.r_[np.arange(n), additions.source[from_planes]]
        mirrored = reflect(source, normal[None], np.array([offset]))[0]
        mirrored_normals = reflect_directions(source_normals, normal[None])[0]
        hidden = judge.classify(mirrored, mirrored_normals)[0] == HIDDEN
        count = additions.add(mirrored[hidden], mirrored_normals[hidden], len(accepted), source_index[hidden])
        entry["gain"] = gain = count / n
        if gain < min_gain:
            additions.drop_last(count)
            entry["rejected_because"] = f"gain {gain:.3f} < min_gain {min_gain}"
            return False
        entry.pop("rejected_because", None)
        entry["accepted"] = True
        entry["kept"] = len(accepted)  # its index in meta["symmetry_planes"] and the mirror attribute
        accepted.append((normal, offset))
        return True

    low_gain: list[tuple[np.ndarray, float, dict, int]] = []
    for rank in np.argsort(-evidence.score(VIOLATION_WEIGHT), kind="stable"):
        normal, offset = r_normals[rank], float(r_offsets[rank])
        entry = {"normal": normal.tolist(), "d": offset, "support": float(evidence.support[rank]),
                 "consistency": float(evidence.consistency[rank]), "violation": float(evidence.violation[rank]),
                 "hidden": float(evidence.hidden[rank])}
        entries.append(entry)
        limits = {"max_violation": max_violation, "min_support": min_support, "min_consistency": min_consistency,
                  "min_back_support": min_back_support, "back_consistency": back_consistency}
        if box is not None and np.abs(box @ normal).max() > np.cos(np.radians(BOX_ANGLE_DEG)):
            # a mirror across a box's axis: the box's planar faces back it, as the rings back a rotation
            entry["box"] = True
            limits = {**limits, "max_violation": max(max_violation, BOX_MAX_VIOLATION),
                      "min_support": min(min_support, BOX_MIN_SUPPORT),
                      "min_consistency": min(min_consistency, BOX_MIN_CONSISTENCY)}
        rejected = _rejection(evidence.violation[rank], evidence.support[rank], evidence.consistency[rank],
                              limits, "box " if entry.get("box") else "")
        if rejected:
            entry["rejected_because"] = rejected
        elif not keep(normal, offset, entry) and "gain" in entry and entry.get("box"):
            low_gain.append((normal, offset, entry, len(accepted)))
    # a box's mirror that added too little alone may add enough once the box's other mirrors have made
    # its hidden faces (its third mirror); a free plane is not asked again: what it adds then is only
    # its image of the others' guesses (a mustard bottle's near-symmetric side plane: P 0.88 -> 0.72)
    for normal, offset, entry, kept_before in low_gain:
        if len(accepted) > kept_before:
            keep(normal, offset, entry)
    return accepted, entries, len(plane_normals)


def _rejection(violation: float, support: float, consistency: float, limits: dict, prefix: str) -> str:
    """Why a plane fails its evidence tests (``limits`` by parameter name), or '' when it passes."""
    back = limits["min_back_support"]
    if violation > limits["max_violation"]:
        return f"violation {violation:.3f} > {prefix}max_violation {limits['max_violation']}"
    if support < min(limits["min_support"], back):
        name = "min_back_support" if back < limits["min_support"] else "min_support"
        return f"support {support:.3f} < {prefix}{name} {min(limits['min_support'], back)}"
    if support < limits["min_support"] and consistency < limits["back_consistency"]:
        return (f"support {support:.3f} < min_support {limits['min_support']} and consistency {consistency:.3f} "
                f"< back_consistency {limits['back_consistency']}")
    if consistency < limits["min_consistency"]:
        return f"consistency {consistency:.3f} < {prefix}min_consistency {limits['min_consistency']}"
    return ""


def plane_difference(normals: np.ndarray, offsets: np.ndarray, normal: np.ndarray, offset: float,
                     diagonal: float) -> np.ndarray:
    """(c,): the thesis's mirror difference of planes (c, 3), (c,) to one plane,
    1 - |n1.n2| + |d1 - d2| / diagonal (d2 sign-aligned)."""
    cosine = normals @ normal
    return 1.0 - np.abs(cosine) + np.abs(offsets - np.sign(cosine) * offset) / diagonal


def candidate_directions(normals: np.ndarray, points: np.ndarray, support_plane: np.ndarray | None,
                sphere: int) -> np.ndarray:
    """Candidate plane normals (k, 3): from the data first, then a half-sphere grid; and how many
    leading ones are face normals (exact directions: refined in offset only)."""
    faces = dominant_normals(normals)
    parts = [faces]
    if len(faces) > 1:
        i, j = np.triu_indices(len(faces), k=1)
        parts += [faces[i] + faces[j], faces[i] - faces[j], np.cross(faces[i], faces[j])]
    if support_plane is not None:
        parts += [support_plane[None, :3], perpendicular_fan(support_plane[:3], 10.0)]
    centred = points - points.mean(axis=0)
    parts.append(np.linalg.svd(centred, full_matrices=False)[2])
    if sphere:
        parts.append(fibonacci_hemisphere(sphere))
    stacked = np.vstack([p for p in parts if len(p)])
    stacked = stacked[np.linalg.norm(stacked, axis=1) > 1e-9]
    return unique_directions(stacked), len(faces)


def box_lids(judge: Judge, additions, smooth: np.ndarray, normals: np.ndarray,
             accepted: list[tuple[np.ndarray, float]], max_violation: float) -> int:
    """Close the unseen flat ends of a box whose four walls two kept perpendicular mirrors made (a carton's
    base when no table shows it, a box's two side faces seen edge-on): where the walls (``smooth`` (n, 3),
    ``normals`` (n, 3) and the planes' additions) run straight into an end with nothing beyond it (a gable
    roof goes on), a rectangle of their cross-section there, unless most of it is there already (seen, or
    mirrored from the other end), kept where the camera could not see; returns the points added."""
    spacing = additions.spacing
    from_planes = additions.mirror >= 0
    points = np.vstack([smooth, additions.points[from_planes]])
    point_normals = np.vstack([normals, additions.normals[from_planes]])
    existing = cKDTree(points)
    added = 0
    for i in range(len(accepted)):
        for j in range(i + 1, len(accepted)):
            first, second = accepted[i][0], accepted[j][0]
            if abs(first @ second) > np.sin(np.radians(2.0 * BOX_ANGLE_DEG)):
                continue
            second = second - (second @ first) * first
            second = second / np.linalg.norm(second)
            axis = np.cross(first, second)
            for lid, lid_normal in _wall_ends(points, point_normals, axis, first, second, spacing):
                if np.isfinite(existing.query(lid, distance_upper_bound=3.0 * spacing)[0]).mean() > 0.5:
                    continue  # that end is there already: seen, or mirrored from the other end
                added += judge.add_unseen_cap(additions, lid, np.tile(lid_normal, (len(lid), 1)), -3, max_violation)
    return added


def _wall_ends(points: np.ndarray, normals: np.ndarray, axis: np.ndarray, first: np.ndarray, second: np.ndarray,
               spacing: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rectangles (points (m, 3), outward normal (3,)) across ``axis`` at each end of a box's walls (points
    (n, 3) whose ``normals`` face along ``first`` or ``second``) that nothing passes: where the walls near the
    end lie on the rectangle's sides (a cylinder's wall does not), spanning their extent there, and no
    larger than the object has points (a far stray patch would stretch it without bound)."""
    heights = points @ axis
    facing = np.abs(normals @ np.c_[first, second]) > np.cos(np.radians(20.0))  # (n, 2)
    wall = facing.any(axis=1)
    if wall.sum() < 10:
        return []
    wall_heights = np.sort(heights[wall])
    steps = np.diff(wall_heights) <= 1.5 * spacing
    run = steps[:-1] & steps[1:]  # where the walls run on without gaps (not one stray noisy point)
    if not run.any():
        return []
    lids = []
    for sign, end in ((-1.0, wall_heights[:-2][run][0]), (1.0, wall_heights[2:][run][-1])):
        if (sign * (heights - end) > 1.5 * spacing).sum() > 3:
            continue  # the object goes on past its walls (a gable, a lid's rim)
        near = wall & (np.abs(heights - end) <= 3.0 * spacing)
        if near.sum() < 10:
            continue
        across = np.c_[points[near] @ first, points[near] @ second]
        low, high = np.percentile(across, 1, axis=0), np.percentile(across, 99, axis=0)
        if np.any(high - low < 3.0 * spacing) or np.prod((high - low) / spacing) > len(points):
            continue
        # a wall facing along first lies at the rectangle's low or high first coordinate, and so for second
        side = np.where(facing[near, 0], np.minimum(np.abs(across[:, 0] - low[0]), np.abs(across[:, 0] - high[0])),
                        np.minimum(np.abs(across[:, 1] - low[1]), np.abs(across[:, 1] - high[1])))
        if np.mean(side <= 3.0 * spacing) < 0.8:
            continue
        # and each family of walls spans the rectangle's side (a many-sided prism's faces facing one way do not)
        spans = []
        for k in (0, 1):
            other = across[facing[near, k] & ~facing[near, 1 - k], 1 - k]
            spans.append(0.0 if len(other) < 5 else np.ptp(np.percentile(other, [5, 95])) / (high[1 - k] - low[1 - k]))
        if min(spans) < 0.7:
            continue
        grid = np.stack(np.meshgrid(*(np.arange(lo + 0.5 * spacing, hi, spacing) for lo, hi in zip(low, high)),
                                    indexing="ij"), axis=-1).reshape(-1, 2)
        lids.append((end * axis + grid[:, :1] * first + grid[:, 1:] * second, sign * axis))
    return lids
