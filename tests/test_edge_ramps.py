# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/edge_ramps.py: one row per frame, binned run shares and the flanked step share."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
edge_ramps = importlib.import_module("benchmarks.edge_ramps")


def test_rows_say_which_frame_ramps():
    depth = np.full((100, 120), 1.0)
    depth[30:70, 40:80] = 0.95
    rows = edge_ramps.measure([("sharp", depth, 525.0), ("smoothed", ndimage.uniform_filter(depth, size=7), 525.0)])
    assert [r["frame"] for r in rows] == ["sharp", "smoothed"]
    assert rows[0]["flanked"] == 0.0 and rows[1]["flanked"] > 0.9 and rows[0]["steps"] > 100
    text = edge_ramps.markdown(rows)
    assert "| frame | runs ramping, change 40–60 mm |" in text
    lines = [line for line in text.splitlines() if line.startswith(("| sharp", "| smoothed"))]
    assert lines[0].startswith("| sharp | 0.00 (") and "| – (0) |" in lines[0]
    assert lines[1].startswith("| smoothed | 1.00 (") and lines[1].endswith(f"| {rows[1]['flanked']:.3f} ({rows[1]['steps']}) |")
