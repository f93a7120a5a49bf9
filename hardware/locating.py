"""The locating grasp: one more grasp across each piece, before its sampling grasp, to find where it lies.

The stored-data planner places every piece, the anchor included, through the pose it finds for it on the
table: the camera outline fitted onto the piece's record, then moved onto the sampling grasp's two touches
(``hardware.touch_alignment``). With the 0.75 mm mask-noise model that pose is off by 0.35 mm (median
centroid) and 0.3 deg, and the two touches of one grasp fix only the direction across its pads: on the demo
seeds 38 of 159 noisy placements were matched within 1 mm / 2 deg in the record frame and then missed on
the table (session 15, docs/hardware.md). A second grasp closing at another angle (90 deg first) touches
two other stretches of the outline, so together they fix both directions and the rotation.

It runs before the sampling grasp so that the piece ends where the sampling grasp centred it, which is
where the plan picks it. Its TCP is put at the middle of the outline's extent under the pads, so its own
centring moves the piece by the camera's error only (a fraction of a mm, along its closing axis).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hardware.table import PAD_HALF_WIDTH_MM, grasp_line, sampling_pose

LOCATE_ANGLES_DEG = (90.0, 60.0, 120.0, 45.0, 135.0)  # from the sampling grasp's closing axis, best first


def plan_locating_grasp(contour_mm: np.ndarray, sampling: np.ndarray, stroke_mm: float,
                        angles_deg: Sequence[float] = LOCATE_ANGLES_DEG, fill: float = 0.9,
                        pad_half_mm: float = PAD_HALF_WIDTH_MM) -> tuple[np.ndarray, float, float] | None:
    """(TCP pose, width m, angle deg) of a grasp across ``contour_mm`` (table mm, closed) closing at one of
    ``angles_deg`` from the ``sampling`` pose's closing axis, through the outline's centroid, at the same
    height; the first angle whose extent under the pads fits ``fill`` of the stroke. None when none fits."""
    c = np.asarray(contour_mm, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 8 or not np.isfinite(c).all():
        raise ValueError(f"plan_locating_grasp.contour_mm: expected a finite (N >= 8, 2) outline, got shape {c.shape}")
    if not (np.isfinite(stroke_mm) and stroke_mm > 0):
        raise ValueError(f"plan_locating_grasp.stroke_mm: must be > 0, got {stroke_mm!r}")
    _, d1 = grasp_line(sampling)
    centre = c.mean(axis=0)
    rel = c - centre
    z = float(np.asarray(sampling)[2, 3])
    for ang in angles_deg:
        a = np.radians(ang)
        d = np.array([np.cos(a) * d1[0] - np.sin(a) * d1[1], np.sin(a) * d1[0] + np.cos(a) * d1[1]])
        along, lateral = rel @ d, rel @ np.array([-d[1], d[0]])
        near = np.abs(lateral) < pad_half_mm
        if near.sum() < 2:
            continue
        lo, hi = float(along[near].min()), float(along[near].max())
        if hi - lo > fill * stroke_mm or hi - lo <= 0:
            continue
        p1, p2 = (centre + lo * d) / 1000.0, (centre + hi * d) / 1000.0
        pose = sampling_pose(np.array([p1[0], p1[1], 0.0]), np.array([p2[0], p2[1], 0.0]), z)
        return pose, (hi - lo) / 1000.0, float(ang)
    return None
