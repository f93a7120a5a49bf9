"""Simulated ball presses that look like a real sensor: training frames for the contact U-Net.

Each press is a ball of random radius pushed into the gel until its contact circle has a random radius
(the annotated geometry of ``fit_real.ball_press_gradient``), smoothed by a random gel kernel and shaded
by one of the given *ratio renderers* (gradient (H, W, 2) -> D = I/B - 1, e.g. the Lambertian model
fitted to real presses, ``RatioLambertian.ratio``, or the measured Taxim tables).  The frame is
``B (1 + D)`` on a no-contact background ``B`` (the sensor's own reference frame, with a random
per-channel gain), plus read noise, quantised to 8 bits.  The label is the contact circle (penetration
> 0), the same definition as a hand-annotated contact circle, not the wider visibly-shaded region.

Why a ratio renderer on a given background: the reconstruction and the U-Net's difference channels
see D, where the per-pixel LED fall-off cancels, so fitting D is enough; the background supplies the
per-pixel look of one real unit, which every real sensor provides as its no-contact reference.
The simulator defaults (``simulate_press``, ``LambertianOptics``) are not touched by this module.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from datagen.tactile_sim.fit_real import RatioLambertian, ball_press_gradient

# (gradient of a window (h, w, 2), window (row slice, column slice) of the frame) -> D of that window.
RatioRenderer = Callable[[np.ndarray, tuple[slice, slice]], np.ndarray]


def lambertian_renderer(model: RatioLambertian) -> RatioRenderer:
    """A ratio renderer from the (position-independent) ratio-space Lambertian model."""
    return lambda gradient, window: model.ratio(gradient)


@dataclass(frozen=True)
class BallPressRanges:
    """Uniform ranges of the per-press draws (lengths in mm unless the name says px)."""

    ball_radius_mm: tuple[float, float] = (1.5, 2.8)
    contact_radius_px: tuple[float, float] = (9.0, 34.0)
    gel_sigma_mm: tuple[float, float] = (0.2, 0.6)
    centre_offset_px: tuple[float, float] = (80.0, 60.0)  # +- from the frame centre, (x, y)
    noise_dn: tuple[float, float] = (0.8, 2.2)
    background_gain: tuple[float, float] = (0.92, 1.08)  # per channel
    signal_gain: tuple[float, float] = (0.8, 1.2)  # scales D: press-to-press LED / gel differences
    # Optional saturating response D -> s tanh(D / s), s drawn from this range (None: off).  Why: on the
    # real Mini the colour is already strong at small slopes near the press centre and hardly grows
    # towards the contact edge (camera tone curve / LED response), which the fitted optics do not show.
    saturation: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("ball_radius_mm", "contact_radius_px", "gel_sigma_mm", "noise_dn", "background_gain",
                     "signal_gain"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
                raise ValueError(f"BallPressRanges.{name}: need 0 <= low <= high, got ({lo}, {hi})")
        if self.saturation is not None and not (0 < self.saturation[0] <= self.saturation[1]):
            raise ValueError(f"BallPressRanges.saturation: need 0 < low <= high, got {self.saturation}")
        if not all(np.isfinite(v) and v >= 0 for v in self.centre_offset_px):
            raise ValueError(f"BallPressRanges.centre_offset_px: need two values >= 0, got {self.centre_offset_px}")


def jittered_lambertian(base: RatioLambertian, rng: np.random.Generator, scale: float = 1.0) -> RatioLambertian:
    """The fitted optics with small random changes (LED azimuth +-6 deg, elevation +-3 deg, ambient, crosstalk).

    Why: the fit leaves a residual of about 40 % of the press signal; a network trained on one exact
    optical model learns that model's quirks, while a neighbourhood of models around the fit covers
    some of what the fit misses.
    """
    az = base.azimuth_deg + rng.uniform(-6, 6, 3) * scale
    el = np.clip(base.elevation_deg + rng.uniform(-3, 3, 3) * scale, 3.0, 89.0)
    amb = np.clip(base.ambient * (1 + rng.uniform(-0.15, 0.15, 3) * scale), 0.0, None)
    inten = base.intensity * np.concatenate([[1.0], 1 + rng.uniform(-0.1, 0.1, 2) * scale])
    x = base.crosstalk.copy()
    off = ~np.eye(3, dtype=bool)
    x[off] = x[off] + rng.uniform(-0.05, 0.05, 6) * scale
    return RatioLambertian(az, el, amb, inten, x)


def simulate_ball_press(
    rng: np.random.Generator,
    background_rgb: np.ndarray,
    renderers: Sequence[RatioRenderer],
    mm_per_px: float,
    ranges: BallPressRanges = BallPressRanges(),  # noqa: B008 - frozen dataclass
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
    """One press: (frame uint8 (H, W, 3), reference uint8 (H, W, 3), contact bool (H, W), draws)."""
    bg0 = np.asarray(background_rgb)
    if bg0.ndim != 3 or bg0.shape[2] != 3 or bg0.dtype != np.uint8:
        raise ValueError(f"background_rgb: expected (H, W, 3) uint8, got {bg0.shape} {bg0.dtype}")
    if not renderers:
        raise ValueError("renderers: need at least one ratio renderer")
    if not (np.isfinite(mm_per_px) and mm_per_px > 0):
        raise ValueError(f"mm_per_px: must be > 0, got {mm_per_px}")
    h, w = bg0.shape[:2]
    u = lambda lo_hi: float(rng.uniform(*lo_hi))  # noqa: E731 - local shorthand
    ball = u(ranges.ball_radius_mm)
    # The contact circle cannot exceed the ball's own radius.
    a = min(u(ranges.contact_radius_px), 0.95 * ball / mm_per_px)
    cx = (w - 1) / 2 + rng.uniform(-1, 1) * ranges.centre_offset_px[0]
    cy = (h - 1) / 2 + rng.uniform(-1, 1) * ranges.centre_offset_px[1]
    sigma = u(ranges.gel_sigma_mm)
    k = int(rng.integers(len(renderers)))
    # Only a window around the press is rendered (D = 0 beyond it): the gel kernel's reach is ~4 sigma,
    # and rendering the whole frame per press made data generation ten times slower.
    reach = a + 4.0 * sigma / mm_per_px + 4.0
    x0, x1 = max(int(cx - reach), 0), min(int(np.ceil(cx + reach)) + 1, w)
    y0, y1 = max(int(cy - reach), 0), min(int(np.ceil(cy + reach)) + 1, h)
    win = (slice(y0, y1), slice(x0, x1))
    grad = ball_press_gradient((y1 - y0, x1 - x0), (cx - x0, cy - y0, a), ball, mm_per_px, sigma)
    d = np.zeros((h, w, 3))
    d[win] = np.asarray(renderers[k](grad, win), dtype=np.float64) * u(ranges.signal_gain)
    sat = u(ranges.saturation) if ranges.saturation is not None else None
    if sat is not None:
        d = sat * np.tanh(d / sat)
    bg = bg0.astype(np.float64) * rng.uniform(*ranges.background_gain, size=3)
    noise = u(ranges.noise_dn)
    frame = bg * (1.0 + d) + rng.normal(0.0, noise, bg.shape)
    # The reference is an average of several captures: a quarter of the read-noise variance.
    ref = bg + rng.normal(0.0, noise / 2, bg.shape)
    yy, xx = np.mgrid[0:h, 0:w]
    contact = np.hypot(xx - cx, yy - cy) <= a
    draws = {"ball_radius_mm": ball, "contact_radius_px": a, "cx": float(cx), "cy": float(cy), "gel_sigma_mm": sigma,
             "renderer": k, "noise_dn": noise, "saturation": sat}
    q = lambda x: np.clip(np.rint(x), 0, 255).astype(np.uint8)  # noqa: E731
    return q(frame), q(ref), contact, draws
