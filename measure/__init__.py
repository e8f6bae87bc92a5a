# SPDX-License-Identifier: BSD-3-Clause
"""Measuring completion: a virtual depth camera, ground-truth sampling and completion metrics."""

from symfilter.measure.metrics import evaluate, nearest_distances
from symfilter.measure.scanner import (NOISE_MODELS, ScanResult, camera_position_of, kinect_sigma, look_at,
                                       sample_surface, scan_mesh, scan_scene, visible_mask)

__all__ = ["NOISE_MODELS", "ScanResult", "camera_position_of", "evaluate", "kinect_sigma", "look_at",
           "nearest_distances", "sample_surface", "scan_mesh", "scan_scene", "visible_mask"]
