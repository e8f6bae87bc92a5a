# SPDX-License-Identifier: BSD-3-Clause
"""Real Kinect scans from ../shared/data (skipped when absent): mOSD ground-truth labels."""

from pathlib import Path

import numpy as np

from symfilter.plugin import Document, run_chain
from symfilter.plugin.io import load_scan
from symfilter.plugin.mlx import read_mlx

CHAIN = Path(__file__).resolve().parents[2] / "samples" / "chains" / "scene-kinect.mlx"


def test_separate_finds_the_ground_truth_objects_of_a_mosd_scene(shared_data):
    scan = load_scan(shared_data / "real-scans" / "test0.pcd")
    steps = list(read_mlx(CHAIN).steps)
    doc, entries = run_chain(Document([scan]), steps[:1])
    objects = [layer for layer in doc.layers if layer.role == "object"]
    truth = [layer.attrs["label"] // 10 for layer in objects]
    assert len(objects) == 2
    # each object layer is one ground-truth object (label // 10 = 2, 3), >= 95 % pure
    majority = [np.bincount(t).argmax() for t in truth]
    assert sorted(majority) == [2, 3]
    assert all(np.mean(t == m) > 0.95 for t, m in zip(truth, majority))
    support = next(layer for layer in doc.layers if layer.role == "support")
    assert np.mean((support.attrs["label"] > 0) & (support.attrs["label"] < 10)) > 0.95


def test_scene_chain_completes_a_real_kinect_scene(shared_data):
    scan = load_scan(shared_data / "real-scans" / "test0.pcd")
    doc, entries = run_chain(Document([scan]), list(read_mlx(CHAIN).steps))
    objects = [layer for layer in doc.layers if layer.role == "object"]
    assert len(objects) == 2 and all(len(layer) > 0 for layer in objects)
    assert all("seconds" in e for e in entries)
