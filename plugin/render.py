# SPDX-License-Identifier: BSD-3-Clause
"""Pictures of a result: observed points grey, synthesized red, the table faint, kept mirror planes
as translucent squares; seen from the camera, from behind and from the side.

Headless and deterministic (matplotlib's Agg backend, no GPU or display): the same result gives the
same PNG bytes. Orthographic projections drawn far-to-near, so near points cover far ones.
"""

from __future__ import annotations

import io
from typing import Sequence

import numpy as np

OBSERVED, SYNTHESIZED, TABLE = (0.45, 0.45, 0.45), (0.85, 0.1, 0.1), (0.75, 0.78, 0.85)
PLANE_COLOUR, PLANE_ALPHA = (0.15, 0.35, 0.9), 0.18
#: Points drawn at most per view (a fixed-stride subset of larger results).
MAX_DRAWN = 30000
VIEWS = ("from the camera", "from behind", "from the side")


def view_axes(points: np.ndarray, viewpoint: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Unit viewing direction (3,) from the camera to the points' centre, and an up vector (3,) across it
    (the camera frame's -y, as a Kinect's PCD has it; without a viewpoint the camera looks along +z)."""
    centre = points.mean(axis=0)
    forward = centre - (viewpoint if viewpoint is not None else centre - [0.0, 0.0, 1.0])
    norm = np.linalg.norm(forward)
    forward = forward / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
    up = np.array([0.0, -1.0, 0.0]) if abs(forward[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    up = up - (up @ forward) * forward
    return forward, up / np.linalg.norm(up)


def view_frames(forward: np.ndarray, up: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(forward, up) of the three views: camera, behind (turned half about up), side (a quarter)."""
    side = np.cross(up, forward)
    return [(forward, up), (-forward, up), (side, up)]


def draw(ax, points: np.ndarray, colours: np.ndarray, forward: np.ndarray, up: np.ndarray, centre: np.ndarray,
         size: float, planes: Sequence[tuple[np.ndarray, float]] = (), half: float = 0.0) -> None:
    """Project ``points`` (n, 3) with ``colours`` (n, 3) onto ``ax`` looking along ``forward``;
    each plane (normal (3,), d) is drawn as a square of side ``2 * half`` about ``centre``'s projection."""
    right = np.cross(forward, up)
    local = points - centre
    x, y, depth = local @ right, local @ up, local @ forward
    order = np.argsort(-depth, kind="stable")
    ax.scatter(x[order], y[order], s=size, c=colours[order], linewidths=0, zorder=2)
    for normal, d in planes:  # behind the points: a plane must not hide what it explains
        foot = centre - (normal @ centre + d) * normal
        least = np.eye(3)[np.argmin(np.abs(normal))]
        u = np.cross(normal, least)
        u /= np.linalg.norm(u)
        w = np.cross(normal, u)
        corners = foot + half * np.array([-u - w, u - w, u + w, -u + w])
        ax.fill((corners - centre) @ right, (corners - centre) @ up, color=PLANE_COLOUR, alpha=PLANE_ALPHA,
                linewidth=0.6, edgecolor=PLANE_COLOUR, zorder=1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def colours_of(synthesized: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(n, 3) RGB: table faint, synthesized red, observed grey."""
    colours = np.tile(np.asarray(OBSERVED), (len(synthesized), 1))
    colours[synthesized > 0] = SYNTHESIZED
    colours[table] = TABLE
    return colours


def render_png(points: np.ndarray, synthesized: np.ndarray | None = None, table: np.ndarray | None = None,
               planes: Sequence[tuple[Sequence[float], float]] = (), viewpoint: np.ndarray | None = None,
               views: int = 3, width_px: int = 600, dpi: int = 100, title: str = "") -> bytes:
    """A PNG (bytes) of ``views`` (1-3) views of a result, side by side.

    ``points`` (n, 3); ``synthesized`` (n,) 0/1; ``table`` (n,) bool (drawn faint, left out of the
    framing); ``planes`` [(normal (3,), d)] with n.x + d = 0; ``viewpoint`` (3,) or None.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    synthesized = np.zeros(n, np.uint8) if synthesized is None else np.asarray(synthesized).reshape(n)
    table = np.zeros(n, bool) if table is None else np.asarray(table, dtype=bool).reshape(n)
    stride = max(1, -(-n // MAX_DRAWN))
    keep = np.arange(0, n, stride)
    points, synthesized, table = points[keep], synthesized[keep], table[keep]
    body = points[~table] if (~table).any() else points
    if not len(body):
        body = np.zeros((1, 3))
    centre = (body.min(axis=0) + body.max(axis=0)) / 2.0
    half = 0.5 * float(np.linalg.norm(body.max(axis=0) - body.min(axis=0))) or 1.0
    # the table would dwarf the object: draw only the part of it near the object
    near = ~table | np.all(np.abs(points - centre) <= 1.5 * half, axis=1)
    points, synthesized, table = points[near], synthesized[near], table[near]
    colours = colours_of(synthesized, table)
    forward, up = view_axes(body, viewpoint)
    size = float(np.clip(6000.0 / max(len(points), 1), 0.2, 4.0))
    normals = [(np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal), float(d)) for normal, d in planes]
    views = int(np.clip(views, 1, 3))
    height_px = int(width_px / views * 1.05) + (18 if title else 0)
    fig, axes = plt.subplots(1, views, figsize=(width_px / dpi, height_px / dpi), dpi=dpi, squeeze=False)
    for ax, (look, head), label in zip(axes[0], view_frames(forward, up), VIEWS):
        draw(ax, points, colours, look, head, centre, size, normals, 0.6 * half)
        ax.set_xlim(-1.15 * half, 1.15 * half)
        ax.set_ylim(-1.15 * half, 1.15 * half)
        ax.set_title(label, fontsize=7)
    if title:
        fig.suptitle(title, fontsize=8)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.86 if title else 0.92, wspace=0.02)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})  # no version stamp: same bytes
    plt.close(fig)
    return buffer.getvalue()
