"""Sensor -> finger calibration of a GelSight Mini from presses on a pin at known positions.

Press a thin pin (or ball) whose position in the finger frame is known for each press (from the
robot pose and a pin fixed in the base frame); the contact centroid in the tactile image, in mm
from the image centre, is the same point in the sensor frame (z = 0 on the gel).  A rigid
Kabsch fit of the two point sets gives sensor_to_finger; its RMS residual is the check.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hardware.transforms import make_pose


def contact_centroid_px(frame: np.ndarray, reference: np.ndarray, threshold: float = 12.0) -> tuple[float, float]:
    """(col, row) centroid of the pixels that differ from the reference by more than ``threshold`` DN."""
    diff = np.abs(frame.astype(np.float64) - reference.astype(np.float64)).max(axis=-1)
    mask = diff > threshold
    if mask.sum() < 5:
        raise ValueError("contact_centroid_px: no contact in the frame (difference below threshold)")
    rows, cols = np.nonzero(mask)
    w = diff[mask]
    return float((cols * w).sum() / w.sum()), float((rows * w).sum() / w.sum())


def px_to_sensor_m(col: float, row: float, mm_per_px: float, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """Image pixel -> sensor-frame point (m) on the gel plane, with datagen.tactile_sim's pixel convention."""
    w, h = size
    return np.array([(col - (w - 1) / 2.0) * mm_per_px, (row - (h - 1) / 2.0) * mm_per_px, 0.0]) * 1e-3


def kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rigid T with T @ src ~= dst (both (N, 3), N >= 3 not collinear)."""
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    cs, cd = src.mean(0), dst.mean(0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return make_pose(R, cd - R @ cs)


def calibrate_sensor_to_finger(pin_in_finger: Sequence[np.ndarray], contacts_px: Sequence[tuple[float, float]],
                               mm_per_px: float, size: tuple[int, int] = (320, 240)) -> tuple[np.ndarray, float]:
    """(sensor_to_finger 4x4, RMS residual mm) from >= 3 non-collinear presses."""
    if len(pin_in_finger) != len(contacts_px) or len(pin_in_finger) < 3:
        raise ValueError(f"calibrate_sensor_to_finger: need >= 3 paired presses, got {len(pin_in_finger)} pins "
                         f"and {len(contacts_px)} contacts")
    sensor = np.array([px_to_sensor_m(c, r, mm_per_px, size) for c, r in contacts_px])
    finger = np.asarray(pin_in_finger, dtype=np.float64).reshape(-1, 3)
    if np.linalg.matrix_rank(sensor - sensor.mean(0), tol=1e-6) < 2:
        raise ValueError("calibrate_sensor_to_finger: contacts are collinear; press at >= 3 spread-out spots")
    T = kabsch(sensor, finger)
    res = (sensor @ T[:3, :3].T + T[:3, 3]) - finger
    return T, float(np.sqrt((res ** 2).sum(1).mean()) * 1000.0)
