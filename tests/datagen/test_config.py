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
        ("fragments.require_complete=maybe", "fragments.require_complete"),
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
        # NaN passes every comparison, so each kind of numeric check needs its own finiteness test.
        ("lights.power=[nan,5]", "lights.power: range bounds must be finite numbers"),
        ("camera.distance=[0.2,inf]", "camera.distance: range bounds must be finite numbers"),
        ("materials.glass.ior=[-inf,1.5]", "materials.glass.ior: range bounds must be finite numbers"),
        ("fracture.margin=nan", "fracture.margin: expected a number >= 0"),
        ("render.samples=1e400", "render.samples: expected an integer > 0"),
        ("materials.glass.frosted_probability=nan", "materials.glass.frosted_probability: expected a probability"),
        ("objects.kinds.cup=nan", "objects.kinds.cup: weight must be a number >= 0"),
        ("placement.area=[nan,0.1]", "placement.area: expected [x, y] metres > 0"),
        ("placement.max_tries=0", "placement.max_tries: expected an integer > 0"),
        ("camera.sensor_width_mm=0", "camera.sensor_width_mm: expected a number > 0"),
        ("objects.user_probability=2", "objects.user_probability: expected a probability"),
        ("render.device=TPU", "render.device: expected one of CPU, GPU"),
        ("resolution=[100000,48]", "resolution: expected [width, height] integers in 8..16384"),
        ("finalize=maybe", "finalize: expected true or false"),
        ("output_dir=''", "output_dir: expected a directory path"),
        ("num_images=1 shard.count=2", "shard.count: 2 shards for num_images=1 would leave shards empty"),
    ],
)
def test_errors_name_the_field(make_cfg, override, message):
    cfg = make_cfg(*override.split(" "))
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


def test_output_dir_checks(tmp_path, monkeypatch):
    from datagen.config import check_output_dir

    (tmp_path / "afile").write_text("x")
    assert check_output_dir(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    with pytest.raises(ConfigError, match=r"^output_dir: .*afile is not a directory \(in .*afile/out\)$"):
        check_output_dir(str(tmp_path / "afile" / "out"))
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="dangling symbolic link"):
        check_output_dir(str(tmp_path / "dangling" / "out"))
    monkeypatch.setattr("datagen.config.os.access", lambda p, mode: False)  # root ignores permission bits
    with pytest.raises(ConfigError, match=f"^output_dir: directory {tmp_path} is not writable$"):
        check_output_dir(str(tmp_path / "out"))


@pytest.mark.parametrize(("argv", "message"), [
    (["objects.kinds.teapot=1.0"], "objects.kinds.teapot: unknown key 'teapot' (known: beaker, bottle, bowl"),
    (["materials.weights.wood=1"], "materials.weights.wood: unknown key 'wood' (known: acrylic,"),
    (["preset=nope"], "Could not find 'preset/nope'; Available options in 'preset': fast, paper"),
    (["lights.power=[1,"], "lights.power=[1,: cannot parse this override"),
    (["objects.kinds=[a]"], "objects.kinds: Cannot merge DictConfig with ListConfig"),
    (["-m", "shard.count=2", "shard.index=0,1,2"], "shard.index: expected 0 <= index < shard.count=2, got 2"),
    # later combinations reuse the first composed config unless a config group changes
    (["-m", "lights.power=[1,2],[nan,3]"], "lights.power: range bounds must be finite numbers, got [nan, 3]"),
    (["-m", "preset=fast,nope"], "Could not find 'preset/nope'"),
    (["-m", "output_dir=/tmp,/dev/null/x"], "output_dir: /dev/null is not a directory"),
])
def test_preflight_one_line(argv, message):
    from datagen.config import preflight, validate_config

    got = preflight("dataset", ["num_images=4", *argv], validate_config)
    assert got is not None and message in got and "\n" not in got


def test_preflight_passes_good_configs_and_leaves_hydra_flags_alone():
    from datagen.config import preflight, validate_config

    seen = []
    assert preflight("dataset", ["-m", "shard.count=2", "shard.index=0,1", "hydra/launcher=joblib"],
                     lambda c: seen.append(c["shard"]["index"]) or validate_config(c)) is None
    assert seen == [0, 1]  # every combination of the sweep was validated
    assert preflight("dataset", ["--cfg", "job", "objects.kinds.teapot=1"], validate_config) is None
