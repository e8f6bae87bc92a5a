# SPDX-License-Identifier: BSD-3-Clause
"""Completion metrics: Chamfer distances, precision/recall/F-score at a threshold, unseen recall."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: largest GT bbox diagonal scored: 2 * sqrt(3) * 1e9, the diagonal of the coordinate range that
#: ``symfilter.plugin.io`` reads (beyond it squared distances overflow and every point is "near")
MAX_DIAGONAL = 2 * 3**0.5 * 1e9


def nearest_distances(source: np.ndarray, target: np.ndarray, workers: int = 1) -> np.ndarray:
    """Distance (n,) from each of ``source`` (n, 3) to its nearest point of ``target`` (m, 3)."""
    if len(source) == 0:
        return np.zeros(0)
    if len(target) == 0:
        return np.full(len(source), np.inf)
    return cKDTree(target).query(source, k=1, workers=workers)[0]


def surface_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact distance (n,) from each of ``points`` (n, 3) to a triangle mesh (open3d ray-casting scene)."""
    import open3d as o3d

    if len(points) == 0:
        return np.zeros(0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy().astype(np.float64)


def evaluate(pred: np.ndarray, gt: np.ndarray, *, tau: float = 0.01,
             gt_visible_mask: np.ndarray | None = None, workers: int = 1,
             gt_mesh: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Compare a completed cloud with ground-truth surface samples.

    Parameters
    ----------
    pred : (n, 3) float
        The completed (predicted) points; may be empty.
    gt : (m, 3) float
        Ground-truth points sampled on the true surface (e.g. ``sample_surface``); not empty,
        finite, with a bbox diagonal in (0, ``MAX_DIAGONAL``] (ValueError otherwise).
    tau : float
        F-score threshold as a fraction of the GT bbox diagonal.
    gt_visible_mask : (m,) bool or None
        True where the GT point was visible from the scanning camera (``visible_mask``);
        enables ``unseen_recall``.
    workers : int
        cKDTree query threads. Nearest-neighbour *distances* do not depend on it.
    gt_mesh : ((v, 3) float, (f, 3) int) or None
        The true surface that ``gt`` was sampled from. When given, pred->GT distances are exact
        point-to-surface distances, so precision does not depend on how densely ``gt`` samples
        the surface (16k samples on a box are about 1 % of its diagonal apart).

    Returns
    -------
    dict
        JSON-ready floats and ints. Lengths come twice: in model units (metres for Kinect data)
        and, with the suffix ``_rel``, divided by the GT bbox diagonal ``diagonal`` (``chamfer_l2``
        is a squared length, so ``chamfer_l2_rel`` is divided by ``diagonal**2``).

        * ``n_pred``, ``n_gt``, ``diagonal``, ``tau``, ``threshold`` (= tau * diagonal)
        * ``pred_to_gt``, ``gt_to_pred``: mean nearest-neighbour distances (accuracy, completeness)
        * ``chamfer_l1`` = (pred_to_gt + gt_to_pred) / 2
        * ``chamfer_l2`` = mean(d_pred->gt^2) + mean(d_gt->pred^2)
        * ``precision``: fraction of pred within ``threshold`` of GT (distance <= threshold)
        * ``recall``: fraction of GT within ``threshold`` of pred
        * ``fscore`` = 2 P R / (P + R), 0 when both are 0
        * ``n_unseen``, ``unseen_recall``: recall over GT points not visible; None without a
          mask or when every GT point is visible
        * ``empty_pred``: True when pred has no points; then precision = recall = fscore = 0
          and the distances are ``inf``

    Notes
    -----
    Chamfer-L1 and -L2 follow PoinTr (Yu et al., ICCV 2021; ``extensions/chamfer_dist``):
    ``ChamferDistanceL1`` = (mean sqrt d1 + mean sqrt d2) / 2 and ``ChamferDistanceL2`` =
    mean d1 + mean d2 with d the squared nearest-neighbour distances (PoinTr's tables print them
    x1000 on normalised shapes). The F-score is that of Tatarchenko et al., "What Do Single-view 3D
    Reconstruction Networks Learn?", CVPR 2019.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.measure.metrics import evaluate
    >>> gt = np.array([[0.0, 0, 0], [3.0, 4, 0]])
    >>> result = evaluate(np.array([[0.0, 0, 0]]), gt, tau=0.1)
    >>> result["chamfer_l1"], result["chamfer_l2"], result["precision"], result["recall"]
    (1.25, 12.5, 1.0, 0.5)
    """
    pred = np.asarray(pred, dtype=np.float64).reshape(-1, 3)
    gt = np.asarray(gt, dtype=np.float64).reshape(-1, 3)
    if len(gt) == 0:
        raise ValueError("gt must have at least one point")
    if not tau > 0:
        raise ValueError(f"'tau' must be > 0: {tau}")
    mask = None
    if gt_visible_mask is not None:
        mask = np.asarray(gt_visible_mask, dtype=bool)
        if mask.shape != (len(gt),):
            raise ValueError(f"gt_visible_mask must have shape ({len(gt)},), got {mask.shape}")

    if not (np.isfinite(gt).all() and np.isfinite(pred).all()):
        raise ValueError("pred and gt must be finite (no NaN or infinite coordinates)")
    with np.errstate(over="ignore"):
        diagonal = float(np.linalg.norm(gt.max(axis=0) - gt.min(axis=0)))
    if not np.isfinite(diagonal) or diagonal > MAX_DIAGONAL:
        raise ValueError(f"the GT bbox diagonal {diagonal:.3g} is beyond {MAX_DIAGONAL:g} model units")
    if not diagonal > 0:
        raise ValueError(f"the GT has no extent (all {len(gt)} points coincide, bbox diagonal 0): "
                         "tau is a fraction of that diagonal")
    threshold = tau * diagonal
    result: dict = {"n_pred": len(pred), "n_gt": len(gt), "diagonal": diagonal, "tau": float(tau),
                    "threshold": threshold, "empty_pred": len(pred) == 0}
    unseen = None if mask is None else ~mask
    result["n_unseen"] = None if unseen is None else int(unseen.sum())

    if len(pred) == 0:
        inf = float("inf")
        result.update(pred_to_gt=inf, gt_to_pred=inf, chamfer_l1=inf, chamfer_l2=inf, precision=0.0,
                      recall=0.0, fscore=0.0,
                      unseen_recall=0.0 if unseen is not None and unseen.any() else None)
    else:
        d_pred = (nearest_distances(pred, gt, workers) if gt_mesh is None
                  else np.minimum(surface_distances(pred, *gt_mesh), nearest_distances(pred, gt, workers)))
        d_gt = nearest_distances(gt, pred, workers)
        precision = float(np.mean(d_pred <= threshold))
        recall = float(np.mean(d_gt <= threshold))
        result.update(
            pred_to_gt=float(d_pred.mean()),
            gt_to_pred=float(d_gt.mean()),
            chamfer_l1=float((d_pred.mean() + d_gt.mean()) / 2),
            chamfer_l2=float(np.mean(d_pred**2) + np.mean(d_gt**2)),
            precision=precision,
            recall=recall,
            fscore=2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0,
            unseen_recall=float(np.mean(d_gt[unseen] <= threshold)) if unseen is not None and unseen.any()
            else None,
        )
    for key in ("pred_to_gt", "gt_to_pred", "chamfer_l1"):
        result[f"{key}_rel"] = result[key] / diagonal
    result["chamfer_l2_rel"] = result["chamfer_l2"] / diagonal**2
    return result
