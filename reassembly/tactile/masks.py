"""Contact and edge masks from the background-normalised difference image."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def edge_mask(contact: np.ndarray) -> np.ndarray:
    """Contact pixels with a 4-neighbour outside the contact: the one-pixel contact boundary."""
    contact = np.asarray(contact, dtype=bool)
    # border_value=0: contact touching the frame edge counts as boundary there too.
    return contact & ~ndimage.binary_erosion(contact, structure=_CROSS, border_value=0)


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
