"""Config validation: the real config passes, every kind of mistake is one clear line."""
from __future__ import annotations

import pytest

from datagen.config import validate_config
from datagen.ranges import ConfigError, as_range, image_seed


def test_default_and_presets_validate(make_cfg):
    validate_config(make_cfg())
    validate_config(make_cfg("preset=fast"))
    validate_config(make_cfg("preset=paper"))


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("lights.count=[3,1]", "lights.count: min 3 > max 1"),
        ("camera.distance=[0.9,0.2]", "camera.distance: min 0.9 > max 0.2"),
        ("fragments.per_image=[5,2]", "fragments.per_image: min 5 > max 2"),
        ("materials.glass.ior=[1.6,1.4]", "materials.glass.ior: min 1.6 > max 1.4"),
        ("+objects.kinds.teapot=1.0", "objects.kinds: unknown name 'teapot'"),
        ("+materials.weights.wood=1.0", "materials.weights: unknown name 'wood'"),
        ("+objects.ranges.cup.handle=[0.1,0.2]", "objects.ranges.cup: unknown parameter 'handle'"),
        ("+objects.ranges.cup.height=[0.2,0.1]", "objects.ranges.cup.height: min 0.2 > max 0.1"),
        ("lights.types=[SPOT]", "lights.types: unknown light type 'SPOT'"),
        ("num_images=0", "num_images: expected an integer > 0"),
        ("shard.index=3", "shard.index: expected 0 <= index < shard.count=1"),
        ("resolution=[640]", "resolution: expected [width, height]"),
        ("render.denoiser=MAGIC", "render.denoiser: expected one of"),
        ("render.transmission_bounces=2", "render.transmission_bounces: below 8"),
        ("background.procedural_count=20", "background.procedural_count"),
        ("brightness.target_mean=[0.8,0.2]", "brightness.target_mean: min 0.8 > max 0.2"),
        ("fracture.seed_count=[1.5,3]", "fracture.seed_count: range bounds must be integers"),
        ("camera.mode_weights={overhead:0,oblique:0}", "camera.mode_weights: at least one weight"),
    ],
)
def test_errors_name_the_field(make_cfg, override, message):
    cfg = make_cfg(override)
    with pytest.raises(ConfigError) as info:
        validate_config(cfg)
    text = str(info.value)
    assert message in text
    assert "\n" not in text


def test_as_range_scalar_and_bounds():
    assert as_range("x", 3) == (3.0, 3.0)
    assert as_range("x", [1, 2], integer=True) == (1, 2)
    with pytest.raises(ConfigError, match="x: min 2 > max 1"):
        as_range("x", [2, 1])
    with pytest.raises(ConfigError, match="below the allowed"):
        as_range("x", [-1, 1], low=0)


def test_image_seed_depends_on_global_seed_and_index_only():
    assert image_seed(0, 5) == image_seed(0, 5)
    assert len({image_seed(0, i) for i in range(100)}) == 100
    assert image_seed(0, 5) != image_seed(1, 5)
    assert image_seed(0, 5, attempt=1) != image_seed(0, 5)
