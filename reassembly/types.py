"""Data types shared by the tactile reconstruction and the contour / matching algorithms.

They are plain dataclasses of numpy arrays so that the rig, the benchmarks and the database
can pass them around without importing torch.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MATERIALS: tuple[str, ...] = ("glass", "acrylic", "colored_crystal", "colorless_crystal", "plastic")
"""The five material classes, in the order used for COCO category ids (1..5) and classifier logits."""


@dataclass
class TactileProfile:
    """One reconstructed GelSight frame of a fragment edge.

    All maps share the sensor's processed resolution (H, W), e.g. 240 x 320.
    ``gradient`` is (H, W, 2) holding (dH/dx, dH/dy) in mm per mm, x along columns, y along rows.
    ``height_mm`` is the gel indentation height in millimetres (positive into the gel).
    ``mm_per_px`` converts pixel distances to millimetres.
    ``pose`` optionally places the sensor frame in the fragment's 2D frame: a 3x3 homogeneous
    transform from sensor pixels to fragment millimetres (None when unknown).
    """

    contact_mask: np.ndarray
    edge_mask: np.ndarray
    gradient: np.ndarray
    height_mm: np.ndarray
    mm_per_px: float
    pose: np.ndarray | None = None
    rgb: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.contact_mask.shape
        if self.contact_mask.ndim != 2:
            raise ValueError(f"TactileProfile.contact_mask: expected (H, W), got {self.contact_mask.shape}")
        for name in ("edge_mask", "height_mm"):
            if getattr(self, name).shape != shape:
                raise ValueError(f"TactileProfile.{name}: shape {getattr(self, name).shape} != {shape}")
        if self.gradient.shape != (*shape, 2):
            raise ValueError(f"TactileProfile.gradient: shape {self.gradient.shape} != {(*shape, 2)}")
        if not self.mm_per_px > 0:
            raise ValueError(f"TactileProfile.mm_per_px: must be > 0, got {self.mm_per_px}")
