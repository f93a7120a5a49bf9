"""Contact and edge masks from the background-normalised difference image."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from core.tactile import edge_mask  # the simulator's ground truth uses the same rule

__all__ = ["edge_mask", "level_edge_mask", "threshold_contact"]

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def level_edge_mask(height_mm: np.ndarray, contact: np.ndarray, level: float = 0.5,
                    plateau_percentile: float = 90.0) -> np.ndarray:
    """Edge of the region indented at least ``level`` x the press depth: the top-face edge, sub-gel-spread.

    Why not the contact boundary: the gel spreads a step symmetrically, so the contact boundary lies
    outside the true edge by the spread, and on a slanted break it runs down the fracture face all
    the way to the press depth. The half-depth level of a smoothed step lies on the step itself
    (overhang side) and only half the depth down the face (undercut side), so the two sides of one
    break show nearly the same line: on simulated dish fractures the mates' touched edges came
    ~0.05 mm apart (median, true sensor poses) against ~0.47 mm for the contact boundaries. The
    press depth is the ``plateau_percentile`` of the heights inside the contact (the top face).
    """
    contact = np.asarray(contact, dtype=bool)
    h = np.asarray(height_mm, dtype=np.float64)
    if h.shape != contact.shape:
        raise ValueError(f"level_edge_mask: height shape {h.shape} != contact shape {contact.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level_edge_mask: level must be in (0, 1), got {level}")
    vals = h[contact & np.isfinite(h)]
    if vals.size == 0:
        return np.zeros_like(contact)
    depth = float(np.percentile(vals, plateau_percentile))
    if depth <= 0:
        return edge_mask(contact)
    region = contact & (np.nan_to_num(h, nan=-np.inf) >= level * depth)
    region = ndimage.binary_opening(region, structure=_CROSS)
    labels, n = ndimage.label(region)
    if n == 0:
        return np.zeros_like(contact)
    if n > 1:  # ripple or noise islands below the level are not edges: keep the pressed body
        sizes = ndimage.sum(region, labels, index=np.arange(1, n + 1))
        region = labels == 1 + int(np.argmax(sizes))
    return edge_mask(ndimage.binary_fill_holes(region))


def threshold_contact(
    diff: np.ndarray,
    threshold: float | None = None,
    min_area_px: int = 30,
    smooth_px: float = 1.5,
) -> np.ndarray:
    """Contact mask by thresholding |I/B - 1| (the stand-in until the learned U-Net plugs in).

    ``threshold`` None picks max(0.03, median + 6 robust sigmas) of the smoothed magnitude, so
    sensor noise alone stays below it.  Small blobs are dropped and holes filled, because a
    press is one or a few solid regions and a flat-topped indenter leaves an unshaded core.
    """
    mag = np.linalg.norm(np.asarray(diff, dtype=np.float64), axis=-1)
    if smooth_px > 0:
        mag = cv2.GaussianBlur(mag, (0, 0), smooth_px)
    if threshold is None:
        med = float(np.median(mag))
        sigma = 1.4826 * float(np.median(np.abs(mag - med)))
        threshold = max(0.03, med + 6 * sigma)
    mask = mag > threshold
    mask = ndimage.binary_opening(mask, structure=_CROSS)
    labels, n = ndimage.label(mask)
    if n:
        sizes = ndimage.sum(mask, labels, index=np.arange(1, n + 1))
        mask = np.isin(labels, 1 + np.flatnonzero(sizes >= min_area_px))
    return ndimage.binary_fill_holes(mask)
