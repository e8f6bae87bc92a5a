# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/colour_cue.py: CIELAB, and colour differences of kept joins mapped to the true objects."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for folder in (ROOT, ROOT / "tests" / "filters"):
    if str(folder) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
        sys.path.insert(0, str(folder))
colour_cue = importlib.import_module("benchmarks.colour_cue")
from test_separate_convexity import scene  # noqa: E402


def test_cielab_of_white_black_and_red():
    lab = colour_cue.cielab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert np.allclose(lab, [[100.0, 0.0, 0.0], [0.0, 0.0, 0.0], [53.24, 80.09, 67.20]], atol=0.05)


def test_joins_within_a_box_have_its_colour_and_joins_across_two_boxes_differ():
    cloud, truth = scene(((0.0, 0.0, 0.0), (0.4, 0.4, 0.3)), ((0.4, 0.05, 0.0), (0.7, 0.35, 0.45)))
    colours = np.where((truth == 1)[:, None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])  # table and box 0 red, box 1 blue
    cloud = cloud.replace(colors=colours).with_attrs(label=np.where(truth >= 0, 20 + truth, 1))
    within, between = colour_cue.scene_differences(cloud)
    assert len(within) > 100 and np.median(within) < 1e-9 and (within > 20).mean() < 0.02  # mixed patches at the boxes' feet
    # patches at the contact hold points of both boxes: joins between them cross objects, and here,
    # where the boxes' colours differ, every one of them shows it (mOSD's show a median of 9.6 on the tuning half)
    assert len(between) > 0 and between.min() > 40
    table = colour_cue.markdown([{"half": "tuning", "within": len(within), "between": 0, "median within": 0.0,
                                  "median between": 0.0, **{f"{k}>{t:g}": 0.0 for k in ("within", "between")
                                                            for t in colour_cue.THRESHOLDS}}])
    assert table.count("\n") == 3 and "| tuning | " in table
