"""Simulated ball presses for the contact U-Net (datagen.tactile_sim.ball_press)."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.tactile_sim.ball_press import (
    BallPressRanges,
    jittered_lambertian,
    lambertian_renderer,
    simulate_ball_press,
)
from datagen.tactile_sim.fit_real import RatioLambertian, ball_press_gradient

MM_PER_PX = 0.059
OPTICS = RatioLambertian.from_vector(RatioLambertian.nominal_vector())


def _background() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.clip(rng.normal((150, 120, 140), 4, (240, 320, 3)), 0, 255).astype(np.uint8)


def _press(seed: int, ranges: BallPressRanges = BallPressRanges()):  # noqa: B008 - frozen
    return simulate_ball_press(np.random.default_rng(seed), _background(), [lambertian_renderer(OPTICS)],
                               MM_PER_PX, ranges)


def test_label_is_the_contact_circle_and_seeded() -> None:
    frame, ref, contact, d = _press(5)
    assert frame.dtype == ref.dtype == np.uint8 and frame.shape == ref.shape == (240, 320, 3)
    yy, xx = np.mgrid[0:240, 0:320]
    assert np.array_equal(contact, np.hypot(xx - d["cx"], yy - d["cy"]) <= d["contact_radius_px"])
    again = _press(5)
    assert np.array_equal(again[0], frame) and again[3] == d
    assert not np.array_equal(_press(6)[0], frame)


def test_window_render_equals_the_whole_frame() -> None:
    """Rendering a window around the press changes nothing: the shading is zero beyond it."""
    ranges = BallPressRanges(noise_dn=(0.0, 0.0), background_gain=(1.0, 1.0), signal_gain=(1.0, 1.0))
    frame, ref, contact, d = _press(8, ranges)
    grad = ball_press_gradient((240, 320), (d["cx"], d["cy"], d["contact_radius_px"]), d["ball_radius_mm"],
                               MM_PER_PX, d["gel_sigma_mm"])
    whole = np.clip(np.rint(_background() * (1 + OPTICS.ratio(grad))), 0, 255).astype(np.uint8)
    assert np.array_equal(ref, _background())
    assert np.abs(frame.astype(int) - whole).max() <= 1  # rounding only
    # The press shades the frame well beyond the contact circle (the gel kernel's halo) ...
    changed = np.abs(frame.astype(int) - ref).sum(-1) > 3
    assert changed.sum() > 1.2 * contact.sum()


def test_jitter_stays_near_the_fit_and_ranges_are_checked() -> None:
    j = jittered_lambertian(OPTICS, np.random.default_rng(0))
    assert np.abs(j.azimuth_deg - OPTICS.azimuth_deg).max() <= 6 and np.abs(j.elevation_deg - 40).max() <= 3
    assert not np.allclose(j.crosstalk, OPTICS.crosstalk)
    with pytest.raises(ValueError, match="BallPressRanges.gel_sigma_mm"):
        BallPressRanges(gel_sigma_mm=(0.5, 0.2))
    with pytest.raises(ValueError, match="background_rgb"):
        simulate_ball_press(np.random.default_rng(0), np.zeros((10, 10), np.uint8), [lambertian_renderer(OPTICS)],
                            MM_PER_PX)


def test_taxim_ratio_window_matches_the_whole_frame() -> None:
    from datagen.tactile_sim import TaximTableOptics, find_taxim_calibration

    folder = find_taxim_calibration()
    if folder is None:
        pytest.skip("Taxim tables not cached (see tests/tactile/test_real_mini.py to fetch them)")
    optics = TaximTableOptics(calib_dir=folder)
    grad = ball_press_gradient((240, 320), (150.0, 110.0, 22.0), 2.0, MM_PER_PX, 0.4)
    whole = optics.ratio(grad)
    win = (slice(70, 150), slice(100, 200))
    assert np.allclose(optics.ratio(grad[win], win), whole[win], atol=1e-12)
    # Unclipped, it is the render's D wherever the render is not clipped.
    bg = optics.background()
    assert np.allclose((optics.render(grad) / bg - 1)[win], whole[win], atol=1e-9)
    assert np.abs(optics.ratio(np.zeros((240, 320, 2)))).max() == 0.0


def test_saturation_compresses_only_when_asked() -> None:
    plain = BallPressRanges(noise_dn=(0.0, 0.0), background_gain=(1.0, 1.0), signal_gain=(1.0, 1.0))
    sat = BallPressRanges(noise_dn=(0.0, 0.0), background_gain=(1.0, 1.0), signal_gain=(1.0, 1.0),
                          saturation=(0.05, 0.05))
    f0, ref, _c, d0 = _press(4, plain)
    f1, _r, _c, d1 = _press(4, sat)
    assert d0["saturation"] is None and d1["saturation"] == 0.05
    diff0 = np.abs(f0.astype(float) / ref - 1).max()
    diff1 = np.abs(f1.astype(float) / ref - 1).max()
    assert diff1 <= 0.05 + 0.01 < diff0
    with pytest.raises(ValueError, match="saturation"):
        BallPressRanges(saturation=(0.0, 0.1))
