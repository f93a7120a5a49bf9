"""Gel deformation from object penetration, and the ground-truth maps derived from it.

The elastomer cannot follow an arbitrarily sharp object: its reflective skin has a bending
length of the order of the coating plus a fraction of the gel thickness (Mini gel ~ 2-3 mm
thick, skin tens of micrometres), so the visible surface is the penetration map low-pass
filtered at ~0.1-0.2 mm.  A Gaussian is the simplest kernel with that width; it also spreads a
small skirt outside the touched area, as real frames show.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

DEFAULT_GEL_SIGMA_MM = 0.12
CONTACT_THRESHOLD_MM = 0.01  # below ~10 um the Mini's shading change is lost in sensor noise


def gel_height(
    penetration_mm: np.ndarray, mm_per_px: float, sigma_mm: float = DEFAULT_GEL_SIGMA_MM
) -> np.ndarray:
    """Visible gel indentation (mm, positive into the gel): penetration smoothed by the elastic kernel."""
    pen = np.asarray(penetration_mm, dtype=np.float64)
    if sigma_mm <= 0:
        return pen.copy()
    # 'nearest' so an object leaving the frame does not fade towards the border.
    return gaussian_filter(pen, sigma=sigma_mm / mm_per_px, mode="nearest")


def height_gradient(height_mm: np.ndarray, mm_per_px: float) -> np.ndarray:
    """(H, W, 2) = (dH/dx, dH/dy) in mm/mm by central differences (x = columns, y = rows)."""
    gy, gx = np.gradient(height_mm, mm_per_px)
    return np.stack([gx, gy], axis=-1)


def contact_mask(height_mm: np.ndarray, threshold_mm: float = CONTACT_THRESHOLD_MM) -> np.ndarray:
    """Ground-truth contact region: where the gel is visibly indented."""
    return np.asarray(height_mm) > threshold_mm


def normals_from_gradient(gradient: np.ndarray) -> np.ndarray:
    """Unit gel normals n ~ (-dH/dx, -dH/dy, 1), the convention shared with reassembly.tactile."""
    n = np.concatenate([-gradient, np.ones(gradient.shape[:2] + (1,))], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)
