"""Evaluation metrics (numpy only): mask IoU and corner-distance error of interaction points."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from training.postprocess import longest_chord


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> float:
    """IoU of two boolean masks; two empty masks score 1 (nothing to find, nothing found)."""
    p, g = np.asarray(pred).astype(bool), np.asarray(gt).astype(bool)
    if p.shape != g.shape:
        raise ValueError(f"mask_iou: shapes differ {p.shape} vs {g.shape}")
    union = np.logical_or(p, g).sum()
    return 1.0 if union == 0 else float(np.logical_and(p, g).sum() / union)


def endpoint_error(pred_pts: np.ndarray, gt_pts: np.ndarray) -> float:
    """Mean px distance between two endpoint pairs, taking the better of the two pairings."""
    p, g = np.asarray(pred_pts, float), np.asarray(gt_pts, float)
    direct = np.linalg.norm(p - g, axis=1).mean()
    swapped = np.linalg.norm(p[::-1] - g, axis=1).mean()
    return float(min(direct, swapped))


@dataclass
class CornerMatch:
    errors: list[float]  # per matched fragment, px
    missed: int  # ground-truth fragments without a prediction
    spurious: int  # predictions without a ground-truth fragment


def corner_errors(
    pred_masks: list[np.ndarray], gt_masks: list[np.ndarray], min_iou: float = 0.1
) -> CornerMatch:
    """Match predicted to ground-truth fragments (Hungarian on mask IoU), then endpoint errors.

    Pairs below ``min_iou`` are not considered matches, so a wrong fragment does not contribute a huge
    distance; it counts as missed + spurious instead.
    """
    if not pred_masks or not gt_masks:
        return CornerMatch([], len(gt_masks), len(pred_masks))
    iou = np.array([[mask_iou(p, g) for g in gt_masks] for p in pred_masks])
    rows, cols = linear_sum_assignment(-iou)
    errs: list[float] = []
    for r, c in zip(rows, cols, strict=True):
        if iou[r, c] < min_iou:
            continue
        errs.append(endpoint_error(_chord(pred_masks[r]), _chord(gt_masks[c])))
    return CornerMatch(errs, len(gt_masks) - len(errs), len(pred_masks) - len(errs))


def _chord(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return longest_chord(np.stack((xs, ys), axis=1))
