"""The sim scene's K follows the rig's pixel convention (pixel (i, j) centred at (i, j)).

The generator writes Blender's K (principal point at W/2 with the origin at the image corner); a mask
rendered with it marks pixel (i, j) when the point at continuous (i + 0.5, j + 0.5) is covered. The
rig turns mask pixel indices into table points with ``pixel_to_table``.
"""
from __future__ import annotations

import numpy as np

from datagen.camera import intrinsics
from hardware.sim.scene import pixel_centre_K
from hardware.table import pixel_to_table


def _camera() -> tuple[np.ndarray, np.ndarray]:
    K = intrinsics(30.0, 36.0, 640, 480)  # Blender's convention, as the generator writes it
    cam_in_base = np.eye(4)
    cam_in_base[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    cam_in_base[:3, 3] = [0.02, -0.45, 0.37]
    return K, cam_in_base


def test_mask_pixels_land_where_the_render_saw_them() -> None:
    K, cam = _camera()
    rng = np.random.default_rng(0)
    # Points on the table; the renderer's pixel index is floor of the continuous image coordinate.
    pts = np.column_stack([rng.uniform(-0.05, 0.09, 50), rng.uniform(-0.5, -0.4, 50), np.zeros(50)])
    c = (np.linalg.inv(cam) @ np.column_stack([pts, np.ones(50)]).T)[:3]
    uv = (K @ (c / c[2]))[:2].T
    idx = np.floor(uv)
    mm_px = 1000.0 * 0.37 / K[0, 0]
    fixed = np.array([pixel_to_table(p, pixel_centre_K(K), cam)[:2] for p in idx]) * 1000.0
    raw = np.array([pixel_to_table(p, K, cam)[:2] for p in idx]) * 1000.0
    # Each pixel index stands for its pixel's centre: within half a pixel of the point, unbiased.
    err = fixed - pts[:, :2] * 1000.0
    assert np.abs(err).max() <= 0.5 * mm_px * 1.01
    assert np.linalg.norm(err.mean(axis=0)) < 0.15 * mm_px
    # Negative control: the dataset's K as written is biased by half a pixel in both axes.
    bias = (raw - pts[:, :2] * 1000.0).mean(axis=0)
    assert np.linalg.norm(bias) > 0.5 * mm_px
