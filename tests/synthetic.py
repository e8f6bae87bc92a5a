# SPDX-License-Identifier: BSD-3-Clause
"""Synthetic shapes shared by test modules (``tests/`` is on the path: setup.cfg ``pythonpath``)."""

import numpy as np


def visible_faces(low, high, spacing):
    """Points on the +x, +y and +z faces of the box [low, high] (those a camera on the +x+y+z side
    sees), on a grid of ``spacing``."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    parts = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        u, v = np.meshgrid(np.arange(low[a], high[a] + 1e-9, spacing), np.arange(low[b], high[b] + 1e-9, spacing))
        face = np.empty((u.size, 3))
        face[:, a], face[:, b], face[:, axis] = u.ravel(), v.ravel(), high[axis]
        parts.append(face)
    return np.unique(np.round(np.concatenate(parts), 9), axis=0)
