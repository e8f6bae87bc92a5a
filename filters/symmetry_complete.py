# SPDX-License-Identifier: BSD-3-Clause
"""Symmetry complete: search the symmetries one view supports, refuse the rest, add the unseen side."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from symfilter.filters._surface import fit_surface
from symfilter.filters._symmetry import (HIDDEN, SURFACE, Judge, axis_point, axis_residual, dominant_normals, fibonacci_hemisphere, fit_rotation_axis,
                                         offset_grid, perpendicular_fan, plane_evidence, profile_of, refine_plane,
                                         refine_rotation_axis,
                                         reflect, reflect_directions, sweep, unique_directions)
from symfilter.filters._view import DepthView
from symfilter.filters.mirror_complete import _plane_quads
from symfilter.plugin import Cloud, Param, register

#: Points judged at most (a fixed-stride subset of larger scans).
WORK_POINTS = 20000
#: Probe sizes: points on which planes are searched (coarse), refined, and judged (fine).
COARSE_PROBE, REFINE_PROBE, FINE_PROBE = 128, 300, 1024
#: Profile cell of a rotation, in point spacings.
PROFILE_CELL = 2.0
#: Points turned about a candidate axis to refine it.
AXIS_PROBE = 500
#: Offsets tried per candidate normal, across the object.
OFFSETS = 16
#: Score gain (share of the probe) a move must bring to tilt a plane off a measured face normal.
FACE_STICKINESS = 0.02
#: A violation costs this many supports in a plane's score.
VIOLATION_WEIGHT = 4.0
#: A swept ring is kept when this share of its testable points lands on the scan with agreeing normals.
RING_AGREEMENT = 0.7


@register(category="Completion")
def symmetry_complete(
    cloud: Cloud,
    *,
    tolerance: Annotated[float, Param(
        "Depth slack of the visibility test, in point spacings (the median distance between neighbouring "
        "points; at least 3x the estimated depth noise): scale-free.", range=(0.1, 100.0), unit="spacings")] = 2.0,
    max_violation: Annotated[float, Param(
        "Refuse a symmetry when more than this share of the points it maps lands in space the camera saw "
        "empty (in front of the observed surface, off its silhouette, under the support plane).",
        range=(0.0, 1.0))] = 0.015,
    min_consistency: Annotated[float, Param(
        "Refuse a symmetry unless this share of its testable points (those the camera could have seen) "
        "lands on the observed surface with an agreeing normal (SymSeg's inlier test).",
        range=(0.0, 1.0))] = 0.9,
    min_support: Annotated[float, Param(
        "Refuse a mirror plane unless this share of the points it maps lands on the observed surface with "
        "an agreeing normal (a plane that sends almost everything out of sight has no evidence).",
        range=(0.0, 1.0))] = 0.4,
    min_gain: Annotated[float, Param(
        "Keep a symmetry only if it adds at least this many new points where the camera could not see, "
        "as a share of the observed points (counted against what the symmetries kept before add).",
        range=(0.0, 10.0))] = 0.1,
    max_planes: Annotated[int, Param("Most mirror planes kept.", range=(0, 10))] = 3,
    rotation: Annotated[bool, Param(
        "Also try a rotation axis (bodies of revolution: cans, cups, balls) before mirror planes.")] = True,
    max_axis_residual: Annotated[float, Param(
        "Refuse a rotation axis whose median normal deviation (sine of the angle to the plane through "
        "the axis) exceeds this.", range=(0.0, 1.0))] = 0.12,
    min_rings: Annotated[float, Param(
        "Refuse a rotation unless this share of the swept surface lies on rings whose visible part agrees "
        "with the scan (the rings of a handle do not).", range=(0.0, 1.0))] = 0.85,
    max_axis_violation: Annotated[float, Param(
        "Refuse a rotation when more than this share of the kept rings lands in space seen empty.",
        range=(0.0, 1.0))] = 0.05,
    directions: Annotated[int, Param(
        "Plane normals sampled on the half sphere, besides those the data suggest (face normals, their "
        "bisectors, the support plane's normal and its perpendiculars, principal axes).",
        range=(0, 2000))] = 32,
    silhouette_free: Annotated[bool, Param(
        "Count points that map off the object's silhouette as seen empty (an isolated object); turn off "
        "when other objects may hide parts of it.")] = True,
    fill_bottom: Annotated[bool, Param(
        "Add the completed object's footprint on meta['support_plane'] (the unseen bottom) when a mirror "
        "plane was kept.")] = True,
    plane_layer: Annotated[bool, Param("Also return an 'aux' mesh layer with one square per kept plane.")] = True,
) -> Cloud | list[Cloud]:
    """Complete an object by the symmetries its single view supports, and only those.

    Every output point has ``synthesized`` (0 observed, 1 added) and ``mirror`` (index into
    ``meta["symmetry_planes"]``; -1 for observed points, the rotation and the footprint). Observed
    points are returned unchanged; added points are merged on a grid of the input's point spacing.

    Notes
    -----
    A hypothesis maps the observed points somewhere; a depth image rebuilt from the scan around
    its viewpoint says whether each mapped point lands on the observed surface (support, when its
    normal agrees), in front of it or off the silhouette (space the camera saw empty: a
    violation) or behind it (unknown: where the completion adds). This is the free-space
    reasoning of Thrun & Wegbreit, "Shape from symmetry", ICCV 2005, and Bohg et al., "Mind the
    gap", ICRA 2011; the two acceptance tests (few violations, a high inlier share among the
    testable points) follow SymSeg (Ecins et al., "Detecting reflectional symmetries in 3D data
    through symmetrical fitting", ICCVW 2017).

    1. Local plane fits give normals, the point spacing and the noise; every length is a multiple
       of them, so one chain fits a 2.5-unit model and a 0.25 m Kinect object.
    2. Rotation: the normal lines of a surface of revolution meet its axis (a linear line complex
       of pitch 0, Pottmann et al. 1999); the fitted axis sweeps the observed profile around,
       ring by ring, and keeps the rings whose visible part agrees with the scan.
    3. Mirror planes: normals from the data (dominant face normals, their bisectors, the support
       plane's normal and its perpendiculars, principal axes) and a half-sphere grid, offsets on
       a grid across the object, scored on a probe; the best distinct ones are refined by pattern
       search, then kept greedily by marginal gain: each must pass both tests and add new surface
       where the camera could not see, counted against what was kept before. A kept plane
       mirrors everything so far, so planes compose (a box's eight octants from three planes).
    4. With a support plane (from ``separate``), space under it is seen empty, and the object's
       footprint on it closes the bottom (the thesis's future work).

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.measure import scan_mesh
    >>> from symfilter.plugin import Cloud
    >>> v = np.array([[x, y, z] for x in (0, .2) for y in (0, .1) for z in (0, .3)], float)
    >>> f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    ...               [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    >>> scan = scan_mesh(v, f, distance=0.9, azimuth_deg=30, elevation_deg=35)
    >>> done = symmetry_complete(Cloud(scan.points, viewpoint=scan.camera_position), plane_layer=False)
    >>> len(done.meta["symmetry_planes"]), bool(done.points[:, 0].min() < 0.005)
    (3, True)
    """
    warnings: list[str] = []
    if len(cloud) < 20:
        return _unchanged(cloud, f"{len(cloud)} point(s): too few to judge a symmetry")
    viewpoint = cloud.viewpoint
    if viewpoint is None:
        viewpoint = np.zeros(3)
        warnings.append("no viewpoint: assumed the camera at the origin (the PCL/Kinect camera frame)")
    # large scans are judged on a fixed-stride subset: hypotheses need shape, not every point
    work = np.arange(0, len(cloud), -(-len(cloud) // WORK_POINTS))
    points = cloud.points[work]
    surface = fit_surface(points, viewpoint)
    spacing = surface.spacing
    if not spacing > 0:
        return _unchanged(cloud, "all points coincide: nothing to mirror", warnings)
    depth_slack = max(tolerance * spacing, 3.0 * surface.noise)
    view = DepthView(points, surface.normals, viewpoint, spacing, depth_slack)
    if not silhouette_free:
        view.ignore_silhouette()
    support_plane = _oriented_support(cloud.meta.get("support_plane"), points)
    judge = Judge(view, support_plane, depth_slack)
    additions = _Additions(surface.smooth, spacing)
    report: dict = {"points_in": len(cloud), "points_judged": len(points), "spacing": spacing,
                    "noise": surface.noise, "depth_slack": depth_slack}

    rotation_axis = None
    if rotation:
        rotation_axis, report["rotation"] = _rotation(
            judge, surface, additions, max_axis_residual=max_axis_residual, min_rings=min_rings,
            max_axis_violation=max_axis_violation, min_gain=min_gain)
    accepted: list = []
    report["planes"], report["candidates"] = [], 0
    # a body of revolution is whole once swept: its mid-plane and its base are not pinned by one view
    # (measured on the tuning half: added points 3-28 % within 1 % of the diagonal), so no planes
    if rotation_axis is None:
        probe = np.arange(0, len(points), max(1, len(points) // FINE_PROBE))
        candidates, exact = _directions(surface.normals[probe], surface.smooth[probe], support_plane, directions)
        accepted, report["planes"], report["candidates"] = _planes(
            judge, surface, additions, candidates, exact, max_planes=max_planes, max_violation=max_violation,
            min_support=min_support, min_consistency=min_consistency, min_gain=min_gain)

    footprint = 0
    if fill_bottom and support_plane is not None and accepted:
        bottom = _footprint(np.vstack([points, additions.points]), support_plane, spacing)
        footprint = additions.add(bottom, np.tile(-support_plane[:3], (len(bottom), 1)), -2, np.full(len(bottom), -1))
    report["footprint_points"] = footprint
    if not accepted and rotation_axis is None:
        warnings.append("no symmetry accepted: the object is returned as observed")

    result = _with_added(cloud, additions, work, surface.normals)
    planes = [{"normal": n.tolist(), "d": d, "point": (-d * n).tolist()} for n, d in accepted]
    report.update(points_added=len(additions.points), points_merged=additions.merged, points_out=len(result),
                  accepted=planes)
    if warnings:
        report["warnings"] = warnings
    meta = {**cloud.meta, "symmetry_planes": planes, "report": report}
    if rotation_axis is not None:
        meta["rotation_axis"] = {"direction": rotation_axis[0].tolist(), "point": rotation_axis[1].tolist()}
    result = result.replace(meta=meta)
    if plane_layer and planes:
        return [result, _plane_quads(result, np.array([n for n, _ in accepted]), np.array([d for _, d in accepted]))]
    return result


class _Additions:
    """Synthesized points kept so far, merged on a grid of the point spacing.

    Attributes: ``points`` (m, 3), ``normals`` (m, 3), ``mirror`` (m,) int (plane index; -1 rotation,
    -2 footprint), ``source`` (m,) int (index of the observed point it came from, -1 none), ``merged``.
    """

    def __init__(self, observed: np.ndarray, spacing: float):
        self.observed, self.spacing = observed, spacing
        self.points, self.normals = np.empty((0, 3)), np.empty((0, 3))
        self.mirror, self.source = np.empty(0, np.int32), np.empty(0, np.int64)
        self.merged = 0

    def add(self, points: np.ndarray, normals: np.ndarray, mirror: int, source: np.ndarray) -> int:
        """Keep the points farther than one spacing from everything so far, one per grid cell."""
        existing = np.vstack([self.observed, self.points])
        fresh = cKDTree(existing).query(points, distance_upper_bound=self.spacing)[0] > self.spacing
        cells = np.floor(points[fresh] / self.spacing).astype(np.int64)
        first = np.sort(np.unique(cells, axis=0, return_index=True)[1])
        self.merged += len(points) - len(first)
        chosen = np.flatnonzero(fresh)[first]
        self.points = np.vstack([self.points, points[chosen]])
        self.normals = np.vstack([self.normals, normals[chosen]])
        self.mirror = np.r_[self.mirror, np.full(len(chosen), mirror, np.int32)]
        self.source = np.r_[self.source, np.asarray(source)[chosen]]
        return len(chosen)

    def drop_last(self, count: int) -> None:
        keep = len(self.points) - count
        self.points, self.normals = self.points[:keep], self.normals[:keep]
        self.mirror, self.source = self.mirror[:keep], self.source[:keep]


def _rotation(judge: Judge, surface, additions: _Additions, *, max_axis_residual: float, min_rings: float,
              max_axis_violation: float, min_gain: float):
    """Try a rotation axis; returns ((direction, point) or None, report).

    Axes tried: the line-complex fit, and, on a support plane, its normal (cans, cups and bowls
    stand upright; the table fixes the direction better than normals do)."""
    report: dict = {"tried": True}
    axes = []
    fit = fit_rotation_axis(surface.smooth, surface.normals)
    if fit is not None:
        direction, point, residual = fit
        if residual <= max_axis_residual and _ring_share(judge, surface, direction, point, additions.spacing) >= 0.5:
            # only a plausible axis is worth refining
            probe = np.arange(0, len(surface.smooth), max(1, len(surface.smooth) // AXIS_PROBE))
            direction, point = refine_rotation_axis(surface.smooth[probe], surface.normals[probe], surface.tree,
                                                    surface.normals, direction, point, 3.0 * additions.spacing)
        axes.append(("fit", direction, point))
    if judge.support_plane is not None:
        up = judge.support_plane[:3]
        centre = surface.smooth.mean(axis=0)
        axes.append(("support normal", up, axis_point(surface.smooth, surface.normals, up, centre)))
    if not axes:
        report["rejected_because"] = "degenerate axis fit"
        return None, report
    spacing = additions.spacing
    best = None
    for source, direction, point in axes:
        residual = float(np.median(axis_residual(surface.smooth, surface.normals, direction, point)))
        trial = {"axis": source, "direction": direction.tolist(), "point": point.tolist(), "residual": residual}
        if residual > max_axis_residual:
            trial["rejected_because"] = f"residual {residual:.3f} > max_axis_residual {max_axis_residual}"
            trial["merit"] = -np.inf
        else:
            # profile cells of a few spacings average the depth noise along the observed profile
            profile, profile_normals, profile_source = profile_of(surface.smooth, surface.normals, direction, point,
                                                                  PROFILE_CELL * spacing)
            # judge the rings on a sweep at twice the spacing, then sweep the kept ones at the spacing
            swept, swept_normals, owner = sweep(profile, profile_normals, direction, point, 2.0 * spacing)
            kind, agree, violation = judge.classify(swept, swept_normals)
            rings = len(profile)
            testable = np.bincount(owner, weights=(kind == SURFACE), minlength=rings) + np.bincount(
                owner, weights=violation, minlength=rings)
            agreeing = np.bincount(owner, weights=agree, minlength=rings)
            ring_ok = agreeing >= RING_AGREEMENT * np.maximum(testable, 1e-12)
            kept = ring_ok[owner]
            share_kept = float(kept.mean())
            bad = float(violation[kept].mean()) if kept.any() else 1.0
            trial.update(rings=rings, rings_kept=int(ring_ok.sum()), kept_share=share_kept, violation=bad,
                         merit=share_kept - 10.0 * bad)
            if share_kept < min_rings:
                trial["rejected_because"] = f"rings kept {share_kept:.2f} < min_rings {min_rings}"
            elif bad > max_axis_violation:
                trial["rejected_because"] = f"violation {bad:.3f} > max_axis_violation {max_axis_violation}"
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
    return (direction, point), report


def _ring_share(judge: Judge, surface, direction: np.ndarray, point: np.ndarray, spacing: float) -> float:
    """Share of a coarse sweep (four times the spacing) on rings that agree with the scan: a cheap
    first look before the axis is refined."""
    profile, profile_normals, _ = profile_of(surface.smooth, surface.normals, direction, point, 2.0 * spacing)
    swept, swept_normals, owner = sweep(profile, profile_normals, direction, point, 4.0 * spacing)
    kind, agree, violation = judge.classify(swept, swept_normals)
    rings = len(profile)
    testable = np.bincount(owner, weights=(kind == SURFACE), minlength=rings) + np.bincount(
        owner, weights=violation, minlength=rings)
    ring_ok = np.bincount(owner, weights=agree, minlength=rings) >= RING_AGREEMENT * np.maximum(testable, 1e-12)
    return float(ring_ok[owner].mean())


def _planes(judge: Judge, surface, additions: _Additions, candidates: np.ndarray, exact: int, *, max_planes: int,
            max_violation: float, min_support: float, min_consistency: float, min_gain: float):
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
        if all(_difference(plane_normals[c], plane_offsets[c], plane_normals[s], plane_offsets[s], diagonal) > 0.05
               for s in seeds):
            seeds.append(int(c))
    # a seed on a measured face normal is refined twice: kept on the normal unless tilting clearly
    # helps (a box), and free (a carton whose faces bulge); the evidence below picks
    runs = [(c, None) for c in seeds] + [(c, FACE_STICKINESS) for c in seeds if c % len(candidates) < exact]
    refined = [refine_plane(judge, smooth[middle], normals[middle], plane_normals[c], plane_offsets[c],
                            judge.tolerance, VIOLATION_WEIGHT, min_improvement=sticky) for c, sticky in runs]
    entries: list[dict] = []
    accepted: list[tuple[np.ndarray, float]] = []
    if not refined:
        return accepted, entries, len(plane_normals)
    r_normals = np.array([v for v, _ in refined])
    r_offsets = np.array([d for _, d in refined])
    evidence = plane_evidence(judge, smooth[fine], normals[fine], r_normals, r_offsets)
    for rank in np.argsort(-evidence.score(VIOLATION_WEIGHT), kind="stable"):
        normal, offset = r_normals[rank], float(r_offsets[rank])
        entry = {"normal": normal.tolist(), "d": offset, "support": float(evidence.support[rank]),
                 "consistency": float(evidence.consistency[rank]), "violation": float(evidence.violation[rank]),
                 "hidden": float(evidence.hidden[rank])}
        entries.append(entry)
        if evidence.violation[rank] > max_violation:
            entry["rejected_because"] = f"violation {evidence.violation[rank]:.3f} > max_violation {max_violation}"
        elif evidence.support[rank] < min_support:
            entry["rejected_because"] = f"support {evidence.support[rank]:.3f} < min_support {min_support}"
        elif evidence.consistency[rank] < min_consistency:
            entry["rejected_because"] = f"consistency {evidence.consistency[rank]:.3f} < min_consistency {min_consistency}"
        elif len(accepted) >= max_planes:
            entry["rejected_because"] = f"max_planes {max_planes} reached"
        elif any(_difference(normal, offset, v, d, diagonal) < 0.02 for v, d in accepted):
            entry["rejected_because"] = "duplicate of a kept plane"
        else:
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
            else:
                entry["accepted"] = True
                accepted.append((normal, offset))
    return accepted, entries, len(plane_normals)


def _unchanged(cloud: Cloud, why: str, warnings: list[str] = ()) -> Cloud:
    attrs = {"synthesized": cloud.attr("synthesized", 0, np.uint8), "mirror": np.full(len(cloud), -1, np.int32)}
    return cloud.replace(attrs={**cloud.attrs, **attrs},
                         meta={**cloud.meta, "symmetry_planes": [], "report": {"warnings": [*warnings, why],
                                                                               "accepted": []}})


def _oriented_support(plane, points: np.ndarray) -> np.ndarray | None:
    """The support plane [a, b, c, d] with a unit normal pointing to the object, or None."""
    if plane is None:
        return None
    plane = np.asarray(plane, dtype=np.float64).reshape(4)
    plane = plane / np.linalg.norm(plane[:3])
    return plane if np.median(points @ plane[:3] + plane[3]) >= 0 else -plane


def _difference(n1: np.ndarray, d1: float, n2: np.ndarray, d2: float, diagonal: float) -> float:
    cosine = float(n1 @ n2)
    return 1.0 - abs(cosine) + abs(d1 - np.sign(cosine) * d2) / diagonal


def _directions(normals: np.ndarray, points: np.ndarray, support_plane: np.ndarray | None,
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


def _footprint(points: np.ndarray, plane: np.ndarray, spacing: float) -> np.ndarray:
    """Points (m, 3) on the support plane every ``spacing`` under the completed object's filled
    outline (what stands on a table covers the table inside its base)."""
    normal, offset = plane[:3], plane[3]
    helper = np.eye(3)[np.argmin(np.abs(normal))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    second = np.cross(normal, first)
    flat = np.c_[points @ first, points @ second]
    low = flat.min(axis=0)
    cells = np.floor((flat - low) / spacing).astype(np.int64)
    grid = np.zeros(cells.max(axis=0) + 1, dtype=bool)
    grid[cells[:, 0], cells[:, 1]] = True
    grid = ndimage.binary_fill_holes(ndimage.binary_closing(np.pad(grid, 2), iterations=2))[2:-2, 2:-2] | grid
    i, j = np.nonzero(grid)
    uv = low + (np.c_[i, j] + 0.5) * spacing
    return uv[:, :1] * first + uv[:, 1:] * second - offset * normal


def _with_added(cloud: Cloud, additions: _Additions, work: np.ndarray, work_normals: np.ndarray) -> Cloud:
    """The observed cloud plus the additions; their attributes and colours are those of their source point."""
    count = len(additions.points)
    source = np.where(additions.source >= 0, work[np.maximum(additions.source, 0)], 0)
    attrs = {}
    for key, values in cloud.attrs.items():
        if key not in ("synthesized", "mirror"):
            attrs[key] = np.concatenate([values, values[source]])
    attrs["synthesized"] = np.r_[cloud.attr("synthesized", 0, np.uint8), np.ones(count, np.uint8)]
    attrs["mirror"] = np.r_[np.full(len(cloud), -1, np.int32), additions.mirror]
    observed_normals = cloud.normals
    if observed_normals is None:  # the judged subset's fitted normals, spread to every point of its stride
        observed_normals = work_normals[np.minimum(np.arange(len(cloud)) // max(1, work[1] - work[0] if len(work) > 1 else 1),
                                                   len(work) - 1)]
    colors = None if cloud.colors is None else np.vstack([cloud.colors, cloud.colors[source]])
    return cloud.replace(points=np.vstack([cloud.points, additions.points]),
                         normals=np.vstack([observed_normals, additions.normals]), colors=colors, faces=None,
                         attrs=attrs)
