# SPDX-License-Identifier: BSD-3-Clause
"""Synthetic scans with known answers, for tests and examples."""

from __future__ import annotations

import numpy as np


def box_faces(size=(2.0, 1.5, 1.0), spacing: float = 0.03, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Points (n, 3) on the +x, +y and +z faces of the box ``[0, size]``: what a camera at
    (6, 5, 4) sees of a 2 x 1.5 x 1 box, on a grid of ``spacing``, plus seeded Gaussian ``noise``.

    Examples
    --------
    >>> from symfilter.measure.synthetic import box_faces
    >>> box_faces(spacing=0.5).shape
    (36, 3)
    """
    size = np.asarray(size, dtype=np.float64)
    parts = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        u, v = np.meshgrid(np.arange(0, size[a] + 1e-9, spacing), np.arange(0, size[b] + 1e-9, spacing))
        face = np.empty((u.size, 3))
        face[:, a], face[:, b], face[:, axis] = u.ravel(), v.ravel(), size[axis]
        parts.append(face)
    points = np.unique(np.round(np.concatenate(parts), 9), axis=0)
    return points + np.random.default_rng(seed).normal(0.0, noise, points.shape)
