# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/realsense_objects.py: objects found by their marked pixel, apart or sharing a layer, completed or not."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np

from symfilter.plugin import Cloud

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
realsense_objects = importlib.import_module("benchmarks.realsense_objects")

WIDTH = 100


def layer(name: str, pixels: list[int], synthesized: int = 0, role: str = "object",
          synthesized_pixel: int = -1) -> Cloud:
    """A layer observing ``pixels`` (row-major, WIDTH wide), plus ``synthesized`` added points carrying
    ``synthesized_pixel`` (the chain copies a source pixel onto added points)."""
    n = len(pixels) + synthesized
    return Cloud(np.zeros((n, 3)), name=name, role=role,
                 attrs={"pixel": np.r_[pixels, np.full(synthesized, synthesized_pixel)].astype(np.int64),
                        "synthesized": np.r_[np.zeros(len(pixels)), np.ones(synthesized)].astype(np.uint8)})


def test_objects_are_found_by_the_nearest_observed_pixel_and_joined_objects_are_not_apart():
    at = lambda u, v: v * WIDTH + u  # noqa: E731
    layers = [layer("support", [at(50, 50)], role="support"),
              layer("object-00", [at(10, 10), at(11, 10)], synthesized=5),  # a can, completed
              layer("object-01", [at(40, 40), at(60, 40)]),                 # a drill and a mug in one layer
              # added points carry the mug's own pixel: only observed pixels may find an object's layer
              layer("object-02", [at(90, 90)], synthesized=3, synthesized_pixel=at(58, 40))]
    marks = {"can": (12, 11), "drill": (41, 42), "mug": (58, 40), "bowl": (50, 52), "far": (80, 80)}
    rows = {r["object"]: r for r in realsense_objects.score_frame(layers, marks, WIDTH)}
    assert rows["can"] == {"object": "can", "layer": "object-00", "apart": True, "completed": True, "shares": []}
    assert rows["drill"]["layer"] == rows["mug"]["layer"] == "object-01"
    assert rows["drill"]["shares"] == ["mug"] and not rows["drill"]["apart"] and not rows["mug"]["completed"]
    # the support layer is no object's layer, and a mark farther than MAX_PIXELS from every object finds none
    assert rows["bowl"]["layer"] is None and rows["far"]["layer"] is None  # (90, 90) is 14 px from (80, 80)
    assert not rows["bowl"]["apart"] and not rows["far"]["completed"]
    table = realsense_objects.markdown({"f": list(rows.values())}, "chain.mlx")
    assert "| f | 5 | 1 | 1 | 1 |" in table and "| f | drill | object-01 (with mug) | no | no |" in table


def test_the_marks_name_the_four_frames_and_lie_in_a_640x480_image():
    marks = json.loads(realsense_objects.MARKS.read_text())
    assert sorted(marks) == ["000000", "000001", "000002", "000003"]
    for objects in marks.values():
        assert len(objects) >= 9 and all(0 <= u < 640 and 0 <= v < 480 for u, v in objects.values())
