# SPDX-License-Identifier: BSD-3-Clause
import json

import numpy as np
import pytest

from symfilter.measure import evaluate


def test_hand_computed_two_points():
    gt = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])  # diagonal 5
    pred = np.array([[0.0, 0.0, 0.1], [3.0, 4.0, 1.0], [0.0, 0.0, 0.0]])
    result = evaluate(pred, gt, tau=0.1)  # threshold 0.5
    # pred -> gt: 0.1, 1.0, 0.0; gt -> pred: 0.0, 1.0
    assert result["diagonal"] == pytest.approx(5.0)
    assert result["threshold"] == pytest.approx(0.5)
    assert result["pred_to_gt"] == pytest.approx(1.1 / 3)
    assert result["gt_to_pred"] == pytest.approx(0.5)
    assert result["chamfer_l1"] == pytest.approx((1.1 / 3 + 0.5) / 2)
    assert result["chamfer_l2"] == pytest.approx((0.01 + 1.0) / 3 + 1.0 / 2)
    assert result["chamfer_l1_rel"] == pytest.approx(result["chamfer_l1"] / 5)
    assert result["chamfer_l2_rel"] == pytest.approx(result["chamfer_l2"] / 25)
    assert result["precision"] == pytest.approx(2 / 3)
    assert result["recall"] == pytest.approx(1 / 2)
    assert result["fscore"] == pytest.approx(2 * (2 / 3) * 0.5 / (2 / 3 + 0.5))
    assert result["unseen_recall"] is None and result["n_unseen"] is None


def test_threshold_is_inclusive():
    gt = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    assert evaluate(np.array([[0.0, 0.0, 0.5]]), gt, tau=0.05)["precision"] == 1.0
    assert evaluate(np.array([[0.0, 0.0, 0.5000001]]), gt, tau=0.05)["precision"] == 0.0


def test_unseen_recall_uses_only_hidden_points():
    gt = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    pred = gt[:3]
    mask = np.array([True, True, False, False])
    result = evaluate(pred, gt, tau=0.01, gt_visible_mask=mask)
    assert result["recall"] == 0.75
    assert result["n_unseen"] == 2 and result["unseen_recall"] == 0.5
    assert evaluate(pred, gt, gt_visible_mask=np.ones(4, bool))["unseen_recall"] is None
    with pytest.raises(ValueError, match="shape"):
        evaluate(pred, gt, gt_visible_mask=mask[:3])


def test_identical_clouds_score_perfectly():
    points = np.random.default_rng(0).random((500, 3))
    result = evaluate(points, points)
    assert result["fscore"] == 1.0 and result["chamfer_l1"] == 0.0 and result["chamfer_l2"] == 0.0


def test_far_prediction_scores_zero_f():
    gt = np.random.default_rng(1).random((200, 3))
    result = evaluate(gt + 10.0, gt)
    assert result["precision"] == result["recall"] == result["fscore"] == 0.0


def test_empty_prediction_is_reported():
    gt = np.random.default_rng(2).random((50, 3))
    result = evaluate(np.empty((0, 3)), gt, gt_visible_mask=np.zeros(50, bool))
    assert result["empty_pred"] is True and result["n_pred"] == 0
    assert result["fscore"] == result["precision"] == result["recall"] == result["unseen_recall"] == 0.0
    assert np.isinf(result["chamfer_l1"]) and np.isinf(result["chamfer_l2"]) and np.isinf(result["chamfer_l1_rel"])
    json.dumps(result)


def test_empty_gt_is_an_error():
    with pytest.raises(ValueError, match="gt"):
        evaluate(np.zeros((3, 3)), np.empty((0, 3)))


def test_results_are_plain_and_deterministic():
    rng = np.random.default_rng(3)
    pred, gt = rng.random((2000, 3)), rng.random((3000, 3))
    first = evaluate(pred, gt, workers=1)
    assert first == evaluate(pred, gt, workers=2)
    json.loads(json.dumps(first))
    assert all(isinstance(v, (bool, int, float, type(None))) for v in first.values())
