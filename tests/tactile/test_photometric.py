"""Photometric stereo against a known light matrix, in both input conventions."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.tactile_sim import LambertianParams, normals_from_gradient, ratio_light_matrix
from reassembly.tactile import TactileInputError, photometric_stereo


def test_recovers_gradients_from_difference_image(rng: np.random.Generator) -> None:
    s = ratio_light_matrix(LambertianParams())
    grad = rng.uniform(-1.0, 1.0, (40, 50, 2))
    n = normals_from_gradient(grad)
    diff = (n - np.array([0, 0, 1.0])) @ s.T
    mask = rng.random((40, 50)) > 0.3
    out = photometric_stereo(diff, mask, s)
    assert np.abs(out[mask] - grad[mask]).max() < 1e-10
    assert not out[~mask].any()


def test_raw_intensity_form_of_the_paper(rng: np.random.Generator) -> None:
    s = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    grad = rng.uniform(-0.5, 0.5, (10, 10, 2))
    intensity = normals_from_gradient(grad) @ s.T * 0.7  # albedo scale cancels in -nx/nz
    out = photometric_stereo(intensity, None, s, flat_normal=None)
    assert np.allclose(out, grad, atol=1e-10)


def test_sign_convention_matches_simulator() -> None:
    # A ramp rising along +x (dH/dx > 0) must come back with a positive x gradient.
    from datagen.tactile_sim import LambertianOptics

    optics = LambertianOptics(
        LambertianParams(
            texture=0.0, vignetting=0.0, side_falloff=0.0, crosstalk=((1, 0, 0), (0, 1, 0), (0, 0, 1))
        )
    )
    grad = np.zeros((240, 320, 2))
    grad[..., 0] = 0.3
    grad[..., 1] = -0.1
    diff = optics.render(grad) / optics.background() - 1
    out = photometric_stereo(diff, None, optics.light_matrix)
    assert np.allclose(out[120, 160], [0.3, -0.1], atol=1e-9)


def test_bad_shapes() -> None:
    with pytest.raises(TactileInputError, match="rgb_or_diff"):
        photometric_stereo(np.zeros((4, 4)), None, np.eye(3))
    with pytest.raises(TactileInputError, match="light_matrix"):
        photometric_stereo(np.zeros((4, 4, 3)), None, np.eye(2))
    with pytest.raises(TactileInputError, match="mask"):
        photometric_stereo(np.zeros((4, 4, 3)), np.ones((3, 3), bool), np.eye(3))
