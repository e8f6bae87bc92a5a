# SPDX-License-Identifier: BSD-3-Clause
"""A layer that a MeshLab built-in moved (Transform: Rotate, Translate, Scale, Freeze Matrix, ...):
what it carries beside its vertices (the viewpoint, the support plane, planes, corners, axes) moves
with it, so the filters after see the scene as one rigidly moved whole."""

from __future__ import annotations

from typing import Any

import numpy as np

#: A change is a matrix when every vertex lands within this share of the layer's size of its image.
AFFINE_TOLERANCE = 1e-6
#: Fewest vertices on which a general matrix (12 numbers) is fitted and tested; fewer: a similarity.
MIN_AFFINE_VERTICES = 8


def affine_motion(before: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The map ``x -> A x + t`` ((3, 3), (3,)) taking the (n, 3) ``before`` vertices onto ``after``
    when one does, to roundoff; None when nothing moved, or the change is no matrix (a smoothing).

    Least squares over all vertices; a flat layer (its points on one plane) fixes no matrix across
    that plane, so there the closest rotation with a uniform scale is taken (Umeyama, PAMI 1991)."""
    if (before.shape != after.shape or len(before) < 3 or np.array_equal(before, after)
            or not (np.isfinite(before).all() and np.isfinite(after).all())):
        return None
    centre, target = before.mean(axis=0), after.mean(axis=0)
    local, moved = before - centre, after - target
    if not is_flat(before):
        linear = np.linalg.lstsq(local, moved, rcond=None)[0].T
    else:
        # too few vertices to test a general matrix (4 fit any change exactly), or a flat layer, which
        # fixes none across its plane: a rotation with a uniform scale (a flat layer's mirror image
        # across its own plane cannot be told from its turn, and is taken as the turn)
        u, sigma, vt = np.linalg.svd(moved.T @ local)
        sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
        scale = float(np.trace(np.diag(sigma) @ sign) / max(float((local ** 2).sum()), 1e-300))
        linear = scale * (u @ sign @ vt)
    if not np.all(np.isfinite(linear)):
        return None
    stretch = np.linalg.svd(linear, compute_uv=False)
    if stretch[-1] <= 1e-9 * stretch[0]:  # flattened: nothing the layer carried can follow it
        return None
    offset = target - linear @ centre
    if not maps(before, after, linear, offset):
        return None
    return linear, offset


def is_flat(points: np.ndarray) -> bool:
    """Whether the (n, 3) points fix no matrix across one plane (all on it, fewer than a general fit
    needs, or not all finite)."""
    if len(points) < MIN_AFFINE_VERTICES or not np.isfinite(points).all():
        return True
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(spread[-1] <= 1e-6 * spread[0])


def maps(before: np.ndarray, after: np.ndarray, linear: np.ndarray, offset: np.ndarray) -> bool:
    """Whether ``x -> linear x + offset`` takes every ``before`` vertex onto its ``after`` one, to roundoff."""
    size = max(float(np.ptp(before, axis=0).max()), float(np.ptp(after, axis=0).max()), 1e-300)
    roundoff = 1e-12 * max(float(np.abs(before).max()), float(np.abs(after).max()))  # a one-point layer's scale
    return bool(np.abs(before @ linear.T + offset - after).max() <= AFFINE_TOLERANCE * size + roundoff)


def _point(value, linear: np.ndarray, offset: np.ndarray) -> list[float]:
    return (linear @ np.asarray(value, dtype=np.float64).reshape(3) + offset).tolist()


def _plane(normal, d: float, linear: np.ndarray, offset: np.ndarray) -> tuple[list[float], float]:
    """The plane ``n·x + d = 0`` moved: its normal by the inverse transpose, renormalised; the side
    each point lies on is kept (a camera stays on the side the normal points to)."""
    normal = np.asarray(normal, dtype=np.float64).reshape(3)
    on_plane = -float(d) * normal / max(float(normal @ normal), 1e-300)
    moved = np.linalg.solve(linear.T, normal)
    length = float(np.linalg.norm(moved))
    moved /= length
    return moved.tolist(), float(-moved @ (linear @ on_plane + offset))


def moved_layer(viewpoint: np.ndarray | None, meta: dict[str, Any], linear: np.ndarray,
                offset: np.ndarray) -> tuple[np.ndarray | None, dict[str, Any]]:
    """The viewpoint (3,) and metadata of a layer whose points moved by ``x -> linear x + offset``.

    Moved: ``support_plane`` [a, b, c, d], ``planes`` and ``symmetry_planes`` ({"normal", "d",
    "centroid" / "point"}), ``corners`` (k, 3), ``rotation_axis`` ({"direction", "point"}) and
    ``support_noise``'s lengths (by the scale of a similarity; a stretch that is none drops it: the
    depth noise of one axis is no longer that of another). Other keys are kept as they are."""
    viewpoint = None if viewpoint is None else np.asarray(_point(viewpoint, linear, offset))
    stretch = np.linalg.svd(linear, compute_uv=False)
    scale = float(stretch.mean())
    meta = dict(meta)
    if stretch[-1] < (1.0 - 1e-6) * stretch[0]:
        meta.pop("support_noise", None)
    try:
        if meta.get("support_plane") is not None:
            plane = np.asarray(meta["support_plane"], dtype=np.float64).reshape(4)
            normal, d = _plane(plane[:3], plane[3], linear, offset)
            meta["support_plane"] = [*normal, d]
        for key in ("planes", "symmetry_planes"):
            if isinstance(meta.get(key), list):
                moved = []
                for entry in meta[key]:
                    entry = dict(entry)
                    entry["normal"], entry["d"] = _plane(entry["normal"], entry["d"], linear, offset)
                    for where in ("centroid", "point"):
                        if where in entry:
                            entry[where] = _point(entry[where], linear, offset)
                    moved.append(entry)
                meta[key] = moved
        if meta.get("corners") is not None:
            corners = np.asarray(meta["corners"], dtype=np.float64).reshape(-1, 3)
            meta["corners"] = (corners @ linear.T + offset).tolist()
        if isinstance(meta.get("rotation_axis"), dict):
            axis = meta["rotation_axis"]
            direction = linear @ np.asarray(axis["direction"], dtype=np.float64).reshape(3)
            meta["rotation_axis"] = {**axis, "direction": (direction / np.linalg.norm(direction)).tolist(),
                                     "point": _point(axis["point"], linear, offset)}
        if isinstance(meta.get("support_noise"), dict):
            noise = dict(meta["support_noise"])
            for key in ("sigma", "range"):
                if isinstance(noise.get(key), (int, float)):
                    noise[key] = float(noise[key]) * scale
            meta["support_noise"] = noise
    except (KeyError, TypeError, ValueError):
        # metadata of a form we do not know cannot follow the points: better none than a stale one
        for key in ("support_plane", "planes", "symmetry_planes", "corners", "rotation_axis", "support_noise"):
            meta.pop(key, None)
    return viewpoint, meta
