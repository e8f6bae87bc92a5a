# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/separation.py: the fixed split and the metric (best IoU per true object, missed, spurious)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
separation = importlib.import_module("benchmarks.separation")


def test_split_is_fixed_by_scene_and_claims_test0_test33():
    scenes = separation.scenes()
    assert len(scenes) == 47 and len({s.name for s in scenes}) == 47
    halves = {s.name: s.half for s in scenes}
    assert halves["learn0"] == "tuning" and halves["learn1"] == "reporting"
    assert halves["test0"] == halves["test33"] == "reporting"
    for category in separation.CATEGORIES:  # both halves see every category
        assert {s.half for s in scenes if s.category == category} == {"tuning", "reporting"}


def test_true_objects_are_mosd_part_labels():
    labels = np.array([0, 1, 5, 20, 21, 30])
    assert separation.true_objects(labels).tolist() == [-1, -1, -1, 20, 21, 30]


def test_best_iou_missed_and_spurious():
    truth = np.array([-1, -1, 20, 20, 20, 20, 30, 30, 30, 30])
    # object 20 found exactly; 30 split in halves (IoU 0.5: missed); one output on the table (spurious)
    predicted = np.array([-1, 7, 0, 0, 0, 0, 1, 1, 2, 2])
    best, outputs, spurious = separation.score_scene(truth, predicted)
    assert best == [1.0, 0.5] and outputs == 4 and spurious == 3
    score = separation.SceneScore(separation.scenes()[0], best, outputs, spurious, 0.1)
    assert score.missed == 1
    best, outputs, spurious = separation.score_scene(truth, np.full(10, -1))
    assert best == [0.0, 0.0] and outputs == 0 and spurious == 0


def test_summary_rows_and_table():
    scene = separation.scenes()[1]
    rows = separation.summary_rows({"m": [separation.SceneScore(scene, [1.0, 0.4], 3, 1, 0.2)]})
    overall = next(r for r in rows if r["group"] == "all")
    assert (overall["half"], overall["objects"], overall["missed"], overall["spurious"]) == ("reporting", 2, 1, 1)
    assert np.isclose(overall["mean_best_iou"], 0.7)
    assert "| reporting | m · all | 1 | 2 | 0.700 | 1 | 1 (1.00) | 0.20 |" in separation.markdown(rows)


def test_pcl_lccp_reference_separates_two_boxes_on_a_table(tmp_path):
    import pytest

    from symfilter.plugin import Cloud

    try:  # skips only without PCL: a driver that does not build or run fails the test
        driver = separation.lccp_driver()
    except separation.Unavailable as why:
        pytest.skip(str(why))
    assert driver.is_file()
    grid = np.mgrid[-0.3:0.3:0.003, 0.6:1.2:0.003].reshape(2, -1).T
    table = np.c_[grid[:, 0], np.full(len(grid), 0.2), grid[:, 1]]  # y down: the table at y = 0.2, camera above

    def box(x: float, z: float) -> np.ndarray:  # the top and front face of a 6 cm box standing on the table
        u, v = np.mgrid[-0.03:0.03:0.002, -0.03:0.03:0.002].reshape(2, -1)
        top = np.c_[x + u, np.full(u.size, 0.14), z + v]
        front = np.c_[x + u, 0.17 + v, np.full(u.size, z - 0.03)]
        return np.r_[top, front]

    points = np.r_[table, box(-0.1, 0.9), box(0.12, 0.95)]
    cloud = Cloud(points, viewpoint=np.zeros(3))
    labels = separation.lccp_with("lccp-pcl-tuned", driver)(cloud)
    assert labels.ids.shape == (len(points),) and labels.seconds > 0
    assert (labels.ids[:len(table)] == -1).mean() > 0.99  # the plane is out
    first, second = labels.ids[len(table):len(table) + 1800], labels.ids[len(table) + 1800:]
    assert (first >= 0).mean() > 0.9 and (second >= 0).mean() > 0.9
    assert not set(np.unique(first[first >= 0])) & set(np.unique(second[second >= 0]))  # apart
    behind = separation.lccp_with("lccp-pcl-tuned", driver)(cloud.replace(points=points - (0, 0, 1.0)))
    assert behind.ids.shape == (len(points),)  # points behind the camera: no segment, no crash


def test_a_method_that_fails_on_a_scene_scores_it_as_finding_nothing(shared_data, monkeypatch):
    said = []

    def broken(cloud):
        raise ValueError("no luck")

    monkeypatch.setitem(separation.METHODS, "broken", ("a method that always fails", lambda: broken))
    monkeypatch.setattr(separation, "scenes", lambda all_scenes=separation.scenes(): [s for s in all_scenes if s.name == "test0"])
    results = separation.run(["broken"], ["reporting"], shared_data / "real-scans", report=said.append, timing=False)
    (score,) = results["broken"]
    assert score.missed == len(score.best_iou) == 2 and score.outputs == 0
    assert any("failed: ValueError: no luck" in line for line in said)
