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


def test_no_parallel_mirror_planes_on_a_real_apple(shared_data, tmp_path):
    """The benchmark's view 0 of YCB's apple once kept three planes 2-5 deg apart (parallel mirrors:
    impossible for a bounded object) and mirrored the swept apple 5-7 mm off its surface."""
    from benchmarks.cases import find_objects, make_cases, prepare_case
    from symfilter.filters import symmetry_complete
    from symfilter.filters._planes import MIN_PLANE_ANGLE_DEG
    from symfilter.plugin import Cloud

    objects, _ = find_objects(["013_apple"], shared=shared_data / "meshes", note=lambda _: None)
    case = make_cases(objects, views=[0], conditions=["clean"])[0]
    with np.load(prepare_case(case, str(tmp_path))["file"]) as data:
        points = data["points"][data["labels"] == 0]
    # the planes alone (a kept rotation now searches none): the near-parallel ones must still be refused
    done = symmetry_complete(Cloud(points, viewpoint=np.zeros(3)), plane_layer=False, rotation=False)
    normals = np.array([p["normal"] for p in done.meta["symmetry_planes"]]).reshape(-1, 3)
    cosines = np.abs(normals @ normals.T)[np.triu_indices(len(normals), k=1)]
    assert np.all(cosines < np.cos(np.radians(MIN_PLANE_ANGLE_DEG)))
    assert any("of kept plane" in e.get("rejected_because", "") for e in done.meta["report"]["planes"])
