"""Display transform of the linear Cycles output, and exposure chosen for a target mean brightness.

Doing this in numpy instead of Blender's view transform lets the paper's "average scene brightness"
be met exactly, from the final frame, without a second render.
"""
from __future__ import annotations

import numpy as np


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB transfer function on values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def to_display(linear_rgb: np.ndarray, exposure_stops: float = 0.0) -> np.ndarray:
    """Linear scene RGB -> 8-bit sRGB, like a camera that clips highlights."""
    encoded = srgb_encode(linear_rgb[..., :3] * (2.0 ** exposure_stops))
    return np.clip(np.rint(encoded * 255.0), 0, 255).astype(np.uint8)


def exposure_for_mean(linear_rgb: np.ndarray, target: float, lo: float = -8.0, hi: float = 8.0,
                      iterations: int = 30) -> float:
    """Exposure (stops) whose displayed image has mean brightness ``target`` in [0, 1].

    The mean display value grows monotonically with exposure, so bisection finds it; a subsample
    of pixels keeps this at a few milliseconds for 640x480.
    """
    if not 0.0 < target < 1.0:
        raise ValueError(f"brightness target: must be in (0, 1), got {target}")
    flat = linear_rgb[..., :3].reshape(-1, 3)
    sample = flat[:: max(1, len(flat) // 20000)]
    if float(sample.max(initial=0.0)) <= 0.0:
        return 0.0  # a black frame stays black whatever the exposure
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if float(srgb_encode(sample * 2.0**mid).mean()) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
