"""Cheap rotation/mirror-invariant shape descriptors for the retrieval prefilter.

Stored in indexed database columns so that a query touches only fragments of similar size and
moment signature before the expensive rotation sweep.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from reassembly.geometry import mask_to_contour


@dataclass(frozen=True)
class ShapeDescriptor:
    area_mm2: float
    perimeter_mm: float
    hu: tuple[float, ...]  # 7 log-scaled Hu moments, hu[6] sign dropped so mirrors agree

    def distance(self, other: ShapeDescriptor) -> float:
        """Relative-area plus Hu (first three) distance; only used to rank prefiltered candidates."""
        da = abs(np.log(self.area_mm2 / other.area_mm2))
        dh = float(np.sum(np.abs(np.subtract(self.hu[:3], other.hu[:3]))))
        return float(da + dh)


def log_hu(hu: np.ndarray) -> tuple[float, ...]:
    # Hu moments span many decades; -sign*log10|h| makes them comparable. The 7th changes sign
    # under reflection, and a fragment may lie flipped, so its sign is discarded.
    h = np.asarray(hu, dtype=float).ravel()
    out = -np.sign(h) * np.log10(np.maximum(np.abs(h), 1e-30))
    out[6] = -np.log10(max(abs(h[6]), 1e-30))
    return tuple(float(x) for x in out)


def contour_descriptor(contour_mm: np.ndarray) -> ShapeDescriptor:
    """Descriptor of a closed polygon in mm (polygon moments via Green's theorem)."""
    raw = np.asarray(contour_mm, dtype=float)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(f"contour_descriptor: contour_mm must be (N, 2), got shape {raw.shape}")
    if not np.isfinite(raw).all():  # NaN moments would otherwise read as "zero area"
        raise ValueError("contour_descriptor: contour_mm holds NaN or infinite coordinates")
    pts = raw.astype(np.float32).reshape(-1, 1, 2)
    m = cv2.moments(pts)
    area = abs(m["m00"])
    if area <= 0:
        raise ValueError("contour_descriptor: contour has zero area")
    return ShapeDescriptor(area_mm2=float(area), perimeter_mm=float(cv2.arcLength(pts, True)),
                           hu=log_hu(cv2.HuMoments(m)))


def mask_descriptor(mask: np.ndarray, mm_per_px: float) -> ShapeDescriptor:
    return contour_descriptor(mask_to_contour(mask) * mm_per_px)
