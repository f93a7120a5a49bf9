"""GelSight Mini sensor geometry (processed output resolution)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MINI_WIDTH_PX = 320
MINI_HEIGHT_PX = 240
MINI_MM_PER_PX = 0.0634  # processed 320x240 frame over the Mini's ~20 x 15 mm sensing area


@dataclass(frozen=True)
class SensorSpec:
    """Image size (W x H) and scale.

    Pixel (row i, col j) centres sit at ((i - (H-1)/2), (j - (W-1)/2)) * scale mm from the centre.
    """

    width_px: int = MINI_WIDTH_PX
    height_px: int = MINI_HEIGHT_PX
    mm_per_px: float = MINI_MM_PER_PX

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height_px, self.width_px)

    def pixel_grid_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) in mm of every pixel centre, x along columns and y along rows, origin at the centre."""
        x = (np.arange(self.width_px) - (self.width_px - 1) / 2.0) * self.mm_per_px
        y = (np.arange(self.height_px) - (self.height_px - 1) / 2.0) * self.mm_per_px
        return np.meshgrid(x, y)


MINI = SensorSpec()
