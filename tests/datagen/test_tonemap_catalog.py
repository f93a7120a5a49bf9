"""Tone mapping / brightness targeting, and the procedural texture and environment catalogues."""
from __future__ import annotations

import json

import numpy as np
import pytest

from datagen.catalog import ENVIRONMENT_FAMILIES, TEXTURE_FAMILIES, procedural_environment, procedural_texture
from datagen.tonemap import exposure_for_mean, srgb_encode, to_display


def test_srgb_encode_reference_points():
    assert srgb_encode(np.array(0.0)) == 0.0
    assert srgb_encode(np.array(1.0)) == pytest.approx(1.0)
    assert srgb_encode(np.array(0.18)) == pytest.approx(0.4614, abs=1e-3)  # middle grey


@pytest.mark.parametrize("target", [0.2, 0.35, 0.5, 0.7])
def test_exposure_hits_target_brightness(rng, target):
    linear = rng.gamma(2.0, 0.2, size=(48, 64, 3)).astype(np.float32)
    stops = exposure_for_mean(linear, target)
    assert to_display(linear, stops).mean() / 255 == pytest.approx(target, abs=0.01)


def test_exposure_of_black_frame_is_zero():
    assert exposure_for_mean(np.zeros((4, 4, 3)), 0.4) == 0.0
    with pytest.raises(ValueError, match="brightness target"):
        exposure_for_mean(np.ones((4, 4, 3)), 1.5)


def test_catalogues_are_distinct_and_deterministic():
    textures = [json.dumps(procedural_texture(i), sort_keys=True) for i in range(160)]
    environments = [json.dumps(procedural_environment(i), sort_keys=True) for i in range(120)]
    assert len(set(textures)) == 160 and len(set(environments)) == 120
    assert {procedural_texture(i)["family"] for i in range(160)} == set(TEXTURE_FAMILIES)
    assert {procedural_environment(i)["family"] for i in range(120)} == set(ENVIRONMENT_FAMILIES)
    assert procedural_texture(42) == procedural_texture(42)
    with pytest.raises(ValueError, match="texture_id"):
        procedural_texture(-1)
