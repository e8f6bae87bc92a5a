# SPDX-License-Identifier: BSD-3-Clause
"""Evidence of a symmetry hypothesis against one view (private to symmetry-complete).

A hypothesis (mirror plane or rotation axis) maps observed points somewhere; the depth image of the
scan (:mod:`symfilter.filters._view`) says whether they land on what the camera saw (support,
with the right normal), in space it saw empty (violation), or where it could not see (neutral).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symfilter.filters._view import FREE, HIDDEN, SURFACE, DepthView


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

    def add_unseen_cap(self, additions, points: np.ndarray, normals: np.ndarray, mirror: int,
                       max_violation: float) -> int:
        """Add a flat cap (points (m, 3), one outward normal repeated (m, 3)) where the camera could not
        see it: none on a known support (the footprint closes that end where the object touches), none
        when more than ``max_violation`` of it lands in seen-empty space or less than half is hidden (an
        open cup's top, seen into); returns the points added to ``additions``."""
        if self.support_plane is not None and normals[0] @ self.support_plane[:3] < -0.5:
            return 0
        kind, _, violation = self.classify(points, normals)
        if violation.mean() > max_violation or (kind == HIDDEN).mean() < 0.5:
            return 0
        hidden = kind == HIDDEN
        return additions.add(points[hidden], normals[hidden], mirror, np.full(int(hidden.sum()), -1))
