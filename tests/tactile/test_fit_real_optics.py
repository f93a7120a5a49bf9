"""Fitting the simulator's optics to ball presses (datagen.tactile_sim.fit_real) and the data cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datagen.tactile_sim.fit_real import RatioLambertian, ball_press_gradient, channel_residual, fit_lambertian
from reassembly.tactile.taxim_data import TaximDataUnavailable, fetch_taxim_mini

MM_PER_PX = 0.059
SHAPE = (120, 160)


@pytest.mark.slow  # ~6 s: a 17-parameter least-squares fit, twice
def test_fit_recovers_a_known_ratio_model() -> None:
    truth_vec = RatioLambertian.nominal_vector() + np.array([10, -8, 5, 6, -4, 3, 0.05, -0.05, 0.1, 0.1, -0.1]
                                                            + [0.02] * 6)
    truth = RatioLambertian.from_vector(truth_vec)
    circles = [(60.0, 55.0, 18.0), (95.0, 70.0, 22.0)]
    diffs = [truth.ratio(ball_press_gradient(SHAPE, c, 2.0, MM_PER_PX, 0.25)) for c in circles]
    fitted, sigma, rms = fit_lambertian(diffs, circles, 2.0, MM_PER_PX, sigmas_mm=(0.12, 0.25))
    assert sigma == 0.25
    assert rms < 1e-3
    res = channel_residual(lambda k: fitted.ratio(ball_press_gradient(SHAPE, circles[k], 2.0, MM_PER_PX, sigma)),
                           diffs, circles)
    assert max(res["rms_ratio_rgb"]) < 1e-3


def test_ball_press_gradient_is_a_cap() -> None:
    g = ball_press_gradient(SHAPE, (80.0, 60.0, 20.0), 2.0, MM_PER_PX, 0.0)
    assert np.abs(g[60, 80]).max() < 1e-9  # flat at the apex
    assert np.abs(g[60, 30]).max() == 0.0  # untouched outside the contact
    assert g[60, 90, 0] < 0 < g[60, 70, 0]  # heights fall off away from the centre


def test_fetch_without_download_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(TaximDataUnavailable, match="not cached"):
        fetch_taxim_mini(tmp_path / "cache", download=False)
    assert not (tmp_path / "cache").exists()
