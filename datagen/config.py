"""Validation of the dataset config (conf/dataset.yaml) before anything renders.

Every check raises :class:`ConfigError` with one line naming the field, so a typo in a sweep
fails in the first second instead of after an hour of rendering.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from datagen.ranges import ConfigError, as_range, check_weights, get_path
from reassembly.types import MATERIALS

LIGHT_TYPES = ("POINT", "AREA")
CAMERA_MODES = ("overhead", "oblique")
FRACTURE_MODES = ("complete", "partial")
DENOISERS = ("OPENIMAGEDENOISE", "OPTIX", "NONE")

# Range-valued fields: dotted path -> (integer?, lower bound, upper bound)
_RANGES: dict[str, tuple[bool, float | None, float | None]] = {
    "objects.per_scene": (True, 1, None),
    "fracture.seed_count": (True, 2, 200),
    "fracture.partial_pieces": (True, 1, 10),
    "fragments.per_image": (True, 1, None),
    "background.scale": (False, 1e-3, None),
    "background.rotation_deg": (False, None, None),
    "background.shear": (False, -1.0, 1.0),
    "background.offset": (False, None, None),
    "background.displacement": (False, 0.0, 0.05),
    "environment.strength": (False, 0.0, None),
    "lights.count": (True, 0, 16),
    "lights.size": (False, 1e-4, None),
    "lights.power": (False, 0.0, None),
    "lights.distance": (False, 0.01, None),
    "lights.elevation_deg": (False, 0.0, 90.0),
    "camera.distance": (False, 0.01, None),
    "camera.oblique_elevation_deg": (False, 1.0, 90.0),
    "camera.overhead_tilt_deg": (False, 0.0, 45.0),
    "camera.focal_mm": (False, 1.0, None),
}




def _positive(cfg: Mapping[str, Any], path: str, integer: bool = False, allow_zero: bool = False) -> None:
    v = get_path(cfg, path)
    ok_type = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok_type or v < 0 or (v == 0 and not allow_zero):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{path}: expected {kind} {'>=' if allow_zero else '>'} 0, got {v!r}")


def validate_config(cfg: Mapping[str, Any]) -> None:
    """Check the whole dataset config; raise ConfigError on the first problem."""
    from datagen.geometry.objects import DEFAULT_RANGES, OBJECT_KINDS, validate_ranges

    _positive(cfg, "num_images", integer=True)
    _positive(cfg, "seed", integer=True, allow_zero=True)
    res = get_path(cfg, "resolution")
    if (not isinstance(res, list | tuple) or len(res) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 8 for v in res)):
        raise ConfigError(f"resolution: expected [width, height] integers >= 8, got {res!r}")
    shard_count, shard_index = get_path(cfg, "shard.count"), get_path(cfg, "shard.index")
    _positive(cfg, "shard.count", integer=True)
    if not isinstance(shard_index, int) or not 0 <= shard_index < shard_count:
        raise ConfigError(f"shard.index: expected 0 <= index < shard.count={shard_count}, got {shard_index!r}")

    for path, (is_int, low, high) in _RANGES.items():
        as_range(path, get_path(cfg, path), integer=is_int, low=low, high=high)

    _positive(cfg, "render.samples", integer=True)
    if get_path(cfg, "render.denoiser") not in DENOISERS:
        raise ConfigError(f"render.denoiser: expected one of {', '.join(DENOISERS)}, "
                          f"got {get_path(cfg, 'render.denoiser')!r}")
    for key in ("max_bounces", "transmission_bounces", "glossy_bounces", "transparent_max_bounces"):
        _positive(cfg, f"render.{key}", integer=True)
    if get_path(cfg, "render.transmission_bounces") < 8:
        raise ConfigError("render.transmission_bounces: below 8 renders thick glass black; use >= 8")

    kinds = check_weights("objects.kinds", get_path(cfg, "objects.kinds"), OBJECT_KINDS)
    ranges = get_path(cfg, "objects.ranges") or {}
    for kind, params in ranges.items():
        if kind not in OBJECT_KINDS:
            raise ConfigError(f"objects.ranges: unknown kind {kind!r} (known: {', '.join(OBJECT_KINDS)})")
        for name, value in (params or {}).items():
            if name not in DEFAULT_RANGES[kind]:
                raise ConfigError(f"objects.ranges.{kind}: unknown parameter {name!r} "
                                  f"(known: {', '.join(sorted(DEFAULT_RANGES[kind]))})")
            as_range(f"objects.ranges.{kind}.{name}", value)
    try:
        validate_ranges({k: {**DEFAULT_RANGES[k], **(ranges.get(k) or {})} for k in kinds})
    except ValueError as exc:
        raise ConfigError(str(exc)) from None

    check_weights("fracture.mode_weights", get_path(cfg, "fracture.mode_weights"), FRACTURE_MODES)
    for key in ("seed_noise", "margin", "jagged_amplitude", "min_dimension", "min_thickness"):
        _positive(cfg, f"fracture.{key}", allow_zero=True)
    _positive(cfg, "fracture.jagged_resolution")
    _positive(cfg, "fracture.recursion", integer=True, allow_zero=True)

    check_weights("materials.weights", get_path(cfg, "materials.weights"), MATERIALS)
    for material in MATERIALS:
        params = get_path(cfg, f"materials.{material}")
        for name, value in params.items():
            if name.endswith("probability"):
                if not isinstance(value, int | float) or not 0 <= value <= 1:
                    raise ConfigError(f"materials.{material}.{name}: expected a probability in [0, 1]")
            else:
                as_range(f"materials.{material}.{name}", value, low=0.0)

    for section in ("background", "environment"):
        _positive(cfg, f"{section}.procedural_count", integer=True)
        ids = get_path(cfg, f"{section}.ids")
        if ids is not None:
            as_range(f"{section}.ids", ids, integer=True, low=0, high=get_path(cfg, f"{section}.procedural_count") - 1)
        p = get_path(cfg, f"{section}.user_probability")
        if not isinstance(p, int | float) or not 0 <= p <= 1:
            raise ConfigError(f"{section}.user_probability: expected a probability in [0, 1], got {p!r}")
    if get_path(cfg, "background.procedural_count") < 150:
        raise ConfigError("background.procedural_count: the paper's diversity needs >= 150 textures")
    if get_path(cfg, "environment.procedural_count") < 100:
        raise ConfigError("environment.procedural_count: the paper's diversity needs >= 100 environments")

    for t in get_path(cfg, "lights.types"):
        if t not in LIGHT_TYPES:
            raise ConfigError(f"lights.types: unknown light type {t!r} (known: {', '.join(LIGHT_TYPES)})")
    check_weights("camera.mode_weights", get_path(cfg, "camera.mode_weights"), CAMERA_MODES)
    target = get_path(cfg, "brightness.target_mean")
    if target is not None:
        as_range("brightness.target_mean", target, low=0.01, high=0.99)
    area = get_path(cfg, "placement.area")
    if not isinstance(area, list | tuple) or len(area) != 2 or min(area) <= 0:
        raise ConfigError(f"placement.area: expected [x, y] metres > 0, got {area!r}")
