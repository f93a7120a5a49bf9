"""Fit the simulator's optics to real GelSight Mini ball presses and measure what is left.

The simulated press is the annotated geometry: a ball of radius R whose contact circle is the annotated
one (penetration sqrt(R^2 - r^2) - sqrt(R^2 - a^2)), smoothed by the gel kernel (``gel_height``).  The
optics are compared in the background-normalised space D = I/B - 1 that the reconstruction sees, where
the per-pixel LED fall-off of ``LambertianOptics`` cancels; with uniform fall-off fields its model is

    D_c = sum_k X[c, k] L_k (a_k + max(0, s_k . n)) / sum_k X[c, k] L_k (a_k + s_k,z) - 1

with LED directions s_k (azimuth, elevation), ambient a_k, intensities L_k (L_0 = 1) and crosstalk X
(unit diagonal).  ``fit_lambertian`` fits those 17 numbers and the gel kernel width by least squares on
calibration presses; ``channel_residual`` reports the per-channel RMS of D_sim - D_real.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from datagen.tactile_sim.gel import gel_height, height_gradient


def ball_press_gradient(shape: tuple[int, int], circle_px: tuple[float, float, float], ball_radius_mm: float,
                        mm_per_px: float, gel_sigma_mm: float) -> np.ndarray:
    """Gel gradient (H, W, 2) of a ball pressed until its contact circle is ``circle_px`` (cx, cy, a)."""
    h, w = shape
    cx, cy, a = circle_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) * mm_per_px**2
    a_mm = min(a * mm_per_px, 0.999 * ball_radius_mm)
    pen = np.clip(np.sqrt(np.maximum(ball_radius_mm**2 - r2, 0.0)) - np.sqrt(ball_radius_mm**2 - a_mm**2), 0, None)
    return height_gradient(gel_height(pen, mm_per_px, gel_sigma_mm), mm_per_px)


@dataclass
class RatioLambertian:
    """The 17 optical numbers of the ratio-space Lambertian model (see the module docstring)."""

    azimuth_deg: np.ndarray
    elevation_deg: np.ndarray
    ambient: np.ndarray
    intensity: np.ndarray  # L_0 = 1
    crosstalk: np.ndarray  # (3, 3), unit diagonal

    @classmethod
    def from_vector(cls, p: np.ndarray) -> RatioLambertian:
        x = np.eye(3)
        x[~np.eye(3, dtype=bool)] = p[11:17]
        return cls(p[0:3], p[3:6], p[6:9], np.concatenate([[1.0], p[9:11]]), x)

    @staticmethod
    def nominal_vector() -> np.ndarray:
        return np.array([0, 120, 240, 40, 40, 40, 0.35, 0.35, 0.35, 0.8, 1.0] + [0.05] * 6, dtype=np.float64)

    def ratio(self, gradient: np.ndarray) -> np.ndarray:
        az, el = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        s = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        g = np.asarray(gradient, dtype=np.float64)
        n = np.concatenate([-g, np.ones(g.shape[:-1] + (1,))], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        shade = np.maximum(n @ s.T, 0.0) + self.ambient  # (..., k)
        weights = self.crosstalk * self.intensity[None, :]  # (c, k)
        flat = weights @ (self.ambient + s[:, 2])
        return shade @ weights.T / flat - 1.0


def _pixels(diff: np.ndarray, circle: tuple[float, float, float], extent: float = 2.5) -> np.ndarray:
    h, w = diff.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    return np.hypot(xx - circle[0], yy - circle[1]) <= extent * circle[2]


def fit_lambertian(diffs: list[np.ndarray], circles: list[tuple[float, float, float]], ball_radius_mm: float,
                   mm_per_px: float, sigmas_mm: tuple[float, ...] = (0.12, 0.25, 0.4, 0.6),
                   stride: int = 3) -> tuple[RatioLambertian, float, float]:
    """Best (optics, gel sigma, RMS residual) on the presses, within 2.5 contact radii of each.

    Every ``stride``-th pixel (in x and y) is used: neighbours carry nearly the same information and the
    fit is 17 parameters, so this keeps it to tens of seconds.
    """
    best = None
    rois = []
    for d, c in zip(diffs, circles, strict=True):
        m = _pixels(d, c)
        keep = np.zeros_like(m)
        keep[::stride, ::stride] = True
        rois.append(m & keep)
    real = np.concatenate([d[m] for d, m in zip(diffs, rois, strict=True)])
    lo = np.array([-400] * 3 + [5] * 3 + [0] * 3 + [0.05] * 2 + [-0.5] * 6, dtype=np.float64)
    hi = np.array([400] * 3 + [89] * 3 + [3] * 3 + [5] * 2 + [1.5] * 6, dtype=np.float64)
    for sigma in sigmas_mm:
        grads = np.concatenate([ball_press_gradient(d.shape[:2], c, ball_radius_mm, mm_per_px, sigma)[m]
                                for d, c, m in zip(diffs, circles, rois, strict=True)])

        def resid(p: np.ndarray, grads: np.ndarray = grads) -> np.ndarray:
            return (RatioLambertian.from_vector(p).ratio(grads) - real).ravel()

        res = least_squares(resid, RatioLambertian.nominal_vector(), bounds=(lo, hi), max_nfev=200)
        rms = float(np.sqrt(np.mean(res.fun**2)))
        if best is None or rms < best[2]:
            best = (RatioLambertian.from_vector(res.x), sigma, rms)
    return best


def channel_residual(render_ratio, diffs: list[np.ndarray], circles: list[tuple[float, float, float]],
                     backgrounds_dn: np.ndarray | None = None) -> dict[str, list[float]]:
    """Per-channel RMS of D_sim - D_real within 2.5 contact radii (and in DN when a background is given).

    ``render_ratio(i)`` returns the simulated D (H, W, 3) for press ``i``.
    """
    err, err_dn = [], []
    for i, (d, c) in enumerate(zip(diffs, circles, strict=True)):
        m = _pixels(d, c)
        e = render_ratio(i)[m] - d[m]
        err.append(e)
        if backgrounds_dn is not None:
            err_dn.append(e * backgrounds_dn[m])
    e = np.concatenate(err)
    out = {"rms_ratio_rgb": [round(float(v), 4) for v in np.sqrt(np.mean(e**2, axis=0))]}
    if err_dn:
        out["rms_dn_rgb"] = [round(float(v), 2) for v in np.sqrt(np.mean(np.concatenate(err_dn) ** 2, axis=0))]
    return out
