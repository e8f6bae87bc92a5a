# SPDX-License-Identifier: BSD-3-Clause
"""Symmetry complete: search the symmetries one view supports, refuse the rest, add the unseen side."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from symfilter.filters._evidence import Judge
from symfilter.filters._output import Additions, footprint, plane_quads, with_added
from symfilter.filters._planes import FINE_PROBE, box_lids, candidate_directions, search_planes
from symfilter.filters._rotation import search_rotation
from symfilter.filters._surface import fit_surface, normal_noise
from symfilter.filters._view import DepthView
from symfilter.plugin import Cloud, Param, register

#: Points judged at most (a fixed-stride subset of larger scans).
WORK_POINTS = 20000
#: Neighbours of the local plane fits (normals, denoised sources of the added points).
NEIGHBOURS = 16


@register(category="Completion", uses=("viewpoint", "meta.support_plane", "meta.support_noise"),
          provides=("meta.symmetry_planes", "attr.synthesized", "attr.mirror"), may_provide=("meta.rotation_axis",))
def symmetry_complete(
    cloud: Cloud,
    *,
    tolerance: Annotated[float, Param(
        "Depth slack of the visibility test, in point spacings (the median distance between neighbouring "
        "points; at least 3x the estimated depth noise): scale-free.", range=(0.1, 100.0), unit="spacings")] = 2.0,
    free_margin: Annotated[float, Param(
        "On a support whose depth noise separate measured (split='convexity'): space in front of the observed "
        "surface counts as seen empty only beyond this many of the support's robust depth sigmas (at the "
        "object's range) or the depth slack, whichever is more; nearer is unknown. 0: the depth slack alone.",
        range=(0.0, 100.0), unit="sigmas")] = 3.0,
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
        "an agreeing normal (a plane that sends almost everything out of sight has no evidence; a plane "
        "behind the object maps only its rim onto the scan, hence the low default).",
        range=(0.0, 1.0))] = 0.15,
    min_back_support: Annotated[float, Param(
        "Keep a plane with less support than min_support, but at least this much, when its consistency "
        "reaches back_consistency (only when min_support is raised above it).",
        range=(0.0, 1.0))] = 0.25,
    back_consistency: Annotated[float, Param(
        "Consistency a plane below min_support needs (see min_back_support).", range=(0.0, 1.0))] = 0.97,
    min_gain: Annotated[float, Param(
        "Keep a symmetry only if it adds at least this many new points where the camera could not see, "
        "as a share of the observed points (counted against what the symmetries kept before add).",
        range=(0.0, 10.0))] = 0.1,
    max_planes: Annotated[int, Param("Most mirror planes kept.", range=(0, 10))] = 3,
    rotation: Annotated[bool, Param(
        "Also try a rotation axis (bodies of revolution: cans, cups, balls) before mirror planes.")] = True,
    max_axis_residual: Annotated[float, Param(
        "Refuse a rotation axis whose median normal deviation (sine of the angle to the plane through "
        "the axis) exceeds this, widened in quadrature by what the measured depth noise alone gives.",
        range=(0.0, 1.0))] = 0.12,
    min_rings: Annotated[float, Param(
        "Refuse a rotation unless this share of the observed points lies on profile rings whose visible part "
        "agrees with the scan; only those rings are swept (a mug's handle does not revolve and stays as "
        "seen).", range=(0.0, 1.0))] = 0.8,
    rings_share_of: Annotated[Literal["observed", "swept"], Param(
        "What min_rings counts: 'observed' points (a mug's body is enough), or the 'swept' surface (every "
        "part must revolve: wide rings weigh most; what separate's join_revolved asks of a union).")
    ] = "observed",
    max_axis_violation: Annotated[float, Param(
        "Refuse a rotation when more than this share of the kept rings lands in space seen empty (and a "
        "box's lid or a rotation's end disc likewise).",
        range=(0.0, 1.0))] = 0.05,
    close_ends: Annotated[bool, Param(
        "Close a kept rotation's flat unseen end with a disc where the camera could not see, when its other "
        "end is seen closed (a can's base under a seen lid), and a box's walls, made by two kept perpendicular "
        "mirrors, with a lid where they end unseen (a carton's base); rounded ends, open cups, a roof and an "
        "end on the support plane are left alone.")] = True,
    boxes: Annotated[bool, Param(
        "Judge a mirror across a box's axes by the box: when two planar faces near perpendicular hold most of "
        "the view, its three mid-planes are candidates too, such a plane may have 5% of its points in seen-empty "
        "space, consistency 0.8 and support 0.05 (a box's back plane maps only its side faces onto the scan, and "
        "real cartons bulge), and one that adds too little alone is asked again after the others.")] = True,
    directions: Annotated[int, Param(
        "Plane normals sampled on the half sphere, besides those the data suggest (face normals, their "
        "bisectors, the support plane's normal and its perpendiculars, principal axes).",
        range=(0, 2000))] = 32,
    silhouette_free: Annotated[bool, Param(
        "Count points that map off the object's silhouette as seen empty (an isolated object); turn off "
        "when other objects may hide parts of it.")] = True,
    fill_bottom: Annotated[bool, Param(
        "Close the unseen bottom on meta['support_plane'] where the completed object touches it (inside its "
        "outline and the hull of its lowest points) when a symmetry was kept.")] = True,
    plane_layer: Annotated[bool, Param("Also return an 'aux' mesh layer with one square per kept plane.")] = True,
) -> Cloud | list[Cloud]:
    """Complete an object by the symmetries its single view supports, and only those.

    Every output point has ``synthesized`` (0 observed, 1 added) and ``mirror`` (index into
    ``meta["symmetry_planes"]``; -1 for observed points and the rotation, -2 the footprint, -3 a box's
    lids). Observed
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
       ring by ring, and keeps the rings whose visible part agrees with the scan; a wall that runs
       straight into an end gets a flat disc there when the camera could not see it (a can's base).
    3. Mirror planes, when no rotation was kept: normals from the data (dominant face normals,
       their bisectors, the support plane's normal and its perpendiculars, principal axes) and a
       half-sphere grid, offsets on a grid across the object, scored on a probe; the best distinct
       ones are refined by pattern search, then kept greedily by marginal gain: each must pass
       both tests and add new surface where the camera could not see, counted against what was
       kept before. A kept plane mirrors everything so far, so planes compose (a box's eight
       octants from three planes). Where two planar faces near perpendicular hold most of the view
       (a box), its three mid-planes join the candidates and a plane across its axes is judged by
       looser limits (its back plane maps only the side faces onto the scan, and a real carton's
       bulged edges land a little in front); one that adds too little alone is asked again once
       the others are kept (the third mirror adds the faces the first two made). When two kept
       mirrors are perpendicular, the box walls they made get a lid at each end they run straight
       into unseen, unless most of that end is there already (a carton's base; a gable roof goes
       on and gets none).
    4. With a support plane (from ``separate``), space under it is seen empty, and the object's
       footprint on it closes the bottom (the thesis's future work): inside its outline, where it
       touches the plane (a can's base, a ball's cap, not a ball's shadow). When ``separate``
       measured the support's depth noise, space just in front of the observed surface is seen
       empty only beyond ``free_margin`` of its sigmas: a RealSense frame's depth is rippled by a
       few millimetres, more than local fits see, and the true mirror planes of its cracker box and
       mustard bottle land 3–6 mm in front of the rippled surface (``benchmarks/realsense_truth.py``).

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
    surface = fit_surface(points, viewpoint, NEIGHBOURS)
    spacing = surface.spacing
    if not spacing > 0:
        return _unchanged(cloud, "all points coincide: nothing to mirror", warnings)
    depth_slack = surface_slack(surface, tolerance)
    support_plane = _oriented_support(cloud.meta.get("support_plane"), points)
    margin = free_margin * _support_sigma(cloud.meta.get("support_noise"), points, viewpoint) if support_plane is not None else 0.0
    try:
        view = DepthView(points, surface.normals, viewpoint, spacing, depth_slack, margin)
    except ValueError as error:
        return _unchanged(cloud, f"{error}: no view to judge a symmetry against", warnings)
    if not silhouette_free:
        view.ignore_silhouette()
    judge = Judge(view, support_plane, depth_slack)
    additions = Additions(surface.smooth, spacing)
    report: dict = {"points_in": len(cloud), "points_judged": len(points), "spacing": spacing,
                    "noise": surface.noise, "depth_slack": depth_slack, "free_margin": view.free_margin}

    rotation_axis = None
    if rotation:
        # depth noise alone tilts each fitted normal off the plane through a true axis: the median of
        # that one-sided deviation is 0.674 of the normals' spread; the limit grows by it in quadrature
        residual_limit = float(np.hypot(max_axis_residual,
                                        0.674 * normal_noise(surface.noise, spacing, NEIGHBOURS)))
        rotation_axis, report["rotation"] = search_rotation(
            judge, surface, additions, max_axis_residual=residual_limit, min_rings=min_rings,
            rings_share_of=rings_share_of,
            max_axis_violation=max_axis_violation, min_gain=min_gain, close_ends=close_ends)
        report["rotation"]["residual_limit"] = residual_limit
    accepted: list = []
    report["planes"], report["candidates"] = [], 0
    if rotation_axis is None and max_planes > 0:
        probe = np.arange(0, len(points), max(1, len(points) // FINE_PROBE))
        candidates, exact = candidate_directions(surface.normals[probe], surface.smooth[probe], support_plane, directions)
        accepted, report["planes"], report["candidates"] = search_planes(
            judge, surface, additions, candidates, exact, max_planes=max_planes, max_violation=max_violation,
            min_support=min_support, min_consistency=min_consistency, min_gain=min_gain,
            min_back_support=min_back_support, back_consistency=back_consistency, boxes=boxes)
        if close_ends and len(accepted) >= 2:
            report["lid_points"] = box_lids(judge, additions, surface.smooth, surface.normals, accepted,
                                            max_axis_violation)
    # else no mirror: the sweep and its flat ends already close a body of revolution, and the one
    # mirror it has (across the axis) is ill-fixed by one view (a wall mirrored onto itself fixes no
    # offset: one was 17 mm off on a soup can); tuning half: +0.43 in summed F@1 %, none worse

    footprint_points = 0
    if fill_bottom and support_plane is not None and (accepted or rotation_axis is not None):
        bottom = footprint(np.vstack([points, additions.points]), support_plane, spacing, depth_slack)
        footprint_points = additions.add(bottom, np.tile(-support_plane[:3], (len(bottom), 1)), -2, np.full(len(bottom), -1))
    report["footprint_points"] = footprint_points
    if not accepted and rotation_axis is None:
        warnings.append("no symmetry accepted: the object is returned as observed")

    result = with_added(cloud, additions, work, surface.normals)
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
        return [result, plane_quads(result, np.array([n for n, _ in accepted]), np.array([d for _, d in accepted]))]
    return result


def _unchanged(cloud: Cloud, why: str, warnings: list[str] = ()) -> Cloud:
    attrs = {"synthesized": cloud.attr("synthesized", 0, np.uint8), "mirror": np.full(len(cloud), -1, np.int32)}
    return cloud.replace(attrs={**cloud.attrs, **attrs},
                         meta={**cloud.meta, "symmetry_planes": [], "report": {"warnings": [*warnings, why],
                                                                               "accepted": []}})


def surface_slack(surface, tolerance: float) -> float:
    """The depth slack (model units) within which a point is on the observed ``surface`` (a
    :class:`~symfilter.filters._surface.Surface`): ``tolerance`` point spacings, or 3 sigmas of its noise."""
    return max(tolerance * surface.spacing, 3.0 * surface.noise)


#: A support measured at more than this factor nearer or farther than the object is not its table.
MAX_RANGE_RATIO = 10.0


def _support_sigma(noise, points: np.ndarray, viewpoint: np.ndarray) -> float:
    """The support's robust depth sigma (separate's ``meta["support_noise"]``) at the median range of
    ``points`` (n, 3): depth noise grows with the squared range; 0 when not measured or unusable."""
    def number(value) -> float:
        try:
            return float(value)
        except (TypeError, ValueError):
            return float("nan")

    if not isinstance(noise, dict):
        return 0.0
    sigma = number(noise.get("sigma"))
    if not np.isfinite(sigma) or sigma < 0:
        return 0.0
    reference = number(noise.get("range"))
    if not np.isfinite(reference) or reference <= 0:
        return sigma
    ratio = float(np.median(np.linalg.norm(points - viewpoint, axis=1))) / reference
    return sigma * ratio ** 2 if 1.0 / MAX_RANGE_RATIO <= ratio <= MAX_RANGE_RATIO else 0.0


def _oriented_support(plane, points: np.ndarray) -> np.ndarray | None:
    """The support plane [a, b, c, d] with a unit normal pointing to the object, or None."""
    if plane is None:
        return None
    plane = np.asarray(plane, dtype=np.float64).reshape(4)
    plane = plane / np.linalg.norm(plane[:3])
    return plane if np.median(points @ plane[:3] + plane[3]) >= 0 else -plane
