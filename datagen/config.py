"""Validation of the dataset config (conf/dataset.yaml) before anything renders.

Every check raises :class:`ConfigError` with one line naming the field, so a typo in a sweep
fails in the first second instead of after an hour of rendering.
"""
from __future__ import annotations

import math
import os  # noqa: F401  (tests patch datagen.config.os.access to see a read-only folder as root)
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from core import validate
from core.cli import fail
from core.materials import MATERIALS
from datagen.ranges import ConfigError, as_range, check_weights, get_path

LIGHT_TYPES = ("POINT", "AREA")
CAMERA_MODES = ("overhead", "oblique")
FRACTURE_MODES = ("complete", "partial")
DENOISERS = ("OPENIMAGEDENOISE", "OPTIX", "NONE")
DEVICES = ("CPU", "GPU")
MAX_RESOLUTION = 16384  # pixels per side; larger frames exhaust memory long before they render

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
    validate.number(path, get_path(cfg, path), low=0, low_open=not allow_zero, integer=integer, error=ConfigError)


def _probability(cfg: Mapping[str, Any], path: str) -> None:
    validate.unit_interval(path, get_path(cfg, path), error=ConfigError)


def _bool(cfg: Mapping[str, Any], path: str) -> None:
    validate.boolean(path, get_path(cfg, path), error=ConfigError)


def check_output_dir(value: Any, field: str = "output_dir") -> Path:
    """``value`` as a Path if a directory can be made or written there; else a ConfigError naming ``field``.

    Checked before anything is created, so a path through a regular file or into a read-only directory
    fails in the first second with one line instead of a traceback after Hydra made its log folder.
    """
    return validate.writable_dir(field, value, error=ConfigError)


def validate_config(cfg: Mapping[str, Any]) -> None:
    """Check the whole dataset config; raise ConfigError on the first problem."""
    from datagen.geometry.objects import DEFAULT_RANGES, OBJECT_KINDS, validate_ranges

    _positive(cfg, "num_images", integer=True)
    _positive(cfg, "seed", integer=True, allow_zero=True)
    res = get_path(cfg, "resolution")
    if (not isinstance(res, list | tuple) or len(res) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and 8 <= v <= MAX_RESOLUTION for v in res)):
        raise ConfigError(f"resolution: expected [width, height] integers in 8..{MAX_RESOLUTION}, got {res!r}")
    shard_count, shard_index = get_path(cfg, "shard.count"), get_path(cfg, "shard.index")
    _positive(cfg, "shard.count", integer=True)
    if not isinstance(shard_index, int) or not 0 <= shard_index < shard_count:
        raise ConfigError(f"shard.index: expected 0 <= index < shard.count={shard_count}, got {shard_index!r}")
    if shard_count > get_path(cfg, "num_images"):  # some shards would get no image and fail to finalise
        raise ConfigError(f"shard.count: {shard_count} shards for num_images={get_path(cfg, 'num_images')} "
                          "would leave shards empty; use shard.count <= num_images")

    for path, (is_int, low, high) in _RANGES.items():
        as_range(path, get_path(cfg, path), integer=is_int, low=low, high=high)

    _positive(cfg, "render.samples", integer=True)
    device = get_path(cfg, "render.device")
    if not isinstance(device, str) or device.upper() not in DEVICES:  # any case: cpu, Gpu, ...
        validate.reject("render.device", f"expected one of {', '.join(DEVICES)}", device, error=ConfigError)
    _positive(cfg, "render.adaptive_threshold", allow_zero=True)
    _positive(cfg, "render.threads", integer=True, allow_zero=True)
    _positive(cfg, "render.diffuse_bounces", integer=True, allow_zero=True)
    _positive(cfg, "render.purge_every", integer=True)
    _bool(cfg, "render.caustics")
    _bool(cfg, "finalize")
    _bool(cfg, "fragments.require_complete")
    _positive(cfg, "prefetch", integer=True, allow_zero=True)
    validate.one_of("render.denoiser", get_path(cfg, "render.denoiser"), DENOISERS, error=ConfigError)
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
    _probability(cfg, "fracture.recursion_fraction")
    _probability(cfg, "objects.user_probability")

    check_weights("materials.weights", get_path(cfg, "materials.weights"), MATERIALS)
    for material in MATERIALS:
        params = get_path(cfg, f"materials.{material}")
        for name, value in params.items():
            if name.endswith("probability"):
                _probability(cfg, f"materials.{material}.{name}")
            else:
                as_range(f"materials.{material}.{name}", value, low=0.0)

    for section in ("background", "environment"):
        _positive(cfg, f"{section}.procedural_count", integer=True)
        ids = get_path(cfg, f"{section}.ids")
        if ids is not None:
            as_range(f"{section}.ids", ids, integer=True, low=0, high=get_path(cfg, f"{section}.procedural_count") - 1)
        _probability(cfg, f"{section}.user_probability")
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
    if (not isinstance(area, list | tuple) or len(area) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                       for v in area)):
        raise ConfigError(f"placement.area: expected [x, y] metres > 0, got {area!r}")
    _positive(cfg, "placement.gap", allow_zero=True)
    _positive(cfg, "placement.max_tries", integer=True)
    _positive(cfg, "camera.sensor_width_mm")
    _positive(cfg, "camera.target_jitter", allow_zero=True)
    _positive(cfg, "background.size")
    check_output_dir(get_path(cfg, "output_dir"))


# --------------------------------------------------------------------------- Hydra preflight

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
_MAX_SWEEP_CHECKS = 256  # combinations of a --multirun sweep composed and validated up front


