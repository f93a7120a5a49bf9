"""The polynomial colour+position -> normal calibration: exact on the simulator, saved and reloaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.tactile_sim import (
    MINI,
    LambertianOptics,
    SimConfig,
    sample_lambertian_params,
    shapes,
    simulate_from_penetration,
)
from reassembly.tactile import Calibration, calibrate_from_ball_presses, reconstruct
from reassembly.tactile.calibration import ball_normals, detect_contact_circle, normalised_difference

BALL_RADIUS_MM = 3.0  # as in conftest.ball_presses


def _ball_gradient_error(cal: Calibration, frame: np.ndarray, bg: np.ndarray) -> float:
    """RMS gradient error against the ball's true normals inside 60 % of the contact radius."""
    diff = normalised_difference(frame, bg)
    circle = detect_contact_circle(diff)
    n, valid = ball_normals(diff.shape[:2], circle, BALL_RADIUS_MM, MINI.mm_per_px)
    yy, xx = np.mgrid[0 : diff.shape[0], 0 : diff.shape[1]]
    use = valid & (np.hypot(xx - circle[0], yy - circle[1]) < 0.6 * circle[2])
    truth = -n[use][:, :2] / n[use][:, 2:3]
    grad = cal.gradient(diff, use)
    return float(np.sqrt(np.mean((grad[use] - truth) ** 2)))


def test_poly_recovers_ball_normals_like_linear(ball_presses) -> None:
    frames, bg, _ = ball_presses
    poly = calibrate_from_ball_presses(frames[:5], bg, BALL_RADIUS_MM, MINI.mm_per_px, model="poly")
    linear = calibrate_from_ball_presses(frames[:5], bg, BALL_RADIUS_MM, MINI.mm_per_px, model="linear")
    assert poly.model == "poly" and linear.model == "linear"
    err_poly = _ball_gradient_error(poly, frames[5], bg)  # a press it was not fitted on
    err_lin = _ball_gradient_error(linear, frames[5], bg)
    # Exact up to the simulator's read noise and the centre-fit error: the linear inverse is inside the model.
    assert err_poly < 0.03
    assert err_poly < err_lin + 0.01
    assert poly.residual < 0.02  # RMS of the normal components


def test_poly_heights_on_simulated_sphere(ball_presses) -> None:
    frames, bg, _ = ball_presses
    poly = calibrate_from_ball_presses(frames, bg, BALL_RADIUS_MM, MINI.mm_per_px, model="poly", inner_fraction=0.9)
    params = sample_lambertian_params(np.random.default_rng(7), 1.0)  # the fixture's sensor
    s = simulate_from_penetration(shapes.sphere_cap(BALL_RADIUS_MM, 0.6, (1.0, 0.5)), np.random.default_rng(3),
                                  SimConfig(), optics=LambertianOptics(params))
    p = reconstruct(s.rgb, s.background, poly, contact_mask=s.contact_mask)
    err = p.height_mm - s.height_mm
    assert np.sqrt(np.mean(err[s.contact_mask] ** 2)) < 0.04
    assert abs(p.height_mm.max() - s.height_mm.max()) / s.height_mm.max() < 0.1


def test_poly_round_trip_and_given_circles(tmp_path: Path, ball_presses) -> None:
    frames, bg, _ = ball_presses
    detected = calibrate_from_ball_presses(frames[:3], bg, BALL_RADIUS_MM, MINI.mm_per_px, model="poly")
    circles = [tuple(c) for c in detected.meta["circles_px"]]
    given = calibrate_from_ball_presses(frames[:3], bg, BALL_RADIUS_MM, MINI.mm_per_px, model="poly",
                                        circles=circles, fit_contact=True)
    assert given.meta["circles_given"] and np.allclose(given.poly["coef"], detected.poly["coef"])
    assert given.contact_level is not None and 0 < given.contact_level < 1
    given.save(tmp_path / "c.json")
    back = Calibration.load(tmp_path / "c.json")
    assert back.model == "poly" and back.contact_level == given.contact_level
    assert np.allclose(back.poly["coef"], given.poly["coef"])
    diff = normalised_difference(frames[4], bg)
    assert np.allclose(back.gradient(diff, None), given.gradient(diff, None))
