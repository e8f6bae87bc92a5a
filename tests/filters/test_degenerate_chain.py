# SPDX-License-Identifier: BSD-3-Clause
"""Degenerate input to every filter, through a full chain: warnings in the report, never a crash."""

from __future__ import annotations

import numpy as np
import pytest

from symfilter.plugin import Cloud, Document, registry, run_chain
from symfilter.plugin.mlx import chain_of

EVERY_FILTER = ["separate", "voxelize", "strip-edges", "split-planes", "make-corners", "mirror-complete", "mesh"]


def _grid(n: int = 30) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    return np.c_[u.ravel(), v.ravel()]


def _prism(sides: int) -> np.ndarray:
    """Points on the side faces and top of a regular prism seen from one side (radius 1, height 1)."""
    angles = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    faces = []
    for a, b in zip(angles, np.roll(angles, -1)):
        t, h = np.meshgrid(np.linspace(0, 1, 12), np.linspace(0, 1, 12))
        p0, p1 = np.array([np.cos(a), np.sin(a)]), np.array([np.cos(b), np.sin(b)])
        xy = p0 + t.ravel()[:, None] * (p1 - p0)
        faces.append(np.c_[xy, h.ravel()])
    side = np.vstack(faces)
    return side[side[:, 0] + side[:, 1] > -0.5]  # the half facing the camera


CASES = {
    "one point": Cloud(np.array([[0.0, 0.0, 0.0]]), viewpoint=[0, 0, 3]),
    "collinear": Cloud(np.c_[np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)], viewpoint=[0, 0, 3]),
    "one plane": Cloud(np.c_[_grid(), np.zeros(900)], viewpoint=[0.5, 0.5, 3]),
    "parallel planes": Cloud(np.r_[np.c_[_grid(), np.zeros(900)], np.c_[_grid(), np.ones(900) * 0.5]],
                             viewpoint=[0.5, 0.5, 3]),
    "no symmetry": Cloud(np.random.default_rng(1).random((400, 3)) ** 3, viewpoint=[3, 3, 3]),
    "twelve planes": Cloud(_prism(12), viewpoint=[4, 4, 2]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_whole_pipeline_survives_degenerate_input(case):
    steps = [registry.get(name).bind(**({"voxel_size": 0.05} if name in ("voxelize", "mirror-complete") else {}))
             for name in EVERY_FILTER]
    doc, entries = run_chain(Document([CASES[case]]), list(chain_of(*steps).steps))
    assert len(entries) == len(EVERY_FILTER)
    warnings = [w for e in entries for x in e["explain"] for w in x.get("warnings", [])]
    if case != "twelve planes":
        assert warnings, f"{case}: expected at least one warning in the report"
    assert all(isinstance(w, str) and w for w in warnings)


def test_twelve_planes_are_found_and_timed():
    steps = chain_of(*[registry.get(n).bind() for n in ("strip-edges", "split-planes", "make-corners")],
                     registry.get("mirror-complete").bind(voxel_size=0.05)).steps
    doc, entries = run_chain(Document([CASES["twelve planes"]]), list(steps))
    planes = entries[1]["explain"][0]["planes"]
    assert len(planes) >= 6  # the camera sees about half of the twelve sides
    assert all("seconds" in e for e in entries)
