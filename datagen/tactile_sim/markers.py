"""Optional printed marker dots on the gel, displaced by shear and by indentation.

Dots sit on a regular grid.  Two displacement sources: a rigid in-plane shear of the touched
region (the object drags the gel it holds) and the lateral bulge of a nearly incompressible
elastomer, which pushes material away from an indentation, i.e. along -grad(H) of a smoothed
height map, scaled by a length of the order of the gel thickness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from datagen.tactile_sim.sensor import SensorSpec


@dataclass(frozen=True)
class MarkerSpec:
    spacing_mm: float = 1.8
    radius_mm: float = 0.22
    darkness: float = 0.75  # fraction of light a dot blocks at its centre
    bulge_mm: float = 0.6  # lateral displacement per unit slope of the smoothed indentation
    bulge_sigma_mm: float = 0.8


def marker_grid_mm(sensor: SensorSpec, spec: MarkerSpec, rng: np.random.Generator) -> np.ndarray:
    """Undeformed dot centres (N, 2) = (x, y) mm, grid phase drawn at random per sensor."""
    half_w = sensor.width_px * sensor.mm_per_px / 2
    half_h = sensor.height_px * sensor.mm_per_px / 2
    phase = rng.uniform(0, spec.spacing_mm, 2)
    xs = np.arange(-half_w + phase[0], half_w, spec.spacing_mm)
    ys = np.arange(-half_h + phase[1], half_h, spec.spacing_mm)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def displaced_markers(
    centres_mm: np.ndarray,
    height_mm: np.ndarray,
    contact: np.ndarray,
    shear_mm: np.ndarray,
    sensor: SensorSpec,
    spec: MarkerSpec,
) -> np.ndarray:
    """Dot centres after the press: shear inside the (softened) contact plus the incompressible bulge."""
    s = sensor.mm_per_px
    smooth_h = gaussian_filter(height_mm, spec.bulge_sigma_mm / s, mode="nearest")
    gy, gx = np.gradient(smooth_h, s)
    hold = gaussian_filter(contact.astype(np.float64), spec.bulge_sigma_mm / s, mode="nearest")
    col = np.clip(
        np.round(centres_mm[:, 0] / s + (sensor.width_px - 1) / 2).astype(int), 0, sensor.width_px - 1
    )
    row = np.clip(
        np.round(centres_mm[:, 1] / s + (sensor.height_px - 1) / 2).astype(int), 0, sensor.height_px - 1
    )
    disp = -spec.bulge_mm * np.stack([gx[row, col], gy[row, col]], axis=1)
    disp += hold[row, col, None] * np.asarray(shear_mm)[None, :]
    return centres_mm + disp


def marker_attenuation(centres_mm: np.ndarray, sensor: SensorSpec, spec: MarkerSpec) -> np.ndarray:
    """(H, W) multiplicative transmission: 1 between dots, 1 - darkness at a dot's centre."""
    s = sensor.mm_per_px
    h, w = sensor.shape
    atten = np.ones((h, w))
    r_px = spec.radius_mm / s
    half = int(np.ceil(3 * r_px))
    off = np.arange(-half, half + 1)
    for cx, cy in centres_mm:
        c = cx / s + (w - 1) / 2
        r = cy / s + (h - 1) / 2
        c0, r0 = int(round(c)), int(round(r))
        cols, rows = c0 + off, r0 + off
        okc, okr = (cols >= 0) & (cols < w), (rows >= 0) & (rows < h)
        if not okc.any() or not okr.any():
            continue
        cc, rr = np.meshgrid(cols[okc], rows[okr])
        # A soft-edged disc: printed dots are blurred by the gel and the lens.
        d = np.hypot(cc - c, rr - r) / r_px
        dot = spec.darkness / (1 + np.exp((d - 1.0) * 6.0))
        atten[rr, cc] *= 1 - dot
    return atten
