"""A fragment the segmenter found: what the runtime's steps and the planners pass around."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Detection:
    id: str
    mask: np.ndarray  # (H, W) bool, full image
    points_px: np.ndarray  # (2, 2) interaction points x/y
    centroid_px: tuple[float, float]
    area: int