def _hydra_message(exc: BaseException, override_list: list[str]) -> str:
    """One line naming the key for the errors Hydra and OmegaConf raise while composing."""
    cause = exc.__cause__ if exc.__cause__ is not None else exc
    full_key, key = getattr(cause, "full_key", None), getattr(cause, "key", None)
    parent = getattr(cause, "parent_node", None)
    first = (str(cause).strip().splitlines() or [type(cause).__name__])[0]
    if full_key and key is not None and ("not in struct" in first or " not in '" in first):
        known = sorted(str(k) for k in parent) if hasattr(parent, "keys") else []
        shown = ", ".join(known[:30]) + (", ..." if len(known) > 30 else "")
        added = next((o for o in override_list if o.split("=", 1)[0].lstrip("~") == full_key), None)
        hint = f"; to add a new key write +{added}" if added else ""
        return f"{full_key}: unknown key {str(key)!r} (known: {shown}){hint}"
    if full_key:
        return f"{full_key}: {first}"
    lines: list[str] = []
    listing: list[str] = []  # Hydra lists options as "Available options in 'preset':" + one per line
    for raw in str(exc).splitlines():
        line = raw.strip()
        if line.startswith(("Config search path", "See https://")):
            break
        if not line:
            continue
        if raw.startswith("\t") and lines and lines[-1].endswith(":"):
            listing.append(line)
        else:
            lines.append(line)
    text = "; ".join(lines)
    if listing:
        text = text.removesuffix(":") + ": " + ", ".join(listing)
    return text or type(exc).__name__


def _fast_variant(base: Any, first: list[str], combo: list[str], parser: Any) -> Any:
    """``base`` (composed from ``first``) with the overrides where ``combo`` differs applied, or None
    when one of them is not a plain change of an existing key (a config group, ``+``/``~``): then the
    caller composes. Composing costs ~0.5 s; a 100-shard sweep would otherwise wait a minute."""
    from omegaconf import OmegaConf

    cfg = base.copy()
    for text in (o for o in combo if o not in first):
        ov = parser.parse_override(text)
        key = ov.key_or_group
        if (ov.package is not None or ov.is_add() or ov.is_force_add() or ov.is_delete() or ov.is_hydra_override()
                or OmegaConf.select(cfg, key, default=_MISSING) is _MISSING or "/" in key):
            return None
        node = OmegaConf.select(cfg, key)
        if OmegaConf.is_config(node) and not isinstance(ov.value(), list | dict):
            return None
        OmegaConf.update(cfg, key, ov.value(), merge=False)
    return cfg


_MISSING = object()


def preflight(config_name: str, argv: list[str], validate: Any) -> str | None:
    """Compose the Hydra config as ``python -m ...`` would and run ``validate`` on it.

    Returns a one-line error (naming the key) or None. Runs before ``@hydra.main``, which would print a
    multi-line error for an unknown key and create its run directory (inside ``output_dir``) before the
    app could validate anything. With Hydra flags other than ``-m``/``--multirun`` (``--help``,
    ``--cfg``, ``-cn``, ...) it does nothing and leaves everything to Hydra.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException
    from omegaconf import OmegaConf, open_dict
    from omegaconf.errors import OmegaConfBaseException

    multirun = any(a in ("-m", "--multirun") for a in argv)
    overrides = [a for a in argv if a not in ("-m", "--multirun")]
    if any(a.startswith("-") for a in overrides) or GlobalHydra.instance().is_initialized():
        return None
    parser = OverridesParser.create()
    parsed = []
    for ov in overrides:
        try:
            parsed += parser.parse_overrides([ov])
        except HydraException as exc:
            return f"{ov}: cannot parse this override ({' '.join(str(exc).split(chr(10))[0].split())})"
    combos = [overrides]
    if multirun:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

        try:
            combos = [c for batch in BasicSweeper.split_arguments(parsed, None) for c in batch]
        except HydraException as exc:
            return _hydra_message(exc, overrides)
    dir_key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    base: Any = None  # the first combination, composed; later ones that only change plain keys reuse it
    for combo in combos[:_MAX_SWEEP_CHECKS]:
        try:
            cfg = _fast_variant(base, combos[0], combo, parser) if base is not None else None
            if cfg is None:
                with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
                    cfg = compose(config_name=config_name, overrides=list(combo), return_hydra_config=True)
                if base is None:
                    base = cfg.copy()
            hydra_dir = OmegaConf.select(cfg, dir_key, throw_on_resolution_failure=False)
            with open_dict(cfg):
                del cfg["hydra"]
            plain = OmegaConf.to_container(cfg, resolve=True)
        except (HydraException, OmegaConfBaseException) as exc:
            return _hydra_message(exc, list(combo))
        try:
            validate(plain)
            if isinstance(hydra_dir, str):  # Hydra makes this folder (its logs) before the app starts
                check_output_dir(hydra_dir, field=dir_key)
        except ValueError as exc:  # ConfigError, AssetError: one line naming the field or file
            return " ".join(str(exc).split())
    return None


def preflight_then_run(config_name: str, argv: list[str] | None, validate: Any, app: Callable[[], Any]) -> None:
    """The main() of a Hydra job: :func:`preflight` the command line, then start ``app`` (the
    ``@hydra.main`` function) on it; a bad config is one ``error:`` line and exit code 2."""
    args = sys.argv[1:] if argv is None else list(argv)
    message = preflight(config_name, args, validate)
    if message is not None:
        fail(message)
    if argv is not None:  # @hydra.main reads sys.argv
        sys.argv = [sys.argv[0], *args]
    app()
